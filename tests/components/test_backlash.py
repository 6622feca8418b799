"""components.cores.backlash: the countertorque of Section II.E, Eqs. (5)-(10)."""

import math

import numpy as np
import pytest

from antenna_testbed.components.cores.backlash import Backlash, countertorque_share, filter_coefficients, motor_loads
from antenna_testbed.components.cores.parameters import defaults

TH1, TH2, DTAU = 5.0, 10.0, 2.5        # percent: the table's theta_1, theta_2, 2 dT / 2
DELTA = DTAU / (TH2 - TH1)             # Eq. (8)
BREAKPOINTS = (-TH2, -TH1, TH1, TH2)


# ------------------------------------------------------------------ Eqs. (5)-(7)
def test_filter_coefficients_eq7():
    # Eq. (7): u_f[i+1] = 0.9950125 u_f[i] + 0.00498752 u[i]
    a, b = filter_coefficients(1.0)
    assert round(a, 7) == 0.9950125
    assert round(b, 8) == 0.00498752
    assert a == pytest.approx(0.9950125, abs=5e-8)
    assert b == pytest.approx(0.00498752, abs=5e-9)


def test_filter_is_the_exact_zoh_discretization_of_eq5():
    # Eq. (6): F(z) = b / (z - a) with a = exp(-corner dt): unit DC gain, pole at exp(-corner dt)
    for corner in (0.5, 1.0, 2 * math.pi):
        a, b = filter_coefficients(corner)
        assert a == pytest.approx(math.exp(-corner * 0.005), rel=1e-15)
        assert a + b == pytest.approx(1.0, rel=1e-15)
    a, b = filter_coefficients(1.0, dt=0.01)
    assert a == pytest.approx(math.exp(-0.01), rel=1e-15)


# ------------------------------------------------------------------ Eqs. (8)-(10), corrected
def eq9_motor1(theta):
    """Eq. (9) as printed, with BC1's interval read [-theta_2, -theta_1] (docs/PAPER_NOTES.md)."""
    if theta <= -TH2:
        return theta                                   # AB
    if theta <= -TH1:
        return (1 - DELTA) * theta - DELTA * TH2       # BC1
    if theta <= TH1:
        return theta - DTAU                            # C1D1
    if theta <= TH2:
        return (1 + DELTA) * theta - DELTA * TH2       # D1E
    return theta                                       # EF


def eq10_motor2(theta):
    """Eq. (10), with D2E corrected to (1 - delta) theta + delta theta_2 (docs/PAPER_NOTES.md)."""
    if theta <= -TH2:
        return theta                                   # AB
    if theta <= -TH1:
        return (1 + DELTA) * theta + DELTA * TH2       # BC2
    if theta <= TH1:
        return theta + DTAU                            # C2D2
    if theta <= TH2:
        return (1 - DELTA) * theta + DELTA * TH2       # D2E (printed 1 + delta)
    return theta                                       # EF


def inside_points():
    """Sample points strictly inside each of the five segments of Eqs. (9)-(10)."""
    edges = (-100.0,) + BREAKPOINTS + (100.0,)
    return [lo + f * (hi - lo) for lo, hi in zip(edges[:-1], edges[1:]) for f in (0.1, 0.37, 0.5, 0.9)]


@pytest.mark.parametrize("theta", inside_points())
def test_motor_loads_match_eqs_9_10_segment_by_segment(theta):
    m1, m2 = motor_loads(theta, TH1, TH2, DTAU)
    assert m1 == pytest.approx(eq9_motor1(theta), rel=1e-14, abs=1e-14)
    assert m2 == pytest.approx(eq10_motor2(theta), rel=1e-14, abs=1e-14)


def test_motor_loads_follow_the_corrected_d2e_where_the_printed_one_breaks_the_curve():
    """Eq. (10)'s D2E as printed, (1 + delta) theta + delta theta_2, meets neither C2D2 at theta_1
    nor EF at theta_2; motor 2's load from motor_loads meets both and follows the corrected line."""
    printed = lambda th: (1 + DELTA) * th + DELTA * TH2
    at_th1 = motor_loads(TH1, TH1, TH2, DTAU)[1]
    at_th2 = motor_loads(TH2, TH1, TH2, DTAU)[1]
    assert at_th1 == pytest.approx(TH1 + DTAU) and at_th2 == pytest.approx(TH2)   # C2D2 and EF
    assert abs(printed(TH1) - at_th1) > 0.1 * DTAU and abs(printed(TH2) - at_th2) > 0.1 * DTAU
    for f in (0.25, 0.5, 0.75):
        theta = TH1 + f * (TH2 - TH1)
        assert motor_loads(theta, TH1, TH2, DTAU)[1] == pytest.approx((1 - DELTA) * theta + DELTA * TH2)


