"""The per-recording tracker: frames in, summary and tables out.

:func:`track_frames` works on any sequence of 2-D frames; :func:`track_recording`
reads a recording and its metadata first.  See docs/track.md for the methods.
"""

from __future__ import annotations

import math
import os
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from pipeline.errors import InputError, MeasurementError, ParameterError, PipelineError
from pipeline.io.metadata import check_intensity_gamma
from pipeline.geometry import angle_swept, classify, encapsulation_of, polygon_centroid, shoelace, wet_polyline
from pipeline.outputs import atomic_output_dir, write_json
from pipeline.progress import progress as progress_bar
from pipeline.track.contact import (PREDICTION_SIGMA_PX, ContactHold, contact_velocity, crossing_slope,
                                    fuse_with_prediction, jump_limits, measure_contacts, project)
from pipeline.track.drop import DIM_BODY, Circle, body_level, fit_drop, rough_drop
from pipeline.track.image import (CORRUPT_FRACTION, Linearizer, LocalRange, StuckPixels, departure, frame_quality,
                                  make_normalizer, overlay_bands, pixel_noise, sample)
from pipeline.track.settings import TrackSettings
from pipeline.track.strip import (MENISCUS_PX, REACQUIRE_WINDOWS, LOST_END_NODES, StripState, arc_length,
                                  even_spacing, extend_rest_ends, lost_end_nodes, measure_rest, mirrored_thickness,
                                  reacquire_end, resample, resting_thickness, rows_across, shelf_rest,
                                  strip_over_mirror, support_surface_beside, update_strip)
from pipeline.track.trajectory import fit_ballistic, impact_instant

FRAME_COLUMNS = ["frame", "time_s", "phase", "drop_x_mm", "drop_z_mm", "drop_radius_mm", "contact_left_mm",
                 "contact_right_mm", "spreading_mm"]


@dataclass
class TrackResult:
    """Measurements of one recording.

    Attributes
    ----------
    summary : dict
        The summary.json content (contracts.md keys plus extras).
    frames : DataFrame
        One row per frame, contracts.md frames.csv columns (+ extras).
    centerline : DataFrame
        ``frame, s_mm, x_mm, z_mm``: the centreline at evenly spaced arc lengths.
    """

    summary: dict
    frames: pd.DataFrame
    centerline: pd.DataFrame

    def write(self, outdir: str | os.PathLike) -> Path:
        """Write summary.json, frames.csv and centerline.csv atomically into ``outdir``."""
        with atomic_output_dir(outdir) as tmp:
            write_json(tmp / "summary.json", self.summary)
            self.frames.to_csv(tmp / "frames.csv", index=False, float_format="%.6g")
            self.centerline.to_csv(tmp / "centerline.csv", index=False, float_format="%.6g")
        return Path(outdir)


@dataclass
class _Meta:
    fps: float | None
    mm_per_px: float | None
    strip_length_mm: float | None
    strip_thickness_mm: float | None = None
    gravity_m_s2: float = 9.81
    liquid_density_kg_m3: float = 998.0
    surface_tension_n_m: float = 0.072
    intensity_gamma: float | None = None
    warnings: list = field(default_factory=list)


#: frames whose centreline is inferred (not seen: carried, bridged, interpolated) over more than
#: INFERRED_WARN of its length are reported in a warning when there are more than INFERRED_WARN_FRAMES
#: of them (a strip lifting off a shiny support is not seen for a frame or two)
INFERRED_WARN = 0.15
INFERRED_WARN_FRAMES = 3


def _meta_values(meta: Any) -> _Meta:
    def get(key, default=None):
        if meta is None:
            return default
        v = meta.get(key, default) if isinstance(meta, dict) else getattr(meta, key, default)
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return default
        return float(v)

    return _Meta(fps=get("fps"), mm_per_px=get("mm_per_px"), strip_length_mm=get("strip_length_mm"),
                 strip_thickness_mm=get("strip_thickness_mm"),
                 gravity_m_s2=get("gravity_m_s2", 9.81), liquid_density_kg_m3=get("liquid_density_kg_m3", 998.0),
                 surface_tension_n_m=get("surface_tension_n_m", 0.072), intensity_gamma=get("intensity_gamma"),
                 warnings=list(getattr(meta, "warnings", []) or []) if not isinstance(meta, dict) else [])


def track_recording(video_path: str | os.PathLike, meta: Any = None, settings: TrackSettings = TrackSettings(),
                    progress: bool = False, overrides: dict | None = None) -> TrackResult:
    """Track one recording.

    Parameters
    ----------
    video_path : path-like
        Any recording :func:`pipeline.io.open_recording` reads.
    meta : RecordingMeta, dict, path-like or None
        Metadata; None reads the sidecar beside the video; a path names a sidecar.
    settings : TrackSettings
    progress : bool
        Show a "frames tracked" progress bar.
    overrides : dict, optional
        Values that win over the sidecar (``fps``, ``mm_per_px``).

    Returns
    -------
    TrackResult

    Raises
    ------
    InputError
        Missing or unreadable video, no frame readable.
    ParameterError
        Metadata missing (fps, strip_length_mm) or invalid.
    MeasurementError
        No drop, no strip, fewer than 3 frames before impact, drop missing the strip.
    """
    from pipeline.io import load_metadata, open_recording

    video_path = Path(video_path)
    src = str(video_path)
    if meta is None or isinstance(meta, (str, os.PathLike)):
        meta = load_metadata(video_path, meta_path=meta, overrides=overrides)
    elif overrides:
        base = {k: getattr(meta, k, None) for k in ("fps", "mm_per_px", "strip_length_mm", "strip_thickness_mm",
                                                     "gravity_m_s2", "liquid_density_kg_m3",
                                                     "surface_tension_n_m", "intensity_gamma")} \
            if not isinstance(meta, dict) else dict(meta)
        base.update({k: v for k, v in overrides.items() if v is not None})
        meta = base
    m = _meta_values(meta)
    warnings = [str(w) for w in m.warnings]
    read_warn: list[str] = []
    with open_recording(video_path) as rec:
        n_decl = len(rec)
        full_scale = float((1 << int(rec.bit_depth)) - 1) if getattr(rec, "bit_depth", None) else None
        if full_scale == 65535.0:
            # a 16-bit container may hold 10-14-bit data (a camera's TIFF or PNG export of 12-bit frames):
            # a full scale 16 times too large makes every frame look blank
            eff = _data_full_scale(rec, n_decl)
            if eff is not None and eff < full_scale:
                warnings.append(f"the 16-bit frames never exceed {int(eff)} (5 frames checked): taken as "
                                f"{int(eff).bit_length()}-bit data, full scale {int(eff)}")
                full_scale = eff
        if m.fps is None and getattr(rec, "frame_rate", None):
            m.fps = float(rec.frame_rate)
        warnings += [str(w) for w in getattr(rec, "warnings", [])]
        declared = max(n_decl, int(getattr(rec, "n_declared", 0) or 0))
        n = n_decl
        while True:
            frames = _RecordingFrames(rec, n)
            try:
                if n == 0:
                    raise InputError("the recording holds no readable frame", src)
                if m.fps is None:
                    raise ParameterError("fps missing: the file does not carry a frame rate; give it in the "
                                         "sidecar or with --fps", src)
                return _track(frames, fps=m.fps, strip_length_mm=m.strip_length_mm, mm_per_px=m.mm_per_px,
                              gravity_m_s2=m.gravity_m_s2, liquid_density_kg_m3=m.liquid_density_kg_m3,
                              surface_tension_n_m=m.surface_tension_n_m, strip_thickness_mm=m.strip_thickness_mm,
                              full_scale=full_scale, settings=settings, intensity_gamma=m.intensity_gamma,
                              source=src, progress=progress, warnings=warnings + read_warn)
            except _ReadFailure as fail:
                # frames from fail.index on cannot be read: track the readable ones (as a truncated file)
                n = fail.index
                read_warn = [f"only {n} of {n_decl} frames could be read ({fail.exc.detail})"]
            except MeasurementError as exc:
                if frames.unread_from is not None and not read_warn:
                    bad = _first_unreadable(rec, frames.unread_from, n)
                    if bad is not None:   # an unread frame further on fails: decide on the readable ones
                        n = bad[0]
                        read_warn = [f"only {n} of {n_decl} frames could be read ({bad[1].detail})"]
                        continue
                if declared > n:
                    raise MeasurementError(f"{exc.detail} (the file is truncated: only {n} of {declared} "
                                           "frames are readable)", src) from None
                raise


class _ReadFailure(Exception):
    """A frame of a recording could not be read (internal: the tracker restarts on the readable frames)."""

    def __init__(self, index: int, exc: PipelineError):
        super().__init__(str(exc))
        self.index, self.exc = index, exc


class _RecordingFrames:
    """The first ``n`` frames of an open recording, read lazily (never all in memory).

    ``iter_frames`` yields frames in order; a reading error becomes
    :class:`_ReadFailure` with the failing index.  ``unread_from`` is the
    first index not read yet by a pass that stopped early (None once the last
    frame has been read).
    """

    def __init__(self, rec, n: int):
        self.rec, self.n = rec, n
        self.unread_from: int | None = 0

    def __len__(self) -> int:
        return self.n

    def iter_frames(self, start: int, stop: int):
        i = start
        it = self.rec.iter_frames(start, stop) if stop > start else iter(())
        while i < stop:
            try:
                img = next(it)
            except PipelineError as exc:
                raise _ReadFailure(i, exc) from None
            except StopIteration:
                raise _ReadFailure(i, InputError("the reader stopped early", str(self.rec.path))) from None
            i += 1
            self.unread_from = i if i < self.n else None
            yield np.asarray(img)


