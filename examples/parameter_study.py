"""A parameter study through the FMUs: the 10-deg step's settling time and peak rate against the
rate limit v_max, each run saved, and a table and a plot of the figures.

    python examples/parameter_study.py --out /tmp/study        # after 'testbed build'
"""

import argparse
from pathlib import Path

import pandas as pd

from antenna_testbed import api


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmus", default="fmus", help="folder of the built FMUs (default: fmus)")
    ap.add_argument("--out", default="results/examples/parameter-study", help="where the runs and the table go")
    ap.add_argument("--v-max", type=float, nargs="+", default=[0.8, 1.0, 1.2, 1.4], help="rate limits, deg/s")
    args = ap.parse_args(argv)

    rows = []
    for v_max in args.v_max:
        run = api.run("large-step", {"PositionController.v_max": v_max}, system=Path(args.fmus) / "testbed.ssp", save_to=args.out, force=True)
        figures = {label.split(" (")[0]: value for label, value, _ in run.figures()}
        rows.append({"v_max_deg_s": v_max, "settling_s": figures["settling time, 2 % band"],
                     "peak_rate_deg_s": figures["peak antenna rate"], "file": run.path.name})
        print(f"v_max {v_max:g} deg/s: settles in {rows[-1]['settling_s']:.3g} s, "
              f"peak rate {rows[-1]['peak_rate_deg_s']:.4g} deg/s ({run.path})")
    table = pd.DataFrame(rows)
    table.to_csv(Path(args.out) / "parameter-study.csv", index=False)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(table.v_max_deg_s, table.settling_s, "o-")
    ax.set_xlabel("rate limit v_max, deg/s")
    ax.set_ylabel("10-deg step settling time, s")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(Path(args.out) / "parameter-study.png", dpi=110)
    print(f"wrote {Path(args.out) / 'parameter-study.csv'} and .png")
    return table


if __name__ == "__main__":
    main()
