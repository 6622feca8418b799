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

**Cost.** A file over 32 MiB (``MAX_BYTES``) or with a line over 1000 characters
(``MAX_LINE``) is refused before it is split. ``read`` judges the lines with numpy, a chunk
(``CHUNK``) at a time, and converts the numbers to the same doubles as float(): the largest
file, 1.8 million rows of a CSV, takes 0.7 to 0.8 s and 74 MB of allocations (110 MB peak
resident, 31 MB of it the interpreter and numpy) on this 2-core machine, where the row-by-row
reader it replaced takes 6.5 to 7.4 s and 303 MB (396 MB); semicolons with decimal commas, CRLF
and quoted cells cost the same (``python -m antenna_testbed.benchmarks.command_file --forms all``). Numbers of
more than 15 digits (repr's 17) go through numpy's fromstring, some 0.3 us each. A line in any
other form (a no-break space, a quote on one side only, digits other than ASCII) goes through
the row-by-row reader's code; a file of nothing else costs the time that reader took, some 4 us
a line, in a third of its memory. ``read(path, progress)`` reports a read that takes more than
a second.
"""

import codecs
import csv
import itertools
import math
import os
import re
import time
from pathlib import Path

import numpy as np

from antenna_testbed.components.cores.parameters import SAMPLE_TIME, number
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.engine.errors import InputFileError

TIME_UNITS = {"s": 1.0, "ms": 1e-3}
VALUE_UNITS = {"deg": DEG, "mdeg": DEG / 1000.0, "rad": 1.0}
MAX_BYTES = 32 * 2**20
"""The largest command file read: 32 MiB, some 1.8 million rows (a row every 5 ms for 2.5 hours),
read in 0.7 to 0.8 s and 74 MB here (see Cost above; a line at a time it took 6.5 to 16 s and
400 MB).
A larger one is refused before it is read."""
MAX_LINE = 1000
"""The longest line: a row of a time and a value needs some tens of characters; a longer line is
refused before it is split (a 200 MB line had taken 94 s and 5 GB to be refused)."""
PROGRESS_AFTER = 1.0
"""Seconds: a read that takes longer reports its progress from then on, when asked to."""
CHUNK = 2**18
"""Bytes of a command file judged at once: besides the file and its rows, ``read`` needs some 60
bytes a byte of the chunk (15 MB)."""
_UNIT = re.compile(r"[\(\[]\s*([^\)\]]+?)\s*[\)\]]")


class CommandFileError(InputFileError):
    """A command file that cannot be read as time and value rows."""


def _text(path, data):
    utf16 = data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE))
    if b"\0" in data and not utf16:        # (Python 3.10's csv refuses a NUL in a line with its own error)
        raise CommandFileError(f"{path} is not a text file (it holds NUL bytes); expected time (s), value (deg) rows")
    if data.startswith(codecs.BOM_UTF8):
        try:
            return data[3:].decode("utf-8", errors="strict")
        except UnicodeDecodeError as err:
            raise CommandFileError(f"{path}: begins as UTF-8 text (a byte-order mark) but is not valid UTF-8 "
                                   f"({err.reason} at byte {err.start + 3}); expected time (s), value (deg) "
                                   f"rows") from None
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
        what = ("not found" if not os.path.lexists(path) else "is a folder" if path.is_dir() else
                "is not a regular file (a pipe, a device or a broken link)")
        raise CommandFileError(f"command file {path} {what}; allowed: a text file of time (s), value (deg) rows")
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
        if abs(t) > MAX_TIME:
            raise CommandFileError(f"{path}, line {lineno}: the time {cells[0]} is past the {MAX_TIME:g} s a command "
                                   f"may span (a year); allowed: 0 to {MAX_TIME:g} s")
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
    """``read`` a line at a time in Python (the reader before ``read`` had its vectorised path):
    the reference that ``read`` must equal, value for value and refusal for refusal. Some 4 us and
    170 bytes of memory a row."""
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


# ------------------------------------------------------------------------------------- the vectorised path
# ``read`` takes the file's bytes (UTF-8) a chunk of whole lines at a time and judges every line
# with numpy. A line is read there when it is, by construction, a line that the row-by-row reader
# reads as the same two numbers: two cells of ASCII digits, point (or decimal comma), exponent and
# sign in Python's float syntax, [+-]? (d+ (.d*)? | .d+) ([eE] [+-]? d+)?, spaces or tabs around
# them, a pair of double quotes around a number at most, empty cells after them. A blank line
# (spaces, tabs, separators) is skipped. Every other line (a header, a quote alone, text, other
# white space, other digits, NaN, '1_0') is split and converted by the row-by-row reader's own code
# (_cells, _number), in file order; the first line that is no row, or whose row is refused (not
# finite, past MAX_VALUE, back in time), is handed to ``_rows``, which gives the refusal.
#
# A number of at most 15 digits and a power of ten of at most 22 is converted as float() does, by
# one IEEE multiplication or division of two exact doubles (the digits, the power of ten), which is
# correctly rounded as float()'s is (Clinger's fast path, which float()'s own conversion takes too);
# any other number by numpy's fromstring, which calls float()'s function (PyOS_string_to_double).

_LF, _CR = 10, 13
_POWERS = np.array([float(10**k) for k in range(23)])     # exact doubles
_INT_POWERS = np.array([10**k for k in range(16)], np.int64)
_FAST_DIGITS = 15


def _line_ends(a, w0, w1):
    """(positions of the line ends in a[w0:w1], where each line's text ends): a line ends at LF, at
    CR not followed by LF, and CR LF is one line end (as the row-by-row reader's replace)."""
    w = a[w0:w1]
    lf = np.flatnonzero(w == _LF) + w0
    cr = np.flatnonzero(w == _CR)
    if not len(cr):
        if len(lf) and lf[0] == w0 and w0 > 0 and a[w0 - 1] == _CR:
            ends = lf.copy()
            ends[0] -= 1
            return lf, ends
        return lf, lf
    ends = lf.copy()
    if len(lf):
        before = lf[lf > 0] - 1
        ends[len(lf) - len(before):] -= a[before] == _CR
    cr += w0
    nxt = np.minimum(cr + 1, len(a) - 1)
    lone = cr[(cr + 1 >= len(a)) | (a[nxt] != _LF)]
    if not len(lone):
        return lf, ends
    eols, ends = np.concatenate((lf, lone)), np.concatenate((ends, lone))
    order = np.argsort(eols, kind="stable")
    return eols[order], ends[order]


def _longest(a, ascii, window=2**22):
    """(length in characters, number) of the first longest line of the UTF-8 text ``a``, a window of
    bytes at a time."""
    best, best_line = -1, 1
    lineno, start, carry = 1, 0, 0        # the line under way: its number, first byte, its UTF-8 continuation bytes so far
    n = len(a)
    for w0 in range(0, n, window):
        w1 = min(n, w0 + window)
        eols, ends = _line_ends(a, w0, w1)
        cont = np.zeros(len(eols) + 1, np.int64)
        if not ascii:
            inside = np.flatnonzero((a[w0:w1] & 0xC0) == 0x80) + w0
            cont = np.bincount(np.searchsorted(eols, inside), minlength=len(eols) + 1)
        cont[0] += carry
        if len(eols):
            starts = np.empty(len(eols), np.int64)
            starts[0] = start
            starts[1:] = eols[:-1] + 1
            lengths = ends - starts - cont[:-1]
            i = int(np.argmax(lengths))
            if lengths[i] > best:
                best, best_line = int(lengths[i]), lineno + i
            lineno += len(eols)
            start = int(eols[-1]) + 1
        carry = int(cont[-1])
    if n - start - carry > best:
        best, best_line = n - start - carry, lineno
    return best, best_line


_NONBLANK = re.compile(rb"[^ \t\r\n]")
_LINE_END = re.compile(rb"\r\n|\r|\n")


def _nonblank(buf):
    """(number, text) of the lines that hold more than white space, in order."""
    lineno, pos, n = 1, 0, len(buf)       # ``pos``: where line ``lineno`` starts
    while True:
        m = _NONBLANK.search(buf, pos)
        if not m:
            return
        p = m.start()
        before = max(buf.rfind(b"\n", pos, p), buf.rfind(b"\r", pos, p))
        start = before + 1 if before >= 0 else pos
        lineno += buf.count(b"\n", pos, start) + buf.count(b"\r", pos, start) - buf.count(b"\r\n", pos, start)
        lf = buf.find(b"\n", p)
        cr = buf.find(b"\r", p, lf if lf >= 0 else n)
        end = cr if cr >= 0 else (lf if lf >= 0 else n)
        line = buf[start:end].decode("utf-8")
        if line.strip():
            yield lineno, line
        if end == n:
            return
        pos, lineno = end + (2 if buf[end:end + 2] == b"\r\n" else 1), lineno + 1


def _chunk_end(buf, at):
    """The end of the chunk that reaches ``at``: just after the first line end from there."""
    n = len(buf)
    if at >= n:
        return n
    lf = buf.find(b"\n", at)
    cr = buf.find(b"\r", at, lf if lf >= 0 else n)
    end = cr if cr >= 0 else lf
    if end < 0:
        return n
    if end == cr and buf[cr + 1:cr + 2] == b"\n":
        end += 1
    return end + 1


def _padded(mask):
    """``mask`` with a False either side: [:-2] is the byte before, [2:] the byte after."""
    out = np.zeros(len(mask) + 2, bool)
    out[1:-1] = mask
    return out


def _counts(mask):
    """How many of ``mask`` lie before each position: out[p] for p in 0..len(mask)."""
    out = np.zeros(len(mask) + 1, np.int32)
    np.cumsum(mask, out=out[1:])
    return out


class _Chunk:
    """The lines of a[w0:w1] as numpy judges them: ``starts``, ``ends`` (bytes of each line's text),
    ``rows`` (the lines that are rows), ``numbers`` (their two numbers, as the row-by-row reader
    converts them), ``odd`` (the lines for the row-by-row reader's code: neither such a row nor
    blank)."""

    def __init__(self, a, w0, w1, final, sep, decimal_comma, judge=True):
        eols, ends = _line_ends(a, w0, w1)
        if final:                                   # the text after the last line end is a line (empty, maybe)
            eols, ends = np.append(eols, w1), np.append(ends, w1)
        nl = len(eols)
        starts = np.empty(nl, np.int64)
        starts[:1] = w0
        starts[1:] = eols[:-1] + 1
        self.starts, self.ends = starts, ends
        if not judge:                               # every line for the row-by-row reader's code
            self.odd, self.rows, self.numbers = np.arange(nl), np.zeros(0, np.int64), np.zeros((0, 2))
            return
        c = a[w0:w1]
        m = len(c)
        digit = (c - 48) < 10
        point = c == 46
        if decimal_comma:
            point |= c == 44
        exp = (c | 32) == 101
        sign = (c == 43) | (c == 45)
        num = digit | point | exp | sign
        quote = c == 34
        known = num | quote | (c == 32) | (c == _LF) | (c == _CR)
        if sep != "\t":
            known |= c == 9
        if sep is not None:
            sep_at = c == ord(sep)
            known |= sep_at
        at_end = np.zeros(m, bool)
        at_end[eols[eols < w1] - w0] = True
        line_of = np.cumsum(at_end, dtype=np.int32)         # the line of each byte of a line's text
        del at_end
        odd = np.zeros(nl, bool)

        def refuse(mask):
            odd[line_of[np.flatnonzero(mask)]] = True

        if not known.all():
            refuse(~known)
        # the numbers: runs of digits, points, exponents and signs, in Python's float syntax
        nump, digitp = _padded(num), _padded(digit)
        edges = np.flatnonzero(nump[1:] != nump[:-1])
        ts, te = edges[0::2], edges[1::2]                   # each number is c[ts:te]
        del edges
        bad = exp & ~nump[:-2]                              # first byte an exponent
        bad |= (exp | sign) & ~nump[2:]                     # last byte an exponent or a sign
        bad |= point & ~digitp[:-2] & ~digitp[2:]           # a point without a digit next to it
        bad[:-1] |= ((point[:-1] & (point[1:] | sign[1:])) | (exp[:-1] & (exp[1:] | point[1:]))
                     | (digit[:-1] & sign[1:]) | (sign[:-1] & (sign[1:] | exp[1:])))
        if bad.any():
            refuse(bad)
        del bad, nump, digitp
        first_at = np.zeros(m, bool)
        first_at[ts] = True
        token_of = np.cumsum(first_at, dtype=np.int32) - 1
        del first_at
        ntok = len(ts)
        e_at, p_at = np.full(ntok, -1, np.int64), np.full(ntok, -1, np.int64)
        if exp.any():                                       # in a number: at most a point, then an exponent
            specials = np.flatnonzero(point | exp)
            s_tok, s_exp = token_of[specials], exp[specials]
            wrong = (s_tok[1:] == s_tok[:-1]) & (s_exp[:-1] | ~s_exp[1:])
            e_at[s_tok[s_exp]] = specials[s_exp]
            p_at[s_tok[~s_exp]] = specials[~s_exp]
        else:
            specials = np.flatnonzero(point)
            s_tok = token_of[specials]
            wrong = s_tok[1:] == s_tok[:-1]
            p_at[s_tok] = specials
        if wrong.any():
            odd[line_of[specials[:-1][wrong]]] = True
        del specials, s_tok, token_of
        # the cells: two numbers a line, each bare or in a pair of quotes next to it
        count = np.bincount(line_of[ts], minlength=nl)
        rows = np.flatnonzero((count == 2) & ~odd)
        first = (np.cumsum(count) - count)[rows]
        second = first + 1
        ok = np.ones(len(rows), bool)
        q_after = q_before = None
        if quote.any():
            quotes = np.bincount(line_of[np.flatnonzero(quote)], minlength=nl)
            q_before = np.zeros(ntok, np.int64)
            q_before[ts > 0] = quote[ts[ts > 0] - 1]
            q_after = np.zeros(ntok, np.int64)
            q_after[te < m] = quote[te[te < m]]
            ok &= (q_before[first] == q_after[first]) & (q_before[second] == q_after[second])
            ok &= quotes[rows] == 2 * (q_before[first] + q_before[second])
        else:
            quotes = np.zeros(nl, np.int64)
        if sep is None:                                 # white space between the two numbers, not only quotes
            gap = ts[second] - te[first]
            if q_after is not None:
                gap = gap - q_after[first] - q_before[second]
            ok &= gap >= 1
        else:                                           # no separator before the first, one between the two
            seps = _counts(sep_at)
            ok &= seps[ts[first]] == seps[starts[rows] - w0]
            ok &= seps[ts[second]] - seps[te[first]] == 1
        rows, first, second = rows[ok], first[ok], second[ok]
        good = (count == 0) & (quotes == 0) & ~odd      # blank
        good[rows] = True
        self.odd = np.flatnonzero(~good)
        self.rows = rows
        tokens = np.empty(2 * len(rows), np.int64)
        tokens[0::2], tokens[1::2] = first, second
        self.numbers = _convert(c, digit, ts[tokens], te[tokens], p_at[tokens], e_at[tokens],
                                decimal_comma).reshape(-1, 2)


def _convert(c, digit, ts, te, p_at, e_at, decimal_comma):
    """The numbers c[ts:te] (checked: Python's float syntax; a point at p_at, an exponent at e_at,
    or -1) as float() converts them."""
    m, n = len(c), len(ts)
    head = c[ts]
    signed = (head == 43) | (head == 45)
    with_p, with_e = p_at >= 0, e_at >= 0
    exps = bool(with_e.any())
    end = np.where(with_e, e_at, te) if exps else te          # the mantissa's end
    ndigits = end - ts - with_p - signed
    scale = np.where(with_p, p_at + 1 - end, 0)                 # the power of ten: -(digits after the point) ...
    fast = ndigits <= _FAST_DIGITS
    if exps:                                                    # ... plus the exponent
        e = np.flatnonzero(with_e)
        e0 = e_at[e] + 1
        negative = c[e0] == 45
        d0 = e0 + (negative | (c[e0] == 43))
        size = te[e] - d0
        fast[e] &= size <= 3
        power = np.zeros(len(e), np.int64)
        for k in range(3):
            more = np.flatnonzero(size > k)
            power[more] = power[more] * 10 + (c[d0[more] + k] - 48)
        scale[e] += np.where(negative, -power, power)
        mark = np.zeros(m + 1, np.int8)                         # the exponents' digits are not the mantissa's
        mark[e_at[e]] = 1
        mark[te[e]] = -1
        mantissa = digit & (np.cumsum(mark[:-1], dtype=np.int8) == 0)
        del mark
    else:
        mantissa = digit
    fast &= (scale >= -22) & (scale <= 22)
    values = np.empty(n)
    where = np.flatnonzero(mantissa)
    every = bool(fast.all())
    nd = ndigits if every else ndigits[fast]
    if not every or len(where) != int(nd.sum()):                # digits of other numbers: the fast ones' picked
        lo = np.searchsorted(where, ts[fast])
        where = where[np.arange(int(nd.sum())) + np.repeat(lo - (np.cumsum(nd) - nd), nd)]
    if len(where):
        # the digits as an integer, a cumulative sum that may wrap modulo 2**64: its differences are exact
        last = np.cumsum(nd) - 1
        total = np.cumsum((c[where] - 48).astype(np.int64) * _INT_POWERS[np.repeat(last, nd) - np.arange(len(where))])
        digits = total[last]
        digits[1:] -= total[last[:-1]]
        # at most 15 digits, a power of ten of at most 22: one correctly rounded operation, as float()'s
        s = scale if every else scale[fast]
        sign = np.where((head if every else head[fast]) == 45, -1.0, 1.0)
        exact = digits.astype(np.float64) * _POWERS[np.maximum(s, 0)] / _POWERS[np.maximum(-s, 0)] * sign
        if every:
            values = exact
        else:
            values[fast] = exact
    if not every:                                               # float()'s own function, the numbers made plain text
        slow = np.flatnonzero(~fast)
        mark = np.zeros(m + 1, np.int8)
        mark[ts[slow]] = 1
        mark[te[slow]] = -1
        text = np.where(np.cumsum(mark[:-1], dtype=np.int8) > 0, c, np.uint8(32))
        if decimal_comma:
            text[text == 44] = 46
        plain = np.fromstring(text.tobytes(), sep=" ")
        if len(plain) != len(slow):
            raise _Disagree(f"{len(plain)} numbers converted of {len(slow)}")
        values[slow] = plain
    return values


class _Disagree(Exception):
    """The vectorised path judged a line otherwise than the row-by-row reader (a bug of its own)."""


def read(path, progress=None):
    """(times in s, values in rad) of a command file; CommandFileError naming what is wrong.

    ``progress``: a callable ``(done, total)`` (bytes of the file; e.g.
    ``orchestrator.engine.progress.Progress``), called after each chunk once the read has taken
    ``PROGRESS_AFTER`` seconds, the last call at ``(total, total)``; a quicker read never calls it.
    Same result and refusals as the row-by-row reader (``_read_rowwise``), numpy judging the lines
    in the usual forms (see Cost above, and the vectorised path below)."""
    path = Path(path)
    begun = time.monotonic()
    buf = _utf8(path, _data(path))
    a = np.frombuffer(buf, np.uint8)
    length, lineno = _longest(a, ascii=buf.isascii())
    if length > MAX_LINE:
        raise _long_line(path, lineno, length)
    sample = list(itertools.islice(_nonblank(buf), 50))
    header = sample[0][0] if sample else None
    sep = _separator([line for _, line in sample])
    try:
        t_parts, v_parts = _read_chunks(path, buf, a, sep, header, progress, begun)
    except _Disagree:
        return _fallback(path)
    del a, buf
    times, values = np.concatenate(t_parts), np.concatenate(v_parts)
    del t_parts, v_parts
    thrice = (times[:-2] == times[1:-1]) & (times[1:-1] == times[2:])
    if not len(times) or times[0] < 0 or thrice.any():
        _whole(path, times.tolist(), values.tolist())
        return _fallback(path)
    return times, values


def _utf8(path, data):
    """The text of ``data`` (as ``_text`` decodes it) as UTF-8 bytes: ``data`` itself when it is UTF-8 already."""
    if b"\0" not in data and not data.startswith((codecs.BOM_UTF8, codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        if data.isascii():
            return data
        try:
            data.decode("utf-8")
            return data
        except UnicodeDecodeError:
            pass
    return _text(path, data).encode("utf-8")


def _fallback(path):
    return _read_rowwise(path)


def _read_chunks(path, buf, a, sep, header, progress, begun):
    """The rows' (times, values) in parts, a chunk of the file at a time; CommandFileError at the
    first line that is no row."""
    decimal_comma = sep in ("\t", ";", None)
    n = len(a)
    factors = (1.0, DEG)
    t_parts, v_parts = [], []
    last = None                         # the time of the last row so far
    lines_before, w0, shown = 0, 0, False
    judge, count = True, 0              # judge with numpy (not worth it while most lines are odd; tried again every 8th chunk)
    while True:
        w1 = _chunk_end(buf, w0 + CHUNK)
        final = w1 >= n
        chunk = _Chunk(a, w0, w1, final, sep, decimal_comma, judge or count % 8 == 0)
        judge, count = 2 * len(chunk.odd) < len(chunk.starts), count + 1
        # the other lines, in order, split and converted as the row-by-row reader does
        stop, extra, pairs = None, [], []
        odd = chunk.odd
        if 4 * len(odd) > len(chunk.starts):       # many: the chunk's text split as the row-by-row reader splits it
            text = buf[w0:w1].decode("utf-8").replace("\r\n", "\n").replace("\r", "\n").split("\n")
            lines = zip(odd.tolist(), (text[i] for i in odd.tolist()))
        else:
            lines = ((i, buf[start:end].decode("utf-8"))
                     for i, start, end in zip(odd.tolist(), chunk.starts[odd].tolist(), chunk.ends[odd].tolist()))
        for i, line in lines:
            try:
                cells = _cells(line, sep)
            except csv.Error:           # the row-by-row reader meets it at this line
                stop = i
                break
            if not cells:
                continue
            try:
                numbers = [_number(c, decimal_comma) for c in cells]
            except ValueError:
                if lines_before + i + 1 == header:
                    factors = _header_units(path, cells)
                    continue
                stop = i
                break
            if len(numbers) != 2:
                stop = i
                break
            extra.append(i)
            pairs.append(numbers)
        rows, numbers = chunk.rows, chunk.numbers
        if extra:
            rows = np.concatenate((rows, extra))
            numbers = np.concatenate((numbers, np.array(pairs, dtype=float).reshape(-1, 2)))
            order = np.argsort(rows, kind="stable")
            rows, numbers = rows[order], numbers[order]
        if stop is not None:
            keep = rows < stop
            rows, numbers = rows[keep], numbers[keep]
        t, v = numbers[:, 0] * factors[0], numbers[:, 1] * factors[1]
        bad = ~(np.isfinite(t) & np.isfinite(v)) | (np.abs(v) > MAX_VALUE) | (np.abs(t) > MAX_TIME)
        bad[1:] |= t[1:] < t[:-1]
        if len(t) and last is not None:
            bad[0] |= t[0] < last
        if bad.any() or stop is not None:
            at = int(rows[np.argmax(bad)]) if bad.any() else stop
            if stop is not None:
                at = min(at, stop)
            before = t[rows < at]
            times = [float(before[-1])] if len(before) else ([] if last is None else [last])
            lineno = lines_before + at + 1
            line = buf[chunk.starts[at]:chunk.ends[at]].decode("utf-8")
            _rows(path, [(lineno, line)], sep, header, factors, times, [])
            raise _Disagree(f"line {lineno}: read as a row by _rows")
        t_parts.append(t)
        v_parts.append(v)
        if len(t):
            last = float(t[-1])
        if progress is not None and (shown or time.monotonic() - begun >= PROGRESS_AFTER):
            progress(w1, n)
            shown = True
        if final:
            return t_parts, v_parts
        lines_before += len(chunk.starts)
        w0 = w1


MAX_VALUE = 3600.0 * DEG
"""The largest command, in rad: ten turns. The paper gives no travel of the azimuth axis; ten turns
lie beyond any command of a turntable, and keep the antenna position's resolution in double
precision below 1e-12 deg. A value past it (1e308 deg) is a mistake in the file, not a command."""


MAX_TIME = 365 * 86400.0
"""The latest time of a command file, in s: a year (6.3e9 samples of 5 ms). A time past it (1e308 s)
is a mistake in the file; it cannot be the stop time of a run."""


def too_short(times, where):
    """Why a command of ``times`` (s) gives no run on its own (it spans less than one 5 ms sample
    period: a single row, or rows 1e-9 s apart), or None."""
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
    if times[-1] > MAX_TIME:
        raise CommandFileError(f"{where}: the time {times[-1]:g} s is past the {MAX_TIME:g} s a command may span "
                               f"(a year); allowed: 0 to {MAX_TIME:g} s")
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
