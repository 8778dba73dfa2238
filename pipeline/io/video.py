"""AVI / MP4 / MOV through OpenCV (reading) and OpenCV / ffmpeg (writing).

Random access on compressed video: OpenCV seeks to the nearest key frame and
decodes forward, which for some inter-frame codecs or containers lands a
frame or more off.  The first far seek is therefore checked against a
sequential decode of the start of the file (64 frames, four probe seeks); if
any probe disagrees the reader falls back to sequential decoding (reopen and
decode forward) for every backward or far jump.  Short
forward jumps always decode forward; the last few frames are cached.
"""

from __future__ import annotations

import collections
import math
import os
import tempfile
from pathlib import Path
from typing import Iterator

import numpy as np

os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")   # ffmpeg's own messages: we report problems
os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

from pipeline.errors import InputError, ParameterError
from pipeline.io.base import BaseRecording, checked_frames, to_grey

#: Forward jumps up to this many frames decode forward instead of seeking.
MAX_FORWARD_DECODE = 48


def _fourcc(cap) -> str:
    import cv2
    code = int(cap.get(cv2.CAP_PROP_FOURCC))
    return "".join(chr((code >> (8 * k)) & 0xFF) for k in range(4)).upper()


class VideoRecording(BaseRecording):
    """A compressed video (AVI, MP4, MOV, ...) read with OpenCV's ffmpeg backend.

    Frames are returned as ``uint8`` grey ``(height, width)`` arrays (colour is
    converted with OpenCV's BGR->grey weights).  ``frame_rate`` is the
    container's rate, which for exported high-speed footage may be the
    playback rate rather than the recording rate (give ``fps`` in the sidecar).

    Parameters
    ----------
    path : path-like
        The video file.
    cache_size : int
        Number of recently decoded frames kept in memory.
    seek : {"auto", "always", "never"}
        "auto": verify seeking on the first far jump, fall back to sequential
        decoding if it is inexact; "always": trust seeking; "never": always
        decode sequentially (slow random access, always exact).
    """

    format_name = "video (OpenCV)"

    def __init__(self, path: str | os.PathLike, cache_size: int = 8, seek: str = "auto"):
        super().__init__(path)
        import cv2
        # OpenCV's own log lines ("can't be used to capture by name") duplicate
        # the InputError raised below; keep stderr to our one-line messages.
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
        if seek not in ("auto", "always", "never"):
            raise ParameterError(f"seek must be 'auto', 'always' or 'never', got {seek!r}")
        self._cv2 = cv2
        self._cap = None
        self._cache: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        self._cache_size = max(int(cache_size), 1)
        self._grey_raw = False
        self._open_capture()
        self.codec = _fourcc(self._cap)
        fps = self._cap.get(cv2.CAP_PROP_FPS)
        self.frame_rate = float(fps) if fps and math.isfinite(fps) and 0 < fps < 1e8 else None
        declared = self._cap.get(cv2.CAP_PROP_FRAME_COUNT)
        self.n_declared = int(declared) if declared and math.isfinite(declared) and declared > 0 else 0
        ok, img = self._cap.read()
        if not ok or img is None:
            self._release()
            raise InputError("no frame could be decoded (corrupt file, or a codec OpenCV cannot read)",
                             str(self.path))
        first = to_grey(img)
        if first.dtype != np.uint8:
            first = (first >> 8).astype(np.uint8) if first.dtype == np.uint16 else first.astype(np.uint8)
        self.frame_shape = first.shape
        self.bit_depth = 8
        self._pos = 1
        self._use_raw_grey_if_exact(first)
        self._remember(0, first)
        # None: verify on the first far seek (every codec: cheap, and containers can mislead)
        self._seek_ok: bool | None = None if seek == "auto" else seek == "always"
        self._n = self._count_frames()
        if self.n_declared == 0:
            self.n_declared = self._n
        self._finish_open()

    # -- capture handling -------------------------------------------------
    def _open_capture(self) -> None:
        cv2 = self._cv2
        self._release()
        cap = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG)
        if not cap.isOpened():
            hint = ""
            if self.path.suffix.lower() in (".mp4", ".mov", ".m4v"):
                hint = "; an MP4/MOV cut short loses its index (moov atom) and cannot be read at all"
            raise InputError("cannot be opened as a video (not a video file, corrupt, truncated, or an "
                             f"unsupported codec){hint}", str(self.path))
        if self._grey_raw:
            cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        self._cap = cap
        self._pos = 0

    def _use_raw_grey_if_exact(self, first: np.ndarray) -> None:
        """Grey streams (pixel format Y800): take the decoder's plane as is, no BGR round trip.

        Used only when the first frame so read equals the converted one exactly.
        """
        cv2 = self._cv2
        code = int(self._cap.get(cv2.CAP_PROP_CODEC_PIXEL_FORMAT))
        fmt = "".join(chr((code >> (8 * k)) & 0xFF) for k in range(4))
        if fmt not in ("Y800", "GREY", "Y8  "):
            return
        probe = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG)
        try:
            probe.set(cv2.CAP_PROP_CONVERT_RGB, 0)
            ok, img = probe.read()
        finally:
            probe.release()
        if ok and img is not None and img.shape == first.shape and img.dtype == np.uint8 \
                and np.array_equal(img, first):
            self._grey_raw = True
            self._open_capture()
            self._skip(1)

    def _release(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def close(self) -> None:
        self._release()
        self._cache.clear()
        super().close()

    def _remember(self, i: int, frame: np.ndarray) -> None:
        self._cache[i] = frame.copy()
        self._cache.move_to_end(i)
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)

    def _decode_next(self) -> np.ndarray | None:
        ok, img = self._cap.read()
        if not ok or img is None:
            return None
        self._pos += 1
        if self._grey_raw and img.shape == self.frame_shape:
            return img
        g = to_grey(img)
        return g if g.dtype == np.uint8 else (g >> 8).astype(np.uint8)

    def _skip(self, k: int) -> bool:
        for _ in range(k):
            if not self._cap.grab():
                return False
            self._pos += 1
        return True

    def _seek(self, i: int) -> bool:
        """Position the capture so that the next decode returns frame ``i``."""
        if self._seek_ok is None:
            self._seek_ok = self._probe_seeking()
        if self._seek_ok:
            self._cap.set(self._cv2.CAP_PROP_POS_FRAMES, i)
            self._pos = i
            return True
        if i < self._pos:
            self._open_capture()
        return self._skip(i - self._pos)

    def _probe_seeking(self) -> bool:
        """Compare seeks against a sequential decode of the first frames."""
        m = min(self.n_declared or 0, 64)
        if m < 3:
            return False
        self._open_capture()
        ref = []
        for _ in range(m):
            f = self._decode_next()
            if f is None:
                break
            ref.append(f)
        m = len(ref)
        if m < 3:
            return False
        targets = sorted({m - 1, m // 2, max(1, m // 3), 1})
        for t in reversed(targets):
            self._cap.set(self._cv2.CAP_PROP_POS_FRAMES, t)
            self._pos = t
            f = self._decode_next()
            if f is None or not np.array_equal(f, ref[t]):
                self.warnings.append(f"{self.path.name}: seeking in this {self.codec.strip()} video is "
                                     f"inexact; random access decodes sequentially (slower)")
                self._open_capture()
                return False
        return True

    def _count_frames(self) -> int:
        """Frames actually decodable: check the last declared frame, else count."""
        n = self.n_declared
        if n >= 2:
            # a seek, exact or not, tells whether the last declared frame exists
            self._cap.set(self._cv2.CAP_PROP_POS_FRAMES, n - 1)
            self._pos = n - 1
            last = self._decode_next()
            if last is not None:
                more = self._cap.grab()
                if self._seek_ok:
                    self._remember(n - 1, last)
                    self._pos = n + int(more)
                else:
                    self._open_capture()
                if not more:
                    return n
            # a damaged file, or more frames than declared: count them
        elif n == 1:
            if not self._cap.grab():
                return 1
        self._open_capture()
        count = 0
        while self._cap.grab():
            count += 1
        self._open_capture()
        if n and count > n:
            self.warnings.append(f"{self.path.name}: the container declares {n} frames, "
                                 f"{count} are decodable")
        return count

    # -- reading ----------------------------------------------------------
    def _read(self, i: int) -> np.ndarray:
        f = self._cache.get(i)
        if f is not None:
            self._cache.move_to_end(i)
            return f.copy()  # callers may modify frames in place
        if self._cap is None:
            raise InputError("recording is closed", str(self.path))
        if not (self._pos <= i <= self._pos + MAX_FORWARD_DECODE):
            if not self._seek(i):
                raise InputError(f"frame {i} could not be reached (file damaged?)", str(self.path))
        elif i > self._pos and not self._skip(i - self._pos):
            raise InputError(f"frame {i} could not be decoded (file damaged?)", str(self.path))
        f = self._decode_next()
        if f is None:
            raise InputError(f"frame {i} could not be decoded (file damaged?)", str(self.path))
        self._remember(i, f)
        return f

    def iter_frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Decode frames ``start .. stop-1`` sequentially (one decoder, no seeks)."""
        start, stop = self._check_range(start, stop)
        if start >= stop:
            return
        yield self._read(start)
        for i in range(start + 1, stop):
            if self._pos != i:  # someone else moved the decoder meanwhile
                yield self._read(i)
                continue
            f = self._decode_next()
            if f is None:
                raise InputError(f"frame {i} could not be decoded (file damaged?)", str(self.path))
            yield f


# --------------------------------------------------------------------------
# writers
# --------------------------------------------------------------------------

def write_avi(path: Path, frames, fps: float, bit_depth: int = 8, codec: str = "ffv1",
              quality: int = 95, clip: bool = False) -> Path:
    """Write an AVI through ffmpeg: ``codec="ffv1"`` (lossless, default; FFV1 level 3,
    4 slices so decoding can use several threads), ``"raw"`` (uncompressed grey,
    lossless and fastest to decode, large) or ``"mjpg"`` (lossy Motion-JPEG,
    ``quality`` 0..100).

    The frame rate is written into the AVI header as an exact rational
    (ffmpeg's AVI muxer would round high rates to 600 fps).
    """
    if bit_depth != 8:
        raise ParameterError(f"AVI is written with 8 bit only (got bit_depth={bit_depth}); "
                             f"use .tif, .mraw or .cine for deeper frames", str(path))
    codec = codec.lower()
    if codec not in ("ffv1", "mjpg", "mjpeg", "raw"):
        raise ParameterError(f"unknown AVI codec {codec!r}; choose 'ffv1' (lossless), 'raw' "
                             f"(uncompressed, fastest to decode) or 'mjpg' (lossy)", str(path))
    if not 0 <= quality <= 100:
        raise ParameterError(f"quality must be in 0..100, got {quality}", str(path))
    def options(h: int, w: int) -> dict:
        if codec == "ffv1":
            return dict(codec="ffv1", pix_fmt_out="gray", output_params=["-level", "3", "-slices", "4", "-f", "avi"])
        if codec == "raw":
            return dict(codec="rawvideo", pix_fmt_out="gray", output_params=["-f", "avi"])
        q = int(round(2 + (100 - quality) * 29 / 100))
        pix = "yuvj420p" if (h % 2 == 0 and w % 2 == 0) else "yuvj444p"
        return dict(codec="mjpeg", pix_fmt_out=pix, output_params=["-q:v", str(q), "-f", "avi"])

    return _write_with_ffmpeg(path, frames, clip, options, 25, finish=lambda tmp: _patch_avi_rate(tmp, fps))


def _patch_avi_rate(path: Path, fps: float) -> None:
    """Set the frame rate in an AVI's main and stream headers (rate/scale rational)."""
    import struct
    from fractions import Fraction
    r = Fraction(float(fps)).limit_denominator(100000)
    with open(path, "r+b") as fh:
        head = bytearray(fh.read(8192))
        i, j = head.find(b"avih"), head.find(b"strh")
        if i < 0 or j < 0 or head[j + 8:j + 12] != b"vids":
            raise InputError("unexpected AVI layout written by ffmpeg", str(path))
        struct.pack_into("<I", head, i + 8, max(1, int(round(1e6 / float(fps)))))
        struct.pack_into("<II", head, j + 28, r.denominator, r.numerator)
        fh.seek(0)
        fh.write(head)


def write_mp4(path: Path, frames, fps: float, bit_depth: int = 8, crf: int | None = None,
              quality: int | None = None, gop: int = 50, clip: bool = False) -> Path:
    """Write H.264 (libx264 through imageio-ffmpeg), lossy.

    ``crf`` is x264's constant rate factor (0 = lossless luma, 17 ~ visually
    lossless, default 17); ``quality`` 0..10 (imageio's scale) is an
    alternative: crf = 51 - 5 * quality.  ``gop``: frames between key frames.
    """
    if bit_depth != 8:
        raise ParameterError(f"MP4/MOV is written with 8 bit only (got bit_depth={bit_depth})", str(path))
    if crf is None:
        crf = 17 if quality is None else int(round(51 - 5 * float(quality)))
    if not 0 <= int(crf) <= 51:
        raise ParameterError(f"crf must be in 0..51, got {crf}", str(path))
    container = "mov" if path.suffix.lower() == ".mov" else "mp4"

    def options(h: int, w: int) -> dict:
        pix = "yuv420p" if (h % 2 == 0 and w % 2 == 0) else "yuv444p"
        return dict(codec="libx264", pix_fmt_out=pix,
                    output_params=["-crf", str(int(crf)), "-g", str(int(gop)), "-f", container])

    return _write_with_ffmpeg(path, frames, clip, options, float(fps))


def _write_with_ffmpeg(path: Path, frames, clip: bool, options, fps: float, finish=None) -> Path:
    """Stream 8-bit grey frames through imageio-ffmpeg into ``path``, atomically.

    ``options(h, w)`` gives the encoder's keyword arguments once the frame
    size is known; ``finish(tmp)`` may rewrite the finished temporary file.
    """
    import imageio_ffmpeg
    tmp = _tmp_name(path)
    gen = None
    try:
        for f in checked_frames(frames, 8, str(path), clip):
            if gen is None:
                h, w = f.shape
                gen = imageio_ffmpeg.write_frames(str(tmp), (w, h), fps=fps, pix_fmt_in="gray",
                                                  macro_block_size=1, quality=None,
                                                  ffmpeg_log_level="error", **options(h, w))
                gen.send(None)
            gen.send(f)
        gen.close()
        gen = None
        if finish is not None:
            finish(tmp)
        os.replace(tmp, path)
    finally:
        if gen is not None:
            gen.close()
        if tmp.exists():
            tmp.unlink()
    return path


def _tmp_name(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    return Path(name)
