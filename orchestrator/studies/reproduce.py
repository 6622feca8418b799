"""``testbed reproduce``: the paper's Table 3 and Figs. 10-14 through the FMUs.

Everything is measured first, into a ``Reproduction`` (``measure``); the files are
written from it afterwards (``write``: CSV tables, the runs, the plots and REPORT.md of
``orchestrator.studies.report``), so that no number is computed in two places or typed into
the report. What is measured:

* the paper's time responses (Figs. 13-14) with the 0.0025 deg encoder and an ideal
  one, the steps without the command preprocessor, and the disturbance step with the
  constant and the load-dependent countertorque;
* the frequency responses (Figs. 11-12), co-simulated sine by sine, beside the
  linearized sampled loop (``components.design.linear``); and the two explanations of
  Fig. 12's 16 Hz: the acceleration limit at a 0.23 mdeg sine, and a low-pass on the
  feedforward rate;
* the amplitude study, the anti-windup study (CPP on and off, the paper's PI and
  conditional integration), a friction study, the backlash controller's curve
  (Fig. 10) driven through its FMU alone, and the sensitivity of the Table 3 figures
  to the values the paper does not give;
* Table 3, each figure with its basis: ``predicted`` (nothing was fitted to it) or
  ``calibrated`` (the method says what was fitted);
* the LQG rate controller in the Wind's gusts, through fmus/testbed-wind.ssp and
  fmus/testbed-lqg.ssp (``orchestrator.studies.lqg_reproduce``): servo errors, bandwidths,
  margins, and what the 5 ms sampling and a Jacobi master do to it.

``quick=True`` measures fewer frequencies, amplitudes and variants (a smoke test of
the whole job; its figures are coarser). Files written are ``FILES``; nothing that
exists is overwritten unless ``force``.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.loop import ClosedLoop
from antenna_testbed.components.cores.parameters import FEEDFORWARD_FILTER_16HZ, SAMPLE_TIME, TABLE3
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.components.design import linear
from antenna_testbed.orchestrator.engine.master import Master
from antenna_testbed.orchestrator.engine.progress import Progress
from antenna_testbed.orchestrator.engine.system import read_ssp
from antenna_testbed.orchestrator.studies import analysis, figures, frequency, lqg_reproduce, scenarios
from antenna_testbed.orchestrator.studies.frequency import POSITION_DISCARD, RATE_DISCARD, bandwidth

H = SAMPLE_TIME
ENCODER = parameters.defaults("Plant")["encoder_resolution"]
IDEAL = {"Plant": {"encoder_resolution": 0.0}}
NO_FF = {"PositionController": {"k_ff": 0.0}}
FILTERED_FF = {"PositionController": {"tau_ff": FEEDFORWARD_FILTER_16HZ}}

RATE_AMPLITUDE = 0.01 * DEG        # rad/s: torques far below the countertorque, no limiter in the path
POSITION_AMPLITUDE = 1e-6 * DEG    # rad: A (2 pi 100 Hz)^2 = 0.39 deg/s2 < a_max, so no limiter acts
FF_AMPLITUDE_16HZ = 0.23e-3 * DEG  # rad: the sine at which the acceleration limit brings the bandwidth
                                   # with feedforward to Fig. 12's 16 Hz (calibrated: the paper gives none)
FRICTION = 1.0                     # N m at the antenna bearing: the study value (docs/MODEL.md)
FRICTION_VALUES = (0.5, 1.0, 2.0)  # N m
LATE_WINDOW = 8.0                   # s at the end of a step run over which a limit cycle's range is taken
STEADY_WINDOW = figures.STEADY_WINDOW   # s at the end of a ramp over which the steady-state error is taken
GAP_SINE = (0.5, 0.05)              # Hz, deg: the sine whose reversals show the backlash gap (Fig. 10)


def _grid(lo, hi, n, extra):
    return np.unique(np.round(np.concatenate([np.geomspace(lo, hi, n), extra]), 3))


@dataclass
class Plan:
    """What ``measure`` measures: frequencies, amplitudes and variants (fewer with ``quick``)."""

    quick: bool = False
    rate_freqs: np.ndarray = None
    position_freqs: np.ndarray = None
    amplitudes_position: tuple = (1e-6, 1e-4, 2.3e-4, 1e-3, 1e-2)       # deg
    amplitudes_rate: tuple = (0.01, 0.1, 1.0, 10.0)                    # deg/s
    amp_freqs_position: tuple = (0.1, 1, 3, 6, 10, 12, 14, 16, 18, 20, 25, 30, 35, 40, 45, 50, 70)
    amp_freqs_rate: tuple = (1, 10, 30, 50, 60, 65, 70, 75, 80, 90, 99)
    friction_values: tuple = FRICTION_VALUES

    def __post_init__(self):
        if self.quick:
            self.rate_freqs = np.array([0.5, 10.0, 40.0, 60.0, 70.0, 80.0, 95.0])
            self.position_freqs = np.array([0.1, 1.0, 1.5, 2.0, 10.0, 16.0, 20.0, 40.0, 60.0])
            self.amplitudes_position, self.amplitudes_rate = (1e-6, 2.3e-4), (0.01,)
            self.amp_freqs_position = (1, 10, 14, 16, 18, 30, 40, 50)
            self.amp_freqs_rate = (1, 60, 70, 80)
            self.friction_values = (FRICTION,)
        else:
            self.rate_freqs = _grid(0.5, 99.0, 22, [55, 60, 65, 70, 75, 80, 85])
            self.position_freqs = _grid(0.1, 99.0, 30, [1.2, 1.4, 1.5, 1.6, 1.8, 13, 15, 16, 17, 19, 35, 38,
                                                        40, 42, 45])


@dataclass
class Response:
    """A frequency response: co-simulated gains and, for a linear case, the linear model's."""

    freqs: np.ndarray
    gains: np.ndarray
    bandwidth: float
    linear: np.ndarray = None
    linear_bandwidth: float = math.nan
    amplitude: str = ""

    def largest_difference(self):
        """(dB, deg): the largest difference between the co-simulated and the linear gains."""
        if self.linear is None:
            return math.nan, math.nan
        return (float(np.max(np.abs(20 * np.log10(np.abs(self.gains) / np.abs(self.linear))))),
                float(np.max(np.abs(np.degrees(np.angle(self.gains / self.linear))))))


