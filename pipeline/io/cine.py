"""Phantom CINE recordings (Vision Research), read from the file format directly.

Layout: CINEFILEHEADER (44 bytes) -> BITMAPINFOHEADER (40 bytes) -> SETUP
(fps, real bits per pixel, sensor pattern) -> tagged blocks -> a table of
int64 image offsets -> per image an annotation (its size first, the image
size last) and the pixels.  Unpacked images are stored bottom-up, 8 or 16
bit little-endian; 10- and 12-bit packed images (big-endian bit order) are
stored top-down, as pims reads them.  Only uncompressed grey and colour
(converted to grey) files are read; the file is memory-mapped.
"""

from __future__ import annotations

import os
import shutil
import struct
import time
from pathlib import Path

import numpy as np

from pipeline.errors import InputError, ParameterError
from pipeline.io.base import BaseRecording, checked_frames, to_grey
from pipeline.io.packing import pack10, pack12, unpack10, unpack12
from pipeline.io.video import _tmp_name

HEADER = struct.Struct("<2sHHHiIiIIIIQ")          # CINEFILEHEADER, 44 bytes
BITMAP = struct.Struct("<IiiHHIIiiII")             # BITMAPINFOHEADER, 40 bytes
#: Byte offsets of the SETUP fields used here (SETUP is packed, little-endian).
SETUP_OFF = {"frame_rate_16": (0, "<H"), "mark": (140, "<2s"), "length": (142, "<H"),
             "im_width": (737, "<H"), "im_height": (739, "<H"), "frame_rate": (768, "<I"),
             "software_version": (800, "<I"), "cfa": (808, "<I"), "real_bpp": (896, "<I")}
SETUP_LENGTH = 7240   # the SETUP of software version 702+ as pims documents it


