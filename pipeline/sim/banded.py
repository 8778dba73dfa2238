"""Banded linear solve (Gaussian elimination with partial pivoting) as a numba kernel.

Cheaper than a LAPACK call from Python for the small bands of the elastica
(half bandwidth 7): no call overhead, O(n u^2) work.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def solve_banded_pivot(ab, u, b):
    """Solve A x = b, A given in scipy ``solve_banded`` layout with l = u.

    Parameters
    ----------
    ab : ndarray, shape (2u + 1, n)
        ``ab[u + i - j, j] = A[i, j]`` (not modified).
    u : int
        Half bandwidth.
    b : ndarray, shape (n,)
        Right-hand side (not modified).

    Returns
    -------
    x : ndarray, shape (n,)
        Solution; NaN everywhere when A is singular.
    """
    n = ab.shape[1]
    kl = u
    w = 2 * kl + u + 1
    W = np.zeros((n, w))
    # W[i, j - i + kl] = A[i, j], j - i in [-kl, u + kl]
    for j in range(n):
        for d in range(-u, u + 1):
            i = j + d
            if 0 <= i < n:
                W[i, j - i + kl] = ab[u + d, j]
    x = b.copy()
    for k in range(n):
        # pivot among rows k..k+kl
        p = k
        best = abs(W[k, kl])
        last = min(n - 1, k + kl)
        for r in range(k + 1, last + 1):
            v = abs(W[r, k - r + kl])
            if v > best:
                best = v
                p = r
        if best == 0.0:
            x[:] = np.nan
            return x
        jmax = min(n - 1, k + u + kl)
        if p != k:
            for j in range(k, jmax + 1):
                a = W[k, j - k + kl]
                W[k, j - k + kl] = W[p, j - p + kl] if j - p + kl < w else 0.0
                if j - p + kl < w:
                    W[p, j - p + kl] = a
            t = x[k]
            x[k] = x[p]
            x[p] = t
        piv = W[k, kl]
        for r in range(k + 1, last + 1):
            f = W[r, k - r + kl] / piv
            if f == 0.0:
                continue
            W[r, k - r + kl] = 0.0
            for j in range(k + 1, jmax + 1):
                W[r, j - r + kl] -= f * W[k, j - k + kl]
            x[r] -= f * x[k]
    for k in range(n - 1, -1, -1):
        s = x[k]
        jmax = min(n - 1, k + u + kl)
        for j in range(k + 1, jmax + 1):
            s -= W[k, j - k + kl] * x[j]
        x[k] = s / W[k, kl]
    return x
