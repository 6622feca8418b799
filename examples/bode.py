"""A Bode plot of the position loop measured through the FMUs, with and without the command-rate
feedforward (the paper's Fig. 12), and the bandwidths.

    python examples/bode.py --out /tmp/bode                    # after 'testbed build'
"""

import argparse
from pathlib import Path

import numpy as np

from antenna_testbed import api
from antenna_testbed.orchestrator.engine.progress import Progress

IDEAL = {"Plant.encoder_resolution": 0.0}      # a sine of 1e-6 deg is below one encoder count


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmus", default="fmus", help="folder of the built FMUs (default: fmus)")
    ap.add_argument("--out", default="results/examples/bode", help="where the plots and tables go")
    ap.add_argument("--points", type=int, default=16, help="frequencies from 0.2 to 90 Hz")
    args = ap.parse_args(argv)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    freqs = np.geomspace(0.2, 90.0, args.points)
    system = Path(args.fmus) / "testbed.ssp"
    for label, params in (("with-feedforward", IDEAL), ("without-feedforward", {**IDEAL, "PositionController.k_ff": 0.0})):
        progress = Progress(label, unit="frequencies")
        bode = api.frequency_response("position", freqs, 1e-6, params, system=system,
                                      progress=lambda i, n, f: progress(i, n))
        bode.to_dataframe().to_csv(out / f"{label}.csv", index=False)
        png = bode.plot(out / f"{label}.png", title=f"position loop {label.replace('-', ' ')}")
        print(f"{label}: bandwidth {bode.bandwidth_hz:.3g} Hz; wrote {png}")


if __name__ == "__main__":
    main()