class CineRecording(BaseRecording):
    """A Phantom .cine file.

    ``frame_rate`` is the SETUP's FrameRate (Hz), ``bit_depth`` its RealBPP
    (e.g. 12 for a 12-bit sensor stored in 16-bit words).
    """

    format_name = "Phantom CINE"

    def __init__(self, path: str | os.PathLike):
        super().__init__(path)
        p = str(self.path)
        size = os.path.getsize(self.path)
        if size < HEADER.size + BITMAP.size:
            raise InputError(f"too short for a CINE file ({size} bytes)", p)
        mm = np.memmap(self.path, dtype=np.uint8, mode="r")
        self._mm = mm
        (kind, hsize, compression, _ver, _first_movie, _total, _first_no, count,
         off_bmp, off_setup, off_offsets, _trig) = HEADER.unpack_from(mm, 0)
        if kind != b"CI":
            raise InputError(f"not a CINE file (starts with {bytes(kind)!r}, expected b'CI')", p)
        if not (off_bmp + BITMAP.size <= size and off_setup < size and off_offsets <= size):
            raise InputError("CINE header points past the end of the file (truncated or corrupt)", p)
        (_bsz, w, h, _planes, bitcount, bcomp, img_size, _xp, _yp, _used, clr_imp) = BITMAP.unpack_from(mm, off_bmp)
        self.n_declared = int(count)
        setup_len = off_offsets - off_setup

        def setup(name, default=0):
            off, fmt = SETUP_OFF[name]
            if off + struct.calcsize(fmt) > setup_len:
                return default
            return struct.unpack_from(fmt, mm, off_setup + off)[0]

        fps = setup("frame_rate") or setup("frame_rate_16")
        self.frame_rate = float(fps) if fps else None
        self.cfa = int(setup("cfa"))
        real_bpp = int(setup("real_bpp"))
        if compression != 0 and self.cfa == 0:
            raise InputError(f"compressed CINE (compression {compression}) is not supported; "
                             f"export it uncompressed from PCC", p)
        if compression == 2:
            raise InputError("un-interpolated (raw Bayer) colour CINE is not supported", p)
        w, h = int(w), abs(int(h))
        if w <= 0 or h <= 0:
            raise InputError(f"CINE header gives an image size of {w}x{h}", p)
        self.frame_shape = (h, w)
        self._colour = bitcount in (24, 48)
        container = {8: 8, 24: 8, 16: 16, 48: 16}.get(int(bitcount))
        if container is None and int(bitcount) in (10, 12):
            container = 16
        if container is None:
            raise InputError(f"unsupported BitCount {bitcount} in the CINE bitmap header", p)
        if 1 <= real_bpp <= container:
            self.bit_depth = real_bpp
        elif container == 16 and clr_imp and (clr_imp & (clr_imp - 1)) == 0 and clr_imp <= 65536:
            self.bit_depth = max(int(clr_imp).bit_length() - 1, 9)
        else:
            self.bit_depth = container
        self._container = container
        # image offsets and annotations: how many images lie wholly inside the file
        n_tab = max(0, min(count, (size - off_offsets) // 8))
        offs = np.frombuffer(mm, dtype="<i8", count=n_tab, offset=off_offsets).astype(np.int64) \
            if n_tab else np.zeros(0, np.int64)
        self._offsets = offs
        n = 0
        self._ann = []
        for k in range(n_tab):
            o = int(offs[k])
            if o < 0 or o + 8 > size:
                break
            ann = struct.unpack_from("<I", mm, o)[0]
            if ann < 8 or o + ann > size:
                break
            isz = struct.unpack_from("<I", mm, o + ann - 4)[0]
            if isz == 0 or o + ann + isz > size:
                break
            self._ann.append((o + ann, isz))
            n += 1
        self._n = n
        if n:
            start, isz = self._ann[0]
            npix = w * h * (3 if self._colour else 1)
            bits = isz * 8 // npix if npix else 0
            if bits not in (8, 10, 12, 16) or (isz * 8) % npix:
                raise InputError(f"image 0 holds {isz} bytes for {w}x{h} pixels: not 8, 10, 12 or "
                                 f"16 bits per pixel", p)
            self._stored_bits = bits
        self._finish_open()

    def _read(self, i: int) -> np.ndarray:
        start, isz = self._ann[i]
        h, w = self.frame_shape
        raw = self._mm[start:start + isz]
        bits = self._stored_bits
        if isz * 8 != bits * h * w * (3 if self._colour else 1):
            raise InputError(f"image {i} has {isz} bytes, image 0 has a different size", str(self.path))
        if bits == 8:
            a = np.array(raw)
        elif bits == 16:
            a = np.frombuffer(raw, dtype="<u2").astype(np.uint16)
        else:
            a = np.empty(h * w * (3 if self._colour else 1), dtype=np.uint16)
            (unpack10 if bits == 10 else unpack12)(np.ascontiguousarray(raw), a)
        if self._colour:
            a = to_grey(a.reshape(h, w, 3)[::-1])
        else:
            a = a.reshape(h, w)
            if bits in (8, 16):
                a = a[::-1]
        return np.ascontiguousarray(a)

    def close(self) -> None:
        self._mm = None
        super().close()


def write_cine(path: Path, frames, fps: float, bit_depth: int = 8, packed: bool = False,
               clip: bool = False) -> Path:
    """Write a minimal uncompressed grey CINE readable by this package and by pims.

    ``bit_depth`` 8 (8-bit pixels) or 10..16 (16-bit words, RealBPP =
    ``bit_depth``); ``packed=True`` with 10 or 12 bit packs the pixels as
    Phantom's packed formats do.  CINE stores an integer frame rate: ``fps``
    must be a whole number.
    """
    if abs(float(fps) - round(float(fps))) > 1e-9 or round(float(fps)) < 1:
        raise ParameterError(f"CINE stores a whole number of frames per second; got fps={fps}", str(path))
    if packed and bit_depth not in (10, 12):
        raise ParameterError("packed CINE is 10 or 12 bit", str(path))
    fps_i = int(round(float(fps)))
    tmp_data = _tmp_name(path.with_name(path.name + ".data"))
    tmp = _tmp_name(path)
    n = 0
    shape = None
    stored = 8 if bit_depth == 8 else (bit_depth if packed else 16)
    try:
        with open(tmp_data, "wb") as fd:
            for f in checked_frames(frames, bit_depth, str(path), clip):
                shape = f.shape
                if stored == 8:
                    data = f[::-1].tobytes()
                elif stored == 16:
                    data = f[::-1].astype("<u2").tobytes()
                else:
                    per = 2 if stored == 12 else 4
                    if f.size % per:
                        raise ParameterError(f"{stored}-bit packed CINE needs a pixel count divisible by "
                                             f"{per}, got {f.shape[0]}x{f.shape[1]}", str(path))
                    out = np.empty(f.size * stored // 8, dtype=np.uint8)
                    (pack12 if stored == 12 else pack10)(f.ravel(), out)
                    data = out.tobytes()
                fd.write(struct.pack("<II", 8, len(data)))
                fd.write(data)
                n += 1
        h, w = shape
        img_size = h * w * stored // 8
        now = int(time.time())
        trig = (now << 32)
        tagged = (struct.pack("<IHH", 8 + 8 * n, 1002, 1)
                  + b"".join(struct.pack("<Q", trig + int(round(k / fps_i * 2**32))) for k in range(n))
                  + struct.pack("<IHH", 8 + 4 * n, 1003, 0)
                  + struct.pack(f"<{n}I", *([int(2**32 / fps_i / 2)] * n)))
        off_setup = HEADER.size + BITMAP.size
        off_offsets = off_setup + SETUP_LENGTH + len(tagged)
        first_img = off_offsets + 8 * n
        setup = bytearray(SETUP_LENGTH)
        vals = {"frame_rate_16": min(fps_i, 65535), "mark": b"ST", "length": SETUP_LENGTH,
                "im_width": w, "im_height": h, "frame_rate": fps_i, "software_version": 702,
                "cfa": 0, "real_bpp": bit_depth}
        for name, v in vals.items():
            off, fmt = SETUP_OFF[name]
            struct.pack_into(fmt, setup, off, v)
        with open(tmp, "wb") as fo:
            fo.write(HEADER.pack(b"CI", HEADER.size, 0, 1, 0, n, 0, n, HEADER.size, off_setup,
                                 off_offsets, trig))
            fo.write(BITMAP.pack(40, w, h, 1, 8 if stored == 8 else 16, 0, img_size, 0, 0, 0,
                                 1 << bit_depth))
            fo.write(bytes(setup))
            fo.write(tagged)
            fo.write(np.arange(n, dtype="<i8").__mul__(8 + img_size).__add__(first_img).tobytes())
            with open(tmp_data, "rb") as fd:
                shutil.copyfileobj(fd, fo, 1 << 22)
        os.replace(tmp, path)
    finally:
        for t in (tmp, tmp_data):
            if t.exists():
                t.unlink()
    return path
