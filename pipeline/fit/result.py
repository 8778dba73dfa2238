"""The fit result: fit.json, report, figures, and the inverse use (predict Delta)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from pipeline.errors import InputError, ParameterError
from pipeline.fit.model import DEFAULT_DENSITY_KG_M3, DEFAULT_SURFACE_TENSION_N_M, log_weber, weber_number
from pipeline.outputs import write_json, write_text

SCHEMA = "pipeline.fit/1"
MODEL = "(Delta - Delta0_k) / (2 R) = a We^n,  We = rho U^2 R / gamma"

#: Series radii within this distance of a series' measured radius range belong to it, mm.
SERIES_MATCH_MM = 0.02
#: Default limit for using Delta0 beyond the fitted radii (nearest series), mm.
MAX_EXTRAPOLATION_MM = 0.1
#: p-value below which a per-series residual trend is reported as significant.
TREND_P = 0.01


@dataclass(frozen=True)
class FitResult:
    """Estimates of the spreading law and everything needed to use and reload them.

    P parameters named ``parameter_names``: ``delta0_mm[<series>]`` for each
    series, ``prefactor``, and ``exponent`` when it was fitted.

    Attributes
    ----------
    parameter_names : list of str, length P
    values : ndarray, shape (P,)
    covariance : ndarray, shape (P, P)
        Covariance of the estimates (mm for Delta0).
    ci95 : ndarray, shape (P, 2)
        Intervals by ``interval_method`` (level ``confidence``).
    wald_ci95 : ndarray, shape (P, 2)
        Plain Wald intervals, value +- z stderr.
    interval_method : str
    exponent : float
        n (fitted or fixed).
    exponent_fixed : bool
    series : list of dict
        Per series: name, radius_mm (mean), radius_min_mm, radius_max_mm,
        weber_min, weber_max, n_points.
    n_points, dof : int
    residual_rms_mm : float
        sqrt(mean(residual^2)) over all points, mm.
    reduced_chi_square : float or None
        sum(w r^2) / dof when the table gave uncertainties.
    weighting : str
    robust : bool
    points : DataFrame
        One row per point (see docs/fit.md).
    trends : list of dict
        Per-series slope of the residuals against ln We.
    warnings : list of str
    settings : dict
    """

    parameter_names: list
    values: np.ndarray
    covariance: np.ndarray
    ci95: np.ndarray
    wald_ci95: np.ndarray
    interval_method: str
    exponent: float
    exponent_fixed: bool
    series: list
    n_points: int
    dof: int
    residual_rms_mm: float
    reduced_chi_square: float | None
    weighting: str
    robust: bool
    points: pd.DataFrame
    trends: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    confidence: float = 0.95
    source: str | None = None

    # ----------------------------------------------------------------- access
    @property
    def stderr(self) -> np.ndarray:
        """Standard errors, shape (P,)."""
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    @property
    def series_names(self) -> list[str]:
        return [s["name"] for s in self.series]

    @property
    def prefactor(self) -> float:
        return float(self.values[self.parameter_names.index("prefactor")])

    @property
    def delta0_mm(self) -> dict:
        """Delta0 of each series, mm."""
        return {n: float(self.values[self.parameter_names.index(f"delta0_mm[{n}]")]) for n in self.series_names}

    def _estimate(self, name: str) -> dict:
        i = self.parameter_names.index(name)
        return {"value": float(self.values[i]), "stderr": float(self.stderr[i]),
                "ci95": [float(self.ci95[i, 0]), float(self.ci95[i, 1])],
                "wald_ci95": [float(self.wald_ci95[i, 0]), float(self.wald_ci95[i, 1])]}

    @property
    def flagged_points(self) -> pd.DataFrame:
        """Rows of :attr:`points` flagged as outliers."""
        return self.points[self.points["flagged"].astype(bool)]

    # ---------------------------------------------------------------- outputs
    def to_dict(self) -> dict:
        """The fit.json content (contracts.md keys plus what :func:`load_fit` needs)."""
        if self.exponent_fixed:
            exponent = {"value": float(self.exponent), "fixed": True, "stderr": 0.0,
                        "ci95": [float(self.exponent)] * 2}
        else:
            exponent = {**self._estimate("exponent"), "fixed": False}
        d0 = {}
        for s in self.series:
            d0[s["name"]] = {**self._estimate(f"delta0_mm[{s['name']}]"), "radius_mm": s["radius_mm"],
                             "n_points": s["n_points"]}
        flagged = self.flagged_points
        return {
            "schema": SCHEMA,
            "model": MODEL,
            "prefactor": self._estimate("prefactor"),
            "exponent": exponent,
            "delta0_mm": d0,
            "n_points": int(self.n_points),
            "dof": int(self.dof),
            "residual_rms_mm": float(self.residual_rms_mm),
            "reduced_chi_square": None if self.reduced_chi_square is None else float(self.reduced_chi_square),
            "confidence": self.confidence,
            "interval_method": self.interval_method,
            "wald_method": "value +- z stderr (plain Wald, normal quantile, from the covariance)",
            "weighting": self.weighting,
            "robust": bool(self.robust),
            "parameter_names": list(self.parameter_names),
            "parameter_values": [float(v) for v in self.values],
            "covariance": [[float(c) for c in row] for row in self.covariance],
            "series": self.series,
            "flagged_points": flagged[["row", "series", "radius_mm", "weber", "spreading_mm", "residual_mm",
                                       "std_residual"]].to_dict("records"),
            "residual_trends": self.trends,
            "warnings": list(self.warnings),
            "settings": self.settings,
            "source": self.source,
            "points": self.points.to_dict("list"),
        }

    def report(self) -> str:
        """Human-readable fit report (report.txt)."""
        lines = ["Spreading law fit", "=" * 17, f"model: {MODEL}"]
        if self.source:
            lines.append(f"data: {self.source}")
        lines.append(f"points: {self.n_points} in {len(self.series)} series; dof: {self.dof}")
        lines.append(f"weighting: {self.weighting}")
        lines.append(f"robust: {'yes (Huber then Tukey bisquare IRLS)' if self.robust else 'no'}")
        lines.append(f"intervals ({self.confidence:.0%}): {self.interval_method}")
        lines.append("")
        lines.append(f"{'parameter':<24}{'value':>12}{'stderr':>11}{'ci95 lo':>11}{'ci95 hi':>11}"
                     f"{'wald lo':>11}{'wald hi':>11}")
        for i, name in enumerate(self.parameter_names):
            lines.append(f"{name:<24}{self.values[i]:>12.5g}{self.stderr[i]:>11.3g}{self.ci95[i, 0]:>11.5g}"
                         f"{self.ci95[i, 1]:>11.5g}{self.wald_ci95[i, 0]:>11.5g}{self.wald_ci95[i, 1]:>11.5g}")
        if self.exponent_fixed:
            lines.append(f"{'exponent':<24}{self.exponent:>12.5g}   (fixed)")
        lines.append("")
        lines.append("correlation matrix:")
        se = self.stderr
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = self.covariance / np.outer(se, se)
        short = [n.replace("delta0_mm", "D0") for n in self.parameter_names]
        lines.append(" " * 14 + "".join(f"{n[:9]:>10}" for n in short))
        for i, n in enumerate(short):
            lines.append(f"{n[:14]:<14}" + "".join(f"{corr[i, j]:>10.3f}" for j in range(len(short))))
        lines.append("")
        lines.append("goodness of fit:")
        lines.append(f"  residual RMS: {self.residual_rms_mm:.4g} mm")
        if self.reduced_chi_square is not None:
            p = float(stats.chi2.sf(self.reduced_chi_square * self.dof, self.dof))
            lines.append(f"  reduced chi-square: {self.reduced_chi_square:.4g} (P(chi2 > observed) = {p:.3g})")
        else:
            lines.append("  reduced chi-square: n/a (no uncertainty columns)")
        lines.append("  per-series residual trend (residual vs t = ln We - mean: slope, curvature; F-test p):")
        for t in self.trends:
            if t["slope_mm"] is None:
                lines.append(f"    {t['series']:<10} n={t['n_points']:<4} too few points for a trend")
                continue
            mark = "  <-- significant trend" if t["significant"] else ""
            lines.append(f"    {t['series']:<10} n={t['n_points']:<4} rms={t['rms_mm']:.3g} mm  slope="
                         f"{t['slope_mm']:+.3g} +- {t['slope_stderr_mm']:.2g} mm  curvature={t['curvature_mm']:+.3g} mm  "
                         f"p={t['p_value']:.3g}{mark}")
        fl = self.flagged_points
        lines.append("")
        kind = "down-weighted outliers" if self.robust else "possible outliers (not down-weighted; try --robust)"
        lines.append(f"flagged points (|standardised residual| > {self.settings.get('flag_threshold', 3.0)}): "
                     f"{len(fl)} {kind if len(fl) else ''}".rstrip())
        for _, r in fl.iterrows():
            w = f" weight={r['robust_weight']:.2f}" if self.robust else ""
            lines.append(f"  {r['row']}: series {r['series']}, R={r['radius_mm']:.4g} mm, We={r['weber']:.4g}, "
                         f"Delta={r['spreading_mm']:.4g} mm, residual={r['residual_mm']:+.3g} mm "
                         f"(z={r['std_residual']:+.2f}){w}")
        if self.warnings:
            lines.append("")
            lines.append("warnings:")
            lines.extend(f"  - {w}" for w in self.warnings)
        return "\n".join(lines) + "\n"

    def write(self, outdir: str | os.PathLike) -> dict:
        """Write fit.json, report.txt, points.csv, collapse.png, residuals.png into ``outdir``.

        Each file is written atomically; existing other files are left alone
        (the ``pipeline fit`` command wraps this in an atomic folder).

        Returns
        -------
        dict
            name -> path of each file written.
        """
        from pipeline.fit.plots import collapse_figure, residuals_figure, save_figure

        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {k: out / k for k in ("fit.json", "report.txt", "points.csv", "collapse.png", "residuals.png")}
        write_json(paths["fit.json"], self.to_dict())
        write_text(paths["report.txt"], self.report())
        write_text(paths["points.csv"], self.points.to_csv(index=False))
        save_figure(collapse_figure(self), paths["collapse.png"])
        save_figure(residuals_figure(self), paths["residuals.png"])
        return {k: str(v) for k, v in paths.items()}

    # ------------------------------------------------------------ inverse use
    def law_band(self, weber: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """a We^n and its standard error (delta method), shapes (M,)."""
        we = np.asarray(weber, float)
        ia = self.parameter_names.index("prefactor")
        a, n = self.prefactor, self.exponent
        y = a * we ** n
        g = np.zeros((we.size, len(self.values)))
        g[:, ia] = we ** n
        if not self.exponent_fixed:
            g[:, self.parameter_names.index("exponent")] = y * log_weber(we)
        var = np.einsum("ij,jk,ik->i", g, self.covariance, g)
        return y, np.sqrt(np.maximum(var, 0.0))

    def _delta0_coefficients(self, radius_mm: float, max_extrapolation_mm: float, warnings: list) -> np.ndarray:
        """Weights c of the Delta0 parameters giving Delta0(R) = c . Delta0, shape (K,)."""
        K = len(self.series)
        c = np.zeros(K)
        rad = np.array([s["radius_mm"] for s in self.series])
        lo = np.array([s["radius_min_mm"] for s in self.series]) - SERIES_MATCH_MM
        hi = np.array([s["radius_max_mm"] for s in self.series]) + SERIES_MATCH_MM
        inside = np.flatnonzero((radius_mm >= lo) & (radius_mm <= hi))
        if inside.size:
            k = inside[np.argmin(np.abs(rad[inside] - radius_mm))]
            c[k] = 1.0
            return c
        order = np.argsort(rad)
        rs = rad[order]
        if rs[0] < radius_mm < rs[-1]:
            j = int(np.searchsorted(rs, radius_mm))
            k0, k1 = order[j - 1], order[j]
            t = (radius_mm - rad[k0]) / (rad[k1] - rad[k0])
            c[k0], c[k1] = 1 - t, t
            warnings.append(f"radius {radius_mm:.4g} mm is not a fitted series: Delta0 interpolated linearly between "
                            f"series {self.series[k0]['name']!r} (R={rad[k0]:.4g} mm) and "
                            f"{self.series[k1]['name']!r} (R={rad[k1]:.4g} mm); Delta0 need not vary smoothly "
                            f"with R, and the interpolation error is not in the stderr")
            return c
        k = order[0] if radius_mm <= rs[0] else order[-1]
        dist = abs(radius_mm - rad[k])
        if dist > max_extrapolation_mm:
            raise ParameterError(f"radius {radius_mm:.4g} mm is {dist:.3g} mm outside the fitted series "
                                 f"(R = {rs[0]:.4g} to {rs[-1]:.4g} mm; limit {max_extrapolation_mm:g} mm): give "
                                 f"series= or delta0_mm=, or fit data at this radius")
        c[k] = 1.0
        warnings.append(f"radius {radius_mm:.4g} mm lies outside the fitted series: used Delta0 of the nearest "
                        f"series {self.series[k]['name']!r} (R={rad[k]:.4g} mm)")
        return c

    def predict_spreading(self, radius_mm, velocity_m_s, series: str | None = None, delta0_mm: float | None = None,
                          liquid_density_kg_m3: float = DEFAULT_DENSITY_KG_M3,
                          surface_tension_n_m: float = DEFAULT_SURFACE_TENSION_N_M,
                          max_extrapolation_mm: float = MAX_EXTRAPOLATION_MM):
        """Predict the spreading Delta of a drop from its radius and impact speed.

        Delta = Delta0 + 2 R a We^n with its standard error propagated from
        the fit covariance (delta method).

        Parameters
        ----------
        radius_mm : float or array_like, shape (M,)
            Drop radius R, mm.
        velocity_m_s : float or array_like, shape (M,)
            Impact speed U, m/s (broadcast against ``radius_mm``).
        series : str, optional
            Take Delta0 of this fitted series.
        delta0_mm : float, optional
            Take this Delta0 (no uncertainty attached to it).
        liquid_density_kg_m3, surface_tension_n_m : float
            rho and gamma for We.
        max_extrapolation_mm : float
            Without ``series``/``delta0_mm`` Delta0 comes from the radius: the
            matching series, a linear interpolation between neighbouring series
            (with a warning), the nearest series up to this distance beyond the
            fitted radii (with a warning); farther is refused.

        Returns
        -------
        delta_mm, stderr_mm : float or ndarray, shape (M,)
        warnings : list of str

        Raises
        ------
        ParameterError
            Unknown series, non-positive radius, negative speed, or a radius far
            outside the fitted series.
        """
        r, u = np.broadcast_arrays(np.asarray(radius_mm, float), np.asarray(velocity_m_s, float))
        scalar = r.ndim == 0
        r, u = np.atleast_1d(r).astype(float), np.atleast_1d(u).astype(float)
        if not np.all(np.isfinite(r)) or np.any(r <= 0):
            raise ParameterError(f"radius_mm must be finite and positive, got {radius_mm!r}")
        if not np.all(np.isfinite(u)) or np.any(u < 0):
            raise ParameterError(f"velocity_m_s must be finite and >= 0, got {velocity_m_s!r}")
        if series is not None and delta0_mm is not None:
            raise ParameterError("give series= or delta0_mm=, not both")
        warnings: list[str] = []
        P = len(self.values)
        we = weber_number(r, u, liquid_density_kg_m3, surface_tension_n_m)
        a, n = self.prefactor, self.exponent
        ia = self.parameter_names.index("prefactor")
        G = np.zeros((r.size, P))
        if delta0_mm is not None:
            d0 = np.full(r.size, float(delta0_mm))
        elif series is not None:
            name = str(series)
            if name not in self.series_names:
                raise ParameterError(f"unknown series {name!r}; fitted series: {', '.join(self.series_names)}")
            G[:, self.parameter_names.index(f"delta0_mm[{name}]")] = 1.0
            d0 = np.full(r.size, self.values[self.parameter_names.index(f"delta0_mm[{name}]")])
        else:
            idx = [self.parameter_names.index(f"delta0_mm[{s}]") for s in self.series_names]
            cache = {}
            for i, ri in enumerate(r):
                key = float(ri)
                if key not in cache:
                    cache[key] = self._delta0_coefficients(key, max_extrapolation_mm, warnings)
                G[i, idx] = cache[key]
            d0 = G[:, idx] @ self.values[idx]
        incr = 2.0 * r * a * we ** n
        G[:, ia] = 2.0 * r * we ** n
        if not self.exponent_fixed:
            G[:, self.parameter_names.index("exponent")] = incr * log_weber(we)
        var = np.einsum("ij,jk,ik->i", G, self.covariance, G)
        delta = d0 + incr
        se = np.sqrt(np.maximum(var, 0.0))
        wmin = min(s["weber_min"] for s in self.series)
        wmax = max(s["weber_max"] for s in self.series)
        out = (we < wmin * (1 - 1e-9)) | (we > wmax * (1 + 1e-9))
        if out.any():
            warnings.append(f"We = {', '.join(f'{x:.3g}' for x in we[out][:5])} outside the fitted range "
                            f"[{wmin:.3g}, {wmax:.3g}]: the law is extrapolated")
        if scalar:
            return float(delta[0]), float(se[0]), warnings
        return delta, se, warnings

    # ----------------------------------------------------------------- reload
    @classmethod
    def from_dict(cls, d: dict, source: str | None = None) -> "FitResult":
        """Rebuild a result from :meth:`to_dict` output (fit.json)."""
        try:
            names = list(d["parameter_names"])
            values = np.array(d["parameter_values"], float)
            cov = np.array(d["covariance"], float)
            ci, wald = [], []
            for nm in names:
                if nm.startswith("delta0_mm["):
                    e = d["delta0_mm"][nm[len("delta0_mm["):-1]]
                else:
                    e = d[nm]
                ci.append(e["ci95"])
                wald.append(e.get("wald_ci95", e["ci95"]))
            exp = d["exponent"]
            pts = pd.DataFrame(d.get("points") or {})
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"not a fit.json written by pipeline fit (missing or malformed {exc})", source) from exc
        if cov.shape != (len(names), len(names)) or values.shape != (len(names),):
            raise InputError("fit.json: covariance and parameter_names disagree in size", source)
        return cls(parameter_names=names, values=values, covariance=cov, ci95=np.array(ci, float),
                   wald_ci95=np.array(wald, float), interval_method=d.get("interval_method", ""),
                   exponent=float(exp["value"]), exponent_fixed=bool(exp.get("fixed", False)),
                   series=list(d["series"]), n_points=int(d["n_points"]), dof=int(d.get("dof", 0)),
                   residual_rms_mm=float(d["residual_rms_mm"]), reduced_chi_square=d.get("reduced_chi_square"),
                   weighting=d.get("weighting", ""), robust=bool(d.get("robust", False)), points=pts,
                   trends=list(d.get("residual_trends", [])), warnings=list(d.get("warnings", [])),
                   settings=dict(d.get("settings", {})), confidence=float(d.get("confidence", 0.95)),
                   source=d.get("source"))


def load_fit(path: str | os.PathLike) -> FitResult:
    """Load a fit.json written by ``pipeline fit`` (or :meth:`FitResult.write`).

    Raises
    ------
    InputError
        The file is missing, not JSON, or lacks the keys needed.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        path = os.path.join(path, "fit.json")
    try:
        with open(path) as f:
            d = json.load(f)
    except FileNotFoundError as exc:
        raise InputError("no such file", path) from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not valid JSON ({exc})", path) from exc
    if not isinstance(d, dict):
        raise InputError("not a fit.json (top level is not an object)", path)
    return FitResult.from_dict(d, source=path)
