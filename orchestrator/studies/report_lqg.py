"""The LQG section of REPORT.md, its plots and its table, from ``Reproduction.lqg`` (orchestrator.studies.lqg_reproduce).

No figure is typed here: every number comes from the measurement or from ``components.cores.parameters``.
"""

import math

import numpy as np

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.parameters import (
    JACOBI_STABLE,
    JACOBI_STABLE_LQG,
    PAPER,
    SAMPLE_TIME,
    set_options,
)
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.components.design import linear
from antenna_testbed.components.design import lqg_design as D
from antenna_testbed.orchestrator.engine import export
from antenna_testbed.orchestrator.studies import scenarios
from antenna_testbed.orchestrator.studies.lqg_study import loops
from antenna_testbed.orchestrator.studies.report_format import fmt

FILES = ["lqg_gusts.png", "lqg_loops.png", "lqg_gusts.csv"]
"""The files of the LQG section (besides its part of REPORT.md)."""

NAMES = {"proportional": "proportional (the paper's)", "lqg": "LQG"}
DESIGN = parameters.defaults("LQGDesign")
JACOBI_WIND = JACOBI_STABLE_LQG["LQGDesign.design_wind_speed"]


def _row(*cells):
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"


def _ratio_rows(lqg):
    rows = lqg["gusts"]["rows"]
    return {key: r["lqg"]["rms"] / r["proportional"]["rms"] for key, r in rows.items()}


# ------------------------------------------------------------------ files
def table(lqg, out):
    """lqg_gusts.csv: one row per wind speed, seed and rate controller."""
    import pandas as pd

    records = []
    for (v, seed), r in lqg["gusts"]["rows"].items():
        for kind in ("proportional", "lqg"):
            x = r[kind]
            records.append({"mean_speed_m_s": v, "seed": seed, "rate_controller": kind, "rms_error_mdeg": x["rms"],
                            "peak_error_mdeg": x["peak"], "mean_error_mdeg": x["mean"],
                            "max_torque_command_nm": x["max_torque"], "wind_torque_rms_nm": x["wind_torque_rms"]})
    frame = pd.DataFrame(records)
    export._atomic_write(out / "lqg_gusts.csv", lambda p: frame.to_csv(p, index=False, float_format="%.8g"))


def plot_gusts(rep, plt):
    lqg = rep.lqg
    g = lqg["gusts"]
    s = g["series"]
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5))
    a = axes[0, 0]
    for kind, color in (("proportional", "C0"), ("lqg", "C3")):
        a.plot(s["time"], s[kind], lw=0.7, color=color, label=f"{NAMES[kind]} rate loop")
    a.axvline(lqg["plan"].skip, color="0.5", ls=":", lw=1, label=f"error window from {lqg['plan'].skip:g} s")
    v, seed = g["case"]
    a.set(xlabel="time, s", ylabel="servo error (command - true position), mdeg",
          title=f"wind-gusts through the FMUs, {v:g} m/s, seed {seed}")
    b = axes[0, 1]
    b.plot(s["time"], s["torque"], lw=0.7, color="C2")
    b.set(xlabel="time, s", ylabel="Wind.disturbance_torque, N m", title="the gust torque on the antenna (Wind FMU)")
    for ax, key, label in ((axes[1, 0], "rms", "RMS"), (axes[1, 1], "peak", "peak")):
        for kind, color, marker in (("proportional", "C0", "o"), ("lqg", "C3", "s")):
            pts = [(v, r[kind][key]) for (v, _), r in g["rows"].items()]
            ax.semilogy(*zip(*pts), marker, color=color, ls="none", label=NAMES[kind])
        seeds = sorted({seed for _, seed in g["rows"]})
        ax.set(xlabel="mean wind speed, m/s", ylabel=f"{label} servo error after {lqg['plan'].skip:g} s, mdeg",
               title=f"{label} servo error, seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}")
    for ax in axes.flat:
        ax.grid(alpha=0.3, which="both")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    return fig


