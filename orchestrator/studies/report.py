"""The files of ``testbed reproduce``, written from a ``Reproduction``: tables, runs, plots, REPORT.md.

Every number in REPORT.md is read from the Reproduction or from the parameter table
(``components.cores.parameters``); the prose holds none of its own.
"""


import numpy as np

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.parameters import FEEDFORWARD_FILTER_16HZ, PAPER
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.components.design import linear
from antenna_testbed.orchestrator.engine import export
from antenna_testbed.orchestrator.studies import analysis, report_lqg, report_text, scenarios
from antenna_testbed.orchestrator.studies.reproduce import FILTERED_FF, FRICTION, GAP_SINE, NO_FF

LIMITS = parameters.defaults("PositionController")
V_MAX, A_MAX = LIMITS["v_max"] / DEG, LIMITS["a_max"] / DEG      # deg/s, deg/s^2
ENCODER = f'{parameters.defaults("Plant")["encoder_resolution"] / DEG:g} deg encoder'

def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _db(g):
    return 20 * np.log10(np.abs(g))


def _phase(g):
    return np.degrees(np.unwrap(np.angle(g)))


# ------------------------------------------------------------------ tables
def tables(rep, out):
    import pandas as pd

    frames = {
        "table3.csv": pd.DataFrame(rep.table3, columns=["key", "quantity", "unit", "paper", "model", "basis",
                                                        "method"]),
        "amplitude_dependence.csv": pd.DataFrame(rep.amplitude, columns=["loop", "encoder", "amplitude",
                                                                        "amplitude_unit", "bandwidth_hz",
                                                                        "gain_at_16_or_70_hz"]),
        "sensitivity.csv": pd.DataFrame(rep.sensitivity, columns=["parameter", "value", "why", "rate_bw_hz",
                                                                  "rate_dc_gain", "pos_bw_ff_hz", "pos_bw_noff_hz",
                                                                  "settling_2pct_s", "sse_5_mdeg", "sse_100_mdeg"]),
        "windup.csv": pd.DataFrame(rep.windup, columns=["cpp_enabled", "anti_windup", "overshoot_mdeg",
                                                        "last_8s_range_deg", "final_error_mdeg", "limit_cycle"]),
        "friction.csv": pd.DataFrame(rep.friction, columns=["friction_coulomb_nm", "scenario", "peak_error_mdeg",
                                                            "steady_true_mdeg", "steady_encoder_mdeg",
                                                            "overshoot_mdeg"]),
        "fig10_backlash.csv": pd.DataFrame({"load_pct": rep.backlash["curve"]["load"],
                                            "motor_1_pct": rep.backlash["curve"]["motor_1"],
                                            "motor_2_pct": rep.backlash["curve"]["motor_2"],
                                            "countertorque_pct": rep.backlash["curve"]["countertorque"]}),
    }
    r = rep.responses
    frames["fig11_rate_loop.csv"] = pd.DataFrame({
        "frequency_hz": r["rate"].freqs, "gain_db": _db(r["rate"].gains), "phase_deg": _phase(r["rate"].gains),
        "linear_gain_db": _db(r["rate"].linear), "linear_phase_deg": _phase(r["rate"].linear)})
    cols = {"frequency_hz": r["ff"].freqs}
    for key in ("ff", "noff", "ff_filtered", "ff_16"):
        cols[f"{key}_gain_db"], cols[f"{key}_phase_deg"] = _db(r[key].gains), _phase(r[key].gains)
        if r[key].linear is not None:
            cols[f"linear_{key}_gain_db"] = _db(r[key].linear)
    frames["fig12_position_loop.csv"] = pd.DataFrame(cols)
    for name, frame in frames.items():
        export._atomic_write(out / name, lambda p, f=frame: f.to_csv(p, index=False, float_format="%.8g"))


def runs(rep, out):
    for label, (res, name) in rep.runs.items():
        if label.startswith("gap-") or label.endswith("-friction"):
            continue
        s = scenarios.get(name)
        cols = s.columns()
        inputs = {cols[k][0]: (v, *cols[k][1:]) for k, v in res.inputs.items()}
        export.write_result(res, out, label, force=True, extra={"scenario": name, "label": label}, inputs=inputs)


