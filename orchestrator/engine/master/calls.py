"""The stepping loop's FMI calls, made fast: a schedule bound to ctypes buffers and the FMUs' C
functions, then compiled into two straight-line functions.

Value references are resolved into ctypes arrays before the first step; each FMU's inputs
are set with one ``fmi2SetReal`` and its outputs read with one ``fmi2GetReal`` per
communication point; the calls go straight to the FMU's C functions with preallocated
buffers rather than through fmpy's allocating wrappers (``raw_functions``), and every
output lands in one preallocated row. ``_timed`` wraps a call to profile it.
"""

import ctypes
import threading
import time as _time

from ..errors import FmuRefused

PLAN_FILE = "<master plan>"
"""The file name of the compiled plan's code, as a frame shows it."""


def _timed(call, profile, label):
    """``call`` wrapped to add its calls and seconds to ``profile[label]``."""
    entry = profile.setdefault(label, [0, 0.0])
    clock = _time.perf_counter

    def timed(*args):
        t0 = clock()
        status = call(*args)
        entry[1] += clock() - t0
        entry[0] += 1
        return status
    return timed


def raw_functions(fmu, md):
    """fmi2GetReal, fmi2SetReal and fmi2DoStep of the library fmpy loaded for ``fmu``, for the
    stepping loop: {"release": (...), "hold": (...)}.

    They are new function objects over that library, without ``argtypes``: the loop passes
    arguments that are already ctypes objects of the exact C types, which saves ctypes'
    per-argument conversion (about half the cost of a call). The "release" set releases the
    GIL during each call, as fmpy's functions do. A pythonfmu FMU runs its Python code in
    this interpreter and takes the GIL back on every call; for it there is also a "hold" set
    (a PyDLL view of the library) that keeps the GIL instead, a few per cent faster in a
    process with one thread but much slower when another thread waits for the GIL (a Dask
    worker's event loop): the plan of a run takes it only when the process has a single thread.
    """
    def functions(view):
        lib = view(fmu.dll._name, handle=fmu.dll._handle)
        out = []
        for name in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"):
            f = getattr(lib, name)
            f.restype = ctypes.c_int
            out.append(f)
        return tuple(out)

    release = functions(ctypes.CDLL)
    tool = (md.generationTool or "").lower()
    return {"release": release, "hold": functions(ctypes.PyDLL) if tool.startswith("pythonfmu") else release}


def bind(schedule, units, row, drives, step_size, profile=None, threads=None):
    """The schedule (``plan.schedule``) as FMI calls with their buffers.

    Returns {"row", "ops": [(function, args, copies, label)], "steppers": [(fmi2DoStep, args,
    name)], "drives": [(buffer, index, values)], "time", "schedule"}. A read writes an FMU's
    outputs into its slice of ``row``; before a write, ``copies`` (buffer, index, row index)
    move the connected outputs into the FMU's input buffer, and (buffer, index, row index,
    factor, offset) the outputs of a connection that converts them (SSP units), as value *
    factor + offset; ``drives`` fill the inputs driven from outside at each point.
    """
    c_double, size = ctypes.c_double, ctypes.c_size_t
    vr_array = lambda vrs: (ctypes.c_uint * len(vrs))(*vrs)
    # every argument is a ctypes object of the C type the function takes (no argtypes)
    component = {name: ctypes.c_void_p(u.fmu.component) for name, u in units.items()}
    # ``threads``: the threads that may wait for the GIL while the loop runs (default: all there are)
    mode = "hold" if (threading.active_count() if threads is None else threads) == 1 else "release"
    ops, fill = [], []
    for entry in schedule:
        name = entry[1]
        get, set_, _ = units[name].raw[mode]
        if entry[0] == "read":
            _, _, vrs, offset = entry
            out = (c_double * len(vrs)).from_buffer(row, offset * ctypes.sizeof(c_double))
            call, label = get, f"{name}.fmi2GetReal"
            ops.append([call, (component[name], vr_array(vrs), size(len(vrs)), out), (), (name, "fmi2GetReal")])
        else:
            items = entry[2]
            buf = (c_double * len(items))()
            copies = []
            for j, (vr, (kind, src, *convert)) in enumerate(items):
                if kind == "row":
                    copies.append((buf, j, src, *convert))
                else:
                    fill.append((buf, j, drives[src][2]))
            call, label = set_, f"{name}.fmi2SetReal"
            ops.append([call, (component[name], vr_array([vr for vr, _ in items]), size(len(items)), buf),
                        tuple(copies), (name, "fmi2SetReal")])
        if profile is not None:
            ops[-1][0] = _timed(call, profile, label)
    now = c_double(0.0)                       # the communication point, set at each step
    step = (now, c_double(step_size), ctypes.c_int(1))   # noSetFMUStatePriorToCurrentPoint
    steppers = []
    for name, unit in units.items():
        call = unit.raw[mode][2]
        if profile is not None:
            call = _timed(call, profile, f"{name}.fmi2DoStep")
        steppers.append((call, (component[name],) + step, name))
    return {"row": row, "ops": [tuple(op) for op in ops], "steppers": steppers, "drives": fill, "time": now,
            "schedule": [(e[0], e[1], len(e[2])) for e in schedule]}


