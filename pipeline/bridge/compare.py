"""Observed against predicted: centreline resampling, alignment, shape error.

Shape error (docs/bridge.md): both centrelines are resampled at the same
fractions of their own arc length, s / s_end in [0, 1] (``n`` points); the
predicted one is moved onto the observed one by the rigid motion (rotation
and translation, no reflection, no scaling) that minimises the summed squared
distance (Kabsch); the error is the RMS distance between matching points
divided by the strip length L.
"""

from __future__ import annotations

import numpy as np

from pipeline.errors import MeasurementError


def resample_polyline(xz: np.ndarray, n: int = 101) -> np.ndarray:
    """Points at evenly spaced fractions of a polyline's arc length.

    Parameters
    ----------
    xz : ndarray, shape (m, 2)
        Vertices (x, z), any length unit, ordered from s = 0.
    n : int
        Number of output points.

    Returns
    -------
    ndarray, shape (n, 2)
        Points at s = k / (n - 1) * s_end, k = 0 .. n - 1 (same unit).
    """
    xz = np.asarray(xz, dtype=float)
    if xz.ndim != 2 or xz.shape[1] != 2 or len(xz) < 2:
        raise MeasurementError(f"a centreline needs at least 2 points (x, z), got shape {xz.shape}")
    good = np.all(np.isfinite(xz), axis=1)
    xz = xz[good]
    if len(xz) < 2:
        raise MeasurementError("the centreline has fewer than 2 finite points")
    seg = np.hypot(*np.diff(xz, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        raise MeasurementError("the centreline has zero length")
    u = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(u, s, xz[:, 0]), np.interp(u, s, xz[:, 1])])


def align_rigid(moving: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """Rotate and translate ``moving`` onto ``fixed`` (Kabsch, proper rotation only).

    Parameters
    ----------
    moving, fixed : ndarray, shape (n, 2)
        Matching points.

    Returns
    -------
    ndarray, shape (n, 2)
        ``moving`` after the best rigid motion.
    """
    cm, cf = moving.mean(axis=0), fixed.mean(axis=0)
    a, b = moving - cm, fixed - cf
    h = a.T @ b
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rot = vt.T @ np.diag([1.0, d]) @ u.T
    return a @ rot.T + cf


def shape_error(observed: np.ndarray, predicted: np.ndarray, length: float, n: int = 101,
                align: bool = True) -> float:
    """RMS distance between two centrelines at matching arc length, over L.

    Parameters
    ----------
    observed, predicted : ndarray, shape (m, 2) and (k, 2)
        Centrelines (x, z) in the same length unit, ordered from the left end.
    length : float
        Strip length L, same unit.
    n : int
        Resampling points.
    align : bool
        Apply the best rigid motion to ``predicted`` first.

    Returns
    -------
    float
        Dimensionless shape error (0 for identical shapes up to a rigid motion).
    """
    if not length > 0:
        raise MeasurementError(f"strip length must be > 0, got {length}")
    o = resample_polyline(observed, n)
    p = resample_polyline(predicted, n)
    if align:
        p = align_rigid(p, o)
    return float(np.sqrt(np.mean(np.sum((o - p) ** 2, axis=1))) / length)


def nearest_index(times: np.ndarray, t: float) -> int:
    """Index of the time in ``times`` closest to ``t``."""
    times = np.asarray(times, dtype=float)
    return int(np.argmin(np.abs(times - t)))
