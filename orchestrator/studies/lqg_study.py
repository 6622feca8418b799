"""The figures of docs/LQG.md: the LQG rate controller against the proportional one, in the Wind's gusts.

    python -m antenna_testbed.orchestrator.studies.lqg_study [--plots DIR] [--seeds 5] [--seconds 60] [--skip 10]

prints, as Markdown tables: the wind at each speed; the design (reduced model, weights, noise,
gains); both rate controllers' closed-loop poles, bandwidths, gain and phase margins (the loop
broken at the plant input) and disturbance rejection on the linearized full plant
(components.design.lqg_design); the RMS and peak servo error (command - antenna position, command 0,
the paper's PositionController, the 0.0025 deg encoder) under the same gusts for each seed and
wind speed, from the plain-Python loops (components.cores.loop.ClosedLoop on components.cores.wiring.WIND
and LQG_WIND); the trade-offs behind the two chosen design values. With ``--plots DIR`` it
writes the gust spectrum and servo-error time series as PNG files there. Every number of
docs/LQG.md comes from this command (about two minutes; progress on stderr).
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from antenna_testbed.components.cores.loop import ClosedLoop
from antenna_testbed.components.cores.lqg import LQGRateLoop
from antenna_testbed.components.cores.parameters import SAMPLE_TIME, defaults
from antenna_testbed.components.cores.rate_loop import RateLoop
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.components.cores.wind import Wind, davenport
from antenna_testbed.components.cores.wiring import LQG_WIND, WIND
from antenna_testbed.components.design import linear
from antenna_testbed.components.design import lqg_design as D
from antenna_testbed.orchestrator.engine.progress import Progress

SPEEDS = (5.0, 10.0, 20.0)
MDEG = DEG / 1000.0
NO_FF = {"PositionController": {"k_ff": 0.0}}
IDEAL = {"Plant": {"encoder_resolution": 0.0}}


def table(header, rows):
    """A Markdown table: ``header`` a list of column titles, ``rows`` lists of cells (already text)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _hz(x):
    return "> 100 (Nyquist)" if not math.isfinite(x) else f"{x:.4g}"


# ------------------------------------------------------------------ the wind
def wind_rows():
    rows = []
    for v in SPEEDS:
        w = Wind(mean_speed=v)
        p = w.p
        total = (p["turbulence_intensity"] * v) ** 2
        mean = w.torque_gain * (v * v + w.variance())
        sd = w.torque_gain * math.sqrt(4 * v * v * w.variance() + 2 * w.variance() ** 2)
        rows.append([f"{v:g}", f"{math.sqrt(w.variance()):.3f}", f"{w.variance() / total:.4f}",
                     f"{1.7320508 * v / p['length_scale'] * 1e3:.1f}", f"{mean:.3f}", f"{sd:.3f}",
                     f"{D.disturbance_increment_variance({'mean_speed': v}):.3g}"])
    return table(["V m/s", "sigma_v m/s (band)", "band / total variance", "peak of f S_v, mHz",
                  "mean torque N m", "torque sd N m", "var of 5 ms torque change (N m)^2"], rows)


# ------------------------------------------------------------------ the design and the linear loops
def design_text():
    d = D.design()
    red = d["reduced_model"]
    a, b, b_d = D.reduced_model()
    err = D.reduction_error()
    est = np.linalg.eigvals(np.array(d["A"]) @ (np.eye(len(d["C"])) - np.outer(d["L"], d["C"])))
    rate = RateLoop()
    rows = [
        ["design model pole a (drive damping)", f"{a:.8f}"],
        ["b (rad/s per N m of motor torque, per sample)", f"{b:.6f}"],
        ["b_d (rad/s per N m at the antenna, per sample)", f"{b_d:.8f}"],
        ["effective inertia dt / b_d", f"{SAMPLE_TIME / b_d:.4f} kg m^2"],
        ["largest error of the reduced model, torque -> rate", f"{100 * err['torque'][0]:.1f} % at "
                                                                f"{err['torque'][1]:.3g} Hz"],
        ["largest error of the reduced model, disturbance -> rate",
         f"{100 * err['disturbance'][0]:.1f} % at {err['disturbance'][1]:.3g} Hz"],
        ["weights Q / R", f"{d['weights']['rate_weight'] / d['weights']['torque_weight']:.7g}"],
        ["LQR gain K_w (the paper's k_rate k_rp)", f"{red['lqr_gain']:.9g} ({rate.feedback_gain:g})"],
        ["LQR pole a - b K_w", f"{a - b * red['lqr_gain']:.4f}"],
        ["reference gain N", f"{d['N']:.9g} (RateLoop's command gain {rate.command_gain:.9g})"],
        ["disturbance gain b_d / b", f"{d['K'][-1]:.6g} = 1/{1 / d['K'][-1]:.4g}"],
        ["rate measurement noise V", f"{d['noise']['rate_measurement_variance']:.4g} (rad/s)^2 "
                                     f"(sd {math.sqrt(d['noise']['rate_measurement_variance']) / DEG:.3g} deg/s)"],
        ["disturbance process noise W_d", f"{d['noise']['disturbance_increment_variance']:.4g} (N m)^2 per sample"],
        ["Kalman gain on the rate, on the disturbance", f"{d['L'][d['states'].index('antenna_rate')]:.4f}, "
                                                         f"{d['L'][-1]:.2f} N m per rad/s"],
        ["estimator poles, largest |z|", ", ".join(f"{x:.4f}" for x in sorted(np.abs(est))[::-1][:4])],
    ]
    return table(["quantity", "value"], rows)


