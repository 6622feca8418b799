"""The figures of docs/COUPLING.md: what a Jacobi master does to the loop, measured on the FMUs.

    python -m antenna_testbed.orchestrator.studies.coupling [--fmus fmus]

prints, as Markdown tables, the step responses and bandwidths under the dependency-ordered
master with the paper's gains and with the Jacobi-stable set, and under the Jacobi master
with that set (and with a feedforward filter), beside the linear models of
``components.design.linear``; and the stability limits of the rate gain under Jacobi coupling,
bisected on the FMUs and from the linear model. Every number of docs/COUPLING.md comes from
this command (about 20 s).
"""

import argparse
import sys
from pathlib import Path

import numpy as np

from antenna_testbed.components.cores.parameters import FEEDFORWARD_FILTER_16HZ, JACOBI_STABLE, by_component
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.components.design import linear
from antenna_testbed.orchestrator.engine.display import plain
from antenna_testbed.orchestrator.engine.master import Master
from antenna_testbed.orchestrator.studies import analysis, frequency, scenarios

IDEAL = {"Plant": {"encoder_resolution": 0.0}}
STABLE = by_component(JACOBI_STABLE)
RATE_FREQS = np.array([0.5, 2, 4, 6, 8, 10, 12, 14, 16, 20, 30, 50, 60, 65, 70, 75, 80, 90, 99])
POS_FREQS = np.array([0.1, 1, 2, 4, 6, 7, 8, 9, 10, 12, 14, 16, 20, 25, 30, 35, 40, 45, 50, 60])
CASES = [("dependency order, paper's gains", "gauss-seidel", {}),
         ("dependency order, Jacobi-stable set", "gauss-seidel", STABLE),
         ("Jacobi, Jacobi-stable set", "jacobi", STABLE),
         (f"Jacobi, Jacobi-stable set, tau_ff {1e3 * FEEDFORWARD_FILTER_16HZ:g} ms", "jacobi", {**STABLE, "PositionController": {
             **STABLE.get("PositionController", {}), "tau_ff": FEEDFORWARD_FILTER_16HZ}})]


def _merge(*dicts):
    out = {}
    for d in dicts:
        for c, v in d.items():
            out.setdefault(c, {}).update(v)
    return out


def _step(ssp, algorithm, params, name, disconnect=()):
    s = scenarios.get(name) if isinstance(name, str) else name
    with Master(ssp, params, algorithm=algorithm, disconnect=disconnect or s.disconnect) as m:
        return m.run(s.stop_time, s.inputs()), s


def figures(ssp, algorithm, params):
    """{figure: value} of one master and parameter set."""
    out = {}
    res, s = _step(ssp, algorithm, _merge(params, IDEAL), "small-step")
    y = res["Plant.antenna_position"] / DEG
    out["small_2"], out["small_5"] = (analysis.settling_time(res.time, y, 0.02, b) for b in (0.02, 0.05))
    res, _ = _step(ssp, algorithm, params, "small-step")
    out["small_count"] = analysis.settling_time(res.time, res["Plant.antenna_position"] / DEG, 0.02, 0.0025,
                                                relative=False)
    res, _ = _step(ssp, algorithm, params, "large-step")
    out["large_2"] = analysis.settling_time(res.time, res["Plant.antenna_position"] / DEG, 10.0, 0.02)
    out["large_rate"] = analysis.peak_abs(res["Plant.antenna_rate"] / DEG)
    rate_step = scenarios.Scenario("rate-step", "", 0.5, scenarios.RATE_INPUT, lambda t: np.full_like(t, 0.01 * DEG),
                                   disconnect=(scenarios.RATE_OPEN,), step=0.01 * DEG)
    res, _ = _step(ssp, algorithm, _merge(params, IDEAL), rate_step)
    w = res["Plant.antenna_rate"]
    out["rate_2"], out["rate_over"] = analysis.settling_time(res.time, w, rate_step.step), analysis.overshoot(
        res.time, w, rate_step.step)
    with Master(ssp, _merge(params, IDEAL), algorithm=algorithm, disconnect=(scenarios.RATE_OPEN,)) as m:
        g = frequency.sine_response(m, "rate", RATE_FREQS, 0.01 * DEG, 0.5, 10, 1.0)
    out["rate_bw"] = analysis.bandwidth_hz(RATE_FREQS, g, reference=1.0)
    with Master(ssp, _merge(params, IDEAL), algorithm=algorithm) as m:
        g = frequency.sine_response(m, "position", POS_FREQS, 1e-6 * DEG, 5.0, 4, 2.0)
    out["pos_bw"] = analysis.bandwidth_hz(POS_FREQS, g, reference=1.0)
    out["pos_peak"] = float(np.max(20 * np.log10(np.abs(g))))
    return out


