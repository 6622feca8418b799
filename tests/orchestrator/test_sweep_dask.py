"""testbed sweep on Dask: the serial results, failures kept, a worker killed mid-sweep survived, a run
that kills its worker is a failed run, a lost task is never a run's result."""

import json
import os
import signal
from concurrent.futures import CancelledError

import dask
import pandas as pd
import pytest

from antenna_testbed.orchestrator.frontends.cli import main
from antenna_testbed.orchestrator.frontends.sweeps import LocalScheduler, Sweep, worker
from antenna_testbed.orchestrator.frontends.sweeps.cluster import ATTEMPTS, Batches

from test_sweep import JACOBI, STEPS, metrics, same

# 30 runs of 0.05-0.1 s: long enough to kill a worker in the middle
LONG = {"name": "long", "scenario": "large-step", "stop_time": 10.0,
        "random": {"samples": 30, "seed": 1, "parameters": {"PositionController.v_max": {"min": 0.8, "max": 1.4}}}}


def test_a_local_cluster_gives_the_serial_results_and_keeps_failures(fmus_dir, tmp_path, capsys):
    serial = Sweep(JACOBI, fmus=fmus_dir, out=tmp_path / "serial").run("serial")
    spec = tmp_path / "jacobi.toml"
    spec.write_text('name = "jacobi"\nscenario = "small-step"\nstop_time = 1.0\nmaster = "jacobi"\n'
                    '[grid]\n"RateLoop.k_rate" = [0.3, 1.2, 0.25, 0.3, 1.2, 0.25, 0.3, 0.25]\n')
    code = main(["--fmus", str(fmus_dir), "sweep", str(spec), "--workers", "2", "--out", str(tmp_path / "dask"),
                 "--quiet"])
    captured = capsys.readouterr()
    assert code == 1, captured.err                    # a run failed
    table = pd.read_csv(tmp_path / "dask" / "jacobi.csv")
    assert table.status.tolist() == ["ok", "failed", "ok"] * 2 + ["ok", "ok"]
    assert table.error[table.status == "failed"].str.startswith("DivergenceError: jacobi run diverged").all()
    assert table.error[table.status == "ok"].isna().all()   # no valid run reported as cancelled or lost
    assert table.worker.nunique() >= 1 and not table.worker.str.endswith(f":{os.getpid()}").any()
    for i, res in enumerate(serial):
        assert table.settling_time_s[i] == res["metrics"]["settling_time_s"] or res["status"] != "ok"
        assert table.peak_rate_deg_s[i] == pytest.approx(res["metrics"]["peak_rate_deg_s"], rel=1e-9, nan_ok=True)
    assert not (tmp_path / "dask" / "jacobi.journal.jsonl").exists()
    assert "8 runs in" in captured.out and "2 of 8 failed" in captured.out


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_is_survived(fmus_dir, tmp_path):
    serial = Sweep(LONG, fmus=fmus_dir, out=tmp_path / "serial").run("serial")
    sweep = Sweep(LONG, fmus=fmus_dir, out=tmp_path / "dask")
    killed = []

    def kill_a_worker(done, total, failed):
        if done >= 3 and not killed:           # the worker of the last run, busy with its next batch
            last = json.loads(sweep.journal.path.read_text().splitlines()[-1])
            killed.append(int(last["worker"].rsplit(":", 1)[1]))
            os.kill(killed[0], signal.SIGKILL)

    results = sweep.run("local", workers=2, progress=kill_a_worker)
    assert killed and killed[0] != os.getpid()
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)                  # it is gone
    assert [r["status"] for r in results] == ["ok"] * 30 and sweep.missing == []
    same(metrics(results), metrics(serial))
    assert not sweep.journal.path.exists()


def crash_on_run_2(package, plan, index, params, series=False):
    if index == 2:
        os._exit(3)                              # as an FMU that crashes its process would
    return worker._original_run_one(package, plan, index, params, series)


