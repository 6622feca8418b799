"""Load the FMUs of a system package with fmpy, connect them, step them at 5 ms.

No physics here. Two masters:

* ``gauss-seidel`` (default): at each communication point the inputs are set in
  causal order, derived from the outputs' declared ``dependencies``: an output
  is read only after every input it depends on has been set in this sample;
  then every FMU steps. With direct-feedthrough controllers and a plant without
  feedthrough this is the sampled loop exactly, with no added delay.
* ``jacobi``: every FMU steps, then all outputs are exchanged, as libcosim and
  Ecos do. Each connection out of a feedthrough FMU then carries the value
  computed from the previous sample's inputs: one 5 ms delay per such FMU.

A run that diverges (a non-finite value or a guarded output beyond its limit)
stops with a message that names the variable, the time and the limit.
"""

from ctypes import byref
from dataclasses import dataclass, field
import math
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi1 import calloc, free

from .system import SystemFileError, read_ssp

MASTERS = ("gauss-seidel", "jacobi")


class MasterError(RuntimeError):
    """A co-simulation that cannot be set up or cannot go on."""


class DivergenceError(MasterError):
    """The coupled system diverged."""


@dataclass
class Result:
    """Recorded communication points: ``time`` (s) and one SI column per ``Component.variable``."""

    time: np.ndarray
    data: np.ndarray
    columns: list            # names "Component.variable"
    meta: dict               # name -> dict(unit, display_unit, factor, description)
    settings: dict = field(default_factory=dict)

    def __getitem__(self, name):
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no recorded variable {name!r}; recorded: {', '.join(self.columns)}") from None


def causal_order(connections, deps):
    """Connections sorted so that each is read after every input its source output depends on.

    ``connections`` are tuples starting (start, start connector, end, end connector, ...);
    ``deps[component][output]`` lists the inputs that output depends on (ModelStructure).
    Inputs that no connection feeds (driven from outside) count as set. Raises MasterError
    naming the connections of an algebraic loop.
    """
    incoming = {(c[2], c[3]) for c in connections}
    pending = list(connections)
    done = set()
    order = []
    while pending:
        ready = [c for c in pending
                 if all((c[0], d) in done or (c[0], d) not in incoming for d in deps[c[0]].get(c[1], []))]
        if not ready:
            loop = ", ".join(f"{c[0]}.{c[1]} -> {c[2]}.{c[3]}" for c in pending)
            raise MasterError(f"algebraic loop: these connections depend on each other through "
                              f"direct feedthrough: {loop}")
        for c in ready:
            pending.remove(c)
            order.append(c)
            done.add((c[2], c[3]))
    return order


