"""The numbers of docs/COUPLING.md that a user of a Jacobi-only master relies on."""

import numpy as np
import pytest

from components import linear
from components.units import DEG
from interop_helpers import H, jacobi_stable
from orchestrator import analysis, scenarios
from orchestrator.master import DivergenceError, Master

IDEAL = {"Plant": {"encoder_resolution": 0.0}}


def rate_error_grows(ssp, k_rate):
    """Rate loop alone under the Jacobi master: does the error grow from the first to the last second?"""
    s = scenarios.Scenario("rate", "", 4.0, scenarios.RATE_INPUT, lambda t: np.full_like(t, 0.01 * DEG),
                           disconnect=(scenarios.RATE_OPEN,))
    t, u = s.samples()
    params = {**IDEAL, "RateLoop": {"k_rate": k_rate}}
    try:
        with Master(ssp, params, algorithm="jacobi", disconnect=s.disconnect,
                    guards={"Plant.antenna_rate": 100.0}) as m:
            y = m.run(4.0, {s.input: u})["Plant.antenna_rate"]
    except DivergenceError:
        return True
    e = np.abs(y - np.median(y[-100:]))
    return np.max(e[-int(1.0 / H):]) > np.max(e[int(0.5 / H):int(1.5 / H)])


def test_the_jacobi_stability_limit_of_the_rate_gain_is_0_966(ssp):
    assert not rate_error_grows(ssp, 0.96)
    assert rate_error_grows(ssp, 0.97)
    assert linear.jacobi_stability_limit(IDEAL) == pytest.approx(0.966, abs=5e-4)
    # the paper's gain and the documented set on either side of it
    assert rate_error_grows(ssp, 1.2)
    assert jacobi_stable()["RateLoop"]["k_rate"] < 0.96


def test_under_jacobi_the_rate_step_overshoots_and_the_small_step_still_settles(ssp):
    s = scenarios.Scenario("rate", "", 0.5, scenarios.RATE_INPUT, lambda t: np.full_like(t, 0.01 * DEG),
                           disconnect=(scenarios.RATE_OPEN,), step=0.01 * DEG)
    t, u = s.samples()
    params = {**IDEAL, **jacobi_stable()}
    out = {}
    for alg in ("gauss-seidel", "jacobi"):
        with Master(ssp, params, algorithm=alg, disconnect=s.disconnect) as m:
            y = m.run(0.5, {s.input: u})["Plant.antenna_rate"]
        out[alg] = analysis.overshoot(t, y, s.step)
    assert out["gauss-seidel"] == 0.0 and out["jacobi"] == pytest.approx(0.018, abs=0.002)
    step = scenarios.get("small-step")
    t, u = step.samples()
    with Master(ssp, params, algorithm="jacobi") as m:
        y = m.run(step.stop_time, {step.input: u})["Plant.antenna_position"]
    assert analysis.settling_time(t, y, step.step) == pytest.approx(1.31, abs=0.02)
