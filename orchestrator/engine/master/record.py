"""The run's record: the communication points, a chunk at a time, and the Result they make."""

import math
import threading
from dataclasses import dataclass, field

import numpy as np

from ..errors import MasterError

CHUNK = 4096
"""Communication points recorded (and input samples computed) at a time."""


def _steps(stop_time, h):
    """The number of steps of ``h`` to ``stop_time``; MasterError unless it is a positive whole number."""
    if isinstance(stop_time, bool) or not isinstance(stop_time, (int, float)) or not math.isfinite(stop_time):
        raise MasterError(f"stop time {stop_time!r} s is not a finite number of seconds")
    n = round(stop_time / h)
    if n < 1 or abs(n * h - stop_time) > 1e-9 * max(1.0, stop_time):
        raise MasterError(f"stop time {stop_time!r} s must be a positive whole multiple of the {h:g} s step")
    if n > 10**12:
        raise MasterError(f"stop time {stop_time!r} s is {n:.3g} steps of {h:g} s; allowed: at most 1e12 steps")
    return int(n)


class _Abandoned(Exception):
    """The run was ended by its watcher: what the FMI thread does from now on is dropped."""


class _Record:
    """The run's record, a chunk at a time: to a sink as it fills, or kept for the Result."""

    def __init__(self, master, n, h, chunk, drives, sink):
        self.master, self.n, self.h, self.chunk, self.drives, self.sink = master, n, h, chunk, drives, sink
        self.block = np.empty((chunk, len(master.columns)))
        self.filled = 0          # rows of the block in use
        self.start = 0           # global index of the block's first row
        self.kept = []           # without a sink: (time, data, driven) of each full block
        self.inputs = {d["key"]: np.empty(chunk) for d in drives}
        # the FMI thread flushes under the lock; a watcher that ends the run closes the record
        # under it (a row counts once it is in the block: ``filled`` grows after the copy)
        self.lock = threading.Lock()
        self.closed = False

    @property
    def count(self):
        """Complete rows so far (once closed, the rows the record kept)."""
        return self.start if self.closed else self.start + self.filled

    def fill_inputs(self, k):
        """The driven inputs' samples k, k + 1, ... for the chunk that starts at point k."""
        m = min(self.chunk, self.n + 1 - k)
        t = (k + np.arange(m)) * self.h
        for d in self.drives:
            v = d["values"][k:k + m] if d["signal"] is None else np.asarray(d["signal"](t), dtype=float)
            if v.shape != (m,) or not np.all(np.isfinite(v)):
                bad = "not finite" if v.shape == (m,) else f"{v.size} values for {m} points"
                raise MasterError(f"input {d['key']}: {bad} between t = {t[0]:g} and {t[-1]:g} s")
            d["buffer"][:m] = v.tolist()
            self.inputs[d["key"]][:m] = v

    def add(self, row):
        if self.filled == self.chunk:
            self.flush()
        self.block[self.filled] = row
        self.filled += 1

    def flush(self):
        with self.lock:
            self._flush()

    def _flush(self):
        if self.closed:
            raise _Abandoned()
        if not self.filled:
            return
        m = self.filled
        time = (self.start + np.arange(m)) * self.h
        data = self.block[:m]
        driven = {key: v[:m] for key, v in self.inputs.items()}
        if self.sink is not None:
            try:
                self.sink.write(time, data, driven)
            except BaseException:
                # the sink could not take this block (a full disk): it is not given again, and the
                # run does not claim to have kept what the sink dropped
                self.sink_failed = True
                self.filled = 0
                raise
        else:
            self.kept.append((time, data.copy(), {k: v.copy() for k, v in driven.items()}))
        self.filled = 0
        self.start += m

    sink_failed = False

    def close(self, settings, unless_closed=False):
        """Flush what is left; the Result (with the samples, unless they went to the sink). A
        watcher that ends the run closes it so, while the FMI thread may still be in a call:
        whatever that thread records from then on is dropped. ``settings``: a dict, or a
        function of the number of rows kept that returns it. ``unless_closed``: None instead of
        ``_Abandoned`` when the record is closed already (a watcher that comes second)."""
        with self.lock:
            if unless_closed and self.closed:
                return None                   # closed by the FMI thread: its run ended by itself
            if not self.sink_failed:
                self._flush()
            self.closed = True
            return self._result(settings(self.count) if callable(settings) else settings)

    def _result(self, settings):
        cols = len(self.master.columns)
        if self.kept:
            time = np.concatenate([t for t, _, _ in self.kept])
            data = np.concatenate([d for _, d, _ in self.kept])
            driven = {key: np.concatenate([dr[key] for _, _, dr in self.kept]) for key in self.inputs}
        else:
            time, data, driven = np.empty(0), np.empty((0, cols)), {key: np.empty(0) for key in self.inputs}
        settings = dict(settings, samples=self.count)
        return Result(time, data, list(self.master.columns), dict(self.master.meta), settings, driven)


@dataclass
class Result:
    """Recorded communication points: ``time`` (s) and one SI column per ``Component.variable``."""

    time: np.ndarray
    data: np.ndarray
    columns: list            # names "Component.variable"
    meta: dict               # name -> dict(unit, display_unit, factor, description)
    settings: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)   # driven input -> its SI values at the points

    def __getitem__(self, name):
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no recorded variable {name!r}; recorded: {', '.join(self.columns)}") from None
