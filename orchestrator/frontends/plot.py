"""testbed plot: a quick look at a result file as PNG.

    testbed plot results/runs/small-step.csv                       # command and antenna position
    testbed plot results/runs/large-step.csv Plant.antenna_rate Plant.antenna_acceleration
    testbed plot results/runs/large-step.csv --out /tmp/rate.png

One panel per unit (the units come from the result's JSON sidecar, or from the columns
themselves when there is none), the columns against time, each axis naming its quantity and
unit, the legend each column's description. The title is the run: its scenario and, from the
sidecar, its package, master, step, stop time and the parameters that differ from the
defaults. The PNG goes beside the result (<name>.png, or --out) and replaces an existing one
only with --force. The sidecar (<name>.json) is no result of its own: plot the CSV or
Parquet file beside it.
"""

import json
import math
import textwrap
from pathlib import Path

from antenna_testbed.components.cores import parameters
from antenna_testbed.orchestrator.engine import export
from antenna_testbed.orchestrator.engine.display import plain
from antenna_testbed.orchestrator.engine.errors import InputFileError, UsageError

DEFAULT_COLUMNS = ("PositionController.position_command", "Plant.antenna_position")
ALLOWED = "allowed: a result CSV or Parquet file that 'testbed run' wrote (e.g. results/runs/small-step.csv)"
QUANTITY = {"deg": "angle", "mdeg": "angle", "rad": "angle", "deg/s": "rate", "rad/s": "rate",
            "deg/s2": "acceleration", "rad/s2": "acceleration", "A": "current", "N.m": "torque", "V": "voltage",
            "m/s": "speed"}
"""What a panel of several columns of one unit shows (its axis label: the quantity and the unit)."""
SHOWN_CHANGES = 4                     # parameters differing from the defaults named in the title


def read(path):
    """(DataFrame indexed by time, {column: unit}) of a result CSV or Parquet file."""
    import pandas as pd               # heavy: only a plot reads a table (docs/ARCHITECTURE.md)

    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"result file {path} not found")
    if path.suffix.lower() == ".json":
        data = [p for p in (path.with_suffix(".csv"), path.with_suffix(".parquet")) if p.is_file()]
        raise InputFileError(f"{path} is the JSON sidecar of a result (its units and settings), not a result; "
                             f"{ALLOWED}" + (f"; here {data[0]}" if data else ""))
    try:
        df = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
    except Exception as err:          # pandas raises what its parsers raise
        first = (str(err).strip().splitlines() or [""])[0]
        raise InputFileError(f"{path} is not a result table ({type(err).__name__}: {first}); {ALLOWED}") from None
    if "time" not in df.columns:
        raise InputFileError(f"{path} has no 'time' column; columns: {', '.join(map(str, df.columns[:8]))}")
    return df.set_index("time"), {k: v.get("unit", "") for k, v in sidecar(path).get("columns", {}).items()}


def sidecar(path):
    """The JSON sidecar of the result file ``path`` as a dict ({} when there is none or it is unreadable)."""
    side = Path(path).with_suffix(".json")
    try:
        meta = json.loads(side.read_text()) if side.is_file() else {}
    except (OSError, ValueError):
        return {}
    if not isinstance(meta, dict) or not all(isinstance(v, dict) for v in meta.get("columns", {}).values()):
        return {}
    return meta


def _number(value):
    return f"{value:g}" if isinstance(value, float) else str(value)


def _changed(values):
    """['Component.name=value unit', ...] of the sidecar's parameters that differ from the defaults."""
    out = []
    for comp, entries in (values or {}).items():
        table = parameters.PARAMETERS.get(comp, {})
        for name, entry in entries.items():
            p = table.get(name)
            value = entry.get("value") if isinstance(entry, dict) else None
            if p is None or value is None:
                continue
            default = p.display_value()
            same = (math.isclose(float(value), float(default), rel_tol=1e-9, abs_tol=1e-300)
                    if isinstance(value, (int, float)) and isinstance(default, (int, float)) else value == default)
            if not same:
                unit = entry.get("unit", "")
                out.append(f"{comp}.{name}={_number(value)}" + (f" {unit}" if unit not in ("", "1") else ""))
    return out