def write(rep, out):
    """Every file of ``testbed reproduce`` into ``out`` (the folder's lock is the caller's)."""
    tables(rep, out)
    if rep.lqg:
        report_lqg.table(rep.lqg, out)
    runs(rep, out)
    plots(rep, out)
    markdown(rep, out)


# ------------------------------------------------------------------ plots
def plots(rep, out):
    plt = _plt()
    extra = [("lqg_gusts", report_lqg.plot_gusts), ("lqg_loops", report_lqg.plot_loops)] if rep.lqg else []
    for name, draw in PLOTS + extra:
        fig = draw(rep, plt)
        fig.tight_layout()
        fig.savefig(out / f"{name}.png", dpi=110)
        plt.close(fig)


def fig10(rep, plt):
    p = parameters.defaults("Backlash")
    c = rep.backlash["curve"]
    keep = slice(len(c["load"]) // 12, None)          # after the load filter's start (1 s time constant)
    fig, (a, b, d) = plt.subplots(1, 3, figsize=(15, 4.3))
    a.plot(c["load"][keep], c["motor_1"][keep], color="C0", label="motor 1")
    a.plot(c["load"][keep], c["motor_2"][keep], color="C1", label="motor 2")
    a.plot(c["load"][keep], c["load"][keep], "k:", lw=1, label="each drive's share, no countertorque")
    for x in (p["theta_1"], p["theta_2"], -p["theta_1"], -p["theta_2"]):
        a.axvline(x, color="0.7", lw=0.8)
    a.set_xlabel("antenna load, % of T_max per drive")
    a.set_ylabel("motor torque command, % of T_max")
    a.set_title("Fig. 10: Backlash FMU alone, mode 2, slow ramp")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    for label, color, name in (("gap-countertorque", "C0", f"countertorque {p['countertorque_ratio']:g} T_max"),
                               ("gap-none", "C3", "no countertorque")):
        res, _ = rep.runs[label]
        gap = (res["Plant.motor_position_1"] - res["Plant.antenna_position"]) / DEG * 1e3
        b.plot(res.time, gap, color=color, label=name)
    b.set_xlabel("time, s")
    b.set_ylabel("pinion 1 angle - antenna angle, mdeg")

    b.set_title(f"gap at reversals ({GAP_SINE[0]:g} Hz, {GAP_SINE[1]:g} deg sine)")
    b.legend(fontsize=8)
    b.grid(alpha=0.3)
    for label, style in (("disturbance-step", "-"), ("disturbance-step-mode-2", "--")):
        res, _ = rep.runs[label]
        for k, color in ((1, "C0"), (2, "C1")):
            d.plot(res.time, res[f"Plant.mesh_torque_{k}"], style, color=color,
                   label=f"mesh {k}, mode {1 if style == '-' else 2}")
    d.set_xlabel("time, s")
    d.set_ylabel("mesh torque on the antenna, N m")
    d.set_title("disturbance-step: mode 1 and mode 2")
    d.legend(fontsize=8)
    d.grid(alpha=0.3)
    return fig


def _bode(ax_mag, ax_ph, resp, marker, color, label):
    ax_mag.semilogx(resp.freqs, _db(resp.gains), marker, color=color, ms=4, label=label)
    ax_ph.semilogx(resp.freqs, _phase(resp.gains), marker, color=color, ms=4)


def fig11(rep, plt):
    r = rep.responses["rate"]
    fine = np.linspace(0.5, 99.9, 800)
    lin = linear.freq_response(linear.rate_loop_ss(), fine)
    fig, (a, b) = plt.subplots(2, 1, figsize=(7.5, 7), sharex=True)
    a.semilogx(fine, _db(lin), "-", color="C0", lw=1, label="linearized sampled loop", zorder=1)
    _bode(a, b, r, "o", "C1", f"co-simulated FMUs ({r.amplitude} sine)")
    b.semilogx(fine, _phase(lin), "-", color="C0", lw=1, zorder=1)
    a.axhline(-3, color="0.6", ls=":", lw=1)
    a.plot([PAPER["rate_loop_bandwidth"]], [-3], "x", color="C3", ms=12, mew=2, zorder=5,
           label=f"paper: -3 dB at {PAPER['rate_loop_bandwidth']:g} Hz")
    a.plot([r.bandwidth], [-3], "+", color="k", ms=12, mew=1.5, zorder=6, label=f"measured: {r.bandwidth:.3g} Hz")
    a.set_ylabel("magnitude, dB")
    a.set_title("Fig. 11: rate loop, RateLoop.rate_command to Plant.antenna_rate")
    a.legend(fontsize=8, loc="lower left")
    a.grid(True, which="both", alpha=0.3)
    b.set_xlabel("frequency, Hz (Nyquist 100 Hz)")
    b.set_ylabel("phase, deg")
    b.grid(True, which="both", alpha=0.3)
    return fig


def fig12(rep, plt):
    r = rep.responses
    fine = np.geomspace(0.1, 99.9, 600)
    models = {"ff": {}, "noff": NO_FF, "ff_filtered": FILTERED_FF}
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 7.5), sharex=True)
    for key, marker, color, label in (("ff", "o", "C1", "with feedforward, small signal"),
                                      ("ff_16", "^", "C2", f"with feedforward, {r['ff_16'].amplitude} sine"),
                                      ("ff_filtered", "v", "C5", f"with feedforward through a low-pass of {1e3 * FEEDFORWARD_FILTER_16HZ:g} ms"),
                                      ("noff", "s", "C4", "without feedforward")):
        _bode(a, b, r[key], marker, color, label)
        if key in models:
            lin = linear.freq_response(linear.position_loop_ss(models[key]), fine)
            a.semilogx(fine, _db(lin), "-", color=color, lw=0.8)
            b.semilogx(fine, _phase(lin), "-", color=color, lw=0.8)
        a.plot([r[key].bandwidth], [-3], "+", color=color, ms=14, mew=2)
    paper = [PAPER["position_loop_bandwidth_ff"], PAPER["position_loop_bandwidth_noff"]]
    a.plot(paper, [-3, -3], "x", color="C3", ms=12, mew=2, zorder=5, ls="none",     # named in the legend, so
           label=f"paper: -3 dB at {paper[0]:g} Hz with, {paper[1]:g} Hz without feedforward")  # no text on a marker
    a.axhline(-3, color="0.6", ls=":", lw=1)
    low = min(float(np.min(_db(r[k].gains))) for k in r if k != "rate")
    a.set_ylim(min(-45.0, low - 3.0), 6)
    a.set_ylabel("magnitude, dB")
    a.set_title("Fig. 12: position loop, position_command to Plant.antenna_position (lines: linear model;\n"
                "+: measured -3 dB points; x: the paper's)")
    a.legend(fontsize=8, loc="lower left")
    a.grid(True, which="both", alpha=0.3)
    b.set_xlabel("frequency, Hz (Nyquist 100 Hz)")
    b.set_ylabel("phase, deg")
    b.grid(True, which="both", alpha=0.3)
    return fig


