"""orchestrator.studies.analysis on systems whose answers are known in closed form."""

import math

import numpy as np
import pytest
from scipy import signal

from antenna_testbed.orchestrator.studies import analysis
from antenna_testbed.orchestrator.studies.analysis import AnalysisError, bandwidth_hz, derivative, overshoot, peak_abs, settling_time, sine_gain, steady_state_error

TAU = 0.01                              # s, first-order lag 1/(tau s + 1)
F_CORNER = 1.0 / (2.0 * math.pi * TAU)  # Hz, its -3.01 dB (half-power) frequency
HALF_POWER_DB = 20.0 * math.log10(1.0 / math.sqrt(2.0))   # -3.0103 dB

ZETA, WN = 0.5, 1.0                     # second-order step response, Fig. 13 style
# 2 % settling time of wn^2 / (s^2 + 2 zeta wn s + wn^2), zeta = 0.5, wn = 1 rad/s:
# the last time |y - 1| = 0.02, found with scipy.optimize.brentq on the analytic step
# response 1 - exp(-zeta t) sin(wd t + acos(zeta)) / sqrt(1 - zeta^2) (8.0763490 s);
# scipy.signal.step on a 1e-4 s grid puts the first sample inside the band at 8.0764 s.
SETTLING_2PCT = 8.0763490
OVERSHOOT = math.exp(-ZETA * math.pi / math.sqrt(1.0 - ZETA ** 2))   # 0.163034


def lag_gain(f, tau=TAU):
    return 1.0 / (1j * 2.0 * math.pi * f * tau + 1.0)


def second_order_step(t):
    wd = WN * math.sqrt(1.0 - ZETA ** 2)
    return 1.0 - np.exp(-ZETA * WN * t) * np.sin(wd * t + math.acos(ZETA)) / math.sqrt(1.0 - ZETA ** 2)


# ------------------------------------------------------------------ bandwidth_hz
def test_bandwidth_of_first_order_lag_from_analytic_gains():
    freqs = np.logspace(-1, 3, 401)        # 100 points per decade
    gains = lag_gain(freqs)
    # half-power point of 1/(tau s + 1) is 1/(2 pi tau); interpolation error ~1e-5 here
    assert bandwidth_hz(freqs, gains, dbdrop=HALF_POWER_DB) == pytest.approx(F_CORNER, rel=1e-4)
    # -3 dB exactly is slightly below the corner: |G|^2 = 10**-0.3 -> f/fc = sqrt(10**0.3 - 1)
    expected = F_CORNER * math.sqrt(10.0 ** 0.3 - 1.0)
    assert bandwidth_hz(freqs, gains) == pytest.approx(expected, rel=1e-4)
    assert bandwidth_hz(freqs, gains) < bandwidth_hz(freqs, gains, dbdrop=HALF_POWER_DB)
    # a deeper drop lies further out: -20 dB at f/fc = sqrt(99)
    assert bandwidth_hz(freqs, gains, dbdrop=-20.0) == pytest.approx(F_CORNER * math.sqrt(99.0), rel=1e-3)


def test_bandwidth_interpolates_in_log_frequency():
    # two points a decade apart, 0 dB and -6 dB: -3 dB is halfway in log f
    assert bandwidth_hz([1.0, 10.0], [1.0, 10 ** (-6 / 20)]) == pytest.approx(math.sqrt(10.0), rel=1e-12)


