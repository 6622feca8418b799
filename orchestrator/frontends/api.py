"""The Python API for scripted runs: what the ``testbed`` command does, as functions.

    from antenna_testbed import api

    run = api.run("small-step", params={"Plant.encoder_resolution": 0.0})
    run.figures()                      # [(label, value, unit), ...]: settling, overshoot, peaks
    df = run.to_dataframe()            # time in s, angles in deg: the columns of a result CSV
    run.save("results/runs")           # <name>.csv and <name>.json, nothing overwritten

    bode = api.frequency_response("position", [1, 4, 16, 40, 60], amplitude_deg=1e-6,
                                  params={"Plant.encoder_resolution": 0.0})
    bode.bandwidth_hz, bode.to_dataframe(), bode.plot("bode.png")

    table = api.sweep({"scenario": "large-step", "grid": {"PositionController.v_max": [0.8, 1.4]}})

Parameter values are SI (radians, rad/s), either flat (``{"RateLoop.k_rate": 0.3}``) or per
component (``{"RateLoop": {"k_rate": 0.3}}``), over the scenario's own values; the names and
ranges are those of ``testbed list`` (``components.cores.parameters``). A scenario is a name of
``testbed list``, a ``Scenario``, a command file (time s, value deg), or ``api.command(t, deg)``.
Errors are ``orchestrator.engine.errors.TestbedError`` (and ``components.cores.parameters.ParameterError``)
with a message that names the bad value and what is allowed.
"""

import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.parameters import SAMPLE_TIME
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.engine import command_file, export, interrupts, options
from antenna_testbed.orchestrator.engine.errors import DivergenceError, RunStopped, UsageError
from antenna_testbed.orchestrator.engine.master import Master, Result
from antenna_testbed.orchestrator.engine.options import guards_for
from antenna_testbed.orchestrator.engine.system import read_ssp
from antenna_testbed.orchestrator.frontends.sweeps import Sweep, load_spec
from antenna_testbed.orchestrator.studies import analysis, figures, frequency, scenarios

DEFAULT_SYSTEM = Path("fmus") / "testbed.ssp"
MASTERS = ("gauss-seidel", "jacobi")
KEEP_ALL_LIMIT = 200_000
"""Samples of a streamed run kept in memory as well (1000 s at 5 ms, 30 MB); a longer run is in
its file only, and its figures are computed as it streams (orchestrator.studies.figures.FigureStream)."""


class _Tee:
    """A sink that passes every chunk on, works out the run's figures as they pass, and keeps the
    samples of a run up to KEEP_ALL_LIMIT long."""

    def __init__(self, sink, figures_stream, n):
        self.sink, self.stream, self.keep = sink, figures_stream, n <= KEEP_ALL_LIMIT
        self.time, self.data, self.driven = [], [], []

    def write(self, time, data, driven):
        self.sink.write(time, data, driven)
        self.stream.write(time, data, driven)
        if self.keep:
            self.time.append(np.array(time))
            self.data.append(np.array(data))
            self.driven.append({k: np.array(v) for k, v in driven.items()})

    def result(self, settings, columns, meta):
        """A master Result of the kept samples (None for a run too long to keep them)."""
        if not self.keep or not self.time:
            return None
        inputs = {k: np.concatenate([d[k] for d in self.driven]) for k in self.driven[0]}
        return Result(np.concatenate(self.time), np.concatenate(self.data), list(columns), dict(meta), settings,
                      inputs)


def _shown(value):
    """A value as a message shows it, on one line: its repr, an integer of hundreds of digits by its
    size, a long repr cut short."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool) and abs(int(value)) >= 10**30:
        return f"{'-' if value < 0 else ''}(an integer of {len(str(abs(int(value))))} digits)"
    text = repr(value).replace("\n", "\\n")
    return text if len(text) <= 100 else text[:97] + "..."


def _real(value):
    """``value`` as a float when it is a real number (an int, a float, a NumPy scalar, a Fraction), else
    None: a bool is no number of seconds, a text no number at all."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return None
    try:
        if isinstance(value, np.floating) and value.dtype.itemsize < 8:
            return float(str(value))     # np.float32(0.1) is the 0.1 it was written as, not 0.10000000149
        return float(value)
    except (OverflowError, TypeError, ValueError):      # an integer past a float's range
        return None


