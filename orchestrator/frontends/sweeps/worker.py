"""What runs on a worker: the package kept privately, one run, a batch of runs.

pythonfmu FMUs run Python in the interpreter of the process that loads them, so each
worker thread loads one FMU set (a ``Master``) and keeps it for all its runs, setting the
parameters anew for each (the master resets the FMUs between runs).

The system package arrives as bytes with their SHA-256. A process writes it once into a
directory of its own (``mkdtemp``: mode 0700; the file 0600, created exclusively, never
through a link) and checks the file's owner, mode and hash again before each load, so a
file that another user planted or changed is never run.
"""

import hashlib
import math
import os
import shutil
import socket
import stat
import tempfile
import threading
import time
from collections import OrderedDict
from pathlib import Path

import numpy as np

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.engine.errors import DivergenceError, SystemFileError, TestbedError
from antenna_testbed.orchestrator.engine.master import Master
from antenna_testbed.orchestrator.engine.options import guards_for
from antenna_testbed.orchestrator.frontends.sweeps.spec import METRICS
from antenna_testbed.orchestrator.studies import analysis, scenarios
from antenna_testbed.orchestrator.studies.frequency import sine_response

KEEP_MASTERS = 2          # FMU sets a worker thread keeps (one per package and master kind)


class PackageError(SystemFileError):
    """A private copy of the package that is missing or is not what was sent."""


def digest(data):
    return hashlib.sha256(data).hexdigest()


