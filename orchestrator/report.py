"""Plots (PNG) and REPORT.md of ``testbed reproduce``: the paper and this project side by side."""

import math

import numpy as np

from components import parameters
from components.parameters import PAPER
from components.units import DEG

PAPER_CAPTIONS = {
    11: "The rate-loop transfer function: (a) magnitude and (b) phase. The rate-loop bandwidth is 70 Hz.",
    12: "Transfer functions of the test bed with and without the feedforward loop: (a) magnitude and "
        "(b) phase. The bandwidths of the test bed without and with the feedforward loop are 1.6 Hz and "
        "16 Hz, respectively.",
    13: "Test-bed responses to (a) 20-mdeg step and (b) 10-deg step (test data and simulation results overlap).",
    14: "Test-bed servo error for (a) 5-mdeg/s rate offset and (b) 100-mdeg/s rate offset.",
}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _db(g):
    return 20 * np.log10(np.abs(g))


def _phase(g):
    return np.degrees(np.unwrap(np.angle(g)))


def plots(out, results, rate, position, bw, amp):
    plt = _plt()
    from components import linear

    # Fig. 11
    f, g, lin = rate
    fine = np.linspace(0.5, 99.9, 800)
    lin_fine = linear.freq_response(linear.rate_loop_ss(), fine)
    fig, (a, b) = plt.subplots(2, 1, figsize=(7.5, 7), sharex=True)
    a.semilogx(fine, _db(lin_fine), "-", color="C0", label="linearized sampled loop")
    a.semilogx(f, _db(g), "o", color="C1", ms=4, label="co-simulated FMUs (0.01 deg/s sine)")
    a.axhline(-3, color="0.6", ls=":", lw=1)
    a.axvline(PAPER["rate_loop_bandwidth"], color="C3", ls="--", lw=1,
              label=f"paper: {PAPER['rate_loop_bandwidth']:g} Hz")
    a.axvline(bw["rate"][0], color="C1", ls=":", lw=1, label=f"measured: {bw['rate'][0]:.1f} Hz")
    a.set_ylabel("magnitude, dB")
    a.set_title("Fig. 11: rate loop, RateLoop.rate_command to Plant.antenna_rate")
    a.legend(fontsize=8, loc="lower left")
    a.grid(True, which="both", alpha=0.3)
    b.semilogx(fine, _phase(lin_fine), "-", color="C0")
    b.semilogx(f, _phase(g), "o", color="C1", ms=4)
    b.set_xlabel("frequency, Hz (Nyquist 100 Hz)")
    b.set_ylabel("phase, deg")
    b.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig11_rate_loop.png", dpi=110)
    plt.close(fig)

    # Fig. 12
    f, ff, noff, lin_ff, lin_noff = position
    fine = np.geomspace(0.1, 99.9, 800)
    lff = linear.freq_response(linear.position_loop_ss(), fine)
    lno = linear.freq_response(linear.position_loop_ss({"PositionController": {"k_ff": 0.0}}), fine)
    fig, (a, b) = plt.subplots(2, 1, figsize=(7.5, 7), sharex=True)
    a.semilogx(fine, _db(lff), "-", color="C0", label="linear, with feedforward")
    a.semilogx(fine, _db(lno), "-", color="C2", label="linear, without feedforward")
    a.semilogx(f, _db(ff), "o", color="C1", ms=4, label="co-simulated, with feedforward")
    a.semilogx(f, _db(noff), "s", color="C4", ms=4, label="co-simulated, without feedforward")
    a.axhline(-3, color="0.6", ls=":", lw=1)
    for key in ("position_loop_bandwidth_ff", "position_loop_bandwidth_noff"):
        x = PAPER[key]
        a.axvline(x, color="C3", ls="--", lw=1)
        a.text(x * 1.05, 1.5, f"paper: {x:g} Hz", color="C3", fontsize=8)
    a.set_ylim(-45, 5)
    a.set_ylabel("magnitude, dB")
    a.set_title("Fig. 12: position loop, position_command to Plant.antenna_position (1e-6 deg sine)")
    a.legend(fontsize=8, loc="lower left")
    a.grid(True, which="both", alpha=0.3)
    b.semilogx(fine, _phase(lff), "-", color="C0")
    b.semilogx(fine, _phase(lno), "-", color="C2")
    b.semilogx(f, _phase(ff), "o", color="C1", ms=4)
    b.semilogx(f, _phase(noff), "s", color="C4", ms=4)
    b.set_xlabel("frequency, Hz (Nyquist 100 Hz)")
    b.set_ylabel("phase, deg")
    b.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig12_position_loop.png", dpi=110)
    plt.close(fig)

    # Fig. 13
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    res, u = results["small-step"]
    ideal, _ = results["small-step-ideal"]
    a = axes[0, 0]
    a.plot(res.time, u / DEG * 1e3, "k--", lw=1, label="command")
    a.step(res.time, res["Plant.encoder_position"] / DEG * 1e3, where="post", color="C1",
           label="encoder (0.0025 deg counts)")
    a.plot(res.time, res["Plant.antenna_position"] / DEG * 1e3, color="C0", label="true position")
    a.plot(ideal.time, ideal["Plant.antenna_position"] / DEG * 1e3, color="C2", lw=1, label="true, ideal encoder")
    a.set_xlim(0, 3)
    a.set_xlabel("time, s")
    a.set_ylabel("position, mdeg")
    a.set_title("Fig. 13(a): 20-mdeg step")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    res, u = results["large-step"]
    a = axes[0, 1]
    a.plot(res.time, u / DEG, "k--", lw=1, label="command")
    a.plot(res.time, res["PositionController.preprocessed_command"] / DEG, color="C2", lw=1, label="CPP output")
    a.plot(res.time, res["Plant.antenna_position"] / DEG, color="C0", label="antenna")
    a.set_xlabel("time, s")
    a.set_ylabel("position, deg")
    a.set_title("Fig. 13(b): 10-deg step")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    ideal, _ = results["large-step-ideal"]
    a = axes[1, 1]
    for r_, style, lab in ((res, dict(color="C1", lw=0.5, alpha=0.6), "0.0025 deg encoder"),
                           (ideal, dict(color="C2", lw=1.2), "ideal encoder")):
        rate = r_["Plant.antenna_rate"] / DEG
        acc = np.concatenate([[0.0], np.diff(rate) / np.diff(r_.time)])
        a.plot(r_.time, acc, label=f"acceleration (5 ms difference), {lab}, deg/s$^2$", **style)
    a.plot(res.time, res["Plant.antenna_rate"] / DEG, color="C0", label="rate, deg/s")
    for v in (1.4, -1.4):
        a.axhline(v, color="C3", ls="--", lw=1)
    a.set_xlabel("time, s")
    a.set_title("10-deg step: rate and acceleration, limits 1.4")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    a = axes[1, 0]
    a.plot(res.time, (u - res["Plant.antenna_position"]) / DEG, color="C0")
    a.set_xlabel("time, s")
    a.set_ylabel("servo error (command - antenna), deg")
    a.set_title("10-deg step: servo error")
    a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig13_steps.png", dpi=110)
    plt.close(fig)

    # Fig. 14
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for a, rate_mdeg in zip(axes, (5, 100)):
        res, u = results[f"rate-offset-{rate_mdeg}"]
        ideal, ui = results[f"rate-offset-{rate_mdeg}-ideal"]
        a.plot(res.time, (u - res["Plant.encoder_position"]) / DEG * 1e3, color="C1", lw=1,
               label="command - encoder")
        a.plot(res.time, (u - res["Plant.antenna_position"]) / DEG * 1e3, color="C0", lw=1,
               label="command - true position")
        a.plot(ideal.time, (ui - ideal["Plant.antenna_position"]) / DEG * 1e3, color="C2",
               label="command - true, ideal encoder")
        a.set_xlabel("time, s")
        a.set_ylabel("servo error, mdeg")
        a.set_title(f"Fig. 14({'a' if rate_mdeg == 5 else 'b'}): {rate_mdeg}-mdeg/s rate offset")
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig14_rate_offsets.png", dpi=110)
    plt.close(fig)

    # amplitude dependence
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    pos = amp[amp.loop.str.startswith("position")]
    for enc, marker in (("ideal encoder", "o-"), ("encoder", "s--")):
        d = pos[pos.encoder == enc]
        a.semilogx(d.amplitude, d.bandwidth_hz, marker, label=enc)
    a.axhline(PAPER["position_loop_bandwidth_ff"], color="C3", ls="--", lw=1,
              label=f"paper: {PAPER['position_loop_bandwidth_ff']:g} Hz")
    a.set_xlabel("sine amplitude, deg")
    a.set_ylabel("bandwidth, Hz")
    a.set_title("position loop with feedforward: measured bandwidth")
    a.legend(fontsize=8)
    a.grid(alpha=0.3, which="both")
    d = amp[amp.loop == "rate loop"]
    b.semilogx(d.amplitude, d.bandwidth_hz, "o-")
    b.axhline(PAPER["rate_loop_bandwidth"], color="C3", ls="--", lw=1,
              label=f"paper: {PAPER['rate_loop_bandwidth']:g} Hz")
    b.set_xlabel("sine amplitude, deg/s")
    b.set_ylabel("bandwidth, Hz")
    b.set_title("rate loop: measured bandwidth")
    b.legend(fontsize=8)
    b.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / "amplitude_dependence.png", dpi=110)
    plt.close(fig)