def _whole(value):
    """``value`` as an int when it is a whole number (an int, a NumPy integer, a float such as 4.0), else None."""
    x = _real(value)
    return int(x) if x is not None and math.isfinite(x) and x.is_integer() else None


def _path(value, what, allowed):
    """``value`` as a Path when it is one (a str or an os.PathLike of a str); UsageError naming ``what``
    otherwise (bytes, a number, a text with a NUL)."""
    if isinstance(value, (str, os.PathLike)):
        try:
            text = os.fspath(value)
        except TypeError:
            text = None
        if isinstance(text, str) and "\0" not in text:
            return Path(text)
    raise UsageError(f"{what} {_shown(value)} is not allowed; allowed: {allowed}")


def _reals(value, what, allowed):
    """A sequence of real numbers (a list, a tuple, a 1-D NumPy array) as a float array; UsageError naming
    ``what`` otherwise (a text, Booleans, a single number, complex numbers)."""
    bad = UsageError(f"{what} {_shown(value)} is not allowed; allowed: {allowed}")
    if isinstance(value, (str, bytes, Mapping)):
        raise bad
    try:
        array = np.asarray(value)
    except (TypeError, ValueError, OverflowError):     # ragged, or not a sequence numpy takes
        raise bad from None
    if array.ndim != 1:
        raise bad
    if array.dtype.kind == "O":
        floats = [_real(v) for v in array]
        if any(f is None for f in floats):
            raise bad
        return np.array(floats, dtype=float)
    if array.dtype.kind not in "iuf":                  # Booleans, texts, complex numbers, dates
        raise bad
    return array.astype(float)


PARAMS_ALLOWED = ("a dict of values in the unit testbed list shows (or with their unit: '0.8 deg/s'), {'RateLoop.k_rate': 0.3} or {'RateLoop': {'k_rate': 0.3}} (None: the "
                  "scenario's)")


def nested(params):
    """``{"RateLoop.k_rate": 0.3}`` or ``{"RateLoop": {"k_rate": 0.3}}`` -> the second form, in SI,
    checked. A value is read as everywhere (``options.value_of``): a bare number in the unit
    ``testbed list`` shows (``"PositionController.v_max": 0.8`` is 0.8 deg/s), a text with its
    unit (``"0.8 deg/s"``, ``"0.014 rad/s"``), or a pint quantity."""
    if params is None:
        return {}
    if not isinstance(params, Mapping):
        raise UsageError(f"params {_shown(params)} is not allowed; allowed: {PARAMS_ALLOWED}")
    out = {}
    for key, value in params.items():
        if isinstance(value, Mapping):
            for name, v in value.items():
                out.setdefault(key, {})[name] = v
        elif isinstance(key, str) and "." in key:
            comp, name = key.split(".", 1)
            out.setdefault(comp, {})[name] = value
        else:
            raise UsageError(f"parameter {key!r}: expected 'COMPONENT.PARAM' or COMPONENT: {{PARAM: value}}")
    for comp, values in out.items():
        for name, value in values.items():
            values[name] = options.value_of(comp, name, value)
    return out


def merged(*layers):
    """Parameter layers, later ones over earlier ones: {component: {name: value}}."""
    out = {}
    for layer in layers:
        for comp, values in (layer or {}).items():
            out.setdefault(comp, {}).update(values)
    return out


