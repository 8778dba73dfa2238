"""The reader protocol shared by every recording format, and a small base class.

A reader is a small object (pims style): ``len(rec)``, ``rec.get_frame(i)``
returning a 2-D array at the file's bit depth, ``rec.frame_shape``,
``rec.frame_rate``, ``rec.bit_depth``, a context manager and ``close()``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterator, Protocol, runtime_checkable

import numpy as np

from pipeline.errors import InputError


@runtime_checkable
class Recording(Protocol):
    """What every reader of a high-speed recording offers.

    Attributes
    ----------
    path : Path
        The file (or folder) read.
    frame_shape : tuple of int
        ``(height, width)`` of every frame, pixels.
    frame_rate : float or None
        Frames per second when the file carries it, else None.
    bit_depth : int
        Significant bits per pixel (8, 10, 12, 14, 16).  Frames are uint8 for
        8 bit and uint16 otherwise, values in ``[0, 2**bit_depth - 1]``.
    n_declared : int
        Frame count the file's header announces (equals ``len`` for a sound file).
    n_readable : int
        Frames that can be read, ``len(rec)`` (fewer than ``n_declared`` if truncated).
    warnings : list of str
        Problems found that did not stop reading (truncation, ignored files).
    """

    path: Path
    frame_shape: tuple[int, int]
    frame_rate: float | None
    bit_depth: int
    n_declared: int
    warnings: list[str]

    @property
    def n_readable(self) -> int: ...

    def __len__(self) -> int: ...

    def get_frame(self, i: int) -> np.ndarray: ...

    def iter_frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]: ...

    def close(self) -> None: ...

    def __enter__(self) -> "Recording": ...

    def __exit__(self, *exc) -> None: ...


class BaseRecording:
    """Common plumbing: index checks, iteration, context manager.

    Subclasses set ``path``, ``frame_shape``, ``frame_rate``, ``bit_depth``,
    ``n_declared``, ``_n`` (frames readable) and implement ``_read(i)``.
    """

    format_name = "recording"

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.frame_rate: float | None = None
        self.bit_depth: int = 8
        self.frame_shape: tuple[int, int] = (0, 0)
        self.n_declared: int = 0
        self._n: int = 0
        self.warnings: list[str] = []
        self._closed = False
        self._declared_at_least = False  # True when only a lower bound of n_declared is known

    # -- protocol ---------------------------------------------------------
    def __len__(self) -> int:
        return self._n

    @property
    def n_readable(self) -> int:
        """Frames that can be read (``len(self)``); fewer than ``n_declared`` if truncated."""
        return self._n

    @property
    def dtype(self) -> np.dtype:
        """uint8 for 8-bit recordings, uint16 otherwise."""
        return np.dtype(np.uint8 if self.bit_depth <= 8 else np.uint16)

    def get_frame(self, i: int) -> np.ndarray:
        """Frame ``i`` as a 2-D ``(height, width)`` array of ``self.dtype``.

        Negative indices count from the end.  Raises InputError for an index
        outside ``[0, len)`` or a frame that cannot be decoded.
        """
        i = self._check_index(i)
        return self._read(i)

    def __getitem__(self, i: int) -> np.ndarray:
        return self.get_frame(i)

    def iter_frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Yield frames ``start .. stop-1`` in order (fast sequential decoding)."""
        start, stop = self._check_range(start, stop)
        for i in range(start, stop):
            yield self._read(i)

    def __iter__(self) -> Iterator[np.ndarray]:
        return self.iter_frames()

    def close(self) -> None:
        self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self) -> str:
        fps = f"{self.frame_rate:g} fps" if self.frame_rate else "fps unknown"
        return (f"<{type(self).__name__} {self.path.name}: {len(self)} frames "
                f"{self.frame_shape[0]}x{self.frame_shape[1]}, {self.bit_depth} bit, {fps}>")

    # -- helpers ----------------------------------------------------------
    def _check_index(self, i) -> int:
        if self._closed:
            raise InputError("recording is closed", str(self.path))
        try:
            i = int(i)
        except (TypeError, ValueError):
            raise InputError(f"frame index must be an integer, got {i!r}", str(self.path)) from None
        n = self._n
        if i < 0:
            i += n
        if not 0 <= i < n:
            extra = ""
            if self.n_declared > n:
                what = "at least " if self._declared_at_least else ""
                extra = f" (the header declares {what}{self.n_declared}; the file holds only {n})"
            raise InputError(f"frame {i} out of range: the recording has {n} readable frames{extra}",
                             str(self.path))
        return i

    def _check_range(self, start: int, stop: int | None) -> tuple[int, int]:
        n = self._n
        stop = n if stop is None else int(stop)
        start = int(start)
        if start < 0:
            start += n
        if stop < 0:
            stop += n
        if not (0 <= start <= n) or stop > n or stop < start:
            raise InputError(f"frame range {start}:{stop} invalid for a recording of {n} frames",
                             str(self.path))
        return start, stop

    def _read(self, i: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _finish_open(self) -> None:
        """Checks common to every reader once the header is known."""
        if self._n <= 0:
            if self.n_declared > 0:
                raise InputError(f"the header declares {self.n_declared} frames but none can be read "
                                 f"(file truncated or corrupt)", str(self.path))
            raise InputError("the recording holds no frames", str(self.path))
        if self.n_declared > self._n:
            what = "at least " if self._declared_at_least else ""
            self.warnings.append(
                f"{self.path.name}: truncated: the header declares {what}{self.n_declared} frames, "
                f"only {self._n} are readable; using frames 0..{self._n - 1}")


def to_grey(img: np.ndarray) -> np.ndarray:
    """Colour ``(h, w, 3|4)`` (BGR order as OpenCV reads it) to grey ``(h, w)``, same dtype."""
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] == 1:
        return img[:, :, 0]
    import cv2
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim == 3 and img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
    raise ValueError(f"cannot convert an image of shape {img.shape} to grey")


