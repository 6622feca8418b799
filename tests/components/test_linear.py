"""The linear model of components.design.linear against the nonlinear sampled loop of components.cores.loop.

Small sines (well inside every limiter, meshes preloaded) through ClosedLoop with an ideal
encoder; the complex gain is a least-squares sin/cos fit over the second half of the record
and must equal the linear model's C (zI - A)^-1 B at z = exp(j 2 pi f dt).
"""

import math

import numpy as np
import pytest

from antenna_testbed.components.design import linear
from antenna_testbed.components.cores.loop import ClosedLoop
from antenna_testbed.components.cores.parameters import FEEDFORWARD_FILTER_16HZ, JACOBI_STABLE, SAMPLE_TIME, TABLE3, defaults
from antenna_testbed.components.cores.plant import N_STATE, TA, TM1, TM2, Plant
from antenna_testbed.components.cores.units import DEG

DT = SAMPLE_TIME
IDEAL_ENCODER = {"Plant": {"encoder_resolution": 0.0}}
NO_FF = {"Plant": {"encoder_resolution": 0.0}, "PositionController": {"k_ff": 0.0}}
MAG_TOL = 0.005      # 0.5 % in magnitude
PHASE_TOL = 0.5      # deg
RATE_AMP = 1e-4      # deg/s: rate-loop sine
POSITION_AMP = 1e-6  # deg: position-loop sine
TARGETS = {key: value for key, _, _, value in TABLE3}


