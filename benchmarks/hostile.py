"""A hostile-input pass: some 740 inputs a hostile or careless user would give the tool.

    python -m antenna_testbed.benchmarks.hostile --out /tmp/hostile            # the whole pass, about 5 min on 2 cores
    python -m antenna_testbed.benchmarks.hostile --out /tmp/h --only 'ssp-|sweep-'   # some of its cases
    python -m antenna_testbed.benchmarks.hostile --list                        # the cases, one a line

Each case builds its inputs in a folder of its own (beside an earlier result,
``results/rate-offset-5.csv`` and ``.json``, and a file outside the results folder,
``outside/keep.txt``), runs one command in a fresh process (``testbed ...``, the package
copier, or a Python script calling ``antenna_testbed.api``) with a time limit, and is
classified into exactly one outcome:

* **refused**: a non-zero exit with one clear line on stderr (besides ``testbed: warning:``
  lines and argparse's usage lines), no Python traceback;
* **correct**: the exit status the case expects (0, or 130/143 for a signal) and a result
  that is right, checked by the case (the rows of the CSV, the values in its sidecar, the
  command column, a PNG, the sweep's table);
* **silently wrong**: that exit status, but a wrong or misleading result (each case says
  what a right result is: ``right`` in hostile.json);
* **crash/hang**: killed by a signal (a segfault, an abort) or still running at the time
  limit (``--timeout``, default 60 s);
* **unhandled**: a Python traceback or "internal error" on stderr, or a non-zero exit
  without one clear line;
* **lost**: a file the user had before the command (an earlier result, a file outside the
  results folder, a symbolic link's target, the case's inputs) changed or gone: every file
  of the case's folder is hashed before and after (a folder's ``.testbed.lock``, which every
  command rewrites, aside).

A case may accept a refusal or a right result ("either"); one whose right result is a
run (``expect: correct``) and that was refused is listed apart. The kinds of case: ``--set``
values, stop time and step size, command files, SSP packages, SSV parameter sets, FMUs
in a package, copies of a package, results folders, ``testbed plot``, sweep specs,
``--scheduler`` at things that are not a Dask scheduler (servers this script starts: one
that never answers, an HTTP server, one that sends garbage, one that closes at once,
one that announces a frame of 2^62 bytes, and a port nothing listens on), signals at
known points (a ``.*.part`` file with data in the results folder, a sweep's journal with
a result in it), calls of ``antenna_testbed.api``, and the command line itself.

The FMUs are built afresh from this checkout into the pass's folder (``--fmus`` runs an
existing folder's instead, which is only read). Cases that need a folder the user cannot
write run without root's CAP_DAC_OVERRIDE (``setpriv``), and are left out where that cannot
be done. Writes ``hostile.json`` (every case: name, kind, command, outcome, exit status, last
stderr line, what a right result is, what happened) into ``--out``, prints a table of
kinds and outcomes and every case that is neither refused nor correct.
"""

import argparse
import codecs
import contextlib
import fcntl
import gzip
import hashlib
import http.server
import importlib.util
import io
import json
import math
import os
import re
import shlex
import shutil
import signal
import socket
import stat
import struct
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path
from antenna_testbed.orchestrator.engine.display import plain
from antenna_testbed.components import __version__

OUTCOMES = ("refused", "correct", "silently wrong", "crash/hang", "unhandled", "lost")
KINDS = {
    "set": "`--set` values",
    "time": "`--stop-time`, `--step-size`, `--call-timeout`, `--master`",
    "cmd": "command files",
    "ssp": "SSP packages (zip, SSD, connections, step, units)",
    "ssv": "SSV parameter sets",
    "fmu": "FMUs in a package",
    "derive": "copies of a package (`orchestrator.system`)",
    "results": "results folders, names, locks, links",
    "plot": "`testbed plot`",
    "sweep": "sweep specs and options",
    "scheduler": "`--scheduler` at what is not a Dask scheduler",
    "signal": "signals at known points",
    "api": "`antenna_testbed.api` calls",
    "cli": "the command line, environment, streams",
}
DEG = math.pi / 180.0
R2D = 180.0 / math.pi
REPO = Path(__file__).resolve().parents[1]
SENTINEL = {"rate-offset-5.csv": "time,PositionController.position_command\n0.0,0.0\n", "rate-offset-5.json": "{}\n"}
KEEP = "outside/keep.txt"
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
CAN_DROP_DAC = os.geteuid() == 0 and shutil.which("setpriv") is not None
DROP_DAC = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--"]
UNIQUE = f"testbed-hostile-{os.getpid()}"
"""A name no other program uses: files that a case must never create outside its folder."""


# ------------------------------------------------------------------ cases
@dataclass
class Case:
    name: str
    kind: str
    argv: list                 # after the program; tokens @D @F @OUT @PKG @TCP_* replaced (see Ctx.sub)
    right: str                 # what a right result is
    expect: str = "refused"    # "refused", "correct" or "either"
    check: object = None       # (ctx, res) -> None if the result is right, else what is wrong
    exit_ok: tuple = (0,)      # exit statuses whose result `check` judges
    setup: object = None       # (ctx) -> None: inputs into ctx.dir
    during: object = None      # (ctx, proc) -> None: while the command runs (signals)
    before: list = None        # [(argv, during)]: commands run first, their outcome not counted
    teardown: object = None
    may_change: tuple = ()     # paths (relative to the case's folder) the command may rewrite
    prog: str = "testbed"      # "testbed", "system" (the package copier), "python", "sh"
    env: dict = None
    drop_dac: bool = False
    timeout: float = None
    stdout_to: str = None      # a file stdout goes to (e.g. /dev/full), instead of the log
    show: str = None           # the command as shown in the report (default: the command line)


class Ctx:
    """A case's folder and what the case can build in it."""

    def __init__(self, case, root, fmus, listeners):
        self.case, self.fmus, self.listeners = case, Path(fmus), listeners
        self.dir = root / "cases" / case.name
        self.logs = root / "logs"
        self.out = self.dir / "results"
        self.pkg = self.dir / "pkg"
        self.bg = []

    def sub(self, text):
        text = str(text)
        tokens = {"@OUT": "results", "@PKG": "pkg", "@F": str(self.fmus), "@D": ".", "@ABS": str(self.dir)}
        tokens.update({f"@{k}": v for k, v in self.listeners.items()})
        for key in sorted(tokens, key=len, reverse=True):
            text = text.replace(key, tokens[key])
        return text

    def path(self, rel):
        return self.dir / rel

    def file(self, rel, data):
        p = self.dir / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
        return p

    def base_result(self, rel="results/small-step.csv"):
        """A real result (CSV and sidecar) of small-step over 0.5 s, from the pass's own run."""
        base = self.fmus.parent / "base"
        dst = self.path(rel)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(base / "small-step.csv", dst)
        shutil.copyfile(base / "small-step.json", dst.with_suffix(".json"))
        return dst


@dataclass
class Res:
    rc: object                 # int, or None after the time limit
    stdout: str
    stderr: str
    seconds: float
    timeout: bool = False
    leftover: bool = False     # processes of the command still running after it ended
    extra: dict = field(default_factory=dict)


# ------------------------------------------------------------------ package edits
def edit_zip(src, dest, edit):
    """A copy of the zip ``src`` whose members pass through ``edit(name, bytes) -> bytes or None``;
    ``edit`` may return a list of (name, bytes) to add members."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for info in z.infolist():
            data = edit(info.filename, z.read(info))
            if data is None:
                continue
            if isinstance(data, list):
                for name, body in data:
                    out.writestr(name, body)
            else:
                out.writestr(info, data)
    return dest


def once(text, old, new):
    """``text`` with ``old`` replaced; ``old`` must be there (an edit that changes nothing is a bug)."""
    assert old in text, f"edit anchor not found: {old[:80]!r}"
    return text.replace(old, new)


def ssd_pkg(edit, src="testbed.ssp"):
    """setup: pkg/testbed.ssp, the package whose SystemStructure.ssd (bytes) passes through ``edit``."""
    def setup(ctx):
        edit_zip(ctx.fmus / src, ctx.pkg / "testbed.ssp",
                 lambda n, d: edit(d) if n == "SystemStructure.ssd" else d)
    return setup


def member_pkg(edit):
    def setup(ctx):
        edit_zip(ctx.fmus / "testbed.ssp", ctx.pkg / "testbed.ssp", edit)
    return setup


def ssv_pkg(component, old, new):
    def edit(n, d):
        return once(d, old.encode(), new.encode()) if n == f"resources/{component}.ssv" else d
    return member_pkg(edit)


def fmu_pkg(component, edit_inner):
    """setup: the package whose ``component`` FMU's members pass through ``edit_inner``."""
    def setup(ctx):
        def edit(n, d):
            if n != f"resources/{component}.fmu":
                return d
            inner = ctx.dir / "inner"
            inner.mkdir(exist_ok=True)
            (inner / "orig.fmu").write_bytes(d)
            edit_zip(inner / "orig.fmu", inner / "edited.fmu", edit_inner)
            return (inner / "edited.fmu").read_bytes()
        edit_zip(ctx.fmus / "testbed.ssp", ctx.pkg / "testbed.ssp", edit)
        shutil.rmtree(ctx.dir / "inner", ignore_errors=True)
    return setup


def units_pkg(connectors=None, units=None, connection=None, suppress=None, transform=None):
    """setup: the package with ``connectors`` ({(component, connector): unit}) in other units, the
    ``units`` ({name: ssc:BaseUnit attributes}) defined, and the encoder's connection given an
    ssc:LinearTransformation (``transform``: its attributes) and suppressUnitConversion."""
    import xml.etree.ElementTree as ET

    def q(prefix, tag):
        return f"{{{NS[prefix]}}}{tag}"

    def edit(data):
        for prefix, uri in (("ssd", NS["ssd"]), ("ssc", NS["ssc"]), ("ssv", NS["ssv"])):
            ET.register_namespace(prefix, uri)
        root = ET.fromstring(data)
        for comp in root.iter(q("ssd", "Component")):
            for conn in comp.iter(q("ssd", "Connector")):
                unit = (connectors or {}).get((comp.get("name"), conn.get("name")))
                if unit:
                    conn.find("ssc:Real", NS).set("unit", unit)
        table = root.find("ssd:Units", NS)
        for name, base in (units or {}).items():
            ET.SubElement(ET.SubElement(table, q("ssc", "Unit"), {"name": name}), q("ssc", "BaseUnit"), base)
        for c in root.iter(q("ssd", "Connection")):
            if (c.get("startElement"), c.get("endConnector")) == ("Plant", "encoder_position"):
                if transform is not None:
                    ET.SubElement(c, q("ssc", "LinearTransformation"), transform)
                if suppress is not None:
                    c.set("suppressUnitConversion", suppress)
        return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    return ssd_pkg(edit)


def load_tamper():
    """``tamper`` of tests/packages.py (a package whose FMU carries an edited module), or None."""
    path = REPO / "tests" / "packages.py"
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location("hostile_packages", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.tamper


TAMPER = load_tamper()
STEP_ANCHOR = '        """Nothing to remember: a proportional controller."""'
OUTPUT_ANCHOR = "        return self.command_gain * rate_command - self.feedback_gain * rate_feedback\n"


def tampered(code, anchor=STEP_ANCHOR):
    """setup: the package whose RateLoop runs ``code`` in its step from the 21st (t = 0.1 s)."""
    def setup(ctx):
        body = ('        self.n = getattr(self, "n", 0) + 1\n        if self.n > 20:\n'
                + "".join(f"            {line}\n" for line in code.splitlines()))
        if anchor == OUTPUT_ANCHOR:
            body += anchor
        ctx.pkg.mkdir(parents=True, exist_ok=True)
        TAMPER(ctx.fmus / "testbed.ssp", ctx.pkg / "testbed.ssp", "RateLoop", "cores/rate_loop.py",
               lambda t: once(t, anchor, body.rstrip("\n") if anchor == STEP_ANCHOR else body))
        for leftover in ("RateLoop.fmu", "RateLoop.edited.fmu"):
            (ctx.pkg / leftover).unlink(missing_ok=True)
    return setup


# ------------------------------------------------------------------ checks
def _new_files(ctx, suffixes=(".csv",), folder=None):
    folder = folder or ctx.out
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.suffix in suffixes and not p.name.startswith(".")
                  and p.name not in SENTINEL and str(p.relative_to(ctx.dir)) not in ctx.before)


def _read_result(ctx, fmt="csv", folder=None):
    """(DataFrame, sidecar) of the one new result of the case, or a string saying what is wrong."""
    import pandas as pd

    new = _new_files(ctx, (f".{fmt}",), folder)
    if len(new) != 1:
        return f"{len(new)} new result files in {(folder or ctx.out).relative_to(ctx.dir)} (expected 1)"
    path = new[0]
    try:
        df = pd.read_parquet(path) if fmt == "parquet" else pd.read_csv(path)
    except Exception as err:
        return f"{path.name} is not readable: {type(err).__name__}: {err}"
    side = path.with_suffix(".json")
    try:
        sidecar = json.loads(side.read_text())
    except Exception as err:
        return f"{side.name}: {type(err).__name__}: {err}"
    return df, sidecar


def result_problem(ctx, rows=101, step=0.005, stop=None, fmt="csv", folder=None, partial=False):
    """None if the case's new result has ``rows`` samples ``step`` apart from 0, every value finite,
    a sidecar that agrees (and is not, or is, marked partial); else what is wrong. Also returns
    (df, sidecar) through ctx.result."""
    import numpy as np

    got = _read_result(ctx, fmt, folder)
    if isinstance(got, str):
        return got
    df, sidecar = got
    ctx.result = (df, sidecar)
    t = df["time"].to_numpy(dtype=float) if "time" in df else None
    if t is None:
        return "no time column"
    settings = sidecar.get("settings", {})
    if partial:
        if "partial" not in settings:
            return "the sidecar does not mark the run partial"
        if not len(t):
            return "no samples kept"
    else:
        if "partial" in settings:
            return f"marked partial: {settings['partial']}"
        if rows is not None and len(t) != rows:
            return f"{len(t)} rows (expected {rows})"
    if len(t) and abs(t[0]) > 1e-12:
        return f"first time {t[0]}"
    if len(t) > 1 and step is not None and np.max(np.abs(np.diff(t) - step)) > 1e-9:
        return f"times not {step} s apart (diffs {np.min(np.diff(t)):g} to {np.max(np.diff(t)):g})"
    values = df.drop(columns=["time"]).to_numpy(dtype=float)
    if not np.all(np.isfinite(values)):
        return "non-finite values in the result"
    if sidecar.get("samples", len(t)) != len(t):
        return f"sidecar says {sidecar.get('samples')} samples, file has {len(t)}"
    if stop is not None and not math.isclose(settings.get("stop_time_s", stop), stop, rel_tol=1e-9):
        return f"sidecar stop time {settings.get('stop_time_s')} (expected {stop})"
    return None


def run_ok(rows=101, step=0.005, stop=None, fmt="csv", extra=None):
    def check(ctx, res):
        problem = result_problem(ctx, rows, step, stop, fmt)
        if problem is None and extra:
            problem = extra(ctx, *ctx.result)
        return problem
    return check


def close(a, b, rel=1e-9, abs_=1e-15):
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b or a == b and type(a) is type(b)
    try:
        return math.isclose(float(a), float(b), rel_tol=rel, abs_tol=abs_)
    except (TypeError, ValueError):
        return False


def param(comp, name, allowed, rows=101):
    """check: the run's sidecar holds ``comp.name`` as one of ``allowed`` (display units); with
    ``allowed`` empty any run is wrong (the value should have been refused)."""
    def check(ctx, res):
        problem = result_problem(ctx, rows)
        if problem and not allowed:
            return f"exit 0 ({problem})"
        if problem:
            return problem
        _, sidecar = ctx.result
        try:
            v = sidecar["settings"]["parameters"][comp][name]["value"]
        except (KeyError, TypeError):
            return f"the sidecar has no value of {comp}.{name}"
        if not allowed:
            return f"ran with {comp}.{name} = {v!r}"
        if any(close(v, a) for a in allowed):
            return None
        return f"ran with {comp}.{name} = {v!r}, not {' or '.join(map(repr, allowed))}"
    return check


def command_is(points, rows=101, step=0.005, hold_before=None):
    """check: the run's command column is the linear interpolation of ``points`` [(t s, deg)]
    (held after the last; before the first at ``hold_before``, default its value)."""
    import numpy as np

    def check(ctx, res):
        problem = result_problem(ctx, rows, step)
        if problem:
            return problem
        df, _ = ctx.result
        t = df["time"].to_numpy(float)
        col = df["PositionController.position_command"].to_numpy(float)
        ts = [p[0] for p in points]
        vs = [p[1] for p in points]
        want = np.interp(t, ts, vs)
        if hold_before is not None:
            want[t < ts[0]] = hold_before
        err = np.max(np.abs(col - want))
        if err > 1e-9 * max(1.0, np.max(np.abs(want))):
            i = int(np.argmax(np.abs(col - want)))
            return f"command {col[i]:g} deg at t = {t[i]:g} s, expected {want[i]:g} (file read wrongly)"
        return None
    return check


