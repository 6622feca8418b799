"""Command files as spreadsheets and text editors write them: one command, whatever the form."""

import codecs
import contextlib
import io
import math
import string
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.engine import command_file
from antenna_testbed.orchestrator.studies import scenarios
from antenna_testbed.orchestrator.engine.progress import Progress

# the same command, 0 deg until 0.5 s, a step to 0.02 deg there, then a ramp to 0.04 deg at 2 s
ROWS = [(0.0, 0.0), (0.5, 0.0), (0.5, 0.02), (2.0, 0.04)]


def text(sep=",", decimal=".", header=None, end="\n", trailing=""):
    lines = [header] if header else []
    lines += [sep.join(f"{x:g}".replace(".", decimal) for x in row) + trailing for row in ROWS]
    return end.join(lines) + end


FORMS = {
    "plain": text().encode(),
    "header": text(header="time,value").encode(),
    "header with units": text(header="time (s),position (deg)").encode(),
    "crlf and a byte-order mark": codecs.BOM_UTF8 + text(header="time,value", end="\r\n").encode(),
    "old mac line ends": text(end="\r").encode(),
    "semicolons and decimal commas": text(sep=";", decimal=",", header="Zeit [s];Winkel [deg]").encode(),
    "tabs, utf-16 (unicode text)": codecs.BOM_UTF16_LE + text(sep="\t", header="t\tv", end="\r\n").encode("utf-16-le"),
    "empty cells after the columns": text(trailing=",,").encode(),
    "quoted": "\n".join(f'"{t:g}","{v:g}"' for t, v in ROWS).encode(),
    "spaces": text(sep="   ").encode(),
    "blank lines": ("\n\n" + text().replace("\n", "\n\n")).encode(),
    "latin-1 header": "temps (s);angle (°)\n0;0\n0,5;0\n0,5;0,02\n2;0,04\n".encode("latin-1"),
}


@pytest.mark.parametrize("form", FORMS, ids=list(FORMS))
def test_every_form_gives_the_same_command(tmp_path, form):
    path = tmp_path / "cmd.csv"
    path.write_bytes(FORMS[form])
    times, values = command_file.read(path)
    assert times.tolist() == [r[0] for r in ROWS]
    np.testing.assert_allclose(values / DEG, [r[1] for r in ROWS], rtol=1e-15, atol=0)


def test_units_in_the_header_are_honoured(tmp_path):
    path = tmp_path / "ms.csv"
    path.write_text("time (ms),command (mdeg)\n0,0\n500,20\n")
    times, values = command_file.read(path)
    assert times.tolist() == [0.0, 0.5]
    assert values[1] == pytest.approx(0.02 * DEG, rel=1e-15)


def test_a_repeated_time_is_a_step_and_rows_are_interpolated_and_held():
    times, values = np.array([r[0] for r in ROWS]), np.array([r[1] for r in ROWS]) * DEG
    command = command_file.signal(times, values)
    t = np.array([0.0, 0.25, 0.495, 0.5, 1.25, 2.0, 5.0])
    np.testing.assert_allclose(command(t) / DEG, [0.0, 0.0, 0.0, 0.02, 0.03, 0.04, 0.04], rtol=1e-12, atol=1e-15)


def test_a_command_that_starts_late_holds_its_first_value_before():
    command = command_file.signal(np.array([1.0, 2.0]), np.array([0.3, 0.5]))
    assert command(np.array([0.0, 0.5, 1.5])).tolist() == pytest.approx([0.3, 0.3, 0.4])


def test_the_scenario_stops_at_the_last_row_on_the_grid(tmp_path):
    path = tmp_path / "late.csv"
    path.write_text("0,0\n1.0012,1\n")
    s = scenarios.from_csv(path)
    assert s.name == "command-late" and s.stop_time == pytest.approx(1.0)


# ---------------------------------------------------------------- read() against the row-by-row reader
# read() judges the lines with numpy and converts the numbers itself; _read_rowwise is the reader it
# replaced, a line at a time. They must agree on every file: the same arrays bit for bit, or the
# same refusal word for word. read() hands a file to the row-by-row reader only when it disagrees
# with itself (_fallback, a bug): the tests make that a failure.

FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@contextlib.contextmanager
def strict(chunk=None):
    """read() with no fallback to the row-by-row reader, and chunks of ``chunk`` bytes."""
    def fallback(path):
        raise AssertionError(f"read() disagreed with itself on {path} and fell back to the row-by-row reader")

    with mock.patch.object(command_file, "_fallback", fallback), \
            mock.patch.object(command_file, "CHUNK", chunk or command_file.CHUNK):
        yield


def outcome(reader, path):
    """What a reader makes of a file: the arrays as bits, or the refusal's text."""
    try:
        times, values = reader(path)
    except Exception as err:       # noqa: BLE001 -- any exception, to compare them
        return type(err).__name__, str(err)
    return times.dtype.str, values.dtype.str, times.view(np.int64).tolist(), values.view(np.int64).tolist()


def both(path, chunk=None):
    with strict(chunk):
        new = outcome(command_file.read, path)
    return new, outcome(command_file._read_rowwise, path)


VALID = dict(FORMS)
VALID.update({
    "a comment as the header": b"# time, value\n0,0\n1,0.5\n",
    "scientific notation": b"time,value\n0,1e-3\n1.5E+00,-2.5e-1\n2e0,3.6E3\n2.5,1.e1\n3,-.5e-2\n",
    "negative and signed values": b"0,-1\n0.5,+2\n1,-0.000\n1,-0\n2,-3600\n3,3600\n",
    "points at either end": b"0.,.5\n.5,5.\n1.,-.25\n",
    "leading zeros": b"000,007\n0001.5000,-00.0100\n",
    "17 and more digits": b"0,0.30000000000000004\n1,1.2345678901234567890123\n2,123456789012345678e-15\n",
    "exponents past 1e22": b"0,1e-30\n1e-25,3e-23\n1,2.5e-200\n",
    "crlf, blank lines, trailing cells": b"\r\n\r\ntime;value\r\n\r\n0;0;;\r\n \r\n1,5;2,25; ;\r\n;;\r\n3;-1,5\r\n",
    "tabs, decimal commas, units ms and mdeg": b"Zeit (ms)\tWinkel (mdeg)\n0\t0\n500\t20,5\n1500\t-1,25\n",
    "spaces": b"0    0\n  1  2  \n2 3\n",
    "tabs and spaces": b"0 \t 0\n  1\t 2  \n2\t3\n",
    "a first row taken for the header": b"0 0\n1\t1\n",
    "a separator before the header": b",time,value\n0,0\n1,1\n",
    "quotes with spaces inside": b'" 0 "," 1 "\n"1", 2\n 3 ,"4"\n',
    "a quote on one side": b'0",1\n1,"2\n',
    "cr only, no last line end": b"t,v\r0,0\r1,1\r2,4",
    "radians": b"time (s),angle (rad)\n0,0\n1,0.5\n",
    "latin-1 degrees": "Zeit (s);Winkel (°)\n0;0\n1;0,5\n".encode("latin-1"),
    "utf-8 header, no-break spaces": "time (s),angle (°)\n0\u00a0,1\u00a0\n1,2\n".encode(),
    "arabic-indic digits": "0,\u0661\u0662\n1,3\n".encode(),
    "form feeds as blank lines": b"\x0c\n\x0b \n0,0\n1,1\n",
    "a 1000-character header": ("\u00b0" * 1000 + "\n0,0\n1,1\n").encode(),
    "utf-16 big-endian": codecs.BOM_UTF16_BE + "t;v\r\n0;0\r\n1;1,5\r\n".encode("utf-16-be"),
    "a step and repeated times": b"0,0\n1,0\n1,1\n2,1\n2,0\n",
})


