"""Amplifier, two azimuth motors, reducers, bull gear with backlash, antenna, encoder.

State (SI): ``x = [i_1, i_2, th_m1, th_m2, w_m1, w_m2, th_a, w_a, q_1, q_2]``: motor
currents (A), motor shaft angles and rates (rad, rad/s), antenna angle and rate,
and the integrals of the amplifiers' current errors (A s).

    u_a         = k_ip (i_c - i) + k_ii q,   dq/dt = i_c - i  the amplifier: PI current feedback
    L_a di/dt   = u_a - R_a i - k_b w_m                        Eq. (1)
    J_m dw_m/dt = k_t i - d_m w_m - T_g / N_g               Eqs. (2)-(3)
    J_a dw_a/dt = T_g1 + T_g2 - d_a w_a + T_d
    T_g = k_g dz(delta) + c_g d(delta)/dt  in contact, 0 in the gap,  delta = th_m / N_g - th_a

``dz`` is the backlash dead zone of half-width backlash/2. Between contact
changes the plant is linear, so each 5 ms step is taken with the exact
zero-order-hold solution of the current contact mode. When a check on a grid
inside the step shows a mesh opening or closing, the step is redone in
``substeps`` exact sub-steps, with the contact mode set anew at each.

``advance(..., h)`` takes a communication step of any length, as the FMU does. The
state is always the exact solution from the last *base*: the last 5 ms grid point
(counted from the start), or the instant the inputs last changed. A step that ends
between grid points computes the state there from the base; a step that reaches a
grid point with the inputs held since the previous one takes the 5 ms step above
from it. So a run at a 1 ms (or any) communication step gives, at every 5 ms
point, the very numbers of a 5 ms run, as long as the inputs change only at the
5 ms points, which is what the sampled controllers do.
"""

import math

from ._linalg import dot, zoh
from .clock import time_tolerance
from .parameters import SAMPLE_TIME, with_defaults

N_STATE = 10
I1, I2, TM1, TM2, WM1, WM2, TA, WA, Q1, Q2 = range(N_STATE)
_CHECK_POINTS = 5  # points of the step (end included) at which the contact mode is checked

OUTPUTS = ("encoder_position", "antenna_position", "antenna_rate", "antenna_acceleration", "motor_rate",
           "motor_position_1", "motor_position_2", "motor_current_1", "motor_current_2",
           "mesh_torque_1", "mesh_torque_2")
"""Names of the outputs, in the order of ``Plant.output_values()``."""

_SHARED = {}      # parameter values -> discretized matrices and compiled kernels
_SHARED_MAX = 32  # parameter sets kept (a sweep over plant parameters makes many)
_ODD_MAX = 64     # discretizations kept for step lengths off the sub-step grid


def _shared_cache(p):
    """The cache of matrices and kernels for one set of parameter values, shared by every
    Plant with those values (they depend on nothing else)."""
    key = tuple(sorted(p.items()))
    cache = _SHARED.get(key)
    if cache is None:
        if len(_SHARED) >= _SHARED_MAX:
            del _SHARED[next(iter(_SHARED))]
        cache = _SHARED[key] = {}
    return cache


class _NotCompilable(Exception):
    pass


def quantize(theta, resolution):
    """Encoder reading: ``theta`` rounded to the nearest multiple of ``resolution`` (0 = ideal)."""
    if resolution <= 0.0:
        return theta
    return resolution * math.floor(theta / resolution + 0.5)


