"""The figures that matter of one run: what ``testbed run`` prints at its end and the API's
``Run.figures()`` returns.

A step: settling time into the 2 % band of the true antenna position (``Plant.antenna_position``)
and of the encoder reading (``Plant.encoder_position``), settling into one encoder count (true
position), overshoot, final error. A band never reached for good is ``math.inf`` (a ``Never``,
with the reason when it is the encoder's count: a count wider than the band). A ramp (rate
offset) or a command file: the largest error and the steady-state error over the last 2 s. A
scenario with an error window (wind-gusts: the position held in gusts): the largest error, and
the RMS, peak and mean servo error (command - true position) from the window's start on.

Every run: the peak antenna rate and acceleration (the acceleration as the backward difference
of the sampled rate, as the controllers form it). The limits ``v_max`` and ``a_max`` are those
of the position controller's rate command (its rate and acceleration limiters, after the CPP):
a run driven by the position command gives the peak of that command (``PositionController.
rate_command``) and of its backward difference against them, and names them beside the antenna's
peaks only when nothing but the command moves the antenna (no wind, no disturbance torque);
in gusts the antenna's acceleration is the wind's, not the command's. Angles in degrees (mdeg
for errors), as the result files hold them.

``FigureStream`` takes the record a chunk at a time, as the master streams it to a file, and
keeps a few numbers only: the figures of a run of any length cost no memory. The definitions
are those of ``orchestrator.studies.analysis`` (settling time as python-control's ``step_info``, the
overshoot as a fraction of the step); ``run_figures`` feeds a whole record through the same
stream, and the tests hold both against ``orchestrator.studies.analysis``.
"""

import math

import numpy as np

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.studies import analysis

STEADY_WINDOW = 2.0   # s at the end of a ramp over which the steady-state error is taken
BAND = 0.02           # the settling band, a fraction of the step (docs/PAPER_NOTES.md)
POSITION, RATE = "Plant.antenna_position", "Plant.antenna_rate"
ENCODER = "Plant.encoder_position"
COMMAND = "PositionController.rate_command"   # the rate command after the CPP and the limiters


class Never(float):
    """A settling time never reached (``math.inf``, equal to it), with the reason when one is known:
    ``text`` prints it."""

    def __new__(cls, reason=""):
        self = super().__new__(cls, math.inf)
        self.reason = reason
        return self

    def __getnewargs__(self):
        return (self.reason,)

    def __repr__(self):
        return f"Never({self.reason!r})" if self.reason else "Never()"


def step_metrics(t, y, step, count=None):
    """Settling times (2, 3, 5 % bands, and within ``count`` deg if given), overshoot (a fraction
    of the step) and final error (deg) of a step response ``y`` (deg) to ``step`` (deg)."""
    out = {f"settling_{int(round(100 * band))}pct": analysis.settling_time(t, y, step, band)
           for band in (0.02, 0.03, 0.05)}
    if count:
        out["settling_count"] = analysis.settling_time(t, y, step, count, relative=False)
    out["overshoot"] = analysis.overshoot(t, y, step)
    out["final_error"] = float(y[-1] - step)
    return out


class _Settling:
    """The time of the first sample from which |y - target| stays within ``band`` (absolute)."""

    def __init__(self, target, band):
        self.target, self.band = target, band
        self.outside_last = False     # the last sample seen was outside
        self.time = 0.0               # the answer so far (0: inside from the first sample)

    def add(self, t, y):
        out = np.abs(y - self.target) > self.band
        if self.outside_last and len(t):
            self.time = float(t[0])                 # the sample after the last outside one
        idx = np.nonzero(out)[0]
        if len(idx):
            j = int(idx[-1])
            self.outside_last = j == len(t) - 1
            if not self.outside_last:
                self.time = float(t[j + 1])
        elif len(t):
            self.outside_last = False

    def value(self, t0):
        return math.inf if self.outside_last else self.time - t0


class _Peaks:
    """The largest |x| and |backward difference of x| of a sampled signal, a chunk at a time: the record
    starts at rest (analysis.derivative, initial=0), so the first sample has no difference of its own."""

    def __init__(self):
        self.value = self.slope = 0.0
        self.last = None                 # (t, x) of the last sample seen

    def add(self, t, x):
        if self.last is None:
            slope = np.diff(x) / np.diff(t)
        else:                            # the backward difference across the chunks' seam
            slope = np.diff(np.concatenate([[self.last[1]], x])) / np.diff(np.concatenate([[self.last[0]], t]))
        self.value = max(self.value, float(np.max(np.abs(x))))
        if len(slope):
            self.slope = max(self.slope, float(np.max(np.abs(slope))))
        self.last = (float(t[-1]), float(x[-1]))