def command(times, values_deg, name="command"):
    """A position command through the points (times s, values deg), interpolated linearly
    between them and held after the last; a repeated time is a step (as in a command file)."""
    if not isinstance(name, str) or not name:
        raise UsageError(f"command name {_shown(name)} is not allowed; allowed: a text, e.g. 'late-step'")
    times = _reals(times, "command times", "a sequence of numbers, s (one per point)")
    values = _reals(values_deg, "command values", "a sequence of numbers, deg (one per time)") * DEG
    times, values = command_file.checked(times, values, where=f"command {name!r}")
    stop = max(SAMPLE_TIME, round(times[-1] / SAMPLE_TIME) * SAMPLE_TIME)
    return scenarios.Scenario(name, f"position command {name}", stop, scenarios.POSITION_INPUT,
                              command_file.signal(times, values),
                              too_short=command_file.too_short(times, f"command {name!r}"))


def scenario_of(scenario, progress=None):
    """A Scenario from a name of 'testbed list', a Scenario, or a command file (``progress`` for
    reading a long one)."""
    if isinstance(scenario, scenarios.Scenario):
        return scenario
    if isinstance(scenario, Path) or (isinstance(scenario, str) and scenario.lower().endswith(".csv")):
        return scenarios.from_csv(scenario, progress=progress)
    if isinstance(scenario, str):
        return scenarios.get(scenario)
    raise UsageError(f"scenario {scenario!r}: expected a name of 'testbed list', a Scenario or a command file")


def run_name(scenario, overrides=None, master="gauss-seidel", step_size=None, system=None):
    """The result name of a run: the scenario's, with the system package when it is not
    ``testbed.ssp`` (``wind-gusts_testbed-lqg``), the values that differ from the scenario's
    (``large-step_Backlash.mode=2``), the master and the step when not the defaults, so that
    runs of other settings never overwrite each other's files (a run with another stop time
    is refused while the earlier one exists, unless ``force``)."""
    parts = [scenario.name]
    if system is not None and Path(system).name != DEFAULT_SYSTEM.name:
        parts.append(Path(system).stem)
    for comp, values in sorted((overrides or {}).items()):
        for key, value in sorted(values.items()):
            p = parameters.table(comp)[key]
            shown = parameters.to_display(value, p.unit, p.display_unit)
            shown = str(shown).lower() if isinstance(shown, bool) else f"{shown:g}"
            parts.append(f"{comp}.{key}={shown}")
    if master != "gauss-seidel":
        parts.append(master)
    if step_size is not None and not math.isclose(step_size, SAMPLE_TIME):
        parts.append(f"h={step_size:g}")
    name = "_".join(parts)
    if len(name) > 120:                       # a long list of values: a digest keeps names apart
        import hashlib

        name = f"{scenario.name}_{len(parts) - 1}-changes-{hashlib.sha256(name.encode()).hexdigest()[:10]}"
    return name


