"""``fit_spreading_law``: table in, :class:`FitResult` out."""

from __future__ import annotations

import os
from dataclasses import asdict, replace

import numpy as np
import pandas as pd
from scipy import stats

from pipeline.fit.data import FitData, prepare_data, read_table
from pipeline.fit.estimate import Estimate, FitSettings, estimate
from pipeline.fit.result import TREND_P, FitResult


def _weighting(data: FitData, settings: FitSettings) -> str:
    if not data.has_errors:
        return "unweighted (noise estimated from the residuals)"
    cols = [c for c, v in (("spreading_err_mm", data.spreading_err_mm), ("velocity_err_m_s", data.velocity_err_m_s),
                           ("radius_err_mm", data.radius_err_mm)) if v is not None]
    scale = ("absolute sigma" if settings.absolute_sigma else
             "relative weights, covariance scaled by the reduced chi-square")
    return f"1/sigma_eff^2, effective variance from {', '.join(cols)} (iterated); {scale}"


def _trends(data: FitData, resid: np.ndarray, weight: np.ndarray) -> list[dict]:
    """Per series: weighted regression of the residual on t = ln We - mean and t^2.

    ``slope_mm`` is the linear coefficient (mm per e-fold of We), ``curvature_mm``
    the quadratic one; ``p_value`` is the F-test of both against a constant
    (with n_k - 3 dof), ``significant`` when p < TREND_P.
    """
    out = []
    for k, name in enumerate(data.series_names):
        m = (data.series == k) & (data.weber > 0) & (weight > 0)
        n = int(m.sum())
        rec = {"series": name, "n_points": int((data.series == k).sum()),
               "rms_mm": float(np.sqrt(np.mean(resid[data.series == k] ** 2)))}
        x = np.log(data.weber[m])
        if n < 4 or np.ptp(x) == 0 or len(np.unique(x)) < 3:
            rec.update(slope_mm=None, slope_stderr_mm=None, curvature_mm=None, p_value=None, significant=False)
            out.append(rec)
            continue
        sw = np.sqrt(weight[m])
        r = resid[m]
        t = x - np.average(x, weights=weight[m])
        A = np.column_stack([np.ones(n), t, t * t]) * sw[:, None]
        b = r * sw
        coef, *_ = np.linalg.lstsq(A, b, rcond=None)
        rss1 = float(np.sum((b - A @ coef) ** 2))
        c0 = np.sum(b * sw) / np.sum(sw * sw)
        rss0 = float(np.sum((b - c0 * sw) ** 2))
        dof = n - 3
        s2 = rss1 / dof
        cov = s2 * np.linalg.pinv(A.T @ A)
        if rss1 > 0:
            F = ((rss0 - rss1) / 2) / s2
            p = float(stats.f.sf(F, 2, dof))
        else:
            p = 0.0 if rss0 > 0 else 1.0
        rec.update(slope_mm=float(coef[1]), slope_stderr_mm=float(np.sqrt(max(cov[1, 1], 0.0))),
                   curvature_mm=float(coef[2]), p_value=p, significant=bool(p < TREND_P))
        out.append(rec)
    return out


