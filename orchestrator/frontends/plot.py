"""testbed plot: a quick look at a result file as PNG.

    testbed plot results/runs/small-step.csv                       # command and antenna position
    testbed plot results/runs/large-step.csv Plant.antenna_rate Plant.antenna_acceleration
    testbed plot results/runs/large-step.csv --out /tmp/rate.png

One panel per unit (the units come from the result's JSON sidecar, or from the columns
themselves when there is none), the columns against time. The PNG goes beside the result
(<name>.png, or --out) and replaces an existing one only with --force.
"""

import json
from pathlib import Path

from antenna_testbed.orchestrator.engine import export
from antenna_testbed.orchestrator.engine.display import plain
from antenna_testbed.orchestrator.engine.errors import InputFileError, UsageError

DEFAULT_COLUMNS = ("PositionController.position_command", "Plant.antenna_position")


def read(path):
    """(DataFrame indexed by time, {column: unit}) of a result CSV or Parquet file."""
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"result file {path} not found")
    try:
        df = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
    except Exception as err:          # pandas raises what its parsers raise
        raise InputFileError(f"{path} is not a result table ({type(err).__name__}: {err})") from None
    if "time" not in df.columns:
        raise InputFileError(f"{path} has no 'time' column; columns: {', '.join(map(str, df.columns[:8]))}")
    units = {}
    sidecar = path.with_suffix(".json")
    if sidecar.is_file():
        try:
            units = {k: v.get("unit", "") for k, v in json.loads(sidecar.read_text())["columns"].items()}
        except (ValueError, KeyError, AttributeError):
            units = {}
    return df.set_index("time"), units


def plot(path, columns=(), out=None, force=False):
    """Write the PNG of ``columns`` (default: the command and the antenna position, or the first
    column) of the result file ``path``; returns the PNG's path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    df, units = read(path)
    columns = list(columns) or [c for c in DEFAULT_COLUMNS if c in df.columns] or list(df.columns[:1])
    unknown = [c for c in columns if c not in df.columns]
    if unknown:
        raise UsageError(f"{', '.join(unknown)}: not a column of {path}; columns: {', '.join(df.columns)}")
    out = Path(out) if out else Path(path).with_suffix(".png")
    if out.suffix.lower() != ".png":
        raise UsageError(f"--out {out}: a plot is a PNG file; give a name ending in .png")
    if out.exists() and out.resolve() == Path(path).resolve():
        raise UsageError(f"--out {out} is the result being plotted; a plot never replaces its input")
    if out.is_symlink():
        raise UsageError(f"--out {out} is a symbolic link; a plot is written only to a file of its own")
    if out.exists() and force and out.is_file():
        with open(out, "rb") as f:
            if f.read(8) != b"\x89PNG\r\n\x1a\n":
                raise UsageError(f"--out {out} exists and is not a PNG; --force replaces an earlier plot only")
    export.check_writable(out.parent, [out.name], force)
    groups = {}
    for c in columns:
        groups.setdefault(units.get(c, ""), []).append(c)
    fig, axes = plt.subplots(len(groups), 1, sharex=True, figsize=(8, 2.6 * len(groups) + 0.6), squeeze=False)
    for ax, (unit, cols) in zip(axes[:, 0], groups.items()):
        for c in cols:
            ax.plot(df.index, df[c], lw=1.2, label=c)
        ax.set_ylabel(unit or "value")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time, s")
    axes[0, 0].set_title(Path(path).name)
    fig.tight_layout()
    tmp = out.with_name(f".{out.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out)
    return out


def cmd_plot(args):
    print(f"wrote {plot(args.result, args.columns, args.out, args.force)}")
    return 0


def add_parser(sub):
    import argparse

    p = sub.add_parser("plot", help="a result file's columns against time, as PNG",
                       formatter_class=argparse.RawDescriptionHelpFormatter, description=plain(__doc__))
    p.add_argument("result", help="a result file (.csv or .parquet) that testbed wrote")
    p.add_argument("columns", nargs="*", help="columns to plot (default: the command and the antenna position)")
    p.add_argument("--out", help="the PNG (default: the result's name with .png)")
    p.add_argument("--force", action="store_true", help="replace an existing PNG")
    p.set_defaults(execute=cmd_plot)