@dataclass(repr=False)
class Run:
    """A finished run: its scenario, its SI parameter values and the master's recorded result."""

    def __repr__(self):
        """One line: the scenario, the samples, where they are (not the thousands of values)."""
        samples = self.result.settings.get("samples", len(self.result.time)) if self.result is not None else 0
        partial = " partial" if self.result is not None and "partial" in self.result.settings else ""
        where = f", {self.path}" if self.path else ""
        return f"<Run {self.name or self.scenario.name}: {self.master}, {samples}{partial} samples{where}>"

    scenario: scenarios.Scenario
    params: dict
    result: object                         # orchestrator.engine.master.Result
    master: str = "gauss-seidel"
    path: Path = None                      # where it was written, if it was
    name: str = ""

    def __post_init__(self):
        self.in_file_only = False
        self.stream = None

    @classmethod
    def streamed(cls, scenario, params, result, master, path, name, kept, stream):
        """A run whose samples went to ``path``: ``kept`` is what stayed in memory (the whole record
        of a run up to KEEP_ALL_LIMIT samples, else None), ``stream`` its figures."""
        run = cls(scenario, params, kept if kept is not None else result, master, path, name)
        run.in_file_only = kept is None
        run.stream = stream
        return run

    @property
    def time(self):
        return self.result.time

    def __getitem__(self, column):
        """A recorded variable in SI (``"Plant.antenna_position"``), or a driven input under its
        input name or its column name (``"PositionController.position_command"``)."""
        if column in self.result.inputs:
            return self.result.inputs[column]
        for key, spec in self.scenario.columns().items():
            if spec[0] == column and key in self.result.inputs:
                return self.result.inputs[key]
        return self.result[column]

    @property
    def columns(self):
        return list(self.result.columns)

    def unit(self, column):
        """(SI unit, display unit) of a column."""
        meta = self.result.meta.get(column, {})
        return meta.get("unit", ""), meta.get("display_unit") or meta.get("unit", "")

    def to_dataframe(self, display_units=True):
        """A pandas DataFrame indexed by ``time`` (s): the command, then every recorded variable,
        in degrees for angles (``display_units``) or SI; ``df.attrs["units"]`` names each unit.
        A streamed run longer than KEEP_ALL_LIMIT samples is read back from its file."""
        import pandas as pd

        if self.in_file_only:
            df = (pd.read_parquet(self.path) if self.path.suffix == ".parquet" else pd.read_csv(self.path))
            df = df.set_index("time")
            if not display_units:
                scale = {col: (factor, 0.0) for col, _, _, factor, _ in self.scenario.columns().values()}
                scale.update({col: (m.get("factor", 1.0), m.get("offset", 0.0)) for col, m in self.result.meta.items()})
                for col in df.columns:
                    factor, offset = scale.get(col, (1.0, 0.0))
                    df[col] = (df[col] - offset) / factor
            return df

        data, units = {}, {}
        spec = self.scenario.columns()
        for key, values in self.result.inputs.items():
            col, unit, disp, factor, _ = spec.get(key, (key, "", "", 1.0, ""))
            data[col] = np.asarray(values) * (factor if display_units else 1.0)
            units[col] = disp if display_units else unit
        for i, col in enumerate(self.result.columns):
            meta = self.result.meta[col]
            factor = meta.get("factor", 1.0) if display_units else 1.0
            data[col] = self.result.data[:, i] * factor
            units[col] = (meta.get("display_unit") or meta["unit"]) if display_units else meta["unit"]
        df = pd.DataFrame(data, index=pd.Index(np.round(self.result.time, 12), name="time"))
        df.attrs["units"] = units
        return df

    def figures(self):
        """[(label, value, unit), ...]: settling, overshoot, steady-state error, peaks (orchestrator.studies.figures)."""
        if self.stream is not None:
            return self.stream.figures()
        if not len(self.result.time):
            return []
        return figures.run_figures(self.result, self.scenario, self.params)

    def save(self, folder, name=None, force=False, fmt="csv"):
        """Write ``<name>.csv`` (or ``.parquet``) and ``<name>.json`` into ``folder``; an existing
        file is replaced only with ``force``. Returns the data file's path."""
        folder = _path(folder, "folder", "the path of a folder (a str or a pathlib.Path)")
        name = name or self.name or self.scenario.name
        inputs = {col: (self.result.inputs[key], unit, disp, factor, desc)
                  for key, (col, unit, disp, factor, desc) in self.scenario.columns().items()
                  if key in self.result.inputs}
        self.path = export.write_result(self.result, folder, name, force=force, inputs=inputs, fmt=fmt,
                                        extra=self.scenario.sidecar())
        return self.path


