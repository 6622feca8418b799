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
"""

import math

from ._linalg import zoh
from .parameters import SAMPLE_TIME, defaults

N_STATE = 10
I1, I2, TM1, TM2, WM1, WM2, TA, WA, Q1, Q2 = range(N_STATE)
_CHECK_POINTS = 5  # points of the step (end included) at which the contact mode is checked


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

    def __init__(self, **params):
        p = defaults("Plant")
        unknown = set(params) - set(p)
        if unknown:
            raise ValueError(f"unknown Plant parameter(s) {sorted(unknown)}; allowed: {', '.join(p)}")
        p.update(params)
        self.p = p
        self.dt = SAMPLE_TIME
        self._cache = {}
        self.reset()

    # ------------------------------------------------------------- set-up
    def reset(self):
        """Rest at zero, each pinion touching the bull gear on the side its countertorque loads."""
        b = 0.5 * self.p["backlash"]
        n = self.p["N_g"]
        self.x = [0.0] * N_STATE
        self.x[TM1] = -b * n
        self.x[TM2] = +b * n
        self.time = 0.0

    def _matrices(self, s1, s2):
        """Continuous A and B (inputs i_c1, i_c2, T_d, 1) of contact mode (s1, s2), s in {-1, 0, 1}."""
        p = self.p
        L, R, kip, kb, kt = p["L_a"], p["R_a"], p["k_ip"], p["k_b"], p["k_t"]
        kii = kip * R / L  # PI zero on the electrical pole: a first-order current loop k_ip / L_a
        Jm, dm, n, Ja, da = p["J_m"], p["d_m"], p["N_g"], p["J_a"], p["d_a"]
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
        return A, B

    def _discrete(self, mode, h):
        key = (mode, h)
        d = self._cache.get(key)
        if d is None:
            A, B = self._matrices(*mode)
            phi, gamma = zoh(A, B, h)
            d = [tuple(phi[i]) + tuple(gamma[i]) for i in range(N_STATE)]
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
                power = [[sum(step[i][k] * power[k][j] for k in range(m)) for j in range(m)] for i in range(m)]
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
        h = self.dt if h is None else h
        p = self.p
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
                if _side(sum(a * v for a, v in zip(row, z)), b) != mode[r % 2]:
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

    # ------------------------------------------------------------- outputs
    def outputs(self):
        """Outputs at the current time (SI); none depends on the inputs of this instant."""
        p = self.p
        x = self.x
        n = p["N_g"]
        t1, t2 = self.mesh_torques()
        return {
            "encoder_position": quantize(x[TA], p["encoder_resolution"]),
            "antenna_position": x[TA],
            "antenna_rate": x[WA],
            "antenna_acceleration": (t1 + t2 - p["d_a"] * x[WA]) / p["J_a"],
            "motor_rate": 0.5 * (x[WM1] + x[WM2]) / n,
            "motor_position_1": x[TM1] / n,
            "motor_position_2": x[TM2] / n,
            "motor_current_1": x[I1],
            "motor_current_2": x[I2],
            "mesh_torque_1": t1,
            "mesh_torque_2": t2,
        }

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


def _side(delta, b):
    if delta > b:
        return 1
    if delta < -b:
        return -1
    return 0


def _apply(rows, z):
    return [sum(a * v for a, v in zip(row, z)) for row in rows]
