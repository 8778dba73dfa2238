"""Estimation of the spreading law: weights, robust re-weighting, intervals.

Method (details and limits in docs/fit.md):

* At fixed exponent ``n`` the model is linear in ``(Delta0_k, a)``; the
  weighted least-squares solution is closed form (:func:`solve_linear`).
  With ``n`` free, ``n`` is found by minimising the profiled residual sum
  of squares ``S(n)`` (variable projection: coarse grid, then Brent).
* Weights: ``1 / sigma_eff^2`` with the effective variance
  ``sigma_D^2 + (dDelta/dU sigma_U)^2 + (dDelta/dR sigma_R)^2``, the
  derivatives taken at the current fit; iterated to convergence.
* Robust (``robust=True``): iteratively re-weighted least squares, Huber
  then Tukey bisquare on residuals standardised by a MAD scale.
* Intervals at 95 %: fixed ``n``: Student-t on the covariance (exact for
  Gaussian noise, the model being linear).  Free ``n``: profile likelihood
  with the F(1, dof) threshold; since for each ``n`` the rest is linear, the
  profile of every linear parameter is the envelope
  ``beta_j(n) +- sqrt((T - S(n)) V_jj(n))`` over the exponents with
  ``S(n) <= T`` (vectorised over a grid of ``n``, refined by a parabola).
  Robust fits: Student-t on the M-estimator (sandwich) covariance.
  Plain Wald intervals (estimate +- 1.96 stderr) are computed alongside.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from pipeline.errors import InputError, ParameterError
from pipeline.fit.data import FitData, check_fittable
from pipeline.fit.model import log_weber, regressor, solve_linear

Z95 = float(stats.norm.ppf(0.975))


@dataclass(frozen=True)
class FitSettings:
    """Parameters of the fitting stage.

    Parameters
    ----------
    free_exponent : bool
        Fit the exponent n (else fixed at ``exponent``).
    exponent : float
        Value of n when fixed (the seed's 1/2 by default).
    robust : bool
        Down-weight outliers (Huber, then Tukey bisquare IRLS).
    absolute_sigma : bool
        Take the given uncertainties as absolute (covariance not rescaled by
        the reduced chi-square; normal quantiles).  Only used when the table
        has uncertainty columns.
    confidence : float
        Level of the intervals (0.95 for the ``ci95`` fields).
    exponent_bounds : (float, float)
        Search range of a free exponent.
    flag_threshold : float
        |standardised residual| above which a point is flagged.
    huber_c, bisquare_c : float
        Tuning constants of the robust weights (95 % efficiency values).
    max_iter : int
        Iterations of the effective-variance / robust loop.
    tol : float
        Relative change of the parameters that stops the loop.
    profile_points : int
        Grid size over n for the profile intervals.
    """

    free_exponent: bool = False
    exponent: float = 0.5
    robust: bool = False
    absolute_sigma: bool = False
    confidence: float = 0.95
    exponent_bounds: tuple = (0.05, 1.5)
    flag_threshold: float = 3.0
    huber_c: float = 1.345
    bisquare_c: float = 4.685
    max_iter: int = 100
    tol: float = 1e-10
    profile_points: int = 161

    def __post_init__(self):
        lo, hi = self.exponent_bounds
        if not (0 < lo < hi):
            raise ParameterError(f"exponent_bounds must satisfy 0 < lo < hi, got {self.exponent_bounds}")
        if not (np.isfinite(self.exponent) and self.exponent > 0):
            raise ParameterError(f"exponent must be a positive number, got {self.exponent}")
        if not (0 < self.confidence < 1):
            raise ParameterError(f"confidence must lie in (0, 1), got {self.confidence}")
        if self.flag_threshold <= 0 or self.huber_c <= 0 or self.bisquare_c <= 0:
            raise ParameterError("flag_threshold, huber_c and bisquare_c must be positive")
        if self.max_iter < 1 or self.profile_points < 11:
            raise ParameterError("max_iter must be >= 1 and profile_points >= 11")


@dataclass
class Estimate:
    """Raw output of :func:`estimate` (wrapped by :class:`pipeline.fit.result.FitResult`).

    P parameters (Delta0 of each series, then prefactor, then exponent if free).
    """

    names: list
    values: np.ndarray          # (P,)
    covariance: np.ndarray      # (P, P)
    ci: np.ndarray              # (P, 2) by the interval method
    wald: np.ndarray            # (P, 2) estimate +- z stderr
    interval_method: str
    exponent: float
    exponent_fixed: bool
    dof: int
    rss: float                  # weighted, with the final weights
    scale: float                # sqrt of the variance factor (1 with absolute sigma)
    fitted: np.ndarray          # (N,) mm
    sigma_eff: np.ndarray | None  # (N,) mm, effective one-sigma per point (None: unweighted)
    robust_weight: np.ndarray   # (N,) in [0, 1]
    std_resid: np.ndarray       # (N,) residual / (scale sigma)
    flagged: np.ndarray         # (N,) bool
    iterations: int
    warnings: list
    ci_open: list               # names whose profile interval reached the exponent search limit


def _effective_variance(data: FitData, fitted_increment: np.ndarray, n: float) -> np.ndarray | None:
    """sigma_D^2 + (dDelta/dU sigma_U)^2 + (dDelta/dR sigma_R)^2, mm^2, shape (N,).

    ``fitted_increment`` is 2 a R We^n (mm).  With U given, Delta - Delta0
    scales as U^(2n) R^(1+n); with We given, as R (We taken as exact).
    """
    if not data.has_errors:
        return None
    var = np.zeros(data.n_points)
    if data.spreading_err_mm is not None:
        var += data.spreading_err_mm ** 2
    m = np.abs(fitted_increment)
    if data.velocity_err_m_s is not None:
        u = data.velocity_m_s
        d = np.divide(2.0 * n * m, u, out=np.zeros_like(m), where=u > 0)
        var += (d * data.velocity_err_m_s) ** 2
    if data.radius_err_mm is not None:
        power = 1.0 if data.weber_given else 1.0 + n
        var += (power * m / data.radius_mm * data.radius_err_mm) ** 2
    return var


def _best_exponent(data: FitData, w: np.ndarray, bounds) -> tuple[float, np.ndarray, np.ndarray]:
    """Minimise S(n) over the bounds: grid, then Brent.  Returns n, grid, S(grid)."""
    lo, hi = bounds
    grid = np.linspace(lo, hi, 57)
    y, R, We, s, K = data.spreading_mm, data.radius_mm, data.weber, data.series, data.n_series
    rss = solve_linear(regressor(R, We, grid), y, w, s, K).rss
    i = int(np.nanargmin(rss))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]

    def f(n):
        return float(solve_linear(regressor(R, We, n), y, w, s, K).rss[0])

    if b > a:
        r = optimize.minimize_scalar(f, bounds=(a, b), method="bounded", options={"xatol": 1e-12, "maxiter": 200})
        n = float(r.x) if r.fun <= rss[i] else float(grid[i])
    else:
        n = float(grid[i])
    return n, grid, rss


def _solve(data: FitData, w: np.ndarray, settings: FitSettings):
    """One weighted fit at the current weights: (exponent, LinearSolution at it)."""
    if settings.free_exponent:
        n, _, _ = _best_exponent(data, w, settings.exponent_bounds)
    else:
        n = settings.exponent
    sol = solve_linear(regressor(data.radius_mm, data.weber, n), data.spreading_mm, w, data.series, data.n_series)
    return n, sol


def _mad_scale(z: np.ndarray, n_params: int) -> float:
    """1.4826 MAD of standardised residuals, corrected for the fitted parameters."""
    n = z.size
    mad = 1.4826 * float(np.median(np.abs(z - np.median(z))))
    return mad * np.sqrt(n / max(n - n_params, 1))


def estimate(data: FitData, settings: FitSettings = FitSettings()) -> Estimate:
    """Fit the spreading law to a checked table.

    Parameters
    ----------
    data : FitData
        From :func:`pipeline.fit.data.prepare_data`.
    settings : FitSettings

    Returns
    -------
    Estimate

    Raises
    ------
    InputError
        The table cannot determine the parameters (see :func:`check_fittable`),
        or the uncertainties give a point zero variance.
    """
    K = data.n_series
    free = settings.free_exponent
    P = K + 1 + int(free)
    check_fittable(data, P, free)
    N = data.n_points
    y, R, We, s = data.spreading_mm, data.radius_mm, data.weber, data.series
    warnings: list[str] = []

    # Weights from the uncertainties (effective variance, iterated below).
    var = _effective_variance(data, np.zeros(N), settings.exponent)
    weighted = var is not None
    if weighted:
        if data.spreading_err_mm is None or np.any(data.spreading_err_mm <= 0):
            # The starting variance may vanish; take it from an unweighted fit first.
            n0, sol0 = _solve(data, np.ones(N), settings)
            var = _effective_variance(data, sol0.prefactor[0] * regressor(R, We, n0), n0)
        zero = var <= 0
        if zero.any():
            rows = ", ".join(str(data.rows[i]) for i in np.flatnonzero(zero)[:12])
            raise InputError(f"the uncertainties give zero variance on {rows}; give spreading_err_mm > 0 there",
                             data.source)
        w_data = 1.0 / var
    else:
        w_data = np.ones(N)

    rw = np.ones(N)
    phase = "huber" if settings.robust else None
    robust_scale = None
    prev = None
    it = 0
    converged = False
    for it in range(1, settings.max_iter + 1):
        n, sol = _solve(data, w_data * rw, settings)
        a = float(sol.prefactor[0])
        theta = np.concatenate([sol.delta0[0], [a, n]])
        incr = a * regressor(R, We, n)
        fitted = sol.delta0[0][s] + incr
        if weighted:
            var = _effective_variance(data, incr, n)
            if np.any(var <= 0):
                raise InputError("the uncertainties give zero variance to some points; give spreading_err_mm > 0",
                                 data.source)
            w_data = 1.0 / var
        if settings.robust:
            z = (y - fitted) * np.sqrt(w_data)
            if phase == "huber" or robust_scale is None:
                robust_scale = _mad_scale(z, P)
            if robust_scale <= 0:
                robust_scale = float(np.sqrt(np.mean(z ** 2))) or 1.0
            u = z / robust_scale
            if phase == "huber":
                rw = np.minimum(1.0, settings.huber_c / np.maximum(np.abs(u), 1e-300))
            else:
                rw = np.where(np.abs(u) < settings.bisquare_c, (1 - (u / settings.bisquare_c) ** 2) ** 2, 0.0)
        if prev is not None and np.all(np.abs(theta - prev) <= settings.tol * np.maximum(np.abs(theta), 1.0)):
            if phase == "huber":
                phase = "bisquare"
            else:
                converged = True
                break
        if not weighted and not settings.robust:
            converged = True
            break
        prev = theta
    if not converged:
        warnings.append(f"the re-weighting loop did not converge in {settings.max_iter} iterations")

    # Final weights and solution.
    w = w_data * rw
    n, sol = _solve(data, w, settings)
    a = float(sol.prefactor[0])
    d0 = sol.delta0[0]
    incr = a * regressor(R, We, n)
    fitted = d0[s] + incr
    resid = y - fitted
    rss = float(np.sum(w * resid ** 2))
    n_eff = int(np.sum(rw > 0))
    dof = n_eff - P
    if dof < 1:
        raise InputError(f"only {n_eff} points keep a weight after robust re-weighting, fewer than the "
                         f"{P + 1} needed", data.source)
    absolute = weighted and settings.absolute_sigma
    s2 = 1.0 if absolute else rss / dof
    scale = float(np.sqrt(s2))
    level = settings.confidence
    if absolute:
        q = float(stats.norm.ppf(0.5 + level / 2))
        thresh = rss + float(stats.chi2.ppf(level, 1))
    else:
        q = float(stats.t.ppf(0.5 + level / 2, dof))
        thresh = rss * (1.0 + q * q / dof)
    z_wald = float(stats.norm.ppf(0.5 + level / 2))

    names = [f"delta0_mm[{k}]" for k in data.series_names] + ["prefactor"] + (["exponent"] if free else [])
    ci_open: list[str] = []
    if not free:
        values = np.concatenate([d0, [a]])
        cov = s2 * sol.cov_unscaled(0)
        se = np.sqrt(np.diag(cov))
        ci = np.column_stack([values - q * se, values + q * se])
        method = ("normal quantiles on the covariance (absolute sigma; exact at fixed exponent)" if absolute else
                  f"Student-t (dof={dof}) on the covariance; exact at fixed exponent, the model being linear")
    else:
        values = np.concatenate([d0, [a, n]])
        lw = log_weber(We)
        J = np.zeros((N, P))
        J[np.arange(N), s] = 1.0
        J[:, K] = incr / a if a != 0 else regressor(R, We, n)
        J[:, K + 1] = incr * lw
        JW = J * w[:, None]
        A = J.T @ JW
        try:
            cond = np.linalg.cond(A)
        except np.linalg.LinAlgError:
            cond = np.inf
        if not np.isfinite(cond) or cond > 1e14:
            raise InputError("the exponent cannot be separated from the prefactor and Delta0 with these data "
                             "(singular fit); fix the exponent or widen the Weber range", data.source)
        cov = s2 * np.linalg.inv(A)
        se = np.sqrt(np.diag(cov))
        ci, ci_open = _profile_intervals(data, w, settings, n, values, thresh, names)
        method = ("profile likelihood, chi-square(1) threshold (absolute sigma)" if absolute else
                  f"profile likelihood, F(1, {dof}) threshold (exponent profiled; Delta0 and prefactor "
                  f"linear at each exponent)")
        lo, hi = settings.exponent_bounds
        if min(n - lo, hi - n) < 1e-6 * (hi - lo):
            warnings.append(f"the exponent estimate {n:.4g} is at the search limit {settings.exponent_bounds}")
    if settings.robust:
        cov, dof = _m_estimator_covariance(data, w_data, resid, incr, a, n, free, robust_scale, settings)
        se = np.sqrt(np.diag(cov))
        q = float(stats.t.ppf(0.5 + level / 2, dof))
        ci = np.column_stack([values - q * se, values + q * se])
        ci_open = []
        method = (f"Student-t (dof={dof}) on the M-estimator (sandwich) covariance of the bisquare fit, "
                  f"Huber's small-sample correction")
    wald = np.column_stack([values - z_wald * se, values + z_wald * se])
    if ci_open:
        warnings.append("the profile interval reaches the exponent search limit for: " + ", ".join(ci_open))

    sig = np.sqrt(var) if weighted else np.ones(N)
    std_resid = resid / (sig * (scale if not absolute else 1.0))
    if settings.robust:
        z = resid * np.sqrt(w_data)
        rs = robust_scale if robust_scale and robust_scale > 0 else _mad_scale(z, P)
        flagged = np.abs(z / rs) > settings.flag_threshold
        std_resid = z / rs
    else:
        flagged = np.abs(std_resid) > settings.flag_threshold
    return Estimate(names=names, values=values, covariance=cov, ci=ci, wald=wald, interval_method=method,
                    exponent=float(n), exponent_fixed=not free, dof=int(dof), rss=rss, scale=scale, fitted=fitted,
                    sigma_eff=np.sqrt(var) if weighted else None, robust_weight=rw, std_resid=std_resid,
                    flagged=flagged, iterations=it, warnings=warnings, ci_open=ci_open)


def _m_estimator_covariance(data: FitData, w_data: np.ndarray, resid: np.ndarray, incr: np.ndarray, a: float,
                            n: float, free: bool, scale: float, settings: FitSettings) -> tuple[np.ndarray, int]:
    """Asymptotic covariance of the Tukey-bisquare M-estimate (Huber 1981, sec. 7.6).

    cov = K^2 [sum psi(u)^2 / (N - P)] / [mean psi'(u)]^2  s^2 (J^T W J)^-1, with
    u = r sqrt(w) / s, K = 1 + (P/N) var(psi') / mean(psi')^2.

    Returns
    -------
    cov : ndarray, shape (P, P)
    dof : int
        N - P.
    """
    N, K = data.n_points, data.n_series
    P = K + 1 + int(free)
    J = np.zeros((N, P))
    J[np.arange(N), data.series] = 1.0
    J[:, K] = regressor(data.radius_mm, data.weber, n)
    if free:
        J[:, K + 1] = incr * log_weber(data.weber)
    c = settings.bisquare_c
    u = resid * np.sqrt(w_data) / scale
    inside = np.abs(u) < c
    t = (u / c) ** 2
    psi = np.where(inside, u * (1 - t) ** 2, 0.0)
    dpsi = np.where(inside, (1 - t) * (1 - 5 * t), 0.0)
    m1 = float(np.mean(dpsi))
    dof = N - P
    if m1 <= 0:
        raise InputError("the robust fit is degenerate (most points rejected as outliers); fit without --robust "
                         "or check the data", data.source)
    k_corr = 1.0 + (P / N) * float(np.var(dpsi)) / m1 ** 2
    factor = k_corr ** 2 * (float(np.sum(psi ** 2)) / dof) / m1 ** 2 * scale ** 2
    A = J.T @ (J * w_data[:, None])
    return factor * np.linalg.inv(A), dof


def _profile_intervals(data: FitData, w: np.ndarray, settings: FitSettings, n_hat: float, values: np.ndarray,
                       thresh: float, names: list) -> tuple[np.ndarray, list]:
    """Profile-likelihood intervals with the exponent free.

    The region of ``n`` is ``{n : S(n) <= T}`` (roots by Brent); for a linear
    parameter j the profile RSS at value c is min_n [S(n) + (c - beta_j(n))^2 /
    V_jj(n)], so its interval is the envelope of beta_j(n) +- sqrt((T - S(n))
    V_jj(n)) over that region.

    Returns
    -------
    ci : ndarray, shape (P, 2)
    open_names : list of str
        Parameters whose interval was cut by the exponent search range.
    """
    y, R, We, s, K = data.spreading_mm, data.radius_mm, data.weber, data.series, data.n_series
    lo_b, hi_b = settings.exponent_bounds

    def g(n):
        return float(solve_linear(regressor(R, We, n), y, w, s, K).rss[0]) - thresh

    opened = False

    def root(direction):
        nonlocal opened
        # march outwards in steps growing geometrically until S exceeds T or the bound is hit
        step = 0.01 * max(abs(n_hat), 0.1)
        inner = n_hat
        while True:
            outer = n_hat + direction * step
            if outer <= lo_b or outer >= hi_b:
                outer = lo_b if direction < 0 else hi_b
                if g(outer) <= 0:
                    opened = True
                    return outer
                break
            if g(outer) > 0:
                break
            inner = outer
            step *= 2.0
        return optimize.brentq(g, min(inner, outer), max(inner, outer), xtol=1e-12, rtol=1e-12)

    n_lo, n_hi = root(-1), root(+1)

    def envelope(ns):
        """Lower and upper envelope terms at exponents ns (G,): two arrays (G, K+1)."""
        sol = solve_linear(regressor(R, We, ns), y, w, s, K)
        half = np.sqrt(np.maximum(thresh - sol.rss, 0.0)[:, None] * sol.var_unscaled())
        beta = sol.params()
        return beta - half, beta + half

    grid = np.unique(np.concatenate([np.linspace(n_lo, n_hi, settings.profile_points), [n_hat]]))
    lower, upper = envelope(grid)
    P1 = K + 1
    # For each (parameter, side) the best exponent and a bracket around it, zoomed twice on a finer grid
    # (all brackets evaluated in one batched solve); the extremum often sits near an end of the exponent
    # region, where the envelope has a square-root shape, so a parabola alone is not enough.
    best = np.concatenate([np.argmin(lower, axis=0), np.argmax(upper, axis=0)])      # (2 P1,)
    lo_br = grid[np.maximum(best - 1, 0)]
    hi_br = grid[np.minimum(best + 1, grid.size - 1)]
    m = 21
    ext = np.concatenate([lower.min(axis=0), upper.max(axis=0)])
    for _ in range(2):
        fine = np.linspace(lo_br, hi_br, m).T                                           # (2 P1, m)
        lw, up = envelope(fine.ravel())
        cols = np.arange(2 * P1) % P1
        vals = np.empty((2 * P1, m))
        for r in range(2 * P1):
            block = slice(r * m, (r + 1) * m)
            vals[r] = lw[block, cols[r]] if r < P1 else up[block, cols[r]]
        for r in range(2 * P1):
            i = int(np.argmin(vals[r]) if r < P1 else np.argmax(vals[r]))
            kind = "min" if r < P1 else "max"
            v = _refine_extremum(fine[r], vals[r], kind)
            ext[r] = min(ext[r], v) if kind == "min" else max(ext[r], v)
            lo_br[r], hi_br[r] = fine[r, max(i - 1, 0)], fine[r, min(i + 1, m - 1)]
    ci = np.empty((K + 2, 2))
    ci[:P1, 0] = ext[:P1]
    ci[:P1, 1] = ext[P1:]
    ci[K + 1] = (n_lo, n_hi)
    # The point estimate must lie inside (guards the refinement).
    ci[:, 0] = np.minimum(ci[:, 0], values)
    ci[:, 1] = np.maximum(ci[:, 1], values)
    return ci, (list(names) if opened else [])


def _refine_extremum(x: np.ndarray, f: np.ndarray, kind: str) -> float:
    """Extremum of sampled f(x): the best sample, refined by a parabola through its neighbours."""
    i = int(np.argmin(f) if kind == "min" else np.argmax(f))
    best = float(f[i])
    if 0 < i < x.size - 1:
        x0, x1, x2 = x[i - 1], x[i], x[i + 1]
        f0, f1, f2 = f[i - 1], f[i], f[i + 1]
        den = (x0 - x1) * (x0 - x2) * (x1 - x2)
        if den != 0:
            A = (x2 * (f1 - f0) + x1 * (f0 - f2) + x0 * (f2 - f1)) / den
            B = (x2 * x2 * (f0 - f1) + x1 * x1 * (f2 - f0) + x0 * x0 * (f1 - f2)) / den
            C = f1 - A * x1 * x1 - B * x1
            if (kind == "min" and A > 0) or (kind == "max" and A < 0):
                xv = -B / (2 * A)
                if x0 <= xv <= x2:
                    v = A * xv * xv + B * xv + C
                    best = min(best, v) if kind == "min" else max(best, v)
    return best
