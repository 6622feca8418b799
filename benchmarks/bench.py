"""``testbed bench``: the cost of a 5 ms macro step, in one process and one run; and sweeps.

    testbed bench                      # results/benchmarks.csv, sweep-benchmarks.csv, benchmarks.json
    testbed bench --repeats 9 --force
    testbed bench --no-sweep           # the macro-step table only
    testbed bench --quick --out /tmp/b # short scenarios, one repetition of the sweeps (a smoke test)

Scenarios: the 10-deg position step over 20 s (``large-step``) and a 2 s position
sine at 16 Hz (``sine-16Hz``, 0.001 deg). Implementations, all on the same
scenarios and, for the FMU ones, the same FMUs (``fmus/testbed.ssp``):

1. ``core``: the plain-Python cores of the four components stepped together
   (``components.cores.loop.ClosedLoop``): the in-process baseline, no FMU boundary;
2. ``orchestrator-gauss-seidel`` and ``orchestrator-jacobi``: this project's
   master (``orchestrator.engine.master.Master``) on the four FMUs;
3. ``libcosim``: the Open Simulation Platform's libcosim (PyPI ``libcosimpy``)
   loading ``fmus/testbed.ssp``;
4. ``fmpy.ssp``: fmpy's own SSP simulation of the package.

libcosim and fmpy.ssp couple as the Jacobi master does (every FMU steps, then the
outputs are exchanged); with the paper's rate gain that loop is unstable
(docs/COUPLING.md), so the Jacobi-type rows run with the Jacobi-stable set
(``RateLoop.k_rate = 0.3``, ``PositionController.anti_windup = true``), marked
``[k_rate=0.3,anti_windup=true]``, and their ``ratio_to_core``
is taken against the core run with that set too.

``us_per_step`` is the marginal cost of a macro step: the median wall time of a
full run minus that of a one-step run, over the steps between (after a warm-up
run; ``--repeats`` runs each, more for short runs so that the full runs add up to
a second at least), so that what each tool does once per run (reset, parameters,
initialization; libcosim's and fmpy's loading) is left out; that set-up time is
reported apart in the JSON sidecar. Every implementation records every output of
every FMU at every step. libcosim is timed over ``simulate_until`` (or its steps,
where the sine is fed to it step by step through an override manipulator).
``peak_mem_mb`` is the peak of Python's heap during one more full run
(``tracemalloc``, NumPy arrays included; libcosim's own C++ heap is not seen).
The figures are ratios from one run on one machine, never assertions of the test
suite; the machine's description and load average go into the JSON sidecar.

Where a target is out of reach, the JSON sidecar shows where the time goes: the
cost of each FMI call of the orchestrator's stepping loop, the floor of an FMI
call into a pythonfmu FMU, and the cost of each core per step.

The sweeps (``benchmarks/sweep-40.toml``, ``benchmarks/sweep-40-bandwidth.toml``,
``benchmarks/sweep-160.toml``) run serially (in this process, no Dask), on a local cluster of one and of
``--workers`` processes and on an external Dask scheduler with ``--workers``
workers (started here on 127.0.0.1 and stopped after); ``sweep-benchmarks.csv``
gives their wall times, runs per second, the ratio to the serial time and whether
their metrics equal the serial ones exactly. ``python -m antenna_testbed.benchmarks.sweep_scaling``
measures runs per second against the number of runs and of workers.
"""

import argparse
import ctypes
import json
import math
import os
import platform
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

from antenna_testbed.components.cores.loop import ClosedLoop
from antenna_testbed.components.cores.parameters import JACOBI_STABLE, SAMPLE_TIME, by_component
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.engine import export
from antenna_testbed.orchestrator.engine.display import plain
from antenna_testbed.orchestrator.engine.errors import UsageError
from antenna_testbed.orchestrator.engine.master import Master
from antenna_testbed.orchestrator.engine.master.calls import _timed
from antenna_testbed.orchestrator.frontends.sweeps import METRICS, LocalScheduler, Sweep, load_spec
from antenna_testbed.orchestrator.studies import scenarios

COLUMNS = ["scenario", "implementation", "us_per_step", "real_time_factor", "ratio_to_core", "peak_mem_mb"]
CSV_NAME, JSON_NAME = "benchmarks.csv", "benchmarks.json"
SINE_AMPLITUDE = 0.001 * DEG
MIN_TIMED_S = 1.0   # each implementation's full runs add up to at least this (short runs repeat more)
QUICK_TIMED_S = 0.05  # the same with --quick: a smoke test of the machinery, not a measurement
STABLE = by_component(JACOBI_STABLE)
STABLE_TAG = "[" + ",".join(f"{k.split('.')[1]}={str(v).lower() if isinstance(v, bool) else format(v, 'g')}"
                            for k, v in JACOBI_STABLE.items()) + "]"


