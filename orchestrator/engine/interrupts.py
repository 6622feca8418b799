"""Ctrl-C and SIGTERM: one handler notes each signal; the program stops where it can stop cleanly.

Python runs a signal handler in the main thread, between two bytecodes of whatever runs
there: inside an FMU's Python code, a garbage-collector callback of Dask, a finally
clause. An exception raised there can be swallowed (a gc callback's is only printed) or
tear an FMI call in half. So the handler always *notes* the signal first (``noted``), and
raises ``Interrupted`` only outside ``held()``. Code that holds signals, or that may have
had the exception swallowed, asks ``check()`` at the points where it can stop: the master
after each macro step, a sweep between two results.

``install()`` (the command line) sets the handler for ``SIGNALS`` for the life of the
process; ``held()`` sets it for a block in a process that has not (the API in a notebook),
and restores what was there before.
"""

import contextlib
import os
import signal
import threading

from .errors import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM) + ((signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ())
"""Ctrl-C, SIGTERM (a batch system, ``kill``) and, where there is one, SIGHUP (the terminal closed)."""

noted = []
"""The signals received and not yet acted on, oldest first (read it, don't keep it)."""

_held = [0]                                         # depth of held() blocks
_settled = [False]                                  # settle(): the process is ending


_owner = [os.getpid()]                              # the process that installed the handler


def handler(signum, frame):
    if os.getpid() != _owner[0]:
        # a process forked from it (a Dask worker of a local cluster) that kept the handler: Ctrl-C
        # reaches the whole process group, and the process that owns the work stops it (it closes the
        # cluster); the worker takes no action of its own. Any other signal has its default action.
        if signum != signal.SIGINT:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
        return
    noted.append(signum)
    if not _held[0] and not _settled[0]:
        raise Interrupted(signum)


def _in_main_thread():
    return threading.current_thread() is threading.main_thread()


def install():
    """The handler for SIGINT and SIGTERM from now on (only the main thread can set it)."""
    if _in_main_thread():
        _owner[0] = os.getpid()
        _settled[0] = False
        for sig in SIGNALS:
            signal.signal(sig, handler)


@contextlib.contextmanager
def held():
    """A block in which a signal is only noted; yields ``noted`` (true once one has come).

    The handler is set for the block if it is not already the handler (and restored after).
    Outside the main thread no signal arrives; the block runs as it is.
    """
    previous = {}
    if _in_main_thread():
        if any(signal.getsignal(sig) is not handler for sig in SIGNALS):
            _owner[0] = os.getpid()
        for sig in SIGNALS:
            if signal.getsignal(sig) is not handler:
                previous[sig] = signal.signal(sig, handler)
    _held[0] += 1
    try:
        yield noted
    finally:
        _held[0] -= 1
        for sig, old in previous.items():
            signal.signal(sig, old)


def settle():
    """From now on a signal is only noted: the process is ending, its exit status decided (the
    command line, once it has said why it stops); a second Ctrl-C then changes nothing.
    ``install`` (the next command in this process) undoes it."""
    _settled[0] = True


def take():
    """The first signal noted (None if none), forgetting them all: it is being acted on now."""
    first = noted[0] if noted else None
    noted.clear()
    return first


def check(time=float("nan")):
    """Raise ``Interrupted`` for a signal noted and not acted on yet (its exception may have been
    swallowed where it landed)."""
    if noted:
        raise Interrupted(take(), time)
