"""FMU ``PositionController``: CPP, PI controller, feedforward, limiters (components.cores.position)."""

from ...cores import position
from ._base import TestbedSlave


class PositionController(TestbedSlave):
    """Command preprocessor (Eq. 4), PI position controller with integral limit, command-rate
    feedforward, and rate and acceleration limiters of the array-antenna test bed, sampled
    at 5 ms (IPN PR 42-157). Direct feedthrough: rate_command holds this sample's value as
    soon as position_command and encoder_position are set."""

    component = "PositionController"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._input("position_command", "rad", "Antenna position command", display_unit="deg")
        self._input("encoder_position", "rad", "Encoder reading of the antenna position", display_unit="deg")
        both = ("position_command", "encoder_position")
        self._output("rate_command", "rad/s", "Rate command to the rate loop, after the limiters",
                     depends_on=both, display_unit="deg/s")
        self._output("servo_error", "rad", "Preprocessed command minus encoder position",
                     depends_on=both, display_unit="deg")
        self._output("feedforward_rate", "rad/s", "Filtered command rate before the gain k_ff",
                     depends_on=("position_command",), display_unit="deg/s")
        self._output("preprocessed_command", "rad", "Command after the preprocessor (CPP)",
                     depends_on=("position_command",), display_unit="deg")
        self._sample = None       # the core's sample behind the outputs computed last

    def initialize_core(self, core):
        # the preprocessor starts where the antenna is: a command that differs from the
        # encoder reading at initialization is a step, shaped like any other
        core.reset(self.encoder_position)

    def make_core(self, params):
        return position.PositionController(**params)

    def compute_outputs(self):
        self._sample = (self._core or self.core()).sample(self.position_command, self.encoder_position)
        return self._sample[:4]

    def advance(self):
        core = self.core()
        if self._values is not None:
            # the outputs were read for the inputs as set: commit what they showed
            core.commit(self.position_command, self._sample)
        else:
            core.advance(self.position_command, self.encoder_position)