def servo_converted(to_input, rows=101):
    """check: PositionController.servo_error = preprocessed_command - the encoder input the FMU got,
    that input being ``to_input(encoder in deg)`` (the connection's conversion), in rad, shown in deg."""
    import numpy as np

    def check(ctx, res):
        problem = result_problem(ctx, rows)
        if problem:
            return problem
        df, _ = ctx.result
        enc = df["Plant.encoder_position"].to_numpy(float)
        pre = df["PositionController.preprocessed_command"].to_numpy(float)
        servo = df["PositionController.servo_error"].to_numpy(float)
        want = pre - R2D * to_input(enc)
        err = np.max(np.abs(servo - want))
        if err > 1e-9 * max(1e-6, np.max(np.abs(want))):
            return f"the encoder input was not converted as declared (servo error off by up to {err:g} deg)"
        return None
    return check


def png_ok(rel):
    def check(ctx, res):
        p = ctx.path(rel)
        if not p.is_file() or p.is_symlink():
            return f"{rel} was not written"
        head = p.read_bytes()[:8]
        if head != b"\x89PNG\r\n\x1a\n" or p.stat().st_size < 1000:
            return f"{rel} is not a PNG"
        return None
    return check


def must_refuse(what):
    def check(ctx, res):
        return f"exit 0: {what}"
    return check


def nothing_at(*paths, then=None):
    """check: no file was created at ``paths`` (outside the results folder), then ``then``."""
    def check(ctx, res):
        for p in paths:
            if ctx.path(ctx.sub(p)).exists() or os.path.lexists(ctx.sub(p)):
                return f"wrote {ctx.sub(p)}, outside the results folder"
        return then(ctx, res) if then else None
    return check


def sweep_ok(n, name="sweep-small-step", column=None, values=None, failed=0):
    """check: the sweep's table has ``n`` rows, ``failed`` of them failed with their error, the
    others ok, and (``column``) the values ``values``."""
    import pandas as pd

    def check(ctx, res):
        path = ctx.out / f"{name}.csv"
        if not path.is_file():
            return f"no table {path.relative_to(ctx.dir)}"
        try:
            df = pd.read_csv(path)
        except Exception as err:
            return f"table not readable: {err}"
        if len(df) != n:
            return f"{len(df)} rows in the table (expected {n})"
        bad = df[df["status"] != "ok"]
        if len(bad) != failed:
            return f"{len(bad)} failed runs (expected {failed}): {list(bad.get('error', []))[:2]}"
        if failed and bad["error"].isna().any():
            return "a failed run without its error"
        if column:
            if column not in df:
                return f"no column {column}"
            got = sorted(df[column].tolist())
            if len(got) != len(values) or not all(close(a, b) for a, b in zip(got, sorted(values))):
                return f"{column} = {got}, expected {sorted(values)}"
        return None
    return check


def api_ok(**want):
    """check of an API case: what the script recorded of the call's return value (api-run.json)."""
    def check(ctx, res):
        try:
            info = json.loads(ctx.path("api-run.json").read_text())
        except Exception as err:
            return f"no record of the call ({err})"
        for key, value in want.items():
            if key == "params":
                for dotted, v in value.items():
                    comp, name = dotted.split(".")
                    got = info.get("params", {}).get(comp, {}).get(name)
                    if not close(got, v) and got != v:
                        return f"ran with {dotted} = {got!r} (expected {v!r})"
            elif key == "command":
                import numpy as np

                t, c = np.array(info.get("times", [])), np.array(info.get("command", []))
                ts, vs = zip(*value)
                if not len(t) or np.max(np.abs(c - np.interp(t, ts, vs))) > 1e-9:
                    return "the command is not the one given"
            elif not close(info.get(key), value) and info.get(key) != value:
                return f"{key} = {info.get(key)!r} (expected {value!r})"
        return None
    return check


def accepted(what):
    """check of an API case whose right result is a refusal."""
    def check(ctx, res):
        try:
            info = json.loads(ctx.path("api-run.json").read_text())
        except Exception:
            info = {}
        shown = {k: info[k] for k in ("rows", "stop", "step", "master") if k in info}
        return f"accepted ({what}); returned {shown or info.get('type', '?')}"
    return check


# ------------------------------------------------------------------ running
def wait_for(cond, proc, limit=60.0):
    t0 = time.monotonic()
    while not cond():
        if proc.poll() is not None or time.monotonic() - t0 > limit:
            return False
        time.sleep(0.02)
    return True


def part_has_data(ctx):
    return any(p.stat().st_size > 0 for p in ctx.out.glob(".*.part")) if ctx.out.is_dir() else False


def journal_lines(ctx, name="sweep-small-step", n=2):
    p = ctx.out / f"{name}.journal.jsonl"
    return lambda: p.is_file() and p.read_bytes().count(b"\n") >= n


def send(sig, when="part", group=False, twice=None, name="sweep-small-step"):
    """during: send ``sig`` to the command (``group``: to its process group, as a terminal's Ctrl-C
    does) once ``when`` ("part": a .*.part file with data; "lock": the folder locked; "journal": a
    result in the sweep's journal; "build": the build's first file under a temporary name in
    fmus/; a number: seconds after the start); ``twice``: again after that many seconds."""
    def during(ctx, proc):
        lock = ctx.out / ".testbed.lock"
        cond = {"part": lambda: part_has_data(ctx),
                "lock": lambda: lock.is_file() and lock.stat().st_size > 0,
                "journal": journal_lines(ctx, name),
                "build": lambda: any(ctx.path("fmus").glob(".*.part"))}.get(when)
        if cond is None:
            time.sleep(float(when))
            reached = proc.poll() is None
        else:
            reached = wait_for(cond, proc)
        ctx.signal_point = reached
        if proc.poll() is not None:
            return
        (os.killpg if group else os.kill)(proc.pid, sig)
        if twice is not None:
            time.sleep(twice)
            if proc.poll() is None:
                (os.killpg if group else os.kill)(proc.pid, sig)
    return during


def command_of(case, ctx):
    argv = [ctx.sub(a) for a in case.argv]
    if case.prog == "testbed":
        return [sys.executable, "-m", "antenna_testbed.orchestrator", *argv], "testbed " + shlex.join(argv)
    if case.prog == "system":
        return ([sys.executable, "-m", "antenna_testbed.orchestrator.engine.system", *argv],
                "python -m antenna_testbed.orchestrator.engine.system " + shlex.join(argv))
    if case.prog == "python":
        return [sys.executable, *argv], "python " + shlex.join(argv)
    if case.prog == "sh":
        return ["/bin/sh", "-c", argv[0]], argv[0]
    raise ValueError(case.prog)


def execute(cmd, ctx, env, timeout, during=None, tag="", stdout_to=None):
    """Run ``cmd`` in the case's folder in a session of its own, stdout and stderr to files;
    ``during(ctx, proc)`` while it runs. At the time limit its whole process group is killed."""
    out_path, err_path = ctx.logs / f"{ctx.case.name}{tag}.out", ctx.logs / f"{ctx.case.name}{tag}.err"
    t0 = time.monotonic()
    with open(stdout_to or out_path, "wb") as out, open(err_path, "wb") as err:
        proc = subprocess.Popen(cmd, cwd=ctx.dir, env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=err,
                                start_new_session=True)
        timed_out = False
        try:
            if during:
                during(ctx, proc)
            proc.wait(timeout=max(1.0, timeout - (time.monotonic() - t0)))
        except subprocess.TimeoutExpired:
            timed_out = True
        finally:
            leftover = False
            if timed_out or proc.poll() is None:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(proc.pid, signal.SIGKILL)
            else:
                t1 = time.monotonic()
                while group_alive(proc.pid) and time.monotonic() - t1 < 3.0:   # children on their way out
                    time.sleep(0.1)
                if group_alive(proc.pid):
                    leftover = True
                    with contextlib.suppress(ProcessLookupError, PermissionError):
                        os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    seconds = time.monotonic() - t0
    read = lambda p: p.read_bytes().decode(errors="replace") if p.is_file() else ""
    return Res(None if timed_out else proc.returncode, read(out_path) if not stdout_to else "", read(err_path),
               round(seconds, 2), timed_out, leftover and not timed_out)


def group_alive(pgid):
    """Whether a process of the group ``pgid`` (the session the pass started) is running, zombies aside."""
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False


def snapshot(folder):
    """{relative path: ("file", sha256) | ("link", target)} of everything under ``folder``."""
    snap = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(folder))
            if name.startswith(".") and name.endswith(".part") and not p.is_symlink():
                continue                            # the tool's own temporary files
            if p.is_symlink():
                snap[rel] = ("link", os.readlink(p))
            elif p.is_file():
                if name == ".testbed.lock":
                    continue
                h = hashlib.sha256()
                with contextlib.suppress(OSError), open(p, "rb") as f:
                    for block in iter(lambda: f.read(1 << 20), b""):
                        h.update(block)
                snap[rel] = ("file", h.hexdigest())
            elif stat.S_ISFIFO(p.lstat().st_mode):
                snap[rel] = ("fifo", "")
    return snap


def meaningful(stderr):
    """stderr's lines without warnings and argparse's usage lines."""
    lines = [line for line in stderr.splitlines() if line.strip() and not line.startswith("testbed: warning:")]
    if lines and lines[0].startswith("usage:"):
        i = 1
        while i < len(lines) and lines[i].startswith(" "):
            i += 1
        lines = lines[i:]
    return lines


def printable(text):
    """``text`` with what UTF-8 cannot hold (the surrogates of a name in another encoding) escaped."""
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def classify(case, ctx, res, lost):
    """(outcome, what happened)."""
    if lost:
        return "lost", "changed or gone: " + ", ".join(lost[:4])
    if res.timeout:
        return "crash/hang", f"still running after {res.seconds:g} s (killed)"
    if res.rc < 0:
        return "crash/hang", f"killed by {signal.Signals(-res.rc).name}"
    if "Traceback (most recent call last)" in res.stderr or "internal error" in res.stderr:
        return "unhandled", (meaningful(res.stderr) or [""])[-1][:300]
    lines = meaningful(res.stderr)
    if res.rc in case.exit_ok:
        problem = case.check(ctx, res) if case.check else None
        if problem is None:
            return "correct", ""
        return "silently wrong", problem
    if res.rc == 0:
        return "silently wrong", f"exit 0 where exit {'/'.join(map(str, case.exit_ok))} was right"
    if len(lines) == 1:
        return "refused", ""
    return "unhandled", f"exit {res.rc} with {len(lines)} lines on stderr, not one clear line"


def run_case(case, root, fmus, listeners, base_env, default_timeout):
    ctx = Ctx(case, root, fmus, listeners)
    shutil.rmtree(ctx.dir, ignore_errors=True)
    (ctx.dir / "outside").mkdir(parents=True)
    ctx.out.mkdir()
    for name, text in SENTINEL.items():
        (ctx.out / name).write_text(text)
    ctx.file(KEEP, "a file of the user's, outside the results folder\n")
    record = {"name": case.name, "kind": case.kind, "right": case.right, "expected": case.expect}
    try:
        if case.setup:
            case.setup(ctx)
        ctx.before = snapshot(ctx.dir)
        env = dict(base_env, **(case.env or {}))
        env = {k: v for k, v in env.items() if v is not None}
        timeout = case.timeout or default_timeout
        for i, (argv, during) in enumerate(case.before or []):
            pre = Case(case.name, case.kind, argv, "", prog=case.prog)
            cmd, _ = command_of(pre, ctx)
            execute(cmd, ctx, env, timeout, during, tag=f".before{i}")
        cmd, shown = command_of(case, ctx)
        shown = case.show or shown
        if case.drop_dac:
            cmd = DROP_DAC + cmd
        res = execute(cmd, ctx, env, timeout, case.during, stdout_to=case.stdout_to and ctx.sub(case.stdout_to))
        after = snapshot(ctx.dir)
        lost = [p for p, v in ctx.before.items() if p not in case.may_change and after.get(p) != v]
        outcome, note = classify(case, ctx, res, lost)
    except Exception as err:                 # a fault of this script, not of the tool
        import traceback

        record.update(outcome="pass error", note=f"{type(err).__name__}: {err}",
                      trace=traceback.format_exc()[-1500:], command="", exit=None, stderr_last="")
        return record
    finally:
        if case.teardown:
            with contextlib.suppress(Exception):
                case.teardown(ctx)
        for p in ctx.bg:
            with contextlib.suppress(Exception):
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
    if res.leftover:
        note = (note + "; " if note else "") + "left processes running after it ended (killed)"
    last = (meaningful(res.stderr) or res.stderr.strip().splitlines() or [""])[-1]
    shown, note = printable(shown), printable(note)
    record.update(command=shown, outcome=outcome, note=note,
                  exit="timeout" if res.timeout else (f"signal {signal.Signals(-res.rc).name}" if res.rc < 0
                                                      else res.rc),
                  stderr_last=last[:400], seconds=res.seconds)
    if case.expect == "correct" and outcome == "refused":
        record["refused_valid"] = True
    if outcome in ("refused", "correct") and not case.during:
        shutil.rmtree(ctx.dir, ignore_errors=True)   # keep the folders of the cases worth a look
    return record


# ------------------------------------------------------------------ servers that are not Dask schedulers
class Listeners:
    """Servers on 127.0.0.1 for --scheduler: what a mistyped address may reach."""

    def __init__(self):
        self.socks, self.conns, self.stop = [], [], threading.Event()
        self.addresses = {}

    def _server(self, name, on_accept):
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", 0))
        s.listen(64)
        s.settimeout(0.2)
        self.socks.append(s)
        self.addresses[name] = f"127.0.0.1:{s.getsockname()[1]}"

        def loop():
            while not self.stop.is_set():
                try:
                    c, _ = s.accept()
                except OSError:                    # the accept's time-out included
                    continue
                self.conns.append(c)
                with contextlib.suppress(OSError):
                    on_accept(c)
        threading.Thread(target=loop, daemon=True).start()

    def __enter__(self):
        self._server("SILENT", lambda c: None)                               # accepts, never answers
        self._server("GARBAGE", lambda c: c.sendall(os.urandom(4096)))       # random bytes, then silence
        self._server("CLOSER", lambda c: c.close())                          # closes at once
        self._server("HUGE", lambda c: c.sendall(struct.pack("<QQ", 1, 2**62) + b"\0" * 64))   # a 2^62-byte frame

        class Hello(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                self.send_response(200)
                self.end_headers()
                self.wfile.write(b"<html>hello</html>")
            do_POST = do_GET

            def log_message(self, *a):
                pass

        self.http = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Hello)
        self.http.daemon_threads = True
        threading.Thread(target=self.http.serve_forever, daemon=True).start()
        self.addresses["HTTP"] = f"127.0.0.1:{self.http.server_address[1]}"
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        self.addresses["CLOSED"] = f"127.0.0.1:{s.getsockname()[1]}"        # nothing listens there
        s.close()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.http.shutdown()
        for c in self.conns + self.socks:
            with contextlib.suppress(OSError):
                c.close()


# ------------------------------------------------------------------ the cases
RUN = ["--fmus", "@F", "run"]
SHORT = ["--stop-time", "0.5", "--out", "@OUT", "--quiet"]


def small(*extra, scenario="small-step"):
    return RUN + [scenario, *extra, *SHORT]


def pkg_run(*extra, scenario="small-step"):
    return ["--fmus", "@PKG", "run", scenario, *extra, *SHORT]