class BenchError(UsageError):
    """A benchmark argument that cannot be used."""


# ------------------------------------------------------------------ scenarios
def bench_scenarios(quick=False):
    """{name: (Scenario, stop time)}: the 10-deg step over 20 s and the 2 s sine at 16 Hz."""
    step = scenarios.get("large-step")
    sine = scenarios.sine(16.0, SINE_AMPLITUDE, 2.0)
    if quick:
        return {step.name: (step, 1.0), sine.name: (sine, 0.5)}
    return {step.name: (step, 20.0), sine.name: (sine, 2.0)}


# ------------------------------------------------------------------ runners
class Unavailable(Exception):
    """An implementation that cannot run here; the message says why."""


def marginal(once, steps, repeats, min_timed_s=None):
    """(seconds per macro step, seconds of setup per run, final value) of ``once(n_steps)``.

    ``once(k)`` runs k macro steps from scratch and returns (elapsed seconds, final
    antenna position). The cost per step is the difference between a full run and a
    one-step run, over the steps between: what one more macro step costs, with the
    set-up of a run (reset, parameters, initialization, first step) left out of it
    and reported apart. Short runs are repeated more than ``repeats`` times, up to 50, so that
    the full runs add up to at least ``MIN_TIMED_S``, and so are runs whose difference is not
    yet positive (the scatter of a costly set-up, fmpy.ssp's, can exceed a short run's steps);
    after 50 the implementation is ``Unavailable``.
    """
    once(steps)                                   # warm-up: kernels compiled, caches filled
    t_full = once(steps)[0]
    # a short run is repeated more, so that the medians rest on at least a second of full runs
    floor = MIN_TIMED_S if min_timed_s is None else min_timed_s
    repeats = max(repeats, min(50, math.ceil(floor / max(t_full, 1e-6))))
    full, short, final = [], [], math.nan
    while True:
        elapsed, final = once(steps)
        full.append(elapsed)
        short.append(once(1)[0])
        per_step = (statistics.median(full) - statistics.median(short)) / (steps - 1)
        if len(full) >= repeats and per_step > 0:
            return per_step, statistics.median(short) - per_step, final
        if len(full) >= 50:
            # the set-up's scatter hides the steps: a figure would be noise (or negative)
            raise Unavailable(f"over {len(full)} repeats the {steps - 1} steps of a run cost no more than the "
                              f"scatter of its set-up ({statistics.median(short) * 1e3:.1f} ms): run longer "
                              f"(without --quick)")


def _samples(scenario, stop):
    t, u = scenario.samples(stop)
    return u, len(u) - 1


def core_runner(scenario, stop, params):
    u, steps = _samples(scenario, stop)
    commands = (u / DEG).tolist()

    def once(k):
        t0 = time.perf_counter()
        out = ClosedLoop(params).run(commands[:k + 1])
        return time.perf_counter() - t0, out[-1]["antenna_position"] / DEG
    return once, steps, None


def orchestrator_runner(ssp, scenario, stop, params, algorithm):
    u, steps = _samples(scenario, stop)
    master = Master(ssp, params, algorithm=algorithm, disconnect=scenario.disconnect)
    h = SAMPLE_TIME

    def once(k):
        t0 = time.perf_counter()
        res = master.run(k * h, {scenario.input: u[:k + 1]})
        return time.perf_counter() - t0, res["Plant.antenna_position"][-1] / DEG
    return once, steps, master


def _libcosim():
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    except ImportError as err:  # pragma: no cover - depends on the platform's wheel
        raise Unavailable(f"libcosimpy is not importable ({err})") from None
    log_output_level(CosimLogLevel.ERROR)
    return CosimExecution