def plot_loops(rep, plt):
    lqg = rep.lqg
    bw = lqg["bandwidths"]
    ls = loops()
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(16, 4.6))
    fine = np.linspace(0.5, 99.9, 500)
    db = lambda g: 20 * np.log10(np.abs(g))
    p = rep.responses.get("rate")
    if p is not None:
        a.semilogx(p.freqs, db(p.gains), "o", color="C0", ms=4, label="proportional, FMUs (Fig. 11's run)")
    a.semilogx(bw["rate"]["freqs"], db(bw["rate"]["gains"]), "s", color="C3", ms=4, label="LQG, FMUs")

    for kind, color, style in (("proportional", "C0", "-"), ("lqg", "C3", "--")):
        a.semilogx(fine, db(linear.freq_response(D.siso(ls[kind]["rate"]), fine)), style, color=color, lw=0.8)
    a.axhline(-3, color="0.6", ls=":", lw=1)
    a.set(xlabel="frequency, Hz", ylabel="magnitude, dB", title="rate loop (lines: linearized loops)")
    fine = np.geomspace(0.1, 99.9, 500)
    for key, name, color in (("ff", "position", "C3"), ("noff", "position_noff", "C1")):
        b.semilogx(bw[key]["freqs"], db(bw[key]["gains"]), "s", color=color, ms=4,
                   label=f"LQG, FMUs, {'with' if key == 'ff' else 'without'} feedforward")
        b.semilogx(fine, db(linear.freq_response(D.siso(ls["lqg"][name]), fine)), "-", color=color, lw=0.8)
    b.axhline(-3, color="0.6", ls=":", lw=1)
    b.set(xlabel="frequency, Hz", ylabel="magnitude, dB", title="position loop with the LQG (lines: linear)")
    j = lqg["jacobi"]["runs"]
    for (label, master), color, style in ((("proportional, Jacobi-stable set", "jacobi"), "C0", "-"),
                                          (("lqg", "jacobi"), "C3", "-"),
                                          (("lqg, Jacobi-stable design", "jacobi"), "C2", "--")):
        run = j[(label, master)]
        stop = f", stopped at {run['stopped']['time']:g} s" if run["stopped"] else ""
        c.plot(run["time"], run["position"], style, color=color, label=f"{label}{stop}")
    c.set(xlabel="time, s", ylabel="antenna position, mdeg", title="20-mdeg step under --master jacobi (ideal encoder)")

    top = 2.0 * 1e3 * scenarios.get("small-step").step / DEG
    c.set_ylim(-0.5 * top, top)
    for ax in (a, b, c):
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    return fig


# ------------------------------------------------------------------ REPORT.md
def section(rep):
    lqg = getattr(rep, "lqg", None)
    if not lqg:
        return []
    return (_intro(rep) + _gust_lines(rep) + _bandwidth_lines(rep) + _margin_lines(rep) + _jacobi_lines(rep))


def _intro(rep):
    lqg = rep.lqg
    d = lqg["design"]
    q = d["weights"]["rate_weight"] / d["weights"]["torque_weight"]
    quick = " (quick mode: one seed and speed, shorter runs, fewer frequencies)" if lqg["plan"].quick else ""
    return [
        "## The LQG rate controller in gusts (issue 12)", "",
        f"Measured{quick} through the FMUs of `fmus/testbed-wind.ssp` (the paper's loop with the Wind FMU,",
        "`components.cores.wiring.WIND`) and `fmus/testbed-lqg.ssp` (LQGRateLoop in place of RateLoop, `LQG_WIND`), at",
        "5 ms with the dependency-ordered master, unless it says otherwise. The LQG design is docs/LQG.md's, computed",
        f"at the build from the parameter table: Q/R = {q:.7g}, so that the LQR gain is the paper's k_rate k_rp =",
        f"{d['reduced_model']['lqr_gain']:.6g} N m s/rad, and a Kalman filter with a wind-torque state designed for a",
        f"{DESIGN['design_wind_speed']:g} m/s wind. `testbed run wind-gusts --system fmus/testbed-lqg.ssp` runs one "
        "of these.", "",
    ]


