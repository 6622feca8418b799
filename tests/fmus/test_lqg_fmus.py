"""The LQGRateLoop and Wind FMUs (issue 12): valid, equal to their cores bit for bit, honest about their
dependencies, refusing bad values with the reason, and sealed like the other four."""

import math
import random
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from antenna_testbed.components.design import lqg_design
from antenna_testbed.components.fmu.build import build_fmus
from antenna_testbed.components.cores.lqg import LQGRateLoop
from antenna_testbed.components.cores.parameters import defaults, table
from antenna_testbed.components.cores.wind import Wind
from tests.fmus.test_runtime import Driven
from tests.fmus.test_sealed import run_host

H = 0.005
MODELS = ("LQGRateLoop", "Wind")
DEPENDENCIES = {
    "LQGRateLoop": {"torque_command": {"rate_command", "rate_feedback"},
                    "rate_estimate": {"rate_feedback"},           # the estimate uses this sample's measurement
                    "disturbance_estimate": {"rate_feedback"}},
    "Wind": {"disturbance_torque": set(), "wind_speed": set()},
}


@pytest.fixture(scope="session")
def lqg_fmus(fmus_dir):
    """The two FMUs, as the session's build (tests/conftest.py, testbed build) made them."""
    return {model: fmus_dir / f"{model}.fmu" for model in MODELS}


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_finds_no_problem(lqg_fmus, model):
    assert validate_fmu(str(lqg_fmus[model])) == []


@pytest.mark.parametrize("model", MODELS)
def test_the_dependencies_are_declared_as_the_cores_compute_them(lqg_fmus, model):
    md = read_model_description(str(lqg_fmus[model]))
    outputs = {u.variable.name: {d.name for d in (u.dependencies or [])} for u in md.outputs}
    assert outputs == DEPENDENCIES[model]
    params = {v.name for v in md.modelVariables if v.causality == "parameter"}
    assert params == set(table(model))
    for u in md.initialUnknowns:
        names = {d.name for d in u.dependencies}
        assert names - params == DEPENDENCIES[model][u.variable.name] and params <= names
    defined = {x.name for x in md.unitDefinitions}
    assert all(v.unit in defined for v in md.modelVariables if v.type == "Real")


def test_the_lqg_fmu_carries_the_design_the_build_computed(lqg_fmus):
    with zipfile.ZipFile(lqg_fmus["LQGRateLoop"]) as z:
        package = z.read("resources/slavemodule.txt").decode().strip()[:-len("_fmu")]
        text = z.read(f"resources/{package}/cores/_design.py").decode()
        names = z.namelist()
    namespace = {}
    exec(text, namespace)
    assert namespace["DESIGN"] == lqg_design.design()
    assert not any(n.endswith("lqg_design.py") for n in names)       # the NumPy design code stays home


def test_another_design_is_another_fmu(lqg_fmus, tmp_path):
    from fmpy import read_model_description as rmd

    other = build_fmus(tmp_path, models=["LQGRateLoop"], designs={"LQGRateLoop": {"LQGDesign": {
        "design_wind_speed": 10.0}}}).fmus["LQGRateLoop"]
    assert rmd(str(other)).guid != rmd(str(lqg_fmus["LQGRateLoop"])).guid


def test_the_lqg_fmu_equals_its_core_sample_by_sample(lqg_fmus):
    rng = random.Random(5)
    fmu = Driven(lqg_fmus["LQGRateLoop"])
    core = LQGRateLoop(lqg_design.design())
    for k in range(400):
        r, y = rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02)
        fmu.set(rate_command=r, rate_feedback=y)
        # direct feedthrough: this sample's outputs are there before doStep
        assert fmu.get("torque_command", "rate_estimate", "disturbance_estimate") == list(core.signals(r, y))
        fmu.fmu.doStep(k * H, H)
        core.step(r, y)
    # a rate command beyond the drives: the FMU limits as the core does
    fmu.set(rate_command=50.0, rate_feedback=0.0)
    assert fmu.get("torque_command") == [core.output(50.0, 0.0)] == [defaults("LQGRateLoop")["torque_limit"]]
    fmu.free()


def test_the_wind_fmu_equals_its_core_at_any_communication_step(lqg_fmus):
    fmu = Driven(lqg_fmus["Wind"], params={"seed": 17, "mean_speed": 14.0})
    core = Wind(seed=17, mean_speed=14.0)
    for k in range(1000):
        assert fmu.get("disturbance_torque", "wind_speed") == list(core.output_values())
        fmu.fmu.doStep(k * H, H)
        core.advance()
    fmu.free()
    # stepped at 1 ms, the 5 ms points are the same and the values held between them
    fmu = Driven(lqg_fmus["Wind"], params={"seed": 17, "mean_speed": 14.0})
    core = Wind(seed=17, mean_speed=14.0)
    t = 0.0
    for k in range(50):
        values = list(core.output_values())
        for j in range(5):
            assert fmu.get("disturbance_torque", "wind_speed") == values
            fmu.fmu.doStep(t, 0.001)
            t = (5 * k + j + 1) * 0.001
        core.advance()
    fmu.free()


def test_the_same_seed_gives_the_same_gusts_other_seeds_others(lqg_fmus):
    def run(seed):
        fmu = Driven(lqg_fmus["Wind"], params={"seed": seed})
        out = []
        for k in range(200):
            out.append(fmu.get("disturbance_torque")[0])
            fmu.fmu.doStep(k * H, H)
        fmu.free()
        return out
    first = run(3)
    assert run(3) == first
    assert run(4) != first


