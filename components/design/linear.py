"""The linearized model of the sampled (5 ms) loop: analysis only, not packed into the FMUs.

Built from the same parameter table and the same plant matrices as the
simulation (``Plant._matrices``), in the preloaded contact mode of the
countertorque: motor 1 pushes negative and motor 2 positive, so mesh 1 is in
mode -1 and mesh 2 in mode +1 (``_matrices(-1, 1)``). The plant is discretized
exactly with a zero-order hold over the 5 ms sample time. Small-signal
assumptions: no limiter active (amplifier current limit, rate and acceleration
limits, integral clamp), the command preprocessor passing the command
unaltered (it does so exactly for commands within the limits), an ideal
encoder, both meshes staying in contact (countertorque_ratio > 0, loads small
enough that the Backlash mode-2 countertorque is on its flat part). The
countertorque, the affine bias column of the plant (its fourth input, the
constant 1) and the disturbance torque then drop out: each motor gets half of
the torque command, ``i_c = (T_c / 2) / k_t``.

Plant coordinates. The plant state ``x`` of ``components.cores.plant`` is
transformed to ``z = [i_1, i_2, th_m1 - N_g th_a, th_m2 - N_g th_a, w_m1, w_m2,
th_a, w_a, q_1, q_2]`` (motor angles relative to the antenna; every other
state unchanged). In these coordinates the antenna angle ``th_a`` drives
nothing but itself: the rate loop (position open) has a rigid-body pole at
z = 1 that its output cannot see, and ``rate_loop_ss`` drops that state, so its
DC gain and spectral radius are those of the observable loop.

Timing, as ``components.cores.loop.ClosedLoop.step``: at sample k the plant outputs
are read from the state before the step, ``y[k] = C x[k]``; the controllers
compute this sample's outputs from this sample's inputs (direct feedthrough);
then every state advances, and the plant input of sample k acts over
[k dt, (k+1) dt]. The models below are ``x[k+1] = A x[k] + B u[k]``,
``y[k] = C x[k] + D u[k]`` with D = 0: the transfer function
``C (zI - A)^-1 B`` includes the one-sample delay of reading the plant before
its step, and equals the ratio of the recorded output to the command at the
same sample index in a ClosedLoop run.

Jacobi coupling (``orchestrator/engine/master/``, ``jacobi``): the master reads
every output at sample k, with the inputs still those of sample k-1, and the
FMU's state already advanced to k. For a stateless feedthrough FMU (RateLoop,
Backlash in the small-signal regime) that is its output of sample k-1: one
sample of delay. For the PositionController, whose output getter combines the
held inputs with the advanced state, the value read is
``k_p e[k-1] + k_i I[k] + k_ff a ff[k]`` (the held command equals the
backward-difference memory, so the command rate read is 0):
``jacobi_position_loop_ss`` models exactly that (``pc_output="fmu"``), or a
plain one-sample delay of the whole output (``pc_output="delay"``).

The loop's structure comes from ``components.cores.wiring``: which plant output closes
the rate loop and which the position loop, which links a small-signal model keeps,
and how many samples of delay a Jacobi master puts in each loop (one per
feedthrough component on it). The matrices below are written for that structure;
``_structure`` checks the wiring still has it and names the difference if not.

    python -m antenna_testbed.components.design.linear      # bandwidths and Jacobi numbers of the defaults
"""

import math

import numpy as np

from ..cores.backlash import Backlash
from ..cores.parameters import SAMPLE_TIME
from ..cores.plant import N_STATE, TA, TM1, TM2, WA, WM1, WM2, Plant
from ..cores.position import PositionController
from ..cores.rate_loop import RateLoop
from ..cores.wiring import RATE_LOOP, TESTBED

CONTACT_MODE = (-1, 1)
"""Contact mode of the preloaded meshes (motor 1 pushes negative, motor 2 positive)."""


class LinearModelError(ValueError):
    """A linear model that cannot be formed or evaluated as asked."""