def run(scenario, params=None, *, master="gauss-seidel", stop_time=None, step_size=None, system=DEFAULT_SYSTEM,
        save_to=None, name=None, force=False, fmt="csv", progress=None, call_timeout=None):
    """Run ``scenario`` through the FMUs of ``system`` (an SSP package) and return a ``Run``.

    ``params``: values over the scenario's own, in the unit ``testbed list`` shows unless a unit
    comes with them (``{"PositionController.v_max": "0.8 deg/s"}``; ``nested``). ``master``: "gauss-seidel" (dependency
    order, the paper's loop) or "jacobi". ``stop_time``, ``step_size``, ``call_timeout``: seconds,
    any real number but a bool (NumPy's scalars and Fractions included). ``save_to``: a folder to stream the samples into
    as the run goes (``name`` default ``run_name``); a run that stops early (a diverging loop,
    an FMU's refusal, Ctrl-C) then keeps its samples, marked partial, and raises
    ``RunStopped`` (or KeyboardInterrupt) saying where they are. ``progress``: a callable
    ``(step, steps)``, e.g. ``orchestrator.engine.progress.Progress``. ``call_timeout``: seconds any
    one FMI call may take before the run ends without it (``CallTimeout``, a ``RunStopped``
    that names the FMU and the call); None, no limit.
    """
    s = scenario_of(scenario)
    if master not in MASTERS:
        raise UsageError(f"master {_shown(master)} is not allowed; allowed: {', '.join(MASTERS)}")
    # any real number is a time (NumPy's scalars, a Fraction), as a float; a bool is none
    stop = s.stop_time if stop_time is None else _real(stop_time)
    if stop is None or not (math.isfinite(stop) and stop > 0):
        raise UsageError(f"stop time {_shown(stop_time)} must be a positive number of seconds")
    h = None if step_size is None else _real(step_size)
    if step_size is not None and h is None:       # its range: the master's (MasterError)
        raise UsageError(f"communication step {_shown(step_size)} is not allowed; allowed: a number of seconds, 1e-6 "
                         f"to 1 (None: the package's)")
    timeout = call_timeout if _real(call_timeout) is None else _real(call_timeout)   # else the master refuses it
    ssp = _path(system, "system", "the path of an SSP package (a str or a pathlib.Path), e.g. fmus/testbed.ssp")
    if save_to is not None:
        _path(save_to, "save_to", "the path of a folder (a str or a pathlib.Path), or None")
    if stop_time is None and s.too_short:
        raise UsageError(s.too_short)
    overrides = nested(params)
    values = merged(s.params, overrides)
    name = export.check_name(name) if name is not None else run_name(s, overrides, master, h, ssp)

    s, values = scenarios.bind(s, read_ssp(ssp).components, values)
    key = _run_key(s, values, master, h, stop, ssp, fmt) if save_to is not None else None
    if save_to is not None:
        export.check_writable(save_to, [f"{name}.{fmt}", f"{name}.json"], force, key)
    with Master(ssp, values, algorithm=master, disconnect=s.disconnect, guards=guards_for(values),
                step_size=h, call_timeout=timeout) as m:
        if save_to is None:
            return Run(s, values, m.run(stop, s.inputs(), progress=progress), master, None, name)
        with export.ResultWriter(save_to, name, m.columns, m.meta, s.columns(), force=force, fmt=fmt,
                                 extra=s.sidecar(), key=key) as writer:
            tee = _Tee(writer, figures.FigureStream(m.columns, s, values, stop), stop / m.system.step_size)
            try:
                result = m.run(stop, s.inputs(), progress=progress, sink=tee)
            except (RunStopped, KeyboardInterrupt) as err:
                if getattr(err, "result", None) is None:
                    raise
                with interrupts.held():          # a second Ctrl-C must not tear the partial result's commit
                    path = writer.commit(err.result.settings)
                kept = (f"kept the {writer.rows} samples up to t = {err.time:g} s in {path}, marked partial in "
                        f"{path.with_suffix('.json').name}")
                if isinstance(err, KeyboardInterrupt):
                    err.args = (f"{err.args[0] if err.args else ''}; {kept}",)
                    raise
                again = type(err)(f"{err}{_hint(err, master)}; {kept}", time=err.time,      # the same kind
                                  component=getattr(err, "component", None), reason=err.reason, result=err.result)
                again.abandoned = err.abandoned
                raise again from None
            with interrupts.held():              # nor the complete one's: a signal during it acts after it
                path = writer.commit(result.settings)
            interrupts.check(stop)
    return Run.streamed(s, values, result, master, path, name, tee.result(result.settings, m.columns, m.meta),
                        tee.stream)


