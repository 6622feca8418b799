"""The testbed command: build the FMUs, run the paper's experiments through them, export results.

Examples:

    testbed build                                  # the six FMUs, fmus/testbed.ssp, testbed-wind.ssp, testbed-lqg.ssp
    testbed list                                   # scenarios, components, parameters
    testbed run small-step                         # results/runs/small-step.csv (+ .json), its figures
    testbed run large-step --set Backlash.mode=2   # results/runs/large-step_Backlash.mode=2.csv
    testbed run large-step --master jacobi --set RateLoop.k_rate=0.3 --set PositionController.anti_windup=true
    testbed run wind-gusts --system fmus/testbed-lqg.ssp --set Wind.mean_speed=20   # the LQG in gusts
    testbed run command my_command.csv --stop-time 5
    testbed plot results/runs/small-step.csv       # results/runs/small-step.png
    testbed reproduce                              # Table 3 and the figures: results/REPORT.md
    testbed validate                               # every FMU in fmus/: fmpy's validation, its binaries loaded

Python: antenna_testbed.api does the same as functions (README, examples/).
"""

import argparse
import math
import os
import signal
import sys
from pathlib import Path

from antenna_testbed.components import __version__
from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.parameters import (
    COMPONENTS,
    EXTRA_COMPONENTS,
    JACOBI_STABLE,
    SAMPLE_TIME,
    ParameterError,
    set_options,
)
from antenna_testbed.components.fmu.build import MODELS, BuildError, build_fmus
from antenna_testbed.orchestrator.engine import interrupts, options
from antenna_testbed.orchestrator.engine.binaries import binary_problems
from antenna_testbed.orchestrator.engine.display import plain
from antenna_testbed.orchestrator.engine.errors import TestbedError, UsageError
from antenna_testbed.orchestrator.engine.options import parse_sets
from antenna_testbed.orchestrator.engine.progress import Progress
from antenna_testbed.orchestrator.engine.system import PACKAGES, warn_if_stale, write_packages
from antenna_testbed.orchestrator.frontends import api
from antenna_testbed.orchestrator.studies import figures, scenarios

EXIT_USAGE = 2
RUNS = "results/runs"
"""Where ``testbed run`` writes by default: apart from what ``testbed reproduce`` writes into results/."""

EXTRA_COMMANDS = ("antenna_testbed.orchestrator.frontends.reproduction", "antenna_testbed.benchmarks.bench",
                  "antenna_testbed.orchestrator.frontends.sweep", "antenna_testbed.orchestrator.frontends.crosscheck",
                  "antenna_testbed.orchestrator.frontends.plot")
"""Modules with an ``add_parser(subparsers)`` that registers one more subcommand."""


# ------------------------------------------------------------------ commands
def cmd_build(args):
    dest = Path(args.fmus)
    build = build_fmus(dest, models=list(MODELS))
    for path in build.fmus.values():
        print(f"built {path}")
    for ssp in write_packages(build.fmus, dest):
        print(f"built {ssp}")
    for note in build.notes:
        print(f"note: {note}")
    return 0


def cmd_validate(args):
    from fmpy.validation import validate_fmu

    bad = 0
    folder = Path(args.fmus)
    paths = [folder / f"{name}.fmu" for name in COMPONENTS]
    for path in paths:
        if not path.is_file():
            raise UsageError(f"{path} not found; run 'testbed build' first")
    paths += sorted(p for p in folder.glob("*.fmu") if p not in paths)     # every other FMU of the folder
    for path in paths:
        try:
            problems = validate_fmu(str(path))
            problems += binary_problems(path)
        except Exception as err:        # fmpy raises what its zip and XML readers raise
            raise UsageError(f"{path} is not a readable FMU ({type(err).__name__}: {err}); rebuild it with "
                             f"'testbed build'") from None
        print(f"{path}: {'no problems' if not problems else '; '.join(problems)}")
        bad += len(problems)
    return 1 if bad else 0