def title(path, meta):
    """The plot's title: the scenario (its description) and the run's settings from the sidecar ``meta``;
    the file name when there is no sidecar."""
    settings = meta.get("settings", {})
    if not settings:
        return Path(path).name
    scenario = settings.get("label") or settings.get("scenario") or Path(path).stem
    head = f"{scenario}: {settings['description']}" if settings.get("description") else str(scenario)
    run = []
    if settings.get("system"):
        run.append(Path(str(settings["system"])).name)
    if settings.get("master"):
        run.append(f"{settings['master']} master")
    if isinstance(settings.get("step_size_s"), (int, float)):
        run.append(f"step {1e3 * settings['step_size_s']:g} ms")
    if isinstance(settings.get("stop_time_s"), (int, float)):
        run.append(f"{settings['stop_time_s']:g} s")
    changed = _changed(settings.get("parameters"))
    if changed:
        more = len(changed) - SHOWN_CHANGES
        run.append(", ".join(changed[:SHOWN_CHANGES]) + (f" and {more} more" if more > 0 else ""))
    else:
        run.append("default parameters")
    partial = settings.get("partial")
    if isinstance(partial, dict):
        run.append(f"partial: stopped at {partial.get('time_s', '?')} s")
    return "\n".join(textwrap.wrap(head, 90) + textwrap.wrap("; ".join(run), 90))


def axis_label(cols, unit):
    """The y axis of a panel: the column and its unit, or for several the quantity they share (the word
    their names share, 'position' of position_command and antenna_position, else the unit's quantity)."""
    shown = f" ({unit})" if unit else ""
    if len(cols) == 1:
        return textwrap.fill(f"{cols[0]}{shown}", 40)
    words = [c.rsplit(".", 1)[-1].split("_") for c in cols]
    shared = [w for w in words[0] if all(w in other for other in words[1:]) and not w.isdigit()]
    quantity = (shared[0] if len(shared) == 1 else QUANTITY.get(unit)) or ", ".join(c.rsplit(".", 1)[-1]
                                                                                    for c in cols)
    return textwrap.fill(f"{quantity}{shown}", 40)


def _load(path, columns):
    """(DataFrame, {column: unit}, the columns to plot) of the result file ``path``; UsageError for a column
    it does not have."""
    df, units = read(path)
    columns = list(columns) or [c for c in DEFAULT_COLUMNS if c in df.columns] or list(df.columns[:1])
    unknown = [c for c in columns if c not in df.columns]
    if unknown:
        raise UsageError(f"{', '.join(unknown)}: not a column of {path}; columns: {', '.join(df.columns)}")
    return df, units, columns


def figure(path, columns=()):
    """The matplotlib figure of ``columns`` (default: the command and the antenna position, or the
    first column) of the result file ``path`` (the caller closes it)."""
    return _draw(path, *_load(path, columns))


def _draw(path, df, units, columns):
    import matplotlib                 # heavy: only a plot needs it (docs/ARCHITECTURE.md)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meta = sidecar(path)
    described = {k: v.get("description", "") for k, v in meta.get("columns", {}).items()}
    groups = {}
    for c in columns:
        groups.setdefault(units.get(c, ""), []).append(c)
    head = title(path, meta)
    fig, axes = plt.subplots(len(groups), 1, sharex=True, squeeze=False,
                             figsize=(8, 2.6 * len(groups) + 0.4 + 0.2 * head.count("\n")))
    for ax, (unit, cols) in zip(axes[:, 0], groups.items()):
        for c in cols:
            ax.plot(df.index, df[c], lw=1.2, label=f"{c}: {described[c]}" if described.get(c) else c)
        ax.set_ylabel(axis_label(cols, unit))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title(head, fontsize=10)
    fig.tight_layout()
    return fig


def plot(path, columns=(), out=None, force=False):
    """Write the PNG of ``columns`` (default: the command and the antenna position, or the first
    column) of the result file ``path``; returns the PNG's path."""
    import matplotlib                 # heavy: only a plot needs it (docs/ARCHITECTURE.md)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    loaded = _load(path, columns)     # a file that is no result, or a column it lacks: refused first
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
    fig = _draw(path, *loaded)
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