EXPECTED = {
    "rate feedback": "motor_rate",            # Plant output read as RateLoop.rate_feedback
    "position feedback": "encoder_position",  # Plant output read as PositionController.encoder_position
    "rate-loop delays": 2,                    # Jacobi: RateLoop, Backlash
    "position-loop delays": 3,                # Jacobi: PositionController, RateLoop, Backlash
}


def _structure():
    """The wiring's facts the matrices rely on (``EXPECTED``); LinearModelError if they differ."""
    got = {
        "rate feedback": TESTBED.source("RateLoop", "rate_feedback").output,
        "position feedback": TESTBED.source("PositionController", "encoder_position").output,
        "rate-loop delays": RATE_LOOP.jacobi_delays("Plant", "Plant"),
        "position-loop delays": 1 + TESTBED.jacobi_delays("PositionController", "Plant"),
    }
    differ = {k: v for k, v in got.items() if v != EXPECTED[k]}
    if differ:
        raise LinearModelError("the linear model is written for another loop: " + ", ".join(
            f"{k} is {v!r} in components.cores.wiring, the matrices assume {EXPECTED[k]!r}" for k, v in differ.items()))
    return got


STRUCTURE = _structure()


# ------------------------------------------------------------------ building blocks
def _cores(params):
    params = params or {}
    unknown = set(params) - set(TESTBED.order)
    if unknown:
        raise LinearModelError(f"unknown component(s) {sorted(unknown)}; allowed: {', '.join(TESTBED.order)}")
    plant = Plant(**params.get("Plant", {}))
    rate = RateLoop(**params.get("RateLoop", {}))
    position = PositionController(**params.get("PositionController", {}))
    Backlash(**params.get("Backlash", {}))  # checks its parameters; it drops out of the small-signal model
    return plant, rate, position


def plant_discrete(params=None, dt=SAMPLE_TIME):
    """Exact ZOH plant of the preloaded mode in the relative coordinates z.

    Returns ``(Phi, Gamma, c_motor_rate)``: ``z[k+1] = Phi z[k] + Gamma T_c[k]`` with
    T_c the total torque command (N m, motor side, split equally between the
    motors), and the row giving the plant output ``motor_rate`` (rad/s).
    """
    plant = params if isinstance(params, Plant) else _cores(params)[0]
    p = plant.p
    n, kt = p["N_g"], p["k_t"]
    a, b = plant._matrices(*CONTACT_MODE)
    a = np.array(a, dtype=float)
    b = np.array(b, dtype=float)[:, :2]              # i_c1, i_c2 (drop T_d and the bias)
    t = np.eye(N_STATE)
    t[TM1, TA] = t[TM2, TA] = -n
    ti = np.linalg.inv(t)
    az, bz = t @ a @ ti, t @ b
    big = np.zeros((N_STATE + 2, N_STATE + 2))
    big[:N_STATE, :N_STATE] = az * dt
    big[:N_STATE, N_STATE:] = bz * dt
    from scipy.linalg import expm  # SciPy (a third of a second to import) only when a model is made

    e = expm(big)
    phi = e[:N_STATE, :N_STATE]
    gamma = e[:N_STATE, N_STATE:] @ np.array([0.5, 0.5]) / kt
    c_rate = np.zeros(N_STATE)
    c_rate[WM1] = c_rate[WM2] = 0.5 / n
    return phi, gamma, c_rate


def _unit_row(i, n=N_STATE):
    r = np.zeros(n)
    r[i] = 1.0
    return r


def _reduce(phi, gamma, c_rate):
    """Drop th_a (its column of Phi is the unit vector: it drives nothing else)."""
    col = phi[:, TA].copy()
    col[TA] -= 1.0
    if np.max(np.abs(col)) > 1e-9 * max(1.0, float(np.max(np.abs(phi)))):
        raise LinearModelError("the antenna angle is not decoupled in the relative coordinates")
    keep = [i for i in range(N_STATE) if i != TA]
    return phi[np.ix_(keep, keep)], gamma[keep], c_rate[keep], keep


