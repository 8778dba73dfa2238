"""What happens in a synthetic recording: the strip, the drop, the clock.

Coordinates (contracts.md): x right, z up, mm; origin at the left end of the
strip's centreline in frame 0; arc length s from the strip's left end;
t = frame / fps.  The strip is a band of thickness h around its centreline;
at rest it lies on the support, so the flat centreline is at z = 0, its upper
(wetted) surface at z = +h/2 and the support surface at z = -h/2.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Callable

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from pipeline.errors import ParameterError
from pipeline.geometry import ENCAPSULATION_THRESHOLD, classify, encapsulation_of, wet_polyline
from pipeline.synth.geometry import Cap, build_cap

FOLDS = ("none", "open", "closing", "wrap", "given")

#: final wet half-angle of the "wrap" fold (the strip wraps the drop), degrees
WRAP_ANGLE_DEG = 162.0
#: radius of the dry arms' outward bend in the "wrap" fold, as a fraction of the wet zone's radius
WRAP_ARM_BEND = 0.25
#: the "wrap" fold's liquid may reach this far (px) into its dry arms in the view (the cap's polyline)
WRAP_OVERLAP_PX = 0.5
#: a caller's final state may contradict the shared rule by this much (encapsulation) with a warning only
STATE_TOLERANCE = 0.05

#: Named scenarios (``Scenario.preset``, ``pipeline synth --preset``): field overrides.
PRESETS = {
    "flat": dict(fold="none"),
    "fold-open": dict(fold="open"),
    "fold-encapsulated": dict(fold="wrap", spreading_max_mm=6.0, spreading_relax=0.0),
    # a strip narrower than the drop: its dry arms close over it, in front of its silhouette (open)
    "fold-closing": dict(fold="closing"),
}


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    w = float(np.dot(p - a, ab)) / max(float(np.dot(ab, ab)), 1e-300)
    return float(np.hypot(*(p - (a + min(max(w, 0.0), 1.0) * ab))))


def _segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> float:
    """Shortest distance between the plane segments a0-a1 and b0-b1 (0 where they cross)."""
    def cross(o, p, q):
        return (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])

    d1, d2 = cross(b0, b1, a0), cross(b0, b1, a1)
    d3, d4 = cross(a0, a1, b0), cross(a0, a1, b1)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return 0.0
    return min(_point_segment_distance(a0, b0, b1), _point_segment_distance(a1, b0, b1),
               _point_segment_distance(b0, a0, a1), _point_segment_distance(b1, a0, a1))


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} must be a positive number, got {value!r}", source="synth scenario")


@dataclass(frozen=True, eq=False)
class CenterlineHistory:
    """A prescribed strip history (for example from the simulator), in mm and s.

    Attributes
    ----------
    times_s : ndarray, shape (n_t,)
        Strictly increasing sample times, s (recording clock).
    s_mm : ndarray, shape (n_nodes,)
        Arc length of the nodes, from 0 (left end) to L, strictly increasing.
    xz_mm : ndarray, shape (n_t, n_nodes, 2)
        Node positions (x, z), mm, contracts.md coordinates.
    contact_left_mm, contact_right_mm : ndarray, shape (n_t,)
        Arc lengths of the contact lines; NaN where the drop has not landed.
    """

    times_s: np.ndarray
    s_mm: np.ndarray
    xz_mm: np.ndarray
    contact_left_mm: np.ndarray
    contact_right_mm: np.ndarray

    def __post_init__(self) -> None:
        src = "synth centerline history"
        t, s, xz = self.times_s, self.s_mm, self.xz_mm
        if t.ndim != 1 or len(t) < 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ParameterError("times_s must be a finite, strictly increasing 1-D array", source=src)
        if s.ndim != 1 or len(s) < 4 or np.any(np.diff(s) <= 0) or abs(s[0]) > 1e-9:
            raise ParameterError("s_mm must be strictly increasing from 0 with at least 4 nodes", source=src)
        if xz.shape != (len(t), len(s), 2) or not np.all(np.isfinite(xz)):
            raise ParameterError(f"xz_mm must be finite with shape {(len(t), len(s), 2)}, got {xz.shape}",
                                 source=src)
        for name in ("contact_left_mm", "contact_right_mm"):
            if getattr(self, name).shape != t.shape:
                raise ParameterError(f"{name} must have shape {t.shape}", source=src)
        cl, cr = self.contact_left_mm, self.contact_right_mm
        wet = np.isfinite(cl) & np.isfinite(cr)
        if not wet.any():
            raise ParameterError("no sample has contact lines: the drop never lands", source=src)
        if np.any(np.isfinite(cl) != np.isfinite(cr)):
            raise ParameterError("contact_left_mm and contact_right_mm must be NaN at the same samples", source=src)
        if np.any(cl[wet] < s[0]) or np.any(cr[wet] > s[-1]) or np.any(cr[wet] <= cl[wet]):
            raise ParameterError("contact lines must satisfy 0 <= left < right <= L", source=src)
        first = int(np.argmax(wet))
        if not wet[first:].all():
            raise ParameterError("contact lines must exist at every sample after the first contact", source=src)

    def spline(self, t: float) -> CubicSpline:
        """Natural cubic spline x(s) of the centreline at time t (the last few are cached)."""
        cache = self.__dict__.setdefault("_splines", {})
        cs = cache.get(t)
        if cs is None:
            if len(cache) > 64:
                cache.clear()
            cs = cache[t] = CubicSpline(self.s_mm, self.state(t)[0], axis=0, bc_type="natural")
        return cs

    def state(self, t: float) -> tuple[np.ndarray, float, float]:
        """Nodes (n_nodes, 2) and contact arc lengths at time t (linear in time, held at the ends)."""
        tt = self.times_s
        if t <= tt[0]:
            return self.xz_mm[0], self.contact_left_mm[0], self.contact_right_mm[0]
        if t >= tt[-1]:
            return self.xz_mm[-1], self.contact_left_mm[-1], self.contact_right_mm[-1]
        k = int(np.searchsorted(tt, t, side="right")) - 1
        w = (t - tt[k]) / (tt[k + 1] - tt[k])
        xz = (1 - w) * self.xz_mm[k] + w * self.xz_mm[k + 1]
        cl0, cl1 = self.contact_left_mm[k], self.contact_left_mm[k + 1]
        cr0, cr1 = self.contact_right_mm[k], self.contact_right_mm[k + 1]
        if not np.isfinite(cl0):
            return xz, np.nan, np.nan
        return xz, (1 - w) * cl0 + w * cl1, (1 - w) * cr0 + w * cr1


@dataclass(frozen=True, eq=False)
class Scenario:
    """Parameters of one synthetic recording (frozen; validated when built).

    Lengths in mm, times in s, speeds in m/s; pixel quantities say so.

    Attributes
    ----------
    fps : float
        Frame rate.
    n_frames : int
        Number of frames.
    width_px, height_px : int
        Image size.
    mm_per_px : float
        Scale.
    strip_length_mm, strip_thickness_mm : float
        L and h of the strip (h / mm_per_px >= 1 px; the tracker targets need >= 3 px).
    strip_width_mm, youngs_modulus_pa, strip_density_kg_m3 : float
        Written to the metadata sidecar only (defaults: a PDMS strip).
    drop_radius_mm : float
        R of the falling drop.
    impact_velocity_m_s : float
        U, the drop's speed at the impact instant (downward).
    gravity_m_s2 : float
        g for the flight before impact.
    impact_frame : float
        Impact instant in (fractional) frames: the disc's bottom meets the
        strip's upper surface at t = impact_frame / fps.
    impact_position_mm : float or None
        Arc length of the impact point (the wet zone grows around it); None: L/2.
    spreading_max_mm : float
        Delta_max of the spreading law (with ``spreading_law``: set to its
        largest value over the frames).
    spreading_rise_s : float
        Time from impact to Delta_max: Delta = Delta_max sqrt(sin(pi t' / (2 t_rise))).
    spreading_relax : float
        Fraction of Delta_max lost afterwards, exponentially with time constant
        ``spreading_relax_s`` (0: contact lines pinned at Delta_max).
    spreading_law : callable or None
        Delta(t') in mm as a function of the time since impact t' (s, > 0),
        replacing the built-in law; checked at every frame when built.
    contact_asymmetry : float
        a in (-1, 1): S1 = s_c - Delta (1 - a) / 2, S2 = s_c + Delta (1 + a) / 2.
    liquid_area_mm2 : float or None
        Area of the liquid in the image plane; None: pi R^2.
    fold : str
        "none" (flat strip), "open", "wrap" (the wet zone wraps the drop) or
        "closing" (straight dry arms closing over the drop until they touch,
        the wet zone staying at the bottom: open by the shared rule) (prescribed
        folding), or "given" (a :class:`CenterlineHistory`, see
        :meth:`from_centerlines`).  The fold's name does not set the final
        state: see :attr:`final_state_truth`.
    fold_angle_deg : float or None
        Final tangent angle at the contact lines (prescribed folds); None: 55
        degrees for "open", :data:`WRAP_ANGLE_DEG` for "wrap", the angle at
        which the arms touch in the last frame for "closing".  The "closing"
        arms never close past contact (:meth:`contact_angle`).
    fold_start_s, fold_duration_s : float
        The fold angle rises smoothly (smoothstep) from 0 after
        impact + fold_start_s, over fold_duration_s.
    strip_left_px, strip_row_px : float or None
        Image position (column, row) of the centreline's left end in frame 0;
        None: centred horizontally, at 72 % of the height.
    scale_given : bool
        False: the metadata sidecar leaves out mm_per_px.
    thickness_given : bool
        False: the metadata sidecar leaves out strip_thickness_mm (the tracker
        then measures the thickness; a simulation needs it).
    final_state : str or None
        "open" / "encapsulated"; required for "given" (checked against the
        shared rule), otherwise leave None: derived from the truth.
    n_truth_nodes : int
        Evenly spaced nodes of the truth centreline.
    satellite_radius : float
        Radius of a satellite droplet trailing the drop (pinched off with it
        from the needle), a fraction of R in [0, 1); 0: none.  It keeps the
        drop's flight law ``satellite_gap`` R above the drop's centre, after
        impact too, until its bottom meets the liquid's top, where it merges
        (the liquid's area is not changed).  It is painted as the drop is
        (its own spot and rim) and is not in the truth: the tracker is to
        measure the drop, not the satellite.
    satellite_gap : float
        Centre distance of the satellite above the drop's centre, in R
        (more than 1 + ``satellite_radius``: the two apart).
    history : CenterlineHistory or None
        The prescribed strip history when fold == "given".
    """

    fps: float = 10000.0
    n_frames: int = 120
    width_px: int = 512
    height_px: int = 256
    mm_per_px: float = 0.02
    strip_length_mm: float = 8.0
    strip_thickness_mm: float = 0.08
    strip_width_mm: float = 1.0
    youngs_modulus_pa: float = 1.5e6
    strip_density_kg_m3: float = 965.0
    drop_radius_mm: float = 1.0
    impact_velocity_m_s: float = 1.0
    gravity_m_s2: float = 9.81
    impact_frame: float = 12.37
    impact_position_mm: float | None = None
    spreading_max_mm: float = 2.4
    spreading_rise_s: float = 1.5e-3
    spreading_relax: float = 0.1
    spreading_relax_s: float = 3e-3
    spreading_law: Callable[[float], float] | None = field(default=None, repr=False)
    contact_asymmetry: float = 0.0
    liquid_area_mm2: float | None = None
    fold: str = "none"
    fold_angle_deg: float | None = None
    fold_start_s: float = 1.5e-3
    fold_duration_s: float = 5e-3
    strip_left_px: float | None = None
    strip_row_px: float | None = None
    scale_given: bool = True
    thickness_given: bool = True
    final_state: str | None = None
    n_truth_nodes: int = 201
    history: CenterlineHistory | None = field(default=None, repr=False)
    satellite_radius: float = 0.0
    satellite_gap: float = 2.5

    # ------------------------------------------------------------------ build
    def __post_init__(self) -> None:
        src = "synth scenario"
        for name in ("fps", "mm_per_px", "strip_length_mm", "strip_thickness_mm", "strip_width_mm",
                     "youngs_modulus_pa", "strip_density_kg_m3", "drop_radius_mm", "impact_velocity_m_s",
                     "spreading_max_mm", "spreading_rise_s", "spreading_relax_s", "fold_duration_s"):
            _positive(name, getattr(self, name))
        for name in ("n_frames", "width_px", "height_px", "n_truth_nodes"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < (2 if name != "width_px" else 16):
                raise ParameterError(f"{name} must be an integer >= 2, got {v!r}", source=src)
        if not (math.isfinite(self.gravity_m_s2) and self.gravity_m_s2 >= 0):
            raise ParameterError(f"gravity_m_s2 must be >= 0, got {self.gravity_m_s2!r}", source=src)
        if not (0.0 <= self.spreading_relax < 1.0):
            raise ParameterError(f"spreading_relax must be in [0, 1), got {self.spreading_relax!r}", source=src)
        if not (-1.0 < self.contact_asymmetry < 1.0):
            raise ParameterError(f"contact_asymmetry must be in (-1, 1), got {self.contact_asymmetry!r}",
                                 source=src)
        if not (isinstance(self.satellite_radius, (int, float)) and 0.0 <= self.satellite_radius < 1.0):
            raise ParameterError(f"satellite_radius must be in [0, 1) (fraction of the drop's radius), got "
                                 f"{self.satellite_radius!r}", source=src)
        if not (isinstance(self.satellite_gap, (int, float)) and math.isfinite(self.satellite_gap)
                and self.satellite_gap > 1.0 + self.satellite_radius):
            raise ParameterError(f"satellite_gap must exceed 1 + satellite_radius = {1.0 + self.satellite_radius:g} "
                                 f"(drop radii between the centres: the satellite apart from the drop), got "
                                 f"{self.satellite_gap!r}", source=src)
        if not (0.0 <= self.impact_frame < self.n_frames - 1):
            raise ParameterError(f"impact_frame {self.impact_frame!r} must lie in [0, n_frames - 1)", source=src)
        if self.fold == "encapsulated":
            raise ParameterError("fold 'encapsulated' is now called 'closing' (dry arms closing over the drop, "
                                 "open by the shared rule); for a strip wrapping the drop use 'wrap'", source=src)
        if self.fold not in FOLDS:
            raise ParameterError(f"fold must be one of {', '.join(FOLDS)}, got {self.fold!r}", source=src)
        if self.fold == "given" and self.history is None:
            raise ParameterError("fold 'given' needs a centreline history (use Scenario.from_centerlines)",
                                 source=src)
        if self.fold != "given" and self.history is not None:
            raise ParameterError("a centreline history needs fold='given'", source=src)
        h_px = self.strip_thickness_mm / self.mm_per_px
        if h_px < 1.0:
            raise ParameterError(f"strip thickness is {h_px:.2f} px; it must be >= 1 px (>= 3 px for the "
                                 "tracker's accuracy targets)", source=src)
        if self.liquid_area_mm2 is not None:
            _positive("liquid_area_mm2", self.liquid_area_mm2)
        if self.final_state is not None and self.final_state not in ("open", "encapsulated"):
            raise ParameterError(f"final_state must be 'open' or 'encapsulated', got {self.final_state!r}",
                                 source=src)
        if self.fold == "given" and self.final_state is None:
            raise ParameterError("final_state ('open' or 'encapsulated') must be given with a centreline history",
                                 source=src)
        if self.fold_angle_deg is not None and not (0 <= self.fold_angle_deg < 180):
            raise ParameterError(f"fold_angle_deg must be in [0, 180), got {self.fold_angle_deg!r}", source=src)
        if not (self.fold_start_s >= 0):
            raise ParameterError("fold_start_s must be >= 0", source=src)
        if self.fold in ("open", "closing", "wrap"):
            t_end = self.impact_time_s + self.fold_start_s + self.fold_duration_s
            if t_end > (self.n_frames - 1) / self.fps:
                raise ParameterError(f"the fold ends at {t_end * self.fps:.1f} frames, after the last frame; "
                                     "record more frames or fold faster", source=src)
        sc = self.impact_s_mm
        if not (0.0 < sc < self.strip_length_mm):
            raise ParameterError(f"impact_position_mm {sc!r} must lie on the strip (0, L)", source=src)
        if self.spreading_law is not None:
            if self.fold == "given":
                raise ParameterError("spreading_law does not apply to a centreline history (its contact lines "
                                     "are given)", source=src)
            if not callable(self.spreading_law):
                raise ParameterError("spreading_law must be a function of the time since impact (s)", source=src)
            k0 = int(math.floor(self.impact_frame)) + 1
            vals = np.array([float(self.spreading_law(k / self.fps - self.impact_time_s))
                             for k in range(k0, self.n_frames)])
            if not np.all(np.isfinite(vals)) or np.any(vals < 0):
                raise ParameterError("spreading_law must give finite values >= 0 (mm) at every frame after impact",
                                     source=src)
            object.__setattr__(self, "spreading_max_mm", float(max(vals.max(), 1e-9)))
        if self.fold != "given":
            d = self.spreading_max_mm
            a = self.contact_asymmetry
            if sc - d * (1 - a) / 2 <= 0 or sc + d * (1 + a) / 2 >= self.strip_length_mm:
                raise ParameterError("the wet zone at maximal spreading runs past the strip's ends; reduce "
                                     "spreading_max_mm or move impact_position_mm", source=src)
        if self.fold in ("open", "closing") and self.fold_angle_deg is not None:
            meet = math.degrees(self._final_contact_angle())
            if self.fold == "open" and self.fold_angle_deg >= meet:
                raise ParameterError(f"fold 'open' with fold_angle_deg {self.fold_angle_deg} closes the strip "
                                     f"(the arms touch at {meet:.1f} degrees)", source=src)
            if self.fold == "closing" and self.fold_angle_deg < meet:
                raise ParameterError(f"fold 'closing' with fold_angle_deg {self.fold_angle_deg} leaves the "
                                     f"strip open (the arms touch at {meet:.1f} degrees)", source=src)
        if self.fold == "wrap":
            self._check_wrap(src)
        col0, row0 = self.origin_px
        L_px = self.strip_length_mm / self.mm_per_px
        if col0 < 1 or col0 + L_px > self.width_px - 2:
            raise ParameterError(f"the strip ({L_px:.0f} px from column {col0:.1f}) does not fit in an image "
                                 f"{self.width_px} px wide", source=src)
        if row0 + h_px / 2 > self.height_px - 2 or row0 - h_px / 2 < 1:
            raise ParameterError(f"the strip row {row0:.1f} is outside an image {self.height_px} px high",
                                 source=src)
        if self.final_state is not None:
            self._check_state("synth centerline history" if self.fold == "given" else src)

    @classmethod
    def from_centerlines(cls, times_s, s_mm, xz_mm, contact_left_mm, contact_right_mm, *, final_state: str,
                         drop_radius_mm: float, impact_velocity_m_s: float, fps: float,
                         liquid_area_mm2: float | None = None, impact_time_s: float | None = None,
                         n_frames: int | None = None, **kw) -> "Scenario":
        """A scenario whose strip follows given centrelines (e.g. a simulation, converted to mm, s).

        Parameters
        ----------
        times_s : array, shape (n_t,)
            Sample times on the recording clock, s.
        s_mm : array, shape (n_nodes,)
            Arc lengths of the nodes, 0 .. L, mm.
        xz_mm : array, shape (n_t, n_nodes, 2)
            Centreline nodes (x, z), mm; translated so that the left end of the
            first sample is the origin.
        contact_left_mm, contact_right_mm : array, shape (n_t,)
            Contact-line arc lengths, NaN before the drop lands.
        final_state : {"open", "encapsulated"}
            The final state's truth, as known to the caller.
        drop_radius_mm, impact_velocity_m_s, fps : float
            The falling drop and the camera.
        liquid_area_mm2 : float, optional
            Liquid area after impact (default pi R^2).
        impact_time_s : float, optional
            Impact instant; default: the first sample with contact lines.
        n_frames : int, optional
            Default: every frame up to the last sample.
        **kw
            Other :class:`Scenario` fields (image size, scale, strip thickness...).
        """
        t = np.asarray(times_s, dtype=float)
        xz = np.array(xz_mm, dtype=float)
        s = np.asarray(s_mm, dtype=float)
        cl = np.asarray(contact_left_mm, dtype=float)
        cr = np.asarray(contact_right_mm, dtype=float)
        if xz.ndim == 3 and xz.shape[0] >= 1 and xz.shape[1] >= 1:
            xz = xz - xz[0, 0]
        hist = CenterlineHistory(times_s=t, s_mm=s, xz_mm=xz, contact_left_mm=cl, contact_right_mm=cr)
        wet = np.isfinite(cl)
        first = int(np.argmax(wet))
        if impact_time_s is None:
            impact_time_s = float(t[first])
        _positive("fps", fps)
        if n_frames is None:
            n_frames = int(np.floor(t[-1] * fps + 1e-9)) + 1
        sc = 0.5 * (cl[first] + cr[first])
        d_max = float(np.nanmax(cr - cl))
        out = cls(fps=float(fps), n_frames=int(n_frames), strip_length_mm=float(s[-1]),
                  drop_radius_mm=float(drop_radius_mm), impact_velocity_m_s=float(impact_velocity_m_s),
                  impact_frame=float(impact_time_s * fps), impact_position_mm=float(sc),
                  spreading_max_mm=d_max, liquid_area_mm2=liquid_area_mm2, fold="given",
                  final_state=final_state, history=hist, **kw)
        return out

    @classmethod
    def preset(cls, name: str, **changes) -> "Scenario":
        """A named scenario (see :data:`PRESETS`) with optional field changes."""
        if name not in PRESETS:
            raise ParameterError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}",
                                 source="synth scenario")
        return cls(**{**PRESETS[name], **changes})

    def _check_state(self, src: str) -> None:
        """A caller-given final_state must agree with the shared rule on the last frame's truth.

        Refused beyond :data:`STATE_TOLERANCE` of the threshold, kept with a
        UserWarning within it.
        """
        e = self.final_encapsulation
        if not math.isfinite(e) or classify(e) == self.final_state:
            return
        msg = (f"final_state {self.final_state!r} contradicts the shared rule on the last frame's truth "
               f"(encapsulation {e:.3f}, threshold {ENCAPSULATION_THRESHOLD}: {classify(e)!r})")
        if abs(e - ENCAPSULATION_THRESHOLD) > STATE_TOLERANCE:
            raise ParameterError(msg, source=src)
        warnings.warn(msg + "; kept, as it lies within the tolerance of the threshold", UserWarning, stacklevel=4)

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    # ------------------------------------------------------------ derived
    @property
    def impact_s_mm(self) -> float:
        """Arc length of the impact point, mm."""
        return self.strip_length_mm / 2 if self.impact_position_mm is None else float(self.impact_position_mm)

    @property
    def impact_time_s(self) -> float:
        """Impact instant on the recording clock, s."""
        return self.impact_frame / self.fps

    @property
    def area_mm2(self) -> float:
        """Liquid area after impact, mm^2."""
        return math.pi * self.drop_radius_mm ** 2 if self.liquid_area_mm2 is None else float(self.liquid_area_mm2)

    @property
    def origin_px(self) -> tuple[float, float]:
        """(column, row) of the world origin in the image."""
        L_px = self.strip_length_mm / self.mm_per_px
        col0 = (self.width_px - L_px) / 2 + 0.31 if self.strip_left_px is None else float(self.strip_left_px)
        row0 = 0.72 * self.height_px + 0.43 if self.strip_row_px is None else float(self.strip_row_px)
        return col0, row0

    @property
    def final_state_truth(self) -> str:
        """"open" or "encapsulated": the shared rule (pipeline.geometry.classify) on the last frame's truth.

        A caller-given ``final_state`` (centreline histories) is kept; it was
        checked against the rule when the scenario was built.
        """
        if self.final_state is not None:
            return self.final_state
        e = self.final_encapsulation
        return classify(e) if math.isfinite(e) else "open"

    @cached_property
    def final_encapsulation(self) -> float:
        """Encapsulation (pipeline.geometry) of the last frame's truth; NaN if the drop has not landed.

        The wet part of the truth centreline (``n_truth_nodes`` nodes) between
        the contact lines, around the area centroid of the liquid region (the
        wet surface closed by the circular cap holding the liquid area), as in
        the truth files.
        """
        return self.encapsulation_at((self.n_frames - 1) / self.fps)

    def encapsulation_at(self, t: float) -> float:
        """Encapsulation (pipeline.geometry) of the truth at time t; NaN before impact."""
        s1, s2 = self.contacts_mm(t)
        if not np.isfinite(s1):
            return math.nan
        s = np.linspace(0.0, self.strip_length_mm, self.n_truth_nodes)
        wet = wet_polyline(self.centerline_mm(t, s), s1, s2, s_nodes=s)
        cap = self.liquid(t, ds_mm=0.25 * self.mm_per_px)
        return encapsulation_of(wet, cap.centroid(max_step=0.01 * self.mm_per_px))

    def liquid_overlap_mm(self, t: float) -> float:
        """How deep the liquid's free surface (the cap) passes into the strip's dry part at time t, mm
        (0 where it stays clear of it, and before impact).

        In the view the strip is painted over the liquid, so a cap passing through a dry arm shows as
        liquid beyond the contact lines where the arm leaves a gap (between a wrap's arms).
        """
        cap = self.liquid(t, ds_mm=0.25 * self.mm_per_px)
        if cap is None:
            return 0.0
        s1, s2 = self.contacts_mm(t)
        s = np.linspace(0.0, self.strip_length_mm, max(self.n_truth_nodes, 4 * int(self.strip_length_mm
                                                                                   / self.mm_per_px)))
        dist, j = cKDTree(self.centerline_mm(t, s)).query(cap.arc(max_step=0.25 * self.mm_per_px))
        dry = (s[j] < s1) | (s[j] > s2)
        return float(max(0.0, (0.5 * self.strip_thickness_mm - dist[dry]).max())) if dry.any() else 0.0

    def _check_wrap(self, src: str) -> None:
        """The "wrap" fold must end encapsulated by the shared rule, its arms clear of each other and of
        the liquid."""
        th = self.final_fold_angle
        if not (math.pi / 2 < th < math.pi):
            raise ParameterError(f"fold 'wrap' needs fold_angle_deg in (90, 180), got {math.degrees(th):.1f}: "
                                 "below 90 degrees it leaves the strip open", source=src)
        t_end = (self.n_frames - 1) / self.fps
        s1, s2 = self.contacts_mm(t_end)
        half = 0.5 * (s2 - s1)
        rho = half / th
        r_a = WRAP_ARM_BEND * rho
        bend = min(min(s1, self.strip_length_mm - s2), (th - math.pi / 2) * r_a)
        inner = rho * math.sin(th) - r_a * (math.sin(th) - math.sin(th - bend / r_a)) - self.strip_thickness_mm / 2
        if inner <= self.strip_thickness_mm / 2:
            raise ParameterError(f"fold 'wrap' with a final angle of {math.degrees(th):.1f} degrees brings the "
                                 "arms onto each other; use a smaller fold_angle_deg", source=src)
        e = self.final_encapsulation
        if not (e >= ENCAPSULATION_THRESHOLD):
            raise ParameterError(f"fold 'wrap' ends with encapsulation {e:.3f} < {ENCAPSULATION_THRESHOLD} "
                                 f"(pipeline.geometry): a wet zone of {s2 - s1:.2f} mm is too short to wrap "
                                 f"{self.area_mm2:.3g} mm^2 of liquid; raise spreading_max_mm (about "
                                 f"{2 * math.pi * 0.95 * math.sqrt(self.area_mm2 / math.pi):.2f} mm or more)",
                                 source=src)
        over = self.liquid_overlap_mm(t_end)
        if over > WRAP_OVERLAP_PX * self.mm_per_px:
            # the image would show liquid between the dry arms, above the prescribed contact lines:
            # the truth's contact lines would disagree with its own image
            raise ParameterError(f"fold 'wrap' ends with the liquid's free surface {over / self.mm_per_px:.1f} px "
                                 f"inside the dry arms (between them, above the contact lines): a wet zone of "
                                 f"{s2 - s1:.2f} mm with a {self.strip_thickness_mm:g} mm strip does not hold "
                                 f"{self.area_mm2:.3g} mm^2 of liquid; raise spreading_max_mm or lower "
                                 "liquid_area_mm2", source=src)

    @cached_property
    def final_fold_angle(self) -> float:
        """Final arm tangent angle of a prescribed fold, rad (0 for a flat strip).

        For "closing" without ``fold_angle_deg``: the angle at which the
        arms touch in the last frame (:meth:`contact_angle`).
        """
        if self.fold in ("none", "given"):
            return 0.0
        if self.fold_angle_deg is not None:
            return math.radians(self.fold_angle_deg)
        if self.fold == "open":
            return math.radians(55.0)
        if self.fold == "wrap":
            return math.radians(WRAP_ANGLE_DEG)
        return self._final_contact_angle()

    def _final_contact_angle(self) -> float:
        """Arm angle at which the closing arms touch in the last frame, rad (:meth:`contact_angle`)."""
        return self.contact_angle((self.n_frames - 1) / self.fps)

    def _arm_segments(self, th: float, s1: float, s2: float) -> tuple[np.ndarray, np.ndarray]:
        """The two straight dry arms' centrelines at arm angle th, ((base, tip) of the left, of the right), mm."""
        sm, half = 0.5 * (s1 + s2), 0.5 * (s2 - s1)
        r = half / th
        bz = r * (1.0 - math.cos(th))
        bx = r * math.sin(th)
        c, s = math.cos(th), math.sin(th)
        left = np.array([[sm - bx, bz], [sm - bx - s1 * c, bz + s1 * s]])
        a2 = self.strip_length_mm - s2
        right = np.array([[sm + bx, bz], [sm + bx + a2 * c, bz + a2 * s]])
        return left, right

    def contact_angle(self, t: float) -> float:
        """Arm angle at which the "closing" fold's straight dry arms touch at time t, rad.

        Self-contact: the two arms' centrelines (straight segments from the
        contact lines to the tips) come within one strip thickness of each
        other (their faces touch).  Found by bisection on (pi/2, pi); pi if
        they never touch (arms too short) or before impact.
        """
        cache = self._contact_angles
        t = float(t)
        if t not in cache:
            cache[t] = self._solve_contact_angle(t)
        return cache[t]

    @cached_property
    def _contact_angles(self) -> dict:
        """:meth:`contact_angle` by time (each frame's is asked for several times while rendering)."""
        return {}

    def _solve_contact_angle(self, t: float) -> float:
        s1, s2 = self.contacts_mm(t)
        if not np.isfinite(s1):
            return math.pi
        h = self.strip_thickness_mm

        def gap(th):
            a, b = self._arm_segments(th, s1, s2)
            return _segment_distance(a[0], a[1], b[0], b[1]) - h

        lo, hi = math.pi / 2, math.pi - 1e-9
        if gap(hi) > 0:
            return math.pi
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if gap(mid) > 0:
                lo = mid
            else:
                hi = mid
        return lo

    # ------------------------------------------------------------ kinematics
    def delta_mm(self, t: float) -> float:
        """Spreading Delta(t) = S2 - S1 of the prescribed law, mm (0 before impact)."""
        tp = t - self.impact_time_s
        if tp <= 0:
            return 0.0
        if self.spreading_law is not None:
            return float(self.spreading_law(tp))
        tr = self.spreading_rise_s
        if tp < tr:
            return self.spreading_max_mm * math.sqrt(math.sin(0.5 * math.pi * tp / tr))
        return self.spreading_max_mm * (1.0 - self.spreading_relax * (1.0 - math.exp(-(tp - tr)
                                                                                       / self.spreading_relax_s)))

    def contacts_mm(self, t: float) -> tuple[float, float]:
        """Contact-line arc lengths (S1, S2) at time t, mm; NaN before impact."""
        if self.history is not None:
            ti = self.impact_time_s
            if t <= ti:
                return np.nan, np.nan
            h = self.history
            first = int(np.argmax(np.isfinite(h.contact_left_mm)))
            t_first = h.times_s[first]
            if t < t_first:   # after impact, before the first sample with contacts: grow from the impact point
                w = (t - ti) / (t_first - ti)
                sc = self.impact_s_mm
                return (sc + w * (h.contact_left_mm[first] - sc), sc + w * (h.contact_right_mm[first] - sc))
            _, s1, s2 = h.state(t)
            return float(s1), float(s2)
        if t <= self.impact_time_s:
            return np.nan, np.nan
        d = self.delta_mm(t)
        a = self.contact_asymmetry
        sc = self.impact_s_mm
        return sc - d * (1 - a) / 2, sc + d * (1 + a) / 2

    def fold_angle(self, t: float) -> float:
        """Arm tangent angle of the prescribed fold at time t, rad."""
        th = self.final_fold_angle
        if th == 0.0:
            return 0.0
        u = (t - self.impact_time_s - self.fold_start_s) / self.fold_duration_s
        u = min(max(u, 0.0), 1.0)
        th = th * u * u * (3.0 - 2.0 * u)
        if self.fold == "closing" and th > math.pi / 2:
            th = min(th, self.contact_angle(t))   # the arms touch: they close no further
        return th

    def centerline_mm(self, t: float, s: np.ndarray) -> np.ndarray:
        """Strip centreline at time t at arc lengths s (shape (n,)), returns (n, 2) mm."""
        s = np.asarray(s, dtype=float)
        if self.history is not None:
            return self.history.spline(float(t))(np.clip(s, 0.0, self.strip_length_mm))
        th = self.fold_angle(t)
        if th == 0.0:
            return np.column_stack([s, np.zeros_like(s)])
        s1, s2 = self.contacts_mm(t)
        sm, half = 0.5 * (s1 + s2), 0.5 * (s2 - s1)
        kappa = th / half
        u = s - sm
        uc = np.clip(u, -half, half)
        x = sm + np.sin(kappa * uc) / kappa
        z = (1.0 - np.cos(kappa * uc)) / kappa
        ang = kappa * uc
        rest = u - uc
        if self.fold != "wrap" or th <= math.pi / 2:
            return np.column_stack([x + rest * np.cos(ang), z + rest * np.sin(ang)])
        # "wrap" past 90 degrees: each dry arm bends outward (radius r_a) until it is vertical, then runs
        # straight up, so the arms rise clear of each other above the wrapped drop
        r_a = WRAP_ARM_BEND / kappa
        r = np.abs(rest)
        rb = np.minimum(r, (th - math.pi / 2) * r_a)
        dx = r_a * (math.sin(th) - np.sin(th - rb / r_a))
        dz = r_a * (np.cos(th - rb / r_a) - math.cos(th)) + (r - rb)
        sgn = np.sign(u)
        return np.column_stack([x + sgn * dx, z + dz])

    def drop_center_mm(self, t: float) -> np.ndarray:
        """Centre (x, z) of the falling disc at time t (the flight law, valid before impact), mm."""
        ti = self.impact_time_s
        sc = self.impact_s_mm
        foot = self.surface_mm(ti, np.array([sc]))[0]
        zc = foot[1] + self.drop_radius_mm
        dt = t - ti  # < 0 before impact
        z = zc - self.impact_velocity_m_s * 1e3 * dt - 0.5 * self.gravity_m_s2 * 1e3 * dt * dt
        return np.array([foot[0], z])

    @cached_property
    def satellite_merge_s(self) -> float:
        """Time the satellite droplet merges into the liquid (its bottom at the liquid's top), s;
        inf without a satellite or where it has not merged by the last frame.  Sampled every quarter
        frame from impact: it is gone from then on."""
        if self.satellite_radius <= 0:
            return math.inf
        r = self.satellite_radius * self.drop_radius_mm
        ds = 0.5 * self.mm_per_px
        t, t_end = self.impact_time_s, (self.n_frames - 1) / self.fps
        while t <= t_end:
            cap = self.liquid(t, ds)
            if cap is not None and self._satellite_at(t)[1] - r <= float(np.max(cap.arc(max_step=ds)[:, 1])):
                return t
            t += 0.25 / self.fps
        return math.inf

    def satellite_mm(self, t: float) -> tuple[float, float, float] | None:
        """The satellite droplet (x, z, r) at time t, mm; None without one, or once merged."""
        if self.satellite_radius <= 0 or t >= self.satellite_merge_s:
            return None
        x, z = self._satellite_at(t)
        return x, z, self.satellite_radius * self.drop_radius_mm

    def _satellite_at(self, t: float) -> tuple[float, float]:
        """The satellite's centre (x, z) on the drop's flight law, merged or not, mm."""
        c = self.drop_center_mm(t)
        return float(c[0]), float(c[1] + self.satellite_gap * self.drop_radius_mm)

    def surface_mm(self, t: float, s: np.ndarray) -> np.ndarray:
        """The strip's upper (wetted) surface, the centreline offset by +h/2 along q, (n, 2) mm."""
        s = np.asarray(s, dtype=float)
        ds = 1e-3
        ext = np.concatenate([s - ds, s, s + ds])
        pts = self.centerline_mm(t, ext)
        n = len(s)
        tan = pts[2 * n:] - pts[:n]
        tan /= np.hypot(tan[:, 0], tan[:, 1])[:, None]
        q = np.column_stack([-tan[:, 1], tan[:, 0]])
        return pts[n:2 * n] + 0.5 * self.strip_thickness_mm * q

    def liquid(self, t: float, ds_mm: float) -> Cap | None:
        """The liquid region after impact (None before): cap on the wet surface with the liquid area.

        Parameters
        ----------
        ds_mm : float
            Spacing of the wet-surface polyline, mm.
        """
        s1, s2 = self.contacts_mm(t)
        if not np.isfinite(s1):
            return None
        n = max(3, int(np.ceil((s2 - s1) / ds_mm)) + 1)
        s = np.linspace(s1, s2, n)
        return build_cap(self.surface_mm(t, s), self.area_mm2)
