"""One FMU instance through its life: loaded, instantiated, its parameters set, its messages kept,
its fast functions found, freed."""

import math
import os
import re
import threading
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from ..display import variable_units
from ..errors import MasterError
from .calls import raw_functions

_PYTHONFMU_FATAL = re.compile(r"Fatal py exception encountered: \[[^\]]*\] \w+\s*(\w+)\((['\"])(.*)\2\)\s*$", re.S)


IN_CALL = {}
"""{thread ident: (FMU, FMI function)} of the calls in progress outside the stepping loop's plan,
for a watcher that asks which call a thread is in (``Master._call_in_progress``)."""


class _Calling:
    """``with _Calling(name, "fmi2X"):`` around an FMI call made through fmpy."""

    __slots__ = ("what", "ident")

    def __init__(self, name, call):
        self.what = (name, call)

    def __enter__(self):
        self.ident = threading.get_ident()
        IN_CALL[self.ident] = self.what

    def __exit__(self, *exc):
        IN_CALL.pop(self.ident, None)


def _one_line(message):
    """An FMU's message in one line; pythonfmu's report of a Python exception as "Type: message"."""
    m = _PYTHONFMU_FATAL.match(message.strip())
    if m:
        message = f"{m.group(1)}: {m.group(3)}"
    return " ".join(message.split())


class _Unit:
    """One FMU instance with its variables resolved to value references."""

    def __init__(self, name, fmu_path, workdir, callbacks, messages, guid=None, source=None):
        self.name = name
        self.messages = messages          # the master's log: (instance, status, text)
        self.initialized = False          # between fmi2ExitInitializationMode and fmi2Terminate
        where = f"{source} in the package" if source else str(fmu_path)
        try:
            self.md = read_model_description(str(fmu_path))
        except Exception as err:  # fmpy raises plain exceptions for bad zips or XML
            raise MasterError(f"{name}: {where} is not a readable FMU ({err}); rebuild it with "
                              f"'testbed build'") from None
        if self.md.coSimulation is None:
            raise MasterError(f"{name}: {where} has no co-simulation interface")
        if guid and self.md.guid != guid:
            raise MasterError(f"{name}: {where} has GUID {self.md.guid}, but the system description was "
                              f"written for GUID {guid}: the FMU is stale or was replaced; rebuild the "
                              f"package with 'testbed build'")
        self.vars = {v.name: v for v in self.md.modelVariables}
        try:
            self.unzipdir = extract(str(fmu_path), unzipdir=str(Path(workdir) / name))
        except OSError as err:           # the temporary folder, not the FMU
            raise MasterError(f"{name}: {where} cannot be unpacked into the temporary folder {workdir}: "
                              f"{err.strerror or err}; free space there, or set TMPDIR to a folder with room "
                              f"and write access") from None
        except Exception as err:
            raise MasterError(f"{name}: {where} cannot be unpacked ({err}); rebuild it with 'testbed build'") from None
        cwd = os.getcwd()
        try:
            with _Calling(name, "loading its binary"):
                self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                     modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        except Exception as err:  # a missing or unloadable binary
            raise MasterError(f"{name}: the binary of {where} cannot be loaded ({err})") from None
        finally:
            # fmpy changes into the binary's folder to load it and does not change back when the
            # load fails: the process would be left in a folder about to be deleted
            os.chdir(cwd)
        mark = len(messages)
        try:
            with _Calling(name, "fmi2Instantiate"):
                self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
        except Exception:
            raise MasterError(f"{name}: {where} cannot be instantiated: {self.reasons(mark)}") from None
        self.raw = raw_functions(self.fmu, self.md)
        self.outputs = [v for v in self.md.modelVariables if v.causality == "output"]
        self.output_vrs = [v.valueReference for v in self.outputs]
        self.deps = {u.variable.name: [d.name for d in (u.dependencies or [])] for u in self.md.outputs}
        self.units = {u.name: u for u in self.md.unitDefinitions}

    def var(self, name, causality=None):
        v = self.vars.get(name)
        if v is None or (causality and v.causality not in causality):
            allowed = sorted(n for n, x in self.vars.items() if not causality or x.causality in causality)
            what = "/".join(causality) if causality else "variable"
            raise MasterError(f"{self.name} has no {what} {name!r}; allowed: {', '.join(allowed)}")
        return v

    def set_parameter(self, name, value):
        v = self.var(name, ("parameter",))
        vr = [v.valueReference]
        if v.type == "Real":
            if not math.isfinite(float(value)):
                raise MasterError(f"{self.name}.{name} = {value!r} is not finite")
            self.fmu.setReal(vr, [float(value)])
        elif v.type == "Integer":
            self.fmu.setInteger(vr, [int(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean(vr, [bool(value)])
        else:
            raise MasterError(f"{self.name}.{name} has unsupported type {v.type}")

    def set_parameters(self, values):
        """Set {name: value} with one call per type (as set_parameter checks each)."""
        real, integer, boolean = ([], []), ([], []), ([], [])
        for name, value in values.items():
            v = self.var(name, ("parameter",))
            if v.type == "Real":
                if not math.isfinite(float(value)):
                    raise MasterError(f"{self.name}.{name} = {value!r} is not finite")
                real[0].append(v.valueReference)
                real[1].append(float(value))
            elif v.type == "Integer":
                integer[0].append(v.valueReference)
                integer[1].append(int(value))
            elif v.type == "Boolean":
                boolean[0].append(v.valueReference)
                boolean[1].append(bool(value))
            else:
                raise MasterError(f"{self.name}.{name} has unsupported type {v.type}")
        if real[0]:
            self.call("setReal", *real)
        if integer[0]:
            self.call("setInteger", *integer)
        if boolean[0]:
            self.call("setBoolean", *boolean)

    def display(self, v):
        """(unit, display unit, factor, offset) of a Real variable."""
        return variable_units(self.units, v)

    def reasons(self, since=0):
        """What this FMU logged at fmi2Warning or worse since message number ``since``, in one line."""
        said = [_one_line(m) for who, status, m in self.messages[since:] if who == self.name and status >= 1]
        return "; ".join(said) or "it gave no reason"

    def call(self, what, *args):
        """``self.fmu.<what>(*args)``, a failure raised as a MasterError with the FMU's own reason."""
        mark = len(self.messages)
        try:
            with _Calling(self.name, "fmi2" + what[0].upper() + what[1:]):
                return getattr(self.fmu, what)(*args)
        except FMICallException as err:
            raise MasterError(f"{self.name}: {err.function} failed (status {err.status}): "
                              f"{self.reasons(mark)}") from None

    def free(self):
        try:
            if self.initialized:
                with _Calling(self.name, "fmi2Terminate"):
                    self.fmu.terminate()
        finally:
            self.initialized = False
            with _Calling(self.name, "fmi2FreeInstance"):
                self.fmu.freeInstance()
