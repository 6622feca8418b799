"""Design and analysis of the LQG rate controller (NumPy, SciPy): build time and tests, never in an FMU.

**The plant.** ``plant_model`` is the linearized plant of components.design.linear (the exact
5 ms zero-order hold of the preloaded contact mode, in the relative coordinates) with the
disturbance torque's column added. Without the antenna angle (which drives nothing) it has
one slow mode, the drive's viscous damping at z = 0.99890, and fast ones: the two current
loops with their back-EMF coupling and the 300 Hz mesh mode, all at |z| <= 0.59 (they
settle within three samples).

**LQR on the reduced model.** The feedback acts on the rate, the slow mode; the fast modes
are stable and left alone, as the proportional controller leaves them. The LQR is designed
on the first-order model with the full model's slow pole and DC gains (a DC-matched
truncation, the fast modes residualized; ``reduction_error`` measures it):

    w[k+1] = a w[k] + b u[k] + b_d d[k]      (rate, rad/s; u total motor torque, d antenna torque)

``b`` and ``b_d`` are ``N_g dt / J_eff`` and ``dt / J_eff`` with the effective inertia
``J_eff`` = 3.21 kg m^2: the antenna and the rotors reflected through N_g^2 (2.79 kg m^2)
plus the apparent rotor inertia of the current loops' lag (docs/MODEL.md). ``u = -K_w w``
minimizes ``sum Q w^2 + R u^2`` (``LQGDesign.rate_weight``, ``torque_weight``; scalar
DARE); the weights are calibrated so that ``K_w`` is the paper's proportional gain
``k_rate k_rp`` (``weight_ratio_for_gain``). The rate command enters with
``N = (1 - a + b K_w) / b``, the disturbance estimate with ``b_d / b`` (cancelled in
steady state).

**Kalman filter on the full model (current estimator).** The estimator runs the full
9-state plant with a random-walk disturbance state (10 states), so that in the linear
regime its prediction is exact and a command leaves the estimate, and so the command
response, that of the proportional loop. Its gain is the steady-state one from the filter
DARE, ``L = P C^T (C P C^T + V)^-1``: the estimate of sample k uses the measurement of
sample k (the controller is direct feedthrough, as the proportional one; the predictor
form would add a sample of delay to the loop). ``V`` is the quantization noise of a rate
differenced over one sample from a motor-shaft sensor of ``tacho_resolution``, at the
antenna, ``(q / N_g)^2 / (6 dt^2)``; the disturbance's process noise is the variance of
the wind torque's 5 ms increment at ``design_wind_speed`` (``disturbance_increment_variance``,
from the Wind model's spectrum and torque law). With the disturbance state the static gain
is exactly 1 on any plant the loop stabilizes: in steady state the innovation is zero, so
the measured rate equals the estimate, which the feedback holds at the command.

    python -m antenna_testbed.components.design.lqg_design     # the design and its numbers
"""

import functools
import json
import math

import numpy as np

from .. import __version__
from ..cores import wind as wind_model
from ..cores.loop import ClosedLoop
from ..cores.parameters import SAMPLE_TIME, with_defaults
from ..cores.plant import N_STATE, TA, TM1, TM2, WA, WM1, WM2, Plant
from ..cores.position import PositionController
from ..cores.rate_loop import RateLoop
from ..cores.wiring import LQG_WIND
from . import linear

CONTACT_MODE = (-1, 1)
"""The preloaded contact mode (components.design.linear.CONTACT_MODE)."""

DIGITS = 12
"""Significant digits the design is rounded to: an FMU built with another LAPACK carries the same numbers."""


class LQGDesignError(ValueError):
    """A design that cannot be made from the values given."""


