"""Digital proportional rate controller, sampled at 5 ms (Section II.A.3, Fig. 4).

    T_c = k_rate k_rp (w_c - w_fb)

``w_c`` is the rate command and ``w_fb`` the measured (motor tachometer) rate,
both antenna-referred in rad/s; ``T_c`` is the total motor torque command in
N m, which the backlash controller splits between the two drives. The analog
current loop that turns torque commands into motor current is part of the
plant (the amplifier). The controller has no state: its output acts in the
same sample as its inputs (direct feedthrough).
"""

from .parameters import with_defaults


class RateLoop:
    def __init__(self, **params):
        p = with_defaults("RateLoop", params)
        self.p = p
        self.gain = p["k_rate"] * p["k_rp"]

    def reset(self):
        pass

    def output(self, rate_command, rate_feedback):
        """Total torque command (N m) for this sample."""
        return self.gain * (rate_command - rate_feedback)

    def advance(self, rate_command, rate_feedback):
        """Nothing to remember: a proportional controller."""
