"""A sweep's specification: a spec file (TOML) and command-line options -> a checked plan.

``build(spec)`` checks everything before anything runs and returns (plan, runs, fixed):
what every run does (the scenario's samples, or the frequencies of a frequency response),
each run's values ({"Component.param": value in the unit ``testbed list`` shows}) and the
values every run shares ({component: {name: SI value}}).

A value that cannot be used is a one-line error naming where it came from (the spec
file and its key, or the command-line option as given), the value and what is
allowed: ``InputFileError`` for a spec file, ``UsageError`` for an option.
"""

import hashlib
import itertools
import json
import math
from pathlib import Path

import numpy as np

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.parameters import COMPONENTS, SAMPLE_TIME, from_display, number, to_display
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.engine.errors import InputFileError, UsageError
from antenna_testbed.orchestrator.studies import scenarios

H = SAMPLE_TIME
METRICS = ["settling_time_s", "overshoot", "peak_rate_deg_s", "peak_acceleration_deg_s2",
           "steady_state_error_deg", "steady_state_error_max_deg", "bandwidth_hz"]
FREQUENCY_RESPONSE = "frequency-response"
MASTERS = ("gauss-seidel", "jacobi")
MAX_RUNS = 100_000
MAX_STOP_TIME = 86_400.0
"""Seconds a sweep's run may simulate at most (a day: 17 million samples, whose inputs a run computes
whole before it starts)."""
SPEC_KEYS = ("name", "scenario", "command_file", "stop_time", "master", "set", "grid", "random",
             "frequency_response")
RANDOM_KEYS = ("samples", "seed", "parameters")
FREQUENCY_KEYS = ("loop", "frequencies_hz", "amplitude", "discard", "periods")
GRID_FORMS = "a list of values, or {start, stop, num}"
RANDOM_FORMS = "{min, max}, {min, max, log = true} or {values = [...]}"


class Source:
    """Where values come from, for messages: a spec file (InputFileError) or an option (UsageError)."""

    def __init__(self, where, kind=InputFileError):
        self.where, self.kind = where, kind

    def error(self, text):
        return self.kind(f"{self.where}: {text}")


def scenario_names():
    return f"{', '.join(scenarios.SCENARIOS)}, command, {FREQUENCY_RESPONSE}"


# ------------------------------------------------------------------ parameter values
def parameter(key, src):
    """"Component.param" -> (component, name, table entry)."""
    if not isinstance(key, str) or key.count(".") != 1 or not all(key.split(".")):
        raise src.error(f"{key!r} is not COMPONENT.PARAM; allowed: e.g. RateLoop.k_rate ('testbed list' "
                        "shows them all)")
    comp, name = key.split(".")
    if comp not in COMPONENTS:
        raise src.error(f"unknown component {comp!r} in {key!r}; allowed: {', '.join(COMPONENTS)}")
    table = parameters.table(comp)
    if name not in table:
        raise src.error(f"unknown parameter {name!r} of {comp}; allowed: {', '.join(table)}")
    return comp, name, table[name]


def allowed(p):
    """What a parameter takes, in its display unit."""
    if p.kind == "Boolean":
        return "true or false"
    shown = lambda v: f"{to_display(v, p.unit, p.display_unit):g}"
    unit = p.display_unit or p.unit
    whole = "whole numbers" if p.kind == "Integer" else "numbers"
    return f"{whole} from {shown(p.min)} to {shown(p.max)} {unit}"


