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
  Before the first step the initial values pass once through the connections
  in dependency order, as libcosim and Ecos do in initialization mode.

A run that diverges (a non-finite value or a guarded output beyond its limit)
stops with a message that names the variable, the time and the limit.

The stepping loop is planned once per run and then only executes the plan (the
Gauss-Seidel loop of the test bed takes 4 reads, 4 writes and 4 steps per
communication point, the fewest its connections allow). ``run(..., profile={})``
times every FMI call of the plan. The package's modules, along the master's jobs:

* ``plan``: the connections in causal order and the schedule of reads and writes;
* ``calls``: that schedule bound to ctypes buffers and the FMUs' C functions, and
  compiled into two straight-line functions (the fast calls);
* ``units``: one FMU instance through its life (load, instantiate, parameters,
  messages, free);
* ``record``: the record of a run, a chunk at a time, and its Result;
* this module: ``Master``, the run's life (load the package, initialize, step,
  stop, close), Ctrl-C and SIGTERM held between macro steps, and the thread of the FMI
  calls watched, so that a call that never returns cannot hold the run (``_supervised``).
"""

import ctypes
import math
import shutil
import sys
import tempfile
import threading
import time as _time
import zipfile
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from antenna_testbed.components.cores.parameters import SAMPLE_TIME

from .. import interrupts
from ..errors import CallTimeout, DivergenceError, FmuRefused, Interrupted, MasterError, RunStopped, SystemFileError
from ..system import read_ssp
from . import calls, plan
from .plan import causal_order
from .record import CHUNK, Result, _Abandoned, _Record, _steps
from .units import IN_CALL, _Unit

__all__ = ["CHUNK", "CallTimeout", "DivergenceError", "FmuRefused", "Interrupted", "MASTERS", "Master", "MasterError", "Result",
           "RunStopped", "causal_order"]

MASTERS = ("gauss-seidel", "jacobi")


GRACE = 5.0
"""Seconds the macro step in progress gets to end after a first Ctrl-C or SIGTERM; past them (or
at a second signal) the run ends without it, keeping what it recorded."""

POLL = 0.05
"""Seconds between two looks of the watcher at the thread that makes the FMI calls."""


def _main_thread():
    return threading.current_thread() is threading.main_thread()


def _stop_python_in(thread):
    """Raise ``_Abandoned`` in ``thread`` at its next Python bytecode: an FMU whose Python code
    loops (a pythonfmu FMU runs in this interpreter) then returns from its call with an error,
    instead of taking the GIL from this thread forever. A call blocked in C is not touched."""
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread.ident), ctypes.py_object(_Abandoned))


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
    step_size : the communication step (s), a whole fraction of the 5 ms sample period.
    call_timeout : seconds any one FMI call may take; a call that has not returned by then
        ends the run (``CallTimeout``, naming the FMU and the call), keeping what it recorded.
        None: no limit.

    In the main thread, or with a ``call_timeout``, the FMI calls are made in a thread of
    their own, watched from the calling thread: Ctrl-C or SIGTERM stops the run after the
    macro step in progress; a second signal, or a step that has not ended ``GRACE`` s after
    the first, ends it at once, and a call that never returns is left behind (its FMUs are
    then not freed: freeing an instance during a call of its own is undefined).
    """

    def __init__(self, ssp, parameters=None, algorithm="gauss-seidel", disconnect=(), guards=None, step_size=None,
                 call_timeout=None):
        if call_timeout is not None and not (isinstance(call_timeout, (int, float)) and not isinstance(
                call_timeout, bool) and math.isfinite(call_timeout) and call_timeout >= 2 * POLL):
            raise MasterError(f"call time limit {call_timeout!r} s is not allowed; allowed: a positive number of "
                              f"seconds, at least {2 * POLL:g} (the calls are watched every {POLL:g} s), or None "
                              f"for no limit")
        self.call_timeout = None if call_timeout is None else float(call_timeout)
        self._abandoned = None           # the error that ended a run without its FMI thread
        if algorithm not in MASTERS:
            raise MasterError(f"unknown master {algorithm!r}; allowed: {', '.join(MASTERS)}")
        self.algorithm = algorithm
        self.ssp = Path(ssp)
        self.system = read_ssp(self.ssp)
        if step_size is not None:
            h = float(step_size) if isinstance(step_size, (int, float)) else math.nan
            if not (math.isfinite(h) and 1e-6 <= h <= 1.0):
                raise MasterError(f"communication step {step_size!r} s is not allowed; allowed: 1e-6 to 1 s "
                                  f"(the controllers sample at {self.system.step_size:g} s whatever the step)")
            per_sample = SAMPLE_TIME / h
            if abs(per_sample - round(per_sample)) > 1e-9 * per_sample or round(per_sample) < 1:
                raise MasterError(
                    f"communication step {step_size!r} s does not divide the controllers' {SAMPLE_TIME * 1e3:g} ms "
                    f"sample period; allowed: {SAMPLE_TIME * 1e3:g} ms divided by a whole number ({SAMPLE_TIME * 1e3:g}, "
                    f"{SAMPLE_TIME * 5e2:g}, {SAMPLE_TIME * 1e3 / 4:g}, 1, 0.5 ms, ...). A step that ends between "
                    f"samples hands the controllers inputs up to a step old, and one longer than a sample holds "
                    f"them for several: with the paper's gains a 3 ms step diverges. The FMUs take any step; the "
                    f"paper's loop needs one of these")
            self.system = replace(self.system, step_size=h)
        self.guards = dict(guards or {})
        self.messages = []
        self._workdir = tempfile.mkdtemp(prefix="testbed_run_")
        self.units = {}
        try:
            with interrupts.held() as noted:         # loading calls into the FMUs too
                self._supervised(lambda: self._load(parameters or {}, set(map(tuple, disconnect))), noted)
                interrupts.check(0.0)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------ set-up
    def _logger(self, env, instance, status, category, message):
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        who = instance.decode("utf-8", "replace") if isinstance(instance, bytes) else str(instance)
        self.messages.append((who, int(status), text.replace("%%", "%")))

    def _load(self, overrides, disconnect):
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = cb  # keep the ctypes objects alive
        try:
            with zipfile.ZipFile(self.ssp) as z:
                z.extractall(Path(self._workdir) / "ssp")
        except (zipfile.BadZipFile, zlib.error, EOFError) as err:    # not a zip, or a member's data corrupt
            raise SystemFileError(f"{self.ssp} is not a valid SSP package ({type(err).__name__}: {err}); rebuild "
                                  f"it with 'testbed build'") from None
        except OSError as err:           # the temporary folder, not the package
            raise MasterError(f"{self.ssp} cannot be unpacked into the temporary folder {self._workdir}: "
                              f"{err.strerror or err}; free space there, or set TMPDIR to a folder with room "
                              f"and write access") from None
        self._check_components(overrides)
        for name, source in self.system.components.items():
            self.units[name] = _Unit(name, Path(self._workdir) / "ssp" / source, self._workdir, cb, self.messages,
                                     guid=self.system.guids.get(name), source=source)
        self.parameters = {}
        for name, unit in self.units.items():
            values = dict(self.system.parameters.get(name, {}))
            values.update(overrides.get(name, {}))
            for pname in values:
                unit.var(pname, ("parameter",))
            self.parameters[name] = values
            for vname in self.system.start_values.get(name, {}):
                v = unit.vars.get(vname)
                if v is None or v.causality != "input":
                    known = sorted(n for n, x in unit.vars.items() if x.causality in ("parameter", "input"))
                    raise SystemFileError(f"{self.ssp}: the parameter set of {name} names {vname!r}, which is "
                                          f"neither a parameter nor an input of {name}; allowed: {', '.join(known)}")
        self._runs = 0
        # connections
        absent = disconnect - set(map(tuple, self.system.connections))
        if absent:
            raise MasterError(f"cannot cut {', '.join(f'{a}.{ac} -> {b}.{bc}' for a, ac, b, bc in sorted(absent))}: "
                              f"not a connection of {self.ssp}; its connections: "
                              + ", ".join(f"{a}.{ac} -> {b}.{bc}" for a, ac, b, bc in self.system.connections))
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

    def _check_components(self, overrides):
        """MasterError naming the components of ``overrides`` that the package does not hold."""
        unknown = sorted(set(overrides) - set(self.system.components))
        if not unknown:
            return
        why = ""
        if "Wind" in unknown:
            why = "; the Wind FMU is in testbed-wind.ssp and testbed-lqg.ssp (the wind-gusts scenario drives its core "\
                  "on a package without it)"
        if "LQGDesign" in unknown:
            why = ("; LQGDesign's values are build-time values, carried in LQGRateLoop.fmu as its design "
                   "(components.fmu.build.build_fmus(..., designs={'LQGRateLoop': {'LQGDesign': {...}}}), docs/LQG.md)")
        raise MasterError(f"unknown component(s) {', '.join(unknown)}: not in {self.ssp}; allowed: "
                          f"{', '.join(self.system.components)}{why}")

    def set_parameters(self, overrides):
        """Replace the parameter overrides for the next runs: {component: {name: SI value}} over
        the package's parameter sets (the FMUs stay loaded; each run resets them)."""
        self._check_components(overrides)
        parameters = {}
        for name, unit in self.units.items():
            values = dict(self.system.parameters.get(name, {}))
            values.update(overrides.get(name, {}))
            for pname in values:
                unit.var(pname, ("parameter",))
            parameters[name] = values
        self.parameters = parameters

    # ------------------------------------------------------------ running
    def run(self, stop_time, inputs=None, progress=None, profile=None, sink=None, chunk=CHUNK):
        """Run from 0 to ``stop_time`` (s).

        ``inputs`` maps a system input (``position_command``) or an FMU input
        (``RateLoop.rate_command``) to its SI values at the communication points 0, h,
        2h, ...: an array of one more than the number of steps, or a function of the
        time array, evaluated ``chunk`` points at a time (so that a long run holds no
        more than that).

        ``sink``, if given, receives the record ``chunk`` points at a time as they are
        made: ``sink.write(time, data, driven)`` with the times (s), a (points, columns)
        array of the outputs (SI, in the order of ``self.columns``) and {input: values}
        of the driven inputs; the returned Result then holds no samples (memory flat in
        simulated time). Without a sink the Result holds them all.

        A run that cannot go on raises ``RunStopped`` (``DivergenceError``,
        ``FmuRefused``), Ctrl-C or SIGTERM ``Interrupted``; either way every complete
        sample up to the stop has gone to the sink, or is in the exception's ``result``.

        ``profile``, a dict, receives the time spent in each FMI call of the stepping
        loop: ``{"Unit.fmi2GetReal": [calls, seconds], ...}`` (timing each call costs
        time of its own; use it to see where the time goes, not to time the run).
        """
        h = self.system.step_size
        n = _steps(stop_time, h)
        self._mark = len(self.messages)
        drives = [self._drive(key, source, n, h) for key, source in (inputs or {}).items()]
        chunk = max(1, min(int(chunk), n + 1))
        for d in drives:
            d["buffer"] = [0.0] * chunk          # refilled in place, a chunk at a time
        record = _Record(self, n, h, chunk, drives, sink)
        threads = threading.active_count() if self._watched() else None   # the watcher waits without the GIL

        def work():
            return self._run(stop_time, n, h, drives, record, progress, profile, threads, noted)

        def close(err):
            """Close the record for the watcher; False if the FMI thread closed it first."""
            def settings(count):
                err.time = (count - 1) * h if count else math.nan
                return self.settings(stop_time, stopped=err)
            err.result = record.close(settings, unless_closed=True)
            return err.result is not None

        with interrupts.held() as noted:   # every FMI call of the run, initialization included
            return self._supervised(work, noted, record, close)

    def _run(self, stop_time, n, h, drives, record, progress, profile, threads, noted):
        """The run itself (``run``), in the thread that makes the FMI calls."""
        self._initialize(n, h, drives)
        plan = self._plan([(d["comp"], d["vr"], d["buffer"]) for d in drives], profile, threads=threads)
        exchange, advance = self._compile(plan)
        rowview = np.frombuffer(plan["row"], dtype=float, count=len(self.columns))
        first_exchange, first_view = exchange, rowview
        if self.algorithm == "jacobi":
            # as libcosim and Ecos, which iterate the exchange in initialization mode: the
            # initial values pass through the feedthrough chain, in dependency order, once
            # before the first step; from then on every exchange follows the steps
            first = self._plan([(d["comp"], d["vr"], d["buffer"]) for d in drives], profile,
                               algorithm="gauss-seidel", threads=threads)
            first_exchange, _ = self._compile(first)
            first_view = np.frombuffer(first["row"], dtype=float, count=len(self.columns))
        guards = [(self.columns.index(k), k, lim) for k, lim in self.guards.items()]
        try:
            record.fill_inputs(0)
            first_exchange(0)
            record.add(first_view)
            self._check(first_view, 0.0, guards)
            if noted:
                raise Interrupted(interrupts.take(), 0.0)
            self._loop(n, h, exchange, advance, rowview, guards, progress, noted, record)
        except _Abandoned:
            raise
        except (RunStopped, Interrupted) as err:
            err.time = (record.count - 1) * h if record.count else math.nan
            err.result = record.close(self.settings(stop_time, stopped=err))
            raise
        except Exception as err:               # a fault of the master itself: keep what was made
            if record.sink_failed:             # ... unless it is the sink's: it says what it kept
                raise
            stopped = RunStopped(f"the run failed at t = {max(0, record.count - 1) * h:g} s: "
                                 f"{type(err).__name__}: {err}", reason=f"{type(err).__name__}: {err}")
            stopped.time = (record.count - 1) * h if record.count else math.nan
            stopped.result = record.close(self.settings(stop_time, stopped=stopped))
            raise stopped from err
        return record.close(self.settings(stop_time))

    # ------------------------------------------------------------ watching the FMI calls
    def _watched(self):
        """True if the FMI calls go to a thread of their own (``_supervised``)."""
        return self.call_timeout is not None or _main_thread()

    def _supervised(self, work, noted, record=None, close=None):
        """``work()``, which makes FMI calls, run so that a call that never returns cannot hold
        the run: in a thread of its own, watched from this one every ``POLL`` s.

        The watcher ends the run when a second signal has come, when the first is ``GRACE`` s
        old and the work still runs, or when one FMI call has run past ``call_timeout``. It then
        closes the record (``close(err)``: every complete sample to the sink, marked partial)
        and raises; the work's thread is left to its call and dropped when it comes back.
        Outside the main thread and without a time limit the work runs here.
        """
        if not self._watched():
            return work()
        outcome = {}
        done = threading.Event()

        def body():
            try:
                outcome["value"] = work()
            except _Abandoned:
                pass
            except BaseException as err:
                outcome["error"] = err
            finally:
                done.set()

        thread = threading.Thread(target=body, name="testbed FMI calls", daemon=True)
        thread.start()
        first_signal, last_call, since = None, None, _time.monotonic()
        while not done.wait(POLL):
            now = _time.monotonic()
            if noted and first_signal is None:
                first_signal = now
            where = self._call_in_progress(thread.ident)
            key = (record.count if record is not None else 0, where)
            if key != last_call:
                last_call, since = key, now
            err = None
            at = f" at t = {(record.count - 1) * self.system.step_size:g} s" if record and record.count else ""
            if noted and (len(noted) > 1 or now - first_signal > GRACE):
                why = ("a second signal came" if len(noted) > 1 else
                       f"the step in progress had not ended {GRACE:g} s after it")
                err = Interrupted(interrupts.take(), detail=f"{why}, and the run ended without waiting for "
                                  f"{self._describe(where)}")
            elif self.call_timeout is not None and where is not None and now - since > self.call_timeout:
                who, call = where
                err = CallTimeout(f"{who}: {call}{at} had not returned after {self.call_timeout:g} s (the call "
                                  f"time limit), and the run ended without waiting for it", component=who,
                                  reason=f"{call} took longer than {self.call_timeout:g} s")
            if err is not None:
                # the record is closed first, under its lock: if the FMI thread has closed it
                # already (its run ended by itself meanwhile), that thread's own outcome stands
                if close is not None and not close(err):
                    break
                self._abandoned = err
                err.abandoned = True
                _stop_python_in(thread)
                if isinstance(err, Interrupted):
                    err.args = (err.text(),)
                raise err
        thread.join()
        if "error" in outcome:
            raise outcome["error"]
        return outcome.get("value")

    def _call_in_progress(self, ident):
        """(FMU, FMI function) that the thread ``ident`` is in, or None (between calls)."""
        frame = sys._current_frames().get(ident)
        while frame is not None:
            table = getattr(self, "_plan_calls", {}).get(frame.f_code)
            if table is not None:
                return table.get(frame.f_lineno)
            frame = frame.f_back
        return IN_CALL.get(ident)

    @staticmethod
    def _describe(where):
        return f"{where[0]}'s {where[1]}" if where else "the call in progress"

    def _drive(self, key, source, n, h):
        """An input driven from outside: its FMU, value reference, and a function of the time array."""
        if key in self.external:
            comp, vr = self.external[key]
        elif "." in key and key.split(".", 1)[0] in self.units:
            comp, var = key.split(".", 1)
            vr = self.units[comp].var(var, ("input",)).valueReference
            fed = [c for c in self.connections if (c[2], c[3]) == (comp, var)]
            if fed:
                a, ac = fed[0][:2]
                raise MasterError(f"input {key!r} is fed by {a}.{ac} in {self.ssp}: it cannot be driven from outside "
                                  f"too; allowed: inputs that no connection feeds, e.g. in a package without {a}")
        else:
            raise MasterError(f"unknown input {key!r}; allowed: {', '.join(self.external)} or Component.input")
        if callable(source):
            signal_of = source
        else:
            values = np.asarray(source, dtype=float)
            if values.shape != (n + 1,):
                raise MasterError(f"input {key!r} has {values.size} samples; {n + 1} needed (one per "
                                  f"communication point from 0 to the stop time)")
            signal_of = None
        return {"key": key, "comp": comp, "vr": vr, "signal": signal_of, "values": None if signal_of else values}

    def _initialize(self, n, h, drives):
        """Reset (from the second run on), set up, set the parameters and initialize every FMU."""
        for name, unit in self.units.items():
            if self._runs:
                if unit.initialized:
                    unit.call("terminate")
                    unit.initialized = False
                unit.call("reset")
            unit.call("setupExperiment", None, 0.0, n * h)
            unit.set_parameters(self.parameters[name])
        self._runs += 1
        for unit in self.units.values():
            unit.call("enterInitializationMode")
        # inputs of the first sample are known before initialization ends
        for d in drives:
            first = d["values"][0] if d["signal"] is None else float(np.asarray(d["signal"](np.zeros(1)))[0])
            self.units[d["comp"]].call("setReal", [d["vr"]], [first])
        for unit in self.units.values():
            unit.call("exitInitializationMode")
            unit.initialized = True

    def _loop(self, n, h, exchange, advance, rowview, guards, progress, noted, record):
        """Communication points 1..n: exchange, record, check; steps between. An interrupt
        (Ctrl-C, SIGTERM) takes effect after the macro step in progress, never inside an FMI call."""
        every = max(1, n // 100)
        inf = math.inf
        chunk = record.chunk
        fill, add = record.fill_inputs, record.add
        for k in range(n + 1):
            if k:
                kk = k % chunk
                if not kk:
                    fill(k)
                exchange(kk)                        # inputs set and outputs read, into the row
                add(rowview)
                if not rowview.dot(rowview) < inf:  # a NaN or an infinity somewhere (or an overflow)
                    self._check(rowview, k * h, guards)
                for i, name, limit in guards:
                    if abs(rowview[i]) > limit:
                        self._check(rowview, k * h, guards)
            if k == n:
                break
            advance(k * h)                          # every FMU steps from t = k h
            if noted:
                raise Interrupted(interrupts.take(), k * h)
            if progress is not None and k % every == 0:
                progress(k, n)
        if progress is not None:
            progress(n, n)

    def _compile(self, plan):
        """The plan as ``exchange(k)`` and ``advance(t)`` (``calls.compile_plan``)."""
        exchange, advance = calls.compile_plan(plan, lambda who: self.units[who].reasons(self._mark))
        self._plan_calls = {f.__code__: f.calls for f in (exchange, advance)}
        return exchange, advance

    def _plan(self, drives, profile=None, algorithm=None, threads=None):
        """The FMI calls of one communication point, with their buffers: the schedule of
        ``plan.schedule`` for this package and ``algorithm``, bound by ``calls.bind``."""
        row = (ctypes.c_double * max(1, len(self.columns)))()
        column = {}                      # (unit, vr) -> index in row
        reads = {}                       # unit -> (vrs, offset)
        i = 0
        for unit, vrs in self._record:
            reads[unit.name] = (list(vrs), i)
            for vr in vrs:
                column[(unit.name, vr)] = i
                i += 1
        for a, ac, b, bc, svr, dvr in self.order:
            if (a, svr) not in column:
                raise MasterError(f"connection {a}.{ac} -> {b}.{bc}: only Real variables can be connected")
        inputs_vr = {name: {v.name: v.valueReference for v in u.md.modelVariables if v.causality == "input"}
                     for name, u in self.units.items()}
        deps = {name: u.deps for name, u in self.units.items()}
        steps = plan.schedule(list(self.units), self.order, reads, column, drives, deps, inputs_vr,
                              algorithm or self.algorithm, self.system.conversions)
        return calls.bind(steps, self.units, row, drives, self.system.step_size, profile, threads)

    def _check(self, row, t, guards):
        if not np.all(np.isfinite(row)):
            bad = [c for c, v in zip(self.columns, row) if not math.isfinite(v)]
            raise DivergenceError(f"{self.algorithm} run diverged: {', '.join(bad)} not finite at t = {t:g} s",
                                  component=bad[0].split(".")[0], reason=f"{bad[0]} not finite")
        for i, name, limit in guards:
            if abs(row[i]) > limit:
                m = self.meta[name]
                f = m["factor"]
                raise DivergenceError(
                    f"{self.algorithm} run diverged: |{name}| = {abs(row[i]) * f:.4g} {m['display_unit']} at "
                    f"t = {t:.3f} s, beyond the {limit * f:.4g} {m['display_unit']} that a stable loop stays within",
                    component=name.split(".")[0],
                    reason=f"|{name}| = {abs(row[i]) * f:.4g} {m['display_unit']}, beyond {limit * f:.4g}")

    def settings(self, stop_time, stopped=None):
        """What the run was: master, step, system, GUIDs, parameters, coupling; and, for a run
        that stopped early, ``partial`` (reason, time, component, signal)."""
        out = {
            "master": self.algorithm,
            "step_size_s": self.system.step_size,
            "stop_time_s": stop_time,
            "system": str(self.ssp),
            "fmu_guids": {name: u.md.guid for name, u in self.units.items()},
            "parameters": self.parameters,
            "connections": [self._link(c) for c in self.connections],
            "causal_order": [f"{a}.{ac} -> {b}.{bc}" for a, ac, b, bc, _, _ in self.order],
        }
        if stopped is not None:
            out["partial"] = {
                "reason": getattr(stopped, "reason", None) or str(stopped),
                "time_s": stopped.time,
                "component": getattr(stopped, "component", None),
                "signal": stopped.signal.name if isinstance(stopped, Interrupted) else None,
                "kind": type(stopped).__name__,
            }
        return out

    def _link(self, connection):
        """"a.ac -> b.bc", with the conversion it makes in parentheses."""
        a, ac, b, bc = connection[:4]
        conv = self.system.conversions.get((a, ac, b, bc))
        return f"{a}.{ac} -> {b}.{bc}" + (f" ({conv.text})" if conv else "")

    def close(self):
        if self._abandoned is not None:
            # a call is still in progress in the abandoned thread: freeing an instance under it is
            # undefined (a crash, with luck); the instances go with the process
            self.units = {}
            shutil.rmtree(self._workdir, ignore_errors=True)
            return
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
