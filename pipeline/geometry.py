"""Plane-curve geometry shared by the stages (imports no stage).

One definition of "encapsulated" for the simulator, the tracker and the
bridge: the angle swept by the wet part of the strip (from the contact point
x(S1) through the wet nodes to x(S2)) around the centroid of the liquid
region, over 2 pi, clipped to [0, 1]; encapsulated when it is at least
:data:`ENCAPSULATION_THRESHOLD`.  A flat strip under a drop gives about 0.5
(the wet strip is seen under half a turn), a strip closed around the drop 1.
"""

from __future__ import annotations

import math

import numpy as np

#: encapsulated when the wet strip sweeps at least this fraction of a turn around the liquid
ENCAPSULATION_THRESHOLD = 0.75


def angle_swept(q: np.ndarray, center) -> float:
    """Total signed angle swept by a polyline as seen from a point.

    Parameters
    ----------
    q : ndarray, shape (m, 2)
        Polyline vertices (any length unit).
    center : array-like, shape (2,)
        The point, same unit.

    Returns
    -------
    float
        Sum of the signed angles between consecutive vertices seen from
        ``center``, radians (counter-clockwise positive in the (x, z) frame).
    """
    d = np.asarray(q, dtype=float) - np.asarray(center, dtype=float)
    a, b = d[:-1], d[1:]
    return float(np.sum(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1))))


def _locate(S: float, ds: float, nseg: int) -> tuple[int, float]:
    j = int(math.floor(S / ds))
    j = min(max(j, 0), nseg - 1)
    return j, S / ds - j


def wet_polyline(q: np.ndarray, s1: float, s2: float, ds: float | None = None,
                 s_nodes: np.ndarray | None = None) -> np.ndarray:
    """The part of a polyline between two arc lengths, its ends interpolated.

    Parameters
    ----------
    q : ndarray, shape (N+1, 2)
        Strip nodes, ordered from s = 0.
    s1, s2 : float
        Arc lengths of the ends (contact lines), s1 < s2, same unit as ``q``.
    ds : float, optional
        Equal segment length: node k sits at s = k ds (the simulator's
        convention; ``j = min(floor(S / ds), N - 1)``, ``a = S / ds - j``).
        Default: the polyline's mean segment length.
    s_nodes : ndarray, shape (N+1,), optional
        Arc length of every node (increasing); when given it is used instead
        of ``ds`` (unevenly spaced nodes, e.g. a tracked centreline).

    Returns
    -------
    ndarray, shape (k, 2)
        ``x(s1)``, the nodes strictly after s1 up to s2, ``x(s2)``.
    """
    q = np.asarray(q, dtype=float)
    nseg = q.shape[0] - 1
    if s_nodes is not None:
        s = np.asarray(s_nodes, dtype=float)
        j1 = int(np.clip(np.searchsorted(s, s1, side="right") - 1, 0, nseg - 1))
        j2 = int(np.clip(np.searchsorted(s, s2, side="right") - 1, 0, nseg - 1))
        a1 = (s1 - s[j1]) / (s[j1 + 1] - s[j1])
        a2 = (s2 - s[j2]) / (s[j2 + 1] - s[j2])
    else:
        if ds is None:
            ds = float(np.sum(np.hypot(*np.diff(q, axis=0).T))) / nseg
        j1, a1 = _locate(float(s1), float(ds), nseg)
        j2, a2 = _locate(float(s2), float(ds), nseg)
    x1 = (1.0 - a1) * q[j1] + a1 * q[j1 + 1]
    x2 = (1.0 - a2) * q[j2] + a2 * q[j2 + 1]
    return np.vstack([x1[None], q[j1 + 1:j2 + 1], x2[None]])


def encapsulation_of(wet: np.ndarray, center) -> float:
    """Encapsulation of a wet polyline around the liquid's centroid.

    Parameters
    ----------
    wet : ndarray, shape (k, 2)
        The wet part of the strip, from one contact line to the other.
    center : array-like, shape (2,)
        Centroid of the liquid region.

    Returns
    -------
    float
        ``|angle swept| / (2 pi)`` clipped to [0, 1].
    """
    return float(min(1.0, abs(angle_swept(wet, center)) / (2 * math.pi)))


def shoelace(points: np.ndarray) -> float:
    """Signed area of a closed polygon (counter-clockwise positive in (x, z)).

    Parameters
    ----------
    points : ndarray, shape (n, 2)
        Vertices; the polygon is closed from the last vertex to the first.
    """
    x, z = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(z, -1)) - np.dot(np.roll(x, -1), z))


def polygon_centroid(p: np.ndarray) -> np.ndarray:
    """Area centroid of a closed polygon (shoelace), shape (2,).

    Parameters
    ----------
    p : ndarray, shape (m, 2)
        Vertices in order (the last joins the first).

    Returns
    -------
    ndarray, shape (2,)
        Centroid; the vertices' mean for a degenerate (zero-area) polygon.
    """
    p = np.asarray(p, dtype=float)
    x, z = p[:, 0], p[:, 1]
    xn, zn = np.roll(x, -1), np.roll(z, -1)
    cr = x * zn - xn * z
    a = 0.5 * cr.sum()
    if abs(a) < 1e-14 * max(1.0, float(np.ptp(p)) ** 2):
        return p.mean(axis=0)
    return np.array([((x + xn) * cr).sum() / (6 * a), ((z + zn) * cr).sum() / (6 * a)])


def classify(enc: float) -> str:
    """'encapsulated' when ``enc >= ENCAPSULATION_THRESHOLD``, else 'open'."""
    return "encapsulated" if enc >= ENCAPSULATION_THRESHOLD else "open"


__all__ = ["ENCAPSULATION_THRESHOLD", "angle_swept", "wet_polyline", "encapsulation_of", "polygon_centroid", "classify"]