def test_a_run_that_kills_its_worker_is_a_failed_run(fmus_dir, tmp_path, monkeypatch):
    """The local cluster's workers are forked from this process: they run the patched run_one."""
    spec = {"name": "crash", "scenario": "small-step", "stop_time": 0.5,
            "grid": {"RateLoop.k_rate": [1.0, 1.05, 1.1, 1.15, 0.95, 0.9]}}
    monkeypatch.setattr(worker, "_original_run_one", worker.run_one, raising=False)
    monkeypatch.setattr(worker, "run_one", crash_on_run_2)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        sweep = Sweep(spec, fmus=fmus_dir, out=tmp_path)
        results = sweep.run("local", workers=2)
    assert [r["status"] for r in results] == ["ok", "ok", "failed", "ok", "ok", "ok"]
    assert results[2]["error"].startswith("KilledWorker: the worker processes running it died")
    assert sweep.missing == [] and not sweep.journal.path.exists()


class FakeFuture:
    def __init__(self, key, status, error, results):
        self.key, self.status, self.error, self.results = key, status, error, results

    def exception(self):
        if self.status == "cancelled":
            raise self.error
        return self.error

    def result(self):
        return self.results


class FakeClient:
    """Tasks that end as ``outcome(n, batch)`` says: (status, error); finished ones give ok results."""

    status = "running"

    def __init__(self, outcome):
        self.outcome, self.submitted, self.cancelled = outcome, [], []

    def submit(self, fn, package, plan, batch, series, key, pure):
        runs = [i for i, _ in batch]
        self.submitted.append((key, runs))
        status, error = self.outcome(len(self.submitted), runs)
        return FakeFuture(key, status, error, [{"index": i, "status": "ok"} for i in runs])

    def nthreads(self):
        return {"w1": 1, "w2": 1}

    def cancel(self, futures):
        self.cancelled.extend(futures)


class Done(list):
    """distributed.as_completed over futures that are done when submitted."""

    def add(self, future):
        self.append(future)

    def __iter__(self):
        while self:
            yield self.pop(0)

    def next_batch(self, block=True):
        ready = list(self)
        return ready


def drive(outcome, todo, monkeypatch):
    import distributed

    monkeypatch.setattr(distributed, "as_completed", Done)
    records, client = [], FakeClient(outcome)
    batches = Batches(client, "pkg", {}, lambda i: {}, False, records.append)
    batches.run(todo)
    return records, batches, client


def test_a_cancelled_task_is_submitted_again_and_never_a_result(monkeypatch):
    lost = CancelledError("testbed-sweep-x cancelled for reason: lost dependencies.")
    records, batches, client = drive(lambda n, runs: ("cancelled", lost), [0, 1, 2], monkeypatch)
    assert records == []                                  # no run reported as cancelled
    assert sorted(batches.lost) == [0, 1, 2] and "did not come back in 3 attempts" in batches.reason
    assert "lost dependencies" in batches.reason
    assert len(client.submitted) == 3 * ATTEMPTS
    assert len({key for key, _ in client.submitted}) == len(client.submitted)     # a new key each time


def test_a_task_cancelled_once_gives_its_runs_the_second_time(monkeypatch):
    outcome = lambda n, runs: ("cancelled", CancelledError("lost")) if n == 1 else ("finished", None)
    records, batches, client = drive(outcome, [0, 1, 2, 3], monkeypatch)
    assert sorted(r["index"] for r in records) == [0, 1, 2, 3] and batches.lost == []
    assert client.submitted[0][1] == client.submitted[-1][1]          # the cancelled batch, again


def test_a_batch_whose_workers_died_is_split_into_single_runs(monkeypatch):
    from distributed.scheduler import KilledWorker

    class State:
        allowed_failures = 3

    def outcome(n, runs):
        if 2 in runs:
            return "error", KilledWorker("k", State(), 3)
        return "finished", None

    records, batches, client = drive(outcome, list(range(10)), monkeypatch)
    assert sorted(r["index"] for r in records) == list(range(10)) and batches.lost == []
    failed = [r for r in records if r["status"] != "ok"]
    assert [r["index"] for r in failed] == [2] and failed[0]["error"].startswith("KilledWorker: ")
    assert [runs for _, runs in client.submitted].count([2]) == 2        # alone, twice


