"""A run whose FMU call never returns still ends: at a second Ctrl-C or SIGTERM, a few seconds
after the first, or at the run's call time limit; it keeps every sample up to the stuck step,
marked partial, and the process ends with the signal's status (130, 143) or 2.

The edited RateLoop blocks in its 21st step (t = 0.1 s) after writing a mark file, so each
signal is sent at a known point of the run (the FMU is inside fmi2DoStep), not after a delay.
"""

import json
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from antenna_testbed.orchestrator.frontends import api
from antenna_testbed.orchestrator.engine.errors import CallTimeout, MasterError, SystemFileError
from antenna_testbed.orchestrator.engine.master import Master
from tests.packages import tamper

BLOCKS = {
    "sleep": "import time; time.sleep(10**6)",                    # blocked in C, the GIL released
    "spin": "while True: pass",                                  # Python that never ends, holding the GIL
    "pause": "import ctypes; ctypes.CDLL(None).pause()",         # blocked in C until a signal
}


def stuck_package(ssp, folder, how, mark):
    """A copy of the package whose RateLoop writes ``mark`` and then blocks (``BLOCKS[how]``) in
    its step from t = 0.1 s."""
    folder.mkdir(parents=True, exist_ok=True)
    block = BLOCKS[how]
    if how == "pause":          # pause() returns at any signal: block again until the end of time
        block = "import ctypes\n            while True: ctypes.CDLL(None).pause()"
    return tamper(ssp, folder / "testbed.ssp", "RateLoop", "cores/rate_loop.py",
                  lambda t: t.replace('        """Nothing to remember: a proportional controller."""',
                                      '        self.n = getattr(self, "n", 0) + 1\n'
                                      '        if self.n > 20:\n'
                                      f'            open({str(mark)!r}, "w").close()\n'
                                      f'            {block}'))