def test_bandwidth_uses_reference_and_first_drop():
    freqs = np.array([1.0, 2.0, 4.0, 8.0, 16.0])
    # a resonant peak (+6 dB) then a drop: relative to gains[0] = 1 the level is
    # 0, +6.0, 0, -0.9, -20 dB: the first crossing of -3 dB lies between 8 and 16 Hz
    gains = np.array([1.0, 2.0, 1.0, 0.9, 0.1])
    bw = bandwidth_hz(freqs, gains)
    assert 8.0 < bw < 16.0
    x = math.log10(8.0) + (-3.0 - 20 * math.log10(0.9)) / (20 * math.log10(0.1 / 0.9)) * math.log10(2.0)
    assert bw == pytest.approx(10.0 ** x, rel=1e-12)
    # relative to a reference of 1.3 the level at 8 Hz is -3.19 dB: crossing between 4 and 8 Hz
    bw_ref = bandwidth_hz(freqs, gains, reference=1.3)
    assert 4.0 < bw_ref < 8.0
    # the reference is a magnitude: a negative or complex reference of the same size agrees
    assert bandwidth_hz(freqs, gains, reference=-1.3) == bw_ref
    assert bandwidth_hz(freqs, gains, reference=1.3j) == bw_ref


def test_bandwidth_is_nan_when_the_gain_never_drops():
    freqs = np.logspace(-1, 0, 11)
    assert math.isnan(bandwidth_hz(freqs, lag_gain(freqs)))   # grid ends below the 15.9 Hz corner


def test_bandwidth_below_the_grid_raises():
    with pytest.raises(AnalysisError, match=r"lowest frequency, 1\.0 Hz.*below the frequencies|start the grid lower"):
        bandwidth_hz([1.0, 2.0], [0.5, 0.4], reference=1.0)


@pytest.mark.parametrize("dbdrop", [3.0, 0.0, math.nan, math.inf, -math.inf, [-3.0], "x", True, 1j])
def test_bandwidth_rejects_dbdrop(dbdrop):
    with pytest.raises(AnalysisError, match=r"dbdrop = .* allowed"):
        bandwidth_hz([1.0, 2.0], [1.0, 0.1], dbdrop=dbdrop)
    with pytest.raises(ValueError):      # an AnalysisError is a ValueError
        bandwidth_hz([1.0, 2.0], [1.0, 0.1], dbdrop=dbdrop)


def test_bandwidth_rejects_bad_arrays():
    with pytest.raises(AnalysisError, match=r"freqs\[1\] = 1\.0 Hz does not follow freqs\[0\] = 2\.0 Hz"):
        bandwidth_hz([2.0, 1.0], [1.0, 0.1])
    with pytest.raises(AnalysisError, match=r"freqs\[0\] = 0\.0 Hz.*> 0 Hz"):
        bandwidth_hz([0.0, 1.0], [1.0, 0.1])
    with pytest.raises(AnalysisError, match="gains has 3 values and freqs has 2"):
        bandwidth_hz([1.0, 2.0], [1.0, 0.5, 0.1])
    with pytest.raises(AnalysisError, match=r"gains\[1\] = .*nan.* not finite"):
        bandwidth_hz([1.0, 2.0], [1.0, math.nan])
    with pytest.raises(AnalysisError, match=r"gains\[0\] = 0j is zero"):
        bandwidth_hz([1.0, 2.0], [0.0, 0.1])
    with pytest.raises(AnalysisError, match=r"reference = 0 is zero"):
        bandwidth_hz([1.0, 2.0], [1.0, 0.1], reference=0)


# ------------------------------------------------------------------ sine_gain
def test_sine_gain_recovers_scale_and_delay_exactly():
    f, k, delay = 3.0, 2.5, 0.04          # Hz, gain, s: G = k exp(-j 2 pi f delay)
    t = np.arange(0.0, 4.0, 0.005)
    u = np.sin(2 * math.pi * f * t)
    y = 0.7 + k * np.sin(2 * math.pi * f * (t - delay))   # with an offset
    g = sine_gain(t, u, y, f)
    assert abs(g - k * np.exp(-2j * math.pi * f * delay)) < 1e-12
    assert abs(g) == pytest.approx(k, rel=1e-12)
    assert np.angle(g) == pytest.approx(-2 * math.pi * f * delay, abs=1e-12)