@dataclass
class Reproduction:
    """Everything ``testbed reproduce`` measures; the report and the files are written from it."""

    plan: Plan
    runs: dict = field(default_factory=dict)          # label -> (Result, scenario name)
    responses: dict = field(default_factory=dict)     # rate, ff, ff_16, ff_filtered, noff -> Response
    amplitude: list = field(default_factory=list)     # (loop, encoder, amplitude, unit, bandwidth, gain)
    steps: dict = field(default_factory=dict)         # label -> step metrics
    offsets: dict = field(default_factory=dict)       # label -> rate-offset metrics
    windup: list = field(default_factory=list)        # (cpp, anti_windup, overshoot mdeg, cycle deg, final)
    friction: list = field(default_factory=list)      # (F_c, scenario, peak error mdeg, steady mdeg, ...)
    backlash: dict = field(default_factory=dict)      # the countertorque curve and the gap runs
    sensitivity: list = field(default_factory=list)   # (parameter, value, why, figures...)
    table3: list = field(default_factory=list)        # (key, quantity, unit, paper, model, basis, method)
    cpp_switch: dict = field(default_factory=dict)    # the 10-deg step's gain switch: time, acceleration
    lqg: dict = field(default_factory=dict)           # the LQG section (orchestrator.studies.lqg_reproduce.measure)


# ------------------------------------------------------------------ running
def run(ssp, name, params=None, stop=None):
    """One scenario through the FMUs (its own parameters, then ``params``); the Result."""
    s = scenarios.get(name)
    merged = {c: dict(v) for c, v in s.params.items()}
    for comp, values in (params or {}).items():
        merged.setdefault(comp, {}).update(values)
    with Master(ssp, merged, guards={"Plant.antenna_rate": 30 * DEG}) as m:
        return m.run(s.stop_time if stop is None else stop, s.inputs())


