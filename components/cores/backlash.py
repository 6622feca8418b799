"""Backlash controller: splits the total torque command between the two drives
with a countertorque (Section II.E, Figs. 9-10, Eqs. 5-10).

Convention (Eqs. 9-10): motor 1 gets ``T/2 - dT``, motor 2 gets ``T/2 + dT``;
only their opposition matters (docs/PAPER_NOTES.md). Loads are percent of ``T_max``:
the load ``theta`` is each drive's share ``(T/2) / T_max * 100``.

* mode 1, constant countertorque (Fig. 9a): ``2 dT = countertorque * T_max``.
* mode 2, load-dependent (Fig. 9b, Fig. 10, Eqs. 8-10 as corrected in docs/PAPER_NOTES.md):
  the full ``dT`` for ``|theta| <= theta_1``, none beyond ``theta_2``, linear in
  between; ``theta`` is first passed through the low-pass filter of Eq. (7).
"""

import math

from .parameters import SAMPLE_TIME, with_defaults


def motor_loads(theta, theta_1, theta_2, delta_tau):
    """Eqs. (9)-(10), corrected: motor 1 and motor 2 loads (percent) for the load ``theta`` (percent).

    Segment by segment, with delta = delta_tau / (theta_2 - theta_1) (Eq. 8):

    ====================  =========================  ========================
    theta                 motor 1                    motor 2
    ====================  =========================  ========================
    [-100, -theta_2]      theta                      theta
    [-theta_2, -theta_1]  (1-delta) theta - delta th2  (1+delta) theta + delta th2
    [-theta_1, theta_1]   theta - delta_tau          theta + delta_tau
    [theta_1, theta_2]    (1+delta) theta - delta th2  (1-delta) theta + delta th2
    [theta_2, 100]        theta                      theta
    ====================  =========================  ========================

    Eq. (9)'s BC1 interval is read [-theta_2, -theta_1] and Eq. (10)'s D2E segment is
    (1-delta) theta + delta theta_2 (printed with 1+delta, which is discontinuous).
    """
    c = countertorque_share(theta, theta_1, theta_2, delta_tau)
    return theta - c, theta + c


def countertorque_share(theta, theta_1, theta_2, delta_tau):
    """The countertorque (percent) that Eqs. (9)-(10) add to motor 2 and take from motor 1."""
    a = abs(theta)
    if a <= theta_1:
        return delta_tau
    if a >= theta_2:
        return 0.0
    return delta_tau * (theta_2 - a) / (theta_2 - theta_1)


def filter_coefficients(corner, dt=SAMPLE_TIME):
    """Eq. (6)-(7): u_f[i+1] = a u_f[i] + b u[i], exact ZOH discretization of corner/(s+corner)."""
    a = math.exp(-corner * dt)
    return a, 1.0 - a


class Backlash:
    INPUTS = ("torque_command",)
    OUTPUTS = ("torque_command_1", "torque_command_2", "countertorque")
    FEEDTHROUGH = True          # the split acts on this sample's command

    def __init__(self, **params):
        p = with_defaults("Backlash", params)
        if p["mode"] not in (1, 2) or isinstance(p["mode"], bool):
            raise ValueError(f"Backlash mode {p['mode']!r} is not allowed; allowed: 1 (constant), 2 (load-dependent)")
        if p["theta_2"] <= p["theta_1"]:
            raise ValueError(f"Backlash theta_2 = {p['theta_2']} must exceed theta_1 = {p['theta_1']}")
        self.p = p
        self.a, self.b = filter_coefficients(p["filter_corner"])
        # constants of countertorque(), evaluated once as it states them
        self._mode2 = int(p["mode"]) == 2
        self._half = 50.0 * p["countertorque_ratio"]
        self._constant = self._half * p["T_max"] / 100.0
        self.reset()

    def reset(self):
        self.load_filtered = 0.0   # percent of T_max

    def countertorque(self):
        """dT (N m) in force for this sample: added to motor 2, taken from motor 1."""
        if not self._mode2:
            return self._constant                    # 50 countertorque_ratio percent of T_max
        p = self.p
        half = countertorque_share(self.load_filtered, p["theta_1"], p["theta_2"], self._half)
        return half * p["T_max"] / 100.0

    def output(self, torque_command):
        """(motor 1, motor 2) torque commands (N m) for this sample."""
        c = self.countertorque()
        half = 0.5 * torque_command
        return half - c, half + c

    def signals(self, torque_command):
        """This sample's (motor 1 torque command, motor 2 torque command, countertorque)."""
        c = self.countertorque()
        half = 0.5 * torque_command
        return half - c, half + c, c

    def advance(self, torque_command):
        """Eq. (7) on the load: the filtered load of the next sample."""
        theta = 50.0 * torque_command / self.p["T_max"]
        self.load_filtered = self.a * self.load_filtered + self.b * theta

    step = advance