@pytest.mark.parametrize("chunk", [None, 5, 64])
@pytest.mark.parametrize("form", VALID, ids=list(VALID))
def test_read_gives_the_row_by_row_readers_arrays(tmp_path, form, chunk):
    path = tmp_path / "cmd.csv"
    path.write_bytes(VALID[form])
    new, old = both(path, chunk)
    assert len(old) == 4, f"the row-by-row reader refuses {form}: {old}"
    assert new == old


def _long_file(tmp_path, last):
    lines = ["time,value"] + [f"{i * 0.005:.3f},{math.sin(i / 100):.6f}" for i in range(20000)] + [last]
    return tmp_path.joinpath("long.csv"), ("\r\n".join(lines) + "\r\n").encode()


BAD = {
    "missing": None,
    "binary": b"\x00\x01\x02PK\x03\x04" * 20,
    "empty": b"",
    "only blank lines": b"\n  \n\t\n",
    "a long line": b"time,value\n0," + b"1" * 5000 + b"\n",
    "a long line of two-byte characters": ("0,0\n" + "\u00b0" * 1001 + "\n").encode(),
    "a long line after a bad row": b"t,v\n0,x\n" + b"1" * 1001 + b"\n",
    "a value past any travel": b"time,value\n0,0\n1,1e308\n",
    "past ten turns by a little": b"0,0\n1,3600.0000001\n",
    "past ten turns in rad": b"t (s),v (rad)\n0,0\n1,62.9\n",
    "a digit separator": b"time,value\n0,0\n1,1_0\n",
    "header only": b"time,value\r\n",
    "one column": b"time,value\n0,0\n1\n",
    "three columns": b"0,0,1\n1,1,1\n",
    "a decimal comma with comma separators": b"0,5,1,2\n",
    "not numeric": b"0,0\n1,abc\n",
    "a second header": b"t,v\n0,0\nt,v\n1,1\n",
    "an empty cell between": b"0,,1\n",
    "an empty first cell": b",0,1\n",
    "inf": b"0,0\n1,inf\n",
    "nan": b"0,0\n1,nan\n",
    "-Infinity": b"0,0\n1,-Infinity\n",
    "overflow to inf": b"0,0\n1e999,1\n",
    "hex float": b"0,0\n1,0x1p3\n",
    "two points": b"0,0\n1,1.2.3\n",
    "two exponents": b"0,0\n1,1e2e3\n",
    "a point after the exponent": b"0,0\n1,1e2.5\n",
    "a bare exponent": b"0,0\n1,e5\n",
    "a sign alone": b"0,0\n1,-\n",
    "a point alone": b"0,0\n1,.\n",
    "time backwards": b"0,0\n2,1\n1,1\n",
    "time backwards in ms": b"t (ms),v\n0,0\n2.5,1\n1,1\n",
    "a time three times": b"0,0\n1,0\n1,1\n1,2\n",
    "a negative time": b"-1,0\n1,1\n",
    "a negative zero then a negative time": b"-0,0\n-1e-300,1\n",
    "an unknown time unit": b"time (min),angle (deg)\n0,0\n1,1\n",
    "an unknown value unit": b"t [s];a [grad]\n0;0\n",
    "broken utf-16": codecs.BOM_UTF16_LE + b"0\x00,\x00\x00\xd8",
    "quotes around two cells": b'"0,1",2\n',
    "text after a quoted number": b'"1"x,2\n',
    "nul after a utf-8 byte-order mark": codecs.BOM_UTF8 + b"0,0\n1,\x001\n",
    "a time past a year (1e308 s)": b"0,0\n1e308,1\n",
    "a utf-8 byte-order mark, then latin-1": codecs.BOM_UTF8 + "t,v\n0,0\n1,1 \u00b0\n".encode("latin-1"),
}


@pytest.mark.parametrize("chunk", [None, 3])
@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_every_refusal_is_the_row_by_row_readers(tmp_path, case, chunk):
    path = tmp_path / "bad.csv"
    if BAD[case] is not None:
        path.write_bytes(BAD[case])
    new, old = both(path, chunk)
    assert old[0] == "CommandFileError" and str(path) in old[1], old
    assert new == old


