"""The Python API (orchestrator.frontends.api): what a script gets, and what it is refused."""

import io
import math
import os
import zipfile
from fractions import Fraction

import numpy as np
import pytest

from antenna_testbed.components.cores.parameters import ParameterError, defaults
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.frontends import api
from antenna_testbed.orchestrator.studies import scenarios
from antenna_testbed.orchestrator.engine import errors
from antenna_testbed.orchestrator.engine.errors import InputFileError, UsageError

IDEAL = {"Plant.encoder_resolution": 0.0}


def test_a_run_gives_the_figures_and_a_dataframe_in_the_units_of_the_result_files(ssp):
    run = api.run("small-step", IDEAL, system=ssp)
    figures = {label: (value, unit) for label, value, unit in run.figures()}
    assert figures["settling time, 2 % band"] == (pytest.approx(1.33, abs=0.01), "s")
    assert figures["overshoot"][0] == 0.0
    peak_rate = next(v for k, v in figures.items() if k.startswith("peak antenna rate"))
    assert 0 < peak_rate[0] < 1.4
    df = run.to_dataframe()
    assert df.attrs["units"]["Plant.antenna_position"] == "deg" and df.attrs["units"]["Plant.motor_current_1"] == "A"
    assert df.index[3] == 0.015                                      # the grid point, not 0.014999999999999999
    assert df["PositionController.position_command"].iloc[-1] == pytest.approx(0.02)
    si = run.to_dataframe(display_units=False)
    assert si["Plant.antenna_position"].iloc[-1] == pytest.approx(df["Plant.antenna_position"].iloc[-1] * DEG)


def test_parameter_values_flat_or_per_component_are_the_same_run(ssp):
    a = api.run("small-step", {"RateLoop.k_rate": 0.9}, system=ssp, stop_time=0.5)
    b = api.run("small-step", {"RateLoop": {"k_rate": 0.9}}, system=ssp, stop_time=0.5)
    c = api.run("small-step", system=ssp, stop_time=0.5)
    assert np.array_equal(a["Plant.antenna_position"], b["Plant.antenna_position"])
    assert not np.array_equal(a["Plant.antenna_position"], c["Plant.antenna_position"])


def test_runs_with_other_values_get_other_names_and_nothing_is_overwritten(ssp, tmp_path):
    s = scenarios.get("large-step")
    assert api.run_name(s) == "large-step"
    assert api.run_name(s, {"Backlash": {"mode": 2}}) == "large-step_Backlash.mode=2"
    assert api.run_name(s, {"PositionController": {"v_max": 1.0 * DEG}}, "jacobi", 0.001) == \
        "large-step_PositionController.v_max=1_jacobi_h=0.001"
    many = dict(list(defaults("Plant").items())[:12])
    assert api.run_name(s, system="fmus/testbed.ssp") == "large-step"
    assert api.run_name(s, {"Backlash": {"mode": 2}}, system="/elsewhere/testbed-lqg.ssp") == \
        "large-step_testbed-lqg_Backlash.mode=2"
    long = api.run_name(s, {"Plant": many})
    assert len(long) < 60 and long.startswith("large-step_12-changes-")
    assert long != api.run_name(s, {"Plant": {**many, "J_a": 2.0}})       # still apart
    run = api.run("small-step", system=ssp, stop_time=0.1, save_to=tmp_path)
    other = api.run("small-step", {"Backlash.mode": 2}, system=ssp, stop_time=0.1, save_to=tmp_path)
    assert run.path.name == "small-step.csv" and other.path.name == "small-step_Backlash.mode=2.csv"
    assert run.figures() and not run.in_file_only                   # a short streamed run stays in memory too
    # the same run again replaces its own result; another run under the name is refused, in one line
    again = api.run("small-step", system=ssp, stop_time=0.1, save_to=tmp_path)
    assert again.path == run.path and len(list(tmp_path.glob("small-step*.csv"))) == 2
    with pytest.raises(errors.TestbedError, match=r"small-step.csv, small-step.json already exist in .* from another "
                                                  r"run; pass --force to replace them, or give this run another name"):
        api.run("small-step", system=ssp, stop_time=0.2, save_to=tmp_path)


def test_a_command_profile_is_a_scenario(ssp):
    profile = api.command([0, 0.5, 0.5, 2.0], [0, 0, 0.01, 0.01], name="late-step")
    run = api.run(profile, IDEAL, system=ssp)
    command = run["PositionController.position_command"] / DEG
    assert command[int(0.495 / 0.005)] == 0.0 and command[int(0.5 / 0.005)] == pytest.approx(0.01)
    assert run.time[-1] == pytest.approx(2.0)
    assert abs(run["Plant.antenna_position"][-1] / DEG - 0.01) < 0.001


