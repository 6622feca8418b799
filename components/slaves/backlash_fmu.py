"""FMU ``Backlash``: countertorque between the two drives (components.backlash)."""

from components import backlash
from components.slaves._base import TestbedSlave


class Backlash(TestbedSlave):
    """Backlash controller of the array-antenna test bed (IPN PR 42-157, Section II.E): splits
    the total torque command between the two motors with a constant (mode 1) or load-dependent
    (mode 2, Eqs. 7-10) countertorque. Direct feedthrough of torque_command."""

    component = "Backlash"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._input("torque_command", "N.m", "Total motor torque command (motor side)")
        split = lambda i: (lambda: self.core().output(self.torque_command)[i])
        self._output("torque_command_1", "N.m", "Torque command of motor 1: half the total minus the countertorque",
                     split(0), depends_on=("torque_command",))
        self._output("torque_command_2", "N.m", "Torque command of motor 2: half the total plus the countertorque",
                     split(1), depends_on=("torque_command",))
        self._output("countertorque", "N.m", "Countertorque dT in force this sample",
                     lambda: self.core().countertorque())

    def make_core(self, params):
        return backlash.Backlash(**params)

    def do_step(self, current_time, step_size):
        if not self.check_step(step_size):
            return False
        self.core().advance(self.torque_command)
        return True