# ------------------------------------------------------------------ closed loops
def rate_loop_ss(params=None):
    """Rate loop, position loop open: rate_command (rad/s) -> antenna_rate (rad/s).

    ``T_c[k] = K_c w_c[k] - K_f motor_rate[k]`` (``RateLoop.command_gain`` and
    ``feedback_gain``), all read at sample k before the plant step (see the module
    docstring for the timing). The antenna angle,
    which this output cannot see (a pole at z = 1), is dropped: 9 states
    ``[i_1, i_2, th_m1 - N_g th_a, th_m2 - N_g th_a, w_m1, w_m2, w_a, q_1, q_2]``.

    Returns ``(A, B, C, D, dt)`` with B a column, C a row, D a 1x1 zero.
    """
    plant, rate, _ = _cores(params)
    phi, gamma, c_rate = plant_discrete(plant)
    phi, gamma, c_rate, keep = _reduce(phi, gamma, c_rate)
    kc, kf = rate.command_gain, rate.feedback_gain
    a = phi - kf * np.outer(gamma, c_rate)
    b = (kc * gamma)[:, None]
    c = _unit_row(keep.index(WA), len(keep))[None, :]
    return a, b, c, np.zeros((1, 1)), plant.dt


def position_rate_command(pos, y_row, size, idx):
    """The PositionController's rate command at a sample, ``w_c = w_s . s + w_r r`` (``s`` the
    whole state, ``r`` the command, the CPP passing it, no limiter acting): ``(w_s, w_r)``.

    ``y_row`` is the encoder's row on the plant states (None: the caller enters the position
    otherwise), ``idx`` = (I, ff, r_prev) the controller's states in ``s`` of length ``size``."""
    p, dt, af = pos.p, pos.dt, pos.ff_pole
    kp, ki, kff = p["k_p"], p["k_i"], p["k_ff"]
    iI, iF, iR = idx
    w_s = np.zeros(size)
    if y_row is not None:
        w_s[:len(y_row)] = -kp * y_row
    w_s[iI] = ki
    w_s[iF] = kff * af
    w_s[iR] = -kff * (1.0 - af) / dt
    return w_s, kp + kff * (1.0 - af) / dt


def position_controller_states(a, b, n, idx, cy, af, dt):
    """PositionController states in rows ``idx`` = (I, ff, r_prev) of (a, b), advanced with r[k], y[k]:
    ``I+ = I + dt (r - y)``, ``ff+ = a ff + (1 - a)(r - r_prev)/dt``, ``r_prev+ = r``. ``b`` is the
    command's column (a 1-D view), ``cy`` the encoder's row on the first ``n`` states."""
    iI, iF, iR = idx
    a[iI, :n] = -dt * cy
    a[iI, iI] = 1.0
    b[iI] = dt
    a[iF, iF] = af
    a[iF, iR] = -(1.0 - af) / dt
    b[iF] = (1.0 - af) / dt
    b[iR] = 1.0


def position_loop_ss(params=None):
    """Position loop: position_command (rad) -> antenna_position (rad).

    States ``[z (10 plant states), I, ff, r_prev]``: the PI integral (rad s), the
    low-pass feedforward rate of the last sample (rad/s), and the last command
    (rad). At sample k, with y = th_a (ideal encoder) and the CPP passing r:

        e = r - y,  v = (r - r_prev) / dt,  ff_k = a ff + (1 - a) v
        w_c = k_p e + k_i I + k_ff ff_k,   T_c = K_c w_c - K_f motor_rate
        z+ = Phi z + Gamma T_c,  I+ = I + dt e,  ff+ = ff_k,  r_prev+ = r

    with ``a = exp(-dt / tau_ff)`` (0 if tau_ff = 0). Returns ``(A, B, C, D, dt)``.
    """
    plant, rate, pos = _cores(params)
    phi, gamma, c_rate = plant_discrete(plant)
    dt, af = pos.dt, pos.ff_pole
    kc, kf = rate.command_gain, rate.feedback_gain
    n = N_STATE
    iI, iF, iR = n, n + 1, n + 2
    m = n + 3
    cy = _unit_row(TA)
    w_x, w_r = position_rate_command(pos, cy, m, (iI, iF, iR))
    # T_c = K_c w_c - K_f c_rate z
    t_x = kc * w_x
    t_x[:n] -= kf * c_rate
    t_r = kc * w_r
    a = np.zeros((m, m))
    b = np.zeros(m)
    a[:n, :n] = phi
    a[:n] += np.outer(gamma, t_x)
    b[:n] = gamma * t_r
    position_controller_states(a, b, n, (iI, iF, iR), cy, af, dt)
    c = np.zeros((1, m))
    c[0, TA] = 1.0
    return a, b[:, None], c, np.zeros((1, 1)), dt