ACCELERATION_WINDOW = 0.1
"""s: Fig. 13's acceleration panel shows the antenna rate's differences over this window (20 samples)."""


def smoothed_acceleration(t, rate, window=ACCELERATION_WINDOW):
    """(times, accelerations): the differences of ``rate`` over ``window`` s, (rate(t) - rate(t - window)) /
    window, at the middle of each window; the mean of the 5 ms differences in it, so never beyond their peak."""
    t, rate = np.asarray(t, float), np.asarray(rate, float)
    k = max(1, int(round(window / (t[1] - t[0])))) if len(t) > 1 else 1
    if len(t) <= k:
        return t[:0], rate[:0]
    return 0.5 * (t[k:] + t[:-k]), (rate[k:] - rate[:-k]) / (t[k:] - t[:-k])


def fig13(rep, plt):
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    res, _ = rep.runs["small-step"]
    ideal, _ = rep.runs["small-step-ideal"]
    a = axes[0, 0]
    a.plot(res.time, res.inputs["position_command"] / DEG * 1e3, "k--", lw=1, label="command")
    a.plot(res.time, res["PositionController.preprocessed_command"] / DEG * 1e3, color="C2", lw=1, label="CPP output")
    a.step(res.time, res["Plant.encoder_position"] / DEG * 1e3, where="post", color="C1",
           label=f"encoder ({ENCODER[:-8]} counts)")
    a.plot(res.time, res["Plant.antenna_position"] / DEG * 1e3, color="C0", label="true position")
    a.plot(ideal.time, ideal["Plant.antenna_position"] / DEG * 1e3, color="C4", lw=1, label="true, ideal encoder")
    a.set(xlabel="time, s", ylabel="position, mdeg", title="Fig. 13(a): 20-mdeg step")
    res, _ = rep.runs["large-step"]
    ideal, _ = rep.runs["large-step-ideal"]
    b = axes[0, 1]
    b.plot(res.time, res.inputs["position_command"] / DEG, "k--", lw=1, label="command")
    b.plot(res.time, res["PositionController.preprocessed_command"] / DEG, color="C2", lw=1, label="CPP output")
    b.plot(res.time, res["Plant.antenna_position"] / DEG, color="C0", label=f"antenna, {ENCODER}")
    b.plot(ideal.time, ideal["Plant.antenna_position"] / DEG, color="C4", lw=1, ls=":", label="antenna, ideal encoder")
    b.set(xlabel="time, s", ylabel="position, deg", title="Fig. 13(b): 10-deg step")
    c = axes[1, 0]
    for r_, color, lab in ((res, "C0", ENCODER), (ideal, "C4", "ideal encoder")):
        c.plot(r_.time, r_["Plant.antenna_rate"] / DEG, color=color, lw=1, label=lab)
    c.axhline(V_MAX, color="C3", ls="--", lw=1, label="rate limit")
    c.set(xlabel="time, s", ylabel="antenna rate, deg/s", title="10-deg step: rate")
    d = axes[1, 1]
    # the 5 ms differences of the encoder run chatter at every count the encoder steps; the rate's
    # differences over ACCELERATION_WINDOW (the mean of those 5 ms differences, so bounded as they are)
    # show the limiter's plateaus; the ideal run's 5 ms differences stay, faint, for the CPP's pulse
    raw = analysis.derivative(ideal.time, ideal["Plant.antenna_rate"] / DEG, initial=0.0)
    d.plot(ideal.time, raw, color="C4", lw=0.6, alpha=0.45, label="ideal encoder, 5 ms differences")
    peaks = []
    for r_, color, lab in ((res, "C0", ENCODER), (ideal, "C4", "ideal encoder")):
        t, acc = smoothed_acceleration(r_.time, r_["Plant.antenna_rate"] / DEG)
        d.plot(t, acc, color=color, lw=1.2, label=lab)
        peaks.append(analysis.peak_abs(analysis.derivative(r_.time, r_["Plant.antenna_rate"] / DEG, initial=0.0)))
    for v in (A_MAX, -A_MAX):
        d.axhline(v, color="C3", ls="--", lw=1, label="acceleration limit" if v > 0 else None)
    d.axvline(rep.cpp_switch["time"], color="0.5", ls=":", lw=1, label="CPP gain switch (|e| < e_o)")
    window = f"{1e3 * ACCELERATION_WINDOW:g} ms"
    d.set(xlabel="time, s", ylabel=f"antenna acceleration, deg/s$^2$\n(rate differences over {window}, centred)",
          title=f"10-deg step: acceleration, limits ±{A_MAX:g} deg/s$^2$\n(peak of the 5 ms differences: "
                f"{peaks[0]:.3g} with the encoder, {peaks[1]:.3g} ideal)")
    for ax in axes.flat:
        ax.legend(fontsize=7, loc="lower right" if ax is d else "best")   # d: clear of the CPP's pulse
        ax.grid(alpha=0.3)
    return fig


