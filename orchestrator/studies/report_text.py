"""REPORT.md of ``testbed reproduce``, rendered from a ``Reproduction`` and the parameter table.

One function per section; each takes the Reproduction and returns its lines. No figure
is typed here: every number comes from the measurement or from ``components.cores.parameters``.
"""

import math

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.parameters import FEEDFORWARD_FILTER_16HZ, PAPER, TEST_OVERSHOOT
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.studies import report_lqg, scenarios
from antenna_testbed.orchestrator.studies.frequency import RATE_DISCARD
from antenna_testbed.orchestrator.studies.report_format import PAPER_CAPTIONS, fmt
from antenna_testbed.orchestrator.studies.reproduce import FRICTION, LATE_WINDOW, STEADY_WINDOW

P = {c: parameters.defaults(c) for c in parameters.COMPONENTS}
V_MAX = P["PositionController"]["v_max"] / DEG                  # deg/s
A_MAX = P["PositionController"]["a_max"] / DEG                  # deg/s^2
ENCODER = P["Plant"]["encoder_resolution"] / DEG                # deg
SMALL = scenarios.get("small-step").step / DEG                  # deg
LARGE = scenarios.get("large-step").step / DEG                  # deg
OFFSET_STOP = scenarios.get("rate-offset-5").stop_time          # s
F16 = PAPER["position_loop_bandwidth_ff"]                       # Hz


def _cell(text):
    return str(text).replace("|", "\\|")


def _row(*cells):
    return "| " + " | ".join(_cell(c) for c in cells) + " |"


def _agrees(paper, model):
    if paper:
        off = 100.0 * (model - paper) / abs(paper)
        return f"yes, within 10 % ({off:+.0f} %)" if abs(off) <= 10.0 else f"**no**, {off:+.0f} %"
    return "yes, below 0.001 mdeg" if abs(model) < 1e-3 else "**no**, 0.001 mdeg or more"


def _t3(rep):
    return {row[0]: row for row in rep.table3}


def header(rep):
    quick = " (**quick mode**: fewer frequencies and variants; coarser figures)" if rep.plan.quick else ""
    return [
        "# Array-antenna test bed: the paper's Table 3 through the FMUs",
        "",
        f"Written by `testbed reproduce`{quick}. Every figure below was measured by co-simulating the four FMUs",
        "of `fmus/testbed.ssp` (Plant, RateLoop, PositionController, Backlash) at 5 ms with the",
        "dependency-ordered master, unless it says otherwise (the LQG section runs the packages with the",
        "Wind, `fmus/testbed-wind.ssp` and `fmus/testbed-lqg.ssp`). Paper: W. Gawronski and H. Cooper,",
        "*Control System of the Array Antenna Test Bed*, IPN Progress Report 42-157 (2004).",
        "",
    ]


def table3_section(rep):
    lines = ["## Table 3, side by side", "",
             "Each figure once, as `table3.csv` holds it. *Basis*: `predicted` means that no value was",
             "fitted to this figure; `calibrated` that one was, and the method says which.", "",
             "| quantity | paper | this project | basis | agrees | how it was measured |",
             "|---|---|---|---|---|---|"]
    for key, q, unit, paper, model, basis, method in rep.table3:
        lines.append(_row(q, f"{fmt(paper)} {unit}", fmt(model, 4, unit), basis, _agrees(paper, model), method))
    lines += ["", "Two figures are measured under two readings of the paper each; both rows carry the",
              "paper's figure. The sections below give the evidence for each.", ""]
    return lines


