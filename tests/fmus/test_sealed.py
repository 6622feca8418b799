"""The FMUs as packaged are sealed: they run their own code, whatever the host has imported.

The test process itself has this checkout's ``components`` imported, which is exactly
the situation that hides packaging faults; so what is proven here is proven in other
processes: a "host-only" environment (a fresh venv that has fmpy and nothing of this
project), every Python version on the machine, and the orchestrator running packages
whose FMUs were tampered with.
"""

import json
import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from antenna_testbed.components.fmu.build import build_fmus
from antenna_testbed.components.cores.parameters import COMPONENTS, defaults
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.engine.master import Master, MasterError
from tests.packages import tamper

HERE = Path(__file__).resolve().parent
def run_host(python, code, cwd, timeout=300):
    proc = subprocess.run([str(python), "-c", code], capture_output=True, text=True, cwd=cwd, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


FOUR_IN_ONE_PROCESS = r"""
import json, sys
sys.path.insert(0, sys.argv[1] if len(sys.argv) > 1 else ".")
import components, pythonfmu            # a host's own packages of these common names, imported first
from fmpy import simulate_fmu
out = {}
for round_ in range(2):                 # each FMU twice, each time extracted anew (and deleted)
    for name in %(names)r:
        res = simulate_fmu(%(dir)r + "/" + name + ".fmu", stop_time=0.5, output_interval=0.005,
                           start_values=%(starts)r.get(name, {}))
        out[name] = [float(x) for x in res[res.dtype.names[1]][-3:]]
print(json.dumps({"outputs": out, "components": components.__file__, "pythonfmu": pythonfmu.__file__,
                  "modules": sorted(m for m in sys.modules if m.startswith("testbed_"))}))
"""


def test_the_four_fmus_run_one_after_another_in_a_host_with_its_own_components(fmus_dir, host_python, tmp_path):
    """fmpy alone, a host that imported packages named 'components' and 'pythonfmu' before: all four
    FMUs instantiate, twice each, and give their own results."""
    for pkg in ("components", "pythonfmu"):
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("raise_on_use = True\n")
    starts = {"RateLoop": {"k_rate": 1.0}}
    code = FOUR_IN_ONE_PROCESS % {"names": list(COMPONENTS), "dir": str(fmus_dir), "starts": starts}
    out = run_host(host_python, code, tmp_path)
    # the host's own, untouched (Python 3.10 names them "./components/...", relative to the cwd)
    assert (tmp_path / out["components"]).resolve() == (tmp_path / "components" / "__init__.py").resolve()
    assert (tmp_path / out["pythonfmu"]).resolve() == (tmp_path / "pythonfmu" / "__init__.py").resolve()
    packages = {m.split(".")[0] for m in out["modules"]}
    assert len(packages) == 4            # the 4 packages (the binary runs each entry module, keeps none)
    # Backlash alone, no torque: its outputs are the countertorque split, -+ dT
    d_t = 0.5 * defaults("Backlash")["countertorque_ratio"] * defaults("Backlash")["T_max"]
    assert out["outputs"]["Backlash"] == pytest.approx([-d_t] * 3, rel=1e-15)


def small_step(ssp, **kw):
    with Master(ssp, **kw) as m:
        n = int(round(1.0 / m.system.step_size))
        return m.run(1.0, {"position_command": np.full(n + 1, 0.02 * DEG)})


def test_the_orchestrator_runs_the_code_inside_the_fmus_not_the_checkout(ssp, tmp_path):
    """A change to the model code inside an FMU changes the run, although this process has the
    checkout's components imported."""
    doubled = tamper(ssp, tmp_path / "doubled.ssp", "RateLoop", "cores/rate_loop.py",
                     lambda t: t.replace("return self.command_gain * rate_command",
                                         "return 0.5 * self.command_gain * rate_command"))
    a, b = small_step(ssp), small_step(doubled)
    ta, tb = a["RateLoop.torque_command"], b["RateLoop.torque_command"]
    assert ta[0] != 0.0 and tb[0] == pytest.approx(0.5 * ta[0], rel=1e-12)   # the first sample: feedback 0
    assert np.max(np.abs(a["Plant.antenna_position"] - b["Plant.antenna_position"])) > 1e-4 * DEG


def test_a_broken_fmu_fails_naming_the_fmu_and_the_cause(ssp, tmp_path):
    broken = tamper(ssp, tmp_path / "broken.ssp", "Backlash", "cores/backlash.py", lambda t: t + "\nimport no_such_module\n")
    with pytest.raises(MasterError) as err:
        small_step(broken)
    msg = str(err.value)
    assert msg.startswith("Backlash: resources/Backlash.fmu in the package cannot be instantiated")
    assert "no_such_module" in msg


def test_an_exception_inside_a_step_is_an_error_with_its_reason_not_a_crash(ssp, tmp_path):
    failing = tamper(ssp, tmp_path / "failing.ssp", "RateLoop", "cores/rate_loop.py",
                     lambda t: t.replace('        """Nothing to remember: a proportional controller."""',
                                         '        raise ZeroDivisionError("deliberately")'))
    with pytest.raises(MasterError) as err:
        small_step(failing)
    msg = str(err.value)
    assert "RateLoop refused the step at t = 0 s" in msg and "ZeroDivisionError: deliberately" in msg
    assert "rate_loop.py" in msg                                # where it happened
    small_step(ssp)                                             # and this process goes on


def test_a_package_whose_fmu_was_replaced_is_refused_as_stale(ssp, tmp_path):
    other = build_fmus(tmp_path / "other", start_values={"RateLoop": {"k_rate": 0.5}})
    stale = tmp_path / "stale.ssp"
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(stale, "w") as out:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "resources/RateLoop.fmu":
                data = other.fmus["RateLoop"].read_bytes()
            out.writestr(item, data)
    with pytest.raises(MasterError) as err:
        small_step(stale)
    assert "RateLoop: resources/RateLoop.fmu in the package has GUID" in str(err.value)
    assert "stale" in str(err.value) and "testbed build" in str(err.value)


def test_builds_from_other_sources_or_values_have_other_names_and_guids(fmus_dir, tmp_path):
    from fmpy import read_model_description

    other = build_fmus(tmp_path / "b", start_values={"RateLoop": {"k_rate": 0.5}})
    again = build_fmus(tmp_path / "c")

    def identity(path):
        with zipfile.ZipFile(path) as z:
            return read_model_description(str(path)).guid, z.read("resources/slavemodule.txt").decode()

    ours = {m: identity(fmus_dir / f"{m}.fmu") for m in COMPONENTS}
    assert ours == {m: identity(p) for m, p in again.fmus.items()}          # same sources: same identity
    assert identity(other.fmus["RateLoop"]) != ours["RateLoop"]
    assert identity(other.fmus["Plant"]) == ours["Plant"]
    assert len({entry for _, entry in ours.values()}) == 4                     # and the four differ


def python_versions():
    """Every CPython 3.9 or newer on this machine (pyenv's, and the one running the tests): the FMUs'
    own code runs on 3.9 (docs/INTEROP.md), one version below the project's declared minimum."""
    found = {f"{sys.version_info.major}.{sys.version_info.minor}": sys.executable}
    for exe in sorted(Path.home().glob(".pyenv/versions/3.*/bin/python3")) + [Path(p) for p in (
            shutil.which("python3.9"), shutil.which("python3.10"), shutil.which("python3.12"),
            shutil.which("python3.13")) if p]:
        try:
            out = subprocess.run([str(exe), "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                                 capture_output=True, text=True, timeout=30).stdout.strip()
        except OSError:
            continue
        if out and tuple(map(int, out.split("."))) >= (3, 9):
            found.setdefault(out, str(exe))
    return found


@pytest.mark.slow
@pytest.mark.parametrize("name, inputs, distinct", [
    ("Plant", ["torque_command_1=-0.02", "torque_command_2=0.07", "disturbance_torque=0.5"], 100),
    ("PositionController", [f"position_command={0.3 * DEG!r}", f"encoder_position={0.01 * DEG!r}"], 100),
    ("Backlash", ["torque_command=0.3"], 3),               # held inputs: constant outputs (mode 1)
    ("RateLoop", ["rate_command=0.01", "rate_feedback=0.002"], 1),
])
def test_every_python_on_the_machine_gives_the_same_bits(fmus_dir, name, inputs, distinct):
    """The FMU run by a host on the standard library alone (tests/fmus/ctypes_host.py), under every
    Python from 3.9 on: the interpreter is the host's, the outputs identical."""
    versions = python_versions()
    assert len(versions) >= 2, f"only {sorted(versions)} found: this test needs two Pythons to compare"
    runs = {}
    for version, exe in versions.items():
        proc = subprocess.run([exe, "-I", str(HERE / "ctypes_host.py"), str(fmus_dir / f"{name}.fmu"), "2.0",
                               "0.005", *inputs], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, f"Python {version}: {proc.stderr[-2000:]}"
        runs[version] = json.loads(proc.stdout)
        assert runs[version]["python"] == version
    first = next(iter(runs.values()))
    moved = {float.fromhex(v) for row in first["rows"] for v in row}
    assert len(moved) >= distinct and all(math.isfinite(v) for v in moved)
    for version, run in runs.items():
        assert run["rows"] == first["rows"], f"Python {version} differs from Python {first['python']}"


def test_a_run_from_fmus_of_other_code_than_the_checkout_says_so(ssp, tmp_path, capsys):
    from antenna_testbed.orchestrator.frontends import cli
    from antenna_testbed.orchestrator.engine import system

    (tmp_path / "fmus").mkdir()
    tamper(ssp, tmp_path / "fmus" / "testbed.ssp", "Backlash", "cores/backlash.py", lambda t: t + "\n# edited\n")
    argv = ["--fmus", str(tmp_path / "fmus"), "run", "small-step", "--stop-time", "0.1", "--out", str(tmp_path / "r"),
            "--quiet"]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert "warning: Backlash in" in err and "other code than this checkout" in err and "testbed build" in err
    assert system.stale_fmus(ssp) == []                            # the session's own build: none