def build_result(data: FitData, est: Estimate, settings: FitSettings) -> FitResult:
    """Wrap an :class:`Estimate` with its table into a :class:`FitResult`."""
    K = data.n_series
    resid = data.spreading_mm - est.fitted
    R, We = data.radius_mm, data.weber
    series = []
    for k, name in enumerate(data.series_names):
        m = data.series == k
        series.append({"name": name, "radius_mm": float(np.mean(R[m])), "radius_min_mm": float(R[m].min()),
                       "radius_max_mm": float(R[m].max()), "weber_min": float(We[m].min()),
                       "weber_max": float(We[m].max()), "n_points": int(m.sum())})
    sig = est.sigma_eff
    w = (1.0 / sig ** 2 if sig is not None else np.ones(data.n_points)) * est.robust_weight
    d0 = est.values[:K]
    pts = pd.DataFrame({
        "row": list(data.rows) if data.rows else [f"row {i}" for i in range(data.n_points)],
        "series": [data.series_names[k] for k in data.series],
        "radius_mm": R, "weber": We,
        "velocity_m_s": data.velocity_m_s if data.velocity_m_s is not None else np.full(data.n_points, np.nan),
        "spreading_mm": data.spreading_mm, "fitted_mm": est.fitted, "residual_mm": resid,
        "sigma_eff_mm": sig if sig is not None else np.full(data.n_points, np.nan),
        "std_residual": est.std_resid, "robust_weight": est.robust_weight, "flagged": est.flagged.astype(bool),
        "collapse_y": (data.spreading_mm - d0[data.series]) / (2 * R),
    })
    warnings = list(data.warnings) + list(est.warnings)
    trends = _trends(data, resid, w)
    sig_tr = [t["series"] for t in trends if t["significant"]]
    if sig_tr:
        warnings.append(f"residuals trend with We (p < {TREND_P}) in series {', '.join(sig_tr)}: the law may not "
                        f"describe these series")
    nfl = int(est.flagged.sum())
    if nfl and not settings.robust:
        warnings.append(f"{nfl} point(s) with |standardised residual| > {settings.flag_threshold:g}: "
                        + ", ".join(pts["row"][est.flagged][:12]) + "; consider --robust")
    reduced = est.rss / est.dof if data.has_errors else None
    st = asdict(settings)
    st["exponent_bounds"] = list(settings.exponent_bounds)
    return FitResult(parameter_names=est.names, values=est.values, covariance=est.covariance, ci95=est.ci,
                     wald_ci95=est.wald, interval_method=est.interval_method, exponent=est.exponent,
                     exponent_fixed=est.exponent_fixed, series=series, n_points=data.n_points, dof=est.dof,
                     residual_rms_mm=float(np.sqrt(np.mean(resid ** 2))), reduced_chi_square=reduced,
                     weighting=_weighting(data, settings), robust=settings.robust, points=pts, trends=trends,
                     warnings=warnings, settings=st, confidence=settings.confidence, source=data.source)


def fit_spreading_law(df, free_exponent: bool = False, robust: bool = False, settings: FitSettings | None = None,
                      source: str | None = None, **options) -> FitResult:
    """Fit (Delta - Delta0_k) / 2R = a We^n to a spreading table.

    Parameters
    ----------
    df : DataFrame or path
        Table with the contracts.md columns (``radius_mm``, ``spreading_mm``,
        ``velocity_m_s`` or ``weber``; optional ``series``,
        ``liquid_density_kg_m3``, ``surface_tension_n_m``, ``spreading_err_mm``,
        ``velocity_err_m_s``, ``radius_err_mm``), or the path of such a CSV.
    free_exponent : bool
        Fit n (else n = ``settings.exponent``, 1/2 by default).
    robust : bool
        Down-weight outliers.
    settings : FitSettings, optional
        Further options; ``free_exponent``/``robust``/``options`` override its fields.
    source : str, optional
        Name of the data in messages and outputs.
    **options
        Any other :class:`FitSettings` field (``exponent``, ``absolute_sigma`` ...).

    Returns
    -------
    FitResult

    Raises
    ------
    InputError
        Bad table (named column and rows) or data that cannot determine the
        parameters.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> from pipeline.fit.synthetic import Truth, synthetic_table
    >>> df = synthetic_table(Truth(0.3, 0.5, (1.2, 1.6), (2.0, 2.5), 10, 0.05), np.random.default_rng(0))
    >>> res = fit_spreading_law(df)
    >>> abs(res.prefactor - 0.3) < 0.02
    True
    """
    settings = settings or FitSettings()
    settings = replace(settings, free_exponent=bool(free_exponent) or settings.free_exponent,
                       robust=bool(robust) or settings.robust, **options)
    if isinstance(df, (str, os.PathLike)):
        source = source or os.fspath(df)
        data = prepare_data(read_table(df), source=source, csv_lines=True)
    else:
        data = prepare_data(df, source=source)
    est = estimate(data, settings)
    return build_result(data, est, settings)