@pytest.mark.parametrize("last", ["100,1_0", "100,nan", "50,0", "100,1,2", "100,4000", "t,v"])
def test_a_refusal_deep_in_a_long_file_names_the_same_line(tmp_path, last):
    path, data = _long_file(tmp_path, last)
    path.write_bytes(data)
    new, old = both(path, 4096)
    assert old[0] == "CommandFileError" and "line 20002" in old[1]
    assert new == old


def test_a_file_larger_than_allowed_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.csv"
    with path.open("wb") as f:
        f.truncate(command_file.MAX_BYTES + 1)
    new, old = both(path)
    assert new == old and "allowed: up to 32 MB" in old[1]


@pytest.mark.parametrize("chunk", [1, 2, 7, 100, None])
def test_every_cut_between_chunks_reads_the_same(tmp_path, chunk):
    ends = [b"\n", b"\r\n", b"\r", b"\r\r\n", b"\n\r", b"\r\n\r\n"]
    rows = [f"{i * 0.005:.3f},{math.sin(i / 100):.6f}".encode() for i in range(1500)]
    path = tmp_path / "ends.csv"
    path.write_bytes(b"time,value" + b"".join(ends[i * 7 % 6] + row for i, row in enumerate(rows)))
    new, old = both(path, chunk)
    assert len(old) == 4 and new == old


@st.composite
def numerals(draw, low, high):
    """A number as people and programs write it, and its value as float() reads it."""
    x = draw(st.floats(low, high, allow_nan=False, allow_infinity=False))
    style = draw(st.sampled_from(["r", ".3f", ".6e", ".2E", ".17g", "g", "+.4f", ".0f", ".25f", "lead", "trail",
                                  "exp", "int"]))
    if style == "r":
        text = repr(x)
    elif style == "lead":                       # .5 and -.5
        text = f"{x:.4f}".replace("0.", ".", 1)
    elif style == "trail":                      # 5.
        text = f"{round(x)}."
    elif style == "exp":                        # a mantissa and a power of ten of its own
        k = draw(st.integers(-30, 30))
        text = f"{x / 10**k:.{draw(st.integers(0, 18))}f}e{k:+d}"
    elif style == "int":
        text = str(int(x))
    else:
        text = format(x, style)
    assume(low <= float(text) <= high)
    return text


@st.composite
def command_files(draw):
    """(bytes, times s, values rad) of a valid command file in the forms people and spreadsheets write."""
    sep = draw(st.sampled_from([",", ";", "\t", " ", "   ", " \t"]))
    comma = sep in (";", "\t") and draw(st.booleans())
    quote = draw(st.booleans())
    unit_t, unit_v = draw(st.sampled_from(list(command_file.TIME_UNITS))), draw(st.sampled_from(list(command_file.VALUE_UNITS)))
    header = draw(st.sampled_from([None, "time{s}value", "Zeit({t}){s}Winkel({v})", "#t[{t}]{s}v[{i}{v}{i}]"]))
    factors = (command_file.TIME_UNITS[unit_t] if header and "{t}" in header else 1.0,
               command_file.VALUE_UNITS[unit_v] if header and "{v}" in header else DEG)
    limit = command_file.MAX_VALUE / factors[1]
    cells = draw(st.lists(st.tuples(numerals(0.0, 1e4), numerals(-limit, limit)), min_size=1, max_size=30))
    rows, last = [], -1.0
    for t, v in cells:                          # times in order, none three times
        if float(t) > last:
            rows.append((t, v))
            last = float(t)
    pad = draw(st.sampled_from(["", " ", "  "])) if sep.strip() else ""
    trailing = draw(st.sampled_from(["", sep, sep + sep + " "])) if sep.strip() else ""
    lines = [] if header is None else [header.format(s=sep, t=unit_t, v=unit_v, i=" " if sep.strip() else "")]
    for t, v in rows:
        t, v = (t.replace(".", ","), v.replace(".", ",")) if comma else (t, v)
        t, v = (f'"{t}"', f'"{v}"') if quote else (t, v)
        lines.append(f"{pad}{t}{pad}{sep}{pad}{v}{pad}{trailing}")
        if draw(st.integers(0, 9)) == 0:
            lines.append(draw(st.sampled_from(["", "  ", sep * 2 if sep.strip() else "\t"])))
    end = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    text = draw(st.sampled_from(["", end, end + end])) + end.join(lines) + draw(st.sampled_from(["", end]))
    data = text.encode(draw(st.sampled_from(["utf-8", "utf-8-sig", "utf-16", "utf-16-le", "latin-1"])))
    if data.startswith(codecs.BOM_UTF16_LE) is False and text.encode("utf-16-le") == data:
        data = codecs.BOM_UTF16_LE + data
    return data, [float(t) * factors[0] for t, _ in rows], [float(v) * factors[1] for _, v in rows]


