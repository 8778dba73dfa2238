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


# --- the soft strip wound several turns around the drop (multi-layer self-contact) -----------------

def _crossing_pairs(q):
    """Independent O(N^2) check: pairs of non-neighbouring segments that intersect (proper or touching)."""
    p, r = q[:-1], np.diff(q, axis=0)
    n = len(r)
    i, j = np.triu_indices(n, k=2)
    d = p[j] - p[i]
    den = r[i, 0] * r[j, 1] - r[i, 1] * r[j, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (d[:, 0] * r[j, 1] - d[:, 1] * r[j, 0]) / den
        u = (d[:, 0] * r[i, 1] - d[:, 1] * r[i, 0]) / den
    hit = (den != 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    return list(zip(i[hit], j[hit]))


def _min_node_segment_distance(q):
    """Smallest distance from a node to a segment that is not its own or a neighbour's (O(N^2))."""
    n = len(q)
    p, r = q[:-1], np.diff(q, axis=0)
    k = np.arange(n)[:, None]
    jj = np.arange(n - 1)[None, :]
    a = np.clip(((q[:, None, :] - p[None]) * r[None]).sum(-1) / (r * r).sum(-1)[None], 0, 1)
    dist = np.linalg.norm(q[:, None, :] - p[None] - a[..., None] * r[None], axis=-1)
    dist[(k >= jj - 1) & (k <= jj + 2)] = np.inf
    return float(dist.min())


def _polygon_is_simple(P):
    """No two non-adjacent edges of the closed polygon P (m, 2) intersect (O(m^2))."""
    Q = np.vstack([P, P[:1]])
    pairs = _crossing_pairs(Q)
    m = len(P)
    return all(i == 0 and j == m - 1 for i, j in pairs)


def test_polygon_simplicity_check():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert _polygon_is_simple(sq)
    assert not _polygon_is_simple(sq[[0, 2, 1, 3]])        # a bow tie


def test_turn_count_of_closed_forms():
    from pipeline.bench.stability import turns, winding
    for n_turns in (0.5, 1.0, 2.75):
        t = np.linspace(0.0, 2 * np.pi * n_turns, 400)
        r = 1.0 + 0.05 * t                      # a spiral: never crosses itself
        q = np.column_stack([r * np.cos(t), r * np.sin(t)])
        assert turns(q) == pytest.approx(n_turns, abs=0.01)
        assert winding(q, np.zeros(2)) == pytest.approx(n_turns, abs=1e-9)
        assert turns(q[::-1]) == pytest.approx(-n_turns, abs=0.01)
    assert turns(np.column_stack([np.linspace(0, 3, 10), np.zeros(10)])) == 0.0


def test_independent_crossing_check_sees_a_crossing():
    t = np.linspace(0, 2.4 * np.pi, 121)                  # 1.2 turns of a circle: crosses itself
    assert _crossing_pairs(np.column_stack([np.cos(t), np.sin(t)]))
    r = 1 + 0.1 * t
    assert not _crossing_pairs(np.column_stack([r * np.cos(t), r * np.sin(t)]))


def test_wound_soft_strip_holds_self_contact_over_several_turns():
    """L/l_ec = 20 wound 3.3 turns around the drop, released: every output frame free of crossings,
    contact held near ds/2, energy never rises, lengths exact, still >= 2 turns."""
    from pipeline.bench.stability import turns, wound_scene
    from pipeline.sim.simulate import simulate
    sc = wound_scene(segments=200, duration=4.0, n_output=41)
    res = simulate(sc)
    ds = sc.strip.ds
    assert res.completed
    assert res.max_constraint_error < 1e-9
    for f in res.x:
        assert not _crossing_pairs(f)
    dmin = min(_min_node_segment_distance(f) for f in res.x)
    assert dmin > 0.25 * ds, dmin                    # contact distance ds/2, never deeper than ds/4
    E = res.energy
    assert np.max(np.diff(E)) <= 1e-4 * max(1.0, abs(E[0]))
    assert E[-1] < E[0]
    tn = np.array([turns(f) for f in res.x])
    assert tn[0] > 3.0 and np.all(tn >= 2.0), tn
    # the drop stays in the inner turn: its liquid region (wet strip + interface) stays a simple polygon
    from pipeline.sim.drop import drop_geometry, locate
    s1, s2 = sc.wet_zone()
    j1, _ = locate(s1, ds, sc.strip.segments)
    j2, _ = locate(s2, ds, sc.strip.segments)
    for f in res.x[::5]:
        g = drop_geometry(f, s1, s2, sc.drop.area, ds=ds)
        P = np.vstack([g.x1[None], f[j1 + 1:j2 + 1], g.arc(33)[1:-1]])
        assert _polygon_is_simple(P)
    assert res.final_state == "encapsulated"
