"""Results to files: CSV (display units, degrees) or Parquet, with a JSON sidecar.

``results/<name>.csv`` has a ``time`` column (s), the inputs that drove the run and
one column per recorded variable, ``Component.variable``, in the variable's display
unit (deg, deg/s, deg/s2 for angles; SI otherwise). ``results/<name>.json`` gives
each column's unit and description and the run's settings; a run that stopped early
says so there (``"partial"``: reason, time, FMU or signal), beside every sample up
to the stop.

A run streams its record (``ResultWriter``): samples go to disk a chunk at a time,
so memory stays flat however long the simulated time. The files are written under
temporary names unique to the run and renamed into place, the CSV and its sidecar
together, so a failed or interrupted write leaves no half-written file and two
runs never mix. While a command writes into a results folder it holds the folder's
lock (``.testbed.lock``); another command that wants to write there is refused
with a message that names the holder. Nothing is overwritten unless ``force``.
"""

import errno
import fcntl
import hashlib
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from antenna_testbed.components import __version__ as VERSION
from antenna_testbed.components.cores.parameters import PARAMETERS, to_display
from antenna_testbed.components.fmu.build import temporary_beside
from antenna_testbed.orchestrator.engine.errors import ExportError

FORMATS = ("csv", "parquet")
LOCK = ".testbed.lock"


def check_name(name, what="result name"):
    """``name`` if it is a file name of its own: no folder in it, not ``..``, not empty. A name that
    walked out of the results folder (``../elsewhere/x``, ``/abs/x``) would write, and with --force
    overwrite, files the folder's lock does not cover."""
    text = str(name)
    bad = (not text.strip() or text in (".", "..") or "\0" in text or "/" in text
           or (os.sep != "/" and os.sep in text) or (os.altsep and os.altsep in text))
    if bad:
        raise ExportError(f"{what} {text!r} is not allowed; allowed: a file name without a folder in it "
                          f"(the folder is --out)")
    return text


def run_key(identity):
    """A digest of what makes a run the same run (scenario, values, master, step, stop time, system
    package): a result whose sidecar carries it is that run's own, which its rerun replaces."""
    text = json.dumps(identity, sort_keys=True, default=_json_value)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _own(path, key):
    """True if the file ``path`` (a result or its sidecar) is the result of the run ``key``."""
    side = path.with_suffix(".json")
    try:
        return bool(key) and json.loads(side.read_text()).get("settings", {}).get("run_key") == key
    except (OSError, ValueError, AttributeError):
        return False


