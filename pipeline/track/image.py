"""Image preparation: polarity, background, the feature map, sampling.

Every later step works on the *feature map* ``F = 1 - I / B`` where ``I`` is a
frame with the features made dark (a bright-on-dark recording is inverted
first) and ``B`` the smooth background estimated from the first frame.  In a
backlit image ``F`` is the opacity (0 on the background, near 1 on the drop
and the strip) and does not depend on vignetting.  Under front light with a
lit background ``F`` is the features' brightness over the background's,
rescaled (:class:`Normalizer`), which does not depend on vignetting either.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numba import njit


@dataclass(frozen=True)
class Normalizer:
    """Turns raw frames into feature maps.

    Attributes
    ----------
    full_scale : float
        The largest raw value (``2**bit_depth - 1``).
    invert : bool
        True when the features are brighter than the background (front-lit).
    background : ndarray, shape (H, W), float32
        Background level of the (possibly inverted) frame, in [0, 1].
    lit_background : bool
        Front light only: the background is lit by the same light as the
        features (not black), so its level ``b = 1 - B`` maps the
        illumination: ``F = s (raw/fs - b) / b``, the features' brightness
        over the background's, which vignetting or an uneven lamp (a
        multiplicative field) leaves unchanged; ``s = b_m / (1 - b_m)`` (b_m
        the median of b) keeps ``F`` as ``(raw/fs - b) / (1 - b)`` where the
        light is even.  False: ``F = 1 - (1 - raw/fs) / B``.
    """

    full_scale: float
    invert: bool
    background: np.ndarray
    lit_background: bool = False

    def __post_init__(self):
        # F = offset + gain * raw, precomputed per pixel
        inv = (1.0 / (self.full_scale * self.background.astype(np.float64)))
        if self.invert and self.lit_background:
            b = 1.0 - self.background.astype(np.float64)
            b_m = float(np.median(b))
            bc = np.maximum(b, FRONT_LIGHT_FLOOR * b_m)
            s = b_m / (1.0 - b_m)
            gain, offset = s / (self.full_scale * bc), -s * b / bc
        elif self.invert:   # F = 1 - (1 - raw/fs) / B
            gain, offset = inv, 1.0 - 1.0 / self.background.astype(np.float64)
        else:             # F = 1 - (raw/fs) / B
            gain, offset = -inv, np.ones_like(inv)
        object.__setattr__(self, "_gain", gain.astype(np.float32))
        object.__setattr__(self, "_offset", offset.astype(np.float32))

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        """Feature map of one raw frame, shape (H, W), float32, ~0 background, ~1 features."""
        if frame.ndim == 2 and frame.shape == self._gain.shape:
            return _affine_map(frame, self._gain, self._offset)
        f = frame.astype(np.float32)
        f *= self._gain
        f += self._offset
        return f


#: front light: the background's level, where at least this fraction of the range (median), maps
#: the illumination (below it, a black background, the noise and the camera's black level would)
FRONT_LIGHT_LIT = 0.02
#: ... floored at this fraction of its median (a shadow or a dark corner is not the light's falloff)
FRONT_LIGHT_FLOOR = 0.4


@njit(cache=True)
def _affine_map(frame, gain, offset):
    """``offset + gain * frame`` in float32, one pass (see :class:`Normalizer`)."""
    h, w = frame.shape
    out = np.empty((h, w), np.float32)
    for i in range(h):
        for j in range(w):
            out[i, j] = np.float32(frame[i, j]) * gain[i, j] + offset[i, j]
    return out


#: an overlay band (a camera's information bar burnt into the frames, at the top or bottom) is at most
#: this fraction of the frame's height, every row of it black (0) or white (full scale) over at least
#: OVERLAY_UNIFORM of its pixels (the bar; text on it), the same value in every row
OVERLAY_MAX_FRACTION = 0.15
OVERLAY_UNIFORM = 0.3
#: ... and at least this many rows (a line of text; a row or two of zeros at a sensor's edge is not one)
OVERLAY_MIN_ROWS = 6


def overlay_bands(frame: np.ndarray, full_scale: float) -> tuple[int, int]:
    """Rows (top, bottom) of a raw frame that are an overlay bar, 0 where none.

    A recorded image has noise: its rows do not hold exactly 0 or exactly
    the full scale over ``OVERLAY_UNIFORM`` of their pixels, except where it
    is clipped (a saturated or black background, which reaches beyond
    ``OVERLAY_MAX_FRACTION`` of the height: not taken).  A band of such rows
    at the top or the bottom, all of the same value, is a bar drawn over the
    image (frame number, rate, time in text on it), when it is
    ``OVERLAY_MIN_ROWS`` rows or more.
    """
    h, w = frame.shape
    lim = int(OVERLAY_MAX_FRACTION * h)

    def band(rows):
        n, v0 = 0, None
        for r in rows:
            row = frame[r]
            k0 = np.count_nonzero(row == 0)
            k1 = np.count_nonzero(row >= full_scale)
            v, k = (0, k0) if k0 >= k1 else (1, k1)
            if k < OVERLAY_UNIFORM * w or (v0 is not None and v != v0):
                break
            v0, n = v, n + 1
            if n > lim:
                return 0
        return n if n >= OVERLAY_MIN_ROWS else 0

    return band(range(h)), band(range(h - 1, -1, -1))


#: a stuck (hot or dead) pixel departs from all 8 neighbours, the same way, by at least this many
#: noise sigmas and STUCK_MIN_FRACTION of the full range (a blurred image has no such single pixel)
STUCK_SIGMAS = 8.0
STUCK_MIN_FRACTION = 0.05
STUCK_SPREAD = 2.0
#: a sensor column departing from its neighbours along at least this share of its length is stuck
STUCK_LINE_FRACTION = 0.9


class StuckPixels:
    """Single pixels brighter (hot) or darker (dead) than all 8 neighbours in a frame, and their repair;
    also whole sensor columns stuck that way.

    Found in one raw frame: a pixel whose value departs from every one of its
    8 neighbours, the same way, by more than ``max(STUCK_SIGMAS`` noise,
    ``STUCK_MIN_FRACTION`` of the full range): an optical image (blurred over a
    pixel or more, dust and strip edges included) has no such pixel; a sensor
    defect is one, in every frame.  :meth:`__call__` replaces them in a frame
    by the median of their 8 neighbours.

    A column of the sensor (read out through its own amplifier) stuck dark or bright departs from the
    mean of the two columns beside it, the same way, by more than that
    threshold along at least ``STUCK_LINE_FRACTION`` of its length (a
    saturated column through the wrapping fold's contact line had thrown
    the strip 21 px off, contact lines 49 px RMS; a dead one through it, 6
    px RMS): an optical image has no line one pixel wide over the whole
    frame (a step, sharp or blurred, departs from the mean of its two sides
    by nothing).  It is replaced by that mean.  Rows are not looked at: a
    strip a pixel thick across the frame would be one.

    Attributes
    ----------
    rows, cols : ndarray of int
        Their positions (empty when none).
    line_cols : ndarray of int
        Stuck columns (empty when none).
    """

    _OFFSETS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))

    def __init__(self, frame: np.ndarray, full_scale: float):
        f = np.asarray(frame, np.float32)
        h, w = f.shape
        pad = np.pad(f, 1, mode="edge")
        nb = np.stack([pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] for dy, dx in self._OFFSETS])
        sigma = pixel_noise(f)
        base = max(STUCK_SIGMAS * sigma, STUCK_MIN_FRACTION * float(full_scale))
        hi, lo = nb.max(axis=0), nb.min(axis=0)
        # (and by more than STUCK_SPREAD x its neighbours' own spread: a sharp image's texture has
        # single-pixel peaks too, but not over a flat neighbourhood)
        thr = np.maximum(base, STUCK_SPREAD * (hi - lo))
        stuck = (f - hi > thr) | (lo - f > thr)
        stuck[0, :] = stuck[-1, :] = stuck[:, 0] = stuck[:, -1] = False   # (edge padding: not tested there)
        self.line_cols = self._lines(f, base)
        stuck[:, self.line_cols] = False
        self.rows, self.cols = np.nonzero(stuck)

    @staticmethod
    def _lines(f: np.ndarray, thr: float) -> np.ndarray:
        """Interior columns of ``f`` departing from the mean of their two neighbours, the same way, by
        more than ``thr`` along ``STUCK_LINE_FRACTION`` of their length or more (and not next to another:
        a line two or more pixels wide is not one column stuck)."""
        if f.shape[1] < 3:
            return np.zeros(0, int)
        d = f[:, 1:-1] - 0.5 * (f[:, :-2] + f[:, 2:])
        up = (d > thr).mean(axis=0) >= STUCK_LINE_FRACTION
        down = (d < -thr).mean(axis=0) >= STUCK_LINE_FRACTION
        line = up | down
        # a stuck column's two neighbours depart the other way by half as much (the column is one of
        # the two they are compared with): not lines of their own.  The edges of a bar a few pixels
        # wide depart as much as the columns beside them, and stay paired
        med = np.abs(np.median(d, axis=0))
        keep = line.copy()
        for i in np.flatnonzero(line):
            for j in (i - 1, i + 1):
                if 0 <= j < line.size and line[j] and up[j] != up[i] and med[j] < 0.75 * med[i]:
                    keep[j] = False
        alone = keep & ~np.r_[False, keep[:-1]] & ~np.r_[keep[1:], False]
        return 1 + np.flatnonzero(alone)

    def __len__(self) -> int:
        return int(self.rows.size)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        if self.rows.size == 0 and self.line_cols.size == 0:
            return frame
        out = frame.copy()
        if self.rows.size:
            r, c = self.rows, self.cols
            nb = np.stack([frame[r + dy, c + dx] for dy, dx in self._OFFSETS])
            out[r, c] = np.median(nb, axis=0).astype(frame.dtype)
        for c in self.line_cols:
            out[:, c] = (0.5 * (frame[:, c - 1].astype(np.float64) + frame[:, c + 1])).astype(frame.dtype)
        return out


class Linearizer:
    """Undoes a recording's tone curve: raw frames to linear intensity (float32, same full scale).

    ``stored = full_scale (linear / full_scale) ** gamma``, so ``linear =
    full_scale (stored / full_scale) ** (1 / gamma)``; integer frames through
    a lookup table.
    """

    def __init__(self, full_scale: float, gamma: float):
        self.full_scale = float(full_scale)
        self.gamma = float(gamma)
        self._lut = None
        if self.full_scale <= 65535 and float(self.full_scale).is_integer():
            v = np.arange(int(self.full_scale) + 1, dtype=np.float64)
            self._lut = (self.full_scale * (v / self.full_scale) ** (1.0 / self.gamma)).astype(np.float32)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        if self._lut is not None and frame.dtype.kind == "u":
            return self._lut[np.minimum(frame, self._lut.size - 1)]
        f = np.clip(np.asarray(frame, np.float64) / self.full_scale, 0.0, None)
        return (self.full_scale * f ** (1.0 / self.gamma)).astype(np.float32)


def detect_polarity(frame: np.ndarray, full_scale: float) -> bool:
    """True when the features are bright on a dark background.

    The background is the majority of the image: its level is the median.
    Features are what departs most from it; the larger departure (1st vs 99th
    percentile) gives the polarity.
    """
    x = frame.astype(np.float32).ravel()[:: max(1, frame.size // 200_000)] / full_scale
    med = float(np.median(x))
    lo, hi = np.percentile(x, [1.0, 99.0])
    return (hi - med) > (med - lo)


def estimate_background(img: np.ndarray, feature_px: float | None = None, degree: int = 3) -> np.ndarray:
    """Smooth background of an image whose features are dark.

    A polynomial surface of the given degree in (x, y) is fitted to a
    downsampled copy by iteratively reweighted least squares: pixels darker
    than the surface by more than 2.5 robust standard deviations (the drop,
    the strip, the support, dust) are left out, until the set settles.  Slow
    illumination changes (vignetting, gradients) are kept; features are not.

    Parameters
    ----------
    img : ndarray, shape (H, W), float32 in [0, 1]
    feature_px : float, optional
        Unused by this estimator (kept for interface stability).
    degree : int
        Degree of the surface.

    Returns
    -------
    ndarray, shape (H, W), float32, strictly positive
    """
    h, w = img.shape
    k = 8
    sw, sh = max(4, w // k), max(4, h // k)
    small = cv2.resize(img, (sw, sh), interpolation=cv2.INTER_AREA).astype(np.float64)
    yy, xx = np.mgrid[0:sh, 0:sw]
    u = (xx.ravel() + 0.5) / sw * 2 - 1
    v = (yy.ravel() + 0.5) / sh * 2 - 1
    terms = [u ** i * v ** j for i in range(degree + 1) for j in range(degree + 1 - i)]
    a = np.column_stack(terms)
    z = small.ravel()
    keep = z >= np.median(z)
    coef = None
    for _ in range(8):
        ak = a[keep]
        coef = np.linalg.solve(ak.T @ ak + 1e-9 * np.eye(a.shape[1]), ak.T @ z[keep])
        res = z - a @ coef
        sig = 1.4826 * np.median(np.abs(res[keep])) + 1e-6
        new = (res > -2.5 * sig) & (res < 4 * sig)
        if np.array_equal(new, keep) or new.sum() < a.shape[1] * 3:
            break
        keep = new
    # the smooth surface on the coarse grid, brought to full size
    coarse = (a @ coef).reshape(sh, sw).astype(np.float32)
    big = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
    floor = max(1e-3, float(np.percentile(z, 99)) * 0.05)
    return np.maximum(big, floor).astype(np.float32)


def make_normalizer(first: np.ndarray, full_scale: float, feature_px: float | None = None) -> Normalizer:
    """Build the normalizer from the first frame(s) of a recording.

    Parameters
    ----------
    first : ndarray, shape (H, W)
        A raw frame (or the median of the first few).
    full_scale : float
        Largest raw value.
    feature_px : float, optional
        Size of the largest feature; default a third of the frame height.
    """
    invert = detect_polarity(first, full_scale)
    img = first.astype(np.float32) / np.float32(full_scale)
    if invert:
        img = 1.0 - img
    if feature_px is None:
        feature_px = min(first.shape) / 3.0
    bg = estimate_background(img, feature_px)
    lit = bool(invert and float(np.median(1.0 - bg)) >= FRONT_LIGHT_LIT)
    return Normalizer(full_scale=float(full_scale), invert=bool(invert), background=bg, lit_background=lit)


def sample(img: np.ndarray, x: np.ndarray, y: np.ndarray, fill: float = np.nan) -> np.ndarray:
    """Bilinear samples of ``img`` at sub-pixel points.

    Parameters
    ----------
    img : ndarray, shape (H, W), float32
    x, y : ndarray, any shape (same), pixel coordinates (column, row); pixel
        centres at integers.
    fill : float
        Value outside the image.

    Returns
    -------
    ndarray, shape of ``x``, float32
    """
    shp = np.shape(x)
    if img.dtype == np.float32 and img.ndim == 2 and np.size(x) <= SMALL_SAMPLE:
        # a few points: the compiled sampler (OpenCV's call overhead is ~20 us)
        return _sample_points(img, np.asarray(x, np.float64).ravel(), np.asarray(y, np.float64).ravel(),
                              np.float32(fill)).reshape(shp)
    mx = np.ascontiguousarray(np.asarray(x, np.float32).reshape(-1, 1))
    my = np.ascontiguousarray(np.asarray(y, np.float32).reshape(-1, 1))
    if mx.shape[0] == 0:
        return np.zeros(shp, np.float32)
    if mx.shape[0] > 32000:  # cv2.remap limits a map's dimension; fold it
        n = mx.shape[0]
        cols = 1024
        rows = -(-n // cols)
        pad = rows * cols - n
        mx2 = np.pad(mx.ravel(), (0, pad), constant_values=-10).reshape(rows, cols)
        my2 = np.pad(my.ravel(), (0, pad), constant_values=-10).reshape(rows, cols)
        out = cv2.remap(img, mx2, my2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=float(fill) if np.isfinite(fill) else -1e30)
        out = out.ravel()[:n]
    else:
        out = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=float(fill) if np.isfinite(fill) else -1e30).ravel()
    if not np.isfinite(fill):
        out = out.astype(np.float32)
        out[out < -1e29] = np.nan
    return out.reshape(shp)


@njit(cache=True, inline="always")
def bilinear_inside(img, x, y):
    """Bilinear sample of ``img`` at (x, y) with ``0 <= x < W - 1`` and ``0 <= y < H - 1`` (not
    checked: the caller knows, e.g. for a whole segment inside the image)."""
    x0 = int(x)
    y0 = int(y)
    fx = x - x0
    fy = y - y0
    a = img[y0, x0] + (img[y0, x0 + 1] - img[y0, x0]) * fx
    b = img[y0 + 1, x0] + (img[y0 + 1, x0 + 1] - img[y0 + 1, x0]) * fx
    return a + (b - a) * fy


@njit(cache=True, inline="always")
def bilinear_at(img, x, y, fill):
    """Bilinear sample of ``img`` at (x, y) for compiled kernels; as :func:`sample`
    (pixels outside the image count as ``fill``)."""
    h, w = img.shape
    if x >= 0.0 and y >= 0.0 and x < w - 1 and y < h - 1:
        return bilinear_inside(img, x, y)
    if not (x > -1.0 and x < w and y > -1.0 and y < h):
        return fill
    x0 = int(np.floor(x))
    y0 = int(np.floor(y))
    fx = x - x0
    fy = y - y0
    # near the border: the neighbours with a non-zero weight, those outside the image as ``fill``
    v = 0.0
    for dy in range(2):
        wy = fy if dy else 1.0 - fy
        if wy == 0.0:
            continue
        for dx in range(2):
            wx = fx if dx else 1.0 - fx
            if wx == 0.0:
                continue
            yy = y0 + dy
            xx = x0 + dx
            p = img[yy, xx] if (0 <= xx < w and 0 <= yy < h) else fill
            v += wx * wy * p
    return v


#: up to this many points :func:`sample` uses the compiled sampler, beyond it OpenCV's remap
SMALL_SAMPLE = 4096


@njit(cache=True)
def _sample_points(img, x, y, fill):
    out = np.empty(x.size, np.float32)
    for i in range(x.size):
        out[i] = bilinear_at(img, x[i], y[i], fill)
    return out


def frame_quality(frame: np.ndarray, full_scale: float) -> tuple[bool, float]:
    """Whether a raw frame carries an image, and its saturated fraction.

    Returns
    -------
    usable : bool
        False for an (almost) uniform frame: all black, all white, blank.
    saturated : float
        Fraction of pixels at the full-scale value.
    """
    sub = frame[::4, ::4]
    if sub.dtype.kind == "u" and sub.dtype.itemsize <= 2 and sub.ndim == 2:
        # integer frames: the 0.5 and 99.5 % levels from a histogram (np.percentile costs ~0.15 ms a frame)
        lo, hi, n_sat = _histogram_levels(sub, 256 if sub.dtype.itemsize == 1 else 65536, float(full_scale))
        sat = n_sat / sub.size
    else:
        sat = float(np.count_nonzero(sub >= full_scale)) / sub.size
        lo, hi = np.percentile(sub, [0.5, 99.5])
    usable = (hi - lo) > 0.05 * full_scale
    return bool(usable), sat


@njit(cache=True)
def _histogram_levels(sub, n_levels, full_scale):
    """(0.5 % level, 99.5 % level, pixels at or above full scale) of an unsigned integer image."""
    hist = np.zeros(n_levels, np.int64)
    n_sat = 0
    for i in range(sub.shape[0]):
        for j in range(sub.shape[1]):
            v = sub[i, j]
            hist[v] += 1
            if v >= full_scale:
                n_sat += 1
    n = sub.shape[0] * sub.shape[1]
    lo = -1
    hi = -1
    acc = 0
    for k in range(n_levels):
        acc += hist[k]
        # the first level whose cumulative count reaches the fraction (as searchsorted, side left)
        if lo < 0 and acc >= 0.005 * n:
            lo = k
        if hi < 0 and acc >= 0.995 * n:
            hi = k
            break
    return lo, hi, n_sat


def in_view(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Which of the points (x, y px, shape (n, 2)) lie within an image of ``shape`` (h, w): between
    the first and the last pixel centres, both ways (bool, shape (n,))."""
    h, w = shape[:2]
    return (points[:, 0] >= 0) & (points[:, 0] <= w - 1) & (points[:, 1] >= 0) & (points[:, 1] <= h - 1)