@pytest.mark.parametrize("call, error, fragment", [
    (lambda ssp: api.run("medium-step", system=ssp), errors.TestbedError, "unknown scenario 'medium-step'; allowed: small-step"),
    (lambda ssp: api.run("small-step", {"RateLoop.kp": 1}, system=ssp), ParameterError,
     "unknown parameter 'kp' of RateLoop; allowed: k_rate"),
    (lambda ssp: api.run("small-step", {"k_rate": 1}, system=ssp), UsageError, "expected 'COMPONENT.PARAM'"),
    (lambda ssp: api.run("small-step", {"RateLoop.k_rate": math.inf}, system=ssp), ParameterError, "not finite"),
    (lambda ssp: api.run("small-step", master="newton", system=ssp), UsageError, "master 'newton' is not allowed"),
    (lambda ssp: api.run("small-step", stop_time=-1, system=ssp), UsageError, "must be a positive number"),
    (lambda ssp: api.run("small-step", stop_time=True, system=ssp), UsageError, "stop time True must be"),
    (lambda ssp: api.run("small-step", {"RateLoop.k_rate": True}, system=ssp), ParameterError,
     "RateLoop.k_rate = True is a Boolean, not a number"),
    (lambda ssp: api.run("small-step", step_size="0.005", system=ssp), UsageError,
     "communication step '0.005' is not allowed; allowed: a number of seconds"),
    (lambda ssp: api.run("small-step", step_size=math.nan, system=ssp), errors.TestbedError, "communication step nan"),
    (lambda ssp: api.run("small-step", system=ssp.parent / "none.ssp"), errors.TestbedError, "none.ssp"),
    (lambda ssp: api.command([0, 2, 1], [0, 1, 1]), InputFileError, "time 1 s at point 2 comes before"),
    (lambda ssp: api.command([0, 1], [0, math.nan]), InputFileError, "point 1 (1 s, nan) is not finite"),
    (lambda ssp: api.command([0, 1, 1, 1], [0, 1, 2, 3]), InputFileError, "given three times"),
    (lambda ssp: api.frequency_response("speed", [1], system=ssp), UsageError, "loop 'speed' is not allowed"),
    (lambda ssp: api.frequency_response("rate", [10, 120], system=ssp), UsageError, "below the Nyquist frequency 100 Hz"),
    (lambda ssp: api.frequency_response("rate", [10], -1, system=ssp), UsageError, "amplitude -1 is not allowed"),
    (lambda ssp: api.run("small-step", params="RateLoop.k_rate=0.3", system=ssp), UsageError,
     "params 'RateLoop.k_rate=0.3' is not allowed; allowed: a dict of values in the unit testbed list shows (or "
     "with their unit: '0.8 deg/s'), {'RateLoop.k_rate': 0.3} or "
     "{'RateLoop': {'k_rate': 0.3}}"),
    (lambda ssp: api.run("small-step", params=[("RateLoop.k_rate", 0.3)], system=ssp), UsageError,
     "params [('RateLoop.k_rate', 0.3)] is not allowed; allowed: a dict of values in the unit testbed list"),
    (lambda ssp: api.run("small-step", {"RateLoop": [("k_rate", 0.3)]}, system=ssp), UsageError,
     "parameter 'RateLoop': expected 'COMPONENT.PARAM' or COMPONENT: {PARAM: value}"),
    (lambda ssp: api.run("small-step", system=123), UsageError,
     "system 123 is not allowed; allowed: the path of an SSP package (a str or a pathlib.Path)"),
    (lambda ssp: api.run("small-step", system=bytes(str(ssp), "utf-8")), UsageError,
     "system b'/"),
    (lambda ssp: api.run("small-step", system=ssp, stop_time=0.5, save_to=7), UsageError,
     "save_to 7 is not allowed; allowed: the path of a folder"),
    (lambda ssp: api.run("small-step", system=ssp, stop_time=0.1).save(7), UsageError,
     "folder 7 is not allowed; allowed: the path of a folder"),
    (lambda ssp: api.command("abc", "def"), UsageError,
     "command times 'abc' is not allowed; allowed: a sequence of numbers, s"),
    (lambda ssp: api.command([0, 1], ["a", "b"]), UsageError,
     "command values ['a', 'b'] is not allowed; allowed: a sequence of numbers, deg"),
    (lambda ssp: api.command([0, 1], [False, True]), UsageError, "command values [False, True] is not allowed"),
    (lambda ssp: api.sweep(42), UsageError,
     "spec 42 is not allowed; allowed: a dict of the keys of a sweep spec"),
    (lambda ssp: api.sweep({"scenario": "small-step", "grid": {"RateLoop.k_rate": [1.0]}}, fmus=ssp.parent,
                           workers="2"), UsageError, "workers '2' is not allowed; allowed: a whole number, 1 or more"),
    (lambda ssp: api.frequency_response("position", "1,2", system=ssp), UsageError,
     "frequencies '1,2' is not allowed; allowed: a sequence of frequencies, Hz"),
    (lambda ssp: api.frequency_response("rate", [10], "0.01", system=ssp), UsageError,
     "amplitude '0.01' is not allowed; allowed: a positive number"),
    (lambda ssp: api.frequency_response("rate", [10], True, system=ssp), UsageError, "amplitude True is not allowed"),
    (lambda ssp: api.frequency_response("rate", [10], system=ssp, periods=2.5), UsageError,
     "periods 2.5 is not allowed; allowed: a whole number, 1 or more"),
    (lambda ssp: api.frequency_response("rate", [10], system=ssp, discard=-1), UsageError,
     "discard -1 is not allowed; allowed: a number of seconds, 0 or more"),
    (lambda ssp: api.frequency_response("rate", [10], system=ssp, master="newton"), UsageError,
     "master 'newton' is not allowed"),
    (lambda ssp: api.run("small-step", stop_time=10**400, system=ssp), UsageError,
     "stop time (an integer of 401 digits) must be a positive number of seconds"),
])
def test_bad_input_is_refused_naming_the_value(ssp, call, error, fragment):
    with pytest.raises(error) as err:
        call(ssp)
    assert fragment in str(err.value)