class Plant:
    """The continuous drive train, stepped with a zero-order hold on its inputs.

    Inputs per step: the two motor torque commands (N m, motor side) and an
    optional disturbance torque on the antenna (N m). Currents are commanded as
    torque / k_t, limited to +-T_max / k_t by the amplifier.
    """

    INPUTS = ("torque_command_1", "torque_command_2", "disturbance_torque")
    OUTPUTS = OUTPUTS
    FEEDTHROUGH = False         # the outputs describe the state: none depends on an input

    def __init__(self, **params):
        p = with_defaults("Plant", params)
        self.p = p
        self.dt = SAMPLE_TIME
        self._cache = _shared_cache(p)
        self._setup_fast_path()
        self.reset()

    def __getstate__(self):
        # the compiled kernels cannot be pickled; they are shared and rebuilt on demand
        state = dict(self.__dict__)
        for key in ("_cache", "_full", "_sub"):
            state.pop(key, None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._cache = _shared_cache(self.p)
        self._setup_fast_path()

    # ------------------------------------------------------------- set-up
    def reset(self):
        """Rest at zero, each pinion touching the bull gear on the side its countertorque loads."""
        b = 0.5 * self.p["backlash"]
        n = self.p["N_g"]
        self.x = [0.0] * N_STATE
        self.x[TM1] = -b * n
        self.x[TM2] = +b * n
        self.time = 0.0
        self._base = (list(self.x), 0.0)   # advance(): the state and time its state is computed from
        self._held = None                  # advance(): the inputs held since the base
        self._disturbance = 0.0            # the disturbance torque of the last step (for the acceleration)

    def _matrices(self, s1, s2, f=None):
        """Continuous A and B (inputs i_c1, i_c2, T_d, 1) of contact mode (s1, s2), s in {-1, 0, 1}.

        ``f`` is the antenna's friction mode when Coulomb friction is on: +1 or -1 sliding
        that way (a constant torque ``friction_coulomb`` against it), 0 stuck (the antenna
        held still by friction: its angle and rate do not change)."""
        p = self.p
        L, R, kip, kb, kt = p["L_a"], p["R_a"], p["k_ip"], p["k_b"], p["k_t"]
        kii = kip * R / L  # PI zero on the electrical pole: a first-order current loop k_ip / L_a
        Jm, dm, n, Ja, da = p["J_m"], p["d_m"], p["N_g"], p["J_a"], p["friction_viscous"]
        kg, cg, b = p["k_g"], p["c_g"], 0.5 * p["backlash"]
        A = [[0.0] * N_STATE for _ in range(N_STATE)]
        B = [[0.0] * 4 for _ in range(N_STATE)]
        for k, (i, tm, wm, q, s) in enumerate(((I1, TM1, WM1, Q1, s1), (I2, TM2, WM2, Q2, s2))):
            A[i][i] = -(kip + R) / L
            A[i][wm] = -kb / L
            A[i][q] = kii / L
            B[i][k] = kip / L
            A[q][i] = -1.0
            B[q][k] = 1.0
            A[tm][wm] = 1.0
            A[wm][i] = kt / Jm
            A[wm][wm] = -dm / Jm
            if s:
                # mesh torque on the antenna: kg (tm/n - ta - s b) + cg (wm/n - wa)
                row = [0.0] * N_STATE
                row[tm], row[TA], row[wm], row[WA] = kg / n, -kg, cg / n, -cg
                bias = -kg * s * b
                for j in range(N_STATE):
                    A[wm][j] -= row[j] / (n * Jm)
                    A[WA][j] += row[j] / Ja
                B[wm][3] -= bias / (n * Jm)
                B[WA][3] += bias / Ja
        A[TA][WA] = 1.0
        A[WA][WA] -= da / Ja
        B[WA][2] = 1.0 / Ja
        if f in (1, -1):
            B[WA][3] -= f * p["friction_coulomb"] / Ja
        elif f == 0:
            A[TA] = [0.0] * N_STATE
            A[WA] = [0.0] * N_STATE
            B[WA] = [0.0] * 4
        return A, B

    def _discrete(self, mode, h):
        key = (mode, h)
        d = self._cache.get(key)
        if d is None:
            A, B = self._matrices(*mode)
            phi, gamma = zoh(A, B, h)
            d = [tuple(phi[i]) + tuple(gamma[i]) for i in range(N_STATE)]
            # step lengths off the grid (a host's odd communication steps) are many: keep a few
            odd = self._cache.setdefault("odd lengths", [])
            if not _on_grid(h, self.dt / max(1, int(self.p["substeps"]))):
                odd.append(key)
                if len(odd) > _ODD_MAX:
                    self._cache.pop(odd.pop(0), None)
            self._cache[key] = d
        return d

    def _checker(self, mode):
        """Rows giving the two mesh deflections at _CHECK_POINTS points of a full step."""
        key = (mode, "check")
        rows = self._cache.get(key)
        if rows is None:
            n = self.p["N_g"]
            A, B = self._matrices(*mode)
            phi, gamma = zoh(A, B, self.dt / _CHECK_POINTS)
            # powers of the augmented transition matrix [[phi, gamma], [0, I]]
            m = N_STATE + 4
            step = [list(phi[i]) + list(gamma[i]) for i in range(N_STATE)]
            step += [[1.0 if j == N_STATE + i else 0.0 for j in range(m)] for i in range(4)]
            power = [[1.0 if i == j else 0.0 for j in range(m)] for i in range(m)]
            rows = []
            for _ in range(_CHECK_POINTS):
                power = [[dot(step[i], [power[k][j] for k in range(m)]) for j in range(m)] for i in range(m)]
                for tm in (TM1, TM2):
                    rows.append(tuple(power[tm][j] / n - power[TA][j] for j in range(m)))
            self._cache[key] = rows
        return rows

    # ------------------------------------------------------------- stepping
    def mode_of(self, x):
        n, b = self.p["N_g"], 0.5 * self.p["backlash"]
        return (_side(x[TM1] / n - x[TA], b), _side(x[TM2] / n - x[TA], b))

    def step(self, torque_1, torque_2, disturbance=0.0, h=None):
        """Advance the state by one step h (default the 5 ms sample time) with inputs held."""
        self._disturbance = disturbance
        if h is None or h == self.dt:
            self.x = self._sample_step(self.x, torque_1, torque_2, disturbance)
            self.time += self.dt
            return
        self._step_generic(torque_1, torque_2, disturbance, h)

    def advance(self, torque_1, torque_2, disturbance=0.0, h=None):
        """Advance by a communication step ``h`` (s, default 5 ms) of any length, inputs held.

        The state at the end is the exact solution from the last base (module docstring):
        a 5 ms grid point reached with the inputs unchanged is stepped to exactly as
        ``step`` steps, so any communication step gives the 5 ms run's numbers at the 5 ms
        points. A step shorter than ``time_tolerance`` changes nothing.
        """
        dt = self.dt
        h = dt if h is None else float(h)
        end = self.time + h
        tol = time_tolerance(end)
        if not h > tol:
            return
        u = (torque_1, torque_2, disturbance)
        self._disturbance = disturbance
        if u != self._held:
            self._base = (self.x, self.time)          # the inputs change: a new base, here
            self._held = u
        xb, tb = self._base
        while True:
            k = math.floor((tb + tol) / dt)           # the grid point at or before the base
            g = (k + 1) * dt                          # the next one
            if g > end + tol:
                break
            if abs(tb - k * dt) <= tol:               # a base on the grid: the 5 ms step
                xb = self._sample_step(xb, *u)
            else:
                xb = self._propagate(xb, u, g - tb)
            tb = g
            if abs(g - end) <= tol:
                end = g
                break
        self._base = (xb, tb)
        self.x = self._propagate(xb, u, end - tb) if end - tb > tol else xb
        self.time = end

    def _sample_step(self, x, torque_1, torque_2, disturbance):
        """The state one 5 ms sample time after ``x``, the mode checked inside the step."""
        if self._coulomb:
            return self._friction_substeps(x, self._inputs(torque_1, torque_2, disturbance), self.dt)
        # the sample step: the same arithmetic as _step_generic, through kernels compiled
        # once per contact mode (see _kernel)
        kt, imax = self._kt, self._imax
        c1 = torque_1 / kt
        c1 = -imax if c1 < -imax else (imax if c1 > imax else c1)
        c2 = torque_2 / kt
        c2 = -imax if c2 < -imax else (imax if c2 > imax else c2)
        n, b, nb = self._n, self._b, self._nb
        d = x[TM1] / n - x[TA]
        s1 = 1 if d > b else (-1 if d < nb else 0)
        d = x[TM2] / n - x[TA]
        s2 = 1 if d > b else (-1 if d < nb else 0)
        slot = 3 * s1 + s2 + 4 + (9 if disturbance != 0.0 else 0)
        kernel = self._full[slot] or self._kernel(slot, True)
        new = kernel(x, c1, c2, disturbance)
        if new is None:
            # a mesh opens or closes inside the step: `substeps` exact sub-steps, the
            # contact mode set anew at each
            sub = self._sub
            off = 9 if disturbance != 0.0 else 0
            for _ in range(self._nsub):
                d = x[TM1] / n - x[TA]
                s1 = 1 if d > b else (-1 if d < nb else 0)
                d = x[TM2] / n - x[TA]
                s2 = 1 if d > b else (-1 if d < nb else 0)
                slot = 3 * s1 + s2 + 4 + off
                x = (sub[slot] or self._kernel(slot, False))(x, c1, c2, disturbance)
            new = x
        return new

    def _inputs(self, torque_1, torque_2, disturbance):
        """The input vector (i_c1, i_c2, T_d, 1) of the matrices: currents limited by the amplifier."""
        p = self.p
        imax = p["T_max"] / p["k_t"]
        return [min(max(torque_1 / p["k_t"], -imax), imax), min(max(torque_2 / p["k_t"], -imax), imax),
                disturbance, 1.0]

    def _propagate(self, x, u, tau):
        """The state ``tau`` (0 < tau < 5 ms) after the base state ``x``, inputs ``u`` held.

        One exact step in the contact mode of ``x`` if that mode still holds at every
        check point of the grid from the base (as in the 5 ms step) and at ``tau``;
        otherwise sub-steps of the 5 ms step's sub-step grid from the base, the mode set
        anew at each.
        """
        if self._coulomb:
            return self._friction_substeps(x, self._inputs(*u), tau)
        z = x + self._inputs(*u)
        mode = self.mode_of(x)
        hc = self.dt / _CHECK_POINTS
        tol = time_tolerance(tau)
        points = [j * hc for j in range(1, _CHECK_POINTS) if j * hc < tau - tol] + [tau]
        for s in points:
            y = _apply(self._discrete(mode, s), z)
            if self.mode_of(y) != mode:
                break
        else:
            return y
        hs = self.dt / max(1, int(self.p["substeps"]))
        t, y = 0.0, list(x)
        while tau - t > tol:
            step = hs if tau - t > hs + tol else tau - t
            y = _apply(self._discrete(self.mode_of(y), step), y + z[N_STATE:])
            t += step
        return y

    def _step_generic(self, torque_1, torque_2, disturbance=0.0, h=None):
        """The step as the model states it (any h); the reference of the compiled kernels."""
        h = self.dt if h is None else h
        p = self.p
        self._disturbance = disturbance
        if self._coulomb:
            self.x = self._friction_substeps(self.x, self._inputs(torque_1, torque_2, disturbance), h)
            self.time += h
            return
        imax = p["T_max"] / p["k_t"]
        u = (min(max(torque_1 / p["k_t"], -imax), imax),
             min(max(torque_2 / p["k_t"], -imax), imax),
             disturbance, 1.0)
        x = self.x
        mode = self.mode_of(x)
        if h == self.dt:
            z = x + list(u)
            b = 0.5 * p["backlash"]
            consistent = True
            for r, row in enumerate(self._checker(mode)):
                if _side(dot(row, z), b) != mode[r % 2]:
                    consistent = False
                    break
            if consistent:
                self.x = _apply(self._discrete(mode, h), z)
                self.time += h
                return
        nsub = max(1, int(p["substeps"]))
        hs = h / nsub
        for _ in range(nsub):
            self.x = _apply(self._discrete(self.mode_of(self.x), hs), self.x + list(u))
        self.time += h

    # ------------------------------------------------------------- Coulomb friction
    def friction_mode(self, x, disturbance):
        """+1 or -1: the antenna slides that way; 0: friction holds it still. A still antenna
        breaks away only when the torque on it (meshes and disturbance) exceeds friction_coulomb."""
        wa = x[WA]
        if wa > 0.0:
            return 1
        if wa < 0.0:
            return -1
        t1, t2 = self._mesh(x)
        net = t1 + t2 + disturbance
        if abs(net) <= self.p["friction_coulomb"]:
            return 0
        return 1 if net > 0.0 else -1

    def _friction_substeps(self, x, u, tau):
        """``tau`` of the sub-step grid with friction: the contact and friction modes set anew at
        each sub-step. A sub-step in which the sliding antenna reaches rate zero ends with it at
        rest, so the next one decides between sticking and sliding back: sticking is exact (angle
        and rate held) and lasts until the torque on the antenna breaks it away; it neither
        chatters nor drifts."""
        hs = self.dt / max(1, int(self.p["substeps"]))
        tol = time_tolerance(tau)
        t, y = 0.0, list(x)
        tail = list(u)
        while tau - t > tol:
            step = hs if tau - t > hs + tol else tau - t
            f = self.friction_mode(y, u[2])
            y = _apply(self._discrete(self.mode_of(y) + (f,), step), y + tail)
            if f and y[WA] * f <= 0.0:
                y[WA] = 0.0
            t += step
        return y

    def _mesh(self, x):
        """The two mesh torques on the antenna (N m) in state ``x``."""
        p = self.p
        n, b, kg, cg = self._n, self._b, p["k_g"], p["c_g"]
        out = []
        for tm, wm in ((TM1, WM1), (TM2, WM2)):
            d = x[tm] / n - x[TA]
            s = 1 if d > b else (-1 if d < -b else 0)
            out.append(kg * (d - s * b) + cg * (x[wm] / n - x[WA]) if s else 0.0)
        return out

    # ------------------------------------------------------------- compiled kernels
    def _setup_fast_path(self):
        p = self.p
        self._coulomb = p["friction_coulomb"] > 0.0
        self._kt = p["k_t"]
        self._imax = p["T_max"] / p["k_t"]
        self._n = p["N_g"]
        self._b = 0.5 * p["backlash"]
        self._nb = -self._b
        self._nsub = max(1, int(p["substeps"]))
        # kernels by slot 3 s1 + s2 + 4 (+ 9 with a disturbance torque): full step with the
        # contact check, and sub-step without
        self._full = self._cache.setdefault("full kernels", [None] * 18)
        self._sub = self._cache.setdefault("sub kernels", [None] * 18)

    def _kernel(self, slot, full):
        """Compile the step of one contact mode into straight-line Python.

        The kernel computes exactly what _step_generic computes, term by term in
        the same order (x0..x9, i_c1, i_c2, T_d, 1), so its results are the same
        floating-point numbers. Terms whose coefficient is exactly zero are left
        out (a zero product does not change a sum), as is the disturbance column
        when the disturbance is zero. The full-step kernel returns None when the
        contact mode changes at one of the check points of the step.
        """
        with_d = slot >= 9
        s1, s2 = divmod(slot - (9 if with_d else 0), 3)
        mode = (s1 - 1, s2 - 1)
        names = [f"x{i}" for i in range(N_STATE)] + ["u0", "u1", "u2", None]

        def dot(row):
            terms = []
            for a, name in zip(row, names):
                if a == 0.0 or (name == "u2" and not with_d):
                    continue
                if not math.isfinite(a):
                    raise _NotCompilable
                terms.append(repr(a) if name is None else f"({a!r})*{name}")
            return " + ".join(terms) if terms else "0.0"

        h = self.dt if full else self.dt / self._nsub
        lines = ["def kernel(x, u0, u1, u2):", f"    {', '.join(names[:N_STATE])}, = x"]
        if full:
            b, nb = repr(self._b), repr(self._nb)
            for r, row in enumerate(self._checker(mode)):
                # consistent when _side(d, b) is the mode's side (NaN counts as in the gap)
                cond = {1: f"d > {b}", -1: f"d < {nb}", 0: f"not (d > {b} or d < {nb})"}[mode[r % 2]]
                lines.append(f"    d = {dot(row)}")
                lines.append(f"    if not ({cond}):\n        return None")
        rows = self._discrete(mode, h)
        lines.append("    return [" + ",\n            ".join(dot(row) for row in rows) + "]")
        try:
            namespace = {}
            exec(compile("\n".join(lines), f"<plant kernel {mode}>", "exec"), namespace)
            kernel = namespace["kernel"]
        except _NotCompilable:
            kernel = self._interpreted(mode, h, full)
        (self._full if full else self._sub)[slot] = kernel
        return kernel

    def _interpreted(self, mode, h, full):
        """The kernel for matrices with a non-finite entry: the generic arithmetic."""
        checker = self._checker(mode) if full else ()
        rows = self._discrete(mode, h)
        b = self._b

        def kernel(x, u0, u1, u2):
            z = x + [u0, u1, u2, 1.0]
            for r, row in enumerate(checker):
                if _side(dot(row, z), b) != mode[r % 2]:
                    return None
            return _apply(rows, z)
        return kernel

    # ------------------------------------------------------------- outputs
    def outputs(self):
        """Outputs at the current time (SI); none depends on the inputs of this instant."""
        return dict(zip(OUTPUTS, self.output_values()))

    def signals(self):
        """The outputs as a tuple in the order of ``OUTPUTS`` (no input: no feedthrough)."""
        return self.output_values()

    def output_values(self):
        """The outputs as a tuple in the order of ``OUTPUTS``."""
        x = self.x
        p = self.p
        n, b, kg, cg = self._n, self._b, p["k_g"], p["c_g"]
        ta, wa = x[TA], x[WA]
        d = x[TM1] / n - ta
        s = 1 if d > b else (-1 if d < -b else 0)
        t1 = kg * (d - s * b) + cg * (x[WM1] / n - wa) if s else 0.0
        d = x[TM2] / n - ta
        s = 1 if d > b else (-1 if d < -b else 0)
        t2 = kg * (d - s * b) + cg * (x[WM2] / n - wa) if s else 0.0
        # acceleration with the last step's disturbance (the plant has no direct feedthrough)
        net = t1 + t2 - p["friction_viscous"] * wa + self._disturbance
        fc = p["friction_coulomb"]
        if fc > 0.0:
            net = net - fc if wa > 0.0 else (net + fc if wa < 0.0 else (0.0 if abs(net) <= fc else net - fc * (1 if net > 0 else -1)))
        return (quantize(ta, p["encoder_resolution"]), ta, wa, net / p["J_a"],
                0.5 * (x[WM1] + x[WM2]) / n, x[TM1] / n, x[TM2] / n, x[I1], x[I2], t1, t2)

    def mesh_torques(self):
        p = self.p
        x = self.x
        n, b, kg, cg = p["N_g"], 0.5 * p["backlash"], p["k_g"], p["c_g"]
        out = []
        for tm, wm in ((TM1, WM1), (TM2, WM2)):
            d = x[tm] / n - x[TA]
            s = _side(d, b)
            out.append(kg * (d - s * b) + cg * (x[wm] / n - x[WA]) if s else 0.0)
        return out


def _on_grid(h, grid):
    k = round(h / grid)
    return k >= 1 and abs(h - k * grid) <= 1e-12 * grid


def _side(delta, b):
    if delta > b:
        return 1
    if delta < -b:
        return -1
    return 0


def _apply(rows, z):
    return [dot(row, z) for row in rows]