class _ListFrames:
    """Frames held in memory, with the same interface as :class:`_RecordingFrames`."""

    def __init__(self, frames: Sequence[np.ndarray]):
        self.frames = frames
        self.unread_from = None

    def __len__(self) -> int:
        return len(self.frames)

    def iter_frames(self, start: int, stop: int):
        for i in range(start, stop):
            yield np.asarray(self.frames[i])


def _first_unreadable(rec, start: int, n: int) -> tuple[int, PipelineError] | None:
    """(index, error) of the first frame in ``start .. n-1`` that cannot be read, or None."""
    i = start
    try:
        for _ in rec.iter_frames(start, n):
            i += 1
    except PipelineError as exc:
        return i, exc
    return None


#: a line found at rest without the known thickness is taken for the strip only when its apparent
#: thickness lies within these multiples of it (blur widens a thin strip's half-way edges: 1.3 h at
#: a 2 px defocus on a 4 px strip)
REST_THICKNESS_RANGE = (0.5, 2.0)


#: a pixel departs from the last frame kept (see :func:`_feature_frames`) by more than this fraction
#: of the strip's level, and by more than this many times the feature map's noise
CORRUPT_CONTRAST = 0.5
CORRUPT_NOISE = 6.0
#: the longest run of corrupt frames looked for
CORRUPT_RUN_MAX = 3
#: frames at the end of a recording, with no later frame to compare with, are corrupt where they
#: depart by more than this many times CORRUPT_FRACTION from the last frame kept
CORRUPT_END = 2.0
#: after impact the strip's search reaches at least this many times the drop's last move a frame
SEARCH_PER_SPEED = 1.0
#: a drop whose body's feature level is this fraction of the strip's or more (backlit: both dark)
#: hides an arm passing in front of it (see pipeline.track.strip.update_strip, drop_hides)
DROP_HIDES_STRIP = 0.8


def _first_sound(frames, first: int, f0: np.ndarray, n: int, full_scale: float, usable: np.ndarray,
                 saturated: np.ndarray, corrupt: list) -> tuple[int, np.ndarray]:
    """The first usable frame that is not corrupt, and its raw image.

    The background and the strip at rest come from the first usable frame,
    which :func:`_feature_frames` does not judge.  It is compared with the
    next usable frame, both raw frames rescaled to their own 1-99 % range
    (a lamp's flicker or exposure jitter drops out): where it departs from
    it (:func:`pipeline.track.image.departure`, by more than a quarter of the
    range and 6 noise levels) over more than ``CORRUPT_FRACTION`` of its
    pixels while the frame after that departs from the same frame by at most
    ``CORRUPT_FRACTION`` or a quarter as much, the frame is corrupt: marked
    unusable, listed in ``corrupt``, and the next frame taken instead (up to
    ``CORRUPT_RUN_MAX`` times).  Two or three more frames are read for it.
    """
    def rescaled(img):
        r = np.asarray(img, np.float32)
        lo, hi = np.percentile(r[::2, ::2], [1, 99])
        return (r - np.float32(lo)) / np.float32(max(hi - lo, 1e-6 * full_scale))

    for _ in range(CORRUPT_RUN_MAX):
        nxt = []
        for i, img in enumerate(frames.iter_frames(first + 1, n), start=first + 1):
            if frame_quality(img, full_scale)[0]:
                nxt.append((i, img, rescaled(img)))
                if len(nxt) == 2:
                    break
        if len(nxt) < 2:
            break
        (i1, img1, r1), (_, _, r2) = nxt
        noise = pixel_noise(r1)
        thr = max(0.25, CORRUPT_NOISE * noise)
        ref = LocalRange.of(r1)
        d0 = departure(ref, rescaled(f0), thr)
        if d0 <= CORRUPT_FRACTION or departure(ref, r2, thr) > max(CORRUPT_FRACTION, 0.25 * d0):
            break
        usable[first] = False
        corrupt.append((first, d0))
        first, f0 = i1, img1
        usable[first], saturated[first] = frame_quality(f0, full_scale)
    return first, f0


def _feature_frames(raw, first: int, F0: np.ndarray, features, full_scale: float, usable: np.ndarray,
                    saturated: np.ndarray, threshold: float, corrupt: list, bar=None):
    """The feature maps of the usable frames, in order, corrupt frames left out.

    Yields ``(i, F)``: ``first`` with ``F0``, then every later frame of
    ``raw`` (frames ``first + 1`` on) that carries an image
    (:func:`pipeline.track.image.frame_quality`; ``usable`` and ``saturated``
    are filled in) and is not corrupt.  A frame garbled by a decoding or
    transfer error would otherwise be tracked like any other, and the strip,
    followed from frame to frame, lost from there on.

    Each frame is compared with the last frame kept
    (:func:`pipeline.track.image.departure`: the fraction of its pixels
    outside the range that frame shows around them, by more than
    ``threshold``).  A frame departing by more than ``CORRUPT_FRACTION``
    is held back; when, within ``CORRUPT_RUN_MAX`` frames, a frame comes
    back to the last one kept (departing by at most a quarter as much, or
    by less than ``CORRUPT_FRACTION``), the frames held back were corrupt:
    they are marked unusable and listed in ``corrupt`` as ``(i, departure)``.
    Otherwise the scene itself changed and they are kept.  Frames held back
    at the end of the recording are corrupt where they depart by more than
    ``CORRUPT_END`` times ``CORRUPT_FRACTION``.  Each frame is decoded once;
    at most ``CORRUPT_RUN_MAX`` feature maps are held at a time.
    """
    yield first, F0
    ref = LocalRange.of(F0)
    held: list[tuple[int, np.ndarray, float]] = []

    def drop_held():
        for i, _, d in held:
            usable[i] = False
            corrupt.append((i, d))
        held.clear()

    for i, img in enumerate(raw, start=first + 1):
        if bar is not None:
            bar.update(1)
        usable[i], saturated[i] = frame_quality(img, full_scale)
        if not usable[i]:
            continue
        F = features(img)
        del img
        d = departure(ref, F, threshold)
        if held and d <= max(CORRUPT_FRACTION, 0.25 * min(h[2] for h in held)):
            drop_held()           # back to the last frame kept: those held back were corrupt
            yield i, F
            ref = LocalRange.of(F)
            continue
        if held and len(held) >= CORRUPT_RUN_MAX:
            for k, Fk, _ in held:   # no way back: the scene changed, the frames are kept
                yield k, Fk
            ref = LocalRange.of(held[-1][1])
            held.clear()
            d = departure(ref, F, threshold)
        if d > CORRUPT_FRACTION or held:
            held.append((i, F, d))
            continue
        yield i, F
        ref = LocalRange.of(F)
    for k, Fk, d in held:
        if d > CORRUPT_END * CORRUPT_FRACTION:
            usable[k] = False
            corrupt.append((k, d))
        else:
            yield k, Fk


def _over_the_run(hinted: StripState | None, plain: StripState | None, thickness: float) -> StripState | None:
    """The rest line found with a known thickness, over the run of columns found without it where
    that is longer by more than 3 %.

    The search along the line the thickness places (half of it under the upper edge) judges each
    column on one sample of the strip's level: at 11 % noise a pixel (front light, noise 4 % of the
    range) the level test failed on 20-36 % of the columns and the run broke (columns 116-318 of
    42-342; the recording lost, 75 px).  The line found without the thickness, the strip's band, has
    the same upper edge: the line is placed ``thickness / 2`` under it, between that band's ends.
    """
    if hinted is None or plain is None or hinted.length >= 0.97 * plain.length or \
            not (REST_THICKNESS_RANGE[0] * thickness <= plain.thickness <= REST_THICKNESS_RANGE[1] * thickness):
        return hinted
    nodes = plain.nodes.copy()
    nodes[:, 1] += rows_across(nodes, 0.5 * (thickness - plain.thickness))
    return StripState(nodes=nodes, thickness=float(thickness), level=hinted.level, length=plain.length,
                      thickness_clean=False)


#: the strip at rest found as a dark line and as a step of the support's edge agree within these
#: (px: each end along the row, the centre's mean row); over the robustness grid's first frames
#: (3 noise draws, with and without the thickness) they agree within 0.8 and 0.27 px
SAME_REST_END_PX = 3.0
SAME_REST_ROW_PX = 0.5
#: a strip found only as the step of the support's edge is followed where its level (the fraction of
#: the light it blocks, backlit) is at least this: on a support blocking 62 % or 94 %, strips
#: blocking 56 % and more meet the targets flat and open (0.16-0.85 px worst frame), a strip blocking
#: 50 % is bent 6-93 px where the drop lands on it (paler than the drop and the support around it)
SHELF_MIN_LEVEL = 0.55


def _same_rest(a: StripState, b: StripState) -> bool:
    """Whether two rest lines found for the strip are the same (``SAME_REST_END_PX``, ``SAME_REST_ROW_PX``)."""
    return bool(abs(a.nodes[0, 0] - b.nodes[0, 0]) <= SAME_REST_END_PX
                and abs(a.nodes[-1, 0] - b.nodes[-1, 0]) <= SAME_REST_END_PX
                and abs(float(np.mean(a.nodes[:, 1])) - float(np.mean(b.nodes[:, 1]))) <= SAME_REST_ROW_PX)


