"""A run's figures, streamed a chunk at a time, are orchestrator.studies.analysis's on the whole record."""

import numpy as np
import pytest

from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.studies import analysis, figures, scenarios
from antenna_testbed.orchestrator.engine.master import Master


def record(ssp, name, params=None):
    s = scenarios.get(name)
    with Master(ssp, params or {}) as m:
        return m.run(s.stop_time, s.inputs()), s


def streamed(result, scenario, params, chunk):
    stream = figures.FigureStream(result.columns, scenario, params, scenario.stop_time)
    for i in range(0, len(result.time), chunk):
        stream.write(result.time[i:i + chunk], result.data[i:i + chunk],
                     {k: v[i:i + chunk] for k, v in result.inputs.items()})
    return stream.figures()


@pytest.mark.parametrize("name, params", [("small-step", {}), ("small-step", {"Plant": {"encoder_resolution": 0.0}}),
                                          ("large-step", {}), ("rate-offset-100", {})])
def test_streamed_figures_are_the_analysis_of_the_whole_record(ssp, name, params):
    result, s = record(ssp, name, params)
    whole = figures.run_figures(result, s, params)
    for chunk in (1, 7, 4096):
        assert streamed(result, s, params, chunk) == whole
    got = {label.split(" (")[0]: value for label, value, _ in whole}
    t, y, rate = result.time, result["Plant.antenna_position"] / DEG, result["Plant.antenna_rate"] / DEG
    assert got["peak antenna rate"] == analysis.peak_abs(rate)
    assert got["peak antenna acceleration"] == pytest.approx(
        analysis.peak_abs(analysis.derivative(t, rate, initial=0.0)), rel=1e-12)
    command = result["PositionController.rate_command"] / DEG        # the limited command: the limits are its
    assert got["peak rate command"] == analysis.peak_abs(command) <= 1.4 * (1 + 1e-9)
    assert got["peak acceleration of the rate command"] == pytest.approx(
        analysis.peak_abs(analysis.derivative(t, command, initial=0.0)), rel=1e-12)
    assert got["peak acceleration of the rate command"] <= 1.4 * (1 + 1e-9)
    labels = [label for label, _, _ in whole]                       # nothing but the command moves the antenna
    assert "peak antenna rate (limit 1.4 deg/s)" in labels and "peak antenna acceleration (limit 1.4 deg/s^2)" in labels
    if s.step:
        step = s.step / DEG
        assert got["settling time, 2 % band"] == analysis.settling_time(t, y, step, 0.02)
        if params.get("Plant", {}).get("encoder_resolution", 1) != 0.0:
            encoder = result["Plant.encoder_position"] / DEG
            assert got["settling time, 2 % band, encoder reading"] == analysis.settling_time(t, encoder, step, 0.02)
        else:                                                         # the reading is the true position
            assert "settling time, 2 % band, encoder reading" not in got
        assert got["overshoot"] == pytest.approx(1e3 * step * analysis.overshoot(t, y, step), abs=1e-12)
        assert got["final error"] == pytest.approx(1e3 * (y[-1] - step), rel=1e-12)
        if params.get("Plant", {}).get("encoder_resolution", 1) != 0.0:
            count = got["within one encoder count"]
            assert count == analysis.settling_time(t, y, step, 0.0025, relative=False)
            assert 0.5 < count < 1.5 if name == "small-step" else count > 8.0
    else:
        err = 1e3 * (result.inputs["position_command"] / DEG - y)
        assert got["largest error |command - position|"] == pytest.approx(np.max(np.abs(err)), rel=1e-12)
        assert got["steady-state error, last 2 s"] == pytest.approx(
            analysis.steady_state_error(t, err, 2.0).max_abs, rel=1e-12)


