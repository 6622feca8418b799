"""Wind gusts: the torque of a Davenport-spectrum wind on the antenna, sampled at 5 ms.

The wind speed at the antenna is ``V + v(t)``: the mean speed ``V`` and a gust ``v``
whose one-sided power spectral density is Davenport's,

    S_v(f) = 4 kappa V^2 x^2 / (f (1 + x^2)^(4/3)),   x = L f / V,

with the length scale ``L`` (1200 m) and the surface drag coefficient ``kappa``. Its
variance is ``6 kappa V^2``, so the turbulence intensity ``I = sigma_v / V`` gives
``kappa = I^2 / 6``; over a band [f_a, f_b] the variance is

    sigma_v^2 ((1 + x_a^2)^(-1/3) - (1 + x_b^2)^(-1/3)).

The torque about the azimuth axis follows the quadratic velocity law of the DSN
antenna studies, with the dish convention (area ``pi D^2 / 4``, moment arm ``D``):

    T = C_T (rho / 2) (pi D^2 / 4) D (V + v) |V + v|

(``docs/LQG.md`` argues the size and the coefficient of this small telescope).

**Generation: a sum of sinusoids** (the spectral representation method). The band
[f_min, f_max] is split into ``components`` bins of equal width in log f; bin ``i``
holds one cosine of amplitude ``sqrt(2 sigma_i^2)``, ``sigma_i^2`` the spectrum's
variance over that bin (the closed form above), at a frequency drawn uniformly inside
the bin and with a uniformly drawn phase: the generated gust has exactly the band's
variance and, averaged over each bin, its spectrum; random frequencies keep it from
repeating. The draws come from ``random.Random(seed)``, whose ``random()`` sequence
Python guarantees across versions; the cosines, powers and logarithms of the set-up
are computed here with float arithmetic alone (``_cos``, ``_exp``, ``_log``), not with
the platform's libm, whose last bits may differ. Each sample then advances every
cosine by the exact recurrence ``y[k+1] = 2 cos(w dt) y[k] - y[k-1]`` and adds them
with ``math.fsum`` (correctly rounded): the same seed gives the same bits on every
Python and every host.

Standard library only (this module runs inside the Wind FMU).
"""

import math
import random

from .parameters import SAMPLE_TIME, with_defaults

_LN2 = 0.6931471805599453
_TWO_PI = 6.283185307179586


# ------------------------------------------------------------------ float arithmetic alone
def _exp(x):
    """e**x from + - * / and ldexp (exact): the same bits on every platform."""
    k = int(round(x / _LN2))
    r = x - k * _LN2
    term, total = 1.0, 1.0
    for n in range(1, 24):
        term = term * r / n
        total += term
    return math.ldexp(total, k)


def _log(x):
    """ln x (x > 0) from frexp (exact) and the series of 2 atanh(s)."""
    if not x > 0.0:
        raise ValueError(f"log of {x!r}")
    m, e = math.frexp(x)                 # x = m 2**e, 0.5 <= m < 1
    if m < 0.7071067811865476:
        m, e = 2.0 * m, e - 1
    s = (m - 1.0) / (m + 1.0)            # |s| < 0.172
    s2 = s * s
    term, total = s, 0.0
    for n in range(0, 30):
        total += term / (2 * n + 1)
        term *= s2
    return 2.0 * total + e * _LN2


def _pow(x, y):
    """x**y for x > 0."""
    return _exp(y * _log(x))


def _cos(x):
    """cos x, reduced to [-pi, pi] and summed as its Taylor series."""
    k = round(x / _TWO_PI)
    r = x - k * _TWO_PI
    r2 = r * r
    term, total = 1.0, 1.0
    for n in range(1, 20):
        term = -term * r2 / ((2 * n - 1) * (2 * n))
        total += term
    return total


# ------------------------------------------------------------------ the spectrum
def davenport(f, mean_speed, turbulence_intensity, length_scale):
    """Davenport's one-sided gust spectrum S_v(f), (m/s)^2/Hz, at ``f`` Hz (> 0)."""
    v = mean_speed
    if v <= 0.0:
        return 0.0
    kappa = turbulence_intensity ** 2 / 6.0
    x = length_scale * f / v
    return 4.0 * kappa * v * v * x * x / (f * (1.0 + x * x) ** (4.0 / 3.0))


