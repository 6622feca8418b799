"""The numbers of docs/COUPLING.md that a user of a Jacobi-only master relies on."""

import numpy as np
import pytest

from antenna_testbed.components.design import linear
from antenna_testbed.components.cores.units import DEG
from interop_helpers import jacobi_stable
from antenna_testbed.orchestrator.studies import analysis, coupling, scenarios
from antenna_testbed.orchestrator.engine.master import DivergenceError, Master

IDEAL = {"Plant": {"encoder_resolution": 0.0}}


def test_the_fmus_under_jacobi_lose_stability_where_the_linear_jacobi_model_does(ssp):
    """The stability limit of the rate gain under Jacobi coupling, co-simulated (the oscillation
    grows or not: orchestrator.studies.coupling) against the independent linear model with one sample of
    delay per feedthrough FMU (components.design.linear): the two agree to half a per cent, in the rate
    loop alone and in the whole position loop."""
    for loop in ("rate", "position"):
        limit = linear.jacobi_stability_limit(IDEAL, loop=loop)
        assert not coupling._grows(ssp, 0.995 * limit, loop), loop
        assert coupling._grows(ssp, 1.005 * limit, loop), loop
    # the paper's gain is beyond it (the oscillation grows until the limiters hold it: a guard on the
    # antenna rate stops the run), the documented set well inside
    with Master(ssp, {**IDEAL, "RateLoop": {"k_rate": 1.2}}, algorithm="jacobi",
                guards={"Plant.antenna_rate": 1.0 * DEG}) as m, pytest.raises(DivergenceError):
        step = scenarios.get("small-step")
        m.run(step.stop_time, step.inputs())
    assert jacobi_stable()["RateLoop"]["k_rate"] < 0.5 * linear.jacobi_stability_limit(IDEAL)


def linear_step(ss, n, size):
    """Step response of a discrete model (A, B, C, D, dt) over n + 1 samples."""
    a, b, c, d, _ = ss
    x = np.zeros(a.shape[0])
    out = []
    for _ in range(n + 1):
        out.append(float((c @ x)[0] + d[0, 0] * size))
        x = a @ x + b[:, 0] * size
    return np.array(out)


def test_under_jacobi_the_rate_step_overshoots_as_the_linear_jacobi_model_predicts(ssp):
    """The co-simulated Jacobi rate loop against an independent model of it (components.design.linear: two
    samples of delay in the loop): the same overshoot, where the dependency-ordered master has none."""
    s = scenarios.Scenario("rate", "", 0.5, scenarios.RATE_INPUT, lambda t: np.full_like(t, 0.01 * DEG),
                           disconnect=(scenarios.RATE_OPEN,), step=0.01 * DEG)
    t, u = s.samples()
    params = {**IDEAL, **jacobi_stable()}
    out = {}
    for alg in ("gauss-seidel", "jacobi"):
        with Master(ssp, params, algorithm=alg, disconnect=s.disconnect) as m:
            out[alg] = m.run(0.5, {s.input: u})["Plant.antenna_rate"]
    predicted = linear_step(linear.jacobi_rate_loop_ss(params=params), len(t) - 1, s.step)
    assert analysis.overshoot(t, out["gauss-seidel"], s.step) == 0.0
    assert analysis.overshoot(t, out["jacobi"], s.step) == pytest.approx(analysis.overshoot(t, predicted, s.step),
                                                                        rel=0.02)
    assert analysis.overshoot(t, out["jacobi"], s.step) > 0.01
    # the response itself, sample by sample: the master's Jacobi start (one exchange in dependency
    # order at t = 0, as libcosim and Ecos make) has the first torque act over the first step, two
    # samples before it comes out of the model's delay line, which starts empty
    assert np.max(np.abs(out["jacobi"][:-2] - predicted[2:])) < 1e-3 * s.step


def test_under_jacobi_with_the_stable_set_the_small_step_still_settles(ssp):
    step = scenarios.get("small-step")
    t, u = step.samples()
    with Master(ssp, {**IDEAL, **jacobi_stable()}, algorithm="jacobi") as m:
        y = m.run(step.stop_time, {step.input: u})["Plant.antenna_position"]
    assert analysis.settling_time(t, y, step.step) < 2.5