def display_value(key, raw, src):
    """A value as given (a TOML number or Boolean, or command-line text), in the unit ``testbed list``
    shows -> the same value typed (float, int or bool), checked against the parameter table."""
    comp, name, p = parameter(key, src)
    value = raw
    if p.kind != "Boolean":
        if isinstance(raw, bool) or not isinstance(raw, (int, float, str)):
            raise src.error(f"{key} = {raw!r} is not a number; allowed: {allowed(p)}")
        try:
            value = number(raw)
        except ValueError:
            raise src.error(f"{key} = {raw!r} is not a number; allowed: {allowed(p)}") from None
        if p.kind == "Integer" and value.is_integer():
            value = int(value)
    elif not isinstance(raw, (bool, int, float, str)):
        raise src.error(f"{key} = {raw!r} is not a Boolean; allowed: true or false")
    try:
        checked = parameters.check(comp, name, from_display(value, p.unit, p.display_unit)
                                   if p.kind == "Real" else value)
    except parameters.ParameterError as err:
        raise src.error(f"{err}" if "allowed" in str(err) else f"{err}; allowed: {allowed(p)}") from None
    return value if p.kind == "Real" else checked


def to_si(values):
    """{"Component.param": checked display value} -> {component: {name: SI value}}."""
    out = {}
    for key, value in values.items():
        comp, name = key.split(".")
        p = parameters.table(comp)[name]
        out.setdefault(comp, {})[name] = from_display(value, p.unit, p.display_unit) if p.kind == "Real" else value
    return out


def _finite(raw):
    """True for an int or a float (not a bool) that a float holds, finite."""
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        return False
    try:
        return math.isfinite(raw)
    except OverflowError:          # an int of more than 308 digits
        return False


def _number(raw, what, src, positive=False, minimum=None, maximum=None):
    if not _finite(raw):
        raise src.error(f"{what} = {_short(raw)} is not a finite number; allowed: "
                        + ("a positive number" if positive else "a number"))
    if positive and raw <= 0 or minimum is not None and raw < minimum or maximum is not None and raw > maximum:
        span = (f"{minimum:g} to {maximum:g}" if minimum is not None and maximum is not None else
                f"{minimum:g} or more" if minimum is not None else "a positive number")
        raise src.error(f"{what} = {raw!r} is not allowed; allowed: {span}")
    return float(raw)


def _whole(raw, what, src, minimum):
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or \
            isinstance(raw, float) and not raw.is_integer():         # (an int of any size is whole)
        raise src.error(f"{what} = {_short(raw)} is not a whole number; allowed: a whole number, {minimum} or more")
    if raw < minimum:
        raise src.error(f"{what} = {_short(raw)} is not allowed; allowed: a whole number, {minimum} or more")
    return int(raw)


def _key(name):
    """A key as a message shows it: as written, or quoted when it holds what would break the line."""
    text = str(name)
    return text if text.isprintable() and text.strip() == text and text else repr(text)


def _short(raw):
    """A value as a message shows it: an int of hundreds of digits by its size."""
    if isinstance(raw, int) and not isinstance(raw, bool) and abs(raw) >= 10**30:
        return f"{'-' if raw < 0 else ''}(an integer of {len(str(abs(raw)))} digits)"
    return repr(raw)


# ------------------------------------------------------------------ grid and random axes
def grid_axis(key, spec, src):
    """A grid axis (a list of values or {start, stop, num}) -> its checked display values."""
    parameter(key, src)
    if isinstance(spec, (list, tuple)):
        if not spec:
            raise src.error(f"grid {key} has no values; allowed: {GRID_FORMS}")
        return [display_value(key, v, src) for v in spec]
    if not isinstance(spec, dict) or set(spec) != {"start", "stop", "num"}:
        raise src.error(f"grid {key} = {spec!r} is not allowed; allowed: {GRID_FORMS}")
    start = _number(spec["start"], f"grid {key} start", src)
    stop = _number(spec["stop"], f"grid {key} stop", src)
    num = _whole(spec["num"], f"grid {key} num", src, 1)
    if num == 1 and start != stop:
        raise src.error(f"grid {key}: num = 1 with start {start:g} != stop {stop:g}; allowed: num 2 or more, "
                        "or start = stop")
    if num > MAX_RUNS:
        raise src.error(f"grid {key}: num = {_short(num)} is not allowed; allowed: 1 to {MAX_RUNS}")
    return [display_value(key, v, src) for v in np.linspace(start, stop, num).tolist()]


