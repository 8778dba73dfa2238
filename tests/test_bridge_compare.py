"""Shape error between centrelines (definition in docs/bridge.md)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.bridge.compare import align_rigid, resample_polyline, shape_error


def arc(L=10.0, kappa=0.3, n=200):
    s = np.linspace(0, L, n)
    return np.column_stack([np.sin(kappa * s) / kappa, (1 - np.cos(kappa * s)) / kappa])


def rot(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def test_rigid_motion_gives_zero_error():
    a = arc()
    b = arc() @ rot(0.7).T + [3.0, -2.0]
    assert shape_error(a, b, 10.0) < 1e-6
    # without alignment the error is the displacement's size
    assert shape_error(a, a + [0.0, 0.5], 10.0, align=False) == pytest.approx(0.05, rel=1e-9)


def test_kabsch_recovers_rotation_not_reflection():
    a = arc()
    b = a @ rot(-1.1).T
    assert np.max(np.abs(align_rigid(b, a) - a)) < 1e-9
    mirrored = a * [1, -1]
    assert shape_error(a, mirrored, 10.0) > 0.05   # a mirror image is not a rigid motion


def test_resampling_is_independent_of_vertex_spacing():
    s = np.sort(np.random.default_rng(1).uniform(0, 10, 300))
    s = np.concatenate([[0], s, [10]])
    uneven = np.column_stack([s, np.zeros_like(s)])
    r = resample_polyline(uneven, 11)
    assert np.allclose(r[:, 0], np.linspace(0, 10, 11))


def test_known_shape_difference():
    # straight strip vs a small sine bump eps sin(pi s / L), no alignment: RMS = eps / sqrt(2)
    L, n, eps = 10.0, 2001, 0.05
    s = np.linspace(0, L, n)
    flat = np.column_stack([s, np.zeros(n)])
    bump = np.column_stack([s, eps * np.sin(np.pi * s / L)])
    e = shape_error(flat, bump, L, n=n, align=False)
    assert e == pytest.approx(eps / np.sqrt(2) / L, rel=1e-3)
    # open vs closed circle of the same length: error of order the strip's size
    assert shape_error(flat, arc(L, kappa=2 * np.pi / L), L) > 0.1
