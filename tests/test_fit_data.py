"""Bad input to the fit: clear messages naming the column or rows (pipeline.fit.data)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import InputError
from pipeline.fit import fit_spreading_law
from pipeline.fit.data import prepare_data, read_table
from pipeline.fit.synthetic import Truth, synthetic_table

TRUTH = Truth(0.3, 0.5, (1.2, 1.6, 2.0), (2.0, 2.4, 3.1), 6, 0.05)


@pytest.fixture
def table():
    return synthetic_table(TRUTH, np.random.default_rng(0))


def _csv(tmp_path, df, name="d.csv"):
    p = tmp_path / name
    df.to_csv(p, index=False)
    return p


@pytest.mark.parametrize("col", ["radius_mm", "spreading_mm"])
def test_missing_required_column_is_named(table, col):
    with pytest.raises(InputError, match=f"missing column '{col}'"):
        fit_spreading_law(table.drop(columns=col))


def test_missing_speed_column(table):
    with pytest.raises(InputError, match="velocity_m_s' or 'weber'"):
        fit_spreading_law(table.drop(columns="velocity_m_s"))


def test_non_numeric_value_names_column_and_csv_line(table, tmp_path):
    df = table.astype({"spreading_mm": object})
    df.loc[4, "spreading_mm"] = "3,2"
    with pytest.raises(InputError, match=r"'spreading_mm' has non-numeric values \(e.g. '3,2'\) on line 6"):
        fit_spreading_law(_csv(tmp_path, df))


@pytest.mark.parametrize("col,val", [("radius_mm", -1.2), ("radius_mm", 0.0), ("spreading_mm", -3.0),
                                     ("velocity_m_s", -0.5)])
def test_negative_values_are_refused_with_rows(table, col, val):
    table.loc[[2, 7], col] = val
    with pytest.raises(InputError, match=f"'{col}' must be .*row 2, row 7"):
        fit_spreading_law(table)


def test_zero_speed_is_allowed(table):
    # U = 0 is the gently deposited drop: Delta = Delta0
    table.loc[0, "velocity_m_s"] = 0.0
    table.loc[0, "spreading_mm"] = TRUTH.delta0_mm[0]
    res = fit_spreading_law(table)
    assert abs(res.delta0_mm["1.20"] - TRUTH.delta0_mm[0]) < 0.1


def test_nan_rows_dropped_with_warning_listing_them(table, tmp_path):
    table.loc[[3, 9], "spreading_mm"] = np.nan
    res = fit_spreading_law(_csv(tmp_path, table))
    assert res.n_points == len(table) - 2
    assert any("dropped 2 row(s)" in w and "line 5, line 11" in w for w in res.warnings)
    assert "line 5" not in set(res.points["row"])


def test_single_point_series_is_refused(table):
    one = table.iloc[[0]].copy()
    one["series"] = "lonely"
    with pytest.raises(InputError, match=r"single point.*'lonely' \(row 0\)"):
        fit_spreading_law(pd.concat([one, table.iloc[6:]], ignore_index=True))


def test_single_point_series_from_radius_rounding_hints_at_series_column(table):
    df = table.drop(columns="series")
    df.loc[0, "radius_mm"] = 1.234
    with pytest.raises(InputError, match=r"'1.23' \(row 0\).*add a 'series' column"):
        fit_spreading_law(df)


def test_fewer_points_than_parameters(table):
    small = table.groupby("series").head(2)       # 3 series x 2 points = 6 points; 3 Delta0 + a + n = 5
    fit_spreading_law(small, free_exponent=True)  # 6 > 5: fits
    fit_spreading_law(small.iloc[:4])             # 2 series x 2 points, 2 Delta0 + a: dof 1, fits
    with pytest.raises(InputError, match=r"4 points for 4 parameters \(2 Delta0 \+ prefactor \+ exponent\)"):
        fit_spreading_law(small.iloc[:4], free_exponent=True)


def test_all_weber_equal(table):
    table["velocity_m_s"] = 1.0
    table["radius_mm"] = table["series"].astype(float)
    with pytest.raises(InputError, match="Weber number is the same for every point"):
        fit_spreading_law(table)
    # a radius jitter within a series is no lever arm for the prefactor either
    table["radius_mm"] += np.random.default_rng(0).uniform(-0.003, 0.003, len(table))
    with pytest.raises(InputError, match="Weber number is the same for every point"):
        fit_spreading_law(table.drop(columns="velocity_m_s").assign(weber=20.0))


def test_empty_uncertainty_is_an_error_not_a_silent_default(table):
    table["spreading_err_mm"] = 0.05
    table.loc[5, "spreading_err_mm"] = np.nan
    with pytest.raises(InputError, match="'spreading_err_mm' is empty on row 5"):
        fit_spreading_law(table)


def test_zero_total_variance_is_refused(table):
    table["spreading_err_mm"] = 0.05
    table.loc[[1, 2], "spreading_err_mm"] = 0.0
    with pytest.raises(InputError, match="zero variance on row 1, row 2"):
        fit_spreading_law(table)


def test_series_default_from_rounded_radius(table):
    df = table.drop(columns="series")
    df["radius_mm"] = df["radius_mm"] + np.random.default_rng(1).uniform(-0.004, 0.004, len(df))
    d = prepare_data(df)
    assert d.series_names == ("1.20", "1.60", "2.00")


def test_series_ordered_by_radius_and_named_from_column(table):
    table["series"] = table["series"].map({"1.20": "small", "1.60": "mid", "2.00": "big"})
    d = prepare_data(table)
    assert d.series_names == ("small", "mid", "big")


def test_weber_and_velocity_disagreeing_warns(table):
    from pipeline.fit.model import weber_number

    table["weber"] = weber_number(table["radius_mm"], table["velocity_m_s"])
    table.loc[4, "weber"] *= 1.5
    d = prepare_data(table)
    assert any("differs by more than 1%" in w and "row 4" in w for w in d.warnings)


def test_unreadable_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_table(tmp_path / "nope.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(InputError, match="not a readable CSV"):
        read_table(tmp_path / "empty.csv")
    (tmp_path / "head.csv").write_text("radius_mm,spreading_mm,velocity_m_s\n")
    with pytest.raises(InputError, match="no data rows"):
        read_table(tmp_path / "head.csv")


def test_velocity_err_without_velocity(table):
    from pipeline.fit.model import weber_number

    table["weber"] = weber_number(table["radius_mm"], table["velocity_m_s"])
    table["velocity_err_m_s"] = 0.01
    with pytest.raises(InputError, match="velocity_err_m_s' needs the column 'velocity_m_s'"):
        fit_spreading_law(table.drop(columns="velocity_m_s"))
