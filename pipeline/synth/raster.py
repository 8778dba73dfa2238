"""Anti-aliased coverage of shapes on the pixel grid (numba kernels).

Pixel (row i, column j) is the unit square centred on the point (x = j, y = i)
of image coordinates (x right, y down, px).  The coverage of a shape at a pixel
is ``clip(0.5 - d, 0, 1)`` with ``d`` the signed distance (negative inside) from
the pixel centre to the shape's boundary: a one-pixel linear ramp across every
edge, the box-filter area coverage for straight edges to within 2 % of a pixel,
and exactly antisymmetric about the edge, so edges, centroids and widths are
rendered without bias at sub-pixel precision.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _polygon_coverage(px, py, x0, y0, nx, ny):  # pragma: no cover - compiled
    out = np.zeros((ny, nx))
    n = px.shape[0]
    # 1. inside test at the pixel centres, by scanlines (even-odd rule); each
    #    edge adds its crossings to the rows it spans
    count = np.zeros(ny, dtype=np.int64)
    for e in range(n):
        ay, by = py[e], py[(e + 1) % n]
        lo, hi = min(ay, by), max(ay, by)
        i_lo = max(0, int(np.ceil(lo - y0)))
        i_hi = min(ny - 1, int(np.ceil(hi - y0)) - 1)   # rows with lo <= y < hi
        for i in range(i_lo, i_hi + 1):
            count[i] += 1
    cmax = 0
    for i in range(ny):
        if count[i] > cmax:
            cmax = count[i]
    xs = np.empty((ny, max(cmax, 1)))
    fill = np.zeros(ny, dtype=np.int64)
    for e in range(n):
        ax, ay = px[e], py[e]
        bx, by = px[(e + 1) % n], py[(e + 1) % n]
        lo, hi = min(ay, by), max(ay, by)
        i_lo = max(0, int(np.ceil(lo - y0)))
        i_hi = min(ny - 1, int(np.ceil(hi - y0)) - 1)
        for i in range(i_lo, i_hi + 1):
            y = y0 + i
            xs[i, fill[i]] = ax + (y - ay) * (bx - ax) / (by - ay)
            fill[i] += 1
    for i in range(ny):
        k = fill[i]
        if k < 2:
            continue
        srt = np.sort(xs[i, :k])
        for m in range(0, k - 1, 2):
            j0 = int(np.ceil(srt[m] - x0))
            j1 = int(np.floor(srt[m + 1] - x0))
            if j0 < 0:
                j0 = 0
            if j1 > nx - 1:
                j1 = nx - 1
            for j in range(j0, j1 + 1):
                out[i, j] = 1.0
    # 2. distance to the boundary within one pixel of it
    dist = np.full((ny, nx), 1.0)
    for e in range(n):
        ax, ay = px[e], py[e]
        bx, by = px[(e + 1) % n], py[(e + 1) % n]
        dx, dy = bx - ax, by - ay
        l2 = dx * dx + dy * dy
        ja = int(np.floor(min(ax, bx) - x0 - 1.0))
        jb = int(np.ceil(max(ax, bx) - x0 + 1.0))
        ia = int(np.floor(min(ay, by) - y0 - 1.0))
        ib = int(np.ceil(max(ay, by) - y0 + 1.0))
        if ja < 0:
            ja = 0
        if ia < 0:
            ia = 0
        if jb > nx - 1:
            jb = nx - 1
        if ib > ny - 1:
            ib = ny - 1
        for i in range(ia, ib + 1):
            y = y0 + i
            for j in range(ja, jb + 1):
                x = x0 + j
                if l2 > 0.0:
                    t = ((x - ax) * dx + (y - ay) * dy) / l2
                    if t < 0.0:
                        t = 0.0
                    elif t > 1.0:
                        t = 1.0
                else:
                    t = 0.0
                ex = x - ax - t * dx
                ey = y - ay - t * dy
                d = np.sqrt(ex * ex + ey * ey)
                if d < dist[i, j]:
                    dist[i, j] = d
    for i in range(ny):
        for j in range(nx):
            d = dist[i, j]
            if d < 0.5:
                if out[i, j] > 0.5:
                    out[i, j] = 0.5 + d
                else:
                    out[i, j] = 0.5 - d
    return out


def bbox(points: np.ndarray, shape: tuple[int, int], margin: float = 2.0) -> tuple[int, int, int, int] | None:
    """Pixel window ``(i0, i1, j0, j1)`` (end-exclusive) holding ``points``, clipped to the image.

    Returns None when the window misses the image.
    """
    h, w = shape
    j0 = max(0, int(np.floor(points[:, 0].min() - margin)))
    j1 = min(w, int(np.ceil(points[:, 0].max() + margin)) + 1)
    i0 = max(0, int(np.floor(points[:, 1].min() - margin)))
    i1 = min(h, int(np.ceil(points[:, 1].max() + margin)) + 1)
    if j0 >= j1 or i0 >= i1:
        return None
    return i0, i1, j0, j1


def polygon_patch(points: np.ndarray, shape: tuple[int, int]):
    """Coverage of a closed polygon on the pixels of its bounding window.

    Parameters
    ----------
    points : ndarray, shape (n, 2)
        Vertices in image coordinates (x = column, y = row), px.
    shape : (height, width)
        Image size.

    Returns
    -------
    (i0, i1, j0, j1), ndarray of shape (i1 - i0, j1 - j0); or None when the polygon misses the image.
    """
    win = bbox(points, shape)
    if win is None:
        return None
    i0, i1, j0, j1 = win
    pts = np.asarray(points, dtype=np.float64)
    cov = _polygon_coverage(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), float(j0), float(i0),
                            j1 - j0, i1 - i0)
    return win, cov


def disc_patch(cx: float, cy: float, r: float, shape: tuple[int, int]):
    """Coverage of a disc (centre (cx, cy), radius r, px) on its bounding window, as :func:`polygon_patch`."""
    win = bbox(np.array([[cx - r, cy - r], [cx + r, cy + r]]), shape)
    if win is None:
        return None
    i0, i1, j0, j1 = win
    y = np.arange(i0, i1, dtype=float)[:, None]
    x = np.arange(j0, j1, dtype=float)[None, :]
    d = np.sqrt((x - cx) ** 2 + (y - cy) ** 2) - r
    return win, np.clip(0.5 - d, 0.0, 1.0)


def polygon_coverage(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Coverage image of a closed polygon (vertices in px, image coordinates), shape ``shape``."""
    out = np.zeros(shape)
    p = polygon_patch(points, shape)
    if p is not None:
        (i0, i1, j0, j1), cov = p
        out[i0:i1, j0:j1] = cov
    return out


def disc_coverage(cx: float, cy: float, r: float, shape: tuple[int, int]) -> np.ndarray:
    """Coverage image of a disc (centre (cx, cy), radius r, px), shape ``shape``."""
    out = np.zeros(shape)
    p = disc_patch(cx, cy, r, shape)
    if p is not None:
        (i0, i1, j0, j1), cov = p
        out[i0:i1, j0:j1] = cov
    return out
