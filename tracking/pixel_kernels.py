"""Numba kernels of one pixel's colour: OpenCV's 8-bit HSV, the label test, a packed state.

HSV is computed exactly as OpenCV's 8-bit ``COLOR_BGR2HSV`` (hue 0-179, fixed-point
division tables with 12 fractional bits; conventions in :mod:`tracking.markers`), so the
thresholds mean what they mean elsewhere (a test checks all 16.7 million colours).
A pixel's label is tested once per search and remembered in a frame-sized int32 state
array stamped with the search's number (:func:`pack`), so no array is cleared per frame.
"""

from __future__ import annotations

import numpy as np
from numba import njit

HSV_SHIFT = 12
"""Fractional bits of OpenCV's fixed-point HSV division tables."""

STAMP_SHIFT = 8
LABEL_MASK = 0xFF
"""A pixel's state packs ((2 * stamp + in a component) << 8) | (1 + label index): one
int32 per pixel, so that the few pixels round each blob touch few cache lines."""

MAX_STAMP = 2 ** 22 - 1
"""Calls with one state array before it must be cleared (stamps fit in the int32)."""


def hsv_division_tables() -> tuple[np.ndarray, np.ndarray]:
    """Return OpenCV's (256,) int32 tables ``round(255 * 4096 / v)`` and ``round(30 * 4096 / d)``
    (S and H of 8-bit BGR2HSV with hue 0-179; entry 0 is 0)."""
    i = np.arange(256, dtype=float)
    with np.errstate(divide="ignore"):
        s_table = np.where(i > 0, np.rint((255 << HSV_SHIFT) / i), 0)
        h_table = np.where(i > 0, np.rint((180 << HSV_SHIFT) / (6 * i)), 0)
    return s_table.astype(np.int32), h_table.astype(np.int32)


@njit(cache=True, nogil=True)
def bgr_to_hsv(image: np.ndarray, s_table: np.ndarray, h_table: np.ndarray) -> np.ndarray:
    """Return the (H, W, 3) uint8 HSV of a BGR image, bit for bit as OpenCV's 8-bit BGR2HSV."""
    out = np.empty_like(image)
    for y in range(image.shape[0]):
        for x in range(image.shape[1]):
            h, s, v = _hsv(image, y, x, s_table, h_table)
            out[y, x, 0], out[y, x, 1], out[y, x, 2] = h, s, v
    return out


@njit(cache=True, nogil=True)
def _hsv(frame, y, x, s_table, h_table):
    b, g, r = np.int64(frame[y, x, 0]), np.int64(frame[y, x, 1]), np.int64(frame[y, x, 2])
    v = max(b, g, r)
    diff = v - min(b, g, r)
    s = (diff * s_table[v] + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT
    if v == r:
        h = g - b
    elif v == g:
        h = b - r + 2 * diff
    else:
        h = r - g + 4 * diff
    h = (h * h_table[diff] + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT
    if h < 0:
        h += 180
    return h, s, v


@njit(cache=True, nogil=True)
def _label_of(frame, y, x, lut, bounds, s_table, h_table):
    """Return 1 + the label index of pixel (y, x), 0 for none.

    ``bounds`` row k holds S low, S high, V low, V high of label k - 1; row 0 the loosest.
    """
    h, s, v = _hsv(frame, y, x, s_table, h_table)
    if s < bounds[0, 0]:  # row 0: the loosest S of all labels, a quick refusal
        return 0
    k = np.intp(lut[h])
    if k == 0:
        return 0
    # Non-short-circuit tests: numba 0.68 compiles a chain of `or` on a computed row, or
    # an early return before the inlined HSV, some 30 times slower (measured).
    inside = ((s >= bounds[k, 0]) & (s <= bounds[k, 1]) & (v >= bounds[k, 2])
              & (v <= bounds[k, 3]))
    return k if inside else 0


@njit(cache=True, nogil=True, inline="always")
def pack(stamp, grown, label):
    """Return the state of a pixel tested by call ``stamp`` (see :data:`STAMP_SHIFT`)."""
    return np.int32(((2 * stamp + (1 if grown else 0)) << STAMP_SHIFT) | label)


@njit(cache=True, nogil=True)
def label_pixels(frame, lut, bounds, s_table, h_table) -> np.ndarray:
    """Return (H, W) uint8: 1 + the label index of each pixel of ``frame``, 0 for none."""
    out = np.zeros(frame.shape[:2], np.uint8)
    for y in range(frame.shape[0]):
        for x in range(frame.shape[1]):
            out[y, x] = _label_of(frame, y, x, lut, bounds, s_table, h_table)
    return out
