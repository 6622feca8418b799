"""components.cores.wind: the Davenport gusts and their torque, sample by sample, the same in every Python."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate
from scipy.signal import welch

from antenna_testbed.components.cores import wind as W
from antenna_testbed.components.cores.parameters import ParameterError, SAMPLE_TIME, check, defaults, table
from antenna_testbed.components.cores.wind import Wind, band_variance, davenport

ROOT = Path(__file__).resolve().parents[2]
FS = 1.0 / SAMPLE_TIME


def gusts(w, n):
    out = []
    for _ in range(n):
        out.append(w.gust())
        w.advance()
    return np.array(out)


# ------------------------------------------------------------------ the spectrum and the variance
def test_the_generated_variance_is_the_davenport_variance_of_the_band():
    p = defaults("Wind")
    w = Wind()
    closed = band_variance(p["f_min"], p["f_max"], p["mean_speed"], p["turbulence_intensity"], p["length_scale"])
    quad = integrate.quad(lambda lf: davenport(math.exp(lf), p["mean_speed"], p["turbulence_intensity"],
                                               p["length_scale"]) * math.exp(lf),
                          math.log(p["f_min"]), math.log(p["f_max"]), limit=500, epsrel=1e-10)[0]
    assert w.variance() == pytest.approx(closed, rel=1e-12)       # the bins add up to the band
    assert closed == pytest.approx(quad, rel=1e-7)                 # and the closed form is the spectrum's integral
    # the whole spectrum's variance is 6 kappa V^2 = (I V)^2: the band holds all but its tails
    assert closed == pytest.approx((p["turbulence_intensity"] * p["mean_speed"]) ** 2, rel=0.01)
    assert closed < (p["turbulence_intensity"] * p["mean_speed"]) ** 2


@pytest.mark.parametrize("seed", [1, 2])
def test_the_welch_spectrum_follows_davenport_band_by_band(seed):
    """Welch's PSD of 2^16 samples (328 s), integrated over bands of 8 generator bins (0.62 octave)
    from 0.2 to 45 Hz, against Davenport's variance of the same band: within 15 %."""
    w = Wind(seed=seed)
    p = w.p
    v = gusts(w, 2 ** 16)
    f, s = welch(v, fs=FS, nperseg=4096)
    df = f[1] - f[0]
    n = p["components"]
    edges = p["f_min"] * (p["f_max"] / p["f_min"]) ** (np.arange(n + 1) / n)
    ratios = []
    for j in range(0, n, 8):
        a, b = edges[j], edges[min(j + 8, n)]
        if a < 0.2 or b > 45.0:
            continue
        inside = (f >= a) & (f < b)
        ratios.append(s[inside].sum() * df / band_variance(a, b, p["mean_speed"], p["turbulence_intensity"],
                                                           p["length_scale"]))
    assert len(ratios) >= 10
    assert np.all(np.abs(np.array(ratios) - 1.0) < 0.15), np.round(ratios, 3)


def test_the_spectrum_falls_as_f_to_the_minus_five_thirds():
    """The inertial range: a least-squares line through the log of the mean PSD in 1/3-octave bands
    (not aligned with the generator's bins) against log f, from 2 to 40 Hz, has Davenport's slope, -5/3."""
    w = Wind(seed=3)
    v = gusts(w, 2 ** 15)
    f, s = welch(v, fs=FS, nperseg=1024)
    df = f[1] - f[0]
    centres = 2.0 * 2.0 ** (np.arange(13) / 3.0)                   # 2 to 32 Hz, up to 40 Hz at the top edge
    level = [s[(f >= c * 2 ** (-1 / 6)) & (f < c * 2 ** (1 / 6))].sum() * df / (c * (2 ** (1 / 6) - 2 ** (-1 / 6)))
             for c in centres]
    slope = np.polyfit(np.log(centres), np.log(level), 1)[0]
    p = w.p
    expected = np.polyfit(np.log(centres), np.log([davenport(c, p["mean_speed"], p["turbulence_intensity"],
                                                             p["length_scale"]) for c in centres]), 1)[0]
    assert expected == pytest.approx(-5.0 / 3.0, abs=0.02)
    assert slope == pytest.approx(expected, abs=0.1)