def cmd_list(args):
    names = list(getattr(args, "names", None) or [])
    every = COMPONENTS + EXTRA_COMPONENTS
    shown_scenarios, shown = [], {}          # scenario names; {component: [parameter names] or None for all}
    for name in names:
        if name in scenarios.SCENARIOS or name == "command":
            shown_scenarios.append(name)
        elif name in every:
            shown[name] = None
        elif "." in name and name.split(".", 1)[0] in every:
            comp, param = name.split(".", 1)
            table = parameters.table(comp)
            if param not in table:
                raise UsageError(f"{comp} has no parameter {param!r}; its parameters: {', '.join(table)}")
            if shown.get(comp, []) is not None:
                shown.setdefault(comp, []).append(param)
        else:
            raise UsageError(f"unknown name {name!r} for 'testbed list'; allowed: a scenario ("
                             f"{', '.join(scenarios.SCENARIOS)}, command), a component ({', '.join(every)}) or "
                             f"COMPONENT.PARAM (e.g. Plant.encoder_resolution)")
    if not names or shown_scenarios:
        print("Scenarios:")
        for name, make in scenarios.SCENARIOS.items():
            if not names or name in shown_scenarios:
                s = make()
                print(f"  {name:18s} {s.description}, {s.stop_time:g} s")
        if not names or "command" in shown_scenarios:
            print("  command FILE.csv   position command from time (s), value (deg) rows")
    if not names or shown:
        print(("\n" if not names or shown_scenarios else "") +
              "Components and parameters (values in the unit shown; --set takes the same unit):")
    where = {"Wind": "in testbed-wind.ssp and testbed-lqg.ssp; wind-gusts drives its core on a package without it",
             "LQGRateLoop": "in testbed-lqg.ssp, in place of RateLoop",
             "LQGDesign": "build time: the design LQGRateLoop.fmu carries, not a parameter of a package"}
    rows = [p for comp in every for p in parameters.table(comp).values()]
    name_width = max(len(p.name) for p in rows)
    unit_width = max(len(p.display_unit or p.unit) for p in rows)
    for comp in every:
        if names and comp not in shown:
            continue
        print(f"  {comp}" + (f" ({where[comp]})" if comp in where else ""))
        for p in parameters.table(comp).values():
            if shown.get(comp) is not None and p.name not in shown[comp]:
                continue
            value = p.display_value()
            value = f"{value:.6g}" if isinstance(value, float) else str(value)    # at most 6 digits: aligned
            unit = p.display_unit or p.unit
            print(f"    {p.name:{name_width}s} {value:>12} {unit:{unit_width}s} {p.description} [{p.origin}]")
    if not names:
        print("\nJacobi-stable set: " + set_options(JACOBI_STABLE))
    return 0


def cmd_run(args):
    _fmpy_options(args)
    if args.scenario is None:
        raise UsageError("run needs a scenario of 'testbed list', or command FILE.csv, or --input-file FILE.csv")
    if args.scenario == "command":
        if not args.file:
            raise UsageError("run command needs a FILE.csv of time (s), value (deg) rows")
        reading = None if args.quiet else Progress(f"reading {args.file}", unit="MiB", scale=1 / 2**20)
        try:
            scenario = api.scenario_of(Path(args.file), progress=reading)
        finally:
            if reading:
                reading.close()
    else:
        if args.file:
            raise UsageError(f"scenario {args.scenario!r} takes no file (only 'command FILE.csv' does)")
        scenario = api.scenario_of(args.scenario)
    if args.stop_time is not None and not (math.isfinite(args.stop_time) and args.stop_time > 0):
        raise UsageError(f"--stop-time {args.stop_time!r} must be a positive number of seconds")
    ssp = Path(args.system) if args.system else Path(args.fmus) / "testbed.ssp"
    if args.system and not ssp.is_file():
        raise UsageError(f"--system {args.system}: {'a folder, not' if ssp.is_dir() else 'no such file, not'} an SSP "
                         f"package; allowed: a package file, e.g. one 'testbed build' writes ("
                         + ", ".join(str(Path(args.fmus) / name) for name in PACKAGES) + ") or a copy of one")
    if not args.system and not ssp.is_file():
        raise UsageError(f"no system package at {ssp.resolve()} (--fmus {args.fmus}, from the folder {Path.cwd()}); "
                         f"run 'testbed build' in {Path.cwd()}, or pass --fmus FOLDER: the folder 'testbed build' "
                         f"wrote the FMUs into")
    warn_if_stale(ssp)
    step = args.step_size if args.step_size is not None else None
    progress = None if args.quiet else Progress(scenario.name, unit="s simulated", scale=step or SAMPLE_TIME)
    try:
        run = api.run(scenario, parse_sets(args.set, si=False), master=args.master, stop_time=args.stop_time,
                      step_size=args.step_size, system=ssp, save_to=args.out, name=args.name, force=args.force,
                      fmt="parquet" if args.parquet else "csv", progress=progress, call_timeout=args.call_timeout)
    finally:
        if progress:
            progress.close()
    print(f"wrote {run.path} and {run.path.with_suffix('.json')}")
    for line in figures.text(run.figures()):
        print(line)
    return 0


