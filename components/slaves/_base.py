"""Shared machinery of the four FMUs (pythonfmu 0.7 slaves).

* every parameter comes from ``components.parameters`` with its unit, display
  unit, range and description; inputs and outputs are declared with theirs;
* ``to_xml`` adds what pythonfmu leaves out: UnitDefinitions (with the
  degree display units), ``unit``/``displayUnit``/``min``/``max`` on each Real,
  the ``dependencies`` of every output and the InitialUnknowns;
* the slaves are direct feedthrough where their core is: an output getter
  computes this sample's value from the inputs as set, and ``do_step`` only
  advances the state;
* the FMI calls of the stepping loop are served without pythonfmu's generic
  per-variable dispatch: ``get_real`` answers from one tuple of all outputs,
  computed at most once per set of inputs (``outputs``, cleared by any set and
  by ``do_step``), ``set_real`` assigns inputs by value reference; other value
  references (parameters, wrong types) go the generic way;
* ``do_step`` refuses any communication step other than the 5 ms sample time,
  with the reason logged at fmi2Error level; the state is left untouched. The
  call returns fmi2Discard, since pythonfmu 0.7 maps a refused step to it (a
  Python exception would become fmi2Fatal and kill the instance).
"""

import math
import sys
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.variables import Boolean, Integer, Real

from components import parameters
from components.parameters import SAMPLE_TIME
from components.units import DEG

from components import __version__ as VERSION
_STEP_TOLERANCE = 1e-9 * SAMPLE_TIME


def _set_nothing(slave, values):
    pass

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
}


class TestbedSlave(Fmi2Slave):
    """Abstract base: subclasses declare ports and implement ``do_step``."""

    author = "antenna test-bed servo project"
    license = "MIT"
    version = VERSION
    component = None  # name in components.parameters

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
        self._values = None      # all outputs for the inputs as set, or None: to be computed
        self._out_vrs = []       # value references of the outputs, in declaration order
        self._out_index = {}     # output value reference -> position in the outputs tuple
        self._in_names = {}      # input value reference -> attribute name
        self._setters = {}       # tuple of input value references -> function setting them
        for p in parameters.table(self.component).values():
            self._param(p)

    # ------------------------------------------------------------ declaring
    def _param(self, p):
        setattr(self, p.name, p.value)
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

    # ------------------------------------------------------------ values
    def compute_outputs(self):
        """All outputs, in declaration order, from the inputs as set and the state."""
        raise NotImplementedError

    def outputs(self):
        values = self._values
        if values is None:
            values = self._values = self.compute_outputs()
        return values

    def get_real(self, vrs):
        values = self._values
        if vrs == self._out_vrs:                  # the master's read: every output at once
            if values is None:
                values = self._values = self.compute_outputs()
            return list(values)
        index = self._out_index
        for vr in vrs:
            if vr not in index:
                return super().get_real(vrs)      # parameters, inputs; a wrong type raises there
        values = self.outputs()
        return [values[index[vr]] for vr in vrs]

    def set_real(self, vrs, values):
        self._values = None
        setter = self._setters.get(tuple(vrs))
        if setter is None:
            setter = self._setter(vrs)
            if setter is None:
                super().set_real(vrs, values)     # parameters; a wrong type raises there
                return
        setter(self, values)

    def _setter(self, vrs):
        """A function assigning ``values`` to the inputs ``vrs`` (plain instance attributes, what
        pythonfmu's own setters assign), in order; None unless every vr is an input."""
        names = [self._in_names.get(vr) for vr in vrs]
        if None in names:
            return None
        if not names:
            self._setters[()] = _set_nothing
            return _set_nothing
        namespace = {}
        targets = ", ".join(f"self.{name}" for name in names)
        exec(f"def setter(self, values):\n    {targets}, = values\n", namespace)
        self._setters[tuple(vrs)] = namespace["setter"]
        return namespace["setter"]

    def set_integer(self, vrs, values):
        self._values = None
        super().set_integer(vrs, values)

    def set_boolean(self, vrs, values):
        self._values = None
        super().set_boolean(vrs, values)

    # ------------------------------------------------------------ lifecycle
    def params(self):
        """Current parameter values (SI), checked against the table."""
        out = {}
        for name in parameters.table(self.component):
            out[name] = parameters.check(self.component, name, getattr(self, name))
        return out

    def exit_initialization_mode(self):
        self._values = None
        try:
            self._core = self.make_core(self.params())
        except ValueError as err:
            self.log(str(err), Fmi2Status.error)
            raise

    def make_core(self, params):
        raise NotImplementedError

    def core(self):
        if self._core is None:  # outputs asked for before initialization: defaults
            self._core = self.make_core(self.params())
        return self._core

    def do_step(self, current_time, step_size):
        if abs(step_size - SAMPLE_TIME) > _STEP_TOLERANCE:
            return self.check_step(step_size)
        self.advance()
        self._values = None
        return True

    def advance(self):
        """Commit this sample (the inputs as set) and advance the state by one sample time."""
        raise NotImplementedError

    def check_step(self, step_size):
        if abs(step_size - SAMPLE_TIME) > _STEP_TOLERANCE:
            msg = (f"{self.modelName}: communication step {step_size!r} s refused; this FMU is sampled "
                   f"at {SAMPLE_TIME} s and accepts only that step")
            self.log(msg, Fmi2Status.error)
            # pythonfmu forwards a log message only when the host turned logging on: say it on
            # stderr too, so that a host that did not (libcosim) still shows why
            sys.stderr.write(msg + "\n")
            return False  # pythonfmu 0.7 reports a False do_step as fmi2Discard
        return True

    # ------------------------------------------------------------ XML
    def to_xml(self, model_options=None):
        options = {"canHandleVariableCommunicationStepSize": False, "needsExecutionTool": False}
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
        for name, deps in self._deps.items():
            attrib = {"index": str(index[name]), "dependencies": " ".join(str(index[d]) for d in deps)}
            if deps:
                attrib["dependenciesKind"] = " ".join("dependent" for _ in deps)
            SubElement(outputs, "Unknown", attrib)
            # at initialization an output may depend on any parameter too: no list (= all knowns)
            SubElement(initial, "Unknown", {"index": str(index[name])})
        return root
