"""Small analytic test images for the tracker (trackpy's ``artificial`` style).

Anti-aliased discs and thick curves drawn from their signed distance (a
linear ramp one pixel wide, then an optional Gaussian blur), with a bright
spot inside the drop and seeded noise.  These are for the unit tests of the
tracking functions; :mod:`pipeline.synth` renders whole recordings.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial import cKDTree


def coverage(signed_distance: np.ndarray) -> np.ndarray:
    """Area fraction covered by a shape from the signed distance of pixel centres (px)."""
    return np.clip(0.5 - signed_distance, 0.0, 1.0)


def disc_distance(shape: tuple[int, int], x: float, y: float, r: float) -> np.ndarray:
    """Signed distance (px) of every pixel centre to a circle, negative inside."""
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    return np.hypot(xx - x, yy - y) - r


def polyline_distance(shape: tuple[int, int], pts: np.ndarray, half_thickness: float,
                      density: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance to a thick curve and the side of each pixel.

    Parameters
    ----------
    shape : (H, W)
    pts : ndarray, shape (n, 2)
        Centreline (x, y) px, in order.
    half_thickness : float
        Half thickness of the strip, px.
    density : float
        Centreline samples per px used for the distance.

    Returns
    -------
    sd : ndarray, shape (H, W)
        Signed distance to the strip's surface, negative inside the strip.
    side : ndarray, shape (H, W)
        Dot product of (pixel - nearest centreline point) with the normal
        (the tangent turned towards the image's top for a left-to-right strip).
    """
    seg = np.diff(pts, axis=0)
    lens = np.hypot(seg[:, 0], seg[:, 1])
    s = np.concatenate([[0], np.cumsum(lens)])
    fine = np.linspace(0, s[-1], max(2, int(s[-1] * density)))
    fx = np.interp(fine, s, pts[:, 0])
    fy = np.interp(fine, s, pts[:, 1])
    tx, ty = np.gradient(fx), np.gradient(fy)
    tn = np.hypot(tx, ty)
    tx, ty = tx / tn, ty / tn
    nx, ny = ty, -tx  # normal pointing up (-y) for a strip running to +x
    tree = cKDTree(np.column_stack([fx, fy]))
    pad = half_thickness + 60.0
    x0, x1 = int(max(0, np.floor(fx.min() - pad))), int(min(shape[1], np.ceil(fx.max() + pad) + 1))
    y0, y1 = int(max(0, np.floor(fy.min() - pad))), int(min(shape[0], np.ceil(fy.max() + pad) + 1))
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    q = np.column_stack([xx.ravel(), yy.ravel()])
    d, idx = tree.query(q)
    # beyond the ends the strip is capped flat: distance along the tangent
    dxp = q[:, 0] - fx[idx]
    dyp = q[:, 1] - fy[idx]
    side_w = dxp * nx[idx] + dyp * ny[idx]
    along = dxp * tx[idx] + dyp * ty[idx]
    end = (idx == 0) & (along < 0) | (idx == fx.size - 1) & (along > 0)
    sd_w = np.where(end, np.maximum(np.abs(side_w) - half_thickness, np.abs(along)), d - half_thickness)
    sd = np.full(shape, 1e3)
    # far from the strip: above it is its upper side
    side = np.where(np.arange(shape[0])[:, None] < fy.mean(), 1e3, -1e3) * np.ones((1, shape[1]))
    sd[y0:y1, x0:x1] = sd_w.reshape(y1 - y0, x1 - x0)
    side[y0:y1, x0:x1] = side_w.reshape(y1 - y0, x1 - x0)
    return sd, side


def render(shape: tuple[int, int], strip: np.ndarray | None, thickness: float,
           drop: tuple[float, float, float] | None, *, background: float = 0.85,
           strip_level: float = 0.15, drop_level: float = 0.2, spot: float = 0.6,
           support_y: float | None = None, support_level: float = 0.55, blur: float = 0.8,
           noise: float = 0.02, rng: np.random.Generator | None = None,
           vignetting: float = 0.0, dust: list | None = None, bright_features: bool = False,
           wet_side_only: bool = True) -> np.ndarray:
    """One backlit frame (dark features on a bright background), values in [0, 1].

    Parameters
    ----------
    shape : (H, W)
    strip : ndarray, shape (n, 2) or None
        Strip centreline (x, y) px.
    thickness : float
        Strip thickness, px.
    drop : (x, y, r) or None
        Drop disc in px; where a strip is given and ``wet_side_only``, the disc
        is cut to the strip's upper (normal) side.
    spot : float
        Brightness of the refraction spot in the drop's centre (fraction of
        the background), radius r / 4.
    support_y : float, optional
        Row of the support's surface; below it the support's level.
    dust : list of (x, y, r), optional
        Small dark specks.
    bright_features : bool
        Invert the contrast (a front-lit look).
    """
    rng = rng or np.random.default_rng(0)
    h, w = shape
    img = np.full(shape, background, np.float64)
    if support_y is not None:
        yy = np.arange(h)[:, None] + np.zeros((1, w))
        cov = np.clip(yy - support_y + 0.5, 0, 1)
        img = img * (1 - cov) + support_level * cov
    side = None
    if strip is not None:
        sd, side = polyline_distance(shape, np.asarray(strip, float), thickness / 2.0)
        c = coverage(sd)
        img = img * (1 - c) + strip_level * c
    if drop is not None:
        x, y, r = drop
        sdd = disc_distance(shape, x, y, r)
        c = coverage(sdd)
        if strip is not None and wet_side_only:
            c = c * np.clip(side - thickness / 2.0 + 0.5, 0, 1)
        level = np.full(shape, drop_level)
        if spot > 0:
            cs = coverage(disc_distance(shape, x, y - 0.1 * r, r / 4.0))
            level = level * (1 - cs) + spot * background * cs
        img = img * (1 - c) + level * c
    for (dx, dy, dr) in dust or []:
        c = coverage(disc_distance(shape, dx, dy, dr))
        img = img * (1 - c) + strip_level * c
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if vignetting:
        yy, xx = np.mgrid[0:h, 0:w]
        rr = ((xx - w / 2) / w) ** 2 + ((yy - h / 2) / h) ** 2
        img = img * (1 - vignetting * rr / 0.5)
    if bright_features:
        img = 1.0 - img
    img = img + rng.normal(0, noise, shape)
    return np.clip(img, 0, 1)


def to_uint8(img: np.ndarray) -> np.ndarray:
    """Quantise a [0, 1] image to 8 bit."""
    return np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)