# ------------------------------------------------------------------ the full linear plant
def plant_model(plant_params=None, dt=SAMPLE_TIME):
    """The full plant (10 states, relative coordinates as components.design.linear) at 5 ms.

    Returns ``(Phi, G_u, G_d, rows)``: ``z+ = Phi z + G_u T_c + G_d T_d`` with ``T_c`` the
    total motor torque command (split equally) and ``T_d`` the disturbance torque on the
    antenna; ``rows`` the output rows ``encoder`` (antenna angle, ideal encoder),
    ``motor_rate`` and ``antenna_rate``. (Copies: computed once per parameter set.)
    """
    phi, g_u, g_d, rows = _plant_model(_key(plant_params), dt)
    return phi.copy(), g_u.copy(), g_d.copy(), {k: v.copy() for k, v in rows.items()}


@functools.lru_cache(maxsize=32)
def _plant_model(key, dt):
    plant = Plant(**json.loads(key))
    p = plant.p
    n, kt = p["N_g"], p["k_t"]
    a, b = plant._matrices(*CONTACT_MODE)
    a = np.array(a, dtype=float)
    b = np.array(b, dtype=float)[:, :3]          # i_c1, i_c2, T_d (the bias column drops out)
    t = np.eye(N_STATE)
    t[TM1, TA] = t[TM2, TA] = -n
    az, bz = t @ a @ np.linalg.inv(t), t @ b
    big = np.zeros((N_STATE + 3, N_STATE + 3))
    big[:N_STATE, :N_STATE] = az * dt
    big[:N_STATE, N_STATE:] = bz * dt
    from scipy.linalg import expm  # SciPy (a third of a second to import) only when a design is made

    e = expm(big)
    phi = e[:N_STATE, :N_STATE]
    g_u = e[:N_STATE, N_STATE:N_STATE + 2] @ np.array([0.5, 0.5]) / kt
    g_d = e[:N_STATE, N_STATE + 2]
    rows = {"encoder": _unit(TA), "antenna_rate": _unit(WA), "motor_rate": np.zeros(N_STATE)}
    rows["motor_rate"][WM1] = rows["motor_rate"][WM2] = 0.5 / n
    return phi, g_u, g_d, rows


def _unit(i, n=N_STATE):
    r = np.zeros(n)
    r[i] = 1.0
    return r


def _drop_angle(phi, *columns):
    """The model without the antenna angle, which drives nothing in these coordinates."""
    keep = [i for i in range(N_STATE) if i != TA]
    col = phi[:, TA].copy()
    col[TA] -= 1.0
    if np.max(np.abs(col)) > 1e-9 * max(1.0, float(np.max(np.abs(phi)))):
        raise LQGDesignError("the antenna angle is not decoupled in the relative coordinates")
    return (phi[np.ix_(keep, keep)],) + tuple(c[keep] for c in columns) + (keep,)


def reduced_model(plant_params=None):
    """(a, b, b_d): the design model's rate dynamics, the full model's slow pole and DC gains."""
    phi, g_u, g_d, rows = plant_model(plant_params)
    p9, gu9, gd9, cy9, _ = _drop_angle(phi, g_u, g_d, rows["motor_rate"])
    poles = np.linalg.eigvals(p9)
    real = poles[np.abs(poles.imag) < 1e-12].real
    a = float(np.max(real))
    rest = np.sort(np.abs(poles))[:-1]
    if not (0.0 < a < 1.0 and rest.max() < 0.9 * a):
        raise LQGDesignError(f"no single slow mode to keep: plant poles {np.round(poles, 5)}")
    eye = np.eye(len(p9))
    dc_u = float(cy9 @ np.linalg.solve(eye - p9, gu9))
    dc_d = float(cy9 @ np.linalg.solve(eye - p9, gd9))
    return a, (1.0 - a) * dc_u, (1.0 - a) * dc_d


# ------------------------------------------------------------------ noise from the sensors and the wind
def tacho_noise_variance(design_params=None, plant_params=None):
    """Variance (rad/s)^2 of the measured antenna rate: a motor-shaft reading of resolution q,
    differenced over one sample, q^2/12 twice over dt^2, divided by N_g^2."""
    q = with_defaults("LQGDesign", design_params or {})["tacho_resolution"]
    n = with_defaults("Plant", plant_params or {})["N_g"]
    return (q / n) ** 2 / (6.0 * SAMPLE_TIME ** 2)