def test_sine_gain_uses_whole_periods_so_harmonics_do_not_leak():
    # 100 samples per period, record of 10.37 periods: only whole periods make the fit
    # orthogonal to the second harmonic; a window of 10.37 periods would bias it by ~1e-3
    f, dt = 2.0, 0.005
    t = np.arange(0.0, 10.37 / f, dt)
    u = np.cos(2 * math.pi * f * t)
    y = 0.8 * np.cos(2 * math.pi * f * t - 0.6) + 0.5 * np.sin(4 * math.pi * f * t + 0.3)
    g = sine_gain(t, u, y, f)
    assert abs(g - 0.8 * np.exp(-0.6j)) < 1e-12
    # the same fit over all 10.37 periods is measurably biased (the test can tell the difference)
    w = 2 * math.pi * f
    basis = np.column_stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)])
    c = np.linalg.lstsq(basis, y, rcond=None)[0]
    assert abs(complex(c[1], -c[2]) - 0.8 * np.exp(-0.6j)) > 1e-4


def test_sine_gain_discards_the_transient():
    f, dt = 5.0, 0.001
    t = np.arange(0.0, 3.0, dt)
    u = np.sin(2 * math.pi * f * t)
    y = 0.3 * np.sin(2 * math.pi * f * t + 1.0) + 4.0 * np.exp(-t / 0.05)   # decays by exp(-20) at 1 s
    exact = 0.3 * np.exp(1.0j)
    assert abs(sine_gain(t, u, y, f, discard=1.0) - exact) < 1e-7
    assert abs(sine_gain(t, u, y, f, discard_fraction=0.5) - exact) < 1e-10
    assert abs(sine_gain(t, u, y, f) - exact) > 1e-3        # kept: the transient biases the fit


def test_sine_gain_of_simulated_first_order_lag_gives_its_bandwidth():
    # a sampled record through scipy.signal.lsim, 200 samples per period, 1 s of
    # transient (100 time constants) discarded, then the bandwidth of the swept gains
    system = signal.lti([1.0], [TAU, 1.0])
    freqs = np.logspace(0.0, 2.0, 21)            # 1 to 100 Hz, corner at 15.9 Hz
    gains = []
    for f in freqs:
        dt = 1.0 / (200.0 * f)
        t = np.arange(0.0, 1.0 + 10.0 / f, dt)
        u = np.sin(2 * math.pi * f * t)
        _, y, _ = signal.lsim(system, u, t)
        g = sine_gain(t, u, y, f, discard=1.0)
        assert abs(g - lag_gain(f)) < 1e-3 * abs(lag_gain(f))
        gains.append(g)
    assert bandwidth_hz(freqs, gains, dbdrop=HALF_POWER_DB) == pytest.approx(F_CORNER, rel=0.01)


def test_sine_gain_rejects_bad_inputs():
    t = np.arange(0.0, 2.0, 0.005)
    u = np.sin(2 * math.pi * t)
    with pytest.raises(AnalysisError, match=r"f = 0\.2 Hz.*less than one period"):
        sine_gain(t, u, u, 0.2, discard=0.5)
    with pytest.raises(AnalysisError, match=r"f = 150\.0 Hz is not below the Nyquist frequency"):
        sine_gain(t, u, u, 150.0)
    with pytest.raises(AnalysisError, match=r"f = -1\.0 .*> 0"):
        sine_gain(t, u, u, -1.0)
    with pytest.raises(AnalysisError, match=r"discard = 2\.5 s leaves nothing"):
        sine_gain(t, u, u, 1.0, discard=2.5)
    with pytest.raises(AnalysisError, match=r"discard_fraction = 1\.0 .*0 <= discard_fraction < 1"):
        sine_gain(t, u, u, 1.0, discard_fraction=1.0)
    with pytest.raises(AnalysisError, match="both given"):
        sine_gain(t, u, u, 1.0, discard=0.5, discard_fraction=0.5)
    with pytest.raises(AnalysisError, match="y has 399 samples and t has 400"):
        sine_gain(t, u, u[1:], 1.0)
    with pytest.raises(AnalysisError, match=r"u has no component at f = 1\.0 Hz"):
        sine_gain(t, np.zeros_like(t), u, 1.0)
    with pytest.raises(AnalysisError, match=r"t\[2\] = .* does not follow t\[1\]"):
        sine_gain(np.r_[0.0, 1.0, 0.5, 2.0], np.ones(4), np.ones(4), 1.0)


