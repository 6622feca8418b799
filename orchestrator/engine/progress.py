"""Progress of a long job on stderr, with an estimate of the time left.

On a terminal one line is rewritten in place; otherwise (a log, a pipe) a line is
written per tenth of the job, and at least every ``LOG_INTERVAL`` seconds while the job
moves, so that a log shows what is finished without filling up.
"""

import sys
import time

LOG_INTERVAL = 30.0
"""Seconds: on a log, a line at least this often while the count moves (a tenth of a long sweep
can take hours)."""


def _duration(seconds):
    seconds = max(0, int(round(seconds)))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds // 60 % 60:02d} min"


class Progress:
    """``progress(done, total)``: what is done of what, how long it has taken, how long is left.

    ``unit`` names what is counted ("s" of simulated time, "runs", ...); ``scale``
    converts the counts for display (e.g. the step size, for steps counted as seconds).
    """

    def __init__(self, label, unit="", scale=1.0, stream=None, clock=time.monotonic):
        self.label, self.unit, self.scale = label, unit, scale
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.clock = clock
        self.start = clock()
        self.shown = -1          # the last tenth written (not on a terminal)
        self.written = (None, None)   # (count, time) of the last line written (not on a terminal)
        self.live = False

    def __call__(self, done, total):
        fraction = done / total if total else 1.0
        tenth = int(fraction * 10)
        now = self.clock()
        if not self.tty and tenth == self.shown:
            count, at = self.written
            if done == count or now - at < LOG_INTERVAL:
                return
        elapsed = now - self.start
        left = elapsed * (1 - fraction) / fraction if fraction > 0 else float("nan")
        of = f"{done * self.scale:g} of {total * self.scale:g}{(' ' + self.unit) if self.unit else ''}"
        eta = f", {_duration(left)} left" if 0 < fraction < 1 else (f", took {_duration(elapsed)}" if fraction >= 1 else "")
        text = f"{self.label}: {100 * fraction:3.0f} % ({of}){eta}"
        if self.tty:
            self.stream.write("\r" + text.ljust(78))
            self.live = fraction < 1
            if not self.live:
                self.stream.write("\n")
        else:
            self.stream.write(text + "\n")
            self.shown = tenth
            self.written = (done, now)
        self.stream.flush()

    def close(self):
        """End a live line (after an interruption, say)."""
        if self.tty and self.live:
            self.stream.write("\n")
            self.stream.flush()
            self.live = False