class _ExactSum:
    """A sum of floats kept exact as they come, a chunk at a time (Shewchuk's partials, as math.fsum keeps
    them): ``value()`` is the correctly rounded sum of every value added, however they were chunked."""

    def __init__(self):
        self.partials = []

    def add(self, values):
        partials = self.partials
        for x in np.asarray(values, dtype=float).tolist():
            i = 0
            for y in partials:
                if abs(x) < abs(y):
                    x, y = y, x
                hi = x + y
                lo = y - (hi - x)
                if lo:
                    partials[i] = lo
                    i += 1
                x = hi
            partials[i:] = [x]

    def value(self):
        return math.fsum(self.partials)


class FigureStream:
    """The figures of a run from its record, a chunk at a time (a sink for the master, or fed once).

    ``columns``: the master's column names; ``scenario``: what drove the run; ``params``: its
    {component: {name: SI value}}; ``stop_time``: where the run is to end (the steady-state
    window is its last ``STEADY_WINDOW`` seconds).
    """

    def __init__(self, columns, scenario, params=None, stop_time=None):
        params = params or {}
        self.scenario = scenario
        self.i_pos, self.i_rate = columns.index(POSITION), columns.index(RATE)
        pc = parameters.with_defaults("PositionController", params.get("PositionController", {}))
        self.v_max, self.a_max = pc["v_max"] / DEG, pc["a_max"] / DEG
        self.count = parameters.with_defaults("Plant", params.get("Plant", {}))["encoder_resolution"] / DEG
        self.position = scenario.input.endswith("position_command")
        # the encoder reading differs from the true position only with a count; the rate command is the
        # limited one only while the position controller drives the rate loop
        self.i_enc = columns.index(ENCODER) if ENCODER in columns and self.count > 0 else None
        self.i_cmd = columns.index(COMMAND) if COMMAND in columns and self.position else None
        # nothing but the command moves the antenna: no wind (a Wind FMU's or a core's), no driven torque
        self.command_only = self.position and not (scenario.wind or scenario.extra or
                                                   any(c.startswith("Wind.") for c in columns))
        self.step = scenario.step / DEG
        self.stop = scenario.stop_time if stop_time is None else stop_time
        self.n, self.t0, self.t_last = 0, 0.0, 0.0
        self.antenna, self.command = _Peaks(), _Peaks()
        self.y_last = math.nan
        self.beyond = -math.inf          # max of sign(step) (y - step)
        self.error_peak = self.steady_peak = 0.0
        self.window = getattr(scenario, "error_window", None)
        self.window_n, self.window_sq, self.window_sum, self.window_peak = 0, _ExactSum(), _ExactSum(), 0.0
        self.bands = None
        self.band = 0.0                  # the 2 % band's half-width, deg
        self.encoder_band = None

    def write(self, time, data, driven):
        if not len(time):
            return
        t = np.asarray(time, dtype=float)
        rate = data[:, self.i_rate] / DEG
        y = data[:, self.i_pos] / DEG
        if self.n == 0:
            self.t0 = float(t[0])
            if self.position and self.step:
                self.band = BAND * abs(self.step - y[0])
                self.bands = [_Settling(self.step, self.band)] + ([_Settling(self.step, self.count)]
                                                                  if self.count > 0 else [])
                if self.i_enc is not None:
                    self.encoder_band = _Settling(self.step, self.band)
        self.antenna.add(t, rate)
        if self.i_cmd is not None:
            self.command.add(t, data[:, self.i_cmd] / DEG)
        self.t_last, self.y_last = float(t[-1]), float(y[-1])
        self.n += len(t)
        if not self.position:
            return
        if self.bands:
            for band in self.bands:
                band.add(t, y)
            if self.encoder_band is not None:
                self.encoder_band.add(t, data[:, self.i_enc] / DEG)
            self.beyond = max(self.beyond, float(np.max(math.copysign(1.0, self.step) * (y - self.step))))
        elif self.scenario.input in driven:
            error = 1e3 * (np.asarray(driven[self.scenario.input]) / DEG - y)
            self.error_peak = max(self.error_peak, float(np.max(np.abs(error))))
            late = t >= self.stop - STEADY_WINDOW - 1e-9
            if late.any():
                self.steady_peak = max(self.steady_peak, float(np.max(np.abs(error[late]))))
            if self.window is not None:
                inside = error[t >= self.window - 1e-9]
                if len(inside):
                    self.window_n += len(inside)
                    self.window_sq.add(inside * inside)
                    self.window_sum.add(inside)
                    self.window_peak = max(self.window_peak, float(np.max(np.abs(inside))))

    def _settling(self, band, encoder=False):
        """The settling time of ``band`` from the run's start, a ``Never`` with its reason if it never holds."""
        value = band.value(self.t0)
        if not math.isinf(value):
            return value
        count, half = 1e3 * self.count, 1e3 * self.band
        if self.count <= 2 * self.band:
            return Never()
        where = f"the whole 2 % band, ±{half:.3g} mdeg"
        if encoder:
            nearest = self.count * math.floor(self.step / self.count + 0.5)
            if abs(nearest - self.step) > self.band:
                return Never(f"its count, {count:g} mdeg, is wider than {where}, and no reading falls inside it")
            return Never()
        return Never(f"one encoder count, {count:g} mdeg, is wider than {where}; the loop, closed on the encoder, "
                     f"holds the true position only to within half a count")

    def figures(self):
        """[(label, value, unit), ...] of what was written so far ([] before any sample)."""
        if not self.n:
            return []
        out = []
        if self.bands:
            out.append(("settling time, 2 % band", self._settling(self.bands[0]), "s"))
            if self.encoder_band is not None:
                out.append(("settling time, 2 % band, encoder reading", self._settling(self.encoder_band, True), "s"))
            if len(self.bands) > 1:
                out.append((f"within one encoder count ({self.count:g} deg) from", self.bands[1].value(self.t0), "s"))
            out.append(("overshoot", 1e3 * max(0.0, self.beyond), "mdeg"))
            out.append(("final error", 1e3 * (self.y_last - self.step), "mdeg"))
        elif self.position and self.n > 1:
            out.append(("largest error |command - position|", self.error_peak, "mdeg"))
            if self.window is not None:
                if self.window_n:
                    after = f"after {self.window:g} s"
                    out.append((f"RMS servo error {after}", math.sqrt(self.window_sq.value() / self.window_n),
                                "mdeg"))
                    out.append((f"peak servo error {after}", self.window_peak, "mdeg"))
                    out.append((f"mean servo error {after}", self.window_sum.value() / self.window_n, "mdeg"))
            elif self.t_last > 2 * STEADY_WINDOW:
                out.append((f"steady-state error, last {STEADY_WINDOW:g} s", self.steady_peak, "mdeg"))
        rate_limit, acc_limit = f" (limit {self.v_max:g} deg/s)", f" (limit {self.a_max:g} deg/s^2)"
        out.append(("peak antenna rate" + (rate_limit if self.command_only else ""), self.antenna.value, "deg/s"))
        if self.n > 1:
            out.append(("peak antenna acceleration" + (acc_limit if self.command_only else ""), self.antenna.slope,
                        "deg/s^2"))
        if self.i_cmd is not None:
            out.append(("peak rate command" + rate_limit, self.command.value, "deg/s"))
            if self.n > 1:
                out.append(("peak acceleration of the rate command" + acc_limit, self.command.slope, "deg/s^2"))
        return out


def run_figures(result, scenario, params=None):
    """[(label, value, unit), ...] of ``result`` (a master Result) of ``scenario``; ``params`` the
    run's {component: {name: SI value}} (for the limits and the encoder count)."""
    stream = FigureStream(result.columns, scenario, params, stop_time=float(result.time[-1]) if len(result.time)
                          else None)
    stream.write(result.time, result.data, result.inputs)
    return stream.figures()


def text(figures):
    """The figures as lines for a terminal: 'never' for a band never reached for good, with the reason
    when one is known (a ``Never``'s)."""
    lines = []
    width = max((len(label) for label, _, _ in figures), default=0)
    for label, value, unit in figures:
        if isinstance(value, float) and math.isinf(value):
            reason = getattr(value, "reason", "")
            shown = f"never: {reason}" if reason else "never (does not stay inside it)"
        else:
            shown = f"{float(value):.4g} {unit}"
        lines.append(f"  {label:<{width}}  {shown}")
    return lines
