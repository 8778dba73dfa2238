"""Rendering frames of a :class:`Scenario` through :class:`Optics`.

Per frame: the scene (background, support, its reflection, drop, strip) is
painted back to front with analytic coverage (see :mod:`pipeline.synth.raster`)
at several instants across the exposure and averaged (motion blur); then
multiplied by the illumination, blurred by the point-spread function, darkened
by dust, given shot and read noise, optionally sharpened (a camera's edge
enhancement), clipped at saturation, quantised and optionally JPEG-compressed.  Frames are produced one at a time.
"""

from __future__ import annotations

import math
from typing import Iterator

import cv2
import numpy as np
from scipy.spatial import cKDTree

from pipeline.synth.geometry import Cap, offset_curve
from pipeline.synth.optics import Optics
from pipeline.synth.raster import bbox, disc_patch, polygon_patch
from pipeline.synth.scenario import Scenario

_SEED_DUST = 0x5EED


class _Shape:
    """One painted object at one instant: a disc or a polygon (px), and its level law."""

    __slots__ = ("disc", "poly", "center", "r_eq", "parts", "outline")

    def __init__(self, disc=None, poly=None, center=None, r_eq=None, parts=None, outline=None):
        self.disc = disc          # (cx, cy, r) px or None
        self.poly = poly          # (n, 2) px or None
        self.center = center      # (2,) px: centre of the spot law
        self.r_eq = r_eq          # equivalent radius, px
        # polygons painted as their union (a strip whose parts overlap in the view: the even-odd
        # fill of one polygon would leave the overlap empty); None: ``poly`` alone
        self.parts = parts
        # a liquid's free surface (the polygon's side that is not the wetted strip), (n, 2) px, at
        # most 0.3 px apart; a disc's is its circle
        self.outline = outline

    def points(self) -> np.ndarray:
        if self.disc is not None:
            cx, cy, r = self.disc
            return np.array([[cx - r, cy - r], [cx + r, cy + r]])
        return self.poly

    def mirrored(self, y_mirror: float) -> "_Shape":
        def m(p):
            q = np.array(p, dtype=float)
            q[..., 1] = 2.0 * y_mirror - q[..., 1]
            return q
        disc = None if self.disc is None else (self.disc[0], 2 * y_mirror - self.disc[1], self.disc[2])
        return _Shape(disc=disc, poly=None if self.poly is None else m(self.poly)[::-1].copy(),
                      center=None if self.center is None else m(self.center), r_eq=self.r_eq,
                      parts=None if self.parts is None else [m(p)[::-1].copy() for p in self.parts],
                      outline=None if self.outline is None else m(self.outline))

    def patch(self, shape, offset):
        """((i0, i1, j0, j1), coverage) in window coordinates, or None."""
        oj, oi = offset
        if self.disc is not None:
            cx, cy, r = self.disc
            return disc_patch(cx - oj, cy - oi, r, shape)
        if self.parts is None:
            return polygon_patch(self.poly - np.array([oj, oi]), shape)
        o = np.array([oj, oi])
        win = bbox(np.vstack(self.parts) - o, shape)
        if win is None:
            return None
        i0, i1, j0, j1 = win
        cov = np.zeros((i1 - i0, j1 - j0))
        for p in self.parts:
            r = polygon_patch(p - o, shape)
            if r is not None:
                (a0, a1, b0, b1), c = r
                sub = cov[a0 - i0:a1 - i0, b0 - j0:b1 - j0]
                np.maximum(sub, c, out=sub)
        return win, cov


