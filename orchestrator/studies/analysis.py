"""Performance figures of recorded runs: arrays in, numbers out.

The figures of Table 3 of the paper (IPN Progress Report 42-157) are computed
here from sampled records, whatever produced them (the FMU co-simulation, the
in-process loop of ``components.cores.loop`` or a test signal):

    sine_gain           -- complex gain of a response at one frequency (least squares)
    bandwidth_hz        -- first frequency where the gain falls ``dbdrop`` dB (Figs. 11-12)
    settling_time       -- time after which a step response stays in a band (Fig. 13a)
    overshoot           -- fraction of the step beyond the target
    steady_state_error  -- mean and largest error over the end of a record (Fig. 14)
    peak_abs            -- largest magnitude of a signal
    derivative          -- backward difference, as the 5 ms controllers form rates

Time is in seconds and frequency in hertz; every other quantity keeps the unit
of the arrays passed in (the functions never convert units). Inputs are
checked; a bad one raises ``AnalysisError`` (a ``ValueError``) whose message
names the value and what is allowed. Only NumPy is used.
"""

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "AnalysisError",
    "SteadyStateError",
    "sine_gain",
    "bandwidth_hz",
    "settling_time",
    "overshoot",
    "steady_state_error",
    "peak_abs",
    "derivative",
]


class AnalysisError(ValueError):
    """An argument that an analysis function does not accept."""


class SteadyStateError(NamedTuple):
    """Servo error over the end of a record, in the unit of the error passed in."""

    mean: float
    """Mean of the (signed) error."""
    max_abs: float
    """Largest magnitude of the error."""


# ------------------------------------------------------------------ checks
def _num(x):
    """repr of a number as Python writes it (``1.0``, not ``np.float64(1.0)``)."""
    return repr(x.item()) if isinstance(x, np.generic) else repr(x)


