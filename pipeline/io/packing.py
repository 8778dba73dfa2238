"""Bit packing of 10- and 12-bit pixels (big-endian bit order, as Photron and Phantom write them).

Compiled kernels (numba); each works on one frame's flat arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def unpack12(raw: np.ndarray, out: np.ndarray) -> None:
    """Bytes ``(3k,)`` -> uint16 pixels ``(2k,)``: two 12-bit pixels in three bytes."""
    for k in range(out.size // 2):
        b0 = np.uint16(raw[3 * k])
        b1 = np.uint16(raw[3 * k + 1])
        b2 = np.uint16(raw[3 * k + 2])
        out[2 * k] = (b0 << 4) | (b1 >> 4)
        out[2 * k + 1] = ((b1 & 15) << 8) | b2


@njit(cache=True)
def pack12(pix: np.ndarray, out: np.ndarray) -> None:
    """uint16 pixels ``(2k,)`` (values < 4096) -> bytes ``(3k,)``."""
    for k in range(pix.size // 2):
        a = pix[2 * k]
        b = pix[2 * k + 1]
        out[3 * k] = np.uint8(a >> 4)
        out[3 * k + 1] = np.uint8(((a & 15) << 4) | (b >> 8))
        out[3 * k + 2] = np.uint8(b & 255)


@njit(cache=True)
def unpack10(raw: np.ndarray, out: np.ndarray) -> None:
    """Bytes ``(5k,)`` -> uint16 pixels ``(4k,)``: four 10-bit pixels in five bytes."""
    for k in range(out.size // 4):
        a0 = np.uint16(raw[5 * k])
        a1 = np.uint16(raw[5 * k + 1])
        a2 = np.uint16(raw[5 * k + 2])
        a3 = np.uint16(raw[5 * k + 3])
        a4 = np.uint16(raw[5 * k + 4])
        out[4 * k] = (a0 << 2) | (a1 >> 6)
        out[4 * k + 1] = ((a1 & 63) << 4) | (a2 >> 4)
        out[4 * k + 2] = ((a2 & 15) << 6) | (a3 >> 2)
        out[4 * k + 3] = ((a3 & 3) << 8) | a4


@njit(cache=True)
def pack10(pix: np.ndarray, out: np.ndarray) -> None:
    """uint16 pixels ``(4k,)`` (values < 1024) -> bytes ``(5k,)``."""
    for k in range(pix.size // 4):
        b0 = pix[4 * k]
        b1 = pix[4 * k + 1]
        b2 = pix[4 * k + 2]
        b3 = pix[4 * k + 3]
        out[5 * k] = np.uint8(b0 >> 2)
        out[5 * k + 1] = np.uint8(((b0 & 3) << 6) | (b1 >> 4))
        out[5 * k + 2] = np.uint8(((b1 & 15) << 4) | (b2 >> 6))
        out[5 * k + 3] = np.uint8(((b2 & 63) << 2) | (b3 >> 8))
        out[5 * k + 4] = np.uint8(b3 & 255)