def band_variance(f_a, f_b, mean_speed, turbulence_intensity, length_scale):
    """The gust variance (m/s)^2 of Davenport's spectrum between ``f_a`` and ``f_b`` Hz (closed form)."""
    if mean_speed <= 0.0:
        return 0.0
    sigma2 = (turbulence_intensity * mean_speed) ** 2
    xa = length_scale * f_a / mean_speed
    xb = length_scale * f_b / mean_speed
    return sigma2 * (_pow(1.0 + xa * xa, -1.0 / 3.0) - _pow(1.0 + xb * xb, -1.0 / 3.0))


class Wind:
    """Gust torque on the antenna (N m) and wind speed (m/s), one sample every 5 ms.

    No inputs. ``signals()`` gives this sample's outputs, ``step()`` moves to the next
    sample (``output_values``/``advance`` are the same calls under the names of the
    other sources).
    """

    INPUTS = ()
    OUTPUTS = ("disturbance_torque", "wind_speed")
    FEEDTHROUGH = False         # no inputs: the outputs follow from the seed and the sample index

    def __init__(self, **params):
        p = with_defaults("Wind", params)
        if not p["f_min"] < p["f_max"]:
            raise ValueError(f"Wind.f_max = {p['f_max']!r} Hz must exceed Wind.f_min = {p['f_min']!r} Hz")
        nyquist = 0.5 / SAMPLE_TIME
        if p["f_max"] > nyquist:
            raise ValueError(f"Wind.f_max = {p['f_max']!r} Hz is above the {nyquist:g} Hz Nyquist frequency "
                             f"of the 5 ms sample")
        self.p = p
        self.dt = SAMPLE_TIME
        self.torque_gain = p["torque_coefficient"] * 0.5 * p["air_density"] * (math.pi * p["size"] ** 2 / 4.0) \
            * p["size"]
        """N m per (m/s)^2: T = torque_gain (V + v) |V + v|."""
        self.frequencies, self.amplitudes, self.phases = self._components()
        self.reset()

    def _components(self):
        """(frequencies Hz, amplitudes m/s, phases rad) of the cosines, drawn from the seed."""
        p = self.p
        n = int(p["components"])
        rng = random.Random(int(p["seed"]))
        lo, hi = p["f_min"], p["f_max"]
        span = _log(hi / lo)
        edges = [lo] + [lo * _exp(span * i / n) for i in range(1, n)] + [hi]
        freqs, amps, phases = [], [], []
        for i in range(n):
            a, b = edges[i], edges[i + 1]
            var = band_variance(a, b, p["mean_speed"], p["turbulence_intensity"], p["length_scale"])
            freqs.append(a + (b - a) * rng.random())
            amps.append(math.sqrt(2.0 * var) if var > 0.0 else 0.0)
            phases.append(_TWO_PI * rng.random())
        return freqs, amps, phases

    def variance(self):
        """The gust variance (m/s)^2 of the generated signal: the Davenport variance of [f_min, f_max]."""
        return math.fsum(a * a / 2.0 for a in self.amplitudes)

    def reset(self):
        dt = self.dt
        self.k = 0
        self._c = [2.0 * _cos(_TWO_PI * f * dt) for f in self.frequencies]
        self._y = [a * _cos(ph) for a, ph in zip(self.amplitudes, self.phases)]
        self._y_prev = [a * _cos(ph - _TWO_PI * f * dt)
                        for a, ph, f in zip(self.amplitudes, self.phases, self.frequencies)]

    # ------------------------------------------------------------ sample by sample
    def gust(self):
        """The gust speed v (m/s) of this sample."""
        return math.fsum(self._y)

    def output_values(self):
        """(disturbance torque N m, wind speed m/s) of this sample."""
        w = self.p["mean_speed"] + math.fsum(self._y)
        return self.torque_gain * w * abs(w), w

    def signals(self):
        return self.output_values()

    def advance(self):
        """Move to the next sample."""
        y = self._y
        self._y = [c * a - b for c, a, b in zip(self._c, y, self._y_prev)]
        self._y_prev = y
        self.k += 1

    step = advance

    def run(self, n):
        """The next ``n`` samples as (torques, wind speeds), advancing past them."""
        torques, speeds = [], []
        for _ in range(n):
            t, w = self.output_values()
            torques.append(t)
            speeds.append(w)
            self.advance()
        return torques, speeds
