"""Drawing contract coordinates (mm, origin at the strip's left end in frame 0) over image pixels.

The tracker's summary may carry ``origin_px`` (column, row of the origin);
without it the report registers the flat strip of the first frame itself:
the row whose median grey level departs most from the background is the
strip's centreline, and the start of the longest run of strip pixels along
it is the left end.  The registration is checked against the known strip
length and is used for display only.
"""

from __future__ import annotations

import numpy as np

from pipeline.errors import MeasurementError


def estimate_origin_px(frame0: np.ndarray, mm_per_px: float, length_mm: float,
                       tolerance: float = 0.15) -> tuple[float, float]:
    """(column, row) of the flat strip's left end in the first frame.

    Parameters
    ----------
    frame0 : ndarray, shape (H, W)
        First frame (strip flat, edge-on, roughly horizontal).
    mm_per_px : float
        Scale.
    length_mm : float
        Strip length L.
    tolerance : float
        Relative disagreement allowed between the found strip and L.

    Raises
    ------
    MeasurementError
        No horizontal strip of about L / mm_per_px pixels is found.
    """
    f = np.asarray(frame0, dtype=float)
    if f.ndim != 2 or min(f.shape) < 8:
        raise MeasurementError(f"expected a 2-D frame, got shape {f.shape}")
    bg = float(np.median(f[: max(3, f.shape[0] // 20)]))
    dev = np.abs(np.median(f, axis=1) - bg)
    r = int(np.argmax(dev))
    row_f = float(r)
    if 0 < r < f.shape[0] - 1:
        a, b, c = dev[r - 1], dev[r], dev[r + 1]
        den = a - 2 * b + c
        if den < 0:
            row_f = r + 0.5 * (a - c) / den
    line = f[max(0, r - 1):r + 2].mean(axis=0)
    level = 0.5 * (bg + float(np.median(f[r])))
    inside = np.abs(line - bg) > abs(level - bg)
    # longest run of strip pixels
    edges = np.diff(np.concatenate([[0], inside.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if starts.size == 0:
        raise MeasurementError("no strip found in the first frame")
    k = int(np.argmax(stops - starts))
    s0 = int(starts[k])
    col = float(s0)
    if s0 > 0:   # sub-pixel: where the profile crosses the half level
        y0, y1 = abs(line[s0 - 1] - bg), abs(line[s0] - bg)
        t = abs(level - bg)
        if y1 != y0:
            col = s0 - 1 + (t - y0) / (y1 - y0)
    n_px = stops[k] - starts[k]
    expect = length_mm / mm_per_px
    if abs(n_px - expect) > tolerance * expect:
        raise MeasurementError(f"the strip found in the first frame is {n_px} px long, L / mm_per_px = "
                               f"{expect:.0f} px")
    return col, row_f


def mm_to_px(x_mm: np.ndarray, z_mm: np.ndarray, origin_px: tuple[float, float],
             mm_per_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Image (column, row) of contract coordinates (x right, z up, mm)."""
    ox, oy = origin_px
    return ox + np.asarray(x_mm) / mm_per_px, oy - np.asarray(z_mm) / mm_per_px
