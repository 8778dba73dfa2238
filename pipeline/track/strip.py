"""The strip's centreline: found at rest, then tracked frame to frame.

The strip is a dark line about ``h`` pixels thick.  Its centreline is a chain
of nodes evenly spaced in arc length.  Each frame, starting from the previous
frame's chain, the feature map is sampled along every node's normal and the
line's two edges are located at sub-pixel precision: each edge is the
half-way crossing between the strip's level and the level just beyond it on
that side.  Where both edges are clean the centre is their midpoint; where one
side is hidden (the drop is attached there, the strip touches itself or lies
on a dark support) the centre is the other edge moved by ``h/2``; where both
are hidden the displacement is interpolated along the chain.  The two ends
are found along the tangent.  The chain is then resampled evenly in arc
length; the measured length gives the stretch, and the output is scaled to
the known length L.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit
from scipy.ndimage import median_filter

from pipeline.track.image import bilinear_at, bilinear_inside, clamp, in_view, sample


@dataclass
class StripState:
    """A tracked strip centreline (pixels, image axes: x column, y row down).

    Attributes
    ----------
    nodes : ndarray, shape (M, 2)
        Node positions (x, y), evenly spaced in arc length from the left end.
    thickness : float
        Apparent thickness h (distance between the half-way edges), px.
    level : float
        Feature level of the strip's core.
    length : float
        Measured centreline length, px.
    observed : float
        Fraction of nodes with at least one clean edge in the last update.
    thickness_clean : bool
        True when the thickness was measured with background on both sides
        (False: next to a dark support; it is measured again once the strip
        lifts off).
    """

    nodes: np.ndarray
    thickness: float
    level: float
    length: float
    observed: float = 1.0
    thickness_clean: bool = True
    rest_length: float | None = None
    held: bool = False
    #: dry nodes of the last update dark on both sides without a clean two-edge observation, off
    #: the support and clear of the contact lines' meniscus (inside the drop's silhouette)
    hidden_nodes: int = 0
    #: per node: its position comes from this frame's image (an edge, the ridge inside the
    #: silhouette, the support it lies on); False where inferred: interpolated across unobserved
    #: nodes, bridged (:func:`bridge_hidden`) or carried (:func:`carry_hidden_ends`).  None: all.
    measured: np.ndarray | None = None
    #: the update cut a stretch where the chain doubled back (see :func:`doubling_back`): the arc
    #: lengths beyond it changed, so positions held along the chain (contact lines) are to be
    #: placed on it again
    cut_back: bool = False

    @property
    def measured_fraction(self) -> float:
        """Fraction of nodes placed from this frame's image (``measured``; without it: ``observed``).

        Unlike ``observed`` it leaves out nodes seen with an edge but then
        replaced (a dry end carried by continuity, a bridged stretch).
        """
        return float(np.mean(self.measured)) if self.measured is not None else self.observed

    def frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit tangents and normals of the nodes, each shape (M, 2).

        The normal is the tangent turned towards the image's top for a strip
        running left to right: it points to the strip's upper (wet) face.
        """
        return tangents_normals(self.nodes)


