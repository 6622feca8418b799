"""The compiled and cached fast paths compute what the plain formulations compute, bit for bit."""

import copy
import pickle
import random

import pytest

from antenna_testbed.components.cores.loop import ClosedLoop
from antenna_testbed.components.cores.parameters import defaults
from antenna_testbed.components.cores.plant import OUTPUTS, Plant
from antenna_testbed.components.cores.position import PositionController
from antenna_testbed.components.cores.units import DEG


@pytest.mark.parametrize("params", [{}, {"substeps": 7}, {"backlash": 0.0}, {"friction_viscous": 20.0, "encoder_resolution": 0.0}])
def test_compiled_plant_step_equals_the_generic_step(params):
    rng = random.Random(11)
    fast, ref = Plant(**params), Plant(**params)
    changes = 0
    for k in range(1500):
        # torque reversals that open and close the meshes, and now and then a disturbance
        t1 = rng.uniform(-0.3, 0.3) if k % 40 < 20 else -0.05
        t2 = rng.uniform(-0.3, 0.3) if k % 40 < 20 else 0.05
        dist = 0.0 if k % 7 else rng.uniform(-2.0, 2.0)
        before = fast.mode_of(fast.x)
        fast.step(t1, t2, dist)
        ref._step_generic(t1, t2, dist)
        assert fast.x == ref.x, k
        assert fast.outputs() == ref.outputs() == dict(zip(OUTPUTS, ref.output_values()))
        changes += fast.mode_of(fast.x) != before
    assert changes > 20                      # the sub-stepped path was taken, not only the kernels
    assert fast.time == pytest.approx(ref.time, rel=1e-15)


def test_a_plant_copies_and_pickles_with_its_kernels_rebuilt():
    p = Plant()
    for _ in range(50):
        p.step(0.1, 0.05)
    q, r = copy.deepcopy(p), pickle.loads(pickle.dumps(p))
    for plant in (p, q, r):
        plant.step(-0.2, 0.1)
    assert p.x == q.x == r.x


def test_position_step_is_output_then_advance():
    rng = random.Random(5)
    a, b = PositionController(), PositionController()
    for k in range(2000):
        r = (10.0 if k > 50 else 0.0) * DEG + rng.uniform(-1e-3, 1e-3) * DEG
        y = rng.uniform(-0.01, 10.0) * DEG
        u = a.output(r, y)
        a.advance(r, y)
        assert b.step(r, y) == u
        assert (a.r_prev, a.integral, a.ff, a.u, a.cpp.r_f, a.cpp.v) == \
            (b.r_prev, b.integral, b.ff, b.u, b.cpp.r_f, b.cpp.v)


def test_a_numpy_command_gives_the_float_command_result():
    import numpy as np      # a dependency of the project (not of the FMUs, which never import it)

    commands = np.full(300, 0.02)
    a = ClosedLoop().run(commands)
    b = ClosedLoop().run(commands.tolist())
    assert [o["antenna_position"] for o in a] == [o["antenna_position"] for o in b]
    assert all(type(v) is float for v in a[-1].values())


def test_shared_kernels_are_per_parameter_set():
    a, b, c = Plant(), Plant(), Plant(k_g=2.0 * defaults("Plant")["k_g"])
    assert a._cache is b._cache and a._cache is not c._cache
    for plant in (a, c):
        for _ in range(100):
            plant.step(0.2, 0.2)
    assert a.x != c.x
