"""Recording metadata: the JSON sidecar, ``--meta FILE``, manifest-row overrides.

Precedence, key by key: ``overrides`` (a manifest row, command-line flags)
> the sidecar (``<stem>.json`` beside the video, or ``meta_path``) > what the
video file itself carries (fps only) > defaults (liquid density 998 kg/m^3,
surface tension 0.072 N/m, gravity 9.81 m/s^2).  A value given explicitly
always wins over the file's header, because container rates of exported
videos are often playback rates; when they disagree by more than 0.1 % a
warning says so.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from pipeline.errors import InputError, ParameterError

#: Metadata keys of contracts.md, in order.
META_KEYS = ("fps", "mm_per_px", "strip_length_mm", "strip_thickness_mm", "strip_width_mm",
             "youngs_modulus_pa", "strip_density_kg_m3", "liquid_density_kg_m3",
             "surface_tension_n_m", "gravity_m_s2")
#: Keys beyond contracts.md's (optional): ``intensity_gamma``, the exponent of the camera's tone curve
#: (stored = linear ** gamma, on values scaled to the full range; 1 for a linear recording).
EXTRA_KEYS = ("intensity_gamma",)
ALL_KEYS = META_KEYS + EXTRA_KEYS
#: accepted range of intensity_gamma
GAMMA_RANGE = (0.2, 5.0)


def check_intensity_gamma(value: float | None, where: str | None) -> float | None:
    """``value`` when None or within GAMMA_RANGE, else ParameterError naming ``where``."""
    if value is not None and not (isinstance(value, (int, float)) and GAMMA_RANGE[0] <= value <= GAMMA_RANGE[1]):
        raise ParameterError(f"intensity_gamma must lie in [{GAMMA_RANGE[0]:g}, {GAMMA_RANGE[1]:g}] (stored = "
                             f"linear ** gamma), got {value!r}", where)
    return value


DEFAULTS = {"liquid_density_kg_m3": 998.0, "surface_tension_n_m": 0.072, "gravity_m_s2": 9.81}
#: Manifest columns that are not metadata (accepted in overrides without a warning).
MANIFEST_KEYS = frozenset({"id", "video", "series", "notes", "note", "comment", "comments"})
#: Keys simulation needs beyond the tracker's.
SIMULATION_KEYS = ("strip_thickness_mm", "strip_width_mm", "youngs_modulus_pa", "strip_density_kg_m3")
FPS_TOLERANCE = 1e-3


def _number(key: str, value: Any, where: str) -> float | None:
    """A positive finite float, None for absent (None, NaN, ''), or ParameterError."""
    if value is None:
        return None
    if isinstance(value, str):
        s = value.strip()
        if s == "":
            return None
        try:
            value = float(s)
        except ValueError:
            raise ParameterError(f"{key} must be a number, got {value!r}", where) from None
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            import numpy as np
            if isinstance(value, np.generic) and not isinstance(value, np.bool_):
                value = float(value)
            else:
                raise TypeError
        except TypeError:
            raise ParameterError(f"{key} must be a number, got {value!r}", where) from None
    value = float(value)
    if math.isnan(value):
        return None
    if not math.isfinite(value):
        raise ParameterError(f"{key} must be finite, got {value}", where)
    if value <= 0:
        raise ParameterError(f"{key} must be positive, got {value:g}", where)
    return value


@dataclass(frozen=True)
class RecordingMeta:
    """Metadata of one recording (contracts.md keys, SI units as named).

    Attributes
    ----------
    fps : float or None
        Frames per second; None if neither the file nor the user gives it
        (``require_fps()`` then raises).
    mm_per_px : float or None
        Image scale, mm per pixel; None: the tracker derives it.
    strip_length_mm : float
        Strip length L (required).
    strip_thickness_mm, strip_width_mm, youngs_modulus_pa, strip_density_kg_m3 : float or None
        Needed for simulation only.
    liquid_density_kg_m3, surface_tension_n_m, gravity_m_s2 : float
        Defaults 998, 0.072, 9.81.
    intensity_gamma : float or None
        The recording's tone curve, stored = linear ** gamma (values scaled
        to the full range); None: linear.  The tracker linearises the frames
        with it (its edges are half-way crossings of intensity).
    fps_source : str or None
        "override", "sidecar", "file" or None.
    source : str or None
        The sidecar read, if any.
    warnings : tuple of str
        Non-fatal problems (unknown keys, fps disagreeing with the file).
    """

    strip_length_mm: float | None = None
    fps: float | None = None
    mm_per_px: float | None = None
    strip_thickness_mm: float | None = None
    strip_width_mm: float | None = None
    youngs_modulus_pa: float | None = None
    strip_density_kg_m3: float | None = None
    liquid_density_kg_m3: float = DEFAULTS["liquid_density_kg_m3"]
    surface_tension_n_m: float = DEFAULTS["surface_tension_n_m"]
    gravity_m_s2: float = DEFAULTS["gravity_m_s2"]
    intensity_gamma: float | None = None
    fps_source: str | None = None
    source: str | None = None
    warnings: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self):
        where = self.source or "recording metadata"
        for key in ALL_KEYS:
            v = _number(key, getattr(self, key), where)
            if v is None and key in DEFAULTS:
                v = DEFAULTS[key]
            object.__setattr__(self, key, v)
        check_intensity_gamma(self.intensity_gamma, where)
        if self.strip_length_mm is None:
            raise ParameterError("strip_length_mm is required (the strip length L in mm); give it in the "
                                 "sidecar JSON, with --meta FILE, or as a manifest column", where)
        if self.fps_source not in (None, "override", "sidecar", "file"):
            raise ParameterError(f"fps_source must be override, sidecar, file or None, got {self.fps_source!r}")
        object.__setattr__(self, "warnings", tuple(str(w) for w in self.warnings))

    def require_fps(self) -> float:
        """The frame rate, or ParameterError saying where to give it."""
        if self.fps is None:
            raise ParameterError("fps unknown: the file does not carry a frame rate; give \"fps\" in the "
                                 "sidecar JSON, --fps, or a manifest column", self.source)
        return self.fps

    def missing_for_simulation(self) -> list[str]:
        """Keys simulation needs that are absent."""
        return [k for k in SIMULATION_KEYS if getattr(self, k) is None]

    def to_dict(self) -> dict:
        """The contracts.md keys (None where absent), plus fps_source, source and warnings."""
        d = {k: getattr(self, k) for k in META_KEYS}
        d.update({k: getattr(self, k) for k in EXTRA_KEYS if getattr(self, k) is not None})
        d.update(fps_source=self.fps_source, source=self.source, warnings=list(self.warnings))
        return d

    def replace(self, **changes) -> "RecordingMeta":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def sidecar_path(video_path: str | os.PathLike) -> Path:
    """``drop07.avi`` -> ``drop07.json``; a frame folder ``drop07/`` -> ``drop07.json`` beside it."""
    p = Path(os.fspath(video_path).rstrip("/\\") or ".")
    if p.is_dir():
        return p.parent / f"{p.name}.json"
    return p.with_suffix(".json")


def read_sidecar(path: str | os.PathLike) -> dict:
    """Parse a sidecar JSON object; InputError naming the file for bad JSON."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("metadata file not found", str(p)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"metadata file unreadable ({exc})", str(p)) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}", str(p)) from None
    if not isinstance(data, dict):
        raise InputError(f"must hold a JSON object of metadata keys, got a {type(data).__name__}", str(p))
    return data