@pytest.mark.parametrize("seed", [1, 4])
def test_the_rms_of_a_record_is_the_bands(seed):
    """Over a record 16 times the longest period generated (f_min = 0.05 Hz), the gusts' RMS is the
    band's sigma within 3 %, and the torque's mean and RMS follow from the quadratic law."""
    w = Wind(seed=seed, f_min=0.05)
    n = 2 ** 16
    torques, speeds = w.run(n)
    v = np.array(speeds) - w.p["mean_speed"]
    assert np.sqrt(np.mean(v ** 2)) == pytest.approx(math.sqrt(w.variance()), rel=0.03)
    g, mean = w.torque_gain, w.p["mean_speed"]
    sigma2 = w.variance()
    t = np.array(torques)
    assert t.mean() == pytest.approx(g * (mean ** 2 + sigma2), rel=0.02)
    # a Gaussian gust: Var[(V + v)^2] = 4 V^2 sigma^2 + 2 sigma^4
    assert t.std() == pytest.approx(g * math.sqrt(4 * mean ** 2 * sigma2 + 2 * sigma2 ** 2), rel=0.06)


def test_the_torque_is_the_quadratic_law_of_the_wind_speed():
    w = Wind(seed=2)
    p = w.p
    assert w.torque_gain == pytest.approx(p["torque_coefficient"] * 0.5 * p["air_density"]
                                          * math.pi * p["size"] ** 2 / 4 * p["size"], rel=1e-15)
    for _ in range(500):
        t, speed = w.output_values()
        assert speed == p["mean_speed"] + w.gust()
        assert t == w.torque_gain * speed * abs(speed)
        w.advance()
    # the coefficient's sign turns the torque; no wind, no torque
    a, b = Wind(seed=5).run(50)[0], Wind(seed=5, torque_coefficient=-0.1).run(50)[0]
    assert b == [-x for x in a]
    assert set(Wind(mean_speed=0.0).run(50)[0]) == {0.0}
    # no turbulence: the steady wind's torque
    assert set(Wind(turbulence_intensity=0.0, mean_speed=10.0).run(20)[0]) == {w.torque_gain * 100.0}


def test_the_recurrence_is_the_sum_of_cosines():
    """After 20 000 samples (100 s), the gust from the recurrence equals sum a cos(2 pi f t + phase)
    evaluated directly, to 1e-8 of sigma (the recurrence's rounding, added up over the run)."""
    w = Wind(seed=7)
    k = 20_000
    for _ in range(k):
        w.advance()
    t = k * SAMPLE_TIME
    direct = sum(a * math.cos(2 * math.pi * f * t + ph) for f, a, ph in zip(w.frequencies, w.amplitudes, w.phases))
    assert abs(w.gust() - direct) < 1e-8 * math.sqrt(w.variance())


def test_each_bin_holds_one_frequency_and_the_draws_are_uniform():
    w = Wind(seed=11)
    p = w.p
    n = p["components"]
    edges = p["f_min"] * (p["f_max"] / p["f_min"]) ** (np.arange(n + 1) / n)
    f = np.array(w.frequencies)
    assert np.all((f >= edges[:-1] * (1 - 1e-12)) & (f <= edges[1:] * (1 + 1e-12)))
    position = (f - edges[:-1]) / (edges[1:] - edges[:-1])
    phases = np.array(w.phases) / (2 * math.pi)
    for u in (position, phases):
        assert 0.0 <= u.min() and u.max() < 1.0
        assert abs(u.mean() - 0.5) < 0.07                        # 200 uniform draws: sd of the mean 0.02


# ------------------------------------------------------------------ repeatable by seed
def test_the_same_seed_gives_the_same_bits_and_other_seeds_other_gusts():
    a = Wind(seed=3).run(2000)
    assert Wind(seed=3).run(2000) == a
    b = Wind(seed=4).run(2000)
    assert b[0] != a[0]
    corr = np.corrcoef(np.diff(a[0]), np.diff(b[0]))[0, 1]
    assert abs(corr) < 0.2                                         # independent gusts, not a shifted copy
    w = Wind(seed=3)
    w.run(700)
    w.reset()
    assert w.run(2000) == a                                        # reset: from the start again