def test_a_small_step_with_the_encoder_never_settles_into_the_2_percent_band(ssp):
    """The 20 mdeg step's 2 % band (±0.4 mdeg) is narrower than one 2.5 mdeg encoder count: the true
    position never settles in it, and the line says why; the encoder reading, a whole count at 20 mdeg,
    settles, on a line of its own."""
    import pickle

    result, s = record(ssp, "small-step")
    whole = figures.run_figures(result, s)
    got = dict((label, value) for label, value, _ in whole)
    assert got["settling time, 2 % band"] == float("inf")
    assert pickle.loads(pickle.dumps(got["settling time, 2 % band"])).reason == got["settling time, 2 % band"].reason
    lines = figures.text(whole)
    line = next(x for x in lines if "settling time, 2 % band " in x)
    assert "never: one encoder count, 2.5 mdeg, is wider than the whole 2 % band, ±0.4 mdeg" in line
    assert "true position" in line and "(does not stay inside it)" not in line
    encoder = result["Plant.encoder_position"] / DEG
    reading = got["settling time, 2 % band, encoder reading"]
    assert reading == analysis.settling_time(result.time, encoder, 0.02, 0.02) and 1.0 < reading < 3.0
    assert any(x.split()[-2:] == [f"{reading:.4g}", "s"] for x in lines if "encoder reading" in x)


def test_a_step_between_encoder_counts_never_settles_in_the_encoder_reading(ssp):
    """21 mdeg lies between the readings 20 and 22.5 mdeg, both outside its 2 % band (±0.42 mdeg): the
    encoder reading can never settle in it, and its line says so."""
    s = scenarios.step("step-21", 0.021, 3.0, "a 21 mdeg position step")
    with Master(ssp, {}) as m:
        result = m.run(s.stop_time, s.inputs())
    whole = figures.run_figures(result, s)
    assert streamed(result, s, {}, 7) == whole
    got = dict((label, value) for label, value, _ in whole)
    assert got["settling time, 2 % band, encoder reading"] == float("inf")
    line = next(x for x in figures.text(whole) if "encoder reading" in x)
    assert ("never: its count, 2.5 mdeg, is wider than the whole 2 % band, ±0.42 mdeg, and no reading falls "
            "inside it") in line


@pytest.mark.parametrize("package", ["testbed-lqg.ssp", "testbed.ssp"])
def test_a_hold_in_gusts_has_its_rms_peak_and_mean_servo_error_streamed(fmus_dir, package):
    """wind-gusts (the Wind FMU of testbed-lqg.ssp, or the Wind core driven on testbed.ssp): the RMS, peak and
    mean of command - true position from the window's start on, the same in any chunking, and those of the
    whole record (components of docs/LQG.md's study: orchestrator.studies.lqg_study.stats)."""
    from antenna_testbed.orchestrator.studies.lqg_study import stats
    from antenna_testbed.orchestrator.engine.system import read_ssp

    params = {"Wind": {"mean_speed": 20.0, "seed": 2}}
    s, values = scenarios.bind(scenarios.get("wind-gusts"), read_ssp(fmus_dir / package).components, params)
    stop = 20.0
    with Master(fmus_dir / package, values) as m:
        result = m.run(stop, s.inputs())
    s.stop_time = stop
    whole = figures.run_figures(result, s, values)
    for chunk in (1, 7, 4096):
        assert streamed(result, s, values, chunk) == whole
    got = {label: value for label, value, _ in whole}
    t, y = result.time, result["Plant.antenna_position"]
    inside = t >= scenarios.WIND_GUSTS_SKIP - 1e-9
    assert inside.sum() == round((stop - scenarios.WIND_GUSTS_SKIP) / 0.005) + 1
    rms, peak, mean = stats(-y[inside] / DEG * 1e3, 0)
    assert got["RMS servo error after 10 s"] == pytest.approx(rms, rel=1e-12)
    assert got["peak servo error after 10 s"] == peak
    assert got["mean servo error after 10 s"] == pytest.approx(mean, rel=1e-9, abs=1e-15)
    assert got["RMS servo error after 10 s"] > 0.1            # the gusts move the antenna (mdeg)
    assert "steady-state error, last 2 s" not in got          # a hold in gusts has no steady state
    # the gusts, not the command, accelerate the antenna: its peak stands alone, and the limits are those
    # of the rate command, whose peaks are given against them
    assert got["peak antenna acceleration"] > 1.4 and "peak antenna rate" in got
    assert not any(label.startswith("peak antenna") and "limit" in label for label in got)
    command = result["PositionController.rate_command"] / DEG
    assert got["peak rate command (limit 1.4 deg/s)"] == analysis.peak_abs(command)
    acc = got["peak acceleration of the rate command (limit 1.4 deg/s^2)"]
    assert acc == pytest.approx(analysis.peak_abs(analysis.derivative(t, command, initial=0.0)), rel=1e-12)
    assert acc <= 1.4 * (1 + 1e-9)
