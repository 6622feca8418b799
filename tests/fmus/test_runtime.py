"""The built FMUs at run time: thin wrappers over their cores, FMI semantics honoured."""

import json
import random
import subprocess
import sys

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from components import backlash, plant, position, rate_loop
from components.units import DEG

H = 0.005


class Driven:
    """One FMU instance driven by hand, as a master would."""

    def __init__(self, path, instance="instance", params=None, logging=False):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance)
        self.fmu.instantiate(loggingOn=logging)
        self.start(params)

    def start(self, params=None):
        self.fmu.setupExperiment(startTime=0.0)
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


@pytest.mark.parametrize("step", [0.01, 0.0025, 0.0051])
def test_a_step_other_than_5ms_is_refused_with_a_logged_reason(fmus_dir, step, capfd):
    fmu = Driven(fmus_dir / "RateLoop.fmu", logging=True)
    with pytest.raises(FMICallException) as err:
        fmu.fmu.doStep(0.0, step)
    assert err.value.status == 2  # fmi2Discard: pythonfmu 0.7 maps a refused step to it
    out = capfd.readouterr().out
    assert f"communication step {step!r} s refused" in out and "accepts only that step" in out
    fmu.fmu.doStep(0.0, H)  # the instance is still usable with the right step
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


def test_packaged_components_run_in_a_fresh_process(fmus_dir, tmp_path):
    """In a process that never imported this checkout's components, the FMU runs its own copy."""
    code = f"""
import json, sys
from fmpy import simulate_fmu
import numpy as np
res = simulate_fmu({str(fmus_dir / 'RateLoop.fmu')!r}, stop_time=0.05, output_interval=0.005,
                   input=np.array([(0.0, 1.0, 0.0)], dtype=[('time', float), ('rate_command', float), ('rate_feedback', float)]),
                   output=['torque_command'])
print(json.dumps({{"file": sys.modules['components'].__file__, "torque": float(res['torque_command'][-1])}}))
"""
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "resources" in out["file"] and str(fmus_dir) not in out["file"]
    assert out["torque"] == pytest.approx(1.2 * rate_loop.RateLoop().p["k_rp"], rel=1e-12)