def calibration_section(rep):
    t3 = _t3(rep)
    rl = P["RateLoop"]
    k_rc = rl["k_rp"] + rl["d_drive"] / rl["k_rate"]
    return [
        "## What is fitted, and what is predicted",
        "",
        "Two values are fitted to figures of the paper, and nothing else:",
        "",
        f"- `RateLoop.k_rp` = {rl['k_rp']:g} N m s/rad, the rate-feedback gain that Section II.A names without a",
        f"  value, to Fig. 11's {PAPER['rate_loop_bandwidth']:g} Hz (measured {fmt(t3['rate_loop_bandwidth'][4], 4)} Hz).",
        "- the amplitude of the sine at which the bandwidth with feedforward is quoted,",
        f"  {rep.responses['ff_16'].amplitude}, to Fig. 12's {PAPER['position_loop_bandwidth_ff']:g} Hz: the paper gives",
        "  no amplitude, and the acceleration limit makes the bandwidth depend on it (below).",
        "",
        "Everything else follows from Table 2 and the structure: the bandwidth without feedforward,",
        "the settling times, the steady-state errors, the slew. The values the paper does not give",
        "(docs/MODEL.md, docs/PARAMETERS.md) are argued physically, never fitted; the sensitivity",
        "table shows what each moves.",
        "",
        "The rate loop, as Section II.A names its gains: `T_c = k_rate (k_rc w_c - k_rp w_fb)`, the",
        "rate-feedback gain k_rp on the measured rate, the command through k_rc = k_rp + d_drive / k_rate",
        f"= {k_rc:.6g} N m s/rad, where `d_drive` = {rl['d_drive']:.4g} N m s/rad is the drive's viscous damping",
        "(2 d_m N_g, Table 2). The command gain makes up for that damping, so the loop's static gain is",
        f"1 (linear model: {rep.sensitivity[0][4]:.12g}; without the make-up, `d_drive` = 0, it is",
        f"{_sens(rep, 'RateLoop.d_drive')[4]:.6g}), and the 10-deg slew runs at "
        f"{rep.steps['large-step-ideal']['peak_rate']:.6f} deg/s for a limit of {P['PositionController']['v_max'] / DEG:g}.",
        "",
    ]


def _sens(rep, parameter):
    """The first sensitivity row of ``parameter`` (NaN figures if it was not measured)."""
    return next((r for r in rep.sensitivity if r[0] == parameter), (parameter, "", "") + (math.nan,) * 7)


def fig11_section(rep):
    r = rep.responses["rate"]
    db, ph = r.largest_difference()
    rigid = [row for row in rep.sensitivity if row[0] == "Plant.k_g" and "rigid" in row[2]]
    rigid_text = (f"with a near-rigid mesh ({rigid[0][1]}) the same k_rp gives {fmt(rigid[0][3], 3)} Hz, so the",
                  "fitted k_rp carries the mesh stiffness chosen (the paper's model has a rigid gearbox):"
                  ) if rigid else ("", "")
    return [
        "## Fig. 11: rate loop", "", "![Fig. 11](fig11_rate_loop.png)", "", f"*Paper:* {PAPER_CAPTIONS[11]}", "",
        f"A sine of {r.amplitude} drives `RateLoop.rate_command` with the connection from the position",
        "controller removed; the gain is `Plant.antenna_rate` over the command, fitted at the",
        f"excitation frequency over whole periods after a {RATE_DISCARD:g} s transient. At this amplitude the motor",
        "torques stay far below the countertorque, so the backlash stays closed and the loop is linear.",
        f"Measured bandwidth {fmt(r.bandwidth, 4, 'Hz')}; linearized sampled loop {fmt(r.linear_bandwidth, 4, 'Hz')}",
        f"({100 * (r.bandwidth / r.linear_bandwidth - 1):+.2f} %). Largest difference between measured and",
        f"linear: {db:.2g} dB, {ph:.2g} deg.",
        "",
        "The sampled loop is nearly first order with its -3 dB point close to the 100 Hz Nyquist limit,",
        "so the bandwidth is steep in the loop gain: 5 % in `k_rp` moves it to "
        f"{fmt(_sens(rep, 'RateLoop.k_rp')[3], 3)} Hz and more. It also rests on the gear mesh",
        f"stiffness `k_g` (the 300 Hz mesh mode chosen, docs/MODEL.md): {rigid_text[0]}",
        f"{rigid_text[1]} a stiffer mesh with {PAPER['rate_loop_bandwidth']:g} Hz would need a smaller k_rp.",
        "",
    ]