def _run_key(scenario, values, master, step, stop, ssp, fmt):
    """What makes a run the same run (``export.run_key``): its scenario and input signal (sampled),
    values, master, step, stop time and package. Its rerun replaces its own earlier result; a file
    of the same name from any other run stays, unless ``force``."""
    t = np.linspace(0.0, stop, 1001)
    inputs = {k: np.asarray(f(t), dtype=float).tobytes().hex() for k, f in sorted(scenario.inputs().items())
              if callable(f)}
    return export.run_key({"scenario": scenario.name, "inputs": inputs, "params": values, "master": master,
                           "step": step, "stop": stop, "system": str(Path(ssp).resolve()), "format": fmt})


def _hint(err, master):
    if isinstance(err, DivergenceError) and master == "jacobi":
        return (" (Jacobi coupling adds one 5 ms delay per feedthrough FMU in each loop; with the paper's rate "
                "gain the rate loop is then unstable, docs/COUPLING.md: use the gauss-seidel master, or the "
                "Jacobi-stable set " + parameters.set_options(parameters.JACOBI_STABLE) + ")")
    return ""


@dataclass
class FrequencyResponse:
    """Gains measured by co-simulation: one sine run per frequency."""

    loop: str                       # "position" or "rate"
    freqs_hz: np.ndarray
    gains: np.ndarray               # complex, output over input
    amplitude: float                # SI (rad, or rad/s for the rate loop)
    params: dict = field(default_factory=dict)

    @property
    def bandwidth_hz(self):
        """The first frequency 3 dB below the DC gain 1 (nan if the response never falls that far)."""
        return analysis.bandwidth_hz(self.freqs_hz, self.gains, reference=1.0)

    def to_dataframe(self):
        import pandas as pd

        g = np.asarray(self.gains)
        return pd.DataFrame({"frequency_hz": self.freqs_hz, "magnitude_db": 20 * np.log10(np.abs(g)),
                             "phase_deg": np.degrees(np.unwrap(np.angle(g)))})

    def plot(self, path, title=None):
        """A Bode plot (magnitude and phase) as PNG; returns its path."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        df = self.to_dataframe()
        fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
        ax1.semilogx(df.frequency_hz, df.magnitude_db, "o-", ms=3)
        ax1.axhline(-3.0, color="0.6", ls=":", lw=1)
        bw = self.bandwidth_hz
        if math.isfinite(bw):
            ax1.axvline(bw, color="C3", ls="--", lw=1, label=f"-3 dB at {bw:.3g} Hz")
            ax1.legend(fontsize=8)
        ax1.set_ylabel("magnitude, dB")
        ax2.semilogx(df.frequency_hz, df.phase_deg, "o-", ms=3)
        ax2.set_ylabel("phase, deg")
        ax2.set_xlabel("frequency, Hz")
        ax1.set_title(title or f"{self.loop} loop, sine of {self.amplitude / DEG:g} "
                               f"{'deg/s' if self.loop == 'rate' else 'deg'}")
        for ax in (ax1, ax2):
            ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        path = Path(path)
        export.check_writable(path.parent, [path.name], force=True)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path


def frequency_response(loop, freqs_hz, amplitude_deg=None, params=None, *, master="gauss-seidel",
                       system=DEFAULT_SYSTEM, discard=None, periods=4, progress=None):
    """The rate loop's or the position loop's response at ``freqs_hz``, measured through the FMUs.

    ``amplitude_deg``: the sine, deg (position loop, default 1e-6: below every limiter) or
    deg/s (rate loop, default 0.01). The encoder quantizes small sines: pass
    ``{"Plant.encoder_resolution": 0.0}`` for the small-signal response. ``progress``: a
    callable ``(i, n, f_hz)``.
    """
    if loop not in ("position", "rate"):
        raise UsageError(f"loop {_shown(loop)} is not allowed; allowed: position, rate")
    nyquist = f"below the Nyquist frequency {0.5 / SAMPLE_TIME:g} Hz"
    freqs = _reals(freqs_hz, "frequencies", f"a sequence of frequencies, Hz, finite, above 0 and {nyquist}")
    if not len(freqs) or not np.all(np.isfinite(freqs)) or np.any(freqs <= 0) or np.any(freqs >= 0.5 / SAMPLE_TIME):
        raise UsageError(f"frequencies {freqs.tolist()!r}: allowed: finite, above 0 and {nyquist}")
    amplitude = (1e-6 if loop == "position" else 0.01) if amplitude_deg is None else _real(amplitude_deg)
    if amplitude is None or not (math.isfinite(amplitude) and amplitude > 0):
        raise UsageError(f"amplitude {_shown(amplitude_deg)} is not allowed; allowed: a positive number of degrees "
                         f"(deg/s for the rate loop), or None for the default")
    values = nested(params)
    if master not in MASTERS:
        raise UsageError(f"master {_shown(master)} is not allowed; allowed: {', '.join(MASTERS)}")
    ssp = _path(system, "system", "the path of an SSP package (a str or a pathlib.Path), e.g. fmus/testbed.ssp")
    seconds = (0.5 if loop == "rate" else 5.0) if discard is None else _real(discard)
    if seconds is None or not (math.isfinite(seconds) and seconds >= 0):
        raise UsageError(f"discard {_shown(discard)} is not allowed; allowed: a number of seconds, 0 or more (None: "
                         f"0.5 s for the rate loop, 5 s for the position loop)")
    whole = _whole(periods)
    if whole is None or whole < 1:
        raise UsageError(f"periods {_shown(periods)} is not allowed; allowed: a whole number, 1 or more")
    if loop == "rate":
        disconnect = (scenarios.rate_cut(read_ssp(ssp).components),)
    else:
        disconnect = ()
    with Master(ssp, values, algorithm=master, disconnect=disconnect) as m:
        g = frequency.sine_response(m, loop, freqs, amplitude * DEG, seconds, whole, 1.0 if loop == "rate" else 2.0,
                                    progress=progress)
    return FrequencyResponse(loop, freqs, g, amplitude * DEG, values)


def sweep(spec, *, fmus="fmus", out="results", workers=None, serial=False, force=False, resume=False,
          progress=None):
    """Run a sweep (a spec dict or TOML file, as ``testbed sweep`` takes) and return its table as a
    pandas DataFrame: one row per run, its values (in the unit ``testbed list`` shows) and metrics."""
    import pandas as pd

    if isinstance(spec, (str, os.PathLike)):
        spec = load_spec(_path(spec, "spec", "the path of a TOML spec file, or a dict of a sweep spec's keys"))
    elif isinstance(spec, Mapping):
        spec = dict(spec)
    else:
        raise UsageError(f"spec {_shown(spec)} is not allowed; allowed: a dict of the keys of a sweep spec "
                         f"(scenario, grid, ...: testbed sweep --help), or the path of a TOML spec file")
    fmus = _path(fmus, "fmus", "the path of the folder of testbed.ssp (a str or a pathlib.Path)")
    out = _path(out, "out", "the path of the results folder (a str or a pathlib.Path)")
    if workers is not None and (isinstance(workers, (bool, np.bool_)) or not isinstance(workers, numbers.Integral)
                                or workers < 1):
        raise UsageError(f"workers {_shown(workers)} is not allowed; allowed: a whole number, 1 or more (None: one "
                         f"per core)")
    workers = None if workers is None else int(workers)
    s = Sweep(spec, fmus=fmus, out=out)
    results = s.run("serial" if serial else "local", workers=workers, force=force, resume=resume, progress=progress)
    return pd.read_csv(Path(out) / f"{s.name}.csv") if results is not None else pd.DataFrame()
