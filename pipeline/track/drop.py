"""The falling drop: rough detection and a sub-pixel circle fit of its outline.

The outline is found along rays cast from a rough centre: on each ray the
feature profile (``F``, see :mod:`pipeline.track.image`) is scanned from the
outside inwards and the edge is where it first reaches half-way between the
outside level and the drop's rim level.  Scanning from outside makes the
bright refraction spot in a backlit drop harmless; rays whose outer part
leaves the image or meets a masked zone (the strip, the support and what lies
below it, where a shiny support shows the drop's reflection) are dropped.  A
circle is fitted to the edge points (algebraic fit, then geometric
Gauss-Newton) with robust outlier rejection (dust specks touching the drop).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit
from skimage.filters import threshold_otsu

from pipeline.track.image import bilinear_at, ray_directions, sample, steepest_fall


@dataclass
class Circle:
    """A fitted circle, pixels (x column, y row).

    Attributes
    ----------
    x, y, r : float
        Centre and radius.
    n_used : int
        Edge points kept by the robust fit.
    n_rays : int
        Rays cast.
    rms : float
        RMS geometric residual of the kept points, px.
    clipped : bool
        True when rays had to be dropped because they left the image.
    """

    x: float
    y: float
    r: float
    n_used: int
    n_rays: int
    rms: float
    clipped: bool = False


def fit_circle_algebraic(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Kasa algebraic circle fit (linear least squares).

    Parameters
    ----------
    x, y : ndarray, shape (n,), n >= 3, px

    Returns
    -------
    (xc, yc, r) : floats, px
    """
    xc, yc, r = _kasa(np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64))
    return float(xc), float(yc), float(r)


def fit_circle_geometric(x: np.ndarray, y: np.ndarray, start: tuple[float, float, float],
                         iterations: int = 8) -> tuple[float, float, float]:
    """Geometric circle fit (minimises the orthogonal distances), Gauss-Newton.

    Parameters
    ----------
    x, y : ndarray, shape (n,), px
    start : (xc, yc, r)
        Initial guess, e.g. from :func:`fit_circle_algebraic`.
    """
    xc, yc, r = _gauss_newton_circle(np.ascontiguousarray(x, dtype=np.float64),
                                     np.ascontiguousarray(y, dtype=np.float64),
                                     float(start[0]), float(start[1]), float(start[2]), int(iterations))
    return float(xc), float(yc), float(abs(r))


@njit(cache=True)
def _gauss_newton_circle(x, y, xc, yc, r, iterations):
    n = x.size
    for _ in range(iterations):
        a = np.zeros((3, 3))
        b = np.zeros(3)
        for i in range(n):
            dx = x[i] - xc
            dy = y[i] - yc
            d = np.sqrt(dx * dx + dy * dy)
            if d < 1e-9:
                d = 1e-9
            res = d - r
            j0, j1, j2 = -dx / d, -dy / d, -1.0
            a[0, 0] += j0 * j0
            a[0, 1] += j0 * j1
            a[0, 2] += j0 * j2
            a[1, 1] += j1 * j1
            a[1, 2] += j1 * j2
            a[2, 2] += j2 * j2
            b[0] -= j0 * res
            b[1] -= j1 * res
            b[2] -= j2 * res
        a[1, 0] = a[0, 1]
        a[2, 0] = a[0, 2]
        a[2, 1] = a[1, 2]
        if abs(np.linalg.det(a)) < 1e-12:
            break
        step = np.linalg.solve(a, b)
        xc += step[0]
        yc += step[1]
        r += step[2]
        if max(abs(step[0]), abs(step[1]), abs(step[2])) < 1e-7:
            break
    return xc, yc, r


def fit_circle_robust(x: np.ndarray, y: np.ndarray, outlier_sigma: float = 3.0,
                      rounds: int = 3) -> tuple[float, float, float, np.ndarray]:
    """Algebraic + geometric circle fit with iterative outlier rejection.

    Points whose residual lies more than ``outlier_sigma`` robust sigmas
    (1.4826 MAD, at least 0.05 px) from the median residual are dropped and
    the circle refitted, up to ``rounds`` times (fewer when the set stops
    changing; never below 6 points).  Compiled (it runs several times a frame).

    Returns
    -------
    (xc, yc, r, keep) with keep a boolean mask of the points used.
    """
    xc, yc, r, keep = _robust_circle(np.ascontiguousarray(x, dtype=np.float64),
                                     np.ascontiguousarray(y, dtype=np.float64),
                                     float(outlier_sigma), int(rounds))
    return float(xc), float(yc), float(r), keep


