"""Frequency responses measured by co-simulation: one sine run per frequency on a loaded master."""

import numpy as np

from antenna_testbed.components.cores.parameters import SAMPLE_TIME
from antenna_testbed.orchestrator.studies import analysis, scenarios

H = SAMPLE_TIME
RATE_DISCARD, POSITION_DISCARD = 0.5, 5.0   # s of transient before a sine's gain is fitted (testbed reproduce)


def duration(f, discard, periods, minimum):
    """Run length (s, whole steps): the discarded transient, then ``periods`` periods or ``minimum`` s."""
    keep = max(minimum, periods / f)
    return round((discard + keep) / H) * H


def sine_response(master, loop, freqs, amplitude, discard, periods, minimum, progress=None):
    """Complex gains at ``freqs`` (Hz) of the rate loop or the position loop on ``master``.

    ``loop`` "rate": the rate controller's rate_command -> Plant.antenna_rate (RateLoop's, or
    LQGRateLoop's in a package with the LQG; the master must have the connection from the
    PositionController removed, ``scenarios.rate_cut``); "position": position_command ->
    Plant.antenna_position. Each frequency is one run of a sine of ``amplitude`` (SI); the
    gain is fitted over whole periods after ``discard`` seconds.
    """
    rate = loop == "rate"
    gains = []
    for i, f in enumerate(freqs):
        stop = duration(f, discard, periods, minimum)
        s = scenarios.sine(f, amplitude, stop, rate_loop=rate)
        if rate:
            s = scenarios.bind(s, master.units)[0]
        t, u = s.samples()
        res = master.run(stop, {s.input: u})
        y = res["Plant.antenna_rate" if rate else "Plant.antenna_position"]
        gains.append(analysis.sine_gain(res.time, u, y, f, discard=discard))
        if progress:
            progress(i + 1, len(freqs), f)
    return np.array(gains)


def bandwidth(freqs, gains, loop):
    """-3 dB bandwidth (Hz). The position loop's low-frequency value is its DC gain 1 (integral
    action); the rate loop's is also 1 (its command gain makes up for the drive's damping)."""
    return analysis.bandwidth_hz(freqs, gains, reference=1.0)
