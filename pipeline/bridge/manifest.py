"""The run manifest: one row per recording (contracts.md ``pipeline run``)."""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.errors import InputError

#: metadata keys of contracts.md that a manifest row may carry
META_KEYS = ("fps", "mm_per_px", "strip_length_mm", "strip_thickness_mm", "strip_width_mm",
             "youngs_modulus_pa", "strip_density_kg_m3", "liquid_density_kg_m3",
             "surface_tension_n_m", "gravity_m_s2")
_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclass(frozen=True)
class ManifestRow:
    """One recording of a manifest.

    Attributes
    ----------
    id : str
        Unique name, a safe folder name.
    video : Path
        Absolute path of the video (given relative to the manifest's folder).
    meta : dict
        The contracts.md metadata keys given in the row (numbers; absent keys left out).
    series : str or None
        Optional drop-size series label for the spreading fit.
    extra : dict
        Other columns, as text.
    """

    id: str
    video: Path
    meta: dict = field(default_factory=dict)
    series: str | None = None
    extra: dict = field(default_factory=dict)


def read_manifest(path: str | Path) -> list[ManifestRow]:
    """Read and check a manifest CSV.

    Raises
    ------
    InputError
        Missing file, no ``id``/``video`` column, empty, duplicate or unsafe ids,
        or a metadata cell that is not a number (naming the row and column).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("manifest not found", source=str(path))
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            cols = [c.strip() for c in (reader.fieldnames or [])]
            raw = [{(k or "").strip(): (v or "").strip() for k, v in r.items()} for r in reader]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"cannot read the manifest: {exc}", source=str(path)) from None
    for c in ("id", "video"):
        if c not in cols:
            raise InputError(f"manifest has no {c!r} column (columns: {', '.join(cols) or 'none'})", source=str(path))
    if not raw:
        raise InputError("manifest has no rows", source=str(path))
    rows: list[ManifestRow] = []
    seen: set[str] = set()
    for n, r in enumerate(raw, start=2):
        rid = r["id"]
        if not _ID.match(rid):
            raise InputError(f"line {n}: id {rid!r} must be letters, digits, '.', '_' or '-' "
                             f"(it names the output folder)", source=str(path))
        if rid in seen:
            raise InputError(f"line {n}: duplicate id {rid!r}", source=str(path))
        seen.add(rid)
        if not r["video"]:
            raise InputError(f"line {n} ({rid}): empty video", source=str(path))
        meta = {}
        for k in META_KEYS:
            v = r.get(k, "")
            if v == "":
                continue
            try:
                x = float(v)
            except ValueError:
                raise InputError(f"line {n} ({rid}): {k} = {v!r} is not a number", source=str(path)) from None
            if not math.isfinite(x):
                raise InputError(f"line {n} ({rid}): {k} = {v!r} is not finite", source=str(path))
            meta[k] = x
        video = Path(r["video"])
        if not video.is_absolute():
            video = (path.parent / video).resolve()
        extra = {k: v for k, v in r.items() if k not in META_KEYS and k not in ("id", "video", "series")}
        rows.append(ManifestRow(id=rid, video=video, meta=meta, series=r.get("series") or None, extra=extra))
    return rows


def write_manifest(path: str | Path, rows: list[dict]) -> None:
    """Write manifest rows (dicts with id, video and metadata keys) as CSV, atomically."""
    from pipeline.outputs import write_text
    import io
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
    write_text(path, buf.getvalue())
