"""Dask for sweeps: the local cluster, an existing scheduler, the package on every worker, batches.

The package goes to the workers as a worker plugin: the scheduler hands it to every
worker that joins, including one that restarts after its process died, and each worker
process keeps a private, verified copy (``worker.PrivatePackage``). A task is a batch of
runs (``worker.run_batch``); the batches shrink as the sweep goes on (each is the runs
left over four times the worker threads), so that a task costs little beside its runs
and the last ones still spread over every worker.

A task that does not come back is never a run's result: Dask retries a task whose
worker died (``distributed.scheduler.allowed-failures``); a batch that killed its
workers that often is split into single runs, and a single run that did is a failed
run (``KilledWorker``); a cancelled task (the scheduler lost it) is submitted again, up
to ``ATTEMPTS`` times, and after that its runs are left for ``--resume``.
"""

import contextlib
import json
import math
import os
import socket
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

from antenna_testbed.orchestrator.engine import interrupts
from antenna_testbed.orchestrator.engine.errors import TestbedError, UsageError
from antenna_testbed.orchestrator.frontends.sweeps import worker as sweep_worker
from antenna_testbed.orchestrator.frontends.sweeps.spec import METRICS

ATTEMPTS = 3          # submissions of a batch whose task was cancelled, before its runs are left undone
KILLED_ATTEMPTS = 2   # tasks of a single run whose workers died (each after Dask's own retries), before it fails
BATCH_FACTOR = 4      # a batch is the runs left / (BATCH_FACTOR * worker threads)
MAX_BATCH = 32        # runs in a batch at most (the journal and the progress move at least this often)
POLL = 0.05           # seconds between two looks for finished batches (and for a signal)
SILENCE_LOGS = 50     # the local cluster's own log, CRITICAL only: what goes wrong in a run comes back as its
                      # result; what Dask logs at ERROR is its own (a worker still busy with a run as the
                      # cluster closes after Ctrl-C logs a failed heartbeat, with a 29-line traceback)

WORKER_CONFIG = {
    # Dask's statistical profiler samples each worker's stacks every 10 ms: off
    "distributed.worker.profile.enabled": False,
    # a run is CPU-bound Python in the worker's task thread, and every wake-up of the worker's
    # event loop thread takes the GIL from it: fewer of them (health checks, monitors)
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "2s",
}
"""Dask settings of the local cluster's workers (and of LocalScheduler's): each makes a run
in a worker cost a few per cent less (docs/PERFORMANCE.md)."""


SCHEDULER_CONFIG = {
    # a worker holds only the tasks it runs (none queued behind them): when a run kills its worker,
    # no other run is blamed, and a batch goes to whichever worker is free first
    "distributed.scheduler.worker-saturation": 1.0,
}
"""Dask settings of the local cluster's scheduler."""


def worker_environment():
    """WORKER_CONFIG as the DASK_* environment variables that a ``dask worker`` command reads."""
    env = {}
    for key, value in WORKER_CONFIG.items():
        name = "DASK_" + "__".join(part.upper().replace("-", "_") for part in key.split("."))
        env[name] = str(value)
    return env


def batches(todo, slots, factor=BATCH_FACTOR, largest=MAX_BATCH):
    """``todo`` cut into batches that shrink as fewer runs are left (guided self-scheduling)."""
    out, rest = [], list(todo)
    while rest:
        size = max(1, min(largest, math.ceil(len(rest) / (factor * max(1, slots)))))
        out.append(rest[:size])
        rest = rest[size:]
    return out


# ------------------------------------------------------------------ the package on the workers
def sweep_package(name, sha256, data):
    """The sweep's package as a Dask worker plugin: installed privately in every worker process
    that joins (and removed from them when the sweep unregisters it)."""
    from distributed.diagnostics.plugin import WorkerPlugin  # Dask (half a second) only once a sweep runs on it

    class SweepPackage(WorkerPlugin):
        def __init__(self, name, sha256, data):
            self.name, self.sha256, self.data = name, sha256, data

        def setup(self, worker=None):
            sweep_worker.install(self.name, self.sha256, self.data)

        def teardown(self, worker=None):
            sweep_worker.uninstall(self.name)

    return SweepPackage(name, sha256, data)


# ------------------------------------------------------------------ connecting
def parse_address(address):
    """``tcp://HOST:PORT`` (or ``tls://``, or ``HOST:PORT`` for tcp) -> (scheme, host, port)."""
    allowed = "tcp://HOST:PORT, tls://HOST:PORT or HOST:PORT"
    bad = UsageError(f"--scheduler {address!r} is not a Dask scheduler address; allowed: {allowed}")
    text = address.strip()
    scheme, _, rest = text.rpartition("://") if "://" in text else ("tcp", "", text)
    if scheme not in ("tcp", "tls"):
        raise UsageError(f"--scheduler {address!r}: protocol {scheme!r} is not allowed; allowed: {allowed}")
    host, _, port = rest.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if not host or not port.isdigit() or not 0 < int(port) < 65536 or "/" in host:
        raise bad
    return scheme, host, int(port)


