"""components.rate_loop: the proportional digital rate controller (Section II.A.3, Fig. 4)."""

import pytest

from components.parameters import defaults
from components.rate_loop import RateLoop


def test_gain_is_k_rate_times_k_rp():
    # Section II.A.3: proportional gain k_rate = 1.2 (Table 2) on the rate error, times the
    # rate-feedback gain k_rp: T_c = k_rate k_rp (w_c - w_fb)
    p = defaults("RateLoop")
    rl = RateLoop()
    for w_c, w_fb in ((0.01, 0.0), (0.0, 0.01), (-0.02, 0.005), (0.3, 0.3)):
        assert rl.output(w_c, w_fb) == pytest.approx(1.2 * p["k_rp"] * (w_c - w_fb), rel=1e-15, abs=0.0)
    assert rl.output(1.0, 0.0) == pytest.approx(1.2 * p["k_rp"], rel=1e-15)


def test_gain_follows_parameters():
    rl = RateLoop(k_rate=0.3, k_rp=2.0)
    assert rl.output(0.5, 0.25) == pytest.approx(0.3 * 2.0 * 0.25, rel=1e-15)
    assert RateLoop(k_rate=0.0).output(1.0, 0.0) == 0.0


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
