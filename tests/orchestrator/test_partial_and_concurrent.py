"""Runs that stop early keep what they made; two runs never mix their results."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from antenna_testbed.orchestrator.frontends import cli
from tests.packages import tamper


def start_run(fmus_dir, out, *extra):
    return subprocess.Popen([sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(fmus_dir), "run", "large-step",
                             "--out", str(out), "--quiet", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_lock(out, proc, timeout=60):
    """Until the run holds the results folder's lock (it names itself in the lock file)."""
    lock = Path(out) / ".testbed.lock"
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if lock.is_file() and lock.read_text().startswith("process"):
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    pytest.fail("the run never took the results folder's lock")


def wait_for_samples(out, proc, timeout=120):
    """Until the run has streamed its first chunk of samples into its temporary file: a known point
    of the run (its stepping loop), whatever the machine's load."""
    t0 = time.monotonic()
    while not any(p.stat().st_size > 0 for p in Path(out).glob(".*.part")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the run never wrote a sample"
        time.sleep(0.02)


def check_partial(out, name, kind):
    df = pd.read_csv(out / f"{name}.csv")
    meta = json.loads((out / f"{name}.json").read_text())
    partial = meta["settings"]["partial"]
    assert partial["kind"] == kind
    assert meta["samples"] == len(df) > 10
    assert df.time.iloc[-1] == pytest.approx(partial["time_s"], abs=1e-12)
    assert (df.time.diff().dropna() > 0).all()                       # one run's rows, in order
    return df, partial


@pytest.mark.slow
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_run_keeps_every_sample_up_to_the_stop(fmus_dir, tmp_path, sig, status):
    proc = start_run(fmus_dir, tmp_path, "--stop-time", "2000")
    wait_for_lock(tmp_path, proc)
    wait_for_samples(tmp_path, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    assert len(err.strip().splitlines()) == 1 and "kept the" in err and "marked partial" in err
    df, partial = check_partial(tmp_path, "large-step", "Interrupted")
    assert partial["signal"] == sig.name
    assert not list(tmp_path.glob(".*.part"))


def test_a_step_an_fmu_refuses_keeps_the_samples_before_it(fmus_dir, ssp, tmp_path, capsys):
    """An FMU that fails in its step at 0.1 s (edited inside the package): the run says which FMU and
    why in one line, and keeps the samples up to 0.1 s, marked partial."""
    (tmp_path / "fmus").mkdir()
    tamper(ssp, tmp_path / "fmus" / "testbed.ssp", "RateLoop", "cores/rate_loop.py",
           lambda t: t.replace('        """Nothing to remember: a proportional controller."""',
                               '        self.n = getattr(self, "n", 0) + 1\n'
                               '        if self.n > 20:\n            raise OverflowError("gave up at sample 21")'))
    code = cli.main(["--fmus", str(tmp_path / "fmus"), "run", "small-step", "--out", str(tmp_path / "r"), "--quiet"])
    err = [line for line in capsys.readouterr().err.splitlines() if "warning" not in line]
    assert code == 2 and len(err) == 1
    assert "RateLoop refused the step at t = 0.1 s" in err[0] and "OverflowError: gave up at sample 21" in err[0]
    df, partial = check_partial(tmp_path / "r", "small-step", "FmuRefused")
    assert partial["component"] == "RateLoop" and partial["time_s"] == pytest.approx(0.1)
    assert len(df) == 21


@pytest.mark.slow
def test_a_second_run_into_the_same_folder_is_refused_while_the_first_writes(fmus_dir, tmp_path):
    first = start_run(fmus_dir, tmp_path, "--stop-time", "60")
    wait_for_lock(tmp_path, first)
    second = subprocess.run([sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(fmus_dir), "run", "small-step",
                             "--set", "RateLoop.k_rate=1.0", "--out", str(tmp_path), "--quiet"],
                            capture_output=True, text=True, timeout=120)
    assert second.returncode == 2
    assert f"results folder {tmp_path.resolve()} is in use by process {first.pid}" in second.stderr
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    df = pd.read_csv(tmp_path / "large-step.csv")
    assert len(df) == 12001 and (df.time.diff().dropna() > 0).all()
    assert not (tmp_path / "small-step.csv").exists()
    # and once the first is done, the folder is free again
    again = cli.main(["--fmus", str(fmus_dir), "run", "small-step", "--stop-time", "0.1", "--out", str(tmp_path),
                      "--quiet"])
    assert again == 0


@pytest.mark.slow
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_second_signal_while_a_run_stops_keeps_the_exit_status(fmus_dir, tmp_path, sig, status):
    """The second signal may land anywhere while the run stops: in the partial result's commit, in
    the message, in the interpreter's exit (where Python had put back the default action, and the
    process died by the signal). The status is the first signal's whenever it lands."""
    proc = start_run(fmus_dir, tmp_path, "--stop-time", "2000")
    wait_for_lock(tmp_path, proc)
    wait_for_samples(tmp_path, proc)
    proc.send_signal(sig)
    for _ in range(20):                       # again and again while it stops, until it has gone
        time.sleep(0.02)
        if proc.poll() is not None:
            break
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    check_partial(tmp_path, "large-step", "Interrupted")