def check_reachable(address, timeout):
    """Fail fast, naming the address, when nothing listens there."""
    scheme, host, port = parse_address(address)
    try:
        with socket.create_connection((host, port), timeout=min(timeout, 5.0)):
            pass
    except socket.gaierror:
        raise UsageError(f"--scheduler {address}: host {host!r} not found; allowed: the address of a running "
                         "Dask scheduler (dask scheduler prints it)") from None
    except ConnectionRefusedError:
        raise UsageError(f"--scheduler {address}: nothing listens at {host}:{port} (connection refused); "
                         "allowed: the address of a running Dask scheduler") from None
    except (socket.timeout, TimeoutError):
        raise UsageError(f"--scheduler {address}: no answer from {host}:{port} within "
                         f"{min(timeout, 5.0):g} s; allowed: the address of a reachable Dask scheduler") from None
    except OSError as err:
        raise UsageError(f"--scheduler {address}: cannot connect to {host}:{port} ({err.strerror or err})") \
            from None
    return f"{scheme}://{host if ':' not in host else '[' + host + ']'}:{port}"


def connect(address, timeout):
    """A Client of the scheduler at ``address`` with at least one worker, or a UsageError saying why not."""
    from distributed import Client

    url = check_reachable(address, timeout)
    # Dask's own timeout does not hold against a server that answers something else (an HTTP
    # server's reply read as frame lengths: "MemoryError: Unable to allocate 3.07 EiB") or one that
    # accepts and never answers: the client is made in a thread of its own, waited for within the
    # timeout, and any failure of it is one line
    made = {}

    def make():
        try:
            made["client"] = Client(url, timeout=timeout)
        except BaseException as err:      # MemoryError included: what a stranger's reply gave
            made["error"] = err

    thread = threading.Thread(target=make, name="testbed-dask-connect", daemon=True)
    thread.start()
    thread.join(timeout + 2.0)
    if thread.is_alive() or "error" in made and isinstance(made["error"], (OSError, TimeoutError)):
        raise UsageError(f"--scheduler {address}: no Dask scheduler answered within {timeout:g} s; allowed: the "
                         f"address of a running Dask scheduler") from None
    if "error" in made:
        err = made["error"]
        raise UsageError(f"--scheduler {address}: what answered there is not a Dask scheduler ({type(err).__name__}: "
                         f"{str(err)[:120]}); allowed: the address of a running Dask scheduler") from None
    client = made["client"]
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (OSError, TimeoutError):
        client.close()
        raise UsageError(f"--scheduler {address}: the scheduler has no workers (none joined within {timeout:g} s); "
                         "allowed: a scheduler with at least one worker (dask worker ADDRESS)") from None
    return client


@contextlib.contextmanager
def local_cluster(workers, start_method=None):
    """A Client of a LocalCluster of ``workers`` processes of one thread each, in a private folder.

    The workers' Dask settings stay in force for the cluster's life, so that a worker that
    restarts after its process died starts as the others did.
    """
    import shutil

    import dask
    from distributed import Client, LocalCluster

    # the workers are forked where fork is safe to use (Linux): a forked worker starts in a few
    # hundredths of a second, a spawned one imports everything anew (half a second)
    method = start_method or ("fork" if sys.platform.startswith("linux") else "spawn")
    config = {"distributed.worker.multiprocessing-method": method, **WORKER_CONFIG, **SCHEDULER_CONFIG}
    folder = tempfile.mkdtemp(prefix="testbed-dask-")            # mode 0700
    try:
        with dask.config.set(config):
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                              host="127.0.0.1", silence_logs=SILENCE_LOGS, local_directory=folder) as cluster:
                with Client(cluster) as client:
                    yield client
    finally:
        shutil.rmtree(folder, ignore_errors=True)