@pytest.mark.parametrize("model, name, value, fragment", [
    ("LQGRateLoop", "torque_limit", math.nan, "torque_limit = nan is not finite"),
    ("LQGRateLoop", "torque_limit", -1.0, "torque_limit = -1 N.m is out of range; allowed: 0 to 10000 N.m"),
    ("Wind", "mean_speed", math.inf, "mean_speed = inf is not finite"),
    ("Wind", "f_max", 150.0, "f_max = 150 Hz is out of range; allowed: 1e-06 to 100 Hz"),
    ("Wind", "turbulence_intensity", 1.5, "turbulence_intensity = 1.5 1 is out of range; allowed: 0 to 1"),
])
def test_a_bad_real_parameter_is_refused_with_the_reason(lqg_fmus, model, name, value, fragment):
    fmu = Driven(lqg_fmus[model], start=False)
    fmu.fmu.setupExperiment(startTime=0.0)
    why = fmu.refused("setReal", [fmu.vr[name]], [value])
    assert fragment in why
    fmu.fmu.enterInitializationMode()
    fmu.fmu.exitInitializationMode()                  # the refused value was not taken: the defaults run
    fmu.fmu.doStep(0.0, H)
    fmu.free()


def test_a_bad_seed_or_an_empty_band_is_refused_with_the_reason(lqg_fmus):
    fmu = Driven(lqg_fmus["Wind"], start=False)
    fmu.fmu.setupExperiment(startTime=0.0)
    assert "seed = -1 1 is out of range; allowed: 0 to 2147483647" in fmu.refused(
        "setInteger", [fmu.vr["seed"]], [-1])
    assert "components = 0 1 is out of range" in fmu.refused("setInteger", [fmu.vr["components"]], [0])
    fmu.fmu.setReal([fmu.vr["f_min"]], [60.0])        # within its range, but above f_max
    fmu.fmu.enterInitializationMode()
    why = fmu.refused("exitInitializationMode")
    assert "Wind.f_max = 50.0 Hz must exceed Wind.f_min = 60.0 Hz" in why
    fmu.fmu.setReal([fmu.vr["f_min"]], [0.01])        # mended in Initialization Mode
    fmu.fmu.exitInitializationMode()
    fmu.fmu.doStep(0.0, H)
    fmu.free()


def test_a_non_finite_input_is_refused_and_the_inputs_kept(lqg_fmus):
    fmu = Driven(lqg_fmus["LQGRateLoop"])
    fmu.set(rate_command=0.01, rate_feedback=0.002)
    good = fmu.get("torque_command")
    why = fmu.refused("setReal", [fmu.vr["rate_command"], fmu.vr["rate_feedback"]], [0.02, math.nan])
    assert "rate_feedback = nan" in why and "finite" in why
    assert fmu.get("torque_command") == good
    fmu.free()


HOST_RUN = r"""
import json, sys
from fmpy import simulate_fmu
out = {}
res = simulate_fmu(%(wind)r, stop_time=0.5, output_interval=0.005, start_values={"seed": 8})
out["Wind"] = [[float(x) for x in row] for row in zip(res["disturbance_torque"], res["wind_speed"])]
res = simulate_fmu(%(lqg)r, stop_time=0.5, output_interval=0.005,
                   start_values={"rate_command": 0.01, "rate_feedback": 0.004})
out["LQGRateLoop"] = [[float(x) for x in row] for row in zip(res["torque_command"], res["disturbance_estimate"])]
print(json.dumps(out))
"""


def test_both_fmus_run_in_a_host_that_has_only_fmpy(lqg_fmus, host_python, tmp_path):
    """A fresh venv with fmpy and nothing of this project: the FMUs run their own code and give the
    cores' numbers (fmpy records the outputs before each step: the 101 samples of 0.5 s)."""
    code = HOST_RUN % {"wind": str(lqg_fmus["Wind"]), "lqg": str(lqg_fmus["LQGRateLoop"])}
    out = run_host(host_python, code, tmp_path)
    wind = Wind(seed=8)
    expected = []
    for _ in range(101):
        expected.append(list(wind.output_values()))
        wind.advance()
    assert out["Wind"] == expected
    core = LQGRateLoop(lqg_design.design())
    expected = []
    for _ in range(101):
        u, _, d = core.signals(0.01, 0.004)
        expected.append([u, d])
        core.step(0.01, 0.004)
    assert out["LQGRateLoop"] == expected


@pytest.mark.parametrize("model, inputs, distinct", [
    ("Wind", [], 300),
    ("LQGRateLoop", ["rate_command=0.01", "rate_feedback=0.004"], 100),
])
def test_every_python_on_the_machine_gives_the_same_bits(lqg_fmus, model, inputs, distinct):
    """The FMU in a host on the standard library alone (tests/fmus/ctypes_host.py) under every Python from
    3.9 on, as tests/fmus/test_sealed.py runs the other four: the outputs are identical."""
    import json
    import subprocess

    from tests.fmus.test_sealed import HERE, python_versions

    versions = python_versions()
    assert len(versions) >= 2, f"only {sorted(versions)} found: this test needs two Pythons to compare"
    runs = {}
    for version, exe in versions.items():
        proc = subprocess.run([exe, "-I", str(HERE / "ctypes_host.py"), str(lqg_fmus[model]), "2.0", "0.005",
                               *inputs], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, f"Python {version}: {proc.stderr[-2000:]}"
        runs[version] = json.loads(proc.stdout)["rows"]
    first = next(iter(runs.values()))
    assert len({v for row in first for v in row}) >= distinct
    for version, rows in runs.items():
        assert rows == first, f"Python {version} differs"