def measure_response(ssp, loop, freqs, amplitude, params=None, progress=None):
    """Co-simulated complex gains of the rate loop or the position loop at ``freqs`` (Hz).

    ``loop`` is "rate" (RateLoop.rate_command -> Plant.antenna_rate, position loop
    open; LQGRateLoop's in a package with the LQG) or "position" (position_command -> Plant.antenna_position). Each frequency
    is one run: a sine of ``amplitude`` (SI), the transient discarded (0.5 s for the
    rate loop, 5 s for the position loop, whose slow PI mode has a 0.85 s time
    constant), the gain fitted over whole periods after it.
    """
    rate = loop == "rate"
    if rate:
        disconnect = (scenarios.rate_cut(read_ssp(ssp).components),)
    else:
        disconnect = ()
    with Master(ssp, params or {}, disconnect=disconnect) as m:
        return frequency.sine_response(m, loop, np.asarray(freqs, float), amplitude,
                                       discard=RATE_DISCARD if rate else POSITION_DISCARD, periods=10 if rate else 4,
                                       minimum=1.0 if rate else 2.0, progress=progress)


def _merge(*dicts):
    out = {}
    for d in dicts:
        for comp, values in d.items():
            out.setdefault(comp, {}).update(values)
    return out


# ------------------------------------------------------------------ the parts of the job
TIME_RUNS = [  # (label, scenario, extra parameters)
    ("small-step", "small-step", {}), ("small-step-ideal", "small-step", IDEAL),
    ("large-step", "large-step", {}), ("large-step-ideal", "large-step", IDEAL),
    ("rate-offset-5", "rate-offset-5", {}), ("rate-offset-5-ideal", "rate-offset-5", IDEAL),
    ("rate-offset-100", "rate-offset-100", {}), ("rate-offset-100-ideal", "rate-offset-100", IDEAL),
    ("small-step-no-cpp", "small-step-no-cpp", {}), ("large-step-no-cpp", "large-step-no-cpp", {}),
    ("disturbance-step", "disturbance-step", {}),
    ("disturbance-step-mode-2", "disturbance-step", {"Backlash": {"mode": 2}}),
]


def time_responses(ssp, rep, say):
    for label, name, params in TIME_RUNS:
        say(f"time response {label}")
        rep.runs[label] = (run(ssp, name, params), name)


def frequency_responses(ssp, rep, say):
    plan = rep.plan
    cases = [  # key, loop, freqs, amplitude, parameters, linear model (or None: not linear)
        ("rate", "rate", plan.rate_freqs, RATE_AMPLITUDE, IDEAL, linear.rate_loop_ss()),
        ("ff", "position", plan.position_freqs, POSITION_AMPLITUDE, IDEAL, linear.position_loop_ss()),
        ("noff", "position", plan.position_freqs, POSITION_AMPLITUDE, _merge(IDEAL, NO_FF),
         linear.position_loop_ss(NO_FF)),
        ("ff_filtered", "position", plan.position_freqs, POSITION_AMPLITUDE, _merge(IDEAL, FILTERED_FF),
         linear.position_loop_ss(FILTERED_FF)),
        ("ff_16", "position", plan.position_freqs, FF_AMPLITUDE_16HZ, IDEAL, None),
    ]
    for key, loop, freqs, amp, params, ss in cases:
        shown = f"{amp / DEG:g} deg/s" if loop == "rate" else f"{amp / DEG * 1e3:g} mdeg"
        bar = Progress(f"  {key} ({shown})", unit="frequencies") if say.live and say.tty else None
        gains = measure_response(ssp, loop, freqs, amp, params, progress=(lambda i, n, f: bar(i, n)) if bar else None)
        lin = linear.freq_response(ss, freqs) if ss is not None else None
        rep.responses[key] = Response(freqs, gains, bandwidth(freqs, gains, loop), lin,
                                      linear.bandwidth(ss) if ss is not None else math.nan, shown)
        say(f"frequency response {key}: {rep.responses[key].bandwidth:.4g} Hz")


