"""Plane geometry for the renderer: the circular cap of the liquid, offsets, areas.

All functions work in one length unit (mm or px) given by their inputs.
The circular-cap solve follows physics.md section 4: the interface is a
circular arc through the contact points whose cap, together with the region
between the wet strip surface and the chord, holds the prescribed area.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.geometry import shoelace  # noqa: F401  (re-exported: the cap's areas)

TWO_PI = 2.0 * np.pi


def cap_ratio(phi: float | np.ndarray) -> float | np.ndarray:
    """A1 / c**2 of a circular cap of opening angle ``phi`` (rad), odd in phi."""
    phi = np.asarray(phi, dtype=float)
    small = np.abs(phi) < 1e-4
    safe = np.where(small, 1.0, phi)
    big = (safe - np.sin(safe)) / (8.0 * np.sin(safe / 2.0) ** 2)
    out = np.where(small, phi / 12.0 + phi ** 3 / 720.0, big)
    return float(out) if out.ndim == 0 else out


def _ratio(phi: float) -> float:
    """Scalar :func:`cap_ratio`."""
    if abs(phi) < 1e-4:
        return phi / 12.0 + phi ** 3 / 720.0
    s = math.sin(0.5 * phi)
    return (phi - math.sin(phi)) / (8.0 * s * s)


def solve_cap_angle(a1: float, c: float) -> float:
    """Opening angle phi in (-2 pi, 2 pi) of the cap of area ``a1`` on a chord ``c``.

    Bisection on the strictly increasing ``cap_ratio`` down to the float
    resolution; robust for any ratio, including a vanishing chord (phi -> +-2 pi).
    """
    if c <= 0.0:
        return math.copysign(TWO_PI, a1) if a1 != 0 else 0.0
    target = a1 / (c * c)
    lo, hi = -TWO_PI, TWO_PI
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid == lo or mid == hi:
            break
        if _ratio(mid) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class Cap:
    """The liquid region after impact: wet surface polyline closed by a circular arc.

    Attributes
    ----------
    center : ndarray, shape (2,)
        Centre of the interface circle.
    radius : float
        Its radius (> 0).
    phi : float
        Signed opening angle of the cap on the chord (rad); > 0 bulges on the
        left of the direction from the first to the last contact point.
    wet : ndarray, shape (m, 2)
        Wet surface polyline from the left contact point to the right one.
    area : float
        Enclosed area (exact: polygon part + circular segment).
    """

    center: np.ndarray
    radius: float
    phi: float
    wet: np.ndarray
    area: float

    def arc(self, max_step: float) -> np.ndarray:
        """Points of the arc from the right contact point back to the left one.

        Parameters
        ----------
        max_step : float
            Largest angular step times radius (a chord length bound, same unit).

        Returns
        -------
        ndarray, shape (k, 2), first point the right contact point, last the left one.
        """
        p2 = self.wet[-1]
        a2 = np.arctan2(p2[1] - self.center[1], p2[0] - self.center[0])
        n = max(8, int(np.ceil(abs(self.phi) * self.radius / max_step)) + 1)
        u = np.linspace(0.0, self.phi, n)
        pts = self.center + self.radius * np.column_stack([np.cos(a2 + u), np.sin(a2 + u)])
        pts[0] = p2
        pts[-1] = self.wet[0]
        return pts

    def polygon(self, max_step: float) -> np.ndarray:
        """Closed outline (wet polyline then the arc back), shape (m + k - 2, 2)."""
        return np.vstack([self.wet, self.arc(max_step)[1:-1]])

    def centroid(self, max_step: float) -> np.ndarray:
        """Area centroid of the liquid region, shape (2,)."""
        return polygon_centroid(self.polygon(max_step))


def polygon_centroid(points: np.ndarray) -> np.ndarray:
    """Area centroid of a closed polygon, shape (2,)."""
    x, z = points[:, 0], points[:, 1]
    xn, zn = np.roll(x, -1), np.roll(z, -1)
    cross = x * zn - xn * z
    a = 0.5 * cross.sum()
    return np.array([((x + xn) * cross).sum(), ((z + zn) * cross).sum()]) / (6.0 * a)


def build_cap(wet: np.ndarray, area: float) -> Cap:
    """The circular cap through the ends of ``wet`` enclosing ``area`` with it.

    Parameters
    ----------
    wet : ndarray, shape (m, 2)
        Wet surface of the strip from the left contact point (first) to the
        right one (last); the liquid lies on its left (the strip's upper side
        for a strip running in +x).
    area : float
        Liquid area (> 0), same length unit squared.
    """
    wet = np.asarray(wet, dtype=float)
    p1, p2 = wet[0], wet[-1]
    d = p2 - p1
    c = float(np.hypot(d[0], d[1]))
    a0 = shoelace(wet) if len(wet) > 2 else 0.0
    a1 = area - a0
    phi = solve_cap_angle(a1, c)
    if c < 1e-12:
        r = np.sqrt(abs(a1) / np.pi)
        # degenerate chord: a full circle standing on the contact point, above the surface
        n = np.array([0.0, 1.0])
        center = p1 + n * r
        return Cap(center=center, radius=float(r), phi=float(np.copysign(TWO_PI, a1)), wet=wet, area=float(area))
    n = np.array([-d[1], d[0]]) / c
    r_signed = c / (2.0 * np.sin(phi / 2.0))
    center = 0.5 * (p1 + p2) - n * r_signed * np.cos(phi / 2.0)
    cap_area = r_signed ** 2 * (phi - np.sin(phi)) / 2.0
    return Cap(center=center, radius=float(abs(r_signed)), phi=float(phi), wet=wet, area=float(a0 + cap_area))


def offset_curve(xz: np.ndarray, dist: float) -> np.ndarray:
    """Curve offset by ``dist`` along the normal q (tangent turned +90 degrees).

    Parameters
    ----------
    xz : ndarray, shape (n, 2)
        Polyline (centreline nodes), n >= 2.
    dist : float
        Signed offset; > 0 moves to the left of the direction of travel.

    Returns
    -------
    ndarray, shape (n, 2)
    """
    t = np.gradient(xz, axis=0)
    t /= np.hypot(t[:, 0], t[:, 1])[:, None]
    q = np.column_stack([-t[:, 1], t[:, 0]])
    return xz + dist * q
