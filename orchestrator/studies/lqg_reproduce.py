"""The LQG section of ``testbed reproduce`` (issue 12, docs/LQG.md): the two rate controllers in the Wind's
gusts, through the FMUs of fmus/testbed-wind.ssp and fmus/testbed-lqg.ssp.

Measured, into ``Reproduction.lqg`` (``measure``), and written into REPORT.md by ``orchestrator.studies.report_text``:

* the RMS, peak and mean servo error (command - true antenna position, command 0, the 0.0025 deg encoder)
  of the wind-gusts scenario on both packages, for seeds and wind speeds; one run of each checked
  against the plain-Python loop (components.cores.loop.ClosedLoop on WIND and LQG_WIND);
* the LQG loop's rate-loop and position-loop bandwidths, co-simulated sine by sine on testbed-lqg.ssp
  (ideal encoder, no wind), beside the linearized loops and Table 3's;
* the gain and phase margins of both rate controllers, the loop broken at the plant input
  (components.design.lqg_design.margins), and the delay each tolerates;
* what a Jacobi master does to the LQG loop: the spectral radius of both loops with the delays a Jacobi
  master adds (``jacobi_rate_loop``, ``jacobi_position_loop``: each feedthrough FMU's output read from its
  held inputs and its advanced state, as the FMUs compute it), the LQG package run under ``--master
  jacobi`` (it stops), and an LQG built with the Jacobi-stable design (``JACOBI_STABLE_LQG``: a slower
  Kalman filter, a build-time value) run there: its step, its servo error in gusts, its rate-loop bandwidth,
  beside the proportional loop with the Jacobi-stable set.

``quick`` runs fewer seeds, speeds and frequencies, and shorter gust runs.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.loop import ClosedLoop
from antenna_testbed.components.cores.parameters import JACOBI_STABLE, JACOBI_STABLE_LQG, SAMPLE_TIME, by_component
from antenna_testbed.components.cores.position import PositionController
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.components.cores.wiring import LQG_RATE_LOOP, LQG_WIND, RATE_LOOP, WIND
from antenna_testbed.components.design import linear
from antenna_testbed.components.design import lqg_design as D
from antenna_testbed.orchestrator.engine.errors import DivergenceError, SystemFileError
from antenna_testbed.orchestrator.engine.master import Master
from antenna_testbed.orchestrator.engine.options import guards_for
from antenna_testbed.orchestrator.engine.system import derive_ssp, read_ssp
from antenna_testbed.orchestrator.studies import figures, frequency, scenarios
from antenna_testbed.orchestrator.studies.frequency import POSITION_DISCARD, RATE_DISCARD, bandwidth
from antenna_testbed.orchestrator.studies.lqg_study import loops


# ------------------------------------------------------------------ linear loops under Jacobi coupling
def jacobi_rate_loop(ctrl, plant_params=None):
    """The rate loop (rate command in, antenna rate out) on the full plant under a Jacobi master, with the
    rate controller ``ctrl`` (lqg_design's state-space form: ``x+ = Ac x + Br r + By y``, ``u = Cc x + Dr r +
    Dy y``). At sample k the master reads every output with the inputs still held from k-1 and the states
    already advanced to k, then sets every input, then steps: the controller's torque read at k is ``Cc x[k]
    + Dr r[k-1] + Dy y[k-1]``, the backlash controller passes it on a sample later, and the controller's
    state advances with the inputs of k. States ``[z (9), x, torque held by Backlash, y held, r held]``."""
    phi, g_u, g_d, rows = D.plant_model(plant_params)
    p9, gu9, gd9, cy9, cw9, _ = D._drop_angle(phi, g_u, g_d, rows["motor_rate"], rows["antenna_rate"])
    ac, br, by, cc, dr, dy = ctrl
    n, m = len(p9), len(br)
    size = n + m + 3
    iq, iy, ir = n + m, n + m + 1, n + m + 2
    a = np.zeros((size, size))
    b = np.zeros((size, 1))
    a[:n, :n] = p9
    a[:n, iq] = gu9
    if m:
        a[n:n + m, n:n + m] = ac
        a[n:n + m, :n] = np.outer(by, cy9)
        b[n:n + m, 0] = br
        a[iq, n:n + m] = cc
    a[iq, ir] = dr
    a[iq, iy] = dy
    a[iy, :n] = cy9
    b[ir, 0] = 1.0
    c = np.zeros((1, size))
    c[0, :n] = cw9
    return a, b, c, np.zeros((1, 1)), D.SAMPLE_TIME


def jacobi_position_loop(ctrl, params=None):
    """The position loop (position command in, antenna angle out) under a Jacobi master: the paper's
    PositionController (PI, feedforward, the CPP passing the command; lqg_design.position_loop's) and the
    rate controller ``ctrl`` around the full plant, every feedthrough FMU read as in ``jacobi_rate_loop``.
    States ``[z (10), x, torque held, y held, rate command held, I, ff, r_prev, encoder held, command held]``."""
    params = params or {}
    phi, g_u, _, rows = D.plant_model(params.get("Plant"))
    pos = PositionController(**params.get("PositionController", {}))
    dt, af = pos.dt, pos.ff_pole
    ac, br, by, cc, dr, dy = ctrl
    n, m = len(phi), len(br)
    iq, iy, iw = n + m, n + m + 1, n + m + 2
    i_i, i_f, i_r, i_e, i_c = n + m + 3, n + m + 4, n + m + 5, n + m + 6, n + m + 7
    size = n + m + 8
    cy, cth = rows["motor_rate"], rows["encoder"]
    a = np.zeros((size, size))
    b = np.zeros((size, 1))
    # the rate command read at k: the PositionController's output from its held inputs and its state
    w, w_r = linear.position_rate_command(pos, None, size, (i_i, i_f, i_r))
    w[i_e], w[i_c] = -pos.p["k_p"], w_r
    a[:n, :n] = phi
    a[:n, iq] = g_u
    if m:
        a[n:n + m, n:n + m] = ac
        a[n:n + m, :n] = np.outer(by, cy)
        a[n:n + m] += np.outer(br, w)            # the controller steps with the rate command set at k
        a[iq, n:n + m] = cc
    a[iq, iw] = dr
    a[iq, iy] = dy
    a[iy, :n] = cy
    a[iw] = w
    # the PositionController steps with the inputs set at k: encoder and command of k
    linear.position_controller_states(a, b[:, 0], n, (i_i, i_f, i_r), cth, af, dt)
    a[i_e, :n] = cth
    b[i_c, 0] = 1.0
    c = np.zeros((1, size))
    c[0, :n] = cth
    return a, b, c, np.zeros((1, 1)), dt


def radius(ss):
    return float(np.max(np.abs(np.linalg.eigvals(ss[0]))))


def delayed_rate_loop(ctrl, delays, plant_params=None):
    """The rate loop with ``delays`` samples of pure delay between the controller's torque and the plant
    (0: the sampled loop of the dependency-ordered master, lqg_design.rate_loop): what one more sample of
    computation or coupling delay does. States ``[z (9), x, torque in flight (newest first)]``."""
    if delays == 0:
        return D.siso(D.rate_loop(ctrl, plant_params))
    phi, g_u, g_d, rows = D.plant_model(plant_params)
    p9, gu9, gd9, cy9, cw9, _ = D._drop_angle(phi, g_u, g_d, rows["motor_rate"], rows["antenna_rate"])
    ac, br, by, cc, dr, dy = ctrl
    n, m, d = len(p9), len(br), int(delays)
    size = n + m + d
    first, last = n + m, n + m + d - 1
    a = np.zeros((size, size))
    b = np.zeros((size, 1))
    a[:n, :n] = p9
    a[:n, last] = gu9
    if m:
        a[n:n + m, n:n + m] = ac
        a[n:n + m, :n] = np.outer(by, cy9)
        b[n:n + m, 0] = br
        a[first, n:n + m] = cc
    a[first, :n] += dy * cy9
    b[first, 0] = dr
    for i in range(first + 1, last + 1):
        a[i, i - 1] = 1.0
    c = np.zeros((1, size))
    c[0, :n] = cw9
    return a, b, c, np.zeros((1, 1)), D.SAMPLE_TIME


# ------------------------------------------------------------------ what is measured

KINDS = ("proportional", "lqg")
PACKAGE = {"proportional": "testbed-wind.ssp", "lqg": "testbed-lqg.ssp"}
RATE_CONTROLLER = {"proportional": "RateLoop", "lqg": "LQGRateLoop"}
IDEAL = {"Plant": {"encoder_resolution": 0.0}}
CALM = {"Wind": {"mean_speed": 0.0}}
"""No wind: the Wind FMU of the package then gives exactly 0 N m (its gusts scale with the mean speed)."""
NO_FF = {"PositionController": {"k_ff": 0.0}}
RATE_AMPLITUDE = 0.01 * DEG        # rad/s, as Table 3's rate-loop sweep
POSITION_AMPLITUDE = 1e-6 * DEG    # rad, as Table 3's position-loop sweeps
JACOBI_LQG_DESIGN = {"LQGRateLoop": by_component(JACOBI_STABLE_LQG)}
PLOT_CASE = (10.0, 1)              # the gust run of the plots: 10 m/s, seed 1
GRID_HZ = 0.05                     # the linear bandwidths' scan, refined by root finding (linear.bandwidth)


@dataclass
class LQGPlan:
    """What ``measure`` measures (fewer and shorter with ``quick``)."""

    quick: bool = False
    speeds: tuple = (5.0, 10.0, 20.0)              # m/s
    seeds: tuple = (1, 2, 3)
    stop: float = scenarios.WIND_GUSTS_STOP         # s, each gust run
    skip: float = scenarios.WIND_GUSTS_SKIP         # s, the start of the error window
    rate_freqs: tuple = None
    ff_freqs: tuple = None
    noff_freqs: tuple = None
    jacobi_rate_freqs: tuple = None
    masters: tuple = None            # the masters the Jacobi study runs each loop under
    check: float = scenarios.WIND_GUSTS_STOP    # s of one gust run compared with the plain-Python loop

    def __post_init__(self):
        if self.quick:
            self.speeds, self.seeds, self.stop, self.check = (10.0,), (1,), 12.0, 3.0
            self.rate_freqs, self.ff_freqs, self.noff_freqs = (60.0, 80.0), (35.0, 45.0), (1.4, 1.6)
            self.jacobi_rate_freqs = ()            # the linear model's only
            self.masters = ("jacobi",)
        else:
            self.jacobi_rate_freqs = tuple(np.unique(np.round(np.concatenate([
                np.geomspace(0.5, 99.0, 16), [10, 12, 13, 14, 15, 16, 17, 18, 20]]), 3)))
            self.masters = ("jacobi", "gauss-seidel")


def _merge(*layers):
    out = {}
    for layer in layers:
        for comp, values in (layer or {}).items():
            out.setdefault(comp, {}).update(values)
    return out


class Masters:
    """The FMU sets of the section, loaded once each and reused (each run resets them): {(package, master,
    cut): Master}. A run's values are set with ``values``; ``close`` frees them all."""

    def __init__(self):
        self.loaded = {}

    def get(self, package, algorithm="gauss-seidel", disconnect=(), values=None):
        key = (str(package), algorithm, tuple(map(tuple, disconnect)))
        if key not in self.loaded:
            self.loaded[key] = Master(package, {}, algorithm=algorithm, disconnect=disconnect)
        m = self.loaded[key]
        m.set_parameters(values or {})
        m.guards = guards_for(values or {})
        return m

    def close(self):
        while self.loaded:
            self.loaded.popitem()[1].close()


def packages(fmus):
    """{kind: path} of the two packages with the Wind beside ``fmus/testbed.ssp``; SystemFileError if one is missing."""
    out = {kind: Path(fmus) / name for kind, name in PACKAGE.items()}
    missing = [str(p) for p in out.values() if not p.is_file()]
    if missing:
        raise SystemFileError(f"{', '.join(missing)} not found: the LQG section needs the packages with the Wind; "
                              f"run 'testbed build' (it writes them beside testbed.ssp)")
    return out


def gust_figures(result, stop, skip):
    """{label: value} of a hold in gusts: the wind-gusts figures of ``orchestrator.studies.figures`` (mdeg)."""
    s = scenarios.get("wind-gusts")
    s.stop_time, s.error_window = stop, skip
    return {label.split(" after")[0]: value for label, value, _ in figures.run_figures(result, s)}


def gust_study(pkgs, plan, masters, say):
    """RMS, peak and mean servo error of both packages under the same gusts, per (speed, seed); the run of
    ``PLOT_CASE`` (or the first) kept for the plot and checked against ClosedLoop."""
    rows, series, check = {}, {}, {}
    keep = PLOT_CASE if PLOT_CASE in [(v, s) for v in plan.speeds for s in plan.seeds] else \
        (plan.speeds[0], plan.seeds[0])
    n = int(round(plan.stop / SAMPLE_TIME))
    for kind in KINDS:
        for v in plan.speeds:
            for seed in plan.seeds:
                wind = {"Wind": {"mean_speed": v, "seed": seed}}
                m = masters.get(pkgs[kind], values=wind)
                res = m.run(plan.stop, {"position_command": np.zeros(n + 1)})
                f = gust_figures(res, plan.stop, plan.skip)
                torque = float(np.max(np.abs(res[f"{RATE_CONTROLLER[kind]}.torque_command"])))
                rows.setdefault((v, seed), {})[kind] = {
                    "rms": f["RMS servo error"], "peak": f["peak servo error"], "mean": f["mean servo error"],
                    "max_torque": torque,
                    "wind_torque_rms": float(np.sqrt(np.mean(res["Wind.disturbance_torque"] ** 2)))}
                if (v, seed) == keep:
                    series["time"] = res.time
                    series[kind] = -res["Plant.antenna_position"] / DEG * 1e3
                    series["torque"] = res["Wind.disturbance_torque"]
                    k = min(n, int(round(plan.check / SAMPLE_TIME))) + 1
                    loop = D.closed_loop(wind) if kind == "lqg" else ClosedLoop(wind, wiring=WIND)
                    out = loop.run([0.0] * k)
                    check[kind] = float(np.max(np.abs(res["Plant.antenna_position"][:k] -
                                                      np.array([o["antenna_position"] for o in out]))) / DEG)
        say(f"LQG study: gust runs of {PACKAGE[kind]}")
    return {"rows": rows, "series": series, "case": keep, "check": check, "check_seconds": min(plan.stop, plan.check)}


def linear_loops():
    """Both rate controllers on the linearized full plant (orchestrator.studies.lqg_study.loops): poles, bandwidths,
    margins at the plant input, and the delay each tolerates."""
    ls = loops()
    out = {}
    for kind in KINDS:
        ctrl = ls[kind]["ctrl"]
        rm, pm = D.margins(ctrl, "rate"), D.margins(ctrl, "position")
        out[kind] = {
            "rate_bw": linear.bandwidth(D.siso(ls[kind]["rate"]), grid_hz=GRID_HZ),
            "ff_bw": linear.bandwidth(D.siso(ls[kind]["position"]), grid_hz=GRID_HZ),
            "noff_bw": linear.bandwidth(D.siso(ls[kind]["position_noff"]), grid_hz=GRID_HZ),
            "rate_margins": rm, "position_margins": pm,
            "delay_margin_s": math.radians(rm["phase_margin_deg"]) / (2 * math.pi * rm["phase_margin_hz"]),
            "radius": {d: radius(delayed_rate_loop(ctrl, d)) for d in (0, 1, 2)},
        }
    return out, ls


def bandwidth_study(pkgs, plan, rep_plan, masters, say):
    """The LQG loop's bandwidths co-simulated on testbed-lqg.ssp (ideal encoder, no wind), as Table 3's are
    (orchestrator.studies.reproduce.measure_response: the same amplitudes, transients and fits)."""
    out = {}
    cut = (scenarios.rate_cut(read_ssp(pkgs["lqg"]).components),)
    for key, loop, freqs, extra in (("rate", "rate", plan.rate_freqs or rep_plan.rate_freqs, {}),
                                    ("ff", "position", plan.ff_freqs or rep_plan.position_freqs, {}),
                                    ("noff", "position", plan.noff_freqs or rep_plan.position_freqs, NO_FF)):
        freqs = np.asarray(freqs, dtype=float)
        m = masters.get(pkgs["lqg"], disconnect=cut if loop == "rate" else (), values=_merge(IDEAL, CALM, extra))
        if loop == "rate":
            gains = frequency.sine_response(m, "rate", freqs, RATE_AMPLITUDE, RATE_DISCARD, 10, 1.0)
        else:
            gains = frequency.sine_response(m, "position", freqs, POSITION_AMPLITUDE, POSITION_DISCARD, 4, 2.0)
        out[key] = {"freqs": freqs, "gains": gains, "bandwidth": bandwidth(freqs, gains, loop)}
    say("LQG study: bandwidths " + ", ".join(f"{k} {v['bandwidth']:.4g} Hz" for k, v in out.items()))
    return out


def _jacobi_package(pkgs, folder):
    """testbed-lqg.ssp with its LQGRateLoop rebuilt on the Jacobi-stable design (JACOBI_STABLE_LQG)."""
    return derive_ssp(pkgs["lqg"], Path(folder) / "testbed-lqg-jacobi.ssp", designs=JACOBI_LQG_DESIGN)


def jacobi_study(pkgs, plan, ls, masters, say):
    """What a Jacobi master does to the LQG loop: linear spectral radii, the packages run under Jacobi (the
    default LQG stops; the Jacobi-stable LQG design and the proportional Jacobi-stable set run), their servo
    error in gusts and their rate-loop bandwidths under Jacobi."""
    import tempfile

    jacobi_design = D.design(JACOBI_LQG_DESIGN["LQGRateLoop"])
    quarter = D.weight_ratio_for_gain(0.25 * D.design()["reduced_model"]["lqr_gain"]) * \
        parameters.defaults("LQGDesign")["torque_weight"]
    ctrls = {"proportional": ls["proportional"]["ctrl"],
             "proportional, Jacobi-stable set": D.proportional_ss(by_component(JACOBI_STABLE)["RateLoop"]),
             "lqg": ls["lqg"]["ctrl"],
             "lqg, a quarter of the LQR gain": D.controller_ss(D.design({"LQGDesign": {"rate_weight": quarter}})),
             "lqg, Jacobi-stable design": D.controller_ss(jacobi_design)}
    js = by_component(JACOBI_STABLE)
    linear_rows = {}
    for label, ctrl in ctrls.items():
        pos = js if "set" in label else {}
        linear_rows[label] = {"gs_rate": radius(D.siso(D.rate_loop(ctrl))),
                              "rate": radius(jacobi_rate_loop(ctrl)), "position": radius(jacobi_position_loop(ctrl, pos)),
                              "rate_bw": linear.bandwidth(jacobi_rate_loop(ctrl), grid_hz=GRID_HZ)
                              if radius(jacobi_rate_loop(ctrl)) < 1.0 else math.nan}
    step = scenarios.get("small-step")
    n_step = int(round(step.stop_time / SAMPLE_TIME))
    cmd = np.full(n_step + 1, step.step)
    n_gust = int(round(plan.stop / SAMPLE_TIME))
    wind = {"Wind": {"mean_speed": PLOT_CASE[0], "seed": PLOT_CASE[1]}}
    runs, gusts, bandwidths = {}, {}, {}
    freqs = np.asarray(plan.jacobi_rate_freqs, dtype=float)
    with tempfile.TemporaryDirectory(prefix="testbed_lqg_jacobi_") as tmp:
        pkg_j = _jacobi_package(pkgs, tmp)
        cases = [("proportional, Jacobi-stable set", pkgs["proportional"], js),
                 ("lqg", pkgs["lqg"], {"PositionController": {"anti_windup": True}}),
                 ("lqg, Jacobi-stable design", pkg_j, {"PositionController": {"anti_windup": True}})]
        for label, pkg, params in cases:
            for master in plan.masters:
                m = masters.get(pkg, master, values=_merge(params, IDEAL, CALM))
                try:
                    res, stopped = m.run(step.stop_time, {"position_command": cmd}), None
                except DivergenceError as err:
                    res, stopped = err.result, {"time": err.time, "reason": err.reason}
                metrics = None if stopped else figures.step_metrics(res.time, res["Plant.antenna_position"] / DEG,
                                                                     step.step / DEG)
                runs[(label, master)] = {"time": res.time, "position": res["Plant.antenna_position"] / DEG * 1e3,
                                         "stopped": stopped, "metrics": metrics}
                if label == "lqg":
                    continue                  # the default LQG: its step shows what Jacobi does to it
                m = masters.get(pkg, master, values=_merge(params, wind))        # the same FMUs, in gusts
                res = m.run(plan.stop, {"position_command": np.zeros(n_gust + 1)})
                f = gust_figures(res, plan.stop, plan.skip)
                gusts[(label, master)] = {"rms": f["RMS servo error"], "peak": f["peak servo error"]}
            if len(freqs) and label != "lqg":
                m = masters.get(pkg, "jacobi", (scenarios.rate_cut(read_ssp(pkg).components),),
                                _merge(params, IDEAL, CALM))
                gains = frequency.sine_response(m, "rate", freqs, RATE_AMPLITUDE, RATE_DISCARD, 10, 1.0)
                bandwidths[label] = {"freqs": freqs, "gains": gains, "bandwidth": bandwidth(freqs, gains, "rate")}
            say(f"LQG study: Jacobi, {label}")
        masters.close()                       # before the Jacobi package's folder goes
    delays = {"rate": LQG_RATE_LOOP.jacobi_delays("Plant", "Plant"), "proportional_rate": RATE_LOOP.jacobi_delays(
        "Plant", "Plant"), "position": 1 + LQG_WIND.jacobi_delays("PositionController", "Plant")}
    return {"linear": linear_rows, "runs": runs, "gusts": gusts, "bandwidths": bandwidths, "delays": delays,
            "design": jacobi_design, "gust_case": PLOT_CASE}


def measure(ssp, rep, say):
    """The LQG section's measurements into ``rep.lqg`` (``ssp`` is fmus/testbed.ssp; the packages with the Wind
    lie beside it)."""
    pkgs = packages(Path(ssp).parent)
    plan = LQGPlan(quick=rep.plan.quick)
    lin, ls = linear_loops()
    masters = Masters()
    try:
        rep.lqg = {"plan": plan, "linear": lin, "gusts": gust_study(pkgs, plan, masters, say),
                   "bandwidths": bandwidth_study(pkgs, plan, rep.plan, masters, say),
                   "jacobi": jacobi_study(pkgs, plan, ls, masters, say), "design": D.design()}
    finally:
        masters.close()
    return rep.lqg
