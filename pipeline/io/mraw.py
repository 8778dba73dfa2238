"""Photron MRAW recordings with their CIH / CIHX header.

The header (parsed with pyMRAW's ``get_cih``, or a small parser of our own
when pyMRAW refuses a header) gives fps, size, frame count and bit depth.
The raw file is memory-mapped and one frame at a time is unpacked (8 bit;
12 bit packed big-endian, two pixels in three bytes; 16 bit little-endian),
so a recording of any size opens instantly and uses one frame of memory.
"""

from __future__ import annotations

import datetime
import os
import warnings as _warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from pipeline.errors import InputError, ParameterError
from pipeline.io.base import BaseRecording, checked_frames
from pipeline.io.packing import pack12, unpack12
from pipeline.io.video import _tmp_name

HEADER_EXTENSIONS = (".cihx", ".cih", ".CIHX", ".CIH")


def find_header(mraw: Path) -> Path | None:
    """The .cihx/.cih beside ``mraw`` (same stem), or None."""
    for ext in HEADER_EXTENSIONS:
        p = mraw.with_suffix(ext)
        if p.is_file():
            return p
    return None


def _own_cihx(path: Path) -> dict:
    text = path.read_bytes().decode("utf-8", errors="ignore")
    a, b = text.find("<cih>"), text.rfind("</cih>")
    if a < 0 or b < 0:
        raise ValueError("no <cih> XML block")
    root = ET.fromstring(text[a:b + 6])

    def get(p, conv=str, default=None):
        node = root.find(p)
        if node is None or node.text is None:
            if default is None:
                raise ValueError(f"missing <{p}>")
            return default
        return conv(node.text.strip())

    return {
        "Record Rate(fps)": get("recordInfo/recordRate", float),
        "Total Frame": get("frameInfo/totalFrame", int),
        "Image Width": get("imageDataInfo/resolution/width", int),
        "Image Height": get("imageDataInfo/resolution/height", int),
        "File Format": get("imageFileInfo/fileFormat", str, "MRaw"),
        "EffectiveBit Depth": get("imageDataInfo/effectiveBit/depth", int, 0) or get("imageDataInfo/colorInfo/bit", int),
        "EffectiveBit Side": get("imageDataInfo/effectiveBit/side", str, "Lower"),
        "Color Bit": get("imageDataInfo/colorInfo/bit", int),
        "Color Type": get("imageDataInfo/colorInfo/type", str, "Mono"),
    }


def read_cih(path: Path) -> dict:
    """Header dict with pyMRAW's key names; raises InputError naming the header."""
    cih = None
    err = None
    try:
        import pyMRAW
        with _warnings.catch_warnings():
            _warnings.simplefilter("ignore")
            cih = pyMRAW.get_cih(str(path))
    except Exception as exc:  # pyMRAW needs fields some headers lack: try our parser
        err = exc
    if cih is None and path.suffix.lower() == ".cihx":
        try:
            cih = _own_cihx(path)
        except Exception as exc:
            err = exc
    if cih is None:
        raise InputError(f"unreadable Photron header ({type(err).__name__}: {err})", str(path))
    missing = [k for k in ("Total Frame", "Image Width", "Image Height", "Color Bit") if k not in cih]
    if missing:
        raise InputError(f"Photron header lacks {', '.join(missing)}", str(path))
    return cih


class MrawRecording(BaseRecording):
    """A Photron MRAW file, read lazily through a memory map.

    Parameters
    ----------
    path : path-like
        The .mraw file, or its .cih/.cihx header (the other is found by stem).
    """

    format_name = "Photron MRAW"

    def __init__(self, path: str | os.PathLike):
        path = Path(path)
        if path.suffix.lower() in (".cih", ".cihx"):
            header, raw = path, path.with_suffix(".mraw")
            if not raw.is_file() and path.with_suffix(".MRAW").is_file():
                raw = path.with_suffix(".MRAW")
            if not raw.is_file():
                raise InputError(f"the raw data {raw.name} is missing beside the header", str(path))
        else:
            raw, header = path, find_header(path)
            if header is None:
                raise InputError(f"no Photron header beside it (looked for {path.stem}.cihx and "
                                 f"{path.stem}.cih); an MRAW file cannot be read without one", str(path))
        super().__init__(raw)
        self.header_path = header
        cih = read_cih(header)
        self.header = cih
        try:
            w, h = int(cih["Image Width"]), int(cih["Image Height"])
            self.n_declared = int(cih["Total Frame"])
            bits = int(cih["Color Bit"])
            eff = int(cih.get("EffectiveBit Depth") or bits)
            side = str(cih.get("EffectiveBit Side", "Lower")).lower()
            fps = float(cih.get("Record Rate(fps)") or 0)
        except (TypeError, ValueError) as exc:
            raise InputError(f"Photron header has a non-numeric field ({exc})", str(header)) from None
        fmt = str(cih.get("File Format", "mraw")).lower()
        if fmt != "mraw":
            raise InputError(f"header describes file format {cih.get('File Format')!r}, not MRAW", str(header))
        if bits not in (8, 12, 16):
            raise InputError(f"{bits}-bit MRAW is not supported (8, 12 and 16 bit are)", str(header))
        if w <= 0 or h <= 0:
            raise InputError(f"header gives an image size of {w}x{h}", str(header))
        if (h * w * bits) % 8:
            raise InputError(f"a {w}x{h} frame at {bits} bit is not a whole number of bytes", str(header))
        self.frame_shape = (h, w)
        self._bits = bits
        self.bit_depth = min(eff, bits) if 0 < eff <= 16 else bits
        self._shift = (bits - self.bit_depth) if (bits == 16 and side == "higher") else 0
        self.frame_rate = fps if fps > 0 else None
        self._frame_bytes = h * w * bits // 8
        size = os.path.getsize(raw)
        in_file = size // self._frame_bytes
        self._n = min(self.n_declared, in_file)
        if size % self._frame_bytes and in_file < self.n_declared:
            self.warnings.append(f"{raw.name}: the last frame is cut short ({size % self._frame_bytes} of "
                                 f"{self._frame_bytes} bytes)")
        self._mm = np.memmap(raw, dtype=np.uint8, mode="r", shape=(self._n * self._frame_bytes,)) \
            if self._n > 0 else None
        self._finish_open()

    def _read(self, i: int) -> np.ndarray:
        fb = self._frame_bytes
        chunk = self._mm[i * fb:(i + 1) * fb]
        h, w = self.frame_shape
        if self._bits == 8:
            return np.array(chunk).reshape(h, w)
        if self._bits == 16:
            a = np.frombuffer(chunk, dtype="<u2").reshape(h, w).astype(np.uint16)
            return a >> self._shift if self._shift else a
        out = np.empty(h * w, dtype=np.uint16)
        unpack12(np.ascontiguousarray(chunk), out)
        return out.reshape(h, w)

    def close(self) -> None:
        mm = getattr(self, "_mm", None)
        if mm is not None:
            self._mm = None  # the map closes when the last view is gone
        super().close()


