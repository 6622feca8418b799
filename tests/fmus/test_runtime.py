"""The built FMUs at run time: thin wrappers over their cores, FMI semantics honoured.

The FMUs are driven here as a master drives them, through fmpy's FMU2Slave; what a call
returns and logs is what any host sees.
"""

import math
import random

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)

from antenna_testbed.components.cores import backlash, plant, position, rate_loop
from antenna_testbed.components.cores.units import DEG

H = 0.005


class Driven:
    """One FMU instance driven by hand, as a master would."""

    def __init__(self, path, instance="instance", params=None, logging=False, start=True, start_time=0.0):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance)
        self.log = []
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(
            lambda env, name, status, category, message: self.log.append((status, message.decode())))
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = callbacks
        self.fmu.instantiate(callbacks=callbacks, loggingOn=logging)
        if start:
            self.start(params, start_time)

    def start(self, params=None, start_time=0.0):
        self.fmu.setupExperiment(startTime=start_time)
        types = {v.name: v.type for v in self.md.modelVariables}
        for k, v in (params or {}).items():
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                      "Boolean": self.fmu.setBoolean}[types[k]]
            setter([self.vr[k]], [v])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, **values):
        self.fmu.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, *names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def refused(self, call, *args):
        """Make a call that must be refused: fmi2Error, with the reason logged (returned)."""
        before = len(self.log)
        with pytest.raises(FMICallException) as err:
            getattr(self.fmu, call)(*args)
        assert err.value.status == 3, f"{call}: status {err.value.status}, not fmi2Error"
        said = [m for status, m in self.log[before:] if status == 3]
        assert said, f"{call} was refused without a logged reason"
        return said[-1]

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def test_position_controller_fmu_equals_its_core_sample_by_sample(fmus_dir):
    rng = random.Random(1)
    fmu = Driven(fmus_dir / "PositionController.fmu")
    core = position.PositionController()
    core.reset(0.0)
    for k in range(400):
        r = (0.5 if k > 20 else 0.0) * DEG + rng.uniform(-1e-3, 1e-3) * DEG
        y = rng.uniform(-0.01, 0.5) * DEG
        fmu.set(position_command=r, encoder_position=y)
        # direct feedthrough: this sample's output is there before doStep
        assert fmu.get("rate_command", "servo_error")[0] == core.output(r, y)
        assert fmu.get("servo_error")[0] == core.signals(r, y)[1]
        fmu.fmu.doStep(k * H, H)
        core.advance(r, y)
    fmu.free()


def test_rate_loop_and_backlash_fmus_equal_their_cores(fmus_dir):
    rng = random.Random(2)
    rl = Driven(fmus_dir / "RateLoop.fmu")
    bl = Driven(fmus_dir / "Backlash.fmu", params={"mode": 2})
    rl_core, bl_core = rate_loop.RateLoop(), backlash.Backlash(mode=2)
    for k in range(300):
        wc, wf, tc = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.5, 0.5)
        rl.set(rate_command=wc, rate_feedback=wf)
        bl.set(torque_command=tc)
        assert rl.get("torque_command") == [rl_core.output(wc, wf)]
        assert bl.get("torque_command_1", "torque_command_2") == list(bl_core.output(tc))
        rl.fmu.doStep(k * H, H)
        bl.fmu.doStep(k * H, H)
        rl_core.advance(wc, wf)
        bl_core.advance(tc)
    rl.free()
    bl.free()


def test_plant_fmu_equals_its_core_and_has_no_feedthrough(fmus_dir):
    rng = random.Random(3)
    fmu = Driven(fmus_dir / "Plant.fmu")
    core = plant.Plant()
    names = list(core.outputs())
    for k in range(200):
        t1, t2 = rng.uniform(-0.2, 0.1), rng.uniform(-0.1, 0.2)
        before = fmu.get(*names)
        fmu.set(torque_command_1=t1, torque_command_2=t2)
        assert fmu.get(*names) == before, "setting an input changed an output: feedthrough"
        assert before == [core.outputs()[n] for n in names]
        fmu.fmu.doStep(k * H, H)
        core.step(t1, t2)
    fmu.free()


def test_two_instances_of_one_fmu_stay_independent(fmus_dir):
    a = Driven(fmus_dir / "PositionController.fmu", "a")
    b = Driven(fmus_dir / "PositionController.fmu", "b", params={"k_p": 2.0})
    for k in range(50):
        a.set(position_command=0.01 * DEG, encoder_position=0.0)
        b.set(position_command=-0.02 * DEG, encoder_position=0.0)
        a.fmu.doStep(k * H, H)
        b.fmu.doStep(k * H, H)
    ref_a, ref_b = position.PositionController(), position.PositionController(k_p=2.0)
    for k in range(50):
        ref_a.advance(0.01 * DEG, 0.0)
        ref_b.advance(-0.02 * DEG, 0.0)
    a.set(position_command=0.01 * DEG, encoder_position=0.0)
    b.set(position_command=-0.02 * DEG, encoder_position=0.0)
    assert a.get("rate_command") == [ref_a.output(0.01 * DEG, 0.0)]
    assert b.get("rate_command") == [ref_b.output(-0.02 * DEG, 0.0)]
    a.free()
    b.free()