def fig12_section(rep):
    r = rep.responses
    pc = P["PositionController"]
    pi_bw = _pi_bandwidth(pc["k_p"], pc["k_i"])
    lines = [
        "## Fig. 12: position loop, with and without feedforward", "", "![Fig. 12](fig12_position_loop.png)", "",
        f"*Paper:* {PAPER_CAPTIONS[12]}", "",
        "Sines drive `position_command`; the gain is `Plant.antenna_position` over the command, after a",
        "5 s transient, the -3 dB point taken from the DC gain 1 (integral action), the encoder ideal.",
        "",
        "| case | sine | measured | linear model | largest difference |",
        "|---|---|---|---|---|",
    ]
    for key, name in (("ff", "direct feedforward (Section II.C), small signal"),
                      ("ff_16", "direct feedforward, the acceleration limit acting"),
                      ("ff_filtered", f"feedforward through a low-pass of {1e3 * FEEDFORWARD_FILTER_16HZ:g} ms"),
                      ("noff", "without feedforward")):
        db, ph = r[key].largest_difference()
        diff = "not linear" if r[key].linear is None else f"{db:.2g} dB, {ph:.2g} deg"
        lines.append(_row(name, r[key].amplitude, fmt(r[key].bandwidth, 4, "Hz"), fmt(r[key].linear_bandwidth, 4, "Hz")
                          if r[key].linear is not None else "-", diff))
    lines += [
        "",
        f"**Two explanations of the paper's {PAPER['position_loop_bandwidth_ff']:g} Hz.** Section II.C says the "
        "feedforward \"feeds the command rate directly\"; so does this model (`tau_ff` = 0).",
        f"In the small-signal limit it gives {fmt(r['ff'].bandwidth, 3, 'Hz')}. The paper's figure appears where the",
        f"acceleration limit shapes the sine (at {F16:g} Hz above {1e3 * A_MAX / (2 * math.pi * F16) ** 2:.2g} mdeg): at "
        f"{r['ff_16'].amplitude} the bandwidth is {fmt(r['ff_16'].bandwidth, 4, 'Hz')}",
        f"(amplitude study below). A test measured at such an amplitude would find {F16:g} Hz. The other",
        f"explanation is a low-pass on the feedforward rate: with a filter of {1e3 * FEEDFORWARD_FILTER_16HZ:g} ms the small-signal bandwidth",
        f"is {fmt(r['ff_filtered'].bandwidth, 4, 'Hz')}, but the paper names no filter, and the command rate here is the",
        "CPP's, which needs none. Table 3 takes the first (no element the paper does not name; one",
        "value fitted, the amplitude); the filter stays available (`PositionController.tau_ff`).",
        "",
        "Without feedforward the figure follows from Table 2 alone: the PI loop closed over an ideal",
        f"rate loop is (k_p s + k_i)/(s^2 + k_p s + k_i), whose -3 dB point is {pi_bw:.3g} Hz; the sampled rate loop",
        f"makes it {fmt(r['noff'].bandwidth, 3, 'Hz')}, "
        f"{100 * (1 - r['noff'].bandwidth / PAPER['position_loop_bandwidth_noff']):.0f} % below the paper's "
        f"{PAPER['position_loop_bandwidth_noff']:g} Hz.",
        "",
    ]
    return lines


def _pi_bandwidth(k_p, k_i):
    b = k_p ** 2 + 2 * k_i
    return math.sqrt(0.5 * (b + math.sqrt(b * b + 4 * k_i ** 2))) / (2 * math.pi)


def amplitude_section(rep):
    lines = ["### Amplitude dependence", "", "![amplitude dependence](amplitude_dependence.png)", "",
             "| loop | encoder | amplitude | bandwidth |", "|---|---|---|---|"]
    for loop, enc, a, unit, bw, _ in rep.amplitude:
        lines.append(_row(loop, enc, f"{a:g} {unit}", fmt(bw, 4, "Hz")))
    lines += ["", f"The loop is linear only while the sine's acceleration stays below {A_MAX:g} deg/s^2. Larger sines are",
              f"shaped by the acceleration limiter and the gain falls with amplitude; with the {ENCODER:g} deg",
              "encoder, sines of a few counts are also distorted by the quantization.", ""]
    return lines


