"""The masters on the four FMUs against the plain-Python loop, and the coupling's consequences."""

import numpy as np
import pytest

from antenna_testbed.components.cores.loop import ClosedLoop
from antenna_testbed.components.cores.parameters import JACOBI_STABLE, by_component, defaults
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.components.cores.wiring import TESTBED
from antenna_testbed.orchestrator.studies import scenarios
from antenna_testbed.orchestrator.engine.master import DivergenceError, Master, MasterError, causal_order


def run(ssp, name, params=None, algorithm="gauss-seidel", stop=None, guards=None):
    s = scenarios.get(name)
    stop = s.stop_time if stop is None else stop
    t, u = s.samples(stop)
    with Master(ssp, params, algorithm=algorithm, guards=guards) as m:
        return m.run(stop, {s.input: u}), u


def reference(name, params=None, stop=None):
    s = scenarios.get(name)
    t, u = s.samples(s.stop_time if stop is None else stop)
    loop = ClosedLoop(params)
    return [loop.step(v / DEG) for v in u]


@pytest.mark.parametrize("name,stop", [("small-step", 3.0), ("large-step", 20.0)])
def test_gauss_seidel_on_the_fmus_equals_the_plain_python_loop(ssp, name, stop):
    res, _ = run(ssp, name, stop=stop)
    ref = reference(name, stop=stop)
    for col in ("antenna_position", "encoder_position", "antenna_rate"):
        got = res[f"Plant.{col}"] / DEG
        want = np.array([o[col] for o in ref]) / DEG
        assert np.max(np.abs(got - want)) <= 1e-12
    want_rate_cmd = np.array([o["rate_command"] for o in ref])
    assert np.array_equal(res["PositionController.rate_command"], want_rate_cmd)


def test_the_masters_order_from_the_fmus_dependencies_is_the_wirings_causal_order(ssp):
    """The master orders the connections from the FMUs' declared dependencies alone; the
    components it reads them from come in the order components.cores.wiring declares."""
    with Master(ssp) as m:
        sources = [a for a, *_ in m.order]
    assert list(dict.fromkeys(sources)) == list(TESTBED.order)
    assert sorted(tuple(c[:4]) for c in m.order) == sorted(TESTBED.links)


def test_causal_order_follows_the_declared_dependencies():
    conns = [("B", "y", "C", "u"), ("A", "y", "B", "u"), ("C", "y", "A", "u")]
    deps = {"A": {"y": []}, "B": {"y": ["u"]}, "C": {"y": ["u"]}}
    assert [c[0] for c in causal_order(conns, deps)] == ["A", "B", "C"]
    deps["A"]["y"] = ["u"]  # now every output feeds through: an algebraic loop
    with pytest.raises(MasterError, match="algebraic loop"):
        causal_order(conns, deps)


def test_jacobi_with_the_paper_gains_stops_with_a_reason(ssp):
    v_max = defaults("PositionController")["v_max"]
    with pytest.raises(DivergenceError, match=r"jacobi run diverged: \|Plant.antenna_rate\|"):
        run(ssp, "small-step", algorithm="jacobi", guards={"Plant.antenna_rate": 10 * v_max})


def test_jacobi_with_the_jacobi_stable_set_completes_and_settles(ssp):
    params = by_component(JACOBI_STABLE)
    v_max = defaults("PositionController")["v_max"]
    res, _ = run(ssp, "small-step", params, algorithm="jacobi", guards={"Plant.antenna_rate": 10 * v_max})
    y = res["Plant.antenna_position"] / DEG
    assert abs(y[-1] - 0.02) < 0.0025


def test_jacobi_large_step_needs_the_conditional_integration_of_the_stable_set(ssp):
    """With the Jacobi-stable rate gain alone the slower rate loop lags the slew, the paper's PI
    winds up and the large step ends in a limit cycle; with the set's anti_windup it settles."""
    params = by_component(JACOBI_STABLE)
    res, _ = run(ssp, "large-step", params, algorithm="jacobi")
    tail = res["Plant.antenna_position"][res.time > 15.0] / DEG
    assert np.ptp(tail) < 0.001 and abs(tail[-1] - 10.0) < 0.001
    windup = {**params, "PositionController": {**params["PositionController"], "anti_windup": False}}
    res, _ = run(ssp, "large-step", windup, algorithm="jacobi")
    tail = res["Plant.antenna_position"][res.time > 15.0] / DEG
    assert np.ptp(tail) > 1.0


