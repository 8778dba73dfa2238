"""Synthetic spreading tables drawn from known parameters (tests, benchmark).

Nothing here is used by the fitter; it only manufactures data with a ground
truth, in the contracts.md column layout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.fit.model import spreading_model, weber_number


@dataclass(frozen=True)
class Truth:
    """Parameters a synthetic table is drawn from.

    Attributes
    ----------
    prefactor, exponent : float
        a and n.
    radii_mm : tuple of float, length K
        Nominal drop radius of each series, mm.
    delta0_mm : tuple of float, length K
        Delta0 of each series, mm.
    points_per_series : int
    noise_mm : float
        Standard deviation of the Gaussian noise on Delta, mm.
    velocity_range_m_s : (float, float)
        Impact speeds drawn uniformly in this range.
    """

    prefactor: float
    exponent: float
    radii_mm: tuple
    delta0_mm: tuple
    points_per_series: int
    noise_mm: float
    velocity_range_m_s: tuple = (0.3, 3.0)

    @property
    def series_names(self) -> list[str]:
        return [f"{r:.2f}" for r in self.radii_mm]


def random_truth(rng: np.random.Generator, exponent: float | None = None, series_range: tuple = (2, 6),
                 points_range: tuple = (5, 40)) -> Truth:
    """Draw a parameter set in the ranges the benchmark covers.

    a in [0.15, 0.6], n in [0.4, 0.6] (or ``exponent``), 2 to 6 series
    (``series_range``, inclusive) with radii 0.8 to 2.4 mm at least 0.05 mm
    apart, Delta0 in [1, 4.5] mm, 5 to 40 points per series (``points_range``),
    noise 0.02 to 0.3 mm (log-uniform), U in [0.3, 3] m/s.
    """
    K = int(rng.integers(series_range[0], series_range[1] + 1))
    while True:
        radii = np.sort(rng.uniform(0.8, 2.4, K))
        if K == 1 or np.min(np.diff(radii)) > 0.05:
            break
    return Truth(prefactor=float(rng.uniform(0.15, 0.6)),
                 exponent=float(rng.uniform(0.4, 0.6)) if exponent is None else float(exponent),
                 radii_mm=tuple(np.round(radii, 3)), delta0_mm=tuple(rng.uniform(1.0, 4.5, K)),
                 points_per_series=int(rng.integers(points_range[0], points_range[1] + 1)), noise_mm=float(np.exp(rng.uniform(np.log(0.02),
                                                                                              np.log(0.3)))))


def synthetic_table(truth: Truth, rng: np.random.Generator, radius_jitter_mm: float = 0.0,
                    velocity_rel_err: float = 0.0, heteroscedastic: bool = False,
                    with_errors: bool = False, outlier_fraction: float = 0.0,
                    outlier_mm: float = 0.0) -> pd.DataFrame:
    """Draw a spreading table from ``truth``.

    Parameters
    ----------
    truth : Truth
    rng : numpy Generator
    radius_jitter_mm : float
        Spread of the true radius of each drop around its series' radius
        (the radius is then known per point, as measured).
    velocity_rel_err : float
        Relative one-sigma error of the measured speed (the table gets the
        noisy speed; Delta is computed from the true one).
    heteroscedastic : bool
        Per-point Delta noise drawn in [0.5, 2] times ``noise_mm``.
    with_errors : bool
        Add the uncertainty columns (spreading_err_mm, and velocity_err_m_s
        when ``velocity_rel_err`` > 0) holding the true sigmas.
    outlier_fraction, outlier_mm : float
        Each point is, with this probability, shifted up by ``outlier_mm``
        (plus 50 % random spread): gross outliers for the robust fit.

    Returns
    -------
    DataFrame
        Columns series, radius_mm, velocity_m_s, spreading_mm (+ errors).
    """
    rows = []
    m = truth.points_per_series
    for name, r0, d0 in zip(truth.series_names, truth.radii_mm, truth.delta0_mm):
        lo, hi = truth.velocity_range_m_s
        u = rng.uniform(lo, hi, m)
        r = r0 + radius_jitter_mm * rng.standard_normal(m) if radius_jitter_mm > 0 else np.full(m, r0)
        sig = truth.noise_mm * (rng.uniform(0.5, 2.0, m) if heteroscedastic else np.ones(m))
        delta = spreading_model(r, weber_number(r, u), d0, truth.prefactor, truth.exponent)
        delta = delta + sig * rng.standard_normal(m)
        if outlier_fraction > 0:
            hit = rng.random(m) < outlier_fraction
            delta = delta + hit * outlier_mm * (1 + 0.5 * rng.random(m))
        u_obs = u * (1 + velocity_rel_err * rng.standard_normal(m)) if velocity_rel_err > 0 else u
        row = {"series": [name] * m, "radius_mm": r, "velocity_m_s": u_obs, "spreading_mm": delta}
        if with_errors:
            row["spreading_err_mm"] = sig
            if velocity_rel_err > 0:
                row["velocity_err_m_s"] = velocity_rel_err * u_obs
        rows.append(pd.DataFrame(row))
    return pd.concat(rows, ignore_index=True)


def true_values(truth: Truth, free_exponent: bool) -> np.ndarray:
    """Truth in the fit's parameter order: Delta0 per series, a, (n)."""
    v = list(truth.delta0_mm) + [truth.prefactor] + ([truth.exponent] if free_exponent else [])
    return np.array(v, float)
