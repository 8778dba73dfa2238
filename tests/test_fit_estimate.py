"""Estimation: known parameters, seeded noise, estimate, compare (pipeline.fit.estimate).

Seeds: every test uses a fixed, consecutive seed set (0..M-1 or a documented
list), never picked after looking at results; coverage tests assert a bound
that a correct 95 % interval passes with probability > 99.9 %.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from pipeline.fit import fit_spreading_law
from pipeline.fit.data import prepare_data
from pipeline.fit.estimate import FitSettings, estimate
from pipeline.fit.model import spreading_model, weber_number
from pipeline.fit.synthetic import Truth, random_truth, synthetic_table, true_values

#: Parameter sets spanning the required ranges (a, n, series, points per series, noise).
SETS = [
    Truth(0.32, 0.5, (1.2, 1.5, 1.6, 1.85), (2.04, 2.20, 1.96, 3.68), 12, 0.1),   # the seed's values
    Truth(0.18, 0.40, (1.0, 2.1), (1.5, 3.9), 5, 0.02),
    Truth(0.55, 0.60, (0.9, 1.3, 1.7, 2.0, 2.2, 2.4), (1.2, 1.8, 2.6, 3.0, 3.3, 4.4), 40, 0.3),
    Truth(0.25, 0.45, (1.1, 1.4, 2.3), (2.2, 2.9, 1.4), 20, 0.05),
    Truth(0.40, 0.55, (1.05, 1.95), (3.1, 2.0), 8, 0.2),
]


def _lower_bound(n_trials: int, p: float = 0.95, alpha: float = 1e-3) -> float:
    """Coverage fraction below which a correct interval has probability < alpha."""
    return stats.binom.ppf(alpha, n_trials, p) / n_trials


@pytest.mark.parametrize("free", [False, True])
def test_each_parameter_set_recovered_within_intervals(free):
    """20 seeded datasets (seeds 0..19) per set: coverage of every parameter, and no bias beyond 4 SE."""
    for t_i, base in enumerate(SETS):
        truth = base if free else Truth(base.prefactor, 0.5, base.radii_mm, base.delta0_mm,
                                        base.points_per_series, base.noise_mm)
        tv = true_values(truth, free)
        cover, est_vals = [], []
        for seed in range(20):
            df = synthetic_table(truth, np.random.default_rng([t_i, seed]))
            e = estimate(prepare_data(df), FitSettings(free_exponent=free))
            cover.append((e.ci[:, 0] <= tv) & (tv <= e.ci[:, 1]))
            est_vals.append(e.values)
        cover = np.array(cover)
        assert cover.mean() >= _lower_bound(cover.size), (t_i, cover.mean(0))
        v = np.array(est_vals)
        se_mean = v.std(0, ddof=1) / np.sqrt(v.shape[0])
        assert np.all(np.abs(v.mean(0) - tv) <= 4 * se_mean + 1e-12), (t_i, v.mean(0), tv)


@pytest.mark.parametrize("free", [False, True])
def test_coverage_over_random_parameter_sets(free):
    """150 random parameter sets (seeds 0..149): 95 % intervals cover the truth, per parameter group."""
    hits = {"delta0": [], "prefactor": [], "exponent": []}
    for seed in range(150):
        rng = np.random.default_rng(1000 + seed)
        truth = random_truth(rng, exponent=None if free else 0.5)
        e = estimate(prepare_data(synthetic_table(truth, rng)), FitSettings(free_exponent=free))
        tv = true_values(truth, free)
        inside = (e.ci[:, 0] <= tv) & (tv <= e.ci[:, 1])
        for name, ok in zip(e.names, inside):
            hits[name.split("[")[0].replace("_mm", "")].append(ok)
    for group, h in hits.items():
        if h:
            assert _lower_bound(len(h)) <= np.mean(h) <= 1.0, (group, np.mean(h))
            # and not grossly conservative either
            assert np.mean(h) <= stats.binom.isf(1e-3, len(h), 0.95) / len(h), (group, np.mean(h))


def test_fixed_exponent_interval_is_student_t_on_covariance():
    e = estimate(prepare_data(synthetic_table(Truth(0.2, 0.5, (1.0, 2.0), (1.5, 3.0), 5, 0.1),
                                              np.random.default_rng(0))), FitSettings())
    q = stats.t.ppf(0.975, e.dof)
    se = np.sqrt(np.diag(e.covariance))
    assert e.dof == 10 - 3
    assert np.allclose(e.ci[:, 1] - e.values, q * se) and np.allclose(e.values - e.wald[:, 0], 1.959964 * se,
                                                                         rtol=1e-6)


def test_profile_interval_endpoints_are_on_the_f_threshold():
    """At each end of a profile interval the profiled RSS equals S_min (1 + F/dof)."""
    from scipy import optimize

    from pipeline.fit.model import regressor, solve_linear

    d = prepare_data(synthetic_table(SETS[3], np.random.default_rng(7)))
    e = estimate(d, FitSettings(free_exponent=True))
    T = e.rss * (1 + stats.f.ppf(0.95, 1, e.dof) / e.dof)
    w = np.ones(d.n_points)

    def prof_a(a):   # min over n and Delta0 of RSS at fixed prefactor, by brute force
        def f(n):
            x = regressor(d.radius_mm, d.weber, n)
            r = d.spreading_mm - a * x
            m = np.bincount(d.series, r) / np.bincount(d.series)
            return np.sum((r - m[d.series]) ** 2)
        return optimize.minimize_scalar(f, bounds=(0.05, 1.5), method="bounded", options={"xatol": 1e-12}).fun

    ia = e.names.index("prefactor")
    for end in e.ci[ia]:
        assert np.isclose(prof_a(end), T, rtol=2e-4)
    ie = e.names.index("exponent")
    for end in e.ci[ie]:
        rss = solve_linear(regressor(d.radius_mm, d.weber, end), d.spreading_mm, w, d.series, d.n_series).rss[0]
        assert np.isclose(rss, T, rtol=1e-8)


def _lmfit_fit(df, free, weights=None):
    import lmfit

    d = prepare_data(df)
    K = d.n_series

    def model(R, We, s, **p):
        d0 = np.array([p[f"d{k}"] for k in range(K)])
        return d0[s] + 2 * R * p["a"] * We ** p["n"]

    params = lmfit.Parameters()
    for k in range(K):
        params.add(f"d{k}", value=1.0)
    params.add("a", value=0.3)
    params.add("n", value=0.5, vary=free)

    def resid(p):
        r = d.spreading_mm - model(d.radius_mm, d.weber, d.series, **p.valuesdict())
        return r if weights is None else r * weights

    out = lmfit.minimize(resid, params, method="leastsq", ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=20000)
    names = [f"d{k}" for k in range(K)] + ["a"] + (["n"] if free else [])
    return d, np.array([out.params[n].value for n in names]), np.array([out.params[n].stderr for n in names])


@pytest.mark.parametrize("free", [False, True])
def test_same_estimates_as_lmfit(free):
    df = synthetic_table(SETS[0], np.random.default_rng(11))
    d, v_lm, se_lm = _lmfit_fit(df, free)
    e = estimate(d, FitSettings(free_exponent=free))
    assert np.allclose(e.values, v_lm, rtol=1e-6, atol=0)
    assert np.allclose(np.sqrt(np.diag(e.covariance)), se_lm, rtol=1e-3)


def test_same_weighted_estimates_as_lmfit():
    df = synthetic_table(SETS[3], np.random.default_rng(12), heteroscedastic=True, with_errors=True)
    d, v_lm, se_lm = _lmfit_fit(df, True, weights=1.0 / df["spreading_err_mm"].to_numpy())
    e = estimate(d, FitSettings(free_exponent=True))
    assert np.allclose(e.values, v_lm, rtol=1e-6, atol=0)
    assert np.allclose(np.sqrt(np.diag(e.covariance)), se_lm, rtol=1e-3)


@pytest.mark.filterwarnings("ignore:.*scipy.odr.*:DeprecationWarning")
def test_same_estimates_as_scipy_odr_least_squares():
    from scipy import odr

    df = synthetic_table(SETS[2], np.random.default_rng(13))
    d = prepare_data(df)
    K = d.n_series

    def f(beta, x):
        R, We, s = x[0], x[1], x[2].astype(int)
        return beta[:K][s] + 2 * R * beta[K] * We ** beta[K + 1]

    data = odr.Data(np.vstack([d.radius_mm, d.weber, d.series.astype(float)]), d.spreading_mm)
    o = odr.ODR(data, odr.Model(f), beta0=[2.0] * K + [0.3, 0.5], maxit=1000, sstol=1e-15, partol=1e-15)
    o.set_job(fit_type=2)
    out = o.run()
    e = estimate(d, FitSettings(free_exponent=True))
    assert np.allclose(e.values, out.beta, rtol=1e-6, atol=0)


def test_robust_fit_downweights_and_flags_outliers():
    truth = Truth(0.25, 0.5, (1.1, 1.4, 2.3), (2.2, 2.9, 1.4), 20, 0.05)
    df = synthetic_table(truth, np.random.default_rng(21))
    bad = [3, 25, 41]
    df.loc[bad, "spreading_mm"] += [1.5, -2.0, 3.0]           # 30-60 noise sigmas
    d = prepare_data(df)
    tv = true_values(truth, False)
    plain = estimate(d, FitSettings())
    rob = estimate(d, FitSettings(robust=True))
    flagged = set(np.flatnonzero(rob.flagged))
    assert set(bad) <= flagged and len(flagged - set(bad)) <= 1     # at most one genuine 3-sigma point
    assert np.all(rob.robust_weight[bad] == 0.0)
    assert np.all((rob.ci[:, 0] <= tv) & (tv <= rob.ci[:, 1]))
    # the plain fit is pulled away and its noise estimate inflated by the outliers
    se_rob = np.sqrt(np.diag(rob.covariance))
    assert np.sum(((plain.values - tv) / se_rob) ** 2) > 10 * np.sum(((rob.values - tv) / se_rob) ** 2)
    assert plain.scale > 3 * rob.scale


def test_robust_intervals_cover_with_outliers():
    """80 random datasets (seeds 0..79) with 5 % gross outliers: robust 95 % intervals still cover."""
    hits = []
    for seed in range(80):
        rng = np.random.default_rng(3000 + seed)
        truth = random_truth(rng, exponent=0.5)
        df = synthetic_table(truth, rng, outlier_fraction=0.05, outlier_mm=1.0)
        e = estimate(prepare_data(df), FitSettings(robust=True))
        tv = true_values(truth, False)
        hits.extend((e.ci[:, 0] <= tv) & (tv <= e.ci[:, 1]))
    assert np.mean(hits) >= _lower_bound(len(hits))


def test_robust_fit_on_clean_data_changes_little():
    truth = Truth(0.32, 0.5, (1.2, 1.5, 1.6, 1.85), (2.04, 2.20, 1.96, 3.68), 12, 0.1)
    d = prepare_data(synthetic_table(truth, np.random.default_rng(22)))
    plain = estimate(d, FitSettings())
    rob = estimate(d, FitSettings(robust=True))
    se = np.sqrt(np.diag(plain.covariance))
    assert np.all(np.abs(rob.values - plain.values) < 0.5 * se)
    assert rob.flagged.sum() <= 1


def test_effective_variance_accounts_for_velocity_errors():
    """With 4 % speed errors, weighting by sigma_D only gives chi2/dof >> 1; effective variance gives ~1."""
    truth = Truth(0.35, 0.5, (1.0, 1.4, 1.8, 2.2), (1.5, 2.0, 2.5, 3.0), 40, 0.03)
    df = synthetic_table(truth, np.random.default_rng(31), velocity_rel_err=0.04, with_errors=True)
    with_u = estimate(prepare_data(df), FitSettings())
    without_u = estimate(prepare_data(df.drop(columns="velocity_err_m_s")), FitSettings())
    chi_with = with_u.rss / with_u.dof
    chi_without = without_u.rss / without_u.dof
    bound = stats.chi2.isf(1e-3, with_u.dof) / with_u.dof
    assert chi_with < bound and chi_with > stats.chi2.ppf(1e-3, with_u.dof) / with_u.dof
    assert chi_without > 5
    tv = true_values(truth, False)
    assert np.all((with_u.ci[:, 0] <= tv) & (tv <= with_u.ci[:, 1]))


def test_absolute_sigma_uses_given_errors():
    truth = SETS[0]
    df = synthetic_table(truth, np.random.default_rng(41), with_errors=True)
    df["spreading_err_mm"] *= 2.0            # overstated errors
    rel = estimate(prepare_data(df), FitSettings())
    ab = estimate(prepare_data(df), FitSettings(absolute_sigma=True))
    assert np.allclose(rel.values, ab.values)
    # absolute: stderr follows the (doubled) stated errors; relative: rescaled by the residuals
    ratio = np.sqrt(np.diag(ab.covariance)) / np.sqrt(np.diag(rel.covariance))
    assert np.allclose(ratio, 1.0 / rel.scale) and 1.6 < ratio.mean() < 2.5


def test_fit_knows_nothing_of_the_seed_numbers():
    """Data from very different parameters are recovered as well (no built-in seed values)."""
    truth = Truth(0.9, 0.35, (3.0, 4.0), (6.0, 9.0), 15, 0.05, velocity_range_m_s=(0.1, 1.0))
    r = fit_spreading_law(synthetic_table(truth, np.random.default_rng(5)), free_exponent=True,
                          exponent_bounds=(0.05, 1.5))
    tv = true_values(truth, True)
    assert np.all((r.ci95[:, 0] <= tv) & (tv <= r.ci95[:, 1]))
    assert abs(r.exponent - 0.35) < 0.05


def test_weber_column_gives_same_fit_as_velocity():
    truth = SETS[3]
    df = synthetic_table(truth, np.random.default_rng(51))
    e1 = estimate(prepare_data(df), FitSettings(free_exponent=True))
    df2 = df.drop(columns="velocity_m_s")
    df2["weber"] = weber_number(df["radius_mm"], df["velocity_m_s"])
    e2 = estimate(prepare_data(df2), FitSettings(free_exponent=True))
    assert np.allclose(e1.values, e2.values, rtol=1e-10)
    assert spreading_model(1.0, 4.0, 1.0, 0.5, 0.5) == 3.0