# ------------------------------------------------------------------ frequency response
def freq_response(ss, freqs_hz):
    """Complex gains ``C (zI - A)^-1 B + D`` at ``z = exp(j 2 pi f dt)``, f in Hz.

    ``ss`` is ``(A, B, C, D, dt)`` of a single-input single-output model. Returns an
    array shaped like ``freqs_hz``.
    """
    a, b, c, d, dt = ss
    f = np.asarray(freqs_hz, dtype=float)
    flat = f.ravel()
    n = a.shape[0]
    out = np.empty(flat.size, dtype=complex)
    eye = np.eye(n)
    chunk = 1000
    for s in range(0, flat.size, chunk):
        z = np.exp(2j * np.pi * flat[s:s + chunk] * dt)
        m = z[:, None, None] * eye - a
        rhs = np.broadcast_to(b.astype(complex), (z.size, n, 1))
        x = np.linalg.solve(m, rhs)
        out[s:s + chunk] = (c @ x)[:, 0, 0] + d[0, 0]
    return out.reshape(f.shape)


def dc_gain(ss):
    """Gain at z = 1."""
    return freq_response(ss, [0.0])[0].real


def bandwidth(ss, dbdrop=-3.0, grid_hz=0.005):
    """Bandwidth (Hz): the first frequency where |G| falls ``dbdrop`` dB below |G(0)|.

    ``dbdrop`` is -3 dB by default, as ``orchestrator.studies.analysis.bandwidth_hz``
    (docs/PAPER_NOTES.md: the first frequency at which the closed-loop magnitude falls 3 dB
    below its low-frequency value); ``20 log10(1/sqrt(2))`` is the half-power
    point exactly. The magnitude is scanned on a grid of ``grid_hz`` steps up to
    the Nyquist frequency 1 / (2 dt) and the first crossing refined by root
    finding between its bracketing grid points. Returns nan if the magnitude
    never falls that low below Nyquist.
    """
    if not (math.isfinite(dbdrop) and dbdrop < 0.0):
        raise LinearModelError(f"dbdrop = {dbdrop!r}; allowed: a negative finite number of dB")
    level = 10.0 ** (dbdrop / 20.0)
    dt = ss[4]
    nyq = 0.5 / dt
    g0 = abs(dc_gain(ss))
    if not g0 > 0.0:
        raise LinearModelError(f"DC gain {g0!r} is not positive: no bandwidth relative to it")
    f = np.linspace(0.0, nyq, int(round(nyq / grid_hz)) + 1)
    mag = np.abs(freq_response(ss, f)) / g0 - level
    below = np.nonzero(mag < 0.0)[0]
    if below.size == 0:
        return math.nan
    i = below[0]
    g = lambda x: abs(freq_response(ss, [x])[0]) / g0 - level
    from scipy.optimize import brentq  # SciPy only when a bandwidth is computed

    return brentq(g, f[i - 1], f[i], xtol=1e-10)