def libcosim_runner(ssp, scenario, stop, params):
    """libcosim on the package; the time of its stepping (loading the execution is not timed)."""
    CosimExecution = _libcosim()
    from libcosimpy._internal import libcosimc
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    if scenario.input != scenarios.POSITION_INPUT:
        raise Unavailable("only position-command scenarios are wired for libcosim here")
    u, steps = _samples(scenario, stop)
    h_ns = int(round(SAMPLE_TIME * 1e9))
    constant = bool(np.all(u == u[0]))
    set_real = libcosimc().cosim_manipulator_slave_set_real
    set_real.restype = ctypes.c_int
    values = u.tolist()

    def once(k):
        ex = CosimExecution.from_ssp_file(str(ssp), step_size=h_ns)
        index = {i.name.decode(): i.index for i in ex.slave_infos()}
        variables = {name: {v.name.decode(): v for v in ex.slave_variables(i)} for name, i in index.items()}
        for comp, comp_values in params.items():
            for name, value in comp_values.items():
                ex.real_initial_value(index[comp], variables[comp][name].reference, float(value))
        pc = index["PositionController"]
        vr = variables["PositionController"]["position_command"].reference
        ex.real_initial_value(pc, vr, float(u[0]))
        # record every output of every FMU at every step, as the orchestrator does
        observer = CosimObserver.create_time_series(buffer_size=k + 1)
        ex.add_observer(observer)
        last = CosimObserver.create_last_value()
        ex.add_observer(last)
        for comp, i in index.items():
            for v in variables[comp].values():
                if v.causality == CosimVariableCausality.OUTPUT.value and v.type == CosimVariableType.REAL.value:
                    observer.start_time_series(i, v.reference, CosimVariableType.REAL)
        if constant:
            t0 = time.perf_counter()
            ok = ex.simulate_until(k * h_ns)
            elapsed = time.perf_counter() - t0
        else:
            # the command is fed step by step through an override manipulator, called
            # directly with preallocated buffers (libcosimpy's wrapper rebuilds them per call)
            manipulator = CosimManipulator.create_override()
            ex.add_manipulator(manipulator)
            ptr = manipulator.ptr()
            vrs = (ctypes.c_uint32 * 1)(vr)
            value = (ctypes.c_double * 1)()
            one = ctypes.c_size_t(1)
            slave = ctypes.c_int(pc)
            t0 = time.perf_counter()
            ok = True
            for j in range(k):
                value[0] = values[j + 1]
                set_real(ptr, slave, vrs, one, value)
                ok = ex.step(1) and ok
            elapsed = time.perf_counter() - t0
        if not ok:
            raise Unavailable("libcosim stopped with an error (its log has the reason)")
        ap = variables["Plant"]["antenna_position"].reference
        return elapsed, last.last_real_values(index["Plant"], [ap])[0] / DEG

    try:
        once(1)
    except Unavailable:
        raise
    except Exception as err:
        raise Unavailable(f"libcosim could not load or run {ssp.name}: {err}") from None
    return once, steps, None


def fmpy_ssp_runner(ssp, scenario, stop, params):
    """fmpy.ssp.simulate_ssp on the package (each call unzips it and instantiates the FMUs)."""
    from types import SimpleNamespace

    from fmpy.ssp.simulation import simulate_ssp

    if scenario.input != scenarios.POSITION_INPUT:
        raise Unavailable("only position-command scenarios apply")
    u, steps = _samples(scenario, stop)
    if not np.all(u == u[0]):
        raise Unavailable("fmpy.ssp drives only inputs that a system connector feeds, and the package "
                          "declares position_command in an annotation (for libcosim's and Ecos' sake), "
                          "so a time-varying command cannot reach the FMU; a constant one goes in as a "
                          "start value")
    entries = [SimpleNamespace(name=f"{c}.{n}", value=v) for c, values in params.items() for n, v in values.items()]
    entries.append(SimpleNamespace(name="PositionController.position_command", value=float(u[0])))
    parameter_set = SimpleNamespace(parameters=entries)

    def once(k):
        t0 = time.perf_counter()
        res = simulate_ssp(str(ssp), stop_time=k * SAMPLE_TIME, step_size=SAMPLE_TIME, parameter_set=parameter_set)
        elapsed = time.perf_counter() - t0
        names = res.dtype.names
        return elapsed, (res["Plant.antenna_position"][-1] / DEG if "Plant.antenna_position" in names else math.nan)

    try:
        once(1)
    except Exception as err:
        raise Unavailable(f"fmpy.ssp could not run {ssp.name}: {err}") from None
    return once, steps, None


