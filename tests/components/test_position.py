"""components.cores.position: the CPP (Section II.D, Eq. 4) and the PI position controller (Section II.C)."""

import math

import numpy as np
import pytest

from antenna_testbed.components.cores.parameters import SAMPLE_TIME, defaults
from antenna_testbed.components.cores.position import CommandPreprocessor, PositionController, cpp_gain
from antenna_testbed.components.cores.units import DEG

DT = SAMPLE_TIME
P = defaults("PositionController")
V_MAX, A_MAX = P["v_max"], P["a_max"]      # Table 2: 1.4 deg/s, 1.4 deg/s^2
WIDE = {"v_max": 100 * DEG, "a_max": 1000 * DEG}   # limits out of the way of the PI tests


def make_cpp():
    return CommandPreprocessor(V_MAX, A_MAX, P["e_o"], P["k_o"], P["k_v"], DT)


def run_cpp(cpp, commands):
    """Output r_f and output rate v of the CPP for each command sample."""
    r_f, v = [], []
    for r in commands:
        out = cpp.output(r)
        cpp.advance(r)
        assert (cpp.r_f, cpp.v) == out          # advance commits what output showed
        r_f.append(out[0])
        v.append(out[1])
    return np.array(r_f), np.array(v)


# ------------------------------------------------------------------ Eq. (4)
def test_cpp_gain_switches_at_e_o():
    # Eq. (4): k_cpp = k_o for |e| >= e_o, k_v for |e| < e_o; e_o = 0.01 deg, k_o = 1, k_v = 5
    e_o, k_o, k_v = 0.01 * DEG, 1.0, 5.0
    assert cpp_gain(e_o, e_o, k_o, k_v) == k_o
    assert cpp_gain(-e_o, e_o, k_o, k_v) == k_o
    assert cpp_gain(10 * DEG, e_o, k_o, k_v) == k_o
    assert cpp_gain(math.nextafter(e_o, 0.0), e_o, k_o, k_v) == k_v
    assert cpp_gain(-math.nextafter(e_o, 0.0), e_o, k_o, k_v) == k_v
    assert cpp_gain(0.0, e_o, k_o, k_v) == k_v
    assert (P["e_o"], P["k_o"], P["k_v"]) == (pytest.approx(e_o, rel=1e-15), k_o, k_v)


# ------------------------------------------------------------------ CPP passes commands within the limits
def smooth_sine(t):
    # A (1 - cos w t): rate A w = 0.7 deg/s, acceleration A w^2 = 0.7 deg/s^2, both half the limits,
    # and zero rate at t = 0 (the CPP starts at rest)
    w, amp = 1.0, 0.7 * DEG
    return amp * (1.0 - np.cos(w * t))


def smooth_ramp(t):
    # 0.5 deg/s^2 for 2 s, then a ramp at 1 deg/s: within 1.4 deg/s and 1.4 deg/s^2
    return np.where(t < 2.0, 0.25 * t ** 2, 1.0 + (t - 2.0)) * DEG


@pytest.mark.parametrize("command, offset", [(smooth_sine, 0.0), (smooth_ramp, 0.0), (smooth_sine, 3.0 * DEG)])
def test_cpp_passes_commands_within_the_limits_unaltered(command, offset):
    # Section II.D: the CPP "leaves the test-bed commands unaltered if they do not exceed
    # the rate and/or acceleration limits"
    t = np.arange(0.0, 30.0, DT)
    r = offset + command(t)
    rate = np.diff(r) / DT
    assert np.max(np.abs(rate)) < V_MAX and np.max(np.abs(np.diff(rate))) < A_MAX * DT
    cpp = make_cpp()
    cpp.reset(r[0])
    r_f, v = run_cpp(cpp, r)
    assert np.max(np.abs(r_f - r)) <= 1e-15
    np.testing.assert_allclose(v[1:], rate, rtol=0, atol=1e-12)


# ------------------------------------------------------------------ CPP shapes a 10-deg step
@pytest.fixture(scope="module")
def step_10deg():
    cpp = make_cpp()
    cpp.reset(0.0)
    target = 10.0 * DEG
    r_f, v = run_cpp(cpp, np.full(int(20.0 / DT), target))
    return target, r_f, v