def test_reset_leaves_no_state_behind(fmus_dir):
    fmu = Driven(fmus_dir / "Plant.fmu")
    def run():
        out = []
        for k in range(100):
            fmu.set(torque_command_1=0.05, torque_command_2=0.06)
            fmu.fmu.doStep(k * H, H)
            out.append(fmu.get("antenna_position", "motor_current_1")[0])
        return out
    first = run()
    fmu.fmu.reset()
    fmu.start()
    assert run() == first
    fmu.free()


# ------------------------------------------------------------------ refused calls leave the state as it was
def test_a_step_before_initialization_is_refused_and_the_instance_still_starts(fmus_dir):
    fmu = Driven(fmus_dir / "RateLoop.fmu", start=False)
    why = fmu.refused("doStep", 0.0, H)
    assert "fmi2DoStep refused" in why and "Instantiated" in why
    fmu.start()
    fmu.set(rate_command=1.0, rate_feedback=0.0)
    assert fmu.get("torque_command") == [rate_loop.RateLoop().output(1.0, 0.0)]
    fmu.fmu.doStep(0.0, H)
    fmu.free()


def test_initialization_calls_out_of_order_are_refused(fmus_dir):
    fmu = Driven(fmus_dir / "Backlash.fmu", start=False)
    assert "Initialization Mode" in fmu.refused("exitInitializationMode")
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    assert "fmi2EnterInitializationMode refused" in fmu.refused("enterInitializationMode")
    assert "fmi2SetupExperiment refused" in fmu.refused("setupExperiment", None, 0.0)
    fmu.fmu.exitInitializationMode()
    fmu.fmu.doStep(0.0, H)
    fmu.fmu.terminate()
    assert "fmi2DoStep refused" in fmu.refused("doStep", H, H)
    assert "after fmi2Terminate" in fmu.refused("setReal", [fmu.vr["torque_command"]], [0.1])
    fmu.fmu.freeInstance()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_non_finite_input_is_refused_and_the_input_kept(fmus_dir, value):
    fmu = Driven(fmus_dir / "RateLoop.fmu")
    fmu.set(rate_command=0.5, rate_feedback=0.1)
    good = fmu.get("torque_command")
    why = fmu.refused("setReal", [fmu.vr["rate_command"], fmu.vr["rate_feedback"]], [0.7, value])
    assert f"rate_feedback = {value!r}" in why and "finite" in why
    assert fmu.get("torque_command") == good                  # both inputs unchanged
    fmu.fmu.doStep(0.0, H)
    assert all(math.isfinite(x) for x in fmu.get("torque_command"))
    fmu.free()


@pytest.mark.parametrize("step", [math.nan, math.inf, -0.005])
def test_a_step_that_is_not_a_finite_length_is_refused_and_the_state_kept(fmus_dir, step):
    fmu = Driven(fmus_dir / "Plant.fmu")
    fmu.set(torque_command_1=0.1, torque_command_2=0.1)
    fmu.fmu.doStep(0.0, H)
    before = fmu.get("antenna_position", "motor_current_1")
    assert "finite" in fmu.refused("doStep", H, step)
    assert fmu.get("antenna_position", "motor_current_1") == before
    fmu.fmu.doStep(H, H)                                       # and it goes on from where it was
    assert fmu.get("antenna_position")[0] != before[0]
    fmu.free()


def test_a_step_that_does_not_start_where_the_last_ended_is_refused(fmus_dir):
    fmu = Driven(fmus_dir / "PositionController.fmu")
    fmu.fmu.doStep(0.0, H)
    why = fmu.refused("doStep", 3 * H, H)
    assert "t = 0.015 s" in why and "t = 0.005 s" in why
    fmu.fmu.doStep(H, H)
    fmu.free()


def test_a_parameter_out_of_range_or_after_initialization_is_refused(fmus_dir):
    fmu = Driven(fmus_dir / "Backlash.fmu", start=False)
    fmu.fmu.setupExperiment(startTime=0.0)
    why = fmu.refused("setReal", [fmu.vr["countertorque_ratio"]], [0.3])
    assert "countertorque_ratio = 0.3" in why and "0 to 0.15" in why
    fmu.fmu.setReal([fmu.vr["countertorque_ratio"]], [0.15])
    fmu.fmu.enterInitializationMode()
    fmu.fmu.exitInitializationMode()
    assert "variability fixed" in fmu.refused("setReal", [fmu.vr["countertorque_ratio"]], [0.1])
    fmu.set(torque_command=0.0)
    t1, t2 = fmu.get("torque_command_1", "torque_command_2")
    assert (t1, t2) == pytest.approx(backlash.Backlash(countertorque_ratio=0.15).output(0.0), rel=1e-15)
    fmu.free()