def random_axis(key, spec, src):
    """A random parameter ({min, max[, log]} or {values}) -> checked {"min", "max", "log"} or {"values"}."""
    comp, name, p = parameter(key, src)
    if isinstance(spec, dict) and set(spec) == {"values"}:
        if not isinstance(spec["values"], (list, tuple)) or not spec["values"]:
            raise src.error(f"random {key} values = {spec['values']!r} is not allowed; allowed: a list of "
                            "one or more values")
        return {"values": [display_value(key, v, src) for v in spec["values"]]}
    if not isinstance(spec, dict) or not ({"min", "max"} <= set(spec) <= {"min", "max", "log"}):
        raise src.error(f"random {key} = {spec!r} is not allowed; allowed: {RANDOM_FORMS}")
    if p.kind != "Real":
        raise src.error(f"random {key} = {spec!r}: {key} is {p.kind}; allowed for it: {{values = [...]}}")
    lo, hi = (_number(spec[k], f"random {key} {k}", src) for k in ("min", "max"))
    log = spec.get("log", False)
    if not isinstance(log, bool):
        raise src.error(f"random {key} log = {log!r} is not allowed; allowed: true or false")
    if lo > hi:
        raise src.error(f"random {key}: min {lo:g} > max {hi:g}; allowed: min <= max")
    if log and lo <= 0:
        raise src.error(f"random {key}: log = true with min {lo:g}; allowed: min > 0")
    display_value(key, lo, src)
    display_value(key, hi, src)
    return {"min": lo, "max": hi, "log": log}


def draw(axis, rng, n):
    if "values" in axis:
        return [axis["values"][i] for i in rng.integers(0, len(axis["values"]), n)]
    if axis["log"]:
        return np.exp(rng.uniform(math.log(axis["min"]), math.log(axis["max"]), n)).tolist()
    return rng.uniform(axis["min"], axis["max"], n).tolist()


def _grid_runs(grid, src):
    if not isinstance(grid, dict) or not grid:
        raise src.error(f"grid = {grid!r} is not allowed; allowed: a table of parameters, each {GRID_FORMS}")
    keys = list(grid)
    axes = [grid_axis(k, grid[k], src) for k in keys]
    count = math.prod(len(a) for a in axes)
    if count > MAX_RUNS:
        raise src.error(f"the grid has {count} runs ({' x '.join(str(len(a)) for a in axes)}); allowed: "
                        f"at most {MAX_RUNS}")
    return [dict(zip(keys, combo)) for combo in itertools.product(*axes)]


def _random_runs(rnd, src):
    if not isinstance(rnd, dict):
        raise src.error(f"random = {rnd!r} is not allowed; allowed: a table with samples, seed, parameters")
    unknown = sorted(set(rnd) - set(RANDOM_KEYS))
    if unknown:
        raise src.error(f"random: unknown key(s) {', '.join(map(_key, unknown))}; allowed: {', '.join(RANDOM_KEYS)}")
    params = rnd.get("parameters")
    if not isinstance(params, dict) or not params:
        raise src.error(f"random parameters = {params!r} is not allowed; allowed: a table of one or more "
                        f"parameters (or --random), each {RANDOM_FORMS}")
    if "samples" not in rnd:
        raise src.error("random: samples missing; allowed: a whole number of draws, 1 or more (--samples)")
    n = _whole(rnd["samples"], "samples", src, 1)
    if n > MAX_RUNS:
        raise src.error(f"samples = {_short(n)} is not allowed; allowed: 1 to {MAX_RUNS}")
    seed = _whole(rnd.get("seed", 0), "seed", src, 0)
    axes = {k: random_axis(k, v, src) for k, v in params.items()}
    rng = np.random.default_rng(seed)
    drawn = {k: draw(a, rng, n) for k, a in axes.items()}
    return [{k: drawn[k][i] for k in axes} for i in range(n)]