def disturbance_increment_variance(wind_params=None, dt=SAMPLE_TIME):
    """Variance (N m)^2 of the wind torque's change over one sample: the torque law linearized
    about the mean, dT = 2 g V dv, with the gust's increment variance
    ``integral S_v(f) 2 (1 - cos 2 pi f dt) df`` over [f_min, f_max] (Davenport's S_v)."""
    p = with_defaults("Wind", wind_params or {})
    gain = wind_model.Wind(**dict(p, components=1)).torque_gain
    v = p["mean_speed"]

    def density(logf):
        f = math.exp(logf)
        s = wind_model.davenport(f, v, p["turbulence_intensity"], p["length_scale"])
        return s * 2.0 * (1.0 - math.cos(2.0 * math.pi * f * dt)) * f

    lo, hi = math.log(p["f_min"]), math.log(p["f_max"])
    edges = np.linspace(lo, hi, 41)
    from scipy import integrate

    dv2 = sum(integrate.quad(density, edges[i], edges[i + 1], epsabs=0.0, epsrel=1e-8, limit=200)[0]
              for i in range(40))
    return (2.0 * gain * v) ** 2 * dv2


# ------------------------------------------------------------------ the design
def _round(x):
    return float(f"{float(x):.{DIGITS}g}")


def _key(params):
    return json.dumps(params or {}, sort_keys=True)


def design(params=None):
    """The LQG design for ``params`` ({component: {name: SI value}}: LQGDesign, Plant, Wind), as
    plain lists (what an FMU carries): ``states`` (names), ``A`` (rows), ``B``, ``C``, ``L``, ``K``,
    ``N``, and what it was made from (``weights``, ``noise``, ``reduced_model``)."""
    return json.loads(_design(_key(params)))


def closed_loop(params=None, wiring=LQG_WIND, design_params=None):
    """``ClosedLoop`` on ``wiring`` (``LQG_WIND`` by default) whose LQGRateLoop, if it holds one, is
    made here with the design of ``design_params`` (the parameter table's by default): in the
    checkout the cores carry no design of their own."""
    params = params or {}
    cores = {}
    if "LQGRateLoop" in wiring.order:
        cores["LQGRateLoop"] = wiring.core("LQGRateLoop")(design(design_params), **params.get("LQGRateLoop", {}))
    return ClosedLoop(params, wiring=wiring, cores=cores)


PLANT_STATES = ("motor_current_1", "motor_current_2", "motor_angle_1_relative", "motor_angle_2_relative",
                "motor_rate_1", "motor_rate_2", "antenna_rate", "current_error_integral_1",
                "current_error_integral_2")
"""The full plant's states without the antenna angle (components.cores.plant, relative coordinates)."""


def lqr_gain(a, b, q, r):
    """The scalar discrete LQR gain of ``w+ = a w + b u`` for the cost ``sum q w^2 + r u^2``."""
    from scipy.linalg import solve_discrete_are  # SciPy only when a design is made

    x = solve_discrete_are(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))[0, 0]
    return b * x * a / (r + b * x * b)


def weight_ratio_for_gain(gain, plant_params=None):
    """The ratio Q/R for which the LQR gain of the design model is ``gain``: with the closed-loop pole
    p = a - b K, Q/R = K (1 - a p) / (b p) (the scalar DARE solved for its weight)."""
    a, b, _ = reduced_model(plant_params)
    p = a - b * gain
    if not 0.0 < p < a:
        raise LQGDesignError(f"gain {gain!r} puts the design model's pole at {p!r}: not an LQR gain (0 < p < a)")
    return gain * (1.0 - a * p) / (b * p)


