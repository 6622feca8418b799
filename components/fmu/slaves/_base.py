"""Shared machinery of the FMUs (pythonfmu 0.7 slaves).

* every parameter comes from ``components.cores.parameters`` with its unit, display
  unit, range and description; inputs and outputs are declared with theirs;
* ``to_xml`` adds what pythonfmu leaves out: UnitDefinitions (with the degree
  display units), ``unit``/``displayUnit``/``min``/``max`` on each Real, and the
  ``dependencies`` of every output and initial unknown;
* **fail-safe**: no Python exception leaves an FMI call. Every entry point here
  catches everything, logs the reason at fmi2Error and returns normally; the FMU's
  binary (``components/native``) turns the worst status logged during a call into that
  call's status. (An exception that escapes nonetheless leaves the instance refusing
  every later call but fmi2FreeInstance.)
* **the FMI state machine** (FMI 2.0, section 4.2.4): fmi2SetupExperiment and
  fmi2EnterInitializationMode only once after fmi2Instantiate, fmi2ExitInitializationMode
  only in Initialization Mode, fmi2DoStep only after it, parameters (variability
  fixed) only before it, nothing but reads after fmi2Terminate. A call out of order,
  a value that is not finite, an unknown value reference or a parameter value out of
  its range is refused with the state unchanged. Reads are answered in every state;
* **the 5 ms sample clock**: a controller samples at t0 + k 5 ms (t0 the start
  time) and holds its outputs between samples. At a sample point its outputs are
  computed from the inputs as set (direct feedthrough, declared in
  ModelStructure); ``fmi2DoStep`` commits every sample point from the current
  time up to (not including) the end of the step, with the inputs as set. So any
  communication step works: a host stepping at 1 ms gets at each 5 ms point the
  values of a 5 ms run, and a host stepping at 10 ms gets a sampled controller
  whose inputs it held for two samples. The plant integrates any step exactly
  (``components.cores.plant.Plant.advance``). A step shorter than
  ``components.cores.clock.time_tolerance`` is no step at all;
* the FMI calls of the stepping loop are served without pythonfmu's generic
  per-variable dispatch: ``get_real`` answers from one tuple of all outputs,
  computed at most once per set of inputs, ``set_real`` assigns inputs by value
  reference through a function compiled for that set of references.
"""

import math
import traceback
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

from ... import __version__ as VERSION
from ...cores import parameters
from ...cores.clock import sample_time, samples_before, time_tolerance
from ...cores.parameters import SAMPLE_TIME
from ...cores.units import DEG
from .. import _build
from ._pythonfmu import Boolean, DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Status, Fmi2Variability, Integer, Real

INSTANTIATED = "Instantiated"
INITIALIZATION = "Initialization Mode"
STEPPING = "Step Mode"
TERMINATED = "Terminated"

# unit name -> (SI base-unit exponents, display units {name: factor})
UNITS = {
    "rad": ({"rad": 1}, {"deg": 1.0 / DEG}),
    "rad/s": ({"rad": 1, "s": -1}, {"deg/s": 1.0 / DEG}),
    "rad/s2": ({"rad": 1, "s": -2}, {"deg/s2": 1.0 / DEG}),
    "rad.s": ({"rad": 1, "s": 1}, {"deg.s": 1.0 / DEG}),
    "s": ({"s": 1}, {}),
    "1/s": ({"s": -1}, {}),
    "1/s2": ({"s": -2}, {}),
    "1": ({}, {}),
    "%": ({"factor": 0.01}, {}),
    "A": ({"A": 1}, {}),
    "A.s": ({"A": 1, "s": 1}, {}),
    "V/A": ({"kg": 1, "m": 2, "s": -3, "A": -2}, {}),
    "V.s/rad": ({"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1}, {}),
    "Ohm": ({"kg": 1, "m": 2, "s": -3, "A": -2}, {}),
    "H": ({"kg": 1, "m": 2, "s": -2, "A": -2}, {}),
    "kg.m2": ({"kg": 1, "m": 2}, {}),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, {}),
    "N.m/A": ({"kg": 1, "m": 2, "s": -2, "A": -1}, {}),
    "N.m/rad": ({"kg": 1, "m": 2, "s": -2, "rad": -1}, {}),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, {}),
    "Hz": ({"s": -1}, {}),
    "m": ({"m": 1}, {}),
    "m/s": ({"m": 1, "s": -1}, {}),
    "kg/m3": ({"kg": 1, "m": -3}, {}),
}