# ------------------------------------------------------------------ settling time, overshoot
def test_settling_time_and_overshoot_of_second_order_step():
    t, y = signal.step(([WN ** 2], [1.0, 2 * ZETA * WN, WN ** 2]), T=np.linspace(0.0, 20.0, 200001))
    assert settling_time(t, y, 1.0, 0.02) == pytest.approx(SETTLING_2PCT, abs=1e-4)
    assert settling_time(t, y, 1.0, 0.02, interpolate=True) == pytest.approx(SETTLING_2PCT, abs=1e-6)
    assert overshoot(t, y, 1.0) == pytest.approx(OVERSHOOT, rel=1e-6)
    # the closed form agrees with the simulation
    np.testing.assert_allclose(y, second_order_step(t), atol=1e-9)


def test_settling_time_coarse_record_is_the_first_sample_inside():
    # at 5 ms samples (the test bed's rate) the answer is quantized to the sample interval
    t = np.arange(0.0, 20.0, 0.005)
    y = second_order_step(t)
    ts = settling_time(t, y, 1.0, 0.02)
    assert SETTLING_2PCT <= ts < SETTLING_2PCT + 0.005
    assert settling_time(t, y, 1.0, 0.02, interpolate=True) == pytest.approx(SETTLING_2PCT, abs=1e-5)


def test_settling_time_definition_edges():
    t = np.arange(6) * 0.1 + 2.0            # measured from t[0] = 2 s
    y = np.array([0.0, 0.5, 1.2, 0.96, 1.01, 1.0])
    # relative band: 5 % of the unit step; last sample outside is y[2] = 1.2 -> t[3] - t[0]
    assert settling_time(t, y, 1.0, 0.05) == pytest.approx(0.3)
    # absolute band 0.02: y[3] = 0.96 is outside -> t[4] - t[0]
    assert settling_time(t, y, 1.0, 0.02, relative=False) == pytest.approx(0.4)
    # a sample exactly on the edge is inside
    assert settling_time(t, np.array([0.0, 1.0, 1.5, 1.0, 1.0, 1.0]), 1.0, 0.5) == pytest.approx(0.1)
    # inside from the first sample
    assert settling_time(t, np.full(6, 1.0), 1.0, 0.1, relative=False) == 0.0
    # the last sample outside: never settles
    assert settling_time(t, np.r_[0.0, 1.0, 1.0, 1.0, 1.0, 1.5], 1.0, 0.05) == math.inf
    # relative to the step size, not to the target: a step from 10 to 11
    assert settling_time(t, 10.0 + y, 11.0, 0.05) == pytest.approx(0.3)
    # interpolation: from 1.2 at 0.2 s to 0.96 at 0.3 s, the 5 % edge 1.05 is met at 0.2625 s
    assert settling_time(t, y, 1.0, 0.05, interpolate=True) == pytest.approx(0.2625)
    # ... and from below: 0.5 at 0.1 s to 1.2 at 0.2 s enters the 0.4 band at 0.6, at 0.1143 s
    assert settling_time(t, np.r_[0.0, 0.5, 1.2, 1.0, 1.0, 1.0], 1.0, 0.4, interpolate=True) \
        == pytest.approx(0.1 + 0.1 * (0.1 / 0.7))


def test_overshoot_is_a_nonnegative_fraction_for_either_direction():
    t = np.arange(4.0)
    assert overshoot(t, [0.0, 0.5, 0.9, 1.0], 1.0) == 0.0
    assert overshoot(t, [0.0, 0.5, 1.25, 1.0], 1.0) == pytest.approx(0.25)
    assert overshoot(t, [2.0, 0.0, -0.5, 0.0], 0.0) == pytest.approx(0.25)   # downward step
    assert overshoot(t, [0.0, 0.02, 0.0225, 0.02], 0.02) == pytest.approx(0.125)