def load_metadata(video_path: str | os.PathLike, meta_path: str | os.PathLike | None = None,
                  overrides: Mapping[str, Any] | None = None, read_file_fps: bool = True) -> RecordingMeta:
    """Collect a recording's metadata (see the module docstring for precedence).

    Parameters
    ----------
    video_path : path-like
        The recording; its sidecar ``<stem>.json`` is read when present.
    meta_path : path-like, optional
        Another sidecar (``--meta FILE``); it must exist.
    overrides : mapping, optional
        Values that win over the sidecar (a manifest row, ``--fps`` ...).
        None, NaN and empty strings count as absent; the manifest's ``id`` and
        ``video`` columns are ignored.
    read_file_fps : bool
        Open the recording to read the frame rate it carries.

    Returns
    -------
    RecordingMeta

    Raises
    ------
    InputError
        Missing video or sidecar named by ``meta_path``, invalid JSON.
    ParameterError
        Non-numeric or non-positive values, strip_length_mm missing.
    """
    video = Path(video_path)
    if not video.exists():
        raise InputError("no such file or folder", str(video))
    warnings: list[str] = []
    values: dict[str, float | None] = {}
    origin: dict[str, str] = {}
    source = None
    if meta_path is not None:
        side = Path(meta_path)
        if not side.is_file():
            raise InputError("metadata file not found", str(side))
    else:
        side = sidecar_path(video)
        side = side if side.is_file() else None
    if side is not None:
        source = str(side)
        for key, v in read_sidecar(side).items():
            if key not in ALL_KEYS:
                warnings.append(f"{side.name}: unknown metadata key {key!r} ignored")
                continue
            x = _number(key, v, str(side))
            if x is not None:
                values[key], origin[key] = x, "sidecar"
    for key, v in (overrides or {}).items():
        if key in MANIFEST_KEYS:
            continue
        if key not in ALL_KEYS:
            warnings.append(f"unknown metadata key {key!r} in the overrides ignored")
            continue
        x = _number(key, v, "overrides")
        if x is not None:
            values[key], origin[key] = x, "override"
    file_fps = None
    if read_file_fps:
        from pipeline.io.recording import open_recording
        with open_recording(video) as rec:
            file_fps = rec.frame_rate
    fps_source = origin.get("fps")
    if "fps" in values:
        if file_fps and abs(values["fps"] - file_fps) > FPS_TOLERANCE * file_fps:
            where = Path(source).name if fps_source == "sidecar" else "the overrides"
            warnings.append(f"fps {values['fps']:g} from {where} used; the file {video.name} says "
                            f"{file_fps:g} fps")
    elif file_fps:
        values["fps"], fps_source = float(file_fps), "file"
    if values.get("strip_length_mm") is None:
        looked = source or f"{sidecar_path(video).name} (not found)"
        raise ParameterError(f"strip_length_mm is required; looked in {looked} and the overrides",
                             str(video))
    return RecordingMeta(**values, fps_source=fps_source, source=source, warnings=tuple(warnings))
