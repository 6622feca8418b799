"""The four cores stepped together in plain Python, with no FMI boundary.

This is the reference the FMU co-simulation must equal (the same sampled loop,
in the same order as the dependency-ordered master) and the in-process
baseline of the benchmarks. Signals at the edges are in degrees.
"""

from .backlash import Backlash
from .plant import OUTPUTS, Plant
from .position import PositionController
from .rate_loop import RateLoop
from .units import DEG


class ClosedLoop:
    """Plant, RateLoop, PositionController and Backlash closed at 5 ms.

    ``params`` maps component name to a dict of SI parameter values.
    ``rate_input=True`` opens the position loop: the rate command is then the
    input (rate-loop tests, Fig. 11).
    """

    def __init__(self, params=None, rate_input=False):
        params = params or {}
        self.plant = Plant(**params.get("Plant", {}))
        self.rate = RateLoop(**params.get("RateLoop", {}))
        self.position = PositionController(**params.get("PositionController", {}))
        self.backlash = Backlash(**params.get("Backlash", {}))
        self.rate_input = rate_input
        self.dt = self.plant.dt

    def step(self, command_deg):
        """One sample: command (deg, or deg/s with rate_input) in, plant outputs (SI) before the step out."""
        command_deg = float(command_deg)  # a NumPy scalar would slow every operation downstream
        values = self.plant.output_values()
        out = dict(zip(OUTPUTS, values))
        if self.rate_input:
            w_c = command_deg * DEG
        else:
            # output and advance at once: advancing changes only the controller's own state
            w_c = self.position.step(command_deg * DEG, values[0])    # encoder_position
        w_fb = values[4]                                              # motor_rate
        rate = self.rate
        t_c = rate.output(w_c, w_fb)
        t1, t2 = self.backlash.output(t_c)
        rate.advance(w_c, w_fb)
        self.backlash.advance(t_c)
        self.plant.step(t1, t2)
        out["rate_command"] = w_c
        out["torque_command"] = t_c
        out["torque_command_1"] = t1
        out["torque_command_2"] = t2
        return out

    def run(self, commands_deg):
        """Step through a sequence of commands; return the list of per-sample outputs."""
        step = self.step
        return [step(c) for c in commands_deg]