def test_cpp_step_respects_rate_limit(step_10deg):
    target, r_f, v = step_10deg
    # Table 2: v_max = 1.4 deg/s; the CPP drives at the limit (Fig. 13b's slew)
    assert np.max(np.abs(v)) <= V_MAX
    assert np.max(np.abs(v)) == V_MAX
    assert np.max(np.abs(np.diff(np.r_[0.0, r_f]))) / DT <= V_MAX * (1 + 1e-12)


def test_cpp_step_respects_acceleration_limit(step_10deg):
    target, r_f, v = step_10deg
    dv = np.diff(np.r_[0.0, v])
    assert np.max(np.abs(dv)) <= A_MAX * DT * (1 + 1e-12)
    # it starts at the limit: v = k a_max dt for the first second (1.4 deg/s / 1.4 deg/s^2)
    k = np.arange(1, 200)
    np.testing.assert_allclose(v[:199], k * A_MAX * DT, rtol=1e-12)


def test_cpp_step_reaches_target_without_overshoot(step_10deg):
    target, r_f, v = step_10deg
    assert np.max(r_f) <= target + 1e-15
    assert np.all(np.diff(r_f) >= -1e-18)            # monotone: no reversal on the way
    assert abs(r_f[-1] - target) < 1e-12
    # no faster than the limits allow: trapezoid of 10/1.4 s at v_max plus 1 s of ramps
    reached = np.argmax(r_f > target - 1e-3 * DEG) * DT
    assert reached > 10.0 / 1.4 + 1.0 - 0.01


def test_cpp_step_is_symmetric(step_10deg):
    target, r_f, _ = step_10deg
    cpp = make_cpp()
    r_neg, _ = run_cpp(cpp, np.full(r_f.size, -target))
    np.testing.assert_array_equal(r_neg, -r_f)


def test_cpp_output_does_not_change_state():
    cpp = make_cpp()
    cpp.advance(1.0 * DEG)
    state = (cpp.r_prev, cpp.r_f, cpp.v)
    first = cpp.output(2.0 * DEG)
    assert cpp.output(2.0 * DEG) == first
    assert (cpp.r_prev, cpp.r_f, cpp.v) == state


# ------------------------------------------------------------------ PI: integral clamp
def test_integral_clamps_at_e_i_max():
    # Section II.C / Table 2: "The integral is saturated at ... 0.5 deg s"
    e = 0.01                                           # rad, held constant
    for sign in (1.0, -1.0):
        pc = PositionController(cpp_enabled=False, k_ff=0.0, **WIDE)
        pc.reset(sign * e)                             # the command has been there: no step in it
        for k in range(1, 20):
            pc.advance(sign * e, 0.0)
            assert pc.integral == pytest.approx(sign * k * e * DT, rel=1e-12)
        for _ in range(400):                           # 2 s: 0.02 rad s of error, 2.3 e_i_max
            pc.advance(sign * e, 0.0)
        assert pc.integral == sign * P["e_i_max"]      # exactly at the clamp
        u = pc.output(sign * e, 0.0)
        assert u == pytest.approx(sign * (8.0 * e + 8.0 * P["e_i_max"]), rel=1e-15)   # k_p e + k_i e_i_max
        assert abs(u) < WIDE["v_max"]                  # the PI output, not a limit


def test_with_anti_windup_the_integral_is_held_while_the_rate_limit_holds_the_output():
    # conditional integration (anti_windup = true): with Table 2's limits and a large error the
    # output sits at v_max and the integral does not wind up
    pc = PositionController(cpp_enabled=False, k_ff=0.0, anti_windup=True)
    pc.reset(10 * DEG)
    for _ in range(1000):
        pc.advance(10 * DEG, 0.0)
    assert pc.output(10 * DEG, 0.0) == V_MAX
    assert pc.integral == 0.0


def test_without_anti_windup_only_the_clamp_of_table_2_bounds_the_integral():
    # the paper's PI (Fig. 7, the default): the integral winds up to e_i_max under the same limit
    pc = PositionController(cpp_enabled=False, k_ff=0.0)
    pc.reset(10 * DEG)
    for _ in range(1000):
        pc.advance(10 * DEG, 0.0)
    assert pc.output(10 * DEG, 0.0) == V_MAX
    assert pc.integral == P["e_i_max"]