def _strip_at_rest(F0: np.ndarray, hint: float | None, first: int, source: str, warnings: list
                   ) -> tuple[StripState, str]:
    """The strip at rest in the first frame's feature map, and how it was found.

    The dark line of :func:`pipeline.track.strip.measure_rest`, sought again
    with the known thickness ``hint`` (a shiny support's double band, a
    defocused strip), or without it over a mirror or a support seen beside
    the strip; then checked against the step of the support's upper edge
    (:func:`pipeline.track.strip.shelf_rest`), which overrules it where they
    disagree and finds a strip no darker than its support.  Warnings go to
    ``warnings``; returns ``(rest, "dark line" | "support step")``.

    Raises
    ------
    MeasurementError
        No strip (naming frame ``first``), the only line no strip of the
        known thickness, or a strip too pale against its support to follow.
    """
    rest = measure_rest(F0)
    # the tilt found there is not searched for again when the rest line is sought with a thickness;
    # the support's surface beside that band, where a mirror check needs it, is measured once
    tilt = None if rest is None else float(np.polyfit(rest.nodes[:, 0], rest.nodes[:, 1], 1)[0])
    measured_surface: list = []

    def surface():
        if not measured_surface:
            measured_surface.append(support_surface_beside(F0, rest))
        return measured_surface[0]

    if hint is not None:
        # the known thickness tells a strip on a shiny support from the double band
        # it makes with its reflection, and a defocused strip from its blur
        with_hint = measure_rest(F0, thickness_hint=hint, slope=tilt)
        if with_hint is None and rest is not None and not (REST_THICKNESS_RANGE[0] * hint <= rest.thickness
                                                            <= REST_THICKNESS_RANGE[1] * hint):
            # the only line found is no strip of the known thickness (the support's edge under a
            # strip blurred into it, a shadow): refused, rather than tracked as the strip
            raise MeasurementError(f"no strip found in frame {first}: the only long horizontal line is "
                                   f"{rest.thickness:.1f} px thick, where strip_thickness_mm gives {hint:.1f} px "
                                   f"(a strip blurred into its support?)", source)
        if with_hint is None and rest is not None and mirrored_thickness(F0, rest, surface()) is not None:
            # a dark mirror image over a support almost as dark: the search at the strip's centre
            # takes no column for a line; the strip is the known thickness above the surface
            with_hint = strip_over_mirror(F0, rest, hint, surface())
        rest = _over_the_run(with_hint, rest, hint) or rest
    elif rest is not None:
        # without the thickness: a shiny support's mirror image makes one band with the strip, twice
        # its thickness; the support's surface beside the strip, inside the band, tells them apart
        mirrored = mirrored_thickness(F0, rest, surface())
        with_mirror = None if mirrored is None else (measure_rest(F0, thickness_hint=mirrored, slope=tilt)
                                                     or strip_over_mirror(F0, rest, mirrored, surface()))
        if with_mirror is not None:
            warnings.append(f"the support mirrors the strip (a shiny support): the dark band at rest, "
                            f"{rest.thickness:.1f} px thick, is the strip over its reflection; the strip "
                            f"is taken as the {mirrored:.2f} px above the support's surface, which is "
                            f"measured beside the strip (give strip_thickness_mm to set it)")
            rest = with_mirror
        else:
            # the strip resting on a support seen beside it: the rest line from its upper edge and
            # the support's surface (a defocus moves the crossing between the strip's level and the
            # support's, the lower edge: 0.14 px low at a 1.2 px blur); the thickness the edges
            # show (the blurred width) is kept for the edge search
            resting = resting_thickness(F0, rest)
            with_surface = None if resting is None else \
                _over_the_run(measure_rest(F0, thickness_hint=resting, slope=tilt), rest, resting)
            if with_surface is not None:
                with_surface.thickness = rest.thickness
                rest = with_surface
    # a strip lying on a support seen beside it is also the step of the support's upper edge over
    # its columns: a second look, which finds a strip no darker than its support (no dark line of
    # its own) and overrules a line that disagrees with it
    shelf = shelf_rest(F0, hint)
    found_as = "dark line"
    pale = None
    if shelf is not None and shelf.level < SHELF_MIN_LEVEL:
        pale, shelf = shelf, None   # too pale to be followed where the drop lands on it
    if shelf is not None and (rest is None or not _same_rest(rest, shelf)):
        what = ("no darker than the support under it" if rest is None else
                f"not where the dark line found ({rest.nodes[0, 0]:.0f}-{rest.nodes[-1, 0]:.0f}, row "
                f"{np.mean(rest.nodes[:, 1]):.1f}) lies")
        warnings.append(f"the strip at rest is {what}: found as the {shelf.thickness:.1f} px step of the "
                        f"support's upper edge over columns {shelf.nodes[0, 0]:.0f}-{shelf.nodes[-1, 0]:.0f}"
                        + ("" if hint is not None else " (give strip_thickness_mm to check it)"))
        rest = shelf
        found_as = "support step"
    if rest is None and pale is not None:
        raise MeasurementError(f"no strip found in frame {first} that can be followed: the only trace of one "
                               f"is a {pale.thickness:.1f} px step of the support's upper edge over columns "
                               f"{pale.nodes[0, 0]:.0f}-{pale.nodes[-1, 0]:.0f}, a strip paler than the support "
                               f"under it (it blocks {100 * pale.level:.0f} % of the light; under "
                               f"{100 * SHELF_MIN_LEVEL:.0f} % it is lost where the drop lands)", source)
    if rest is None:
        raise MeasurementError(f"no strip found in frame {first} (no long horizontal line of contrast, and no "
                               f"step of the support's upper edge)", source)
    return rest, found_as


def _thickness_hint(strip_thickness_mm: float | None, mm_per_px: float | None) -> float | None:
    """The strip's thickness in px from the metadata (h / mm_per_px), or None.

    Without a given scale there is no hint: h / L times the length measured in
    the first frame was tried, and on blurred frames it made the rest line
    worse (0.19 -> 0.81 px on the benchmark's defocused no-scale recording).
    """
    if not strip_thickness_mm or strip_thickness_mm <= 0 or not mm_per_px:
        return None
    return float(strip_thickness_mm) / float(mm_per_px)


def _data_full_scale(rec, n: int) -> float | None:
    """``2**b - 1`` for the smallest b of 8, 10, 12, 14 holding every value of 5 frames spread through
    the recording (None: none of them, or no frame readable)."""
    mx = -1
    if n <= 0:
        return None
    for i in sorted({int(round(x)) for x in np.linspace(0, n - 1, 5)}):
        try:
            mx = max(mx, int(np.asarray(rec.get_frame(i)).max()))
        except Exception:  # an unreadable frame is reported by the tracking pass itself
            continue
    if mx <= 0:
        return None
    for bits in (8, 10, 12, 14):
        if mx <= (1 << bits) - 1:
            return float((1 << bits) - 1)
    return None


def _full_scale(frame: np.ndarray) -> float:
    if frame.dtype == np.uint8:
        return 255.0
    if np.issubdtype(frame.dtype, np.integer):
        mx = int(frame.max())
        bits = max(8, int(math.ceil(math.log2(mx + 1)))) if mx > 0 else 16
        return float((1 << bits) - 1)
    return 1.0


def track_frames(frames: Sequence[np.ndarray], fps: float, strip_length_mm: float | None,
                 mm_per_px: float | None = None, gravity_m_s2: float = 9.81,
                 liquid_density_kg_m3: float = 998.0, surface_tension_n_m: float = 0.072,
                 strip_thickness_mm: float | None = None,
                 full_scale: float | None = None, settings: TrackSettings = TrackSettings(),
                 source: str = "frames", progress: bool = False, warnings: list | None = None,
                 intensity_gamma: float | None = None) -> TrackResult:
    """Track a drop impact in a sequence of frames.

    Parameters
    ----------
    frames : sequence of ndarray, each shape (H, W), uint8/uint16/float
        The recording, gravity pointing down the image.
    fps : float
        Frames per second.
    strip_length_mm : float or None
        Known strip length L (needed when ``mm_per_px`` is None).
    mm_per_px : float, optional
        Scale; None: derived from L and the flat strip in the first frame.
    gravity_m_s2, liquid_density_kg_m3, surface_tension_n_m : float
        Physical constants (the ballistic fit, the Weber number).
    strip_thickness_mm : float, optional
        Known thickness h (reported beside the measured one; the tracker
        uses the measured apparent thickness).
    full_scale : float, optional
        Largest raw value; default from the dtype.
    settings : TrackSettings
    source : str
        Name of the recording, used in messages.
    progress : bool
        Show a "frames tracked" progress bar.
    warnings : list of str, optional
        Warnings collected before (reading, metadata).
    intensity_gamma : float, optional
        The recording's tone curve (stored = linear ** gamma on values
        scaled to the full range, e.g. 0.45 for an sRGB-like export): the
        frames are linearised before measuring.  The edges are half-way
        crossings of intensity, so a non-linear recording biases them: at
        gamma 0.45, R by -0.6 % (-1.5 % defocused) and spreading by -0.9 %.
        None: linear (raw MRAW/CINE are).

    Returns
    -------
    TrackResult
    """
    return _track(_ListFrames(frames), fps=fps, strip_length_mm=strip_length_mm, mm_per_px=mm_per_px,
                  gravity_m_s2=gravity_m_s2, liquid_density_kg_m3=liquid_density_kg_m3,
                  surface_tension_n_m=surface_tension_n_m, strip_thickness_mm=strip_thickness_mm,
                  full_scale=full_scale, settings=settings, source=source, progress=progress, warnings=warnings,
                  intensity_gamma=intensity_gamma)