def _gust_lines(rep):
    lqg = rep.lqg
    g = lqg["gusts"]
    plan = lqg["plan"]
    ratios = _ratio_rows(lqg)
    lines = ["### Servo error in gusts", "", "![LQG in gusts](lqg_gusts.png)", "",
             f"The `wind-gusts` scenario: the position command 0 for {plan.stop:g} s, the "
             f"{parameters.defaults('Plant')['encoder_resolution'] * 180e3 / math.pi:g} mdeg encoder, the same gusts "
             "(Wind.mean_speed, Wind.seed) on both loops; RMS, peak and mean of command - true antenna position after",
             f"{plan.skip:g} s (the wind sets in at t = 0 with its mean torque). Errors in mdeg; `lqg_gusts.csv` holds "
             "the table.", "",
             "| V m/s | seed | P: RMS | P: peak | LQG: RMS | LQG: peak | RMS ratio LQG/P | peak ratio | LQG: mean | "
             "wind torque RMS N m |", "|---|---|---|---|---|---|---|---|---|---|"]
    for (v, seed), r in g["rows"].items():
        p, q = r["proportional"], r["lqg"]
        lines.append(_row(f"{v:g}", seed, f"{p['rms']:.3f}", f"{p['peak']:.3f}", f"{q['rms']:.3f}", f"{q['peak']:.3f}",
                          f"{ratios[(v, seed)]:.3f}", f"{q['peak'] / p['peak']:.3f}", f"{q['mean']:+.3f}",
                          f"{p['wind_torque_rms']:.3f}"))
    worst = max(ratios, key=ratios.get)
    half = all(x <= 0.5 for x in ratios.values())
    lines += ["", ("The LQG loop's RMS servo error is at most half the proportional loop's for every seed and speed "
                   if half else "The LQG loop's RMS servo error is **not** at most half the proportional loop's for "
                   "every seed and speed ") + f"(largest ratio {ratios[worst]:.3f}, {worst[0]:g} m/s, seed {worst[1]}); "
              f"the torque commands reach at most {max(r[k]['max_torque'] for r in g['rows'].values() for k in r):.3g} "
              f"N m, {100 * max(r[k]['max_torque'] for r in g['rows'].values() for k in r) / parameters.defaults('LQGRateLoop')['torque_limit']:.2g} % "
              "of the LQG's torque limit.",
              f"The FMU runs of {g['case'][0]:g} m/s, seed {g['case'][1]} (their first {g['check_seconds']:g} s) "
              "against the plain-Python loops "
              "(`components.cores.loop.ClosedLoop` on WIND and LQG_WIND): largest difference of the antenna position "
              + ", ".join(f"{NAMES[k]} {g['check'][k]:.3g} deg" for k in ("proportional", "lqg")) + ".", ""]
    return lines


def _bandwidth_lines(rep):
    lqg = rep.lqg
    bw, lin = lqg["bandwidths"], lqg["linear"]
    t3 = {row[0]: row for row in rep.table3}
    rows = [("rate_loop_bandwidth", "rate", "rate_bw"), ("position_loop_bandwidth_ff_small", "ff", "ff_bw"),
            ("position_loop_bandwidth_noff", "noff", "noff_bw")]
    lines = ["### Bandwidths beside Table 3", "", "![LQG loops](lqg_loops.png)", "",
             "Sines through `testbed-lqg.ssp` as Table 3's through `testbed.ssp`: the rate loop with the connection "
             "PositionController -> LQGRateLoop cut, the position loop from `position_command`; ideal encoder, no "
             "wind (Wind.mean_speed = 0: the Wind FMU gives 0 N m).", "",
             "| quantity | paper | proportional (Table 3 above) | LQG, co-simulated | LQG, linearized loop | "
             "proportional, linearized |", "|---|---|---|---|---|---|"]
    for key, meas, linkey in rows:
        row = t3.get(key)
        lines.append(_row(row[1] if row else key, f"{PAPER[key]:g} Hz", fmt(row[4], 4, "Hz") if row else "",
                          fmt(bw[meas]["bandwidth"], 4, "Hz"), fmt(lin["lqg"][linkey], 4, "Hz"),
                          fmt(lin["proportional"][linkey], 4, "Hz")))
    lines += ["", "The LQG loop follows commands as the proportional one does (its LQR gain is the paper's, and its "
              "estimator, exact in the linear regime, is not excited by commands): the same bandwidths, while it "
              "rejects the gusts (above).", ""]
    return lines


