"""The paper's experiments as input signals at the 5 ms communication points.

Each scenario names the input it drives, the signal (SI, sampled at the
communication points), its default stop time and what it reproduces:

* ``small-step``: 0.02 deg position step at t = 0 (Fig. 13a, Table 3 settling time).
* ``large-step``: 10 deg position step at t = 0 (Fig. 13b: rate and acceleration limits, CPP).
* ``rate-offset-5`` / ``rate-offset-100``: position ramps at 5 and 100 mdeg/s from
  t = 0 (Fig. 14: steady-state servo error).
* ``small-step-no-cpp`` / ``large-step-no-cpp``: the steps with the command
  preprocessor off (Section II.D: without it the large step limit-cycles).
* ``disturbance-step``: a 120 N m torque on the antenna from 1 s (rising over 0.5 s),
  the position command 0: each drive carries 10.4 % of T_max, past theta_2, where the
  load-dependent countertorque (Backlash mode 2) falls to zero and the constant one
  does not; it is more than the servo can hold (the antenna runs away at 12.4 deg/s).
* ``wind-gusts``: the position held at 0 for 60 s in the Wind's gusts (issue 12,
  docs/LQG.md): from the package's Wind FMU (``fmus/testbed-wind.ssp``,
  ``fmus/testbed-lqg.ssp``), or, run on a package without one (``fmus/testbed.ssp``),
  from the Wind core as a driven ``Plant.disturbance_torque`` (``bind``: the same
  numbers, the core and the FMU being bit-identical). ``--set Wind.mean_speed=20
  --set Wind.seed=3`` chooses the wind either way. Its figures add the RMS and peak
  servo error after ``WIND_GUSTS_SKIP`` s.
* ``sine``: position (or rate) sine for frequency responses (Figs. 11-12).
* ``command FILE.csv``: a position command given as time (s), value (deg) rows
  (``orchestrator.engine.command_file``: the encodings, separators and headers
  spreadsheets write), linear between rows, a step where a time is given twice,
  held after the last row; its results are named ``command-<file name>``, so they
  never land on the command file itself.
"""

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from antenna_testbed.components.cores import wiring
from antenna_testbed.components.cores.clock import time_tolerance
from antenna_testbed.components.cores.parameters import SAMPLE_TIME
from antenna_testbed.components.cores.units import DEG, MDEG
from antenna_testbed.components.cores.wind import Wind
from antenna_testbed.orchestrator.engine import command_file
from antenna_testbed.orchestrator.engine.errors import InputFileError

POSITION_INPUT = "position_command"
RATE_OPEN = wiring.RATE_OPEN
"""The connection cut to drive the rate loop alone (components.cores.wiring)."""
RATE_INPUT = f"{RATE_OPEN.target}.{RATE_OPEN.input}"


class ScenarioError(InputFileError):
    """A scenario name or command file that cannot be used."""


@dataclass
class Scenario:
    name: str
    description: str
    stop_time: float
    input: str                      # "position_command" or "RateLoop.rate_command"
    signal: object                  # callable t (array, s) -> SI values
    disconnect: tuple = ()
    step: float = 0.0               # step size (SI) for step scenarios, else 0
    params: dict = field(default_factory=dict)   # {component: {name: SI value}} the scenario sets
    extra: dict = field(default_factory=dict)    # more driven inputs: {"Component.input": (signal, column)}
    wind: bool = False              # runs in the Wind's gusts: the package's Wind FMU, or the Wind core (bind)
    error_window: float = None      # s: the RMS and peak servo error are taken from this time on (figures)
    too_short: str = None           # why the scenario's own stop time makes no run (a stop time must be given)

    def inputs(self):
        """{input: signal} of every input the scenario drives."""
        return {self.input: self.signal, **{k: sig for k, (sig, _) in self.extra.items()}}

    def columns(self):
        """{input: (column, SI unit, display unit, factor, description)} for a result file."""
        return {self.input: self.column(), **{k: col for k, (_, col) in self.extra.items()}}

    def sidecar(self):
        """What a result's sidecar says of the scenario: its name, its description, and the cores that
        drive inputs in place of an FMU (the Wind core's values, with its defaults)."""
        out = {"scenario": self.name, "description": self.description}
        cores = {k: sig.source() for k, (sig, _) in self.extra.items() if hasattr(sig, "source")}
        if cores:
            out["driven_by_cores"] = cores
        return out

    def column(self):
        """(column name, SI unit, display unit, factor to it, description) of the input in a result file."""
        if self.input == POSITION_INPUT:
            return ("PositionController.position_command", "rad", "deg", 1.0 / DEG, "Command driving the run")
        return (self.input, "rad/s", "deg/s", 1.0 / DEG, "Command driving the run")

    def samples(self, stop_time=None, h=SAMPLE_TIME):
        stop = self.stop_time if stop_time is None else stop_time
        n = int(round(stop / h))
        t = np.arange(n + 1) * h
        return t, np.asarray(self.signal(t), dtype=float)


