"""FMU ``Backlash``: countertorque between the two drives (components.cores.backlash)."""

from ...cores import backlash
from ._base import TestbedSlave


class Backlash(TestbedSlave):
    """Backlash controller of the array-antenna test bed (IPN PR 42-157, Section II.E): splits
    the total torque command between the two motors with a constant (mode 1) or load-dependent
    (mode 2, Eqs. 7-10) countertorque. Direct feedthrough of torque_command."""

    component = "Backlash"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._input("torque_command", "N.m", "Total motor torque command (motor side)")
        self._output("torque_command_1", "N.m", "Torque command of motor 1: half the total minus the countertorque",
                     depends_on=("torque_command",))
        self._output("torque_command_2", "N.m", "Torque command of motor 2: half the total plus the countertorque",
                     depends_on=("torque_command",))
        self._output("countertorque", "N.m", "Countertorque dT in force this sample")

    def make_core(self, params):
        return backlash.Backlash(**params)

    def compute_outputs(self):
        return (self._core or self.core()).signals(self.torque_command)

    def advance(self):
        (self._core or self.core()).advance(self.torque_command)
