"""The system in Ecos (PyPI ecospy): its command-line simulator, a C++ host with no Python of its own.

The FMUs embed a Python interpreter (pythonfmu); their binary loads the libpython they
were built with by itself. The ecos process gets nothing in its environment but, for
the ecos binaries themselves, libtbb.so.12 (PyPI tbb) on LD_LIBRARY_PATH: no
LD_PRELOAD, no PYTHONHOME, no PYTHONPATH, no virtual environment. The FMUs import
only the standard library and the package each carries.

Ecos is Jacobi only and, like libcosim, propagates the initial values before the
first step. It writes its CSV with std::to_string (six decimals, in rad), so the
command-line run is compared digit for digit at that resolution; the same engine
in process (ecospy's libecosc) is compared at 1e-9 deg.
"""

import numpy as np
import pytest

from antenna_testbed.components.cores.units import DEG

from interop_helpers import (H, POSITIONS, TOL_DEG, ecos_binary, ecos_cli, import_ecospy, jacobi_stable,
                             max_diff_deg, orchestrator_run, step_input)
from antenna_testbed.orchestrator.engine.system import derive_ssp


def step_package(ssp, name, folder):
    """The package with the Jacobi-stable set and the step command as a start value, one set named."""
    _, _, command = step_input(name)
    return derive_ssp(ssp, folder / f"{name}.ssp", jacobi_stable(), name="jacobi-stable",
                      start_values={"PositionController": {"position_command": command}})


@pytest.mark.parametrize("name", ["small-step", "large-step"])
def test_ecos_command_line_run_equals_the_jacobi_master_digit_for_digit(ssp, tmp_path, name):
    exe = ecos_binary(tmp_path)
    pkg = step_package(ssp, name, tmp_path)
    stop, _, command = step_input(name)
    variables = [("Plant", v) for v in POSITIONS]
    rc, header, rows, log = ecos_cli(exe, pkg, stop, tmp_path, variables, parameter_set="jacobi-stable")
    assert rc == 0, log
    assert header[:2] == ["iterations", "time"]
    n = int(round(stop / H))
    assert len(rows) == n + 1 and rows[-1][0] == str(n)
    ours = orchestrator_run(ssp, name, jacobi_stable())
    for comp, var in variables:
        col = header.index(f"{comp}::{var}[REAL]")
        theirs = [r[col] for r in rows]
        mine = [f"{x:f}" for x in ours[f"{comp}.{var}"]]   # std::to_string is printf's %f
        bad = [k for k, (a, b) in enumerate(zip(theirs, mine)) if a != b]
        assert not bad, f"{var}: first differing row {bad[0]}: ecos {theirs[bad[0]]}, orchestrator {mine[bad[0]]}"
    # the record moved by far more than its resolution (1e-6 rad)
    assert float(rows[-1][header.index("Plant::antenna_position[REAL]")]) > 0.9 * command - 1e-6


def test_ecos_single_threaded_and_parallel_runs_agree(ssp, tmp_path):
    exe = ecos_binary(tmp_path)
    pkg = step_package(ssp, "small-step", tmp_path)
    stop, _, _ = step_input("small-step")
    variables = [("Plant", "antenna_position"), ("RateLoop", "torque_command")]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    rc1, _, par, log1 = ecos_cli(exe, pkg, stop, tmp_path / "a", variables, "jacobi-stable", parallel=True)
    rc2, _, seq, log2 = ecos_cli(exe, pkg, stop, tmp_path / "b", variables, "jacobi-stable", parallel=False)
    assert rc1 == 0 and rc2 == 0, log1 + log2
    assert par == seq


def test_without_the_parameter_set_ecos_runs_the_papers_gain_and_oscillates(ssp, tmp_path):
    """ecos applies a package's parameter sets only when one is named (--parameterSet): without it
    the FMUs' own start values hold, the paper's k_rate = 1.2 among them, and the Jacobi-coupled
    loop oscillates by itself (no command is applied either) by about a degree."""
    exe = ecos_binary(tmp_path)
    pkg = step_package(ssp, "small-step", tmp_path)
    stop, _, _ = step_input("small-step")
    rc, header, rows, log = ecos_cli(exe, pkg, stop, tmp_path, [("Plant", "antenna_position")])
    assert rc == 0, log
    y = np.array([float(r[header.index("Plant::antenna_position[REAL]")]) for r in rows]) / DEG
    assert len(y) == int(round(stop / H)) + 1
    assert np.max(np.abs(y[:20])) < 1e-3 and np.max(np.abs(y[-int(1.0 / H):])) > 0.5


@pytest.mark.parametrize("name", ["small-step", "large-step"])
def test_the_ecos_engine_in_process_equals_the_jacobi_master(ssp, tmp_path, name):
    """ecospy's libecosc (the engine behind the command line) at full precision, 1e-9 deg."""
    EcosSimulation = import_ecospy().EcosSimulation

    pkg = step_package(ssp, name, tmp_path)
    stop, _, _ = step_input(name)
    n = int(round(stop / H))
    rec = {v: np.empty(n + 1) for v in POSITIONS}
    sim = EcosSimulation(step_size=H, ssp_path=str(pkg))
    try:
        assert sim.init(parameter_set="jacobi-stable")
        for k in range(n + 1):
            for v in POSITIONS:
                rec[v][k] = sim.get_real(f"Plant::{v}")
            if k < n:
                sim.step()
        sim.terminate()
    finally:
        sim.free()
    ours = orchestrator_run(ssp, name, jacobi_stable())
    for v in POSITIONS:
        assert max_diff_deg(rec[v], ours[f"Plant.{v}"]) <= TOL_DEG, v
