"""The system in the Open Simulation Platform's libcosim (PyPI libcosimpy), against the orchestrator.

libcosim's fixed-step algorithm is Jacobi only, so the runs use the Jacobi-stable
parameter set (components.cores.parameters.JACOBI_STABLE). libcosim propagates the
initial values through the feedthrough chain before the first step (N iterations
in initialization mode); the orchestrator's Jacobi mode makes the same start with
one exchange in dependency order (docs/INTEROP.md, "The Jacobi start").
"""

import zipfile

import numpy as np
import pytest

from interop_helpers import (H, POSITIONS, TOL_DEG, jacobi_stable, libcosim_run, max_diff_deg, orchestrator_run,
                             step_input)
from antenna_testbed.orchestrator.engine.system import OSP_CONFIG, derive_ssp

OBSERVED = [("Plant", v) for v in POSITIONS] + [("PositionController", "rate_command"),
                                                ("RateLoop", "torque_command")]


def libcosim_step(source, name, params, osp_config=False):
    """libcosim on a step scenario: the command and the parameters as initial values."""
    stop, _, command = step_input(name)
    initial = {("PositionController", "position_command"): command}
    for comp, values in params.items():
        for var, value in values.items():
            initial[(comp, var)] = value
    out, slaves = libcosim_run(source, stop, initial, OBSERVED, osp_config=osp_config)
    assert slaves == ["Backlash", "Plant", "PositionController", "RateLoop"]
    return out


@pytest.mark.parametrize("name", ["small-step", "large-step"])
def test_libcosim_from_the_ssp_equals_the_orchestrators_jacobi_mode(ssp, name):
    params = jacobi_stable()
    cosim = libcosim_step(ssp, name, params)
    ours = orchestrator_run(ssp, name, params)
    assert np.allclose(cosim["time"], ours["time"], rtol=0, atol=1e-12)
    for var in POSITIONS:
        col = f"Plant.{var}"
        assert max_diff_deg(cosim[col], ours[col]) <= TOL_DEG, col
    # the loop really moved: the comparison is not of two resting systems
    stop, _, command = step_input(name)
    assert abs(ours["Plant.antenna_position"][-1] - command) < 0.1 * command
    # and the controllers' outputs, read after each step, are the same numbers too
    for col in ("PositionController.rate_command", "RateLoop.torque_command"):
        assert np.array_equal(cosim[col][1:], ours[col][1:]), col


def test_libcosim_from_the_osp_system_structure_file(ssp, tmp_path):
    """The package's resources/OspSystemStructure.xml loads in libcosim and gives the same run."""
    with zipfile.ZipFile(ssp) as z:
        z.extractall(tmp_path)
    params = jacobi_stable()
    osp = libcosim_step(tmp_path / OSP_CONFIG, "small-step", params, osp_config=True)
    ours = orchestrator_run(ssp, "small-step", params)
    for var in POSITIONS:
        assert max_diff_deg(osp[f"Plant.{var}"], ours[f"Plant.{var}"]) <= TOL_DEG


def test_libcosim_takes_parameters_and_the_command_from_the_package(ssp, tmp_path):
    """A package whose parameter sets carry the Jacobi-stable gain and the step: no API calls needed."""
    stop, _, command = step_input("small-step")
    derived = derive_ssp(ssp, tmp_path / "small-step.ssp", jacobi_stable(), name="jacobi-stable",
                         start_values={"PositionController": {"position_command": command}})
    out, _ = libcosim_run(derived, stop, observe=[("Plant", v) for v in POSITIONS])
    ours = orchestrator_run(ssp, "small-step", jacobi_stable())
    for var in POSITIONS:
        assert max_diff_deg(out[f"Plant.{var}"], ours[f"Plant.{var}"]) <= TOL_DEG


def test_with_the_papers_gain_libcosim_runs_the_loop_unstable(ssp):
    """The paper's k_rate = 1.2 is beyond the Jacobi limit (0.966): in libcosim the 0.02 deg step
    ends in an oscillation of about a degree, held only by the torque and rate limits, where the
    dependency-ordered master settles on the step."""
    stop, _, command = step_input("small-step")
    out, _ = libcosim_run(ssp, stop, {("PositionController", "position_command"): command},
                          [("Plant", "antenna_position")])
    y = out["Plant.antenna_position"]
    late = y[-int(0.5 / H):]
    assert np.max(np.abs(late - command)) > 20 * command
    ours = orchestrator_run(ssp, "small-step", {}, algorithm="gauss-seidel")
    assert np.max(np.abs(ours["Plant.antenna_position"][-int(0.5 / H):] - command)) < 0.1 * command


def test_two_executions_in_one_process_stay_independent(ssp):
    """Two libcosim executions of the same FMUs with different gains, one after the other and
    interleaved with the orchestrator in the same process: each equals its own reference."""
    a = libcosim_step(ssp, "small-step", {"RateLoop": {"k_rate": 0.3}})
    b = libcosim_step(ssp, "small-step", {"RateLoop": {"k_rate": 0.5}})
    a_again = libcosim_step(ssp, "small-step", {"RateLoop": {"k_rate": 0.3}})
    ref_b = orchestrator_run(ssp, "small-step", {"RateLoop": {"k_rate": 0.5}})
    assert np.array_equal(a["Plant.antenna_position"], a_again["Plant.antenna_position"])
    assert max_diff_deg(b["Plant.antenna_position"], ref_b["Plant.antenna_position"]) <= TOL_DEG
    assert max_diff_deg(a["Plant.antenna_position"], b["Plant.antenna_position"]) > 1e-6


def test_libcosim_at_a_1ms_base_step_equals_the_jacobi_master_at_1ms(ssp):
    """The FMUs take any step: at 1 ms libcosim runs the loop (the controllers still sample every
    5 ms) and agrees with the orchestrator's Jacobi master at the same step."""
    stop, _, command = step_input("small-step")
    observe = [("Plant", "antenna_position")]
    initial = {(comp, name): value for comp, values in jacobi_stable().items() for name, value in values.items()}
    theirs, _ = libcosim_run(ssp, stop, step=0.001, observe=observe,
                             initial={**initial, ("PositionController", "position_command"): command})
    ours = orchestrator_run(ssp, "small-step", jacobi_stable(), step=0.001)
    assert len(theirs["time"]) == int(round(stop / 0.001)) + 1
    assert max_diff_deg(theirs["Plant.antenna_position"], ours["Plant.antenna_position"]) < TOL_DEG
    assert ours["Plant.antenna_position"][-1] > 0.9 * command        # the loop moved: not a trivial run
