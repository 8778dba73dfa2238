"""Choosing a reader (``open_recording``) and a writer (``write_recording``)."""

from __future__ import annotations

import inspect
import math
import os
import struct
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from pipeline.errors import InputError, ParameterError, PipelineError
from pipeline.io.base import Recording

#: Extension (lower case) -> reader names tried in order.
READER_EXTENSIONS: dict[str, tuple[str, ...]] = {
    ".avi": ("video",), ".mp4": ("video",), ".mov": ("video",), ".mkv": ("video",), ".m4v": ("video",),
    ".tif": ("tiff",), ".tiff": ("tiff",),
    ".mraw": ("mraw",), ".cih": ("mraw",), ".cihx": ("mraw",),
    ".cine": ("cine",),
}


def _reader(name: str) -> Callable[[Path], Recording]:
    if name == "video":
        from pipeline.io.video import VideoRecording as R
    elif name == "tiff":
        from pipeline.io.tiff import TiffRecording as R
    elif name == "mraw":
        from pipeline.io.mraw import MrawRecording as R
    elif name == "cine":
        from pipeline.io.cine import CineRecording as R
    elif name == "folder":
        from pipeline.io.folder import FolderRecording as R
    else:  # pragma: no cover
        raise KeyError(name)
    return R


_LABEL = {"video": "OpenCV video reader", "tiff": "tifffile TIFF reader", "mraw": "Photron MRAW reader",
          "cine": "Phantom CINE reader", "folder": "image-folder reader"}


def supported_inputs() -> str:
    """Human-readable list of what ``open_recording`` reads."""
    exts = ", ".join(sorted(READER_EXTENSIONS))
    return f"{exts}, or a folder of .png/.tif/.bmp frames"