def fig13_section(rep):
    s = rep.steps
    pc = P["PositionController"]
    e_o = pc["e_o"] / DEG
    phase1 = math.log(SMALL / e_o) / pc["k_o"]
    lines = ["## Fig. 13: step responses", "", "![Fig. 13](fig13_steps.png)", "", f"*Paper:* {PAPER_CAPTIONS[13]}", "",
             f"{1e3 * SMALL:g}-mdeg step:", "", f"| | ideal encoder | {ENCODER:g} deg encoder | CPP gain k_v throughout, ideal encoder |",
             "|---|---|---|---|"]
    for key, name in (("settling_2pct", "settling time, 2 % band"), ("settling_3pct", "settling time, 3 % band"),
                      ("settling_5pct", "settling time, 5 % band"), ("settling_count", "within one encoder count")):
        lines.append(_row(name, *(fmt(s[k][key], 3, "s") for k in ("small-step-ideal", "small-step", "small-step-kv"))))
    lines.append(_row("overshoot", *(f"{fmt(1e3 * SMALL * s[k]['overshoot'], 3)} mdeg" for k in
                                     ("small-step-ideal", "small-step", "small-step-kv"))))
    lines.append(_row("final error", *(f"{fmt(1e3 * s[k]['final_error'], 3)} mdeg" for k in
                                       ("small-step-ideal", "small-step", "small-step-kv"))))
    lines += [
        "",
        "Settling time is the time from which the true position stays in the band around the command",
        "(python-control's definition). With the encoder, the loop rests up to half a count (1.25 mdeg)",
        "from the command, wider than the 2, 3 and 5 % bands (0.4 to 1 mdeg): those are *never* reached",
        "for good, and only the one-count band is meaningful.",
        "",
        f"**Two readings of the settling time.** With Eq. (4) as printed the CPP gain is k_o = {pc['k_o']:g}/s while",
        f"the CPP error is at least e_o = {e_o:g} deg: the error falls from {1e3 * SMALL:g} to {1e3 * e_o:g} mdeg in "
        f"ln({1e3 * SMALL:g} mdeg / e_o) / k_o = {phase1:.2f} s,",
        f"then k_v = {pc['k_v']:g}/s finishes: {fmt(s['small-step-ideal']['settling_2pct'], 3, 's')} in the 2 % band. Read with the gain",
        f"k_v throughout (e_o above the step), the step settles in {fmt(s['small-step-kv']['settling_2pct'], 3, 's')} in the 2 % band",
        f"and in {fmt(s['small-step-kv']['settling_3pct'], 3, 's')} in a 3 % band, against the paper's {PAPER['settling_time']:g} s "
        "(which names no band). Both rows are in Table 3, in the same 2 % band; the parameters stay as printed.",
        "",
    ]
    return lines + large_step_lines(rep)


def large_step_lines(rep):
    s = rep.steps
    a_max = P["PositionController"]["a_max"] / DEG
    lines = [f"{LARGE:g}-deg step:", "", f"| | ideal encoder | {ENCODER:g} deg encoder |", "|---|---|---|",
             _row(f"peak rate (limit {V_MAX:g} deg/s)", *(f"{s[k]['peak_rate']:.6f} deg/s" for k in
                                                          ("large-step-ideal", "large-step"))),
             _row(f"peak acceleration, 5 ms differences (limit {A_MAX:g} deg/s^2)",
                  *(f"{s[k]['peak_acceleration']:.4f} deg/s^2" for k in ("large-step-ideal", "large-step"))),
             _row("overshoot", *(f"{fmt(1e3 * LARGE * s[k]['overshoot'], 3)} mdeg" for k in
                                 ("large-step-ideal", "large-step"))),
             _row("final error", *(f"{fmt(1e3 * s[k]['final_error'], 3)} mdeg" for k in
                                   ("large-step-ideal", "large-step"))), ""]
    lines += [
        "The CPP accelerates at the limit, slews at the rate limit, and approaches exponentially at",
        f"k_o = {P['PositionController']['k_o']:g}/s, which decelerates at exactly {a_max:g} deg/s^2 from full rate: the rate's kink into",
        "the deceleration is the CPP entering its exponential approach. When the CPP error falls below",
        f"e_o, at t = {rep.cpp_switch['time']:.3f} s, Eq. (4) switches the gain to k_v: the CPP's rate command",
        f"jumps, and the acceleration limiter passes it at the limit, the pulse of "
        f"{rep.cpp_switch['peak_acceleration']:+.3g} deg/s^2 in the acceleration (lower right, ideal encoder).",
        f"With the {ENCODER:g} deg encoder each jump of the reading by one count passes through k_p into the rate",
        "command, and the acceleration limiter turns it into the chatter in the lower right.",
        "",
    ]
    return lines