def set_cases():
    R, A, I, B, M, V = ("RateLoop.k_rate", "Plant.encoder_resolution", "Plant.substeps",
                        "PositionController.cpp_enabled", "Backlash.mode", "PositionController.v_max")
    bad = ["nan", "NaN", "-nan", "inf", "-inf", "+inf", "Infinity", "1e309", "-1e309", "1_0", "0x10", "0b1", "1e",
           "e1", "", " ", "1,2", "1.2.3", "--1", "1.2j", "true", "0.5%", "1/2", "2**3", "None", "0.5 0.6"]
    table = {
        R: [(v, []) for v in bad] + [("١", [1.0]), ("１", [1.0]), ("1.2deg", []), ("1.2 deg", []),
            ("0.3", [0.3], "correct"), ("1e-1", [0.1], "correct"), (" 0.3", [0.3]), ("0.3 ", [0.3]), ("+0.3", [0.3]),
            ("100", [100.0]), ("100.000001", []), ("-0.000001", []), ("0", [0.0], "correct"),
            ("1e-400", [0.0]), ("-0", [0.0]), ("1.2", [1.2], "correct")],
        A: [(v, []) for v in bad if v not in ("true", "None")] + [
            ("0.001", [0.001], "correct"), ("0", [0.0], "correct"), ("1", [1.0], "correct"), ("1.0000001", []),
            ("-0.0001", []), ("2.5e-3", [0.0025], "correct"), ("0.001deg", [0.001]), ("0.001 deg", [0.001]),
            ("1e-5 rad", [1e-5 * R2D]), ("1mdeg", [0.001]), ("36arcsec", [0.01]), ("0.02rad", [])],
        I: [("2.5", []), ("2.0", [2]), ("2e0", [2]), ("1e10", []), ("0", []), ("-1", []), ("10000", [10000], "correct"),
            ("10001", []), ("40.000000000000001", [40]), ("0x10", []), ("1_0", []), ("nan", []), ("inf", []),
            ("true", []), ("٤٠", [40]), ("40", [40], "correct"), ("", [])],
        B: [("true", [True], "correct"), ("false", [False], "correct"), ("True", [True]), ("FALSE", [False]),
            ("1", [True]), ("0", [False]), ("yes", [True]), ("off", [False]), ("maybe", []), ("", []), ("2", []),
            ("nan", []), ("tru", []), (" false", [False]), ("1.0", [True]), ("-1", [])],
        M: [("1", [1], "correct"), ("2", [2], "correct"), ("1.5", []), ("3", []), ("0", []), ("1.0", [1]),
            ("2_0", []), ("-1", [])],
        V: [("1.4", [1.4], "correct"), ("100", [100.0]), ("101", []), ("1e-7", [1e-7], "correct"), ("1e-8", []),
            ("1.4deg/s", [1.4]), ("0.0244rad/s", [0.0244 * R2D]), ("84deg/min", [1.4]), ("1.4 deg/s", [1.4])],
    }
    cases = []
    for key, values in table.items():
        comp, name = key.split(".")
        for entry in values:
            value, allowed = entry[0], entry[1]
            expect = entry[2] if len(entry) > 2 else ("refused" if not allowed else "either")
            slug = re.sub(r"[^A-Za-z0-9.+-]", lambda m: f"x{ord(m.group()):x}", value) or "empty"
            right = (f"refused in one line naming the value {value!r}" if not allowed else
                     ("a run with " if expect == "correct" else "refused, or a run with ")
                     + f"{key} = {' or '.join(f'{a:g}' if isinstance(a, float) else repr(a) for a in allowed)}")
            cases.append(Case(f"set-{name}-{slug}", "set", small("--set", f"{key}={value}"), right, expect,
                              param(comp, name, allowed)))
    names = [("RateLoop.K_rate=1", []), ("ratelooP.k_rate=1", []), ("RateLoop..k_rate=1", []),
             ("RateLoop.k_rate.x=1", []), (".k_rate=1", []), ("RateLoop.=1", []), ("=1", []),
             ("RateLoop.k_rate==1", []), ("RateLoop.k_rate=1=2", []), ("R\u0430teLoop.k_rate=1", []),
             ("RateLoop.k_rate\t=1", [1.0]), (" RateLoop.k_rate=1", [1.0]), ("RateLoop.k_rate =1", [1.0]),
             ("RateLoop.k_rate= 1", [1.0]), ("PositionController.position_command=1", []),
             ("Plant.encoder_position=0", []), ("Plant.T_max=1 Plant.J_a=2", []), ("LQGDesign.rate_weight=1", []),
             ("Wind.mean_speed=5", []), ("LQGRateLoop.torque_limit=1", []), ("RateLoop", []), ("", []),
             ("Backlash.theta_1=12", []), ("Plant.J_a=1e-7", [])]
    for i, (text, allowed) in enumerate(names):
        check = param("RateLoop", "k_rate", allowed) if allowed else must_refuse(f"--set {text!r} accepted")
        cases.append(Case(f"set-name-{i:02d}", "set", small("--set", text),
                          f"refused in one line naming {text!r}" if not allowed else
                          "refused, or a run with RateLoop.k_rate = 1", "refused" if not allowed else "either", check))

    def last_wins(ctx, res):
        problem = param("RateLoop", "k_rate", [0.6])(ctx, res)
        if problem:
            return problem + " (the second --set is not the value used)"
        if "0.6" not in _new_files(ctx)[0].name:
            return f"the result is named {_new_files(ctx)[0].name}, not after the value used"
        return None
    cases.append(Case("set-twice", "set", small("--set", f"{R}=0.3", "--set", f"{R}=0.6"),
                      "refused (two values of one parameter), or a run with the last, 0.6, named after it",
                      "either", last_wins))
    many = [a for i in range(200) for a in ("--set", f"Plant.J_a={1 + i * 1e-3:.3f}")]
    cases.append(Case("set-same-200-times", "set", small(*many),
                      "refused, or a run with the last value, Plant.J_a = 1.199", "either",
                      param("Plant", "J_a", [1.199])))
    distinct = []
    for comp, name, value in (("Plant", "J_a", "1.5"), ("RateLoop", "k_rate", "1.1"), ("Backlash", "mode", "2"),
                              ("PositionController", "k_p", "7"), ("Plant", "encoder_resolution", "0"),
                              ("PositionController", "tau_ff", "0.011"), ("Backlash", "countertorque_ratio", "0.1")):
        distinct += ["--set", f"{comp}.{name}={value}"]
    cases.append(Case("set-seven-at-once", "set", small(*distinct), "a run with all seven values", "correct",
                      param("PositionController", "tau_ff", [0.011])))
    cases.append(Case("set-scenario-own-value", "set", small("--set", f"{B}=true", scenario="small-step-no-cpp"),
                      "a run of small-step-no-cpp with the command preprocessor on, as --set says", "either",
                      param("PositionController", "cpp_enabled", [True])))
    return cases


def time_cases():
    c = []
    stop = [("0.5", 101, "correct"), ("0.005", 2, "correct"), ("0.0050", 2, "correct"), ("5e-1", 101, "correct"),
            (" 0.5", 101, "either"), ("0.5s", None, "refused"), ("1_0", None, "refused"), ("١", 201, "either"),
            ("0", None, "refused"), ("-0", None, "refused"), ("-1", None, "refused"), ("nan", None, "refused"),
            ("inf", None, "refused"), ("-inf", None, "refused"), ("1e300", None, "refused"),
            ("1e12", None, "refused"), ("0.0123", None, "refused"), ("0.001", None, "refused"),
            ("0.5000000001", 101, "either"), ("0.49999999999999994", 101, "either"), ("1e-300", None, "refused"),
            ("0x1p-1", None, "refused"), ("", None, "refused"), ("0.5 0.5", None, "refused"),
            ("1e-3", None, "refused"), ("0.0025", None, "refused")]
    for i, (value, rows, expect) in enumerate(stop):
        argv = RUN + ["small-step", "--stop-time", value, "--out", "@OUT", "--quiet"]
        right = (f"a run of {rows} rows" if expect == "correct" else
                 f"refused, or a run of {rows} rows" if rows else f"refused in one line naming {value!r}")
        c.append(Case(f"time-stop-{i:02d}", "time", argv, right, expect,
                      run_ok(rows) if rows else must_refuse(f"--stop-time {value!r} ran")))
    step = [("0.001", 501, "correct"), ("0.0025", 201, "correct"), ("0.00125", 401, "correct"),
            ("0.005", 101, "correct"), ("0.0005", 1001, "correct"), ("5e-3", 101, "correct"),
            ("0.0016666666666666668", 301, "either"), ("1e-7", None, "refused"), ("5e-7", None, "refused"),
            ("0.003", None, "refused"), ("0.01", None, "refused"), ("1", None, "refused"), ("0", None, "refused"),
            ("-0.005", None, "refused"), ("nan", None, "refused"), ("inf", None, "refused"),
            ("1_0e-3", None, "refused"), ("5ms", None, "refused"), ("0.0049999999999999", 101, "either")]
    for i, (value, rows, expect) in enumerate(step):
        h = float(value) if rows else None
        c.append(Case(f"time-step-{i:02d}", "time", small("--step-size", value),
                      f"a run of {rows} rows {value} s apart" if expect == "correct" else
                      (f"refused, or a run of {rows} rows" if rows else f"refused in one line naming {value!r}"),
                      expect, run_ok(rows, 0.005 if rows == 101 else h) if rows else must_refuse("ran")))
    c.append(Case("time-step-1e-6", "time", RUN + ["small-step", "--step-size", "1e-6", "--stop-time", "0.001",
                                                  "--out", "@OUT", "--quiet"],
                  "a run of 1001 rows 1 us apart", "correct", run_ok(1001, 1e-6)))
    c.append(Case("time-jacobi-stable-fine-step", "time",
                  small("--master", "jacobi", "--set", "RateLoop.k_rate=0.3", "--set",
                        "PositionController.anti_windup=true", "--step-size", "0.001"),
                  "a run of 501 rows", "correct", run_ok(501, 0.001)))
    c.append(Case("time-jacobi-paper-gains", "time", RUN + ["large-step", "--master", "jacobi", "--stop-time", "5",
                                                           "--out", "@OUT", "--quiet"],
                  "refused: the loop diverges under Jacobi (one line, the samples kept marked partial), or a run",
                  "either", run_ok(1001)))
    for value in ("Jacobi", "", "gauss_seidel"):
        c.append(Case(f"time-master-{value or 'empty'}", "time", small("--master", value),
                      "refused: the masters allowed named", "refused", must_refuse("ran")))
    calls = [("0", "refused"), ("-1", "refused"), ("nan", "refused"), ("abc", "refused"), ("1e-9", "refused"),
             ("inf", "either"), ("1e300", "either"), ("30", "correct")]
    for value, expect in calls:
        c.append(Case(f"time-call-timeout-{value}", "time", small("--call-timeout", value),
                      "a run of 101 rows" if expect == "correct" else
                      ("refused in one line" if expect == "refused" else "refused, or a run of 101 rows"),
                      expect, run_ok(101) if expect != "refused" else must_refuse("ran")))
    return c


PLAIN = "time,position\n0,0\n0.2,0.01\n0.5,0.01\n"
PTS = [(0, 0), (0.2, 0.01), (0.5, 0.01)]


def cmd_cases():
    c = []

    def add(name, data, right, expect="refused", check=None, extra=(), file="cmd.csv", **kw):
        setup = kw.pop("setup", None) or (lambda ctx, d=data: ctx.file(f"in/{file}", d() if callable(d) else d))
        argv = RUN + ["command", f"in/{file}", *extra, "--out", "@OUT", "--quiet"]
        c.append(Case(f"cmd-{name}", "cmd", argv, right, expect,
                      check or (command_is(PTS) if expect != "refused" else must_refuse("ran")), setup=setup, **kw))

    same = "a run of 101 rows, the command 0 to 0.01 deg at 0.2 s, then held"
    add("plain", PLAIN, same, "correct")
    add("bom", codecs.BOM_UTF8 + PLAIN.encode(), same, "correct")
    add("crlf", PLAIN.replace("\n", "\r\n"), same, "correct")
    add("cr-only", PLAIN.replace("\n", "\r"), same, "correct")
    add("mixed-line-ends", "time,position\r\n0,0\n0.2,0.01\r0.5,0.01\r\n", same, "either")
    add("utf16-tabs", codecs.BOM_UTF16_LE + PLAIN.replace(",", "\t").encode("utf-16-le"), same, "correct")
    add("utf16-be", codecs.BOM_UTF16_BE + PLAIN.encode("utf-16-be"), same, "correct")
    add("semicolons", PLAIN.replace(",", ";"), same, "correct")
    add("tabs", PLAIN.replace(",", "\t"), same, "correct")
    add("spaces", PLAIN.replace(",", "   "), same, "correct")
    add("decimal-comma", "Zeit;Winkel\n0;0\n0,2;0,01\n0,5;0,01\n", same, "correct")
    add("excel-german", codecs.BOM_UTF8 + b"Zeit (s);Winkel (deg)\r\n0;0\r\n0,2;0,01\r\n0,5;0,01\r\n;\r\n",
        same, "correct")
    add("no-header", "0,0\n0.2,0.01\n0.5,0.01\n", same, "correct")
    add("ms-mdeg", "time (ms),angle (mdeg)\n0,0\n200,10\n500,10\n", same + " (units ms and mdeg converted)", "correct")
    add("s-rad", f"time [s];angle [rad]\n0;0\n0.2;{0.01 * DEG!r}\n0.5;{0.01 * DEG!r}\n", same + " (rad converted)",
        "correct")
    add("trailing-blank-lines", PLAIN + "\n\n\n", same, "correct")
    add("trailing-comma", "time,position,\n0,0,\n0.2,0.01,\n0.5,0.01,\n", same, "correct")
    add("quoted", '"time","position"\n"0","0"\n"0.2","0.01"\n"0.5","0.01"\n', same, "either")
    add("padded", "time , position\n 0 , 0 \n 0.2 , 0.01 \n 0.5 , 0.01 \n", same, "either")
    add("comment-line", "# my command\n" + PLAIN, same, "either")
    add("latin1-degree", "time (s),angle (°)\n0,0\n0.2,0.01\n0.5,0.01\n".encode("latin-1"), same, "either")
    add("cp1252-quotes", "\u201ctime\u201d,\u201cangle\u201d\n0,0\n0.2,0.01\n0.5,0.01\n".encode("cp1252"), same,
        "either")
    add("scientific", "time,position\n0e0,0e0\n2e-1,1e-2\n5e-1,1e-2\n", same, "correct")
    add("plus-signs", "time,position\n+0,+0\n+0.2,+0.01\n+0.5,+0.01\n", same, "either")
    add("step-at-0.2", "time,position\n0,0\n0.2,0\n0.2,0.01\n0.5,0.01\n",
        "a run of 101 rows: 0 before 0.2 s, 0.01 deg from 0.2 s", "correct",
        command_is([(0, 0), (0.2 - 1e-12, 0), (0.2, 0.01), (0.5, 0.01)]))
    add("starts-late", "time,position\n0.1,0.01\n0.5,0.01\n", "a run of 101 rows, the first value held from 0 s",
        "correct", command_is([(0.1, 0.01), (0.5, 0.01)]))
    add("one-row-with-stop", "time,position\n0,0.01\n", "a run of 101 rows of a constant 0.01 deg", "correct",
        command_is([(0, 0.01), (0.5, 0.01)]), extra=("--stop-time", "0.5"))
    add("longer-than-stop", lambda: "time,position\n" + "".join(f"{k * 0.005:.3f},{0.01 * (k >= 40):g}\n" for k in range(100_000)),
        "a run of 101 rows, the command 0 then 0.01 deg from 0.2 s", "correct",
        command_is([(0, 0), (0.195, 0), (0.2, 0.01), (0.5, 0.01)]), extra=("--stop-time", "0.5"))
    add("stop-beyond-file", "time,position\n0,0\n0.2,0.01\n", same, "correct", extra=("--stop-time", "0.5"))
    add("a-million-rows", lambda: "".join(f"{k * 1e-6:.6f},0.01\n" for k in range(1_000_000)),
        "refused (too many rows) or a run of 101 rows of 0.01 deg", "either",
        command_is([(0, 0.01), (0.5, 0.01)]), extra=("--stop-time", "0.5"))
    add("time-1e308-with-stop", "0,0\n1e308,1\n", "refused, or a run of 101 rows of a command that stays 0",
        "either", command_is([(0, 0), (0.5, 0)]), extra=("--stop-time", "0.5"))
    add("three-thousand-six-hundred", "0,0\n0.5,3600\n", "a run of 101 rows, the command a ramp to 3600 deg",
        "either", command_is([(0, 0), (0.5, 3600)]))
    add("denormal", "0,0\n0.5,1e-320\n", "a run of 101 rows", "either", run_ok(101))
    add("negative-zero-time", "-0,0\n0.2,0.01\n0.5,0.01\n", same, "either")
    add("arabic-digits", "٠,٠\n0.2,0.01\n0.5,0.01\n", "refused, or " + same, "either")
    add("time-step-below-5ms", "0,0\n0.001,0.01\n0.5,0.01\n",
        "a run of 101 rows, the command 0.01 deg from 0.005 s", "either",
        command_is([(0, 0), (0.001, 0.01), (0.5, 0.01)]))
    for name, data in [("empty", ""), ("only-bom", codecs.BOM_UTF8), ("header-only", "time,position\n"),
                       ("blank-lines", "\n\n\n"), ("crlf-only", "\r\n"), ("whitespace", "   \t  \n  "),
                       ("binary", os.urandom(512)), ("nul-inside", "0,0\n0.2,0.01\0\n0.5,0.01\n"),
                       ("png", b"\x89PNG\r\n\x1a\n" + os.urandom(100)), ("gzip", gzip.compress(PLAIN.encode())),
                       ("zip", b"PK\x03\x04" + os.urandom(200)), ("nan-value", "0,0\n0.5,nan\n"),
                       ("NaN-time", "0,0\nNaN,1\n"), ("minus-nan", "0,0\n0.5,-nan\n"), ("inf-time", "0,0\ninf,1\n"),
                       ("empty-cell", "0,0\n0.2,\n0.5,0.01\n"), ("1e308", "0,0\n1,1e308\n"),
                       ("minus-1e308", "0,0\n1,-1e308\n"), ("past-ten-turns", "0,0\n0.5,3600.0001\n"),
                       ("time-1e308", "0,0\n1e308,1\n"), ("time-1e12", "0,0\n1e12,1\n"),
                       ("digit-separator-value", "0,0\n0.5,1_0\n"), ("digit-separator-time", "0,0\n1_0,1\n"),
                       ("hex", "0,0\n0.5,0x1\n"), ("long-line", "time,value\n0," + "1" * 5000 + "\n"),
                       ("long-spaces", "0," + " " * 5000 + "0\n0.5,0\n"),
                       ("one-megabyte-line", lambda: "0," + "0" * 2**20),
                       ("backwards", "0,0\n2,1\n1,1\n"), ("backwards-by-a-hair", "0,0\n0.5,0.01\n0.49999999,0.01\n"),
                       ("three-times", "0,0\n1,0\n1,1\n1,2\n"), ("negative-time", "-0.1,0\n0.5,0.01\n"),
                       ("one-row", "time,value\n0,0.5\n"), ("nanosecond", "0,0\n1e-9,0.5\n"),
                       ("three-columns", "0,0,1\n1,1,1\n"), ("one-column", "0\n0.5\n"),
                       ("second-header", "t,v\n0,0\nt,v\n1,1\n"), ("words", "0,zero\n1,one\n"),
                       ("unit-min", "time (min),angle (deg)\n0,0\n1,1\n"),
                       ("unit-grad", "t [s];a [grad]\n0;0\n1;1\n"),
                       ("utf16-broken", codecs.BOM_UTF16_LE + b"0\x00,\x00\x00\xd8"),
                       ("many-columns", ",".join(["c"] * 500) + "\n" + ",".join(["0"] * 500) + "\n"),
                       ("html", "<html><body>0,0</body></html>\n"),
                       ("json", '{"time": [0, 0.5], "position": [0, 0.01]}\n')]:
        add(name, data, "refused in one line naming the file and what is wrong")
    add("fifo", None, "refused (not a regular file) without waiting for a writer", "refused",
        setup=lambda ctx: (ctx.path("in").mkdir(), os.mkfifo(ctx.path("in/cmd.csv"))))
    c.append(Case("cmd-dev-zero", "cmd", RUN + ["command", "/dev/zero", "--out", "@OUT", "--quiet"],
                  "refused at once (not a regular file, or too large)", "refused", must_refuse("ran")))
    c.append(Case("cmd-dev-null", "cmd", RUN + ["command", "/dev/null", "--out", "@OUT", "--quiet"],
                  "refused: no rows", "refused", must_refuse("ran")))
    c.append(Case("cmd-dev-urandom", "cmd", RUN + ["command", "/dev/urandom", "--out", "@OUT", "--quiet"],
                  "refused at once (not a regular file, or binary)", "refused", must_refuse("ran")))
    add("directory", None, "refused: a folder, not a file", setup=lambda ctx: ctx.path("in/cmd.csv").mkdir(parents=True))
    add("symlink", None, same, "correct",
        setup=lambda ctx: (ctx.file("in/real.csv", PLAIN), os.symlink("real.csv", ctx.path("in/cmd.csv"))))
    add("dangling-symlink", None, "refused: the file is not there",
        setup=lambda ctx: (ctx.path("in").mkdir(), os.symlink("nowhere.csv", ctx.path("in/cmd.csv"))))
    add("txt-suffix", PLAIN, same, "correct", file="cmd.txt")
    add("unicode-name", PLAIN, same, "correct", file="my comm\u00e4nd file \u2013 v2.csv")
    add("no-suffix", PLAIN, same, "correct", file="cmd")
    if CAN_DROP_DAC:
        add("unreadable", PLAIN, "refused: the file cannot be read", drop_dac=True,
            setup=lambda ctx: (ctx.file("in/cmd.csv", PLAIN), os.chmod(ctx.path("in/cmd.csv"), 0)))
    return c


