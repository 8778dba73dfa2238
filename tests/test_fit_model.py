"""Spreading law model and its closed-form linear solution (pipeline.fit.model)."""

from __future__ import annotations

import numpy as np

from pipeline.fit.model import regressor, solve_linear, spreading_model, weber_number


def test_weber_number_matches_definition():
    # rho U^2 R / gamma with R converted from mm to m
    assert np.isclose(weber_number(2.0, 1.5, 1000.0, 0.07), 1000.0 * 1.5 ** 2 * 2e-3 / 0.07)


def test_closed_form_equals_generic_weighted_lstsq():
    rng = np.random.default_rng(3)
    N, K = 40, 3
    s = np.repeat(np.arange(K), N // K + 1)[:N]
    R = rng.uniform(1, 2, N)
    We = rng.uniform(1, 100, N)
    y = rng.uniform(2, 8, N)
    w = rng.uniform(0.5, 3, N)
    for n in (0.4, 0.5, 0.73):
        x = regressor(R, We, n)
        X = np.zeros((N, K + 1))
        X[np.arange(N), s] = 1
        X[:, K] = x
        sw = np.sqrt(w)
        beta, *_ = np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)
        sol = solve_linear(x, y, w, s, K)
        assert np.allclose(sol.params()[0], beta, rtol=1e-12, atol=1e-12)
        r = y - X @ beta
        assert np.isclose(sol.rss[0], np.sum(w * r * r), rtol=1e-10)
        cov = np.linalg.inv(X.T @ (X * w[:, None]))
        assert np.allclose(sol.cov_unscaled(0), cov, rtol=1e-9, atol=1e-14)
        assert np.allclose(sol.var_unscaled()[0], np.diag(cov), rtol=1e-9)


def test_batched_exponents_equal_one_at_a_time():
    rng = np.random.default_rng(4)
    N, K = 25, 2
    s = rng.integers(0, K, N)
    R, We, y, w = rng.uniform(1, 2, N), rng.uniform(1, 50, N), rng.uniform(2, 8, N), np.ones(N)
    ns = np.array([0.3, 0.5, 0.9])
    batch = solve_linear(regressor(R, We, ns), y, w, s, K)
    for g, n in enumerate(ns):
        one = solve_linear(regressor(R, We, n), y, w, s, K)
        assert np.allclose(batch.params()[g], one.params()[0], rtol=1e-13)
        assert np.isclose(batch.rss[g], one.rss[0], rtol=1e-12)


def test_noise_free_data_are_reproduced_exactly():
    R = np.array([1.2, 1.2, 1.2, 1.8, 1.8, 1.8])
    We = np.array([5.0, 20.0, 80.0, 3.0, 30.0, 90.0])
    s = np.array([0, 0, 0, 1, 1, 1])
    d0 = np.array([2.0, 3.5])
    y = spreading_model(R, We, d0[s], 0.41, 0.5)
    sol = solve_linear(regressor(R, We, 0.5), y, np.ones(6), s, 2)
    assert np.allclose(sol.delta0[0], d0, rtol=1e-12) and np.isclose(sol.prefactor[0], 0.41, rtol=1e-12)
    assert sol.rss[0] < 1e-20