def amplitude_study(ssp, rep, say):
    plan = rep.plan
    for enc in (False, True):
        freqs = np.array(plan.amp_freqs_position, float)
        for a in plan.amplitudes_position:
            if enc and a < 1e-3:
                continue   # below one encoder count the loop sees nothing
            g = measure_response(ssp, "position", freqs, a * DEG, {} if enc else IDEAL)
            rep.amplitude.append(("position, with feedforward", "encoder" if enc else "ideal encoder", a, "deg",
                                  bandwidth(freqs, g, "position"), abs(g[list(plan.amp_freqs_position).index(16)])))
            say(f"amplitude {a:g} deg ({'encoder' if enc else 'ideal'}): {rep.amplitude[-1][4]:.3g} Hz")
    freqs = np.array(plan.amp_freqs_rate, float)
    for a in plan.amplitudes_rate:
        g = measure_response(ssp, "rate", freqs, a * DEG, IDEAL)
        rep.amplitude.append(("rate loop", "ideal encoder", a, "deg/s", bandwidth(freqs, g, "rate"),
                              abs(g[list(plan.amp_freqs_rate).index(70)])))
        say(f"rate-loop amplitude {a:g} deg/s: {rep.amplitude[-1][4]:.3g} Hz")


def step_metrics(t, y, step):
    """Settling times, overshoot and final error of a step response ``y`` (deg) to ``step`` (deg)."""
    return figures.step_metrics(t, y, step, ENCODER / DEG)


def step_figures(rep):
    for label in ("small-step", "small-step-ideal", "large-step", "large-step-ideal", "small-step-no-cpp",
                  "large-step-no-cpp"):
        res, name = rep.runs[label]
        size = scenarios.get(name).step / DEG
        m = step_metrics(res.time, res["Plant.antenna_position"] / DEG, size)
        rate = res["Plant.antenna_rate"] / DEG
        m["peak_rate"] = analysis.peak_abs(rate)
        m["peak_acceleration"] = analysis.peak_abs(analysis.derivative(res.time, rate, initial=0.0))
        late = res.time >= res.time[-1] - LATE_WINDOW
        m["late_range"] = float(np.ptp(res["Plant.antenna_position"][late]) / DEG)
        rep.steps[label] = m
    # the CPP's switch from k_o to k_v in the 10-deg step: where the acceleration pulse comes from
    res, _ = rep.runs["large-step-ideal"]
    e = (scenarios.get("large-step").step - res["PositionController.preprocessed_command"]) / DEG
    e_o = parameters.defaults("PositionController")["e_o"] / DEG
    k = int(np.argmax(np.abs(e) < e_o))
    acc = analysis.derivative(res.time, res["Plant.antenna_rate"] / DEG, initial=0.0)
    window = slice(k, k + int(0.2 / H))
    rep.cpp_switch = {"time": float(res.time[k]), "peak_acceleration": float(np.max(acc[window]))}
    # the same step under the alternative reading of Eq. (4): the CPP gain k_v throughout
    rep.steps["small-step-kv"] = step_metrics(*_kv_small_step())


def _kv_small_step():
    pc = parameters.defaults("PositionController")
    loop = ClosedLoop(_merge(IDEAL, {"PositionController": {"k_o": pc["k_v"]}}))
    s = scenarios.get("small-step")
    t, u = s.samples()
    y = np.array([loop.step(c / DEG)["antenna_position"] for c in u]) / DEG
    return t, y, s.step / DEG


def offset_figures(rep):
    for label in ("rate-offset-5", "rate-offset-100", "rate-offset-5-ideal", "rate-offset-100-ideal"):
        res, _ = rep.runs[label]
        u = res.inputs["position_command"]
        true_err = (u - res["Plant.antenna_position"]) / DEG * 1e3
        enc_err = (u - res["Plant.encoder_position"]) / DEG * 1e3
        rep.offsets[label] = {"steady_true": analysis.steady_state_error(res.time, true_err, STEADY_WINDOW).max_abs,
                              "steady_encoder": analysis.steady_state_error(res.time, enc_err, STEADY_WINDOW).max_abs,
                              "peak_true": analysis.peak_abs(true_err)}


def windup_study(ssp, rep, say):
    """The 10-deg step with the CPP on and off, the paper's PI and conditional integration."""
    count = ENCODER / DEG
    for cpp in (True, False):
        for aw in (False, True):
            params = {"PositionController": {"cpp_enabled": cpp, "anti_windup": aw}}
            res = run(ssp, "large-step", params)
            y = res["Plant.antenna_position"] / DEG
            late = res.time >= res.time[-1] - LATE_WINDOW
            rep.windup.append((cpp, aw, max(0.0, (y.max() - 10.0) * 1e3), float(np.ptp(y[late])),
                               float(y[-1] - 10.0) * 1e3, bool(np.ptp(y[late]) > 2 * count)))
            say(f"windup study: cpp {cpp}, anti_windup {aw}: overshoot {rep.windup[-1][2]:.3g} mdeg")


