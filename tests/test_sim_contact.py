"""Geometric events: pair search, self-crossing, interface crossing, impossible drop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.sim import Drop, Run, Scene, Strip, contact as ct, simulate


def brute_pairs(q, delta):
    n = q.shape[0]
    res = set()
    for j in range(n - 1):
        e = q[j + 1] - q[j]
        for k in range(n):
            if j - 1 <= k <= j + 2:
                continue
            a = np.clip(np.dot(q[k] - q[j], e) / np.dot(e, e), 0, 1)
            if np.linalg.norm(q[k] - q[j] - a * e) < delta:
                res.add((k, j))
    return res


def test_pair_search_matches_brute_force():
    rng = np.random.default_rng(0)
    found_any = False
    for _ in range(6):
        th = np.cumsum(rng.normal(0, 0.4, 80))
        q = np.vstack([[0, 0], np.cumsum(0.05 * np.column_stack([np.cos(th), np.sin(th)]), axis=0)])
        p = ct.find_pairs(q, 0.03, 1000)
        got = {(int(a), int(b)) for a, b in p[:, :2]}
        want = brute_pairs(q, 0.03)
        assert got == want
        found_any |= bool(want)
        # distances and normals are consistent
        for k, j, a, d, nx, nz in p:
            k, j = int(k), int(j)
            c = (1 - a) * q[j] + a * q[j + 1]
            np.testing.assert_allclose(q[k], c + d * np.array([nx, nz]), atol=1e-12)
    assert found_any


def test_self_crossing_detection():
    # a loop that crosses itself: a circle of 1.2 turns
    t = np.linspace(0, 2.4 * math.pi, 121)
    q = np.column_stack([np.cos(t), np.sin(t)])
    assert ct.strip_crosses_itself(q)
    # a spiral never crosses
    r = 1 + 0.1 * t
    q = np.column_stack([r * np.cos(t), r * np.sin(t)])
    assert not ct.strip_crosses_itself(q)


def test_interface_crossing_detection():
    # unit circle arc from angle 0 sweeping +pi (upper half), a segment through its top
    q = np.array([[-0.2, 0.5], [0.2, 1.5], [0.4, 1.6]])
    assert ct.arc_crosses_strip(q, 0.0, 0.0, 1.0, 0.0, math.pi, -5, -5, -1.0, 0.0, 1.0, 0.0, 1e-9)
    # the same segment below, where the arc is absent
    q2 = q * np.array([1.0, -1.0])
    assert not ct.arc_crosses_strip(q2, 0.0, 0.0, 1.0, 0.0, math.pi, -5, -5, -1.0, 0.0, 1.0, 0.0, 1e-9)


def test_drop_that_cannot_be_fitted_stops_the_run_with_an_event():
    # the strip starts closed into a regular polygon, all wet: the contact points coincide
    N, L = 40, 2 * math.pi * 0.5
    R = (L / N) / (2 * math.sin(math.pi / N))
    dpsi = 2 * math.pi / N
    ang = -math.pi / 2 + np.arange(N + 1) * dpsi
    x0 = np.column_stack([R * np.cos(ang), R + R * np.sin(ang)])
    sc = Scene(strip=Strip(L, N), drop=Drop(0.5, L), run=Run(1.0, self_contact=False), initial_x=x0,
               name="closed")
    r = simulate(sc)
    assert not r.completed
    assert any("could not be fitted" in e for e in r.events)
    assert r.t[-1] < 1.0
    assert np.all(np.isfinite(r.x))


def test_contact_impulse_is_inelastic_and_keeps_momentum():
    # two parallel layers 0.03 apart (contact distance 0.05), the upper one moving down onto the lower
    rng = np.random.default_rng(3)
    x = np.linspace(0.0, 1.0, 21)
    q = np.vstack([np.column_stack([x, np.zeros_like(x)]),
                   np.column_stack([x[::-1] + 0.013, np.full_like(x, 0.03)])])
    n = len(q)
    m = rng.uniform(0.5, 1.5, n)
    v = rng.normal(0.0, 0.1, (n, 2))
    v[21:, 1] -= 1.0
    fixed = np.zeros((n, 2), bool)
    delta = 0.05
    pairs = ct.find_pairs(q, delta, 1000)
    pairs = pairs[(pairs[:, 0] >= 21) != (pairs[:, 1] >= 21)]       # only pairs across the two layers
    assert len(pairs) > 10
    ke0 = 0.5 * np.sum(m[:, None] * v ** 2)
    p0 = (m[:, None] * v).sum(axis=0)
    q1, v1 = q.copy(), v.copy()
    ct.apply_pairs(q1, v1, m, pairs, delta, fixed)
    assert 0.5 * np.sum(m[:, None] * v1 ** 2) <= ke0 + 1e-14
    np.testing.assert_allclose((m[:, None] * v1).sum(axis=0), p0, atol=1e-12)
    # the mass-weighted centre does not move under the push-back
    np.testing.assert_allclose((m[:, None] * q1).sum(axis=0), (m[:, None] * q).sum(axis=0), atol=1e-12)
    # one pair alone: pushed exactly to the contact distance, no approaching normal velocity left
    one = pairs[:1]
    q2, v2 = q.copy(), v.copy()
    ct.apply_pairs(q2, v2, m, one, delta, fixed)
    k, j, a, _, nx, nz = one[0]
    k, j = int(k), int(j)
    nrm = np.array([nx, nz])
    c = (1 - a) * q2[j] + a * q2[j + 1]
    assert np.dot(q2[k] - c, nrm) == pytest.approx(delta, abs=1e-12)
    vc = (1 - a) * v2[j] + a * v2[j + 1]
    assert np.dot(v2[k] - vc, nrm) >= -1e-12


def test_contact_pass_leaves_separating_pairs_alone():
    q = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0.3, 0.0], [0.3, 0.04], [0.2, 0.04], [0.1, 0.04]])
    v = np.zeros_like(q)
    v[4:, 1] = 1.0                      # the upper part moves away: no impulse, only the push-back
    m = np.ones(len(q))
    pairs = ct.find_pairs(q, 0.05, 100)
    assert len(pairs)
    v1 = v.copy()
    ct.apply_pairs(q.copy(), v1, m, pairs, 0.05, np.zeros((len(q), 2), bool))
    np.testing.assert_array_equal(v1, v)