class PrivatePackage:
    """The package's bytes in a private directory of this process, checked before each use."""

    def __init__(self, sha256, data):
        if digest(data) != sha256:
            raise PackageError(f"the package received has SHA-256 {digest(data)[:16]}..., not the "
                               f"{sha256[:16]}... it was sent with")
        self.sha256 = sha256
        self.dir = Path(tempfile.mkdtemp(prefix="testbed-sweep-"))       # mode 0700, ours
        self.path = self.dir / "testbed.ssp"
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        self.verify()

    def verify(self):
        """The package's path, once its directory and file are ours and private and the file holds
        the bytes sent (SHA-256); PackageError otherwise."""
        try:
            info = os.lstat(self.dir)
            fd = os.open(self.path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        except OSError as err:
            raise PackageError(f"the private copy of the package {self.path} is gone ({err.strerror})") from None
        with os.fdopen(fd, "rb") as f:
            st = os.fstat(f.fileno())
            data = f.read()
        private = (stat.S_ISDIR(info.st_mode) and stat.S_ISREG(st.st_mode) and not info.st_mode & 0o077
                   and not st.st_mode & 0o077)
        if hasattr(os, "getuid"):
            private = private and info.st_uid == st.st_uid == os.getuid()
        if not private:
            raise PackageError(f"{self.path} is no longer private to this process (mode "
                               f"{stat.filemode(st.st_mode)}); not loading it")
        if digest(data) != self.sha256:
            raise PackageError(f"{self.path} was changed (SHA-256 {digest(data)[:16]}..., sent "
                               f"{self.sha256[:16]}...); not loading it")
        return self.path

    def remove(self):
        shutil.rmtree(self.dir, ignore_errors=True)


_packages = {}                     # name -> PrivatePackage, in this process
_packages_lock = threading.Lock()


def install(name, sha256, data):
    """Keep the package ``name`` in this process (once; a second install of the same name is a no-op)."""
    with _packages_lock:
        if name not in _packages:
            _packages[name] = PrivatePackage(sha256, data)
        return _packages[name]


def uninstall(name):
    with _packages_lock:
        package = _packages.pop(name, None)
    if package is not None:
        package.remove()


def package_path(name):
    with _packages_lock:
        package = _packages.get(name)
    if package is None:
        raise PackageError(f"package {name} is not installed in worker process {os.getpid()}")
    return package.verify()


# ------------------------------------------------------------------ FMU sets, per thread
_local = threading.local()         # per thread: OrderedDict {key: (Master, finalizer)}


def _masters():
    masters = getattr(_local, "masters", None)
    if masters is None:
        masters = _local.masters = OrderedDict()
    return masters


def _master(name, plan, disconnect):
    """This thread's FMU set for the package ``name`` (a path, or an installed package's name)."""
    masters = _masters()
    key = (str(name), plan["master"], tuple(map(tuple, disconnect)))
    if key in masters:
        masters.move_to_end(key)
        return key, masters[key][0]
    path = Path(name) if isinstance(name, os.PathLike) else package_path(name)
    import multiprocessing.util

    m = Master(path, {}, algorithm=plan["master"], disconnect=disconnect)
    # closed (its unpacked FMUs removed) when dropped, or when the worker process ends:
    # multiprocessing runs these finalizers in the processes it starts, where atexit does not
    masters[key] = (m, multiprocessing.util.Finalize(m, m.close, exitpriority=10))
    while len(masters) > KEEP_MASTERS:
        masters.popitem(last=False)[1][1]()
    return key, m


def drop_master(key):
    entry = _masters().pop(key, None)
    if entry is not None:
        entry[1]()


def close_masters():
    """Close the FMU sets this thread keeps."""
    masters = _masters()
    while masters:
        masters.popitem()[1][1]()


# ------------------------------------------------------------------ runs
def _one_line(err):
    return f"{type(err).__name__}: {' '.join(str(err).split())}"


def run_one(package, plan, index, params, series=False):
    """Run one parameter set; never raises an Exception (a failed run is a result).

    ``package``: a path (serial runs) or an installed package's name. Returns {"index",
    "status" ("ok" or "failed"), "error", "note", "metrics", "series", "elapsed_s", "worker"}.
    """
    t0 = time.perf_counter()
    out = {"index": index, "status": "ok", "error": "", "note": "", "metrics": dict.fromkeys(METRICS, math.nan),
           "series": None, "worker": f"{socket.gethostname()}:{os.getpid()}"}
    key = None
    try:
        disconnect = plan.get("disconnect", []) if plan["kind"] == "time" else \
            ([list(scenarios.RATE_OPEN)] if plan["loop"] == "rate" else [])
        key, m = _master(package, plan, disconnect)
        m.set_parameters(params)
        m.guards = guards_for(params)
        if plan["kind"] == "time":
            inputs = {k: np.asarray(v, dtype=float) for k, v in plan["inputs"].items()}
            result = m.run(plan["stop"], inputs)
            out["metrics"], out["note"] = time_metrics(result, inputs[plan["input"]], plan, params)
            if series:
                out["series"] = ("time", result, inputs)
        else:
            gains = sine_response(m, plan["loop"], plan["freqs"], plan["amplitude"], discard=plan["discard"],
                                  periods=plan["periods"], minimum=1.0)
            bw = analysis.bandwidth_hz(plan["freqs"], gains, reference=1.0 if plan["loop"] == "position" else None)
            out["metrics"]["bandwidth_hz"] = bw
            if not math.isfinite(bw):
                out["note"] = (f"the gain stays above -3 dB up to {plan['freqs'][-1]:g} Hz, the highest "
                               "frequency measured")
            if series:
                out["series"] = ("frequency", np.asarray(plan["freqs"]), np.asarray(gains))
    except Exception as err:  # a failed run is a result, not the end of the sweep
        out["status"], out["error"] = "failed", _one_line(err)
        if key is not None and not isinstance(err, (DivergenceError, analysis.AnalysisError,
                                                    parameters.ParameterError)):
            drop_master(key)    # an FMU set that failed otherwise may not be usable again: a fresh one
        if not isinstance(err, (TestbedError, analysis.AnalysisError, parameters.ParameterError)):
            import traceback

            out["traceback"] = traceback.format_exc(limit=8)
    out["elapsed_s"] = time.perf_counter() - t0
    return out


def run_batch(package, plan, batch, series=False):
    """Several runs one after another (a Dask task): [(index, params), ...] -> their results."""
    return [run_one(package, plan, i, params, series) for i, params in batch]


def time_metrics(result, u, plan, params):
    """The step and error metrics of a time response, and a note on a metric that has no finite value."""
    t = result.time
    y = result["Plant.antenna_position"] / DEG
    rate = result["Plant.antenna_rate"] / DEG
    command = np.asarray(u) / DEG
    metrics = dict.fromkeys(METRICS, math.nan)
    note = ""
    step = plan.get("step", 0.0) / DEG
    if step:
        metrics["settling_time_s"] = analysis.settling_time(t, y, step, 0.02)
        metrics["overshoot"] = analysis.overshoot(t, y, step)
        if math.isinf(metrics["settling_time_s"]):
            note = settling_note(abs(step), params, t[-1])
    metrics["peak_rate_deg_s"] = analysis.peak_abs(rate)
    metrics["peak_acceleration_deg_s2"] = analysis.peak_abs(analysis.derivative(t, rate, initial=0.0))
    window = min(1.0, 0.2 * (t[-1] - t[0]))
    sse = analysis.steady_state_error(t, command - y, window)
    metrics["steady_state_error_deg"] = sse.mean
    metrics["steady_state_error_max_deg"] = sse.max_abs
    return metrics, note


def settling_note(step_deg, params, stop):
    """Why a step did not settle: the encoder's quantization wider than the band, or too short a run."""
    band = 0.02 * step_deg
    resolution = params.get("Plant", {}).get("encoder_resolution",
                                             parameters.defaults("Plant")["encoder_resolution"]) / DEG
    if resolution > band:
        return (f"settling inf: the encoder's {resolution:g} deg quantization is wider than the 2 % band "
                f"(+-{band:.3g} deg) and keeps the error outside it; Plant.encoder_resolution=0 is the ideal "
                "encoder")
    return f"settling inf: still outside the 2 % band (+-{band:.3g} deg) at the end of the run ({stop:g} s)"