def friction_study(ssp, rep, say):
    """Rate offsets and the small step with dry friction at the antenna bearing (Section IV)."""
    for fc in (0.0,) + tuple(rep.plan.friction_values):
        params = {"Plant": {"friction_coulomb": fc}}
        for name in ("rate-offset-5", "rate-offset-100"):
            res = run(ssp, name, params)
            u = res.inputs["position_command"]
            err = (u - res["Plant.antenna_position"]) / DEG * 1e3
            enc = (u - res["Plant.encoder_position"]) / DEG * 1e3
            rep.friction.append((fc, name, analysis.peak_abs(err), analysis.steady_state_error(res.time, err, STEADY_WINDOW).max_abs,
                                 analysis.steady_state_error(res.time, enc, STEADY_WINDOW).max_abs, math.nan))
        res = run(ssp, "small-step", _merge(IDEAL, params), stop=6.0)
        y = res["Plant.antenna_position"] / DEG
        rep.friction.append((fc, "small-step", analysis.settling_time(res.time, y, 0.02, 0.02),
                             abs(y[int(round(3.0 / H))] - 0.02) * 1e3, math.nan, max(0.0, y.max() - 0.02) * 1e3))
        say(f"friction {fc:g} N m")
        if fc == FRICTION:
            rep.runs["rate-offset-5-friction"] = (run(ssp, "rate-offset-5", params), "rate-offset-5")


def backlash_study(ssp, rep, say):
    """Fig. 10 from the Backlash FMU alone (a slow torque ramp, mode 2), and the gap with and
    without countertorque at a reversal."""
    import tempfile
    import zipfile

    from fmpy import simulate_fmu

    p = parameters.defaults("Backlash")
    stop = 120.0
    span = 2.5 * p["theta_2"] / 100.0 * p["T_max"] * 2.0        # total torque at 2.5 theta_2 of load
    t = np.arange(int(stop / 0.05) + 1) * 0.05
    ramp = np.array(list(zip(t, span * (2.0 * t / stop - 1.0))), dtype=[("time", float), ("torque_command", float)])
    with tempfile.TemporaryDirectory(prefix="testbed_fig10_") as tmp, zipfile.ZipFile(ssp) as z:
        fmu = z.extract(read_ssp(ssp).components["Backlash"], tmp)
        res = simulate_fmu(fmu, stop_time=stop, output_interval=0.05, input=ramp, start_values={"mode": 2},
                           output=["torque_command_1", "torque_command_2", "countertorque"])
    load = 50.0 * np.interp(res["time"], t, ramp["torque_command"]) / p["T_max"]
    rep.backlash["curve"] = {"load": load, "motor_1": 100.0 * res["torque_command_1"] / p["T_max"],
                             "motor_2": 100.0 * res["torque_command_2"] / p["T_max"],
                             "countertorque": 100.0 * res["countertorque"] / p["T_max"]}
    s = scenarios.sine(GAP_SINE[0], GAP_SINE[1] * DEG, 4.0)
    for label, ratio in (("gap-countertorque", p["countertorque_ratio"]), ("gap-none", 0.0)):
        with Master(ssp, _merge(IDEAL, {"Backlash": {"countertorque_ratio": ratio}})) as m:
            rep.runs[label] = (m.run(4.0, s.inputs()), s.name)
    say("backlash: Fig. 10 curve and the gap at reversals")


