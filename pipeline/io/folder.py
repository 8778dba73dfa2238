"""Folders of single-frame images (PNG, TIFF, BMP), in natural order."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from pipeline.errors import InputError, ParameterError
from pipeline.io.base import BaseRecording, checked_frames, to_grey

#: File types recognised as frames, by extension (lower case).
FRAME_EXTENSIONS = {".png": "png", ".tif": "tiff", ".tiff": "tiff", ".bmp": "bmp"}


def natural_key(name: str) -> list:
    """Sort key that orders ``frame2`` before ``frame10``."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


class FolderRecording(BaseRecording):
    """A folder holding one image per frame, sorted naturally by file name.

    All frames must share one image type (PNG, TIFF or BMP: a mix is an
    error), one shape and one dtype (uint8 or uint16; colour converted to
    grey).  Other files (a sidecar, notes) are ignored with a warning.
    ``frame_rate`` is None: a folder carries no clock (give fps in the sidecar).
    """

    format_name = "image folder"

    def __init__(self, path: str | os.PathLike):
        super().__init__(path)
        if not self.path.is_dir():
            raise InputError("is not a folder", str(self.path))
        kinds: dict[str, list[Path]] = {}
        ignored = []
        for p in self.path.iterdir():
            if p.name.startswith("."):
                continue
            kind = FRAME_EXTENSIONS.get(p.suffix.lower())
            if kind is None or not p.is_file():
                ignored.append(p.name)
            else:
                kinds.setdefault(kind, []).append(p)
        if not kinds:
            raise InputError("holds no frame images (looked for " + ", ".join(sorted(FRAME_EXTENSIONS))
                             + (f"; found only: {', '.join(sorted(ignored)[:5])}" if ignored else "; it is empty")
                             + ")", str(self.path))
        if len(kinds) > 1:
            summary = ", ".join(f"{len(v)} {k.upper()}" for k, v in sorted(kinds.items()))
            raise InputError(f"mixes image types ({summary}); keep one type of frame per folder",
                             str(self.path))
        (kind, files), = kinds.items()
        self.files = sorted(files, key=lambda p: natural_key(p.name))
        empty = [p.name for p in self.files if p.stat().st_size == 0]
        if empty:
            raise InputError(f"{len(empty)} frame file(s) are empty: {', '.join(empty[:5])}", str(self.path))
        if ignored:
            self.warnings.append(f"{self.path.name}: ignored {len(ignored)} non-frame file(s): "
                                 f"{', '.join(sorted(ignored)[:5])}")
        self.n_declared = self._n = len(self.files)
        first = self._load(0)
        self.frame_shape = first.shape
        self._dtype = first.dtype
        self.bit_depth = 8 if first.dtype == np.uint8 else 16
        self._first = first
        self._finish_open()

    def _load(self, i: int) -> np.ndarray:
        import cv2
        p = self.files[i]
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise InputError(f"frame {i} ({p.name}) is not a readable image", str(self.path))
        if img.dtype not in (np.uint8, np.uint16):
            raise InputError(f"frame {i} ({p.name}) has pixel type {img.dtype}; frames must be "
                             f"8- or 16-bit unsigned integers", str(self.path))
        return to_grey(img)

    def _read(self, i: int) -> np.ndarray:
        if i == 0 and self._first is not None:
            return self._first.copy()
        img = self._load(i)
        if img.shape != self.frame_shape or img.dtype != self._dtype:
            raise InputError(f"frame {i} ({self.files[i].name}) is {img.shape[0]}x{img.shape[1]} {img.dtype}; "
                             f"frame 0 is {self.frame_shape[0]}x{self.frame_shape[1]} {self._dtype}",
                             str(self.path))
        return img


def write_folder(path: Path, frames, fps: float, bit_depth: int = 8, fmt: str = "png",
                 prefix: str = "frame_", png_compression: int = 1, clip: bool = False) -> Path:
    """Write ``frame_00000.<fmt>`` ... into the folder ``path`` (atomic: whole folder or nothing).

    ``fmt``: "png" (8/16 bit), "tiff" (8/16 bit) or "bmp" (8 bit only).  The
    folder keeps no fps; pipeline.synth writes it to the sidecar.
    """
    import cv2
    from pipeline.outputs import atomic_output_dir
    fmt = fmt.lower().lstrip(".")
    fmt = {"tif": "tiff"}.get(fmt, fmt)
    if fmt not in ("png", "tiff", "bmp"):
        raise ParameterError(f"unknown frame format {fmt!r}; choose png, tiff or bmp", str(path))
    if fmt == "bmp" and bit_depth != 8:
        raise ParameterError("BMP frames are 8 bit only; use png or tiff for deeper frames", str(path))
    ext = {"png": ".png", "tiff": ".tif", "bmp": ".bmp"}[fmt]
    params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_compression)] if fmt == "png" else []
    with atomic_output_dir(path) as tmp:
        for k, f in enumerate(checked_frames(frames, bit_depth, str(path), clip)):
            name = tmp / f"{prefix}{k:05d}{ext}"
            if not cv2.imwrite(str(name), f, params):
                raise InputError(f"OpenCV could not write {name.name}", str(path))
    return path
