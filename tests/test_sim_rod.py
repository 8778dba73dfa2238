"""Discrete bending energy: exact derivatives and second-order consistency."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.sim import rod


def random_strip(rng, N=30, L=3.0, bend=0.2):
    th = np.cumsum(rng.normal(0.0, bend, N))
    e = (L / N) * np.column_stack([np.cos(th), np.sin(th)])
    return np.vstack([[0.0, 0.0], np.cumsum(e, axis=0)]), L / N


@pytest.mark.parametrize("ends", [(False, False), (True, False), (True, True)])
def test_gradient_and_hessian_match_finite_differences(ends):
    rng = np.random.default_rng(5)
    X, ds = random_strip(rng)
    cl, cr = ends
    G = rod.bending_gradient(X, ds, 1.3, cl, cr)
    n = X.size
    u = 5
    ab = np.zeros((2 * u + 1, n))
    rod.add_bending_hessian(X, ds, 1.3, ab, u, stride=2, clamp_left=cl, clamp_right=cr)
    H = np.zeros((n, n))
    for i in range(n):
        for j in range(max(0, i - u), min(n, i + u + 1)):
            H[i, j] = ab[u + i - j, j]
    h = 1e-6
    Gf = np.zeros(n)
    Hf = np.zeros((n, n))
    for k in range(n):
        Xp, Xm = X.ravel().copy(), X.ravel().copy()
        Xp[k] += h
        Xm[k] -= h
        Gf[k] = (rod.bending_energy(Xp.reshape(-1, 2), ds, 1.3, cl, cr)
                 - rod.bending_energy(Xm.reshape(-1, 2), ds, 1.3, cl, cr)) / (2 * h)
        Hf[:, k] = (rod.bending_gradient(Xp.reshape(-1, 2), ds, 1.3, cl, cr)
                    - rod.bending_gradient(Xm.reshape(-1, 2), ds, 1.3, cl, cr)).ravel() / (2 * h)
    assert np.max(np.abs(G.ravel() - Gf)) < 1e-7 * np.max(np.abs(Gf))
    assert np.max(np.abs(H - Hf)) < 1e-6 * np.max(np.abs(Hf))
    assert np.max(np.abs(H - H.T)) < 1e-9 * np.max(np.abs(H))


def test_rigid_motions_cost_nothing():
    rng = np.random.default_rng(2)
    X, ds = random_strip(rng)
    E = rod.bending_energy(X, ds)
    c, s = math.cos(0.7), math.sin(0.7)
    Y = X @ np.array([[c, s], [-s, c]]) + np.array([3.0, -1.0])
    assert rod.bending_energy(Y, ds) == pytest.approx(E, rel=1e-12)
    G = rod.bending_gradient(X, ds)
    assert np.abs(G.sum(axis=0)).max() < 1e-10 * np.abs(G).max()


def test_circle_energy_converges_at_second_order():
    # arc of radius R, length L: E = B L / (2 R^2)
    R, L = 0.7, 3.0
    errs = []
    for N in (10, 20, 40, 80):
        ds = L / N
        dpsi = 2 * math.asin(ds / (2 * R))
        ang = np.arange(N + 1) * dpsi
        X = np.column_stack([R * np.sin(ang), R * (1 - np.cos(ang))])
        # free ends: the discrete energy covers the N - 1 interior Voronoi cells, length L - ds
        E = rod.bending_energy(X, ds)
        errs.append(abs(E - (L - ds) / (2 * R ** 2)) / (L / (2 * R ** 2)))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 1.8), orders


def test_curvature_of_a_polygon_on_a_circle():
    R, N, L = 2.0, 50, 4.0
    ds = L / N
    dpsi = 2 * math.asin(ds / (2 * R))
    ang = np.arange(N + 1) * dpsi
    X = np.column_stack([R * np.sin(ang), R * (1 - np.cos(ang))])
    np.testing.assert_allclose(rod.curvature(X, ds), 1 / R, rtol=1e-3)
