"""A sweep on the client: its files checked, its runs serially or batched on Dask, the journal kept.

    sweep = Sweep(spec, fmus="fmus", out="results")
    results = sweep.run("local", workers=2)        # or "serial", or "scheduler" with scheduler=ADDRESS

``run`` returns one result per run that has one (by index); ``sweep.ran`` counts the
runs of this call, ``sweep.from_journal`` those a resumed sweep found done, and
``sweep.missing`` the runs still without a result (their tasks were lost; the journal
is kept for ``--resume``). A run that failed has a result: its error.
"""

import contextlib
import signal
import time
import uuid
from pathlib import Path

from antenna_testbed.orchestrator.engine import export, interrupts
from antenna_testbed.orchestrator.engine.errors import ExportError, UsageError
from antenna_testbed.orchestrator.frontends.sweeps import cluster, files, worker
from antenna_testbed.orchestrator.frontends.sweeps.cluster import Batches
from antenna_testbed.orchestrator.frontends.sweeps.journal import Journal
from antenna_testbed.orchestrator.frontends.sweeps.spec import build, spec_hash, to_si

EXECUTORS = ("serial", "local", "scheduler")


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a sweep: the runs done are in the journal and the table."""

    def __init__(self, done, total, journal, signum=signal.SIGINT):
        self.signal = signal.Signals(signum)
        super().__init__(f"sweep interrupted ({self.signal.name}): {done} of {total} runs done and kept in "
                         f"{journal}; run the same command with --resume to finish it")


class Sweep:
    """A checked sweep and its files: ``<out>/<name>.csv``, ``.json``, ``.parquet``, ``.journal.jsonl``."""

    def __init__(self, spec, fmus="fmus", out="results", parquet=False, series=False, where="sweep spec"):
        self.spec = spec
        self.plan, self.runs, self.fixed = build(spec, where)
        self.hash = spec_hash(self.plan, self.runs, self.fixed)
        self.name = spec.get("name") or f"sweep-{self.plan['scenario']}"
        self.ssp = Path(fmus) / "testbed.ssp"
        if not self.ssp.is_file():
            raise UsageError(f"--fmus {fmus}: {self.ssp} not found; run 'testbed build' first")
        self.out = Path(out)
        self.parquet, self.series = parquet, series
        self.start_method = None     # of the local cluster's worker processes (None: fork on Linux)
        self.connect_timeout = 10.0  # s, to reach an existing scheduler
        self.journal = Journal(self.out / f"{self.name}.journal.jsonl", self.hash, len(self.runs), self.name)
        self.ran = self.from_journal = 0
        self.missing, self.reason, self.elapsed = [], "", 0.0

    def files(self):
        names = [f"{self.name}.csv", f"{self.name}.json", self.journal.path.name]
        if self.parquet:
            names.append(f"{self.name}.parquet")
        if self.series:
            names.append(self.name)
        return names

    def columns(self):
        return list(self.runs[0]) if self.runs else []

    def params_of(self, i):
        """The SI values of run ``i``: the scenario's, the fixed values over them, the run's own over those."""
        params = {c: dict(v) for c, v in self.plan.get("params", {}).items()}
        for layer in (self.fixed, to_si(self.runs[i])):
            for comp, values in layer.items():
                params.setdefault(comp, {}).update(values)
        return params

    def prepare(self, force=False, resume=False):
        """Check the files; returns {index: result} of the runs already done (with resume)."""
        if resume:
            export.check_writable(self.out, [], True)
            return self.journal.read()
        if self.journal.exists() and not force:
            raise ExportError(f"{self.journal.path} holds an unfinished sweep; allowed: --resume to finish it, "
                              "or --force to start over")
        export.check_writable(self.out, self.files(), force)
        return {}

    # -------------------------------------------------------------- running
    def run(self, executor="local", workers=None, scheduler=None, force=False, resume=False, progress=None):
        """Run what is not done yet; returns the results (one per run that has one, by index).

        ``executor``: "serial" (no Dask), "local" (a LocalCluster of ``workers`` processes)
        or "scheduler" (the Dask scheduler at ``scheduler``). ``progress(done, total, failed)``
        is called after each run with the counts of this call.
        """
        if executor not in EXECUTORS:
            raise UsageError(f"executor {executor!r} is not allowed; allowed: {', '.join(EXECUTORS)}")
        done = self.prepare(force=force, resume=resume)
        todo = [i for i in range(len(self.runs)) if i not in done]
        # Ctrl-C and SIGTERM are only noted while Dask runs (an exception raised in its callbacks
        # can be swallowed, or logged as a traceback), and acted on between two results
        with interrupts.held():
            with self._executor(executor, todo, workers, scheduler) as execute:
                interrupts.check()                                  # one that came while it started
                with export.FolderLock(self.out):
                    done = self.prepare(force=force, resume=resume)     # again, under the folder's lock
                    todo = [i for i in range(len(self.runs)) if i not in done]
                    return self._run(execute, done, todo, resume, progress)

    def _run(self, execute, done, todo, resume, progress):
        results, ran, signum = dict(done), [], None
        self.from_journal, self.ran, self.missing, self.reason = len(done), 0, [], ""
        t0 = time.perf_counter()

        def record(res):
            series = res.pop("series", None)
            res.pop("traceback", None)
            if series is not None:
                files.write_series(self, res["index"], series)
            results[res["index"]] = res
            journal.append(res)
            ran.append(res["status"] != "ok")
            self.ran = len(ran)
            if progress:
                progress(len(ran), len(todo), sum(ran))

        with self.journal.open(fresh=not resume) as journal:
            try:
                self.reason = execute(todo, record)
                interrupts.check()                   # one that came with the last result
            except KeyboardInterrupt as err:
                interrupts.take()
                signum = getattr(err, "signal", signal.SIGINT)
        self.elapsed = time.perf_counter() - t0
        self.missing = [i for i in range(len(self.runs)) if i not in results]
        ordered = [results[i] for i in sorted(results)]
        complete = not self.missing
        files.write_table(self, ordered, complete=complete)
        if complete:
            self.journal.remove()
        if signum is not None:
            raise SweepInterrupted(len(results), len(self.runs), self.journal.path, signum)
        return ordered

    @contextlib.contextmanager
    def _executor(self, executor, todo, workers, scheduler):
        """``execute(todo, record) -> why runs were left undone ("" if none)`` on the executor, set up
        before any file is touched (an unreachable scheduler changes nothing)."""
        data = self.ssp.read_bytes()
        sha = worker.digest(data)
        name = f"testbed-sweep-{sha[:16]}-{uuid.uuid4().hex[:8]}"
        if not todo:
            yield lambda todo, record: ""
        elif executor == "serial":
            worker.install(name, sha, data)
            try:
                yield lambda todo, record: self._serial(name, todo, record)
            finally:
                worker.close_masters()
                worker.uninstall(name)
        else:
            if executor == "local":
                context = cluster.local_cluster(workers or _cpu_count(), self.start_method)
            else:
                context = contextlib.closing(cluster.connect(scheduler, self.connect_timeout))
            with context as client:
                client.register_plugin(cluster.sweep_package(name, sha, data), name=name)
                try:
                    yield lambda todo, record: self._dask(client, name, todo, record)
                finally:
                    with contextlib.suppress(Exception):
                        client.unregister_worker_plugin(name)

    def _serial(self, name, todo, record):
        for i in todo:
            interrupts.check()
            record(worker.run_one(name, self.plan, i, self.params_of(i), self.series))
        return ""

    def _dask(self, client, name, todo, record):
        batches = Batches(client, name, self.plan, self.params_of, self.series, record)
        batches.run(todo)
        return batches.reason


def _cpu_count():
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
