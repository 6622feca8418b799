"""``testbed reproduce``: the paper's Table 3 and Figs. 10-14 measured through the FMUs
(``studies.reproduce``) and written into a results folder (``studies.report``)."""

from pathlib import Path

from antenna_testbed.orchestrator.engine import export
from antenna_testbed.orchestrator.studies import lqg_reproduce, report, reproduce


def run(ssp, out_dir, force=False, quiet=False, quick=False):
    """Measure (``studies.reproduce.measure``), then write ``reproduce.FILES`` into ``out_dir``
    (``studies.report.write``); returns the Reproduction."""
    out = export.check_writable(out_dir, reproduce.FILES, force)
    ssp = Path(ssp)
    if not ssp.is_file():
        raise export.ExportError(f"system file {ssp} not found; run 'testbed build' first")
    lqg_reproduce.packages(ssp.parent)           # the LQG section's packages, checked before the runs
    with export.FolderLock(out):
        rep = reproduce.measure(ssp, quick=quick, quiet=quiet)
        report.write(rep, out)
    return rep


def cmd_reproduce(args):
    run(Path(args.fmus) / "testbed.ssp", args.out, force=args.force, quiet=args.quiet, quick=args.quick)
    print(f"wrote {Path(args.out) / 'table3.csv'}, {Path(args.out) / 'REPORT.md'} and the files they list")
    return 0


def add_parser(sub):
    p = sub.add_parser("reproduce", help="Table 3 and Figs. 10-14 of the paper through the FMUs, into results/")
    p.add_argument("--out", default="results", help="results folder (default: results)")
    p.add_argument("--force", action="store_true", help="overwrite existing result files")
    p.add_argument("--quick", action="store_true", help="fewer frequencies, amplitudes and variants: a quick "
                   "look at the whole job (coarser figures)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(execute=cmd_reproduce)