# ------------------------------------------------------------------ the plan
def frequency_plan(fr, src):
    """The frequency_response table -> the frequencies, amplitude (SI) and timing of each run."""
    if not isinstance(fr, dict):
        raise src.error(f"frequency_response = {fr!r} is not allowed; allowed: a table of "
                        f"{', '.join(FREQUENCY_KEYS)}")
    unknown = sorted(set(fr) - set(FREQUENCY_KEYS))
    if unknown:
        raise src.error(f"frequency_response: unknown key(s) {', '.join(map(_key, unknown))}; allowed: "
                        f"{', '.join(FREQUENCY_KEYS)}")
    loop = fr.get("loop", "position")
    if loop not in ("position", "rate"):
        raise src.error(f"frequency_response loop = {loop!r} is not allowed; allowed: position, rate")
    nyquist = 0.5 / H
    freqs = fr.get("frequencies_hz", [0.5, 1, 2, 4, 8, 12, 16, 20, 30] if loop == "position"
                   else [1, 5, 10, 20, 40, 60, 70, 80, 90])
    what = "frequencies_hz = " + ("[" + ", ".join(map(_short, freqs)) + "]" if isinstance(freqs, list) else _short(freqs))
    if not isinstance(freqs, (list, tuple)) or not freqs or \
            not all(_finite(f) for f in freqs):
        raise src.error(f"{what} is not allowed; allowed: a list of frequencies, Hz")
    freqs = sorted(float(f) for f in freqs)
    if not all(0 < f < nyquist for f in freqs) or len(set(freqs)) != len(freqs):
        raise src.error(f"{what} is not allowed; allowed: distinct frequencies between 0 and {nyquist:g} Hz")
    # defaults as `testbed reproduce` measures: below every limiter (with the ideal encoder)
    amplitude = _number(fr.get("amplitude", 1e-6 if loop == "position" else 0.01), "frequency_response amplitude",
                        src, positive=True)
    discard = _number(fr.get("discard", 2.0 if loop == "position" else 0.5), "frequency_response discard", src,
                      minimum=0.0)
    periods = _whole(fr.get("periods", 4), "frequency_response periods", src, 1)
    return {"kind": "frequency", "scenario": f"{FREQUENCY_RESPONSE}-{loop}", "loop": loop, "freqs": freqs,
            "amplitude": amplitude * DEG, "discard": discard, "periods": periods}


def time_plan(spec, src):
    """A scenario of ``testbed list`` or a command file -> its samples over the stop time."""
    name = spec.get("scenario")
    if name == "command":
        if not spec.get("command_file"):
            raise src.error("scenario command needs a command file; allowed: --command-file FILE or "
                            "command_file = \"FILE\"")
        if not isinstance(spec["command_file"], str):
            raise src.error(f"command_file = {spec['command_file']!r} is not allowed; allowed: a file name")
        s = scenarios.from_csv(spec["command_file"])
    else:
        s = scenarios.get(name)
    if s.wind:
        raise src.error(f"scenario = {name!r} is not allowed in a sweep: a sweep runs testbed.ssp, which has no Wind "
                        f"FMU, with one set of inputs for all its runs, so it cannot vary the wind; allowed: the "
                        f"other scenarios (run wind-gusts with 'testbed run wind-gusts --system "
                        f"fmus/testbed-wind.ssp --set Wind.seed=...', or api.run in a loop)")
    stop = spec.get("stop_time")
    stop = s.stop_time if stop is None else _number(stop, "stop_time", src, minimum=H, maximum=MAX_STOP_TIME)
    if stop > MAX_STOP_TIME:
        raise src.error(f"stop_time = {stop:g} is not allowed; allowed: {H:g} to {MAX_STOP_TIME:g} s")
    if spec.get("stop_time") is not None and not whole_steps(stop):
        raise src.error(_off_the_step("stop_time =", stop))
    t = np.arange(int(round(stop / H)) + 1) * H
    inputs = {key: np.asarray(signal(t), dtype=float) for key, signal in s.inputs().items()}
    # the scenario's own parameter values (e.g. the CPP off) under the sweep's fixed and run values
    return {"kind": "time", "scenario": s.name, "input": s.input, "inputs": inputs, "columns": s.columns(),
            "params": {c: dict(v) for c, v in s.params.items()}, "disconnect": [list(c) for c in s.disconnect],
            "stop": float((len(t) - 1) * H), "samples": inputs[s.input], "step": s.step}