def start(package, out, *extra):
    return subprocess.Popen([sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(package.parent),
                             "run", "small-step", "--out", str(out), "--quiet", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(mark, proc, timeout=120):
    t0 = time.monotonic()
    while not mark.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the FMU never reached its blocking step"
        time.sleep(0.02)


def check_kept(out, kind, signame=None):
    df = pd.read_csv(out / "small-step.csv")
    meta = json.loads((out / "small-step.json").read_text())
    partial = meta["settings"]["partial"]
    assert partial["kind"] == kind and partial["signal"] == signame
    assert meta["samples"] == len(df) == 21                       # t = 0 .. 0.1 s, every one of them
    assert df.time.iloc[-1] == pytest.approx(partial["time_s"]) == pytest.approx(0.1)
    assert not list(out.glob(".*.part"))
    return partial


@pytest.mark.slow
@pytest.mark.parametrize("how, sig, status", [("sleep", signal.SIGTERM, 143), ("spin", signal.SIGINT, 130),
                                              ("pause", signal.SIGTERM, 143)])
def test_a_second_signal_ends_a_run_whose_fmu_never_returns(ssp, tmp_path, how, sig, status):
    mark = tmp_path / "blocked"
    package = stuck_package(ssp, tmp_path / "fmus", how, mark)
    proc = start(package, tmp_path / "out")
    wait_for(mark, proc)
    proc.send_signal(sig)
    time.sleep(0.2)                        # not a wait for anything: the first must not end the run by itself
    assert proc.poll() is None
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    said = [line for line in err.splitlines() if "warning" not in line]
    assert len(said) == 1, err
    assert said[0].startswith(f"testbed: interrupted ({sig.name} at t = 0.1 s; a second signal came")
    assert "without waiting for RateLoop's fmi2DoStep" in said[0] and "kept the 21 samples" in said[0]
    check_kept(tmp_path / "out", "Interrupted", sig.name)


@pytest.mark.slow
def test_one_signal_ends_a_stuck_run_a_few_seconds_later(ssp, tmp_path):
    mark = tmp_path / "blocked"
    package = stuck_package(ssp, tmp_path / "fmus", "sleep", mark)
    proc = start(package, tmp_path / "out")
    wait_for(mark, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "the step in progress had not ended 5 s after it" in err and "RateLoop's fmi2DoStep" in err
    check_kept(tmp_path / "out", "Interrupted", "SIGINT")


@pytest.mark.slow
def test_a_call_past_the_call_timeout_ends_the_run_naming_the_fmu_and_the_call(ssp, tmp_path):
    mark = tmp_path / "blocked"
    package = stuck_package(ssp, tmp_path / "fmus", "pause", mark)
    proc = start(package, tmp_path / "out", "--call-timeout", "1.5")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    assert ("RateLoop: fmi2DoStep at t = 0.1 s had not returned after 1.5 s (the call time limit)" in err
            and "kept the 21 samples" in err)
    partial = check_kept(tmp_path / "out", "CallTimeout")
    assert partial["component"] == "RateLoop"


def test_the_api_raises_call_timeout_with_the_samples_before_the_stuck_step(ssp, tmp_path):
    """In this process: the stuck thread is left to its call; the run's record is complete."""
    package = stuck_package(ssp, tmp_path / "fmus", "sleep", tmp_path / "blocked")
    with pytest.raises(CallTimeout) as caught:
        api.run("small-step", system=package, call_timeout=0.5)
    err = caught.value
    assert err.abandoned and err.component == "RateLoop" and err.time == pytest.approx(0.1)
    assert len(err.result.time) == 21 and err.result.settings["partial"]["kind"] == "CallTimeout"
    # the same process runs the next run as usual
    assert api.run("small-step", stop_time=0.1, system=ssp).time.size == 21


def test_a_run_within_its_call_timeout_is_not_touched(ssp):
    plain = api.run("small-step", stop_time=1.0, system=ssp)
    limited = api.run("small-step", stop_time=1.0, system=ssp, call_timeout=30)
    assert (plain.to_dataframe().to_numpy() == limited.to_dataframe().to_numpy()).all()


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "5", True, 1e-9, 0.05])
def test_a_call_timeout_must_be_a_positive_number_of_seconds(ssp, bad):
    """A limit shorter than the watcher's look (every 50 ms) could never be kept: refused too."""
    with pytest.raises(MasterError, match=r"call time limit .* s is not allowed; allowed: a positive number of "
                                          r"seconds, at least 0.1"):
        Master(ssp, call_timeout=bad)


@pytest.mark.slow
def test_sighup_a_closed_terminal_stops_a_run_as_sigterm_does(ssp, tmp_path):
    """SIGHUP (the terminal closed) at a known point of the run: the samples so far are kept,
    marked partial, and the process ends with 129; before, it died by the signal and left only a
    temporary file."""
    package = stuck_package(ssp, tmp_path / "fmus", "sleep", tmp_path / "blocked")
    proc = start(package, tmp_path / "out")
    wait_for(tmp_path / "blocked", proc)
    proc.send_signal(signal.SIGHUP)
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 129, err
    check_kept(tmp_path / "out", "Interrupted", "SIGHUP")


def test_a_package_whose_fmu_member_is_corrupt_is_refused_naming_it(ssp, tmp_path):
    """Compressed data that does not inflate (zlib.error) is a bad package, not an internal error."""
    import zipfile

    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(bad, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            dst.writestr(item.filename, src.read(item), zipfile.ZIP_DEFLATED)
    data = bytearray(bad.read_bytes())
    with zipfile.ZipFile(bad) as z:
        info = z.getinfo("resources/RateLoop.fmu")
    start_of_data = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for i in range(start_of_data + 100, start_of_data + 400):
        data[i] ^= 0x5A
    bad.write_bytes(bytes(data))
    with pytest.raises(SystemFileError, match=r"bad.ssp is not a valid SSP package \((error|BadZipFile)"):
        Master(bad)