def test_countertorque_keeps_the_backlash_closed_at_rest(ssp):
    res, _ = run(ssp, "small-step", {"Plant": {"encoder_resolution": 0.0}, "Backlash": {"mode": 1}}, stop=3.0)
    m1, m2 = res["Plant.mesh_torque_1"], res["Plant.mesh_torque_2"]
    late = res.time > 2.0
    # both pinions loaded, in opposite directions, all the time after the first contact
    assert np.all(m1[late] < 0) and np.all(m2[late] > 0)
    dT = 0.5 * 0.05 * defaults("Backlash")["T_max"] * defaults("Plant")["N_g"]
    assert np.median(m2[late]) == pytest.approx(dT, rel=0.05)


def test_without_countertorque_a_reversal_shows_the_gap(ssp):
    backlash = defaults("Plant")["backlash"]
    s = scenarios.sine(0.5, 0.05 * DEG, 4.0)
    t, u = s.samples()
    params = {"Plant": {"encoder_resolution": 0.0}, "Backlash": {"countertorque_ratio": 0.0}}
    with Master(ssp, params) as m:
        res = m.run(4.0, {s.input: u})
    gap = res["Plant.motor_position_1"] - res["Plant.antenna_position"]
    late = res.time > 1.0
    # the pinion crosses the whole dead zone at each reversal
    assert np.ptp(gap[late]) == pytest.approx(backlash, rel=0.15)
    with Master(ssp, {"Plant": {"encoder_resolution": 0.0}}) as m:
        closed = m.run(4.0, {s.input: u})
    gap_closed = closed["Plant.motor_position_1"] - closed["Plant.antenna_position"]
    assert np.ptp(gap_closed[late]) < 0.05 * backlash


def test_an_unknown_parameter_is_refused_before_running(ssp):
    with pytest.raises(MasterError, match="Plant has no parameter 'k_pp'"):
        Master(ssp, {"Plant": {"k_pp": 1.0}})


@pytest.mark.parametrize("h", [0.001, 0.0025])
@pytest.mark.parametrize("case", ["small-step", "large-step", "backlash-reversals"])
def test_any_communication_step_gives_the_5ms_values_at_the_5ms_points(ssp, h, case):
    """The controllers keep their own 5 ms clock and the plant integrates any step exactly from its
    last 5 ms base: the dependency-ordered master at 1 ms (or 2.5 ms) reproduces the 5 ms run at
    every 5 ms point, here to the bit. The reversals open and close the meshes (no countertorque)."""
    params, stop = {}, None
    if case == "backlash-reversals":
        s = scenarios.sine(2.0, 0.05 * DEG, 2.0)
        params = {"Backlash": {"countertorque_ratio": 0.0}}
    else:
        s = scenarios.get(case)
        stop = 4.0 if case == "large-step" else s.stop_time
    stop = s.stop_time if stop is None else stop
    runs = {}
    for step in (0.005, h):
        with Master(ssp, params, step_size=step) as m:
            _, u = s.samples(stop, h=step)
            runs[step] = m.run(stop, {s.input: u})
    coarse, fine = runs[0.005], runs[h]
    every = int(round(0.005 / h))
    assert len(fine.time) == (len(coarse.time) - 1) * every + 1
    assert np.allclose(fine.time[::every], coarse.time, rtol=0, atol=1e-12)
    for col in coarse.columns:
        worst = np.max(np.abs(fine[col][::every] - coarse[col]))
        scale = 1.0 / DEG if coarse.meta[col]["unit"].startswith("rad") else 1.0
        assert worst * scale <= 1e-12, f"{col}: {worst * scale:.3g}"
    if case == "backlash-reversals":
        modes = np.sign(np.round((coarse["Plant.motor_position_1"] - coarse["Plant.antenna_position"]) /
                                 (0.5 * defaults("Plant")["backlash"]), 6)).astype(int)
        assert len(set(modes)) >= 2                           # the mesh did open


def test_a_step_size_out_of_range_is_refused(ssp):
    for bad in (0.0, -0.001, float("nan"), 2.0, "1ms"):
        with pytest.raises(MasterError, match="communication step .* is not allowed; allowed: 1e-6 to 1 s"):
            Master(ssp, step_size=bad)


