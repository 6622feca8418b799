"""How sweeps scale: runs per second against the number of runs and of worker processes.

    python -m antenna_testbed.benchmarks.sweep_scaling                        # results/sweep-scaling.csv and .json
    python -m antenna_testbed.benchmarks.sweep_scaling --runs 20,160 --workers 2 --repeats 5 --force

Each sweep is N runs of the 10-deg step over 20 s (0.14 s a run on the project's machine), a random sample
of the rate and acceleration limits and the rate-loop gain (as benchmarks/sweep-160.toml
varies them), run serially (in this process, no Dask) and on a local cluster of each
number of workers. The wall time is that of ``Sweep.run``: the cluster's start and stop
and each worker's loading of its FMUs are in it. Serial and cluster runs alternate, and
the medians of ``--repeats`` count. ``ratio_to_serial`` is the wall time over the serial
wall time of the same N measured just before it (the median of these ratios over the
repeats); ``s_per_run_in_worker`` is the median time of one run in the process that ran
it. The machine may run other work: each measurement waits for the CPUs to be idle, one
during which other processes took more than a tenth of a core (or 0.5 CPU s) is made
again (up to three times), the medians rest on the clean ones (``measurements``), and
``other_cpu_s`` reports the most other processes took in one of those.
"""

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from antenna_testbed.benchmarks.bench import machine, timed_sweep
from antenna_testbed.orchestrator.engine import export
from antenna_testbed.orchestrator.engine.display import plain
from antenna_testbed.orchestrator.engine.errors import TestbedError, UsageError

COLUMNS = ["runs", "mode", "workers", "wall_s", "runs_per_s", "ratio_to_serial", "s_per_run_in_worker",
           "measurements", "other_cpu_s"]
CSV_NAME, JSON_NAME = "sweep-scaling.csv", "sweep-scaling.json"


def spec(n):
    return {"name": f"scaling-{n}", "scenario": "large-step", "random": {"samples": n, "seed": 1, "parameters": {
        "PositionController.v_max": {"min": 0.6, "max": 1.4}, "PositionController.a_max": {"min": 0.4, "max": 1.4},
        "RateLoop.k_rate": {"min": 0.9, "max": 1.2}}}}


def other_cpu(run):
    """``run()``'s value, its wall time and the CPU seconds that processes other than this one and its
    children used meanwhile (another job on the machine): a measurement with much of it is repeated.

    The children (the cluster's workers) are sampled every 0.2 s while they live, so up to 0.2 s of
    each one's CPU time may be counted as other processes'.
    """
    import threading

    import psutil

    me, seen, stop = psutil.Process(), {}, threading.Event()

    def sample():
        while True:
            for child in me.children(recursive=True):
                try:
                    t = child.cpu_times()
                    seen[child.pid] = t.user + t.system
                except psutil.Error:
                    pass
            if stop.wait(0.2):
                return

    def busy():
        c = psutil.cpu_times()
        return sum(c) - c.idle - getattr(c, "iowait", 0.0)

    def own():
        t = me.cpu_times()
        return t.user + t.system

    sampler = threading.Thread(target=sample, daemon=True)
    b0, o0, t0 = busy(), own(), time.perf_counter()
    sampler.start()
    try:
        value = run()
    finally:
        stop.set()
        sampler.join()
    wall = time.perf_counter() - t0
    return value, wall, max(0.0, (busy() - b0) - (own() - o0) - sum(seen.values()))


def wait_for_quiet(limit=120.0, busy=5.0):
    """Wait (up to ``limit`` s) until the machine's CPUs are less than ``busy`` per cent busy over 2 s."""
    import psutil

    deadline = time.monotonic() + limit
    while psutil.cpu_percent(interval=2.0) >= busy and time.monotonic() < deadline:
        pass


def measure(fmus, counts, workers, repeats, say, attempts=3):
    """{(n, mode, workers): [(wall s, median s per run, other CPU s), ...]} over the repeats,
    alternating; each measurement waits for a quiet machine, and one during which other processes
    took more than a tenth of a core is made again (up to ``attempts`` times)."""
    times = {}
    with tempfile.TemporaryDirectory(prefix="testbed-sweep-scaling-") as tmp:
        timed_sweep(fmus, spec(1), Path(tmp) / "warm-up", "serial")     # imports done before the first timing
        for r in range(repeats):
            for n in counts:
                for mode, w in [("serial", 1)] + [("local cluster", w) for w in workers]:
                    kw = {} if mode == "serial" else {"workers": w}
                    executor = "serial" if mode == "serial" else "local"
                    for attempt in range(attempts):
                        wait_for_quiet()
                        (_, results), wall, other = other_cpu(
                            lambda: timed_sweep(fmus, spec(n), Path(tmp) / f"{n}-{w}", executor, **kw))
                        say(f"repeat {r + 1}/{repeats}: {n} runs, {mode} ({w}): {wall:.2f} s, {n / wall:.1f} runs/s"
                            f", other processes {other:.1f} CPU s")
                        if clean(wall, other):
                            break
                    per_run = statistics.median(x["elapsed_s"] for x in results)
                    times.setdefault((n, mode, w), []).append((wall, per_run, other))
    return times


