"""components.cores.plant: amplifier, two motors (Eqs. 1-3), gears with backlash, antenna, encoder."""

import copy
import math

import numpy as np
import pytest
import scipy.linalg

from antenna_testbed.components.cores.backlash import Backlash
from antenna_testbed.components.cores.parameters import defaults
from antenna_testbed.components.cores.plant import I1, I2, N_STATE, TA, TM1, TM2, WA, WM1, WM2, Plant, quantize
from antenna_testbed.components.cores.units import DEG

P = defaults("Plant")
N_G = P["N_g"]                                            # Table 2: 280
J_TOTAL = P["J_a"] + 2 * P["J_m"] * N_G ** 2             # antenna plus both rotors, at the antenna
I_MAX = P["T_max"] / P["k_t"]                             # amplifier current limit, A
K_II = P["k_ip"] * P["R_a"] / P["L_a"]                    # integral gain of the current amplifier
D_T = 0.05 * defaults("Backlash")["T_max"] / 2            # Section II.E: 2 dT = 0.05 T_max


def run(plant, t1, t2, seconds, disturbance=0.0):
    for _ in range(int(round(seconds / plant.dt))):
        plant.step(t1, t2, disturbance)
    return plant.outputs()


def preloaded():
    """A plant settled under the countertorque alone: both meshes closed, in opposition."""
    plant = Plant()
    run(plant, -D_T, D_T, 0.5)
    return plant


# ------------------------------------------------------------------ rest and countertorque
def test_at_rest_with_zero_torque_stays_at_rest():
    plant = Plant()
    x0 = list(plant.x)
    out = run(plant, 0.0, 0.0, 1.0)
    assert plant.x == x0
    assert out["antenna_position"] == 0.0 and out["antenna_rate"] == 0.0
    assert out["encoder_position"] == 0.0
    assert out["mesh_torque_1"] == 0.0 and out["mesh_torque_2"] == 0.0
    assert plant.time == pytest.approx(1.0)


def test_countertorque_closes_the_backlash_in_opposition_and_holds_the_antenna():
    # Section II.E: the countertorque between the drives eliminates the backlash; motor 1
    # gets T/2 - dT and motor 2 T/2 + dT (components.cores.backlash), here at T = 0
    t1, t2 = Backlash(mode=1).output(0.0)
    assert (t1, t2) == pytest.approx((-D_T, D_T))
    plant = Plant()
    out = run(plant, t1, t2, 1.0)
    m1, m2 = out["mesh_torque_1"], out["mesh_torque_2"]
    assert m1 < 0.0 < m2                                   # pinion 1 loads one flank, pinion 2 the other
    # in equilibrium each mesh carries its motor's torque through the gear: N_g dT = 14.42 N m
    assert m1 == pytest.approx(-N_G * D_T, rel=1e-6)
    assert m2 == pytest.approx(N_G * D_T, rel=1e-6)
    assert plant.mode_of(plant.x) == (-1, 1)
    # the two cancel: the antenna does not move
    assert abs(out["antenna_position"]) < 1e-12
    assert abs(out["antenna_rate"]) < 1e-12
    assert out["encoder_position"] == 0.0
    assert out["motor_current_1"] == pytest.approx(-D_T / P["k_t"], rel=1e-6)
    assert out["motor_current_2"] == pytest.approx(D_T / P["k_t"], rel=1e-6)


def test_equal_torques_push_both_meshes_the_same_way():
    plant = Plant()
    out = run(plant, 0.1, 0.1, 0.1)
    assert plant.mode_of(plant.x) == (1, 1)
    m1, m2 = out["mesh_torque_1"], out["mesh_torque_2"]
    assert m1 > 0.0 and m2 > 0.0
    assert m1 == pytest.approx(m2, rel=0.05)             # the drives share the load
    assert out["antenna_rate"] > 0.0 and out["antenna_acceleration"] > 0.0


def test_one_motor_crosses_the_gap_before_the_antenna_moves():
    # reset: pinion 1 rests on the flank its countertorque loads (negative); driving it positive,
    # it must cross the whole backlash (0.01 deg at the antenna, 2.8 deg at the motor) first
    plant = Plant()
    gap = P["backlash"] * N_G                              # rad at the motor
    h = 0.000125
    t = 0.0
    while plant.mode_of(plant.x)[0] != 1:
        assert plant.x[TA] == 0.0                           # nothing reaches the antenna in the gap
        plant.step(0.1, 0.0, h=h)
        t += h
        assert t < 0.01
    # free rotor: 0.1 N m on J_m alone takes sqrt(2 gap J_m / T) = 3.34 ms; the current lag
    # behind an accelerating back-EMF (test below) makes the rotor effectively heavier, 3.71 ms
    fastest = math.sqrt(2 * gap * P["J_m"] / 0.1)
    slowest = math.sqrt(2 * gap * (P["J_m"] + P["k_t"] * P["k_b"] / K_II) / 0.1)
    assert fastest < t < slowest + h