def tangents_normals(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents and (upper-face) normals of a chain, each shape (M, 2)."""
    return _tangents_normals(np.ascontiguousarray(nodes, dtype=np.float64))


@njit(cache=True)
def _tangents_normals(nodes):
    m = nodes.shape[0]
    t = np.empty((m, 2))
    q = np.empty((m, 2))
    for i in range(m):
        a = i - 1 if i > 0 else 0
        b = i + 1 if i < m - 1 else m - 1
        tx = nodes[b, 0] - nodes[a, 0]
        ty = nodes[b, 1] - nodes[a, 1]
        n = np.hypot(tx, ty)
        if n < 1e-12:
            n = 1e-12
        t[i, 0] = tx / n
        t[i, 1] = ty / n
        q[i, 0] = t[i, 1]
        q[i, 1] = -t[i, 0]
    return t, q


def even_spacing(length: float, m: int) -> np.ndarray:
    """np.linspace(0, length, m), without its ~30 us of overhead (called several times a frame)."""
    if m < 2:
        return np.zeros(m) if m == 1 else np.empty(0)
    out = np.arange(m, dtype=np.float64) * (length / (m - 1))
    out[-1] = length
    return out


def arc_length(nodes: np.ndarray) -> np.ndarray:
    """Cumulative arc length of a chain, shape (M,), px."""
    return _arc_length(np.ascontiguousarray(nodes, dtype=np.float64))


@njit(cache=True)
def _arc_length(nodes):
    m = nodes.shape[0]
    s = np.zeros(m)
    for i in range(1, m):
        s[i] = s[i - 1] + np.hypot(nodes[i, 0] - nodes[i - 1, 0], nodes[i, 1] - nodes[i - 1, 1])
    return s


def resample(nodes: np.ndarray, m: int) -> np.ndarray:
    """Chain resampled to ``m`` nodes evenly spaced in arc length, shape (m, 2)."""
    return _resample(np.ascontiguousarray(nodes, dtype=np.float64), int(m))


@njit(cache=True)
def _resample(nodes, m):
    s = _arc_length(nodes)
    u = np.linspace(0.0, s[-1], m)
    out = np.empty((m, 2))
    out[:, 0] = np.interp(u, s, nodes[:, 0])
    out[:, 1] = np.interp(u, s, nodes[:, 1])
    return out


#: a profile across the strip whose peak is below this fraction of the strip's level has its
#: contrast spread wider than the strip by blur (a fast arm's motion during the exposure): its
#: edges are taken relative to its own peak (see :func:`edges_along_normals`, ``spread``)
SPREAD_PEAK = 0.8
#: ... and below this fraction of the level it holds no strip (an arm moving by 3 h during the
#: exposure still keeps about a third of its contrast)
SPREAD_WEAK = 0.25


@njit(cache=True)
def _normal_profiles(feature, nodes, normals, u):
    """Bilinear profiles of ``feature`` along each node's normal at offsets ``u``, shape (M, K) float32."""
    h, w = feature.shape
    m = nodes.shape[0]
    k = u.size
    prof = np.empty((m, k), np.float32)
    for i in range(m):
        x0, y0, nx, ny = nodes[i, 0], nodes[i, 1], normals[i, 0], normals[i, 1]
        xa, xb = x0 + nx * u[0], x0 + nx * u[k - 1]
        ya, yb = y0 + ny * u[0], y0 + ny * u[k - 1]
        if min(xa, xb) >= 0.0 and min(ya, yb) >= 0.0 and max(xa, xb) < w - 1 and max(ya, yb) < h - 1:
            # the whole profile inside the image (a segment: its ends are): no border cases
            for j in range(k):
                prof[i, j] = bilinear_inside(feature, x0 + nx * u[j], y0 + ny * u[j])
        else:
            for j in range(k):
                prof[i, j] = bilinear_at(feature, x0 + nx * u[j], y0 + ny * u[j], np.float32(0.0))
    return prof


@njit(cache=True)
def _edges_kernel(prof, win_i, half_i, nb, reach_i, level, min_contrast, lo_i, hi_i, spread):
    """Edge search on normal profiles (see :func:`edges_along_normals`).

    prof : (M, K) float32 profiles, centre at K // 2.  lo_i, hi_i : (M,) int,
    the range of indices where the core may lie (the core search is clipped
    to it).  Returns fractional indices of the upper (increasing index) and
    lower edges (NaN where hidden or absent), the core level (``spread``: the
    profile's peak across the strip) and the levels beyond each edge.
    """
    m, k = prof.shape
    c = k // 2
    top = np.full(m, np.nan)
    bot = np.full(m, np.nan)
    core = np.zeros(m)
    out_t = np.zeros(m)
    out_b = np.zeros(m)
    lvl = level
    if lvl < 0:
        # median of the profiles' maxima near the centre
        mx = np.empty(m)
        for i in range(m):
            best = -1e30
            for j in range(max(0, c - win_i), min(k, c + win_i + 1)):
                if prof[i, j] > best:
                    best = prof[i, j]
            mx[i] = best
        lvl = np.median(mx)
    for i in range(m):
        j0 = c
        j_lo = max(0, c - win_i, lo_i[i])
        j_hi = min(k - 1, c + win_i, hi_i[i])
        if prof[i, c] <= 0.6 * lvl and j_lo <= j_hi:
            best = -1e30
            for j in range(j_lo, j_hi + 1):
                if prof[i, j] > best:
                    best = prof[i, j]
                    j0 = j
        core[i] = prof[i, j0]
        lvl_i = lvl
        if spread:
            # the profile's own peak across the strip (within h/2 of the core, above the floor):
            # motion across a fast arm during the exposure spreads the strip's contrast over the
            # distance it moves and lowers its peak.  Below SPREAD_PEAK of the level, the level's
            # half-way would lie near or above the lowered top, where noise moves the crossing
            # most or none is found: the edges are taken at the same fraction of the profile's own
            # peak as the half-way of the level is of a peak at SPREAD_PEAK (no jump there)
            pk = core[i]
            for j in range(max(0, j0 - half_i, lo_i[i]), min(k - 1, j0 + half_i, hi_i[i]) + 1):
                if prof[i, j] > pk:
                    pk = prof[i, j]
            core[i] = pk
            lvl_i = min(lvl, pk / SPREAD_PEAK)
            weak = pk < SPREAD_WEAK * lvl
        else:
            weak = core[i] < 0.5 * lvl
        for sign in (1, -1):
            a = j0 + sign * (half_i + nb)
            b = j0 + sign * (half_i + 2 * nb)
            lo = max(0, min(a, b))
            hi = min(k - 1, max(a, b))
            acc = 0.0
            cnt = 0
            for j in range(lo, hi + 1):
                acc += prof[i, j]
                cnt += 1
            out = acc / max(cnt, 1)
            if sign > 0:
                out_t[i] = out
            else:
                out_b[i] = out
            lim = j0 + sign * reach_i
            if lvl_i < lvl:
                # spread: just beyond the strip's thickness still lies on the smear; the level
                # beyond is the lowest one along the search (a 3-sample mean, against noise),
                # which must lie clearly below the smear's peak
                lo = max(0, min(j0 + sign, lim))
                hi = min(k - 1, max(j0 + sign, lim))
                out = 1e30
                for j in range(lo + 1, hi):
                    v = (prof[i, j - 1] + prof[i, j] + prof[i, j + 1]) / 3.0
                    if v < out:
                        out = v
                if out > 0.5 * core[i]:
                    continue
            if weak or lvl - out <= min_contrast * lvl:
                continue
            mid = 0.5 * (lvl_i + out)
            j = j0 + sign
            cap = max(core[i], lvl) + 0.1 * lvl
            while 0 <= j < k and (j - lim) * sign <= 0:
                if prof[i, j] > cap:
                    # something darker than the strip lies between: the drop, not an edge
                    break
                if prof[i, j] < mid:
                    p0 = prof[i, j - sign]
                    p1 = prof[i, j]
                    f = (p0 - mid) / (p0 - p1) if p0 != p1 else 0.5
                    f = min(max(f, 0.0), 1.0)
                    if sign > 0:
                        top[i] = j - 1 + f
                    else:
                        bot[i] = j + 1 - f
                    break
                j += sign
    return top, bot, core, out_t, out_b


def _first_crossing(prof: np.ndarray, start: np.ndarray, mid: np.ndarray, direction: int,
                    stop: np.ndarray) -> np.ndarray:
    """Sub-sample index where each profile first falls below ``mid`` from ``start``.

    Parameters
    ----------
    prof : ndarray, shape (M, K)
    start : ndarray, shape (M,) int
        Index to start from (inside the strip).
    mid : ndarray, shape (M,)
    direction : +1 or -1
    stop : ndarray, shape (M,) int
        Last index to look at (inclusive, in the search direction).

    Returns
    -------
    ndarray, shape (M,), fractional index or NaN when there is no crossing.
    """
    m, k = prof.shape
    j = np.arange(k)[None, :]
    if direction > 0:
        window = (j > start[:, None]) & (j <= stop[:, None])
    else:
        window = (j < start[:, None]) & (j >= stop[:, None])
    below = (prof < mid[:, None]) & window
    anyb = below.any(axis=1)
    if direction > 0:
        idx = np.argmax(below, axis=1)
        prev = idx - 1
    else:
        idx = k - 1 - np.argmax(below[:, ::-1], axis=1)
        prev = idx + 1
    prev = np.clip(prev, 0, k - 1)
    rows = np.arange(m)
    p0 = prof[rows, prev]
    p1 = prof[rows, idx]
    den = np.where(np.abs(p0 - p1) < 1e-9, 1e-9, p0 - p1)
    frac = np.clip((p0 - mid) / den, 0.0, 1.0)
    out = prev + direction * frac
    return np.where(anyb, out, np.nan)


def edges_along_normals(feature: np.ndarray, nodes: np.ndarray, normals: np.ndarray,
                        half: float, level: float, search: float, step: float = 0.5,
                        min_contrast: float = 0.2, floor: tuple[float, float] | None = None,
                        spread: bool = False):
    """Sub-pixel upper and lower edges of the strip along each node's normal.

    Parameters
    ----------
    feature : ndarray, shape (H, W), float32
    nodes, normals : ndarray, shape (M, 2)
    half : float
        Expected half thickness, px.
    level : float or None
        Strip core level; None: taken from each profile's maximum.
    search : float
        Search beyond the half thickness, px.
    step : float
        Sampling step along the normal, px.
    min_contrast : float
        An edge counts as visible when the level beyond it is below the
        strip's by at least this fraction of the strip's level.
    floor : (a, b), optional
        The rest line ``y = a x + b`` (px) of the centreline on a rigid
        support: the strip's core is not looked for more than ``half / 2``
        below it.  What lies below the support is never the strip (a shiny
        support's mirror image of the lifting strip, as dark as the strip
        and as sharp, would otherwise win the core search when the strip
        lifts off faster than a node's prediction); the edges themselves are
        still searched on the whole profile (the lower edge against a grey
        support).
    spread : bool
        Allow for a strip whose contrast blur has spread wider than the strip
        (an arm turning fast moves by more than its thickness during the
        exposure: its profile is a plateau lowered to about ``level`` h / d,
        d the distance moved, keeping its integral).  Where a profile's peak
        (within h/2 of its core) is below ``SPREAD_PEAK`` of ``level``, its
        edges are the crossings of the level half-way between ``peak /
        SPREAD_PEAK`` and the level beyond (the same fraction of its own
        peak as the half-way of ``level`` is of a peak at ``SPREAD_PEAK``):
        the half-way of ``level`` would lie near or above the plateau, where
        noise moves a crossing most or none is found.  The level beyond is
        the lowest along the search on that side (just beyond h the profile
        still lies on the smear), and must be below half the peak (no edge
        otherwise: the smear runs into something as dark).  Their midpoint is the
        strip at mid-exposure, their distance about :func:`spread_width`.
        Profiles whose peak is below ``SPREAD_WEAK`` of ``level`` have no
        edges.  False: the half-way of ``level`` everywhere, and no edges on
        a profile whose core is below half the level.

    Returns
    -------
    top, bot : ndarray, shape (M,)
        Offsets (px, along the normal) of the upper and lower edges; NaN where
        that edge is hidden or absent.
    core : ndarray, shape (M,)
        Core level found in each profile (``spread``: its peak across the
        strip, within h/2 of the core).
    out_top, out_bot : ndarray, shape (M,)
        Levels just beyond the expected edges.
    """
    nh = int(np.ceil((half + search + 4.0) / step))
    u = np.arange(-nh, nh + 1) * step
    prof = _normal_profiles(feature, np.ascontiguousarray(nodes, dtype=np.float64),
                            np.ascontiguousarray(normals, dtype=np.float64), u)
    win_i = int(round((half + search) / step))
    lvl = -1.0 if level is None else float(level)
    lo_i = np.zeros(nodes.shape[0], np.int64)
    hi_i = np.full(nodes.shape[0], u.size - 1, np.int64)
    if floor is not None:
        # offsets u along the normal below the floor: g0 + u g1 > 0 (y down the image)
        a, b = floor
        g0 = nodes[:, 1] - (a * nodes[:, 0] + b) - 0.5 * half
        g1 = normals[:, 1] - a * normals[:, 0]
        par = np.abs(g1) <= 1e-6                # the normal runs along the floor
        up = (g1 < 0) & ~par                    # it points away from the floor: the core lies at u >= u_f
        u_f = -g0 / np.where(par, 1.0, g1)
        j_f = np.clip((u_f - u[0]) / step, -1.0, u.size + 1.0)
        lo_i = np.where(up, np.ceil(j_f), np.where(par & (g0 > 0), u.size, 0)).astype(np.int64)
        hi_i = np.where(~up & ~par, np.floor(j_f), u.size - 1).astype(np.int64)
    top, bot, core, out_top, out_bot = _edges_kernel(prof, win_i, int(round(half / step)),
                                                     int(round(2.5 / step)),
                                                     int(round((2 * half + search) / step)), lvl, min_contrast,
                                                     lo_i, hi_i, bool(spread))
    top = u[0] + top * step
    bot = u[0] + bot * step
    return top, bot, core, out_top, out_bot


def spread_width(thickness: float, level: float, peak: np.ndarray) -> np.ndarray:
    """Expected distance between the edges of a strip whose profile peaks at ``peak``, px.

    Blur keeps the strip's integrated contrast (``level`` x h): a motion by
    d > h during the exposure spreads it into a plateau about ``level h /
    d`` high and d wide, with ramps about h wide.  The edges of
    :func:`edges_along_normals` (``spread``) lie at the fraction ``0.5 /
    SPREAD_PEAK`` of the peak up the ramps, so about ``h (level / peak - (1
    / SPREAD_PEAK - 1))`` apart; a peak at or above ``SPREAD_PEAK`` of the
    level gives h (the plain half-way edges).
    """
    r = level / np.maximum(peak, SPREAD_WEAK * level)
    return thickness * np.maximum(1.0, r - (1.0 / SPREAD_PEAK - 1.0))


#: a strip seen too wide, with the level beyond one edge below this fraction of the strip's level
#: and above the background beyond the other, has its edges taken again against that level: a
#: sliver of the front-lit drop beside it (see :func:`sliver_pair`)
SLIVER_LEVEL = 0.8


def sliver_pair(feature: np.ndarray, nodes: np.ndarray, normals: np.ndarray, top: np.ndarray, bot: np.ndarray,
                shelf: np.ndarray, step: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Edges of a strip seen too wide, taken against the level on its lighter side.

    A front-lit strip lying in front of the drop, its arm along the drop's
    outline where the drop bulges past it by a few px: on one side the drop's
    grey body, on the other a sliver of the same body a few px wide, then the
    background.  The half-way crossing of the level beyond each edge (the
    background, measured 2.5-5 px past the expected edge) falls on the sliver's
    outer edge on that side, so the pair comes out too wide and neither lone
    edge can be told from the outline.  Both edges are then searched again,
    outward from the profile's peak between them, at the half-way between the
    strip's peak and ``shelf`` (the lighter side's level): the strip's own
    edges against the drop's body on both sides.

    Parameters
    ----------
    feature : ndarray, shape (H, W)
    nodes, normals : ndarray, shape (n, 2)
    top, bot : ndarray, shape (n,)
        The first edges' offsets along the normals (px), the pair too wide.
    shelf : ndarray, shape (n,)
        The level beyond the edge on the lighter side (the drop's body; feature units).

    Returns
    -------
    top, bot : ndarray, shape (n,); NaN where an edge is not crossed within the first pair.
    """
    n = nodes.shape[0]
    if n == 0:
        return np.empty(0), np.empty(0)
    lo, hi = float(np.min(bot)) - 1.0, float(np.max(top)) + 1.0
    u = np.arange(np.floor(lo / step), np.ceil(hi / step) + 1) * step
    prof = _normal_profiles(feature, np.ascontiguousarray(nodes, dtype=np.float64),
                            np.ascontiguousarray(normals, dtype=np.float64), u).astype(np.float64)
    inside = (u[None, :] >= bot[:, None]) & (u[None, :] <= top[:, None])
    j_pk = np.argmax(np.where(inside, prof, -np.inf), axis=1)
    pk = prof[np.arange(n), j_pk]
    mid = 0.5 * (pk + shelf)
    j_top = np.clip(np.ceil((top - u[0]) / step).astype(int) + 1, 0, u.size - 1)
    j_bot = np.clip(np.floor((bot - u[0]) / step).astype(int) - 1, 0, u.size - 1)
    t = _first_crossing(prof, j_pk, mid, 1, j_top)
    b = _first_crossing(prof, j_pk, mid, -1, j_bot)
    return u[0] + t * step, u[0] + b * step


def ridge_inside(feature: np.ndarray, nodes: np.ndarray, normals: np.ndarray, half: float, sign: np.ndarray,
                 noise: float, reach: float = 2.0, step: float = 0.5) -> np.ndarray:
    """Centre of the strip where it lies inside the drop's silhouette (no clean edge).

    The strip differs only slightly from the drop there (lighter in a backlit
    image).  A matched filter (mean over the strip's thickness minus the mean
    of two flanks 2 px wide) is evaluated at offsets within ``reach`` of the
    prediction; its extremum of the expected sign, when significant (4 noise
    standard deviations of the filter), gives the offset, refined by a
    parabola.

    Parameters
    ----------
    feature : ndarray, shape (H, W), float32
    nodes, normals : ndarray, shape (n, 2)
    half : float
        Half thickness, px.
    sign : ndarray, shape (n,)
        +1 where the strip is darker than its surroundings, -1 where lighter.
    noise : float
        Standard deviation of the feature map's noise.

    Returns
    -------
    ndarray, shape (n,): offsets along the normal, px; NaN where not significant.
    """
    n = nodes.shape[0]
    if n == 0:
        return np.empty(0)
    nh = int(np.ceil((reach + half + 2.5) / step))
    u = np.arange(-nh, nh + 1) * step
    prof = _normal_profiles(feature, np.ascontiguousarray(nodes, dtype=np.float64),
                            np.ascontiguousarray(normals, dtype=np.float64), u)
    cs = np.arange(-reach, reach + step / 2, step)
    resp = np.empty((n, cs.size))
    n_in = 0
    for k, c in enumerate(cs):
        d = np.abs(u - c)
        inner = d <= 0.8 * half
        flank = (d >= half + 0.5) & (d <= half + 2.5)
        n_in = int(inner.sum())
        resp[:, k] = prof[:, inner].mean(axis=1) - prof[:, flank].mean(axis=1)
    resp *= sign[:, None]
    kbest = np.argmax(resp, axis=1)
    rows = np.arange(n)
    best = resp[rows, kbest]
    # parabolic refinement
    k0 = np.clip(kbest, 1, cs.size - 2)
    y0, y1, y2 = resp[rows, k0 - 1], resp[rows, k0], resp[rows, k0 + 1]
    den = y0 - 2 * y1 + y2
    frac = np.where(np.abs(den) > 1e-12, 0.5 * (y0 - y2) / np.where(np.abs(den) > 1e-12, den, 1.0), 0.0)
    off = cs[k0] + np.clip(frac, -1, 1) * step
    sig = 4.0 * noise * np.sqrt(1.0 / max(n_in, 1) + 0.5 / (2.0 / step))
    inside = (kbest > 0) & (kbest < cs.size - 1)
    return np.where((best > sig) & inside, off, np.nan)


def gap_lift(feature: np.ndarray, nodes: np.ndarray, normals: np.ndarray, half: float, level: float,
             search: float, noise: float | None, step: float = 0.25,
             resolved: np.ndarray | None = None) -> np.ndarray:
    """Centre offset of a strip lifted just off the support, from the gap under it.

    Along each normal (positive: away from the support) the gap is the
    lowest feature level from 3 px below the node to 1 px above it (further
    up it would be a gap above the strip, at the drop's outline); the strip
    is the highest level within a thickness beyond it, the support the
    highest within 3 px short of it.  The gap counts when it is below both
    the support and the strip by a contrast above the noise.  The lower edge
    is then the half-way crossing between the background level (0, which a
    resolved gap reaches) and the strip's local level or, where blur fills a
    gap narrower than itself, between the gap's and the strip's local levels
    (then the lift comes out up to ~1 px high for that frame, until the edge
    search sees the gap); the centre lies half a thickness beyond.

    Parameters
    ----------
    feature : ndarray, shape (H, W)
    nodes, normals : ndarray, shape (M, 2)
        Nodes near the support (x, y px) and unit normals pointing away from it.
    half : float
        Half thickness, px.
    level : float
        Strip core level (sets the contrast floor).
    search : float
        Furthest centre offset accepted, px.
    noise : float or None
        Feature-map noise per pixel.
    resolved : ndarray of bool, shape (M,), optional
        Nodes where only a resolved gap counts (its dip below half the
        strip's level, where the half-way crossing is unbiased): over a
        shiny support's mirror image the gap between the strip and its
        image is twice the lift, so it shows as a dip from a lift of a
        fraction of a pixel, and the blurred-dip crossing (half-way between
        dip and strip) would lift a strip still resting by up to h/4.

    Returns
    -------
    ndarray, shape (M,)
        Centre offsets along the normals, px; NaN where no gap shows.
    """
    m = nodes.shape[0]
    if m == 0:
        return np.empty(0)
    u = np.arange(-6.0, 3.0 + 2 * half + 2.0 + step / 2, step)
    px = nodes[:, 0:1] + normals[:, 0:1] * u[None, :]
    py = nodes[:, 1:2] + normals[:, 1:2] * u[None, :]
    prof = sample(feature, px, py, fill=0.0)
    thr = max(0.15 * level, 5.0 * (noise or 0.0))
    gwin = (u >= -3.0) & (u <= 1.0)
    rows = np.arange(m)
    jg = np.argmin(np.where(gwin[None, :], prof, np.inf), axis=1)
    pg = prof[rows, jg]
    ug = u[jg][:, None]
    beyond = (u[None, :] > ug) & (u[None, :] <= ug + 2 * half + 2.0)
    strip_lvl = np.where(beyond, prof, -np.inf).max(axis=1)
    below = (u[None, :] < ug) & (u[None, :] >= ug - 3.0)
    floor_lvl = np.where(below, prof, -np.inf).max(axis=1)
    ok = (strip_lvl - pg >= thr) & (floor_lvl - pg >= thr)
    if resolved is not None:
        ok &= ~(resolved & (pg >= 0.5 * strip_lvl))
    mid = np.where(pg < 0.5 * strip_lvl, 0.5 * strip_lvl, 0.5 * (pg + strip_lvl))
    # the first sample beyond the gap back up at the half-way level
    after = (np.arange(u.size)[None, :] > jg[:, None]) & (prof >= mid[:, None])
    ok &= after.any(axis=1)
    j = np.maximum(np.argmax(after, axis=1), 1)
    p0, p1 = prof[rows, j - 1], prof[rows, j]
    f = np.where(p1 != p0, (mid - p0) / np.where(p1 != p0, p1 - p0, 1.0), 0.5)
    c = u[j - 1] + f * step + half
    return np.where(ok & (c <= search), c, np.nan)


#: a node hidden under the drop this close (px) to its rest line, with no gap (lower edge) under it,
#: lies on the support (see update_strip)
FLOOR_SNAP_PX = 1.0
#: ... unless what lies below is this dark (fraction of the strip's level: a shiny support's mirror
#: image, a black support): then it stays where it is
RESTING_DARK = 0.9
#: nodes either side of a stretch lifted off the support (see gap_lift) left to the interpolation
GAP_MARGIN_NODES = 2
#: next to a contact line (px beyond the wet zone's 2 px margin) the meniscus darkens the strip's
#: side: a dry node there is not taken as lying inside the drop's silhouette
MENISCUS_PX = 4.0
#: inside the wet zone a lone edge is taken up to this share of the node's predicted move from the
#: prediction, where that exceeds ``single_max`` (see update_strip)
LONE_EDGE_PER_MOVE = 0.5
#: where the drop is a dim body inside a bright rim (a clear drop front-lit), a side of a dry node
#: brighter than this fraction of the strip's level is the rim or a highlight, not the silhouette
#: hiding the strip (see update_strip, ``dim_body``)
DIM_BODY_BRIGHT = 1.3
#: ... and a profile across a node peaking above this fraction of the strip's level is the rim or the
#: highlight: no edge of the strip's (see update_strip, ``dim_body``)
DIM_BODY_PEAK = 1.2


def measure_rest(feature: np.ndarray, drop_mask: np.ndarray | None = None,
                 min_fraction: float = 0.15, thickness_hint: float | None = None,
                 slope: float | None = None) -> StripState | None:
    """Find the flat strip at rest in a feature map.

    Parameters
    ----------
    feature : ndarray, shape (H, W), float32
    drop_mask : ndarray, shape (H, W), bool, optional
        Pixels to ignore (the drop).
    min_fraction : float
        The strip must span at least this fraction of the image width.
    thickness_hint : float, optional
        Known thickness (px), used when the lower edge cannot be measured
        against a clean background (dark or shiny support).
    slope : float, optional
        The strip's tilt (dy/dx) where already known (a first pass on the same
        frame): the tilt search is skipped.

    Returns
    -------
    StripState or None when no long horizontal dark line is found.
    """
    h, w = feature.shape
    f = feature.copy()
    if drop_mask is not None:
        f[drop_mask] = 0.0
    # the strip: the upper-most row band that is dark over a long run of columns
    colmax = f.max(axis=0)
    strong = colmax > 0.25
    if strong.mean() < min_fraction:
        return None
    # the strip's tilt in the image (a tilted camera): the shear of the rows under which the
    # upper-most strong band is darkest along its whole length
    xc = 0.5 * (w - 1)
    best_guess = None
    slopes = np.tan(np.deg2rad(np.arange(-REST_TILT_MAX_DEG, REST_TILT_MAX_DEG + 1e-9, REST_TILT_STEP_DEG))) \
        if slope is None else [float(slope)]
    for sl in slopes:
        g = f if sl == 0.0 else cv2.warpAffine(
            f, np.array([[1.0, 0.0, 0.0], [sl, 1.0, -sl * xc]]), (w, h),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        y_row = _upper_band_row(g, strong, h, thickness_hint)
        if y_row is None:
            continue
        if best_guess is None or y_row[1] > best_guess[2] + 1e-6 or \
                (abs(y_row[1] - best_guess[2]) <= 1e-6 and abs(sl) < abs(best_guess[0])):
            best_guess = (float(sl), y_row[0], y_row[1])
    if best_guess is None:
        return None
    slope, y_guess, _ = best_guess
    line = (slope, y_guess - slope * xc)
    found = None
    for _pass in range(4):
        again = _rest_along_line(f, line, min_fraction, thickness_hint)
        if again is None:
            if found is None:
                return None
            break
        if found is not None and again[6] - again[5] < found[6] - found[5]:
            break   # the run shrinks
        if found is not None and again[6] - again[5] == found[6] - found[5]:
            found = again   # the run no longer grows: the pass along the line found last
            break
        found = again
        a, b = found[0], found[1]
        if max(abs(b - line[1]), abs((a - line[0]) * (w - 1) + b - line[1])) < 0.5:
            break   # along the line searched (within 0.5 px across the image): level, or the tilt found
        line = (a, b)
    a, b, thick, level, thick_clean, c0, c1 = found
    # sub-pixel ends along the row
    xl = _end_along_row(f, c0, a, b, level, -1)
    xr = _end_along_row(f, c1, a, b, level, +1)
    m = max(8, int(round(xr - xl)) + 1)
    xs = np.linspace(xl, xr, m)
    nodes = np.column_stack([xs, a * xs + b])
    return StripState(nodes=nodes, thickness=thick, level=level, length=float(arc_length(nodes)[-1]),
                      thickness_clean=thick_clean)



#: a strip found as a step of the support's upper edge (see :func:`shelf_rest`) stands at least this
#: many px above the support's surface beside it ...
#: a strip end at rest followed beyond the straight dark line (see extend_rest_ends): each step's centre
#: within this many px of the end's tangent, and the whole extension at most this share of the line
CURL_STEP_DEV_PX = 0.75
CURL_MAX_SHARE = 0.5


def extend_rest_ends(feature: np.ndarray, rest: StripState) -> tuple[StripState, tuple[int, int]]:
    """The strip at rest followed beyond each end of its straight rest line, where it curls up.

    A thin film seldom lies flat: an end lifted off the support curves away
    from the straight line :func:`measure_rest` (and the support's step,
    :func:`shelf_rest`) find, and the chain started short of the tip, which
    the end search, along the end's tangent, does not follow (the grid's
    flat scene with its last quarter curled up by 2-3 px at the tip: 10-15
    px worst frame).  From each end the band is followed in 1 px steps
    along the end's tangent (its direction over the last 5 steps): across
    each step its upper edge (the half-way crossing of the strip's level,
    going up from the band's peak near the step) places the centre half
    the thickness below it.  A step is taken while the band's peak is at
    least 0.6 of the level, the centre lies within ``CURL_STEP_DEV_PX`` of
    the tangent, not below the rest line (the support), and in the image;
    at most ``CURL_MAX_SHARE`` of the line's length is added.  Beyond a flat
    end nothing is taken: there the upper edge found is the support's, a
    thickness below the line, or none.

    Returns
    -------
    (StripState, (n_left, n_right)): the rest with the nodes added (1 px
    apart), and how many were added at each end (0, 0: ``rest`` itself).
    """
    nodes = rest.nodes
    if nodes.shape[0] < 6:
        return rest, (0, 0)
    h, w = feature.shape
    a, b = np.polyfit(nodes[:, 0], nodes[:, 1], 1)
    half = 0.5 * rest.thickness
    level = rest.level
    u = np.arange(-(2 * half + 2.0), half + 4.0 + 1e-9, 0.25)
    core_win = np.abs(u) <= half + 1.5
    max_steps = int(CURL_MAX_SHARE * rest.length)
    added = []
    for side in (-1, 1):
        pts = list(nodes[::-1][:6][::-1]) if side > 0 else list(nodes[:6][::-1])   # the end last
        ext = []
        for _ in range(max_steps):
            back = np.asarray(pts[-6])
            p = np.asarray(pts[-1])
            t = p - back
            t = t / max(float(np.hypot(*t)), 1e-9)
            c = p + t
            n_up = np.array([t[1], -t[0]]) if t[0] > 0 else np.array([-t[1], t[0]])   # towards -y
            ends = c + np.outer(u[[0, -1]], n_up)
            if ends.min() < 1 or ends[:, 0].max() > w - 2 or ends[:, 1].max() > h - 2:
                break
            prof = _normal_profiles(feature, c[None, :].astype(np.float64), n_up[None, :].astype(np.float64), u)
            j0 = int(np.flatnonzero(core_win)[np.argmax(prof[0, core_win])])
            if prof[0, j0] < 0.6 * level:
                break
            jc = _first_crossing(prof, np.array([j0]), np.array([0.5 * level]), 1, np.array([u.size - 1]))[0]
            if not np.isfinite(jc):
                break
            u_c = u[0] + jc * (u[1] - u[0]) - half
            if abs(u_c) > (CURL_STEP_DEV_PX if ext else half):
                break   # (the first step: the straight line ends where the lift reaches the blur, ~1 px)
            q = c + u_c * n_up
            if q[1] > a * q[0] + b + 0.5:
                break   # below the rest line: the support's edge beyond a flat end
            pts.append(q)
            ext.append(q)
        added.append(ext)
    if not added[0] and not added[1]:
        return rest, (0, 0)
    left = np.array(added[0][::-1]).reshape(-1, 2)
    right = np.array(added[1]).reshape(-1, 2)
    chain = np.vstack([left, nodes, right])
    return StripState(nodes=chain, thickness=rest.thickness, level=rest.level,
                      length=float(arc_length(chain)[-1]), thickness_clean=rest.thickness_clean), \
        (len(added[0]), len(added[1]))


SHELF_MIN_STEP_PX = 1.5
#: ... and its top edge scatters about its line by at most this (px, robust sigma)
SHELF_MAX_SCATTER_PX = 0.6
#: ... and its run of columns is sought over at most this many columns (every k-th beyond)
SHELF_MAX_COLUMNS = 512


def _upper_edges(f: np.ndarray, mid: np.ndarray) -> np.ndarray:
    """Per column, the upper edge (sub-pixel row) of the run above ``mid`` that reaches the image's
    bottom, NaN where the bottom rows are not above it."""
    h, w = f.shape
    bottom = (f[-3:] > mid[None, :]).all(axis=0)
    edge = np.full(w, np.nan)
    for x in np.flatnonzero(bottom):
        edge[x] = _edge_above(f, x, h - 1, float(mid[x]))
    return edge


def _edge_above(f: np.ndarray, x: int, r: int, m: float) -> float:
    """Sub-pixel row where column ``x`` of ``f``, climbing from row ``r`` while above ``m``, falls to
    it (NaN where it reaches the top)."""
    while r > 0 and f[r - 1, x] > m:
        r -= 1
    if r == 0:
        return np.nan
    p0, p1 = float(f[r - 1, x]), float(f[r, x])
    return r - (p1 - m) / (p1 - p0) if p1 != p0 else r - 0.5


def _best_split(y: np.ndarray, stride: int, min_in: float, min_out: float,
                i_range: tuple[int, int] | None = None, j_range: tuple[int, int] | None = None):
    """The run ``y[i:j]`` that splits ``y`` best into two groups, the run the lower by at least
    ``SHELF_MIN_STEP_PX``: (within-group sum of squares, i, j) or None.  ``stride``: columns per
    value (for the run's and the rest's least sizes ``min_in``, ``min_out`` in columns);
    ``i_range``, ``j_range``: the ends looked at (default: all)."""
    n = y.size
    c1 = np.r_[0.0, np.cumsum(y)]
    c2 = np.r_[0.0, np.cumsum(y * y)]
    tot = c1[-1]
    i = np.arange(*(i_range or (0, n)))[:, None]
    j = np.arange(*(j_range or (1, n + 1)))[None, :]
    i = i[i[:, 0] < n]
    j = j[:, j[0] <= n]
    if i.size == 0 or j.size == 0:
        return None
    n_in = (j - i).astype(float)
    n_out = n - n_in
    ok = (j > i) & (stride * n_in >= min_in) & (stride * n_out >= min_out)
    if not ok.any():
        return None
    s_in = c1[j] - c1[i]
    m_in = s_in / np.maximum(n_in, 1)
    m_out = (tot - s_in) / np.maximum(n_out, 1)
    score = np.where(ok & (m_out - m_in >= SHELF_MIN_STEP_PX), n_in * n_out * (m_out - m_in) ** 2, -1.0)
    k = int(np.argmax(score))
    if score.flat[k] <= 0:
        return None
    a, b = divmod(k, score.shape[1])
    ki, kj = int(i[a, 0]), int(j[0, b])
    sq_in = c2[kj] - c2[ki]
    within = (sq_in - n_in[a, b] * m_in[a, b] ** 2) + (c2[-1] - sq_in - n_out[a, b] * m_out[a, b] ** 2)
    return float(within), ki, kj


def _refined_edges(f: np.ndarray, edge: np.ndarray, mid: np.ndarray) -> np.ndarray:
    """The upper edges of :func:`_upper_edges` again at the levels ``mid``: per column, from 1.5 px
    inside the edge upwards to the first row at or below ``mid[x]`` (the edge kept where that start
    is not above it)."""
    h, w = f.shape
    out = edge.copy()
    for x in np.flatnonzero(np.isfinite(edge)):
        r = min(h - 1, int(np.floor(edge[x] + 1.5)))
        if f[r, x] > mid[x]:
            v = _edge_above(f, x, r, float(mid[x]))
            if np.isfinite(v):
                out[x] = v
    return out


def shelf_rest(feature: np.ndarray, thickness_hint: float | None = None,
               min_fraction: float = 0.15) -> StripState | None:
    """The strip at rest on a support as dark as it, or darker: a step of the support's upper edge.

    Where the strip is no darker than the support under it (both opaque in
    a backlit view, or a grey strip on a black support) it makes no dark
    line of its own: the only trace of it is the upper edge of the dark
    region standing higher over the strip's columns by its thickness.  Per
    column, the upper edge of the dark run that reaches the image's bottom
    (the support; a falling drop above, separated by background, is left
    out) is the half-way crossing of the dark region's level, to sub-pixel
    (5-column median).  The strip is the run of columns, with background
    columns of the support on at least one side, that splits those edges
    best into two parallel lines (the most between-class variance, over
    tilts of up to ``REST_TILT_MAX_DEG``): the support's surface beside it
    and the strip's top, at least ``SHELF_MIN_STEP_PX`` higher.  Its
    thickness is the step (within 0.5-2 times ``thickness_hint`` where
    given), its centre half of it below its top, its ends where the step is
    half made.

    Returns
    -------
    StripState (``thickness_clean`` False), or None where there is no such
    step: no dark region reaching the bottom over ``min_fraction`` of the
    columns, no support beside the strip (``MIRROR_MIN_COLUMNS``), a step
    under ``SHELF_MIN_STEP_PX`` or outside the hint's range, or a top edge
    scattered by more than ``SHELF_MAX_SCATTER_PX``.
    """
    f = np.asarray(feature, np.float32)
    h, w = f.shape
    bottom = f[-3:].mean(axis=0)
    dark = float(np.median(bottom))
    if dark < 0.25:
        return None
    edge = _upper_edges(f, np.full(w, 0.5 * dark))
    valid = np.isfinite(edge)
    if valid.mean() < min_fraction:
        return None
    e = edge.copy()
    e[valid] = median_filter(edge[valid], size=5, mode="nearest")
    xs = np.arange(w, dtype=float)
    # the run search: the tilt over every ~128th part of the columns (its cost grows as their
    # square), then the run's ends over at most SHELF_MAX_COLUMNS columns near those found
    valid_cols = np.flatnonzero(valid)
    stride = max(1, int(np.ceil(valid_cols.size / SHELF_MAX_COLUMNS)))
    coarse = max(stride, int(np.ceil(valid_cols.size / 128)))
    min_in, min_out = min_fraction * w, MIRROR_MIN_COLUMNS
    best = None
    cols_c = valid_cols[::coarse]
    for sl in np.tan(np.deg2rad(np.arange(-REST_TILT_MAX_DEG, REST_TILT_MAX_DEG + 1e-9, REST_TILT_STEP_DEG))):
        found = _best_split(e[cols_c] - sl * xs[cols_c], coarse, min_in, min_out)
        if found is not None and (best is None or found[0] < best[0]):
            best = (found[0], float(sl), found[1], found[2])
    if best is None:
        return None
    _, sl, ki_c, kj_c = best
    cols = valid_cols[::stride]
    if coarse > stride:
        r = 2 * (coarse // stride) + 1
        i0 = int(np.searchsorted(cols, cols_c[ki_c]))
        j0 = int(np.searchsorted(cols, cols_c[kj_c - 1])) + 1
        fine = _best_split(e[cols] - sl * xs[cols], stride, min_in, min_out,
                           (max(0, i0 - r), i0 + r + 1), (max(1, j0 - r), min(cols.size, j0 + r) + 1))
        if fine is not None:
            ki, kj = fine[1], fine[2]
        else:
            ki, kj = i0, j0
    else:
        ki, kj = ki_c, kj_c
    inside = np.zeros(w, bool)
    inside[cols[ki]:cols[kj - 1] + 1] = True
    cols = np.flatnonzero(valid)
    out_c = cols[~inside[cols]]
    in_c = cols[inside[cols]]
    # the edges again, each at the half-way of its own level (the strip's, 1.5 px under its top; the
    # support's, 3 px under its surface): at the support's half-way a darker strip's blurred top
    # edge is crossed early (4 px strip, 0.6 px blur: 0.23 px thick, 0.11 px high)
    lv = np.full(w, 0.5 * dark)
    for group, depth in ((in_c, 1.5), (out_c, 3.0)):
        yy = np.clip(edge[group] + depth, 0, h - 1)
        lv[group] = 0.5 * float(np.median(sample(f, xs[group], yy, fill=0.0)))
    edge = _refined_edges(f, edge, lv)
    e = edge.copy()
    ok_e = np.isfinite(edge)
    e[ok_e] = median_filter(edge[ok_e], size=5, mode="nearest")
    # the support's surface beside the strip, and the strip's top: lines of the same tilt
    b_s = float(np.median(edge[out_c] - sl * xs[out_c]))
    top = edge[in_c] - sl * xs[in_c]
    b_t = float(np.median(top))
    step = b_s - b_t
    scatter = 1.4826 * float(np.median(np.abs(top - b_t)))
    if step < SHELF_MIN_STEP_PX or scatter > SHELF_MAX_SCATTER_PX:
        return None
    if thickness_hint is not None and not (0.5 * thickness_hint <= step <= 2.0 * thickness_hint):
        return None
    keep = np.abs(top - b_t) <= 3.0 * max(scatter, 0.05)
    if keep.sum() >= 2:
        a_t, b_t = np.polyfit(xs[in_c][keep], edge[in_c][keep], 1)
    else:
        a_t = sl
    # the ends: where the step is half made, between the last columns of each group
    d = b_s + sl * xs - e          # the step above the support's surface, per column

    def end(c, direction):
        k = c
        while 0 <= k + direction < w and np.isfinite(d[k + direction]) and d[k + direction] > 0.5 * step:
            k += direction
        k2 = k + direction
        if not (0 <= k2 < w) or not np.isfinite(d[k2]):
            return float(k)
        f0, f1 = d[k] - 0.5 * step, d[k2] - 0.5 * step
        return float(k + direction * (f0 / (f0 - f1) if f0 != f1 else 0.5))

    xl, xr = end(int(in_c[0]), -1), end(int(in_c[-1]), +1)
    m = max(8, int(round(xr - xl)) + 1)
    xn = np.linspace(xl, xr, m)
    nodes = np.column_stack([xn, a_t * xn + b_t + 0.5 * step])
    rows = np.clip(np.rint(nodes[:, 1]).astype(int), 0, h - 1)
    level = float(np.median(f[rows, np.clip(np.rint(xn).astype(int), 0, w - 1)]))
    return StripState(nodes=nodes, thickness=float(step), level=level, length=float(arc_length(nodes)[-1]),
                      thickness_clean=False)


#: columns (px) left out next to the strip's ends when the support's surface is measured beside it
MIRROR_END_MARGIN_PX = 6
#: columns beside the strip needed to place the support's surface there
MIRROR_MIN_COLUMNS = 8
#: the support beside the strip must be at least this much darker than the background above it
#: (a mirror of reflectance 0.95: 0.03; without a support the median profiles' step is within
#: 0.006, at 4 % noise too), and this much lighter than the band (a support as dark as the band
#: hides the band's foot)
MIRROR_MIN_STEP = 0.02
MIRROR_SUPPORT_CONTRAST = 0.15
#: ... for a strip resting on the support, where only the surface's row is wanted (a 1.5 px defocus
#: brings the strip's level within 0.14 of the support's)
RESTING_SUPPORT_CONTRAST = 0.05


def support_surface_beside(feature: np.ndarray, rest: StripState,
                           contrast: float = MIRROR_SUPPORT_CONTRAST) -> float | None:
    """Row offset (px, down) of the support's surface from the rest line, measured beside the strip.

    On each side clear of the strip's ends (by ``MIRROR_END_MARGIN_PX``) the median
    profile down through the rest line's height over the columns there (at least
    ``MIRROR_MIN_COLUMNS``) goes from the background to the support: the surface
    is its half-way crossing, sub-pixel (the last one, below a speck over the
    support).  None where no side shows a step of ``MIRROR_MIN_STEP`` (no support
    beside the strip: it spans the image, or the support is as light as the
    background), where the support is not lighter than the band by ``contrast``
    (``MIRROR_SUPPORT_CONTRAST`` to tell a mirror; ``RESTING_SUPPORT_CONTRAST``
    for a strip resting on it), or where the two sides disagree by more than a
    pixel.
    """
    h, w = feature.shape
    a, b = np.polyfit(rest.nodes[:, 0], rest.nodes[:, 1], 1)
    xl, xr = float(rest.nodes[0, 0]), float(rest.nodes[-1, 0])
    t = float(rest.thickness)
    depth = np.arange(-2.0 * t - 8.0, 2.0 * t + 10.0, 0.25)
    found = []
    for cols in (np.arange(0, int(np.floor(xl)) - MIRROR_END_MARGIN_PX),
                 np.arange(int(np.ceil(xr)) + MIRROR_END_MARGIN_PX + 1, w)):
        if cols.size < MIRROR_MIN_COLUMNS:
            continue
        cols = cols.astype(float)
        ys = (a * cols + b)[:, None] + depth[None, :]
        prof = np.nanmedian(sample(feature, np.repeat(cols[:, None], depth.size, 1), ys, fill=np.nan), axis=0)
        above = float(np.nanmedian(prof[depth < -t - 4.0]))
        below = float(np.nanmedian(prof[depth > t + 4.0]))
        if not (below - above > MIRROR_MIN_STEP and below < rest.level - contrast):
            continue
        mid = 0.5 * (above + below)
        up = np.nonzero((prof[:-1] < mid) & (prof[1:] >= mid))[0]
        if up.size == 0:
            continue
        i = int(up[-1])
        p0, p1 = prof[i], prof[i + 1]
        found.append(depth[i] + (mid - p0) / (p1 - p0) * (depth[1] - depth[0]))
    if not found or max(found) - min(found) > 1.0:
        return None
    return float(np.mean(found))


def _depth_under_top(feature: np.ndarray, rest: StripState, off: float) -> float | None:
    """Depth (px) of the support's surface (``off`` below the rest line) under the band's upper edge:
    per column of the strip clear of its ends, the half-way crossing between the level above the
    band and the band's peak above the surface; the median, or None over too few columns."""
    t = float(rest.thickness)
    a, b = np.polyfit(rest.nodes[:, 0], rest.nodes[:, 1], 1)
    xl, xr = float(rest.nodes[0, 0]), float(rest.nodes[-1, 0])
    cols = np.arange(np.ceil(xl) + MIRROR_END_MARGIN_PX, np.floor(xr) - MIRROR_END_MARGIN_PX + 1)
    if cols.size < MIRROR_MIN_COLUMNS:
        return None
    up = np.arange(0.0, 2.0 * t + 8.0, 0.25)          # height above the surface
    ys = (a * cols + b + off)[:, None] - up[None, :]
    prof = sample(feature, np.repeat(cols[:, None], up.size, 1), ys, fill=np.nan)
    clear = np.nanmedian(prof[:, up > t + 4.0], axis=1)          # above the band
    core = np.nanmax(prof[:, (up > 0.5) & (up < t)], axis=1)     # the strip
    mid = 0.5 * (clear + core)
    tops = []
    for k in range(cols.size):
        if not (np.isfinite(mid[k]) and core[k] - clear[k] > 0.5 * rest.level):
            continue   # the drop or a speck over the strip
        out = np.nonzero((prof[k, :-1] >= mid[k]) & (prof[k, 1:] < mid[k]) & (up[:-1] > 0.5))[0]
        if out.size == 0:
            continue
        i = int(out[0])
        p0, p1 = prof[k, i], prof[k, i + 1]
        tops.append(up[i] + (p0 - mid[k]) / (p0 - p1) * (up[1] - up[0]))
    if len(tops) < MIRROR_MIN_COLUMNS:
        return None
    return float(np.median(tops))


def resting_thickness(feature: np.ndarray, rest: StripState) -> float | None:
    """The strip's thickness (px) from the support's surface where the band found at rest ends on it.

    Where the surface beside the strip (:func:`support_surface_beside`) lies at the
    band's foot (within a quarter of its thickness), the strip rests on it: its
    thickness is the surface's depth under the band's upper edge
    (:func:`_depth_under_top`).  Unlike the band's own width it does not take the
    lower edge from the crossing between the strip's level and the support's,
    which a defocus moves (a 4 px strip under a 1.2 px blur: 4.37 px wide, the
    rest line 0.14 px low).  None otherwise.
    """
    off = support_surface_beside(feature, rest, RESTING_SUPPORT_CONTRAST)
    t = float(rest.thickness)
    if off is None or abs(off - 0.5 * t) > 0.25 * t:
        return None
    return _depth_under_top(feature, rest, off)


#: "not measured yet" for the support's surface passed to mirrored_thickness / strip_over_mirror
_SURFACE_UNSET = object()


def mirrored_thickness(feature: np.ndarray, rest: StripState, off=_SURFACE_UNSET) -> float | None:
    """The strip's thickness (px) where the band found at rest is the strip over its mirror image.

    A strip lies on its support: its lower face is the support's surface.  Where
    that surface, measured beside the strip (:func:`support_surface_beside`), lies
    inside the dark band found at rest, more than a quarter of the band's
    thickness above its foot, the band's lower part is the strip's reflection in a
    shiny support.  The strip is then the part above the surface: its thickness
    is the surface's depth under the band's upper edge, measured again here (the
    band's edges are searched about its darkest row, which may lie in the
    reflection), the median over the strip's columns, and the band's foot must lie
    as far below the surface (within 35 %: the reflection is as thick as the
    strip).  None otherwise.  ``off``: :func:`support_surface_beside` of the same band, where
    already measured.
    """
    if off is _SURFACE_UNSET:
        off = support_surface_beside(feature, rest)
    t = float(rest.thickness)
    if off is None or not (-0.5 * t < off < 0.25 * t):
        return None
    thick = _depth_under_top(feature, rest, off)
    if thick is None:
        return None
    # a mirror image is as thick as the strip: the band's foot lies as far below the surface
    if abs((0.5 * t - off) - thick) > 0.35 * thick:
        return None
    return thick


def strip_over_mirror(feature: np.ndarray, rest: StripState, thickness: float,
                      off=_SURFACE_UNSET) -> StripState | None:
    """The strip at rest on a shiny support, from the band it makes with its mirror image.

    Its lower face is the support's surface (:func:`support_surface_beside`), its
    centre ``thickness / 2`` above it, between the band's ends (strip and
    reflection end in the same columns); its level is the feature's median along
    that centre.  For a band the edge search at the strip's centre cannot take
    apart (a dark reflection over a support almost as dark: the level beyond the
    strip's lower face lies between the strip's and the support's, and no column
    passes as a line there).  None without a support seen beside the strip.  ``off``: as in
    :func:`mirrored_thickness`.
    """
    if off is _SURFACE_UNSET:
        off = support_surface_beside(feature, rest)
    if off is None:
        return None
    nodes = rest.nodes.copy()
    nodes[:, 1] += off - rows_across(nodes, 0.5 * thickness)
    level = float(np.nanmedian(sample(feature, nodes[:, 0], nodes[:, 1], fill=np.nan)))
    return StripState(nodes=nodes, thickness=float(thickness), level=level, length=rest.length,
                      thickness_clean=False)


def rows_across(nodes: np.ndarray, d: float) -> np.ndarray:
    """Per node, the shift along the image's rows that moves a nearly horizontal chain by ``d`` px
    across itself (``d`` over the cosine of its tilt)."""
    t, _ = tangents_normals(nodes)
    return d / np.maximum(np.abs(t[:, 0]), 1e-6)


def _row_percentile(a: np.ndarray, q: float) -> np.ndarray:
    """np.percentile(a, q, axis=1) (linear interpolation) by a partial sort of the two ranks needed
    (twice as fast: the rest detection takes it for every tilt tried)."""
    n = a.shape[1]
    pos = q / 100.0 * (n - 1)
    lo = int(np.floor(pos))
    hi = min(lo + 1, n - 1)
    part = np.partition(a, [lo, hi], axis=1)
    return part[:, lo] + (part[:, hi] - part[:, lo]) * (pos - lo)


def _upper_band_row(f: np.ndarray, strong: np.ndarray, h: int, thickness_hint: float | None = None
                    ) -> tuple[float, float] | None:
    """(row, score) of the upper-most strong row band of a feature map (the strip at rest; a shiny
    support mirrors it just below): rows scored by a high percentile of their level over the strong
    columns, or None.  With the strip's thickness known, a band more than 3 thicknesses deep and
    darkest more than 2 thicknesses below its top (a strip lying on a support darker than it: one
    dark band from the strip's top down, the support's part the darker) gives the row half a
    thickness below its top."""
    masked = np.where(strong[None, :], f, 0)
    # a row scores at most its maximum: rows whose maximum is below 0.7 x 0.25 can neither be the
    # band (nor a row next to it) nor make the best score (below 0.25: no band at all).  The
    # percentile (~2 ms a full image, run for every tilt tried) is taken on the others and their
    # neighbours only; the rest keep their maximum, which decides nothing
    rowscore = masked.max(axis=1).astype(np.float64)
    need = rowscore >= 0.7 * 0.25
    need[1:] |= need[:-1].copy()
    need[:-1] |= need[1:].copy()
    if need.any():
        rowscore[need] = _row_percentile(masked[need], 100 * (1 - 0.35 * strong.mean()))
    best = float(rowscore.max())
    if best < 0.25:
        return None
    cand = np.nonzero(rowscore > 0.7 * best)[0]
    grp = cand[: int(np.argmax(np.diff(np.r_[cand, cand[-1] + 10]) > 2)) + 1]
    if thickness_hint is not None and grp[-1] - grp[0] + 1 > 3.0 * thickness_hint \
            and int(np.argmax(rowscore[grp])) > 2.0 * thickness_hint:
        r = int(round(grp[0] + 0.5 * thickness_hint))
        return float(r), float(rowscore[grp[0]:r + 1].min())
    peaks = [r for r in grp if rowscore[r] >= rowscore[max(r - 1, 0)] and rowscore[r] >= rowscore[min(r + 1, h - 1)]]
    r = int(peaks[0] if peaks else grp[np.argmax(rowscore[grp])])
    return float(r), float(rowscore[r])


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The runs of True in a 1-D bool array, as (start, stop) pairs (stop exclusive)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(i), int(j)) for i, j in zip(edges[::2], edges[1::2])]