def fig14(rep, plt):
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for a, rate in zip(axes, (5, 100)):
        res, _ = rep.runs[f"rate-offset-{rate}"]
        ideal, _ = rep.runs[f"rate-offset-{rate}-ideal"]
        u = res.inputs["position_command"]
        a.plot(res.time, (u - res["Plant.encoder_position"]) / DEG * 1e3, color="C1", lw=1, label="command - encoder")
        a.plot(res.time, (u - res["Plant.antenna_position"]) / DEG * 1e3, color="C0", lw=1,
               label="command - true position")
        a.plot(ideal.time, (ideal.inputs["position_command"] - ideal["Plant.antenna_position"]) / DEG * 1e3,
               color="C2", label="command - true, ideal encoder")
        a.set(xlabel="time, s", ylabel="servo error, mdeg",
              title=f"Fig. 14({'a' if rate == 5 else 'b'}): {rate}-mdeg/s rate offset")
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    return fig


def no_cpp(rep, plt):
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    for label, color, name in (("large-step", "C0", "with the CPP"), ("large-step-no-cpp", "C3", "without the CPP")):
        res, _ = rep.runs[label]
        a.plot(res.time, res["Plant.antenna_position"] / DEG, color=color, label=name)
    a.set(xlabel="time, s", ylabel="antenna position, deg", title="10-deg step with and without the CPP")
    for label, color, name in (("small-step", "C0", "with the CPP"), ("small-step-no-cpp", "C3", "without the CPP")):
        res, _ = rep.runs[label]
        b.plot(res.time, res["Plant.antenna_position"] / DEG * 1e3, color=color, label=name)
    b.set(xlabel="time, s", ylabel="antenna position, mdeg", title="20-mdeg step with and without the CPP")
    for ax in (a, b):
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    return fig