def loops(params=None, design=None):
    """{kind: {"ctrl", "rate", "position", "position_noff"}} on the linearized full plant."""
    out = {}
    params = params or {}
    for kind in ("proportional", "lqg"):
        if kind == "lqg" and design is not None:
            ctrl = D.controller_ss(design)
        else:
            ctrl = D.controller(kind, params)
        noff = {c: dict(v) for c, v in params.items()}
        noff.setdefault("PositionController", {})["k_ff"] = 0.0
        out[kind] = {"ctrl": ctrl, "rate": D.rate_loop(ctrl, params.get("Plant")),
                     "position": D.position_loop(ctrl, params), "position_noff": D.position_loop(ctrl, noff)}
    return out


def poles_text(ls):
    rows = []
    for kind in ("proportional", "lqg"):
        for name, label in (("rate", "rate loop"), ("position", "position loop")):
            poles = np.linalg.eigvals(ls[kind][name][0])
            poles = poles[np.argsort(-np.abs(poles))]
            shown = []
            for z in poles:
                if z.imag < -1e-12:
                    continue
                shown.append(f"{z.real:.4f}" if abs(z.imag) < 1e-12 else f"{z.real:.4f} ± {z.imag:.4f}j")
            rows.append([kind, label, f"{np.max(np.abs(poles)):.5f}", ", ".join(shown[:6])])
    return table(["rate controller", "loop", "spectral radius", "poles, largest first (|z| > 1e-6)"], rows)


def loop_rows(ls, params=None):
    rows = []
    for kind in ("proportional", "lqg"):
        l = ls[kind]
        rate = D.siso(l["rate"])
        rm = D.margins(l["ctrl"], "rate", params)
        pm = D.margins(l["ctrl"], "position", params)
        nyq = abs(linear.freq_response(rate, [0.5 / SAMPLE_TIME])[0]) / abs(linear.dc_gain(rate))
        rows.append([kind, f"{linear.dc_gain(rate):.10f}", _hz(linear.bandwidth(rate)), f"{20 * math.log10(nyq):.2f}",
                     _hz(linear.bandwidth(D.siso(l["position"]))), f"{linear.bandwidth(D.siso(l['position_noff'])):.4f}",
                     f"{rm['gain_margin_db']:.2f} dB at {rm['gain_margin_hz']:.4g} Hz",
                     f"{rm['phase_margin_deg']:.1f} deg at {rm['phase_margin_hz']:.3g} Hz",
                     f"{pm['gain_margin_db']:.2f} dB at {pm['gain_margin_hz']:.4g} Hz, "
                     f"-{pm['gain_reduction_margin_db']:.1f} dB at {pm['gain_reduction_margin_hz']:.3g} Hz",
                     f"{pm['phase_margin_deg']:.1f} deg at {pm['phase_margin_hz']:.3g} Hz"])
    return table(["rate controller", "rate-loop DC gain", "rate-loop bandwidth Hz", "|G(100 Hz)| dB",
                  "position-loop bandwidth with ff Hz", "without ff Hz", "rate loop: gain margin",
                  "rate loop: phase margin", "position loop: gain margins (up, down)", "position loop: phase margin"],
                 rows)