def _track(frames, fps: float, strip_length_mm: float | None, mm_per_px: float | None, gravity_m_s2: float,
           liquid_density_kg_m3: float, surface_tension_n_m: float, strip_thickness_mm: float | None,
           full_scale: float | None, settings: TrackSettings, source: str, progress: bool,
           warnings: list | None, intensity_gamma: float | None = None) -> TrackResult:
    """The tracker on a frame source read in two sequential passes (see :func:`track_frames`).

    ``frames`` has ``len()`` and ``iter_frames(start, stop)``: a first pass
    reads up to the first usable frame (background, strip at rest), the second
    reads every later frame once.  Only per-frame measurements are kept.
    """
    warnings = list(warnings or [])
    n = len(frames)
    if n == 0:
        raise InputError("the recording has no frames", source)
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps must be positive, got {fps!r}", source)
    if n == 1:
        raise MeasurementError("a single frame: the drop's motion cannot be measured (need frames before "
                               "and after impact)", source)
    if mm_per_px is None and not strip_length_mm:
        raise ParameterError("neither mm_per_px nor strip_length_mm is given: no scale", source)
    check_intensity_gamma(intensity_gamma, source)
    s = settings

    # ---------------------------------------------------------------- set-up
    # first pass: up to the first usable frame
    usable = np.zeros(n, bool)
    saturated = np.zeros(n)
    first = None
    f0 = None
    for i, img in enumerate(frames.iter_frames(0, n)):
        if full_scale is None:
            full_scale = _full_scale(img)
        ok, sat = frame_quality(img, full_scale)
        usable[i], saturated[i] = ok, sat
        if ok:
            first, f0 = i, img
            break
    if first is None:
        raise MeasurementError(f"all {n} frames are blank (all black, saturated or uniform)", source)
    if first > 0:
        warnings.append(f"frames 0-{first - 1} are blank; tracking starts at frame {first}")
    corrupt: list[tuple[int, float]] = []
    first, f0 = _first_sound(frames, first, f0, n, full_scale, usable, saturated, corrupt)
    quality_at = len(warnings)   # the warnings on the later frames' quality go here, after the pass

    # an information bar burnt into the frames (top or bottom rows of one value, text on it) is left out:
    # every frame is cropped to the rows below and above it (origin_px stays in the full frame's rows)
    top, bot = overlay_bands(f0, full_scale)
    if top or bot:
        where = " and ".join(x for x in (f"rows 0-{top - 1} at the top" if top else "",
                                        f"the {bot} bottom rows" if bot else "") if x)
        warnings.append(f"an overlay bar ({where}: black or white over most of each row, as a camera's "
                        f"burnt-in information) is left out of the measurement")
    # sensor defects: single hot or dead pixels, found in the first usable frame, repaired in every frame
    stuck = StuckPixels(f0[top:f0.shape[0] - bot], full_scale)
    if len(stuck):
        warnings.append(f"{len(stuck)} stuck pixel(s) (a single pixel brighter or darker than all 8 neighbours, "
                        f"first at row {int(stuck.rows[0])}, column {int(stuck.cols[0])}) replaced by their "
                        f"neighbours' median in every frame")
    if stuck.line_cols.size:
        warnings.append(f"{stuck.line_cols.size} stuck sensor column(s) (a column one pixel wide departing from "
                        f"both its neighbours over the frame's height; first: column {int(stuck.line_cols[0])}) "
                        f"replaced by the mean of their neighbours in every frame")
    lin = None if intensity_gamma in (None, 1.0) else Linearizer(full_scale, intensity_gamma)

    def prepare(img):
        """A raw frame cropped to the image, its stuck pixels repaired, linearised."""
        img = stuck(img[top:img.shape[0] - bot])
        return img if lin is None else lin(img)

    f0 = prepare(f0)
    norm = make_normalizer(f0, full_scale, feature_px=0.6 * min(f0.shape))
    F0 = norm(f0)
    H, W = F0.shape
    hint = _thickness_hint(strip_thickness_mm, mm_per_px)
    rest, found_as = _strip_at_rest(F0, hint, first, source, warnings)
    half = 0.5 * rest.thickness
    # noise of the feature map, from pixel-to-pixel differences of the first frame
    noise = pixel_noise(F0)
    # the support's line: the straight rest line (an end curled up off the support is followed below)
    a_line, b_line = np.polyfit(rest.nodes[:, 0], rest.nodes[:, 1], 1)
    rest, curled = extend_rest_ends(F0, rest)
    for side, k in zip(("left", "right"), curled):
        if k:
            end = rest.nodes[0] if side == "left" else rest.nodes[-1]
            warnings.append(f"the strip's {side} end is lifted off the support at rest: followed {k} px beyond the "
                            f"straight part, its tip {a_line * end[0] + b_line - end[1]:.1f} px above the support's line")

    def face_row(x: float) -> float:
        return a_line * x + b_line - half

    cols = np.arange(W)
    rows = np.arange(H)[:, None]
    blocked = rows >= (a_line * cols + b_line - half - 1.0)[None, :]
    allowed = ~blocked
    L_px0 = rest.length
    if mm_per_px is None:
        mm_per_px = float(strip_length_mm) / L_px0
        warnings.append(f"mm_per_px not given: derived from strip_length_mm = {strip_length_mm:g} mm and the flat "
                        f"strip in frame {first} ({L_px0:.1f} px): {mm_per_px:.6g} mm/px")
    if not strip_length_mm:
        strip_length_mm = L_px0 * mm_per_px
        warnings.append(f"strip_length_mm not given: measured {strip_length_mm:.4g} mm in frame {first}")
    L_mm = float(strip_length_mm)
    L_exp_px = L_mm / mm_per_px
    x00, y00 = rest.nodes[0]
    if rest.nodes[0, 0] < 2 or rest.nodes[-1, 0] > W - 3:
        warnings.append("a strip end is out of view in the first frame: the length and the scale are unreliable")

    # node count: spacing in px
    m_nodes = max(16, int(round(rest.length / s.node_spacing_px)) + 1)
    state = StripState(nodes=resample(rest.nodes, m_nodes), thickness=rest.thickness, level=rest.level,
                       length=rest.length, thickness_clean=rest.thickness_clean, rest_length=L_exp_px)
    g_px = gravity_m_s2 * 1000.0 / mm_per_px / fps ** 2  # px / frame^2, down the image

    # ---------------------------------------------------------------- per frame
    rec_phase = ["bad"] * n
    circ: list[Circle | None] = [None] * n
    cont = [None] * n
    strip_nodes: list[np.ndarray | None] = [None] * n
    strip_len = np.full(n, np.nan)
    strip_obs = np.full(n, np.nan)
    strip_meas: list[np.ndarray | None] = [None] * n
    rim = None
    liquid_body = None
    prev_nodes = prev2_nodes = None
    falling_t: list[int] = []
    t_imp_pred = None
    r_est = None
    contact_started = False
    s_strip = s   # the strip's settings (its search widened for a fast drop after impact)
    s_mid = None
    prev_contacts = prev2_contacts = None
    contact_frame = None   # the frame of prev_contacts
    n_contact = 0
    hold = ContactHold()
    seed = None
    clipped_frames = []
    lost_strip = []
    bar = progress_bar(total=n, desc="frames tracked", unit="frame") if progress else None
    try:
        if bar is not None:
            bar.update(first + 1)
        del f0
        stream = _feature_frames(frames.iter_frames(first + 1, n), first, F0,
                                 lambda img: norm(prepare(img)), full_scale, usable, saturated,
                                 max(CORRUPT_CONTRAST * rest.level, CORRUPT_NOISE * noise), corrupt, bar)
        for i, F in stream:
            # --- strip (predicted with the last motion)
            # how far the liquid may have spread beyond the last contact lines: their last outward move
            spreading = (0.0, 0.0) if prev_contacts is None or prev2_contacts is None else \
                (max(0.0, prev2_contacts[0] - prev_contacts[0]), max(0.0, prev_contacts[1] - prev2_contacts[1]))
            new = _track_strip(F, state, prev_nodes if contact_started else None, s_strip, prev_contacts,
                               (a_line, b_line + 0.05), noise,
                               drop_hides=rim is not None and rim >= DROP_HIDES_STRIP * state.level,
                               dim_body=liquid_body is not None,
                               spreading=spreading, prev2_nodes=prev2_nodes if contact_started else None)
            lost = new.observed < 0.3
            if lost:
                lost_strip.append(i)
                new = state  # keep the last good centreline
            prev2_nodes, prev_nodes = prev_nodes, state.nodes
            # the contact lines' last positions carried onto a chain cut where it doubled back
            reprojected = False
            if new.cut_back and prev_contacts is not None and not lost:
                # a stretch where the chain doubled back was cut: the arc lengths beyond it moved, so
                # the last contact lines are placed on the new chain again (their points on the last
                # one, projected) and their motion restarts
                pts = np.column_stack([np.interp(prev_contacts, arc_length(state.nodes), state.nodes[:, c])
                                       for c in range(2)])
                sp, _ = project(pts, new.nodes)
                prev_contacts, prev2_contacts = (float(sp[0]), float(sp[1])), None
                reprojected = True
                s_mid = 0.5 * (prev_contacts[0] + prev_contacts[1])
            state = new
            strip_nodes[i] = state.nodes.copy()
            strip_meas[i] = np.zeros(len(state.nodes), bool) if lost else state.measured
            strip_len[i] = state.length
            strip_obs[i] = state.observed
            # --- drop
            if not contact_started:
                guess = None
                if circ_last := (circ[falling_t[-1]] if falling_t else None):
                    dt = i - falling_t[-1]
                    vy = 0.0
                    if len(falling_t) >= 2:
                        c2 = circ[falling_t[-2]]
                        vy = (circ_last.y - c2.y) / (falling_t[-1] - falling_t[-2])
                    guess = (circ_last.x, circ_last.y + vy * dt + 0.5 * g_px * dt * dt, circ_last.r)
                if guess is None:
                    guess = rough_drop(F, allowed)
                if guess is None:
                    rec_phase[i] = "no_drop"
                    continue
                dim = liquid_body is not None
                c = fit_drop(F, guess, s.n_rays, s.ray_step_px, s.circle_iterations, s.outlier_sigma,
                             blocked, rim, dim)
                if c is None and falling_t:
                    g2 = rough_drop(F, allowed)
                    if g2 is not None:
                        c = fit_drop(F, g2, s.n_rays, s.ray_step_px, s.circle_iterations, s.outlier_sigma,
                                     blocked, rim, dim)
                gap = face_row(c.x) - (c.y + c.r) if c is not None else np.nan
                is_contact = False
                if t_imp_pred is not None and i > t_imp_pred:
                    is_contact = True
                elif c is not None and gap < -1.0 and len(falling_t) >= 1:
                    is_contact = True
                elif c is None and falling_t:
                    is_contact = True
                if not is_contact:
                    if c is None:
                        rec_phase[i] = "no_drop"
                        continue
                    if rim is None:
                        from pipeline.track.drop import ray_edges
                        _, _, _, rim, _ = ray_edges(F, c.x, c.y, c.r, s.n_rays, s.ray_step_px, blocked, None)
                        body = body_level(F, c)
                        # a bright rim round a dim body: the liquid is what lies above half the body's level
                        liquid_body = body if rim and np.isfinite(body) and body < DIM_BODY * rim else None
                        if liquid_body is not None:   # this frame's outline again, at its steepest points
                            c = fit_drop(F, (c.x, c.y, c.r), s.n_rays, s.ray_step_px, s.circle_iterations,
                                         s.outlier_sigma, blocked, rim, True) or c
                    circ[i] = c
                    rec_phase[i] = "falling"
                    if c.clipped:
                        clipped_frames.append(i)
                    if gap > 1.0:
                        falling_t.append(i)
                    # predicted impact from the clean frames so far
                    clean = [k for k in falling_t if not circ[k].clipped] or falling_t
                    if len(falling_t) >= 3:
                        r_est = float(np.median([circ[k].r for k in clean]))
                        fit = fit_ballistic(np.array(falling_t, float), np.array([circ[k].x for k in falling_t]),
                                            np.array([circ[k].y for k in falling_t]), g_px)
                        t_imp_pred = impact_instant(fit, r_est, face_row, float(falling_t[0]), float(n + 50))
                    continue
                contact_started = True
                # the strip's search reaches at least SEARCH_PER_SPEED times the drop's last move a frame:
                # the arms and the contact lines move about as fast as the drop came in, and a fixed
                # search_px lost them at twice the grid's magnification (10 px a frame)
                if len(falling_t) >= 2:
                    c1, c2 = circ[falling_t[-1]], circ[falling_t[-2]]
                    step = math.hypot(c1.x - c2.x, c1.y - c2.y) / max(1, falling_t[-1] - falling_t[-2])
                    if SEARCH_PER_SPEED * step > s_strip.search_px:
                        s_strip = dataclasses.replace(s, search_px=SEARCH_PER_SPEED * step)
                xs_strip = state.nodes[:, 0]
                last_c = circ[falling_t[-1]] if falling_t else c
                if last_c is not None and not (xs_strip.min() - 0.5 * last_c.r <= last_c.x
                                               <= xs_strip.max() + 0.5 * last_c.r):
                    raise MeasurementError(f"the drop misses the strip: it comes down at column {last_c.x:.0f} px "
                                           f"(frame {i}), the strip spans columns {xs_strip.min():.0f}-"
                                           f"{xs_strip.max():.0f}", source)
                if len(falling_t) < 3:
                    raise MeasurementError(f"fewer than 3 frames before impact (impact near frame {i})", source)
                last = circ[falling_t[-1]]
                r_est = float(np.median([circ[k].r for k in falling_t]))
                sp, _ = project(np.array([[last.x, face_row(last.x)]]), state.nodes)
                s_mid = float(sp[0])
                seed = (last.x, min(last.y, face_row(last.x) - 0.5 * r_est))
            # --- contact phase
            rec_phase[i] = "contact"
            vel_c = contact_velocity(prev_contacts, prev2_contacts)
            face_half = _face_half(hint, state)
            cr = measure_contacts(F, state.nodes, face_half, rim if rim else 0.8, s_mid, seed, r_est,
                                  s.contact_offsets_px, s.outlier_sigma, prev_contacts, velocity=vel_c,
                                  held=any(hold.held), measured=state.measured, body_level=liquid_body,
                                  strip_level=state.level)
            n_contact += 1
            if cr is None:
                continue
            # the prediction of each side as the hold makes it (a side held last frame: without motion)
            pred_c = None if prev_contacts is None else tuple(
                prev_contacts[k] + (0.0 if vel_c is None or hold.held[k] else vel_c[k]) for k in range(2))
            # no jump is held against contact lines carried onto a chain cut this frame: the cut moved
            # the arc lengths by up to a few px, the chain's end restored by the end search (5000
            # frames/s, wrapping fold: the measured lines, within 1.5 px of the truth, held 9 px off
            # against the carried ones for 6 frames)
            (cr.s_left, cr.s_right), released = hold.apply(
                (cr.s_left, cr.s_right), cr.agree, prev_contacts, vel_c,
                None if n_contact <= 3 or reprojected else jump_limits(prev_contacts, prev2_contacts, r_est))
            if released:
                prev_contacts = None   # the motion prediction restarts from the released measurement
            elif cr.circle is not None and prev_contacts is not None and n_contact > 3 and contact_frame == i - 1:
                # a crossing at a grazing angle does not locate the contact line: weighed against the
                # prediction (crossing_slope, fuse_with_prediction); only a prediction from the frame
                # before (after frames without contact lines it is stale)
                fused = []
                for k, sk in enumerate((cr.s_left, cr.s_right)):
                    last = 0.0 if prev2_contacts is None else abs(prev_contacts[k] - prev2_contacts[k])
                    slope = crossing_slope(cr.circle, state.nodes, face_half, sk)
                    fused.append(fuse_with_prediction(sk, pred_c[k], slope, max(PREDICTION_SIGMA_PX, last)))
                cr.s_left, cr.s_right = fused
            cont[i] = cr
            s_mid = 0.5 * (cr.s_left + cr.s_right)
            # after a cut the last lines were carried onto the new chain by projection, which is off by
            # the arm's own motion along it (a fast fold: 8 px at 5000 frames/s): no motion is taken from
            # them (their spurious 5 px a frame carried the next prediction onto the wrong crossings)
            prev2_contacts = None if reprojected else prev_contacts
            prev_contacts = (cr.s_left, cr.s_right)
            contact_frame = i
            if cr.seed is not None:
                seed = cr.seed
    finally:
        if bar is not None:
            bar.close()
    quality_warn = []
    n_sat = int(np.count_nonzero(saturated > 0.01))
    if n_sat:
        worst = int(np.argmax(saturated))
        quality_warn.append(f"{n_sat} frame(s) have more than 1 % saturated pixels (worst: frame {worst}, "
                            f"{100 * saturated[worst]:.1f} %)")
    corrupt_frames = {k for k, _ in corrupt}
    bad = [i for i in range(first, n) if not usable[i] and i not in corrupt_frames]
    if bad:
        quality_warn.append(f"{len(bad)} blank or unusable frame(s) skipped (first: frame {bad[0]})")
    if corrupt:
        k0, d0 = corrupt[0]
        quality_warn.append(f"{len(corrupt)} corrupt frame(s) skipped (first: frame {k0}, where "
                            f"{100 * d0:.0f} % of the image departs from the frames around it, which agree: a "
                            f"decoding or transfer error); frames: {', '.join(str(k) for k, _ in corrupt[:20])}"
                            f"{' ...' if len(corrupt) > 20 else ''}")
    warnings[quality_at:quality_at] = quality_warn

    # ---------------------------------------------------------------- drop summary
    if not any(c is not None for c in circ):
        raise MeasurementError(f"no drop found in any of the {n} frames", source)
    if not contact_started:
        if len(falling_t) >= 3 and t_imp_pred is not None:
            raise MeasurementError(f"the drop does not reach the strip before the last frame ({n - 1}); "
                                   f"the recording ends too early (impact predicted near frame {t_imp_pred:.1f})",
                                   source)
        raise MeasurementError("the drop never meets the strip (it misses it, or the recording ends before "
                               f"impact; last drop seen in frame {max(falling_t) if falling_t else 'none'})",
                               source)
    good = [k for k in falling_t if not circ[k].clipped]
    # the trajectory from whole circles where there are enough of them
    ft = np.array(good if len(good) >= 4 else falling_t)
    if len(good) < 3:
        good = list(falling_t)
        if clipped_frames:
            warnings.append(f"the drop is partly out of view in {len(clipped_frames)} frame(s) "
                            f"(first: {clipped_frames[0]}); its radius uses them")
    elif clipped_frames:
        warnings.append(f"the drop is partly out of view in {len(clipped_frames)} frame(s) "
                        f"(first: {clipped_frames[0]}); left out of the radius")
    radii = np.array([circ[k].r for k in good])
    med = np.median(radii)
    mad = 1.4826 * np.median(np.abs(radii - med)) + 1e-9
    sel = np.abs(radii - med) <= 3 * mad + 0.01
    R_px = float(radii[sel].mean())
    xs = np.array([circ[k].x for k in ft])
    ys = np.array([circ[k].y for k in ft])
    fit = fit_ballistic(ft.astype(float), xs, ys, g_px)
    fit_free = fit_ballistic(ft.astype(float), xs, ys, None) if ft.size >= 5 else None
    t_imp = impact_instant(fit, R_px, face_row, float(ft[0]), float(n + 50))
    if t_imp is None:
        raise MeasurementError("the fitted trajectory never reaches the strip", source)
    vy = float(fit.vy(t_imp))
    speed_px = math.hypot(vy, fit.u)
    to_m_s = mm_per_px * fps / 1000.0
    U = speed_px * to_m_s
    R_mm = R_px * mm_per_px
    weber = liquid_density_kg_m3 * U ** 2 * (R_mm / 1000.0) / surface_tension_n_m

    x00, y00 = _rest_origin(strip_nodes, first, t_imp, rest.nodes)

    # ---------------------------------------------------------------- tables
    times = np.arange(n) / fps
    out_rows = []
    sl = np.full(n, np.nan)
    sr = np.full(n, np.nan)
    for i in range(n):
        c = circ[i]
        row = {"frame": i, "time_s": times[i], "phase": rec_phase[i], "drop_x_mm": np.nan, "drop_z_mm": np.nan,
               "drop_radius_mm": np.nan, "contact_left_mm": np.nan, "contact_right_mm": np.nan,
               "spreading_mm": np.nan}
        if c is not None and rec_phase[i] == "falling":
            row.update(drop_x_mm=(c.x - x00) * mm_per_px, drop_z_mm=-(c.y - y00) * mm_per_px,
                       drop_radius_mm=c.r * mm_per_px)
        cr = cont[i]
        if cr is not None and i > t_imp:
            scale = L_mm / strip_len[i]
            sl[i], sr[i] = cr.s_left * scale, cr.s_right * scale
            row.update(contact_left_mm=sl[i], contact_right_mm=sr[i], spreading_mm=sr[i] - sl[i])
            if cr.centroid is not None:
                row.update(drop_x_mm=(cr.centroid[0] - x00) * mm_per_px, drop_z_mm=-(cr.centroid[1] - y00) * mm_per_px)
        row["strip_length_px"] = strip_len[i]
        row["strip_observed"] = strip_obs[i]
        out_rows.append(row)
    frames_df = pd.DataFrame(out_rows)
    # frames after impact without contact lines (their spreading left empty): said, not silent
    no_contact = [i for i in range(first, n) if i > t_imp and usable[i] and not np.isfinite(sl[i])]
    if no_contact:
        warnings.append(f"no contact lines found in {len(no_contact)} frame(s) after impact (first: frame "
                        f"{no_contact[0]}; frames: {', '.join(str(k) for k in no_contact[:20])}"
                        f"{' ...' if len(no_contact) > 20 else ''}): contact_left_mm, contact_right_mm and "
                        f"spreading_mm are empty there")
    # contact frames between the predicted and the fitted impact
    delta = sr - sl
    wet = np.isfinite(delta)
    if not wet.any():
        raise MeasurementError(f"the drop reaches the strip near frame {t_imp:.1f} but no contact line was found",
                               source)
    k_max, d_max = _first_maximum(delta, s.smooth_spreading)
    s_c = 0.5 * (sl[k_max] + sr[k_max])

    # centreline table (length held to L)
    n_out = m_nodes if s.output_spacing_mm is None else max(2, int(round(L_mm / s.output_spacing_mm)) + 1)
    s_out = np.linspace(0.0, 1.0, n_out)
    tracked = [i for i in range(n) if strip_nodes[i] is not None]
    rows = len(tracked) * n_out
    col_f, col_s = np.empty(rows, np.int32), np.empty(rows)
    col_x, col_z, col_o = np.empty(rows), np.empty(rows), np.empty(rows, np.int8)
    for j, i in enumerate(tracked):
        nodes = strip_nodes[i]
        u = arc_length(nodes)
        u = u / u[-1]
        sl = slice(j * n_out, (j + 1) * n_out)
        col_f[sl] = i
        col_s[sl] = s_out * L_mm
        col_x[sl] = (np.interp(s_out, u, nodes[:, 0]) - x00) * mm_per_px
        col_z[sl] = -(np.interp(s_out, u, nodes[:, 1]) - y00) * mm_per_px
        meas = strip_meas[i]
        col_o[sl] = 1 if meas is None else np.interp(s_out, u, meas.astype(float)) >= 0.5
    centerline_df = pd.DataFrame({"frame": col_f, "s_mm": col_s, "x_mm": col_x, "z_mm": col_z, "observed": col_o},
                                 copy=False)

    # stretch
    stretch = strip_len * mm_per_px / L_mm - 1.0
    st_ok = np.isfinite(stretch)
    stretch_med = float(np.median(stretch[st_ok]))
    stretch_max = float(np.max(np.abs(stretch[st_ok])))
    if stretch_max > 0.02:
        k = int(np.nanargmax(np.abs(stretch)))
        warnings.append(f"the measured strip length departs from L by up to {100 * stretch_max:.1f} % "
                        f"(frame {k}); the output is scaled to L")
    if lost_strip:
        warnings.append(f"the strip could not be followed in {len(lost_strip)} frame(s) (first: {lost_strip[0]}); "
                        "the previous centreline was kept there")
    ends_out = [i for i in range(n) if strip_nodes[i] is not None and (
        strip_nodes[i][:, 0].min() < 1.5 or strip_nodes[i][:, 0].max() > W - 2.5 or
        strip_nodes[i][:, 1].min() < 1.5 or strip_nodes[i][:, 1].max() > H - 2.5)]
    if ends_out:
        warnings.append(f"a strip end is out of view in {len(ends_out)} frame(s) (first: {ends_out[0]})")
    inferred = np.array([np.nan if m_ is None else 1.0 - float(np.mean(m_)) for m_ in strip_meas])
    inf_max = float(np.nanmax(inferred)) if np.isfinite(inferred).any() else 0.0
    many = np.flatnonzero(inferred > INFERRED_WARN)
    if many.size > INFERRED_WARN_FRAMES:
        warnings.append(f"the strip is not seen over more than {100 * INFERRED_WARN:.0f} % of its length in "
                        f"{many.size} frames (first: {many[0]}; up to {100 * inf_max:.0f} % in frame "
                        f"{int(np.nanargmax(inferred))}): there it is inferred from its neighbours and from "
                        f"earlier frames (hidden in the drop's silhouette, or on a support as dark as it); "
                        f"observed = 0 in centerline.csv")

    # final state
    final_state, enc, angle = _final_state(cont, strip_nodes, s.final_frames, R_px)
    summary = {
        "drop_radius_mm": R_mm,
        "impact_velocity_m_s": U,
        "impact_time_s": t_imp / fps,
        "impact_frame": t_imp,
        "weber": weber,
        "spreading_max_mm": d_max,
        "impact_position_mm": s_c,
        "final_state": final_state,
        "encapsulation": enc,
        "mm_per_px": mm_per_px,
        "origin_px": [float(x00), float(y00 + top)],
        "image_axes": "origin_px = (column, row) of the strip's left end in the first frame, pixel centres at "
                      "integers, rows down; x_mm = (column - origin_px[0]) * mm_per_px, "
                      "z_mm = -(row - origin_px[1]) * mm_per_px",
        "warnings": warnings,
        "source": source,
        "n_frames": n,
        "fps": fps,
        "mm_per_px_derived": any(w.startswith("mm_per_px not given") for w in warnings),
        "spreading_max_frame": int(k_max),
        "gravity_fit_m_s2": (fit_free.g * mm_per_px * fps ** 2 / 1000.0) if fit_free is not None else None,
        "trajectory_rms_px": fit.rms,
        "frames_before_impact": int(ft.size),
        "strip_thickness_px": state.thickness,
        "strip_thickness_given_px": (strip_thickness_mm / mm_per_px) if strip_thickness_mm else None,
        "strip_stretch_median": stretch_med,
        "strip_stretch_max": stretch_max,
        "strip_inferred_max": inf_max,
        # the strip at rest against the image rows (a tilted camera or support), positive when its
        # right end is higher; the drop's fall (the fitted trajectory) is what gives gravity's direction
        "strip_rest_angle_deg": float(np.degrees(np.arctan(-a_line))),
        "encapsulation_angle_deg": angle,
        "polarity": "bright-on-dark" if norm.invert else "dark-on-bright",
        # the tone curve undone before measuring (None: the recording taken as linear)
        "intensity_gamma": None if intensity_gamma in (None, 1.0) else float(intensity_gamma),
        "stuck_pixels": len(stuck),
        # how the strip at rest was found: its own dark line, or the step of the support's edge
        "strip_rest_found_as": found_as,
        # frames skipped as corrupt (a decoding or transfer error), in order
        "corrupt_frames": sorted(int(k) for k, _ in corrupt),
    }
    return TrackResult(summary=summary, frames=frames_df, centerline=centerline_df)


