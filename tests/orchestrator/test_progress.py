"""Progress on a log (stderr not a terminal): a line per tenth of the job, and a line at least every
LOG_INTERVAL seconds while the count moves, so that a long sweep's log says what is finished."""

import io

from antenna_testbed.orchestrator.engine.progress import LOG_INTERVAL, Progress


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_a_log_shows_finished_runs_between_tenths():
    log, clock = io.StringIO(), Clock()
    progress = Progress("sweep", "runs", stream=log, clock=clock)
    progress(1, 10000)
    for done in range(2, 929):               # 928 runs over 60 s: no tenth reached
        clock.now = done * 60.0 / 928
        progress(done, 10000)
    lines = log.getvalue().splitlines()
    assert lines[0].startswith("sweep:   0 % (1 of 10000 runs)")
    assert len(lines) == 1 + int(60 // LOG_INTERVAL)          # one line every 30 s, not one per run
    last = int(lines[-1].split("(")[1].split(" of")[0])
    assert last >= 900                                          # what is finished, not the first run


def test_a_log_writes_nothing_while_the_count_stands():
    log, clock = io.StringIO(), Clock()
    progress = Progress("sweep", "runs", stream=log, clock=clock)
    progress(5, 100)
    for k in range(10):
        clock.now += LOG_INTERVAL
        progress(5, 100)
    assert len(log.getvalue().splitlines()) == 1


def test_each_tenth_is_one_line():
    log, clock = io.StringIO(), Clock()
    progress = Progress("run", "s", stream=log, clock=clock)
    for done in range(0, 101):
        clock.now = done * 0.01
        progress(done, 100)
    assert len(log.getvalue().splitlines()) == 11
