"""The LQG section of testbed reproduce (orchestrator.studies.lqg_reproduce): its linear models of the loops under a
Jacobi master, held against components.design.linear's and against the FMUs under --master jacobi, and the choice of
the Jacobi-stable design."""

import math

import numpy as np
import pytest

from antenna_testbed.components.design import linear
from antenna_testbed.components.design import lqg_design as D
from antenna_testbed.components.cores.parameters import JACOBI_STABLE, JACOBI_STABLE_LQG, by_component
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.studies import analysis, frequency, lqg_reproduce as L, scenarios
from antenna_testbed.orchestrator.engine.errors import DivergenceError
from antenna_testbed.orchestrator.engine.master import Master
from antenna_testbed.orchestrator.engine.system import derive_ssp, read_ssp

F = [1.0, 5.0, 20.0, 60.0]


@pytest.mark.parametrize("k_rate", [1.2, 0.3])
def test_the_jacobi_models_of_the_proportional_loop_are_components_linears(k_rate):
    ctrl = D.proportional_ss({"k_rate": k_rate})
    ours, theirs = L.jacobi_rate_loop(ctrl), linear.jacobi_rate_loop_ss(k_rate)
    assert L.radius(ours) == pytest.approx(linear.jacobi_rate_loop_radius(k_rate), rel=1e-12)
    assert np.allclose(linear.freq_response(ours, F), linear.freq_response(theirs, F), rtol=1e-10, atol=0)
    ours = L.jacobi_position_loop(ctrl)
    assert L.radius(ours) == pytest.approx(linear.jacobi_position_loop_radius(k_rate), rel=1e-12)
    assert np.allclose(linear.freq_response(ours, F), linear.freq_response(linear.jacobi_position_loop_ss(k_rate), F),
                       rtol=1e-10, atol=0)


def test_the_delayed_rate_loop_is_the_sampled_loop_with_samples_of_delay():
    ctrl = D.controller("lqg")
    assert np.allclose(linear.freq_response(L.delayed_rate_loop(ctrl, 0), F),
                       linear.freq_response(D.siso(D.rate_loop(ctrl)), F), rtol=1e-12)
    p = D.proportional_ss()
    for d in (1, 2):       # the proportional controller has no state: a pure delay is what Jacobi does to it
        assert L.radius(L.delayed_rate_loop(p, d)) == pytest.approx(linear.jacobi_rate_loop_radius(1.2, delays=d),
                                                                    rel=1e-12)
    # one sample more is a phase of 360 f dt at f: the LQG's phase margin is smaller than that, the proportional's not
    for kind, tolerates in (("lqg", False), ("proportional", True)):
        m = D.margins(D.controller(kind), "rate")
        assert (m["phase_margin_deg"] > 360 * m["phase_margin_hz"] * 0.005) == tolerates
        assert (L.radius(L.delayed_rate_loop(D.controller(kind), 1)) < 1.0) == tolerates


def test_the_jacobi_stable_design_wind_is_where_the_jacobi_rate_loop_decays_fastest():
    chosen = JACOBI_STABLE_LQG["LQGDesign.design_wind_speed"]
    grid = np.round(np.arange(0.5, 3.01, 0.1), 1)
    radii = {float(v): L.radius(L.jacobi_rate_loop(D.controller_ss(D.design({"LQGDesign": {"design_wind_speed": v}}))))
             for v in grid}
    assert min(radii, key=radii.get) == chosen
    assert radii[chosen] == pytest.approx(0.82, abs=0.005)                         # components.cores.parameters says so
    assert L.radius(L.jacobi_rate_loop(D.controller("lqg"))) == pytest.approx(1.33, abs=0.005)
    assert L.radius(L.jacobi_position_loop(D.controller_ss(D.design(by_component(JACOBI_STABLE_LQG))))) < 1.0


@pytest.fixture(scope="module")
def jacobi_package(lqg_ssp, tmp_path_factory):
    return derive_ssp(lqg_ssp, tmp_path_factory.mktemp("lqgj") / "lqg-jacobi.ssp",
                      designs={"LQGRateLoop": by_component(JACOBI_STABLE_LQG)})


def test_the_fmus_under_jacobi_follow_the_jacobi_model_of_the_lqg_loop(jacobi_package):
    """The rate loop of the Jacobi-stable LQG package under the orchestrator's Jacobi master: the gains of the
    linear Jacobi model (each feedthrough FMU read from its held inputs and its advanced state)."""
    ctrl = D.controller_ss(D.design(by_component(JACOBI_STABLE_LQG)))
    freqs = np.array([2.0, 10.0, 30.0])
    params = L._merge(L.IDEAL, L.CALM, {"PositionController": {"anti_windup": True}})
    with Master(jacobi_package, params, algorithm="jacobi",
                disconnect=(scenarios.rate_cut(read_ssp(jacobi_package).components),)) as m:
        gains = frequency.sine_response(m, "rate", freqs, L.RATE_AMPLITUDE, 0.5, 10, 1.0)
    model = linear.freq_response(L.jacobi_rate_loop(ctrl), freqs)
    assert np.allclose(np.abs(gains), np.abs(model), rtol=2e-3)
    assert np.allclose(np.angle(gains / model), 0.0, atol=math.radians(0.2))
    assert analysis.bandwidth_hz(freqs, gains, reference=1.0) < 0.5 * 70.0        # Jacobi halves it, at least


def test_the_lqg_as_built_diverges_under_jacobi_and_the_jacobi_stable_one_settles(lqg_ssp, jacobi_package):
    step = scenarios.get("small-step")
    params = L._merge(L.IDEAL, L.CALM, {"PositionController": {"anti_windup": True}})
    with Master(lqg_ssp, params, algorithm="jacobi", guards={"Plant.antenna_rate": 10 * DEG}) as m:
        with pytest.raises(DivergenceError) as err:
            m.run(step.stop_time, step.inputs())
    assert err.value.time < 0.5
    with Master(jacobi_package, params, algorithm="jacobi") as m:
        res = m.run(step.stop_time, step.inputs())
    y = res["Plant.antenna_position"] / DEG
    assert analysis.settling_time(res.time, y, step.step / DEG, 0.02) < 2.0
    # the proportional loop needs its Jacobi-stable set there; the LQG keeps the paper's LQR gain
    assert by_component(JACOBI_STABLE)["RateLoop"]["k_rate"] < 1.2
    assert D.design(by_component(JACOBI_STABLE_LQG))["reduced_model"]["lqr_gain"] == \
        D.design()["reduced_model"]["lqr_gain"]
