"""Small dense linear algebra in pure Python (lists of lists).

The plant is 8 states; the FMUs must not need NumPy inside a host's embedded
interpreter, so the matrix exponential used for the exact zero-order-hold
discretization is written here once.
"""

import math


def dot(xs, ys):
    """Sum of products, added left to right.

    Written out rather than ``sum()``: from Python 3.12 on, ``sum()`` of floats is
    compensated (more accurate, but different in the last bits), and the FMUs must give
    the same bits under every Python they run on.
    """
    s = 0.0
    for x, y in zip(xs, ys):
        s += x * y
    return s


def zeros(n, m):
    return [[0.0] * m for _ in range(n)]


def eye(n):
    a = zeros(n, n)
    for i in range(n):
        a[i][i] = 1.0
    return a


def matmul(a, b):
    bt = list(zip(*b))
    return [[dot(row, col) for col in bt] for row in a]


def norm1(a):
    best = 0.0
    for j in range(len(a[0])):
        s = 0.0
        for i in range(len(a)):
            s += abs(a[i][j])
        best = max(best, s)
    return best


def _abs_sum(values):
    """Sum of magnitudes, added left to right (see ``dot``)."""
    s = 0.0
    for v in values:
        s += abs(v)
    return s


def balance(a):
    """``(D^-1 A D, d)``: A balanced by a diagonal similarity ``D = diag(d)`` of powers of two.

    Parlett and Reinsch's iteration, as LAPACK's gebal does it: each state is scaled until the
    off-diagonal norms of its row and column are within a factor of two. Powers of two scale
    without rounding. The drive train's matrices mix entries from 1e-3 to 1e11 (a stiff gear
    mesh on a light rotor); balanced, their norm falls by five orders of magnitude.
    """
    n = len(a)
    a = [list(row) for row in a]
    d = [1.0] * n
    done = False
    while not done:
        done = True
        for i in range(n):
            c = _abs_sum(a[j][i] for j in range(n) if j != i)
            r = _abs_sum(a[i][j] for j in range(n) if j != i)
            if c == 0.0 or r == 0.0:
                continue
            total, f = c + r, 1.0
            while c < r / 2.0:
                f, c = f * 2.0, c * 4.0
            while c > r * 2.0:
                f, c = f / 2.0, c / 4.0
            if (c + r) / f < 0.95 * total:
                done = False
                d[i] *= f
                for j in range(n):
                    a[i][j] /= f
                    a[j][i] *= f
    return a, d


def expm(a, terms=20):
    """Matrix exponential: balancing, then scaling and squaring of a Taylor series.

    ``exp(A) = D exp(D^-1 A D) D^-1`` with the balancing ``D`` (``balance``); the balanced
    argument is scaled by 2**-s until its 1-norm is below 0.5, where a 20-term series is exact
    to rounding, and s squarings undo the scaling. Without the balancing the plant's stiff
    mesh needs some 23 squarings, whose rounding shows as a spurious motor rate of 1e-5 rad/s
    in a rigid rotation of the drive train; with it, 7, and 1e-9 rad/s (as SciPy's expm).
    """
    n = len(a)
    a, d = balance(a)
    nrm = norm1(a)
    s = max(0, int(math.ceil(math.log2(nrm / 0.5)))) if nrm > 0.5 else 0
    scale = 2.0 ** -s
    x = [[v * scale for v in row] for row in a]
    result = eye(n)
    term = eye(n)
    for k in range(1, terms + 1):
        term = matmul(term, x)
        term = [[v / k for v in row] for row in term]
        result = [[r + t for r, t in zip(rr, tr)] for rr, tr in zip(result, term)]
    for _ in range(s):
        result = matmul(result, result)
    return [[result[i][j] * d[i] / d[j] for j in range(n)] for i in range(n)]


def zoh(a, b, h):
    """Exact zero-order-hold discretization: x+ = Phi x + Gamma u over a step h.

    Returns (Phi, Gamma) from the exponential of the block matrix [[A, B], [0, 0]] h.
    """
    n, m = len(a), len(b[0])
    big = zeros(n + m, n + m)
    for i in range(n):
        for j in range(n):
            big[i][j] = a[i][j] * h
        for j in range(m):
            big[i][n + j] = b[i][j] * h
    e = expm(big)
    phi = [row[:n] for row in e[:n]]
    gamma = [row[n:] for row in e[:n]]
    return phi, gamma