def whole_steps(stop):
    """True when ``stop`` (s) is a whole number of 5 ms steps, as a run's master takes it
    (orchestrator.engine.master.record._steps): a sweep's runs stop on the step, and its table
    records the stop time they ran to."""
    n = round(stop / H)
    return n >= 1 and abs(n * H - stop) <= 1e-9 * max(1.0, stop)


def _off_the_step(what, stop):
    return (f"{what} {stop!r} s must be a positive whole multiple of the {H:g} s step; allowed: {H:g} to "
            f"{MAX_STOP_TIME:g} s")


def check_name(name, src):
    """A sweep's name is the stem of its files in the results folder."""
    if not isinstance(name, str) or not name or "/" in name or "\\" in name or "\0" in name \
            or name.startswith("."):
        raise src.error(f"name = {name!r} is not allowed; allowed: a file name without '/', not starting with '.'")
    return name


def build(spec, where="sweep spec"):
    """Check a spec; returns (plan, runs, fixed). ``where`` names the spec in messages (its file)."""
    src = Source(where)
    if not isinstance(spec, dict):
        raise src.error(f"{spec!r} is not a table; allowed: a table of {', '.join(SPEC_KEYS)}")
    unknown = sorted(set(spec) - set(SPEC_KEYS))
    if unknown:
        raise src.error(f"unknown key(s) {', '.join(map(_key, unknown))}; allowed: {', '.join(SPEC_KEYS)}")
    name = spec.get("scenario")
    if not name:
        raise src.error(f"no scenario; allowed: --scenario or scenario = ..., one of {scenario_names()}")
    if not isinstance(name, str) or name not in (*scenarios.SCENARIOS, "command", FREQUENCY_RESPONSE):
        raise src.error(f"scenario = {name!r} is not allowed; allowed: {scenario_names()}")
    master = spec.get("master", "gauss-seidel")
    if master not in MASTERS:
        raise src.error(f"master = {master!r} is not allowed; allowed: {', '.join(MASTERS)}")
    if spec.get("name") is not None:
        check_name(spec["name"], src)
    fixed_values = spec.get("set") or {}
    if not isinstance(fixed_values, dict):
        raise src.error(f"set = {fixed_values!r} is not allowed; allowed: a table of \"Component.param\" = value")
    fixed = to_si({k: display_value(k, v, src) for k, v in fixed_values.items()})
    if name == FREQUENCY_RESPONSE:
        plan = frequency_plan(spec.get("frequency_response") or {}, src)
    else:
        if spec.get("frequency_response"):
            raise src.error(f"frequency_response given with scenario {name!r}; allowed: only with scenario "
                            f"{FREQUENCY_RESPONSE}")
        plan = time_plan(spec, src)
    plan["master"] = master
    grid, rnd = spec.get("grid"), spec.get("random")
    if grid and rnd:
        raise src.error("both a grid and a random sample; allowed: one of them")
    if grid:
        runs = _grid_runs(grid, src)
    elif rnd:
        runs = _random_runs(rnd, src)
    else:
        raise src.error("nothing to sweep; allowed: a [grid] or [random] table, or --grid / --random")
    swept = {k.strip() for k in runs[0]} if runs else set()
    both = sorted(k.strip() for k in fixed_values if k.strip() in swept)
    if both:
        raise src.error(f"{', '.join(both)}: both a fixed value (set, --set) and swept ({'grid' if grid else 'random'}); "
                        f"allowed: one of them, since the runs would run the swept values and record the fixed one")
    return plan, runs, fixed


def _canonical(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"{type(x).__name__} in a sweep plan")


def spec_hash(plan, runs, fixed):
    """What identifies a sweep's runs: the plan (every input sample), each run's values, the fixed values."""
    text = json.dumps({"plan": plan, "runs": runs, "fixed": fixed}, sort_keys=True, default=_canonical)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ------------------------------------------------------------------ the spec file