@FUZZ
@given(case=command_files(), chunk=st.sampled_from([None, None, 1, 13, 64]))
def test_valid_files_read_as_float_reads_their_numbers(tmp_path, case, chunk):
    data, times, values = case
    path = tmp_path / "gen.csv"
    path.write_bytes(data)
    new, old = both(path, chunk)
    expected = ("<f8", "<f8", np.array(times).view(np.int64).tolist(), np.array(values).view(np.int64).tolist())
    assert old == expected
    assert new == old


TEXT = st.text(alphabet=string.digits * 3 + ".,;\t -+eE_\"'()[]xsdgm\n\r\x0c\u00a0\u00b0\u0661", max_size=300)


@FUZZ
@given(text=TEXT, encoding=st.sampled_from(["utf-8", "utf-16", "latin-1"]), chunk=st.sampled_from([None, 1, 17]))
def test_any_text_gives_the_row_by_row_readers_result_or_refusal(tmp_path, text, encoding, chunk):
    path = tmp_path / "fuzz.csv"
    try:
        path.write_bytes(text.encode(encoding))
    except UnicodeEncodeError:
        path.write_bytes(text.encode("utf-8"))
    new, old = both(path, chunk)
    assert new == old


@FUZZ
@given(data=st.binary(max_size=400), chunk=st.sampled_from([None, 1, 17]))
def test_any_bytes_give_the_row_by_row_readers_result_or_refusal(tmp_path, data, chunk):
    path = tmp_path / "fuzz.bin"
    path.write_bytes(data)
    new, old = both(path, chunk)
    assert new == old


# ---------------------------------------------------------------- progress of a long read

class _Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.parametrize("stream", [io.StringIO, _Terminal], ids=["log", "terminal"])
def test_a_long_read_reports_its_progress(tmp_path, monkeypatch, stream):
    path, data = _long_file(tmp_path, "200,1")
    path.write_bytes(data)
    monkeypatch.setattr(command_file, "PROGRESS_AFTER", 0.0)       # as if it had taken over a second
    monkeypatch.setattr(command_file, "CHUNK", 2**12)
    out = stream()
    times, _ = command_file.read(path, progress=Progress("reading long.csv", unit="bytes", stream=out))
    assert len(times) == 20001
    text = out.getvalue()
    if stream is _Terminal:
        assert text.count("\r") >= 10 and text.endswith("\n") and text.count("\n") == 1
        last = text.rstrip().split("\r")[-1]
    else:
        lines = text.splitlines()
        assert 10 <= len(lines) <= 12                              # a line per tenth (and the first)
        assert [int(line.split(":")[1].split("%")[0]) // 10 for line in lines[1:]] == list(range(1, len(lines)))
        last = lines[-1]
    assert last.startswith(f"reading long.csv: 100 % ({len(data)} of {len(data)} bytes), took")


def test_a_quick_read_reports_nothing(tmp_path):
    path, data = _long_file(tmp_path, "200,1")
    path.write_bytes(data)
    calls = []
    command_file.read(path, progress=lambda done, total: calls.append((done, total)))
    assert calls == []                                              # it took well under PROGRESS_AFTER