def _margin_lines(rep):
    lin = rep.lqg["linear"]
    lines = ["### Gain and phase margins", "",
             "The linearized loops (components.design.lqg_design), broken at the plant input (the total torque command); "
             "the gain-reduction margin is how far the position loop's gain may fall (its PI and the plant's "
             "integrator give -180 deg at low frequency). The delay margin is the phase margin over 360 deg times "
             "the crossover frequency.", "",
             "| rate controller | loop | gain margin | gain-reduction margin | phase margin | delay margin |",
             "|---|---|---|---|---|---|"]
    for kind in ("proportional", "lqg"):
        for loop in ("rate", "position"):
            m = lin[kind][f"{loop}_margins"]
            red = ("none" if math.isinf(m["gain_reduction_margin_db"])
                   else f"{m['gain_reduction_margin_db']:.1f} dB at {m['gain_reduction_margin_hz']:.3g} Hz")
            delay = math.radians(m["phase_margin_deg"]) / (2 * math.pi * m["phase_margin_hz"])
            lines.append(_row(NAMES[kind], f"{loop} loop", f"{m['gain_margin_db']:.2f} dB at {m['gain_margin_hz']:.4g} Hz",
                              red, f"{m['phase_margin_deg']:.1f} deg at {m['phase_margin_hz']:.3g} Hz",
                              f"{1e3 * delay:.2f} ms"))
    h = 1e3 * SAMPLE_TIME
    p, q = lin["proportional"], lin["lqg"]

    def tolerates(kind):
        r = lin[kind]["radius"]
        n = max([d for d in (0, 1, 2) if all(r[k] < 1.0 for k in range(d + 1))])
        return n, r

    (np_, rp), (nq, rq) = tolerates("proportional"), tolerates("lqg")
    samples = lambda n: "no sample" if n == 0 else ("one sample" if n == 1 else f"{n} samples")
    less = q["rate_margins"]["phase_margin_deg"] < p["rate_margins"]["phase_margin_deg"]
    lines += ["", f"**What the {h:g} ms sampling does.** The rate loops close at "
              f"{q['rate_margins']['phase_margin_hz']:.3g} Hz (LQG) and {p['rate_margins']['phase_margin_hz']:.3g} Hz "
              f"(proportional), near the {0.5e3 / h:g} Hz Nyquist frequency, where one sample of delay costs "
              f"{360 * q['rate_margins']['phase_margin_hz'] * SAMPLE_TIME:.0f} and "
              f"{360 * p['rate_margins']['phase_margin_hz'] * SAMPLE_TIME:.0f} deg of phase. The LQG's phase margin is "
              f"{q['rate_margins']['phase_margin_deg']:.1f} deg against {p['rate_margins']['phase_margin_deg']:.1f}"
              + (" (its disturbance state takes margin)" if less else "")
              + f": its delay margin is {1e3 * q['delay_margin_s']:.2f} ms, "
              f"the proportional loop's {1e3 * p['delay_margin_s']:.2f} ms. With a pure delay of 0, 1 and 2 samples "
              "between the torque command and the plant the rate loop's spectral radius is "
              + ", ".join(f"{rq[d]:.4f}" for d in (0, 1, 2)) + " (LQG) and "
              + ", ".join(f"{rp[d]:.4f}" for d in (0, 1, 2)) + f" (proportional): the LQG loop tolerates "
              f"{samples(nq)} of delay, the proportional loop {samples(np_)}."
              + (" This is why the estimator is in its current form (the torque of sample k from the measurement "
                 "of sample k, docs/LQG.md): the predictor form would add the sample the LQG loop cannot take."
                 if nq == 0 else ""), ""]
    return lines