SENSITIVITY = [
    # (component, name, factor or ("abs", value), why this range is plausible[, {component: {name: factor}}
    #  of companion changes])
    ("Plant", "J_a", 0.5, "antenna inertia: not given; half"),
    ("Plant", "J_a", 2.0, "antenna inertia: not given; double"),
    ("Plant", "k_ip", 0.5, "current loop at 0.5 kHz"),
    ("Plant", "k_ip", 2.0, "current loop at 2 kHz"),
    ("Plant", "k_g", 0.25, "mesh mode at 150 Hz"),
    ("Plant", "k_g", 4.0, "mesh mode at 600 Hz"),
    ("Plant", "k_g", 100.0, "a near-rigid mesh (3 kHz, c_g x 10: the same 10 % damping), the paper's rigid gearbox",
     {"Plant": {"c_g": 10.0}}),
    ("Plant", "c_g", 0.5, "mesh damping 5 %"),
    ("Plant", "friction_viscous", ("abs", 20.0), "antenna viscous friction 20 N m s/rad"),
    ("RateLoop", "k_rp", 0.95, "calibrated rate-feedback gain -5 %"),
    ("RateLoop", "k_rp", 1.05, "calibrated rate-feedback gain +5 %"),
    ("RateLoop", "d_drive", ("abs", 0.0), "no damping make-up: the command through k_rp alone"),
    ("PositionController", "tau_ff", ("abs", FEEDFORWARD_FILTER_16HZ),
     f"feedforward low-pass of {1e3 * FEEDFORWARD_FILTER_16HZ:g} ms"),
    ("PositionController", "e_o", ("abs", 0.02 * DEG), "CPP threshold at the step size, 0.02 deg"),
]
SENSITIVITY_QUICK = [row for row in SENSITIVITY if row[1] in ("k_rp", "d_drive") or row[3].startswith("a near-rigid")]


def figures_of_models(params):
    """Table 3 figures of the linear model (bandwidths, rate-loop static gain) and the plain-Python
    cores (settling, steady-state errors, slew rate) for one parameter set."""
    ideal = _merge(params, IDEAL)
    loop = ClosedLoop(ideal)
    y = np.array([loop.step(0.02)["antenna_position"] for _ in range(int(round(3.0 / H)) + 1)]) / DEG
    settle = analysis.settling_time(np.arange(len(y)) * H, y, 0.02, 0.02)
    sse = []
    for rate_mdeg in (5.0, 100.0):
        loop = ClosedLoop(ideal)
        tt = np.arange(int(round(10.0 / H)) + 1) * H
        cmd = rate_mdeg * 1e-3 * tt
        yy = np.array([loop.step(c)["antenna_position"] for c in cmd]) / DEG
        sse.append(analysis.steady_state_error(tt, (cmd - yy) * 1e3, STEADY_WINDOW).max_abs)
    return [linear.bandwidth(linear.rate_loop_ss(params)), linear.dc_gain(linear.rate_loop_ss(params)),
            linear.bandwidth(linear.position_loop_ss(params)),
            linear.bandwidth(linear.position_loop_ss(_merge(params, NO_FF))), settle, sse[0], sse[1]]


def sensitivity(rep, say):
    rows = SENSITIVITY_QUICK if rep.plan.quick else SENSITIVITY
    rep.sensitivity.append(("(defaults)", "", "", *figures_of_models({})))
    for comp, name, change, why, *also in rows:
        base = parameters.defaults(comp)[name]
        value = change[1] if isinstance(change, tuple) else base * change
        p = parameters.table(comp)[name]
        shown = parameters.to_display(value, p.unit, p.display_unit)
        params = {comp: {name: value}}
        for c, factors in (also[0] if also else {}).items():          # companions, by factor
            for n, f in factors.items():
                params.setdefault(c, {})[n] = parameters.defaults(c)[n] * f
        rep.sensitivity.append((f"{comp}.{name}", f"{shown:.4g} {p.display_unit or p.unit}", why,
                                *figures_of_models(params)))
        say(f"sensitivity {comp}.{name} = {shown:.4g}")


