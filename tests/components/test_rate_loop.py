"""components.cores.rate_loop: the proportional digital rate controller (Section II.A.3, Fig. 4)."""

import pytest

from antenna_testbed.components.cores.parameters import defaults
from antenna_testbed.components.cores.rate_loop import RateLoop


def test_the_measured_rate_goes_through_k_rp_and_the_command_through_k_rc():
    # Section II.A: k_rp is the rate-feedback gain, on the measured rate; the command enters through
    # k_rc = k_rp + d_drive / k_rate: T_c = k_rate (k_rc w_c - k_rp w_fb)
    p = defaults("RateLoop")
    k_rc = p["k_rp"] + p["d_drive"] / 1.2
    rl = RateLoop()
    for w_c, w_fb in ((0.01, 0.0), (0.0, 0.01), (-0.02, 0.005), (0.3, 0.3)):
        assert rl.output(w_c, w_fb) == pytest.approx(1.2 * (k_rc * w_c - p["k_rp"] * w_fb), rel=1e-14, abs=1e-18)
    assert rl.output(0.0, 1.0) == pytest.approx(-1.2 * p["k_rp"], rel=1e-15)


def test_in_steady_state_the_command_gain_holds_the_drives_damping():
    # at a steady rate w the drive's viscous torque is d_drive w (motor side); the loop's torque equals
    # it with no rate error: the static gain is 1
    p = defaults("RateLoop")
    w = 1.4 * 3.141592653589793 / 180
    assert RateLoop().output(w, w) == pytest.approx(p["d_drive"] * w, rel=1e-12)
    assert p["d_drive"] == pytest.approx(2 * defaults("Plant")["d_m"] * defaults("Plant")["N_g"], rel=1e-15)


def test_gain_follows_parameters():
    rl = RateLoop(k_rate=0.3, k_rp=2.0, d_drive=0.0)
    assert rl.output(0.5, 0.25) == pytest.approx(0.3 * 2.0 * 0.25, rel=1e-15)
    assert RateLoop(k_rate=0.0, d_drive=0.0).output(1.0, 0.0) == 0.0


def test_is_linear_and_odd():
    rl = RateLoop()
    a = rl.output(0.01, 0.002)
    assert rl.output(0.02, 0.004) == pytest.approx(2 * a, rel=1e-15)
    assert rl.output(-0.01, -0.002) == pytest.approx(-a, rel=1e-15)


def test_has_no_state():
    # direct feedthrough, no memory: advance changes nothing, the output depends on this sample only
    rl = RateLoop()
    first = rl.output(0.01, 0.0)
    for _ in range(10):
        rl.advance(1.0, -1.0)
    assert rl.output(0.01, 0.0) == first
    rl.reset()
    assert rl.output(0.01, 0.0) == first


def test_unknown_parameter_raises():
    with pytest.raises(ValueError, match=r"unknown RateLoop parameter\(s\) \['k_r'\]; allowed: k_rate, k_rp"):
        RateLoop(k_r=1.0)
