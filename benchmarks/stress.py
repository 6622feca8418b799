"""Fault and lifecycle stress of the FMUs as packaged: no crash, no leak that grows.

    python -m antenna_testbed.benchmarks.stress                      # 1000 cycles of each FMU, 100 interrupted runs
    python -m antenna_testbed.benchmarks.stress --cycles 200 --interrupts 10 --fmus /tmp/fmus --out /tmp/stress

1. **Instantiate/free cycles.** In a fresh process (a child, so that a crash shows
   as its exit status rather than killing this one), each FMU goes ``--cycles``
   times through fmpy's whole lifecycle: load the binary, instantiate, set up,
   initialize, 20 steps, one refused call (a NaN input), terminate, free (which
   unloads the binary).
   The child reports its resident memory after the first tenth of the cycles and at
   the end: a leak per cycle would show as growth.
2. **Interrupted runs.** ``--interrupts`` times, ``testbed run large-step`` with a
   long stop time is started and sent SIGINT (Ctrl-C) or, every third time,
   SIGTERM, a random delay of 0.3 to 2 s (seeded) after the run has begun (its
   results folder locked). Each must end by itself
   with the exit status of its signal (130, 143), never by a crash (SIGSEGV,
   SIGABRT), and say why on stderr.

Writes ``stress.json`` into ``--out`` (default ``results/``) and prints a summary.
"""

import argparse
import json
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from antenna_testbed.components.cores.parameters import COMPONENTS
from antenna_testbed.orchestrator.engine.display import plain

CYCLES_CHILD = r"""
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi1 import FMICallException

def rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20

fmus, cycles = sys.argv[1].split(","), int(sys.argv[2])
report = {}
for path in fmus:
    md = read_model_description(path)
    folder = extract(path)
    vr = next(v.valueReference for v in md.modelVariables if v.causality == "input")
    refused = 0
    for k in range(cycles):
        if k == cycles // 10:
            early = rss_mb()
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"i{k}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for i in range(20):
            fmu.doStep(i * 0.005, 0.005)
        try:
            fmu.setReal([vr], [float("nan")])
        except FMICallException as err:
            refused += err.status == 3
        fmu.terminate()
        fmu.freeInstance()                  # fmpy's freeInstance unloads the binary too
    report[md.coSimulation.modelIdentifier] = {"cycles": cycles, "refused_nan": refused,
                                               "rss_mb_after_tenth": early, "rss_mb_end": rss_mb()}
print(json.dumps(report))
"""


def cycles(fmus_dir, n):
    """Run the instantiate/free cycles in a child process; returns its report (exit status included)."""
    paths = ",".join(str(Path(fmus_dir) / f"{name}.fmu") for name in COMPONENTS)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CYCLES_CHILD, paths, str(n)], capture_output=True, text=True)
    out = {"returncode": proc.returncode, "seconds": round(time.perf_counter() - t0, 1)}
    if proc.returncode == 0:
        out["fmus"] = json.loads(proc.stdout.strip().splitlines()[-1])
    else:
        out["stderr"] = proc.stderr[-2000:]
    return out


def interrupted_runs(fmus_dir, n, seed=1, say=print, points=None):
    """``n`` runs of testbed run large-step, each interrupted by SIGINT or SIGTERM; a list of outcomes.

    The signal comes a random delay after the run has locked its results folder, or, with
    ``points`` (one per run), at a known point: "lock" (as the run has locked its folder, while
    it loads the FMUs) or "samples" (once its first samples are on disk, in the stepping loop).
    """
    rng = random.Random(seed)
    outcomes = []
    with tempfile.TemporaryDirectory(prefix="testbed_stress_") as tmp:
        for k in range(n):
            sig = signal.SIGTERM if k % 3 == 2 else signal.SIGINT
            delay = rng.uniform(0.3, 2.0)
            cmd = [sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(fmus_dir), "run", "large-step",
                   "--stop-time", "2000", "--out", str(Path(tmp) / f"r{k}"), "--quiet"]
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            # the delay counts from the start of the run (its results folder locked), not of the process:
            # on a busy machine Python's start alone can outlast it, and a signal then finds no run to stop
            lock = Path(tmp) / f"r{k}" / ".testbed.lock"
            started = time.monotonic()
            while not lock.exists() and proc.poll() is None and time.monotonic() - started < 120:
                time.sleep(0.02)
            point = points[k] if points else None
            if point == "samples":
                folder = Path(tmp) / f"r{k}"
                while (not any(p.stat().st_size for p in folder.glob(".*.part")) and proc.poll() is None
                       and time.monotonic() - started < 120):
                    time.sleep(0.02)
            elif point is None:
                time.sleep(delay)
            proc.send_signal(sig)
            try:
                out, err = proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, err = proc.communicate()
                outcomes.append({"signal": sig.name, "delay_s": round(delay, 3), "returncode": "hung"})
                continue
            expected = 128 + int(sig)
            outcomes.append({"signal": sig.name, "delay_s": round(delay, 3) if point is None else point,
                             "returncode": proc.returncode,
                             "clean": proc.returncode == expected,
                             "said": (err.strip().splitlines() or [""])[-1][:200]})
            if (k + 1) % max(1, n // 10) == 0:
                say(f"interrupted runs: {k + 1}/{n}")
    return outcomes


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m antenna_testbed.benchmarks.stress", description=plain(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmus", default="fmus", help="folder of the built FMUs (default: fmus)")
    ap.add_argument("--cycles", type=int, default=1000, help="instantiate/free cycles of each FMU")
    ap.add_argument("--interrupts", type=int, default=100, help="interrupted runs")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="results", help="folder of stress.json (default: results)")
    args = ap.parse_args(argv)
    missing = [n for n in COMPONENTS if not (Path(args.fmus) / f"{n}.fmu").is_file()]
    if missing:
        print(f"error: {', '.join(missing)} not in {args.fmus}; run 'testbed build' first", file=sys.stderr)
        return 2
    print(f"instantiate/free cycles: {args.cycles} of each FMU ...")
    report = {"cycles": cycles(args.fmus, args.cycles)}
    c = report["cycles"]
    if c["returncode"] != 0:
        print(f"cycles: the process ended with status {c['returncode']}: {c.get('stderr', '')[-500:]}")
    else:
        for name, r in c["fmus"].items():
            print(f"  {name:18s} {r['cycles']} cycles, {r['refused_nan']} NaN inputs refused, resident memory "
                  f"{r['rss_mb_after_tenth']:.1f} MB after a tenth, {r['rss_mb_end']:.1f} MB at the end")
    print(f"interrupted runs: {args.interrupts} ...")
    runs = interrupted_runs(args.fmus, args.interrupts, args.seed)
    report["interrupted_runs"] = runs
    clean = sum(1 for r in runs if r.get("clean"))
    crashed = sum(1 for r in runs if isinstance(r["returncode"], int) and r["returncode"] < 0)
    report["summary"] = {"interrupted": len(runs), "clean_exits": clean, "crashes": crashed,
                         "hung": sum(1 for r in runs if r["returncode"] == "hung"),
                         "cycle_process_status": c["returncode"]}
    print(f"  {clean} of {len(runs)} ended with their signal's exit status, {crashed} crashed")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "stress.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {out / 'stress.json'}")
    return 0 if c["returncode"] == 0 and clean == len(runs) else 1


if __name__ == "__main__":
    raise SystemExit(main())
