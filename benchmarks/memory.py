"""Peak memory of a long run against a short one: streaming keeps it flat in simulated time.

    python -m antenna_testbed.benchmarks.memory                         # 300 s against 3600 s of the large step
    python -m antenna_testbed.benchmarks.memory --short 300 --long 86400 --parquet

Runs ``testbed run large-step --stop-time T`` in a child process for each T and reads
the child's peak resident memory (``ru_maxrss``); prints both, their ratio and the
wall times, and writes ``memory.json`` into ``--out`` (default ``results/``). The runs'
own result files go to a temporary folder.
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from antenna_testbed.orchestrator.engine.display import plain


def peak_of_run(fmus, stop, parquet=False):
    """(peak resident MB, wall seconds, exit status) of one ``testbed run large-step`` in a child process."""
    with tempfile.TemporaryDirectory(prefix="testbed_memory_") as tmp:
        cmd = [sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(fmus), "run", "large-step", "--stop-time",
               repr(float(stop)), "--out", tmp, "--quiet"] + (["--parquet"] if parquet else [])
        # a wrapper process of its own per run: ru_maxrss of its children is this run's alone
        wrapper = ("import resource, subprocess, sys; p = subprocess.run(sys.argv[1:]); "
                   "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, p.returncode)")
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", wrapper, *cmd], capture_output=True, text=True)
        wall = time.perf_counter() - t0
        peak_kb, status = map(int, proc.stdout.split()[-2:])
        if status != 0:
            raise SystemExit(f"run of {stop} s failed: {proc.stderr.strip()[-500:]}")
        size = sum(p.stat().st_size for p in Path(tmp).iterdir())
    return peak_kb / 1024.0, wall, size / 2**20


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m antenna_testbed.benchmarks.memory", description=plain(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmus", default="fmus")
    ap.add_argument("--short", type=float, default=300.0, help="simulated seconds of the short run")
    ap.add_argument("--long", type=float, default=3600.0, help="simulated seconds of the long run")
    ap.add_argument("--parquet", action="store_true", help="write Parquet instead of CSV")
    ap.add_argument("--out", default="results")
    args = ap.parse_args(argv)
    if not (Path(args.fmus) / "testbed.ssp").is_file():
        print(f"error: {Path(args.fmus) / 'testbed.ssp'} not found; run 'testbed build' first", file=sys.stderr)
        return 2
    short = peak_of_run(args.fmus, args.short, args.parquet)
    long = peak_of_run(args.fmus, args.long, args.parquet)
    report = {"format": "parquet" if args.parquet else "csv",
              "short": {"simulated_s": args.short, "peak_mb": short[0], "wall_s": short[1], "file_mb": short[2]},
              "long": {"simulated_s": args.long, "peak_mb": long[0], "wall_s": long[1], "file_mb": long[2]},
              "peak_ratio_long_to_short": long[0] / short[0]}
    print(f"{args.short:g} s simulated: peak {short[0]:.1f} MB ({short[1]:.1f} s, file {short[2]:.1f} MB)")
    print(f"{args.long:g} s simulated: peak {long[0]:.1f} MB ({long[1]:.1f} s, file {long[2]:.1f} MB)")
    print(f"peak ratio {report['peak_ratio_long_to_short']:.3f}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "memory.json").write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
