"""Command files: a position command as rows of time and value, as people and spreadsheets write them.

A command file has two columns, the time and the position command:

* **encoding**: UTF-8 (with or without the byte-order mark spreadsheets add), UTF-16
  with its byte-order mark (a spreadsheet's "Unicode text"), or Latin-1; anything with
  NUL bytes otherwise is refused as not text;
* **line ends**: LF, CRLF or CR;
* **separator**: comma, semicolon, tab or spaces, whichever the file uses; with a
  semicolon, tab or spaces the decimal separator may be a comma (``0,5;1,25``);
* **header**: optional, one row at the top. It may give the units in parentheses or
  brackets: time in ``s`` (default) or ``ms``, the command in ``deg`` (default),
  ``mdeg`` or ``rad``; any other unit is refused rather than guessed;
* empty rows, and empty cells after the two columns (spreadsheets write them), are
  skipped; a row with a third value is refused.

**Interpolation.** The command is linear between rows and held after the last one
(and before the first, if that is after 0 s). Times must not decrease; a time given
twice is a step there: the first of its rows is the value just before that time, the
last the value from that time on. The run's stop time is the last row's time,
rounded to the 5 ms grid.

Every refusal names the file, the line and what is allowed.
"""

import codecs
import csv
import math
import re
from pathlib import Path

import numpy as np

from antenna_testbed.components.parameters import number
from antenna_testbed.components.units import DEG
from antenna_testbed.orchestrator.errors import InputFileError

TIME_UNITS = {"s": 1.0, "ms": 1e-3}
VALUE_UNITS = {"deg": DEG, "mdeg": DEG / 1000.0, "rad": 1.0}
MAX_BYTES = 32 * 2**20
"""The largest command file read: 32 MiB, some 1.8 million rows (a row every 5 ms for 2.5 hours),
which took 16 s and 400 MB to read here (on a busy machine). A larger one is refused before it
is read."""
MAX_LINE = 1000
"""The longest line: a row of a time and a value needs some tens of characters; a longer line is
refused before it is split (a 200 MB line had taken 94 s and 5 GB to be refused)."""
_UNIT = re.compile(r"[\(\[]\s*([^\)\]]+?)\s*[\)\]]")


class CommandFileError(InputFileError):
    """A command file that cannot be read as time and value rows."""


def _text(path, data):
    if data.startswith(codecs.BOM_UTF8):
        return data[3:].decode("utf-8", errors="strict")
    for bom, enc in ((codecs.BOM_UTF16_LE, "utf-16-le"), (codecs.BOM_UTF16_BE, "utf-16-be")):
        if data.startswith(bom):
            try:
                return data[2:].decode(enc)
            except UnicodeDecodeError as err:
                raise CommandFileError(f"{path}: not valid UTF-16 text ({err.reason} at byte {err.start})") from None
    if b"\0" in data:
        raise CommandFileError(f"{path} is not a text file (it holds NUL bytes); expected time (s), value (deg) rows")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _separator(lines):
    """The separator the rows use: of tab, semicolon and comma, the one that splits the most of the
    first rows into two or more cells (tab, then semicolon first on a tie); None: whitespace."""
    sample = [line for line in lines if line.strip()][:50]
    best, score = None, 0
    for sep in ("\t", ";", ","):
        n = sum(1 for line in sample if len([c for c in line.split(sep) if c.strip()]) >= 2)
        if n > score:
            best, score = sep, n
    return best


def _cells(line, sep):
    cells = line.split() if sep is None else next(csv.reader([line], delimiter=sep))
    cells = [c.strip().strip('"').strip() for c in cells]
    while cells and not cells[-1]:
        cells.pop()
    return cells


def _number(cell, decimal_comma):
    if decimal_comma:
        cell = cell.replace(",", ".")
    return number(cell)