# ------------------------------------------------------------------ running batches
class Batches:
    """The runs ``todo`` as batch tasks on ``client``; ``record(result)`` gets each run's result.

    After ``run()``, ``lost`` holds the runs that did not come back and ``reason`` why.
    """

    def __init__(self, client, package, plan, params_of, series, record):
        self.client, self.package, self.plan = client, package, plan
        self.params_of, self.series, self.record = params_of, series, record
        self.session = uuid.uuid4().hex[:12]    # unique task keys: never another sweep's or an earlier run's
        self.count = 0
        self.pending = {}
        self.lost, self.reason = [], ""

    def submit(self, batch, attempt=0):
        self.count += 1
        runs = [(i, self.params_of(i)) for i in batch]
        future = self.client.submit(sweep_worker.run_batch, self.package, self.plan, runs, self.series,
                                    key=f"testbed-sweep-{self.session}-{self.count}", pure=False)
        self.pending[future] = (batch, attempt)
        self.done.add(future)

    def run(self, todo):
        from distributed import as_completed

        slots = sum(self.client.nthreads().values()) or 1
        self.done = as_completed()
        try:
            for batch in batches(todo, slots):
                self.submit(batch)
            while self.pending:
                # a signal is acted on here, between two results, whether or not its exception
                # was raised (a sweep holds them: interrupts.held) or swallowed where it landed
                interrupts.check()
                ready = self.done.next_batch(block=False)
                if not ready:
                    time.sleep(POLL)
                for future in ready:
                    batch, attempt = self.pending.pop(future)
                    self.settle(future, batch, attempt)
        finally:
            left = list(self.pending)
            self.pending = {}
            if left:
                with contextlib.suppress(Exception):
                    self.client.cancel(left)

    def settle(self, future, batch, attempt):
        """One task back: its runs' results, or the batch again, split, failed or left undone."""
        from distributed.scheduler import KilledWorker

        status, error = future.status, None
        if status == "finished":
            try:
                results = future.result()
            except Exception as err:          # lost between its end and now
                status, error = "cancelled", err
            else:
                for res in results:
                    self.record(res)
                return
        else:
            try:
                error = future.exception()
            except BaseException as err:      # a cancelled task: the reason is in the exception
                error = err
        if isinstance(error, KilledWorker):
            # a worker's death counts against every task it held, the one that killed it or not: a
            # batch is split into single runs, and a single run gets a second task of its own
            if len(batch) > 1:
                for i in batch:
                    self.submit([i])
            elif attempt + 1 < KILLED_ATTEMPTS:
                self.submit(batch, attempt + 1)
            else:
                self.fail(batch, f"KilledWorker: the worker processes running it died "
                                 f"{KILLED_ATTEMPTS * (error.allowed_failures + 1)} times (the run crashes its worker)")
            return
        text = f"{type(error).__name__}: {' '.join(str(error).split())}" if error else f"task {status}"
        if "connection-lost" in text or self.client.status not in ("running", "connecting"):
            self.leave(batch, f"the connection to the scheduler was lost ({text})")
        elif attempt + 1 < ATTEMPTS:
            self.submit(batch, attempt + 1)
        elif status == "error" and not isinstance(error, sweep_worker.PackageError):
            self.fail(batch, text)            # the same error every time: the runs' own
        else:
            self.leave(batch, f"its task did not come back in {ATTEMPTS} attempts ({text})")

    def fail(self, batch, error):
        for i in batch:
            self.record({"index": i, "status": "failed", "error": error, "note": "",
                         "metrics": dict.fromkeys(METRICS, math.nan), "elapsed_s": math.nan, "worker": ""})

    def leave(self, batch, reason):
        self.lost.extend(batch)
        self.reason = reason


# ------------------------------------------------------------------ a scheduler of one's own
class LocalScheduler:
    """A Dask scheduler and worker processes started as separate commands on 127.0.0.1, as an
    existing cluster would be (``dask scheduler`` and ``dask worker``); for tests and the benchmark.

        with LocalScheduler(workers=2) as address:
            Sweep(spec).run("scheduler", scheduler=address)
    """

    def __init__(self, workers=2, timeout=60.0):
        self.workers, self.timeout = workers, timeout
        self.procs = []

    def __enter__(self):
        import subprocess

        self.dir = tempfile.mkdtemp(prefix="testbed-dask-")          # mode 0700
        info = Path(self.dir) / "scheduler.json"
        env = dict(os.environ, **worker_environment())
        common = dict(cwd=self.dir, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            self.procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                 "--no-dashboard", "--scheduler-file", str(info)], **common))
            deadline = time.monotonic() + self.timeout
            while not info.is_file() or not info.read_text().strip():
                if time.monotonic() > deadline or self.procs[0].poll() is not None:
                    raise TestbedError(f"the Dask scheduler did not start within {self.timeout:g} s")
                time.sleep(0.05)
            time.sleep(0.05)
            self.address = json.loads(info.read_text())["address"]
            self.procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", self.address, "--nworkers", str(self.workers),
                 "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1", "--local-directory", self.dir],
                **common))
            from distributed import Client

            with Client(self.address, timeout=self.timeout) as client:
                client.wait_for_workers(self.workers, timeout=self.timeout)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self.address

    def __exit__(self, *exc):
        import shutil
        import signal
        import subprocess

        # workers first, then the scheduler; Ctrl-C (SIGINT) closes each in a fraction of a second
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        self.procs = []
        shutil.rmtree(self.dir, ignore_errors=True)
