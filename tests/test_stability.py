"""The stability benchmark's rows: a cheap subset is run, each must complete within bounds or be refused."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.bench.stability import MAX_CONSTRAINT, MAX_DRIFT, ROWS, growth_exponent, run_row

BY_NAME = {r["name"]: r for r in ROWS}
SUBSET = ["Delta = L (all wet)", "A -> 0 (1e-6)", "zero drag", "very large drag (1e4)", "drop at one end (S1=0)",
          "Delta > L (refused)", "negative area (refused)"]


@pytest.mark.parametrize("name", SUBSET)
def test_row_completes_within_bounds_or_is_refused(name):
    row = BY_NAME[name]
    r = run_row(row)
    if row.get("expect") == "refused":
        assert r["outcome"] == "refused" and r["note"], r
        return
    assert r["outcome"] == "ok", r
    assert r["max_constraint_error"] < MAX_CONSTRAINT
    assert r["crossings"] == 0
    if row.get("conserves"):
        assert abs(r["energy_drift"]) < MAX_DRIFT


def test_row_table_covers_the_required_scenes():
    names = " ".join(BY_NAME)
    for key in ("N=1000", "N=2000", "L=0.5", "L=20", "Delta -> 0", "all wet", "L - 1e-3", "A -> 0", "A large",
                "G=100", "zero drag", "large drag", "off-centre", "one end"):
        assert key in names, key
    res = [r["resolution"] for r in ROWS if r.get("resolution")]
    assert min(res) == 100 and max(res) == 2000


def test_growth_exponent_recovers_a_known_power():
    n = np.array([100, 200, 500, 1000, 2000])
    rng = np.random.default_rng(0)
    y = 3e-4 * n ** 1.37 * np.exp(0.01 * rng.standard_normal(n.size))
    assert growth_exponent(n, y) == pytest.approx(1.37, abs=0.03)