def _sniff(path: Path) -> tuple[str, ...]:
    """Guess the reader from the first bytes of a file with an unknown extension."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(16)
    except OSError:
        return ()
    if head[:2] == b"CI":
        return ("cine",)
    if head[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return ("tiff",)
    if head[:4] == b"RIFF" or head[4:8] == b"ftyp" or head[:4] == b"\x1aE\xdf\xa3":
        return ("video",)
    return ()


def open_recording(path: str | os.PathLike, **options) -> Recording:
    """Open a recording with the reader its extension (or folder) calls for.

    Parameters
    ----------
    path : path-like
        A video file (see :func:`supported_inputs`) or a folder of frames.
    **options
        Passed to the reader (e.g. ``seek="never"`` for compressed video).

    Returns
    -------
    Recording
        Use as a context manager; ``len``, ``get_frame(i)``, ``iter_frames``,
        ``frame_shape``, ``frame_rate``, ``bit_depth``, ``warnings``.

    Raises
    ------
    InputError
        Missing path, unknown type (the message lists the supported ones) or a
        file no reader could read (the message says why each reader failed).

    Examples
    --------
    >>> with open_recording("drop07.avi") as rec:        # doctest: +SKIP
    ...     frame = rec.get_frame(0)
    """
    p = Path(path)
    if not p.exists():
        hint = ""
        if p.suffix.lower() == ".mraw" and p.with_suffix(".cihx").exists():
            hint = " (its header is there, the .mraw is not)"
        raise InputError(f"no such file or folder{hint}", str(p))
    if p.is_dir():
        names = ("folder",)
    else:
        by_ext = READER_EXTENSIONS.get(p.suffix.lower(), ())
        # the content's signature goes first (a mislabelled file is read by the right reader),
        # then the extension; a failure lists every reader tried
        sniffed = _sniff(p)
        names = sniffed + tuple(n for n in by_ext if n not in sniffed)
        if not names:
            raise InputError(f"unknown recording type {p.suffix or '(no extension)'!r}; supported: "
                             f"{supported_inputs()}", str(p))
        if p.stat().st_size == 0:
            raise InputError("the file is empty (0 bytes)", str(p))
    failures = []
    for name in names:
        try:
            return _reader(name)(p, **options)
        except PipelineError as exc:
            failures.append((name, exc.detail if exc.source in (None, str(p)) else str(exc)))
        except TypeError as exc:
            if "unexpected keyword" in str(exc):
                raise ParameterError(f"option not understood by the {_LABEL[name]}: {exc}", str(p)) from None
            failures.append((name, f"{type(exc).__name__}: {exc}"))
        except ImportError as exc:
            failures.append((name, f"its backend is not installed ({exc}); install it into the environment"))
        except (OSError, ValueError, RuntimeError, KeyError, IndexError, struct.error) as exc:
            failures.append((name, f"{type(exc).__name__}: {exc}"))
    if len(failures) == 1:
        name, why = failures[0]
        raise InputError(f"cannot be read by the {_LABEL[name]}: {why}", str(p))
    tried = "; ".join(f"{_LABEL[n]}: {why}" for n, why in failures)
    raise InputError(f"no reader could open it (tried {tried})", str(p))


# --------------------------------------------------------------------------

WRITER_EXTENSIONS = {".avi": "avi", ".mp4": "mp4", ".mov": "mp4", ".tif": "tiff", ".tiff": "tiff",
                     ".mraw": "mraw", ".cine": "cine"}


def write_recording(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float,
                    bit_depth: int = 8, fmt: str | None = None, **options) -> Path:
    """Write frames as a recording, the format chosen by extension or ``fmt``.

    Parameters
    ----------
    path : path-like
        ``.avi`` (FFV1 lossless; ``codec="mjpg"``, ``quality=0..100`` lossy),
        ``.mp4``/``.mov`` (H.264, lossy; ``crf=0..51``, default 17, or
        ``quality=0..10``; ``gop`` key-frame interval), ``.tif``/``.tiff``
        (multi-page, 8/16 bit; ``compression="zlib"``), ``.mraw`` (+ ``.cihx``
        beside it; 8/12/16 bit, 12 bit packed unless ``packed=False``),
        ``.cine`` (8..16 bit; ``packed=True`` for 10/12-bit packing), or a
        folder: a path ending in ``/``, or ``fmt="png"|"bmp"|"tiff"``
        (``frame_00000.png`` ...).
    frames : iterable of ndarray, each (height, width)
        Pixel values in ``[0, 2**bit_depth - 1]`` (floats are rounded;
        ``clip=True`` clips instead of refusing out-of-range values).
    fps : float
        Frames per second (> 0); stored in the file where the format can.
    bit_depth : int
        8 (uint8) or 10..16 (uint16); AVI/MP4 are 8 bit only, BMP too.
    fmt : str, optional
        "png", "bmp" or "tiff": write a folder of frames at ``path``.

    Returns
    -------
    Path
        The file (``.mraw`` for MRAW) or folder written.
    """
    raw = os.fspath(path)
    p = Path(raw)
    try:
        fps_f = float(fps)
    except (TypeError, ValueError):
        raise ParameterError(f"fps must be a number, got {fps!r}", raw) from None
    if not math.isfinite(fps_f) or fps_f <= 0:
        raise ParameterError(f"fps must be positive and finite, got {fps!r}", raw)
    if isinstance(bit_depth, bool) or not isinstance(bit_depth, (int, np.integer)):
        raise ParameterError(f"bit_depth must be an integer, got {bit_depth!r}", raw)
    bit_depth = int(bit_depth)
    if fmt is not None or raw.endswith(("/", os.sep)) or (p.is_dir() and not p.suffix):
        from pipeline.io.folder import write_folder as writer
        options["fmt"] = fmt or "png"
    else:
        kind = WRITER_EXTENSIONS.get(p.suffix.lower())
        if kind is None:
            raise ParameterError(f"cannot write {p.suffix or '(no extension)'!r}; choose one of "
                                 f"{', '.join(sorted(WRITER_EXTENSIONS))}, or a folder ('name/' or "
                                 f"fmt='png'|'bmp'|'tiff')", raw)
        if kind == "avi":
            from pipeline.io.video import write_avi as writer
        elif kind == "mp4":
            from pipeline.io.video import write_mp4 as writer
        elif kind == "tiff":
            from pipeline.io.tiff import write_tiff as writer
        elif kind == "mraw":
            from pipeline.io.mraw import write_mraw as writer
        else:
            from pipeline.io.cine import write_cine as writer
    allowed = set(inspect.signature(writer).parameters) - {"path", "frames", "fps", "bit_depth"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ParameterError(f"option(s) {', '.join(unknown)} not understood for this format; "
                             f"it takes {', '.join(sorted(allowed))}", raw)
    p.parent.mkdir(parents=True, exist_ok=True)
    return writer(p, frames, fps_f, bit_depth=bit_depth, **options)