def _header_units(path, cells):
    """(time factor, value factor) from a header row's units; refuses units it does not know."""
    factors = []
    for i, (cell, units, default) in enumerate(((cells[0], TIME_UNITS, "s"),
                                                (cells[1] if len(cells) > 1 else "", VALUE_UNITS, "deg"))):
        m = _UNIT.search(cell)
        unit = m.group(1).strip().lower() if m else default
        unit = {"sec": "s", "seconds": "s", "degrees": "deg", "°": "deg"}.get(unit, unit)
        if unit not in units:
            what = "time" if i == 0 else "command"
            raise CommandFileError(f"{path}, line 1: the {what} column is in {m.group(1)!r}; allowed: "
                                   f"{', '.join(units)}")
        factors.append(units[unit])
    return factors


def _data(path):
    """The bytes of a command file; CommandFileError if it is missing or larger than MAX_BYTES."""
    if not path.is_file():
        raise CommandFileError(f"command file {path} not found")
    if path.stat().st_size > MAX_BYTES:
        raise CommandFileError(f"command file {path} is {path.stat().st_size / 2**20:.0f} MB; allowed: up to "
                               f"{MAX_BYTES / 2**20:.0f} MB")
    return path.read_bytes()


def _long_line(path, lineno, length):
    return CommandFileError(f"{path}, line {lineno}: {length} characters; allowed: up to {MAX_LINE} (a row is a "
                            f"time and a value)")


def _rows(path, numbered, sep, header, factors, times, values):
    """The row-by-row reader: the rows of ``numbered`` ((line number, line) pairs) appended to
    ``times`` and ``values`` (s, rad); ``header``: the number of the file's first line that is not
    blank (a header there is read for its units); ``factors``: (time, value) units so far. Returns
    the units; CommandFileError at the first line that is not a row."""
    decimal_comma = sep in ("\t", ";", None)
    t_factor, v_factor = factors
    for lineno, line in numbered:
        cells = _cells(line, sep)
        if not cells:
            continue
        try:
            numbers = [_number(c, decimal_comma) for c in cells]
        except ValueError:
            if not times and lineno == header:
                t_factor, v_factor = _header_units(path, cells)      # the header
                continue
            raise CommandFileError(f"{path}, line {lineno}: {', '.join(cells[:3])!r} is not a time and a value "
                                   f"(numbers; expected time (s), value (deg))") from None
        if len(numbers) != 2:
            raise CommandFileError(f"{path}, line {lineno}: {len(numbers)} value{'s' if len(numbers) != 1 else ''}; "
                                   f"expected 2: time (s), value (deg)")
        t, v = numbers[0] * t_factor, numbers[1] * v_factor
        if not (math.isfinite(t) and math.isfinite(v)):
            raise CommandFileError(f"{path}, line {lineno}: {cells[0]}, {cells[1]} is not finite")
        if abs(v) > MAX_VALUE:
            raise CommandFileError(f"{path}, line {lineno}: the value {cells[1]} deg is past the {MAX_VALUE / DEG:g} "
                                   f"deg a command may reach (ten turns); allowed: -{MAX_VALUE / DEG:g} to "
                                   f"{MAX_VALUE / DEG:g} deg")
        if times and t < times[-1]:
            raise CommandFileError(f"{path}, line {lineno}: time {numbers[0]:g} comes before the previous row's "
                                   f"{times[-1] / t_factor:g}; rows must be in time order (a time given twice is a step)")
        times.append(t)
        values.append(v)
    return t_factor, v_factor


def _whole(path, times, values):
    """(times, values) as arrays once every row is read; CommandFileError if they make no command."""
    if not times:
        raise CommandFileError(f"{path} has no rows; expected time (s), value (deg) rows")
    if times[0] < 0:
        raise CommandFileError(f"{path}: the first time, {times[0]:g} s, is negative; allowed: 0 s or later")
    for a, b, c in zip(times, times[1:], times[2:]):
        if a == b == c:
            raise CommandFileError(f"{path}: time {a:g} s is given three times; a step takes two rows "
                                   f"(the value before and the value after)")
    return np.array(times), np.array(values)


def _read_rowwise(path):
    """``read`` a line at a time in Python. Some 4 us and 170 bytes of memory a row."""
    path = Path(path)
    text = _text(path, _data(path))
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    longest = max(range(len(lines)), key=lambda i: len(lines[i]))
    if len(lines[longest]) > MAX_LINE:
        raise _long_line(path, longest + 1, len(lines[longest]))
    sep = _separator(lines)
    header = next((i for i, line in enumerate(lines, 1) if line.strip()), None)
    times, values = [], []
    _rows(path, enumerate(lines, 1), sep, header, (1.0, DEG), times, values)
    return _whole(path, times, values)


