"""What the tests of the machines the FMUs travel to share: the folder where the Debian root and
the Wine prefix they make are kept between runs, and a lock that lets one process make each."""

import contextlib
import fcntl
from pathlib import Path

CACHE = Path("/var/tmp/antenna-testbed-fmi")
"""The Debian 11 root (tests/fmus/test_travel_linux.py) and the Wine prefix
(tests/fmus/test_travel_windows.py), made once and reused by later runs."""


@contextlib.contextmanager
def locked(path):
    """An exclusive fcntl.flock on the file ``path`` (made if needed) while the block runs: one maker
    at a time, among pytest-xdist workers and among test runs."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