def test_integral_integrates_when_no_limiter_acts():
    # regression: a state where self.u + (demand - self.u) rounds away from demand; an exact
    # comparison u != demand then held the integral although neither limiter acted
    pc = PositionController(cpp_enabled=False, k_ff=0.0)
    pc.u = 9.261307833181409e-05                       # last rate command, rad/s
    pc.integral = -1.3563999999999998e-06              # rad s
    e = -2.3377022992599676e-06                        # rad
    demand = P["k_p"] * e + P["k_i"] * pc.integral
    assert abs(demand) < V_MAX and abs(demand - pc.u) < A_MAX * DT    # no limiter acts
    assert pc.output(0.0, -e) == pytest.approx(demand, rel=1e-15)
    pc.advance(0.0, -e)
    assert pc.integral == pytest.approx(-1.3563999999999998e-06 + e * DT, rel=1e-12)


# ------------------------------------------------------------------ PI: rate and acceleration limits
def test_rate_and_acceleration_limits_shape_the_output():
    # Section II.B: rate limit 1.4 deg/s, acceleration limit 1.4 deg/s^2 on the rate command
    pc = PositionController(cpp_enabled=False)
    pc.reset(10 * DEG)                                 # a constant 10-deg error, no command step
    u = []
    for _ in range(400):
        u.append(pc.output(10 * DEG, 0.0))
        pc.advance(10 * DEG, 0.0)
    u = np.array(u)
    assert u[0] == pytest.approx(A_MAX * DT, rel=1e-15)          # the first sample: a_max dt
    assert np.max(np.abs(np.diff(np.r_[0.0, u]))) <= A_MAX * DT * (1 + 1e-12)
    expected = np.minimum(np.arange(1, 401) * A_MAX * DT, V_MAX)   # ramp for 1 s, then the limit
    np.testing.assert_allclose(u, expected, rtol=1e-12)
    assert np.max(u) == V_MAX
    # the error reverses: the output leaves v_max no faster than a_max
    u2 = []
    for _ in range(50):
        u2.append(pc.output(-10 * DEG, 0.0))
        pc.advance(-10 * DEG, 0.0)
    np.testing.assert_allclose(u2, V_MAX - np.arange(1, 51) * A_MAX * DT, rtol=1e-9)


# ------------------------------------------------------------------ feedforward
def test_feedforward_feeds_the_command_rate():
    # Section II.C: "It feeds the command rate directly to the drives" (k_ff = 1)
    t = np.arange(0.0, 4.0, DT)
    r = smooth_ramp(t)
    for k_ff in (1.0, 0.0):
        pc = PositionController(k_ff=k_ff)
        u = []
        for rk in r:
            y = pc.signals(rk, 0.0)[3]        # a perfect antenna: the encoder reads the CPP output
            u.append(pc.output(rk, y))
            pc.advance(rk, y)
        # at 4 s the command moves at 1 deg/s; the servo error is zero, so u is k_ff times the rate
        assert u[-1] == pytest.approx(k_ff * 1.0 * DEG, abs=1e-12)
        assert pc.integral == pytest.approx(0.0, abs=1e-15)


# ------------------------------------------------------------------ feedthrough semantics
def _state(pc):
    return (pc.r_prev, pc.integral, pc.ff, pc.u, pc.cpp.r_prev, pc.cpp.r_f, pc.cpp.v)


def test_output_does_not_change_state_and_advance_commits():
    pc = PositionController()
    pc.advance(0.02 * DEG, 0.0)
    state = _state(pc)
    a = pc.output(0.02 * DEG, 0.001 * DEG)
    b = pc.output(0.02 * DEG, 0.001 * DEG)
    assert a == b
    assert _state(pc) == state
    pc.advance(0.02 * DEG, 0.001 * DEG)
    assert _state(pc) != state
    assert pc.u == a                                   # what output showed is what was committed


def test_extra_output_calls_do_not_change_the_trajectory():
    # an FMI master may read outputs any number of times between steps
    t = np.arange(0.0, 3.0, DT)
    r = np.where(t > 0.1, 0.02 * DEG, 0.0)
    y = 0.01 * DEG * np.sin(7.0 * t)
    plain, probed = PositionController(), PositionController()
    for rk, yk in zip(r, y):
        for _ in range(3):
            probed.output(rk, yk + 0.5 * DEG)          # other inputs too, as a master iterating would
            probed.output(rk, yk)
        assert probed.output(rk, yk) == plain.output(rk, yk)
        plain.advance(rk, yk)
        probed.advance(rk, yk)
        assert _state(probed) == _state(plain)


def test_unknown_parameter_raises():
    with pytest.raises(ValueError, match=r"unknown PositionController parameter\(s\) \['kp'\]; allowed: k_p, "):
        PositionController(kp=8.0)