def check_writable(out_dir, names, force=False, key=None):
    """Raise ExportError unless every file in ``names`` (plain file names) can be (over)written in
    ``out_dir``: it does not exist, ``force``, or it is the earlier result of the same run (its
    sidecar carries ``key``, ``run_key``), which the rerun replaces."""
    for n in names:
        check_name(n, "file name")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ExportError(f"results folder {out} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ExportError(f"cannot create results folder {out}: {err.strerror}") from None
    if not os.access(out, os.W_OK):
        raise ExportError(f"results folder {out} is not writable")
    if not force:
        existing = [out / n for n in names if os.path.lexists(out / n) and not _own(out / n, key)]
        if existing:
            shown = ", ".join(p.name for p in existing[:2]) + (f" and {len(existing) - 2} more" if len(existing) > 2
                                                              else "")
            many = len(existing) > 1
            raise ExportError(f"{shown} already exist{'' if many else 's'} in {out}{' from another run' if key else ''}"
                              f"; pass --force to replace {'them' if many else 'it'}, or give this run another name "
                              f"or folder")
    return out


class FolderLock:
    """The exclusive lock of a results folder, held by one command at a time (``flock``).

    Re-entrant within a process (a command that writes several files takes it once).
    The lock file names its holder, which a refused command quotes.
    """

    _held = {}   # folder -> [file descriptor, depth]

    def __init__(self, folder):
        self.folder = Path(folder).resolve()

    def __enter__(self):
        held = FolderLock._held.get(self.folder)
        if held:
            held[1] += 1
            return self
        path = self.folder / LOCK
        try:
            fd = open_no_follow(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise ExportError(f"cannot lock results folder {self.folder}: {err.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 500, 0).decode(errors="replace").strip() or "another testbed command"
            os.close(fd)
            raise ExportError(f"results folder {self.folder} is in use by {holder}; wait for it to end or "
                              f"write elsewhere (--out)") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"process {os.getpid()} ({' '.join(Path(a).name if i == 0 else a for i, a in enumerate(sys.argv))[:200]})"
                  .encode("utf-8", "backslashreplace"), 0)      # an argument of bytes that are no UTF-8
        FolderLock._held[self.folder] = [fd, 1]
        return self

    def __exit__(self, *exc):
        held = FolderLock._held[self.folder]
        held[1] -= 1
        if held[1] == 0:
            del FolderLock._held[self.folder]
            os.ftruncate(held[0], 0)
            fcntl.flock(held[0], fcntl.LOCK_UN)
            os.close(held[0])


def open_no_follow(path, flags, mode=0o644):
    """``os.open`` of a file the project writes, never through a symbolic link: ExportError
    naming the link (a link in a results folder would have the write land in another file)."""
    try:
        return os.open(path, flags | getattr(os, "O_NOFOLLOW", 0), mode)
    except OSError:
        if os.path.islink(path):
            raise ExportError(f"{path} is a symbolic link (to {os.readlink(path)}); the files this project "
                              f"writes are never written through a link: remove it, or write elsewhere "
                              f"(--out)") from None
        raise


def _temporary(path):
    """A new, uniquely named file beside ``path`` (the run's own temporary name)."""
    return temporary_beside(Path(path))


def _os_error(path, err):
    if err.errno == errno.ENOSPC:
        return ExportError(f"cannot write {path}: no space left on device; nothing was written and existing "
                           f"results are unchanged")
    return ExportError(f"cannot write {path}: {err.strerror or err}")


def _atomic_write(path, write):
    """``write(temporary path)``, then the temporary renamed to ``path`` (never half a file there)."""
    path = Path(path)
    tmp = _temporary(path)
    try:
        write(tmp)
        tmp.replace(path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise _os_error(path, err) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def display_parameters(params):
    """{component: {name: {"value", "unit"}}} in display units, for sidecars and reports."""
    out = {}
    for comp, values in params.items():
        out[comp] = {}
        for name, v in values.items():
            p = PARAMETERS.get(comp, {}).get(name)
            if p is None:
                out[comp][name] = {"value": v}
            else:
                val = v if p.kind != "Real" else to_display(float(v), p.unit, p.display_unit)
                out[comp][name] = {"value": val, "unit": p.display_unit or p.unit}
    return out


def _json_value(x):
    if isinstance(x, (np.floating, np.integer)):
        return _finite(x.item())
    return str(x)


def _finite(x):
    """``x`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


class ResultWriter:
    """One run's record streamed to ``<name>.csv`` (or ``.parquet``), committed with ``<name>.json``.

    ``columns``/``meta`` are the master's; ``inputs`` maps each driven input to
    (column name, SI unit, display unit, factor to it, description). Use it as the
    master's sink, then ``commit(settings)``; ``abort()`` (or leaving the ``with``
    block by an exception) removes the temporary files and leaves the folder as it
    was. The folder is locked from the start to the commit.
    """

    def __init__(self, out_dir, name, columns, meta, inputs=None, force=False, fmt="csv", extra=None, key=None):
        if fmt not in FORMATS:
            raise ExportError(f"result format {fmt!r} is not allowed; allowed: {', '.join(FORMATS)}")
        self.key = key
        self.out = check_writable(out_dir, [f"{name}.{fmt}", f"{name}.json"], force, key)
        self.name, self.fmt, self.force, self.extra = name, fmt, force, dict(extra or {})
        if key:
            self.extra["run_key"] = key
        self.lock = FolderLock(self.out)
        self.lock.__enter__()
        try:
            check_writable(self.out, [f"{name}.{fmt}", f"{name}.json"], force, key)   # again, under the lock
            self.data_path, self.json_path = self.out / f"{name}.{fmt}", self.out / f"{name}.json"
            self.tmp = _temporary(self.data_path)
        except BaseException:
            self.lock.__exit__(None, None, None)
            raise
        self.inputs = dict(inputs or {})
        self.columns, self.meta = list(columns), meta
        self.header = ["time"] + [v[0] for v in self.inputs.values()] + self.columns
        self.factors = np.array([meta[c]["factor"] for c in self.columns])
        self.offsets = np.array([meta[c]["offset"] for c in self.columns])
        self.rows = 0
        self._file = None
        self._parquet = None
        self._side = None
        self.closed = False

    # ---------------------------------------------------------------- sink
    def _refuse_if_closed(self):
        if self.closed:
            raise ExportError(f"{self.data_path}: this result was abandoned after an earlier failure; nothing of it "
                              f"was kept, and existing results are unchanged")

    def write(self, time, data, driven):
        """Append a chunk: times (s), outputs (SI, master's column order), {input: SI values}."""
        self._refuse_if_closed()
        try:
            values = [np.asarray(time, dtype=float)]
            for key, (_, _, _, factor, _) in self.inputs.items():
                values.append(np.asarray(driven[key]) * factor)
            block = np.column_stack(values + [data * self.factors + self.offsets]) if len(time) else None
            if block is None:
                return
            if self.fmt == "csv":
                self._write_csv(block)
            else:
                self._write_parquet(block)
            self.rows += len(time)
        except OSError as err:
            self.abort()
            raise _os_error(self.data_path, err) from None

    def _write_csv(self, block):
        import pandas as pd

        if self._file is None:
            self._file = open(self.tmp, "w", newline="\n")
            self._file.write(",".join(self.header) + "\n")
        if not len(block):
            return
        # time as the grid point it is (0.015, not 0.014999999999999999); values in the shortest
        # form that reads back as the same number
        frame = pd.DataFrame(block[:, 1:])
        frame.insert(0, "time", [repr(round(t, 12)) for t in block[:, 0].tolist()])
        frame.to_csv(self._file, header=False, index=False, lineterminator="\n")

    def _write_parquet(self, block):
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({h: block[:, i] for i, h in enumerate(self.header)})
        if self._parquet is None:
            self._parquet = pq.ParquetWriter(str(self.tmp), table.schema)
        self._parquet.write_table(table)

    # ---------------------------------------------------------------- ending
    def sidecar(self, settings):
        cols = {"time": {"unit": "s", "description": "Communication point"}}
        for col, unit, disp, factor, desc in self.inputs.values():
            cols[col] = {"unit": disp, "si_unit": unit, "description": desc}
        for col in self.columns:
            m = self.meta[col]
            cols[col] = {"unit": m["display_unit"], "si_unit": m["unit"], "description": m["description"]}
        settings = dict(settings)
        settings["parameters"] = display_parameters(settings.get("parameters", {}))
        settings["version"] = VERSION
        settings.update(self.extra)
        return {"columns": cols, "samples": self.rows, "settings": settings}

    def commit(self, settings):
        """Close the data file and put it and its sidecar in place, together; return the data path."""
        self._refuse_if_closed()
        try:
            if self.fmt == "csv":
                if self._file is None:
                    self._write_csv(np.empty((0, len(self.header))))
                self._file.close()
            elif self._parquet is not None:
                self._parquet.close()
            else:
                self._write_parquet(np.empty((0, len(self.header))))
                self._parquet.close()
            self._side = _temporary(self.json_path)
            self._side.write_text(json.dumps(_finite(self.sidecar(settings)), indent=2, default=_json_value) + "\n")
            if not self.force:
                check_writable(self.out, [self.data_path.name, self.json_path.name], key=self.key)
            self.tmp.replace(self.data_path)
            self._side.replace(self.json_path)
            self._side = None
        except OSError as err:
            self.abort()
            raise _os_error(self.data_path, err) from None
        except BaseException:
            self.abort()
            raise
        self._release()
        return self.data_path

    def abort(self):
        """Remove the temporary files; the folder keeps what it had."""
        for f in (self._file, self._parquet):
            try:
                if f is not None:
                    f.close()
            except Exception:
                pass
        self._file = self._parquet = None
        self.tmp.unlink(missing_ok=True)
        if self._side is not None:
            self._side.unlink(missing_ok=True)
        self._release()

    def _release(self):
        if not self.closed:
            self.closed = True
            self.lock.__exit__(None, None, None)

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if not self.closed:
            self.abort()


def write_result(result, out_dir, name, force=False, extra=None, inputs=None, fmt="csv"):
    """Write a Result held in memory as ``<name>.csv`` (or ``.parquet``) and ``<name>.json``.

    ``inputs`` maps extra column names to (SI array, unit, display unit, factor, description),
    e.g. the command that drove the run. Returns the data file's path.
    """
    spec = {col: (col, unit, disp, factor, desc) for col, (_, unit, disp, factor, desc) in (inputs or {}).items()}
    driven = {col: np.asarray(values, dtype=float) for col, (values, *_rest) in (inputs or {}).items()}
    with ResultWriter(out_dir, name, result.columns, result.meta, spec, force=force, fmt=fmt, extra=extra) as w:
        w.write(result.time, result.data, driven)
        return w.commit(result.settings)