def load_spec(path):
    """A spec file -> its table (command_file resolved against the file's folder)."""
    try:
        import tomllib
    except ModuleNotFoundError:      # Python 3.10
        import tomli as tomllib
    path = Path(path)
    src = Source(f"sweep spec {path}")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise src.error("no such file; allowed: a TOML file (see testbed sweep --help)") from None
    except IsADirectoryError:
        raise src.error("is a folder; allowed: a TOML file") from None
    except OSError as err:
        raise src.error(f"cannot be read ({err.strerror or err})") from None
    try:
        spec = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise src.error("is not UTF-8 text; allowed: a TOML file") from None
    except tomllib.TOMLDecodeError as err:
        raise src.error(f"is not valid TOML ({' '.join(str(err).split())})") from None
    except RecursionError:            # arrays or tables nested thousands deep
        raise src.error("is nested too deep to be read; allowed: a TOML file of the keys testbed sweep "
                        "--help lists") from None
    if isinstance(spec.get("command_file"), str):
        if "\0" in spec["command_file"]:
            raise src.error(f"command_file = {spec['command_file']!r} holds a NUL character; allowed: a file name")
        spec["command_file"] = str((path.parent / spec["command_file"]).resolve())
    return spec


# ------------------------------------------------------------------ the command line
def _option(option, item, forms):
    """``--grid KEY=TEXT`` -> (Source naming the option as given, key, text)."""
    src = Source(f"{option} {item!r}", UsageError)
    if "=" not in item:
        raise src.error(f"expected {forms}")
    key, text = item.split("=", 1)
    parameter(key.strip(), src)
    return src, key.strip(), text.strip()


def _text_number(text, what, src):
    try:
        x = number(text)
    except ValueError:
        raise src.error(f"{what} {text!r} is not a number; allowed: a finite number") from None
    if not math.isfinite(x):
        raise src.error(f"{what} {text!r} is not finite; allowed: a finite number")
    return x


def _text_list(text, src):
    values = [v.strip() for v in text.split(",")]
    if not text or any(v == "" for v in values):
        raise src.error(f"{text!r} is not a list of values; allowed: V1,V2,... (no empty values)")
    return values


def grid_option(item):
    """``--grid KEY=V1,V2,...`` or ``--grid KEY=START:STOP:NUM`` -> (key, checked display values)."""
    forms = "COMPONENT.PARAM=V1,V2,... or COMPONENT.PARAM=START:STOP:NUM"
    src, key, text = _option("--grid", item, forms)
    if ":" not in text:
        return key, grid_axis(key, _text_list(text, src), src)
    parts = text.split(":")
    if len(parts) != 3:
        raise src.error(f"{text!r} is not START:STOP:NUM; allowed: {forms}")
    start, stop = (_text_number(p, w, src) for p, w in zip(parts[:2], ("START", "STOP")))
    try:
        num = int(parts[2])
    except ValueError:
        raise src.error(f"NUM {parts[2]!r} is not a whole number; allowed: a whole number, 1 or more") from None
    return key, grid_axis(key, {"start": start, "stop": stop, "num": num}, src)


def random_option(item):
    """``--random KEY=MIN:MAX[:log]`` or ``--random KEY=V1,V2,...`` (a choice) -> (key, checked axis)."""
    forms = "COMPONENT.PARAM=MIN:MAX, COMPONENT.PARAM=MIN:MAX:log or COMPONENT.PARAM=V1,V2,... (a choice)"
    src, key, text = _option("--random", item, forms)
    if ":" not in text:
        return key, random_axis(key, {"values": _text_list(text, src)}, src)
    parts = text.split(":")
    if len(parts) not in (2, 3) or len(parts) == 3 and parts[2] != "log":
        raise src.error(f"{text!r} is not MIN:MAX or MIN:MAX:log; allowed: {forms}")
    lo, hi = (_text_number(p, w, src) for p, w in zip(parts[:2], ("MIN", "MAX")))
    return key, random_axis(key, {"min": lo, "max": hi, "log": len(parts) == 3}, src)