# ------------------------------------------------------------------ encoder
def test_quantize_rounds_to_the_nearest_count():
    res = 0.0025 * DEG                                     # Section IV: the encoder resolution
    assert quantize(0.0, res) == 0.0
    assert quantize(2.6 * res, res) == 3 * res
    assert quantize(2.4 * res, res) == 2 * res
    assert quantize(-2.6 * res, res) == -3 * res
    assert quantize(0.3 * DEG, 0.0) == 0.3 * DEG           # resolution 0: the ideal encoder


@pytest.mark.parametrize("resolution, reading", [(0.0025 * DEG, 0.0125 * DEG), (0.001 * DEG, 0.014 * DEG)])
def test_encoder_reads_multiples_of_its_resolution(resolution, reading):
    plant = Plant(encoder_resolution=resolution)
    for theta in np.linspace(-0.05 * DEG, 0.05 * DEG, 97):
        plant.x[TA] = theta
        enc = plant.outputs()["encoder_position"]
        counts = enc / resolution
        assert counts == pytest.approx(round(counts), abs=1e-9)
        assert abs(enc - theta) <= 0.5 * resolution * (1 + 1e-12)
        assert plant.outputs()["antenna_position"] == theta
    plant.x[TA] = 0.0137 * DEG                             # 5.48 or 13.7 counts
    assert plant.outputs()["encoder_position"] == pytest.approx(reading, rel=1e-12)


def test_ideal_encoder_gives_the_true_position():
    plant = Plant(encoder_resolution=0.0)
    run(plant, 0.3, 0.3, 0.05)
    out = plant.outputs()
    assert out["encoder_position"] == out["antenna_position"] == plant.x[TA]
    assert out["antenna_position"] != 0.0


# ------------------------------------------------------------------ exact discretization
def test_exact_step_equals_many_small_steps_in_contact():
    # linear between contact changes, the plant takes the exact zero-order-hold step; 40 steps of
    # 0.125 ms (each split again into `substeps` with the mode checked at each) give the same state.
    # Agreement is limited by the rounding of the 14x14 matrix exponential of a badly scaled
    # system (motor angles are N_g times the antenna's): about 1e-9 relative, not 1e-15.
    a = preloaded()
    b = copy.deepcopy(a)
    for _ in range(4):
        a.step(-D_T + 0.01, D_T + 0.01)
        for _ in range(40):
            b.step(-D_T + 0.01, D_T + 0.01, h=0.000125)
    assert a.mode_of(a.x) == (-1, 1)                       # still in contact: a linear situation
    xa, xb = np.array(a.x), np.array(b.x)
    np.testing.assert_allclose(xb, xa, rtol=1e-8, atol=0.0)
    assert a.time == pytest.approx(b.time, rel=1e-12)
    assert abs(xa[WA]) > 1e-4                              # the antenna did move: not a trivial state


def test_zoh_matches_scipy_expm():
    # components.cores._linalg.zoh against scipy.linalg.expm of the block matrix [[A, B], [0, 0]] h,
    # in coordinates where motor angles and rates are antenna-referred (well scaled)
    plant = Plant()
    for mode in ((-1, 1), (1, 1), (0, 0), (0, -1)):
        A, B = (np.array(m) for m in plant._matrices(*mode))
        big = np.zeros((N_STATE + 4, N_STATE + 4))
        big[:N_STATE, :N_STATE] = A * plant.dt
        big[:N_STATE, N_STATE:] = B * plant.dt
        scale = np.ones(N_STATE + 4)
        scale[[TM1, TM2, WM1, WM2]] = N_G
        ref = (np.diag(scale) @ scipy.linalg.expm(np.diag(1 / scale) @ big @ np.diag(scale))
               @ np.diag(1 / scale))[:N_STATE]
        rows = np.array(plant._discrete(mode, plant.dt))
        err = np.abs(rows - ref) / (np.abs(ref).max(axis=1, keepdims=True) + 1e-300)
        assert err.max() < 1e-8, f"mode {mode}"