@pytest.mark.parametrize("point", BREAKPOINTS)
def test_motor_loads_continuous_at_every_breakpoint(point):
    eps = 1e-9
    left = motor_loads(point - eps, TH1, TH2, DTAU)
    at = motor_loads(point, TH1, TH2, DTAU)
    right = motor_loads(point + eps, TH1, TH2, DTAU)
    for k in range(2):
        assert left[k] == pytest.approx(at[k], abs=1e-8)
        assert right[k] == pytest.approx(at[k], abs=1e-8)
    # and the segment formulas of both sides agree there (Fig. 10: points B, C, D, E)
    assert eq9_motor1(point - eps) == pytest.approx(eq9_motor1(point + eps), abs=1e-8)
    assert eq10_motor2(point - eps) == pytest.approx(eq10_motor2(point + eps), abs=1e-8)


def test_motor_loads_breakpoint_values():
    # Fig. 10: full countertorque dtau at |theta| <= theta_1, none at |theta| >= theta_2
    assert motor_loads(TH1, TH1, TH2, DTAU) == pytest.approx((TH1 - DTAU, TH1 + DTAU))
    assert motor_loads(-TH1, TH1, TH2, DTAU) == pytest.approx((-TH1 - DTAU, -TH1 + DTAU))
    assert motor_loads(TH2, TH1, TH2, DTAU) == pytest.approx((TH2, TH2))
    assert motor_loads(-TH2, TH1, TH2, DTAU) == pytest.approx((-TH2, -TH2))
    assert motor_loads(0.0, TH1, TH2, DTAU) == (-DTAU, DTAU)


def test_motor_loads_preserve_total_and_are_antisymmetric():
    for theta in np.linspace(-100.0, 100.0, 4001):
        m1, m2 = motor_loads(theta, TH1, TH2, DTAU)
        # the countertorque only moves torque between the drives: the total is 2 theta
        assert m1 + m2 == pytest.approx(2 * theta, abs=1e-12)
        # motor 2 = -motor 1 mirrored (Fig. 10 is point-symmetric)
        assert m2 == pytest.approx(-motor_loads(-theta, TH1, TH2, DTAU)[0], abs=1e-12)
        # the two drives are never loaded further apart than 2 dtau, and never crossed over
        assert 0.0 <= m2 - m1 <= 2 * DTAU + 1e-12


def test_countertorque_share_is_monotone_in_load():
    loads = np.linspace(0.0, 20.0, 201)
    shares = [countertorque_share(x, TH1, TH2, DTAU) for x in loads]
    assert all(a >= b for a, b in zip(shares, shares[1:]))
    assert shares[0] == DTAU and shares[-1] == 0.0


# ------------------------------------------------------------------ the Backlash controller
def test_mode1_constant_countertorque():
    # Fig. 9a: 2 dT = 0.05 T_max; motor 1 gets T/2 - dT, motor 2 T/2 + dT whatever the load
    bl = Backlash(mode=1)
    t_max = defaults("Backlash")["T_max"]
    d_t = 0.05 * t_max / 2
    for torque in (0.0, 0.3, -1.0, 2 * t_max, -2 * t_max):
        for _ in range(3):
            t1, t2 = bl.output(torque)
            assert t1 == pytest.approx(torque / 2 - d_t, rel=1e-15, abs=1e-15)
            assert t2 == pytest.approx(torque / 2 + d_t, rel=1e-15, abs=1e-15)
            assert t1 + t2 == pytest.approx(torque, abs=1e-15)
            bl.advance(torque)


def test_countertorque_ratio_scales_the_countertorque():
    t_max = defaults("Backlash")["T_max"]
    t1, t2 = Backlash(mode=1, countertorque_ratio=0.15).output(0.0)   # "up to 0.15 T_max"
    assert t2 - t1 == pytest.approx(0.15 * t_max, rel=1e-15)