def test_the_set_up_arithmetic_needs_no_libm():
    for x in (0.0, 1e-9, 0.3, 1.0, 2.5, -3.1, 3.14159, 6.2, 40.0, 1234.5):
        assert W._cos(x) == pytest.approx(math.cos(x), abs=2e-15 * max(1.0, abs(x)))
    for x in (-30.0, -1.0, 0.0, 1e-8, 0.5, 1.0, 7.3, 200.0):
        assert W._exp(x) == pytest.approx(math.exp(x), rel=2e-15)
    for x in (1e-300, 1e-6, 0.5, 0.70710678, 1.0, 2.0, 3.0, 1e8):
        assert W._log(x) == pytest.approx(math.log(x), abs=1e-15 * max(1.0, abs(math.log(x))))
    with pytest.raises(ValueError):
        W._log(0.0)


def pythons():
    """Other CPythons from 3.10 on (pyenv's), by version."""
    found = {}
    here = "%d.%d" % sys.version_info[:2]
    for exe in sorted(Path.home().glob(".pyenv/versions/3.*/bin/python3")):
        try:
            out = subprocess.run([str(exe), "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                                 capture_output=True, text=True, timeout=30).stdout.strip()
        except OSError:
            continue
        if out and out != here and tuple(map(int, out.split("."))) >= (3, 10):
            found.setdefault(out, str(exe))
    return found


SAMPLES = "import json, sys; sys.path.insert(0, sys.argv[1]); from components.cores.wind import Wind; " \
          "t, w = Wind(seed=9, mean_speed=12.0).run(3000); print(json.dumps([x.hex() for x in t + w]))"


def test_every_python_on_the_machine_gives_the_same_gusts():
    """The core under the other Pythons from 3.10 on (3.12 made sum() compensated): bit for bit this one's."""
    others = pythons()
    if not others:
        pytest.skip("no other Python on this machine")
    t, w = Wind(seed=9, mean_speed=12.0).run(3000)
    ours = [x.hex() for x in t + w]
    for name, exe in others.items():
        proc = subprocess.run([exe, "-I", "-c", SAMPLES, str(ROOT)], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, f"{name}: {proc.stderr[-2000:]}"
        assert json.loads(proc.stdout) == ours, f"{name} gives other gusts"


# ------------------------------------------------------------------ parameters
def test_every_wind_parameter_is_documented_and_chosen():
    for name, p in table("Wind").items():
        assert p.description and p.unit and p.origin == "chosen", name
        assert p.source.startswith("chosen:"), name
        assert check("Wind", name, p.value) == p.value


@pytest.mark.parametrize("name, value, fragment", [
    ("mean_speed", -1.0, "Wind.mean_speed = -1 m/s is out of range; allowed: 0 to 50 m/s"),
    ("f_max", 150.0, "Wind.f_max = 150 Hz is out of range; allowed: 1e-06 to 100 Hz"),
    ("seed", -3, "Wind.seed = -3 1 is out of range"),
    ("seed", 2.5, "Wind.seed = 2.5 is not an integer"),
    ("components", 0, "Wind.components = 0 1 is out of range; allowed: 1 to 5000"),
    ("turbulence_intensity", math.nan, "is not finite"),
])
def test_bad_values_are_refused_naming_the_value_and_the_range(name, value, fragment):
    with pytest.raises(ParameterError) as err:
        check("Wind", name, value)
    assert fragment in str(err.value)


def test_a_band_that_is_empty_is_refused():
    with pytest.raises(ValueError, match=r"Wind.f_max = 0.5 Hz must exceed Wind.f_min = 2.0 Hz"):
        Wind(f_min=2.0, f_max=0.5)
    with pytest.raises(ValueError, match=r"unknown Wind parameter\(s\) \['speed'\]"):
        Wind(speed=3.0)