@pytest.mark.slow
def test_an_external_scheduler_gives_the_serial_results(fmus_dir, tmp_path):
    import psutil

    serial = Sweep(STEPS, fmus=fmus_dir, out=tmp_path / "serial").run("serial")
    with LocalScheduler(workers=2) as address:
        assert address.startswith("tcp://127.0.0.1:")
        remote = Sweep(STEPS, fmus=fmus_dir, out=tmp_path / "remote").run("scheduler", scheduler=address)
        failing = Sweep(JACOBI, fmus=fmus_dir, out=tmp_path / "remote").run("scheduler", scheduler=address)
        workers = {p.pid for p in psutil.Process().children(recursive=True)}
    same(metrics(remote), metrics(serial))
    ran_on = {int(r["worker"].rsplit(":", 1)[1]) for r in remote + failing}
    assert ran_on <= workers and os.getpid() not in ran_on     # on the scheduler's worker processes
    assert [r["status"] for r in failing] == ["ok", "failed", "ok"]


@pytest.mark.slow
@pytest.mark.parametrize("after", [1, 4])
def test_sigterm_stops_a_series_sweep_with_its_journal_consistent(fmus_dir, tmp_path, after):
    """SIGTERM once ``after`` results are in the journal (a known point, not a delay): the sweep
    ends with 143, every journal line is a whole result with its series file, and --resume
    finishes it. The signal is only noted while Dask runs and acted on between two results, so
    it cannot be swallowed by a callback it lands in (a gc callback of Dask's)."""
    import subprocess
    import sys
    import time

    spec = tmp_path / "long.toml"
    spec.write_text('name = "long"\nscenario = "large-step"\nstop_time = 10.0\n[random]\nsamples = 30\nseed = 1\n'
                    '[random.parameters."PositionController.v_max"]\nmin = 0.8\nmax = 1.4\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(fmus_dir), "sweep", str(spec),
           "--workers", "2", "--series", "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    journal = out / "long.journal.jsonl"
    t0 = time.monotonic()
    while not (journal.exists() and len(journal.read_text().splitlines()) > after):      # a header, then results
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < 180, "no result came"
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("testbed: sweep interrupted (SIGTERM)")
    lines = journal.read_text().splitlines()
    records = [json.loads(line) for line in lines]             # every line whole (a header, then results)
    indices = [r["index"] for r in records if "index" in r]
    assert after <= len(indices) < 30
    assert all((out / "long" / f"run-{i:04d}.csv").is_file() for i in indices)
    resumed = subprocess.run(cmd[:-1] + ["--resume", "--quiet"], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert len(pd.read_csv(out / "long.csv")) == 30 and not journal.exists()


@pytest.mark.slow
def test_ctrl_c_to_the_process_group_stops_a_sweep_in_one_line(fmus_dir, tmp_path):
    """A terminal's Ctrl-C reaches the workers of the local cluster too (one process group): they
    leave it to the sweep, which stops, keeps its journal and says so in one line; before, the
    workers' runs stopped with the signal and printed 190 lines of tracebacks."""
    import subprocess
    import sys
    import time

    spec = tmp_path / "long.toml"
    spec.write_text('name = "long"\nscenario = "large-step"\nstop_time = 10.0\n[random]\nsamples = 30\nseed = 1\n'
                    '[random.parameters."PositionController.v_max"]\nmin = 0.8\nmax = 1.4\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(fmus_dir), "sweep",
                             str(spec), "--workers", "2", "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    journal = out / "long.journal.jsonl"
    t0 = time.monotonic()
    while not (journal.exists() and len(journal.read_text().splitlines()) > 2):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < 180, "no result came"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == [err.strip().splitlines()[-1]] and "sweep interrupted (SIGINT)" in err