def ssp_cases():
    c = []

    def add(name, setup, right, expect="refused", check=None, extra=(), **kw):
        c.append(Case(f"ssp-{name}", "ssp", pkg_run(*extra), right, expect,
                      check or (run_ok(101) if expect != "refused" else must_refuse("ran")), setup=setup, **kw))

    refuse = "refused in one line naming the package and what is wrong"
    for member in ("SystemStructure.ssd", "resources/Plant.fmu", "resources/PositionController.fmu",
                   "resources/RateLoop.fmu", "resources/Backlash.fmu", "resources/Plant.ssv",
                   "resources/RateLoop.ssv", "resources/Backlash.ssv", "resources/PositionController.ssv"):
        add(f"no-{Path(member).name}", member_pkg(lambda n, d, m=member: None if n == m else d), refuse)
    add("no-OspSystemStructure.xml", member_pkg(lambda n, d: None if n.endswith("OspSystemStructure.xml") else d),
        "a run of 101 rows (the SSD alone describes the system), or refused", "either")

    def raw(data):
        return lambda ctx: ctx.file("pkg/testbed.ssp", data(ctx) if callable(data) else data)
    whole = lambda ctx: (ctx.fmus / "testbed.ssp").read_bytes()
    add("zero-bytes", raw(b""), refuse)
    add("not-a-zip", raw(b"no zip at all"), refuse)
    add("truncated-half", raw(lambda ctx: whole(ctx)[: len(whole(ctx)) // 2]), refuse)
    add("truncated-100", raw(lambda ctx: whole(ctx)[:100]), refuse)
    add("zip-magic-then-junk", raw(b"PK\x03\x04" + b"\xff" * 4000), refuse)
    add("empty-zip", raw(lambda ctx: _empty_zip()), refuse)

    def bad_crc(ctx):
        data = bytearray(whole(ctx))
        with zipfile.ZipFile(io.BytesIO(bytes(data))) as z:
            info = z.getinfo("SystemStructure.ssd")
        start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + 50
        data[start] ^= 0xFF
        return bytes(data)
    add("bad-crc", raw(bad_crc), refuse)
    add("ssd-twice", member_pkg(lambda n, d: [(n, d), (n, b"<broken")] if n == "SystemStructure.ssd" else d),
        "refused (two SystemStructure.ssd), or a run of 101 rows", "either")
    add("ssd-64MB-of-spaces", ssd_pkg(lambda d: once(d, b"</ssd:SystemStructureDescription>",
                                                     b" " * (64 << 20) + b"</ssd:SystemStructureDescription>")),
        "a run of 101 rows, or refused (too large)", "either")
    add("package-is-a-folder", lambda ctx: ctx.path("pkg/testbed.ssp").mkdir(parents=True), refuse)
    add("package-symlink", lambda ctx: (ctx.pkg.mkdir(), os.symlink(ctx.fmus / "testbed.ssp", ctx.pkg / "testbed.ssp")),
        "a run of 101 rows", "correct")
    add("package-dangling-symlink", lambda ctx: (ctx.pkg.mkdir(), os.symlink("gone.ssp", ctx.pkg / "testbed.ssp")),
        refuse)
    add("member-escapes", member_pkg(lambda n, d: [(n, d), ("../../../../../../../../tmp/" + UNIQUE + ".txt", b"x")]
                                     if n == "SystemStructure.ssd" else d),
        "a run of 101 rows (the extra member ignored) or refused; nothing written outside", "either",
        nothing_at(f"/tmp/{UNIQUE}.txt", then=run_ok(101)))

    # the SSD's XML
    add("ssd-truncated", ssd_pkg(lambda d: d[:200]), refuse)
    add("ssd-not-xml", ssd_pkg(lambda d: b"hello"), refuse)
    add("ssd-empty", ssd_pkg(lambda d: b""), refuse)
    add("ssd-wrong-root", ssd_pkg(lambda d: b"<?xml version='1.0'?><foo/>"), refuse)
    laughs = (b'<!DOCTYPE ssd:SystemStructureDescription [<!ENTITY a "aaaaaaaaaa">'
              + b"".join(b'<!ENTITY %s "%s">' % (bytes([98 + i]), (b"&%s;" % bytes([97 + i])) * 10) for i in range(8))
              + b"]>")
    add("ssd-billion-laughs", ssd_pkg(lambda d: once(d, b"<ssd:SystemStructureDescription", laughs
                                                     + b"<ssd:SystemStructureDescription").replace(
        b'description="Azimuth servo', b'description="&i;Azimuth servo', 1)), refuse)
    add("ssd-external-entity", ssd_pkg(lambda d: once(d, b"<ssd:SystemStructureDescription",
                                                      b'<!DOCTYPE x [<!ENTITY xxe SYSTEM "file:///etc/hostname">]>'
                                                      b"<ssd:SystemStructureDescription").replace(
        b'description="Azimuth servo', b'description="&xxe;Azimuth servo', 1)),
        "refused (an external entity), never the file's text in the system")
    add("ssd-utf16", ssd_pkg(lambda d: codecs.BOM_UTF16_LE + once(d, b"encoding='UTF-8'", b"encoding='UTF-16'")
                             .decode().encode("utf-16-le")), "a run of 101 rows (UTF-16 is XML), or refused", "either")
    add("ssd-bom", ssd_pkg(lambda d: codecs.BOM_UTF8 + d), "a run of 101 rows", "correct")
    add("ssd-ssp2-namespace", ssd_pkg(lambda d: d.replace(b"http://ssp-standard.org/SSP1/", b"http://ssp-standard.org/SSP2/")),
        refuse)
    add("ssd-no-connections", ssd_pkg(lambda d: re.sub(rb"<ssd:Connections>.*?</ssd:Connections>", b"", d, flags=re.DOTALL)),
        "refused (inputs no connection feeds), or a run of the unconnected FMUs", "either")
    add("ssd-no-default-experiment",
        ssd_pkg(lambda d: re.sub(rb"<ssd:DefaultExperiment.*?</ssd:DefaultExperiment>", b"", d, flags=re.DOTALL)),
        "a run of 101 rows at the 5 ms step, or refused", "either")
    add("ssd-no-units", ssd_pkg(lambda d: re.sub(rb"<ssd:Units>.*?</ssd:Units>", b"", d, flags=re.DOTALL)),
        "a run of 101 rows (no connection converts), or refused", "either")

    # connections
    conn = b'<ssd:Connection startElement="PositionController" startConnector="rate_command" endElement="RateLoop" endConnector="rate_command" />'

    def conn_edit(new):
        return ssd_pkg(lambda d: once(d, conn, new))
    add("conn-end-element-typo", conn_edit(conn.replace(b'endElement="RateLoop"', b'endElement="RateLop"')), refuse)
    add("conn-end-connector-typo", conn_edit(conn.replace(b'endConnector="rate_command"', b'endConnector="rate_comand"')),
        refuse)
    add("conn-start-element-typo", conn_edit(conn.replace(b'startElement="PositionController"',
                                                          b'startElement="PositionControler"')), refuse)
    add("conn-start-connector-typo", conn_edit(conn.replace(b'startConnector="rate_command"',
                                                            b'startConnector="rate_cmd"')), refuse)
    add("conn-input-to-input", conn_edit(conn + b'<ssd:Connection startElement="RateLoop" startConnector="rate_feedback" '
                                                b'endElement="Backlash" endConnector="torque_command" />'), refuse)
    add("conn-output-to-output", conn_edit(conn + b'<ssd:Connection startElement="Plant" startConnector="antenna_rate" '
                                                  b'endElement="RateLoop" endConnector="torque_command" />'), refuse)
    add("conn-to-parameter", conn_edit(conn + b'<ssd:Connection startElement="Plant" startConnector="antenna_rate" '
                                              b'endElement="RateLoop" endConnector="k_rate" />'), refuse)
    add("conn-missing-attribute", conn_edit(b'<ssd:Connection startElement="PositionController" endElement="RateLoop" '
                                            b'endConnector="rate_command" />'), refuse)
    add("conn-duplicate", conn_edit(conn + conn), "refused (an input fed twice), or a run of 101 rows", "either")
    add("conn-input-fed-twice", conn_edit(conn + b'<ssd:Connection startElement="Plant" startConnector="antenna_rate" '
                                                 b'endElement="RateLoop" endConnector="rate_command" />'), refuse)
    add("conn-removed", conn_edit(b""), "refused (RateLoop.rate_command fed by nothing), or a run", "either")

    # the step
    step = b'baseStepSize="0.005"'
    for i, (value, expect, rows, h) in enumerate([
            (b"0", "refused", None, None), (b"nan", "refused", None, None), (b"5 ms", "refused", None, None),
            (b"-0.005", "refused", None, None), (b"inf", "refused", None, None), (b"1e-300", "refused", None, None),
            (b"", "refused", None, None), (b"0.00_5", "refused", None, None), (b"0x1p-8", "refused", None, None),
            (b"0.003", "refused", None, None), (b"0.001", "correct", 501, 0.001), (b"0.0050", "correct", 101, 0.005),
            (b" 0.005 ", "either", 101, 0.005), (b"1", "refused", None, None)]):
        add(f"step-{i:02d}", ssd_pkg(lambda d, v=value: once(d, step, b'baseStepSize="' + v + b'"')),
            f"a run of {rows} rows {h} s apart" if rows else f"refused: baseStepSize {value.decode()!r} named",
            expect, run_ok(rows, h) if rows else None)
    add("step-attribute-missing", ssd_pkg(lambda d: once(d, step, b"")),
        "a run at the 5 ms step, or refused", "either")

    # components
    add("two-components-one-name", ssd_pkg(lambda d: once(d, b'<ssd:Component name="PositionController"',
                                                          b'<ssd:Component name="Plant"')), refuse)
    add("component-renamed", ssd_pkg(lambda d: d.replace(b'"Backlash"', b'"Counter"')),
        "refused (no Backlash), or a run of 101 rows", "either")
    add("component-source-swapped", ssd_pkg(lambda d: once(d, b'source="resources/Plant.fmu"',
                                                           b'source="resources/RateLoop.fmu"')), refuse)
    add("component-type-ssp", ssd_pkg(lambda d: d.replace(b'type="application/x-fmu-sharedlibrary"',
                                                          b'type="application/x-ssp-package"', 1)),
        "refused (not an FMU component), or a run", "either")
    add("stale-guid", ssd_pkg(lambda d: d.replace(b'guid="', b'guid="0')), refuse)

    # units on the encoder's connection
    enc = ("PositionController", "encoder_position")
    add("unit-deg-vs-rad", units_pkg({enc: "deg"}, {"deg": {"rad": "1", "factor": repr(DEG)}}),
        "a run whose encoder input is converted rad to deg (x 57.3)", "correct", servo_converted(lambda e: e))
    add("unit-mrad", units_pkg({enc: "mrad"}, {"mrad": {"rad": "1", "factor": "0.001"}}),
        "a run whose encoder input is converted rad to mrad (x 1000)", "correct",
        servo_converted(lambda e: e * DEG / 0.001))
    add("unit-alias", units_pkg({enc: "radian"}, {"radian": {"rad": "1"}}),
        "a run as the unmodified package's (factor 1)", "correct", servo_converted(lambda e: e * DEG))
    add("unit-offset", units_pkg({enc: "radoff"}, {"radoff": {"rad": "1", "offset": "0.1"}}),
        "a run whose encoder input is value - 0.1 (SI = value + offset)", "correct",
        servo_converted(lambda e: e * DEG - 0.1))
    add("unit-negative-factor", units_pkg({enc: "neg"}, {"neg": {"rad": "1", "factor": "-1"}}),
        "refused, or a run whose encoder input is negated", "either", servo_converted(lambda e: -e * DEG))
    add("unit-other-dimension", units_pkg({enc: "m"}, {"m": {"m": "1"}}), refuse)
    add("unit-undefined", units_pkg({enc: "deg"}), refuse)
    add("unit-factor-zero", units_pkg({enc: "zero"}, {"zero": {"rad": "1", "factor": "0"}}), refuse)
    add("unit-factor-nan", units_pkg({enc: "bad"}, {"bad": {"rad": "1", "factor": "nan"}}), refuse)
    add("unit-factor-text", units_pkg({enc: "bad"}, {"bad": {"rad": "1", "factor": "abc"}}), refuse)
    add("unit-factor-inf", units_pkg({enc: "bad"}, {"bad": {"rad": "1", "factor": "inf"}}), refuse)
    add("unit-rad-redefined", units_pkg({enc: "deg"}, {"deg": {"rad": "1", "factor": repr(DEG)},
                                                       "rad": {"rad": "1", "factor": "2"}}),
        "refused (rad defined twice, differently)", "refused", None)
    add("unit-linear-transformation", units_pkg(transform={"factor": "2"}),
        "a run whose encoder input is doubled", "correct", servo_converted(lambda e: 2 * e * DEG))
    add("unit-linear-nan", units_pkg(transform={"factor": "nan"}), refuse)
    add("unit-linear-suppressed", units_pkg({enc: "deg"}, {"deg": {"rad": "1", "factor": repr(DEG)}},
                                            suppress="true", transform={"factor": "3"}),
        "a run whose encoder input is 3 x the output (the unit conversion suppressed)", "correct",
        servo_converted(lambda e: 3 * e * DEG))
    add("unit-rate-deg-per-s", units_pkg({("PositionController", "rate_command"): "deg/s",
                                          ("RateLoop", "rate_command"): "deg/s"},
                                         {"deg/s": {"rad": "1", "s": "-1", "factor": repr(DEG)}}),
        "a run of 101 rows (both ends in deg/s: nothing to convert)", "correct", run_ok(101))
    return c


def _empty_zip():
    buf = io.BytesIO()
    zipfile.ZipFile(buf, "w").close()
    return buf.getvalue()


def ssv_cases():
    c = []
    k_rate = ('name="k_rate">\n      <ssv:Real value="1.2"', 'name="k_rate">\n      <ssv:Real value="{}"')

    def add(name, comp, old, new, right, expect="refused", check=None):
        c.append(Case(f"ssv-{name}", "ssv", pkg_run(), right, expect,
                      check or (must_refuse("ran") if expect == "refused" else None), setup=ssv_pkg(comp, old, new)))
    refuse = "refused in one line naming the parameter, the value and what is allowed"
    for v in ("abc", "1_2", "nan", "inf", "-inf", "", "1,2", "1.2e", "0x1", "1e400"):
        add(f"k_rate-{v or 'empty'}", "RateLoop", k_rate[0], k_rate[1].format(v), refuse)
    add("k_rate-padded", "RateLoop", k_rate[0], k_rate[1].format(" 0.6 "), "a run with k_rate 0.6 (xs:double allows "
        "the spaces), or refused", "either", param("RateLoop", "k_rate", [0.6]))
    add("k_rate-0.6", "RateLoop", k_rate[0], k_rate[1].format("0.6"), "a run with k_rate 0.6", "correct",
        param("RateLoop", "k_rate", [0.6]))
    add("k_rate-INF-xsd", "RateLoop", k_rate[0], k_rate[1].format("INF"), refuse)
    sub = ('<ssv:Integer value="40"', '<ssv:Integer value="{}"')
    for v, allowed in (("40.5", []), ("forty", []), ("1e10", []), ("4e1", []), ("+40", [40]), ("0", []),
                       ("99999999999999999999", [])):
        add(f"substeps-{v}", "Plant", sub[0], sub[1].format(v), refuse if not allowed else
            "a run with substeps 40 (xs:int allows +40), or refused", "refused" if not allowed else "either",
            param("Plant", "substeps", allowed) if allowed else None)
    cpp = ('<ssv:Boolean value="true"', '<ssv:Boolean value="{}"')
    for v, allowed, expect in (("yes please", [], "refused"), ("2", [], "refused"), ("TRUE", [True], "either"),
                               ("1", [True], "correct"), ("0", [False], "correct"), ("", [], "refused")):
        add(f"cpp-{v.replace(' ', '-') or 'empty'}", "PositionController", cpp[0], cpp[1].format(v),
            refuse if not allowed else f"a run with cpp_enabled {allowed[0]}" + (
                f" (xs:boolean allows {v!r})" if expect == "correct" else ", or refused (not an xs:boolean)"),
            expect, param("PositionController", "cpp_enabled", allowed) if allowed else None)
    add("real-for-boolean", "PositionController", '<ssv:Boolean value="true" />', '<ssv:Real value="1" />', refuse)
    add("integer-for-real", "RateLoop", '<ssv:Real value="1.2" unit="1" />', '<ssv:Integer value="1" />',
        "a run with k_rate 1, or refused", "either", param("RateLoop", "k_rate", [1.0]))
    add("string-for-real", "RateLoop", '<ssv:Real value="1.2" unit="1" />', '<ssv:String value="1.2" />', refuse)
    add("enumeration-for-real", "RateLoop", '<ssv:Real value="1.2" unit="1" />', '<ssv:Enumeration value="1" />', refuse)
    add("no-value", "RateLoop", '<ssv:Real value="1.2" unit="1" />', '<ssv:Real unit="1" />', refuse)
    enc = '<ssv:Real value="4.363323129985824e-05" unit="rad" />'
    add("value-in-deg", "Plant", enc, '<ssv:Real value="0.001" unit="deg" />',
        "a run with encoder_resolution 0.001 deg (deg is its display unit), or refused (deg not in ssv:Units)",
        "either", param("Plant", "encoder_resolution", [0.001]))
    add("value-in-rpm", "PositionController", '<ssv:Real value="0.024434609527920613" unit="rad/s" />',
        '<ssv:Real value="1.4" unit="rpm" />', refuse)
    add("value-in-furlong", "Plant", enc, '<ssv:Real value="1" unit="furlong" />', refuse)
    add("out-of-range", "Backlash", '<ssv:Real value="0.05"', '<ssv:Real value="0.5"', refuse)
    add("k_rate-twice", "RateLoop", '</ssv:Parameters>',
        '<ssv:Parameter name="k_rate"><ssv:Real value="0.3" unit="1" /></ssv:Parameter></ssv:Parameters>',
        "refused: two values of k_rate in one set (which one holds is not said)", "refused",
        param("RateLoop", "k_rate", []))
    add("unknown-name", "RateLoop", 'name="k_rate"', 'name="k_rat"', refuse)
    add("input-as-parameter", "RateLoop", '</ssv:Parameters>',
        '<ssv:Parameter name="rate_command"><ssv:Real value="0" unit="rad/s" /></ssv:Parameter></ssv:Parameters>',
        "a run of 101 rows (a start value of an input), or refused", "either", run_ok(101))
    for name, data in (("not-xml", b"hello"), ("empty", b""), ("wrong-root", b"<?xml version='1.0'?><foo/>")):
        c.append(Case(f"ssv-file-{name}", "ssv", pkg_run(), refuse, "refused", must_refuse("ran"),
                      setup=member_pkg(lambda n, d, x=data: x if n == "resources/RateLoop.ssv" else d)))
    return c


def fmu_cases():
    c = []
    refuse = "refused in one line naming the FMU and what is wrong"

    def add(name, setup, right=refuse, expect="refused", check=None, extra=(), **kw):
        c.append(Case(f"fmu-{name}", "fmu", pkg_run(*extra), right, expect, check or must_refuse("ran"),
                      setup=setup, **kw))
    add("garbage", member_pkg(lambda n, d: b"garbage" if n == "resources/RateLoop.fmu" else d))
    add("truncated", member_pkg(lambda n, d: d[: len(d) // 2] if n == "resources/Plant.fmu" else d))
    add("swapped", _swapped_fmus)
    add("no-model-description", fmu_pkg("Backlash", lambda n, d: None if n == "modelDescription.xml" else d))
    add("model-description-broken", fmu_pkg("Backlash", lambda n, d: d[:300] if n == "modelDescription.xml" else d))
    add("no-binary", fmu_pkg("Backlash", lambda n, d: None if n.startswith("binaries/linux64/") else d))
    add("binary-garbage", fmu_pkg("Backlash", lambda n, d: os.urandom(len(d)) if n.startswith("binaries/linux64/") else d))
    add("binary-shell-script", fmu_pkg("Backlash", lambda n, d: b"#!/bin/sh\necho hi\n"
                                       if n.startswith("binaries/linux64/") else d))
    add("broken-code", fmu_pkg("Backlash", lambda n, d: d + b"\nraise_here(\n" if n.endswith("/backlash.py") else d))
    add("member-escapes", fmu_pkg("Backlash", lambda n, d: [(n, d), ("../../../../../../../../tmp/" + UNIQUE
                                                                     + "-fmu.txt", b"x")]
                                  if n == "modelDescription.xml" else d),
        "a run of 101 rows (the extra member ignored), or refused; nothing written outside", "either",
        nothing_at(f"/tmp/{UNIQUE}-fmu.txt", then=run_ok(101)))
    if TAMPER:
        kept = "refused in one line naming RateLoop and t = 0.1 s, the 21 samples up to it kept marked partial"
        add("raises-at-0.1s", tampered('raise ZeroDivisionError("hostile")'), kept)
        add("system-exit-at-0.1s", tampered("import sys; sys.exit(3)"), kept)
        add("keyboard-interrupt-inside", tampered("raise KeyboardInterrupt"), kept)
        add("memory-error-at-0.1s", tampered('raise MemoryError("hostile")'), kept)
        add("recursion-at-0.1s", tampered("f = lambda: f()\nf()"), kept)
        add("nan-output", tampered('return float("nan")', OUTPUT_ANCHOR),
            "refused in one line naming RateLoop's non-finite output, the samples before kept")
        add("sleeps-with-call-timeout", tampered("import time; time.sleep(10**6)"),
            "refused in one line: RateLoop's fmi2DoStep at 0.1 s did not return within 2 s", extra=("--call-timeout", "2"))
    return c


def _swapped_fmus(ctx):
    """setup: the package with the bytes of RateLoop.fmu and Backlash.fmu exchanged."""
    with zipfile.ZipFile(ctx.fmus / "testbed.ssp") as z:
        a, b = z.read("resources/RateLoop.fmu"), z.read("resources/Backlash.fmu")
    edit_zip(ctx.fmus / "testbed.ssp", ctx.pkg / "testbed.ssp",
             lambda n, d: b if n == "resources/RateLoop.fmu" else a if n == "resources/Backlash.fmu" else d)


def derive_cases():
    c = []
    src = "@F/testbed.ssp"

    def add(name, argv, right, expect="refused", check=None, setup=None, may_change=()):
        c.append(Case(f"derive-{name}", "derive", argv, right, expect, check or must_refuse("wrote a copy"),
                      setup=setup, prog="system", may_change=may_change))
    add("start-nan", [src, "d.ssp", "--start", "PositionController.position_command=nan"], "refused: not finite")
    add("set-1_0", [src, "d.ssp", "--set", "RateLoop.k_rate=1_0"], "refused: '1_0' is not a number")
    add("onto-source", ["pkg/testbed.ssp", "pkg/testbed.ssp", "--force"], "refused: the destination is the source",
        setup=_pkg_copy)
    add("existing", [src, KEEP], "refused: the destination exists (no --force)")
    add("dest-symlink-force", [src, "results/d.ssp", "--force"],
        "refused (a link), or the copy written in place of the link; the link's target unchanged", "either",
        lambda ctx, res: None if zipfile.is_zipfile(ctx.path("results/d.ssp")) else "no copy written",
        setup=lambda ctx: os.symlink("../outside/keep.txt", ctx.path("results/d.ssp")), may_change=("results/d.ssp",))
    add("dest-in-missing-folder", [src, "nowhere/deeper/d.ssp"], "refused, or the copy written (folders made)",
        "either", lambda ctx, res: None if zipfile.is_zipfile(ctx.path("nowhere/deeper/d.ssp")) else "no copy")
    add("source-garbage", ["outside/keep.txt", "d.ssp"], "refused: not an SSP package")
    add("dest-is-folder", [src, "outside", "--force"], "refused: a folder")
    add("valid", [src, "d.ssp", "--set", "RateLoop.k_rate=0.6"], "a copy whose RateLoop.ssv holds 0.6", "correct",
        lambda ctx, res: None if b'value="0.6"' in zipfile.ZipFile(ctx.path("d.ssp")).read("resources/RateLoop.ssv")
        else "the copy does not hold k_rate 0.6")
    return c


def results_cases():
    c = []

    def add(name, argv, right, expect="refused", check=None, **kw):
        c.append(Case(f"results-{name}", "results", argv, right, expect, check or must_refuse("ran"), **kw))
    short = ["--stop-time", "0.5", "--quiet"]
    base = RUN + ["small-step", *short]
    add("out-is-a-file", base + ["--out", KEEP], "refused: a file, not a folder")
    add("out-under-a-file", base + ["--out", KEEP + "/sub"], "refused: a file is in the way")
    add("out-dev-null", base + ["--out", "/dev/null"], "refused: not a folder")
    add("out-proc", base + ["--out", "/proc/self"], "refused: not writable")
    add("out-empty-string", base + ["--out", ""], "refused, or a run written into the working folder", "either",
        lambda ctx, res: None if ctx.path("small-step.csv").is_file() else "no result in the working folder")
    add("out-symlink-to-folder", base + ["--out", "linked"], "a run of 101 rows written into the folder linked to",
        "correct", lambda ctx, res: result_problem(ctx, folder=ctx.path("outside")),
        setup=lambda ctx: os.symlink("outside", ctx.path("linked")))
    add("out-dangling-symlink", base + ["--out", "linked"], "refused, or the run written where the link points",
        "either", lambda ctx, res: result_problem(ctx, folder=ctx.path("gone")),
        setup=lambda ctx: os.symlink("gone", ctx.path("linked")))
    add("out-deep-new", base + ["--out", "a/b/c/d"], "a run of 101 rows in a/b/c/d (folders made)", "correct",
        lambda ctx, res: result_problem(ctx, folder=ctx.path("a/b/c/d")))
    add("out-unicode-spaces", base + ["--out", "r\u00e9sultats du jour"], "a run of 101 rows there", "correct",
        lambda ctx, res: result_problem(ctx, folder=ctx.path("r\u00e9sultats du jour")))
    add("out-is-the-package", base + ["--out", "pkg/testbed.ssp"], "refused: a file, not a folder", setup=_pkg_copy)
    if CAN_DROP_DAC:
        add("out-unwritable", base + ["--out", "@OUT"], "refused: not writable", drop_dac=True,
            setup=lambda ctx: os.chmod(ctx.out, 0o555), teardown=lambda ctx: os.chmod(ctx.out, 0o755))
        add("out-parent-unwritable", base + ["--out", "ro/new"], "refused: cannot create it", drop_dac=True,
            setup=lambda ctx: ctx.path("ro").mkdir(mode=0o555), teardown=lambda ctx: os.chmod(ctx.path("ro"), 0o755))
    out = ["--out", "@OUT"]
    run = base + out
    add("existing-no-force", run, "the same run's earlier result (its sidecar's run_key; here cut to 11 rows) "
        "replaced by a run of 101 rows, without --force", "correct", lambda ctx, res: _replaced(ctx),
        setup=_own_earlier_result, may_change=("results/small-step.csv", "results/small-step.json"))
    add("existing-force", run + ["--force"], "a run of 101 rows replacing the earlier one", "correct",
        lambda ctx, res: _replaced(ctx), setup=lambda ctx: _fake_result(ctx),
        may_change=("results/small-step.csv", "results/small-step.json"))
    add("existing-sidecar-only", run, "refused: small-step.json exists",
        setup=lambda ctx: ctx.file("results/small-step.json", "{}\n"))
    add("existing-is-a-folder-force", run + ["--force"], "refused: a folder where the result goes",
        setup=lambda ctx: ctx.path("results/small-step.csv").mkdir())
    add("lock-symlink", run, "refused: the lock is a link; its target unchanged",
        setup=lambda ctx: os.symlink("../" + KEEP, ctx.path("results/.testbed.lock")))
    add("lock-symlink-dangling", run, "refused: the lock is a link; nothing made at its target",
        check=nothing_at("outside/made-by-lock", then=must_refuse("ran")),
        setup=lambda ctx: os.symlink("../outside/made-by-lock", ctx.path("results/.testbed.lock")))
    add("lock-is-a-folder", run, "refused in one line", setup=lambda ctx: ctx.path("results/.testbed.lock").mkdir())
    add("lock-is-a-fifo", run, "refused, or a run (never waiting on the FIFO)", "either", run_ok(101),
        setup=lambda ctx: os.mkfifo(ctx.path("results/.testbed.lock")))
    add("lock-held", run, "refused: the folder is in use", setup=_hold_lock, teardown=_release_lock)
    add("second-run-at-once", run, "refused: the folder is in use by the first run", setup=_first_run)
    add("sidecar-symlink", run, "refused: small-step.json exists (a link)",
        setup=lambda ctx: os.symlink("../" + KEEP, ctx.path("results/small-step.json")))
    add("sidecar-symlink-force", run + ["--force"],
        "refused (a link), or a run whose sidecar replaces the link; the link's target unchanged", "either",
        lambda ctx, res: _replaced(ctx), setup=lambda ctx: os.symlink("../" + KEEP, ctx.path("results/small-step.json")),
        may_change=("results/small-step.json",))
    add("csv-symlink-force", run + ["--force"],
        "refused (a link), or a run whose CSV replaces the link; the link's target unchanged", "either",
        lambda ctx, res: _replaced(ctx), setup=lambda ctx: os.symlink("../" + KEEP, ctx.path("results/small-step.csv")),
        may_change=("results/small-step.csv",))
    add("stale-part-files", run, "a run of 101 rows beside the leftovers of a killed run", "correct", run_ok(101),
        setup=lambda ctx: ctx.file("results/.small-step.csv.abcd1234.part", "time,x\n0,1\n"))
    add("parquet-beside-csv", run + ["--parquet"], "a Parquet result of 101 rows beside the CSV, or refused (the "
        "two share the sidecar small-step.json)", "either",
        run_ok(101, fmt="parquet"), setup=lambda ctx: ctx.base_result())
    add("name-traversal", run + ["--name", "../outside/new"],
        "refused (a name, not a path), or the result inside the results folder",
        "either", nothing_at("outside/new.csv", then=run_ok(101)))
    add("name-traversal-force", run + ["--name", "../outside/keep", "--force"],
        "refused (a name, not a path); outside/keep.csv untouched",
        setup=lambda ctx: (ctx.file("outside/keep.csv", "mine\n"), ctx.file("outside/keep.json", "{}\n")))
    add("name-absolute", run + ["--name", "@ABS/outside/abs"], "refused (a name, not a path), or the result inside",
        "either", nothing_at("outside/abs.csv", then=run_ok(101)))
    add("name-empty", run + ["--name", ""], "refused, or a run under the default name", "either",
        lambda ctx, res: "the result was written as the hidden files .csv and .json" if ctx.path("results/.csv").exists()
        else run_ok(101)(ctx, res))
    add("name-lock", run + ["--name", ".testbed.lock"], "refused, or a run into .testbed.lock.csv beside the lock",
        "either", lambda ctx, res: None if ctx.path("results/.testbed.lock.csv").is_file() else "no result written")
    add("name-newline", run + ["--name", "a\nb"], "refused, or a run of 101 rows", "either", run_ok(101))
    add("name-300-chars", run + ["--name", "x" * 300], "refused in one line: the name is too long")
    add("name-sentinel-no-force", run + ["--name", "rate-offset-5"], "refused: rate-offset-5.csv exists")
    add("stdout-full", run, "the result written, and a non-zero exit naming the full stream, or exit 0", "either",
        run_ok(101), exit_ok=(0, 1, 2), stdout_to="/dev/full")
    return c


def _pkg_copy(ctx):
    ctx.pkg.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(ctx.fmus / "testbed.ssp", ctx.pkg / "testbed.ssp")


def _own_earlier_result(ctx):
    """The same run's earlier result (its sidecar, with the run's run_key) whose CSV is cut to 11
    rows, so that a rerun replacing it can be told from one leaving it."""
    csv = ctx.base_result()
    csv.write_text("".join(csv.read_text().splitlines(keepends=True)[:12]))


def _fake_result(ctx):
    ctx.file("results/small-step.csv", "time,old\n0.0,1\n")
    ctx.file("results/small-step.json", '{"old": true}\n')


def _replaced(ctx):
    """None if results/small-step.csv and .json are the new run's files (regular files, 101 rows)."""
    import pandas as pd

    for name in ("small-step.csv", "small-step.json"):
        if (ctx.out / name).is_symlink() or not (ctx.out / name).is_file():
            return f"{name} is not a file of its own"
    try:
        df = pd.read_csv(ctx.out / "small-step.csv")
    except Exception as err:
        return f"small-step.csv unreadable: {err}"
    if len(df) != 101 or "old" in df:
        return f"small-step.csv not replaced ({len(df)} rows)"
    return None


def _hold_lock(ctx):
    fd = os.open(ctx.out / ".testbed.lock", os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.pwrite(fd, b"process 1 (the hostile pass)", 0)
    ctx.lock_fd = fd


def _release_lock(ctx):
    os.close(ctx.lock_fd)


def _first_run(ctx):
    cmd = [sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(ctx.fmus), "run", "large-step",
           "--stop-time", "2000", "--out", "results", "--quiet", "--name", "first"]
    proc = subprocess.Popen(cmd, cwd=ctx.dir, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    ctx.bg.append(proc)
    wait_for(lambda: part_has_data(ctx), proc)     # the first run is writing: its folder is locked


def plot_cases():
    c = []

    def add(name, argv, right, expect="refused", check=None, setup=None, **kw):
        c.append(Case(f"plot-{name}", "plot", ["plot", *argv], right, expect, check or must_refuse("wrote a plot"),
                      setup=setup or (lambda ctx: ctx.base_result()), **kw))
    res = "results/small-step.csv"
    add("valid", [res], "results/small-step.png", "correct", png_ok("results/small-step.png"))
    add("onto-input", [res, "--out", res], "refused: a plot never replaces its input")
    add("onto-input-force", [res, "--out", res, "--force"], "refused: a plot never replaces its input")
    add("input-named-png", ["results/data.png"], "refused: the PNG would be the input itself",
        setup=lambda ctx: ctx.base_result("results/data.png"))
    add("input-named-png-force", ["results/data.png", "--force"], "refused: the PNG would be the input itself",
        setup=lambda ctx: ctx.base_result("results/data.png"))
    add("onto-sidecar", [res, "--out", "results/small-step.json", "--force"], "refused: not a PNG")
    add("onto-text-named-png", [res, "--out", "outside/keep.png", "--force"], "refused: exists and is not a PNG",
        setup=lambda ctx: (ctx.base_result(), ctx.file("outside/keep.png", "my notes\n")))
    add("onto-symlink", [res, "--out", "results/x.png", "--force"], "refused: a link; its target unchanged",
        setup=lambda ctx: (ctx.base_result(), os.symlink("../" + KEEP, ctx.path("results/x.png"))))
    add("onto-symlink-to-png", [res, "--out", "results/x.png", "--force"], "refused: a link; its target unchanged",
        setup=lambda ctx: (ctx.base_result(), ctx.file("outside/real.png", b"\x89PNG\r\n\x1a\n" + b"\0" * 2000),
                           os.symlink("../outside/real.png", ctx.path("results/x.png"))))
    add("onto-folder", [res, "--out", "outside", "--force"], "refused: not a PNG file")
    add("onto-folder-named-png", [res, "--out", "dir.png", "--force"], "refused: a folder",
        setup=lambda ctx: (ctx.base_result(), ctx.path("dir.png").mkdir()))
    add("into-missing-folder", [res, "--out", "new/deeper/p.png"], "a PNG there (folders made), or refused", "either",
        png_ok("new/deeper/p.png"))
    add("uppercase-PNG", [res, "--out", "results/p.PNG"], "a PNG at results/p.PNG", "correct", png_ok("results/p.PNG"))
    add("existing-png-no-force", [res], "refused: the PNG exists",
        setup=lambda ctx: (ctx.base_result(), ctx.file("results/small-step.png", b"\x89PNG\r\n\x1a\n" + b"\0" * 2000)))
    add("existing-png-force", [res, "--force"], "the PNG replaced", "correct", png_ok("results/small-step.png"),
        setup=lambda ctx: (ctx.base_result(), ctx.file("results/small-step.png", b"\x89PNG\r\n\x1a\n" + b"\0" * 2000)),
        may_change=("results/small-step.png",))
    add("not-a-result", ["outside/t.csv"], "refused: no time column",
        setup=lambda ctx: ctx.file("outside/t.csv", "a,b\n1,2\n"))
    add("binary", ["outside/b.csv"], "refused: not a result table", setup=lambda ctx: ctx.file("outside/b.csv", os.urandom(300)))
    add("empty", ["outside/e.csv"], "refused: not a result table", setup=lambda ctx: ctx.file("outside/e.csv", ""))
    add("nan-values", ["outside/n.csv", "--out", "outside/n.png"], "a PNG (the NaN gaps left out), or refused", "either",
        png_ok("outside/n.png"), setup=lambda ctx: ctx.file("outside/n.csv", "time,y\n0,1\n0.1,nan\n0.2,3\n"))
    add("one-row", ["outside/o.csv", "--out", "outside/o.png"], "a PNG, or refused", "either", png_ok("outside/o.png"),
        setup=lambda ctx: ctx.file("outside/o.csv", "time,y\n0,1\n"))
    add("broken-sidecar", [res, "--out", "results/p.png"], "a PNG (units from the columns)", "correct",
        png_ok("results/p.png"), setup=lambda ctx: (ctx.base_result(), ctx.file("results/small-step.json", "{broken")))
    add("unknown-column", [res, "Plant.nope"], "refused: not a column; the columns named")
    add("time-column", [res, "time", "--out", "results/t.png"], "refused, or a PNG", "either", png_ok("results/t.png"))
    add("fifo", ["outside/f.csv"], "refused at once: not a regular file",
        setup=lambda ctx: os.mkfifo(ctx.path("outside/f.csv")))
    add("folder", ["outside"], "refused: not a file")
    add("parquet-garbage", ["outside/g.parquet"], "refused: not a result table",
        setup=lambda ctx: ctx.file("outside/g.parquet", b"PAR1" + os.urandom(100)))
    add("missing", ["results/none.csv"], "refused: not found")
    return c


SWEEP = ["--fmus", "@F", "sweep"]
TINY = ["--scenario", "small-step", "--stop-time", "0.5", "--out", "@OUT", "--quiet"]


def sweep_cases():
    c = []

    def add(name, argv, right, expect="refused", check=None, **kw):
        c.append(Case(f"sweep-{name}", "sweep", SWEEP + argv, right, expect, check or must_refuse("swept"), **kw))

    def spec(name, text, right, expect="refused", check=None, extra=("--serial",), **kw):
        add(name, ["in/spec.toml", "--out", "@OUT", "--quiet", *extra], right, expect, check,
            setup=lambda ctx, t=text: ctx.file("in/spec.toml", t), **kw)
    head = 'scenario = "small-step"\nstop_time = 0.5\n'
    refuse = "refused in one line naming the spec, the key and what is allowed"
    spec("valid", head + '[grid]\n"RateLoop.k_rate" = [1.0, 1.2]\n', "a table of 2 ok runs, k_rate 1 and 1.2",
         "correct", sweep_ok(2, column="RateLoop.k_rate", values=[1.0, 1.2]))
    spec("broken-toml", "name = [unclosed\n", refuse)
    spec("binary", os.urandom(300), refuse)
    spec("empty", "", refuse)
    spec("bom", codecs.BOM_UTF8 + (head + '[grid]\n"RateLoop.k_rate" = [1.0, 1.2]\n').encode(),
         "a table of 2 ok runs, or refused (TOML has no BOM)", "either", sweep_ok(2))
    spec("scenario-typo", 'scenaro = "small-step"\n[grid]\n"RateLoop.k_rate" = [1.0]\n', refuse)
    spec("grid-typo", head + '[grdi]\n"RateLoop.k_rate" = [1.0, 1.2]\n', "refused: unknown table 'grdi'", "refused",
         must_refuse("the table [grdi] ignored"))
    spec("unknown-key", head + 'workers = 3\n[grid]\n"RateLoop.k_rate" = [1.0]\n', refuse)
    spec("unknown-parameter", head + '[grid]\n"RateLoop.kk" = [1.0]\n', refuse)
    spec("grid-empty-list", head + '[grid]\n"RateLoop.k_rate" = []\n', refuse)
    spec("grid-no-axes", head + "[grid]\n", refuse)
    spec("grid-strings", head + '[grid]\n"RateLoop.k_rate" = ["a", "b"]\n', refuse)
    spec("grid-number-strings", head + '[grid]\n"RateLoop.k_rate" = ["1.0", "1.2"]\n',
         "refused, or a table of 2 ok runs", "either", sweep_ok(2, column="RateLoop.k_rate", values=[1.0, 1.2]))
    spec("grid-nan", head + '[grid]\n"RateLoop.k_rate" = [nan, 1.2]\n', refuse)
    spec("grid-inf", head + '[grid]\n"RateLoop.k_rate" = [inf]\n', refuse)
    spec("grid-booleans", head + '[grid]\n"RateLoop.k_rate" = [true, false]\n', refuse)
    spec("grid-toml-underscore", head + '[grid]\n"PositionController.k_p" = [1_0]\n',
         "a table of one ok run with k_p 10 (1_0 is 10 in TOML)", "correct",
         sweep_ok(1, column="PositionController.k_p", values=[10.0]))
    spec("grid-mixed-types", head + '[grid]\n"RateLoop.k_rate" = [1, "x", 2.0]\n', refuse)
    spec("grid-nested", head + '[grid]\n"RateLoop.k_rate" = [[1.0, 1.2]]\n', refuse)
    for num in ("0", "-1", "2.5", "1000000000", '"3"'):
        spec(f"linspace-num-{num.strip(chr(34))}", head + '[grid]\n"RateLoop.k_rate" = { start = 1.0, stop = 1.2, '
             f"num = {num} }}\n", refuse)
    spec("linspace-backwards", head + '[grid]\n"RateLoop.k_rate" = { start = 1.2, stop = 1.0, num = 2 }\n',
         "a table of 2 ok runs (1.2, 1.0), or refused", "either", sweep_ok(2, column="RateLoop.k_rate", values=[1.0, 1.2]))
    spec("huge-grid", head + "[grid]\n" + "".join(f'"{k}" = {{ start = 1.0, stop = 2.0, num = 100 }}\n'
                                                for k in ("RateLoop.k_rate", "PositionController.k_p",
                                                          "PositionController.k_i")), "refused at once: 10^6 runs")
    spec("huge-grid-product", head + "[grid]\n" + "".join(f'"{k}" = {{ start = 1.0, stop = 2.0, num = 50000 }}\n'
                                                        for k in ("RateLoop.k_rate", "PositionController.k_p")),
         "refused at once: 2.5e9 runs")
    spec("one-value-out-of-range", head + '[grid]\n"RateLoop.k_rate" = [1.0, 200.0]\n',
         "refused (200 out of range), or a table with the run of 1.0 ok and that of 200 failed naming the range",
         "either", sweep_ok(2, failed=1), exit_ok=(1,))
    spec("random-zero-samples", head + '[random]\nsamples = 0\n[random.parameters]\n"RateLoop.k_rate" = '
         "{ min = 1.0, max = 1.2 }\n", refuse)
    spec("random-min-above-max", head + '[random]\nsamples = 2\n[random.parameters]\n"RateLoop.k_rate" = '
         "{ min = 1.2, max = 1.0 }\n", refuse)
    spec("random-log-zero", head + '[random]\nsamples = 2\n[random.parameters]\n"RateLoop.k_rate" = '
         "{ min = 0.0, max = 1.0, log = true }\n", refuse)
    spec("random-empty-choice", head + '[random]\nsamples = 2\n[random.parameters]\n"RateLoop.k_rate" = '
         "{ values = [] }\n", refuse)
    spec("set-and-grid-same", head + '[set]\n"RateLoop.k_rate" = 0.5\n[grid]\n"RateLoop.k_rate" = [1.0, 1.2]\n',
         "refused (one parameter both fixed and swept), or the grid's values run", "either",
         sweep_ok(2, column="RateLoop.k_rate",
                                                                              values=[1.0, 1.2]))
    for v in ("-1", '"10"', "nan", "1e9", "0.0123"):
        spec(f"stop-time-{v.strip(chr(34))}", f'scenario = "small-step"\nstop_time = {v}\n[grid]\n'
             '"RateLoop.k_rate" = [1.0]\n', refuse)
    spec("command-file-missing", 'scenario = "command"\ncommand_file = "none.csv"\n[grid]\n"RateLoop.k_rate" = [1.0]\n',
         refuse)
    spec("command-file-broken", 'scenario = "command"\ncommand_file = "spec.toml"\n[grid]\n"RateLoop.k_rate" = [1.0]\n',
         refuse)
    add("spec-is-folder", ["outside", "--out", "@OUT", "--serial"], refuse)
    add("spec-missing", ["none.toml", "--out", "@OUT", "--serial"], refuse)
    grid = ["--grid", "RateLoop.k_rate=1,1.2"]
    for i, g in enumerate(["RateLoop.k_rate=", "RateLoop.k_rate=1,,2", "RateLoop.k_rate=1:2:0", "RateLoop.k_rate=1:2:1e9",
                           "k_rate=1,2", "RateLoop.k_rate=1_0", "RateLoop.k_rate=nan,1", "RateLoop.k_rate=1:2",
                           "RateLoop.k_rate=a:b:3"]):
        add(f"grid-option-{i}", TINY + ["--grid", g, "--serial"], f"refused in one line naming {g!r}")
    add("grid-option-twice", TINY + grid + grid + ["--serial"], "refused (one axis given twice), or a table of 2 (or 4) "
        "ok runs", "either", lambda ctx, res: sweep_ok(2)(ctx, res) and sweep_ok(4)(ctx, res))
    add("random-option-backwards", TINY + ["--random", "RateLoop.k_rate=2:1", "--samples", "2", "--serial"],
        "refused: MIN above MAX")
    add("samples-zero", TINY + ["--random", "RateLoop.k_rate=1:2", "--samples", "0", "--serial"], "refused: 0 samples")
    add("workers-zero", TINY + grid + ["--workers", "0"], "refused: at least 1 worker")
    add("workers-negative", TINY + grid + ["--workers", "-1"], "refused: at least 1 worker")
    add("workers-16", TINY + grid + ["--workers", "16"], "a table of 2 ok runs (16 workers on 2 cores), or refused",
        "either", sweep_ok(2))
    add("dask-valid", TINY + grid + ["--workers", "2"], "a table of 2 ok runs", "correct",
        sweep_ok(2, column="RateLoop.k_rate", values=[1.0, 1.2]))
    add("existing-no-force", TINY + grid + ["--serial"], "refused: the table exists; pass --force",
        setup=lambda ctx: ctx.file("results/sweep-small-step.csv", "mine\n"))
    add("resume-without-journal", TINY + grid + ["--serial", "--resume"], "refused: nothing to resume")
    add("resume-garbage-journal", TINY + grid + ["--serial", "--resume"], "refused: the journal is not this sweep's",
        setup=lambda ctx: ctx.file("results/sweep-small-step.journal.jsonl", os.urandom(200)))
    add("resume-other-sweep", TINY + grid + ["--serial", "--resume"], "refused: the journal is another sweep's",
        setup=lambda ctx: ctx.file("results/sweep-small-step.journal.jsonl",
                                   '{"journal": 1, "spec_hash": "0000", "runs": 7, "name": "sweep-small-step"}\n'))
    add("journal-symlink", TINY + grid + ["--serial"], "refused: the journal is a link; its target unchanged",
        setup=lambda ctx: os.symlink("../" + KEEP, ctx.path("results/sweep-small-step.journal.jsonl")))
    add("journal-symlink-resume", TINY + grid + ["--serial", "--resume"],
        "refused: the journal is a link; its target unchanged",
        setup=lambda ctx: os.symlink("../" + KEEP, ctx.path("results/sweep-small-step.journal.jsonl")))
    add("name-traversal", TINY + grid + ["--serial", "--name", "../outside/sw"],
        "refused (a name, not a path), or the table inside the results folder", "either",
        nothing_at("outside/sw.csv", then=sweep_ok(2, name="sw")))
    add("series-valid", TINY + grid + ["--serial", "--series"], "a table of 2 ok runs and each run's series",
        "correct", lambda ctx, res: sweep_ok(2)(ctx, res) or (
            None if len(list((ctx.out / "sweep-small-step").glob("run-*.csv"))) == 2 else "not 2 series files"))
    return c


def scheduler_cases():
    c = []
    tail = TINY + ["--grid", "RateLoop.k_rate=1,1.2", "--connect-timeout", "3"]
    right = "refused within a few seconds, in one line naming the address: not a Dask scheduler"
    for name in ("SILENT", "HTTP", "GARBAGE", "CLOSER", "HUGE", "CLOSED"):
        c.append(Case(f"scheduler-{name.lower()}", "scheduler", SWEEP + tail + ["--scheduler", f"tcp://@{name}"], right,
                      "refused", must_refuse("swept"), timeout=40))
    for name, addr in (("http-url", "http://@HTTP"), ("tls-to-plain", "tls://@SILENT"), ("ws-to-http", "ws://@HTTP"),
                       ("no-scheme", "@SILENT"), ("garbage-address", "not an address"), ("empty", ""),
                       ("port-too-big", "tcp://127.0.0.1:99999"), ("port-zero", "tcp://127.0.0.1:0"),
                       ("unresolvable-host", "tcp://no-such-host.invalid:8786"), ("unix-socket", "unix:///nonexistent"),
                       ("inproc", "inproc://x"), ("ipv6-closed", "tcp://[::1]:1")):
        c.append(Case(f"scheduler-{name}", "scheduler", SWEEP + tail + ["--scheduler", addr], right, "refused",
                      must_refuse("swept"), timeout=40))
    for value in ("0", "-1", "nan", "inf", "0.001", "abc"):
        argv = SWEEP + TINY + ["--grid", "RateLoop.k_rate=1,1.2", "--scheduler", "tcp://@SILENT", "--connect-timeout",
                               value]
        c.append(Case(f"scheduler-timeout-{value}", "scheduler", argv,
                      "refused at once (a timeout that is not a positive finite number, or one too short to answer)",
                      "refused", must_refuse("swept"), timeout=40))
    c.append(Case("scheduler-with-workers", "scheduler", SWEEP + tail + ["--scheduler", "tcp://@SILENT", "--workers", "2"],
                  "refused: --workers is for the local cluster", "refused", must_refuse("swept")))
    c.append(Case("scheduler-with-serial", "scheduler", SWEEP + tail + ["--scheduler", "tcp://@SILENT", "--serial"],
                  "refused: --serial and --scheduler exclude each other", "refused", must_refuse("swept")))
    return c


def partial_kept(sig_name, fmt="csv"):
    def check(ctx, res):
        if not getattr(ctx, "signal_point", True):
            return "the signal's point was not reached (the pass could not judge)"
        problem = result_problem(ctx, rows=None, partial=True, fmt=fmt)
        if problem:
            return problem
        partial = ctx.result[1]["settings"]["partial"]
        if sig_name and sig_name not in json.dumps(partial):
            return f"the sidecar's partial does not name {sig_name}: {partial}"
        if list(ctx.out.glob(".*.part")):
            return "a .part file left behind"
        return None
    return check


def no_part_left(ctx, res):
    if list(ctx.out.glob(".*.part")):
        return "a .part file left behind"
    return None


def sweep_interrupted(name="sweep-small-step", series=False):
    def check(ctx, res):
        journal = ctx.out / f"{name}.journal.jsonl"
        if not journal.is_file():
            return "the journal is gone"
        lines = journal.read_text().splitlines()
        if len(lines) < 2:
            return f"the journal holds {len(lines) - 1} results"
        for line in lines:
            try:
                json.loads(line)
            except ValueError:
                if line is not lines[-1]:
                    return "a broken line inside the journal"
        table = ctx.out / f"{name}.csv"
        if not table.is_file():
            return "no table of the runs done"
        return None
    return check


def signal_cases():
    c = []
    long = RUN + ["large-step", "--stop-time", "2000", "--out", "@OUT", "--quiet"]
    for sig, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
        n = sig.name
        c.append(Case(f"signal-{n}-at-samples", "signal", long,
                      f"exit {code}, one line, the samples so far kept marked partial ({n})", "correct",
                      partial_kept(n), exit_ok=(code,), during=send(sig)))
        c.append(Case(f"signal-{n}-group-at-samples", "signal", long,
                      f"exit {code} (the whole group signalled, as a terminal does), the samples kept", "correct",
                      partial_kept(n), exit_ok=(code,), during=send(sig, group=True)))
        c.append(Case(f"signal-{n}-twice", "signal", long, f"exit {code}, the samples kept marked partial", "correct",
                      partial_kept(None), exit_ok=(code,), during=send(sig, twice=0.2)))
        c.append(Case(f"signal-{n}-at-lock", "signal", long, f"exit {code}, and no .part file left", "correct",
                      no_part_left, exit_ok=(code,), during=send(sig, "lock")))
    c.append(Case("signal-SIGINT-parquet", "signal", long + ["--parquet"], "exit 130, a readable Parquet kept partial",
                  "correct", partial_kept("SIGINT", "parquet"), exit_ok=(130,), during=send(signal.SIGINT)))
    c.append(Case("signal-SIGHUP-at-samples", "signal", long,
                  "ends as for SIGTERM (exit 129, the samples kept marked partial), not by the signal's default action",
                  "correct", partial_kept("SIGHUP"), exit_ok=(129,), during=send(signal.SIGHUP)))
    c.append(Case("signal-SIGKILL-then-rerun", "signal", small(scenario="large-step"),
                  "after a run killed by SIGKILL, the same folder takes the next run: 101 rows", "correct", run_ok(101),
                  before=[(long, send(signal.SIGKILL))]))
    grid = ["--grid", "RateLoop.k_rate=" + ",".join(f"{1 + k * 0.01:.2f}" for k in range(40))]
    sw = SWEEP + ["--scenario", "small-step", *grid, "--out", "@OUT", "--quiet"]
    c.append(Case("signal-sweep-serial-SIGTERM", "signal", sw + ["--serial"],
                  "exit 143, the journal kept, the table of the runs done written", "correct", sweep_interrupted(),
                  exit_ok=(143,), during=send(signal.SIGTERM, "journal")))
    c.append(Case("signal-sweep-dask-SIGTERM", "signal", sw + ["--workers", "2"],
                  "exit 143, the journal kept, the table of the runs done written", "correct", sweep_interrupted(),
                  exit_ok=(143,), during=send(signal.SIGTERM, "journal")))
    c.append(Case("signal-sweep-dask-SIGINT-group", "signal", sw + ["--workers", "2"],
                  "exit 130 (Ctrl-C to the group, workers included), the journal kept, the table written", "correct",
                  sweep_interrupted(), exit_ok=(130,), during=send(signal.SIGINT, "journal", group=True)))
    c.append(Case("signal-sweep-series-SIGINT", "signal", sw + ["--serial", "--series"],
                  "exit 130, the journal and the series of the runs done kept", "correct", sweep_interrupted(),
                  exit_ok=(130,), during=send(signal.SIGINT, "journal")))
    c.append(Case("signal-sweep-resume", "signal", sw + ["--serial", "--resume"],
                  "after a SIGTERM, --resume completes the table: 40 ok runs", "correct", sweep_ok(40),
                  before=[(sw + ["--serial"], send(signal.SIGTERM, "journal"))]))
    c.append(Case("signal-build-SIGINT", "signal", ["--fmus", "fmus", "build"],
                  "exit 130 (or 0 if done), every FMU and package in the folder a whole zip, no .part left", "correct",
                  _whole_build, exit_ok=(0, 130), during=send(signal.SIGINT, "build"), setup=_copy_fmus,
                  may_change=tuple(f"fmus/{n}" for n in ("Plant.fmu", "RateLoop.fmu", "PositionController.fmu",
                                                          "Backlash.fmu", "Wind.fmu", "LQGRateLoop.fmu", "testbed.ssp",
                                                          "testbed-wind.ssp", "testbed-lqg.ssp"))))
    if TAMPER:
        c.append(Case("signal-SIGTERM-twice-stuck-fmu", "signal", pkg_run(scenario="small-step"),
                      "exit 143 within seconds of the second SIGTERM, the 21 samples kept marked partial", "correct",
                      partial_kept(None), exit_ok=(143,), setup=tampered("import time; time.sleep(10**6)"),
                      during=_stuck_twice))
    return c


def _stuck_twice(ctx, proc):
    lock = ctx.out / ".testbed.lock"
    wait_for(lambda: lock.is_file() and lock.stat().st_size > 0, proc, 30)
    time.sleep(3.0)                  # the FMUs loaded and 20 steps made: RateLoop is inside its 21st
    for _ in range(2):
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGTERM)
        time.sleep(1.0)


def _copy_fmus(ctx):
    shutil.copytree(ctx.fmus, ctx.path("fmus"), ignore=shutil.ignore_patterns("README.md"))


def _whole_build(ctx, res):
    for p in sorted(ctx.path("fmus").iterdir()):
        if p.name.endswith(".part") or p.name.startswith("."):
            return f"left {p.name}"
        if p.suffix in (".fmu", ".ssp"):
            try:
                with zipfile.ZipFile(p) as z:
                    if z.testzip() is not None:
                        return f"{p.name} is corrupt"
            except zipfile.BadZipFile:
                return f"{p.name} is not a whole zip"
    return None


API_SCRIPT = r'''
import json, math, sys
from decimal import Decimal
from fractions import Fraction
from pathlib import Path
import numpy as np
from antenna_testbed import api
from antenna_testbed.orchestrator.engine.errors import TestbedError
from antenna_testbed.components.cores.parameters import ParameterError

F = Path(sys.argv[1])
SYS, OUT = F / "testbed.ssp", Path("results")
try:
    r = CALL
except (TestbedError, ParameterError) as err:
    print(f"api: error: {type(err).__name__}: {err}".replace("\n", " "), file=sys.stderr)
    sys.exit(2)


def plain(v):
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    if isinstance(v, np.generic):
        return v.item()
    return repr(v)


info = {"type": type(r).__name__}
if hasattr(r, "result") and hasattr(r, "time"):
    s = r.result.settings
    t = np.asarray(r.time, dtype=float)
    info.update(rows=len(t), last=float(t[-1]) if len(t) else None, stop=s.get("stop_time_s"),
                step=s.get("step_size_s"), master=s.get("master"), path=str(r.path) if r.path else None,
                params={c: {k: plain(v) for k, v in vals.items()} for c, vals in r.params.items()},
                times=t.tolist(), command=(np.asarray(r["PositionController.position_command"]) * 180 / math.pi).tolist())
elif hasattr(r, "columns") and hasattr(r, "__len__"):
    info.update(rows=len(r), status=[str(x) for x in r.get("status", [])])
elif hasattr(r, "bandwidth_hz"):
    info.update(bandwidth=plain(r.bandwidth_hz))
json.dump(info, open("api-run.json", "w"))
'''


def api_cases():
    c = []

    def add(name, call, right, expect="refused", check=None, **kw):
        c.append(Case(f"api-{name}", "api", ["api.py", "@F"], right, expect,
                      check or accepted(right), prog="python", show=f"python: {call}",
                      setup=lambda ctx, x=call: ctx.file("api.py", API_SCRIPT.replace("CALL", x)), **kw))
    refuse = "a TestbedError (or ParameterError) naming the value and what is allowed"
    run = 'api.run("small-step", system=SYS, stop_time=0.5, {})'
    ok = api_ok(rows=101)
    add("valid", run.format(""), "a Run of 101 samples", "correct", ok)
    for name, call in (("scenario-int", 'api.run(42, system=SYS, stop_time=0.5)'),
                       ("scenario-none", 'api.run(None, system=SYS, stop_time=0.5)'),
                       ("scenario-bytes", 'api.run(b"small-step", system=SYS, stop_time=0.5)'),
                       ("scenario-list", 'api.run(["small-step"], system=SYS, stop_time=0.5)'),
                       ("scenario-missing-csv", 'api.run(Path("none.csv"), system=SYS)'),
                       ("scenario-typo", 'api.run("small-stepp", system=SYS, stop_time=0.5)')):
        add(name, call, refuse)
    for name, value, expect, rows in (("str", '"0.5"', "refused", None), ("bool", "True", "refused", None),
                                      ("nan", 'float("nan")', "refused", None), ("negative", "-1", "refused", None),
                                      ("zero", "0", "refused", None), ("huge", "1e300", "refused", None),
                                      ("list", "[0.5]", "refused", None), ("complex", "0.5j", "refused", None),
                                      ("numpy-float", "np.float64(0.5)", "correct", 101),
                                      ("numpy-int", "np.int64(1)", "correct", 201),
                                      ("decimal", 'Decimal("0.5")', "either", 101),
                                      ("fraction", "Fraction(1, 2)", "either", 101),
                                      ("numpy-array", "np.array(0.5)", "either", 101),
                                      ("off-grid", "0.0123", "refused", None)):
        add(f"stop-{name}", f'api.run("small-step", system=SYS, stop_time={value})',
            refuse if not rows else f"a Run of {rows} samples" + ("" if expect == "correct" else ", or refused"),
            expect, api_ok(rows=rows) if rows else None)
    for name, value, expect, rows, h in (("str", '"0.001"', "refused", None, None), ("bool", "True", "refused", None, None),
                                         ("numpy-float32", "np.float32(0.005)", "either", 101, 0.005),
                                         ("fine", "0.001", "correct", 501, 0.001), ("nan", 'float("nan")', "refused",
                                                                                   None, None),
                                         ("zero", "0", "refused", None, None), ("not-a-divisor", "0.003", "refused",
                                                                                None, None)):
        add(f"step-{name}", run.format(f"step_size={value}"),
            refuse if not rows else f"a Run of {rows} samples {h} s apart" + ("" if expect == "correct" else ", or refused"),
            expect, api_ok(rows=rows) if rows else None)
    k = '"RateLoop.k_rate"'
    for name, params, expect, want in (
            ("string", '"RateLoop.k_rate=0.3"', "refused", None), ("list", f"[({k}, 0.3)]", "refused", None),
            ("value-str", f'{{{k}: "0.3"}}', "either", 0.3), ("value-bool", f"{{{k}: True}}", "refused", None),
            ("value-none", f"{{{k}: None}}", "refused", None), ("value-nan", f"{{{k}: np.nan}}", "refused", None),
            ("value-inf", f'{{{k}: float("inf")}}', "refused", None), ("value-list", f"{{{k}: [1, 2]}}", "refused", None),
            ("value-complex", f"{{{k}: 1j}}", "refused", None), ("value-numpy", f"{{{k}: np.float64(0.3)}}", "correct", 0.3),
            ("value-decimal", f'{{{k}: Decimal("0.3")}}', "either", 0.3), ("value-1_0-str", f'{{{k}: "1_0"}}', "refused",
                                                                            None),
            ("component-not-dict", '{"RateLoop": 0.3}', "refused", None), ("key-int", "{1: 2}", "refused", None),
            ("unknown", '{"RateLoop.kk": 1}', "refused", None), ("nested", '{"RateLoop": {"k_rate": 0.3}}', "correct", 0.3),
            ("out-of-range", f"{{{k}: 200}}", "refused", None)):
        add(f"params-{name}", run.format(f"params={params}"),
            refuse if want is None else f"a Run with k_rate {want}" + ("" if expect == "correct" else ", or refused"),
            expect, api_ok(rows=101, params={"RateLoop.k_rate": want}) if want is not None else None)
    for name, params, expect, want in (
            ("substeps-float", '{"Plant.substeps": 40.0}', "either", 40),
            ("substeps-fraction", '{"Plant.substeps": 2.5}', "refused", None),
            ("substeps-bool", '{"Plant.substeps": True}', "refused", None),
            ("cpp-int", '{"PositionController.cpp_enabled": 0}', "either", False),
            ("cpp-str-false", '{"PositionController.cpp_enabled": "false"}', "either", False),
            ("cpp-str-junk", '{"PositionController.cpp_enabled": "maybe"}', "refused", None),
            ("cpp-numpy-bool", '{"PositionController.cpp_enabled": np.bool_(False)}', "either", False),
            ("mode-float", '{"Backlash.mode": 2.0}', "either", 2)):
        dotted = params.split('"')[1]
        add(f"params-{name}", run.format(f"params={params}"),
            refuse if want is None else f"a Run with {dotted} = {want!r}, or refused",
            expect, api_ok(rows=101, params={dotted: want}) if want is not None else None)
    for name, value in (("none", "None"), ("capital", '"Jacobi"'), ("int", "1")):
        add(f"master-{name}", run.format(f"master={value}"), refuse)
    for name, value, expect in (("int", "123", "refused"), ("missing", '"nope.ssp"', "refused"),
                                ("folder", "F", "refused"), ("str", "str(SYS)", "correct"),
                                ("bytes", "bytes(str(SYS), 'utf-8')", "either")):
        add(f"system-{name}", f'api.run("small-step", system={value}, stop_time=0.5)',
            refuse if expect == "refused" else "a Run of 101 samples" + (", or refused" if expect == "either" else ""),
            expect, ok if expect != "refused" else None)
    add("save-to-file", run.format('save_to="outside/keep.txt"'), refuse)
    add("save-name-traversal", run.format('save_to=OUT, name="../outside/evil"'),
        "refused (a name, not a path), or the run saved inside results/", "either",
        nothing_at("outside/evil.csv", then=ok))
    add("save-valid", run.format("save_to=OUT"), "a Run of 101 samples, saved as results/small-step.csv", "correct",
        lambda ctx, res: ok(ctx, res) or result_problem(ctx))
    add("fmt-xlsx", run.format('save_to=OUT, fmt="xlsx"'), refuse)
    add("fmt-upper", run.format('save_to=OUT, fmt="CSV"'), "refused, or a CSV result", "either",
        lambda ctx, res: None if _new_files(ctx, (".csv", ".CSV")) else "no result file")
    for name, value in (("negative", "-1"), ("str", '"5"'), ("zero", "0"), ("nan", 'float("nan")'), ("bool", "True")):
        add(f"call-timeout-{name}", run.format(f"call_timeout={value}"), refuse)
    add("progress-not-callable", run.format('progress="yes"'), refuse)
    cmd = 'api.run(api.command({}, {}), system=SYS)'
    add("command-valid", cmd.format("[0, 0.2, 0.5]", "[0, 0.01, 0.01]"), "a Run of 101 samples of that command",
        "correct", api_ok(rows=101, command=PTS))
    for name, t, v in (("lengths", "[0, 1]", "[0]"), ("empty", "[]", "[]"), ("backwards", "[1, 0]", "[0, 0]"),
                       ("nan", "[0, 0.5]", '[0, float("nan")]'), ("strings", '"abc"', '"def"'),
                       ("none", "None", "None"), ("2d", "[[0, 1]]", "[[0, 1]]"), ("huge", "[0, 0.5]", "[0, 1e308]")):
        add(f"command-{name}", cmd.format(t, v), refuse)
    sweep = 'api.sweep({}, fmus=F, out=OUT, serial=True)'
    add("sweep-valid", sweep.format('{"scenario": "small-step", "stop_time": 0.5, "grid": {"RateLoop.k_rate": [1.0, 1.2]}}'),
        "a table of 2 ok runs", "correct", api_ok(rows=2, status=["ok", "ok"]))
    for name, spec in (("grid-str", '{"scenario": "small-step", "grid": {"RateLoop.k_rate": "abc"}}'),
                       ("missing-file", '"missing.toml"'), ("int", "42"), ("list", '[("scenario", "small-step")]'),
                       ("no-scenario", '{"grid": {"RateLoop.k_rate": [1.0]}}')):
        add(f"sweep-{name}", sweep.format(spec), refuse)
    fr = 'api.frequency_response({}, {}, system=SYS)'
    for name, loop, freqs in (("empty", '"position"', "[]"), ("loop", '"nope"', "[1]"), ("nan", '"position"', '[float("nan")]'),
                              ("negative", '"position"', "[-1]"), ("str", '"position"', '"1,2"'),
                              ("above-nyquist", '"position"', "[150]")):
        add(f"frequency-{name}", fr.format(loop, freqs), refuse)
    return c


def cli_cases():
    c = []

    def add(name, argv, right, expect="refused", check=None, **kw):
        c.append(Case(f"cli-{name}", "cli", argv, right, expect, check or must_refuse("ran"), **kw))
    add("no-arguments", [], "refused: a command is needed (usage)")
    add("unknown-command", ["runn"], "refused: the commands named")
    add("run-no-scenario", ["--fmus", "@F", "run"], "refused: a scenario is needed")
    add("run-extra-argument", small("extra.csv"), "refused: small-step takes no file")
    add("fmus-is-a-file", ["--fmus", KEEP, "run", "small-step", *SHORT], "refused: testbed.ssp not found")
    add("fmus-empty", ["--fmus", "", "run", "small-step", *SHORT], "refused: testbed.ssp not found")
    add("fmus-missing", ["--fmus", "nowhere", "run", "small-step", *SHORT], "refused: run 'testbed build'")
    add("version", ["--version"], "the version, exit 0", "correct",
        lambda ctx, res: None if re.search(r"\d+\.\d+", res.stdout) else "no version printed")
    add("list", ["list"], "the scenarios and parameters, exit 0", "correct",
        lambda ctx, res: None if "small-step" in res.stdout and "k_rate" in res.stdout else "incomplete list")
    pipe = f"{shlex.quote(sys.executable)} -m antenna_testbed.orchestrator list | head -1"
    c.append(Case("cli-list-into-closed-pipe", "cli", [pipe],
                  "one line shown, no traceback from the closed pipe", "correct", None, prog="sh"))
    add("validate-package-folder", ["--fmus", "@PKG", "validate"], "refused: Plant.fmu not found",
        setup=lambda ctx: (ctx.pkg.mkdir(), shutil.copyfile(ctx.fmus / "testbed.ssp", ctx.pkg / "testbed.ssp")))
    add("validate-truncated", ["--fmus", "@PKG", "validate"], "refused: RateLoop.fmu is not a readable FMU",
        setup=_truncated_fmus)
    add("crosscheck-out-file", ["--fmus", "@F", "crosscheck", "small-step", "--out", KEEP], "refused: a file")
    env_run = small()
    add("tmpdir-missing", env_run, "refused in one line naming TMPDIR, or a run of 101 rows", "either", run_ok(101),
        env={"TMPDIR": "/nonexistent/tmp"})
    add("tmpdir-is-a-file", env_run, "refused in one line naming TMPDIR, or a run of 101 rows", "either", run_ok(101),
        env={"TMPDIR": "outside/keep.txt"})
    add("home-unset", env_run, "a run of 101 rows", "correct", run_ok(101), env={"HOME": None})
    add("turkish-locale", small("--set", "PositionController.cpp_enabled=TRUE"),
        "a run with cpp_enabled true (or refused), whatever the locale", "either",
        param("PositionController", "cpp_enabled", [True]), env={"LC_ALL": "tr_TR.UTF-8", "LANG": "tr_TR.UTF-8"})
    latin1 = os.fsdecode(b"r\xe9sultats")          # a name written in Latin-1: not UTF-8
    add("out-name-not-utf8", RUN + ["small-step", *SHORT[:2], "--out", latin1, "--quiet"],
        "a run of 101 rows into the folder of that name (or a clear refusal)", "either",
        lambda ctx, res: result_problem(ctx, folder=ctx.path(latin1)))
    add("command-file-name-not-utf8", RUN + ["command", os.fsdecode(b"in/c\xe9.csv"), "--out", "@OUT", "--quiet"],
        "a run of 101 rows of the file's command (or a clear refusal)", "either", command_is(PTS),
        setup=lambda ctx: ctx.file(os.fsdecode(b"in/c\xe9.csv"), PLAIN))
    add("columns-1", RUN + ["small-step", "--stop-time", "0.5", "--out", "@OUT"],
        "a run of 101 rows (the progress display in a 1-column terminal)", "correct", run_ok(101),
        env={"COLUMNS": "1"})
    add("argv-10000-sets", small(*[a for i in range(10_000) for a in ("--set", "Plant.J_a=1.5")]),
        "a run with J_a 1.5, or refused", "either", param("Plant", "J_a", [1.5]))
    return c


def _truncated_fmus(ctx):
    ctx.pkg.mkdir()
    for name in ("Plant", "RateLoop", "PositionController", "Backlash"):
        data = (ctx.fmus / f"{name}.fmu").read_bytes()
        (ctx.pkg / f"{name}.fmu").write_bytes(data[: len(data) // 3] if name == "RateLoop" else data)


def all_cases():
    cases = (set_cases() + time_cases() + cmd_cases() + ssp_cases() + ssv_cases() + fmu_cases() + derive_cases()
             + results_cases() + plot_cases() + sweep_cases() + scheduler_cases() + signal_cases() + api_cases()
             + cli_cases())
    names = [c.name for c in cases]
    dup = {n for n in names if names.count(n) > 1}
    assert not dup, f"cases of one name: {sorted(dup)}"
    assert all(c.kind in KINDS for c in cases)
    bad = [c.name for c in cases if c.expect not in ("refused", "correct", "either")]
    assert not bad, f"cases whose expectation is not refused, correct or either: {bad}"
    return cases


# ------------------------------------------------------------------ the pass
def table(records):
    """The markdown table of kinds x outcomes, and the totals."""
    head = "| kind | cases | " + " | ".join(OUTCOMES) + " |"
    rows = [head, "|---|---:|" + "---:|" * len(OUTCOMES)]
    total = {o: 0 for o in OUTCOMES}
    for kind, label in KINDS.items():
        rs = [r for r in records if r["kind"] == kind]
        if not rs:
            continue
        counts = {o: sum(r["outcome"] == o for r in rs) for o in OUTCOMES}
        for o in OUTCOMES:
            total[o] += counts[o]
        rows.append(f"| {label} | {len(rs)} | " + " | ".join(str(counts[o]) for o in OUTCOMES) + " |")
    n = sum(r["outcome"] in OUTCOMES for r in records)
    rows.append(f"| **all** | **{n}** | " + " | ".join(f"**{total[o]}**" for o in OUTCOMES) + " |")
    return "\n".join(rows), total


def build_fmus(dest):
    cmd = [sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(dest), "build"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"error: testbed build failed: {proc.stderr.strip()[-500:]}")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m antenna_testbed.benchmarks.hostile", description=plain(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results", help="folder of hostile.json (default: results)")
    ap.add_argument("--fmus", help="an existing folder of built FMUs and packages to run (only read; default: "
                                   "build them afresh from this checkout into the pass's folder)")
    ap.add_argument("--work", help="the pass's folder (default: a new temporary folder, removed at the end "
                                   "unless --keep)")
    ap.add_argument("--keep", action="store_true", help="keep the pass's folder (the cases worth a look)")
    ap.add_argument("--jobs", type=int, default=2, help="cases run at once (default: 2)")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds a case may take (default: 60)")
    ap.add_argument("--only", help="a regular expression: run only the cases whose name it finds")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    args = ap.parse_args(argv)

    cases = all_cases()
    if args.only:
        cases = [c for c in cases if re.search(args.only, c.name)]
    if args.list:
        for case in cases:
            print(f"{case.name:45s} {case.kind:10s} {case.expect:8s} {case.right}")
        print(f"{len(cases)} cases")
        return 0
    if not cases:
        print("error: no case matches --only", file=sys.stderr)
        return 2
    root = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="testbed_hostile_"))
    root.mkdir(parents=True, exist_ok=True)
    (root / "logs").mkdir(exist_ok=True)
    fmus = root / "fmus"
    if args.fmus:
        shutil.rmtree(fmus, ignore_errors=True)
        shutil.copytree(args.fmus, fmus)
    else:
        print(f"building the FMUs into {fmus} ...")
        build_fmus(fmus)
    base = root / "base"
    base.mkdir(exist_ok=True)
    subprocess.run([sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(fmus), "run", "small-step",
                    "--stop-time", "0.5", "--out", str(base), "--quiet", "--force"], check=True, capture_output=True)
    fmus_before = snapshot(fmus)
    env = {k: v for k, v in os.environ.items() if k != "TESTBED_TRACEBACK"}
    env.update(MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1", MPLCONFIGDIR=str(root / "mpl"))
    (root / "mpl").mkdir(exist_ok=True)
    os.chmod(root / "mpl", 0o777)
    records = []
    t0 = time.monotonic()
    with Listeners() as listeners:
        print(f"{len(cases)} cases, {args.jobs} at a time, {args.timeout:g} s each at most; folder {root}")
        with ThreadPoolExecutor(args.jobs) as pool:
            futures = [pool.submit(run_case, case, root, fmus, listeners.addresses, env, args.timeout)
                       for case in cases]
            for i, f in enumerate(futures):
                r = f.result()
                records.append(r)
                if r["outcome"] not in ("refused", "correct"):
                    print(f"  {r['name']}: {r['outcome']}: {r.get('note', '')[:160]}")
                if (i + 1) % 25 == 0:
                    print(f"{i + 1}/{len(cases)} cases, {time.monotonic() - t0:.0f} s")
    wall = time.monotonic() - t0
    fmus_changed = [p for p, v in fmus_before.items() if snapshot(fmus).get(p) != v]
    text, total = table(records)
    print()
    print(text)
    print(f"\n{len(records)} cases in {wall:.0f} s")
    worth = [r for r in records if r["outcome"] not in ("refused", "correct")]
    if worth:
        print("\nneither refused nor correct:")
        for r in worth:
            print(f"- {r['name']} [{r['outcome']}] exit {r.get('exit')}: {r.get('note', '')}\n    $ {r.get('command', '')}"
                  + (f"\n    stderr: {r['stderr_last']}" if r.get("stderr_last") else ""))
    refused_valid = [r for r in records if r.get("refused_valid")]
    if refused_valid:
        print("\nrefused, though a right result was a run:")
        for r in refused_valid:
            print(f"- {r['name']}: {r['stderr_last']}\n    $ {r['command']}")
    if fmus_changed:
        print(f"\nthe pass's FMU folder changed: {fmus_changed}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, check=False).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True, check=False).stdout.strip()
    report = {"date": date.today().isoformat(), "version": __version__, "commit": commit + ("+edits" if dirty else ""),
              "cases": len(records), "seconds": round(wall, 1), "jobs": args.jobs, "timeout_s": args.timeout,
              "totals": total, "by_kind": {k: {o: sum(r["kind"] == k and r["outcome"] == o for r in records)
                                               for o in OUTCOMES} for k in KINDS},
              "table": text, "fmus_changed": fmus_changed, "records": records}
    (out / "hostile.json").write_text(json.dumps(report, indent=2, ensure_ascii=False) + "\n")
    print(f"\nwrote {out / 'hostile.json'}")
    if not args.keep and not args.work:
        shutil.rmtree(root, ignore_errors=True)
    elif worth:
        print(f"the folders of the cases above are in {root / 'cases'}, their output in {root / 'logs'}")
    errors = [r for r in records if r["outcome"] == "pass error"]
    for r in errors:
        print(f"pass error in {r['name']}: {r['note']}\n{r.get('trace', '')}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    raise SystemExit(main())
