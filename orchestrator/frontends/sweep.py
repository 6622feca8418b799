"""testbed sweep: a grid or a random sample of parameter values over a scenario, on Dask.

    testbed sweep SPEC.toml                                   # a local cluster, one worker per core
    testbed sweep SPEC.toml --workers 2 --series --parquet
    testbed sweep SPEC.toml --scheduler tcp://127.0.0.1:8786  # an existing Dask scheduler
    testbed sweep SPEC.toml --serial                          # no Dask: one run after another
    testbed sweep SPEC.toml --resume                          # go on after an interruption
    testbed sweep --scenario large-step --grid PositionController.v_max=0.8,1.1,1.4 \\
        --grid PositionController.a_max=0.4:1.4:5
    testbed sweep --scenario small-step --set Plant.encoder_resolution=0 \\
        --random PositionController.tau_ff=0.005:0.02 --samples 40 --seed 1
    testbed sweep --scenario frequency-response --set Plant.encoder_resolution=0 --loop position \\
        --frequencies 1,4,8,12,14,16,18,20,30 --grid PositionController.tau_ff=0.008,0.011,0.014
        # bandwidth_hz: 16.1 Hz for tau_ff = 0.011 (the report's figure), 19.8 for 0.008, 13.6 for 0.014

A spec file (TOML) says the same; command-line options override it:

    name = "k-rate"                    # results/<name>.csv (default: sweep-<scenario>)
    scenario = "large-step"            # a scenario of 'testbed list', "frequency-response", or "command"
    # command_file = "my_command.csv"  # with scenario = "command"
    # stop_time = 20.0                 # s (default: the scenario's)
    # master = "gauss-seidel"          # or "jacobi"
    [set]                              # fixed values, in the unit 'testbed list' shows
    "Plant.encoder_resolution" = 0.0
    [grid]                             # every combination of these values
    "RateLoop.k_rate" = [0.6, 0.9, 1.2]
    "PositionController.k_p" = { start = 4.0, stop = 12.0, num = 5 }
    # [random]                         # or a random sample instead of a grid
    # samples = 40
    # seed = 1
    # [random.parameters]
    # "PositionController.tau_ff" = { min = 0.005, max = 0.02 }            # uniform
    # "RateLoop.k_rp" = { min = 1.0, max = 2.0, log = true }                # log-uniform
    # "Backlash.mode" = { values = [1, 2] }                                 # a choice
    # [frequency_response]             # with scenario = "frequency-response"
    # loop = "position"                # or "rate" (the position loop opened)
    # frequencies_hz = [1, 2, 4, 8, 12, 16, 20, 30]
    # amplitude = 1e-6                 # deg (default 1e-6, with the ideal encoder of [set]
    #                                  # "Plant.encoder_resolution" = 0), or deg/s (default 0.01)
    # discard = 2.0                    # s of transient dropped at each frequency
    # periods = 4                      # whole periods fitted after it

On the command line, --grid takes V1,V2,... or START:STOP:NUM, and --random takes
MIN:MAX, MIN:MAX:log or V1,V2,... (a choice).

Each run is one set of parameter values through the four FMUs. Its row in
<name>.csv (and <name>.parquet with --parquet) holds the values (in the unit
'testbed list' shows) and the metrics: settling time into the 2 % band and
overshoot of a step, peak antenna rate and acceleration (backward difference of
the sampled rate, as the controllers form it), steady-state error (command minus
antenna position, mean and largest over the last second, or the last fifth of a
shorter record), and the -3 dB bandwidth of a frequency response. The note column
says why a metric has no finite value: a small step with the encoder on (0.0025
deg steps, wider than the 2 % band of a 0.02 deg step) never stays inside the
band, so its settling time is inf; Plant.encoder_resolution=0 is the ideal
encoder. --series writes each run's time series too (<name>/run-0007.csv and
.json, as testbed run writes them; the gains per frequency for a frequency
response).

The runs go to the workers in batches (smaller as the sweep goes on), each worker
process keeps one FMU set for all its runs, and the package reaches every worker
once, kept in a private folder and checked by its SHA-256 before it is loaded. A
run that raises (a divergence, a value an FMU refuses) is a row with its error
and does not stop the others. A worker that dies is replaced and its runs are run
again. Each finished run is appended to <name>.journal.jsonl as it arrives; the
journal stays until every run has a result (an interrupted sweep keeps it and
writes the table of the runs done), and --resume runs exactly the runs it lacks.
Nothing is overwritten without --force. The exit status is 0 when every run is
ok, 1 when a run failed or is left undone, 2 for an input that cannot be used,
and 130 (143 for SIGTERM) after an interruption.
"""

import argparse
import math
import sys

from antenna_testbed.orchestrator.engine import options
from antenna_testbed.orchestrator.engine.display import plain
from antenna_testbed.orchestrator.engine.errors import UsageError
from antenna_testbed.orchestrator.engine.progress import Progress
from antenna_testbed.orchestrator.frontends.sweeps.cluster import parse_address
from antenna_testbed.orchestrator.frontends.sweeps.run import Sweep, SweepInterrupted
from antenna_testbed.orchestrator.frontends.sweeps.spec import spec_from_args

EXIT_RUNS_FAILED = 1
SHOWN_FAILURES = 20


class SweepProgress:
    """A line per tenth of the runs on a log (in place on a terminal), with the time left."""

    def __init__(self, sweep):
        self.sweep = sweep
        self.progress = Progress("sweep", unit="runs")

    def __call__(self, done, total, failed):
        journal = self.sweep.from_journal
        self.progress.label = "sweep" + (f" ({journal} runs from the journal)" if journal else "") \
            + (f", {failed} failed" if failed else "")
        self.progress(done, total)

    def close(self):
        self.progress.close()


