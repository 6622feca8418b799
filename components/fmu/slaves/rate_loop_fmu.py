"""FMU ``RateLoop``: the digital proportional rate controller (components.cores.rate_loop)."""

from ...cores import rate_loop
from ._base import TestbedSlave


class RateLoop(TestbedSlave):
    """Digital proportional rate controller of the array-antenna test bed, sampled at 5 ms
    (IPN PR 42-157, Fig. 4). Direct feedthrough: torque_command holds this sample's value
    as soon as rate_command and rate_feedback are set."""

    component = "RateLoop"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._input("rate_command", "rad/s", "Antenna rate command", display_unit="deg/s")
        self._input("rate_feedback", "rad/s", "Measured rate (motor tachometer, antenna-referred)",
                    display_unit="deg/s")
        self._output("torque_command", "N.m", "Total motor torque command (motor side)",
                     depends_on=("rate_command", "rate_feedback"))

    def make_core(self, params):
        return rate_loop.RateLoop(**params)

    def compute_outputs(self):
        return ((self._core or self.core()).output(self.rate_command, self.rate_feedback),)

    def advance(self):
        (self._core or self.core()).advance(self.rate_command, self.rate_feedback)
