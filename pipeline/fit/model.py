"""The spreading law and its closed-form linear solution at fixed exponent.

Model (seed, eq. 1, with the exponent ``n`` optionally free)::

    Delta_i = Delta0_{k(i)} + 2 R_i a We_i^n,      We = rho U^2 R / gamma

``Delta`` and ``R`` in mm, ``We`` dimensionless, ``a`` dimensionless.  At a
fixed ``n`` the model is linear in ``(Delta0_1 .. Delta0_K, a)``: with the
regressor ``x_i = 2 R_i We_i^n`` it is a one-slope analysis of covariance, whose
weighted least-squares solution is closed form (within-series centring).  The
functions here evaluate that solution for many exponents at once, which makes
the profile likelihood over ``n`` cheap (see :mod:`pipeline.fit.estimate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Defaults of contracts.md for water.
DEFAULT_DENSITY_KG_M3 = 998.0
DEFAULT_SURFACE_TENSION_N_M = 0.072


def weber_number(radius_mm, velocity_m_s, liquid_density_kg_m3=DEFAULT_DENSITY_KG_M3,
                 surface_tension_n_m=DEFAULT_SURFACE_TENSION_N_M) -> np.ndarray:
    """Weber number ``rho U^2 R / gamma``.

    Parameters
    ----------
    radius_mm : array_like
        Drop radius R, mm.
    velocity_m_s : array_like
        Impact speed U, m/s.
    liquid_density_kg_m3, surface_tension_n_m : array_like
        rho (kg/m^3) and gamma (N/m).

    Returns
    -------
    ndarray
        We, dimensionless, broadcast shape of the inputs.

    Examples
    --------
    >>> round(float(weber_number(1.5, 1.0)), 3)
    20.792
    """
    r = np.asarray(radius_mm, float) * 1e-3
    u = np.asarray(velocity_m_s, float)
    return np.asarray(liquid_density_kg_m3, float) * u * u * r / np.asarray(surface_tension_n_m, float)


def regressor(radius_mm: np.ndarray, weber: np.ndarray, exponent) -> np.ndarray:
    """``x = 2 R We^n`` for one or several exponents.

    Parameters
    ----------
    radius_mm, weber : ndarray, shape (N,)
    exponent : float or ndarray, shape (G,)

    Returns
    -------
    ndarray, shape (N,) for a scalar exponent, (G, N) for an array, mm.
    """
    n = np.asarray(exponent, float)
    if n.ndim == 0:
        return 2.0 * radius_mm * np.power(weber, n)
    return 2.0 * radius_mm[None, :] * np.power(weber[None, :], n[:, None])


def log_weber(weber: np.ndarray) -> np.ndarray:
    """``ln We`` with 0 where We = 0 (there ``We^n ln We -> 0`` for n > 0)."""
    out = np.zeros_like(weber, dtype=float)
    pos = weber > 0
    out[pos] = np.log(weber[pos])
    return out


def spreading_model(radius_mm, weber, delta0_mm, prefactor, exponent) -> np.ndarray:
    """Delta = Delta0 + 2 R a We^n, mm (all arguments broadcast)."""
    return np.asarray(delta0_mm, float) + 2.0 * np.asarray(radius_mm, float) * prefactor * np.power(
        np.asarray(weber, float), exponent)


@dataclass(frozen=True)
class LinearSolution:
    """Weighted least squares at fixed exponent(s), closed form.

    Shapes: ``G`` exponents, ``K`` series.  All arrays carry a leading ``G``
    axis (length 1 for a single exponent).

    Attributes
    ----------
    delta0 : ndarray, shape (G, K)
        Delta0_k, mm.
    prefactor : ndarray, shape (G,)
        a.
    rss : ndarray, shape (G,)
        Weighted residual sum of squares, sum w_i r_i^2.
    sxx : ndarray, shape (G,)
        Within-series weighted sum of squares of x (mm^2 times weight).
    xbar : ndarray, shape (G, K)
        Weighted mean of x in each series, mm.
    wsum : ndarray, shape (K,)
        Sum of weights in each series.
    """

    delta0: np.ndarray
    prefactor: np.ndarray
    rss: np.ndarray
    sxx: np.ndarray
    xbar: np.ndarray
    wsum: np.ndarray

    def var_unscaled(self) -> np.ndarray:
        """Diagonal of (X^T W X)^-1, shape (G, K + 1): Delta0_1..K then a."""
        with np.errstate(divide="ignore"):
            inv_sxx = 1.0 / self.sxx
        vd0 = 1.0 / self.wsum[None, :] + self.xbar ** 2 * inv_sxx[:, None]
        return np.concatenate([vd0, inv_sxx[:, None]], axis=1)

    def cov_unscaled(self, g: int = 0) -> np.ndarray:
        """Full (X^T W X)^-1 at exponent index ``g``, shape (K + 1, K + 1)."""
        K = self.wsum.size
        inv = 1.0 / self.sxx[g]
        xb = self.xbar[g]
        c = np.empty((K + 1, K + 1))
        c[:K, :K] = np.outer(xb, xb) * inv + np.diag(1.0 / self.wsum)
        c[:K, K] = c[K, :K] = -xb * inv
        c[K, K] = inv
        return c

    def params(self) -> np.ndarray:
        """Estimates, shape (G, K + 1): Delta0_1..K then a."""
        return np.concatenate([self.delta0, self.prefactor[:, None]], axis=1)


def solve_linear(x: np.ndarray, y: np.ndarray, w: np.ndarray, series: np.ndarray, n_series: int) -> LinearSolution:
    """Closed-form weighted least squares of ``y = Delta0_k + a x``.

    Parameters
    ----------
    x : ndarray, shape (N,) or (G, N)
        Regressor 2 R We^n, mm (one row per exponent).
    y : ndarray, shape (N,)
        Measured spreading Delta, mm.
    w : ndarray, shape (N,)
        Weights 1/sigma^2 (ones when unweighted).
    series : ndarray of int, shape (N,)
        Series index 0..K-1 of each point.
    n_series : int
        K.

    Returns
    -------
    LinearSolution
    """
    x2 = np.atleast_2d(x)
    # M[k, i] = w_i if point i is in series k: per-series weighted sums as matrix products.
    M = np.zeros((n_series, y.size))
    M[series, np.arange(y.size)] = w
    wsum = M.sum(axis=1)
    ybar = (M @ y) / wsum                               # (K,)
    xbar = (x2 @ M.T) / wsum[None, :]                   # (G, K)
    xc = x2 - xbar[:, series]                           # (G, N) within-series centred
    yc = y - ybar[series]                               # (N,)
    sxx = (xc * xc) @ w                                 # (G,)
    sxy = xc @ (w * yc)                                 # (G,)
    a = np.where(sxx > 0, sxy / np.where(sxx > 0, sxx, 1.0), np.nan)
    d0 = ybar[None, :] - a[:, None] * xbar
    res = yc[None, :] - np.where(sxx > 0, a, 0.0)[:, None] * xc   # residuals, computed directly
    rss = (res * res) @ w
    return LinearSolution(delta0=d0, prefactor=a, rss=rss, sxx=sxx, xbar=xbar, wsum=wsum)