def peak_mb(run):
    """Peak of Python's heap (MB) during ``run()``."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        run()
        return tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


# ------------------------------------------------------------------ where the time goes
def _timing_inflation(n=20000):
    """us that timing one call adds to its measured time (the clock read inside the interval)."""
    trivial = ctypes.PyDLL(None).abs
    trivial.restype = ctypes.c_int
    arg = ctypes.c_int(1)
    prof = {}
    timed = _timed(trivial, prof, "x")
    t0 = time.perf_counter()
    for _ in range(n):
        trivial(arg)
    raw = (time.perf_counter() - t0) / n
    for _ in range(n):
        timed(arg)
    return max(0.0, (prof["x"][1] / prof["x"][0] - raw) * 1e6)


def profile_fmi_calls(master, scenario, stop):
    """Time of each FMI call of the orchestrator's loop: {label: [calls per step, us per call, us per step]}
    (each figure less what timing a call adds)."""
    t, u = scenario.samples(stop)
    prof = {}
    master.run(stop, {scenario.input: u}, profile=prof)
    steps = len(u) - 1
    inflation = _timing_inflation()
    calls = {}
    for label, (n, sec) in sorted(prof.items(), key=lambda kv: -kv[1][1]):
        per_call = max(0.0, sec / n * 1e6 - inflation)
        calls[label] = [n / steps, per_call, per_call * n / steps]
    return {"calls": calls, "us_per_step_in_fmi_calls": sum(c[2] for c in calls.values()),
            "timing_inflation_us_per_call": inflation,
            "columns": ["calls per step", "us per call", "us per step"]}


def master_loop_cost(master, scenario, stop, min_timed_s=None):
    """us per step of the orchestrator's own loop and recording: a run whose FMI calls are replaced
    by a C function that does nothing, less the cost of those calls."""
    trivial = ctypes.PyDLL(None).abs      # abs(0) == 0: "OK" for every call
    trivial.restype = ctypes.c_int
    zero = ctypes.c_int(0)
    plan = master._plan

    counts = []

    def dummy_plan(drives, profile=None, **options):
        p = plan(drives, profile, **options)
        counts.append(len(p["ops"]) + len(p["steppers"]))
        p["ops"] = [(trivial, (zero,) + args[1:], copies, what) for _, args, copies, what in p["ops"]]
        p["steppers"] = [(trivial, (zero,) + args[1:], name) for _, args, name in p["steppers"]]
        return p

    u, steps = _samples(scenario, stop)
    h = SAMPLE_TIME
    master._plan = dummy_plan
    try:
        def once(k):
            t0 = time.perf_counter()
            master.run(k * h, {scenario.input: u[:k + 1]})
            return time.perf_counter() - t0, math.nan
        per_step, _, _ = marginal(once, steps, 5, min_timed_s)
    finally:
        del master._plan
    # the dummy calls cost what ctypes takes to pass such arguments: subtract it (it is the FMU
    # boundary's, not the loop's)
    n = 20000
    args4 = (zero, (ctypes.c_uint * 2)(), ctypes.c_size_t(2), (ctypes.c_double * 2)())
    t0 = time.perf_counter()
    for _ in range(n):
        trivial(*args4)
    call = (time.perf_counter() - t0) / n
    return max(0.0, (per_step - counts[-1] * call) * 1e6)


def where_the_time_goes(report, rows):
    """The orchestrator's macro step split into the cores' work, the FMU boundary and the master."""
    prof = report["profile"]
    fmi, cores = prof.get("fmi_calls_gauss_seidel_large_step"), prof.get("core_components_large_step")
    gs = next((r for r in rows if r["scenario"] == "large-step" and r["implementation"] == "orchestrator-gauss-seidel"
               and r["us_per_step"]), None)
    if not (fmi and cores and gs):
        return None
    core_of = {}
    for key, us in cores.items():
        name, _, call = key.partition(".")
        if call in ("signals", "step"):
            core_of[name] = core_of.get(name, 0.0) + us
    per_fmu = {}
    for label, (_, _, us) in fmi["calls"].items():
        name = label.split(".")[0]
        per_fmu.setdefault(name, 0.0)
        per_fmu[name] += us
    by_fmu = {name: {"fmi_calls_us": us, "core_work_us": core_of.get(name, 0.0),
                     "boundary_us": us - core_of.get(name, 0.0)} for name, us in per_fmu.items()}
    core = sum(core_of.values())
    loop = prof.get("master_loop_and_recording_us")
    floor = prof.get("fmi_call_floor_us", {})
    floors = [v for k, v in floor.items() if k in per_fmu]
    n_calls = sum(c[0] for c in fmi["calls"].values())
    return {
        "orchestrator_us_per_step": gs["us_per_step"],
        "core_work_us": core,
        "fmu_boundary_us": gs["us_per_step"] - core - (loop or 0.0),
        "master_loop_and_recording_us": loop,
        "fmi_calls_per_step": n_calls,
        "fmi_call_floor_us": statistics.median(floors) if floors else None,
        "floor_times_calls_us": (statistics.median(floors) * n_calls) if floors else None,
        "by_fmu": by_fmu,
        "reading": ("core_work_us is what the plain-Python cores compute in a step (timed in the in-process "
                    "loop); master_loop_and_recording_us is the orchestrator's loop with its FMI calls replaced "
                    "by a C function that does nothing; fmu_boundary_us is the rest: ctypes, pythonfmu's C++ "
                    "layer and the slaves' get/set/step wrappers; floor_times_calls_us is what the number of "
                    "FMI calls alone costs at the measured cost of the loop's read at its cheapest (fmi2GetReal of "
                    "every output, answered from the outputs held); by_fmu splits the "
                    "profiled time in each FMU's calls (each call timed, so slightly inflated) into its core's "
                    "work and the rest"),
    }


def fmi_floor(master, n=20000):
    """us per fmi2GetReal of every output, per FMU, a second time at the same point: the loop's own
    read at its cheapest (the FMUs' binary calls the slave's Python code, which answers from the
    outputs it holds; components/fmu/native/fmu_binary.c, point 6). A call of no variables would not
    do: the FMUs' binary answers it alone."""
    out = {}
    for name, unit in master.units.items():
        get_real = unit.raw["hold"][0]
        m = len(unit.output_vrs)
        vr = (ctypes.c_uint * m)(*unit.output_vrs)
        args = (ctypes.c_void_p(unit.fmu.component), vr, ctypes.c_size_t(m), (ctypes.c_double * m)())
        get_real(*args)
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(n):
                get_real(*args)
            best = min(best, (time.perf_counter() - t0) / n * 1e6)
        out[name] = best
    libc = ctypes.PyDLL(None)
    trivial = libc.abs
    trivial.restype = ctypes.c_int
    arg = ctypes.c_int(1)
    t0 = time.perf_counter()
    for _ in range(n):
        trivial(arg)
    out["ctypes call of a trivial C function"] = (time.perf_counter() - t0) / n * 1e6
    return out