@functools.lru_cache(maxsize=32)
def _design(key):
    params = json.loads(key)
    unknown = set(params) - {"LQGDesign", "Plant", "Wind"}
    if unknown:
        raise LQGDesignError(f"unknown component(s) {sorted(unknown)} for the LQG design; allowed: LQGDesign, "
                             f"Plant, Wind")
    d = with_defaults("LQGDesign", params.get("LQGDesign", {}))
    plant_params = params.get("Plant", {})
    wind_params = dict(params.get("Wind", {}), mean_speed=d["design_wind_speed"])
    # the LQR on the design model (the slow mode): the rate
    a, b, b_d = reduced_model(plant_params)
    q, r = d["rate_weight"], d["torque_weight"]
    k_w = lqr_gain(a, b, q, r)
    n_ref = (1.0 - a + b * k_w) / b
    # the Kalman filter on the full model with the disturbance state
    phi, g_u, g_d, rows = plant_model(plant_params)
    p9, gu9, gd9, cy9, _ = _drop_angle(phi, g_u, g_d, rows["motor_rate"])
    n = len(p9)
    a_m = np.zeros((n + 1, n + 1))
    a_m[:n, :n] = p9
    a_m[:n, n] = gd9
    a_m[n, n] = 1.0
    b_m = np.concatenate([gu9, [0.0]])
    c_m = np.concatenate([cy9, [0.0]])
    v = tacho_noise_variance(d, plant_params)
    w_d = disturbance_increment_variance(wind_params)
    if not w_d > 0.0:
        raise LQGDesignError(f"the disturbance state has no process noise (design_wind_speed = "
                             f"{d['design_wind_speed']!r} m/s): the filter would never update it")
    w = np.zeros((n + 1, n + 1))
    w[n, n] = w_d
    from scipy.linalg import solve_discrete_are

    p = solve_discrete_are(a_m.T, c_m[:, None], w, np.array([[v]]))
    gain = p @ c_m / (c_m @ p @ c_m + v)
    # u = N r - K_w (measured-rate estimate) - (b_d / b) d_hat: the disturbance cancelled in steady state
    k = np.concatenate([k_w * cy9, [b_d / b]])
    out = {
        "states": list(PLANT_STATES) + ["disturbance_torque"],
        "A": [[_round(x) for x in row] for row in a_m],
        "B": [_round(x) for x in b_m],
        "C": [_round(x) for x in c_m],
        "L": [_round(x) for x in gain],
        "K": [_round(x) for x in k],
        "N": _round(n_ref),
        "weights": {"rate_weight": q, "torque_weight": r},
        "noise": {"rate_measurement_variance": _round(v), "disturbance_increment_variance": _round(w_d)},
        "reduced_model": {"a": _round(a), "b": _round(b), "b_d": _round(b_d), "lqr_gain": _round(k_w)},
    }
    return json.dumps(out)


def data_module(params=None):
    """The text of the ``_design`` module an LQGRateLoop FMU carries (components.fmu.build)."""
    d = design(params)

    return (f'"""The LQG rate controller design this FMU was built with (antenna-testbed-fmi {__version__}),\n'
            f'computed by components.design.lqg_design from the parameter table at build time."""\n\n'
            f"DESIGN = {d!r}\n").encode()


# ------------------------------------------------------------------ the controllers as state space
def controller_ss(d):
    """The LQG controller, unsaturated: ``x+ = Ac x + Br r + By y``, ``u = Cc x + Dr r + Dy y``."""
    a = np.array(d["A"], dtype=float)
    b = np.array(d["B"], dtype=float)
    c = np.array(d["C"], dtype=float)
    gain = np.array(d["L"], dtype=float)
    k = np.array(d["K"], dtype=float)
    m = np.eye(len(b)) - np.outer(gain, c)
    closed = a - np.outer(b, k)
    return closed @ m, b * d["N"], closed @ gain, -(k @ m), float(d["N"]), -float(k @ gain)


def proportional_ss(params=None):
    """The paper's proportional rate controller (components.cores.rate_loop) in the same form (no state)."""
    rate = RateLoop(**(params or {}))
    return np.zeros((0, 0)), np.zeros(0), np.zeros(0), np.zeros(0), rate.command_gain, -rate.feedback_gain


def controller(kind, params=None):
    """``"lqg"`` (the design of ``params``) or ``"proportional"`` (RateLoop of ``params``) as state space."""
    params = params or {}
    if kind == "lqg":
        return controller_ss(design({c: v for c, v in params.items() if c in ("LQGDesign", "Plant", "Wind")}))
    if kind == "proportional":
        return proportional_ss(params.get("RateLoop"))
    raise LQGDesignError(f"controller {kind!r}; allowed: 'lqg', 'proportional'")


