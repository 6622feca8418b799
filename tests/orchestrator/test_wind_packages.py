"""The packages with the Wind (issue 12, phase 2): fmus/testbed-wind.ssp (the paper's loop) and fmus/testbed-lqg.ssp
(the LQG rate controller) from the wiring data, the wind-gusts scenario on them and on the default package, and their
co-simulation against the plain-Python loop (components.cores.loop.ClosedLoop on components.cores.wiring.WIND and LQG_WIND)."""

import json
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd, read_ssv

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.design import lqg_design
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.components.cores.wiring import LQG_WIND, TESTBED, WIND
from antenna_testbed.orchestrator.frontends import api
from antenna_testbed.orchestrator.studies import scenarios
from antenna_testbed.orchestrator.frontends.cli import main
from antenna_testbed.orchestrator.engine.errors import MasterError
from antenna_testbed.orchestrator.engine.system import NS, PACKAGES, read_ssp

WIRINGS = {"testbed-wind.ssp": WIND, "testbed-lqg.ssp": LQG_WIND}
PLANT = ("antenna_position", "encoder_position", "antenna_rate", "motor_rate", "motor_current_1")


def test_build_writes_the_default_package_and_the_two_with_the_wind():
    assert PACKAGES == {"testbed.ssp": TESTBED, **WIRINGS}


@pytest.mark.parametrize("name", ["testbed.ssp", "testbed-wind.ssp", "testbed-lqg.ssp"])
def test_each_package_holds_its_wirings_components_links_and_parameter_sets(fmus_dir, name):
    wiring = PACKAGES[name]
    ssp = fmus_dir / name
    system = read_ssp(ssp)
    assert list(system.components) == list(wiring.order)
    assert sorted(system.connections) == sorted(wiring.links)
    assert system.inputs == [("position_command", "rad", "PositionController", "position_command")]
    for comp in wiring.order:
        assert system.parameters[comp] == parameters.defaults(comp), comp
    # SSP 1.0 schema, the parameter sets named "default", OMSimulator's annotation first, the GUIDs
    ssd = read_ssd(str(ssp), validate=True)
    assert sorted(c.name for c in ssd.system.elements) == sorted(wiring.order)
    for comp in wiring.order:
        assert read_ssv(str(ssp), resource=f"resources/{comp}.ssv", validate=True).name == "default"
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    first = root.find("ssd:System/ssd:Annotations/ssc:Annotation", NS)
    assert first.get("type") == "org.openmodelica"
    assert set(system.guids) == set(wiring.order)
    description = root.find("ssd:System", NS).get("description")
    assert ("gust torque" in description) == ("Wind" in wiring.order)
    assert ("LQG" in description) == ("LQGRateLoop" in wiring.order)


def test_the_default_package_is_the_four_fmus_as_before(ssp):
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
        assert sorted(n for n in z.namelist() if n.endswith(".fmu")) == sorted(
            f"resources/{c}.fmu" for c in ("Plant", "RateLoop", "PositionController", "Backlash"))
    assert root.find("ssd:System", NS).get("description") == (
        "Azimuth servo of the JPL array-antenna test bed (IPN PR 42-157): plant, rate loop, position controller and "
        "backlash controller, sampled at 5 ms")


@pytest.mark.parametrize("name", ["testbed-wind.ssp", "testbed-lqg.ssp"])
@pytest.mark.parametrize("wind", [{}, {"mean_speed": 20.0, "seed": 3}])
def test_the_fmus_of_a_wind_package_equal_the_plain_python_loop_bit_for_bit(fmus_dir, name, wind):
    """The dependency-ordered master on the package's FMUs against ClosedLoop on its wiring: every plant
    output and the wind torque, sample by sample, the same bits."""
    params = {"Wind": wind} if wind else {}
    run = api.run("wind-gusts", params, system=fmus_dir / name, stop_time=15.0)
    loop = lqg_design.closed_loop(params, wiring=WIRINGS[name])
    out = loop.run([0.0] * len(run.time))
    for col in PLANT:
        assert np.array_equal(run[f"Plant.{col}"], np.array([o[col] for o in out])), col
    assert np.array_equal(run["Wind.disturbance_torque"], np.array([o["disturbance_torque"] for o in out]))
    rate = "LQGRateLoop" if "LQGRateLoop" in WIRINGS[name].order else "RateLoop"
    assert np.array_equal(run[f"{rate}.torque_command"], np.array([o["torque_command"] for o in out]))
    assert np.max(np.abs(run["Plant.antenna_position"])) > 1e-3 * DEG * (0.3 if rate == "LQGRateLoop" else 1.0)