def rejection_text(ls):
    f = [0.1, 0.3, 1.0, 3.0, 10.0, 20.0, 50.0]
    rows = []
    for kind in ("proportional", "lqg"):
        rate = np.abs(linear.freq_response(D.siso(ls[kind]["rate"], 0, 1), f))
        pos = np.abs(linear.freq_response(D.siso(ls[kind]["position"], 0, 1), f))
        rows.append([kind, "antenna rate, mdeg/s per N m"] + [f"{x / MDEG:.3g}" for x in rate])
        rows.append([kind, "antenna angle (position loop), mdeg per N m"] + [f"{x / MDEG:.3g}" for x in pos])
    return table(["rate controller", "response to a torque on the antenna"] + [f"{x:g} Hz" for x in f], rows)


# ------------------------------------------------------------------ the gust runs
def lqg_loop(params, design=None):
    """ClosedLoop on LQG_WIND; ``design`` replaces the table's LQG design."""
    if design is None:
        return D.closed_loop(params)
    return ClosedLoop(params, wiring=LQG_WIND, cores={"LQGRateLoop": LQGRateLoop(design, **params.get("LQGRateLoop", {}))})


def servo_error(loop, seconds):
    """(time s, servo error rad, torque command N m, disturbance torque N m) of a run at command 0."""
    n = int(round(seconds / SAMPLE_TIME))
    out = loop.run([0.0] * n)
    t = np.arange(n) * SAMPLE_TIME
    return (t, -np.array([o["antenna_position"] for o in out]), np.array([o["torque_command"] for o in out]),
            np.array([o["disturbance_torque"] for o in out]))


def stats(e, skip_n):
    e = e[skip_n:]
    return math.sqrt(float(np.mean(e * e))), float(np.max(np.abs(e))), float(np.mean(e))


def gust_runs(speeds, seeds, seconds, skip, plant=None, progress=None, design=None):
    """{(speed, seed): {"proportional": (rms, peak, mean, max torque), "lqg": (...)}}."""
    out = {}
    total = len(speeds) * len(seeds)
    done = 0
    skip_n = int(round(skip / SAMPLE_TIME))
    for v in speeds:
        for seed in seeds:
            params = {"Wind": {"mean_speed": v, "seed": seed}}
            if plant:
                params["Plant"] = plant
            runs = {}
            for kind in ("proportional", "lqg"):
                loop = ClosedLoop(params, wiring=WIND) if kind == "proportional" else lqg_loop(params, design)
                _, e, u, _ = servo_error(loop, seconds)
                runs[kind] = stats(e, skip_n) + (float(np.max(np.abs(u))),)
            out[(v, seed)] = runs
            done += 1
            if progress:
                progress(done, total)
    return out


def gust_text(results):
    rows = []
    for (v, seed), r in results.items():
        p, q = r["proportional"], r["lqg"]
        rows.append([f"{v:g}", str(seed), f"{p[0] / MDEG:.3f}", f"{p[1] / MDEG:.3f}", f"{q[0] / MDEG:.3f}",
                     f"{q[1] / MDEG:.3f}", f"{q[0] / p[0]:.3f}", f"{q[2] / MDEG:+.3f}", f"{p[3]:.4f}", f"{q[3]:.4f}"])
    summary = []
    for v in sorted({k[0] for k in results}):
        ratios = [r["lqg"][0] / r["proportional"][0] for k, r in results.items() if k[0] == v]
        summary.append([f"{v:g}", f"{np.mean(ratios):.3f}", f"{min(ratios):.3f}", f"{max(ratios):.3f}"])
    return table(["V m/s", "seed", "P: RMS mdeg", "P: peak mdeg", "LQG: RMS mdeg", "LQG: peak mdeg",
                  "RMS ratio LQG/P", "LQG: mean error mdeg", "P: max torque N m", "LQG: max torque N m"], rows) \
        + "\n\n" + table(["V m/s", "mean RMS ratio", "smallest", "largest"], summary)


