"""LQG rate controller, sampled at 5 ms: LQR state feedback on a Kalman estimate (issue 12).

The paper's rate controller "is an LQG type of controller, although for the test-bed
purposes only its proportional part was used" (Section II.A.3); this is the whole
controller, designed for wind gusts (``components.design.lqg_design``, ``docs/LQG.md``). At
sample k, with the prediction ``x_bar`` of the design model's state (antenna rate and
disturbance torque, ``design["states"]``) made at the previous sample:

    x_hat = x_bar + L (y - C x_bar)          the current estimate: this sample's measurement
    u     = clamp(N r - K x_hat, torque_limit)
    x_bar <- A x_hat + B u                   the prediction of the next sample (advance)

``r`` is the rate command and ``y`` the measured rate (both antenna-referred, rad/s),
``u`` the total motor torque command (N m, motor side), as for ``RateLoop``. The
estimator is told the torque as limited, so that it does not wind up while the limit
holds. Like the proportional controller, the output acts in the sample of its inputs
(direct feedthrough); the estimates depend on the measurement only.

The design (matrices as plain lists) is computed with NumPy and SciPy by
``components.design.lqg_design``; an FMU carries the one its build computed in the generated
module ``_design`` (``components.fmu.build``). Standard library only.
"""

import math

from . import _design
from ._linalg import dot
from .parameters import with_defaults

STATES = ("antenna_rate", "disturbance_torque")
"""The design model's states the estimates are reported from (rad/s, N m at the antenna)."""


class DesignError(ValueError):
    """A design whose matrices do not fit together, or hold a value that is not a finite number."""


def default_design():
    """The design this copy of the package carries: an FMU's, computed at its build
    (``_design.DESIGN``). The checkout carries none: there a design is given to the core
    (``LQGRateLoop(components.design.lqg_design.design())``), computed with NumPy and SciPy,
    which the core itself never imports."""
    if _design.DESIGN is None:
        raise DesignError("this copy of the package carries no LQG design (only an FMU's build writes one): "
                          "give the core a design, e.g. LQGRateLoop(components.design.lqg_design.design())")
    return _design.DESIGN


def _vector(design, key, n):
    v = design.get(key)
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise DesignError(f"design[{key!r}] = {v!r}: a list of {n} numbers expected")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise DesignError(f"design[{key!r}][{i}] = {x!r} is not a finite number")
        out.append(float(x))
    return tuple(out)


def check_design(design):
    """The design as tuples of floats, checked: (A rows, B, C, L, K, N, states)."""
    if not isinstance(design, dict):
        raise DesignError(f"a design is a dict of matrices, not {type(design).__name__}")
    states = design.get("states")
    if not isinstance(states, (list, tuple)) or not states:
        raise DesignError(f"design['states'] = {states!r}: the names of the model's states expected")
    n = len(states)
    missing = [s for s in STATES if s not in states]
    if missing:
        raise DesignError(f"design['states'] = {list(states)!r} lacks {', '.join(missing)}")
    rows = design.get("A")
    if not isinstance(rows, (list, tuple)) or len(rows) != n:
        raise DesignError(f"design['A'] = {rows!r}: {n} rows expected")
    a = tuple(_vector({"A": r}, "A", n) for r in rows)
    n_gain = design.get("N")
    if isinstance(n_gain, bool) or not isinstance(n_gain, (int, float)) or not math.isfinite(n_gain):
        raise DesignError(f"design['N'] = {n_gain!r} is not a finite number")
    n_gain = float(n_gain)
    return a, _vector(design, "B", n), _vector(design, "C", n), _vector(design, "L", n), \
        _vector(design, "K", n), n_gain, tuple(states)


class LQGRateLoop:
    INPUTS = ("rate_command", "rate_feedback")
    OUTPUTS = ("torque_command", "rate_estimate", "disturbance_estimate")
    FEEDTHROUGH = True          # the torque acts in the sample of its inputs

    def __init__(self, design=None, **params):
        p = with_defaults("LQGRateLoop", params)
        self.p = p
        self.design = default_design() if design is None else design
        self.A, self.B, self.C, self.L, self.K, self.N, states = check_design(self.design)
        self._iw = states.index("antenna_rate")
        self._id = states.index("disturbance_torque")
        self.limit = p["torque_limit"]
        self.reset()

    def reset(self):
        self.x_bar = [0.0] * len(self.B)    # the prediction for this sample: at rest, no disturbance
        self._taken = None                   # (inputs, sample) of the last signals(), for step()

    def sample(self, rate_command, rate_feedback):
        """(torque command, current estimate) of this sample, without changing the state."""
        x_bar = self.x_bar
        innovation = rate_feedback - dot(self.C, x_bar)
        x_hat = [x + g * innovation for x, g in zip(x_bar, self.L)]
        u = self.N * rate_command - dot(self.K, x_hat)
        limit = self.limit
        u = -limit if u < -limit else (limit if u > limit else u)
        return u, x_hat

    def output(self, rate_command, rate_feedback):
        """Total torque command (N m, motor side) for this sample."""
        return self.sample(rate_command, rate_feedback)[0]

    def signals(self, rate_command, rate_feedback):
        """This sample's (torque command, rate estimate, disturbance estimate)."""
        s = self.sample(rate_command, rate_feedback)
        self._taken = (rate_command, rate_feedback, s)
        u, x_hat = s
        return u, x_hat[self._iw], x_hat[self._id]

    def advance(self, rate_command, rate_feedback):
        """Commit this sample: predict the next sample's state from the estimate and the torque applied
        (a ``signals`` with the same inputs just before is not computed again)."""
        taken = self._taken
        if taken is not None and taken[0] == rate_command and taken[1] == rate_feedback:
            u, x_hat = taken[2]
        else:
            u, x_hat = self.sample(rate_command, rate_feedback)
        self._taken = None
        self.x_bar = [dot(row, x_hat) + b * u for row, b in zip(self.A, self.B)]

    step = advance