#: the origin is averaged over the frames before impact whose left end lies within this many px of
#: their median (the strip at rest), where they are half of them or more, the first frame among them
ORIGIN_REST_PX = 1.0
#: ... the frames ending this many frames before the impact instant (the drop's shadow and the
#: first touch leave the ends where they were, but a strip lifted by the landing drop does not)
ORIGIN_BEFORE_IMPACT = 1.0


def _rest_origin(strip_nodes: list, first: int, t_imp: float, rest: np.ndarray) -> tuple[float, float]:
    """The strip's left end in the first frame, px, along the strip averaged over the frames at rest.

    The origin of every output coordinate is the left end in the first
    frame.  Across the strip, the line fitted to the whole strip at rest
    (``rest``, the first frame's) fixes it well; along the strip only the
    end itself shows where it lies, and one frame's end carries that frame's
    noise into every frame's coordinates (front light with noise 4 %: the
    first frame's end 0.34 px out along the strip, and the whole centreline
    0.34 px off in every frame).  Before impact the strip lies at rest, so
    its left end is the same point in every frame up to the impact: the
    first frame's end is moved along the strip by the mean of the ends' offsets
    along it over the frames whose ends lie together (within
    ``ORIGIN_REST_PX`` of their median).  Where those are fewer than half
    the frames, or the first frame's end is not among them (the strip moving
    before impact), the first frame's end is kept.
    """
    end = (float(rest[0, 0]), float(rest[0, 1]))
    last = int(np.floor(t_imp - ORIGIN_BEFORE_IMPACT))
    idx = [i for i in range(first, min(last, len(strip_nodes) - 1) + 1) if strip_nodes[i] is not None]
    if len(idx) < 3 or idx[0] != first:
        return end
    ends = np.array([strip_nodes[i][0] for i in idx])
    med = np.median(ends, axis=0)
    dev = np.hypot(*(ends - med).T)
    keep = dev <= ORIGIN_REST_PX
    if not keep[0] or keep.sum() < max(3, 0.5 * keep.size):
        return end
    t = rest[-1] - rest[0]
    t = t / np.hypot(*t)
    along = float(np.mean((ends[keep] - rest[0]) @ t))
    return end[0] + along * float(t[0]), end[1] + along * float(t[1])