def _jacobi_lines(rep):
    j = rep.lqg["jacobi"]
    lin = j["linear"]
    delays = j["delays"]
    runs, gusts, bws = j["runs"], j["gusts"], j["bandwidths"]
    lines = ["### Under a Jacobi master", "",
             f"A Jacobi master (libcosim, Ecos, `--master jacobi`) reads every output with the inputs of the previous "
             f"point: {delays['rate']} samples of delay in the rate loop (LQGRateLoop and Backlash feed through, as "
             f"RateLoop and Backlash do: {delays['proportional_rate']}), {delays['position']} in the position loop "
             "(docs/COUPLING.md). Spectral radii of the linearized loops under that coupling, each feedthrough FMU read "
             "from its held inputs and its advanced state as the FMUs compute it "
             "(`orchestrator.studies.lqg_reproduce.jacobi_rate_loop`, `jacobi_position_loop`; < 1 is stable):", "",
             "| rate controller | rate loop, dependency order | rate loop, Jacobi | position loop, Jacobi | "
             "Jacobi rate-loop bandwidth, linear |", "|---|---|---|---|---|"]
    for label, r in lin.items():
        lines.append(_row(label, f"{r['gs_rate']:.4f}", f"{r['rate']:.4f}", f"{r['position']:.5f}",
                          fmt(r["rate_bw"], 4, "Hz") if math.isfinite(r["rate_bw"]) else "unstable"))
    step = runs[("lqg", "jacobi")]
    lj = j["design"]
    lines += ["", f"`testbed-lqg.ssp` as built does not run under a Jacobi master: with `{set_options({'PositionController.anti_windup': True})}`, "
              "no wind and the ideal encoder, the 20-mdeg step "
              + (f"stops at t = {step['stopped']['time']:g} s ({step['stopped']['reason']})"
                 if step["stopped"] else "**does not stop**")
              + ". No run-time value of the package changes this: the LQG's parameters are "
              + ", ".join(f"`{n}`" for n in parameters.table("LQGRateLoop"))
              + " alone, and its design (gains, filter) is built into the FMU. "
              + ("What the Jacobi delays do not tolerate is the Kalman filter's speed, not the LQR gain (the table: "
                 "the default filter with a quarter of the LQR gain is unstable too, "
                 f"{lin['lqg, a quarter of the LQR gain']['rate']:.4f}). "
                 if lin["lqg, a quarter of the LQR gain"]["rate"] >= 1.0 else "")
              + f"Built with `{set_options(JACOBI_STABLE_LQG).replace('--set ', '--design ')}` "
              f"(`components.cores.parameters.JACOBI_STABLE_LQG`, the design wind at which the Jacobi-coupled rate loop "
              f"decays fastest, in place of {DESIGN['design_wind_speed']:g} m/s; Kalman gain on the disturbance "
              f"{lj['L'][-1]:.3g} N m per rad/s instead of {rep.lqg['design']['L'][-1]:.4g}; the same LQR gain), the "
              "LQG runs there. A copy of the package with it: `python -m antenna_testbed.orchestrator.engine.system "
              f"fmus/testbed-lqg.ssp testbed-lqg-jacobi.ssp {set_options(JACOBI_STABLE_LQG).replace('--set ', '--design ')}`.",
              "",
              f"Through the FMUs (the step: ideal encoder, no wind; the gusts: {j['gust_case'][0]:g} m/s, seed "
              f"{j['gust_case'][1]}, errors in mdeg after {rep.lqg['plan'].skip:g} s of {rep.lqg['plan'].stop:g} s), "
              f"beside the proportional loop with the Jacobi-stable set (`{set_options(JACOBI_STABLE)}`):", "",
              "| rate loop | master | 20-mdeg step: settling (2 %) | gusts: RMS | gusts: peak | rate-loop bandwidth, FMUs |",
              "|---|---|---|---|---|---|"]
    for (label, master), run in runs.items():
        if run["stopped"]:
            settle = f"stopped at {run['stopped']['time']:g} s"
        else:
            settle = fmt(run["metrics"]["settling_2pct"], 3, "s")
        gu = gusts.get((label, master))
        bw = bws.get(label) if master == "jacobi" else None
        lines.append(_row(label, master, settle, f"{gu['rms']:.3f}" if gu else "", f"{gu['peak']:.3f}" if gu else "",
                          fmt(bw["bandwidth"], 4, "Hz") if bw else ""))
    pj, lj_ = gusts.get(("proportional, Jacobi-stable set", "jacobi")), gusts.get(("lqg, Jacobi-stable design", "jacobi"))
    if pj and lj_:
        fraction = JACOBI_STABLE["RateLoop.k_rate"] / parameters.defaults("RateLoop")["k_rate"]
        settled = [label for label in ("proportional, Jacobi-stable set", "lqg, Jacobi-stable design")
                   if not runs[(label, "jacobi")]["stopped"]
                   and math.isfinite(runs[(label, "jacobi")]["metrics"]["settling_2pct"])]
        lines += ["", f"Under Jacobi coupling the LQG with its Jacobi-stable design has {pj['rms'] / lj_['rms']:.2g} "
                  "times less RMS servo error in the gusts than the proportional loop with the Jacobi-stable set, "
                  f"which needs {fraction:g} of the paper's rate gain there; "
                  + ("both settle the 20-mdeg step." if len(settled) == 2 else
                     f"of the two only {', '.join(settled) or 'neither'} settles the 20-mdeg step.")]
    if not bws:
        lines += ["", "(Quick mode: the Jacobi rate-loop bandwidths through the FMUs are measured in the full run "
                  "only.)"]
    return lines + [""]