def _cihx_text(h: int, w: int, n: int, fps: float, bits: int, eff: int) -> str:
    rate = str(int(fps)) if float(fps).is_integer() else repr(float(fps))
    now = datetime.datetime.now()
    return f"""<?xml version="1.0" encoding="utf-8"?>
<cih>
    <fileInfo>
        <version>1.0</version>
        <date>{now:%Y/%m/%d}</date>
        <time>{now:%H:%M:%S}</time>
    </fileInfo>
    <basicInfo>
        <comment>written by pipeline.io</comment>
    </basicInfo>
    <imageFileInfo>
        <digitsOfFileNumber>6</digitsOfFileNumber>
        <fileFormat>MRaw</fileFormat>
        <resolution><width>{w}</width><height>{h}</height></resolution>
    </imageFileInfo>
    <imageDataInfo>
        <resolution><width>{w}</width><height>{h}</height></resolution>
        <colorInfo><type>Raw</type><bit>{bits}</bit></colorInfo>
        <effectiveBit><depth>{eff}</depth><side>Lower</side></effectiveBit>
    </imageDataInfo>
    <frameInfo>
        <recordedFrame>{n}</recordedFrame>
        <totalFrame>{n}</totalFrame>
        <startFrame>0</startFrame>
        <skipFrame>1</skipFrame>
    </frameInfo>
    <recordInfo>
        <recordRate>{rate}</recordRate>
        <shutterSpeed>{rate}</shutterSpeed>
    </recordInfo>
    <deviceInfo>
        <deviceName>pipeline.io synthetic camera</deviceName>
    </deviceInfo>
</cih>
"""


def write_mraw(path: Path, frames, fps: float, bit_depth: int = 12, packed: bool = True,
               clip: bool = False) -> Path:
    """Write ``path`` (.mraw) and the header ``<stem>.cihx`` beside it.

    ``bit_depth`` 8, 12 or 16.  12 bit is packed (two pixels in three bytes,
    as Photron cameras write it) unless ``packed=False`` (then 16-bit words
    with an effective depth of 12).  Returns the .mraw path.
    """
    if bit_depth not in (8, 12, 16):
        raise ParameterError(f"MRAW bit_depth must be 8, 12 or 16, got {bit_depth}", str(path))
    bits = 12 if (bit_depth == 12 and packed) else (8 if bit_depth == 8 else 16)
    tmp = _tmp_name(path)
    cihx = path.with_suffix(".cihx")
    n = 0
    shape = None
    try:
        with open(tmp, "wb") as fh:
            for f in checked_frames(frames, bit_depth, str(path), clip):
                shape = f.shape
                if bits == 12:
                    if f.size % 2:
                        raise ParameterError(f"12-bit packed MRAW needs an even number of pixels per "
                                             f"frame, got {f.shape[0]}x{f.shape[1]}", str(path))
                    out = np.empty(f.size * 3 // 2, dtype=np.uint8)
                    pack12(f.ravel(), out)
                    fh.write(out.tobytes())
                elif bits == 16:
                    fh.write(f.astype("<u2").tobytes())
                else:
                    fh.write(f.tobytes())
                n += 1
        text = _cihx_text(shape[0], shape[1], n, fps, bits, bit_depth)
        tmph = _tmp_name(cihx)
        tmph.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
        os.replace(tmph, cihx)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