def authority_text(seconds=5.0):
    """A steady torque beyond the proportional loop's authority (docs/MODEL.md: 12 N m at the antenna):
    a wind without gusts whose torque is that of the disturbance-step scenario, from t = 0."""
    wind = {"turbulence_intensity": 0.0, "torque_coefficient": 2.0, "mean_speed": 24.0}
    rows = []
    n = int(round(seconds / SAMPLE_TIME))
    for kind, wiring in (("proportional", WIND), ("lqg", LQG_WIND)):
        loop = D.closed_loop({"Wind": wind}) if kind == "lqg" else ClosedLoop({"Wind": wind}, wiring=wiring)
        out = loop.run([0.0] * n)
        y = np.array([o["antenna_position"] for o in out]) / DEG
        at = lambda t: f"{y[int(round(t / SAMPLE_TIME)) - 1]:.4f}"
        rows.append([kind, f"{out[0]['disturbance_torque']:.1f}", f"{np.max(np.abs(y)):.4f}", at(1.0), at(2.5),
                     at(seconds), f"{max(abs(o['torque_command']) for o in out):.3f}"])
    return table(["rate controller", "torque on the antenna N m", "largest |position| deg", "at 1 s deg",
                  "at 2.5 s deg", f"at {seconds:g} s deg", "largest torque command N m"], rows)


# ------------------------------------------------------------------ the trade-offs behind the chosen values
def weight_text():
    base = defaults("LQGDesign")["rate_weight"]
    rows = []
    for factor in (0.5, 1.0, 2.0, 5.0, 20.0):
        d = D.design({"LQGDesign": {"rate_weight": base * factor}})
        ls = loops(design=d)["lqg"]
        a, b, _ = D.reduced_model()
        rm = D.margins(ls["ctrl"], "rate")
        rows.append([f"{factor:g}", f"{d['reduced_model']['lqr_gain']:.4f}", f"{a - b * d['reduced_model']['lqr_gain']:.3f}",
                     _hz(linear.bandwidth(D.siso(ls["rate"]))), _hz(linear.bandwidth(D.siso(ls["position"]))),
                     f"{linear.bandwidth(D.siso(ls['position_noff'])):.4f}", f"{rm['gain_margin_db']:.2f}",
                     f"{rm['phase_margin_deg']:.1f}"])
    return table(["Q / calibrated Q", "LQR gain", "LQR pole", "rate-loop bandwidth Hz", "position with ff Hz",
                  "position without ff Hz", "rate GM dB", "rate PM deg"], rows)


def filter_text(seconds, skip, seeds, progress=None):
    rows = []
    speeds = (4.0, 5.0, 6.0, 7.0, 8.0, 10.0)
    baseline = gust_runs((5.0, 10.0), seeds, seconds, skip)           # the proportional runs: the same for all
    done = 0
    for dws in speeds:
        d = D.design({"LQGDesign": {"design_wind_speed": dws}})
        ctrl = D.controller_ss(d)
        rm = D.margins(ctrl, "rate")
        rej = abs(linear.freq_response(D.siso(D.rate_loop(ctrl), 0, 1), [1.0])[0])
        res = gust_runs((5.0, 10.0), seeds, seconds, skip, design=d)
        ratio = {v: [res[(v, s)]["lqg"][0] / baseline[(v, s)]["proportional"][0] for s in seeds] for v in (5.0, 10.0)}
        rows.append([f"{dws:g}", f"{d['L'][-1]:.1f}", f"{rm['gain_margin_db']:.2f}", f"{rm['phase_margin_deg']:.1f}",
                     f"{rej / MDEG:.3g}", f"{max(ratio[5.0]):.3f}", f"{max(ratio[10.0]):.3f}"])
        done += 1
        if progress:
            progress(done, len(speeds))
    return table(["design wind m/s", "Kalman gain on d, N m per rad/s", "rate GM dB", "rate PM deg",
                  "rate per torque at 1 Hz, mdeg/s per N m", f"largest RMS ratio at 5 m/s (seeds {seeds[0]}-{seeds[-1]})",
                  "at 10 m/s"], rows)