def bit_depth_of(frame: np.ndarray) -> int:
    """Container bit depth of an array (8 for uint8, 16 for uint16)."""
    return 8 if frame.dtype == np.uint8 else 16


def checked_frames(frames, bit_depth: int, target: str, clip: bool = False) -> Iterator[np.ndarray]:
    """Validate frames for a writer: 2-D, one shape, values within ``bit_depth``.

    Yields C-contiguous uint8 (``bit_depth <= 8``) or uint16 arrays.  Raises
    ParameterError naming ``target`` and the offending frame.  Float input is
    rounded; values outside ``[0, 2**bit_depth - 1]`` are an error unless
    ``clip``.
    """
    from pipeline.errors import ParameterError

    if bit_depth not in (8, 10, 12, 14, 16):
        raise ParameterError(f"bit_depth must be 8, 10, 12, 14 or 16, got {bit_depth!r}", target)
    dtype = np.uint8 if bit_depth <= 8 else np.uint16
    vmax = (1 << bit_depth) - 1
    shape = None
    for k, f in enumerate(frames):
        a = np.asarray(f)
        if a.ndim != 2:
            raise ParameterError(f"frame {k} has shape {a.shape}; frames must be 2-D (height, width)", target)
        if a.size == 0:
            raise ParameterError(f"frame {k} is empty (shape {a.shape})", target)
        if shape is None:
            shape = a.shape
        elif a.shape != shape:
            raise ParameterError(f"frame {k} has shape {a.shape}, frame 0 had {shape}; all frames "
                                 f"must have one shape", target)
        if a.dtype.kind == "b":
            a = a.astype(dtype) * vmax
        elif a.dtype.kind == "f":
            if not np.all(np.isfinite(a)):
                raise ParameterError(f"frame {k} holds NaN or infinite values", target)
            a = np.rint(a)
        elif a.dtype.kind not in "ui":
            raise ParameterError(f"frame {k} has dtype {a.dtype}; give integer or float pixel values", target)
        if a.dtype == dtype and bit_depth in (8, 16):
            yield np.ascontiguousarray(a)
            continue
        lo, hi = a.min(), a.max()
        if lo < 0 or hi > vmax:
            if not clip:
                raise ParameterError(f"frame {k} has values in [{lo}, {hi}], outside the {bit_depth}-bit "
                                     f"range [0, {vmax}] (rescale, or pass clip=True)", target)
            a = np.clip(a, 0, vmax)
        yield np.ascontiguousarray(a.astype(dtype))
    if shape is None:
        raise ParameterError("no frames to write", target)
