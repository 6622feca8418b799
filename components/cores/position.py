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

from .parameters import SAMPLE_TIME, with_defaults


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
        r_prev = self.r_prev
        e = r_prev - self.r_f
        v = (r - r_prev) / dt + (self.k_o if abs(e) >= self.e_o else self.k_v) * e  # cpp_gain, Eq. (4)
        limit = self.v_max
        v = -limit if v < -limit else (limit if v > limit else v)                # clamp
        dv = self.a_max * dt
        w = self.v
        step = v - w
        v = w + (-dv if step < -dv else (dv if step > dv else step))
        return self.r_f + v * dt, v

    def advance(self, r):
        self.r_f, self.v = self.output(r)
        self.r_prev = r


class PositionController:
    INPUTS = ("position_command", "encoder_position")
    OUTPUTS = ("rate_command", "servo_error", "feedforward_rate", "preprocessed_command")
    FEEDTHROUGH = True          # the rate command acts in the sample of its inputs

    def __init__(self, **params):
        p = with_defaults("PositionController", params)
        self.p = p
        self.dt = SAMPLE_TIME
        self.cpp = CommandPreprocessor(p["v_max"], p["a_max"], p["e_o"], p["k_o"], p["k_v"], self.dt)
        tau = p["tau_ff"]
        self.ff_pole = math.exp(-self.dt / tau) if tau > 0 else 0.0
        # constants of the sample, evaluated once as the formulas below state them
        self._cpp_on = bool(p["cpp_enabled"])
        self._ff_gain = 1.0 - self.ff_pole
        self._k_p, self._k_i, self._k_ff = p["k_p"], p["k_i"], p["k_ff"]
        self._v_max, self._dv = p["v_max"], p["a_max"] * self.dt
        self._e_i_max = p["e_i_max"]
        self._anti_windup = bool(p["anti_windup"])
        self.reset()

    def reset(self, r0=0.0):
        self.cpp.reset(r0)
        self.r_prev = r0          # last command (for the backward difference)
        self.integral = 0.0       # integral of the position error, rad s
        self.ff = 0.0             # last filtered feedforward rate, rad/s
        self.u = 0.0              # last rate command, rad/s
        self._taken = None        # (inputs, sample) of the last signals(), for step()

    def sample(self, r, y):
        """Everything this sample computes, without changing the state:
        (rate command, servo error, feedforward rate, preprocessed command, its rate, hold)."""
        if self._cpp_on:
            r_f, v_cmd = self.cpp.output(r)
        else:
            r_f, v_cmd = r, (r - self.r_prev) / self.dt
        e = r_f - y
        pole = self.ff_pole
        ff = pole * self.ff + self._ff_gain * v_cmd
        demand = self._k_p * e + self._k_i * self.integral + self._k_ff * ff
        limit = self._v_max
        u = -limit if demand < -limit else (limit if demand > limit else demand)    # clamp
        du = u - self.u
        dv = self._dv
        limited = u != demand or abs(du) > dv
        if abs(du) > dv:
            u = self.u + (-dv if du < -dv else (dv if du > dv else du))              # clamp
        # conditional integration (anti_windup): the integral stops while a limiter holds
        # the output back and the error would push it further; without it only the
        # e_i_max clamp of Table 2 bounds the integral
        hold = self._anti_windup and limited and (demand - u) * e > 0.0
        return u, e, ff, r_f, v_cmd, hold

    def output(self, position_command, encoder_position):
        """Rate command (rad/s) for this sample."""
        return self.sample(position_command, encoder_position)[0]

    def signals(self, position_command, encoder_position):
        """This sample's (rate command, servo error, feedforward rate, preprocessed command);
        a ``step`` with the same inputs next commits this sample without computing it again."""
        s = self.sample(position_command, encoder_position)
        self._taken = (position_command, encoder_position, s)
        return s[:4]

    def advance(self, position_command, encoder_position):
        self.commit(position_command, self.sample(position_command, encoder_position))

    def step(self, position_command, encoder_position):
        """output() and advance() in one: the rate command of this sample, the state committed."""
        taken = self._taken
        if taken is not None and taken[0] == position_command and taken[1] == encoder_position:
            s = taken[2]
        else:
            s = self.sample(position_command, encoder_position)
        self.commit(position_command, s)
        return s[0]

    def commit(self, position_command, sample):
        """Commit a ``sample(position_command, y)`` taken in the current state."""
        u, e, ff, r_f, v_cmd, hold = sample
        self._taken = None
        if self._cpp_on:
            cpp = self.cpp
            cpp.r_f, cpp.v = r_f, v_cmd
            cpp.r_prev = position_command
        self.r_prev = position_command
        if not hold:
            x = self.integral + e * self.dt
            limit = self._e_i_max
            self.integral = -limit if x < -limit else (limit if x > limit else x)
        self.ff = ff
        self.u = u