def test_time_domain_functions_reject_bad_inputs():
    t = np.arange(4.0)
    with pytest.raises(AnalysisError, match=r"target = 0\.0 equals y\[0\]"):
        settling_time(t, np.zeros(4), 0.0, 0.02)
    with pytest.raises(AnalysisError, match=r"band = -0\.1 .*> 0"):
        settling_time(t, np.ones(4), 0.0, -0.1)
    with pytest.raises(AnalysisError, match=r"target = 1\.0 equals y\[0\]: no step"):
        overshoot(t, np.ones(4), 1.0)
    with pytest.raises(AnalysisError, match=r"y\[2\] = .*nan.* not finite"):
        overshoot(t, [0.0, 1.0, math.nan, 1.0], 1.0)
    with pytest.raises(AnalysisError, match=r"target = 'a'"):
        overshoot(t, np.zeros(4), "a")
    with pytest.raises(AnalysisError, match=r"shape \(2, 2\)"):
        settling_time(np.arange(4.0).reshape(2, 2), np.zeros(4), 1.0)


# ------------------------------------------------------------------ steady state, peak, derivative
def test_steady_state_error_over_last_window():
    t = np.arange(0.0, 10.0 + 1e-9, 0.005)
    err = np.where(t < 8.0, 1.0, 0.0) + np.where(t >= 9.0, 0.002 * np.sin(2 * math.pi * 5 * t), 0.0)
    err[-1] = -0.003
    sse = steady_state_error(t, err, 1.0)
    assert isinstance(sse, analysis.SteadyStateError)
    assert sse.max_abs == pytest.approx(0.003)
    # 201 samples in [9, 10]: the sine sums to ~0 over its 5 whole periods, plus -0.003 at the end
    assert sse.mean == pytest.approx(-0.003 / 201, abs=1e-6)
    # the window reaches back into the 1.0 error before 8 s
    assert steady_state_error(t, err, 2.5).max_abs == 1.0
    mean, max_abs = steady_state_error(t, err, 0.0)     # the last sample alone
    assert (mean, max_abs) == (-0.003, 0.003)


def test_steady_state_error_rejects_window():
    t = np.arange(0.0, 1.0, 0.1)
    with pytest.raises(AnalysisError, match=r"window = 2\.0 s is longer than the 0\.9\d* s record"):
        steady_state_error(t, np.zeros_like(t), 2.0)
    with pytest.raises(AnalysisError, match=r"window = -1\.0"):
        steady_state_error(t, np.zeros_like(t), -1.0)


def test_peak_abs():
    assert peak_abs([0.5, -2.0, 1.0]) == 2.0
    with pytest.raises(AnalysisError, match="x has 0 samples; allowed: at least 1"):
        peak_abs([])
    with pytest.raises(AnalysisError, match=r"x\[1\] = .*inf.* not finite"):
        peak_abs([0.0, math.inf])


def test_derivative_is_a_backward_difference():
    t = np.array([0.0, 0.5, 1.0, 2.0])
    x = np.array([1.0, 2.0, 2.0, 5.0])
    np.testing.assert_array_equal(derivative(t, x), [2.0, 2.0, 0.0, 3.0])
    np.testing.assert_array_equal(derivative(t, x, initial=0.0), [0.0, 2.0, 0.0, 3.0])
    # a ramp at 1.4 deg/s sampled at 5 ms gives 1.4 deg/s at every sample
    ts = np.arange(0.0, 1.0, 0.005)
    np.testing.assert_allclose(derivative(ts, 1.4 * ts), 1.4, rtol=1e-9)
    with pytest.raises(AnalysisError, match="x has 3 samples and t has 4"):
        derivative(t, x[:3])
    with pytest.raises(AnalysisError, match="t has 1 samples; allowed: at least 2"):
        derivative([0.0], [1.0])