def _track_strip(F: np.ndarray, state: StripState, prev_nodes: np.ndarray | None, s: TrackSettings,
                 wet, floor, noise, drop_hides: bool = False, spreading: tuple = (0.0, 0.0),
                 prev2_nodes: np.ndarray | None = None, dim_body: bool = False) -> StripState:
    """The strip in a new frame (:func:`_follow_strip`), a lost dry end searched for afresh.

    After impact, a dry end with ``LOST_END_NODES`` or more interior nodes
    on the background was left behind by an arm whose motion changed faster
    than the prediction and the search window follow (a closing arm
    accelerating over the drop).  It is turned about the contact line to
    where the image shows a dark line of the strip's width
    (:func:`pipeline.track.strip.reacquire_end`) and the frame is tracked
    again from there; the new result is kept when it leaves at most half as
    many nodes of that end on the background and places nearly as much of
    the strip from the image (measured fraction within 0.05: the nodes with
    an edge that are not then carried or bridged; a lost end carried by
    continuity has its edges counted in ``observed`` all the same, which
    kept the lost closing arms of the 3 px strip, 2.1 px worst frame, where
    the turn found them).
    """
    new = _follow_strip(F, state, prev_nodes, s, wet, floor, noise, drop_hides, spreading, prev2_nodes,
                        dim_body=dim_body)
    if prev_nodes is None or wet is None:
        return new
    m = new.nodes.shape[0]
    s_nodes = even_spacing(new.length, m)
    spacing = new.length / max(m - 1, 1)
    tip = max(1, int(np.ceil(new.thickness / spacing)))
    sides = ((s_nodes < wet[0] - 2.0 - MENISCUS_PX), (s_nodes > wet[1] + 2.0 + MENISCUS_PX))

    def lost(st, side):   # the lost nodes of one dry end (beyond its contact line)
        return sum(lost_end_nodes(F, st, sides[side], tip))

    for side in (0, 1):
        n_lost = lost(new, side)
        if n_lost < LOST_END_NODES or not sides[side].any():
            continue
        pivot = int(np.argmin(np.abs(s_nodes - wet[side])))
        turned = reacquire_end(F, new.nodes, side, pivot, new.level, 0.5 * new.thickness,
                               REACQUIRE_WINDOWS * s.search_px, floor)
        if turned is None:
            continue
        pred = StripState(turned, new.thickness, new.level, new.length, thickness_clean=new.thickness_clean,
                          rest_length=new.rest_length, hidden_nodes=state.hidden_nodes)
        alt = update_strip(F, pred, s.search_px, s.strip_iterations, s.smooth_nodes, wet=wet, floor=floor,
                           noise=noise, previous=turned, drop_hides=drop_hides, spreading=spreading,
                           dim_body=dim_body)
        if lost(alt, side) <= 0.5 * n_lost and alt.measured_fraction >= new.measured_fraction - 0.05:
            new = alt
    return new


