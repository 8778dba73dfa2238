"""Multi-page TIFF stacks (8 or 16 bit) through tifffile, one page per frame."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.io.base import BaseRecording, checked_frames
from pipeline.io.video import _tmp_name


class TiffRecording(BaseRecording):
    """A multi-page TIFF; pages are decoded lazily, one per ``get_frame``.

    ``frame_rate`` comes from this package's JSON description (``"fps"``), or
    ImageJ's ``fps`` / ``finterval``; otherwise None.  ``bit_depth`` is the
    description's ``"bit_depth"`` if present (e.g. 12-bit data in 16-bit
    pages), else BitsPerSample.  Colour pages are converted to grey.
    """

    format_name = "multi-page TIFF"

    def __init__(self, path: str | os.PathLike):
        super().__init__(path)
        import logging
        import tifffile
        log = logging.getLogger("tifffile")
        level = log.level
        log.setLevel(logging.CRITICAL)  # damage is reported through self.warnings / InputError
        try:
            self._open()
        finally:
            log.setLevel(level)
        self._finish_open()

    def _open(self) -> None:
        import tifffile
        try:
            self._tif = tifffile.TiffFile(str(self.path))
        except Exception as exc:
            raise InputError(f"not a readable TIFF file ({type(exc).__name__}: {exc})", str(self.path)) from None
        try:
            pages = self._tif.pages
            pages.useframes = True
            if len(pages) == 0:
                raise InputError("holds no readable page (corrupt or truncated TIFF)", str(self.path))
            first = pages.first
            size = os.path.getsize(self.path)
            n = 0
            try:
                for page in pages:
                    offs = page.dataoffsets
                    cnts = page.databytecounts
                    if not offs or any(o + c > size for o, c in zip(offs, cnts)):
                        break
                    n += 1
                self.n_declared = len(pages)
                if self.n_declared > n:
                    self._declared_at_least = True  # page data cut: the chain may go on
            except Exception as exc:  # a broken IFD chain: keep what was readable
                self.n_declared = n + 1
                self._declared_at_least = True
                self.warnings.append(f"{self.path.name}: page {n} is damaged ({exc}); "
                                     f"frames after it are not read")
        except InputError:
            self._tif.close()
            raise
        except Exception as exc:
            self._tif.close()
            raise InputError(f"TIFF structure unreadable ({type(exc).__name__}: {exc})", str(self.path)) from None
        self._n = n
        bits = int(first.bitspersample)
        if first.dtype is None or np.dtype(first.dtype) not in (np.dtype(np.uint8), np.dtype(np.uint16)):
            self._tif.close()
            raise InputError(f"TIFF pages of type {first.dtype} are not supported; frames must be "
                             f"8- or 16-bit unsigned integers", str(self.path))
        shape = first.shape
        self._colour = len(shape) == 3
        self.frame_shape = tuple(int(s) for s in (shape[:2] if first.samplesperpixel > 1 and len(shape) == 3
                                                  and shape[-1] == first.samplesperpixel else shape[-2:]))
        self.bit_depth = bits
        desc = first.description or ""
        meta = {}
        if desc.lstrip().startswith("{"):
            try:
                meta = json.loads(desc)
            except ValueError:
                meta = {}
        ij = self._tif.imagej_metadata or {}
        fps = meta.get("fps") or ij.get("fps")
        if not fps and ij.get("finterval"):
            fps = 1.0 / float(ij["finterval"])
        try:
            self.frame_rate = float(fps) if fps and float(fps) > 0 else None
        except (TypeError, ValueError):
            self.frame_rate = None
        bd = meta.get("bit_depth")
        if isinstance(bd, int) and 1 <= bd <= bits:
            self.bit_depth = bd

    def _read(self, i: int) -> np.ndarray:
        try:
            a = self._tif.pages[i].asarray()
        except Exception as exc:
            raise InputError(f"page {i} cannot be decoded ({type(exc).__name__}: {exc})", str(self.path)) from None
        if a.ndim == 3:
            import cv2
            a = cv2.cvtColor(a[..., :3], cv2.COLOR_RGB2GRAY) if a.shape[-1] >= 3 else a[..., 0]
        if a.shape != self.frame_shape:
            raise InputError(f"page {i} has shape {a.shape}, page 0 has {self.frame_shape}", str(self.path))
        return a

    def close(self) -> None:
        tif = getattr(self, "_tif", None)
        if tif is not None:
            tif.close()
        super().close()


def write_tiff(path: Path, frames, fps: float, bit_depth: int = 8, compression: str | None = None,
               clip: bool = False) -> Path:
    """Write a multi-page TIFF (uint8 for 8 bit, uint16 above).

    ``compression``: None (default, fastest to read) or a tifffile codec name
    such as ``"zlib"`` (lossless).  fps and bit depth are stored as JSON in
    the first page's ImageDescription.
    """
    import tifffile
    tmp = _tmp_name(path)
    desc = json.dumps({"fps": float(fps), "bit_depth": int(bit_depth), "writer": "pipeline.io"})
    try:
        with tifffile.TiffWriter(str(tmp), bigtiff=False) as tw:
            for k, f in enumerate(checked_frames(frames, bit_depth, str(path), clip)):
                tw.write(f, photometric="minisblack", compression=compression, metadata=None,
                         description=desc if k == 0 else None, contiguous=False)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