class Refused(Exception):
    """A call that the FMU refuses; the message says why (it is logged, never raised to the host)."""


def _set_nothing(slave, values):
    return True


class TestbedSlave(Fmi2Slave):
    """Abstract base: subclasses declare ports, ``make_core``, ``compute_outputs`` and ``advance``."""

    author = "antenna test-bed servo project"
    license = "MIT"
    version = VERSION
    component = None      # name in components.cores.parameters
    fmu_guid = _build.GUID  # the build's GUID: the FMUs' binary refuses an fmi2Instantiate with another
    feedthrough = True    # outputs at a sample point depend on the inputs (the controllers)

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.__doc__:
            cls.description = " ".join(cls.__doc__.split())

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = type(self).__name__
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=5.0, step_size=SAMPLE_TIME)
        self._meta = {}          # variable name -> (unit, display_unit, min, max)
        self._deps = {}          # output name -> list of input names it depends on
        self._core = None
        self._values = None      # the outputs now, or None: to be computed
        self._held = None        # the outputs of the last committed sample
        self._out_vrs = []       # value references of the outputs, in declaration order
        self._out_index = {}     # output value reference -> position in the outputs tuple
        self._in_names = {}      # input value reference -> attribute name
        self._setters = {}       # tuple of input value references -> function setting them
        self._state = INSTANTIATED
        self._t0 = 0.0           # start time (fmi2SetupExperiment)
        self._t = 0.0            # current communication point
        self._k = 0              # index of the next sample to commit
        self._fresh = True       # the current time is that sample's time
        # the base step_time (sample by sample): do_step's short path for the usual step applies
        self._sampled = type(self).step_time is TestbedSlave.step_time
        for p in parameters.table(self.component).values():
            self._param(p)

    # ------------------------------------------------------------ declaring
    def _param(self, p):
        setattr(self, p.name, _build.START_VALUES.get(p.name, p.value))
        kw = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                  description=f"{p.description} [{p.source}]")
        if p.kind == "Boolean":
            self.register_variable(Boolean(p.name, **kw))
        elif p.kind == "Integer":
            self.register_variable(Integer(p.name, **kw))
            self._meta[p.name] = (None, None, p.min, p.max)
        else:
            self.register_variable(Real(p.name, **kw))
            self._meta[p.name] = (p.unit, p.display_unit or None, p.min, p.max)

    def _input(self, name, unit, description, display_unit=None, start=0.0):
        setattr(self, name, start)
        var = Real(name, causality=Fmi2Causality.input, description=description,
                   variability=Fmi2Variability.continuous)
        self.register_variable(var)
        self._in_names[var.value_reference] = name
        self._meta[name] = (unit, display_unit, -math.inf, math.inf)

    def _output(self, name, unit, description, depends_on=(), display_unit=None):
        """Declare the next output: position len(outputs so far) of the tuple ``outputs()`` returns."""
        i = len(self._out_vrs)
        var = Real(name, causality=Fmi2Causality.output, description=description,
                   variability=Fmi2Variability.continuous, getter=lambda: self.outputs()[i])
        self.register_variable(var)
        self._out_index[var.value_reference] = i
        self._out_vrs.append(var.value_reference)
        self._meta[name] = (unit, display_unit, -math.inf, math.inf)
        self._deps[name] = list(depends_on)

    # ------------------------------------------------------------ what subclasses provide
    def make_core(self, params):
        raise NotImplementedError

    def compute_outputs(self):
        """All outputs, in declaration order, from the inputs as set and the state."""
        raise NotImplementedError

    def advance(self):
        """Commit this sample (the inputs as set) and advance the state past it."""
        raise NotImplementedError

    def initialize_core(self, core):
        """Bring a new core to the start (e.g. to the inputs known at initialization)."""

    # ------------------------------------------------------------ refusing, failing
    def _log_error(self, message):
        self.log(message, Fmi2Status.error)

    def _refuse(self, call, why):
        self._log_error(f"{call} refused: {why}")
        return False

    def _fail(self, call, err):
        self._log_error(self._failure(call, err))
        return False

    @staticmethod
    def _failure(call, err):
        """The message of a call that ``err`` ended."""
        if isinstance(err, (Refused, parameters.ParameterError)):
            return f"{call} refused: {err}"
        if isinstance(err, KeyboardInterrupt):
            return (f"{call} refused: interrupted (the instance is unchanged only if the call had not begun "
                    f"to change it; reset or free it)")
        where = traceback.extract_tb(err.__traceback__)[-1]
        return (f"{call} failed: {type(err).__name__}: {err} (at {Path(where.filename).name}:{where.lineno}); "
                f"the state may be partly updated: reset or free the instance")

    def _require(self, call, *states):
        if self._state not in states:
            allowed = " or ".join(states)
            raise Refused(f"allowed in {allowed}, but the instance is in {self._state}")

    # ------------------------------------------------------------ lifecycle (FMI entry points)
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self._require("fmi2SetupExperiment", INSTANTIATED)
            t0 = float(start_time)
            if not math.isfinite(t0):
                raise Refused(f"start time {start_time!r} is not finite")
            self._t0 = self._t = t0
        except BaseException as err:
            self._fail("fmi2SetupExperiment", err)

    def enter_initialization_mode(self):
        try:
            self._require("fmi2EnterInitializationMode", INSTANTIATED)
            self._state = INITIALIZATION
            self._core = None
            self._values = None
        except BaseException as err:
            self._fail("fmi2EnterInitializationMode", err)

    def exit_initialization_mode(self):
        try:
            self._require("fmi2ExitInitializationMode", INITIALIZATION)
            core = self.make_core(self.params())
            self.initialize_core(core)
            self._core = core
            self._values = None
            self._held = None
            self._k = 0
            self._t = self._t0
            self._fresh = True
            self._state = STEPPING
        except ValueError as err:   # a parameter set the core refuses (e.g. theta_2 <= theta_1)
            self._core = None
            self._refuse("fmi2ExitInitializationMode", str(err))
        except BaseException as err:
            self._core = None
            self._fail("fmi2ExitInitializationMode", err)

    def terminate(self):
        try:
            self._require("fmi2Terminate", INITIALIZATION, STEPPING)
            self._state = TERMINATED
        except BaseException as err:
            self._fail("fmi2Terminate", err)

    def do_step(self, current_time, step_size):
        try:
            if self._usual_step(current_time, step_size):
                return True
        except BaseException as err:
            return self._fail("fmi2DoStep", err)
        try:
            if self._state is not STEPPING:
                self._require("fmi2DoStep", STEPPING)
            t, h = float(current_time), float(step_size)
            if not (math.isfinite(t) and math.isfinite(h) and h >= 0.0):
                raise Refused(f"communication point {current_time!r} s and step size {step_size!r} s must be "
                              f"finite, the step size not negative")
            tol = time_tolerance(t)
            if abs(t - self._t) > tol:
                raise Refused(f"the step starts at t = {t!r} s, but this instance is at t = {self._t!r} s "
                              f"(FMI 2.0: a step starts where the last one ended)")
            if h > tol:
                self.step_time(t, h)
            self._t = t + h
            return True
        except BaseException as err:
            return self._fail("fmi2DoStep", err)

    def _usual_step(self, current_time, step_size):
        """The usual step, one sample period from where this instance is: the general path's
        checks and arithmetic (do_step), inlined (time_tolerance, samples_before,
        sample_time). True when taken; None, with nothing changed, for any other case. (A
        time that is not finite fails the checks: NaN every comparison, and an infinite
        time makes the tolerance infinite, which no step exceeds.)"""
        if step_size == SAMPLE_TIME and type(current_time) is float and self._state is STEPPING:
            a = abs(current_time)
            tol = 1e-9 * (a if a > 1.0 else 1.0)
            if abs(current_time - self._t) <= tol and step_size > tol:
                end = current_time + step_size
                if not self._sampled:             # the plant: its own step_time
                    self.step_time(current_time, step_size)
                    self._t = end
                    return True
                a = abs(end)
                tol = 1e-9 * (a if a > 1.0 else 1.0)
                n = math.ceil((end - self._t0 - tol) / SAMPLE_TIME)
                if n == self._k + 1:
                    fresh = abs(end - (self._t0 + n * SAMPLE_TIME)) <= tol
                    if fresh:                     # _commit_sample(hold=False), inlined
                        self.advance()
                        self._k = n
                    else:
                        self._commit_sample(hold=True)
                    self._fresh = fresh
                    self._values = None
                    self._t = end
                    return True
        return None

    def step_time(self, t, h):
        """Advance from ``t`` by ``h`` (s): commit every sample point in [t, t + h).

        The outputs held after the step are those of the last sample committed, and are
        needed only when the step ends between sample points; a step that ends on one (the
        usual 5 ms step) computes no held outputs: the next read computes that point's."""
        end = t + h
        n = samples_before(end, self._t0)
        fresh = abs(end - sample_time(max(self._k, n), self._t0)) <= time_tolerance(end)
        while self._k < n:
            self._commit_sample(hold=not fresh and self._k == n - 1)
        self._fresh = fresh
        self._values = None

    def _commit_sample(self, hold=True):
        if hold:
            if self._values is None or not self._fresh:
                self._fresh = True          # compute this sample from the inputs as set
                self._values = None
                self.outputs()
            self._held = self._values
        self.advance()
        self._k += 1
        self._values = None
        self._fresh = False

    # ------------------------------------------------------------ parameters and core
    def params(self):
        """Current parameter values (SI), checked against the table."""
        out = {}
        for name in parameters.table(self.component):
            out[name] = parameters.check(self.component, name, getattr(self, name))
        return out

    def core(self):
        core = self._core
        if core is None:
            # before the end of initialization: the core these parameters and inputs would start
            core = self.make_core(self.params())
            self.initialize_core(core)
            if self._state is STEPPING:
                self._core = core
        return core

    # ------------------------------------------------------------ values
    def outputs(self):
        values = self._values
        if values is None:
            if self._fresh or self._held is None:
                values = self.compute_outputs()
            else:
                values = self._held
            self._values = values
        return values

    def get_real(self, vrs):
        try:
            values = self._values
            if vrs == self._out_vrs:                  # the master's read: every output at once
                if values is None:
                    values = self.outputs()
                return list(values)
            index = self._out_index
            if all(vr in index for vr in vrs):
                values = self.outputs()
                return [values[index[vr]] for vr in vrs]
            return [float(v) for v in self._generic_get(vrs, Real)]
        except BaseException as err:
            self._fail("fmi2GetReal", err)
            return [math.nan] * len(vrs)

    def get_integer(self, vrs):
        try:
            return [int(v) for v in self._generic_get(vrs, Integer)]
        except BaseException as err:
            self._fail("fmi2GetInteger", err)
            return [0] * len(vrs)

    def get_boolean(self, vrs):
        try:
            return [bool(v) for v in self._generic_get(vrs, Boolean)]
        except BaseException as err:
            self._fail("fmi2GetBoolean", err)
            return [False] * len(vrs)

    def get_string(self, vrs):
        try:
            self._generic_get(vrs, str)
        except BaseException as err:
            self._fail("fmi2GetString", err)
        return [""] * len(vrs)

    def _variable(self, vr, kind):
        var = self.vars.get(vr)
        if var is None or not isinstance(var, kind):
            names = ", ".join(f"{v.name} ({r})" for r, v in self.vars.items() if isinstance(v, kind)) or "none"
            what = getattr(kind, "__name__", str(kind)).replace("str", "String")
            raise Refused(f"value reference {vr} is not a {what} variable of {self.modelName}; its {what} "
                          f"variables are: {names}")
        return var

    def _generic_get(self, vrs, kind):
        out = []
        for vr in vrs:
            var = self._variable(vr, kind)
            out.append(var.getter())
        return out

    def set_real(self, vrs, values):
        try:
            if self._state is TERMINATED:
                raise Refused("no variable can be set after fmi2Terminate")
            setter = self._setters.get(tuple(vrs)) or self._setter(vrs)
            if setter is not None:
                if not setter(self, values):
                    bad = [f"{self._in_names[vr]} = {v!r}" for vr, v in zip(vrs, values) if not math.isfinite(v)]
                    raise Refused(f"{', '.join(bad)}: an input must be a finite number; the inputs are unchanged")
                if self.feedthrough and self._fresh:
                    self._values = None
                return
            self._generic_set(vrs, values, Real)
        except BaseException as err:
            self._fail("fmi2SetReal", err)

    def set_integer(self, vrs, values):
        try:
            self._generic_set(vrs, values, Integer)
        except BaseException as err:
            self._fail("fmi2SetInteger", err)

    def set_boolean(self, vrs, values):
        try:
            self._generic_set(vrs, values, Boolean)
        except BaseException as err:
            self._fail("fmi2SetBoolean", err)

    def set_string(self, vrs, values):
        try:
            for vr in vrs:
                self._variable(vr, str)
        except BaseException as err:
            self._fail("fmi2SetString", err)

    def _generic_set(self, vrs, values, kind):
        """Check every value first, then assign them all (a refused call changes nothing)."""
        if self._state is TERMINATED:
            raise Refused("no variable can be set after fmi2Terminate")
        assignments = []
        for vr, value in zip(vrs, values):
            var = self._variable(vr, kind)
            if var.causality == Fmi2Causality.parameter:
                if self._state not in (INSTANTIATED, INITIALIZATION):
                    raise Refused(f"parameter {var.name} has variability fixed: it can be set only before "
                                  f"fmi2ExitInitializationMode")
                value = parameters.check(self.component, var.name, value)
            elif var.causality == Fmi2Causality.input:
                if not math.isfinite(value):
                    raise Refused(f"{var.name} = {value!r}: an input must be a finite number")
            else:
                raise Refused(f"{var.name} is an {var.causality.name}, which cannot be set")
            assignments.append((var.name, value))
        for name, value in assignments:
            setattr(self, name, value)
        self._values = None
        if self._state is not STEPPING:
            self._core = None

    def _setter(self, vrs):
        """A function assigning ``values`` to the inputs ``vrs`` (plain instance attributes, what
        pythonfmu's own setters assign), in order, when all are finite: True if it did. None
        unless every vr is an input."""
        names = [self._in_names.get(vr) for vr in vrs]
        if None in names:
            return None
        if not names:
            self._setters[()] = _set_nothing
            return _set_nothing
        local = [f"v{i}" for i in range(len(names))]
        finite = " and ".join(f"{v} - {v} == 0.0" for v in local)     # false for nan and +-inf
        source = (f"def setter(self, values):\n"
                  f"    {', '.join(local)}, = values\n"
                  f"    if not ({finite}):\n"
                  f"        return False\n"
                  f"    {', '.join(f'self.{n}' for n in names)}, = {', '.join(local)},\n"
                  f"    return True\n")
        namespace = {}
        exec(source, namespace)
        self._setters[tuple(vrs)] = namespace["setter"]
        return namespace["setter"]

    # ------------------------------------------------------------ short calls of the FMUs' binary
    def short_calls(self):
        """For the FMUs' binary (components/fmu/native/fmu_binary.c, point 6), just after it made this
        instance: (the outputs' value references in order, get, set, step)."""
        return tuple(self._out_vrs), self._short_get, self._short_set, self._short_step

    def _short_get(self):
        """fmi2GetReal of every output in order: the outputs (a tuple), or None: take the usual call."""
        try:
            values = self._values
            if values is None:
                values = self.outputs()
            return values if type(values) is tuple else tuple(values)
        except BaseException:
            return None

    def _short_set(self, vrs, values):
        """fmi2SetReal of inputs (``vrs`` a tuple): True when done as the usual call does it, with
        nothing to log; False, with nothing changed: take the usual call."""
        try:
            if self._state is TERMINATED:
                return False
            setter = self._setters.get(vrs) or self._setter(vrs)
            if setter is None or not setter(self, values):
                return False
            if self.feedthrough and self._fresh:
                self._values = None
            return True
        except BaseException:
            return False

    def _short_step(self, t, h):
        """fmi2DoStep's usual step: 1 when taken, 0 (nothing changed) to take the usual call, or the
        message of its failure (nothing logged: the binary reports it)."""
        try:
            return 1 if self._usual_step(t, h) else 0
        except BaseException as err:
            return self._failure("fmi2DoStep", err)

    # ------------------------------------------------------------ FMU state (not supported)
    def _get_fmu_state(self):
        self._refuse("fmi2GetFMUstate", "this FMU cannot get or set its state (canGetAndSetFMUstate=false)")
        return None

    def _set_fmu_state(self, state):
        self._refuse("fmi2SetFMUstate", "this FMU cannot get or set its state (canGetAndSetFMUstate=false)")

    # ------------------------------------------------------------ XML
    def to_xml(self, model_options=None):
        options = {"canHandleVariableCommunicationStepSize": True, "needsExecutionTool": False}
        options.update(model_options or {})
        root = super().to_xml(options)
        units_used = sorted({m[0] for m in self._meta.values() if m[0]})
        ud = Element("UnitDefinitions")
        for u in units_used:
            base, displays = UNITS[u]
            ue = SubElement(ud, "Unit", name=u)
            SubElement(ue, "BaseUnit", {k: (repr(float(v)) if k == "factor" else str(v)) for k, v in base.items()})
            for dname, factor in displays.items():
                SubElement(ue, "DisplayUnit", name=dname, factor=repr(factor))
        children = list(root)
        idx = [i for i, c in enumerate(children) if c.tag == "CoSimulation"][0]
        root.insert(idx + 1, ud)

        index = {}
        for i, sv in enumerate(root.find("ModelVariables")):
            name = sv.get("name")
            index[name] = i + 1
            meta = self._meta.get(name)
            typ = sv[0]
            if typ.tag == "Real" and typ.get("start") is not None:
                # pythonfmu writes 15 significant digits; the value itself, so that a host that sets
                # the start values from this file sets what the FMU would use without it
                typ.set("start", repr(float(getattr(self, name))))
            if meta:
                unit, disp, lo, hi = meta
                if unit:
                    typ.set("unit", unit)
                if disp:
                    typ.set("displayUnit", disp)
                if math.isfinite(lo):
                    typ.set("min", f"{lo:.16g}" if typ.tag == "Real" else str(int(lo)))
                if math.isfinite(hi):
                    typ.set("max", f"{hi:.16g}" if typ.tag == "Real" else str(int(hi)))
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        outputs = SubElement(structure, "Outputs")
        initial = SubElement(structure, "InitialUnknowns")
        params = [index[name] for name in parameters.table(self.component)]
        for name, deps in self._deps.items():
            SubElement(outputs, "Unknown", _unknown(index[name], [index[d] for d in deps]))
            # in Initialization Mode the knowns are the inputs and the variables with initial="exact"
            # (FMI 2.0, section 2.2.8), here the parameters: an output depends on the same inputs
            # as at a communication point, and on the parameters its core is made from
            SubElement(initial, "Unknown", _unknown(index[name], [index[d] for d in deps] + params))
        return root


def _unknown(index, deps):
    """The attributes of a ModelStructure Unknown depending on the variables with indices ``deps``."""
    deps = sorted(set(deps))
    attrib = {"index": str(index), "dependencies": " ".join(map(str, deps))}
    if deps:
        attrib["dependenciesKind"] = " ".join("dependent" for _ in deps)
    return attrib