def _follow_strip(F: np.ndarray, state: StripState, prev_nodes: np.ndarray | None, s: TrackSettings,
                  wet, floor, noise, drop_hides: bool = False, spreading: tuple = (0.0, 0.0),
                  prev2_nodes: np.ndarray | None = None, dim_body: bool = False) -> StripState:
    """The strip in a new frame, predicted with its last motion (after impact).

    The prediction moves every node by its last motion, damped (x 0.8) and
    capped to half the normal search window.  Where the result shows a sign
    of a lost part (below) and the frame before the last is known
    (``prev2_nodes``), the frame is also tracked from the prediction with
    the last change of that motion added (constant acceleration), and that
    result is kept where it leaves fewer interior nodes off the strip
    (:func:`_off_strip`), or as many with its length nearer the rest length
    by more than 0.2 % while seeing as much of the strip (within 0.01), and
    it hides no more nodes.  The motion of a fold changes quickly against
    the frame interval at a low frame rate or a strong magnification: at
    6667 frames/s (the drop 7.5 px a frame, arm tips up to 24 px) the
    closing arms' tips, stopping within two frames, were carried 2.5 px
    further each, and one arm's tip crossed the 7 px between the arms
    onto the other (wrap and closing fold, 6-109 px worst frame on three
    noise draws; all now within the targets).  Not taken where the result
    shows no such sign: the change of the motion carries the nodes' noise
    twice over (tried in every frame, 10 points of the robustness grid's
    104 failed, flat strips among them).  Where the last motion was
    faster than that (a dry arm turning fast), no dry part of the result
    lies hidden inside the drop's silhouette and the result shows a sign of
    a lost part (a node off the strip, a fraction of nodes with an edge
    below the last frame's by more than 0.01, a length off the rest length
    by more than 0.5 %), the frame is also tracked from the prediction
    capped to twice the window: the larger step follows a
    fast arm, the smaller one does not overshoot where the strip passes into
    the drop's silhouette, which has no edge of the strip's to stop it.  Of
    the two, the one with fewer interior nodes off the strip (on the
    background, :func:`_off_strip`: both runs may see edges along the same
    share of the chain while one has bent an end off the strip; frontlit
    wrapping fold, frame 25: the small step's tip 6.8 px off with two nodes
    on the background, the large step's 1.0 px) is kept; equal: the larger
    step's when it sees more of the strip (fraction of nodes with an edge,
    by more than 0.01), its length is within 1 % of the rest length or
    nearer it than the smaller step's (a held length, an end lost, counting
    as 3 % off: :func:`_length_error`) and it hides at most one node, or
    when it sees as much (within 0.01) with its length nearer the rest
    length by more than ``LENGTH_GAIN`` (a short dry arm, 18 px, turning 8
    px a frame: the small step's tip bent across the arm and its end found
    short, 2.6 px and then 5 px, the chain 2 % short for the rest of the
    recording, while the larger step's length was within 0.4 %); also
    when it sees nearly as much (within 0.01) with its length so kept while
    the smaller step's was held (a fast wrapping arm blurred by its motion,
    defocus 1.5 px with exposure 0.8: the small step's tip 6.8 px short, the
    whole chain slid along itself, for two frames).
    """
    def run(cap, accel=None):
        pred = state
        capped = None
        if prev_nodes is not None:
            vel = state.nodes - prev_nodes
            if accel is not None:
                vel = vel + accel
            sp = np.hypot(vel[:, 0], vel[:, 1])
            capped = sp > cap * s.search_px
            vel = 0.8 * vel * np.minimum(1.0, cap * s.search_px / np.maximum(sp, 1e-9))[:, None]
            pred = StripState(state.nodes + vel, state.thickness, state.level, state.length,
                              thickness_clean=state.thickness_clean, rest_length=state.rest_length,
                              hidden_nodes=state.hidden_nodes, measured=state.measured)
        return update_strip(F, pred, s.search_px, s.strip_iterations if prev_nodes is not None else 1,
                            s.smooth_nodes, wet=wet, floor=floor, noise=noise, previous=state.nodes,
                            capped=capped, drop_hides=drop_hides, spreading=spreading, dim_body=dim_body)

    new = run(0.5)
    if prev_nodes is None:
        return new
    ref = state.rest_length or state.length
    off_new = _off_strip(F, new)

    def followed(st, off):   # no sign of a lost part
        return off == 0 and st.observed >= state.observed - 0.01 and _length_error(st, ref) <= 0.005

    if not followed(new, off_new) and prev2_nodes is not None and prev2_nodes.shape == prev_nodes.shape:
        accel = (state.nodes - prev_nodes) - (prev_nodes - prev2_nodes)
        acc = run(0.5, accel)
        off_acc = _off_strip(F, acc)
        if acc.hidden_nodes <= max(1, new.hidden_nodes) and (
                off_acc < off_new or (off_acc == off_new and _nearer_length(acc, new, ref))):
            new, off_new = acc, off_acc
    if new.hidden_nodes > 1 or np.max(np.hypot(*(state.nodes - prev_nodes).T)) <= 0.5 * s.search_px:
        return new
    if followed(new, off_new):
        return new   # no sign of a lost part: the small step followed
    alt = run(2.0)
    if alt.hidden_nodes > 1:
        return new
    off_alt = _off_strip(F, alt)
    if off_alt != off_new:
        return alt if off_alt < off_new else new
    len_ok = abs(alt.length / ref - 1.0) <= max(0.01, _length_error(new, ref))
    if new.held and not alt.held and len_ok and alt.observed >= new.observed - 0.01:
        return alt   # the small step lost an end (its length held), the larger one kept it, seeing as much
    if len_ok and alt.observed > new.observed + 0.01:
        return alt
    if _nearer_length(alt, new, ref):
        return alt   # as much seen, the length nearer the rest length (a short dry arm turning fast)
    return new