def profile_components(scenario, stop, params=None, keep=None):
    """us per step of each core in the in-process loop, ``signals`` and ``step`` of each timed apart,
    the cores stepped as ``components.cores.loop`` steps them. Each timed call carries the timing and the
    profiling loop's own argument passing; the same loop over cores that do nothing measures that,
    and it is taken off each figure (``"timing, per call"`` says how much). ``keep``, a list,
    receives the profiled loop (whose cores end where a ClosedLoop run ends)."""
    t, u = scenario.samples(stop)
    commands = (u / DEG).tolist()
    ClosedLoop(params).run(commands)       # warm the plant's kernels
    loop = ClosedLoop(params)
    stages = [(name, core.signals, core.step, feeds, first, core.FEEDTHROUGH)
              for name, core, feeds, first in loop.stages]
    acc, total = _timed_stages(stages, commands, 2 + sum(len(core.OUTPUTS) for _, core, _, _ in loop.stages))
    idle = [(name, _returning(len(core.OUTPUTS)), _returning(0), feeds, first, core.FEEDTHROUGH)
            for name, core, feeds, first in loop.stages]
    overhead, _ = _timed_stages(idle, commands, 2 + sum(len(core.OUTPUTS) for _, core, _, _ in loop.stages))
    if keep is not None:
        keep.append(loop)
    steps = len(commands)
    timing = statistics.median(overhead.values())    # one figure for every call: robust to a preemption
    out = {k: max(0.0, (v - timing) / steps * 1e6) for k, v in acc.items()}
    out["sum"] = sum(out.values())
    out["total with timing"] = total / steps * 1e6
    out["timing, per call"] = timing / steps * 1e6
    return out


def _returning(n):
    zeros = (0.0,) * n

    def nothing(*args):
        return zeros
    return nothing


def _timed_stages(stages, commands, n_slots):
    """({"<name>.signals"/".step": seconds}, seconds in all) of the loop over ``stages``, each call timed."""
    clock = time.perf_counter
    s = [0.0] * n_slots
    acc = {}
    for name, *_ in stages:
        acc[f"{name}.signals"] = acc[f"{name}.step"] = 0.0
    t_all = clock()
    for c in commands:
        s[0] = c * DEG
        for name, signals, _, feeds, first, through in stages:
            t0 = clock()
            out = signals(*(s[i] for i in feeds)) if through else signals()
            acc[f"{name}.signals"] += clock() - t0
            s[first:first + len(out)] = out
        for name, _, step, feeds, _, _ in stages:
            t0 = clock()
            step(*(s[i] for i in feeds))
            acc[f"{name}.step"] += clock() - t0
    return acc, clock() - t_all


# ------------------------------------------------------------------ sweeps
SWEEP_SPECS = [Path(__file__).resolve().parent / "sweep-40.toml",
               Path(__file__).resolve().parent / "sweep-40-bandwidth.toml",
               Path(__file__).resolve().parent / "sweep-160.toml"]
SWEEP_CSV = "sweep-benchmarks.csv"
SWEEP_COLUMNS = ["sweep", "runs", "mode", "workers", "wall_s", "runs_per_s", "ratio_to_serial", "identical_metrics"]


def _same_metrics(a, b):
    if [(r["index"], r["status"]) for r in a] != [(r["index"], r["status"]) for r in b]:
        return False
    x = np.array([[r["metrics"][m] for m in METRICS] for r in a], dtype=float)
    y = np.array([[r["metrics"][m] for m in METRICS] for r in b], dtype=float)
    return bool(np.array_equal(x, y, equal_nan=True))


def timed_sweep(fmus_dir, spec, out, executor, where="sweep spec", **kw):
    """(wall seconds of ``Sweep.run``, its results): the cluster's start and stop and every FMU
    load included."""
    sweep = Sweep(spec, fmus=fmus_dir, out=out, where=where)
    t0 = time.perf_counter()
    results = sweep.run(executor, force=True, **kw)
    return time.perf_counter() - t0, results