def fitted_gain(amplitude, y, f_hz):
    """Complex gain of y over u = amplitude sin(w k dt): least squares on sin, cos and a constant,
    over the second half of the record."""
    k = np.arange(len(y))
    half = slice(len(y) // 2, None)
    w = 2.0 * math.pi * f_hz * DT
    basis = np.column_stack([np.sin(w * k), np.cos(w * k), np.ones(len(y))])[half]
    (a_s, a_c, _), *_ = np.linalg.lstsq(basis, np.asarray(y)[half], rcond=None)
    return complex(a_s, a_c) / amplitude


def sine(amplitude, f_hz, n):
    return amplitude * np.sin(2.0 * math.pi * f_hz * DT * np.arange(n))


def assert_gain_close(measured, model, label):
    mag_err = abs(abs(measured) / abs(model) - 1.0)
    phase_err = abs(math.degrees(np.angle(measured / model)))
    print(f"{label}: |G| sim {abs(measured):.6f} model {abs(model):.6f} (rel err {mag_err:.2e}), "
          f"phase sim {math.degrees(np.angle(measured)):.3f} model {math.degrees(np.angle(model)):.3f} deg")
    assert mag_err < MAG_TOL, label
    assert phase_err < PHASE_TOL, label


# ---------------------------------------------------------------- the plant matrices
def test_plant_discretization_is_the_simulations():
    """The relative-coordinate ZOH model equals Plant's own ZOH of mode (-1, 1) for the torque input."""
    plant = Plant()
    phi_z, gamma_z, _ = linear.plant_discrete()
    t = np.eye(N_STATE)
    t[TM1, TA] = t[TM2, TA] = -plant.p["N_g"]
    ti = np.linalg.inv(t)
    rows = np.array(plant._discrete((-1, 1), DT))
    phi_x, gam_x = rows[:, :N_STATE], rows[:, N_STATE:]
    torque_in = 0.5 * (gam_x[:, 0] + gam_x[:, 1]) / plant.p["k_t"]
    np.testing.assert_allclose(ti @ phi_z @ t, phi_x, rtol=1e-9, atol=1e-9 * np.abs(phi_x).max())
    np.testing.assert_allclose(ti @ gamma_z, torque_in, rtol=1e-9, atol=1e-9 * np.abs(torque_in).max())


# ---------------------------------------------------------------- rate loop
@pytest.mark.parametrize("f_hz", [1.0, 10.0, 50.0, 90.0])
def test_rate_loop_matches_closed_loop(f_hz):
    n = 600
    u = sine(RATE_AMP, f_hz, n)                      # deg/s
    loop = ClosedLoop(IDEAL_ENCODER, rate_input=True)
    y = [out["antenna_rate"] / DEG for out in loop.run(u)]
    model = linear.freq_response(linear.rate_loop_ss(IDEAL_ENCODER), [f_hz])[0]
    assert_gain_close(fitted_gain(RATE_AMP, y, f_hz), model, f"rate loop {f_hz:g} Hz")


# ---------------------------------------------------------------- position loop
@pytest.mark.parametrize("params, label", [(IDEAL_ENCODER, "with ff"), (NO_FF, "without ff")])
@pytest.mark.parametrize("f_hz", [0.5, 1.5, 16.0, 40.0])
def test_position_loop_matches_closed_loop(f_hz, params, label):
    n = 3200                                     # 16 s: the slow PI pole (0.85 s) has died out
    u = sine(POSITION_AMP, f_hz, n)                      # deg
    loop = ClosedLoop(params)
    y = [out["antenna_position"] / DEG for out in loop.run(u)]
    model = linear.freq_response(linear.position_loop_ss(params), [f_hz])[0]
    assert_gain_close(fitted_gain(POSITION_AMP, y, f_hz), model, f"position loop {label} {f_hz:g} Hz")


# ---------------------------------------------------------------- bandwidths (Table 3)
def test_bandwidths_reproduce_table_3():
    bw_rate = linear.bandwidth(linear.rate_loop_ss())
    bw_ff = linear.bandwidth(linear.position_loop_ss())
    bw_noff = linear.bandwidth(linear.position_loop_ss({"PositionController": {"k_ff": 0.0}}))
    print(f"bandwidths: rate loop {bw_rate:.3f} Hz, position loop {bw_ff:.3f} Hz with feedforward, "
          f"{bw_noff:.4f} Hz without")
    # Table 3 / Fig. 11: rate-loop bandwidth 70 Hz
    assert bw_rate == pytest.approx(TARGETS["rate_loop_bandwidth"], rel=0.1)
    # Section II.C's direct feedforward: in the small-signal limit 40 Hz, 2.5 times Table 3's 16 Hz
    # (which the co-simulation shows where the acceleration limit acts: tests/orchestrator)
    assert 35.0 < bw_ff < 45.0
    # the other explanation of Fig. 12: a first-order filter on the feedforward rate, its time constant
    # calibrated to 16 Hz (11 ms)
    bw_filtered = linear.bandwidth(linear.position_loop_ss({"PositionController": {"tau_ff": FEEDFORWARD_FILTER_16HZ}}))
    assert bw_filtered == pytest.approx(TARGETS["position_loop_bandwidth_ff"], rel=0.1)
    # Fig. 12: 1.6 Hz without feedforward (1.5 Hz with the PI gains of Table 2 and a fast rate loop)
    assert 0.9 * 1.5 <= bw_noff <= 1.1 * 1.6


def test_dc_gains():
    assert linear.dc_gain(linear.position_loop_ss()) == pytest.approx(1.0, abs=1e-9)
    # the command gain makes up for the drive's viscous damping: a static rate-loop gain of 1
    assert linear.dc_gain(linear.rate_loop_ss()) == pytest.approx(1.0, abs=1e-12)
    # with RateLoop.d_drive = 0 (the command through k_rp alone) the motors' damping leaves a droop
    droop = linear.dc_gain(linear.rate_loop_ss({"RateLoop": {"d_drive": 0.0}}))
    assert droop == pytest.approx(1.0 / (1.0 + defaults("RateLoop")["d_drive"] / (1.2 * defaults("RateLoop")["k_rp"])),
                                  rel=1e-9)


def test_bandwidth_is_nan_when_never_3_db_down():
    a = np.array([[0.0]])
    ss = (a, np.array([[1.0]]), np.array([[1.0]]), np.zeros((1, 1)), DT)   # a pure delay: |G| = 1
    assert math.isnan(linear.bandwidth(ss))


# ---------------------------------------------------------------- Jacobi coupling
def jacobi_run(params, commands, rate_input=False):
    """The cores coupled as orchestrator/engine/master.py's Jacobi master couples the FMUs, wired as
    components.cores.wiring wires them.

    At each sample every output is read with the inputs still held from the previous
    sample (and the states already advanced), then all inputs are set, then all step.
    """
    loop = ClosedLoop(params, rate_input=rate_input)
    stages = loop.stages
    signals = [0.0] * (2 + sum(len(core.OUTPUTS) for _, core, _, _ in stages))
    held = {name: [0.0] * len(core.INPUTS) for name, core, _, _ in stages}
    record = []
    for c in commands:
        signals[0] = c * DEG
        for name, core, _, first in stages:
            out = core.signals(*held[name]) if core.FEEDTHROUGH else core.signals()
            signals[first:first + len(out)] = out
            if name == "Plant":
                record.append(dict(zip(core.OUTPUTS, out)))
        for name, _, feeds, _ in stages:          # exchange
            held[name] = [signals[i] for i in feeds]
        for name, core, _, _ in stages:           # step
            core.step(*held[name])
    return record


def jacobi_params(k_rate):
    return {"Plant": {"encoder_resolution": 0.0}, "RateLoop": {"k_rate": k_rate}}


@pytest.mark.parametrize("f_hz", [2.0, 20.0])
def test_jacobi_rate_loop_model_matches_jacobi_coupling(f_hz):
    params = jacobi_params(0.6)
    u = sine(RATE_AMP, f_hz, 600)
    y = [out["antenna_rate"] / DEG for out in jacobi_run(params, u, rate_input=True)]
    model = linear.freq_response(linear.jacobi_rate_loop_ss(params=params, delays=2), [f_hz])[0]
    assert_gain_close(fitted_gain(RATE_AMP, y, f_hz), model, f"Jacobi rate loop {f_hz:g} Hz")


@pytest.mark.parametrize("f_hz", [1.0, 10.0])
def test_jacobi_position_loop_model_matches_jacobi_coupling(f_hz):
    params = jacobi_params(JACOBI_STABLE["RateLoop.k_rate"])
    u = sine(POSITION_AMP, f_hz, 3200)
    y = [out["antenna_position"] / DEG for out in jacobi_run(params, u)]
    model = linear.freq_response(linear.jacobi_position_loop_ss(params=params), [f_hz])[0]
    assert_gain_close(fitted_gain(POSITION_AMP, y, f_hz), model, f"Jacobi position loop {f_hz:g} Hz")


def test_jacobi_stability():
    limit = linear.jacobi_stability_limit()
    limit_pos = linear.jacobi_stability_limit(loop="position")
    r = {kr: (linear.jacobi_rate_loop_radius(kr), linear.jacobi_position_loop_radius(kr)) for kr in (1.2, 0.3)}
    print(f"Jacobi k_rate limit: rate loop {limit:.4f}, position loop {limit_pos:.4f}; "
          f"spectral radius rate/position loop at 1.2: {r[1.2][0]:.4f}/{r[1.2][1]:.5f}, "
          f"at 0.3: {r[0.3][0]:.4f}/{r[0.3][1]:.5f}")
    # the paper's k_rate = 1.2 (Table 2) is unstable under Jacobi coupling; the documented set is stable
    assert r[1.2][0] > 1.0 and r[1.2][1] > 1.0
    assert r[0.3][0] < 1.0 and r[0.3][1] < 1.0
    assert JACOBI_STABLE["RateLoop.k_rate"] < limit < 1.2
    assert linear.jacobi_rate_loop_radius(limit * 0.999) < 1.0 < linear.jacobi_rate_loop_radius(limit * 1.001)
    # no delay: the Gauss-Seidel loop of rate_loop_ss
    a0 = linear.rate_loop_ss()[0]
    assert linear.jacobi_rate_loop_radius(1.2, delays=0) == pytest.approx(linear.spectral_radius(a0))