def read(path):
    """(times in s, values in rad) of a command file; CommandFileError naming what is wrong."""
    return _read_rowwise(path)


MAX_VALUE = 3600.0 * DEG
"""The largest command, in rad: ten turns. The paper gives no travel of the azimuth axis; ten turns
lie beyond any command of a turntable, and keep the antenna position's resolution in double
precision below 1e-12 deg. A value past it (1e308 deg) is a mistake in the file, not a command."""


def too_short(times, where):
    """Why a command of ``times`` (s) gives no run on its own (it spans less than one 5 ms sample
    period: a single row, or rows 1e-9 s apart), or None."""
    from antenna_testbed.components.parameters import SAMPLE_TIME

    span = float(times[-1]) if len(times) else 0.0
    if span >= SAMPLE_TIME:
        return None
    return (f"{where} spans {span:g} s ({len(times)} row{'s' if len(times) != 1 else ''}), less than one "
            f"{SAMPLE_TIME * 1e3:g} ms sample period; give a stop time (--stop-time) to run it, held after "
            f"its last row")


def _too_large(values, where):
    big = np.abs(values) > MAX_VALUE
    if big.any():
        i = int(np.argmax(big))
        raise CommandFileError(f"{where}: the value {values[i] / DEG:g} deg (point {i}) is past the "
                               f"{MAX_VALUE / DEG:g} deg a command may reach (ten turns); allowed: -{MAX_VALUE / DEG:g} "
                               f"to {MAX_VALUE / DEG:g} deg")


def checked(times, values, where="command"):
    """(times s, values) given as arrays, checked as a file's rows are: CommandFileError naming
    what is wrong (lengths, non-finite values, times out of order or negative, a time thrice)."""
    times, values = np.asarray(times, dtype=float), np.asarray(values, dtype=float)
    if times.ndim != 1 or times.shape != values.shape or not len(times):
        raise CommandFileError(f"{where}: {times.size} times and {values.size} values; expected one value per "
                               "time, at least one of each")
    bad = ~(np.isfinite(times) & np.isfinite(values))
    if bad.any():
        i = int(np.argmax(bad))
        raise CommandFileError(f"{where}: point {i} ({times[i]:g} s, {values[i]:g}) is not finite")
    back = np.diff(times) < 0
    if back.any():
        i = int(np.argmax(back)) + 1
        raise CommandFileError(f"{where}: time {times[i]:g} s at point {i} comes before the previous one's "
                               f"{times[i - 1]:g} s; times must be in order (a time given twice is a step)")
    if times[0] < 0:
        raise CommandFileError(f"{where}: the first time, {times[0]:g} s, is negative; allowed: 0 s or later")
    thrice = (times[:-2] == times[1:-1]) & (times[1:-1] == times[2:]) if len(times) > 2 else np.zeros(0, bool)
    if thrice.any():
        raise CommandFileError(f"{where}: time {times[int(np.argmax(thrice))]:g} s is given three times; a step "
                               "takes two points (the value before and the value after)")
    _too_large(values, where)
    return times, values


def signal(times, values):
    """The command as a function of a time array: linear between rows, a step where a time repeats,
    held after the last row and before the first."""
    def command(t):
        t = np.asarray(t, dtype=float)
        # the segment that holds t: the last row at or before t (so a repeated time's last row)
        j = np.searchsorted(times, t, side="right") - 1
        j = np.clip(j, 0, len(times) - 1)
        nxt = np.minimum(j + 1, len(times) - 1)
        span = times[nxt] - times[j]
        frac = np.where(span > 0, (t - times[j]) / np.where(span > 0, span, 1.0), 0.0)
        frac = np.clip(frac, 0.0, 1.0)
        out = values[j] + frac * (values[nxt] - values[j])
        return np.where(t < times[0], values[0], out)
    return command