@njit(cache=True)
def _kasa(x, y):
    """Kasa algebraic circle fit (see :func:`fit_circle_algebraic`)."""
    n = x.size
    mx = x.mean()
    my = y.mean()
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for i in range(n):
        u = x[i] - mx
        v = y[i] - my
        z = u * u + v * v
        a[0, 0] += u * u
        a[0, 1] += u * v
        a[0, 2] += u
        a[1, 1] += v * v
        a[1, 2] += v
        a[2, 2] += 1.0
        b[0] += u * z
        b[1] += v * z
        b[2] += z
    a[1, 0] = a[0, 1]
    a[2, 0] = a[0, 2]
    a[2, 1] = a[1, 2]
    if abs(np.linalg.det(a)) < 1e-12:
        # degenerate (collinear points): least squares on the design matrix
        d = np.empty((n, 3))
        rhs = np.empty(n)
        for i in range(n):
            d[i, 0] = x[i] - mx
            d[i, 1] = y[i] - my
            d[i, 2] = 1.0
            rhs[i] = d[i, 0] ** 2 + d[i, 1] ** 2
        sol = np.linalg.lstsq(d, rhs)[0]
    else:
        sol = np.linalg.solve(a, b)
    xc, yc = sol[0] / 2, sol[1] / 2
    r = np.sqrt(max(sol[2] + xc * xc + yc * yc, 1e-12))
    return xc + mx, yc + my, r


@njit(cache=True)
def _robust_circle(x, y, outlier_sigma, rounds):
    n = x.size
    keep = np.ones(n, np.bool_)
    xc, yc, r = _kasa(x, y)
    xc, yc, r = _gauss_newton_circle(x, y, xc, yc, r, 8)
    r = abs(r)
    res = np.empty(n)
    for _ in range(rounds):
        for i in range(n):
            res[i] = np.hypot(x[i] - xc, y[i] - yc) - r
        med = np.median(res[keep])
        mad = 1.4826 * np.median(np.abs(res[keep] - med))
        new = np.abs(res - med) <= max(outlier_sigma * mad, 0.05)
        n_new = new.sum()
        if n_new < 6 or np.array_equal(new, keep):
            if n_new >= 6:
                keep = new
            break
        keep = new
        xc, yc, r = _gauss_newton_circle(x[keep], y[keep], xc, yc, r, 8)
        r = abs(r)
    xc, yc, r = _gauss_newton_circle(x[keep], y[keep], xc, yc, r, 8)
    return xc, yc, abs(r), keep


#: smoothing (Gaussian sigma, px) of the feature map for the rough drop position
ROUGH_SMOOTH_PX = 2.0
#: the least contrast (fraction of the range) of a drop over the background's median for rough_drop
ROUGH_MIN_CONTRAST = 0.04


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """A binary mask (uint8 0/1) with the regions it encloses (not reaching the border) set."""
    h, w = mask.shape
    pad = np.ones((h + 2, w + 2), np.uint8)
    pad[1:-1, 1:-1] = 1 - mask
    cv2.floodFill(pad, np.zeros((h + 4, w + 4), np.uint8), (0, 0), 2)
    return (mask | (pad[1:-1, 1:-1] == 1)).astype(np.uint8)


