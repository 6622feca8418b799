"""The slaves' short path for the usual step gives the general path's numbers, bit for bit.

``TestbedSlave.do_step`` takes a short path when the step is one sample period from where
the instance is; a communication point that is not a Python float (here a NumPy float64)
takes the general path. Both are driven with the same inputs, from a start time of 0 and of
1234.5 s (where the time tolerance is relative), and must agree in every output at every
point, and in the time each instance ends at.
"""

import math

import numpy as np
import pytest

from antenna_testbed.components.fmu.slaves.backlash_fmu import Backlash
from antenna_testbed.components.fmu.slaves.plant_fmu import Plant
from antenna_testbed.components.fmu.slaves.position_fmu import PositionController
from antenna_testbed.components.fmu.slaves.rate_loop_fmu import RateLoop

H = 0.005


def started(cls, t0):
    s = cls(instance_name="x", resources="/nonexistent", logger=None, visible=False)
    s.setup_experiment(t0, None, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def drive(s, t0, as_time, n=1500):
    ins, outs = list(s._in_names), s._out_vrs
    rows = []
    t = t0
    for k in range(n):
        u = [0.02 * math.sin(0.37 * k + i) for i in range(len(ins))]   # inputs that change every sample
        s.set_real(ins, u)
        rows.append(s.get_real(outs))
        assert s.do_step(as_time(t), H) is True
        t += H
    rows.append(s.get_real(outs))
    return rows, s._t


@pytest.mark.parametrize("cls", [RateLoop, PositionController, Backlash, Plant])
@pytest.mark.parametrize("t0", [0.0, 1234.5])
def test_the_short_path_gives_the_general_paths_numbers(cls, t0):
    short, t_short = drive(started(cls, t0), t0, float)
    general, t_general = drive(started(cls, t0), t0, np.float64)
    assert t_short == t_general
    assert short == general                      # every output, every point, bit for bit
    assert len({tuple(r) for r in short}) > 100  # and the outputs move