# ------------------------------------------------------------------ plots
def plots(folder, seconds, skip):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.signal import welch

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    # the gust spectrum: the periodogram of 2^17 samples (655 s) against Davenport, in bands of four of the
    # generator's bins (0.1 decade: a sum of sinusoids has its power in lines, one per bin)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for v, colour in zip(SPEEDS, ("tab:blue", "tab:orange", "tab:green")):
        w = Wind(mean_speed=v)
        g = np.empty(2 ** 17)
        for k in range(g.size):
            g[k] = w.gust()
            w.advance()
        f, s = welch(g, fs=1.0 / SAMPLE_TIME, nperseg=g.size)       # one Hann window: resolves each line
        p = w.p
        n = p["components"]
        edges = p["f_min"] * (p["f_max"] / p["f_min"]) ** (np.arange(0, n + 1, 4) / n)
        keep = edges[:-1] >= 0.02
        lo, hi = edges[:-1][keep], edges[1:][keep]
        level = [s[(f >= a) & (f < b)].sum() * (f[1] - f[0]) / (b - a) for a, b in zip(lo, hi)]
        ax.loglog(np.sqrt(lo * hi), level, "o", ms=3, color=colour,
                  label=f"generated, {v:g} m/s (655 s, Hann window, mean over 0.1-decade bands)")
        ff = np.geomspace(p["f_min"], p["f_max"], 400)
        ax.loglog(ff, [davenport(x, v, p["turbulence_intensity"], p["length_scale"]) for x in ff], "-",
                  color=colour, lw=1, label=f"Davenport, {v:g} m/s")
    ax.set_xlabel("frequency, Hz")
    ax.set_ylabel("gust PSD, (m/s)^2/Hz")
    ax.set_xlim(0.01, 50)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Wind gusts: generated spectrum against Davenport's")
    path = folder / "gust_spectrum.png"
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    written.append(path)
    # the servo error in gusts, both controllers, the same gusts
    for v in (10.0, 20.0):
        params = {"Wind": {"mean_speed": v, "seed": 1}}
        t, e_p, _, torque = servo_error(ClosedLoop(params, wiring=WIND), seconds)
        _, e_l, u_l, _ = servo_error(lqg_loop(params), seconds)
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        a1.plot(t, e_p / MDEG, lw=0.7, label="proportional rate loop (the paper's)")
        a1.plot(t, e_l / MDEG, lw=0.7, label="LQG rate loop")
        a1.axvline(skip, color="grey", lw=0.5, ls=":")
        a1.set_ylabel("servo error, mdeg")
        a1.legend(fontsize=8, loc="upper right")
        a1.grid(True, alpha=0.3)
        a1.set_title(f"Servo error in gusts, {v:g} m/s, seed 1 (RMS taken after {skip:g} s)")
        a2.plot(t, torque, lw=0.7, color="tab:green")
        a2.set_ylabel("wind torque, N m")
        a2.set_xlabel("time, s")
        a2.grid(True, alpha=0.3)
        path = folder / f"servo_error_{v:g}ms.png"
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m antenna_testbed.orchestrator.studies.lqg_study", description=__doc__.split("\n\n")[0])
    ap.add_argument("--plots", metavar="DIR", help="write the PNG plots into this folder")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 1..N of the gust runs (default 5)")
    ap.add_argument("--seconds", type=float, default=60.0, help="length of each gust run, s (default 60)")
    ap.add_argument("--skip", type=float, default=10.0, help="start of the RMS window, s (default 10)")
    args = ap.parse_args(argv)
    if args.seeds < 1 or not (args.seconds > args.skip >= 0.0):
        ap.error("--seeds must be 1 or more and --seconds longer than --skip (>= 0)")
    seeds = tuple(range(1, args.seeds + 1))
    say = lambda text="": print(text, flush=True)
    say("## The wind at the three speeds\n")
    say(wind_rows())
    say("\n## The design\n")
    say(design_text())
    ls = loops()
    say("\n## Closed-loop poles (linearized full plant, ideal encoder)\n")
    say(poles_text(ls))
    say("\n## Bandwidths and margins (margins with the loop broken at the plant input)\n")
    say(loop_rows(ls))
    say("\n## Disturbance rejection\n")
    say(rejection_text(ls))
    say(f"\n## Servo error in gusts ({args.seconds:g} s runs, RMS and peak after {args.skip:g} s, command 0, "
        f"0.0025 deg encoder)\n")
    say(gust_text(gust_runs(SPEEDS, seeds, args.seconds, args.skip, progress=Progress("gust runs", "runs"))))
    say("\n## The same with the ideal encoder\n")
    say(gust_text(gust_runs((5.0, 10.0), seeds[:3], args.seconds, args.skip, plant=IDEAL["Plant"],
                            progress=Progress("gust runs, ideal encoder", "runs"))))
    say("\n## A steady torque beyond the proportional loop's authority\n")
    say(authority_text())
    say("\n## The LQR weight: other ratios Q/R\n")
    say(weight_text())
    say("\n## The Kalman filter's speed: other design wind speeds\n")
    say(filter_text(args.seconds, args.skip, seeds[:3], progress=Progress("filter designs", "designs")))
    if args.plots:
        for path in plots(args.plots, args.seconds, args.skip):
            say(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