def test_mode2_follows_eq7_sample_by_sample():
    bl = Backlash(mode=2)
    t_max = bl.p["T_max"]
    a, b = math.exp(-0.005), -math.expm1(-0.005)   # Eq. (6): exact ZOH of 1/(s + 1) at 5 ms
    rng = np.random.default_rng(7)
    torques = (0.3 + rng.uniform(-0.3, 0.3, 1000)) * t_max   # each drive 15 +- 15 % of T_max
    printed = exact = 0.0
    in_ramp = 0
    for torque in torques:
        in_ramp += bl.p["theta_1"] < exact < bl.p["theta_2"]
        # this sample's output uses the filtered load of the samples before (Eq. 7 is causal)
        assert bl.load_filtered == pytest.approx(exact, rel=1e-12, abs=1e-13)
        # Eq. (7) with its printed coefficients, whose DC gain b/(1-a) is 1 + 4e-6
        assert bl.load_filtered == pytest.approx(printed, rel=1e-5, abs=1e-6)
        share = countertorque_share(exact, bl.p["theta_1"], bl.p["theta_2"], 50.0 * bl.p["countertorque_ratio"])
        t1, t2 = bl.output(torque)
        assert t2 - t1 == pytest.approx(2 * share * t_max / 100.0, rel=1e-12, abs=1e-15)
        assert t1 + t2 == pytest.approx(torque, abs=1e-14)
        bl.advance(torque)
        u = 50.0 * torque / t_max                       # each drive's share, percent of T_max
        printed = 0.9950125 * printed + 0.00498752 * u  # Eq. (7)
        exact = a * exact + b * u
    # the filtered load went through the ramp of Fig. 10 (B-C, D-E) and beyond it
    assert in_ramp > 50 and exact > bl.p["theta_2"]


def test_mode2_removes_countertorque_at_large_load_after_the_filter_settles():
    bl = Backlash(mode=2)
    t_max = bl.p["T_max"]
    torque = 0.5 * t_max                     # each drive 25 % of T_max, beyond theta_2 = 10 %
    t1, t2 = bl.output(torque)
    assert t2 - t1 == pytest.approx(0.05 * t_max)   # a sudden load: the filter still says "small"
    for _ in range(int(10.0 / 0.005)):       # 10 s: ten time constants of Eq. (5)
        bl.advance(torque)
    assert bl.load_filtered == pytest.approx(25.0, rel=1e-4)
    assert bl.output(torque) == (torque / 2, torque / 2)
    assert bl.output(-torque) == (-torque / 2, -torque / 2)
    # settled at a load, the split is Fig. 10's curve: motor loads of Eqs. (9)-(10)
    for share in (3.0, 7.5, 12.0):
        bl = Backlash(mode=2)
        torque = share / 50.0 * t_max
        for _ in range(int(20.0 / 0.005)):
            bl.advance(torque)
        t1, t2 = bl.output(torque)
        m1, m2 = motor_loads(share, bl.p["theta_1"], bl.p["theta_2"], 2.5)
        assert 100.0 * t1 / t_max == pytest.approx(m1, rel=1e-6)
        assert 100.0 * t2 / t_max == pytest.approx(m2, rel=1e-6)


def test_mode1_ignores_the_filter():
    bl = Backlash(mode=1)
    for _ in range(2000):
        bl.advance(bl.p["T_max"])
    t1, t2 = bl.output(0.0)
    assert t2 - t1 == pytest.approx(0.05 * bl.p["T_max"])


def test_output_does_not_change_state():
    bl = Backlash(mode=2)
    bl.advance(1.0)
    before = bl.load_filtered
    first = bl.output(0.7)
    assert bl.output(0.7) == first
    assert bl.load_filtered == before
    bl.reset()
    assert bl.load_filtered == 0.0


@pytest.mark.parametrize("mode", [0, 3, -1])
def test_bad_mode_raises_naming_the_value(mode):
    with pytest.raises(ValueError, match=rf"mode {mode} is not allowed; allowed: 1 \(constant\), 2"):
        Backlash(mode=mode)


@pytest.mark.parametrize("mode", [1.5, 2.9])
def test_fractional_mode_raises(mode):
    with pytest.raises(ValueError, match=rf"mode {mode} is not allowed"):
        Backlash(mode=mode)


def test_bad_breakpoints_and_names_raise():
    with pytest.raises(ValueError, match=r"theta_2 = 5\.0 must exceed theta_1 = 5\.0"):
        Backlash(theta_1=5.0, theta_2=5.0)
    with pytest.raises(ValueError, match=r"unknown Backlash parameter\(s\) \['ratio'\]; allowed: mode, "):
        Backlash(ratio=0.1)

