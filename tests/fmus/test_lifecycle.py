"""Many instances and interrupted runs end without a crash (benchmarks/stress.py runs the full counts)."""

import subprocess
import sys

import pytest

from antenna_testbed.benchmarks import stress


@pytest.mark.slow
def test_hundreds_of_instantiate_free_cycles_end_cleanly_without_growing(fmus_dir):
    report = stress.cycles(fmus_dir, 200)
    assert report["returncode"] == 0, report.get("stderr")
    for name, r in report["fmus"].items():
        assert r["cycles"] == 200 and r["refused_nan"] == 200, name     # each NaN input an fmi2Error
        # resident memory after the first tenth and at the end: no leak of consequence per cycle
        assert r["rss_mb_end"] - r["rss_mb_after_tenth"] < 5.0, name


@pytest.mark.slow
def test_interrupted_runs_end_with_their_signals_exit_status(fmus_dir):
    """Signals at known points of the run (while it loads its FMUs, and in its stepping loop),
    not after delays that a busy machine stretches past the point meant."""
    runs = stress.interrupted_runs(fmus_dir, 4, seed=3, say=lambda *a: None,
                                   points=["lock", "samples", "lock", "samples"])
    assert [r["signal"] for r in runs] == ["SIGINT", "SIGINT", "SIGTERM", "SIGINT"]
    for r in runs:
        assert r["clean"], r
        assert r["said"].startswith(f"testbed: interrupted ({r['signal']}")


AFTER_FREE = r"""
import ctypes, sys, zipfile, tempfile, xml.etree.ElementTree as ET
from pathlib import Path
tmp = tempfile.mkdtemp()
zipfile.ZipFile(sys.argv[1]).extractall(tmp)
md = ET.parse(Path(tmp) / "modelDescription.xml").getroot()
lib = ctypes.CDLL(str(Path(tmp) / "binaries" / "linux64" / "RateLoop.so"))
lib.fmi2Instantiate.restype = ctypes.c_void_p
lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_void_p,
                                ctypes.c_int, ctypes.c_int]
lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
lib.fmi2Terminate.argtypes = [ctypes.c_void_p]
c = lib.fmi2Instantiate(b"a", 1, md.get("guid").encode(), (Path(tmp) / "resources").as_uri().encode(), None, 0, 0)
assert c
lib.fmi2FreeInstance(c)
print(lib.fmi2DoStep(c, 0.0, 0.005, 1), lib.fmi2Terminate(c))
lib.fmi2FreeInstance(c)          # a second free
print("survived")
"""


def test_calls_after_free_are_refused_and_a_second_free_does_nothing(fmus_dir):
    """FMI 2.0 leaves a call on a freed instance undefined; a host that makes one (a second
    fmi2FreeInstance in an error path is the common case) gets fmi2Error, not a crash. Best
    effort: the binary clears the instance's mark as it frees it."""
    proc = subprocess.run([sys.executable, "-I", "-c", AFTER_FREE, str(fmus_dir / "RateLoop.fmu")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["3", "3", "survived"]          # fmi2Error, fmi2Error