def summary(sweep, results):
    """One line: what this command ran, what it found done, what failed, what is left."""
    failed = sum(r["status"] != "ok" for r in results)
    text = f"{sweep.ran} run{'s' if sweep.ran != 1 else ''}"
    if sweep.from_journal:
        text += f" ({sweep.from_journal} from the journal)"
    text += f" in {sweep.elapsed:.1f} s"
    if failed:
        text += f"; {failed} of {len(sweep.runs)} failed"
    if sweep.missing:
        text += (f"; {len(sweep.missing)} not run ({sweep.reason}), kept for --resume in {sweep.journal.path}")
    return text + f"; wrote {sweep.out / (sweep.name + '.csv')}"


def report_failures(sweep, results):
    failed = [r for r in results if r["status"] != "ok"]
    for r in failed[:SHOWN_FAILURES]:
        run = sweep.runs[r["index"]]
        values = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in run.items())
        print(f"run {r['index']} failed ({values}): {r['error']}", file=sys.stderr)
    if len(failed) > SHOWN_FAILURES:
        print(f"... and {len(failed) - SHOWN_FAILURES} more failed runs (the error column of "
              f"{sweep.out / (sweep.name + '.csv')})", file=sys.stderr)


def check_options(args):
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers} is not allowed; allowed: 1 or more")
    # an empty --scheduler '' is an address given (and refused), not the local cluster
    scheduler = args.scheduler is not None
    if args.serial and scheduler:
        raise UsageError("--serial and --scheduler exclude each other; allowed: one of them")
    if args.workers is not None and (args.serial or scheduler):
        raise UsageError(f"--workers {args.workers} with {'--serial' if args.serial else '--scheduler'}: "
                         "allowed: --workers only for the local cluster")
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0):
        raise UsageError(f"--connect-timeout {args.connect_timeout:g} is not allowed; allowed: a positive "
                         "number of seconds")
    if scheduler:
        parse_address(args.scheduler)
    if args.resume and args.force:
        raise UsageError("--resume and --force exclude each other; allowed: --resume to finish a sweep, "
                         "--force to start it over")


def cmd_sweep(args):
    check_options(args)
    spec, where = spec_from_args(args)
    sweep = Sweep(spec, fmus=args.fmus, out=args.out, parquet=args.parquet, series=args.series, where=where)
    sweep.connect_timeout = args.connect_timeout
    executor = "serial" if args.serial else ("scheduler" if args.scheduler is not None else "local")
    progress = None if args.quiet else SweepProgress(sweep)
    try:
        results = sweep.run(executor, workers=args.workers, scheduler=args.scheduler, force=args.force,
                            resume=args.resume, progress=progress)
    except SweepInterrupted as err:
        if progress:
            progress.close()
        print(f"testbed: {err}", file=sys.stderr)
        return 128 + int(err.signal)
    finally:
        if progress:
            progress.close()
    report_failures(sweep, results)
    print(summary(sweep, results))
    failed = any(r["status"] != "ok" for r in results)
    return EXIT_RUNS_FAILED if failed or sweep.missing else 0


def add_parser(sub):
    p = sub.add_parser("sweep", help="a grid or random sample of parameter values over a scenario, on Dask",
                       formatter_class=argparse.RawDescriptionHelpFormatter, description=plain(__doc__))
    p.add_argument("spec", nargs="?", help="sweep spec (TOML); options below override it")
    p.add_argument("--scenario", help="a scenario of 'testbed list', command, or frequency-response")
    p.add_argument("--command-file", metavar="FILE", help="with --scenario command: CSV of time (s), value (deg) rows")
    p.add_argument("--stop-time", type=options.seconds, dest="stop_time", help="seconds (default: the scenario's)")
    p.add_argument("--master", choices=("gauss-seidel", "jacobi"))
    p.add_argument("--name", help="results file stem (default: sweep-<scenario>)")
    p.add_argument("--set", action="append", metavar="COMPONENT.PARAM=VALUE", help="a fixed value (repeatable)")
    p.add_argument("--grid", action="append", metavar="COMPONENT.PARAM=V1,V2,...|START:STOP:NUM",
                   help="values of a grid axis (repeatable: the grid is every combination)")
    p.add_argument("--random", action="append", metavar="COMPONENT.PARAM=MIN:MAX[:log]|V1,V2,...",
                   help="a uniformly (or log-uniformly) drawn parameter, or a choice (repeatable)")
    p.add_argument("--samples", type=options.whole, help="number of random draws")
    p.add_argument("--seed", type=options.whole, help="seed of the random draws (default 0)")
    p.add_argument("--loop", choices=("position", "rate"), help="frequency response: which loop")
    p.add_argument("--frequencies", help="frequency response: comma-separated frequencies, Hz")
    p.add_argument("--amplitude", type=options.seconds, help="frequency response: sine amplitude, deg (deg/s for the rate loop)")
    p.add_argument("--workers", type=options.whole, help="local cluster: worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--connect-timeout", type=options.seconds, default=10.0, metavar="SECONDS",
                   help="how long to wait for --scheduler and its workers (default: 10)")
    p.add_argument("--serial", action="store_true", help="no Dask: the runs one after another in this process")
    p.add_argument("--out", default="results", help="results folder (default: results)")
    p.add_argument("--parquet", action="store_true", help="write <name>.parquet too")
    p.add_argument("--series", action="store_true", help="write each run's time series into <out>/<name>/")
    p.add_argument("--resume", action="store_true", help="run only what an interrupted sweep left")
    p.add_argument("--force", action="store_true", help="overwrite existing sweep files")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(execute=cmd_sweep)