def sweep_row(name, n, mode, workers, wall, serial_wall, identical):
    return {"sweep": name, "runs": n, "mode": mode, "workers": workers, "wall_s": wall, "runs_per_s": n / wall,
            "ratio_to_serial": wall / serial_wall, "identical_metrics": identical}


def sweep_benchmark(fmus_dir, spec_path, workers=2, repeats=1, say=print):
    """Wall time of one sweep run serially, on a local cluster of 1 and of ``workers`` processes, and
    on an external scheduler with as many workers (started here on 127.0.0.1); whether the metrics
    agree with the serial ones exactly.

    Serial and ``workers``-process runs alternate ``repeats`` times and the medians count.
    """
    import tempfile

    spec = load_spec(spec_path)
    name = spec.get("name") or Path(spec_path).stem
    where = f"sweep spec {spec_path}"
    with tempfile.TemporaryDirectory(prefix="testbed-sweep-bench-") as tmp:
        def timed(label, executor, **kw):
            say(f"sweep {name}: {label} ...")
            t, res = timed_sweep(fmus_dir, spec, Path(tmp) / label, executor, where, **kw)
            say(f"  {t:.2f} s")
            return t, res

        serial_t, local_t = [], []
        for _ in range(repeats):
            t, serial = timed("serial", "serial")
            serial_t.append(t)
            t, local = timed(f"local cluster of {workers} worker processes", "local", workers=workers)
            local_t.append(t)
        t_one, one = timed("local cluster of 1 worker process", "local", workers=1)
        with LocalScheduler(workers=workers) as address:
            t_ext, external = timed(f"external scheduler with {workers} workers on 127.0.0.1", "scheduler",
                                    scheduler=address)
    ts, tl = statistics.median(serial_t), statistics.median(local_t)
    n = len(serial)
    rows = [sweep_row(name, n, "serial", 1, ts, ts, True),
            sweep_row(name, n, "local cluster", 1, t_one, ts, _same_metrics(one, serial)),
            sweep_row(name, n, "local cluster", workers, tl, ts, _same_metrics(local, serial)),
            sweep_row(name, n, "external scheduler", workers, t_ext, ts, _same_metrics(external, serial))]
    detail = {"spec": str(spec_path), "serial_s": serial_t, "local_s": local_t, "local_one_worker_s": t_one,
              "external_s": t_ext, "failed_runs": sum(r["status"] != "ok" for r in serial),
              "serial_seconds_per_run": ts / max(1, n),
              "local_ratios": [t / s for t, s in zip(local_t, serial_t)]}
    return rows, detail