def _fmpy_options(args):
    """The options of ``testbed run`` named as fmpy's ``simulate`` names them, onto its own."""
    if args.input_file is not None:
        if args.scenario not in (None, "command") or (args.scenario == "command" and args.file):
            raise UsageError(f"--input-file {args.input_file} gives the command; allowed: no scenario with it (or "
                             f"'command' alone), not {' '.join(filter(None, (args.scenario, args.file)))!r}")
        args.scenario, args.file = "command", args.input_file
    if args.start_values:
        if len(args.start_values) % 2:
            raise UsageError(f"--start-values {' '.join(args.start_values)}: expected pairs of COMPONENT.PARAM "
                             f"VALUE; the last name has no value")
        pairs = zip(args.start_values[::2], args.start_values[1::2])
        args.set = (args.set or []) + [f"{name}={value}" for name, value in pairs]
    if args.output_file is not None:
        given = [o for o, v in (("--name", args.name), ("--parquet", args.parquet)) if v] + \
                (["--out"] if args.out != RUNS else [])
        if given:
            raise UsageError(f"--output-file {args.output_file} names the result file; allowed: without "
                             f"{', '.join(given)}")
        path = Path(args.output_file)
        if path.suffix not in (".csv", ".parquet"):
            raise UsageError(f"--output-file {args.output_file}: allowed: a file name ending .csv or .parquet")
        args.out, args.name, args.parquet = str(path.parent), path.stem, path.suffix == ".parquet"