def _scalar(name, value, *, positive=False, nonnegative=False, negative=False):
    """A finite real scalar as float, or AnalysisError naming it."""
    if isinstance(value, (bool, np.bool_)) or np.ndim(value) != 0:
        raise AnalysisError(f"{name} = {_num(value)} is not allowed; allowed: a finite real number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise AnalysisError(f"{name} = {_num(value)} is not allowed; allowed: a finite real number") from None
    if isinstance(value, complex) or not math.isfinite(x):
        raise AnalysisError(f"{name} = {_num(value)} is not allowed; allowed: a finite real number")
    if positive and not x > 0.0:
        raise AnalysisError(f"{name} = {_num(value)} is not allowed; allowed: a finite number > 0")
    if nonnegative and not x >= 0.0:
        raise AnalysisError(f"{name} = {_num(value)} is not allowed; allowed: a finite number >= 0")
    if negative and not x < 0.0:
        raise AnalysisError(f"{name} = {_num(value)} is not allowed; allowed: a finite number < 0")
    return x


def _array(name, values, *, complex_ok=False, min_len=1):
    """A finite one-dimensional float (or complex) array, or AnalysisError naming it."""
    try:
        a = np.asarray(values, dtype=complex if complex_ok else float)
    except (TypeError, ValueError):
        kind = "complex" if complex_ok else "real"
        raise AnalysisError(f"{name} is not an array of {kind} numbers") from None
    if a.ndim != 1:
        raise AnalysisError(f"{name} has shape {a.shape}; allowed: a one-dimensional array")
    if a.size < min_len:
        raise AnalysisError(f"{name} has {a.size} samples; allowed: at least {min_len}")
    bad = ~np.isfinite(a)
    if bad.any():
        k = int(np.argmax(bad))
        raise AnalysisError(f"{name}[{k}] = {_num(a[k])} is not finite; allowed: finite numbers only")
    return a


def _time(t, min_len=1):
    t = _array("t", t, min_len=min_len)
    if t.size > 1:
        steps = np.diff(t)
        if not (steps > 0.0).all():
            k = int(np.argmax(~(steps > 0.0)))
            raise AnalysisError(
                f"t[{k + 1}] = {_num(t[k + 1])} does not follow t[{k}] = {_num(t[k])}; "
                "allowed: strictly increasing times (s)")
    return t


def _same_length(t, name, x):
    if x.size != t.size:
        raise AnalysisError(f"{name} has {x.size} samples and t has {t.size}; allowed: as many as t")


# ------------------------------------------------------------------ frequency domain
def sine_gain(t, u, y, f, discard=0.0, *, discard_fraction=None):
    """Complex gain of ``y`` relative to ``u`` at the frequency ``f``.

    Each signal is fitted, in the least-squares sense, with
    ``c + a cos(2 pi f t) + b sin(2 pi f t)`` over the kept window, and its phasor
    is ``a - j b`` (so ``A cos(2 pi f t + phi)`` has the phasor ``A exp(j phi)``).
    The gain is the ratio of the phasors of ``y`` and ``u``.

    The kept window is the last whole number of periods ``1/f`` of the record
    after the discarded transient: from the end of the record back by
    ``floor(kept duration * f)`` periods, half-open at its start. Over whole
    periods the sine and cosine are orthogonal to the constant term and to
    every harmonic of ``f``, so an offset and harmonics (from a saturation or
    the encoder's quantization) do not bias the fit.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    u, y : array_like, shape (n,)
        Input and output samples, each in its own unit.
    f : float
        Frequency of the excitation, Hz; ``0 < f`` and below the Nyquist
        frequency of the largest sample interval of the kept window.
    discard : float, optional
        Seconds at the start of the record (from ``t[0]``) to drop as the
        transient; ``0 <= discard``. Default 0.
    discard_fraction : float, optional
        Alternatively, the fraction of the record's duration to drop,
        ``0 <= discard_fraction < 1``. Only one of ``discard`` (nonzero) and
        ``discard_fraction`` may be given.

    Returns
    -------
    complex
        ``Y/U``: magnitude in (unit of y)/(unit of u), angle in rad (negative
        for a lag).

    Raises
    ------
    AnalysisError
        If an array is not one-dimensional and finite, the lengths differ,
        ``t`` is not increasing, ``f`` or the discard is out of range, the
        kept window holds less than one period, or ``u`` has no component at ``f``.
    """
    t = _time(t, min_len=3)
    u = _array("u", u)
    y = _array("y", y)
    _same_length(t, "u", u)
    _same_length(t, "y", y)
    f = _scalar("f", f, positive=True)
    discard = _scalar("discard", discard, nonnegative=True)
    duration = float(t[-1] - t[0])
    if discard_fraction is not None:
        if discard != 0.0:
            raise AnalysisError(
                f"discard = {discard!r} s and discard_fraction = {_num(discard_fraction)} were both given; "
                "allowed: one of them")
        frac = _scalar("discard_fraction", discard_fraction, nonnegative=True)
        if not frac < 1.0:
            raise AnalysisError(
                f"discard_fraction = {_num(discard_fraction)} is not allowed; allowed: 0 <= discard_fraction < 1")
        discard = frac * duration
    if not discard < duration:
        raise AnalysisError(
            f"discard = {discard!r} s leaves nothing of a {_num(duration)} s record; "
            f"allowed: 0 <= discard < {_num(duration)} s")

    kept = duration - discard
    periods = math.floor(kept * f * (1.0 + 1e-12))   # a window of exactly n periods counts n
    if periods < 1:
        raise AnalysisError(
            f"f = {f!r} Hz: the kept {_num(kept)} s of the record hold less than one period; "
            f"allowed: f >= {_num(1.0 / kept)} Hz, or a longer record or a smaller discard")
    dt_min = float(np.min(np.diff(t)))
    start = t[-1] - periods / f
    keep = t > start + 1e-6 * dt_min          # half-open window (start, t[-1]]
    tk = t[keep]
    if tk.size < 3:
        raise AnalysisError(f"f = {f!r} Hz: the kept window holds {tk.size} samples; allowed: at least 3")
    dt_max = float(np.max(np.diff(tk)))
    nyquist = 0.5 / dt_max
    if not f < nyquist:
        raise AnalysisError(
            f"f = {f!r} Hz is not below the Nyquist frequency {_num(nyquist)} Hz of the "
            f"{_num(dt_max)} s sampling; allowed: 0 < f < {_num(nyquist)} Hz")

    w = 2.0 * math.pi * f
    phase = w * (tk - tk[0])
    basis = np.column_stack([np.ones_like(tk), np.cos(phase), np.sin(phase)])
    coef, _, rank, _ = np.linalg.lstsq(basis, np.column_stack([u[keep], y[keep]]), rcond=None)
    if rank < 3:
        raise AnalysisError(
            f"f = {f!r} Hz: the samples cannot separate a sine from a cosine at this frequency; "
            "allowed: a frequency sampled at irregular phases (below the Nyquist frequency)")
    pu = complex(coef[1, 0], -coef[2, 0])
    py = complex(coef[1, 1], -coef[2, 1])
    scale = float(np.max(np.abs(u[keep])))
    if abs(pu) <= 1e-12 * scale:
        raise AnalysisError(
            f"u has no component at f = {f!r} Hz (amplitude {_num(abs(pu))}); "
            "allowed: an input that excites the frequency")
    return py / pu


def bandwidth_hz(freqs, gains, dbdrop=-3.0, reference=None):
    """The first frequency (Hz) where the gain falls ``dbdrop`` dB below its low-frequency value.

    The level of each point is ``L = 20 log10(|gain| / |reference|)``, dB.
    The bandwidth is where ``L`` first reaches ``dbdrop``, found by linear
    interpolation of ``L`` against ``log10(f)`` between the last point above
    ``dbdrop`` and the first at or below it. With a resonant peak before the
    drop (an underdamped loop), the first downward crossing counts.

    Parameters
    ----------
    freqs : array_like, shape (n,)
        Frequencies, Hz, strictly increasing and positive.
    gains : array_like, shape (n,)
        Gains at ``freqs``, complex or real; only the magnitude is used.
    dbdrop : float, optional
        The drop, dB; a negative finite scalar. Default -3.0 (docs/PAPER_NOTES.md:
        the first frequency at which the closed-loop magnitude falls 3 dB
        below its low-frequency value). ``20*log10(1/sqrt(2))``
        is the half-power point exactly.
    reference : float or complex, optional
        The low-frequency gain; its magnitude is used. Default: the gain at the
        lowest frequency given (``gains[0]``), which must then be sampled low
        enough to be flat.

    Returns
    -------
    float
        The bandwidth, Hz; ``math.nan`` if the gain stays above ``dbdrop``
        up to the highest frequency given (the bandwidth lies beyond the grid).
        It never returns None.

    Raises
    ------
    AnalysisError
        If ``dbdrop`` is not a negative finite scalar, the arrays are not
        finite one-dimensional arrays of equal length, ``freqs`` is not
        positive and increasing, the reference gain is zero, or the gain at
        the lowest frequency is already at or below ``dbdrop`` relative to
        ``reference`` (the bandwidth lies below the grid).
    """
    dbdrop = _scalar("dbdrop", dbdrop, negative=True)
    freqs = _array("freqs", freqs)
    gains = _array("gains", gains, complex_ok=True)
    if gains.size != freqs.size:
        raise AnalysisError(
            f"gains has {gains.size} values and freqs has {freqs.size}; allowed: as many as freqs")
    if not (freqs > 0.0).all():
        k = int(np.argmax(~(freqs > 0.0)))
        raise AnalysisError(f"freqs[{k}] = {_num(freqs[k])} Hz is not allowed; allowed: frequencies > 0 Hz")
    if freqs.size > 1 and not (np.diff(freqs) > 0.0).all():
        k = int(np.argmax(~(np.diff(freqs) > 0.0)))
        raise AnalysisError(
            f"freqs[{k + 1}] = {_num(freqs[k + 1])} Hz does not follow freqs[{k}] = {_num(freqs[k])} Hz; "
            "allowed: strictly increasing frequencies")
    mag = np.abs(gains)
    if reference is None:
        ref = float(mag[0])
        ref_name = f"gains[0] = {_num(gains[0])}"
    else:
        if isinstance(reference, (bool, np.bool_)) or np.ndim(reference) != 0:
            raise AnalysisError(f"reference = {_num(reference)} is not allowed; allowed: a finite nonzero scalar")
        ref = abs(complex(reference))
        if not math.isfinite(ref):
            raise AnalysisError(f"reference = {_num(reference)} is not allowed; allowed: a finite nonzero scalar")
        ref_name = f"reference = {_num(reference)}"
    if ref == 0.0:
        raise AnalysisError(f"{ref_name} is zero; allowed: a nonzero low-frequency gain")
    with np.errstate(divide="ignore"):
        level = 20.0 * np.log10(mag / ref)
    below = np.nonzero(level <= dbdrop)[0]
    if below.size == 0:
        return math.nan
    k = int(below[0])
    if k == 0:
        raise AnalysisError(
            f"the gain at the lowest frequency, {_num(freqs[0])} Hz, is already {_num(level[0])} dB "
            f"relative to {ref_name}, at or below dbdrop = {dbdrop!r} dB; allowed: a gain above "
            "dbdrop at the lowest frequency (start the grid lower, or check the reference)")
    x0, x1 = math.log10(freqs[k - 1]), math.log10(freqs[k])
    l0, l1 = float(level[k - 1]), float(level[k])
    if not math.isfinite(l1):      # |gain| = 0: the crossing cannot be placed closer
        return float(freqs[k])
    return 10.0 ** (x0 + (dbdrop - l0) / (l1 - l0) * (x1 - x0))


# ------------------------------------------------------------------ time domain
def settling_time(t, y, target, band=0.02, relative=True, interpolate=False):
    """The time, from ``t[0]``, after which ``|y - target|`` stays within ``band``.

    Definition: let ``j`` be the last sample outside the band,
    ``|y[j] - target| > band_abs``. The settling time is ``t[j + 1] - t[0]``,
    the time of the first sample from which the response stays inside (the
    definition of python-control's ``step_info``, with the band taken
    relative to the step size rather than the final value). With
    ``interpolate=True`` it is instead the time at which the straight line
    from sample ``j`` to sample ``j + 1`` enters the band, which removes the
    quantization to the sample interval. A sample exactly on the band's edge
    is inside.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    y : array_like, shape (n,)
        The response, in any unit.
    target : float
        The final value the response should settle to, unit of ``y``.
    band : float, optional
        Half-width of the band; ``band > 0``. With ``relative=True`` a fraction
        of the step size ``|target - y[0]|`` (default 0.02, the 2 % band);
        otherwise an absolute value in the unit of ``y`` (for example the
        encoder resolution).
    relative : bool, optional
        How ``band`` is read; default True.
    interpolate : bool, optional
        Place the entry into the band between samples; default False.

    Returns
    -------
    float
        Settling time, s: 0.0 if the response is inside the band from the
        first sample, ``math.inf`` if its last sample is outside (it never
        settles within the record).

    Raises
    ------
    AnalysisError
        If the arrays are not finite one-dimensional arrays of equal length,
        ``t`` is not increasing, ``band`` is not positive, or, with
        ``relative=True``, the step size ``|target - y[0]|`` is zero.
    """
    t = _time(t)
    y = _array("y", y)
    _same_length(t, "y", y)
    target = _scalar("target", target)
    band = _scalar("band", band, positive=True)
    if relative:
        step = abs(target - y[0])
        if step == 0.0:
            raise AnalysisError(
                f"target = {target!r} equals y[0]: a relative band needs a nonzero step; "
                "allowed: target != y[0], or relative=False with an absolute band")
        band_abs = band * step
    else:
        band_abs = band
    dev = np.abs(y - target)
    outside = np.nonzero(dev > band_abs)[0]
    if outside.size == 0:
        return 0.0
    j = int(outside[-1])
    if j == t.size - 1:
        return math.inf
    if not interpolate:
        return float(t[j + 1] - t[0])
    # the line y[j] -> y[j+1] crosses the nearer band edge (its side of target) once
    d0, d1 = y[j] - target, y[j + 1] - target
    edge = math.copysign(band_abs, d0)
    s = (edge - d0) / (d1 - d0)
    return float(t[j] + s * (t[j + 1] - t[j]) - t[0])


def overshoot(t, y, target):
    """Fraction of the step by which the response goes beyond the target.

    ``max(0, max(sign(step) * (y - target))) / |step|`` with the step
    ``target - y[0]``: 0 for a response that never passes the target, 0.163
    for a 16.3 % overshoot. Dimensionless.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing (checked only).
    y : array_like, shape (n,)
        The response, in any unit.
    target : float
        The final value, unit of ``y``.

    Returns
    -------
    float
        The overshoot, ``>= 0``.

    Raises
    ------
    AnalysisError
        If the arrays are not finite one-dimensional arrays of equal length,
        ``t`` is not increasing, or the step ``target - y[0]`` is zero.
    """
    t = _time(t)
    y = _array("y", y)
    _same_length(t, "y", y)
    target = _scalar("target", target)
    step = target - y[0]
    if step == 0.0:
        raise AnalysisError(f"target = {target!r} equals y[0]: no step; allowed: target != y[0]")
    beyond = float(np.max(math.copysign(1.0, step) * (y - target)))
    return max(0.0, beyond) / abs(step)


def steady_state_error(t, err, window):
    """Mean and largest magnitude of the error over the last ``window`` seconds.

    The samples used are those with ``t >= t[-1] - window``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    err : array_like, shape (n,)
        The servo error, in any unit (the result keeps it).
    window : float
        Length of the end of the record to use, s; ``0 <= window <= t[-1] - t[0]``.
        A window of 0 uses the last sample alone.

    Returns
    -------
    SteadyStateError
        ``(mean, max_abs)``: the mean of the signed error and the largest
        ``|err|`` over the window, unit of ``err``.

    Raises
    ------
    AnalysisError
        If the arrays are not finite one-dimensional arrays of equal length,
        ``t`` is not increasing, or ``window`` is negative or longer than the record.
    """
    t = _time(t)
    err = _array("err", err)
    _same_length(t, "err", err)
    window = _scalar("window", window, nonnegative=True)
    duration = float(t[-1] - t[0])
    tol = 1e-6 * float(np.min(np.diff(t))) if t.size > 1 else 0.0   # rounding of sample times
    if window > duration + tol:
        raise AnalysisError(
            f"window = {window!r} s is longer than the {_num(duration)} s record; "
            f"allowed: 0 <= window <= {_num(duration)} s")
    part = err[t >= t[-1] - window - tol]
    return SteadyStateError(float(np.mean(part)), float(np.max(np.abs(part))))


def peak_abs(x):
    """The largest magnitude ``max |x|`` of a signal, in its unit.

    Raises
    ------
    AnalysisError
        If ``x`` is empty, not one-dimensional, or not finite.
    """
    return float(np.max(np.abs(_array("x", x))))


def derivative(t, x, initial=None):
    """Backward difference ``(x[k] - x[k-1]) / (t[k] - t[k-1])``, as the 5 ms controllers form rates.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing; ``n >= 2``.
    x : array_like, shape (n,)
        The signal, in any unit.
    initial : float, optional
        The value at ``t[0]``, where no backward difference exists. Default:
        the first backward difference repeated (so a record that starts in
        motion shows no spurious jump); pass 0.0 for a record that starts at rest.

    Returns
    -------
    numpy.ndarray, shape (n,)
        The rate, (unit of x)/s.

    Raises
    ------
    AnalysisError
        If the arrays are not finite one-dimensional arrays of equal length
        with at least two samples, or ``t`` is not increasing.
    """
    t = _time(t, min_len=2)
    x = _array("x", x, min_len=2)
    _same_length(t, "x", x)
    d = np.empty_like(x)
    d[1:] = np.diff(x) / np.diff(t)
    d[0] = d[1] if initial is None else _scalar("initial", initial)
    return d
