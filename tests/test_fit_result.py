"""FitResult: fit.json round trip, prediction with propagated uncertainty (pipeline.fit.result)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.errors import InputError, ParameterError
from pipeline.fit import fit_spreading_law, load_fit
from pipeline.fit.model import spreading_model, weber_number
from pipeline.fit.synthetic import Truth, synthetic_table

TRUTH = Truth(0.32, 0.5, (1.2, 1.5, 1.6, 1.85), (2.04, 2.20, 1.96, 3.68), 15, 0.1)


@pytest.fixture(scope="module")
def fitted():
    return fit_spreading_law(synthetic_table(TRUTH, np.random.default_rng(0)), free_exponent=True)


def test_prediction_is_the_model_at_the_estimates(fitted):
    d, se, warn = fitted.predict_spreading(1.5, 1.2, series="1.50")
    we = weber_number(1.5, 1.2)
    assert np.isclose(d, spreading_model(1.5, we, fitted.delta0_mm["1.50"], fitted.prefactor, fitted.exponent))
    assert se > 0 and warn == []
    # by radius: the matching series, same answer
    d2, se2, warn2 = fitted.predict_spreading(1.5, 1.2)
    assert (d2, se2, warn2) == (d, se, [])


def test_prediction_interval_covers_the_true_spreading():
    """100 seeded datasets (seeds 0..99), fixed n: the 95 % prediction band of the mean covers the true Delta."""
    from scipy import stats

    hits = []
    for seed in range(100):
        res = fit_spreading_law(synthetic_table(TRUTH, np.random.default_rng(100 + seed)))
        d, se, _ = res.predict_spreading(1.6, 2.0, series="1.60")
        true = spreading_model(1.6, weber_number(1.6, 2.0), 1.96, 0.32, 0.5)
        q = stats.t.ppf(0.975, res.dof)
        hits.append(abs(d - true) <= q * se)
    assert 0.88 <= np.mean(hits) <= 1.0


def test_prediction_stderr_matches_sampling_spread():
    """Delta-method stderr vs the spread of predictions over 200 seeded datasets (free n)."""
    preds, ses = [], []
    for seed in range(200):
        res = fit_spreading_law(synthetic_table(TRUTH, np.random.default_rng(500 + seed)), free_exponent=True)
        d, se, _ = res.predict_spreading(1.2, 2.5, series="1.20")
        preds.append(d)
        ses.append(se)
    ratio = np.std(preds, ddof=1) / np.sqrt(np.mean(np.square(ses)))
    assert 0.8 < ratio < 1.2


def test_array_prediction(fitted):
    d, se, _ = fitted.predict_spreading(np.array([1.2, 1.85]), np.array([0.5, 2.0]))
    assert d.shape == se.shape == (2,)
    d0, _, _ = fitted.predict_spreading(1.85, 2.0, series="1.85")
    assert np.isclose(d[1], d0)


def test_interpolated_radius_warns_and_far_radius_refused(fitted):
    d, se, warn = fitted.predict_spreading(1.7, 1.0)
    assert len(warn) == 1 and "interpolated linearly" in warn[0]
    lo, _, _ = fitted.predict_spreading(1.7, 1.0, delta0_mm=fitted.delta0_mm["1.60"])
    hi, _, _ = fitted.predict_spreading(1.7, 1.0, delta0_mm=fitted.delta0_mm["1.85"])
    assert min(lo, hi) <= d <= max(lo, hi)
    _, _, warn = fitted.predict_spreading(1.9, 1.0)
    assert "outside the fitted series" in warn[0]
    with pytest.raises(ParameterError, match="outside the fitted series"):
        fitted.predict_spreading(2.5, 1.0)
    with pytest.raises(ParameterError, match="unknown series"):
        fitted.predict_spreading(1.5, 1.0, series="9.99")
    _, _, warn = fitted.predict_spreading(1.5, 20.0)
    assert any("extrapolated" in w for w in warn)


def test_given_delta0_has_no_delta0_uncertainty(fitted):
    d, se, _ = fitted.predict_spreading(1.5, 1.0, delta0_mm=2.0)
    assert np.isclose(d, 2.0 + 2 * 1.5 * fitted.prefactor * weber_number(1.5, 1.0) ** fitted.exponent)
    # only a and n contribute: 2 R times the band of a We^n
    _, se_law = fitted.law_band(np.array([weber_number(1.5, 1.0)]))
    assert np.isclose(se, 2 * 1.5 * se_law[0], rtol=1e-12)


def test_fit_json_round_trip(fitted, tmp_path):
    paths = fitted.write(tmp_path / "out")
    d = json.loads(open(paths["fit.json"]).read())
    assert d["exponent"]["fixed"] is False and set(d["delta0_mm"]) == {"1.20", "1.50", "1.60", "1.85"}
    assert d["interval_method"].startswith("profile likelihood")
    back = load_fit(paths["fit.json"])
    for args in [(1.2, 0.7), (1.55, 1.3)]:
        a, b = fitted.predict_spreading(*args), back.predict_spreading(*args)
        assert np.isclose(a[0], b[0], rtol=1e-12) and np.isclose(a[1], b[1], rtol=1e-12) and a[2] == b[2]
    assert back.to_dict()["delta0_mm"] == d["delta0_mm"]
    assert "prefactor" in back.report()
    again = json.loads(open(back.write(tmp_path / "again")["fit.json"]).read())
    assert {k: v for k, v in again.items() if k != "source"} == {k: v for k, v in d.items() if k != "source"}


def test_fixed_exponent_in_fit_json():
    res = fit_spreading_law(synthetic_table(TRUTH, np.random.default_rng(1)))
    d = res.to_dict()
    assert d["exponent"] == {"value": 0.5, "fixed": True, "stderr": 0.0, "ci95": [0.5, 0.5]}
    assert "exponent" not in d["parameter_names"] and len(d["covariance"]) == 5


def test_load_fit_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_fit(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(InputError, match="not valid JSON"):
        load_fit(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text('{"a": 1}')
    with pytest.raises(InputError, match="not a fit.json"):
        load_fit(tmp_path / "other.json")


def test_goodness_of_fit_and_trend_detection():
    """Data bent away from the law (n = 0.7 fitted with n fixed at 0.5) show residual trends; good data not."""
    good = fit_spreading_law(synthetic_table(TRUTH, np.random.default_rng(2)))
    assert not any(t["significant"] for t in good.trends)
    assert 0.07 < good.residual_rms_mm < 0.13 and good.reduced_chi_square is None
    bent = Truth(0.1, 0.7, TRUTH.radii_mm, TRUTH.delta0_mm, 30, 0.05)
    bad = fit_spreading_law(synthetic_table(bent, np.random.default_rng(3)))
    assert sum(t["significant"] for t in bad.trends) >= 3
    assert any("trend" in w for w in bad.warnings)
    werr = fit_spreading_law(synthetic_table(TRUTH, np.random.default_rng(4), with_errors=True))
    assert 0.6 < werr.reduced_chi_square < 1.5
