"""Command preprocessor (Section II.D, Eq. 4) and position controller (Section II.C).

Each class keeps the FMI co-simulation split: ``output(...)`` gives this
sample's output from the inputs of this sample and the state, without changing
the state (direct feedthrough); ``advance(...)`` commits the sample.

Command preprocessor (the paper's Fig. 8 is lost; this structure is chosen so
that it does what Section II.D says). The output ``r_f`` moves with the rate

    v = clamp_a( clamp_v( (r[k] - r[k-1]) / dt + k_cpp(e) e ) ),   e = r[k-1] - r_f[k-1]
    r_f[k] = r_f[k-1] + v dt

with ``k_cpp`` of Eq. (4): ``k_o`` for ``|e| >= e_o``, ``k_v`` below. A command
that respects the limits keeps ``e = 0`` and passes unaltered; when the limits
cut in, ``e`` builds up and decays as ``(1 - k_cpp dt)`` per sample once the
command is within reach again. ``k_o = a_max / v_max`` (1/s) makes the
exponential approach from full rate decelerate at exactly ``a_max``.

Position controller: PI on the error between the (preprocessed) command and the
encoder, with the integral clamped at ``e_i_max`` and held while a limiter holds
the output back in the direction the error pushes (conditional integration), plus ``k_ff`` times the
command rate (the CPP's output rate, or the command's backward difference with
the CPP off) through a first-order low-pass of time constant ``tau_ff``; then
the rate limit ``v_max`` and the acceleration limit ``a_max`` on the sum.
"""

import math

from .parameters import SAMPLE_TIME, defaults


def clamp(x, limit):
    return -limit if x < -limit else (limit if x > limit else x)


def cpp_gain(e, e_o, k_o, k_v):
    """Eq. (4): the CPP gain for the CPP error ``e``."""
    return k_o if abs(e) >= e_o else k_v


class CommandPreprocessor:
    def __init__(self, v_max, a_max, e_o, k_o, k_v, dt=SAMPLE_TIME):
        self.v_max, self.a_max, self.e_o, self.k_o, self.k_v, self.dt = v_max, a_max, e_o, k_o, k_v, dt
        self.reset(0.0)

    def reset(self, r0):
        self.r_prev = r0      # last input
        self.r_f = r0         # last output
        self.v = 0.0          # last output rate

    def output(self, r):
        """(r_f, v): this sample's output and its rate."""
        dt = self.dt
        e = self.r_prev - self.r_f
        v = (r - self.r_prev) / dt + cpp_gain(e, self.e_o, self.k_o, self.k_v) * e
        v = clamp(v, self.v_max)
        dv = self.a_max * dt
        v = self.v + clamp(v - self.v, dv)
        return self.r_f + v * dt, v

    def advance(self, r):
        self.r_f, self.v = self.output(r)
        self.r_prev = r


class PositionController:
    def __init__(self, **params):
        p = defaults("PositionController")
        unknown = set(params) - set(p)
        if unknown:
            raise ValueError(
                f"unknown PositionController parameter(s) {sorted(unknown)}; allowed: {', '.join(p)}")
        p.update(params)
        self.p = p
        self.dt = SAMPLE_TIME
        self.cpp = CommandPreprocessor(p["v_max"], p["a_max"], p["e_o"], p["k_o"], p["k_v"], self.dt)
        tau = p["tau_ff"]
        self.ff_pole = math.exp(-self.dt / tau) if tau > 0 else 0.0
        self.reset()

    def reset(self, r0=0.0):
        self.cpp.reset(r0)
        self.r_prev = r0          # last command (for the backward difference)
        self.integral = 0.0       # integral of the position error, rad s
        self.ff = 0.0             # last filtered feedforward rate, rad/s
        self.u = 0.0              # last rate command, rad/s

    def _sample(self, r, y):
        p = self.p
        if p["cpp_enabled"]:
            r_f, v_cmd = self.cpp.output(r)
        else:
            r_f, v_cmd = r, (r - self.r_prev) / self.dt
        e = r_f - y
        ff = self.ff_pole * self.ff + (1.0 - self.ff_pole) * v_cmd
        demand = p["k_p"] * e + p["k_i"] * self.integral + p["k_ff"] * ff
        u = clamp(demand, p["v_max"])
        du = u - self.u
        dv = p["a_max"] * self.dt
        limited = u != demand or abs(du) > dv
        if abs(du) > dv:
            u = self.u + clamp(du, dv)
        # conditional integration: the integral stops while a limiter holds the output
        # back and the error would push it further (anti-windup beyond the e_i_max clamp)
        self._hold = limited and (demand - u) * e > 0.0
        return u, e, ff, r_f

    def output(self, position_command, encoder_position):
        """Rate command (rad/s) for this sample."""
        return self._sample(position_command, encoder_position)[0]

    def signals(self, position_command, encoder_position):
        """This sample's (rate command, servo error, feedforward rate, preprocessed command)."""
        return self._sample(position_command, encoder_position)

    def advance(self, position_command, encoder_position):
        u, e, ff, _ = self._sample(position_command, encoder_position)
        if self.p["cpp_enabled"]:
            self.cpp.advance(position_command)
        self.r_prev = position_command
        if not self._hold:
            self.integral = clamp(self.integral + e * self.dt, self.p["e_i_max"])
        self.ff = ff
        self.u = u