@pytest.mark.parametrize("mode", [(-1, 1), (1, 1), (-1, -1)])
def test_a_rigid_rotation_of_the_drive_train_stays_put(mode):
    """The whole drive train turned by one radian at the antenna (motors by N_g), at rest, meshes
    in contact: the exact step leaves it where it is. The pure-Python exponential balances the
    stiff mesh's matrix first; without that its squarings leave a motor rate of 1e-5 rad/s."""
    plant = Plant()
    rows = np.array(plant._discrete(mode, plant.dt))[:, :N_STATE]
    x = np.zeros(N_STATE)
    x[TA], x[TM1], x[TM2] = 1.0, N_G, N_G
    assert np.max(np.abs(rows @ x - x)) < 1e-8


def test_balancing_is_an_exact_similarity():
    from antenna_testbed.components.cores._linalg import balance

    a = [[1.0, 3e9, 0.0], [2e-7, -5.0, 1e4], [0.0, 7e-3, 2.0]]
    b, d = balance(a)
    assert all(math.frexp(v)[0] == 0.5 for v in d)                    # powers of two: no rounding
    assert [[b[i][j] * d[i] / d[j] for j in range(3)] for i in range(3)] == a
    assert max(abs(v) for row in b for v in row) < 1e-3 * 3e9          # the norm came down


def test_mesh_closing_inside_a_step_is_resolved():
    # the default 5 ms step sees the mesh close inside it and redoes it in sub-steps; a 40 times
    # finer stepping agrees to the sub-step's event-location error (well under 1 %). Without the
    # mode check the antenna would not move in this step at all.
    a, b = Plant(), Plant()
    a.step(0.1, 0.0)
    for _ in range(40):
        b.step(0.1, 0.0, h=0.000125)
    assert a.mode_of(a.x)[0] == 1 and a.x[TA] > 0.0
    for k in (TA, WA, TM1, WM1):
        assert a.x[k] == pytest.approx(b.x[k], rel=0.01)


# ------------------------------------------------------------------ amplifier and motors
def test_current_limit_in_steady_state():
    # huge opposite commands stall the motors against each other: the current settles at the
    # amplifier's limit T_max / k_t and the antenna stays put
    plant = Plant()
    peak = 0.0
    for _ in range(400):                                   # 2 s
        plant.step(-100.0, 100.0)
        peak = max(peak, abs(plant.x[I1]), abs(plant.x[I2]))
    out = plant.outputs()
    assert out["motor_current_1"] == pytest.approx(-I_MAX, rel=1e-9)
    assert out["motor_current_2"] == pytest.approx(I_MAX, rel=1e-9)
    # the limit acts on the current command: while the rotors stop against the meshes, their
    # falling back-EMF pushes the actual current 3 % past it for a moment (10.33 A)
    assert I_MAX < peak < 1.05 * I_MAX
    assert out["mesh_torque_2"] == pytest.approx(N_G * P["T_max"], rel=1e-6)
    assert abs(out["antenna_position"]) < 1e-12


def test_current_never_exceeds_the_limit_while_accelerating():
    plant = Plant()
    for _ in range(40):
        plant.step(100.0, 100.0)
        assert abs(plant.x[I1]) <= I_MAX and abs(plant.x[I2]) <= I_MAX
    assert plant.x[I1] > 0.8 * I_MAX


def test_current_loop_lags_an_accelerating_back_emf():
    # the PI amplifier (k_ii = k_ip R_a / L_a) rejects a constant back-EMF k_b w_m, but a ramp of it
    # (constant acceleration) leaves the error k_b (dw_m/dt) / k_ii: 0.064 A of 0.485 A here
    plant = Plant()
    run(plant, 0.1, 0.1, 0.05)
    probe = copy.deepcopy(plant)
    probe.step(0.1, 0.1, h=1e-5)
    motor_accel = (probe.x[WM1] - plant.x[WM1]) / 1e-5
    lag = 0.1 / P["k_t"] - plant.x[I1]
    assert lag == pytest.approx(P["k_b"] * motor_accel / K_II, rel=0.02)
    assert lag > 0.1 * 0.1 / P["k_t"]


