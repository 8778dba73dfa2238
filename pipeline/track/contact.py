"""Contact lines: where the drop's free surface meets the strip's wet face.

After impact, rays cast from a point inside the drop find its outline at
sub-pixel precision (scanned from outside, so the bright refraction spot is
harmless); rays that run into the strip band are dropped, leaving the free
surface.  A circle is fitted to it (the quasi-static drop's interface is a
circular arc, physics.md section 4) with outlier rejection; a concave one (a
meniscus, the inner point outside it) is measured again by rays from its
centre, which see it whole out to the contact lines; the contact lines
are the intersections of that circle with the wet face (the centreline offset
by h/2 along the normal) on either side of the wet zone, as arc lengths along
the centreline, the ones nearest the previous frame's.  Where the circle fit
is poor, the contact lines fall back to the ends of the dark run just above
the face, extrapolated to the face.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from pipeline.track.drop import fit_circle_robust
from pipeline.track.image import bilinear_at, bilinear_inside, clamp, ray_directions, sample, steepest_fall
from pipeline.track.strip import MENISCUS_PX, _arc_length, _tangents_normals, arc_length, tangents_normals


@dataclass
class ContactResult:
    """Contact lines of one frame (px along the centreline, image axes).

    Attributes
    ----------
    s_left, s_right : float
        Arc lengths of the contact lines, px from the strip's left end.
    circle : tuple (x, y, r) or None
        Circle fitted to the free surface.
    centroid : tuple (x, y) or None
        Centroid of the drop's silhouette (strip excluded).
    method : str
        "circle", "run" or "mixed" (the run's end on one side, see :func:`measure_contacts`).
    agree : (bool, bool)
        Per side: the circle's crossing and the run's end both found and
        within ``CROSSCHECK_PX`` of each other (two independent measurements).
    seed : tuple (x, y) or None
        The point the next frame's rays start from: the circle's centre where
        it lies inside the liquid, on the wet side of the strip (a point deep
        inside, from which the rays see the whole free surface), else the
        outline's centroid.  (The centroid of few free-surface points and the
        wet face lies near the face: from there most rays run into the
        strip, the next frame sees fewer points still, and the seed sinks
        further.)
    """

    s_left: float
    s_right: float
    circle: tuple | None
    centroid: tuple | None
    method: str
    agree: tuple = (False, False)
    seed: tuple | None = None


def outline_rays(feature: np.ndarray, seed: tuple[float, float], radius: float, level: float,
                 band: np.ndarray, n_rays: int = 128, step: float = 0.35, clearance: float = 1.5,
                 reach: float | None = None, from_outside: bool = False,
                 liquid: float | None = None, steepest: bool = False) -> np.ndarray:
    """Sub-pixel points of the drop's free surface along rays from an inner point.

    Each ray is scanned from outside inwards (a bright refraction spot inside
    the drop is harmless): its edge is the outermost crossing of ``level``
    before the ray meets the strip band, at least ``clearance`` px before it.
    Rays that are still dark there (they run through the wet zone into the
    strip, or meet a strip arm lying in front of the drop's silhouette) are
    dropped: their outermost fall further in is the refraction spot's rim.

    Parameters
    ----------
    feature : ndarray, shape (H, W), float32
    seed : (x, y)
        A point inside the drop, px.
    radius : float
        Drop size, px (the rays run from 0.3 radius to ``reach``).
    level : float
        Iso-level (half the drop's level).
    band : ndarray, shape (H, W), uint8, or Band
        Non-zero on the strip (dilated by a pixel or so); a :class:`Band`
        window must hold every ray (``strip_band`` with the seed and the
        rays' outer end).
    reach : float, optional
        Outer end of the rays, px from the seed (default, and at least,
        1.9 radius + 3 px).  A drop spread along the strip reaches much
        farther than its falling radius: the rays must reach the free
        surface next to the contact lines (see :func:`measure_contacts`).
    from_outside : bool
        ``seed`` lies outside the liquid, at the centre of a concave free
        surface (a meniscus between two arms of a wrapping strip): the edge
        on each ray is its outermost rise through ``level`` (air to liquid)
        before the strip band.
    liquid : float, optional
        The level above which a ray is still in the liquid where it meets the
        strip band (dropped; from outside: at or below it, still in the air);
        default ``level``.  Lower where the drop is seen
        as a bright rim round a dim body (a clear drop front-lit against a
        dark background): a ray through that body into the wet zone is
        otherwise taken to have left the liquid, and a highlight's rim inside
        is taken for the outline.
    steepest : bool
        Each edge moved to the steepest point of the fall near the crossing
        (:func:`pipeline.track.image.steepest_fall`; a narrow bright rim).

    Returns
    -------
    ndarray, shape (n, 2): (x, y) px.
    """
    _, cos_a, sin_a = ray_directions(int(n_rays))
    r_out = ray_reach(radius, reach)
    radii = np.arange(0.3 * radius, r_out, step)
    # the kernel finds falls through the level going outwards; from outside, a rise is a fall of
    # the negated profile
    mask, bx, by = (band.mask, band.x0, band.y0) if isinstance(band, Band) else (band, 0, 0)
    sign = -1.0 if from_outside else 1.0
    inside = level if liquid is None else min(float(liquid), float(level))
    r = _rays_kernel(feature, float(seed[0]), float(seed[1]), cos_a, sin_a, mask, int(bx), int(by), float(level),
                     radii, float(step), int(np.ceil(clearance / step)), sign, float(inside), bool(steepest))
    ok = np.isfinite(r)
    return np.column_stack([seed[0] + cos_a[ok] * r[ok], seed[1] + sin_a[ok] * r[ok]])


def ray_reach(radius: float, reach: float | None = None) -> float:
    """Outer end of :func:`outline_rays`' rays from the seed, px: ``reach``, and at least 1.9 radius + 3."""
    return 1.9 * radius + 3 if reach is None else max(float(reach), 1.9 * radius + 3)


@njit(cache=True)
def _rays_kernel(feature, sx, sy, cos_a, sin_a, band, bx, by, level, radii, step, clear_i, sign, inside, steepest):
    """Outermost edge on each ray before it meets the strip band (see :func:`outline_rays`).

    Each ray is sampled (bilinear, ``sign`` times the feature) only up to
    where it meets the band.  A ray that leaves the image anywhere along its
    length is dropped.  ``band`` covers the frame's pixels from (bx, by) on
    (none beyond it).  A ray at or above ``inside`` (times ``sign``) where it
    meets the band is still where it started (in the liquid; from outside,
    in the air) and is dropped.  Returns the
    edge's distance from the seed per ray, NaN where none.
    """
    n = cos_a.size
    k = radii.size
    h, w = feature.shape
    bh, bw = band.shape
    out = np.full(n, np.nan)
    prof = np.empty(k)
    lvl = sign * level
    ins = sign * inside
    for i in range(n):
        # the image is convex: the ray lies inside it when both its ends do
        x_a, y_a = sx + cos_a[i] * radii[0], sy + sin_a[i] * radii[0]
        x_b, y_b = sx + cos_a[i] * radii[k - 1], sy + sin_a[i] * radii[k - 1]
        if min(x_a, x_b) < 0 or max(x_a, x_b) > w - 1 or min(y_a, y_b) < 0 or max(y_a, y_b) > h - 1:
            continue
        jb = k
        inner = min(x_a, x_b) > 0 and max(x_a, x_b) < w - 1 and min(y_a, y_b) > 0 and max(y_a, y_b) < h - 1
        for j in range(k):
            x = sx + cos_a[i] * radii[j]
            y = sy + sin_a[i] * radii[j]
            if inner:   # (no border cases on this ray)
                prof[j] = sign * bilinear_inside(feature, x, y)
            else:
                prof[j] = sign * bilinear_at(feature, x, y, np.float32(0.0))
            ix = min(max(int(np.floor(x + 0.5)), 0), w - 1) - bx
            iy = min(max(int(np.floor(y + 0.5)), 0), h - 1) - by
            if 0 <= ix < bw and 0 <= iy < bh and band[iy, ix] > 0:
                jb = j
                break
        # transitions j -> j + 1 from at/above the level to below it, j < jb - clear_i, outermost first
        jmax = min(jb - clear_i - 1, k - 2)
        if jmax < 0 or prof[jmax + 1] >= ins:
            # dark where the ray meets the strip (or ends): it never leaves the liquid into the air
            # before the strip (a strip in front of the drop, the wet zone); a fall further in is
            # the bright refraction spot's rim, not the outline
            continue
        for j in range(jmax, -1, -1):
            if prof[j] >= lvl and prof[j + 1] < lvl:
                p0, p1 = prof[j], prof[j + 1]
                den = p0 - p1
                if abs(den) < 1e-9:
                    den = 1e-9
                f = min(max((p0 - lvl) / den, 0.0), 1.0)
                out[i] = radii[j] + f * step
                if steepest:
                    out[i] = steepest_fall(prof[:jmax + 2], radii[:jmax + 2], j, out[i], step)
                break
    return out


def project(points: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length and signed normal offset of points relative to a chain.

    Parameters
    ----------
    points : ndarray, shape (n, 2)
    nodes : ndarray, shape (M, 2)

    Returns
    -------
    s : ndarray, shape (n,)
        Arc length of the foot point, px.
    d : ndarray, shape (n,)
        Offset along the (upper-face) normal, px.
    """
    s_nodes = arc_length(nodes)
    t, q = tangents_normals(nodes)
    tree = cKDTree(nodes)
    _, idx = tree.query(points)
    rel = points - nodes[idx]
    s = s_nodes[idx] + np.einsum("ij,ij->i", rel, t[idx])
    d = np.einsum("ij,ij->i", rel, q[idx])
    return s, d


@dataclass(frozen=True)
class Band:
    """The strip band drawn in a window of the frame: ``mask[y - y0, x - x0]`` (uint8, non-zero on
    the strip); outside the window there is no band."""

    mask: np.ndarray
    x0: int
    y0: int


def strip_band(shape: tuple[int, int], nodes: np.ndarray, include: np.ndarray, half: float,
               window: tuple[float, float, float] | None = None) -> np.ndarray | Band:
    """Mask (uint8) of the strip where it stops the rays: the ``include`` runs of the chain, drawn
    ``2 half + 2`` px wide.

    With ``window`` = (x, y, r): only the square of half-side r (+ 2 px)
    around (x, y), clipped to the frame, is drawn, as a :class:`Band` (the
    rays from (x, y) out to r never look further; a full frame costs
    ~0.25 ms a call to clear and draw).
    """
    h, w = shape
    if window is None:
        x0, y0, x1, y1 = 0, 0, w, h
    else:
        cx, cy, r = window
        x0, y0 = max(0, int(np.floor(cx - r)) - 2), max(0, int(np.floor(cy - r)) - 2)
        x1, y1 = min(w, int(np.ceil(cx + r)) + 3), min(h, int(np.ceil(cy + r)) + 3)
        x1, y1 = max(x1, x0 + 1), max(y1, y0 + 1)
    band = np.zeros((y1 - y0, x1 - x0), np.uint8)
    runs = np.flatnonzero(np.diff(np.concatenate([[0], include.astype(np.int8), [0]])))
    off = np.array([x0, y0], np.float64)
    pts = [np.rint((nodes[a:b] - off) * 16).astype(np.int32).reshape(-1, 1, 2) for a, b in zip(runs[::2], runs[1::2])]
    cv2.polylines(band, pts, False, 1, thickness=max(1, int(round(2 * half + 2))), lineType=cv2.LINE_8, shift=4)
    return band if window is None else Band(band, x0, y0)


#: what stands above the liquid's level within this many px of the part attached to the strip is kept
#: (the blur of the outline; see attached_only)
ATTACH_MARGIN_PX = 2


def attached_only(feature: np.ndarray, band: np.ndarray | Band, level: float) -> np.ndarray:
    """``feature`` with what stands above ``level`` in the band's window, apart from the strip and
    what touches it, lowered just below ``level``.

    The liquid of the drop touches the strip; a satellite droplet still
    falling above it (pinched off with the drop from the needle), a dust
    speck or another drop does not.  Scanned from outside inwards, a ray
    from inside the liquid that runs on past the free surface into such a
    blob takes the blob's outline for the free surface (a satellite of 0.6
    R, 2.5 R above the drop's centre: no circle in two frames, contact lines
    from the dark run's ends beyond the strip's end, then held 7-17 px off
    for four frames, 3.8 px RMS over the wrapping fold).  The regions above
    ``level`` (8-connected) are labelled in the window; those not touching
    the band, farther than ``ATTACH_MARGIN_PX`` from the ones that do, are
    lowered (a copy; ``feature`` itself is returned where nothing is
    detached).  A hole below ``level`` inside the liquid (the refraction
    spot) is not a region and stays as it is.
    """
    mask, x0, y0 = (band.mask, band.x0, band.y0) if isinstance(band, Band) else (band, 0, 0)
    hh, ww = mask.shape
    win = feature[y0:y0 + hh, x0:x0 + ww]
    binary = ((win >= level) | (mask > 0)).astype(np.uint8)
    n, labels = cv2.connectedComponents(binary, connectivity=8)
    if n <= 2:
        return feature   # the background and one region: nothing apart
    keep = np.zeros(n, bool)
    keep[np.unique(labels[mask > 0])] = True
    keep[0] = False
    kept = keep[labels]
    apart = (labels > 0) & ~kept
    if not apart.any():
        return feature
    k = 2 * ATTACH_MARGIN_PX + 1
    apart &= cv2.dilate(kept.astype(np.uint8), np.ones((k, k), np.uint8)) == 0
    if not apart.any():
        return feature
    out = feature.copy()
    sub = out[y0:y0 + hh, x0:x0 + ww]
    sub[apart] = np.minimum(sub[apart], np.float32(0.99 * level))
    return out


def mouth_seed(feature: np.ndarray, nodes: np.ndarray, face: np.ndarray, s_all: np.ndarray,
               contacts: tuple[float, float], level: float) -> tuple[float, float] | None:
    """A point inside the liquid just beyond the mouth of the wet zone, or None.

    The chord between the wet face's points at ``contacts`` closes the wet
    zone; the free surface bulges beyond it.  The point half a chord beyond
    the chord's middle, away from the wet face's centroid, is returned when
    it lies in the liquid (feature above ``level``).
    """
    pl = np.array([np.interp(contacts[0], s_all, face[:, 0]), np.interp(contacts[0], s_all, face[:, 1])])
    pr = np.array([np.interp(contacts[1], s_all, face[:, 0]), np.interp(contacts[1], s_all, face[:, 1])])
    wet = (s_all >= contacts[0]) & (s_all <= contacts[1])
    chord = float(np.hypot(*(pr - pl)))
    if np.count_nonzero(wet) < 3 or chord < 2.0:
        return None
    mid = 0.5 * (pl + pr)
    d = mid - face[wet].mean(axis=0)
    n = np.array([-(pr - pl)[1], (pr - pl)[0]]) / chord
    n = n if np.dot(n, d) >= 0 else -n   # the chord's normal pointing away from the wet zone
    p = mid + 0.5 * chord * n
    if float(sample(feature, np.array([p[0]]), np.array([p[1]]), fill=0.0)[0]) <= level:
        return None
    return float(p[0]), float(p[1])


def circle_face_crossings(circle: tuple[float, float, float], nodes: np.ndarray, half: float,
                          s_mid: float, prev: tuple[float, float] | None = None,
                          max_jump: float | None = None,
                          velocity: tuple[float, float] | None = None) -> tuple[float, float] | None:
    """Arc lengths where a circle crosses the wet face, on either side of ``s_mid``.

    Parameters
    ----------
    circle : (x, y, r) px
    nodes : ndarray, shape (M, 2)
        Centreline.
    half : float
        Half thickness (the face is the centreline offset by ``half`` along the normal), px.
    s_mid : float
        An arc length inside the wet zone, px.
    prev : (s_left, s_right), optional
        The previous frame's contact lines: the crossings nearest to them are
        taken (continuity).  Without it, the crossings nearest to ``s_mid``.
    max_jump : float, optional
        Largest move from ``prev`` (+ ``velocity``) accepted (px); a farther
        crossing holds the contact line at that prediction.
    velocity : (v_left, v_right), optional
        Last motion of the contact lines, px/frame (see :func:`hold_jumps`).

    Returns
    -------
    (s_left, s_right) px, or None when the circle does not cross the face on both sides.
    """
    s = arc_length(nodes)
    _, q = tangents_normals(nodes)
    face = nodes + half * q
    g = np.hypot(face[:, 0] - circle[0], face[:, 1] - circle[1]) - circle[2]
    sign = g < 0
    i = np.nonzero(sign[:-1] != sign[1:])[0]
    if i.size < 2:
        return None
    g0, g1 = g[i], g[i + 1]
    f = g0 / (g0 - g1)
    sc = s[i] + f * (s[i + 1] - s[i])
    left = sc[sc < s_mid]
    right = sc[sc > s_mid]
    if left.size == 0 or right.size == 0:
        return None
    if prev is None:
        return float(left.max()), float(right.min())
    v = (0.0, 0.0) if velocity is None else velocity
    sl = float(left[np.argmin(np.abs(left - prev[0] - v[0]))])
    sr = float(right[np.argmin(np.abs(right - prev[1] - v[1]))])
    if max_jump is not None:
        # contact lines move continuously: a crossing far from the last one is another
        # part of the strip meeting the circle (the crossing at the contact line has gone
        # tangent); the contact line is then held
        sl, sr = hold_jumps((sl, sr), prev, max_jump, velocity)
    return sl, sr


def _per_side(limit) -> tuple[float, float]:
    """A jump limit for both sides, or one per side, as (left, right)."""
    return (limit, limit) if np.isscalar(limit) else (limit[0], limit[1])


def hold_jumps(new: tuple[float, float], prev: tuple[float, float], max_jump: float,
               velocity: tuple[float, float] | None = None) -> tuple[float, float]:
    """Contact lines with implausible one-frame moves held at their predicted place.

    The prediction is ``prev`` moved by ``velocity`` (px per frame, the last
    accepted motion: spreading is fast just after impact, 5-15 px per frame);
    a crossing farther than ``max_jump`` from it belongs to another part of
    the strip and the contact line is held at the prediction.

    Parameters
    ----------
    new, prev : (s_left, s_right), px
    max_jump : float or (float, float), px
        One limit for both sides, or one per side (see :func:`jump_limits`).
    velocity : (v_left, v_right), px/frame, optional (default 0)

    Returns
    -------
    (s_left, s_right), px
    """
    v = (0.0, 0.0) if velocity is None else velocity
    lim = _per_side(max_jump)
    out = []
    for k in range(2):
        pred = float(prev[k]) + float(v[k])
        out.append(float(new[k]) if abs(new[k] - pred) <= lim[k] else pred)
    return out[0], out[1]


def run_contacts(feature: np.ndarray, nodes: np.ndarray, half: float, level: float,
                 offsets: tuple, s_mid: float, edge_level: float | None = None,
                 beyond: bool = False) -> tuple[float, float] | None:
    """Contact lines from the dark run just above the face, extrapolated to it.

    For each offset d, the run of nodes where the feature map at
    ``node + (half + d) q`` exceeds ``level`` and that contains ``s_mid`` gives
    two sub-pixel ends; a straight line through the ends against d is
    extrapolated to d = 0 (the face).  With ``edge_level`` above ``level`` (a
    drop seen as a bright rim round a dimmer body: ``level`` finds the body),
    each end is the outermost crossing of ``edge_level`` within 3 nodes of it,
    the outline's level, where there is one.  With ``beyond``, each end is
    the crossing of half-way between the liquid's level (``2 level``) and the
    level beyond that end at the same offset (the median over
    ``RUN_BASE_NODES`` nodes from the second node beyond it, clipped to
    [0, level]), where that lies within 3 nodes: under front light the strip
    is brighter than the drop, and its blurred face adds to the level above
    it past the contact line, more at the smaller offsets, which the
    extrapolation to the face amplified.
    """
    s = arc_length(nodes)
    _, q = tangents_normals(nodes)
    ls, rs, ds = [], [], []
    k0 = int(np.clip(np.searchsorted(s, s_mid), 0, s.size - 1))
    for d in offsets:
        p = nodes + (half + d) * q
        v = sample(feature, p[:, 0], p[:, 1], fill=0.0)
        dark = v > level
        if not dark[k0]:
            ins = np.nonzero(dark)[0]
            if ins.size == 0:
                continue
            k = int(ins[np.argmin(np.abs(ins - k0))])
            if abs(k - k0) > 5:
                continue
        else:
            k = k0
        a = k
        while a > 0 and dark[a - 1]:
            a -= 1
        b = k
        while b < s.size - 1 and dark[b + 1]:
            b += 1
        if a == 0 or b == s.size - 1:
            continue

        def cross(i0, i1, lv=level):
            v0, v1 = v[i0] - lv, v[i1] - lv
            f = v0 / (v0 - v1) if v0 != v1 else 0.5
            return s[i0] + f * (s[i1] - s[i0])

        left, right = cross(a - 1, a), cross(b, b + 1)
        # each end half-way between the liquid's level and what lies beyond it at this offset (the
        # dry strip's blurred face, or the air: 0) where that is measured (beyond), the outline's
        # level where higher
        base_l = base_r = 0.0
        if beyond:
            g = RUN_BASE_GAP
            if a - g > 0:
                base_l = float(np.median(v[max(0, a - g - RUN_BASE_NODES):a - g]))
            if b + 1 + g < s.size:
                base_r = float(np.median(v[b + 1 + g:b + 1 + g + RUN_BASE_NODES]))
        lv_l = max(level + 0.5 * min(max(base_l, 0.0), level), edge_level or level)
        lv_r = max(level + 0.5 * min(max(base_r, 0.0), level), edge_level or level)
        if lv_l > level:
            for i in range(a, min(a + 3, b + 1)):
                if v[i] > lv_l:
                    left = cross(i - 1, i, lv_l)
                    break
        if lv_r > level:
            for i in range(b, max(b - 3, a - 1), -1):
                if v[i] > lv_r:
                    right = cross(i, i + 1, lv_r)
                    break
        ls.append(left)
        rs.append(right)
        ds.append(d)
    if not ds:
        return None
    if len(ds) == 1:
        return ls[0], rs[0]
    ds = np.asarray(ds)
    pl = np.polyfit(ds, ls, 1)
    pr = np.polyfit(ds, rs, 1)
    return float(pl[1]), float(pr[1])


#: the level beyond a dark run's end (at its offset from the face) is the median over this many nodes,
#: from the second node beyond it (see run_contacts)
RUN_BASE_NODES = 4
RUN_BASE_GAP = 1
#: ... taken into the run's ends where the strip's level exceeds the drop's by this factor (front
#: light: the strip's blurred face, brighter than the drop, reaches past the contact line)
HALO_RATIO = 1.2


#: where the free-surface circle's crossing and the dark run's end disagree by more than this (px),
#: the one nearer the prediction is taken on that side (a poor circle: few free-surface points, a
#: meniscus seen from outside the liquid; a poor run: dust or blocking artefacts on the face)
CROSSCHECK_PX = 3.0


def measure_contacts(feature: np.ndarray, nodes: np.ndarray, half: float, rim_level: float,
                     s_mid: float, seed: tuple[float, float], radius: float, offsets: tuple,
                     outlier_sigma: float = 3.0, prev: tuple[float, float] | None = None,
                     velocity: tuple[float, float] | None = None, held: bool = False,
                     measured: np.ndarray | None = None, body_level: float | None = None,
                     strip_level: float | None = None) -> ContactResult | None:
    """Contact lines of one frame after impact (not yet held against jumps: see :class:`ContactHold`).

    The crossings of the free-surface circle with the wet face (the
    crossings nearest the prediction ``prev + velocity``), checked against
    the ends of the dark run just above the face (:func:`run_contacts`): on a
    side where the two disagree by more than ``CROSSCHECK_PX`` the one nearer
    the prediction is taken (method "mixed" when that is the run's end);
    without a good circle, the run's ends.

    Parameters
    ----------
    feature : ndarray, shape (H, W), float32
    nodes : ndarray, shape (M, 2)
        The frame's strip centreline, px.
    half : float
        Half thickness of the strip, px.
    rim_level : float
        Feature level of the drop's body.
    s_mid : float
        Arc length inside the wet zone (previous frame's middle), px.
    seed : (x, y)
        A point inside the drop (previous centroid or circle centre).
    radius : float
        Drop size (the falling drop's radius), px; sets the search box.
    offsets : tuple of float
        Probe offsets for the run method, px.
    prev : (s_left, s_right), optional
        The previous frame's contact lines (continuity).
    velocity : (v_left, v_right), optional
        Predicted motion of the contact lines this frame, px/frame (the last
        motion, damped: see :func:`contact_velocity`); None: 0.
    held : bool
        A side is held by :class:`ContactHold`: the run is measured even
        where the circle's crossings lie near their prediction (its
        agreement with the circle can release the hold).
    measured : ndarray of bool, shape (M,), optional
        Nodes of the centreline placed from this frame's image (the rest
        inferred): where the rays see too little free surface, they are cast
        again past the inferred dry nodes.
    body_level : float, optional
        Feature level of the liquid's body where it is dimmer than its rim
        (:func:`pipeline.track.drop.body_level`; a clear drop front-lit
        against a dark background, seen as a bright rim): what lies above
        half of it is liquid (rays into the wet zone, the dark run above the
        face, the seeds), while the outline stays at half the rim's level,
        its points at the steepest point of each ray's fall, not at the
        half-level crossing (see :func:`outline_rays`).  None: the rim's level.
    strip_level : float, optional
        The strip's feature level: where it exceeds ``HALO_RATIO`` times the
        drop's (front light), the dark run's ends are taken against the level
        beyond them (:func:`run_contacts`, ``beyond``).

    Returns
    -------
    ContactResult or None when no drop is attached to the strip.  Where the
    circle's crossings both lie within ``CROSSCHECK_PX`` of the prediction
    and no side is held, the run is not measured (it costs about 0.4 ms a
    frame) and ``agree`` is (False, False).
    """
    h, w = feature.shape
    level = 0.5 * rim_level
    # what lies above liquid is the liquid (the drop's body); the outline is the crossing of level
    liquid = level if body_level is None else 0.5 * min(float(body_level), float(rim_level))
    steepest = body_level is not None   # a narrow bright rim: its half-way crossing lies outside it
    halo = strip_level is not None and strip_level > HALO_RATIO * rim_level
    v = (0.0, 0.0) if velocity is None else velocity
    s_all = arc_length(nodes)
    _, q = tangents_normals(nodes)
    face = nodes + half * q
    # the strip band stops the rays; not where a dry arm lies in front of the drop's silhouette
    # (dark on both sides): a ray passes it to the outline beyond, which it would otherwise not reach
    inc = np.ones(nodes.shape[0], bool)
    if prev is not None:
        dry = (s_all < prev[0] - 2.0 - MENISCUS_PX) | (s_all > prev[1] + 2.0 + MENISCUS_PX)
        if dry.any():
            off = np.array([[half + 2.5], [-(half + 2.5)]])
            d = dry.nonzero()[0]
            both = sample(feature, nodes[d, 0] + off * q[d, 0], nodes[d, 1] + off * q[d, 1], fill=0.0)
            inc[d[(both > liquid).all(axis=0)]] = False
    reach = None
    if prev is not None:
        # the spread drop's free surface runs out to the contact lines, far beyond 1.9 R once the
        # drop has spread (a lens 6 R wide): rays too short see only its middle, and the circle
        # extrapolated from there to the face misses the contact lines by px (its radius a few
        # per cent off).  The rays reach the predicted contact lines + the largest accepted move.
        far = 0.0
        for k in range(2):
            sk = clamp(float(prev[k] + v[k]), float(s_all[0]), float(s_all[-1]))
            fx, fy = np.interp(sk, s_all, face[:, 0]), np.interp(sk, s_all, face[:, 1])
            far = max(far, float(np.hypot(fx - seed[0], fy - seed[1])))
        reach = min(far + max(MIN_JUMP_PX, 0.25 * radius) + 2.0, float(np.hypot(h, w)))
    # the band is drawn only where the seed's rays run; other seeds (rarely) take the whole frame's
    band = strip_band((h, w), nodes, inc, half, window=(seed[0], seed[1], ray_reach(radius, reach)))
    # the rays see the liquid and what touches the strip only (a satellite droplet above is apart)
    rays_f = attached_only(feature, band, min(level, liquid))
    full = None
    pts = outline_rays(rays_f, seed, radius, level, band, reach=reach, liquid=liquid, steepest=steepest)
    if pts.shape[0] < 12 and prev is not None:
        # the seed sees no free surface: the drop pinched into a ball above a strip closing round
        # its lower part (from the body below, every ray meets the wet zone), and the strip's dry
        # ends, hidden inside the ball, placed there by inference (continuity), across the rays.
        # Rays again, from the mouth of the wet zone (beyond the chord between the last contact
        # lines) as well, past the inferred dry nodes (guesses, not the strip seen)
        past = None if measured is None else strip_band((h, w), nodes, inc & ~(dry & ~measured), half)
        mouth = mouth_seed(feature, nodes, face, s_all, prev, liquid)
        if mouth is not None:
            full = strip_band((h, w), nodes, inc, half)
        trials = [(seed, past), (mouth, full), (mouth, past)]
        for sd, bd in [(sd, bd) for sd, bd in trials if sd is not None and bd is not None]:
            pts_m = outline_rays(rays_f, sd, radius, level, bd, reach=reach, liquid=liquid, steepest=steepest)
            if pts_m.shape[0] > pts.shape[0]:
                pts, seed = pts_m, sd
    circle = None
    centroid = None
    result = None
    run = None
    run_done = False
    if pts.shape[0] >= 12:
        cx, cy, cr, keep = fit_circle_robust(pts[:, 0], pts[:, 1], outlier_sigma)
        # the next frame's seed comes from the points seen from this frame's seed (inside the liquid)
        free = pts[keep]
        # (concave: the seed outside the circle and the circle's centre in the air; a small convex cap
        # on top of the drop can also leave the seed outside its circle, but its centre is in the liquid)
        if np.isfinite(cr) and cr < 20 * radius and np.hypot(seed[0] - cx, seed[1] - cy) > cr and \
                float(sample(feature, np.array([cx]), np.array([cy]), fill=1.0)[0]) < liquid:
            # a concave free surface (the meniscus between the upright arms of a wrapping strip):
            # from the seed below it the rays see only the arc facing the seed (between its tangents,
            # ~80 degrees), so the contact lines are an extrapolation of that arc by ~60 degrees on
            # either side, and a 0.7 px edge bias on part of it (a highlight just under the surface)
            # moves the crossings by 3 px.  Rays from the circle's centre meet the whole meniscus
            # along its normals, out to the contact lines: the crossings become interpolations.
            if full is None:
                full = strip_band((h, w), nodes, inc, half)
            pts_c = outline_rays(rays_f, (cx, cy), cr, level, full, from_outside=True, liquid=liquid,
                                 steepest=steepest)
            if pts_c.shape[0] >= 12:
                c2 = fit_circle_robust(pts_c[:, 0], pts_c[:, 1], outlier_sigma)
                if np.isfinite(c2[2]) and c2[2] < 20 * radius and np.hypot(seed[0] - c2[0], seed[1] - c2[1]) > c2[2]:
                    pts = pts_c
                    cx, cy, cr, keep = c2
        res = np.hypot(pts[keep, 0] - cx, pts[keep, 1] - cy) - cr
        rms = float(np.sqrt(np.mean(res ** 2)))
        if np.isfinite(cr) and cr < 20 * radius and rms < 0.5 + 0.02 * radius:
            circle = (cx, cy, cr)
            cr_pair = circle_face_crossings(circle, nodes, half, s_mid, prev, velocity=velocity)
            if cr_pair is not None:
                method = "circle"
                pair = list(cr_pair)
                agree = [False, False]
                # the run is measured where the circle alone is not trusted: no prediction yet, a
                # side held, or a crossing off its prediction by more than CROSSCHECK_PX
                if prev is None or held or any(abs(pair[k] - prev[k] - v[k]) > CROSSCHECK_PX for k in range(2)):
                    run = run_contacts(feature, nodes, half, liquid, offsets, s_mid, level, beyond=halo)
                    run_done = True
                if run is not None:
                    for k in range(2):
                        agree[k] = abs(pair[k] - run[k]) <= CROSSCHECK_PX
                        pred = None if prev is None else prev[k] + v[k]
                        if not agree[k] and pred is not None and abs(run[k] - pred) < abs(pair[k] - pred):
                            pair[k] = run[k]
                            method = "mixed"
                result = ContactResult(pair[0], pair[1], circle, None, method, (agree[0], agree[1]))
        # centroid of the drop's outline: the free surface and the wet face
        if result is not None:
            wet = (s_all >= result.s_left) & (s_all <= result.s_right)
            free = np.vstack([free, face[wet]]) if wet.any() else free
        centroid = (float(free[:, 0].mean()), float(free[:, 1].mean()))
    if result is None:
        if not run_done:
            run = run_contacts(feature, nodes, half, liquid, offsets, s_mid, level, beyond=halo)
        if run is None:
            return None
        result = ContactResult(run[0], run[1], circle, None, "run")
    result.centroid = centroid
    result.seed = centroid
    if circle is not None and result.method != "run":
        cx, cy = circle[0], circle[1]
        if float(sample(feature, np.array([cx]), np.array([cy]), fill=0.0)[0]) > liquid:
            # on the liquid's side of the wet face (its nearest wet node: a dry arm hidden inside the
            # silhouette may pass nearer, either way round)
            wet_i = np.flatnonzero((s_all >= result.s_left) & (s_all <= result.s_right))
            if wet_i.size == 0:
                wet_i = np.arange(nodes.shape[0])
            k = int(wet_i[np.argmin(np.hypot(nodes[wet_i, 0] - cx, nodes[wet_i, 1] - cy))])
            if float(np.dot([cx - nodes[k, 0], cy - nodes[k, 1]], q[k])) > half + 2.0:
                result.seed = (float(cx), float(cy))
    return result


class ContactHold:
    """Contact lines move continuously: implausible one-frame jumps are held, for a while.

    A measured contact line farther than ``max_jump`` from its prediction
    (the last accepted position moved by the damped last motion) is held at
    the prediction (:func:`hold_jumps`): it is another part of the strip met
    by the free-surface circle, or a poor frame.  A side held for
    ``release_after`` frames in a row where the two independent measurements
    (the circle's crossing and the dark run's end, :attr:`ContactResult.agree`)
    agree with each other is released: the hold was wrong (a fast move, or a
    bad frame before), and the measurement is taken; the motion prediction
    restarts from it.  A lone method releases a side only when, held away
    from it, it has moved steadily for ``release_lone`` frames in a row (each
    frame's claim within the jump limit of the one before):
    the hold itself is then the outlier (a bad measurement accepted just
    before it, the line held beside where it went: a closing arm on a support
    as dark as the strip, held 6.5 px off for the 22 frames to the end while
    the circle's crossing moved smoothly 6 px from it).  A side held in the
    last frame is predicted without motion (its last move was not measured).
    """

    def __init__(self, release_after: int = 2, release_lone: int = 3):
        self.release_after = release_after
        self.release_lone = release_lone
        self.count = [0, 0]
        self.lone = [0, 0]
        self.last_raw: list[float | None] = [None, None]
        self.held = [False, False]

    def apply(self, raw: tuple[float, float], agree: tuple[bool, bool], prev: tuple[float, float] | None,
              velocity: tuple[float, float] | None, max_jump: float | None) -> tuple[tuple[float, float], bool]:
        """(held or accepted contact lines, released: True when a side was released this frame)."""
        if prev is None or max_jump is None:
            self.count = [0, 0]
            self.lone = [0, 0]
            self.held = [False, False]
            self.last_raw = [float(raw[0]), float(raw[1])]
            return raw, False
        # a side held last frame stays where it was held (its last motion was not measured)
        v = (0.0, 0.0) if velocity is None else velocity
        v = tuple(0.0 if self.held[k] else v[k] for k in range(2))
        held = hold_jumps(raw, prev, max_jump, v)
        lim = _per_side(max_jump)
        out = list(held)
        released = False
        for k in range(2):
            last_raw, self.last_raw[k] = self.last_raw[k], float(raw[k])
            self.held[k] = held[k] != raw[k]
            if not self.held[k]:
                self.count[k] = 0
                self.lone[k] = 0
                continue
            self.count[k] = self.count[k] + 1 if agree[k] else 0
            smooth = last_raw is not None and abs(raw[k] - last_raw) <= lim[k]
            self.lone[k] = self.lone[k] + 1 if smooth else 0
            if self.count[k] >= self.release_after or self.lone[k] >= self.release_lone:
                out[k] = raw[k]
                self.count[k] = 0
                self.lone[k] = 0
                self.held[k] = False
                released = True
        return (out[0], out[1]), released


#: uncertainty of the gap between the wet face and the free-surface circle, px (the face's and the
#: circle's sub-pixel errors together)
GAP_SIGMA_PX = 0.2

#: smallest uncertainty of a contact line's prediction, px (a line at rest; a moving line's
#: prediction is uncertain by its last move)
PREDICTION_SIGMA_PX = 1.0


def crossing_slope(circle: tuple[float, float, float], nodes: np.ndarray, half: float, s0: float,
                   window: float = 3.0) -> float:
    """Slope d(gap)/ds of the wet face's distance to the free-surface circle at arc length ``s0``.

    ``gap(s) = |face(s) - centre| - r``; the contact line is where it
    changes sign.  The slope (least squares over ``s0 +- window`` px) is the
    sine of the angle at which the face meets the circle: a steep crossing
    is located to ``GAP_SIGMA_PX / slope``; a grazing one (the strip lying
    along the free surface over px, an arm closing tangent to the drop) is
    not located by the image at all.
    """
    return float(_crossing_slope(np.ascontiguousarray(nodes, dtype=np.float64), float(circle[0]), float(circle[1]),
                                 float(circle[2]), float(half), float(s0), float(window)))


@njit(cache=True)
def _crossing_slope(nodes, cx, cy, cr, half, s0, window):
    s = _arc_length(nodes)
    _, q = _tangents_normals(nodes)
    sel = np.flatnonzero(np.abs(s - s0) <= window)
    if sel.size < 3:
        return np.nan
    xs = s[sel]
    # the wet face: the centreline offset by half along the (upper-face) normal
    gs = np.hypot(nodes[sel, 0] + half * q[sel, 0] - cx, nodes[sel, 1] + half * q[sel, 1] - cy) - cr
    x = xs - xs.mean()
    return (x * (gs - gs.mean())).sum() / (x * x).sum()


def fuse_with_prediction(measured: float, predicted: float, slope: float, sigma_pred: float) -> float:
    """A contact line measured at a crossing of slope ``slope`` combined with its prediction.

    The weights are the inverse variances: the crossing's ``(GAP_SIGMA_PX /
    |slope|)**2``, the prediction's ``sigma_pred**2``.  A steep crossing
    keeps its measurement; a grazing one keeps the prediction (the image does
    not say where along the tangent stretch the liquid leaves the strip).
    """
    if not np.isfinite(slope):
        return measured
    w = 1.0 / (1.0 + (GAP_SIGMA_PX / max(abs(slope), 1e-9) / sigma_pred) ** 2)
    return predicted + w * (measured - predicted)


#: damping of the contact lines' last motion in their prediction
VELOCITY_DAMPING = 0.7

#: smallest jump limit of a contact line, px: what a contact line at rest may move in one frame
#: (sub-pixel noise, a slow creep, the switch between the two methods' estimates)
MIN_JUMP_PX = 4.0


def jump_limits(prev: tuple[float, float] | None, prev2: tuple[float, float] | None,
                radius: float) -> tuple[float, float]:
    """Largest accepted one-frame departure of each contact line from its prediction, px.

    ``max(MIN_JUMP_PX, min(radius / 4, |last move|))`` per side: the
    prediction carries the damped last motion, so what it misses scales with
    the contact line's speed (a line can at most stop, or move about twice
    as fast, in one frame), not with the drop's size.  A line at rest may
    move ``MIN_JUMP_PX``; a line spreading fast just after impact (5-15 px
    per frame), up to a quarter of the drop's radius.  A fixed ``radius / 4``
    lets a big drop's contact line at rest jump 15 px in one frame onto
    another part of the strip inside the drop's silhouette (a dry arm
    seen through a liquid cap bulging out of a wrapping fold, where the dark
    run above the face runs on up the arm).  Without two last positions
    (speed unknown): ``max(MIN_JUMP_PX, radius / 4)``.
    """
    cap = max(MIN_JUMP_PX, 0.25 * radius)
    if prev is None or prev2 is None:
        return cap, cap
    return tuple(clamp(float(abs(prev[k] - prev2[k])), MIN_JUMP_PX, cap) for k in range(2))


def contact_velocity(prev: tuple[float, float] | None, prev2: tuple[float, float] | None,
                     damping: float = VELOCITY_DAMPING) -> tuple[float, float] | None:
    """Predicted motion of the contact lines (px/frame) from their last two positions.

    ``damping * (prev - prev2)``; None when either is missing.
    """
    if prev is None or prev2 is None:
        return None
    return damping * (prev[0] - prev2[0]), damping * (prev[1] - prev2[1])
