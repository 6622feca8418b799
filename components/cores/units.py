"""The only unit conversions of the project: SI inside, the paper's degrees at the edges."""

import math

DEG = math.pi / 180.0
"""One degree in radians."""

MDEG = DEG / 1000.0
"""One millidegree in radians."""


def to_deg(x):
    """Radians (or rad/s, rad/s^2) to degrees (deg/s, deg/s^2)."""
    return x / DEG


def to_rad(x):
    """Degrees (or deg/s, deg/s^2) to radians (rad/s, rad/s^2)."""
    return x * DEG