def step(name, size_deg, stop_time, description):
    size = size_deg * DEG
    return Scenario(name, description, stop_time, POSITION_INPUT, lambda t: np.full_like(t, size), step=size)


def ramp(name, rate_mdeg_s, stop_time, description):
    rate = rate_mdeg_s * MDEG
    return Scenario(name, description, stop_time, POSITION_INPUT, lambda t: rate * t)


def sine(freq_hz, amplitude, stop_time, rate_loop=False):
    """A sine of ``amplitude`` (rad, or rad/s for the rate loop) at ``freq_hz``."""
    w = 2.0 * math.pi * freq_hz
    if rate_loop:
        return Scenario(f"sine-rate-{freq_hz:g}Hz", f"rate-loop sine at {freq_hz:g} Hz", stop_time,
                        RATE_INPUT, lambda t: amplitude * np.sin(w * t), disconnect=(RATE_OPEN,))
    return Scenario(f"sine-{freq_hz:g}Hz", f"position sine at {freq_hz:g} Hz", stop_time,
                    POSITION_INPUT, lambda t: amplitude * np.sin(w * t))


NO_CPP = {"PositionController": {"cpp_enabled": False}}
DISTURBANCE = 120.0     # N m on the antenna: each drive then carries 10.4 % of T_max, past theta_2 = 10 %
DISTURBANCE_AT = 1.0    # s: when the torque starts to rise
DISTURBANCE_RISE = 0.5  # s: how long it takes to reach its value (a step as wind or a hand would apply it)


def without_cpp(base):
    s = base()
    s.name += "-no-cpp"
    s.description += ", command preprocessor off (Section II.D: the limit cycle it prevents)"
    s.params = NO_CPP
    return s


def disturbance_step():
    """A torque step on the antenna (rising over 0.5 s), held, the position command at 0.

    It loads each drive past theta_2 of T_max, where the load-dependent countertorque
    (Backlash.mode = 2) is zero and the constant one is not. It is more than the servo can
    hold: with the rate command limited to v_max, the rate loop's torque at rest is at most
    k_rate k_rc v_max (12 N m at the antenna, 1 % of T_max per drive), so loads past a few
    percent come only with the antenna pushed away, here at 12.4 deg/s (docs/MODEL.md).
    """
    column = ("Plant.disturbance_torque", "N.m", "N.m", 1.0, "Disturbance torque on the antenna")

    def torque(t):
        return DISTURBANCE * np.clip((np.asarray(t, float) - DISTURBANCE_AT) / DISTURBANCE_RISE, 0.0, 1.0)
    return Scenario("disturbance-step", f"{DISTURBANCE:g} N m torque on the antenna from {DISTURBANCE_AT:g} s "
                    f"(rising over {DISTURBANCE_RISE:g} s), position command 0", 12.0, POSITION_INPUT,
                    lambda t: np.zeros_like(np.asarray(t, float)), extra={"Plant.disturbance_torque": (torque, column)})


WIND_GUSTS_SKIP = 10.0
"""s: the start of the wind-gusts scenario's RMS and peak servo error: the wind sets in at t = 0 with its
mean torque, a step the loops take a few seconds to settle from (docs/LQG.md takes the same window)."""
WIND_GUSTS_STOP = 60.0   # s: "the antenna holds a position for 60 s in gusts" (issue 12)
WIND_TORQUE_INPUT = "Plant.disturbance_torque"


def wind_gusts():
    """The position command held at 0 for 60 s while the Wind's gusts act on the antenna."""
    return Scenario("wind-gusts", f"position held at 0 in the Wind's gusts (Wind.mean_speed, Wind.seed), RMS and "
                    f"peak servo error after {WIND_GUSTS_SKIP:g} s", WIND_GUSTS_STOP, POSITION_INPUT,
                    lambda t: np.zeros_like(np.asarray(t, float)), wind=True, error_window=WIND_GUSTS_SKIP)


class WindTorque:
    """``Plant.disturbance_torque`` from the Wind core (components.cores.wind) as a driven input: at each time the
    master asks for, the torque of the 5 ms sample it lies in, held between samples as the Wind FMU holds
    it, so that any communication step gives the FMU's numbers. The master asks chunk by chunk, forward
    in time; a time before the core's sample restarts the core (a new run)."""

    def __init__(self, params=None):
        self.params = dict(params or {})
        try:
            self.core = Wind(**self.params)
        except ValueError as err:           # values that fit their ranges but not each other
            raise ScenarioError(f"wind-gusts: {err}") from None

    def source(self):
        """The core and its values (SI, with the defaults), for a result's sidecar."""
        return {"core": "components.cores.wind.Wind", "parameters": dict(self.core.p)}

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty(t.shape)
        core = self.core
        for i, x in enumerate(t):
            k = math.floor((x + time_tolerance(x)) / SAMPLE_TIME)
            if k < core.k:
                core.reset()
            while core.k < k:
                core.advance()
            out[i] = core.output_values()[0]
        return out


