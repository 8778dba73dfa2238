"""Drop geometry (physics.md section 7) and the capillary force as minus the energy gradient."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import ParameterError
from pipeline.sim import drop


def random_strip(rng, N=40, L=4.6, bend=0.15):
    th = np.cumsum(rng.normal(0.0, bend, N))
    e = (L / N) * np.column_stack([np.cos(th), np.sin(th)])
    return np.vstack([[0.0, 0.0], np.cumsum(e, axis=0)]), L / N


def arc_strip(R, N, L):
    """Strip of N segments on a circle of radius R centred at (0, R) (inscribed polygon), bottom at origin."""
    ds = L / N
    dpsi = 2 * math.asin(ds / (2 * R))
    ang = -math.pi / 2 + (np.arange(N + 1) - N / 2) * dpsi
    return np.column_stack([R * np.cos(ang), R + R * np.sin(ang)]), ds, dpsi


def test_cap_relation_reference_values():
    # physics.md section 7
    assert drop.cap_area_ratio(math.pi / 2) == pytest.approx(0.142699, abs=1e-6)
    assert drop.cap_area_ratio(math.pi) == pytest.approx(math.pi / 8, rel=1e-14)
    assert drop.cap_area_ratio(1.5 * math.pi) == pytest.approx(1.428097, abs=1e-6)
    assert drop.cap_area_ratio(1e-9) == pytest.approx(1e-9 / 12, rel=1e-9)


@pytest.mark.parametrize("phi", [1e-10, 1e-4, 0.3, 1.0, math.pi / 2, 3.0, math.pi, 4.0, 5.5, 6.2, 6.28,
                                 2 * math.pi - 1e-7])
def test_phi_solve_inverts_the_cap_relation(phi):
    for sign in (1, -1):
        a = drop.cap_area_ratio(sign * phi)
        got = drop.solve_phi(a * 2.0 ** 2, 2.0)
        assert got == pytest.approx(sign * phi, rel=1e-11, abs=1e-15)


def test_phi_solve_as_the_chord_closes():
    # 2 pi - phi ~ c sqrt(pi / A1) when c -> 0
    for c in (1e-3, 1e-5, 1e-8):
        phi = drop.solve_phi(1.0, c)
        assert (2 * math.pi - phi) == pytest.approx(c * math.sqrt(math.pi), rel=1e-6)
    for c in (1e-12, 1e-200):
        phi = drop.solve_phi(1.0, c)
        assert 2 * math.pi - 1e-10 < phi <= 2 * math.pi
    assert drop.solve_phi(1.0, 0.0) == 2 * math.pi
    assert drop.solve_phi(-1.0, 1e-9) == pytest.approx(-2 * math.pi, abs=1e-8)
    assert drop.solve_phi(0.0, 1.0) == 0.0


def test_semicircular_cap_on_flat_strip():
    R = 0.8
    N, L = 50, 4.0
    X = np.column_stack([np.linspace(0, L, N + 1), np.zeros(N + 1)])
    S1, S2 = 2.0 - R, 2.0 + R            # between nodes (ds = 0.08)
    g = drop.drop_geometry(X, S1, S2, math.pi * R ** 2 / 2)
    assert g.A0 == pytest.approx(0.0, abs=1e-15)
    assert g.phi == pytest.approx(math.pi, rel=1e-12)
    assert g.r == pytest.approx(R, rel=1e-12)
    assert g.lam == pytest.approx(math.pi * R, rel=1e-12)
    assert g.theta1 == pytest.approx(math.pi / 2, rel=1e-12)
    assert g.theta2 == pytest.approx(math.pi / 2, rel=1e-12)
    np.testing.assert_allclose(g.center, [2.0, 0.0], atol=1e-12)
    arc = g.arc(33)
    np.testing.assert_allclose(np.hypot(arc[:, 0] - 2.0, arc[:, 1]), R, rtol=1e-12)
    assert np.all(arc[:, 1] >= -1e-12)       # bulges upwards (to the left of x1 -> x2)


def test_area_between_bent_strip_and_chord():
    R, N, L = 1.0, 60, 4.0
    X, ds, dpsi = arc_strip(R, N, L)
    # wet zone on whole segments j1..j2-1 (S at nodes): A0 is the polygon segment area
    j1, j2 = 10, 50
    m = j2 - j1
    expected = 0.5 * R ** 2 * (m * math.sin(dpsi) - math.sin(m * dpsi))
    g = drop.drop_geometry(X, j1 * ds, j2 * ds, 5.0, ds=ds)
    assert g.A0 == pytest.approx(expected, rel=1e-12)
    assert g.A1 == pytest.approx(5.0 - expected, rel=1e-12)
    # chord and interface angles follow the closed forms of the circle
    assert g.c == pytest.approx(2 * R * math.sin(m * dpsi / 2), rel=1e-12)


def test_full_circle_when_the_contact_points_meet():
    # the whole strip closes into a regular polygon: x(0) = x(L), the cap is a full circle
    N, L = 40, 2 * math.pi * 0.5
    R = (L / N) / (2 * math.sin(math.pi / N))
    X, ds, _ = arc_strip(R, N, L)
    g = drop.drop_geometry(X, 0.0, L, 2.0, ds=ds)
    assert g.c == pytest.approx(0.0, abs=1e-12)
    assert abs(g.phi) == pytest.approx(2 * math.pi, abs=1e-6)
    assert abs(g.r) == pytest.approx(math.sqrt(abs(g.A1) / math.pi), rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_capillary_force_is_minus_the_energy_gradient(seed):
    rng = np.random.default_rng(seed)
    X, ds = random_strip(rng)
    L = ds * (X.shape[0] - 1)
    for _ in range(3):
        S1 = rng.uniform(0.0, 0.4 * L)
        S2 = rng.uniform(0.6 * L, L)
        A = rng.uniform(0.2, 3.0)
        G = drop.capillary_gradient(X, S1, S2, A, ds=ds)
        h = 1e-6
        Gf = np.zeros_like(X)
        for k in range(X.shape[0]):
            for c in range(2):
                Xp, Xm = X.copy(), X.copy()
                Xp[k, c] += h
                Xm[k, c] -= h
                Gf[k, c] = (drop.capillary_energy(Xp, S1, S2, A, ds=ds)
                            - drop.capillary_energy(Xm, S1, S2, A, ds=ds)) / (2 * h)
        assert np.max(np.abs(G - Gf)) <= 1e-6 * np.max(np.abs(Gf))
        # invariance: no net force, no net torque
        assert np.abs(G.sum(axis=0)).max() < 1e-12 * np.abs(G).max() * X.shape[0]
        torque = np.sum(X[:, 0] * G[:, 1] - X[:, 1] * G[:, 0])
        assert abs(torque) < 1e-11 * np.abs(G).max() * X.shape[0]


def test_discrete_forces_match_the_seed_point_forces_on_a_fine_mesh():
    # On a fine mesh, the force on the segment holding S1 approaches f1 (seed eq. 7a):
    # the pressure share on two segments is O(ds).
    R, L = 1.2, 4.0
    for N in (400, 1600):
        X, ds, _ = arc_strip(R, N, L)
        S1, S2 = 0.7 + 0.37 * ds, 3.1 + 0.61 * ds
        F = -drop.capillary_gradient(X, S1, S2, 1.0, ds=ds)
        f1, f2, fp = drop.seed_forces(X, S1, S2, 1.0, ds=ds)
        j1, _ = drop.locate(S1, ds, N)
        j2, _ = drop.locate(S2, ds, N)
        err1 = np.linalg.norm(F[j1] + F[j1 + 1] - f1)
        err2 = np.linalg.norm(F[j2] + F[j2 + 1] - f2)
        assert err1 < 3 * ds and err2 < 3 * ds
        # pressure on an interior wet node: -(1/r) q ds
        k = (j1 + j2) // 2
        t = X[k + 1] - X[k - 1]
        q = np.array([-t[1], t[0]]) / np.linalg.norm(t)
        np.testing.assert_allclose(F[k], fp * q * ds, rtol=1e-3, atol=1e-9)


def test_bad_inputs_are_refused():
    X = np.column_stack([np.linspace(0, 1, 11), np.zeros(11)])
    with pytest.raises(ParameterError, match="wet zone"):
        drop.drop_geometry(X, 0.5, 1.5, 0.1)
    with pytest.raises(ParameterError, match="area"):
        drop.drop_geometry(X, 0.2, 0.8, -1.0)
    with pytest.raises(ParameterError, match="shape"):
        drop.drop_geometry(X[:, :1], 0.2, 0.8, 1.0)