# ------------------------------------------------------------------ machine
def machine():
    info = {"platform": platform.platform(), "python": sys.version.split()[0],
            "cpu_count": os.cpu_count(), "processor": platform.processor() or platform.machine()}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["processor"] = line.split(":", 1)[1].strip()
                break
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                info["memory_gb"] = round(int(line.split()[1]) / 1e6, 1)
    except OSError:
        pass
    if hasattr(os, "getloadavg"):
        info["load_average_at_start"] = [round(x, 2) for x in os.getloadavg()]
    from importlib import metadata
    versions = {}
    for pkg in ("fmpy", "pythonfmu", "libcosimpy", "numpy", "dask", "distributed"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    info["packages"] = versions
    return info


# ------------------------------------------------------------------ the benchmark
def run_benchmark(fmus_dir, repeats=5, quick=False, say=print):
    """Run everything; returns (rows, report). Rows follow COLUMNS; unavailable ones have None figures."""
    ssp = Path(fmus_dir) / "testbed.ssp"
    if not ssp.is_file():
        raise BenchError(f"{ssp} not found; run 'testbed build' first")
    report = {"machine": machine(), "repeats": repeats, "quick": quick, "step_size_s": SAMPLE_TIME,
              "unavailable": {}, "final_antenna_position_deg": {}, "setup_ms_per_run": {}, "profile": {},
              "targets": {}}
    rows = []
    for sname, (scenario, stop) in bench_scenarios(quick).items():
        cores = {}
        entries = [
            ("core", lambda: core_runner(scenario, stop, {}), ""),
            ("orchestrator-gauss-seidel", lambda: orchestrator_runner(ssp, scenario, stop, {}, "gauss-seidel"), ""),
            ("core" + STABLE_TAG, lambda: core_runner(scenario, stop, STABLE), STABLE_TAG),
            ("orchestrator-jacobi" + STABLE_TAG,
             lambda: orchestrator_runner(ssp, scenario, stop, STABLE, "jacobi"), STABLE_TAG),
            ("libcosim" + STABLE_TAG, lambda: libcosim_runner(ssp, scenario, stop, STABLE), STABLE_TAG),
            ("fmpy.ssp" + STABLE_TAG, lambda: fmpy_ssp_runner(ssp, scenario, stop, STABLE), STABLE_TAG),
        ]
        for impl, make, tag in entries:
            say(f"{sname}: {impl} ...")
            master = None
            try:
                once, steps, master = make()
                n_repeats = repeats if not impl.startswith("fmpy") else max(1, min(repeats, 3))
                per_step, setup, final = marginal(once, steps, n_repeats, QUICK_TIMED_S if quick else None)
                mem = peak_mb(lambda: once(steps))
                if master is not None and impl == "orchestrator-gauss-seidel" and sname == "large-step":
                    report["profile"]["fmi_calls_gauss_seidel_large_step"] = profile_fmi_calls(
                        master, scenario, stop)
                    report["profile"]["fmi_call_floor_us"] = fmi_floor(master)
                    report["profile"]["master_loop_and_recording_us"] = master_loop_cost(
                        master, scenario, stop, QUICK_TIMED_S if quick else None)
            except Unavailable as err:
                report["unavailable"][f"{sname}/{impl}"] = str(err)
                rows.append({"scenario": sname, "implementation": impl, "us_per_step": None,
                             "real_time_factor": None, "ratio_to_core": None, "peak_mem_mb": None})
                say(f"  unavailable: {err}")
                continue
            finally:
                if master is not None:
                    master.close()
            us = per_step * 1e6
            if impl.startswith("core"):
                cores[tag] = us
            core = cores.get(tag)
            rows.append({"scenario": sname, "implementation": impl, "us_per_step": us,
                         "real_time_factor": SAMPLE_TIME * 1e6 / us,
                         "ratio_to_core": us / core if core else None, "peak_mem_mb": mem})
            report["final_antenna_position_deg"][f"{sname}/{impl}"] = final
            report["setup_ms_per_run"][f"{sname}/{impl}"] = setup * 1e3
            say(f"  {us:8.2f} us/step, {SAMPLE_TIME * 1e6 / us:7.0f}x real time"
                + (f", {us / core:5.2f}x core" if core else "") + f", peak {mem:.2f} MB, set-up {setup * 1e3:.2f} ms")
        if sname == "large-step":
            report["profile"]["core_components_large_step"] = profile_components(scenario, stop)
    report["profile"]["where_the_time_goes"] = where_the_time_goes(report, rows)
    report["targets"] = targets(rows)
    if hasattr(os, "getloadavg"):
        report["machine"]["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    return rows, report


def targets(rows):
    """The issue's targets, judged from the rows."""
    def get(scenario, impl):
        for r in rows:
            if r["scenario"] == scenario and r["implementation"] == impl:
                return r
        return None

    out = {}
    for scenario in sorted({r["scenario"] for r in rows}):
        gs = get(scenario, "orchestrator-gauss-seidel")
        jac = get(scenario, "orchestrator-jacobi" + STABLE_TAG)
        lc = get(scenario, "libcosim" + STABLE_TAG)
        t = {}
        if gs and gs["us_per_step"]:
            t["gauss-seidel at most 1.5x core"] = {"ratio": gs["ratio_to_core"], "met": gs["ratio_to_core"] <= 1.5}
            t["at least 200x real time"] = {"real_time_factor": gs["real_time_factor"],
                                            "met": gs["real_time_factor"] >= 200.0}
        if jac and jac["us_per_step"]:
            t["jacobi at most 1.5x core"] = {"ratio": jac["ratio_to_core"], "met": jac["ratio_to_core"] <= 1.5}
        if lc and lc["us_per_step"] and jac and jac["us_per_step"]:
            t["at least as fast as libcosim (Jacobi, same parameters)"] = {
                "orchestrator_us": jac["us_per_step"], "libcosim_us": lc["us_per_step"],
                "met": jac["us_per_step"] <= lc["us_per_step"]}
        if lc and lc["us_per_step"] and gs and gs["us_per_step"]:
            t["gauss-seidel at least as fast as libcosim"] = {"met": gs["us_per_step"] <= lc["us_per_step"]}
        out[scenario] = t
    return out


def table(rows):
    lines = [f"{'scenario':12s} {'implementation':34s} {'us/step':>9s} {'x real time':>11s} "
             f"{'x core':>7s} {'peak MB':>8s}"]
    fmt = lambda v, spec: format(v, spec) if v is not None else "n/a".rjust(len(format(0.0, spec)))
    for r in rows:
        lines.append(f"{r['scenario']:12s} {r['implementation']:34s} {fmt(r['us_per_step'], '9.2f')} "
                     f"{fmt(r['real_time_factor'], '11.0f')} {fmt(r['ratio_to_core'], '7.2f')} "
                     f"{fmt(r['peak_mem_mb'], '8.2f')}")
    return "\n".join(lines)


def sweep_table(rows):
    lines = [f"{'sweep':20s} {'runs':>4s} {'mode':20s} {'workers':>7s} {'wall s':>8s} {'runs/s':>7s} "
             f"{'x serial':>8s} identical"]
    for r in rows:
        lines.append(f"{r['sweep']:20s} {r['runs']:4d} {r['mode']:20s} {r['workers']:7d} {r['wall_s']:8.2f} "
                     f"{r['runs_per_s']:7.1f} {r['ratio_to_serial']:8.2f} {'yes' if r['identical_metrics'] else 'NO'}")
    return "\n".join(lines)


def write(rows, report, out_dir, force=False, sweep_rows=None):
    import pandas as pd

    names = [CSV_NAME, JSON_NAME] + ([SWEEP_CSV] if sweep_rows else [])
    out = export.check_writable(out_dir, names, force)
    frame = pd.DataFrame(rows, columns=COLUMNS)
    csv_path, json_path = out / CSV_NAME, out / JSON_NAME
    export._atomic_write(csv_path, lambda p: frame.to_csv(p, index=False, float_format="%.6g"))
    if sweep_rows:
        sweeps = pd.DataFrame(sweep_rows, columns=SWEEP_COLUMNS)
        export._atomic_write(out / SWEEP_CSV, lambda p: sweeps.to_csv(p, index=False, float_format="%.4g"))
    report = dict(report, columns={
        "us_per_step": "wall time per 5 ms macro step, microseconds (median of the repeats)",
        "real_time_factor": "simulated time / wall time",
        "ratio_to_core": "us_per_step / that of the core run with the same parameters",
        "peak_mem_mb": "peak of Python's heap during one run, MB (tracemalloc)"})
    export._atomic_write(json_path, lambda p: p.write_text(json.dumps(report, indent=2, default=str) + "\n"))
    return csv_path, json_path


# ------------------------------------------------------------------ command line
def cmd_bench(args):
    if args.repeats < 1:
        raise BenchError(f"--repeats {args.repeats} is not allowed; allowed: 1 or more")
    specs = [] if args.no_sweep else [Path(s) for s in (args.sweep or SWEEP_SPECS)]
    for spec in specs:
        if not spec.is_file():
            raise BenchError(f"--sweep {spec}: no such spec file")
    if args.workers < 1:
        raise BenchError(f"--workers {args.workers} is not allowed; allowed: 1 or more")
    export.check_writable(args.out, [CSV_NAME, JSON_NAME] + ([SWEEP_CSV] if specs else []), args.force)
    say = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    rows, report = run_benchmark(args.fmus, repeats=args.repeats, quick=args.quick, say=say)
    sweep_rows = []
    report["sweeps"] = {}
    for spec in specs:
        got, detail = sweep_benchmark(args.fmus, spec, workers=args.workers,
                                      repeats=1 if args.quick else 3, say=say)
        sweep_rows += got
        report["sweeps"][got[0]["sweep"]] = detail
        local, external = got[2], got[3]
        report["targets"][f"sweep {got[0]['sweep']}"] = {
            f"{args.workers} workers at most 0.6x serial": {"ratio": local["ratio_to_serial"],
                                                             "met": local["ratio_to_serial"] <= 0.6},
            "external scheduler gives identical metrics": {"met": external["identical_metrics"]},
            "local cluster gives identical metrics": {"met": local["identical_metrics"]}}
    if hasattr(os, "getloadavg"):
        report["machine"]["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    csv_path, json_path = write(rows, report, args.out, args.force, sweep_rows)
    print(table(rows))
    if sweep_rows:
        print()
        print(sweep_table(sweep_rows))
    print()
    for scenario, checks in report["targets"].items():
        for name, result in checks.items():
            print(f"{scenario}: {name}: {'met' if result['met'] else 'NOT met'}")
    print(f"wrote {csv_path}{' and ' + str(csv_path.with_name(SWEEP_CSV)) if sweep_rows else ''} and {json_path}")
    return 0


def add_parser(sub):
    p = sub.add_parser("bench", help="time a macro step: plain-Python core, orchestrator, libcosim, fmpy.ssp",
                       formatter_class=argparse.RawDescriptionHelpFormatter, description=plain(__doc__))
    p.add_argument("--repeats", type=int, default=5, help="timed runs per implementation (default: 5)")
    p.add_argument("--quick", action="store_true", help="short scenarios (1 s and 0.5 s): a smoke test")
    p.add_argument("--sweep", action="append", metavar="SPEC.toml",
                   help="a sweep to time serially, on a local cluster and on an external scheduler "
                        "(repeatable; default: benchmarks/sweep-40.toml, sweep-40-bandwidth.toml and sweep-160.toml)")
    p.add_argument("--no-sweep", action="store_true", help="leave the sweeps out")
    p.add_argument("--workers", type=int, default=2, help="worker processes of the sweeps (default: 2)")
    p.add_argument("--out", default="results", help="results folder (default: results)")
    p.add_argument("--force", action="store_true", help="overwrite existing benchmark files")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(execute=cmd_bench)