def clamp(x: float, lo: float, hi: float) -> float:
    """``x`` limited to [lo, hi] (NaN stays NaN), for plain floats: np.clip costs ~10 us a call."""
    return min(max(x, lo), hi)


@lru_cache(maxsize=8)
def ray_directions(n_rays: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angles of ``n_rays`` evenly spread rays from 0 and their cosines and sines (read-only, cached:
    the drop's and the free surface's rays are cast every frame)."""
    ang = np.linspace(0, 2 * np.pi, n_rays, endpoint=False)
    out = (ang, np.cos(ang), np.sin(ang))
    for a in out:
        a.flags.writeable = False
    return out



def pixel_noise(img: np.ndarray) -> float:
    """Robust per-pixel noise sigma of an image: the MAD of neighbouring pixels' differences along
    the rows (every 2nd row and column, so that a blur does not correlate them), over sqrt(2)."""
    return 1.4826 * float(np.median(np.abs(np.diff(img[::2, ::2], axis=1)))) / float(np.sqrt(2.0))

#: a frame departs from the last one kept where more than this fraction of its pixels lies outside
#: the range that frame shows around them (see :func:`departure`); in the robustness grid's
#: recordings (fast closing arms, wrapping strips, small drops) at most 0.024 % of a frame departs
#: from the frame before, in the demo's 0.29 % (a drop falling 9 px a frame)
CORRUPT_FRACTION = 0.01
#: ... the neighbourhood, px: what moves by up to this between frames stays inside the range
DEPARTURE_REACH_PX = 16
#: ... the sampling step, px
DEPARTURE_STEP = 4


@dataclass(frozen=True)
class LocalRange:
    """The range of a feature map's values around each pixel (sampled), see :func:`departure`."""
    lo: np.ndarray
    hi: np.ndarray
    step: int

    @classmethod
    def of(cls, feature: np.ndarray, reach: float = DEPARTURE_REACH_PX,
           step: int = DEPARTURE_STEP) -> "LocalRange":
        f = np.ascontiguousarray(feature[::step, ::step])
        k = 2 * max(1, int(round(reach / step))) + 1
        kernel = np.ones((k, k), np.uint8)
        return cls(cv2.erode(f, kernel), cv2.dilate(f, kernel), step)


def departure(reference: LocalRange, frame: np.ndarray, threshold: float) -> float:
    """Fraction of a feature map's pixels outside the range a reference frame shows around them.

    A pixel counts where ``frame`` lies below the smallest or above the
    largest value the reference takes within its neighbourhood (``reach``
    px, :class:`LocalRange`) by more than ``threshold``.  Whatever moves by
    up to ``reach`` between the two frames (a drop, a strip arm sweeping
    across, the drop's refraction spot) finds its own value nearby in the
    reference (a thin arm sweeping faster leaves a trail of pixels counted,
    a small fraction of the frame); a decoding error or a transfer glitch puts
    values where the reference has nothing like them.

    Parameters
    ----------
    reference : LocalRange
    frame : ndarray, shape (H, W), float32
    threshold : float
        Departure counted, in feature-map units.
    """
    f = frame[::reference.step, ::reference.step]
    return float(_departure(reference.lo, reference.hi, f, np.float32(threshold)))


@njit(cache=True)
def _departure(lo, hi, f, thr):
    h, w = f.shape
    cnt = 0
    for i in range(h):
        for j in range(w):
            v = f[i, j]
            if v > hi[i, j] + thr or v < lo[i, j] - thr:
                cnt += 1
    return cnt / max(h * w, 1)


#: the steepest fall of a ray's profile is searched this far (px) either side of its level crossing
STEEPEST_REACH_PX = 1.5
#: ... its slope taken over twice this span, px (wider: a narrow rim's inner side, whose slope has the
#: other sign, pulls the steepest point outwards; narrower: it locks to the pixel grid)
STEEPEST_HALF_SPAN_PX = 0.5


@njit(cache=True)
def steepest_fall(prof, radii, jb, r0, step):
    """Sub-pixel radius of the steepest fall of a ray's profile ``prof`` (sampled at ``radii``,
    ``step`` px apart, falling outwards) near its level crossing ``r0`` between samples ``jb`` and
    ``jb + 1``: the largest drop over 1 px within ``STEEPEST_REACH_PX`` of the crossing, refined by
    a parabola through it and its neighbours; ``r0`` where the largest drop lies at the search's
    end or there is no fall.  A blurred step's steepest point is its edge whatever the levels on
    either side; the level crossing is not where a narrow bright rim's peak is lowered by the blur.
    """
    k = prof.size
    h = max(1, int(round(STEEPEST_HALF_SPAN_PX / step)))
    reach = int(round(STEEPEST_REACH_PX / step))
    lo = max(h + 1, jb - reach)
    hi = min(k - h - 2, jb + 1 + reach)
    if hi - lo < 2:
        return r0
    jg = -1
    best = -np.inf
    for j in range(lo, hi + 1):
        g = prof[j - h] - prof[j + h]
        if g > best:
            best = g
            jg = j
    if jg <= lo or jg >= hi or best <= 0:
        return r0
    g0 = prof[jg - 1 - h] - prof[jg - 1 + h]
    g2 = prof[jg + 1 - h] - prof[jg + 1 + h]
    den = g0 - 2.0 * best + g2
    off = 0.0
    if den < 0:
        off = min(max(0.5 * (g0 - g2) / den, -1.0), 1.0)
    return radii[jg] + off * step
