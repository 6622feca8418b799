"""The 5 ms sample clock: which instants are the same, and which are sample points.

The controllers are sampled at ``SAMPLE_TIME`` from the start time; the plant
integrates in between. Hosts compute their communication points by adding steps
up, so an instant is compared with a tolerance, never bit for bit.
"""

import math

from .parameters import SAMPLE_TIME


def time_tolerance(t):
    """Two instants closer than this (s) are the same: 1e-9 s, relative to ``t`` beyond 1 s.

    A host that adds its steps up drifts from the exact grid by rounding (about
    1e-16 s per step); a step shorter than this is no step at all (e.g. the 2e-14 s
    remainder that some hosts send just before their stop time).
    """
    return 1e-9 * max(1.0, abs(t))


def sample_time(k, start=0.0):
    """The instant (s) of sample ``k`` of a clock started at ``start``."""
    return start + k * SAMPLE_TIME


def samples_before(end, start=0.0):
    """The number of samples of a clock started at ``start`` that lie before ``end`` (s)."""
    tol = time_tolerance(end)
    return max(0, math.ceil((end - start - tol) / SAMPLE_TIME))
