"""Result cache keyed by what a result depends on.

A key is the SHA-256 of a canonical JSON of: the input file's content hash,
the recording's metadata, the settings, a digest of the code that computes
the result (its stage's source files: a changed tracker or simulator does
not serve results it no longer gives) and a version number bumped when the
meaning of results changes.  A finished result is stored with its key; a
rerun with the same key reads it back instead of recomputing.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

from pipeline.errors import InputError

CACHE_VERSION = 2
#: files beside a video that are part of the recording (Photron headers)
COMPANION_SUFFIXES = (".cih", ".cihx")


def _canon(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _canon(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [_canon(v) for v in obj]
    if isinstance(obj, float):
        return None if not math.isfinite(obj) else float(repr(obj)) if obj != int(obj) else int(obj)
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return _canon(obj.item())
    return obj


def hash_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes, or of a folder's files (names and bytes, sorted).

    Companion header files of the same stem (.cih, .cihx) are included.
    """
    path = Path(path)
    h = hashlib.sha256()
    if path.is_dir():
        files = sorted(p for p in path.rglob("*") if p.is_file())
    elif path.is_file():
        files = [path] + [path.with_suffix(s) for s in COMPANION_SUFFIXES
                          if path.with_suffix(s).is_file() and path.with_suffix(s) != path]
    else:
        raise InputError("no such file or folder", source=str(path))
    for f in files:
        h.update(str(f.relative_to(path) if path.is_dir() else f.name).encode() + b"\0")
        with open(f, "rb") as fh:
            while True:
                b = fh.read(chunk)
                if not b:
                    break
                h.update(b)
    return h.hexdigest()


def source_digest(*paths: str | os.PathLike) -> str:
    """SHA-256 over Python sources: each path a file, or a folder of them (relative names and
    contents, sorted; the same wherever the code lies)."""
    h = hashlib.sha256()
    for p in map(Path, paths):
        for f in [p] if p.is_file() else sorted(p.rglob("*.py")):
            h.update(f.relative_to(p.parent).as_posix().encode())
            h.update(b"\0")
            h.update(f.read_bytes())
    return h.hexdigest()


#: the package folders and modules whose code each cached stage's results depend on
STAGE_CODE = {"track": ("track", "io", "geometry.py"), "simulate": ("sim", "bridge", "fit", "geometry.py")}


@lru_cache(maxsize=None)
def code_digest(stage: str) -> str:
    """Digest of the code behind a cached stage (``STAGE_CODE``), computed once a process."""
    pkg = Path(__file__).resolve().parents[1]
    return source_digest(*(pkg / name for name in STAGE_CODE[stage]))


def cache_key(**parts: Any) -> str:
    """Key of a result from what it depends on (JSON-able values)."""
    blob = json.dumps(_canon({"version": CACHE_VERSION, **parts}), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def stored_key(path: str | os.PathLike) -> str | None:
    """The ``cache_key`` recorded in a JSON result, or None (absent or unreadable)."""
    try:
        with open(path) as f:
            return json.load(f).get("cache_key")
    except (OSError, ValueError, AttributeError):
        return None