def compile_plan(plan, reasons):
    """The plan as two straight-line functions, ``exchange(k)`` and ``advance(t)``.

    ``exchange(k)`` fills the driven inputs with sample k, and makes the plan's reads
    and writes in order; ``advance(t)`` steps every FMU from t. Each buffer, function
    and argument is bound as a local of the function, so a communication point runs
    with no lookup, loop or allocation beyond the FMI calls themselves. ``reasons(name)``
    says what FMU ``name`` logged, for the message of a call that fails.
    """
    env = {"row": plan["row"], "now": plan["time"]}
    lines = []
    for j, (buf, i, values) in enumerate(plan["drives"]):
        env[f"d{j}"], env[f"v{j}"] = buf, values
        lines.append(f"d{j}[{i}] = v{j}[k]")
    labels = []
    where = {}                       # index in lines -> (FMU, call) made there
    for i, (call, args, copies, what) in enumerate(plan["ops"]):
        for buf, j, src, *convert in copies:
            env[f"b{i}"] = buf
            if convert:              # a connection that converts its value (SSP units): constants bound
                env[f"k{i}_{j}"], env[f"o{i}_{j}"] = convert
                lines.append(f"b{i}[{j}] = row[{src}] * k{i}_{j} + o{i}_{j}")
            else:
                lines.append(f"b{i}[{j}] = row[{src}]")
        env[f"f{i}"] = call
        for m, a in enumerate(args):
            env[f"a{i}_{m}"] = a
        where[len(lines)] = what
        lines.append(f"s = f{i}({', '.join(f'a{i}_{m}' for m in range(len(args)))})")
        lines.append(f"if s > 1: failed({i}, s)")
        labels.append(what)

    def failed(i, status):
        who, call = labels[i]
        why = reasons(who)
        raise FmuRefused(f"{who}: {call} failed (status {status}): {why}", component=who, reason=why)

    step_lines = ["now.value = t"]
    step_where = {}
    names = []
    for i, (call, args, name) in enumerate(plan["steppers"]):
        env[f"g{i}"] = call
        for m, a in enumerate(args):
            env[f"c{i}_{m}"] = a
        step_where[len(step_lines)] = (name, "fmi2DoStep")
        step_lines.append(f"s = g{i}({', '.join(f'c{i}_{m}' for m in range(len(args)))})")
        step_lines.append(f"if s > 1: refused({i}, s, t)")
        names.append(name)

    def refused(i, status, t):
        name = names[i]
        why = reasons(name)
        raise FmuRefused(f"{name} refused the step at t = {t:g} s: {why}", component=name, reason=why)

    env["failed"], env["refused"] = failed, refused
    bound = ", ".join(f"{name}={name}" for name in env)
    source = (f"def exchange(k, {bound}):\n    " + "\n    ".join(lines or ["pass"]) + "\n"
              f"def advance(t, {bound}):\n    " + "\n    ".join(step_lines) + "\n")
    namespace = dict(env)
    exec(compile(source, PLAN_FILE, "exec"), namespace)
    exchange, advance = namespace["exchange"], namespace["advance"]
    # the FMI call made at each line of the source, for a watcher that asks which call is in progress
    first = len(lines or ["pass"]) + 3           # the first line of advance's body
    exchange.calls = {2 + i: what for i, what in where.items()}
    advance.calls = {first + i: what for i, what in step_where.items()}
    return exchange, advance