# ------------------------------------------------------------------ closed loops on the full plant
def rate_loop(ctrl, plant_params=None):
    """The rate loop on the full plant (antenna angle dropped): inputs (rate command, disturbance
    torque), outputs (antenna rate, torque command). Returns ``(A, B, C, D, dt)``, B 2 columns, C 2 rows."""
    phi, g_u, g_d, rows = plant_model(plant_params)
    p9, gu9, gd9, cy9, cw9, keep = _drop_angle(phi, g_u, g_d, rows["motor_rate"], rows["antenna_rate"])
    ac, br, by, cc, dr, dy = ctrl
    n, m = len(p9), len(br)
    a = np.zeros((n + m, n + m))
    bm = np.zeros((n + m, 2))
    # u = Cc x + Dr r + Dy cy z
    u_z, u_x = dy * cy9, cc
    a[:n, :n] = p9 + np.outer(gu9, u_z)
    a[:n, n:] = np.outer(gu9, u_x)
    a[n:, :n] = np.outer(by, cy9)
    a[n:, n:] = ac
    bm[:n, 0] = gu9 * dr
    bm[:n, 1] = gd9
    bm[n:, 0] = br
    c = np.zeros((2, n + m))
    d = np.zeros((2, 2))
    c[0, :n] = cw9
    c[1, :n], c[1, n:] = u_z, u_x
    d[1, 0] = dr
    return a, bm, c, d, SAMPLE_TIME


def position_loop(ctrl, params=None):
    """The position loop: the paper's PositionController (PI, feedforward; CPP passing the command, no
    limiter active, ideal encoder) around the rate controller ``ctrl`` and the full plant.

    Inputs (position command rad, disturbance torque N m); outputs (antenna angle, torque command).
    States ``[z (10), controller, I, ff, r_prev]``, as components.design.linear.position_loop_ss.
    """
    params = params or {}
    phi, g_u, g_d, rows = plant_model(params.get("Plant"))
    pos = PositionController(**params.get("PositionController", {}))
    dt, af = pos.dt, pos.ff_pole
    ac, br, by, cc, dr, dy = ctrl
    n, m = N_STATE, len(br)
    i_i, i_f, i_r = n + m, n + m + 1, n + m + 2
    size = n + m + 3
    cy, cth = rows["motor_rate"], rows["encoder"]
    w_s, w_r = linear.position_rate_command(pos, cth, size, (i_i, i_f, i_r))
    # u = Cc x + Dr w_c + Dy cy z
    u_s = dr * w_s
    u_s[:n] += dy * cy
    u_s[n:n + m] += cc
    u_r = dr * w_r
    a = np.zeros((size, size))
    b = np.zeros((size, 2))
    a[:n, :n] = phi
    a[:n] += np.outer(g_u, u_s)
    b[:n, 0] = g_u * u_r
    b[:n, 1] = g_d
    a[n:n + m] += np.outer(br, w_s)
    a[n:n + m, :n] += np.outer(by, cy)
    a[n:n + m, n:n + m] += ac
    b[n:n + m, 0] = br * w_r
    linear.position_controller_states(a, b[:, 0], n, (i_i, i_f, i_r), cth, af, dt)
    c = np.zeros((2, size))
    d = np.zeros((2, 2))
    c[0, :n] = cth
    c[1] = u_s
    d[1, 0] = u_r
    return a, b, c, d, dt


def siso(ss, output=0, input=0):
    """One channel of a state-space model, in the form components.design.linear's functions take."""
    a, b, c, d, dt = ss
    return a, b[:, [input]], c[[output], :], d[[output]][:, [input]], dt