@pytest.mark.parametrize("step", [None, 0.001])
def test_wind_gusts_on_the_default_package_drives_the_wind_core_with_the_fmus_numbers(fmus_dir, step):
    """testbed.ssp has no Wind FMU: the scenario drives Plant.disturbance_torque from the Wind core, with the
    --set values of the Wind, and the run is testbed-wind.ssp's, bit for bit (at 1 ms steps too: the core's
    5 ms samples held between, as the FMU holds them)."""
    params = {"Wind": {"mean_speed": 14.0, "seed": 5}}
    stop = 3.0 if step else 10.0
    core = api.run("wind-gusts", params, system=fmus_dir / "testbed.ssp", stop_time=stop, step_size=step)
    fmu = api.run("wind-gusts", params, system=fmus_dir / "testbed-wind.ssp", stop_time=stop, step_size=step)
    assert np.array_equal(core["Plant.disturbance_torque"], fmu["Wind.disturbance_torque"])
    for col in PLANT:
        assert np.array_equal(core[f"Plant.{col}"], fmu[f"Plant.{col}"]), col
    assert core.figures() == fmu.figures()
    other = api.run("wind-gusts", {"Wind": {"mean_speed": 14.0, "seed": 6}}, system=fmus_dir / "testbed.ssp",
                    stop_time=1.0)
    assert not np.array_equal(other["Plant.disturbance_torque"], core["Plant.disturbance_torque"][:len(other.time)])


def test_a_run_of_the_wind_core_says_so_in_its_sidecar(fmus_dir, tmp_path):
    code = main(["--fmus", str(fmus_dir), "run", "wind-gusts", "--stop-time", "2", "--set", "Wind.mean_speed=7",
                 "--out", str(tmp_path), "--quiet"])
    assert code == 0
    side = json.loads((tmp_path / "wind-gusts_Wind.mean_speed=7.json").read_text())["settings"]
    driven = side["driven_by_cores"]["Plant.disturbance_torque"]
    assert driven["core"] == "components.cores.wind.Wind"
    assert driven["parameters"] == parameters.with_defaults("Wind", {"mean_speed": 7.0})
    assert "Wind core" in side["description"]
    assert "Wind" not in side["parameters"]          # no Wind FMU ran


def test_testbed_run_wind_gusts_on_the_lqg_package_ends_with_the_figures_of_a_hold(lqg_ssp, fmus_dir, tmp_path,
                                                                                     capsys):
    code = main(["--fmus", str(fmus_dir), "run", "wind-gusts", "--system", str(lqg_ssp), "--out", str(tmp_path),
                 "--quiet"])
    out = capsys.readouterr().out
    assert code == 0, out
    figures = {}
    for line in out.splitlines()[1:]:
        label, value = line.strip().rsplit("  ", 1)
        figures[label.strip()] = float(value.split()[0])
    proportional = api.run("wind-gusts", system=fmus_dir / "testbed-wind.ssp").figures()
    p = {label: value for label, value, _ in proportional}
    for label in ("RMS servo error after 10 s", "peak servo error after 10 s"):
        assert 0.0 < figures[label] < 0.5 * p[label], label         # the target: at most half
    assert figures["largest error |command - position|"] >= figures["peak servo error after 10 s"]
    side = json.loads((tmp_path / "wind-gusts_testbed-lqg.json").read_text())["settings"]   # named after the package
    assert "LQGRateLoop" in side["parameters"] and "Wind" in side["parameters"]


@pytest.mark.parametrize("package, params, scenario, fragment", [
    ("testbed-lqg.ssp", {"RateLoop": {"k_rate": 0.3}}, "small-step", "unknown component(s) RateLoop: not in"),
    ("testbed-lqg.ssp", {"LQGDesign": {"rate_weight": 1.0}}, "small-step", "LQGDesign's values are build-time"),
    ("testbed.ssp", {"Wind": {"seed": 2}}, "small-step", "the Wind FMU is in testbed-wind.ssp and testbed-lqg.ssp"),
    ("testbed-wind.ssp", {}, "disturbance-step", "input 'Plant.disturbance_torque' is fed by Wind.disturbance_torque"),
    ("testbed.ssp", {"Wind": {"f_min": 60.0}}, "wind-gusts", "Wind.f_max = 50.0 Hz must exceed Wind.f_min = 60.0 Hz"),
])
def test_a_scenario_or_value_the_package_cannot_take_is_refused_with_the_reason(fmus_dir, package, params, scenario,
                                                                               fragment):
    with pytest.raises((MasterError, scenarios.ScenarioError)) as err:
        api.run(scenario, params, system=fmus_dir / package, stop_time=0.1)
    assert fragment in str(err.value)


def test_the_rate_loop_of_the_lqg_package_is_driven_through_its_own_cut(lqg_ssp):
    """A rate-loop frequency response on testbed-lqg.ssp cuts PositionController -> LQGRateLoop and drives
    LQGRateLoop.rate_command: the LQG loop's static gain 1, at the proportional loop's bandwidth (docs/LQG.md)."""
    low = api.frequency_response("rate", [1.0], params={"Plant": {"encoder_resolution": 0.0},
                                                        "Wind": {"turbulence_intensity": 0.0, "mean_speed": 0.0}},
                                 system=lqg_ssp)
    assert abs(low.gains[0]) == pytest.approx(1.0, abs=2e-3)
    s, _ = scenarios.bind(scenarios.sine(5.0, 1e-3, 1.0, rate_loop=True), read_ssp(lqg_ssp).components)
    assert s.input == "LQGRateLoop.rate_command"
    assert s.disconnect == (("PositionController", "rate_command", "LQGRateLoop", "rate_command"),)
