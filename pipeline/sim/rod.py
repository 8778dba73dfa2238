"""Discrete planar elastica: bending energy, its gradient and Hessian.

Nodes ``X`` (shape ``(N+1, 2)``), segments ``e_i = X[i+1] - X[i]`` of length
``ds``, segment angles ``theta_i``.  The turning angle at interior node ``i``
(1 <= i <= N-1) is ``psi_i = angle(e_{i-1}, e_i)`` and the discrete curvature
``kappa_i = psi_i / ds`` (Voronoi length ds), so that

    E_b = sum_i (B / 2) psi_i^2 / ds.

A clamped end (tangent along +x) adds ``B theta_0^2 / ds`` (left) or
``B theta_{N-1}^2 / ds`` (right): the mirror ghost segment
``theta_{-1} = -theta_0`` over the half Voronoi cell, which keeps the scheme
second-order accurate.  Free and pinned ends add nothing (zero moment).

Banded storage follows LAPACK/scipy ``solve_banded``: entry (row, col) of
the matrix lives at ``ab[u + row - col, col]``; coordinate c (0: x, 1: z) of
node k is row ``stride * k + c``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["bending_energy", "bending_gradient", "add_bending_hessian", "turning_angles", "curvature"]


@njit(cache=True)
def _theta_grad(ex, ez):
    n2 = ex * ex + ez * ez
    return -ez / n2, ex / n2


@njit(cache=True)
def _theta_hess(ex, ez):
    n4 = (ex * ex + ez * ez) ** 2
    return 2.0 * ex * ez / n4, (ez * ez - ex * ex) / n4, -2.0 * ex * ez / n4


@njit(cache=True)
def _energy(X, ds, B, clamp_left, clamp_right):
    n = X.shape[0]
    E = 0.0
    w = B / ds
    for i in range(1, n - 1):
        ax, az = X[i, 0] - X[i - 1, 0], X[i, 1] - X[i - 1, 1]
        bx, bz = X[i + 1, 0] - X[i, 0], X[i + 1, 1] - X[i, 1]
        psi = math.atan2(ax * bz - az * bx, ax * bx + az * bz)
        E += 0.5 * w * psi * psi
    if clamp_left:
        psi = math.atan2(X[1, 1] - X[0, 1], X[1, 0] - X[0, 0])
        E += w * psi * psi
    if clamp_right:
        psi = math.atan2(X[n - 1, 1] - X[n - 2, 1], X[n - 1, 0] - X[n - 2, 0])
        E += w * psi * psi
    return E


@njit(cache=True)
def _add_grad(X, ds, B, clamp_left, clamp_right, scale, G):
    n = X.shape[0]
    w = scale * B / ds
    for i in range(1, n - 1):
        ax, az = X[i, 0] - X[i - 1, 0], X[i, 1] - X[i - 1, 1]
        bx, bz = X[i + 1, 0] - X[i, 0], X[i + 1, 1] - X[i, 1]
        psi = math.atan2(ax * bz - az * bx, ax * bx + az * bz)
        gax, gaz = _theta_grad(ax, az)
        gbx, gbz = _theta_grad(bx, bz)
        f = w * psi
        G[i + 1, 0] += f * gbx
        G[i + 1, 1] += f * gbz
        G[i, 0] -= f * (gbx + gax)
        G[i, 1] -= f * (gbz + gaz)
        G[i - 1, 0] += f * gax
        G[i - 1, 1] += f * gaz
    if clamp_left:
        ex, ez = X[1, 0] - X[0, 0], X[1, 1] - X[0, 1]
        psi = math.atan2(ez, ex)
        gx, gz = _theta_grad(ex, ez)
        f = 2.0 * w * psi
        G[1, 0] += f * gx
        G[1, 1] += f * gz
        G[0, 0] -= f * gx
        G[0, 1] -= f * gz
    if clamp_right:
        ex, ez = X[n - 1, 0] - X[n - 2, 0], X[n - 1, 1] - X[n - 2, 1]
        psi = math.atan2(ez, ex)
        gx, gz = _theta_grad(ex, ez)
        f = 2.0 * w * psi
        G[n - 1, 0] += f * gx
        G[n - 1, 1] += f * gz
        G[n - 2, 0] -= f * gx
        G[n - 2, 1] -= f * gz


@njit(cache=True)
def _put(ab, u, stride, ka, ca, kb, cb, v):
    r = stride * ka + ca
    c = stride * kb + cb
    ab[u + r - c, c] += v


@njit(cache=True)
def _add_term_hess(ab, u, stride, nodes, g, H, w, psi):
    """Add w (g g^T + psi H) for one turning angle.

    nodes: 3 node indices (or -1); g: (3, 2) gradient of psi per node;
    H: (3, 3, 3) per node pair the 2x2 Hessian packed as (hxx, hxz, hzz).
    """
    for a in range(3):
        ka = nodes[a]
        if ka < 0:
            continue
        for b in range(3):
            kb = nodes[b]
            if kb < 0:
                continue
            _put(ab, u, stride, ka, 0, kb, 0, w * (g[a, 0] * g[b, 0] + psi * H[a, b, 0]))
            _put(ab, u, stride, ka, 0, kb, 1, w * (g[a, 0] * g[b, 1] + psi * H[a, b, 1]))
            _put(ab, u, stride, ka, 1, kb, 0, w * (g[a, 1] * g[b, 0] + psi * H[a, b, 1]))
            _put(ab, u, stride, ka, 1, kb, 1, w * (g[a, 1] * g[b, 1] + psi * H[a, b, 2]))


@njit(cache=True)
def _add_hess(X, ds, B, clamp_left, clamp_right, scale, ab, u, stride):
    n = X.shape[0]
    w = scale * B / ds
    nodes = np.empty(3, np.int64)
    g = np.zeros((3, 2))
    H = np.zeros((3, 3, 3))
    for i in range(1, n - 1):
        ax, az = X[i, 0] - X[i - 1, 0], X[i, 1] - X[i - 1, 1]
        bx, bz = X[i + 1, 0] - X[i, 0], X[i + 1, 1] - X[i, 1]
        psi = math.atan2(ax * bz - az * bx, ax * bx + az * bz)
        gax, gaz = _theta_grad(ax, az)
        gbx, gbz = _theta_grad(bx, bz)
        hax, haxz, haz = _theta_hess(ax, az)
        hbx, hbxz, hbz = _theta_hess(bx, bz)
        nodes[0], nodes[1], nodes[2] = i - 1, i, i + 1
        g[0, 0], g[0, 1] = gax, gaz
        g[1, 0], g[1, 1] = -gax - gbx, -gaz - gbz
        g[2, 0], g[2, 1] = gbx, gbz
        # psi = theta(b) - theta(a); a = X_i - X_{i-1}, b = X_{i+1} - X_i
        H[:, :, :] = 0.0
        # -theta(a): on (i-1, i) block [[H, -H], [-H, H]] times -1
        for (p, q, sgn) in ((0, 0, -1.0), (0, 1, 1.0), (1, 0, 1.0), (1, 1, -1.0)):
            H[p, q, 0] += sgn * hax
            H[p, q, 1] += sgn * haxz
            H[p, q, 2] += sgn * haz
        for (p, q, sgn) in ((1, 1, 1.0), (1, 2, -1.0), (2, 1, -1.0), (2, 2, 1.0)):
            H[p, q, 0] += sgn * hbx
            H[p, q, 1] += sgn * hbxz
            H[p, q, 2] += sgn * hbz
        _add_term_hess(ab, u, stride, nodes, g, H, w, psi)
    for end in range(2):
        if end == 0 and not clamp_left:
            continue
        if end == 1 and not clamp_right:
            continue
        k0 = 0 if end == 0 else n - 2
        ex, ez = X[k0 + 1, 0] - X[k0, 0], X[k0 + 1, 1] - X[k0, 1]
        psi = math.atan2(ez, ex)
        gx, gz = _theta_grad(ex, ez)
        hx, hxz, hz = _theta_hess(ex, ez)
        nodes[0], nodes[1], nodes[2] = k0, k0 + 1, -1
        g[:, :] = 0.0
        H[:, :, :] = 0.0
        g[0, 0], g[0, 1] = -gx, -gz
        g[1, 0], g[1, 1] = gx, gz
        for (p, q, sgn) in ((0, 0, 1.0), (0, 1, -1.0), (1, 0, -1.0), (1, 1, 1.0)):
            H[p, q, 0] += sgn * hx
            H[p, q, 1] += sgn * hxz
            H[p, q, 2] += sgn * hz
        _add_term_hess(ab, u, stride, nodes, g, H, 2.0 * w, psi)


def bending_energy(X: np.ndarray, ds: float, B: float = 1.0, clamp_left: bool = False,
                   clamp_right: bool = False) -> float:
    """Discrete bending energy (see module doc).

    Parameters
    ----------
    X : ndarray, shape (N+1, 2)
        Node positions (length).
    ds : float
        Segment length (length).
    B : float
        Bending stiffness (energy x length).
    clamp_left, clamp_right : bool
        Clamped end with tangent along +x.
    """
    return float(_energy(np.ascontiguousarray(X, float), float(ds), float(B), bool(clamp_left),
                         bool(clamp_right)))


def bending_gradient(X: np.ndarray, ds: float, B: float = 1.0, clamp_left: bool = False,
                     clamp_right: bool = False) -> np.ndarray:
    """Exact gradient of :func:`bending_energy`, shape (N+1, 2) (minus the bending force)."""
    X = np.ascontiguousarray(X, float)
    G = np.zeros_like(X)
    _add_grad(X, float(ds), float(B), bool(clamp_left), bool(clamp_right), 1.0, G)
    return G


def add_bending_hessian(X: np.ndarray, ds: float, B: float, ab: np.ndarray, u: int, stride: int = 2,
                        scale: float = 1.0, clamp_left: bool = False, clamp_right: bool = False) -> None:
    """Add ``scale`` x the exact Hessian of the bending energy to banded matrix ``ab``.

    ``ab`` has shape (l + u + 1, n_rows) with l, u >= 2 * stride + 1 so the
    two-node reach of the stencil fits; see the module doc for the layout.
    """
    _add_hess(np.ascontiguousarray(X, float), float(ds), float(B), bool(clamp_left), bool(clamp_right),
              float(scale), ab, int(u), int(stride))


def turning_angles(X: np.ndarray) -> np.ndarray:
    """Turning angles psi_i at the interior nodes, shape (N-1,) (radians)."""
    e = np.diff(np.asarray(X, float), axis=0)
    a, b = e[:-1], e[1:]
    return np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1))


def curvature(X: np.ndarray, ds: float) -> np.ndarray:
    """Discrete curvature kappa_i = psi_i / ds at the interior nodes, shape (N-1,)."""
    return turning_angles(X) / ds
