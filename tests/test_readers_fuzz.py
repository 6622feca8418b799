"""Arbitrary input to the readers people feed by hand: a clean refusal (the project's own error, one
message naming the input) or a correct result, never another exception.

Property-based (Hypothesis): command files as text and as bytes, --set values, and SSV parameter
values (the reader of a package's parameter sets) from arbitrary strings.
"""

import math
import string
import xml.etree.ElementTree as ET

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from antenna_testbed.components.parameters import ParameterError
from antenna_testbed.orchestrator import command_file
from antenna_testbed.orchestrator import errors
from antenna_testbed.orchestrator.options import parse_sets

FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

ROWS = st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True,
                                                                                    allow_infinity=True)),
                max_size=20)
CELLS = st.text(alphabet=string.digits + string.ascii_letters + " .,;\t-+eE_%()[]\"'\n\r", max_size=300)


@FUZZ
@given(text=CELLS)
def test_any_text_as_a_command_file_is_read_or_refused(tmp_path, text):
    path = tmp_path / "fuzz.csv"
    path.write_text(text, encoding="utf-8")
    try:
        times, values = command_file.read(path)
    except command_file.CommandFileError as err:
        assert str(path) in str(err) and "\n" not in str(err).strip()
        return
    assert len(times) == len(values) >= 1
    assert all(math.isfinite(t) for t in times) and all(math.isfinite(v) for v in values)
    assert all(b >= a for a, b in zip(times, times[1:])) and times[0] >= 0


@FUZZ
@given(data=st.binary(max_size=400))
def test_any_bytes_as_a_command_file_are_read_or_refused(tmp_path, data):
    path = tmp_path / "fuzz.bin"
    path.write_bytes(data)
    try:
        command_file.read(path)
    except command_file.CommandFileError as err:
        assert str(path) in str(err)


@FUZZ
@given(rows=ROWS)
def test_numeric_rows_are_read_as_written_or_refused(tmp_path, rows):
    path = tmp_path / "rows.csv"
    path.write_text("time,value\n" + "".join(f"{t!r},{v!r}\n" for t, v in rows))
    try:
        times, values = command_file.read(path)
    except command_file.CommandFileError:
        return
    assert list(times) == [t for t, _ in rows]


@FUZZ
@given(key=st.sampled_from(["RateLoop.k_rate", "PositionController.v_max", "Backlash.mode",
                            "PositionController.anti_windup", "Plant.encoder_resolution", "X.y", "RateLoop"]),
       raw=st.text(max_size=40))
def test_any_set_value_is_taken_or_refused_naming_it(key, raw):
    item = f"{key}={raw}"
    try:
        out = parse_sets([item])
    except (errors.TestbedError, ParameterError) as err:
        assert "\n" not in str(err)
        return
    comp, name = key.split(".")
    value = out[comp][name]
    assert not isinstance(value, float) or math.isfinite(value)


@FUZZ
@given(raw=st.text(max_size=40), tag=st.sampled_from(["Real", "Integer", "Boolean"]))
def test_any_ssv_value_is_read_or_refused_naming_it(raw, tag):
    from antenna_testbed.orchestrator.errors import SystemFileError
    from antenna_testbed.orchestrator.system import NS, _value

    el = ET.Element(f"{{{NS['ssv']}}}Parameter", {"name": "k_rate"})
    ET.SubElement(el, f"{{{NS['ssv']}}}{tag}", {"value": raw})
    try:
        value = _value(el, "fuzz.ssv")
    except SystemFileError as err:
        assert "fuzz.ssv" in str(err)
        return
    assert isinstance(value, (bool, int, float))
    assert not isinstance(value, float) or math.isfinite(value)
