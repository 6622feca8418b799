"""The FMUs in fmpy as a user meets them: ``fmpy validate``, each FMU alone in
``fmpy.simulate_fmu`` with an input signal, and the package in fmpy's own SSP simulator.

fmpy's co-simulation loop applies the inputs of t_k, steps, and samples the outputs
at t_k+1 before it applies the next inputs: a direct-feedthrough output recorded at
t_k+1 is the FMU's value for the state of t_k+1 and the input of t_k. The tests
below assert exactly that against the plain-Python cores.
"""

import math
import subprocess
import sys

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from antenna_testbed.components.design import lqg_design
from antenna_testbed.components.cores import backlash, plant, position, rate_loop
from antenna_testbed.components.fmu.build import MODELS
from antenna_testbed.components.cores.lqg import LQGRateLoop
from antenna_testbed.components.cores.wind import Wind
from antenna_testbed.components.cores.units import DEG
from interop_helpers import H, jacobi_stable, max_diff_deg, orchestrator_run, step_input

N = 200  # 1 s


def signal(**columns):
    """A structured input array sampled at every communication point 0, h, ..., N h."""
    t = np.arange(N + 1) * H
    dtype = [("time", float)] + [(k, float) for k in columns]
    rows = [tuple([t[i]] + [float(f(t[i])) for f in columns.values()]) for i in range(N + 1)]
    return np.array(rows, dtype=dtype), t


def simulate(fmus_dir, name, inputs, outputs):
    return simulate_fmu(str(fmus_dir / f"{name}.fmu"), stop_time=N * H, output_interval=H, input=inputs,
                        output=list(outputs))


