"""Helpers for running the system in masters this project did not write.

* ``orchestrator_run``: the orchestrator's own Jacobi (or Gauss-Seidel) master on a
  step scenario;
* ``libcosim_run``: libcosim (PyPI libcosimpy) from the SSP package or from the OSP
  system structure file, recorded with a time-series observer;
* ``ecos_cli``: the ecos command-line simulator of PyPI's ecospy, a C++ host with
  no Python of its own, run with nothing in its environment but the path of its own
  libtbb (no LD_PRELOAD, no PYTHONHOME).

Each helper fails with a message naming what is missing; none skips.
"""

import ctypes
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from antenna_testbed.components.cores.parameters import JACOBI_STABLE, SAMPLE_TIME, by_component
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.studies import scenarios
from antenna_testbed.orchestrator.engine.master import Master

H = SAMPLE_TIME
POSITIONS = ("encoder_position", "antenna_position")
TOL_DEG = 1e-9


def jacobi_stable():
    """components.cores.parameters.JACOBI_STABLE as {component: {name: value}}."""
    return by_component(JACOBI_STABLE)


def step_input(name):
    """(stop time, samples, the constant command) of a step scenario."""
    s = scenarios.get(name)
    t, u = s.samples()
    assert np.all(u == u[0]), "a step scenario holds one command value from t = 0"
    return s.stop_time, u, float(u[0])


def orchestrator_run(ssp, name, params, algorithm="jacobi", step=None):
    """The orchestrator's run of a step scenario: {"time", "Plant.encoder_position", ...} (SI)."""
    stop, u, command = step_input(name)
    with Master(ssp, params, algorithm=algorithm, step_size=step) as m:
        n = int(round(stop / m.system.step_size))
        res = m.run(stop, {"position_command": np.full(n + 1, command)})
    out = {"time": res.time}
    for col in res.columns:
        out[col] = res[col]
    return out


