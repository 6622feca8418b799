"""The packages with the LQG rate controller and the Wind (fmus/testbed-lqg.ssp, issue 12) in other masters.

libcosim's fixed-step algorithm is Jacobi only. The LQG as ``testbed build`` builds it is unstable under Jacobi
coupling, and no run-time value of the package changes that (its design is built into LQGRateLoop.fmu); the
Jacobi-stable LQG is the same package with the FMU rebuilt on ``components.cores.parameters.JACOBI_STABLE_LQG``
(``python -m antenna_testbed.orchestrator.engine.system fmus/testbed-lqg.ssp COPY --design ...``, docs/LQG.md).
"""

import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from interop_helpers import H, POSITIONS, TOL_DEG, libcosim_run, max_diff_deg, orchestrator_run, step_input
from antenna_testbed.components.design import lqg_design
from antenna_testbed.components.cores.parameters import JACOBI_STABLE_LQG, SAMPLE_TIME, by_component
from antenna_testbed.components.cores.wiring import LQG_WIND
from antenna_testbed.orchestrator.engine.master import Master
from antenna_testbed.orchestrator.engine.system import NS, derive_ssp, read_ssp

OBSERVED = [("Plant", v) for v in POSITIONS] + [("LQGRateLoop", "torque_command"), ("Wind", "disturbance_torque")]


@pytest.fixture(scope="module")
def lqg_jacobi_ssp(lqg_ssp, tmp_path_factory):
    """testbed-lqg.ssp with LQGRateLoop rebuilt on the Jacobi-stable design and the 0.02 deg step as a start
    value: a package a tool that takes values only from the package runs as it is."""
    _, _, command = step_input("small-step")
    return derive_ssp(lqg_ssp, tmp_path_factory.mktemp("lqg_jacobi") / "lqg-jacobi.ssp", name="jacobi-stable",
                      designs={"LQGRateLoop": by_component(JACOBI_STABLE_LQG)},
                      start_values={"PositionController": {"position_command": command}})


def test_the_rebuilt_fmu_carries_the_jacobi_stable_design(lqg_ssp, lqg_jacobi_ssp, tmp_path):
    designs = {}
    for name, ssp in (("default", lqg_ssp), ("jacobi", lqg_jacobi_ssp)):
        with zipfile.ZipFile(ssp) as z:
            fmu = zipfile.ZipFile(z.extract("resources/LQGRateLoop.fmu", tmp_path / name))
        package = fmu.read("resources/slavemodule.txt").decode().strip()[:-len("_fmu")]
        namespace = {}
        exec(fmu.read(f"resources/{package}/cores/_design.py").decode(), namespace)
        designs[name] = namespace["DESIGN"]
    assert designs["default"] == lqg_design.design()
    assert designs["jacobi"] == lqg_design.design(by_component(JACOBI_STABLE_LQG))
    assert designs["jacobi"]["K"] == designs["default"]["K"]              # the same LQR gain, a slower filter
    assert designs["jacobi"]["L"][-1] < 0.1 * designs["default"]["L"][-1]
    assert read_ssp(lqg_jacobi_ssp).guids["LQGRateLoop"] != read_ssp(lqg_ssp).guids["LQGRateLoop"]


def test_libcosim_runs_the_jacobi_stable_lqg_package_as_the_orchestrators_jacobi_master(lqg_jacobi_ssp):
    """libcosim from the package alone (its parameter sets, the step as a start value, the Wind's default gusts)
    against the orchestrator's Jacobi master on the same package: the same numbers, the LQG and the Wind too."""
    stop, _, command = step_input("small-step")
    theirs, slaves = libcosim_run(lqg_jacobi_ssp, stop, observe=OBSERVED)
    assert slaves == sorted(LQG_WIND.order)
    ours = orchestrator_run(lqg_jacobi_ssp, "small-step", {}, algorithm="jacobi")
    for var in POSITIONS:
        assert max_diff_deg(theirs[f"Plant.{var}"], ours[f"Plant.{var}"]) <= TOL_DEG, var
    assert np.array_equal(theirs["Wind.disturbance_torque"], ours["Wind.disturbance_torque"])
    assert np.array_equal(theirs["LQGRateLoop.torque_command"][1:], ours["LQGRateLoop.torque_command"][1:])
    y = ours["Plant.antenna_position"]
    assert abs(np.mean(y[-int(1.0 / H):]) - command) < 0.2 * command        # it holds the step in the gusts
    assert np.max(np.abs(y)) < 2 * command


def test_the_lqg_package_as_built_runs_away_in_libcosim(lqg_ssp):
    """testbed-lqg.ssp as built, under libcosim's Jacobi coupling: the loop is unstable (the orchestrator's
    Jacobi master stops such a run; libcosim runs on, held only by the torque limit)."""
    stop, _, command = step_input("small-step")
    out, _ = libcosim_run(lqg_ssp, 1.0, {("PositionController", "position_command"): command},
                          [("Plant", "antenna_position"), ("Plant", "antenna_rate")])
    assert np.max(np.abs(out["Plant.antenna_position"] - command)) > 20 * command
    with Master(lqg_ssp) as m:                                              # dependency order: it holds
        n = int(round(stop / SAMPLE_TIME))
        res = m.run(stop, {"position_command": np.full(n + 1, command)})
    assert np.max(np.abs(res["Plant.antenna_position"] - command)) < 1.2 * command


def test_omsimulators_annotation_and_the_declared_dependencies_give_the_wirings_order(lqg_ssp):
    """OMSimulator takes its master from the first annotation and orders the FMUs by their declared
    dependencies; the orchestrator's dependency-ordered master orders them from the same declarations: the
    order of components.cores.wiring.LQG_WIND."""
    with zipfile.ZipFile(lqg_ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    first = root.find("ssd:System/ssd:Annotations/ssc:Annotation", NS)
    assert first.get("type") == "org.openmodelica"
    master = first.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS)
    assert float(master.get("stepSize")) == SAMPLE_TIME
    with Master(lqg_ssp) as m:
        sources = [a for a, *_ in m.order]
        assert sorted(tuple(c[:4]) for c in m.order) == sorted(LQG_WIND.links)
    order = list(dict.fromkeys(sources))
    # the two sources without feedthrough first (in either order), then the controllers in the wiring's order
    assert set(order[:2]) == {"Wind", "Plant"}
    assert order[2:] == [c for c in LQG_WIND.order if c not in ("Wind", "Plant")]