def windup_section(rep):
    lines = ["## Without the CPP, and the integrator", "", "![without the CPP](no_cpp.png)", "",
             f"The {LARGE:g}-deg step with the CPP on and off, with the paper's PI (only Table 2's clamp bounds the",
             "integral: `anti_windup` false, the default) and with conditional integration (`anti_windup` true):",
             "", f"| CPP | anti_windup | overshoot | range over the last {LATE_WINDOW:g} s | final error | limit cycle |",
             "|---|---|---|---|---|---|"]
    for cpp, aw, over, rng, final, cycle in rep.windup:
        lines.append(_row("on" if cpp else "off", str(aw).lower(), f"{fmt(over, 3)} mdeg", f"{fmt(rng, 3)} deg",
                          f"{fmt(final, 3)} mdeg", "**yes**" if cycle else "no"))
    lines += ["",
              "With the rate loop's static gain at 1 and the direct feedforward, the CPP output is followed",
              "closely enough that the paper's integrator does not wind up in the slew: with the CPP the step",
              "neither overshoots nor limit-cycles. Without the CPP the limits make it limit-cycle, as",
              "Section II.D says. Conditional integration damps that cycle, so it would hide the reason the",
              "paper gives for the CPP; the default is the paper's integrator.", ""]
    return lines


def fig14_section(rep):
    o = rep.offsets
    lines = ["## Fig. 14: rate offsets", "", "![Fig. 14](fig14_rate_offsets.png)", "", f"*Paper:* {PAPER_CAPTIONS[14]}",
             "", "| rate offset | peak transient error | steady state, true position, ideal encoder | "
             f"steady state, command - encoder, {ENCODER:g} deg encoder |", "|---|---|---|---|"]
    for r in (5, 100):
        ideal, enc = o[f"rate-offset-{r}-ideal"], o[f"rate-offset-{r}"]
        lines.append(_row(f"{r} mdeg/s", f"{fmt(ideal['peak_true'])} mdeg", f"{fmt(ideal['steady_true'])} mdeg",
                          f"{fmt(enc['steady_encoder'])} mdeg"))
    lines += ["", f"The command ramps from t = 0; steady state is the largest error over the last {STEADY_WINDOW:g} s of "
              f"{OFFSET_STOP:g} s. The",
              "PI's integral and the feedforward of the command rate take the error to a ramp to zero.", ""]
    return lines + friction_lines(rep)


def friction_lines(rep):
    lines = ["### With friction (Section IV)", "", "![friction](friction.png)", "",
             f"Rate offsets with the {ENCODER:g} deg encoder (peak of command - true position; steady state of",
             f"command - encoder); the {1e3 * SMALL:g}-mdeg step with an ideal encoder, to see the friction alone.", "",
             "| dry friction | 5 mdeg/s: peak error | steady | 100 mdeg/s: peak error | steady | 20-mdeg step: "
             "settling, 2 % | short of the command at 3 s | overshoot |", "|---|---|---|---|---|---|---|---|"]
    by = {}
    for fc, name, a, b, c, over in rep.friction:
        by.setdefault(fc, {})[name] = (a, b, c, over)
    for fc, r in by.items():
        lines.append(_row(f"{fc:g} N m", f"{fmt(r['rate-offset-5'][0])} mdeg", f"{fmt(r['rate-offset-5'][2])} mdeg",
                          f"{fmt(r['rate-offset-100'][0])} mdeg", f"{fmt(r['rate-offset-100'][2])} mdeg",
                          fmt(r["small-step"][0], 3, "s"), f"{fmt(r['small-step'][1])} mdeg",
                          f"{fmt(r['small-step'][3])} mdeg"))
    base, with_f = by.get(0.0), by.get(FRICTION)
    lines += [
        "",
        "Section IV finds the test's transient servo errors \"significantly larger\" than its",
        "simulation's and blames friction; the steady-state error is zero in both. Dry friction at the",
        f"antenna bearing (`Plant.friction_coulomb`) of {FRICTION:g} N m, the study value (docs/MODEL.md: about",
        "what the bearing and seals of a small turntable carrying a 30 kg telescope hold), does that here:",
    ]
    if base and with_f:
        lines += [
            f"the 5 mdeg/s transient grows from {fmt(base['rate-offset-5'][0])} to {fmt(with_f['rate-offset-5'][0])} mdeg "
            f"and the 100 mdeg/s one from {fmt(base['rate-offset-100'][0])} to {fmt(with_f['rate-offset-100'][0])} mdeg, "
            "while the steady state stays",
            f"within an encoder count ({fmt(with_f['rate-offset-5'][2])} and {fmt(with_f['rate-offset-100'][2])} mdeg): "
            "the antenna sticks and slips through the slow ramp.",
            f"The test data's {1e3 * TEST_OVERSHOOT / DEG:g} mdeg overshoot of the small step (Section IV) is not "
            "explained by dry friction here: the",
            f"step overshoots by {fmt(with_f['small-step'][3])} mdeg with {FRICTION:g} N m; friction makes it slower instead "
            f"({fmt(with_f['small-step'][0], 3, 's')} to",
            f"the 2 % band, against {fmt(base['small-step'][0], 3, 's')}), the antenna sticking while the integral "
            "builds up the torque to break it away.",
        ]
    return lines + [""]