def test_any_real_number_is_a_time_numpy_scalars_and_fractions_included(ssp):
    assert len(api.run("small-step", system=ssp, stop_time=np.int64(1)).time) == 201
    assert len(api.run("small-step", system=ssp, stop_time=Fraction(1, 2)).time) == 101
    run = api.run("small-step", system=ssp, stop_time=np.float32(0.5), step_size=Fraction(1, 1000),
                  call_timeout=np.int64(30))
    assert len(run.time) == 501 and run.time[-1] == pytest.approx(0.5)
    run = api.run("small-step", system=ssp, stop_time=np.float32(0.1), step_size=np.float32(0.0025))
    assert len(run.time) == 41                        # the 0.1 written, not float32's 0.10000000149
    with pytest.raises(UsageError, match="stop time np.True_ must be a positive number"):
        api.run("small-step", system=ssp, stop_time=np.True_)


def test_a_frequency_response_gives_the_bandwidth_and_a_bode_plot(ssp, tmp_path):
    bode = api.frequency_response("rate", [10, 40, 60, 70, 80, 99], params=IDEAL, system=ssp)
    assert bode.bandwidth_hz == pytest.approx(70.3, abs=0.5)        # Table 3's 70 Hz, the calibrated figure
    df = bode.to_dataframe()
    assert list(df.columns) == ["frequency_hz", "magnitude_db", "phase_deg"]
    assert df.magnitude_db.iloc[0] > -0.5 and df.phase_deg.is_monotonic_decreasing
    png = bode.plot(tmp_path / "bode.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_after_a_binary_that_cannot_load_the_next_run_works(ssp, tmp_path, monkeypatch):
    """fmpy changes into an FMU's binary folder to load it and, when the load fails, stays there:
    a folder the master deletes with the run. The next run must not inherit that."""
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "resources/Backlash.fmu":
                with zipfile.ZipFile(io.BytesIO(data)) as fin:
                    buf = io.BytesIO()
                    with zipfile.ZipFile(buf, "w") as fout:
                        for member in fin.infolist():
                            body = fin.read(member.filename)
                            if member.filename == "binaries/linux64/Backlash.so":
                                body = b"\x7fELF" + b"\0" * 100
                            fout.writestr(member, body)
                data = buf.getvalue()
            zout.writestr(item, data)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(errors.TestbedError, match="the binary of .* cannot be loaded"):
        api.run("small-step", system=broken)
    assert os.getcwd() == str(tmp_path)
    assert api.run("small-step", system=ssp).figures()


def test_a_command_of_one_point_runs_with_a_stop_time_and_only_so(ssp):
    hold = api.command([0.0], [0.02], name="hold")
    with pytest.raises(UsageError, match="spans 0 s .*give a stop time"):
        api.run(hold, system=ssp)
    run = api.run(hold, stop_time=0.5, system=ssp)
    assert run.to_dataframe().index[-1] == pytest.approx(0.5)