class Renderer:
    """Frame renderer for one scenario and optics (static layers computed once).

    Parameters
    ----------
    scenario : Scenario
    optics : Optics
    seed : int
        Seeds the noise (per frame) and the dust positions.
    """

    def __init__(self, scenario: Scenario, optics: Optics = Optics(), seed: int = 0):
        self.sc, self.op, self.seed = scenario, optics, int(seed)
        h, w = scenario.height_px, scenario.width_px
        self.shape = (h, w)
        self.col0, self.row0 = scenario.origin_px
        self.k = 1.0 / scenario.mm_per_px
        self.h_px = scenario.strip_thickness_mm * self.k
        self.y_support = self.row0 + 0.5 * self.h_px
        n = int(np.ceil(scenario.strip_length_mm * self.k / 0.5)) + 1
        self.s_render = np.linspace(0.0, scenario.strip_length_mm, n)
        yy = np.arange(h, dtype=float)[:, None]
        xx = np.arange(w, dtype=float)[None, :]
        op = optics
        xn, yn = xx / max(w - 1, 1) - 0.5, yy / max(h - 1, 1) - 0.5
        r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2)
        self.illum = (1.0 + op.gradient_x * xn + op.gradient_y * yn) * (1.0 - op.vignetting * r2)
        if op.texture > 0:
            # a static pattern on the illumination, drawn from its own stream (the noise draws unchanged)
            pat = np.random.default_rng([self.seed, 7321]).standard_normal((h, w))
            pat = cv2.GaussianBlur(pat, (0, 0), sigmaX=op.texture_px, sigmaY=op.texture_px,
                                   borderType=cv2.BORDER_REFLECT)
            self.illum = self.illum * (1.0 + op.texture * pat / max(float(pat.std()), 1e-12))
        if op.support == "none":
            self.c_sup = np.zeros((h, 1))
        else:
            self.c_sup = np.clip(yy - self.y_support + 0.5, 0.0, 1.0)
        self.static = op.background_level * (1.0 - self.c_sup) + op.support_level * self.c_sup
        self.static = np.broadcast_to(self.static, self.shape).copy()
        self.dust = self._dust_map() if op.dust > 0 else None

    # ---------------------------------------------------------------- geometry
    def to_px(self, xz: np.ndarray) -> np.ndarray:
        """World (x, z) mm -> image (x = column, y = row) px, shape preserved."""
        xz = np.asarray(xz, dtype=float)
        out = np.empty_like(xz)
        out[..., 0] = self.col0 + xz[..., 0] * self.k
        out[..., 1] = self.row0 - xz[..., 1] * self.k
        return out

    def shapes(self, t: float) -> tuple[_Shape, _Shape]:
        """The drop (disc or liquid region) and the strip at time t, in px."""
        sc = self.sc
        cl = sc.centerline_mm(t, self.s_render)
        half = 0.5 * sc.strip_thickness_mm
        top, bottom = offset_curve(cl, half), offset_curve(cl, -half)
        # painted as the union of its two halves, overlapping by 3 px along it: a fold whose arm
        # tips overlap in the view (closing arms) is opaque there, as the strip is
        n = len(self.s_render)
        k = max(1, int(np.ceil(3.0 / (self.k * (self.s_render[1] - self.s_render[0])))))
        halves = [slice(0, n // 2 + k + 1), slice(n // 2 - k, n)]
        strip = _Shape(poly=self.to_px(np.vstack([top, bottom[::-1]])),
                       parts=[self.to_px(np.vstack([top[h], bottom[h][::-1]])) for h in halves])
        cap = sc.liquid(t, ds_mm=0.5 / self.k)
        if cap is None:
            c = self.to_px(sc.drop_center_mm(t))
            r = sc.drop_radius_mm * self.k
            drop = _Shape(disc=(c[0], c[1], r), center=c, r_eq=r)
        else:
            drop = self._liquid_shape(t, cap)
        return drop, strip

    def satellite(self, t: float) -> _Shape | None:
        """The satellite droplet at time t (a disc, px), or None (see Scenario.satellite_radius)."""
        sat = self.sc.satellite_mm(t)
        if sat is None:
            return None
        c = self.to_px(np.array(sat[:2]))
        r = sat[2] * self.k
        return _Shape(disc=(c[0], c[1], r), center=c, r_eq=r)

    def _liquid_shape(self, t: float, cap: Cap) -> _Shape:
        sc = self.sc
        s1, s2 = sc.contacts_mm(t)
        n = len(cap.wet)
        mid = sc.centerline_mm(t, np.linspace(s1, s2, n))   # the liquid reaches into the strip,
        arc = cap.arc(max_step=0.3 / self.k)                 # which is painted over it (no seam)
        poly_mm = np.vstack([mid, arc])
        poly = self.to_px(poly_mm)
        center = self.to_px(cap.centroid(max_step=0.5 / self.k))
        r_eq = math.sqrt(cap.area / math.pi) * self.k
        return _Shape(poly=poly, center=center, r_eq=r_eq, outline=self.to_px(arc))

    # ---------------------------------------------------------------- painting
    def _drop_level(self, shape: _Shape, win, offset, scale: float = 1.0, mirrored: bool = False) -> np.ndarray:
        """Grey level of the drop on window pixels ``win`` = (i0, i1, j0, j1)."""
        op = self.op
        i = np.arange(win[0], win[1], dtype=float)[:, None] + offset[1]
        j = np.arange(win[2], win[3], dtype=float)[None, :] + offset[0]
        cx, cy = shape.center
        if op.lighting == "backlit":
            sig = op.spot_size * shape.r_eq
        else:
            d = 0.45 * shape.r_eq / math.sqrt(2.0)
            cx, cy = cx - d, (cy + d if mirrored else cy - d)
            sig = 0.4 * op.spot_size * shape.r_eq
        g = np.exp(-((j - cx) ** 2 + (i - cy) ** 2) / (2.0 * sig * sig))
        body = op.drop_level
        if op.rim_level is not None:
            # the rim: within rim_width R_eq of the free surface (1 px anti-aliasing ramp)
            w = op.rim_width * shape.r_eq
            if shape.disc is not None:
                d = shape.disc[2] - np.hypot(j - shape.disc[0], i - shape.disc[1])
            else:
                ii, jj = np.broadcast_arrays(i, j)
                d, _ = cKDTree(shape.outline).query(np.column_stack([jj.ravel(), ii.ravel()]),
                                                    distance_upper_bound=w + 1.0)
                d = np.minimum(d, w + 1.0).reshape(ii.shape)
            body = body + (op.rim_level - body) * np.clip(w - d + 0.5, 0.0, 1.0)
        return scale * (body + (op.spot_level - body) * g)

    @staticmethod
    def _paint(L: np.ndarray, patch, level, within: np.ndarray | None = None) -> None:
        """Paint a coverage patch of a given level (scalar, or a function of the window) onto L.

        ``within`` (window shape): the fraction of each pixel the layer L
        stands for (the part above, or below, the support's surface).  A
        shape lies on one side of that surface only, so its coverage of the
        layer is its coverage of the pixel divided by that fraction: a strip
        resting on the support then meets it with no seam of background.
        """
        if patch is None:
            return
        (i0, i1, j0, j1), c = patch
        if within is not None:
            f = within[i0:i1, j0:j1]
            c = np.where(f > 1e-9, np.clip(c / np.maximum(f, 1e-9), 0.0, 1.0), 0.0)
        v = level((i0, i1, j0, j1)) if callable(level) else level
        sub = L[i0:i1, j0:j1]
        sub += c * (v - sub)

    def levels(self, frame: int) -> np.ndarray:
        """Scene grey levels of a frame (uniform illumination, no blur or noise), shape (H, W)."""
        sc, op = self.sc, self.op
        t = frame / sc.fps
        e = op.exposure / sc.fps
        times = self._exposure_times(t, e)
        snaps = [self.shapes(ti) for ti in times]
        sats = [self.satellite(ti) for ti in times]
        reflective = op.support == "reflective"
        ys = self.y_support
        if reflective:
            snaps = [(d, s, d.mirrored(ys), s.mirrored(ys)) for d, s in snaps]
        sats_m = [None if sat is None or not reflective else sat.mirrored(ys) for sat in sats]
        pts = [shape.points() for snap in snaps for shape in snap]
        pts += [sh.points() for sh in sats + sats_m if sh is not None]
        win = bbox(np.vstack(pts), self.shape, margin=3.0)
        out = self.static.copy()
        if win is None:
            return out
        i0, i1, j0, j1 = win
        wshape, offset = (i1 - i0, j1 - j0), (j0, i0)
        acc = np.zeros(wshape)
        c_sup = np.broadcast_to(self.c_sup[i0:i1], wshape)
        # the scene above the support's surface and the support band below it are
        # painted as two layers, each shape on its side, then mixed by c_sup
        above_f = 1.0 - c_sup
        has_sup = op.support != "none"
        for snap, sat, satm in zip(snaps, sats, sats_m):
            drop, strip = snap[0], snap[1]
            A = np.full(wshape, op.background_level)
            self._paint(A, drop.patch(wshape, offset), lambda w, drop=drop: self._drop_level(drop, w, offset),
                        above_f if has_sup else None)
            if sat is not None:
                self._paint(A, sat.patch(wshape, offset), lambda w, sat=sat: self._drop_level(sat, w, offset),
                            above_f if has_sup else None)
            self._paint(A, strip.patch(wshape, offset), op.strip_level, above_f if has_sup else None)
            if not has_sup:
                acc += A
                continue
            band = np.full(wshape, op.support_level)
            if reflective:
                ratio = op.reflectivity
                dm, sm = snap[2], snap[3]
                if satm is not None:
                    self._paint(band, satm.patch(wshape, offset),
                                lambda w, satm=satm: self._drop_level(satm, w, offset, ratio, mirrored=True), c_sup)
                self._paint(band, dm.patch(wshape, offset),
                            lambda w, dm=dm: self._drop_level(dm, w, offset, ratio, mirrored=True), c_sup)
                self._paint(band, sm.patch(wshape, offset), ratio * op.strip_level, c_sup)
            acc += above_f * A + c_sup * band
        out[i0:i1, j0:j1] = acc / len(snaps)
        return out

    def _exposure_times(self, t: float, e: float) -> list[float]:
        if e <= 0:
            return [t]
        a, b = self.shapes(t - e / 2), self.shapes(t + e / 2)
        d = 0.0
        for sa, sb in zip(a, b):
            if sa.center is not None and sb.center is not None:
                d = max(d, float(np.hypot(*(sa.center - sb.center))))
            if sa.poly is not None and sb.poly is not None and len(sa.poly) == len(sb.poly):
                d = max(d, float(np.max(np.hypot(*(sa.poly - sb.poly).T))))
        if d < 0.05:
            return [t]
        k = int(min(24, math.ceil(d / 0.3) + 1))
        return [t - e / 2 + e * (m + 0.5) / k for m in range(k)]

    def ideal(self, frame: int) -> np.ndarray:
        """Noise-free, unquantised image of a frame (fraction of the range), shape (H, W)."""
        img = self.levels(frame) * self.illum
        if self.op.defocus_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), sigmaX=self.op.defocus_px, sigmaY=self.op.defocus_px,
                                   borderType=cv2.BORDER_REFLECT)
        if self.dust is not None:
            img = img * self.dust
        return img

    def frame(self, frame: int) -> np.ndarray:
        """The recorded frame: uint8 (8 bit) or uint16 (12, 16 bit), shape (H, W)."""
        op = self.op
        img = self.ideal(frame)
        if op.noise > 0:
            rng = np.random.default_rng([self.seed, int(frame)])
            var = op.noise ** 2
            read_var = (1.0 - op.shot_fraction) * var
            gain = op.shot_fraction * var / op.background_level  # range fraction per photo-electron
            if op.shot_fraction > 0 and op.background_level / gain < 1000:
                img = rng.poisson(np.clip(img, 0.0, None) / gain) * gain
                if read_var > 0:
                    img = img + rng.normal(0.0, math.sqrt(read_var), size=img.shape)
            else:   # many photo-electrons: Poisson is Gaussian with variance gain * level
                sd = np.sqrt(gain * np.clip(img, 0.0, None) + read_var)
                img = img + sd * rng.standard_normal(img.shape)
        if op.sharpen > 0:
            img = img + op.sharpen * (img - cv2.GaussianBlur(img, (0, 0), sigmaX=op.sharpen_px, sigmaY=op.sharpen_px,
                                                             borderType=cv2.BORDER_REFLECT))
        fs = op.full_scale
        img = np.clip(np.rint(np.clip(img, 0.0, 1.0) * fs), 0, fs)
        out = img.astype(np.uint8 if op.bit_depth == 8 else np.uint16)
        if op.jpeg_quality is not None:
            ok, buf = cv2.imencode(".jpg", out, [int(cv2.IMWRITE_JPEG_QUALITY), int(op.jpeg_quality)])
            out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
        return out

    def _dust_map(self) -> np.ndarray:
        op = self.op
        rng = np.random.default_rng([self.seed, _SEED_DUST])
        h, w = self.shape
        m = np.ones(self.shape)
        for _ in range(op.dust):
            cx, cy = rng.uniform(0, w), rng.uniform(0, h)
            s = op.dust_size_px * rng.lognormal(0.0, 0.3)
            depth = rng.uniform(0.15, 0.5)
            win = bbox(np.array([[cx - 4 * s, cy - 4 * s], [cx + 4 * s, cy + 4 * s]]), self.shape, 0)
            if win is None:
                continue
            i0, i1, j0, j1 = win
            yy = np.arange(i0, i1, dtype=float)[:, None]
            xx = np.arange(j0, j1, dtype=float)[None, :]
            m[i0:i1, j0:j1] *= 1.0 - depth * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * s * s))
        return m


def render_frames(scenario: Scenario, optics: Optics = Optics(), seed: int = 0) -> Iterator[np.ndarray]:
    """Render the frames of a scenario one by one.

    Parameters
    ----------
    scenario : Scenario
    optics : Optics
    seed : int
        Same seed, same frames (noise and dust).

    Yields
    ------
    ndarray, shape (height_px, width_px), uint8 (8 bit) or uint16 (12/16 bit)
    """
    r = Renderer(scenario, optics, seed)
    for k in range(scenario.n_frames):
        yield r.frame(k)