#: of two results of a frame with as many nodes off the strip, seeing as much of it, the one from the
#: prediction with the motion's last change or with the larger step (see _follow_strip) is kept where
#: its length is nearer the rest length by more than this (relative)
LENGTH_GAIN = 0.002


def _nearer_length(a: StripState, b: StripState, ref: float) -> bool:
    """Whether result ``a`` sees as much of the strip as ``b`` (within 0.01) with its length nearer the
    rest length ``ref`` by more than ``LENGTH_GAIN``."""
    return a.observed >= b.observed - 0.01 and _length_error(a, ref) + LENGTH_GAIN < _length_error(b, ref)


def _length_error(st: StripState, ref: float) -> float:
    """Relative departure of a tracked chain's measured length from ``ref``.

    A chain held to its length (``held``: it departed by more than 3 %, an
    end was lost) counts as departing by that much, not by the zero of the
    held length.
    """
    err = abs(st.length / ref - 1.0)
    return max(err, 0.03) if st.held else err


def _off_strip(F: np.ndarray, st: StripState) -> int:
    """Interior nodes of a tracked chain lying on the background, off the strip.

    The feature map is sampled at the nodes (the end nodes, on the half-way
    crossing of the tips, left out): a node below half the strip's level
    lies off the strip and the drop, i.e. the chain left the strip there (an
    end bent away from the arm it should follow).
    """
    v = sample(F, st.nodes[1:-1, 0], st.nodes[1:-1, 1], fill=0.0)
    return int(np.count_nonzero(v < 0.5 * st.level))


def _running_median(d: np.ndarray, half: int) -> np.ndarray:
    """Median of ``d[max(0, j - half):j + half + 1]`` for every j (the window cut at the ends): the
    NaN-padded sliding windows' nanmedian, in one call (a Python loop of np.median took ~14 ms a
    recording)."""
    k = d.size
    if k == 0:
        return np.empty(0)
    pad = np.full(k + 2 * half, np.nan)
    pad[half:half + k] = d
    return np.nanmedian(np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1), axis=1)


#: the value of Delta's first maximum: the parabola fitted to the raw values within this many frames
#: of the smoothed peak
PEAK_FIT_HALF = 3


def _face_half(hint: float | None, state: StripState) -> float:
    """Half the strip's thickness, px, where its wet face lies from the centreline: the known thickness's
    where given (the width the edges show is widened by blur), else the tracked width's."""
    return 0.5 * (hint if hint is not None else state.thickness)


def _first_maximum(delta: np.ndarray, window: int) -> tuple[int, float]:
    """First local maximum of the spreading Delta(t) (the fast inertial phase).

    Delta is smoothed by a running median of ``window`` frames to locate the
    peak: the first frame whose smoothed value is the largest within
    ``window`` frames on either side, unless Delta keeps rising afterwards by
    more than 0.2 % (a plateau creeping up); a Delta that only grows gives
    its largest value.  The peak's value is the largest, within
    ``PEAK_FIT_HALF`` frames, of the parabola through the raw values about
    it (a running median flattens a sharp peak), never above the largest raw
    value within two frames of it.
    Returns (frame index, value in the units of ``delta``).
    """
    idx = np.nonzero(np.isfinite(delta))[0]
    d = delta[idx]
    k = len(d)
    half = window // 2
    sm = _running_median(d, half)
    tol = 0.002 * np.nanmax(sm) if k else 0.0
    jpk = int(np.argmax(sm))
    for j in range(k):
        lo, hi = max(0, j - window), min(k, j + window + 1)
        if sm[j] >= sm[lo:hi].max():
            if hi < k and sm[hi:].max() > sm[j] + tol and sm[j + 1:hi].min() > sm[j] - tol:
                continue
            jpk = j
            break
    w_lo = max(0, jpk - 2)
    win = d[w_lo:jpk + 3]
    value = float(win.max()) if win.size else float(d[jpk])
    lo, hi = max(0, jpk - PEAK_FIT_HALF), min(k, jpk + PEAK_FIT_HALF + 1)
    if hi - lo >= 5:
        # the parabola through the raw values about the peak: its largest value in the window (the
        # largest raw values are biased up by the contact lines' jitter, by about their scatter)
        t = idx[lo:hi].astype(float) - idx[jpk]
        c2, c1, c0 = np.polyfit(t, d[lo:hi], 2)
        cand = [t[0], t[-1]]
        if c2 < 0 and t[0] < -0.5 * c1 / c2 < t[-1]:
            cand.append(-0.5 * c1 / c2)
        # never above the largest raw value near the peak: a parabola through a fast rise that stops
        # (a drop spreading over 2-3 frames, then still) overshoots it (the demo's Delta_max +4 %).
        # Capped at the mean of the two largest raw values instead, a sharp peak after a fast rise
        # (one frame at the top, then a slow recession) came out below it by half its last step
        value = min(float(max(np.polyval([c2, c1, c0], cand))), value)
    return int(idx[w_lo + int(np.argmax(win))]), value


def _liquid_centroid(wet: np.ndarray, circle: tuple | None,
                     area_px2: float) -> tuple[tuple | None, float]:
    """Centroid of the liquid region seen in a frame, image px.

    The region bounded by the wet part of the centreline (``wet``, from one
    contact line to the other) and the circle fitted to the free surface,
    closed along one of the circle's two arcs between the contact lines: the
    one whose region's area is nearer the drop's ``area_px2`` (the liquid's
    area is conserved in this side view; this picks the drop's side for a
    bulging free surface and the inner arc for a meniscus curving into the
    liquid, as between the arms of a strip wrapped around the drop).  Without
    a circle (too little free surface in view, e.g. a strip wrapped almost all
    round the drop): the region closed by the straight chord between the
    contact lines.  Returns (centroid, area of the region in px^2); (None,
    NaN) for a degenerate region.
    """
    def region(poly):
        c = polygon_centroid(poly)
        return (float(c[0]), float(c[1])), abs(shoelace(poly))

    if circle is None or not all(np.isfinite(circle)):
        if wet.shape[0] < 3:
            return None, float("nan")
        c, area = region(wet)
        return (c, area) if np.all(np.isfinite(c)) and area > 0 else (None, float("nan"))
    cx, cy, r = circle
    a1 = math.atan2(wet[0, 1] - cy, wet[0, 0] - cx)
    a2 = math.atan2(wet[-1, 1] - cy, wet[-1, 0] - cx)
    best = None
    for sweep in ((a1 - a2) % (2 * np.pi), -((a2 - a1) % (2 * np.pi))):   # x2 -> x1 counter-clockwise, clockwise
        n_arc = max(8, int(abs(sweep) * r / 2.0))
        ang = a2 + sweep * np.linspace(0.0, 1.0, n_arc + 1)[1:-1]
        arc = np.column_stack([cx + r * np.cos(ang), cy + r * np.sin(ang)])
        c, area = region(np.vstack([wet, arc]))
        if not np.all(np.isfinite(c)):
            continue
        if best is None or abs(area - area_px2) < abs(best[1] - area_px2):
            best = (c, area)
    return best if best is not None else (None, float("nan"))


def _final_state(cont, strip_nodes, n_last: int, radius_px: float) -> tuple[str, float, float]:
    """Open or encapsulated from the last frames with contact lines (see docs/track.md).

    The shared measure (:mod:`pipeline.geometry`): the angle swept by the wet
    part of the tracked centreline (between the tracked contact lines) around
    the centroid of the liquid region seen in the frame (:func:`_liquid_centroid`),
    over 2 pi, clipped to [0, 1]; its median over the last ``n_last`` frames
    whose region holds the drop's area (pi ``radius_px``^2 within 25 %; among
    the last ``4 n_last`` contact frames; none: the last ``n_last`` of them
    with any region, else around the drop's outline centroid) is compared
    with ``ENCAPSULATION_THRESHOLD``.  Returns (state, encapsulation, angle
    in degrees swept by the whole centreline around the drop's outline
    centroid or the region's, a diagnostic).
    """
    area_drop = np.pi * radius_px ** 2
    # (encapsulation, whole-strip angle, region holds the drop's area?) of the last contact frames, latest first
    found = []
    n_seen = 0
    for i in range(len(cont) - 1, -1, -1):
        cr, nodes = cont[i], strip_nodes[i]
        if cr is None or nodes is None:
            continue
        n_seen += 1
        if n_seen > 4 * n_last:
            break
        s_nodes = arc_length(nodes)
        s1 = min(max(float(cr.s_left), 0.0), s_nodes[-1])
        s2 = min(max(float(cr.s_right), 0.0), s_nodes[-1])
        if not s2 > s1:
            continue
        wet = wet_polyline(nodes, s1, s2, s_nodes=s_nodes)
        c, area = _liquid_centroid(wet, cr.circle, area_drop)
        closed = bool(c is not None and abs(area / area_drop - 1.0) <= 0.25)
        if c is None:
            c = cr.centroid or (cr.circle[:2] if cr.circle else None)
            if c is None:
                continue
        c_out = cr.centroid or c
        found.append((encapsulation_of(wet, c), abs(angle_swept(nodes, c_out)) * 180.0 / np.pi, closed))
    if not found:
        return "open", float("nan"), float("nan")
    # frames whose liquid region holds the drop's area; else the latest ones
    use = [f for f in found if f[2]][:n_last] or found[:n_last]
    enc = float(np.median([f[0] for f in use]))
    return classify(enc), enc, float(np.median([f[1] for f in use]))