def _present_runs(present: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends) of the runs of True (end exclusive), gaps of a few noisy columns closed
    (a median over 9 columns)."""
    p = median_filter(present.astype(np.uint8), size=9, mode="nearest") > 0
    runs = np.diff(np.concatenate([[0], p.astype(int), [0]]))
    return np.nonzero(runs == 1)[0], np.nonzero(runs == -1)[0]


def _longest_run(present: np.ndarray) -> int:
    """Length of the longest run of :func:`_present_runs`, 0 without one."""
    starts, ends = _present_runs(present)
    return int((ends - starts).max()) if starts.size else 0


#: a band found at rest this thick (px) or more is searched again with its own half thickness
THICK_REST_PX = 7.0


def _rest_along_line(f: np.ndarray, line: tuple[float, float], min_fraction: float,
                     thickness_hint: float | None):
    """One pass of :func:`measure_rest`: the strip's edges searched along the normals of the line
    ``y = a x + b`` (px); (a, b, thickness, level, thickness_clean, c0, c1) of the line fitted to the
    centres found and the run of columns c0..c1 where the strip is present, or None."""
    h, w = f.shape
    a0, b0 = line
    nq = 1.0 / np.hypot(1.0, a0)       # the normal's vertical component (upwards)
    half_guess = 1.5
    xs = np.arange(w, dtype=float)
    yl = a0 * xs + b0
    nodes = np.column_stack([xs, yl])
    normals = np.tile([a0 * nq, -nq], (w, 1))
    top, bot, core, out_t, out_b = edges_along_normals(f, nodes, normals, half_guess, None, 4.0,
                                                      min_contrast=0.1)
    width0 = top - bot
    thick = bool(np.isfinite(width0).mean() > min_fraction and np.nanmedian(width0) >= THICK_REST_PX)
    if thick:
        # a thick strip (a strong magnification): the levels beyond its edges, taken 2.5-5 px
        # beyond the guessed half thickness, lay inside it, and no edge pair was clean (10 px:
        # the centre 0.1-0.7 px high, 0.86 px with the thickness known); searched again with
        # the half thickness found
        half_guess = 0.5 * float(np.nanmedian(width0))
        top, bot, core, out_t, out_b = edges_along_normals(f, nodes, normals, half_guess, None, 4.0,
                                                          min_contrast=0.1)
    if thickness_hint is not None and np.isfinite(top).mean() > min_fraction:
        # the darkest row may lie in a shiny support's reflection, under the strip:
        # search again h/2 below the upper edge found
        b0 = b0 + float(np.nanmedian(-top * nq)) + 0.5 * float(thickness_hint)
        yl = a0 * xs + b0
        nodes = np.column_stack([xs, yl])
        top, bot, core, out_t, out_b = edges_along_normals(f, nodes, normals, half_guess, None, 4.0,
                                                          min_contrast=0.1)
    # the line: darker than what lies on both sides of it
    # (below it may be lighter, a dark support, or a shiny support's mirror image)
    # and, for a thick strip, its upper edge above the line (beyond the ends of an 8 px strip the
    # search, reaching h/2 + 4 px down, found the support's surface 4 px below the line, and the
    # support's level was taken for the line's on some columns: the run reached 21-78 px past the
    # strip's ends on one noise draw in three.  Not for a thin strip: at 4 % noise under front light
    # the test broke a 4 px strip's run)
    above = (top > 0) if thick else np.ones(top.shape, bool)

    def line_present(lv):
        return ((core - out_t) > 0.15 * lv) & (core > 0.75 * lv) & above & \
            (((core - out_b) > 0.08 * lv) | (out_b > core + 0.04 * lv))

    level0 = float(np.percentile(core, 90))
    present = line_present(level0)
    # the 90th percentile over the columns is lifted by noise: at 11 % of the strip's level a pixel
    # (front light, noise 4 %) a column's level fell below 0.75 of it on a fifth to a third of the
    # strip's columns, and its run broke (42-127 and 261-342 of 42-342; the recording lost, 55-140 px).
    # Where the median over the columns darker than above gives a run over 10 % longer, that is the
    # level (not always: more lenient, it let the run of a backlit strip at 6 % noise run 7 px past
    # its end)
    dark = (core - out_t) > 0.15 * level0
    if dark.sum() >= min_fraction * w:
        level_m = float(np.median(core[dark]))
        present_m = line_present(level_m)
        if _longest_run(present_m) > 1.1 * _longest_run(present):
            level0, present = level_m, present_m
    both = np.isfinite(top) & np.isfinite(bot) & present
    mirrored = False
    if both.sum() < min_fraction * w:
        # no lower edge: a mirror image of the strip right below it (shiny support)?
        # the dark band from the upper edge down is then 2 h thick.
        topok = np.isfinite(top) & (core > 0.6 * level0)
        if topok.sum() < min_fraction * w:
            return None
        cols = np.nonzero(topok)[0]
        y_top = yl[cols] - top[cols] * nq
        depth = np.arange(0.0, 30.0, 0.25)
        prof = sample(f, np.repeat(cols[:, None].astype(float), depth.size, 1), y_top[:, None] + depth[None, :],
                      fill=0.0)
        below = np.median(prof[:, depth > 22], axis=1)
        mid = 0.5 * (level0 + below)
        # the first fall below mid after the band (start 1 px inside it)
        band_w = np.full(cols.size, np.nan)
        for k in range(cols.size):
            idx = np.nonzero((prof[k] < mid[k]) & (depth > 1.0))[0]
            if idx.size:
                band_w[k] = depth[idx[0]]
        if np.isfinite(band_w).sum() < min_fraction * w:
            return None
        half_m = 0.25 * float(np.nanmedian(band_w))
        bot = np.where(topok, top - 2 * half_m, np.nan)
        both = topok & present
        mirrored = True
    width = top - bot
    clean = both & (np.maximum(np.abs(out_t), np.abs(out_b)) < 0.15 * level0)
    thick_clean = bool(clean.sum() >= min_fraction * w) and not mirrored
    thick = float(np.median(width[clean if thick_clean else both]))
    if not thick_clean and thickness_hint is not None:
        # the lower edge is against a dark or shiny support: the known thickness
        # places the centre from the (clean) upper edge
        thick = float(thickness_hint)
        topok = np.isfinite(top) & present
        bot = np.where(topok, top - thick, np.nan)
        both = topok
    level = float(np.median(core[both]))
    cy = np.where(both, yl - 0.5 * (top + bot) * nq, np.nan)
    # the strip's extent: the longest run of columns where the line is present
    starts, ends = _present_runs(present)
    if starts.size == 0:
        return None   # no column shows a line darker than the background above it
    longest = int(np.argmax(ends - starts))
    c0, c1 = starts[longest], ends[longest] - 1
    if (c1 - c0 + 1) < min_fraction * w:
        return None
    yline = float(np.nanmedian(cy[c0:c1 + 1]))
    # fit a straight line to the centre (the strip is flat at rest)
    sel = np.arange(c0, c1 + 1)
    sel = sel[np.isfinite(cy[sel])]
    if sel.size >= 2:
        a, b = np.polyfit(sel.astype(float), cy[sel], 1)
        for _ in range(2):   # robust: columns hit by the drop, dust or a blurred end left out
            r = cy[sel] - (a * sel + b)
            keep = np.abs(r) <= 3.0 * 1.4826 * np.median(np.abs(r)) + 0.05
            if keep.sum() < 2 or keep.all():
                break
            sel = sel[keep]
            a, b = np.polyfit(sel.astype(float), cy[sel], 1)
    else:
        a, b = 0.0, yline
    return a, b, thick, level, thick_clean, c0, c1


def _end_along_row(f: np.ndarray, c: int, a: float, b: float, level: float, direction: int) -> float:
    """Sub-pixel end of the line near column ``c`` (half-way crossing along the line)."""
    xs = c + direction * np.arange(-6, 12, 0.25)
    vals = sample(f, xs, a * xs + b, fill=0.0)
    outside = float(np.median(vals[-12:]))
    mid = 0.5 * (level + outside)
    below = vals < mid
    idx = np.nonzero(below & (np.arange(xs.size) > 8))[0]
    if idx.size == 0:
        return float(c)
    i = idx[0]
    p0, p1 = vals[i - 1], vals[i]
    # (the crossing lies between the two samples: a flat or rising pair, as on a line running out
    # of the image, must not extrapolate it away)
    frac = clamp((p0 - mid) / (p0 - p1), 0.0, 1.0) if p0 != p1 else 0.5
    return float(xs[i - 1] + direction * 0.25 * frac)


@functools.lru_cache(maxsize=8)
def _gauss_kernel(sigma: float) -> np.ndarray:
    """Normalised Gaussian kernel of ``sigma`` (samples) truncated at 4 sigma (as scipy.ndimage's)."""
    r = int(4.0 * sigma + 0.5)
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    return k / k.sum()


@njit(cache=True)
def _fill_unobserved(delta, okn, nfit):
    """``delta`` interpolated from the ``okn`` nodes, linearly extrapolated beyond the first and
    last of them from the least-squares line through their ``nfit`` outermost (see
    :func:`update_strip`)."""
    m = delta.size
    obs = np.flatnonzero(okn)
    idx = np.arange(m).astype(np.float64)
    filled = np.interp(idx, obs.astype(np.float64), delta[obs])
    for end in range(2):
        side = obs[:nfit] if end == 0 else obs[max(obs.size - nfit, 0):]
        if side.size < 2:
            continue
        lo, hi = (0, obs[0]) if end == 0 else (obs[-1] + 1, m)
        if lo >= hi:
            continue
        xs = side.astype(np.float64)
        ys = delta[side]
        xm = xs.mean()
        ym = ys.mean()
        var = ((xs - xm) ** 2).sum()
        a = ((xs - xm) * (ys - ym)).sum() / var if var > 0 else 0.0
        for i in range(lo, hi):
            filled[i] = ym + a * (i - xm)
    return filled


#: a chain whose chords from FOLD_BACK_SPAN thicknesses before a node and to as far after it meet
#: at more than 90 degrees doubles back there (see doubling_back)
FOLD_BACK_SPAN = 1.5


def tip_hooks(nodes: np.ndarray, k: int) -> tuple[int, int]:
    """How many nodes at each end of the chain turn back on the arm: (left, right).

    :func:`doubling_back` looks ``k`` nodes either side of a node, so it
    does not see a tip within ``k`` nodes of the end.  A tip bent back on its
    arm (a fast closing arm blurred by its motion, defocus 1.5 px with
    exposure 0.8: its last two nodes hooked 3 px back down it) sends the end's
    search back along the arm, and the next frame's prediction with it (the
    arm lost from the next frame on).  The right end's hook is the largest
    ``j <= k`` for which the chord from node ``m-1-j`` to the tip meets the
    arm's chord over the ``k`` nodes before node ``m-1-j`` at more than
    90 degrees (and the left end's alike); 0: none.
    """
    hl, hr = _tip_hooks(np.ascontiguousarray(nodes, dtype=np.float64), int(k))
    return int(hl), int(hr)


@njit(cache=True)
def _tip_hooks(nodes, k):
    m = nodes.shape[0]
    out = np.zeros(2, np.int64)
    if m < 2 * k + 2:
        return 0, 0
    for side in range(2):
        for j in range(1, k + 1):
            if side == 1:
                i0, i1, i2 = m - 1 - j - k, m - 1 - j, m - 1
            else:
                i0, i1, i2 = j + k, j, 0
            ax, ay = nodes[i1, 0] - nodes[i0, 0], nodes[i1, 1] - nodes[i0, 1]
            bx, by = nodes[i2, 0] - nodes[i1, 0], nodes[i2, 1] - nodes[i1, 1]
            if ax * bx + ay * by < 0.0:
                out[side] = j
    return out[0], out[1]


def doubling_back(nodes: np.ndarray, k: int) -> np.ndarray:
    """Nodes of the stretches where a chain turns back on itself: for each node i whose chord from
    node i - k and chord to node i + k meet at more than 90 degrees, the nodes i - k .. i + k
    (bool, shape (M,)).  A loop or hairpin k nodes across; a smooth fold turns far less over that
    span (a wrap's arm bend of 2.5 thicknesses' radius about 35 degrees over 1.5 thicknesses)."""
    return _doubling_back(np.ascontiguousarray(nodes, dtype=np.float64), int(k))


@njit(cache=True)
def _doubling_back(nodes, k):
    m = nodes.shape[0]
    out = np.zeros(m, np.bool_)
    for i in range(k, m - k):
        ax, ay = nodes[i, 0] - nodes[i - k, 0], nodes[i, 1] - nodes[i - k, 1]
        bx, by = nodes[i + k, 0] - nodes[i, 0], nodes[i + k, 1] - nodes[i, 1]
        if ax * bx + ay * by < 0.0:
            out[i - k:i + k + 1] = True
    return out


@njit(cache=True, error_model="numpy")
def _weighted_smooth(x, w, kernel):
    """Gaussian-weighted mean of ``x`` with weights ``w`` along a chain, ends held ('nearest')."""
    m = x.size
    r = kernel.size // 2
    out = np.empty(m)
    for i in range(m):
        a = 0.0
        b = 0.0
        for j in range(-r, r + 1):
            k = min(max(i + j, 0), m - 1)
            a += kernel[j + r] * x[k] * w[k]
            b += kernel[j + r] * w[k]
        out[i] = a / b
    return out


def _median(x: np.ndarray) -> float:
    """Median of a small 1-D array (np.median's overhead is ~15 us a call; this is called per frame)."""
    v = np.sort(x)
    n = v.size
    if n == 0:
        return float("nan")
    return float(0.5 * (v[(n - 1) // 2] + v[n // 2]))


#: the profile along the strip at an end is the mean of three lines: along the centreline and this
#: fraction of the strip's thickness either side of it
END_ACROSS = 0.25
#: ... for every end standing clear (not only one resting on the support) where the feature map's noise
#: exceeds this fraction of the strip's level: 0.058-0.07 front-lit, 0.056 backlit at noise 4 %,
#: 0.030-0.034 backlit at the targets' noise (2 %), with or without defocus
NOISY_END = 0.045
#: a spread end's profile along the strip is the mean of five lines: along the centreline and one and
#: two times this fraction of the smear's width either side of it
SPREAD_ACROSS = 0.15


def find_ends(feature: np.ndarray, nodes: np.ndarray, level: float, search: float,
              step: float = 0.25, end_levels: tuple[float, float] | None = None,
              clear: bool = False, across: tuple[float, float] = (0.0, 0.0),
              spread_across: tuple[float, float] = (0.0, 0.0)) -> tuple[float, ...]:
    """How far each end of the line lies beyond the chain's end nodes, px.

    Samples along the tangent from a few px inside each end to ``search`` px
    beyond it; the end is the half-way crossing between the line's level
    (measured 2.5 to 6 px inside the end where the end stands against the
    background, ``level`` elsewhere) and the level beyond.

    Parameters
    ----------
    end_levels : (left, right), optional
        The strip's peak level across it next to each end (see
        :func:`edges_along_normals`, ``spread``; NaN: unknown), where lower
        than ``level``: a fast arm's contrast is spread by its motion during
        the exposure, so its level near the tip is a fraction of ``level``.
        The level measured inside the end is compared with it (not with
        ``level``) to tell whether the end stands clear, and it replaces
        ``level`` where the end does not.

    clear : bool
        Also return, for each end, whether it stands clear against the
        background (dark line inside it, background beyond).
    across : (left, right)
        Offset (px) across the strip of two more lines along it, either side
        of the centreline, whose mean profile is used at an end standing
        clear and not spread (an end resting on the support, or any end of a
        noisy strip: see ``NOISY_END``); 0: one line.
    spread_across : (left, right)
        Width (px) of a spread end's smear across the arm (0: unknown): at an
        end standing clear and spread, the profile is the mean of five lines
        up to ``2 SPREAD_ACROSS`` of that width either side of the
        centreline.

    Returns
    -------
    (ext_left, ext_right) : floats, px (negative: the end is inside the chain)
        With ``clear``: (ext_left, ext_right, clear_left, clear_right).
    """
    el = end_levels[0] if end_levels is not None else np.nan
    er = end_levels[1] if end_levels is not None else np.nan
    nodes = np.ascontiguousarray(nodes, dtype=np.float64)
    ext = _find_ends_kernel(feature, nodes, float(level), float(search), float(step), float(el), float(er),
                            float(across[0]), float(across[1]), float(spread_across[0]), float(spread_across[1]))
    if clear:
        return float(ext[0]), float(ext[1]), bool(ext[2]), bool(ext[3])
    return float(ext[0]), float(ext[1])


@njit(cache=True)
def _mean_across(feature, ex, ey, tx, ty, u, vals, offs):
    """``vals`` (the profile along the unit tangent (tx, ty) from (ex, ey) at ``u``) replaced, in place,
    by the mean of it and the profiles along the lines offset by ``offs`` (px) across it."""
    for j in range(u.size):
        px, py = ex + tx * u[j], ey + ty * u[j]
        acc = vals[j]
        for d in offs:
            acc += bilinear_at(feature, px - ty * d, py + tx * d, np.float32(0.0))
        vals[j] = acc / (offs.size + 1.0)


@njit(cache=True)
def _find_ends_kernel(feature, nodes, level, search, step, end_level_l, end_level_r, across_l, across_r,
                      spread_l, spread_r):
    """Both ends' extensions (see :func:`find_ends`)."""
    n_u = int(np.ceil((search + 12.0) / step))
    u = -6.0 + np.arange(n_u) * step
    vals = np.empty(n_u, np.float32)
    res = np.zeros(4)
    m = nodes.shape[0]
    for k in range(2):
        if k == 0:
            ex, ey = nodes[0, 0], nodes[0, 1]
            tx, ty = nodes[0, 0] - nodes[1, 0], nodes[0, 1] - nodes[1, 1]
            end_lvl = end_level_l
            across = across_l
            spread_w = spread_l
        else:
            ex, ey = nodes[m - 1, 0], nodes[m - 1, 1]
            tx, ty = nodes[m - 1, 0] - nodes[m - 2, 0], nodes[m - 1, 1] - nodes[m - 2, 1]
            end_lvl = end_level_r
            across = across_r
            spread_w = spread_r
        nt = max(np.hypot(tx, ty), 1e-12)
        tx /= nt
        ty /= nt
        for j in range(n_u):
            vals[j] = bilinear_at(feature, ex + tx * u[j], ey + ty * u[j], np.float32(0.0))
        outside = np.median(vals[u > search + 3])
        # the line's level measured locally, a few px inside the end (blur lowers a thin
        # strip's level below the core level; a global level would put the end inside),
        # where the end stands clear against the background (not inside the drop's silhouette)
        local = np.median(vals[(u >= -6.0) & (u <= -2.5)])
        lvl_end = level if not np.isfinite(end_lvl) else min(level, end_lvl)
        clear = outside < 0.3 * level and local > 0.5 * lvl_end
        offs = np.empty(0)
        if clear and across > 0.0 and lvl_end >= SPREAD_PEAK * level:
            # an end standing clear, not spread by its motion: its profile is the mean of three lines
            # across the strip
            offs = np.array([across, -across])
        elif clear and spread_w > 0.0 and lvl_end < SPREAD_PEAK * level:
            # an end spread by its motion across the arm: the smear is ``spread_w`` wide, and the ends
            # of the exposure's positions lie on a line across it; its profile is the mean of five
            # lines within the smear, symmetric about the centreline (the noise on a faint plateau
            # moved a single line's crossing most)
            offs = np.array([-2.0, -1.0, 1.0, 2.0]) * SPREAD_ACROSS * spread_w
        if offs.size:
            _mean_across(feature, ex, ey, tx, ty, u, vals, offs)
            outside = np.median(vals[u > search + 3])
            local = np.median(vals[(u >= -6.0) & (u <= -2.5)])
        res[2 + k] = 1.0 if clear else 0.0
        lvl = local if clear else lvl_end
        mid = 0.5 * (lvl + outside)
        start = -1
        for j in range(n_u):
            if u[j] <= 0 and vals[j] > mid:
                start = j
        if start < 0:
            res[k] = 0.0
            continue
        i = -1
        for j in range(start, n_u):
            if vals[j] < mid:
                i = j
                break
        if i < 0:
            ext = u[n_u - 1]
        else:
            p0, p1 = vals[i - 1], vals[i]
            frac = (p0 - mid) / (p0 - p1) if p0 != p1 else 0.5
            ext = u[i - 1] + step * frac
            if clear and lvl_end < SPREAD_PEAK * level and lvl > outside:
                # a spread end (a fast arm): its fall along the tangent is a ramp several px long
                # (defocus, and the tip's own motion along the arm during the exposure) on a low
                # plateau, where noise moves a single crossing most; the step of equal area
                # over the ramp (+-4 px of the crossing) is its half-way point, from all samples
                cnt = 0
                first = 0.0
                acc = 0.0
                for j in range(n_u):
                    if u[j] >= ext - 4.0 and u[j] <= ext + 4.0:
                        if cnt == 0:
                            first = u[j]
                        cnt += 1
                        acc += min(max((vals[j] - outside) / (lvl - outside), 0.0), 1.0)
                if cnt > 8:
                    ext = first - 0.5 * step + step * acc
        if outside >= 0.3 * level:
            # dark beyond the end: the end stands inside the drop's silhouette, and the crossing
            # ahead is the silhouette's outline, not the strip's end (an arm in a liquid cap would
            # be drawn out along the outline): the end may be pulled in, not pushed out
            ext = min(ext, 0.0)
        res[k] = ext
    return res


def update_strip(feature: np.ndarray, state: StripState, search: float, iterations: int = 2,
                 smooth: float = 1.0, single_max: float = 1.5,
                 wet: tuple[float, float] | None = None,
                 floor: tuple[float, float] | None = None, noise: float | None = None,
                 previous: np.ndarray | None = None, capped: np.ndarray | None = None,
                 drop_hides: bool = False, spreading: tuple[float, float] = (0.0, 0.0),
                 dim_body: bool = False) -> StripState:
    """Track the centreline into a new frame, starting from ``state``.

    Parameters
    ----------
    feature : ndarray, shape (H, W), float32
    state : StripState
        The previous frame's centreline (the prediction).
    search : float
        Normal search beyond the half thickness, px.
    iterations : int
        Rounds of (profiles, update, resampling).
    smooth : float
        Gaussian smoothing of the displacements along the chain, nodes.
    single_max : float
        Largest displacement (px) accepted from a node where only one edge
        is seen (inside the wet zone, at least ``LONE_EDGE_PER_MOVE`` times
        the node's predicted move from ``previous``).
    wet : (s_left, s_right), optional
        Arc lengths (px) of the wet zone: there the upper edge is the drop's
        side and is not used (the drop masks it; its refraction spot could
        mimic an edge).
    floor : (a, b), optional
        The rest line ``y = a x + b`` (px) of the centreline on the support:
        the support is rigid, so the centreline never goes below it.
    noise : float, optional
        Noise of the feature map; given, the strip is also followed where it
        lies inside the drop's silhouette (see :func:`ridge_inside`).
    previous : ndarray, shape (M, 2), optional
        The previous frame's centreline without the velocity prediction: the
        shape a dry end hidden inside the drop's silhouette keeps (see
        :func:`carry_hidden_ends`; default: ``state.nodes``); one mostly seen
        in that frame (``state.measured``) keeps the prediction's
        (``state.nodes``).
    capped : ndarray of bool, shape (M,), optional
        Nodes whose predicted motion was capped: where an end's nodes were,
        the prediction is bent there, and the tip nodes are put on the
        strip's observed axis (:func:`_tips_on_axis`).
    spreading : (float, float)
        How far each contact line moved outwards in the last frame, px (>= 0):
        the liquid may have spread that far beyond ``wet`` this frame, and dry
        nodes dark on both sides there are not taken for a dry end hidden in
        the drop's silhouette.
    dim_body : bool
        The drop is a dim body inside a bright rim (a clear drop front-lit
        against a dark background, :func:`pipeline.track.drop.body_level`):
        a dry node whose far side is brighter than ``DIM_BODY_BRIGHT`` times
        the strip's level has the rim or the highlight there, not the
        silhouette of a liquid cap, and its lone edge is the strip's own;
        a node whose profile peaks above ``DIM_BODY_PEAK`` times that level
        lies on the rim or the highlight (the strip is opaque and lit alike
        all along): its edges are not taken.
    drop_hides : bool
        The drop's body is about as dark as the strip (backlit): an arm in
        front of its silhouette cannot be seen, and a few nodes with an edge
        amid a hidden dry stretch are bridged over (:func:`bridge_hidden`,
        ``islands``).  False (the drop lighter than the strip: front light),
        a pair of edges too wide with the drop's grey body beyond one of them
        is measured again against that body's level (:func:`sliver_pair`).

    Returns
    -------
    StripState
        The new centreline (same node count), its measured length and the
        fraction of nodes observed.
    """
    nodes = state.nodes.copy()
    m = nodes.shape[0]
    half = 0.5 * state.thickness
    thickness = state.thickness
    thickness_clean = state.thickness_clean
    observed = 0.0
    hidden_dry = np.zeros(m, bool)
    seen_first = None
    cut_back = False
    free_end = None
    touching = None
    touch_end = (False, False)
    s_nodes = even_spacing(state.length, m)   # the nodes' arc lengths (the spacing is kept)
    # (the same in every round) the wet zone's inside, off its 2 px margins; each node's predicted move
    wet_inner = None if wet is None else (s_nodes > wet[0] + 2.0) & (s_nodes < wet[1] - 2.0)
    pred_move = np.hypot(*(state.nodes - previous).T) \
        if previous is not None and previous.shape == state.nodes.shape else None
    # a strip whose level is under 1 / NOISY_END noise sigmas (front light, or noise 4 %): any end
    # standing clear, lifted too, is found on three lines (a single line's crossing moved the front-lit
    # defocused arms' tips by +-0.5 px frame to frame, and the chain slid along itself by that:
    # 0.57-0.63 px worst frame)
    noisy = noise is not None and noise > NOISY_END * state.level
    for _ in range(iterations):
        _, q = tangents_normals(nodes)
        top, bot, peak, o_t, o_b = edges_along_normals(feature, nodes, q, half, state.level, search, floor=floor,
                                                       spread=True)
        if wet is not None:
            top = np.where((s_nodes > wet[0] - 2.0) & (s_nodes < wet[1] + 2.0), np.nan, top)
        if dim_body:
            # an opaque strip, lit alike all along, does not peak far above its level: such a profile
            # is the drop's bright rim or its highlight (a closing arm drawn along the rim where it
            # passes it, 0.9-5.6 px worst frame), and its edges are not the strip's
            rim_like = peak > DIM_BODY_PEAK * state.level
            top = np.where(rim_like, np.nan, top)
            bot = np.where(rim_like, np.nan, bot)
        width = top - bot
        # a fast arm's contrast spread by its motion during the exposure: its edges lie wider apart
        # (their midpoint is still its centre); the thickness is measured only where not spread
        unspread = peak >= SPREAD_PEAK * state.level
        if not thickness_clean:
            clean = np.isfinite(width) & (np.maximum(np.abs(o_t), np.abs(o_b)) < 0.15 * state.level) \
                & (np.abs(width - 2 * half) < 1.5) & unspread
            if clean.mean() > 0.15:
                thickness = float(np.median(width[clean]))
                half = 0.5 * thickness
                thickness_clean = True
        w_exp = spread_width(2 * half, state.level, peak)
        tol = np.maximum(1.0, 0.35 * w_exp)
        # a pair too wide with the drop's grey body beyond one edge and the background beyond the
        # other, where the drop is lighter than the strip (front light): the strip in front of a
        # sliver of the drop bulging past it; both edges taken again against the body's level (see
        # sliver_pair).  Not where the drop is as dark as the strip (backlit): there a too-wide pair
        # is the strip with the drop's dark rim beside it
        lighter, darker = np.maximum(o_t, o_b), np.minimum(o_t, o_b)
        sh = np.flatnonzero(np.isfinite(width) & (width - w_exp >= tol) & unspread & (not drop_hides)
                            & (lighter < SLIVER_LEVEL * state.level) & (lighter - darker > 0.3 * state.level))
        if sh.size:
            t2, b2 = sliver_pair(feature, nodes[sh], q[sh], top[sh], bot[sh], lighter[sh])
            ok2 = np.abs(t2 - b2 - w_exp[sh]) < tol[sh]
            top[sh[ok2]], bot[sh[ok2]] = t2[ok2], b2[ok2]
            width = top - bot
        over_gap = np.zeros(m, bool)
        if floor is not None:
            # a pair just above a dark support with a gap showing under it (see pair_over_gap)
            bot, over_gap = pair_over_gap(feature, nodes, q, top, bot,
                                          np.isfinite(width) & (np.abs(width - w_exp) < tol)
                                          & (o_b >= 0.5 * state.level) & (o_t < 0.15 * state.level),
                                          floor[0] * nodes[:, 0] + floor[1], half, state.level, noise)
            width = top - bot
        both = np.isfinite(top) & np.isfinite(bot) & (np.abs(width - w_exp) < tol)
        # the strip's level next to each end (lowered where the arm's motion spreads it), measured
        # across it clear of the tip (whose normals cross the end)
        spacing = state.length / max(m - 1, 1)
        tip = max(1, int(np.ceil(2 * half / spacing)))
        span = max(3, int(round(10.0 / spacing)))
        # ... and its width there (a spread end's smear across the arm)
        end_levels, end_widths = [np.nan, np.nan], [0.0, 0.0]
        for e, sl in enumerate((slice(tip, tip + span), slice(m - tip - span, m - tip))):
            if both[sl].any():
                end_levels[e] = _median(peak[sl][both[sl]])
                end_widths[e] = _median(width[sl][both[sl]])
        end_levels, end_widths = tuple(end_levels), tuple(end_widths)
        c_both = 0.5 * (top + bot)
        # a lone edge implies the centre half the expected width inside it (spread: wider than h)
        c_top = top - 0.5 * w_exp
        c_bot = bot + 0.5 * w_exp
        # one side only: pick the edge whose implied centre is nearest the prediction
        use_top = np.isfinite(c_top) & (~np.isfinite(c_bot) | (np.abs(c_top) <= np.abs(c_bot)))
        single = np.where(use_top, c_top, c_bot)
        # a lone edge far from the prediction is more likely the drop's outline than the strip's; not
        # where a node of the wet zone lies in the air (off the strip and off the drop: a fast-turning
        # wet zone left behind by its prediction, only its outer edge to see): the edge then found next
        # to it is the strip's
        far_edge = ~(np.abs(single) <= single_max)
        if wet is not None and pred_move is not None and state.hidden_nodes == 0:
            # inside the wet zone the lone edge is the strip's lower face (its upper face is under the
            # liquid), and the prediction is uncertain by a share of its own move: there the edge may
            # lie up to LONE_EDGE_PER_MOVE of the predicted move away (a fast fold at 6667 frames/s:
            # the wet strip at its lift-off under the drop predicted 2-2.4 px off, its edge refused
            # and the stretch left to the interpolation, which kinked it 3.3 px).  Not while a dry end
            # lies hidden in the silhouette (carried): on the demo's closing fold r16_faster the
            # wrapped strip's lower face then drew the chain along itself, its contact lines 0.58 ->
            # 1.6 px RMS
            far_edge &= ~(wet_inner & (np.abs(single) <= np.maximum(single_max, LONE_EDGE_PER_MOVE * pred_move)))
        if wet is not None:
            # (only the wet nodes whose lone edge lies beyond single_max are looked at)
            cand = np.flatnonzero(far_edge & (np.abs(single) <= search) & wet_inner)
            if cand.size:
                off = np.array([[-1.0], [0.0], [1.0]])
                f0 = sample(feature, nodes[cand, 0] + off * q[cand, 0], nodes[cand, 1] + off * q[cand, 1],
                            fill=0.0).mean(axis=0)
                far_edge[cand[f0 < AIR_LEVEL * state.level]] = False
        single = np.where(far_edge, np.nan, single)
        # where the strip touches itself (arm tips closing on each other) the dark beyond its lone
        # edge is its other part, not the drop: that edge is the strip's own
        if touching is None:
            touching = self_touching(nodes, 2 * half)   # once a frame (its parts move little between rounds)
        # each end seen next to its tip: both edges clean, or its own edge where it touches itself
        seen = both | (touching & np.isfinite(single))
        if free_end is None:
            # an end seen over FREE_END_PX or more from its tip inward (decided in the first
            # round): a dry arm standing out of the drop's silhouette, perhaps passing in front of
            # it further in.  It is not carried (its tip part is observed; a hidden stretch inward
            # of it is bridged, bridge_hidden), and lone edges inward of it with the drop's dark
            # beyond are the silhouette's outline
            # (up to FREE_END_MISS_MAX of those nodes may go unseen: a dust speck, a repaired sensor
            # pixel or noise on one node does not make a free end hidden)
            n_free = max(FREE_END_MIN_NODES, int(np.ceil(FREE_END_PX / spacing)))
            free_end = tuple(bool(e.size >= n_free and np.count_nonzero(~e) <= FREE_END_MISS_MAX)
                             for e in (seen[tip:tip + n_free], seen[m - tip - n_free:m - tip]))
        off_floor = np.ones(m, bool) if floor is None else \
            floor[0] * nodes[:, 0] + floor[1] - nodes[:, 1] > FLOOR_SNAP_PX
        # dark on both sides without a clean pair of edges: inside the drop's silhouette
        dark_both = ~both & (np.minimum(o_t, o_b) > 0.7 * state.level) & off_floor
        if wet is not None:
            # a dry node (no liquid on either face) off the support with one side as dark as the
            # drop and no edge there lies inside the drop's silhouette (a liquid cap bulging past
            # a dry arm): its lone edge on the other side is the silhouette's outline, which may run
            # a few px off the strip; the node is left to the interpolation between its observed
            # neighbours (the arm's tip beyond, the wet zone) instead of walking out along that
            # outline.  Not on a dry end hidden inside the silhouette (2 or more nodes dark on both
            # sides): that end is carried by continuity (carry_hidden_ends)
            o_far = np.where(use_top, o_b, o_t)
            in_cap = ~both & off_floor & (o_far > 0.7 * state.level) & ~touching & ~over_gap
            if dim_body:
                # a clear drop's body is dimmer than the strip: a side brighter than the strip is its rim
                # or highlight beside the arm, not a cap (the clear drop's closing arms, their lone edges
                # next to the highlight dropped, drifted 0.4 -> 2 px over four frames with the prediction)
                in_cap &= o_far < DIM_BODY_BRIGHT * state.level
            for side in (0, 1):
                if side == 0:
                    dry = s_nodes < wet[0] - 2.0 - MENISCUS_PX
                    near = np.flatnonzero(~dry & (s_nodes < wet[0] - 2.0))
                else:
                    dry = s_nodes > wet[1] + 2.0 + MENISCUS_PX
                    near = np.flatnonzero(~dry & (s_nodes > wet[1] + 2.0))[::-1]
                if np.count_nonzero(dry & (dark_both | hidden_dry)) < 2 or free_end[side]:
                    cap = dry & in_cap
                    # next to the contact line the meniscus darkens the strip's side as well, so
                    # a dark side there is the cap only where it continues the cap's run from
                    # beyond (the cap bulging past the arm down to the contact line: its outline
                    # runs 1-3 px off the strip there, and taking it bends the arm outwards)
                    before = (near[0] - 1 if side == 0 else near[0] + 1) if near.size else -1
                    if 0 <= before < m and cap[before]:
                        run = np.cumprod(in_cap[near]).astype(bool)
                        cap[near[run]] = True
                    single = np.where(cap, np.nan, single)
        delta = np.where(both, c_both, single)
        w = np.where(both, 1.0, np.where(np.isfinite(single), 0.5, 0.0))
        if floor is not None:
            # near a dark support with no gap showing under the strip (no lower edge): it lies
            # on the support (a gap would show the background; blurred, from about 1 px)
            y_f = floor[0] * nodes[:, 0] + floor[1]
            covered = o_t > 0.7 * state.level
            if wet is not None:
                # (the wet zone's upper edge is the drop's, masked: liquid covers it, even where the
                # level above is the meniscus's corner, half the drop's, next to a contact line)
                covered |= (s_nodes > wet[0] - 2.0) & (s_nodes < wet[1] + 2.0)
            hidden_low = (y_f - nodes[:, 1] < FLOOR_SNAP_PX) & ~both & ~np.isfinite(bot) & ~np.isfinite(top) \
                & covered
            # below it something as dark as the strip (a shiny support's mirror image, a black
            # support): it stays where it lies until a gap shows under it
            resting = hidden_low & (o_b > RESTING_DARK * state.level)
            # a grey support: it lies on it (the matched filter's noise would walk it into the drop)
            lying = hidden_low & ~resting & (o_b > 0.5 * state.level)
            on = lying | resting
            if on.any():
                # a gap opening under it (brighter than both what lies below and the strip,
                # blurred to a dip) lifts it: its lower edge is the half-way level between the gap
                # and the strip, both measured locally on the profile
                gi = np.flatnonzero(on)
                g = gap_lift(feature, nodes[gi], q[gi], half, state.level, search, noise, resolved=resting[gi])
                lifted = np.zeros(m, bool)
                lifted[gi[np.isfinite(g)]] = True
                delta[lifted] = g[np.isfinite(g)]
                w[lifted] = 0.5
                # next to a lifted stretch a gap thinner than the noise may still be open: those
                # nodes are left to the interpolation rather than pinned to the support
                near = np.convolve(lifted.astype(float), np.ones(2 * GAP_MARGIN_NODES + 1), "same") > 0
                lying &= ~lifted
                resting &= ~lifted
                free = (lying | resting) & near
                lying &= ~free
                resting &= ~free
                w[free] = 0.0
                delta[free] = 0.0
            delta = np.where(lying, (nodes[:, 1] - y_f) / np.maximum(-q[:, 1], 0.5), delta)
            # a resting node stays where it lay in the last frame, not where the last motion would
            # carry it: nothing in the image stops it there, and the prediction's drift added up
            # frame after frame (wrapping fold on a shiny support: the nodes next to the contact
            # lines 1 px high, then 7 px)
            delta = np.where(resting, 0.0 if previous is None else np.sum((previous - nodes) * q, axis=1), delta)
            w = np.where(lying | resting, 0.5, w)
            # a lone edge facing the support across the narrow gap where a wrapped strip leaves it:
            # the level beyond it is the gap's, not the support's
            # (only where the level beyond it is the support's: over a gap wide enough to hold the
            # 2.5-5 px it is taken from, the crossing is already the gap's)
            wedge = wedge_edges(feature, nodes, q, single, ~both & ~use_top & np.isfinite(single)
                                & ~(lying | resting) & (o_b >= 0.5 * state.level), y_f, half, state.level,
                                noise)
            delta = np.where(np.isfinite(wedge), wedge, delta)
        if noise is not None:
            # hidden inside the drop's silhouette: dark on both sides, no clean edge
            hidden = ~np.isfinite(delta) & (np.minimum(o_t, o_b) > 0.7 * state.level)
            # the same off the support (on a dark support the strip is dark on both sides too):
            # a dry end there is carried by continuity (carry_hidden_ends), and is not chased
            hidden_dry |= dark_both
            if hidden.any():
                sgn = np.where(state.level > 0.5 * (o_t + o_b), 1.0, -1.0)[hidden]
                r = ridge_inside(feature, nodes[hidden], q[hidden], half, sgn, noise)
                delta[hidden] = r
                w[hidden] = np.where(np.isfinite(r), 0.3, 0.0)
        # the end nodes' normals cross the tip: not a clean profile
        w[:tip] = 0.0
        w[-tip:] = 0.0
        delta = np.where(np.isfinite(delta), delta, 0.0)
        observed = float((w > 0).mean())
        if seen_first is None:
            seen_first = w > 0
        if observed < 0.05:
            return StripState(nodes=state.nodes.copy(), thickness=state.thickness, level=state.level,
                              length=state.length, observed=observed, thickness_clean=state.thickness_clean,
                              rest_length=state.rest_length)
        okn = w > 0
        w0 = w.copy()   # before the fill: 1 both edges, 0.5 one edge, 0.3 a ridge inside the silhouette
        measured = w0 > 0
        measured[:tip] = measured[tip]        # the tips: placed by the end search along the strip
        measured[-tip:] = measured[-tip - 1]
        paired = w >= 1.0   # both edges clean (against the background on both sides)
        nfit = max(3, int(round(12.0 / spacing)))
        if not okn.all():
            # between observed nodes: linear interpolation; beyond the last ones: the line fitted to
            # the nfit observed nodes there, extrapolated (a rotating arm)
            delta = np.where(okn, delta, _fill_unobserved(delta, okn, nfit))
            w = np.where(okn, w, 0.2)
        if smooth > 0:
            delta = _weighted_smooth(delta, w, _gauss_kernel(smooth))
        nodes = nodes + delta[:, None] * q
        if wet is not None and not okn.all():
            # a short gap under the drop (the dry arms' hidden stretches are bridge_hidden's)
            nodes = bridge_gaps(nodes, (w0 > 0) | (s_nodes < wet[0]) | (s_nodes > wet[1]),
                                int(np.ceil(GAP_THICKNESSES * thickness / spacing)),
                                max(2, int(np.ceil(GAP_SPAN_THICKNESSES * thickness / spacing))))
        k_back = max(2, int(np.ceil(FOLD_BACK_SPAN * thickness / spacing)))
        back = doubling_back(nodes, k_back)
        if back.any():
            # only a stretch in view: an end beyond the image's border has no edges to place it, and
            # where it turns back there the cut would pull it into view (it is left to the end rules)
            for i, j in true_runs(back):
                if not in_view(nodes[i:j], feature.shape).all():
                    back[i:j] = False
        if back.any() and np.count_nonzero(~back) >= 2:
            # the chain turns back on itself within a few thicknesses (a loop or a hairpin, drawn by
            # the edges of something else: the drop's outline where an arm meets it). No elastic
            # strip bends that tightly (its faces would be strained by tens of per cent): the
            # stretch is cut, its nodes put on the straight line between its neighbours and the chain
            # spaced evenly again (the ends' search then restores its length)
            idx, keep = np.flatnonzero(back), np.flatnonzero(~back)
            for c in range(2):
                nodes[idx, c] = np.interp(idx, keep, nodes[keep, c])
            measured &= ~back
            w0 = np.where(back, 0.0, w0)
            nodes = resample(nodes, m)
            cut_back = True
        if wet is not None and not okn.all():
            dry = (s_nodes < wet[0] - 2.0 - MENISCUS_PX) | (s_nodes > wet[1] + 2.0 + MENISCUS_PX)
            bridged = bridge_hidden(nodes, w0 >= 0.5, dry, nfit, islands=drop_hides)
            measured &= ~np.any(bridged != nodes, axis=1)
            nodes = bridged
        # the tip nodes follow the prediction's shape (bent on a fast-turning arm): put them on
        # the strip's axis observed next to them, so that the end is searched along the strip
        if capped is not None and capped.any():
            nodes = _tips_on_axis(nodes, paired, tip, nfit, capped, min_span=TIP_AXIS_MIN_NODES)
        if floor is not None:
            # an end lying on the support: its tip nodes (no profile of their own) on the axis of the
            # strip seen resting next to them.  The support only stops the strip from below, so the
            # tip's noise, clipped there, walks it upwards frame after frame (a tilted camera: the tip
            # 2 px up and 4 px short after 30 frames)
            resting = paired & (floor[0] * nodes[:, 0] + floor[1] - nodes[:, 1] < FLOOR_SNAP_PX + 0.5)
            nodes = _tips_on_axis(nodes, resting, tip, nfit)
        # an end touching another part of the strip (closing arms' tips meeting): its tip nodes, with
        # no profile of their own, follow the axis of the arm seen next to them (its own edges, or its
        # outer edge where it lies against the other arm) instead of bending over the other arm
        touch_axis = np.zeros(m, bool)
        if touching[:tip + 1].any():
            touch_axis[:tip + nfit] = seen[:tip + nfit] & (w0[:tip + nfit] > 0)
        if touching[m - tip - 1:].any():
            touch_axis[m - tip - nfit:] = seen[m - tip - nfit:] & (w0[m - tip - nfit:] > 0)
        if touch_axis.any():
            nodes = _tips_on_axis(nodes, touch_axis, tip, nfit)
        if floor is not None:
            nodes[:, 1] = np.minimum(nodes[:, 1], floor[0] * nodes[:, 0] + floor[1])
        hl, hr = tip_hooks(nodes, k_back)
        if hl and not in_view(nodes[:hl + 1], feature.shape).all():
            hl = 0
        if hr and not in_view(nodes[m - hr - 1:], feature.shape).all():
            hr = 0
        if hl or hr:
            # a tip turning back on the arm (see tip_hooks): cut off, the ends' search restores it
            nodes = resample(nodes[hl:m - hr], m)
            measured = np.concatenate([np.zeros(hl, bool), measured[hl:m - hr], np.zeros(hr, bool)])
            cut_back = True
        for _chase in range(3):
            # an end that moved by the whole search range is chased further.  An end resting on the
            # support: its profile averaged across the strip (see END_ACROSS)
            across = (0.0, 0.0)
            if noisy:
                across = (END_ACROSS * thickness, END_ACROSS * thickness)
            elif floor is not None:
                lift = floor[0] * nodes[:, 0] + floor[1] - nodes[:, 1]
                across = tuple(END_ACROSS * thickness if np.all(np.abs(lift[sl]) < FLOOR_SNAP_PX + 0.5) else 0.0
                               for sl in (slice(0, tip + 1), slice(m - tip - 1, m)))
            el, er, clear_l, clear_r = find_ends(feature, nodes, state.level, search, end_levels=end_levels,
                                                 clear=True, across=across, spread_across=end_widths)
            el, er = clamp(float(el), -search, search), clamp(float(er), -search, search)
            if wet is not None:
                # an end hidden in the drop's silhouette has no end of its own to find (it is carried);
                # a free end (seen from its tip inward) has, whatever lies hidden inward of it
                if np.count_nonzero(hidden_dry & (s_nodes < wet[0] - 2.0 - spreading[0])) >= 2 and not free_end[0]:
                    el = 0.0
                if np.count_nonzero(hidden_dry & (s_nodes > wet[1] + 2.0 + spreading[1])) >= 2 and not free_end[1]:
                    er = 0.0
            # an end touching another part of the strip (closing arm tips) has no end of its own to
            # find (the dark runs on into the other part): with the rest length known, that end
            # takes up the length the rest of the chain leaves.  Only where its own outer edge is
            # seen against the background next to its tip: inside the drop's silhouette a touching
            # end is hidden like any other
            touch_seen = touching & np.isfinite(single)
            touch_end = (bool(touching[:tip + 1].any() and touch_seen[:tip + span].any()),
                         bool(touching[m - tip - 1:].any() and touch_seen[m - tip - span:].any()))
            # a touching end that stands clear against the background beyond its tip (the tips
            # side by side, end faces free) has its own end, found as any other
            touch_end = (touch_end[0] and not clear_l, touch_end[1] and not clear_r)
            if state.rest_length is not None and any(touch_end):
                short = state.rest_length - float(arc_length(nodes)[-1])
                if touch_end[0] and touch_end[1]:
                    el = er = 0.5 * short
                elif touch_end[0]:
                    el = short - er
                else:
                    er = short - el
                el, er = clamp(float(el), -search, search), clamp(float(er), -search, search)
            t, _ = tangents_normals(nodes)
            chain = np.vstack([nodes[0] - el * t[0], nodes[1:-1], nodes[-1] + er * t[-1]])
            nodes = resample(chain, m)
            if max(abs(el), abs(er)) < 0.9 * search:
                break
        if floor is not None:
            nodes[:, 1] = np.minimum(nodes[:, 1], floor[0] * nodes[:, 0] + floor[1])
    if wet is not None and noise is not None and seen_first is not None:
        carried = carry_hidden_ends(nodes, state.nodes if previous is None else previous, hidden_dry,
                                    seen_first & ~hidden_dry, s_nodes,
                                    (wet[0] - spreading[0], wet[1] + spreading[1]),
                                    free=tuple(f or t for f, t in zip(free_end, touch_end)),
                                    moved=None if previous is None else state.nodes, seen=state.measured,
                                    shape=feature.shape)
        moved = np.any(carried != nodes, axis=1)
        measured &= ~moved
        nodes = carried
        ref = state.rest_length
        half_m = m // 2
        ends_carried = (bool(moved[:half_m].any()), bool(moved[half_m:].any()))
        if ref is not None and any(ends_carried) and state.hidden_nodes >= 2:
            # a carried end's length is not seen: the chain of a fixed node count, evenly spaced,
            # let it drift with the seen part's length frame after frame (closing demo r16_fast: the
            # chain 327.7 -> 340.3 px over its last 8 frames against L = 333 px, both contact lines
            # 3.5 px along).  Where an end was hidden in the frame before too (the first frame of a
            # hidden end keeps its seen length: at that transition the chain's length is off for
            # other reasons, and trimming it moved the arm's tip, 0.59 -> 0.89 px), the carried
            # ends take up the difference between the rest length and the chain's
            excess = float(arc_length(nodes)[-1]) - ref
            if abs(excess) <= 0.03 * ref:
                share = excess / sum(ends_carried)
                nodes = trim_ends(nodes, share if ends_carried[0] else 0.0, share if ends_carried[1] else 0.0)
    length = float(arc_length(nodes)[-1])
    held = False
    ref = state.rest_length
    if ref is not None and abs(length / ref - 1.0) > 0.03:
        # an end was lost: hold the length, about the chain's middle
        nodes = hold_length(nodes, ref)
        length = ref
        held = True
    return StripState(nodes=nodes, thickness=thickness, level=state.level, length=length,
                      observed=observed, thickness_clean=thickness_clean, rest_length=ref, held=held,
                      hidden_nodes=_hidden_beyond(hidden_dry, s_nodes, wet),
                      measured=measured, cut_back=cut_back)


#: a lone edge facing the support may lie across the wedge of a gap under the strip within this many
#: thicknesses above its rest line (see wedge_edges)
WEDGE_THICKNESSES = 2.0
#: ... and that gap counts as resolved (the crossing of half the strip's level into it unbiased) where
#: it dips below this fraction of the strip's level (0.5 moved a blurred open fold's centreline to
#: 0.5-0.64 px on 3 of 4 noise draws, from 0.40)
WEDGE_DIP = 0.35


def wedge_edges(feature: np.ndarray, nodes: np.ndarray, normals: np.ndarray, single: np.ndarray,
                cand: np.ndarray, y_floor: np.ndarray, half: float, level: float,
                noise: float | None) -> np.ndarray:
    """Centre offsets of nodes whose lone edge faces the support across a gap under them; NaN elsewhere.

    Where a strip wrapped around the drop (or an arm lifting) leaves the
    support, the gap under it opens as a wedge.  The level beyond a lone
    edge is taken 2.5-5 px beyond it (:func:`edges_along_normals`), which
    there lies on the support rather than in the gap: the half-way crossing
    between the strip's level and the support's lies on the strip's side of
    the gap, and the centre comes out high (by up to 0.8 px, over 10-20 px
    either side of where the strip touches the support).  For a lone edge on
    the support's side (``single``: implied centre offsets; ``cand``: the
    nodes to look at) with the centre 0.25 px to ``WEDGE_THICKNESSES``
    thicknesses above the rest line ``y_floor`` (px at each node), the gap
    is the lowest level between the strip's face and the support's surface
    (the rest line + h/2).  Where the support is at least half as dark as
    the strip (a pale one, as in front light, does not pull the crossing
    up) and the gap is resolved (it dips below ``WEDGE_DIP`` of the strip's
    level and below the support's by more than the noise), the edge is the
    crossing from the strip into the gap of half the strip's level (the gap
    reaches the background), and the centre lies half a thickness inside
    it.  Only a move towards the support, and not below the rest line, is
    taken.  A gap narrower than the blur (under about 1 px at a 0.6 px
    defocus) is not resolved, and its bias stays.
    """
    out = np.full(nodes.shape[0], np.nan)
    off = np.where(np.isfinite(single), single, 0.0)
    idx, res = _gap_under(feature, nodes + off[:, None] * normals, normals, cand, y_floor, half, level, noise)
    if idx.size == 0:
        return out
    edge = res[0]
    new = off[idx] - (edge - half)
    # (towards the support only, and not below the rest line: the support is rigid)
    ok = np.isfinite(edge) & (new <= off[idx]) & (y_floor[idx] - (nodes[idx, 1] + new * normals[idx, 1]) >= 0.0)
    out[idx[ok]] = new[ok]
    return out


def pair_over_gap(feature: np.ndarray, nodes: np.ndarray, normals: np.ndarray, top: np.ndarray,
                  bot: np.ndarray, cand: np.ndarray, y_floor: np.ndarray, half: float, level: float,
                  noise: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Lower edges of pairs seen just above the support with a gap under them (``bot`` elsewhere).

    A strip lifting off a dark support (an arm starting to turn, a wrapped
    strip's foot), its two edges seen h apart: the level beyond its lower
    edge, taken 2.5-5 px out, lies on the support across a gap narrower than
    that, so the crossing half-way to it sits high on the strip's own
    flank and the pair's midpoint comes out high (a blurred arm 0.5-0.7 px
    above its lift).  Where the profile from the centre to the support's
    surface dips below both the strip's and the support's levels by more
    than the noise (the gap shows; see :func:`wedge_edges` for the levels),
    the lower edge is the crossing of half the strip's level into a resolved
    gap (below ``WEDGE_DIP`` of it: the gap reaches the background), and is
    dropped where the gap is not resolved (blur fills it: no crossing there
    is unbiased), leaving the upper edge, against the background, to place
    the node.  ``cand``: the nodes to look at (pairs facing the support, the
    upper edge against the background).  Also returns the nodes where that
    gap shows (the dark beyond their lower side is the support's, not the
    drop's: they do not lie inside its silhouette).
    """
    out = bot.copy()
    over = np.zeros(bot.shape[0], bool)
    off = 0.5 * (top + bot)
    idx, (edge, pg, core, sup) = _gap_under(feature, nodes + np.where(np.isfinite(off), off, 0.0)[:, None] * normals,
                                            normals, cand & np.isfinite(off), y_floor, half, level, noise)
    if idx.size == 0:
        return out, over
    thr = _gap_threshold(level, noise)
    gap = np.isfinite(pg) & (sup >= 0.5 * core) & (pg < np.minimum(core, sup) - thr)
    out[idx[gap]] = np.where(np.isfinite(edge[gap]), off[idx[gap]] - edge[gap], np.nan)
    over[idx[gap]] = True
    return out, over


def _gap_threshold(level: float, noise: float | None) -> float:
    """The contrast by which a gap under the strip must dip below the strip's and the support's levels."""
    return max(0.1 * level, 4.0 * (noise or 0.0))


def _gap_under(feature: np.ndarray, c: np.ndarray, normals: np.ndarray, cand: np.ndarray, y_floor: np.ndarray,
               half: float, level: float, noise: float | None):
    """The nodes among ``cand`` whose normal's negative side faces the support and whose centres ``c`` lie
    0.25 px to ``WEDGE_THICKNESSES`` thicknesses above the rest line, and :func:`_wedge_kernel`'s
    results for them (edges, gap, core and support levels), shared by :func:`wedge_edges` and
    :func:`pair_over_gap`."""
    down = -normals[:, 1] > 0.3            # the normal's negative side faces the support (y down)
    near = (y_floor - c[:, 1] < WEDGE_THICKNESSES * 2.0 * half) & (y_floor - c[:, 1] > 0.25)
    idx = np.flatnonzero(cand & down & near)
    if idx.size == 0:
        return idx, (np.empty(0),) * 4
    return idx, _wedge_kernel(feature, np.ascontiguousarray(c[idx]), np.ascontiguousarray(normals[idx]),
                              np.ascontiguousarray(y_floor[idx], dtype=np.float64), float(half),
                              float(_gap_threshold(level, noise)), float(WEDGE_DIP),
                              float(half + 2.0 * WEDGE_THICKNESSES * half + 1.0))


@njit(cache=True)
def _wedge_kernel(feature, c, normals, y_floor, half, thr, dip, u_max):
    """The edges of :func:`wedge_edges` (offsets from the implied centres along -normal; NaN where
    no resolved gap under a support half as dark as the strip shows)."""
    step = 0.25
    n_u = int(np.ceil(u_max / step))
    n = c.shape[0]
    out = np.full(n, np.nan)
    gaps = np.full(n, np.nan)
    cores = np.full(n, np.nan)
    sups = np.full(n, np.nan)
    prof = np.empty(n_u)
    for i in range(n):
        nx, ny = normals[i, 0], normals[i, 1]
        core = -np.inf
        jg = -1
        pg = np.inf
        for j in range(n_u):
            u = j * step
            x, y = c[i, 0] - nx * u, c[i, 1] - ny * u
            v = bilinear_at(feature, x, y, np.float32(0.0))
            prof[j] = v
            if u <= 0.5 * half and v > core:
                core = v
            # the gap: the lowest level from 1 px inside the strip's face to 0.5 px below the
            # support's surface (the rest line + h/2)
            if u >= half - 1.0 and y - (y_floor[i] + half) <= 0.5 and v < pg:
                pg = v
                jg = j
        if jg < 0:
            continue
        # the support's level: 3 samples 1.5-2.5 px below its surface along the normal
        dn = max(-ny, 0.3)
        u0 = (y_floor[i] + half - c[i, 1]) / dn
        sup = 0.0
        for d in (1.5, 2.0, 2.5):
            u = u0 + d / dn
            sup += bilinear_at(feature, c[i, 0] - nx * u, c[i, 1] - ny * u, np.float32(np.nan))
        sup /= 3.0
        gaps[i], cores[i], sups[i] = pg, core, sup
        # (a support at least half as dark as the strip: the level beyond taken on it moved the
        # crossing; against a pale one, as in front light, the crossing is not pulled up)
        if not (np.isfinite(sup) and sup >= 0.5 * core and pg < min(core, sup) - thr and pg < dip * core):
            continue
        mid = 0.5 * core
        # the last sample at or above mid before the gap, going out from the core
        ja = -1
        for j in range(jg):
            if prof[j] >= mid:
                ja = j
        if ja < 0:
            continue
        ja = min(ja, n_u - 2)
        p0, p1 = prof[ja], prof[ja + 1]
        f = (p0 - mid) / (p0 - p1) if p0 != p1 else 0.5
        out[i] = ja * step + min(max(f, 0.0), 1.0) * step
    return out, gaps, cores, sups


#: the tilt of the strip at rest searched for (degrees either way) and its step
REST_TILT_MAX_DEG = 6.0
REST_TILT_STEP_DEG = 0.5

#: a node whose own feature level is below this fraction of the strip's lies in the air (off the strip)
AIR_LEVEL = 0.3

#: an end seen in a row from its tip inward over this length (px, and at least FREE_END_MIN_NODES
#: nodes) is free: observed, not carried (shorter: a stub, or an arm just entering the silhouette,
#: whose carried shape is the better estimate).  20 px: a large drop (R 60 px) leaves its closing
#: arms' tips 25-30 px in view above it, which at 30 px were carried (and lost: 8.7-106 px)
FREE_END_PX = 20.0
FREE_END_MIN_NODES = 8
FREE_END_MISS_MAX = 2

#: parts of the strip whose centrelines come within its thickness + this (px) touch (self_touching):
#: there the profile across one part reaches the other (the narrow gap between them, blurred, does not
#: reach the background), so neither its edge facing the other part nor its end is its own
TOUCH_MARGIN_PX = 4.0

#: fewest unobserved dry nodes in a row bridged geometrically (:func:`bridge_hidden`)
BRIDGE_MIN_NODES = 4
#: observed nodes this few between hidden dry nodes on both sides are bridged over (see bridge_hidden)
BRIDGE_ISLAND_NODES = 2
#: ... the bridge's tangent the axis of up to this many spans of observed dry nodes beyond it
TANGENT_SPANS = 3


def self_touching(nodes: np.ndarray, thickness: float, margin: float = TOUCH_MARGIN_PX) -> np.ndarray:
    """Nodes with another part of the chain within ``thickness + margin`` px: where the strip
    touches itself (parts closer than 3 thicknesses + 6 px along the chain do not count)."""
    return _self_touching(np.ascontiguousarray(nodes, dtype=np.float64), float(thickness), float(margin))


@njit(cache=True)
def _self_touching(nodes, thickness, margin):
    m = nodes.shape[0]
    out = np.zeros(m, np.bool_)
    if m < 2:
        return out
    spacing = 0.0
    ang = np.empty(m - 1)
    for i in range(m - 1):
        dx = nodes[i + 1, 0] - nodes[i, 0]
        dy = nodes[i + 1, 1] - nodes[i, 1]
        spacing += np.hypot(dx, dy)
        ang[i] = np.arctan2(dy, dx)
    spacing /= m - 1
    k = int(np.ceil((3 * thickness + 6.0) / max(spacing, 1e-9)))
    # a chain whose tangent turns by less than pi in all keeps every stretch of it longer than
    # k nodes at least cos(range/2) x its length apart: no contact possible (flat strips, open folds)
    lo = hi = cur = ang[0]
    for i in range(1, m - 1):
        d = ang[i] - ang[i - 1]
        d = (d + np.pi) % (2 * np.pi) - np.pi   # the turn between segments (unwrapped)
        cur += d
        lo = min(lo, cur)
        hi = max(hi, cur)
    spread = hi - lo
    if spread < np.pi and np.cos(0.5 * spread) * k * spacing > thickness + margin:
        return out
    r2 = (thickness + margin) ** 2
    for i in range(m):
        for j in range(i + k + 1, m):
            dx = nodes[j, 0] - nodes[i, 0]
            dy = nodes[j, 1] - nodes[i, 1]
            if dx * dx + dy * dy <= r2:
                out[i] = True
                out[j] = True
    return out


def bridge_hidden(nodes: np.ndarray, observed: np.ndarray, dry: np.ndarray, span: int,
                  min_run: int = BRIDGE_MIN_NODES, islands: bool = False) -> np.ndarray:
    """Unobserved stretches of a dry arm between two observed parts, bridged by a smooth curve.

    A dry arm passing in front of the drop's silhouette (a strip narrower
    than the drop, its arms closing over it) has no edge of its own there:
    dark on dark, and its lone edges are the drop's outline.  The
    displacement interpolated between the observed neighbours keeps such
    nodes where their prediction put them, and the prediction (the last
    motion, damped) lags behind an arm turning over the drop frame after
    frame.  A dry arm carries no load but its own inertia and weight: it is
    smooth and nearly straight.  Each run of unobserved nodes with
    ``min_run`` or more dry ones among them, between observed nodes whose
    ``span`` neighbours beyond are all observed (else the run is left to
    the interpolation: a short stub's direction is not known), is replaced
    by a curve through the two observed nodes next to it: the cubic Hermite
    curve with the tangents of the dry arm beyond each (principal axis of
    the ``span`` nodes; the magnitudes the chord's length), or, where one
    side is the wet zone (curved: its tangent is not imposed), the parabola
    tangent to the dry side's arm.  The nodes are put at equal arc length
    along it (the chain is resampled evenly afterwards).

    Parameters
    ----------
    nodes : ndarray, shape (M, 2), px
    observed : ndarray of bool, shape (M,)
        Nodes with an edge measured this round.
    dry : ndarray of bool, shape (M,)
        Nodes on a dry arm (clear of the wet zone and its meniscus).
    span : int
        Observed nodes used for each tangent.
    islands : bool
        Runs of at most ``BRIDGE_ISLAND_NODES`` observed dry nodes between
        unobserved dry ones count as unobserved (the arm cannot be seen in
        front of the drop: :func:`update_strip`, ``drop_hides``).

    Returns
    -------
    ndarray, shape (M, 2)
    """
    m = nodes.shape[0]
    if np.count_nonzero(~observed & dry) < min_run:
        return nodes
    if islands:
        # a few nodes "observed" in the middle of a hidden dry stretch in front of a drop as dark as
        # the strip (the refraction spot's edge, the silhouette's outline, noise) do not show the arm:
        # the stretch is bridged through them
        observed = observed.copy()
        for i, j in true_runs(observed):
            if j - i <= BRIDGE_ISLAND_NODES and i > 0 and j < m and dry[i - 1] and dry[j] and dry[i:j].all():
                observed[i:j] = False
    out = nodes.copy()
    # the runs of unobserved nodes, between the observed nodes a and b
    for i, j in true_runs(~observed):
        a, b = i - 1, j
        if a < 0 or b >= m or np.count_nonzero(dry[a + 1:b]) < min_run:
            continue
        left = np.arange(max(0, a - span + 1), a + 1)
        right = np.arange(b, min(m, b + span))
        if left.size < span or right.size < span or not (observed[left].all() and observed[right].all()):
            continue
        chord = nodes[b] - nodes[a]
        c = float(np.hypot(*chord))
        if c < 1e-9:
            continue
        tangents = [_axis_along(nodes[sel], chord) if dry[sel].all() else None for sel in (left, right)]
        if (tangents[0] is None) != (tangents[1] is None):
            # one side the wet zone: the other runs to the arm's free tip, where the bending moment
            # vanishes and the arm straightens: its tangent is the axis of up to TANGENT_SPANS spans of
            # observed dry nodes there (one span's axis tilted the bridge of an arm hidden over 90 px
            # in front of the drop by its nodes' noise, 1 px in the middle)
            d = -1 if tangents[0] is not None else 1
            e = a - span + 1 if d < 0 else b + span - 1
            while 0 <= e + d < m and abs(e + d - (a if d < 0 else b)) < TANGENT_SPANS * span \
                    and observed[e + d] and dry[e + d]:
                e += d
            ext = np.arange(e, a + 1) if d < 0 else np.arange(b, e + 1)
            tangents[0 if d < 0 else 1] = _axis_along(nodes[ext], chord)
        u = np.linspace(0.0, 1.0, 8 * (b - a) + 1)[:, None]
        if tangents[0] is not None and tangents[1] is not None:
            pts = _hermite_curve(nodes[a], tangents[0], nodes[b], tangents[1], u.size)
        elif tangents[0] is not None or tangents[1] is not None:
            if tangents[0] is not None:
                ctrl = nodes[a] + tangents[0] * max(0.0, float(np.dot(chord, tangents[0]))) * 0.5
            else:
                ctrl = nodes[b] - tangents[1] * max(0.0, float(np.dot(chord, tangents[1]))) * 0.5
            pts = (1 - u) ** 2 * nodes[a] + 2 * u * (1 - u) * ctrl + u ** 2 * nodes[b]
        else:
            continue
        _place_on_curve(out, a, b, pts)
    return out


def _axis_along(p: np.ndarray, chord: np.ndarray) -> np.ndarray:
    """Unit direction of the points' principal axis, turned to run along ``chord``."""
    d = principal_axis(p)
    return d * np.sign(np.dot(d, chord) or 1.0)


def _hermite_curve(p0: np.ndarray, t0: np.ndarray, p1: np.ndarray, t1: np.ndarray, n: int) -> np.ndarray:
    """``n`` points along the cubic Hermite curve from ``p0`` to ``p1`` with the unit tangents ``t0``,
    ``t1`` scaled by the chord's length."""
    c = float(np.hypot(*(p1 - p0)))
    u = np.linspace(0.0, 1.0, n)[:, None]
    h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u
    h01, h11 = -2 * u ** 3 + 3 * u ** 2, u ** 3 - u ** 2
    return h00 * p0 + h10 * (c * t0) + h01 * p1 + h11 * (c * t1)


def _place_on_curve(out: np.ndarray, a: int, b: int, pts: np.ndarray) -> None:
    """Nodes ``a + 1 .. b - 1`` of ``out`` put at equal arc length along the polyline ``pts`` (which runs
    from node ``a`` to node ``b``)."""
    sl = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    w = np.linspace(0.0, sl[-1], b - a + 1)[1:-1]
    out[a + 1:b, 0] = np.interp(w, sl, pts[:, 0])
    out[a + 1:b, 1] = np.interp(w, sl, pts[:, 1])


#: an interior run of unobserved nodes at most this many thicknesses long is bridged by a smooth
#: curve (see bridge_gaps) ...
GAP_THICKNESSES = 2.0
#: ... between this many thicknesses of observed nodes on either side (their axes the tangents)
GAP_SPAN_THICKNESSES = 1.0


def bridge_gaps(nodes: np.ndarray, observed: np.ndarray, max_run: int, span: int) -> np.ndarray:
    """Short interior runs of unobserved nodes put on a smooth curve between their neighbours.

    Used in the wet zone (``observed`` true elsewhere): a dry arm's hidden
    stretches are :func:`bridge_hidden`'s.

    The displacement interpolated between observed neighbours keeps an
    unobserved node's offset from its prediction, so a kink in the prediction
    is kept as well, frame after frame (an open fold's lift-off under the
    drop, defocus 1.5 px: three nodes without an edge held 1.5-2.4 px above
    the strip for five frames).  A run of at most ``max_run`` unobserved nodes
    with ``span`` observed ones on each side is put on the cubic Hermite curve
    between the observed nodes next to it, with the tangents of the observed
    nodes beyond (principal axes; magnitudes the chord's length), at equal
    arc length along it.  Over a few thicknesses an elastic strip bends
    smoothly.
    """
    m = nodes.shape[0]
    out = nodes
    for i, j in true_runs(~observed):
        a, b = i - 1, j
        if j - i > max_run or a - span + 1 < 0 or b + span > m:
            continue
        left, right = np.arange(a - span + 1, a + 1), np.arange(b, b + span)
        if not (observed[left].all() and observed[right].all()):
            continue
        chord = nodes[b] - nodes[a]
        if float(np.hypot(*chord)) < 1e-9:
            continue
        tang = [_axis_along(nodes[sel], chord) for sel in (left, right)]
        if out is nodes:
            out = nodes.copy()
        _place_on_curve(out, a, b, _hermite_curve(nodes[a], tang[0], nodes[b], tang[1], 8 * (b - a) + 1))
    return out


def principal_axis(p: np.ndarray) -> np.ndarray:
    """Unit direction of the least-squares line through points ``p`` (shape (n, 2)): the major axis
    of their 2x2 scatter matrix, in closed form (the sign is arbitrary)."""
    _, _, ux, uy = _principal_axis(np.ascontiguousarray(p, dtype=np.float64))
    return np.array([ux, uy])


@njit(cache=True)
def _principal_axis(p):
    """(centre x, centre y, ux, uy) of the points ``p`` (see :func:`principal_axis`)."""
    n = p.shape[0]
    cx = 0.0
    cy = 0.0
    for i in range(n):
        cx += p[i, 0]
        cy += p[i, 1]
    cx /= n
    cy /= n
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for i in range(n):
        dx = p[i, 0] - cx
        dy = p[i, 1] - cy
        sxx += dx * dx
        syy += dy * dy
        sxy += dx * dy
    th = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    return cx, cy, np.cos(th), np.sin(th)


#: a fast-turning arm's tip is put on the axis of the nodes next to it where at least this many of
#: them (up to the span) have both edges clean (see _tips_on_axis)
TIP_AXIS_MIN_NODES = 3


def _tips_on_axis(nodes: np.ndarray, paired: np.ndarray, tip: int, span: int,
                  capped: np.ndarray | None = None, min_span: int | None = None) -> np.ndarray:
    """The unobserved tip nodes of each end put on the strip's axis next to them.

    The ``tip`` end nodes have no profile of their own (their normals cross
    the tip): they take the displacement of the observed nodes inward,
    extrapolated, i.e. they keep the shape of the prediction.  A fast-turning
    arm predicted from its last motion (capped) is bent there, and the end,
    searched along the chain's end tangent, is then found where that line
    leaves the strip's side, short of the tip (1-7 px on the wrapping fold's
    arms, tips moving 10-16 px a frame), and the end is lost frame after
    frame.  Where the ``span`` nodes inward of the tip all have both edges
    clean (the strip against the background on both sides: its own axis,
    not an edge shared with the drop's outline), the tip nodes are placed on
    the straight line fitted to those nodes (principal axis), at their node
    spacing; with ``min_span``, where the run of such nodes from the tip
    inward is at least that long, on the line fitted to that run (a short
    dry arm, 18 px, whose nodes next to the contact line the meniscus
    darkens: its tip had been left bent across the arm).  Elsewhere (an end
    on or inside the drop's silhouette) the tip is left as it is.

    Parameters
    ----------
    nodes : ndarray, shape (M, 2)
        The chain after this round's displacements, px.
    paired : ndarray of bool, shape (M,)
        Nodes observed with both edges clean this round.
    tip : int
        Tip nodes at each end.
    span : int
        Nodes inward of the tip the axis is fitted to.
    min_span : int, optional
        Fewest such nodes (a run from the tip inward) the axis may be fitted
        to (default: ``span``).

    Returns
    -------
    ndarray, shape (M, 2)
    """
    m = nodes.shape[0]
    if m < tip + span + 1:
        return nodes
    nodes = np.ascontiguousarray(nodes, dtype=np.float64)
    use_capped = capped is not None
    cap = np.ascontiguousarray(capped if use_capped else paired, dtype=np.bool_)
    return _tips_on_axis_kernel(nodes, np.ascontiguousarray(paired, dtype=np.bool_), int(tip), int(span),
                                cap, use_capped, int(span if min_span is None else max(2, min(span, min_span))))


@njit(cache=True)
def _tips_on_axis_kernel(nodes, paired, tip, span, capped, use_capped, min_span):
    """Both ends of :func:`_tips_on_axis`."""
    m = nodes.shape[0]
    out = nodes.copy()
    for side in range(2):
        # the run of paired nodes next to the tip, up to span (at least min_span of them)
        run = 0
        for j in range(span):
            i = tip + j if side == 0 else m - tip - 1 - j
            if not paired[i]:
                break
            run += 1
        if run < min_span:
            continue
        s0 = tip if side == 0 else m - tip - run
        if use_capped:
            n0, n1 = (0, tip + run) if side == 0 else (m - tip - run, m)
            any_c = False
            for i in range(n0, n1):
                if capped[i]:
                    any_c = True
                    break
            if not any_c:
                continue   # the prediction moved this end as it was: not bent
        cx, cy, ux, uy = _principal_axis(nodes[s0:s0 + run])
        gap = 0.0   # the node spacing there
        for i in range(s0 + 1, s0 + run):
            gap += np.hypot(nodes[i, 0] - nodes[i - 1, 0], nodes[i, 1] - nodes[i - 1, 1])
        gap /= run - 1
        inner, outer = (s0, s0 + run - 1) if side == 0 else (s0 + run - 1, s0)
        if (nodes[inner, 0] - nodes[outer, 0]) * ux + (nodes[inner, 1] - nodes[outer, 1]) * uy < 0:
            ux, uy = -ux, -uy   # pointing out of the chain at this end
        proj = (nodes[inner, 0] - cx) * ux + (nodes[inner, 1] - cy) * uy
        bx, by = cx + proj * ux, cy + proj * uy
        for k in range(1, tip + 1):
            idx = inner - k if side == 0 else inner + k
            out[idx, 0] = bx + k * gap * ux
            out[idx, 1] = by + k * gap * uy
    return out


def _hidden_beyond(hidden: np.ndarray, s_nodes: np.ndarray, wet, meniscus: float = MENISCUS_PX) -> int:
    """Hidden dry nodes farther than 2 px + ``meniscus`` beyond the wet zone (the ones carried)."""
    if wet is None:
        return 0
    far = (s_nodes < wet[0] - 2.0 - meniscus) | (s_nodes > wet[1] + 2.0 + meniscus)
    return int(np.count_nonzero(hidden & far))


def hold_length(nodes: np.ndarray, length: float) -> np.ndarray:
    """The chain cut (or extended along its end tangents) to ``length`` about its middle."""
    cut = 0.5 * (float(arc_length(nodes)[-1]) - length)
    return trim_ends(nodes, cut, cut)


def trim_ends(nodes: np.ndarray, cut_left: float, cut_right: float) -> np.ndarray:
    """The chain cut by ``cut_left`` and ``cut_right`` px of arc length at its ends (negative: extended
    along the end tangents), its nodes evenly spaced again."""
    m = nodes.shape[0]
    s = arc_length(nodes)
    u = np.linspace(cut_left, s[-1] - cut_right, m)
    x = np.interp(u, s, nodes[:, 0])
    y = np.interp(u, s, nodes[:, 1])
    t, _ = tangents_normals(nodes)
    lo, hi = u < 0, u > s[-1]
    x[lo] = nodes[0, 0] + u[lo] * t[0, 0]
    y[lo] = nodes[0, 1] + u[lo] * t[0, 1]
    x[hi] = nodes[-1, 0] + (u[hi] - s[-1]) * t[-1, 0]
    y[hi] = nodes[-1, 1] + (u[hi] - s[-1]) * t[-1, 1]
    return np.column_stack([x, y])


def carry_hidden_ends(nodes: np.ndarray, pred: np.ndarray, hidden: np.ndarray, clean: np.ndarray,
                      s_nodes: np.ndarray, wet: tuple[float, float], min_hidden: int = 2,
                      anchor_span: int = 8, meniscus: float = MENISCUS_PX,
                      free: tuple[bool, bool] | None = None, moved: np.ndarray | None = None,
                      seen: np.ndarray | None = None, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Dry ends hidden inside the drop's silhouette, carried by continuity.

    A dry end (beyond the wet zone) with ``min_hidden`` or more nodes dark
    on both sides (more than ``meniscus`` px beyond the wet zone: next to the
    contact line the meniscus darkens the strip's side) has no edge of its
    own: the only edges near it are the drop's outline.  The whole dry end,
    up to the first node inward of it that is observed (an edge accepted)
    and not hidden (the anchor), keeps the shape it had in the previous
    frame: it is moved rigidly so that the anchor and the chain's tangent
    there (over ``anchor_span`` nodes inward) match the new frame's
    observation, i.e. it follows the observed motion of the strip next to
    it.  The turning angles relative to the anchor and the
    node spacing (arc length) are kept; nodes inside the wet zone are never
    moved.

    Parameters
    ----------
    nodes : ndarray, shape (M, 2)
        The centreline observed in the new frame, px.
    pred : ndarray, shape (M, 2)
        The previous frame's centreline (same node count and spacing), px.
    hidden : ndarray of bool, shape (M,)
        Nodes dark on both sides without a clean two-edge observation.
    clean : ndarray of bool, shape (M,)
        Nodes observed in the new frame (an edge accepted) and not hidden.
    s_nodes : ndarray, shape (M,)
        Arc length of the nodes, px.
    wet : (s_left, s_right)
        Arc lengths of the wet zone (the previous frame's contact lines), px.
    min_hidden : int
        Fewest hidden dry nodes that make an end hidden.
    anchor_span : int
        Nodes inward of the anchor used for its tangent.
    meniscus : float
        Hidden nodes within this distance (px) of the wet zone do not count.
    free : (bool, bool), optional
        Ends seen against the background from their tip inward (see
        :func:`update_strip`): not carried.
    moved, seen, shape : optional
        The prediction (``pred`` moved by its damped last motion), the nodes
        placed from the image in the frame of ``pred`` (bool, shape (M,)) and
        the image's shape: an end mostly seen in that frame (half its nodes
        beyond the meniscus or more) and whose predicted nodes lie in view is
        carried from ``moved`` instead.  Carried from the last frame's shape,
        an arm turning fast over the drop, just hidden, lagged by its last turn,
        the wet zone's chord it is turned with rotating less than the arm (R 60
        px closing arms 0.72-0.86 px worst frame, a 3 px strip's 0.64-0.66 px;
        so 0.48-0.57 and 0.34 px).  An end hidden for longer keeps its last
        shape: its last motion was itself carried, and adding it frame after
        frame walked the demo's dry ends, hidden inside the drop for 12 frames,
        9 px off; beyond the image's border no edge saw it.

    Returns
    -------
    ndarray, shape (M, 2): the centreline with its hidden dry ends carried.
    """
    out = nodes.copy()
    m = nodes.shape[0]
    for side in (0, 1):
        if side == 0:
            dry = np.nonzero(s_nodes < wet[0] - 2.0)[0]
        else:
            dry = np.nonzero(s_nodes > wet[1] + 2.0)[0][::-1]
        if dry.size < min_hidden + 1:
            continue
        hid = np.nonzero(hidden[dry])[0]  # positions along the dry run, from the end inwards
        # right at the contact line the meniscus darkens the strip's side: not the end hidden
        far = (s_nodes[dry] < wet[0] - 2.0 - meniscus) if side == 0 else (s_nodes[dry] > wet[1] + 2.0 + meniscus)
        hid = hid[far[hid]]
        if free is not None and free[side]:
            continue   # the end itself is seen from its tip inward: not carried
        if hid.size < min_hidden:
            continue
        src = pred
        if moved is not None and seen is not None and shape is not None:
            end = dry[far]
            if end.size and seen[end].mean() >= 0.5 and in_view(moved[end], shape).all():
                src = moved
        step = 1 if side == 0 else -1
        k = int(dry[-1]) + step
        while 0 <= k < m and not clean[k]:
            k += step
        if not 0 <= k < m:
            continue
        a = k
        b = a + step * anchor_span
        if not 0 <= b < m:
            continue
        t_new = out[b] - out[a]
        t_old = src[b] - src[a]
        ang = np.arctan2(t_new[1], t_new[0]) - np.arctan2(t_old[1], t_old[0])
        c, s_ = np.cos(ang), np.sin(ang)
        rot = np.array([[c, -s_], [s_, c]])
        part = slice(0, a) if side == 0 else slice(a + 1, m)
        out[part] = out[a] + (src[part] - src[a]) @ rot.T
    return out


#: an end with this many interior dry nodes on the background (off the strip) is searched for afresh
LOST_END_NODES = 3

#: the re-acquisition searches turns moving the tip by up to this many normal search windows
REACQUIRE_WINDOWS = 4.0


def reacquire_end(feature: np.ndarray, nodes: np.ndarray, side: int, pivot: int, level: float, half: float,
                  reach: float, floor: tuple[float, float] | None = None) -> np.ndarray | None:
    """An end lost by the tracking (left on the background) found again by turning it about a pivot.

    A dry arm that turns faster than the normal search window allows (its
    motion changing abruptly: a closing arm accelerating over the drop) is
    left behind on the background, where no edge pulls it back.  The end's
    part beyond ``pivot`` (towards the tip on ``side``: 0 the first node, 1
    the last) is turned rigidly about the pivot node, the tip moving by up
    to ``reach`` px either way, and the turn whose nodes lie best on a dark
    line of the strip's width is kept: each node scores its feature level
    less the larger of the two levels ``half + 2`` px to either side along
    its normal (a thin dark line scores the strip's level; the inside of the
    drop's silhouette, dark on both sides, and its outline, dark on one, score
    nothing).  A position below the support's line scores nothing.

    Returns the chain with that part turned, or None when no turn scores
    better than the present one by a quarter of the strip's level times the
    number of nodes turned off the strip.
    """
    m = nodes.shape[0]
    sel = np.arange(0, pivot) if side == 0 else np.arange(pivot + 1, m)
    if sel.size < 3:
        return None
    p0 = nodes[pivot]
    rel = nodes[sel] - p0
    arm = float(np.max(np.hypot(rel[:, 0], rel[:, 1])))
    if arm < 3.0:
        return None
    d_max = min(0.5 * np.pi, reach / arm)
    n_ang = int(np.ceil(2 * reach / 0.5)) + 1
    ang = np.linspace(-d_max, d_max, n_ang)
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    x = p0[0] + c * rel[None, :, 0] - s * rel[None, :, 1]
    y = p0[1] + s * rel[None, :, 0] + c * rel[None, :, 1]
    _, q = tangents_normals(nodes)
    qx, qy = q[sel, 0][None, :], q[sel, 1][None, :]
    qx, qy = c * qx - s * qy, s * qx + c * qy
    d = half + 2.0
    f0 = sample(feature, x.ravel(), y.ravel(), fill=0.0).reshape(x.shape)
    fa = sample(feature, (x + d * qx).ravel(), (y + d * qy).ravel(), fill=0.0).reshape(x.shape)
    fb = sample(feature, (x - d * qx).ravel(), (y - d * qy).ravel(), fill=0.0).reshape(x.shape)
    score = f0 - np.maximum(fa, fb)
    if floor is not None:
        score = np.where(y > floor[0] * x + floor[1] + FLOOR_SNAP_PX, 0.0, score)
    total = np.clip(score, 0.0, None).sum(axis=1)
    best = int(np.argmax(total))
    here = int(np.argmin(np.abs(ang)))
    off = int(np.count_nonzero(f0[here] < 0.5 * level))
    if best == here or total[best] - total[here] < 0.25 * level * max(off, 1):
        return None
    out = nodes.copy()
    out[sel, 0], out[sel, 1] = x[best], y[best]
    return out


def lost_end_nodes(feature: np.ndarray, st: StripState, dry: np.ndarray, tip: int) -> tuple[int, int]:
    """Nodes of ``dry`` in each half of the chain (first half, second half) with no edge of their own
    this frame and lying on the background (below half the strip's level: off the strip and off the
    drop), the ``tip`` nodes at either end left out."""
    nodes = st.nodes
    m = nodes.shape[0]
    v = sample(feature, nodes[:, 0], nodes[:, 1], fill=0.0)
    off = (v < 0.5 * st.level) & dry
    if st.measured is not None:
        off &= ~st.measured
    off[:tip] = False
    off[m - tip:] = False
    return int(np.count_nonzero(off[:m // 2])), int(np.count_nonzero(off[m // 2:]))
