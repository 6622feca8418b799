"""The orchestrator's macro step on two builds of the FMUs, in one process: their ratio.

    python -m antenna_testbed.benchmarks.compare_builds OLD_FMUS_DIR NEW_FMUS_DIR [--repeats 7] [--stop-time 4]

Runs ``large-step`` (gauss-seidel) on ``OLD/testbed.ssp`` and ``NEW/testbed.ssp`` in
turn, ``--repeats`` times each, and prints the median wall time per macro step of each
and NEW/OLD: how a change to the FMUs moves the cost of a step, with the master, the
machine and its load the same for both. Build OLD from the commit to compare with, e.g.
``git worktree add /tmp/old <commit> && cd /tmp/old && python -m antenna_testbed.components.fmu.build /tmp/old-fmus``.
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

from antenna_testbed.orchestrator.engine.display import plain
from antenna_testbed.orchestrator.engine.master import Master
from antenna_testbed.orchestrator.studies import scenarios


def compare(old, new, repeats=7, stop=4.0):
    s = scenarios.get("large-step")
    _, u = s.samples(stop)
    masters = {"old": Master(Path(old) / "testbed.ssp"), "new": Master(Path(new) / "testbed.ssp")}
    times = {k: [] for k in masters}
    try:
        for _ in range(repeats):
            for k, m in masters.items():
                t0 = time.perf_counter()
                m.run(stop, {s.input: u})
                times[k].append(time.perf_counter() - t0)
    finally:
        for m in masters.values():
            m.close()
    steps = len(u) - 1
    us = {k: statistics.median(v) / steps * 1e6 for k, v in times.items()}
    return {"old_us_per_step": us["old"], "new_us_per_step": us["new"], "ratio_new_to_old": us["new"] / us["old"]}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m antenna_testbed.benchmarks.compare_builds", description=plain(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--stop-time", type=float, default=4.0)
    args = ap.parse_args(argv)
    for d in (args.old, args.new):
        if not (Path(d) / "testbed.ssp").is_file():
            print(f"error: {Path(d) / 'testbed.ssp'} not found; build it first", file=sys.stderr)
            return 2
    r = compare(args.old, args.new, args.repeats, args.stop_time)
    print(f"old {r['old_us_per_step']:.1f} us/step, new {r['new_us_per_step']:.1f} us/step, "
          f"new/old {r['ratio_new_to_old']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
