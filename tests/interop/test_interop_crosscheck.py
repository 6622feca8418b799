"""testbed crosscheck: results in the layout of the FMI cross-check rules, checked with fmpy's own
cross-check validator and reproduced by fmpy.simulate_fmu as a cross-check importer runs them."""

import json

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
from fmpy.util import read_csv, read_ref_opt_file

from antenna_testbed.components.cores.parameters import COMPONENTS
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.frontends import cli
from antenna_testbed.orchestrator.studies import scenarios
from antenna_testbed.orchestrator.frontends.crosscheck import PLATFORM, TOOL
from antenna_testbed.orchestrator.engine.export import VERSION
from antenna_testbed.orchestrator.engine.master import Master


@pytest.fixture(scope="module")
def exported(fmus_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("cc")
    assert cli.main(["--fmus", str(fmus_dir), "crosscheck", "small-step", "--stop-time", "1.0", "--out", str(out)]) == 0
    return out


def model_dir(root, model):
    return root / "fmus" / "2.0" / "cs" / PLATFORM / TOOL / VERSION / model


@pytest.mark.parametrize("model", COMPONENTS)
def test_fmpys_cross_check_validator_finds_no_problem(exported, model):
    assert validate_test_fmu(str(model_dir(exported, model))) == []


@pytest.mark.parametrize("model", COMPONENTS)
def test_a_cross_check_importer_reproduces_each_reference_exactly(exported, model):
    d = model_dir(exported, model)
    opts = read_ref_opt_file(str(d / f"{model}_ref.opt"))
    ref = read_csv(str(d / f"{model}_ref.csv"))
    inputs = read_csv(str(d / f"{model}_in.csv"))
    res = simulate_fmu(str(d / f"{model}.fmu"), start_time=opts["StartTime"], stop_time=opts["StopTime"],
                       output_interval=opts["StepSize"], input=inputs, output=list(ref.dtype.names[1:]))
    assert len(res) == len(ref) == 201
    for name in ref.dtype.names[1:]:
        assert np.array_equal(res[name], ref[name]), name
    assert any(np.ptp(ref[n]) > 0 for n in ref.dtype.names[1:]), "a reference that never moves checks nothing"


def test_the_plant_alone_with_the_inputs_the_master_set_reproduces_the_system_run(exported):
    """The plant has no direct feedthrough: its outputs in the system run and alone (fmpy, as an
    importer that follows the rules runs it, on the inputs the master set) are the same numbers."""
    alone = read_csv(str(model_dir(exported, "Plant") / "Plant_ref.csv"))
    system = read_csv(str(exported / "testbed" / "testbed_ref.csv"))
    for name in alone.dtype.names[1:]:
        assert np.array_equal(alone[name], system[f"Plant.{name}"]), name
    assert np.ptp(alone["antenna_position"]) > 0


def test_the_system_reference_is_the_run_in_si_units_with_a_units_sidecar(exported, ssp):
    d = exported / "testbed"
    ref = read_csv(str(d / "testbed_ref.csv"))
    s = scenarios.get("small-step")
    t, u = s.samples(1.0)
    with Master(ssp) as m:
        res = m.run(1.0, {s.input: u})
    assert np.array_equal(ref["time"], res.time)
    for col in res.columns:
        assert np.array_equal(ref[col], res[col]), col
    header = (d / "testbed_ref.csv").read_text().splitlines()[0]
    assert "deg" not in header and "[" not in header
    side = json.loads((d / "testbed_ref.json").read_text())
    enc = side["units"]["Plant.encoder_position"]
    assert enc["unit"] == "rad" and enc["display_unit"] == "deg" and enc["factor"] == pytest.approx(1 / DEG)
    assert side["units"]["RateLoop.torque_command"]["unit"] == "N.m"
    inp = read_csv(str(d / "testbed_in.csv"))
    assert np.array_equal(inp["position_command"], u)
    assert read_ref_opt_file(str(d / "testbed_ref.opt"))["StepSize"] == 0.005


def test_with_set_values_the_exported_fmu_carries_them_as_its_start_values(fmus_dir, tmp_path):
    """An importer that follows the cross-check rules sets no parameters: the RateLoop of a run with
    --set RateLoop.k_rate=0.3 is exported rebuilt with k_rate = 0.3 as its start value."""
    from fmpy import read_model_description

    out = tmp_path / "cc"
    argv = ["--fmus", str(fmus_dir), "crosscheck", "small-step", "--stop-time", "0.5", "--master", "jacobi",
            "--set", "RateLoop.k_rate=0.3", "--out", str(out)]
    assert cli.main(argv) == 0
    d = model_dir(out, "RateLoop")
    side = json.loads((d / "RateLoop_ref.json").read_text())
    assert side["settings"]["master"] == "jacobi"
    assert side["settings"]["start_values"] == {"k_rate": 0.3}
    assert "`k_rate` = 0.3" in (d / "ReadMe.md").read_text()
    md = read_model_description(str(d / "RateLoop.fmu"))
    assert {v.name: v.start for v in md.modelVariables}["k_rate"] == "0.3"
    assert md.guid != read_model_description(str(fmus_dir / "RateLoop.fmu")).guid    # a build of its own
    ref = read_csv(str(d / "RateLoop_ref.csv"))
    res = simulate_fmu(str(d / "RateLoop.fmu"), stop_time=0.5, output_interval=0.005,
                       input=read_csv(str(d / "RateLoop_in.csv")))          # no start values given
    assert np.array_equal(res["torque_command"], ref["torque_command"])
    # the other FMUs are the package's own (their parameters are at the defaults)
    plant = read_model_description(str(model_dir(out, "Plant") / "Plant.fmu"))
    assert plant.guid == read_model_description(str(fmus_dir / "Plant.fmu")).guid
    # an existing export is kept unless --force
    assert cli.main(argv) == cli.EXIT_USAGE
    assert cli.main(argv + ["--force"]) == 0