def test_acceleration_matches_torque_balance():
    # Eqs. (2)-(3) with a stiff gear: (J_a + 2 J_m N_g^2) dw_a/dt = N_g (k_t (i_1 + i_2) - d_m (w_m1 + w_m2))
    plant = Plant()
    out = run(plant, 0.1, 0.1, 0.05)                       # the mesh transient after the impact is gone
    x = plant.x
    expected = N_G * (P["k_t"] * (x[I1] + x[I2]) - P["d_m"] * (x[WM1] + x[WM2])) / J_TOTAL
    assert out["antenna_acceleration"] == pytest.approx(expected, rel=1e-3)
    # and without the small motor damping, within a few percent
    assert out["antenna_acceleration"] == pytest.approx(N_G * P["k_t"] * (x[I1] + x[I2]) / J_TOTAL, rel=0.03)
    # the rate integrates it: one more step's rate change agrees
    w0 = out["antenna_rate"]
    after = run(plant, 0.1, 0.1, 0.005)
    mean_accel = 0.5 * (out["antenna_acceleration"] + after["antenna_acceleration"])
    assert (after["antenna_rate"] - w0) / 0.005 == pytest.approx(mean_accel, rel=1e-3)


def test_disturbance_torque_moves_the_preloaded_antenna():
    # a disturbance torque on the antenna (the wind of Section I) is resisted through both meshes
    plant = preloaded()
    out = run(plant, -D_T, D_T, 0.05, disturbance=5.0)
    assert out["antenna_rate"] > 0.0
    assert plant.mode_of(plant.x) == (-1, 1)               # 5 N m < 14 N m preload: still closed


def test_unknown_parameter_raises():
    with pytest.raises(ValueError, match=r"unknown Plant parameter\(s\) \['Ra'\]; allowed: R_a, "):
        Plant(Ra=2.5)


# ------------------------------------------------------------------ friction at the antenna bearing
HOLD = (-D_T, D_T)                                         # the countertorque alone: meshes closed, no drive


def test_below_breakaway_friction_holds_the_antenna_exactly_still():
    plant = Plant(friction_coulomb=5.0)
    run(plant, *HOLD, 2.0, disturbance=4.9)                # 4.9 N m on the antenna, 5 N m of dry friction
    assert plant.x[TA] == 0.0 and plant.x[WA] == 0.0       # no creep, no chatter: exactly still
    assert plant.outputs()["antenna_acceleration"] == 0.0


def test_above_breakaway_the_antenna_accelerates_with_the_torque_left_over():
    fc, td = 5.0, 8.0
    free, rubbing = Plant(), Plant(friction_coulomb=fc)
    run(free, *HOLD, 0.5, disturbance=td - fc)             # without friction, the torque that is left
    run(rubbing, *HOLD, 0.5, disturbance=td)
    assert rubbing.x[WA] > 0.0
    assert rubbing.x[WA] == pytest.approx(free.x[WA], rel=1e-3)
    assert rubbing.x[TA] == pytest.approx(free.x[TA], rel=1e-3)


def test_a_sliding_antenna_stops_and_sticks_without_drift():
    plant = Plant(friction_coulomb=5.0)
    run(plant, *HOLD, 0.3, disturbance=8.0)
    assert plant.x[WA] > 0.0
    speeds = []
    for _ in range(200):                                   # the push is gone: friction brakes it
        plant.step(*HOLD, 0.0)
        speeds.append(plant.x[WA])
    assert min(speeds) >= 0.0                              # it never slides back
    stop = next(i for i, w in enumerate(speeds) if w == 0.0)
    held = plant.x[TA]
    run(plant, *HOLD, 1.0)
    assert plant.x[TA] == held and plant.x[WA] == 0.0      # once stuck it stays, exactly
    # while it slides, dry friction brakes as a constant 5 N m against the motion would
    pushed = Plant()
    run(pushed, *HOLD, 0.3, disturbance=3.0)               # the same 3 N m net push, no friction
    braked = []
    for _ in range(200):
        pushed.step(*HOLD, -5.0)
        braked.append(pushed.x[WA])
    assert stop == next(i for i, w in enumerate(braked) if w <= 0.0)


def test_with_friction_any_communication_step_gives_the_5ms_values():
    a, b = Plant(friction_coulomb=5.0, friction_viscous=2.0), Plant(friction_coulomb=5.0, friction_viscous=2.0)
    for k in range(400):
        td = 8.0 if k < 150 else (-6.0 if k < 250 else 0.0)
        a.step(*HOLD, td)
        for _ in range(5):
            b.advance(*HOLD, td, 0.001)
        assert a.x == b.x, k


def test_viscous_friction_brakes_in_proportion_to_the_rate():
    plant = Plant(friction_viscous=50.0)
    run(plant, *HOLD, 3.0, disturbance=1.0)
    # steady state: the rate at which 1 N m balances the viscous friction
    assert plant.x[WA] == pytest.approx(1.0 / 50.0, rel=0.02)