def build_parser():
    parser = argparse.ArgumentParser(prog="testbed", description=plain(__doc__),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--fmus", default="fmus", help="folder of the FMUs and testbed.ssp (default: fmus)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="build the six FMUs and the packages fmus/testbed.ssp (the four FMUs of the "
                                     "paper's loop), testbed-wind.ssp (with the Wind) and testbed-lqg.ssp (the LQG "
                                     "rate controller, with the Wind)")
    p.set_defaults(execute=cmd_build)

    p = sub.add_parser("validate", help="validate every FMU in the folder with fmpy, and load its binary for "
                                         "this platform (instantiate and free)")
    p.set_defaults(execute=cmd_validate)

    p = sub.add_parser("list", help="scenarios, components and parameters with units and defaults (only those "
                                     "named, if names are given)")
    p.add_argument("names", nargs="*", metavar="NAME", help="a scenario (small-step, ...), a component (Plant, ...) "
                                                            "or COMPONENT.PARAM (Plant.encoder_resolution) to list "
                                                            "alone (default: everything)")
    p.set_defaults(execute=cmd_list)

    p = sub.add_parser("run", help="run one scenario through the FMUs")
    p.add_argument("scenario", nargs="?", help="a scenario of 'testbed list' (small-step, large-step, rate-offset-5, "
                                               "rate-offset-100, small-step-no-cpp, large-step-no-cpp, "
                                               "disturbance-step, wind-gusts), or command (or --input-file)")
    p.add_argument("file", nargs="?", help="with 'command': CSV of time (s), value (deg) rows")
    p.add_argument("--stop-time", type=options.seconds, default=None, help="seconds (default: the scenario's)")
    p.add_argument("--set", action="append", metavar="COMPONENT.PARAM=VALUE",
                   help="override a parameter, in the unit 'testbed list' shows (repeatable)")
    p.add_argument("--master", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    p.add_argument("--step-size", type=options.seconds, default=None, metavar="SECONDS",
                   help="communication step (default: the package's, 0.005); the controllers sample every "
                        "5 ms whatever the step, e.g. 0.001 records the plant between samples")
    p.add_argument("--system", metavar="PATH.ssp", help="the SSP package to run (default: testbed.ssp in --fmus; "
                                                        "testbed build also writes testbed-wind.ssp, the paper's loop "
                                                        "with the Wind, and testbed-lqg.ssp, the LQG rate controller "
                                                        "with the Wind)")
    p.add_argument("--out", default=RUNS, help=f"results folder (default: {RUNS})")
    p.add_argument("--name", help="file name stem of the result (default: the scenario's, with every --set value, "
                                  "the master and the step when they are not the defaults)")
    p.add_argument("--parquet", action="store_true", help="write <name>.parquet instead of <name>.csv "
                   "(smaller and faster for long runs)")
    p.add_argument("--force", action="store_true", help="overwrite existing result files")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--call-timeout", type=options.seconds, metavar="SECONDS",
                   help="end the run, keeping what it recorded, when one FMI call has not returned after SECONDS "
                        "(default: no limit; Ctrl-C or SIGTERM twice ends a run at once in any case)")
    fmpy = p.add_argument_group("as fmpy's simulate names them")
    fmpy.add_argument("--input-file", metavar="FILE.csv", help="the position command from FILE: time (s), value "
                      "(deg) rows (the same as 'testbed run command FILE.csv')")
    fmpy.add_argument("--output-file", metavar="PATH", help="the result file, .csv or .parquet, its sidecar beside "
                      "it (instead of --out, --name and --parquet)")
    fmpy.add_argument("--start-values", nargs="+", metavar="NAME VALUE", help="parameter values as pairs "
                      "(COMPONENT.PARAM VALUE ...), as --set takes them")
    p.set_defaults(execute=cmd_run)

    import importlib
    for module in EXTRA_COMMANDS:
        importlib.import_module(module).add_parser(sub)
    # the global options are taken after the subcommand too, where users put them (testbed run
    # small-step --fmus fmus); given there, they win over the same option before it
    for command in sub.choices.values():
        if not any("--fmus" in a.option_strings for a in command._actions):
            command.add_argument("--fmus", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)

    interrupts.install()                 # SIGTERM like Ctrl-C; noted first (orchestrator.engine.interrupts)
    try:
        return args.execute(args)
    except (TestbedError, ParameterError, BuildError) as err:
        print(f"testbed: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as err:
        interrupts.settle()                 # the status is 130 or 143 now, whatever comes after
        interrupts.take()
        signum = getattr(err, "signal", signal.SIGINT)
        print(f"testbed: interrupted ({err or signum.name})", file=sys.stderr)
        return 128 + int(signum)
    except BrokenPipeError:                 # e.g. testbed list | head: the reader has gone
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as err:                  # a file the command had to read or write
        print(f"testbed: error: {err.filename or ''}{': ' if err.filename else ''}{err.strerror or err}",
              file=sys.stderr)
        return EXIT_USAGE
    except Exception as err:                # a fault of this program: one line, the trace on request
        if os.environ.get("TESTBED_TRACEBACK"):
            raise
        print(f"testbed: internal error: {type(err).__name__}: {err} (set TESTBED_TRACEBACK=1 to see where)",
              file=sys.stderr)
        return 70


def entry():
    """The ``testbed`` command: ``main()``, then the exit. A command that was interrupted ends
    without the interpreter's finalization, during which Python puts back the signals' default
    actions: a second Ctrl-C or SIGTERM there would kill the process instead of leaving 130 or 143
    (its files are closed and committed by then; only the output is flushed)."""
    status = main()
    if isinstance(status, int) and status >= 128:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


if __name__ == "__main__":
    raise SystemExit(entry())