def backlash_section(rep):
    rl, pc, bl, pl = P["RateLoop"], P["PositionController"], P["Backlash"], P["Plant"]
    hold = (rl["k_rate"] * rl["k_rp"] + rl["d_drive"]) * pc["v_max"] * pl["N_g"]
    res, _ = rep.runs["disturbance-step"]
    res2, _ = rep.runs["disturbance-step-mode-2"]
    load = 50.0 * abs(res["RateLoop.torque_command"][-1]) / bl["T_max"]
    runaway = abs(res["Plant.antenna_rate"][-1]) / DEG
    return [
        "## Fig. 10: backlash control", "", "![Fig. 10](fig10_backlash.png)", "", f"*Paper:* {PAPER_CAPTIONS[10]}", "",
        "Left: the Backlash FMU alone (fmpy), load-dependent mode, driven by a slow ramp of the torque",
        f"command: the full countertorque up to theta_1 = {bl['theta_1']:g} %, none beyond theta_2 = {bl['theta_2']:g} %",
        "(Eqs. 8-10 as corrected in docs/MODEL.md). Middle: with the countertorque both pinions stay on",
        "their flanks through the reversals of a sine; without it the pinion crosses the whole gap.",
        "",
        "Right: `disturbance-step`, a torque on the antenna that loads each drive past theta_2: at the",
        f"end each drive carries {load:.3g} % of T_max, and the load-dependent countertorque is "
        f"{res2['Backlash.countertorque'][-1]:g} N m (the",
        f"meshes share the load), while the constant one keeps {res['Backlash.countertorque'][-1]:.4g} N m between the drives.",
        "In normal operation no load comes near theta_1: with the rate command limited to v_max, the",
        f"rate loop holds at most k_rate k_rc v_max N_g = {hold:.3g} N m at the antenna at rest, "
        f"{100 * hold / pl['N_g'] / 2 / bl['T_max']:.2g} % of T_max",
        f"per drive. The disturbance step is more than the servo can hold: the antenna runs away at {runaway:.3g} deg/s.",
        "",
    ]


def sensitivity_section(rep):
    lines = ["## Sensitivity to the values the paper does not give", "",
             "Bandwidths and the rate loop's static gain from the linearized sampled loop; settling time (2 %,",
             f"ideal encoder) and steady-state errors (last {STEADY_WINDOW:g} s of {OFFSET_STOP:g} s, ideal encoder) "
             "from the plain-Python",
             "cores stepped together, which the tests hold equal to the FMU co-simulation.", "",
             "| parameter | value | why | rate bw | rate static gain | pos bw ff | pos bw no ff | settling | "
             "sse 5 | sse 100 |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, value, why, bw_r, dc, bw_ff, bw_no, settle, s5, s100 in rep.sensitivity:
        lines.append(_row(name, value, why, fmt(bw_r, 4, "Hz"), f"{dc:.6f}", fmt(bw_ff, 4, "Hz"), fmt(bw_no, 4, "Hz"),
                          fmt(settle, 3, "s"), fmt(s5, 3, "mdeg"), fmt(s100, 3, "mdeg")))
    return lines + ["", "## Files", "", "See `results/README.md`.", ""]


def lqg_section(rep):
    return report_lqg.section(rep)


SECTIONS = (header, table3_section, calibration_section, fig11_section, fig12_section, amplitude_section,
            fig13_section, windup_section, fig14_section, backlash_section, lqg_section, sensitivity_section)


def render(rep):
    lines = []
    for section in SECTIONS:
        lines += section(rep)
    return "\n".join(lines)