def bind(scenario, components, params=None):
    """The scenario as it runs on a package of ``components`` (names), and the parameter values
    ({component: {name: SI value}}) that go to the package's FMUs.

    A scenario in the Wind's gusts on a package without a Wind FMU drives ``Plant.disturbance_torque``
    from the Wind core with the Wind values of ``params`` (taken out of them: the package has no Wind
    to set them on). A scenario that drives the rate loop (``RateLoop.rate_command``, its link from the
    position controller cut) drives the package's rate controller, LQGRateLoop in place of RateLoop.
    Raises ScenarioError when the package lacks a component the scenario needs.
    """
    params = {c: dict(v) for c, v in (params or {}).items()}
    components = list(components)
    if scenario.wind and "Wind" not in components:
        if "Plant" not in components:
            raise ScenarioError(f"scenario {scenario.name!r} puts the Wind's torque on Plant.disturbance_torque, but "
                                f"the package has no Plant; its components: {', '.join(components)}")
        column = (WIND_TORQUE_INPUT, "N.m", "N.m", 1.0, "Wind gust torque on the antenna (the Wind core, driven: "
                                                         "the package has no Wind FMU)")
        scenario = replace(scenario, extra={**scenario.extra, WIND_TORQUE_INPUT: (WindTorque(params.pop("Wind", {})),
                                                                                  column)},
                           description=scenario.description + "; the gusts from the Wind core, driven (the package "
                                                              "has no Wind FMU)")
    if RATE_OPEN in scenario.disconnect and RATE_OPEN.target not in components:
        try:
            cut = rate_cut(components)
        except ScenarioError as err:
            raise ScenarioError(f"scenario {scenario.name!r}: {err}") from None
        scenario = replace(scenario, disconnect=tuple(cut if c == RATE_OPEN else c for c in scenario.disconnect),
                           input=f"{cut.target}.{cut.input}" if scenario.input == RATE_INPUT else scenario.input)
    return scenario, params


RATE_CONTROLLERS = ("RateLoop", "LQGRateLoop")
"""The rate controllers a package may hold (the same ports): the paper's proportional one, or the LQG."""


def rate_cut(components):
    """The link to cut to drive the rate loop of a package of ``components`` alone (components.cores.wiring's
    RATE_OPEN or LQG_RATE_OPEN: the position controller's rate command into its rate controller)."""
    rate = [c for c in RATE_CONTROLLERS if c in components]
    if len(rate) != 1:
        raise ScenarioError(f"driving the rate loop needs one rate controller ({' or '.join(RATE_CONTROLLERS)}) in "
                            f"the package; its components: {', '.join(components)}")
    return wiring.Link(RATE_OPEN.source, RATE_OPEN.output, rate[0], RATE_OPEN.input)


SCENARIOS = {
    "small-step": lambda: step("small-step", 0.02, 3.0, "0.02 deg position step (Fig. 13a)"),
    "large-step": lambda: step("large-step", 10.0, 20.0, "10 deg position step (Fig. 13b)"),
    "rate-offset-5": lambda: ramp("rate-offset-5", 5.0, 10.0, "5 mdeg/s rate offset (Fig. 14a)"),
    "rate-offset-100": lambda: ramp("rate-offset-100", 100.0, 10.0, "100 mdeg/s rate offset (Fig. 14b)"),
    "small-step-no-cpp": lambda: without_cpp(SCENARIOS["small-step"]),
    "large-step-no-cpp": lambda: without_cpp(SCENARIOS["large-step"]),
    "disturbance-step": disturbance_step,
    "wind-gusts": wind_gusts,
}


def get(name):
    try:
        return SCENARIOS[name]()
    except KeyError:
        raise ScenarioError(f"unknown scenario {name!r}; allowed: {', '.join(SCENARIOS)}, command FILE.csv") from None


def from_csv(path, progress=None):
    """A position command from a command file of time (s), value (deg) rows (orchestrator.engine.command_file);
    ``progress(bytes read, bytes)`` for a read that takes more than a second."""
    path = Path(path)
    times, values = command_file.read(path, progress=progress)
    stop = max(SAMPLE_TIME, round(times[-1] / SAMPLE_TIME) * SAMPLE_TIME)
    return Scenario(f"command-{path.stem}", f"position command from {path.name}", stop, POSITION_INPUT,
                    command_file.signal(times, values), too_short=command_file.too_short(times, path))
