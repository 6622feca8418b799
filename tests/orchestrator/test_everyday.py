"""Everyday use as a new user meets it: options where users put them, a missing package named
where the tool looked, and one convention for the units of a value in every interface."""

import math
import subprocess
import sys

import pytest

from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.engine import options
from antenna_testbed.orchestrator.engine.errors import UsageError
from antenna_testbed.orchestrator.frontends import cli


def test_global_options_are_taken_after_the_subcommand_too(fmus_dir, tmp_path):
    code = cli.main(["run", "small-step", "--stop-time", "0.1", "--fmus", str(fmus_dir), "--out", str(tmp_path),
                     "--quiet"])
    assert code == 0 and (tmp_path / "small-step.csv").is_file()
    # after the subcommand it wins over the same option before it
    code = cli.main(["--fmus", str(tmp_path / "nowhere"), "run", "small-step", "--stop-time", "0.1", "--fmus",
                     str(fmus_dir), "--out", str(tmp_path), "--quiet", "--force"])
    assert code == 0


def test_a_missing_package_names_where_the_tool_looked(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "antenna_testbed.orchestrator", "run", "small-step"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    line = proc.stderr.strip().splitlines()[-1]
    assert f"no system package at {tmp_path.resolve() / 'fmus' / 'testbed.ssp'}" in line
    assert f"from the folder {tmp_path.resolve()}" in line and "--fmus FOLDER" in line


class Quantity:
    """What options.value_of asks of a pint Quantity: ``to(unit)`` and ``magnitude``."""

    def __init__(self, magnitude, unit):
        self.magnitude, self.unit = magnitude, unit

    def to(self, unit):
        rates = {("radian/second", "degree/second"): 180 / math.pi, ("degree/second", "degree/second"): 1.0}
        if (self.unit, unit) not in rates:
            raise ValueError(f"cannot convert from {self.unit!r} to {unit!r}")
        return Quantity(self.magnitude * rates[(self.unit, unit)], unit)

    def __str__(self):
        return f"{self.magnitude} {self.unit}"


@pytest.mark.parametrize("value", [0.8, "0.8", "0.8 deg/s", "0.8deg/s", f"{0.8 * DEG!r} rad/s",
                                   Quantity(0.8, "degree/second"), Quantity(0.8 * DEG, "radian/second")])
def test_a_value_means_the_same_in_every_form(value):
    """A bare number is in the unit testbed list shows (deg/s for v_max), in --set, the API and sweeps;
    a unit given with it is used."""
    assert options.value_of("PositionController", "v_max", value) == pytest.approx(0.8 * DEG, rel=1e-12)


@pytest.mark.parametrize("value, fragment", [
    ("0.8 m/s", "the unit 'm/s' is not allowed; allowed: deg/s or rad/s"),
    (Quantity(0.8, "meter/second"), "allowed: a quantity in deg/s"),
    ("fast", "'fast' is not a number"),
    ("1_0", "'1_0' is not a number"),
    ("nan", "'nan' is not finite"),
])
def test_a_value_in_a_unit_of_another_kind_is_refused_naming_the_allowed_ones(value, fragment):
    with pytest.raises(UsageError, match=fragment):
        options.value_of("PositionController", "v_max", value)


def test_torque_units_are_read_however_the_product_is_written():
    assert options.value_of("Plant", "T_max", "12 N m") == options.value_of("Plant", "T_max", "12 N*m") == 12.0


def test_set_takes_a_unit(fmus_dir, tmp_path):
    code = cli.main(["--fmus", str(fmus_dir), "run", "large-step", "--stop-time", "0.2", "--set",
                     f"PositionController.v_max={0.8 * DEG!r} rad/s", "--out", str(tmp_path), "--quiet"])
    assert code == 0
    assert [p.name for p in tmp_path.glob("*.csv")] == ["large-step_PositionController.v_max=0.8.csv"]


def test_the_options_fmpy_users_know_run_the_same_run(fmus_dir, tmp_path):
    """--input-file, --output-file and --start-values, as fmpy's simulate names them, give the run
    that 'command FILE', --out/--name and --set give."""
    import pandas as pd

    command = tmp_path / "in.csv"
    command.write_text("t,v\n0,0\n1,0.02\n")
    ours = cli.main(["--fmus", str(fmus_dir), "run", "command", str(command), "--set", "RateLoop.k_rate=0.9",
                     "--stop-time", "0.5", "--out", str(tmp_path / "a"), "--name", "mine", "--quiet"])
    fmpy_like = cli.main(["run", "--fmus", str(fmus_dir), "--input-file", str(command), "--start-values",
                          "RateLoop.k_rate", "0.9", "--stop-time", "0.5", "--output-file", str(tmp_path / "b" / "mine.csv"),
                          "--quiet"])
    assert ours == fmpy_like == 0
    assert pd.read_csv(tmp_path / "a" / "mine.csv").equals(pd.read_csv(tmp_path / "b" / "mine.csv"))


@pytest.mark.parametrize("argv, fragment", [
    (["run", "small-step", "--input-file", "x.csv"], "--input-file x.csv gives the command"),
    (["run", "small-step", "--output-file", "r.txt"], "allowed: a file name ending .csv or .parquet"),
    (["run", "small-step", "--output-file", "r.csv", "--name", "n"], "allowed: without --name"),
    (["run", "small-step", "--start-values", "RateLoop.k_rate"], "expected pairs of COMPONENT.PARAM VALUE"),
    (["run"], "run needs a scenario"),
])
def test_the_fmpy_named_options_refuse_what_does_not_fit(fmus_dir, argv, fragment, capsys):
    assert cli.main(["--fmus", str(fmus_dir), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0]


def test_the_api_reads_a_bare_number_as_the_command_line_does(fmus_dir, tmp_path):
    """api.run({"PositionController.v_max": 0.8}) is 0.8 deg/s, as --set PositionController.v_max=0.8
    is: before, the API took it as 0.8 rad/s (45.8 deg/s), with no warning."""
    from antenna_testbed.orchestrator.frontends import api

    ssp = fmus_dir / "testbed.ssp"
    by_api = api.run("large-step", {"PositionController.v_max": 0.8}, system=ssp, stop_time=2.0)
    with_unit = api.run("large-step", {"PositionController.v_max": "0.8 deg/s"}, system=ssp, stop_time=2.0)
    assert by_api.params["PositionController"]["v_max"] == pytest.approx(0.8 * DEG, rel=1e-12)
    assert cli.main(["--fmus", str(fmus_dir), "run", "large-step", "--stop-time", "2", "--set",
                     "PositionController.v_max=0.8", "--out", str(tmp_path), "--quiet"]) == 0
    import pandas as pd

    by_cli = pd.read_csv(tmp_path / "large-step_PositionController.v_max=0.8.csv")
    rate = by_api.to_dataframe()["Plant.antenna_rate"].to_numpy()
    assert abs(rate).max() < 0.81                                   # deg/s: the limit held
    assert by_cli["Plant.antenna_rate"].to_numpy() == pytest.approx(rate, rel=1e-12, abs=1e-15)   # CSV digits
    assert (with_unit.to_dataframe().to_numpy() == by_api.to_dataframe().to_numpy()).all()


def test_a_run_prints_in_one_short_line(fmus_dir, tmp_path):
    from antenna_testbed.orchestrator.frontends import api

    run = api.run("small-step", system=fmus_dir / "testbed.ssp", stop_time=0.1, save_to=tmp_path)
    text = repr(run)
    assert text == f"<Run small-step: gauss-seidel, 21 samples, {run.path}>" and len(text) < 200
