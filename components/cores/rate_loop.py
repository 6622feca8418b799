"""Digital proportional rate controller, sampled at 5 ms (Section II.A.3, Fig. 4).

    T_c = k_rate (k_rc w_c - k_rp w_fb),   k_rc = k_rp + d_drive / k_rate

``w_c`` is the rate command and ``w_fb`` the measured (motor tachometer) rate,
both antenna-referred in rad/s; ``T_c`` is the total motor torque command in
N m, which the backlash controller splits between the two drives. ``k_rp`` is
the rate-*feedback* gain Section II.A names: it acts on the measured rate and
sets the loop's dynamics (its bandwidth). The command enters through ``k_rc``,
which is not a free gain: it adds to ``k_rp`` the torque that holds a steady rate
against the drive's viscous damping ``d_drive`` (the motors' d_m through N_g), so
the loop's static gain is 1 and a slew at v_max runs at v_max. The analog current
loop that turns torque commands into motor current is part of the plant (the
amplifier). The controller has no state: its output acts in the same sample as
its inputs (direct feedthrough).
"""

from .parameters import with_defaults


class RateLoop:
    INPUTS = ("rate_command", "rate_feedback")
    OUTPUTS = ("torque_command",)
    FEEDTHROUGH = True          # the output acts in the sample of its inputs

    def __init__(self, **params):
        p = with_defaults("RateLoop", params)
        self.p = p
        self.feedback_gain = p["k_rate"] * p["k_rp"]
        self.command_gain = p["k_rate"] * p["k_rp"] + p["d_drive"]

    def reset(self):
        pass

    def output(self, rate_command, rate_feedback):
        """Total torque command (N m) for this sample."""
        return self.command_gain * rate_command - self.feedback_gain * rate_feedback

    def signals(self, rate_command, rate_feedback):
        """This sample's outputs, in the order of ``OUTPUTS``."""
        return (self.command_gain * rate_command - self.feedback_gain * rate_feedback,)

    def advance(self, rate_command, rate_feedback):
        """Nothing to remember: a proportional controller."""

    step = advance