# ------------------------------------------------------------------ loop gains and margins
def _tf(a, b, c, d, z):
    """c (zI - a)^-1 b + d at each z (complex array); a may have no states."""
    z = np.atleast_1d(z)
    if a.shape[0] == 0:
        return np.full(z.shape, complex(d))
    eye = np.eye(a.shape[0])
    m = z[:, None, None] * eye - a
    x = np.linalg.solve(m, np.broadcast_to(b.astype(complex)[:, None], (z.size, a.shape[0], 1)))
    return x[:, :, 0] @ c + d


def loop_gain(ctrl, freqs_hz, loop="rate", params=None):
    """The loop gain broken at the plant input (the torque command), at ``freqs_hz``: the plant from
    torque command to its outputs, then the controllers back to the torque, with the sign that makes
    ``1 + L`` the return difference. ``loop="rate"``: the rate controller alone (rate command 0);
    ``loop="position"``: with the PositionController closed around it (position command 0)."""
    params = params or {}
    phi, g_u, _, rows = plant_model(params.get("Plant"))
    dt = SAMPLE_TIME
    z = np.exp(2j * np.pi * np.asarray(freqs_hz, dtype=float) * dt)
    ac, br, by, cc, dr, dy = ctrl
    p_rate = _tf(phi, g_u, rows["motor_rate"], 0.0, z)
    h_y = _tf(ac, by, cc, dy, z)                       # measured rate -> torque
    if loop == "rate":
        return -h_y * p_rate
    if loop != "position":
        raise LQGDesignError(f"loop = {loop!r}; allowed: 'rate', 'position'")
    pos = PositionController(**params.get("PositionController", {})).p
    p_angle = _tf(phi, g_u, rows["encoder"], 0.0, z)
    h_pc = -pos["k_p"] - pos["k_i"] * dt / (z - 1.0)   # encoder -> rate command (position command 0)
    h_r = _tf(ac, br, cc, dr, z)                       # rate command -> torque
    return -(h_y * p_rate + h_r * h_pc * p_angle)


def margins(ctrl, loop="rate", params=None, f_lo=0.01):
    """Gain and phase margins of ``loop_gain`` from ``f_lo`` to the Nyquist frequency: the smallest
    of each kind, with the frequency where it is taken:

    * ``gain_margin_db``: by how much the loop gain may grow (at a phase crossover with |L| < 1);
    * ``gain_reduction_margin_db``: by how much it may shrink (at a phase crossover with |L| > 1: the
      position loop's PI and the plant's integrator give -180 deg at low frequencies);
    * ``phase_margin_deg``: 180 deg + the phase of L where |L| = 1.

    ``inf`` (frequency nan) when the curve never crosses."""
    from scipy.optimize import brentq

    nyq = 0.5 / SAMPLE_TIME
    f = np.concatenate([np.geomspace(f_lo, nyq * 0.999, 6000), [nyq]])
    g = loop_gain(ctrl, f, loop, params)
    out = {"gain_margin_db": math.inf, "gain_margin_hz": math.nan,
           "gain_reduction_margin_db": math.inf, "gain_reduction_margin_hz": math.nan,
           "phase_margin_deg": math.inf, "phase_margin_hz": math.nan}

    def phase_crossing(f0, val):
        if val.real >= 0.0:
            return
        level = -20.0 * math.log10(abs(val))
        key = "gain_margin" if level > 0.0 else "gain_reduction_margin"
        if abs(level) < out[key + "_db"]:
            out[key + "_db"], out[key + "_hz"] = abs(level), f0

    im = g.imag
    for i in range(len(f) - 2):
        if im[i] * im[i + 1] < 0.0:
            f0 = brentq(lambda x: loop_gain(ctrl, [x], loop, params)[0].imag, f[i], f[i + 1], xtol=1e-12)
            phase_crossing(f0, loop_gain(ctrl, [f0], loop, params)[0])
    phase_crossing(nyq, g[-1])              # the loop gain is real at the Nyquist frequency
    mag = np.abs(g) - 1.0
    for i in range(len(f) - 1):
        if mag[i] * mag[i + 1] < 0.0:
            f0 = brentq(lambda x: abs(loop_gain(ctrl, [x], loop, params)[0]) - 1.0, f[i], f[i + 1], xtol=1e-12)
            pm = 180.0 + math.degrees(np.angle(loop_gain(ctrl, [f0], loop, params)[0]))
            pm = (pm + 180.0) % 360.0 - 180.0
            if abs(pm) < abs(out["phase_margin_deg"]):
                out["phase_margin_deg"], out["phase_margin_hz"] = pm, f0
    return out


