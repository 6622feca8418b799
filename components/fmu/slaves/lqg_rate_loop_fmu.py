"""FMU ``LQGRateLoop``: the LQG rate controller (components.cores.lqg), with the design its build computed."""

from ...cores import _design, lqg
from ._base import Refused, TestbedSlave


class LQGRateLoop(TestbedSlave):
    """LQG rate controller of the array-antenna test bed, sampled at 5 ms: LQR state feedback on a
    current Kalman estimate with a wind-torque state (the paper's 'LQG type' rate controller, Section
    II.A.3; design computed at build time, docs/LQG.md). The same ports as RateLoop; direct feedthrough:
    torque_command holds this sample's value as soon as rate_command and rate_feedback are set."""

    component = "LQGRateLoop"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._input("rate_command", "rad/s", "Antenna rate command", display_unit="deg/s")
        self._input("rate_feedback", "rad/s", "Measured rate (motor tachometer, antenna-referred)",
                    display_unit="deg/s")
        self._output("torque_command", "N.m", "Total motor torque command (motor side), limited to torque_limit",
                     depends_on=("rate_command", "rate_feedback"))
        self._output("rate_estimate", "rad/s", "Kalman estimate of the antenna rate, this sample",
                     depends_on=("rate_feedback",), display_unit="deg/s")
        self._output("disturbance_estimate", "N.m", "Kalman estimate of the disturbance (wind) torque on the "
                     "antenna, this sample", depends_on=("rate_feedback",))

    def make_core(self, params):
        if _design.DESIGN is None:
            raise Refused("this copy of the code carries no LQG design: an LQGRateLoop FMU gets the design its "
                          "build computed (components.fmu.build)")
        return lqg.LQGRateLoop(_design.DESIGN, **params)

    def compute_outputs(self):
        return (self._core or self.core()).signals(self.rate_command, self.rate_feedback)

    def advance(self):
        (self._core or self.core()).advance(self.rate_command, self.rate_feedback)