def _fmt(x, digits=3):
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "none below 100"
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def _diff(measured, lin):
    """Largest magnitude (dB) and phase (deg) difference between measured and linear gains."""
    return (float(np.max(np.abs(_db(measured) - _db(lin)))),
            float(np.max(np.abs(np.degrees(np.angle(measured / lin))))))


def pi_loop_bandwidth(k_p, k_i):
    """-3 dB bandwidth (Hz) of (k_p s + k_i) / (s^2 + k_p s + k_i): the PI loop over an ideal rate loop."""
    # |k_p j w + k_i|^2 = |k_i - w^2 + j k_p w|^2 / 2  ->  w^4 - (k_p^2 + 2 k_i) w^2 - k_i^2 = 0
    b = k_p ** 2 + 2 * k_i
    w2 = 0.5 * (b + math.sqrt(b * b + 4 * k_i ** 2))
    return math.sqrt(w2) / (2 * math.pi)


def write(out, rows, bw, small_ideal, small_enc, large, sse, amp, sens, rate, position):
    pc = parameters.defaults("PositionController")
    pi_bw = pi_loop_bandwidth(pc["k_p"], pc["k_i"])
    tau_slow = 1.0 / (0.5 * (pc["k_p"] - math.sqrt(pc["k_p"] ** 2 - 4 * pc["k_i"])))
    no_filter = sens[(sens.parameter == "PositionController.tau_ff") & sens.value.str.startswith("0 ")]
    no_filter_bw = float(no_filter.pos_bw_ff_hz.iloc[0]) if len(no_filter) else math.nan
    e_o = pc["e_o"] / DEG
    phase1 = math.log(0.02 / e_o) / pc["k_o"]
    phase2 = math.log(e_o / (0.02 * 0.02)) / pc["k_v"]
    f_r, g_r, l_r = rate
    f_p, ff, noff, l_ff, l_noff = position
    d_rate, d_ff, d_noff = _diff(g_r, l_r), _diff(ff, l_ff), _diff(noff, l_noff)
    within = lambda model, paper: "yes" if paper and abs(model - paper) <= 0.1 * paper else (
        "yes" if not paper and model < 1e-3 else "**no**")
    lines = [
        "# Array-antenna test bed: the paper's Table 3 through the FMUs",
        "",
        "Written by `testbed reproduce`. Every figure below was measured by co-simulating the four FMUs",
        "of `fmus/testbed.ssp` (Plant, RateLoop, PositionController, Backlash) at 5 ms with the",
        "dependency-ordered master, unless it says otherwise. Paper: W. Gawronski and H. Cooper,",
        "*Control System of the Array Antenna Test Bed*, IPN Progress Report 42-157 (2004).",
        "",
        "## Table 3, side by side",
        "",
        "| quantity | paper | this project | within 10 % | how it was measured |",
        "|---|---|---|---|---|",
    ]
    for q, unit, paper, model, method in rows:
        method = method.replace("|", "\\|")
        lines.append(f"| {q} | {_fmt(paper)} {unit} | {_fmt(model, 4)} {unit} | {within(model, paper)} | {method} |")
    lines += [
        "",
        "Steady-state errors of 0 mdeg in the paper are met here when the error falls below 0.001 mdeg",
        "(true position, ideal encoder) and below one encoder count, 2.5 mdeg (encoder reading).",
        "",
        "## Fig. 11: rate loop",
        "",
        "![Fig. 11](fig11_rate_loop.png)",
        "",
        f"*Paper:* {PAPER_CAPTIONS[11]}",
        "",
        "A sine of 0.01 deg/s drives `RateLoop.rate_command` with the connection from the position",
        "controller removed; the gain is `Plant.antenna_rate` over the command, fitted at the",
        "excitation frequency over whole periods after a 0.5 s transient. At this amplitude the motor",
        "torques stay far below the countertorque, so the backlash stays closed and the loop is linear",
        "(see the amplitude study). The encoder is not in this loop.",
        f"Measured bandwidth {bw['rate'][0]:.2f} Hz; linearized sampled loop {bw['rate'][1]:.2f} Hz",
        f"({100 * (bw['rate'][0] / bw['rate'][1] - 1):+.2f} %). Largest difference between measured and linear:",
        f"{d_rate[0]:.2g} dB, {d_rate[1]:.2g} deg. The rate-feedback gain `k_rp` is calibrated to this figure",
        "(see docs/MODEL.md); the sensitivity table shows how steep the bandwidth is in it: the",
        "sampled first-order loop has its -3 dB point close to the 100 Hz Nyquist limit.",
        "",
        "## Fig. 12: position loop, with and without feedforward",
        "",
        "![Fig. 12](fig12_position_loop.png)",
        "",
        f"*Paper:* {PAPER_CAPTIONS[12]}",
        "",
        "A sine of 1e-6 deg drives `position_command`; the gain is `Plant.antenna_position` over the",
        f"command, after a 5 s transient (the slow PI mode has a {tau_slow:.2g} s time constant). The amplitude",
        "keeps the acceleration A (2 pi f)^2 below the 1.4 deg/s^2 limit up to 100 Hz, so neither the",
        "CPP nor the limiters act, and the encoder quantization is switched off (a 1e-6 deg sine is far",
        "below one 0.0025 deg count): this is the small-signal response that a linearization gives.",
        "The -3 dB point is taken from the DC gain, 1 (integral action).",
        f"With feedforward: measured {bw['ff'][0]:.2f} Hz, linear {bw['ff'][1]:.2f} Hz "
        f"({100 * (bw['ff'][0] / bw['ff'][1] - 1):+.2f} %), largest difference {d_ff[0]:.2g} dB, {d_ff[1]:.2g} deg.",
        f"Without feedforward (k_ff = 0): measured {bw['noff'][0]:.3f} Hz, linear {bw['noff'][1]:.3f} Hz "
        f"({100 * (bw['noff'][0] / bw['noff'][1] - 1):+.2f} %), largest difference {d_noff[0]:.2g} dB, "
        f"{d_noff[1]:.2g} deg.",
        "",
        "Without feedforward the figure follows from Table 2 alone: the PI loop closed over an ideal",
        f"rate loop is (k_p s + k_i)/(s^2 + k_p s + k_i), whose -3 dB point is {pi_bw:.3g} Hz; the sampled",
        f"rate loop adds a little phase and lifts it to {bw['noff'][0]:.3g} Hz, "
        f"{100 * (1 - bw['noff'][0] / PAPER['position_loop_bandwidth_noff']):.0f} % below the paper's "
        f"{PAPER['position_loop_bandwidth_noff']:g} Hz.",
        "With an unfiltered feedforward of the command's backward difference the bandwidth is",
        f"{no_filter_bw:.3g} Hz (sensitivity row `tau_ff = 0`), near the rate loop's; the paper's 16 Hz needs",
        "the feedforward rate to be low-pass filtered, and the filter's time constant `tau_ff` is",
        "calibrated to this figure (docs/MODEL.md).",
        "",
        "### Amplitude dependence",
        "",
        "![amplitude dependence](amplitude_dependence.png)",
        "",
        "| loop | encoder | amplitude | bandwidth, Hz |",
        "|---|---|---|---|",
    ]
    for _, r in amp.iterrows():
        lines.append(f"| {r.loop} | {r.encoder} | {r.amplitude:g} {r.amplitude_unit} | {_fmt(r.bandwidth_hz, 4)} |")
    lines += [
        "",
        "The loop is linear only while the command's acceleration stays below 1.4 deg/s^2: at 16 Hz",
        "that is an amplitude below 0.14 mdeg. Larger sines are shaped by the CPP and the acceleration",
        "limiter, and the measured gain falls with amplitude; with the 0.0025 deg encoder, sines of a few",
        "counts are also distorted by the quantization. The Table 3 figures are quoted at the small-signal",
        "amplitudes, where co-simulation and linearization agree; the table above shows the rest.",
        "",
        "## Fig. 13: step responses",
        "",
        "![Fig. 13](fig13_steps.png)",
        "",
        f"*Paper:* {PAPER_CAPTIONS[13]}",
        "",
        "20-mdeg step (co-simulated, command at t = 0):",
        "",
        "| | ideal encoder | 0.0025 deg encoder |",
        "|---|---|---|",
        f"| settling time, 2 % band | {_fmt(small_ideal['settling_2pct'])} s | "
        f"{_fmt(small_enc['settling_2pct'])} s |",
        f"| settling time, 5 % band | {_fmt(small_ideal['settling_5pct'])} s | "
        f"{_fmt(small_enc['settling_5pct'])} s |",
        f"| settling time, one encoder count | {_fmt(small_ideal['settling_count'])} s | "
        f"{_fmt(small_enc['settling_count'])} s |",
        f"| overshoot | {_fmt(100 * small_ideal['overshoot'])} % | {_fmt(100 * small_enc['overshoot'])} % |",
        f"| final error | {_fmt(small_ideal['final_error'] * 1e3)} mdeg | {_fmt(small_enc['final_error'] * 1e3)} mdeg |",
        "",
        "Settling time is the time from which the true antenna position stays within the band around",
        "the command (python-control's definition, band relative to the step). With the encoder, the",
        "2 % band (0.4 mdeg) is finer than the encoder can resolve: the loop rests up to half a count",
        "(1.25 mdeg) from the command, and only the one-count band is meaningful.",
        "",
        "**The paper's 0.7 s is not reached, and it is not forced.** The 20-mdeg step is shaped by the",
        f"command preprocessor: with Eq. (4) as printed, its gain is k_o = {pc['k_o']:g}/s while the CPP error is",
        f"at least e_o = {pc['e_o'] / DEG:g} deg, so the error falls from 20 to {pc['e_o'] / DEG * 1e3:g} mdeg in "
        f"ln(20 mdeg / e_o) / k_o = {phase1:.2f} s, and only",
        f"then does k_v = {pc['k_v']:g}/s finish the approach (another {phase2:.2f} s to the 2 % band). The position",
        "loop follows the CPP output closely (feedforward), so the CPP sets the settling time. The",
        f"{phase1:.2f} s coincides with the paper's 0.7 s; a CPP threshold e_o of 0.02 deg or more (the whole",
        "small step in the fast regime) gives the row `e_o = 0.02 deg` of the sensitivity table. No value the",
        "paper leaves open moves the settling time much (same table): it is fixed by Eq. (4). The CPP's",
        "block diagram (Fig. 8) is lost; docs/MODEL.md gives the structure chosen and why.",
        "",
        "10-deg step (co-simulated):",
        "",
        "| | ideal encoder | 0.0025 deg encoder |",
        "|---|---|---|",
        f"| peak rate (limit 1.4 deg/s) | {large['large-step-ideal']['peak_rate']:.4f} deg/s | "
        f"{large['large-step']['peak_rate']:.4f} deg/s |",
        f"| peak acceleration, 5 ms differences of the rate (limit 1.4 deg/s^2) | "
        f"{large['large-step-ideal']['peak_acceleration']:.4f} deg/s^2 | "
        f"{large['large-step']['peak_acceleration']:.4f} deg/s^2 |",
        f"| overshoot | {large['large-step-ideal']['overshoot'] * 10 * 1e3:.3g} mdeg | "
        f"{large['large-step']['overshoot'] * 10 * 1e3:.3g} mdeg |",
        f"| final error | {large['large-step-ideal']['final_error'] * 1e3:.3g} mdeg | "
        f"{large['large-step']['final_error'] * 1e3:.3g} mdeg |",
        "",
        "The CPP accelerates at the limit, slews at the rate limit and approaches exponentially at",
        "k_o = 1/s, which decelerates at exactly 1.4 deg/s^2 from full rate: smooth, as the paper says.",
        "With the 0.0025 deg encoder, each count the reading jumps by passes through k_p into the rate",
        "command (8 x 0.0025 = 0.02 deg/s), and the acceleration limiter turns it into the chatter of",
        "Fig. 13(b), lower right: the acceleration hits the limit in single samples but never passes it.",
        "",
        "## Fig. 14: rate offsets",
        "",
        "![Fig. 14](fig14_rate_offsets.png)",
        "",
        f"*Paper:* {PAPER_CAPTIONS[14]}",
        "",
        "| rate offset | peak transient error | steady state, true position, ideal encoder | "
        "steady state, command - encoder, 0.0025 deg encoder |",
        "|---|---|---|---|",
    ]
    for r in (5, 100):
        ideal, enc = sse[f"rate-offset-{r}-ideal"], sse[f"rate-offset-{r}"]
        lines.append(f"| {r} mdeg/s | {_fmt(ideal[2])} mdeg | {_fmt(ideal[0].max_abs)} mdeg | "
                     f"{_fmt(enc[1].max_abs)} mdeg |")
    lines += [
        "",
        "The command ramps from t = 0; the steady-state figures are the largest errors over the last",
        "2 s of a 10 s run. The PI controller has integral action and the feedforward passes the",
        "command rate, so the error to a ramp decays to zero; with the encoder, the loop holds the",
        "encoder reading within a count of the command. The paper's test data show larger transients",
        "than its simulation and blame unmodelled friction; this model has none either (`d_a = 0`).",
        "",
        "## Sensitivity to the values the paper does not give",
        "",
        "Bandwidths from the linearized sampled loop; settling time (2 %, ideal encoder) and",
        "steady-state errors (last 2 s of 10 s, ideal encoder) from the plain-Python cores stepped",
        "together, which the tests hold equal to the FMU co-simulation within 1e-12 deg.",
        "",
        "| parameter | value | why | rate bw, Hz | pos bw ff, Hz | pos bw no ff, Hz | settling, s | "
        "sse 5, mdeg | sse 100, mdeg |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for _, r in sens.iterrows():
        lines.append(f"| {r.parameter} | {r.value} | {r.why} | {_fmt(r.rate_bw_hz, 4)} | {_fmt(r.pos_bw_ff_hz, 4)} | "
                     f"{_fmt(r.pos_bw_noff_hz, 4)} | {_fmt(r.settling_2pct_s)} | {_fmt(r.sse_5_mdeg)} | "
                     f"{_fmt(r.sse_100_mdeg)} |")
    lines += [
        "",
        "Findings: the rate-loop bandwidth is very sensitive to the loop gain k_rate k_rp / J (the",
        "sampled loop's -3 dB point moves fast near the Nyquist limit): 5 % in `k_rp` moves it by",
        "about 10 Hz, and so does a wrong antenna inertia, which is why `k_rp` had to be calibrated",
        "once `J_a` was chosen. The position-loop bandwidth with feedforward follows `tau_ff`",
        "directly. The bandwidth without feedforward and the time responses hardly move with any",
        "value the paper leaves open.",
        "",
        "## Files",
        "",
        "See `results/README.md`.",
        "",
    ]
    (out / "REPORT.md").write_text("\n".join(lines))
