"""Quasi-static drop on a discrete strip: geometry, capillary energy and its gradient.

The strip is a polyline of ``N + 1`` nodes ``X`` (shape ``(N+1, 2)``, columns
x and z, lengths in l_ec) with equal segments ``ds = L / N``.  The wet zone is
``S1 <= S <= S2`` (arc lengths, anywhere along the strip, generally between
nodes).  The contact points are interpolated linearly on their segment::

    j = min(floor(S / ds), N - 1),  a = S / ds - j,  x(S) = (1 - a) X[j] + a X[j+1]

The liquid region is bounded by the wet strip (``x1``, the nodes strictly
inside, ``x2``) and a circular arc from ``x2`` back to ``x1``
(physics.md section 4):

* ``A0``: signed (shoelace) area of the polygon ``x1, wet nodes, x2`` closed by
  the chord; positive when the strip bends away from the cap side (a drop
  sitting on a strip that curls up around it).
* ``A1 = A - A0``: area of the cap over the chord, positive when the cap
  bulges to the left of ``x1 -> x2`` (upwards for a flat strip, left to right).
* ``phi``: cap angle, from ``A1 / c^2 = (phi - sin phi) / (8 sin^2(phi/2))``;
  signed like ``A1``, in ``(-2 pi, 2 pi)``.
* ``r = c / (2 sin(phi/2))`` (signed like phi), ``lambda = phi r >= 0``.

The capillary energy is ``gamma_hat * lambda`` (``gamma_hat = 1`` in the
dimensionless units); its exact gradient with respect to the nodes follows
from ``d lambda / d c = cos(phi/2)`` and ``d lambda / d A1 = 1 / r`` (the
Laplace law) and is the discrete capillary force (minus the gradient).

Everything here is dimension-agnostic: pass lengths in any unit, areas in the
same unit squared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from pipeline.errors import ParameterError

TWO_PI = 2.0 * math.pi

__all__ = [
    "cap_area_ratio", "solve_phi", "locate", "DropGeometry", "drop_geometry", "drop_shape",
    "capillary_energy", "capillary_gradient", "seed_forces", "liquid_centroid",
]


# ---------------------------------------------------------------------------
# the cap relation A1 / c^2 = F(phi)
# ---------------------------------------------------------------------------

@njit(cache=True)
def _phi_minus_sin(phi: float) -> float:
    """phi - sin(phi) without cancellation for small phi."""
    if abs(phi) < 0.05:
        p2 = phi * phi
        return phi * p2 / 6.0 * (1.0 - p2 / 20.0 * (1.0 - p2 / 42.0 * (1.0 - p2 / 72.0)))
    return phi - math.sin(phi)


@njit(cache=True)
def _cap_ratio(phi: float) -> float:
    """F(phi) = (phi - sin phi) / (8 sin^2(phi / 2)), odd, increasing on (-2pi, 2pi)."""
    if phi == 0.0:
        return 0.0
    s = math.sin(0.5 * phi)
    return _phi_minus_sin(phi) / (8.0 * s * s)


@njit(cache=True)
def _solve_phi_pos(a: float) -> float:
    """Root phi in [0, 2pi) of F(phi) = a for a >= 0 (a may be inf -> 2pi).

    Small a: phi ~ 12 a.  Large a: phi = 2 pi - 2 e with e ~ sqrt(pi / (4 a)).
    Safeguarded Newton on log F in the variable phi (phi <= pi) or e (phi > pi),
    so that 2 pi - phi keeps full relative precision as c -> 0.
    """
    if a <= 0.0:
        return 0.0
    if not (a < 1e300):
        return TWO_PI
    if a <= math.pi / 8.0:
        # variable phi in (0, pi]
        if a < 1e-6:
            # series: F = phi/12 + phi^3/360 + ...  -> phi = 12 a (1 - 4.8 a^2)
            return 12.0 * a * (1.0 - 4.8 * a * a)
        lo, hi = 0.0, math.pi
        phi = min(12.0 * a, math.pi)
        for _ in range(100):
            f = math.log(_cap_ratio(phi)) - math.log(a)
            if f > 0.0:
                hi = phi
            else:
                lo = phi
            # d log F / d phi = (1 - cos phi)/(phi - sin phi) - cot(phi/2)
            d = (1.0 - math.cos(phi)) / _phi_minus_sin(phi) - math.cos(0.5 * phi) / math.sin(0.5 * phi)
            new = phi - f / d if d > 0.0 else 0.5 * (lo + hi)
            if not (lo < new < hi):
                new = 0.5 * (lo + hi)
            if abs(new - phi) <= 1e-15 * max(1.0, phi):
                return new
            phi = new
            if hi - lo < 1e-15:
                break
        return phi
    # variable e = pi - phi/2 in (0, pi/2)
    lo, hi = 0.0, 0.5 * math.pi
    e = min(math.sqrt(math.pi / (4.0 * a)), 0.5 * math.pi)
    la = math.log(a)
    for _ in range(200):
        s = math.sin(e)
        g = TWO_PI - 2.0 * e + math.sin(2.0 * e)          # phi - sin phi
        f = math.log(g) - math.log(8.0 * s * s) - la       # decreasing in e
        if f > 0.0:
            lo = e
        else:
            hi = e
        d = (-2.0 + 2.0 * math.cos(2.0 * e)) / g - 2.0 * math.cos(e) / s
        new = e - f / d if d < 0.0 else 0.5 * (lo + hi)
        if not (lo < new < hi):
            new = 0.5 * (lo + hi)
        if abs(new - e) <= 1e-16 * e:
            e = new
            break
        e = new
        if hi - lo <= 1e-17 * hi:
            break
    return TWO_PI - 2.0 * e


@njit(cache=True)
def _cap(A1: float, c: float):
    """(phi, r, lam, dlam_dc, dlam_dA1) of the cap of area A1 on a chord c.

    r is signed like phi; r = 0 only for a degenerate cap (c = 0 and A1 = 0).
    """
    if c <= 0.0:
        if A1 == 0.0:
            return 0.0, 0.0, 0.0, 1.0, 0.0
        phi = TWO_PI if A1 > 0.0 else -TWO_PI
        r = math.copysign(math.sqrt(abs(A1) / math.pi), A1)
        return phi, r, phi * r, -1.0, 1.0 / r
    a = (abs(A1) / c) / c
    phi = _solve_phi_pos(a)
    if A1 < 0.0:
        phi = -phi
    if phi == 0.0:
        return 0.0, math.inf, c, 1.0, 0.0
    if abs(phi) <= math.pi:
        r = c / (2.0 * math.sin(0.5 * phi))
    else:
        r = math.copysign(math.sqrt(2.0 * abs(A1) / abs(_phi_minus_sin(phi))), phi)
    lam = phi * r
    return phi, r, lam, math.cos(0.5 * phi), 1.0 / r


def cap_area_ratio(phi):
    """The cap relation F(phi) = (phi - sin phi) / (8 sin^2(phi/2)).

    Parameters
    ----------
    phi : float or ndarray
        Cap angle(s), radians, in (-2 pi, 2 pi).

    Returns
    -------
    float or ndarray
        A1 / c^2 (dimensionless).
    """
    phi_arr = np.asarray(phi, dtype=float)
    out = np.array([_cap_ratio(float(p)) for p in phi_arr.ravel()]).reshape(phi_arr.shape)
    return float(out) if out.ndim == 0 else out


def solve_phi(A1: float, c: float) -> float:
    """Cap angle phi (radians, in (-2 pi, 2 pi)) of a cap of signed area A1 on a chord c.

    Robust on the whole range: A1 / c^2 from 0 to infinity (c -> 0 gives
    phi -> +-2 pi), negative A1 gives negative phi.

    Parameters
    ----------
    A1 : float
        Signed cap area (length^2).
    c : float
        Chord length (length), >= 0.
    """
    if not (math.isfinite(A1) and math.isfinite(c)) or c < 0:
        raise ParameterError(f"cap needs a finite area and a chord >= 0, got A1={A1!r}, c={c!r}")
    return float(_cap(float(A1), float(c))[0])


# ---------------------------------------------------------------------------
# the wet zone on a polyline
# ---------------------------------------------------------------------------

@njit(cache=True)
def _locate(S: float, ds: float, nseg: int):
    j = int(math.floor(S / ds))
    if j > nseg - 1:
        j = nseg - 1
    if j < 0:
        j = 0
    return j, S / ds - j


def locate(S: float, ds: float, nseg: int) -> tuple[int, float]:
    """Segment index j and fraction a in [0, 1] of arc length S (see module doc)."""
    j, a = _locate(float(S), float(ds), int(nseg))
    return int(j), float(a)


@njit(cache=True)
def _geom(X, ds, S1, S2, A):
    """Core geometry.  Returns a tuple of scalars (see DropGeometry)."""
    nseg = X.shape[0] - 1
    j1, a1 = _locate(S1, ds, nseg)
    j2, a2 = _locate(S2, ds, nseg)
    x1x = (1.0 - a1) * X[j1, 0] + a1 * X[j1 + 1, 0]
    x1z = (1.0 - a1) * X[j1, 1] + a1 * X[j1 + 1, 1]
    x2x = (1.0 - a2) * X[j2, 0] + a2 * X[j2 + 1, 0]
    x2z = (1.0 - a2) * X[j2, 1] + a2 * X[j2 + 1, 1]
    # shoelace over x1, X[j1+1..j2], x2, closed by the chord
    A0 = 0.0
    px, pz = x1x, x1z
    for k in range(j1 + 1, j2 + 1):
        A0 += px * X[k, 1] - X[k, 0] * pz
        px, pz = X[k, 0], X[k, 1]
    A0 += px * x2z - x2x * pz
    A0 += x2x * x1z - x1x * x2z
    A0 *= 0.5
    cx, cz = x2x - x1x, x2z - x1z
    c = math.sqrt(cx * cx + cz * cz)
    A1 = A - A0
    phi, r, lam, dldc, dldA1 = _cap(A1, c)
    return j1, a1, j2, a2, x1x, x1z, x2x, x2z, A0, A1, c, phi, r, lam, dldc, dldA1


@njit(cache=True)
def _energy(X, ds, S1, S2, A):
    return _geom(X, ds, S1, S2, A)[13]


@njit(cache=True)
def _add_gradient(X, ds, S1, S2, A, scale, G):
    """G += scale * d lambda / dX (G shape (N+1, 2)).  Returns lambda."""
    j1, a1, j2, a2, x1x, x1z, x2x, x2z, A0, A1, c, phi, r, lam, dldc, dldA1 = _geom(X, ds, S1, S2, A)
    # d lambda = dldc dc - dldA1 dA0
    w = -dldA1 * 0.5 * scale
    # polygon P: x1, X[j1+1..j2], x2 (cyclic).  dA0/dP_k = 0.5 (z_{k+1} - z_{k-1}, x_{k-1} - x_{k+1})
    # interior nodes
    for k in range(j1 + 1, j2 + 1):
        if k == j1 + 1:
            prx, prz = x1x, x1z
        else:
            prx, prz = X[k - 1, 0], X[k - 1, 1]
        if k == j2:
            nxx, nxz = x2x, x2z
        else:
            nxx, nxz = X[k + 1, 0], X[k + 1, 1]
        G[k, 0] += w * (nxz - prz)
        G[k, 1] += w * (prx - nxx)
    # x1: previous is x2, next is first wet node (or x2)
    if j2 >= j1 + 1:
        n1x, n1z = X[j1 + 1, 0], X[j1 + 1, 1]
        p2x, p2z = X[j2, 0], X[j2, 1]
    else:
        n1x, n1z = x2x, x2z
        p2x, p2z = x1x, x1z
    g1x = w * (n1z - x2z)
    g1z = w * (x2x - n1x)
    g2x = w * (x1z - p2z)
    g2z = w * (p2x - x1x)
    if c > 0.0:
        ux, uz = (x2x - x1x) / c, (x2z - x1z) / c
        g1x -= scale * dldc * ux
        g1z -= scale * dldc * uz
        g2x += scale * dldc * ux
        g2z += scale * dldc * uz
    G[j1, 0] += (1.0 - a1) * g1x
    G[j1, 1] += (1.0 - a1) * g1z
    G[j1 + 1, 0] += a1 * g1x
    G[j1 + 1, 1] += a1 * g1z
    G[j2, 0] += (1.0 - a2) * g2x
    G[j2, 1] += (1.0 - a2) * g2z
    G[j2 + 1, 0] += a2 * g2x
    G[j2 + 1, 1] += a2 * g2z
    return lam


def _check(X, S1, S2, A, ds=None):
    X = np.ascontiguousarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != 2 or X.shape[0] < 2:
        raise ParameterError(f"strip nodes must have shape (N+1, 2) with N >= 1, got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ParameterError("strip nodes contain non-finite values")
    nseg = X.shape[0] - 1
    if ds is None:
        ds = float(np.sum(np.hypot(*np.diff(X, axis=0).T))) / nseg
    L = ds * nseg
    if not (0.0 <= S1 < S2 <= L * (1 + 1e-9)):
        raise ParameterError(f"wet zone [S1, S2] = [{S1}, {S2}] must satisfy 0 <= S1 < S2 <= L = {L}")
    if not (math.isfinite(A) and A >= 0):
        raise ParameterError(f"drop area must be finite and >= 0, got {A}")
    return X, float(ds)


@dataclass(frozen=True)
class DropGeometry:
    """The quasi-static drop on a strip (lengths in the strip's unit).

    Attributes
    ----------
    A0, A1 : float
        Signed area between wet strip and chord; cap area ``A - A0``.
    c : float
        Chord length |x1 x2|.
    phi : float
        Cap angle (radians), signed like A1, in [-2 pi, 2 pi].
    r : float
        Signed interface radius (inf for a flat interface).
    lam : float
        Interface length lambda = phi r.
    theta1, theta2 : float
        Interface angles at x1, x2 in the local frames (t, q) (seed's definition).
    x1, x2 : ndarray, shape (2,)
        Contact points.
    t1, t2 : ndarray, shape (2,)
        Unit tangents of the strip at the contact points (their segments).
    center : ndarray, shape (2,)
        Centre of the interface circle (NaN for a flat interface).
    """

    A0: float
    A1: float
    c: float
    phi: float
    r: float
    lam: float
    theta1: float
    theta2: float
    x1: np.ndarray
    x2: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    center: np.ndarray

    def arc(self, n: int = 64) -> np.ndarray:
        """Points of the liquid-air interface from x2 back to x1, shape (n, 2)."""
        if not math.isfinite(self.r) or self.phi == 0.0:
            return np.linspace(self.x2, self.x1, n)
        a2 = math.atan2(self.x2[1] - self.center[1], self.x2[0] - self.center[0])
        ang = a2 + np.linspace(0.0, self.phi, n)
        R = abs(self.r)
        pts = self.center + R * np.column_stack([np.cos(ang), np.sin(ang)])
        pts[0], pts[-1] = self.x2, self.x1
        return pts


def _angle(a, b) -> float:
    """Signed angle from vector a to vector b, radians in (-pi, pi]."""
    return math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])


def drop_geometry(X, S1: float, S2: float, A: float, ds: float | None = None) -> DropGeometry:
    """Geometry of the drop on the strip polyline X (see module doc).

    Parameters
    ----------
    X : ndarray, shape (N+1, 2)
        Strip nodes (x, z), equal segments.
    S1, S2 : float
        Arc lengths of the contact points, 0 <= S1 < S2 <= L.
    A : float
        Liquid area (length^2), >= 0.
    """
    X, ds = _check(X, S1, S2, A, ds)
    (j1, a1, j2, a2, x1x, x1z, x2x, x2z, A0, A1, c, phi, r, lam, _, _) = _geom(X, ds, float(S1), float(S2),
                                                                              float(A))
    x1, x2 = np.array([x1x, x1z]), np.array([x2x, x2z])
    e1 = X[j1 + 1] - X[j1]
    e2 = X[j2 + 1] - X[j2]
    t1, t2 = e1 / np.linalg.norm(e1), e2 / np.linalg.norm(e2)
    d = x2 - x1
    if c > 0:
        th1 = 0.5 * phi + _angle(t1, d)
        th2 = 0.5 * phi + _angle(-d, -t2)
        n = np.array([-d[1], d[0]]) / c
        center = 0.5 * (x1 + x2) - n * r * math.cos(0.5 * phi) if math.isfinite(r) else np.full(2, np.nan)
    else:
        th1 = th2 = math.nan
        # the cap is a full circle through x1; its centre lies along the normal of the strip
        q1 = np.array([-t1[1], t1[0]])
        center = x1 + q1 * abs(r)
    return DropGeometry(A0=float(A0), A1=float(A1), c=float(c), phi=float(phi), r=float(r), lam=float(lam),
                        theta1=float(th1), theta2=float(th2), x1=x1, x2=x2, t1=t1, t2=t2, center=center)


def drop_shape(X, S1: float, S2: float, A: float, ds: float | None = None) -> DropGeometry:
    """The interface arc for rendering: same as :func:`drop_geometry` (use ``.center``, ``.r``,
    ``.phi`` and ``.arc(n)``)."""
    return drop_geometry(X, S1, S2, A, ds)


def capillary_energy(X, S1: float, S2: float, A: float, gamma: float = 1.0, ds: float | None = None) -> float:
    """Capillary energy gamma * lambda of the drop on strip X (shape (N+1, 2))."""
    X, ds = _check(X, S1, S2, A, ds)
    return float(gamma * _energy(X, ds, float(S1), float(S2), float(A)))


def capillary_gradient(X, S1: float, S2: float, A: float, gamma: float = 1.0, ds: float | None = None) -> np.ndarray:
    """Exact gradient of gamma * lambda w.r.t. the nodes at fixed A, shape (N+1, 2).

    Minus this is the discrete capillary force on each node (the point forces
    f1, f2 distributed on the nodes of their segments, plus the pressure).
    """
    X, ds = _check(X, S1, S2, A, ds)
    G = np.zeros_like(X)
    _add_gradient(X, ds, float(S1), float(S2), float(A), float(gamma), G)
    return G


def seed_forces(X, S1: float, S2: float, A: float, gamma: float = 1.0, ds: float | None = None):
    """The seed's continuum capillary forces (eqs. 7a, 7b, 8) on the discrete strip.

    Returns
    -------
    f1, f2 : ndarray, shape (2,)
        Point forces at S1 and S2.
    fp_over_q : float
        Pressure force per unit length is ``fp_over_q * q`` (= -gamma / r).
    """
    g = drop_geometry(X, S1, S2, A, ds)
    q1 = np.array([-g.t1[1], g.t1[0]])
    q2 = np.array([-g.t2[1], g.t2[0]])
    f1 = gamma * (g.t1 * math.cos(g.theta1) + q1 * math.sin(g.theta1))
    f2 = gamma * (-g.t2 * math.cos(g.theta2) + q2 * math.sin(g.theta2))
    return f1, f2, -gamma / g.r


def liquid_centroid(X, S1: float, S2: float, A: float, n_arc: int = 65, ds: float | None = None) -> np.ndarray:
    """Centroid of the liquid region (wet strip + interface arc), shape (2,)."""
    g = drop_geometry(X, S1, S2, A, ds)
    X, ds = _check(X, S1, S2, A, ds)
    nseg = X.shape[0] - 1
    j1, _ = locate(S1, ds, nseg)
    j2, _ = locate(S2, ds, nseg)
    P = np.vstack([g.x1[None], X[j1 + 1:j2 + 1], g.arc(n_arc)[:-1]])
    x, z = P[:, 0], P[:, 1]
    xn, zn = np.roll(x, -1), np.roll(z, -1)
    cr = x * zn - xn * z
    a = 0.5 * cr.sum()
    if abs(a) < 1e-14:
        return P.mean(axis=0)
    return np.array([((x + xn) * cr).sum() / (6 * a), ((z + zn) * cr).sum() / (6 * a)])