def clean(wall, other):
    """Whether other processes took less than a tenth of a core (or half a CPU second: the sampling
    of the workers' CPU time misses up to 0.2 s of each)."""
    return other <= max(0.1 * wall, 0.5)


def _clean(values):
    """The measurements without other work on the machine (all of them if none is)."""
    return [v for v in values if clean(v[0], v[2])] or values


def rows_of(times):
    """One row per (runs, mode, workers). The machine's speed drifts (other virtual machines on its
    host), so the ratio is the median of the ratios of the measurements of one repeat (made one
    after the other), where both are clean; the median of the walls where no such pair is."""
    rows = []
    for (n, mode, w), values in times.items():
        used = _clean(values)
        wall = statistics.median(v[0] for v in used)
        serial = times[(n, "serial", 1)]
        pairs = [v[0] / s[0] for v, s in zip(values, serial) if clean(v[0], v[2]) and clean(s[0], s[2])]
        ratio = statistics.median(pairs) if pairs else wall / statistics.median(v[0] for v in _clean(serial))
        rows.append({"runs": n, "mode": mode, "workers": w, "wall_s": wall, "runs_per_s": n / wall,
                     "ratio_to_serial": ratio, "s_per_run_in_worker": statistics.median(v[1] for v in used),
                     "measurements": len(used), "other_cpu_s": max(v[2] for v in used)})
    return rows


def table(rows):
    lines = [f"{'runs':>5s} {'mode':14s} {'workers':>7s} {'wall s':>8s} {'runs/s':>7s} {'x serial':>8s} {'s/run':>7s} "
             f"{'n':>3s} {'other CPU s':>11s}"]
    for r in rows:
        lines.append(f"{r['runs']:5d} {r['mode']:14s} {r['workers']:7d} {r['wall_s']:8.2f} {r['runs_per_s']:7.1f} "
                     f"{r['ratio_to_serial']:8.2f} {r['s_per_run_in_worker']:7.3f} {r['measurements']:3d} "
                     f"{r['other_cpu_s']:11.1f}")
    return "\n".join(lines)


def _counts(text, option, lowest):
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{option} {text!r} is not a list of whole numbers; allowed: e.g. 20,40,160") from None
    if not values or min(values) < lowest:
        raise UsageError(f"{option} {text!r} is not allowed; allowed: whole numbers, {lowest} or more")
    return values


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m antenna_testbed.benchmarks.sweep_scaling", description=plain(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fmus", default="fmus", help="folder of testbed.ssp (default: fmus)")
    p.add_argument("--runs", default="10,20,40,80,160", help="numbers of runs (default: 10,20,40,80,160)")
    p.add_argument("--workers", default="1,2", help="numbers of worker processes (default: 1,2)")
    p.add_argument("--repeats", type=int, default=3, help="alternations of each measurement (default: 3)")
    p.add_argument("--out", default="results", help="results folder (default: results)")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    args = p.parse_args(argv)
    try:
        counts, workers = _counts(args.runs, "--runs", 1), _counts(args.workers, "--workers", 1)
        if args.repeats < 1:
            raise UsageError(f"--repeats {args.repeats} is not allowed; allowed: 1 or more")
        out = export.check_writable(args.out, [CSV_NAME, JSON_NAME], args.force)
        info = machine()
        rows = rows_of(measure(args.fmus, counts, workers, args.repeats,
                               lambda s: print(s, file=sys.stderr, flush=True)))
    except TestbedError as err:
        print(f"sweep_scaling: error: {err}", file=sys.stderr)
        return 2
    import pandas as pd

    frame = pd.DataFrame(rows, columns=COLUMNS)
    export._atomic_write(out / CSV_NAME, lambda path: frame.to_csv(path, index=False, float_format="%.4g"))
    if hasattr(os, "getloadavg"):
        info["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    report = {"machine": info, "repeats": args.repeats, "spec": spec("N"), "columns": {
        "wall_s": "median wall time of Sweep.run, s", "runs_per_s": "runs / wall_s",
        "ratio_to_serial": "median over the repeats of the wall time / the serial wall time of the same "
                           "number of runs measured just before it",
        "s_per_run_in_worker": "median time of one run in its process, s",
        "measurements": "how many measurements the medians rest on (those without other work on the machine)",
        "other_cpu_s": "the most CPU seconds other processes on the machine took during one of them"}}
    export._atomic_write(out / JSON_NAME, lambda path: path.write_text(json.dumps(report, indent=2) + "\n"))
    print(table(rows))
    print(f"wrote {out / CSV_NAME} and {out / JSON_NAME}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