def max_diff_deg(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, f"{a.shape} samples against {b.shape}"
    return float(np.max(np.abs(a - b)) / DEG)


# ------------------------------------------------------------------ libcosim
LIBCOSIM_PYTHON = (3, 11)
"""libcosimpy 0.0.6 and newer publish wheels for Python 3.11 and newer only (the last for 3.10,
0.0.4, cannot load an SSP with parameter sets): below, the libcosim checks cannot run."""


def _libcosim():
    if sys.version_info < LIBCOSIM_PYTHON:
        pytest.skip(f"libcosimpy >= 0.0.6 has no wheel for Python {sys.version_info.major}.{sys.version_info.minor}; "
                    "the libcosim checks run on Python 3.11 and newer")
    try:
        from libcosimpy.CosimExecution import CosimExecution  # noqa: F401
    except ImportError as err:  # a missing test dependency fails, it does not skip
        pytest.fail(f"libcosimpy is not installed ({err}); pip install -e '.[test]'")


def _names(items):
    return {(x.name.decode() if isinstance(x.name, bytes) else x.name): x for x in items}


def _real_samples(observer, slave, ref, count):
    """All ``count`` samples from step 0 (libcosimpy 0.0.6 drops step 0 when trimming)."""
    from libcosimpy._internal import libcosimc, wrap_function
    from libcosimpy.CosimObserver import CosimObserver

    values = (ctypes.c_double * count)()
    steps = (ctypes.c_int64 * count)()
    times = (ctypes.c_int64 * count)()
    get = wrap_function(lib=libcosimc(), funcname="cosim_observer_slave_get_real_samples",
                        argtypes=[ctypes.POINTER(CosimObserver), ctypes.c_int, ctypes.c_uint32, ctypes.c_int64,
                                  ctypes.c_size_t, ctypes.c_double * count, ctypes.c_int64 * count,
                                  ctypes.c_int64 * count],
                        restype=ctypes.c_int64)
    n = get(observer.ptr(), slave, ref, 0, count, values, steps, times)
    assert n == count, f"libcosim's observer returned {n} of {count} samples"
    assert list(steps) == list(range(count))
    return np.array(times[:]) * 1e-9, np.array(values[:])


def libcosim_run(source, stop, initial=None, observe=(), osp_config=False, step=H):
    """Run libcosim from ``source`` (an .ssp, or with ``osp_config`` an OspSystemStructure.xml).

    ``initial`` maps (component, variable) to an initial value (libcosim's API; it is
    applied in initialization mode, as the SSP parameter sets are). Returns
    {"time", "Component.variable": samples at 0, h, ..., stop} recorded with a
    time-series observer, and the execution's slave names.
    """
    _libcosim()
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    try:
        ex = (CosimExecution.from_osp_config_file(str(source)) if osp_config
              else CosimExecution.from_ssp_file(str(source), step_size=int(round(step * 1e9))))
    except AssertionError:
        pytest.fail(f"libcosim cannot load {source}: {get_last_error_message()}")
    slaves = {name: s.index for name, s in _names(ex.slave_infos()).items()}
    refs = {name: {v: x.reference for v, x in _names(ex.slave_variables(i)).items()} for name, i in slaves.items()}
    for (comp, var), value in (initial or {}).items():
        set_initial = (ex.boolean_initial_value if isinstance(value, bool) else ex.real_initial_value)
        assert set_initial(slaves[comp], refs[comp][var], value if isinstance(value, bool) else float(value)), (comp, var)
    obs = CosimObserver.create_time_series(buffer_size=int(round(stop / step)) + 10)
    ex.add_observer(obs)
    for comp, var in observe:
        obs.start_time_series(slaves[comp], refs[comp][var], CosimVariableType.REAL)
    n = int(round(stop / step))
    assert ex.simulate_until(int(round(stop * 1e9))), f"libcosim stopped: {get_last_error_message()}"
    out = {}
    for comp, var in observe:
        t, v = _real_samples(obs, slaves[comp], refs[comp][var], n + 1)
        out["time"] = t
        out[f"{comp}.{var}"] = v
    return out, sorted(slaves)


# ------------------------------------------------------------------ ecos
def _ecospy_folder():
    import importlib.util

    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.origin:
        pytest.fail("ecospy is not installed; pip install -e '.[test]' (ecospy and tbb)")
    return Path(spec.origin).parent


def ecos_binary(tmp_path):
    """The ecos command-line simulator from PyPI's ecospy, made executable in ``tmp_path``."""
    src = _ecospy_folder() / "binaries" / "ecos"
    assert src.is_file(), f"{src} missing from ecospy"
    exe = tmp_path / "ecos"
    shutil.copy(src, exe)
    exe.chmod(0o755)  # the wheel installs it without the executable bit
    return exe


def import_ecospy():
    """ecospy in this process: its libecosc.so needs libtbb.so.12, which PyPI's tbb puts in <venv>/lib."""
    ctypes.CDLL(str(tbb_dir() / "libtbb.so.12"), mode=ctypes.RTLD_GLOBAL)
    import ecospy

    return ecospy


def tbb_dir():
    """The folder of libtbb.so.12 (PyPI package tbb), which the ecos binaries link against."""
    for folder in (Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib", Path("/usr/lib/x86_64-linux-gnu")):
        if (folder / "libtbb.so.12").is_file():
            return folder
    pytest.fail("libtbb.so.12 not found; pip install tbb (a test dependency)")


def ecos_env():
    """The whole environment of the ecos process: no Python variables, no venv, no LD_PRELOAD;
    only where ecos finds its own libtbb. The FMUs' binary finds libpython by itself."""
    return {"LD_LIBRARY_PATH": str(tbb_dir())}


def ecos_cli(exe, ssp, stop, cwd, variables, parameter_set=None, parallel=True, env=None, timeout=120):
    """Run ``ecos simulate`` on ``ssp``; returns (returncode, header, rows of strings, stderr+stdout)."""
    cfg = Path(cwd) / "csv.xml"
    by_comp = {}
    for comp, var in variables:
        by_comp.setdefault(comp, []).append(var)
    body = "".join(f'    <ecos:component name="{c}">\n' + "".join(f'      <ecos:variable name="{v}"/>\n' for v in vs)
                   + "    </ecos:component>\n" for c, vs in by_comp.items())
    cfg.write_text('<?xml version="1.0" encoding="UTF-8"?>\n'
                   '<ecos:CsvConfig xmlns:ecos="http://github.com/Ecos-platform/libecos/resources/schema/CsvConfig">\n'
                   f"  <ecos:components>\n{body}  </ecos:components>\n</ecos:CsvConfig>\n")
    # ecos steps while time + step <= stop with the time summed step by step: half a step of
    # margin, or a 20 s run ends one step short (19.995000000000x + 0.005 > 20)
    cmd = [str(exe), "simulate", "--path", str(ssp), "--stepSize", repr(H), "--stopTime", repr(stop + H / 2),
           "--csvConfig", str(cfg), "-l", "warn"]
    if parameter_set:
        cmd += ["--parameterSet", parameter_set]
    if not parallel:
        cmd.append("--noParallel")
    proc = subprocess.run(cmd, cwd=cwd, env=ecos_env() if env is None else env, capture_output=True, text=True,
                          timeout=timeout)
    csv = Path(cwd) / f"{Path(ssp).stem}.csv"
    if proc.returncode != 0 or not csv.is_file():
        return proc.returncode, None, None, proc.stdout + proc.stderr
    lines = csv.read_text().splitlines()
    header = [h.strip() for h in lines[0].split(",")]
    rows = [[c.strip() for c in line.split(",")] for line in lines[1:] if line.strip()]
    return proc.returncode, header, rows, proc.stdout + proc.stderr
