"""What every part of the report shares: the paper's figure captions, and how a figure is printed."""

import math

PAPER_CAPTIONS = {
    10: "Motor 1 and motor 2 loads versus antenna total load.",
    11: "The rate-loop transfer function: (a) magnitude and (b) phase. The rate-loop bandwidth is 70 Hz.",
    12: "Transfer functions of the test bed with and without the feedforward loop: (a) magnitude and "
        "(b) phase. The bandwidths of the test bed without and with the feedforward loop are 1.6 Hz and "
        "16 Hz, respectively.",
    13: "Test-bed responses to (a) 20-mdeg step and (b) 10-deg step (test data and simulation results overlap).",
    14: "Test-bed servo error for (a) 5-mdeg/s rate offset and (b) 100-mdeg/s rate offset.",
}


def fmt(x, digits=3, unit=""):
    """A figure for the report: 'never' for an infinite time, 'beyond 100 Hz' for a NaN bandwidth."""
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "beyond the grid"
    if isinstance(x, float) and math.isinf(x):
        return "never"
    text = "0" if x == 0 else f"{x:.{digits}g}"
    return f"{text} {unit}".strip()