# ------------------------------------------------------------------ Jacobi coupling
def spectral_radius(a):
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def jacobi_rate_loop_ss(k_rate=None, params=None, delays=STRUCTURE["rate-loop delays"]):
    """Rate loop with ``delays`` samples of delay between the plant output and its input.

    Under the Jacobi master each feedthrough FMU in the loop (RateLoop, Backlash)
    passes on the value it computed from the previous sample's inputs:
    ``T_plant[k] = K_c w_c[k - delays] - K_f motor_rate[k - delays]``. States: the 9
    reduced plant states, then the ``delays`` torque values in flight (newest first).
    ``k_rate`` overrides RateLoop.k_rate. Returns ``(A, B, C, D, dt)``.
    """
    params = _with_k_rate(params, k_rate)
    a0, b0, c0, d0, dt = rate_loop_ss(params)
    if delays == 0:
        return a0, b0, c0, d0, dt
    if delays < 0 or int(delays) != delays:
        raise LinearModelError(f"delays = {delays!r}; allowed: 0, 1, 2, ...")
    plant, rate, _ = _cores(params)
    phi, gamma, c_rate, keep = _reduce(*plant_discrete(plant))
    kc, kf = rate.command_gain, rate.feedback_gain
    n, d = phi.shape[0], int(delays)
    a = np.zeros((n + d, n + d))
    b = np.zeros(n + d)
    a[:n, :n] = phi
    a[:n, n + d - 1] = gamma                 # the oldest torque in flight acts on the plant
    a[n, :n] = -kf * c_rate                  # the newest: computed from this sample's reading
    b[n] = kc
    for j in range(1, d):
        a[n + j, n + j - 1] = 1.0
    c = np.zeros((1, n + d))
    c[0, keep.index(WA)] = 1.0
    return a, b[:, None], c, np.zeros((1, 1)), dt


def jacobi_rate_loop_poles(k_rate=None, params=None, delays=STRUCTURE["rate-loop delays"]):
    """Closed-loop eigenvalues of the Jacobi-coupled rate loop (see jacobi_rate_loop_ss)."""
    return np.linalg.eigvals(jacobi_rate_loop_ss(k_rate, params, delays)[0])


def jacobi_rate_loop_radius(k_rate=None, params=None, delays=STRUCTURE["rate-loop delays"]):
    """Spectral radius of the Jacobi-coupled rate loop (< 1: stable)."""
    return float(np.max(np.abs(jacobi_rate_loop_poles(k_rate, params, delays))))


def jacobi_position_loop_ss(k_rate=None, params=None, pc_output="fmu"):
    """Position loop under the Jacobi master: position_command (rad) -> antenna_position (rad).

    Values read at sample k (inputs held from k-1, states advanced to k):
    plant outputs ``y[k] = th_a``, ``m[k] = motor_rate`` (no feedthrough, no delay);
    PositionController ``u[k]``; RateLoop ``t[k] = K (u[k-1] - m[k-1])``; the plant is
    driven over [k, k+1] by the Backlash output ``t[k-1] / 2`` per motor.

    ``pc_output="fmu"`` (what components/slaves does): ``u[k] = k_p e[k-1] + k_i I[k]
    + k_ff a ff[k]``, the getter's combination of held inputs and advanced state
    (the backward difference of the held command is 0). ``pc_output="delay"``: the
    whole Gauss-Seidel output one sample late, ``u[k] = u_gs[k-1]``.

    States ``[z (10), I, ff, r_prev, e_held, u_held, t, t_old]``; unused ones stay 0.
    """
    if pc_output not in ("fmu", "delay"):
        raise LinearModelError(f"pc_output = {pc_output!r}; allowed: 'fmu', 'delay'")
    params = _with_k_rate(params, k_rate)
    plant, rate, pos = _cores(params)
    phi, gamma, c_rate = plant_discrete(plant)
    p, dt, af = pos.p, pos.dt, pos.ff_pole
    kp, ki, kff = p["k_p"], p["k_i"], p["k_ff"]
    kc, kf = rate.command_gain, rate.feedback_gain
    n = N_STATE
    iI, iF, iR, iE, iU, iT, iTo = range(n, n + 7)
    m = n + 7
    cy = _unit_row(TA)
    a = np.zeros((m, m))
    b = np.zeros(m)
    # plant: driven by the torque computed two samples ago
    a[:n, :n] = phi
    a[:n, iTo] = gamma
    a[iTo, iT] = 1.0
    # PositionController state, advanced with the inputs of this sample (r[k], y[k])
    position_controller_states(a, b, n, (iI, iF, iR), cy, af, dt)
    # the rate command read at this sample, as a row over the state (and r)
    u_row = np.zeros(m)
    if pc_output == "fmu":
        u_row[iE] = kp
        u_row[iI] = ki
        u_row[iF] = kff * af
        a[iE, :n] = -cy                      # e_held[k+1] = r[k] - y[k]
        b[iE] = 1.0
    else:
        # u_gs[k] = k_p (r - y) + k_i I + k_ff (a ff + (1-a)(r - r_prev)/dt), held one sample
        a[iU, :n] = -kp * cy
        a[iU, iI] = ki
        a[iU, iF] = kff * af
        a[iU, iR] = -kff * (1.0 - af) / dt
        b[iU] = kp + kff * (1.0 - af) / dt
        u_row[iU] = 1.0
    # RateLoop output of the next sample: K_c u[k] - K_f m[k]
    a[iT] = kc * u_row
    a[iT, :n] -= kf * c_rate
    c = np.zeros((1, m))
    c[0, TA] = 1.0
    return a, b[:, None], c, np.zeros((1, 1)), dt