@pytest.mark.parametrize("name", tuple(MODELS))
def test_fmpy_validate_on_the_command_line_reports_nothing(fmus_dir, name):
    proc = subprocess.run([sys.executable, "-m", "fmpy.cli", "validate", str(fmus_dir / f"{name}.fmu")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "No problems found.", proc.stdout + proc.stderr


def test_plant_alone_in_simulate_fmu_equals_its_core(fmus_dir):
    inputs, t = signal(torque_command_1=lambda s: -0.02 + 0.08 * math.sin(2 * math.pi * 2 * s),
                       torque_command_2=lambda s: 0.03 + 0.05 * math.sin(2 * math.pi * 3 * s),
                       disturbance_torque=lambda s: 0.5 if s >= 0.3 else 0.0)
    names = ["antenna_position", "encoder_position", "motor_rate", "motor_current_1", "mesh_torque_2"]
    res = simulate(fmus_dir, "Plant", inputs, names)
    assert np.allclose(res["time"], t, rtol=0, atol=1e-12)
    core = plant.Plant()
    want = {n: [core.outputs()[n]] for n in names}
    for k in range(N):
        core.step(inputs["torque_command_1"][k], inputs["torque_command_2"][k], inputs["disturbance_torque"][k])
        for n in names:
            want[n].append(core.outputs()[n])
    for n in names:
        assert np.array_equal(res[n], np.array(want[n])), n      # no feedthrough: exact at every point
    assert max_diff_deg(res["antenna_position"], 0 * t) > 1e-3   # it moved


def test_rate_loop_alone_records_the_input_of_the_previous_point(fmus_dir):
    inputs, t = signal(rate_command=lambda s: 0.02 * math.sin(2 * math.pi * 5 * s), rate_feedback=lambda s: 0.001)
    res = simulate(fmus_dir, "RateLoop", inputs, ["torque_command"])
    core = rate_loop.RateLoop()
    wc, wf = inputs["rate_command"], inputs["rate_feedback"]
    want = [core.output(wc[0], wf[0])] + [core.output(wc[k - 1], wf[k - 1]) for k in range(1, N + 1)]
    assert np.array_equal(res["torque_command"], np.array(want))
    # what the FMU gives once the input of t_k is set is the value of t_k: one sample apart
    now = np.array([core.output(wc[k], wf[k]) for k in range(N + 1)])
    assert not np.array_equal(res["torque_command"][1:], now[1:])


def test_lqg_rate_loop_alone_equals_its_core(fmus_dir):
    """The LQG controller in simulate_fmu: at t_k+1 fmpy records its outputs for the state the inputs of t_k
    advanced it to, with those inputs still set; the core stepped the same way gives the same bits."""
    inputs, t = signal(rate_command=lambda s: 0.02 * math.sin(2 * math.pi * 5 * s),
                       rate_feedback=lambda s: 0.018 * math.sin(2 * math.pi * 5 * s - 0.3) + (0.002 if s > 0.4 else 0))
    names = ["torque_command", "rate_estimate", "disturbance_estimate"]
    res = simulate(fmus_dir, "LQGRateLoop", inputs, names)
    core = LQGRateLoop(lqg_design.design())
    wc, wf = inputs["rate_command"], inputs["rate_feedback"]
    want = [core.signals(wc[0], wf[0])]
    for k in range(1, N + 1):
        core.step(wc[k - 1], wf[k - 1])
        want.append(core.signals(wc[k - 1], wf[k - 1]))
    for i, n in enumerate(names):
        assert np.array_equal(res[n], np.array([w[i] for w in want])), n
    assert np.ptp(res["disturbance_estimate"]) > 0.1              # the estimator works on the mismatch


@pytest.mark.parametrize("interval", [0.005, 0.001])
def test_wind_alone_equals_its_core_at_any_output_interval(fmus_dir, interval):
    """The Wind in simulate_fmu (no inputs): its 5 ms samples, held between them, as the core makes them."""
    res = simulate_fmu(str(fmus_dir / "Wind.fmu"), stop_time=1.0, output_interval=interval,
                       start_values={"seed": 4, "mean_speed": 12.0}, output=["disturbance_torque", "wind_speed"])
    core = Wind(seed=4, mean_speed=12.0)
    samples = [core.output_values()]
    for _ in range(int(round(1.0 / H))):
        core.advance()
        samples.append(core.output_values())
    k = np.floor(np.asarray(res["time"]) / H + 1e-6).astype(int)
    assert np.array_equal(res["disturbance_torque"], np.array([samples[i][0] for i in k]))
    assert np.array_equal(res["wind_speed"], np.array([samples[i][1] for i in k]))
    assert len(set(res["disturbance_torque"])) == int(round(1.0 / H)) + 1


def test_position_controller_alone_equals_its_core(fmus_dir):
    inputs, t = signal(position_command=lambda s: (0.05 * DEG) * min(s / 0.2, 1.0),
                       encoder_position=lambda s: (0.0025 * DEG) * math.floor(s / 0.1))
    names = ["rate_command", "servo_error", "preprocessed_command"]
    res = simulate(fmus_dir, "PositionController", inputs, names)
    core = position.PositionController()
    r, y = inputs["position_command"], inputs["encoder_position"]
    core.reset(y[0])
    want = {n: [] for n in names}
    for k in range(N + 1):
        j = max(k - 1, 0)   # inputs of the previous point, state of this one (module docstring)
        if k:
            core.advance(r[j], y[j])
        u, e, _, rf = core.signals(r[j], y[j])
        for n, v in zip(names, (u, e, rf)):
            want[n].append(v)
    for n in names:
        assert np.array_equal(res[n], np.array(want[n])), n
    assert np.max(np.abs(res["rate_command"])) > 0


def test_backlash_alone_equals_its_core(fmus_dir):
    inputs, t = signal(torque_command=lambda s: 1.0 + 0.2 * math.sin(2 * math.pi * 1.5 * s))  # loads past theta_2
    names = ["torque_command_1", "torque_command_2", "countertorque"]
    res = simulate_fmu(str(fmus_dir / "Backlash.fmu"), stop_time=N * H, output_interval=H, input=inputs,
                       output=names, start_values={"mode": 2})
    core = backlash.Backlash(mode=2)
    tc = inputs["torque_command"]
    want = {n: [] for n in names}
    for k in range(N + 1):
        j = max(k - 1, 0)
        if k:
            core.advance(tc[j])
        t1, t2 = core.output(tc[j])
        for n, v in zip(names, (t1, t2, core.countertorque())):
            want[n].append(v)
    for n in names:
        assert np.array_equal(res[n], np.array(want[n])), n
    assert np.ptp(res["countertorque"]) > 0  # mode 2: the countertorque follows the load


@pytest.mark.parametrize("name", tuple(MODELS))
def test_simulate_fmu_with_no_arguments_runs_the_default_experiment(fmus_dir, name):
    md = read_model_description(str(fmus_dir / f"{name}.fmu"))
    res = simulate_fmu(str(fmus_dir / f"{name}.fmu"))  # the 5 s default experiment at the 5 ms step
    assert float(md.defaultExperiment.stepSize) == 0.005
    assert res["time"][-1] == pytest.approx(float(md.defaultExperiment.stopTime))
    assert len(res) == 1001


@pytest.mark.parametrize("interval", [0.01, 0.001, 0.0007])
def test_simulate_fmu_at_any_output_interval_runs_to_the_stop_time(fmus_dir, interval):
    """fmpy steps at its output interval; the FMUs take any step (the controllers keep their 5 ms clock)."""
    res = simulate_fmu(str(fmus_dir / "RateLoop.fmu"), stop_time=1.0, output_interval=interval)
    assert res["time"][-1] == pytest.approx(1.0)
    assert len(res) == pytest.approx(1.0 / interval + 1, abs=1)


# ------------------------------------------------------------------ fmpy.ssp
def fmpy_ssp_run(ssp, name, params):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    stop, _, command = step_input(name)
    values = [(f"{c}.{n}", v) for c, vs in params.items() for n, v in vs.items()]
    values.append(("PositionController.position_command", command))
    ps = ParameterSet(name="run", parameters=[Parameter(name=n, type="Real", value=repr(float(v))) for n, v in values])
    return simulate_ssp(str(ssp), stop_time=stop, step_size=H, parameter_set=ps)


def test_fmpy_ssp_runs_the_package_close_to_the_jacobi_master(ssp):
    """fmpy.ssp (0.3.x) runs the package: all four FMUs, the six connections, the loop settles.
    Its rows are labelled with the start of each step but hold the values at its end, so row k is
    compared with the orchestrator's point k+1; it agrees to 1e-3 deg, not 1e-9 (next test)."""
    res = fmpy_ssp_run(ssp, "small-step", jacobi_stable())
    ours = orchestrator_run(ssp, "small-step", jacobi_stable())
    n = len(ours["time"]) - 1
    assert len(res) >= n
    assert max_diff_deg(res["Plant.antenna_position"][:n], ours["Plant.antenna_position"][1:]) < 1e-3
    # the encoder, quantized to 0.0025 deg, then differs by at most one count
    counts = np.abs(res["Plant.encoder_position"][:n] - ours["Plant.encoder_position"][1:]) / (0.0025 * DEG)
    assert np.all(np.isclose(counts, 0, atol=1e-6) | np.isclose(counts, 1, atol=1e-6))
    _, _, command = step_input("small-step")
    assert abs(res["Plant.antenna_position"][n - 1] - command) < 0.1 * command


@pytest.mark.xfail(strict=True, reason="fmpy.ssp starts every connector at 0.0 instead of reading the outputs "
                   "after initialization, so in the first step the plant gets no countertorque and the rate loop "
                   "no rate command; the runs then differ by up to 1e-4 deg (docs/INTEROP.md)")
def test_fmpy_ssp_equals_the_jacobi_master(ssp):
    res = fmpy_ssp_run(ssp, "small-step", jacobi_stable())
    ours = orchestrator_run(ssp, "small-step", jacobi_stable())
    n = len(ours["time"]) - 1
    assert max_diff_deg(res["Plant.antenna_position"][:n], ours["Plant.antenna_position"][1:]) <= 1e-9


def test_a_refused_step_is_an_error_with_the_last_successful_time(fmus_dir):
    """A step that cannot be taken (here one of NaN length) is fmi2Error; the FMU never asks to
    terminate, and fmi2LastSuccessfulTime is the end of the last step taken."""
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave, fmi2Error, fmi2LastSuccessfulTime, fmi2Terminated

    path = str(fmus_dir / "RateLoop.fmu")
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="RateLoop", instanceName="r")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, H)
    with pytest.raises(FMICallException) as err:
        fmu.doStep(H, float("nan"))
    assert err.value.status == fmi2Error
    assert fmu.getRealStatus(fmi2LastSuccessfulTime) == H
    assert not fmu.getBooleanStatus(fmi2Terminated)
    fmu.doStep(H, H)
    assert fmu.getRealStatus(fmi2LastSuccessfulTime) == 2 * H
    fmu.terminate()
    fmu.freeInstance()