# ------------------------------------------------------------------ Table 3
def table3(rep):
    """The rows of table3.csv: every figure of the paper's Table 3 and Fig. 12 with the model's,
    its basis and how it was measured (the keys and paper values of components.cores.parameters.TABLE3)."""
    r, s, o = rep.responses, rep.steps, rep.offsets
    pc = parameters.defaults("PositionController")
    measured = {
        "rate_loop_bandwidth": (r["rate"].bandwidth, "calibrated",
                                f"co-simulated sine sweep, {r['rate'].amplitude}, -3 dB; RateLoop.k_rp fitted to this "
                                f"figure; linear model {r['rate'].linear_bandwidth:.4g} Hz"),
        "position_loop_bandwidth_ff": (r["ff_16"].bandwidth, "calibrated",
                                       f"co-simulated, {r['ff_16'].amplitude} sine, where the acceleration limit "
                                       f"acts; the amplitude is fitted to this figure (the paper gives none)"),
        "position_loop_bandwidth_ff_small": (r["ff"].bandwidth, "predicted",
                                             f"co-simulated, {r['ff'].amplitude} sine (no limiter acts), direct "
                                             f"feedforward; linear model {r['ff'].linear_bandwidth:.4g} Hz"),
        "position_loop_bandwidth_noff": (r["noff"].bandwidth, "predicted",
                                         f"co-simulated, {r['noff'].amplitude} sine, k_ff = 0; linear model "
                                         f"{r['noff'].linear_bandwidth:.4g} Hz"),
        "settling_time": (s["small-step-ideal"]["settling_2pct"], "predicted",
                          "co-simulated, Eq. (4) as printed (k_o while |e| >= e_o), true position in the 2 % band, "
                          f"ideal encoder; 3 % band {s['small-step-ideal']['settling_3pct']:.3g} s"),
        "settling_time_kv": (s["small-step-kv"]["settling_2pct"], "predicted",
                             f"the CPP gain k_v = {pc['k_v']:g}/s throughout (another reading of Eq. 4), 2 % band, "
                             f"ideal encoder; 3 % band {s['small-step-kv']['settling_3pct']:.3g} s"),
        "steady_state_error_5": (o["rate-offset-5-ideal"]["steady_true"], "predicted",
                                 f"co-simulated, max |command - true position| over the last {STEADY_WINDOW:g} s of "
                                 f"{scenarios.get('rate-offset-5').stop_time:g} s, ideal "
                                 f"encoder; command - encoder {o['rate-offset-5']['steady_encoder']:.3g} mdeg"),
        "steady_state_error_100": (o["rate-offset-100-ideal"]["steady_true"], "predicted",
                                   "as above; command - encoder "
                                   f"{o['rate-offset-100']['steady_encoder']:.3g} mdeg"),
    }
    return [(key, q, unit, paper, *measured[key]) for key, q, unit, paper in TABLE3]


# ------------------------------------------------------------------ the whole job
FILES = ["table3.csv", "REPORT.md", "fig10_backlash.png", "fig11_rate_loop.png", "fig12_position_loop.png",
         "fig13_steps.png", "fig14_rate_offsets.png", "no_cpp.png", "friction.png", "amplitude_dependence.png",
         "fig10_backlash.csv", "fig11_rate_loop.csv", "fig12_position_loop.csv", "amplitude_dependence.csv",
         "sensitivity.csv", "windup.csv", "friction.csv", "lqg_gusts.png", "lqg_loops.png", "lqg_gusts.csv"] + \
        [f"{label}.{ext}" for label, _, _ in TIME_RUNS for ext in ("csv", "json")]


LQG_WEIGHT = 9
"""The share of the LQG section in the progress display: its runs take about half of a full reproduce here."""


class _Say:
    def __init__(self, quiet):
        import sys

        self.live = not quiet
        self.tty = sys.stderr.isatty()
        self.progress = Progress("reproduce") if not quiet else None
        # the LQG section's runs take about as long as the nine parts before it together
        self.done, self.total = 0, 9 + LQG_WEIGHT

    def __call__(self, text):
        if self.live:
            import sys
            sys.stderr.write(f"  {text}\n")

    def part(self, weight=1):
        self.done += weight
        if self.progress:
            self.progress(self.done, self.total)


def measure(ssp, quick=False, quiet=False):
    """Measure everything into a Reproduction (no file is written)."""
    rep = Reproduction(Plan(quick=quick))
    say = _Say(quiet)
    for part in (time_responses, frequency_responses, amplitude_study, windup_study, friction_study,
                 backlash_study, sensitivity):
        part(ssp, rep, say) if part is not sensitivity else part(rep, say)
        say.part()
    step_figures(rep)
    offset_figures(rep)
    rep.table3 = table3(rep)
    say.part()
    lqg_reproduce.measure(ssp, rep, say)
    say.part(LQG_WEIGHT)
    return rep