def _grows(ssp, k_rate, loop):
    """Whether a Jacobi run with ``k_rate`` oscillates more in its fourth second than in its
    second: a 0.01 deg/s rate step with the position loop open (``loop="rate"``), or the
    0.02 deg step (``"position"``), ideal encoder. The second difference of the response is
    compared, so that the PI integrator's slow decay does not hide a growing oscillation."""
    p = _merge(IDEAL, {"RateLoop": {"k_rate": k_rate}})
    if loop == "rate":
        s = scenarios.Scenario("rate-step", "", 4.0, scenarios.RATE_INPUT, lambda t: np.full_like(t, 0.01 * DEG),
                               disconnect=(scenarios.RATE_OPEN,), step=0.01 * DEG)
        signal = "Plant.antenna_rate"
    else:
        s, signal = scenarios.get("small-step"), "Plant.antenna_position"
    with Master(ssp, p, algorithm="jacobi", disconnect=s.disconnect) as m:
        res = m.run(4.0, s.inputs())
    wiggle, t = np.abs(np.diff(res[signal], 2)), res.time[2:]
    return wiggle[(t >= 3.0) & (t <= 4.0)].max() > wiggle[(t >= 1.0) & (t < 2.0)].max()


def measured_limit(ssp, loop, lo=0.5, hi=1.2, tol=5e-4):
    """(stable, unstable) k_rate bracketing the Jacobi stability limit on the FMUs, by bisection."""
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _grows(ssp, mid, loop) else (mid, hi)
    return lo, hi


def linear_figures(algorithm, params):
    k_rate = params.get("RateLoop", {}).get("k_rate")
    if algorithm == "jacobi":
        return (linear.bandwidth(linear.jacobi_rate_loop_ss(k_rate, params)),
                linear.bandwidth(linear.jacobi_position_loop_ss(k_rate, params)))
    return linear.bandwidth(linear.rate_loop_ss(params)), linear.bandwidth(linear.position_loop_ss(params))


def table(ssp):
    cols = [(label, figures(ssp, alg, params), linear_figures(alg, params)) for label, alg, params in CASES]
    rows = [
        ("0.02 deg step, ideal encoder: settling to 2 % / 5 %", lambda f, l: f"{f['small_2']:.3g} s / {f['small_5']:.3g} s"),
        ("0.02 deg step, 0.0025 deg encoder: within one count from", lambda f, l: f"{f['small_count']:.3g} s"),
        ("10 deg step: settling to 2 %, peak rate", lambda f, l: f"{f['large_2']:.3g} s, {f['large_rate']:.4g} deg/s"),
        ("0.01 deg/s rate step: settling to 2 %, overshoot",
         lambda f, l: f"{f['rate_2']:.3g} s, {100 * f['rate_over']:.2g} %"),
        ("rate-loop bandwidth (-3 dB)", lambda f, l: f"{f['rate_bw']:.3g} Hz (linear model {l[0]:.3g} Hz)"),
        ("position-loop bandwidth with feedforward (-3 dB), peak",
         lambda f, l: f"{f['pos_bw']:.3g} Hz (linear model {l[1]:.3g} Hz), {f['pos_peak']:+.2g} dB"),
    ]
    lines = ["| | " + " | ".join(c[0] for c in cols) + " |", "|---|" + "---|" * len(cols)]
    for name, cell in rows:
        lines.append(f"| {name} | " + " | ".join(cell(f, l) for _, f, l in cols) + " |")
    lines += ["", "| loop | measured (FMUs, Jacobi) | linear model |", "|---|---|---|"]
    for label, loop in (("rate loop alone (position loop open)", "rate"), ("whole position loop", "position")):
        lo, hi = measured_limit(ssp, loop)
        lines.append(f"| {label} | {lo:.4f} - {hi:.4f} | {linear.jacobi_stability_limit(IDEAL, loop=loop):.4f} |")
    lines += ["", "Spectral radius at k_rate = 1.2: "
                  f"{linear.jacobi_rate_loop_radius(1.2):.4g}, with the Jacobi-stable set: rate loop "
                  f"{linear.jacobi_rate_loop_radius(STABLE['RateLoop']['k_rate']):.3g}, position loop "
                  f"{linear.jacobi_position_loop_radius(STABLE['RateLoop']['k_rate']):.3g}."]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m antenna_testbed.orchestrator.studies.coupling", description=plain(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmus", default="fmus")
    args = ap.parse_args(argv)
    ssp = Path(args.fmus) / "testbed.ssp"
    if not ssp.is_file():
        print(f"error: {ssp} not found; run 'testbed build' first", file=sys.stderr)
        return 2
    print(table(ssp))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