def test_inconsistent_parameters_are_refused_at_the_end_of_initialization(fmus_dir):
    # each value is within its range; together they are not (Eqs. 8-10 need theta_2 > theta_1)
    fmu = Driven(fmus_dir / "Backlash.fmu", start=False)
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.setReal([fmu.vr["theta_2"]], [3.0])
    fmu.fmu.enterInitializationMode()
    why = fmu.refused("exitInitializationMode")
    assert "theta_2 = 3.0 must exceed theta_1 = 5.0" in why
    fmu.fmu.setReal([fmu.vr["theta_2"]], [12.0])              # still in Initialization Mode: mend it
    fmu.fmu.exitInitializationMode()
    fmu.fmu.doStep(0.0, H)
    fmu.free()


def test_an_unknown_value_reference_is_refused(fmus_dir):
    fmu = Driven(fmus_dir / "RateLoop.fmu")
    why = fmu.refused("getReal", [999])
    assert "value reference 999" in why and "torque_command" in why
    assert "value reference 999" in fmu.refused("setReal", [999], [1.0])
    assert "is an output" in fmu.refused("setReal", [fmu.vr["torque_command"]], [1.0])
    fmu.free()


def test_errors_reach_a_host_that_did_not_turn_logging_on(fmus_dir):
    fmu = Driven(fmus_dir / "RateLoop.fmu", logging=False)
    fmu.refused("doStep", 0.0, math.nan)                      # asserts the reason was logged
    fmu.fmu.doStep(0.0, H)
    assert all(status >= 1 for status, _ in fmu.log)          # and nothing else was
    fmu.free()


# ------------------------------------------------------------------ any communication step
@pytest.mark.parametrize("h", [0.001, 0.0025, 0.0015])
def test_a_controller_samples_every_5ms_whatever_the_step(fmus_dir, h):
    """Fed the same inputs at the 5 ms points, a 1 ms (or 1.5 ms) stepping gives the 5 ms outputs there
    and holds them between; inputs set between sample points are not sampled."""
    rng = random.Random(4)
    fmu = Driven(fmus_dir / "PositionController.fmu")
    core = position.PositionController()
    core.reset(0.0)
    t, k, held = 0.0, 0, None
    while k < 200:
        on_sample = abs(t - k * H) < 1e-9
        if on_sample:
            r, y = (0.5 * DEG if k > 10 else 0.0), rng.uniform(-0.01, 0.4) * DEG
        else:
            r, y = rng.uniform(-1, 1), rng.uniform(-1, 1)          # between samples: ignored
        fmu.set(position_command=r, encoder_position=y)
        u = fmu.get("rate_command")[0]
        if on_sample:
            assert u == core.output(r, y)
            held = u
            core.advance(r, y)
            k += 1
        else:
            assert u == held
        step = min(h, k * H - t) if not on_sample and k * H - t > 1e-9 else h
        fmu.fmu.doStep(t, step)
        t += step
        if t > k * H + 1e-9:                  # the step went past a sample point: back onto the grid
            pytest.fail("stepping plan error")
    fmu.free()


def test_a_10ms_step_samples_twice_with_the_inputs_held(fmus_dir):
    fmu = Driven(fmus_dir / "PositionController.fmu")
    core = position.PositionController()
    core.reset(0.0)
    r, y = 1.0 * DEG, 0.0
    for k in range(50):
        fmu.set(position_command=r, encoder_position=y)
        assert fmu.get("rate_command") == [core.output(r, y)]
        core.advance(r, y)
        core.advance(r, y)
        fmu.fmu.doStep(2 * k * H, 2 * H)
    fmu.free()


def test_a_step_shorter_than_the_time_tolerance_is_no_step(fmus_dir):
    fmu = Driven(fmus_dir / "Plant.fmu")
    fmu.set(torque_command_1=0.2, torque_command_2=0.2)
    fmu.fmu.doStep(0.0, H)
    before = fmu.get("antenna_position", "antenna_rate")
    fmu.fmu.doStep(H, 2e-14)                  # what some hosts send just before their stop time
    assert fmu.get("antenna_position", "antenna_rate") == before
    fmu.fmu.doStep(H + 2e-14, H)              # and the next step starts there
    fmu.free()


def test_a_start_time_other_than_zero_moves_the_sample_grid(fmus_dir):
    fmu = Driven(fmus_dir / "RateLoop.fmu", start_time=1.0)
    fmu.set(rate_command=1.0, rate_feedback=0.0)
    first = fmu.get("torque_command")
    fmu.fmu.doStep(1.0, 0.002)
    fmu.set(rate_command=2.0, rate_feedback=0.0)
    assert fmu.get("torque_command") == first        # 1.002 s: between samples, held
    fmu.fmu.doStep(1.002, 0.003)
    assert fmu.get("torque_command") == [2.0 * first[0]]   # 1.005 s: a sample point
    fmu.free()