def rough_drop(feature: np.ndarray, allowed: np.ndarray, min_radius_px: float = 4.0,
               level: float = 0.5) -> tuple[float, float, float] | None:
    """Rough drop position: the largest compact blob of the feature map.

    Parameters
    ----------
    feature : ndarray, shape (H, W), float32
        Feature map (~1 on the drop).
    allowed : ndarray, shape (H, W), bool
        Where a drop may be (above the strip and support).
    min_radius_px : float
        Smaller blobs (dust) are ignored.
    level : float
        Threshold on the feature map, relative to its 99.5th percentile in ``allowed``.

    Returns
    -------
    (x, y, r) rough centre and radius in px, or None when no blob qualifies.
    """
    # smoothed over ~2 px: the rough position needs no detail, and a noisy recording (6 % of the range,
    # or 2 % on a dim background) spreads the per-pixel levels of the background up to the threshold
    feature = cv2.GaussianBlur(feature, (0, 0), ROUGH_SMOOTH_PX)
    vals = feature[allowed]
    if vals.size == 0:
        return None
    vals = vals[:: max(1, vals.size // 50000)]
    # features against background: Otsu's threshold on the feature map (a small
    # bright highlight or spot inside the drop does not move it much)
    thr = float(threshold_otsu(vals))
    bg = float(np.median(vals))
    spread = 1.4826 * float(np.median(np.abs(vals - bg))) + 1e-6
    if thr - bg < ROUGH_MIN_CONTRAST:
        return None
    # a blob counts where its mean level stands clear of the background's spread (5 sigma).  Asked of
    # Otsu's threshold instead, a textured backlight (a static pattern of 10 % of the level over 6 px)
    # spread the background so far that the threshold, between it and a drop at 0.9, fell short of
    # it: "no drop found" in every frame
    clear = max(ROUGH_MIN_CONTRAST, 5 * spread)
    mask = ((feature > thr) & allowed).astype(np.uint8)
    # holes filled: a backlit drop's refraction spot, and a front-lit drop seen as a bright rim
    # around a body as dark as the background (a ring fills a fifth of its box: it had been
    # passed over, and no drop followed)
    mask = fill_holes(mask)
    n, labels, stats, cent = cv2.connectedComponentsWithStats(mask, connectivity=8)
    level_sum = np.bincount(labels.ravel(), weights=feature.ravel(), minlength=n)
    best = None
    for i in range(1, n):
        x0, y0, w, h, area = stats[i]
        r_box = 0.25 * (w + h)
        if r_box < min_radius_px:
            continue
        # compactness: a disc fills pi/4 of its bounding box (holes allowed: bright spot)
        fill = area / max(1.0, w * h)
        if fill < 0.3 or max(w, h) > 3.0 * max(1, min(w, h)) + 4:
            continue
        if level_sum[i] / area - bg < clear:
            continue   # a patch of the background's own spread, not a drop
        if best is None or area > best[0]:
            best = (area, x0 + w / 2.0 - 0.5, y0 + h / 2.0 - 0.5, r_box, (x0, y0, w, h))
    if best is None:
        return None
    _, xc, yc, r, (x0, y0, w, h) = best
    # a drop cut by the image's top edge: its width gives the radius
    if y0 == 0 and h < w:
        r = w / 2.0
        yc = y0 + h - 0.5 - r
    return float(xc), float(yc), float(r)


def ray_edges(feature: np.ndarray, xc: float, yc: float, r: float, n_rays: int, step: float,
              blocked: np.ndarray | None = None, rim_level: float | None = None, steepest: bool = False
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, bool]:
    """Sub-pixel outline points of a dark disc along rays from a centre.

    Parameters
    ----------
    feature : ndarray, shape (H, W), float32
    xc, yc, r : float
        Rough centre and radius, px.
    n_rays : int
    step : float
        Sampling step along a ray, px.
    blocked : ndarray, shape (H, W), bool, optional
        Zones a ray's outer part must not touch (strip, support, reflection).
    rim_level : float, optional
        The drop's feature level just inside its outline; estimated when None.
    steepest : bool
        Each edge moved from the half-level crossing to the steepest point of
        the fall near it (:func:`pipeline.track.image.steepest_fall`): for a
        drop seen as a narrow bright rim round a dim body.

    Returns
    -------
    ex, ey : ndarray, shape (n_valid,)
        Edge points, px.
    angles : ndarray, shape (n_valid,)
        Angle of each ray, rad.
    rim : float
        Rim level used (estimated: the rim's level plus any undershoot of the level just outside
        the outline below the level further out, see _ray_edges_kernel).
    clipped : bool
        True when some rays left the image.
    """
    ang, ca, sa = ray_directions(int(n_rays))
    r_in, r_out = 0.55 * r, 1.45 * r + 3.0
    radii = np.arange(r_in, r_out + step, step)
    has_blocked = blocked is not None
    blk = blocked if has_blocked else np.zeros((1, 1), bool)
    ok, re, rim, clipped = _ray_edges_kernel(feature, float(xc), float(yc), ca, sa, radii,
                                             float(r), float(step), blk, has_blocked,
                                             np.nan if rim_level is None else float(rim_level), bool(steepest))
    return xc + ca[ok] * re, yc + sa[ok] * re, ang[ok], float(rim), bool(clipped)


#: the drop's rim level is the largest median level over radii inside its outline, each median
#: averaged over this many px of radius first (see _ray_edges_kernel)
RIM_SMOOTH_PX = 1.0


@njit(cache=True)
def _radial_medians(prof, rows, where):
    """The median over the rays ``rows`` of each radius's samples where ``where`` (NaN elsewhere)."""
    k = prof.shape[1]
    col = np.empty(rows.size, np.float32)
    med = np.full(k, np.nan)
    for j in range(k):
        if where[j]:
            for q in range(rows.size):
                col[q] = prof[rows[q], j]
            med[j] = np.median(col)
    return med


@njit(cache=True)
def _smoothed_extreme(med, where, half_w, sign):
    """The largest (sign 1) or smallest (sign -1) of ``med`` over ``where``, each value first averaged
    with its neighbours within ``half_w`` samples (also where); -inf / inf where none."""
    k = med.size
    best = -np.inf
    for j in range(k):
        if where[j]:
            acc = 0.0
            cnt = 0
            for jj in range(max(0, j - half_w), min(k, j + half_w + 1)):
                if where[jj]:
                    acc += med[jj]
                    cnt += 1
            best = max(best, sign * acc / cnt)
    return sign * best


@njit(cache=True)
def _ray_edges_kernel(feature, xc, yc, ca, sa, radii, r, step, blocked, has_blocked, rim_level, steepest):
    """The rays of :func:`ray_edges`: (indices of the rays with an edge, edge radii, rim level,
    clipped); no rays (empty indices) when fewer than 6 are usable."""
    h, w = feature.shape
    n = ca.size
    k = radii.size
    prof = np.empty((n, k), np.float32)
    valid = np.ones(n, np.bool_)
    clipped = False
    for i in range(n):
        off = False
        blk = False
        for j in range(k):
            x = xc + ca[i] * radii[j]
            y = yc + sa[i] * radii[j]
            prof[i, j] = bilinear_at(feature, x, y, np.float32(0.0))
            # a ray whose edge region leaves the image is unusable (the drop is cut by the border)
            if radii[j] <= 1.1 * r + 2.0 and (x < 0 or x > w - 1 or y < 0 or y > h - 1):
                off = True
            if has_blocked and radii[j] > 0.85 * r:
                ox = min(max(int(np.rint(x)), 0), w - 1)
                oy = min(max(int(np.rint(y)), 0), h - 1)
                if blocked[oy, ox]:
                    blk = True
        if off:
            clipped = True
        valid[i] = not (off or blk)
    rows = np.flatnonzero(valid)
    if rows.size < 6:
        return np.empty(0, np.int64), np.empty(0), 0.0, clipped
    outside = radii > 1.15 * r + 1.5
    inside = (radii > 0.85 * r - 1.0) & (radii < r - 1.0)
    if np.isnan(rim_level):
        # the drop's level just inside its outline: the darkest of the rays' median levels at each
        # radius from 0.85 R to 1 px inside it.  A backlit drop's refraction spot, large and soft,
        # lightens the drop towards its centre: the median over a wider band inside (0.7 to 0.95 R,
        # before) lay below the rim's level, which moved the half-way crossing outwards (R +0.46 %
        # with a spot of sigma 0.5 R, +0.77 % at 0.7 R; now +0.11 % and +0.21 %)
        # (each radius's median first averaged with its neighbours over RIM_SMOOTH_PX: the largest of
        # the raw medians was biased up by the noise, the edge then pulled in, R -0.2 % front-lit
        # with noise 4 %)
        half_w = max(0, int(round(0.5 * RIM_SMOOTH_PX / step)))
        near = (radii > r + 1.0) & (radii < r + 4.0)
        med = _radial_medians(prof, rows, inside | near | outside)
        rim_level = _smoothed_extreme(med, inside, half_w, 1.0)
        if not np.isfinite(rim_level):
            rim_level = 1.0
        # an edge enhancement (a camera's sharpening) overshoots inside the outline, which the rim
        # level picks up, and undershoots outside it: the half-way crossing moved in (R -0.13 %
        # backlit, -0.23 % front-lit, at amount 0.7).  The undershoot is found as the rim is: the
        # lowest of the rays' median levels over radii 1-4 px beyond the outline (each averaged over
        # RIM_SMOOTH_PX), against the median level further out; where lower, the difference is added
        # to the rim level, and half-way lies between the two extremes.  Without an enhancement the
        # difference is the noise's bias of a lowest median, which offsets the rim's of a largest.
        low = _smoothed_extreme(med, near, half_w, -1.0)
        far = med[outside]
        if np.isfinite(low) and far.size:
            rim_level += min(0.0, low - np.median(far))
    n_out = np.count_nonzero(outside)
    buf = np.empty(n_out, np.float32)
    ok = np.zeros(rows.size, np.bool_)
    re = np.empty(rows.size)
    for q in range(rows.size):
        i = rows[q]
        c = 0
        for j in range(k):
            if outside[j]:
                buf[c] = prof[i, j]
                c += 1
        mid = 0.5 * (np.median(buf) + rim_level)
        # the crossing (inner sample above mid, outer below) nearest the expected radius
        best = np.inf
        jb = -1
        for j in range(k - 1):
            if prof[i, j] >= mid and not (prof[i, j + 1] >= mid):
                sc = abs(radii[j] + 0.5 * step - r)
                if sc < best:
                    best = sc
                    jb = j
        if jb < 0:
            continue
        p0 = prof[i, jb]
        p1 = prof[i, jb + 1]
        den = p0 - p1
        if den == 0:
            den = 1e-9
        ok[q] = True
        re[q] = radii[jb] + min(max((p0 - mid) / den, 0.0), 1.0) * step
        if steepest:
            re[q] = steepest_fall(prof[i], radii, jb, re[q], step)
    return rows[ok], re[ok], rim_level, clipped


#: a drop whose body (next to its lower outline) lies below this fraction of its rim's level is a
#: bright rim round a dim body (a clear drop front-lit against a dark background): see body_level
DIM_BODY = 0.8


def body_level(feature: np.ndarray, circle: Circle) -> float:
    """The drop's feature level in its lower part, inside its rim: the median over 0.45-0.8 of the
    radius, 20-160 degrees below the horizontal (where the liquid meets the strip after impact;
    a backlit drop's refraction spot and a front-lit one's highlight lie nearer the centre or above).
    """
    rr = circle.r * np.linspace(0.45, 0.8, 8)[:, None]
    a = np.deg2rad(np.linspace(20.0, 160.0, 29))[None, :]
    x = (circle.x + rr * np.cos(a)).ravel()
    y = (circle.y + rr * np.sin(a)).ravel()
    h, w = feature.shape
    ok = (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
    if not ok.any():
        return float("nan")
    return float(np.median(sample(feature, x[ok], y[ok], fill=0.0)))


def fit_drop(feature: np.ndarray, guess: tuple[float, float, float], n_rays: int = 128,
             step: float = 0.25, iterations: int = 2, outlier_sigma: float = 3.0,
             blocked: np.ndarray | None = None, rim_level: float | None = None,
             steepest: bool = False) -> Circle | None:
    """Sub-pixel circle fit of the drop's outline.

    Parameters
    ----------
    feature : ndarray, shape (H, W), float32
    guess : (x, y, r)
        Rough centre and radius, px.
    n_rays, step, iterations, outlier_sigma
        See :class:`pipeline.track.settings.TrackSettings`.
    blocked : ndarray, shape (H, W), bool, optional
        Zones the rays' outer parts must avoid.
    rim_level : float, optional
        Known rim level of the drop (keeps the edge definition the same in
        every frame).
    steepest : bool
        Edges at the steepest point of each ray's fall (see :func:`ray_edges`).

    Returns
    -------
    Circle or None when too few edge points were found.
    """
    xc, yc, r = guess
    circ = None
    for _ in range(iterations):
        ex, ey, _, rim, clipped = ray_edges(feature, xc, yc, r, n_rays, step, blocked, rim_level, steepest)
        if ex.size < 8:
            return circ
        cx, cy, cr, keep = fit_circle_robust(ex, ey, outlier_sigma)
        if not (np.isfinite(cx) and np.isfinite(cy) and 0.3 * r < cr < 3 * r):
            return circ
        res = np.hypot(ex[keep] - cx, ey[keep] - cy) - cr
        circ = Circle(cx, cy, cr, int(keep.sum()), n_rays, float(np.sqrt(np.mean(res ** 2))), clipped)
        xc, yc, r = cx, cy, cr
    return circ