def frequencies_option(text):
    src = Source(f"--frequencies {text!r}", UsageError)
    return [_text_number(v, "frequency", src) for v in _text_list(text, src)]


def _sweep_options(args, spec, src):
    """--grid, --random, --samples and --seed laid over the spec's [grid] or [random]."""
    if args.grid:
        if spec.get("random"):
            raise UsageError(f"--grid: {src.where} has a [random] sample; allowed: --grid with a spec without "
                             "one (a sweep is a grid or a random sample)")
        grid = dict(spec.get("grid") or {})
        for item in args.grid:
            key, values = grid_option(item)
            grid[key] = values
        spec["grid"] = grid
    if args.random or args.samples is not None or args.seed is not None:
        if spec.get("grid"):
            option = "--random" if args.random else ("--samples" if args.samples is not None else "--seed")
            raise UsageError(f"{option}: the sweep has a grid ({'--grid' if args.grid else src.where}); allowed: "
                             "a grid or a random sample, not both")
        rnd = dict(spec.get("random") or {})
        params = dict(rnd.get("parameters") or {})
        for item in args.random or []:
            key, axis = random_option(item)
            params[key] = axis
        rnd["parameters"] = params
        for option, key in (("--samples", "samples"), ("--seed", "seed")):
            value = getattr(args, key)
            if value is not None:
                lowest = 1 if key == "samples" else 0
                if value < lowest:
                    raise UsageError(f"{option} {value} is not allowed; allowed: a whole number, {lowest} or more")
                rnd[key] = value
        spec["random"] = rnd


def spec_from_args(args):
    """The spec file (if any) with the command-line options laid over it -> (spec, where).

    Each option's values are checked here, so that an error names the option as given;
    ``where`` names the spec file for the errors of what comes from it.
    """
    spec = load_spec(args.spec) if args.spec else {}
    where = f"sweep spec {args.spec}" if args.spec else "the command line"
    src = Source(where)
    if args.scenario is not None:
        if args.scenario not in (*scenarios.SCENARIOS, "command", FREQUENCY_RESPONSE):
            raise UsageError(f"--scenario {args.scenario!r} is not allowed; allowed: {scenario_names()}")
        spec["scenario"] = args.scenario
    if args.stop_time is not None:
        if not (math.isfinite(args.stop_time) and H <= args.stop_time <= MAX_STOP_TIME):
            raise UsageError(f"--stop-time {args.stop_time:g} is not allowed; allowed: {H:g} to {MAX_STOP_TIME:g} s")
        if not whole_steps(args.stop_time):
            raise UsageError(_off_the_step("--stop-time", args.stop_time))
        spec["stop_time"] = args.stop_time
    for option in ("master", "name"):
        if getattr(args, option) is not None:
            spec[option] = getattr(args, option)
    if args.name is not None:
        check_name(args.name, Source("--name", UsageError))
    if args.command_file:
        if "\0" in args.command_file:
            raise UsageError(f"--command-file {args.command_file!r} holds a NUL character; allowed: a file name")
        spec["command_file"] = str(Path(args.command_file).resolve())
    if args.set:
        fixed = dict(spec.get("set") or {})
        for item in args.set:
            s, key, text = _option("--set", item, "COMPONENT.PARAM=VALUE")
            fixed[key] = display_value(key, text, s)
        spec["set"] = fixed
    _sweep_options(args, spec, src)
    fr = dict(spec.get("frequency_response") or {})
    if args.loop is not None:
        fr["loop"] = args.loop
    if args.frequencies is not None:
        fr["frequencies_hz"] = frequencies_option(args.frequencies)
    if args.amplitude is not None:
        if not (math.isfinite(args.amplitude) and args.amplitude > 0):
            raise UsageError(f"--amplitude {args.amplitude:g} is not allowed; allowed: a positive number")
        fr["amplitude"] = args.amplitude
    if fr:
        spec["frequency_response"] = fr
    return spec, where