def reduction_error(plant_params=None, freqs_hz=None):
    """Largest relative error of the design model's responses (torque and disturbance to measured rate)
    against the full model's, over ``freqs_hz`` (default 0.01 Hz to the Nyquist frequency):
    ``{"torque": (error, at Hz), "disturbance": (error, at Hz)}``."""
    a, b, b_d = reduced_model(plant_params)
    phi, g_u, g_d, rows = plant_model(plant_params)
    p9, gu9, gd9, cy9, _ = _drop_angle(phi, g_u, g_d, rows["motor_rate"])
    f = np.geomspace(0.01, 0.5 / SAMPLE_TIME, 2000) if freqs_hz is None else np.asarray(freqs_hz, dtype=float)
    z = np.exp(2j * np.pi * f * SAMPLE_TIME)
    out = {}
    for name, col, gain in (("torque", gu9, b), ("disturbance", gd9, b_d)):
        full = _tf(p9, col, cy9, 0.0, z)
        reduced = gain / (z - a)
        err = np.abs(reduced / full - 1.0)
        i = int(np.argmax(err))
        out[name] = (float(err[i]), float(f[i]))
    return out


def summary(params=None):
    """The design's numbers: gains, poles, bandwidths and margins of the LQG and proportional loops."""
    params = params or {}
    d = design({c: v for c, v in params.items() if c in ("LQGDesign", "Plant", "Wind")})
    out = {"design": d, "reduced_model": dict(zip(("a", "b", "b_d"), reduced_model(params.get("Plant")))),
           "reduction_error": reduction_error(params.get("Plant"))}
    noff = {c: dict(v) for c, v in params.items()}
    noff.setdefault("PositionController", {})["k_ff"] = 0.0
    for kind in ("proportional", "lqg"):
        ctrl = controller(kind, params)
        rl, pl, pl_noff = rate_loop(ctrl, params.get("Plant")), position_loop(ctrl, params), position_loop(ctrl, noff)
        out[kind] = {
            "rate_loop_poles": np.linalg.eigvals(rl[0]),
            "position_loop_poles": np.linalg.eigvals(pl[0]),
            "rate_loop_dc_gain": linear.dc_gain(siso(rl)),
            "rate_loop_bandwidth_hz": linear.bandwidth(siso(rl)),
            "rate_loop_gain_at_nyquist_db": 20.0 * math.log10(abs(linear.freq_response(siso(rl), [100.0])[0])
                                                              / abs(linear.dc_gain(siso(rl)))),
            "position_loop_bandwidth_ff_hz": linear.bandwidth(siso(pl)),
            "position_loop_bandwidth_noff_hz": linear.bandwidth(siso(pl_noff)),
            "rate_margins": margins(ctrl, "rate", params),
            "position_margins": margins(ctrl, "position", params),
        }
    return out


if __name__ == "__main__":
    s = summary()
    print(json.dumps(s["design"], indent=1))
    print("reduced model", s["reduced_model"], "error", s["reduction_error"])
    for kind in ("proportional", "lqg"):
        r = s[kind]
        print(f"{kind}: rate-loop radius {np.max(np.abs(r['rate_loop_poles'])):.4f}, dc {r['rate_loop_dc_gain']:.12f}, "
              f"bw {r['rate_loop_bandwidth_hz']:.4g} Hz, |G(100 Hz)| {r['rate_loop_gain_at_nyquist_db']:.2f} dB; "
              f"position bw ff {r['position_loop_bandwidth_ff_hz']:.4g} Hz, no ff {r['position_loop_bandwidth_noff_hz']:.4g} Hz, "
              f"radius {np.max(np.abs(r['position_loop_poles'])):.6f}")
        print("   rate margins", r["rate_margins"])
        print("   position margins", r["position_margins"])