def friction(rep, plt):
    fig, a = plt.subplots(1, 1, figsize=(7, 4))
    for label, color, name in (("rate-offset-5", "C0", "no friction"),
                               ("rate-offset-5-friction", "C3", f"dry friction {FRICTION:g} N m")):
        res, _ = rep.runs[label]
        a.plot(res.time, (res.inputs["position_command"] - res["Plant.antenna_position"]) / DEG * 1e3, color=color,
               label=name)
    a.set(xlabel="time, s", ylabel="command - true position, mdeg", title="5-mdeg/s rate offset, with dry friction")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    return fig


def amplitude(rep, plt):
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    rows = rep.amplitude
    for enc, marker in (("ideal encoder", "o-"), ("encoder", "s--")):
        pts = [(r[2], r[4]) for r in rows if r[0].startswith("position") and r[1] == enc]
        if pts:
            a.semilogx(*zip(*pts), marker, label=enc)
    a.axhline(PAPER["position_loop_bandwidth_ff"], color="C3", ls="--", lw=1,
              label=f"paper: {PAPER['position_loop_bandwidth_ff']:g} Hz")
    a.set(xlabel="sine amplitude, deg", ylabel="bandwidth, Hz", title="position loop with feedforward")
    pts = [(r[2], r[4]) for r in rows if r[0] == "rate loop"]
    b.semilogx(*zip(*pts), "o-", label="co-simulated")
    b.axhline(PAPER["rate_loop_bandwidth"], color="C3", ls="--", lw=1,
              label=f"paper: {PAPER['rate_loop_bandwidth']:g} Hz")
    b.set(xlabel="sine amplitude, deg/s", ylabel="bandwidth, Hz", title="rate loop")
    for ax in (a, b):
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, which="both")
    return fig


PLOTS = [("fig10_backlash", fig10), ("fig11_rate_loop", fig11),
         ("fig12_position_loop", fig12), ("fig13_steps", fig13),
         ("fig14_rate_offsets", fig14), ("no_cpp", no_cpp),
         ("friction", friction),
         ("amplitude_dependence", amplitude)]
"""(file name without .png, the function that draws it)."""


# ------------------------------------------------------------------ REPORT.md
def markdown(rep, out):
    export._atomic_write(out / "REPORT.md", lambda p: p.write_text(report_text.render(rep)))
