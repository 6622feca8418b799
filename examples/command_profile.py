"""A custom command profile: a scan that slews, holds, tracks a slow ramp and returns, run through
the FMUs, with the servo error it leaves and a plot.

    python examples/command_profile.py --out /tmp/profile      # after 'testbed build'
"""

import argparse
from pathlib import Path

from antenna_testbed import api
from antenna_testbed.orchestrator.frontends import plot

# (time s, azimuth deg): a repeated time is a step
PROFILE = [(0.0, 0.0), (0.5, 0.0), (0.5, 2.0), (6.0, 2.0), (12.0, 2.06), (12.0, 0.0), (25.0, 0.0)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmus", default="fmus", help="folder of the built FMUs (default: fmus)")
    ap.add_argument("--out", default="results/examples/command-profile", help="where the run and its plot go")
    ap.add_argument("--stop-time", type=float, default=None, help="s (default: the profile's end)")
    args = ap.parse_args(argv)

    times, degrees = zip(*PROFILE)
    profile = api.command(times, degrees, name="scan")
    run = api.run(profile, system=Path(args.fmus) / "testbed.ssp", stop_time=args.stop_time,
                  save_to=args.out, force=True)
    df = run.to_dataframe()
    tracking = df[(df.index > 7.0) & (df.index < 12.0)]
    error = (tracking["PositionController.position_command"] - tracking["Plant.antenna_position"]).abs()
    print(f"wrote {run.path}")
    for label, value, unit in run.figures():
        print(f"  {label}: {value:.4g} {unit}")
    if len(tracking):
        print(f"  largest error while tracking the 10 mdeg/s ramp (7 to 12 s): {1e3 * error.max():.3g} mdeg")
    png = plot.plot(run.path, ["PositionController.position_command", "Plant.antenna_position",
                               "Plant.antenna_rate"], force=True)
    print(f"wrote {png}")
    return run


if __name__ == "__main__":
    main()