@pytest.mark.parametrize("h", [0.003, 0.0013, 0.01, 0.0075])
def test_a_step_that_does_not_divide_the_sample_period_is_refused_saying_why(ssp, h):
    """A 3 ms step diverges with the paper's gains (the controllers see inputs up to a step old);
    10 ms holds them for two samples. The master takes 5 ms divided by a whole number only."""
    with pytest.raises(MasterError, match=f"communication step {h!r} s does not divide the controllers' 5 ms "
                                          "sample period.* a 3 ms step diverges"):
        Master(ssp, step_size=h)


@pytest.mark.parametrize("h", [0.005, 0.0025, 0.00125, 0.001, 0.0005, 1e-5])
def test_every_divisor_of_the_sample_period_is_taken(ssp, h):
    with Master(ssp, step_size=h) as m:
        assert m.system.step_size == h


def run_scenario(ssp, name, params=None):
    s = scenarios.get(name)
    merged = {c: dict(v) for c, v in s.params.items()}
    for c, v in (params or {}).items():
        merged.setdefault(c, {}).update(v)
    with Master(ssp, merged, guards={"Plant.antenna_rate": 30 * DEG}) as m:
        return m.run(s.stop_time, s.inputs())


def test_without_the_cpp_the_large_step_limit_cycles_and_with_it_settles(ssp):
    """Section II.D: without the preprocessor the limits make the loop limit-cycle; the paper's PI
    (clamp only, anti_windup false) with it settles within one encoder count, without overshoot."""
    count = defaults("Plant")["encoder_resolution"] / DEG
    late = slice(-int(8.0 / 0.005), None)
    off = run_scenario(ssp, "large-step-no-cpp")["Plant.antenna_position"] / DEG
    on = run_scenario(ssp, "large-step")["Plant.antenna_position"] / DEG
    assert np.ptp(off[late]) > 1.0                                  # a limit cycle of about 2 deg
    assert np.ptp(on[late]) <= count
    assert on.max() - 10.0 <= count


def test_a_disturbance_past_theta_2_takes_away_the_load_dependent_countertorque(ssp):
    """disturbance-step loads each drive past theta_2: the load-dependent countertorque (mode 2) falls
    to zero, both pinions then share the load; the constant one (mode 1) keeps them apart."""
    p = defaults("Backlash")
    ends = {}
    for mode in (1, 2):
        r = run_scenario(ssp, "disturbance-step", {"Backlash": {"mode": mode}})
        load = 50.0 * r["RateLoop.torque_command"][-1] / p["T_max"]
        ends[mode] = (abs(load), r["Backlash.countertorque"][-1], r["Plant.mesh_torque_1"][-1],
                      r["Plant.mesh_torque_2"][-1])
    assert ends[1][0] > p["theta_2"] and ends[2][0] > p["theta_2"]
    assert ends[1][1] == pytest.approx(0.5 * p["countertorque_ratio"] * p["T_max"], rel=1e-12)
    assert ends[2][1] == 0.0
    assert ends[2][2] == pytest.approx(ends[2][3], rel=1e-6)         # the two meshes share the load
    assert abs(ends[1][2] - ends[1][3]) > 20.0                         # 2 N_g dT apart


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_signal_whose_exception_is_swallowed_is_still_acted_on():
    """A signal that lands in a garbage-collector callback (Dask registers some) raises there, and
    the gc only prints the exception: the note stays, and the next check acts on it."""
    import gc
    import signal

    from antenna_testbed.orchestrator.engine import interrupts
    from antenna_testbed.orchestrator.engine.errors import Interrupted

    previous = {sig: signal.getsignal(sig) for sig in interrupts.SIGNALS}
    interrupts.install()
    try:
        def callback(phase, info):
            if phase == "start":
                signal.raise_signal(signal.SIGTERM)     # its handler runs here and raises: swallowed
        gc.callbacks.append(callback)
        try:
            gc.collect()
        finally:
            gc.callbacks.remove(callback)
        assert interrupts.noted == [signal.SIGTERM]
        with pytest.raises(Interrupted, match="SIGTERM"):
            interrupts.check()
        assert interrupts.noted == []
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