class _Unit:
    """One FMU instance with its variables resolved to value references."""

    def __init__(self, name, fmu_path, workdir, callbacks):
        self.name = name
        try:
            self.md = read_model_description(str(fmu_path))
        except Exception as err:  # fmpy raises plain exceptions for bad zips or XML
            raise MasterError(f"{name}: {fmu_path} is not a readable FMU ({err})") from None
        if self.md.coSimulation is None:
            raise MasterError(f"{name}: {fmu_path} has no co-simulation interface")
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.unzipdir = extract(str(fmu_path), unzipdir=str(Path(workdir) / name))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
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

    def display(self, v):
        """(unit, display unit, factor, offset) of a Real variable."""
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
        disp, factor, offset = unit, 1.0, 0.0
        name = v.displayUnit
        u = self.units.get(unit)
        if name and u is not None:
            for d in u.displayUnits:
                if d.name == name:
                    disp, factor, offset = d.name, d.factor, d.offset
        return unit, disp, factor, offset

    def free(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()


class Master:
    """A system package loaded and ready to run.

    Parameters
    ----------
    ssp : path of the SSP package (``fmus/testbed.ssp``).
    parameters : {component: {name: SI value}} overriding the package's parameter sets.
    algorithm : "gauss-seidel" or "jacobi".
    disconnect : connections (start, start connector, end, end connector) to drop,
        e.g. to drive ``RateLoop.rate_command`` directly.
    guards : {"Component.variable": limit}: |value| beyond the limit stops the run.
    """

    def __init__(self, ssp, parameters=None, algorithm="gauss-seidel", disconnect=(), guards=None):
        if algorithm not in MASTERS:
            raise MasterError(f"unknown master {algorithm!r}; allowed: {', '.join(MASTERS)}")
        self.algorithm = algorithm
        self.ssp = Path(ssp)
        self.system = read_ssp(self.ssp)
        self.guards = dict(guards or {})
        self.messages = []
        self._workdir = tempfile.mkdtemp(prefix="testbed_run_")
        self.units = {}
        try:
            self._load(parameters or {}, set(map(tuple, disconnect)))
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------ set-up
    def _logger(self, env, instance, status, category, message):
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        who = instance.decode("utf-8", "replace") if isinstance(instance, bytes) else str(instance)
        self.messages.append((who, int(status), text))

    def _load(self, overrides, disconnect):
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = cb  # keep the ctypes objects alive
        try:
            with zipfile.ZipFile(self.ssp) as z:
                z.extractall(Path(self._workdir) / "ssp")
        except zipfile.BadZipFile as err:
            raise SystemFileError(f"{self.ssp} is not a valid SSP package ({err})") from None
        unknown = set(overrides) - set(self.system.components)
        if unknown:
            raise MasterError(f"unknown component(s) {', '.join(sorted(unknown))}; "
                              f"allowed: {', '.join(self.system.components)}")
        for name, source in self.system.components.items():
            self.units[name] = _Unit(name, Path(self._workdir) / "ssp" / source, self._workdir, cb)
        self.parameters = {}
        for name, unit in self.units.items():
            values = dict(self.system.parameters.get(name, {}))
            values.update(overrides.get(name, {}))
            for pname in values:
                unit.var(pname, ("parameter",))
            self.parameters[name] = values
        self._runs = 0
        # connections
        self.connections = []
        for a, ac, b, bc in self.system.connections:
            if (a, ac, b, bc) in disconnect:
                continue
            src = self.units[a].var(ac, ("output",))
            dst = self.units[b].var(bc, ("input",))
            self.connections.append((a, ac, b, bc, src.valueReference, dst.valueReference))
        self.external = {}  # "Component.variable" -> (unit, vr)
        for name, _, b, bc in self.system.inputs:
            self.external[name] = (b, self.units[b].var(bc, ("input",)).valueReference)
        self.order = self._causal_order()
        # recorded columns: every output of every FMU, plus the inputs driven from outside
        self.columns, self.meta, self._record = [], {}, []
        for name, unit in self.units.items():
            vrs = []
            for v in unit.outputs:
                if v.type != "Real":
                    continue
                u, disp, factor, offset = unit.display(v)
                col = f"{name}.{v.name}"
                self.columns.append(col)
                self.meta[col] = dict(unit=u, display_unit=disp, factor=factor, offset=offset,
                                      description=v.description or "")
                vrs.append(v.valueReference)
            self._record.append((unit, vrs))

    def _causal_order(self):
        deps = {name: u.deps for name, u in self.units.items()}
        return causal_order(self.connections, deps)

    # ------------------------------------------------------------ running
    def run(self, stop_time, inputs=None, progress=None):
        """Run from 0 to ``stop_time`` (s).

        ``inputs`` maps a system input (``position_command``) or an FMU input
        (``RateLoop.rate_command``) to an array of SI values at the communication
        points 0, h, 2h, ... (one more than the number of steps).
        """
        h = self.system.step_size
        n = int(round(stop_time / h))
        if n < 1 or not math.isfinite(stop_time) or abs(n * h - stop_time) > 1e-9:
            raise MasterError(f"stop time {stop_time!r} s must be a positive whole multiple of the {h} s step")
        drives = []
        for key, values in (inputs or {}).items():
            if key in self.external:
                comp, vr = self.external[key]
            elif "." in key and key.split(".", 1)[0] in self.units:
                comp, var = key.split(".", 1)
                vr = self.units[comp].var(var, ("input",)).valueReference
            else:
                raise MasterError(f"unknown input {key!r}; allowed: {', '.join(self.external)} "
                                  f"or Component.input")
            values = np.asarray(values, dtype=float)
            if values.shape != (n + 1,):
                raise MasterError(f"input {key!r} has {values.size} samples; {n + 1} needed")
            drives.append((self.units[comp].fmu, vr, values))
        for name, unit in self.units.items():
            if self._runs:
                unit.fmu.reset()
            unit.fmu.setupExperiment(startTime=0.0, stopTime=n * h)
            for pname, value in self.parameters[name].items():
                unit.set_parameter(pname, value)
        self._runs += 1
        for unit in self.units.values():
            unit.fmu.enterInitializationMode()
        # inputs of the first sample are known before initialization ends
        for fmu, vr, values in drives:
            fmu.setReal([vr], [values[0]])
        for unit in self.units.values():
            unit.fmu.exitInitializationMode()

        ncol = len(self.columns)
        data = np.empty((n + 1, ncol))
        time = np.arange(n + 1) * h
        guards = [(self.columns.index(k), k, lim) for k, lim in self.guards.items()]
        units = {name: u.fmu for name, u in self.units.items()}
        order = [(units[a], [svr], units[b], [dvr]) for a, ac, b, bc, svr, dvr in self.order]
        every = max(1, n // 50)
        for k in range(n + 1):
            t = k * h
            if self.algorithm == "gauss-seidel":
                for fmu, vr, values in drives:
                    fmu.setReal([vr], [values[k]])
                for src, svr, dst, dvr in order:
                    dst.setReal(dvr, src.getReal(svr))
                self._read(data[k])
            else:
                self._read(data[k])
                values_now = [src.getReal(svr) for src, svr, _, _ in order]
                for (src, svr, dst, dvr), v in zip(order, values_now):
                    dst.setReal(dvr, v)
                for fmu, vr, values in drives:
                    fmu.setReal([vr], [values[k]])
            self._check(data[k], t, guards)
            if k == n:
                break
            for name, fmu in units.items():
                try:
                    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
                except FMICallException as err:
                    why = "; ".join(m for who, s, m in self.messages if who == name) or str(err)
                    raise MasterError(f"{name} refused the step at t = {t:g} s: {why}") from None
            if progress is not None and k % every == 0:
                progress(k, n)
        return Result(time, data, list(self.columns), dict(self.meta), self.settings(stop_time))

    def _read(self, row):
        i = 0
        for unit, vrs in self._record:
            if vrs:
                row[i:i + len(vrs)] = unit.fmu.getReal(vrs)
                i += len(vrs)

    def _check(self, row, t, guards):
        if not np.all(np.isfinite(row)):
            bad = [c for c, v in zip(self.columns, row) if not math.isfinite(v)]
            raise DivergenceError(f"{self.algorithm} run diverged: {', '.join(bad)} not finite at t = {t:g} s")
        for i, name, limit in guards:
            if abs(row[i]) > limit:
                m = self.meta[name]
                f = m["factor"]
                raise DivergenceError(
                    f"{self.algorithm} run diverged: |{name}| = {abs(row[i]) * f:.4g} {m['display_unit']} at "
                    f"t = {t:.3f} s, beyond the {limit * f:.4g} {m['display_unit']} that a stable loop stays within")

    def settings(self, stop_time):
        return {
            "master": self.algorithm,
            "step_size_s": self.system.step_size,
            "stop_time_s": stop_time,
            "system": str(self.ssp),
            "fmu_guids": {name: u.md.guid for name, u in self.units.items()},
            "parameters": self.parameters,
            "connections": [f"{a}.{ac} -> {b}.{bc}" for a, ac, b, bc, _, _ in self.connections],
            "causal_order": [f"{a}.{ac} -> {b}.{bc}" for a, ac, b, bc, _, _ in self.order],
        }

    def close(self):
        for unit in self.units.values():
            try:
                unit.free()
            except Exception:
                pass
        self.units = {}
        shutil.rmtree(self._workdir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