def jacobi_position_loop_radius(k_rate=None, params=None, pc_output="fmu"):
    """Spectral radius of the Jacobi-coupled position loop (< 1: stable)."""
    return spectral_radius(jacobi_position_loop_ss(k_rate, params, pc_output)[0])


def jacobi_stability_limit(params=None, delays=STRUCTURE["rate-loop delays"], loop="rate", pc_output="fmu", lo=0.1, hi=None, tol=1e-6):
    """Largest k_rate for which the Jacobi-coupled loop is stable (spectral radius < 1).

    ``loop="rate"``: the rate loop with ``delays`` feedthrough delays; ``loop="position"``:
    the whole position loop (``pc_output`` as in jacobi_position_loop_ss). Bisection on
    the spectral radius between ``lo``, which must be stable (the position loop is
    not at very small k_rate), and ``hi`` (default: the first doubling of ``lo`` that
    is unstable). The limit found is the first instability above ``lo``.
    """
    if loop == "rate":
        radius = lambda kr: jacobi_rate_loop_radius(kr, params, delays)
    elif loop == "position":
        radius = lambda kr: jacobi_position_loop_radius(kr, params, pc_output)
    else:
        raise LinearModelError(f"loop = {loop!r}; allowed: 'rate', 'position'")
    if not radius(lo) < 1.0:
        raise LinearModelError(f"the Jacobi-coupled {loop} loop is unstable already at k_rate = {lo}")
    if hi is None:
        hi = 2.0 * lo
        while radius(hi) < 1.0:
            lo, hi = hi, 2.0 * hi
            if hi > 1e4:
                return math.inf
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        if radius(mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def _with_k_rate(params, k_rate):
    params = {c: dict(v) for c, v in (params or {}).items()}
    if k_rate is not None:
        params.setdefault("RateLoop", {})["k_rate"] = k_rate
    return params


def summary(params=None):
    """The numbers of the defaults (or ``params``): bandwidths and Jacobi stability."""
    params = params or {}
    noff = {c: dict(v) for c, v in params.items()}
    noff.setdefault("PositionController", {})["k_ff"] = 0.0
    return {
        "rate_loop_bandwidth_hz": bandwidth(rate_loop_ss(params)),
        "position_loop_bandwidth_ff_hz": bandwidth(position_loop_ss(params)),
        "position_loop_bandwidth_noff_hz": bandwidth(position_loop_ss(noff)),
        "jacobi_rate_loop_k_rate_limit": jacobi_stability_limit(params),
        "jacobi_position_loop_k_rate_limit": jacobi_stability_limit(params, loop="position"),
    }


if __name__ == "__main__":
    for key, value in summary().items():
        print(f"{key} = {value:.4g}")
    for kr in (1.2, 0.6, 0.3):
        top = np.sort(np.abs(np.linalg.eigvals(jacobi_position_loop_ss(kr)[0])))[::-1][:4]
        print(f"k_rate = {kr}: Jacobi rate-loop radius {jacobi_rate_loop_radius(kr):.4f}, "
              f"position-loop radius {top[0]:.5f} (largest |poles| {', '.join(f'{v:.4f}' for v in top)})")
