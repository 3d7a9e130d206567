"""Numba kernel of the label search: blobs grown from seeds in search rectangles.

:func:`find_blobs` does in one pass what ``cvtColor``, a hue lookup table, ``inRange``, a
3x3 opening, ``findContours`` and ``moments`` did on a whole search window, but only where
labels are: it tests every third pixel of every third row of the union of the search
rectangles (after a 3x3 opening a blob holds a 3x3 square, hence such a pixel), grows each
hit to its 8-connected component of label pixels over the whole frame by a scanline fill
(a blob cut by a window edge is measured whole), and measures it
(:mod:`tracking.blob_measure`). Pixel colour and the per-pixel state are
:mod:`tracking.pixel_kernels`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .blob_measure import _measure_component
from .pixel_kernels import (HSV_SHIFT, LABEL_MASK, MAX_STAMP, STAMP_SHIFT,  # noqa: F401
                            _label_of, bgr_to_hsv, hsv_division_tables, label_pixels, pack)

STATUS_OK = 0
STATUS_FULL = 1
""":func:`find_blobs` ran out of room in its output arrays; call again with bigger ones."""

SEED_STEP = 3
"""Seeds are tested on a grid of this step: after a 3x3 opening every blob holds a 3x3
square of label pixels, and every 3x3 square holds exactly one point of a 3-pixel grid."""


@njit(cache=True, nogil=True)
def find_blobs(frame, rects, lut, bounds, s_table, h_table, rim_floor, min_area,
               state, stamp, queue, stack,
               out_label, out_stats, out_box, masks):
    """Find the opened label blobs that reach into ``rects``; return (count, masks used, status).

    Parameters
    ----------
    frame : ndarray (H, W, 3) uint8 BGR
    rects : ndarray (R, 4) int64, (x0, y0, x1, y1) pixels, x1/y1 exclusive, clipped
    lut : ndarray (256,) uint8, 1 + label index per OpenCV hue, 0 for none
    bounds : ndarray (L + 1, 4) int64, per 1 + label index its S low, S high, V low, V high;
        row 0 the loosest S low and V low
    s_table, h_table : from :func:`hsv_division_tables`
    rim_floor : saturation below which a rim pixel weighs nothing
    min_area : smallest blob, pixels
    state : ndarray (H, W) int32, what this call knows of each pixel (see :func:`pack`):
        the call that tested it, whether it is in a component, its label
    stamp : int, this call's number (> every earlier call's, < 2 ** 22)
    queue, stack : ndarray (H * W, 2) int32, room for the pixels (y, x) of one component
    out_label : ndarray (N,) int64, label index of each blob found, -1 where it holds
        several labels (the caller measures those)
    out_stats : ndarray (N, 3) float64, x, y (saturation-weighted centroid, pixels) and area
    out_box : ndarray (N, 5) int64, x0, y0, width, height of the blob's filled mask and its
        offset in ``masks``
    masks : ndarray (M,) uint8, the filled masks (255 inside, 0 outside), row-major
    """
    count, used = 0, 0
    starts = np.empty(rects.shape[0], np.int64)
    ends = np.empty(rects.shape[0], np.int64)
    top, bottom = _rows_spanned(rects)
    for y in range(top + (-top) % SEED_STEP, bottom, SEED_STEP):
        # The rectangles overlap (neighbouring joints): each row is scanned once, over
        # the union of the intervals that cover it.
        k = _intervals_on_row(rects, y, starts, ends)
        reached = 0
        for i in range(k):
            x0 = max(starts[i], reached)
            reached = max(reached, ends[i])
            for x in range(x0 + (-x0) % SEED_STEP, ends[i], SEED_STEP):
                # Most seeds are background: test them first, and remember only the label
                # pixels (the few that follow read the scratch arrays). Nearly all fail
                # the loosest saturation bound, which needs no hue (walk.mp4: 144 of
                # 3765 seeds a frame pass it; its window search takes 10 % less time).
                if _saturation(frame, y, x, s_table) < bounds[0, 0]:
                    continue
                label = _label_of(frame, y, x, lut, bounds, s_table, h_table)
                if label == 0 or state[y, x] >> STAMP_SHIFT == 2 * stamp + 1:
                    continue  # background, or already in a component
                state[y, x] = pack(stamp, True, label)
                n = _grow(frame, y, x, lut, bounds, s_table, h_table, state, stamp, queue,
                          stack)
                count, used, full = _measure_component(
                    frame, queue, n, state, s_table, rim_floor, min_area,
                    out_label, out_stats, out_box, masks, count, used)
                if full:
                    return count, used, STATUS_FULL
    return count, used, STATUS_OK


@njit(cache=True, nogil=True)
def _saturation(frame, y, x, s_table):
    """Return pixel (y, x)'s OpenCV 8-bit saturation (as :func:`tracking.pixel_kernels._hsv`)."""
    b, g, r = np.int64(frame[y, x, 0]), np.int64(frame[y, x, 1]), np.int64(frame[y, x, 2])
    v = max(b, g, r)
    return ((v - min(b, g, r)) * s_table[v] + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT


@njit(cache=True, nogil=True)
def _rows_spanned(rects):
    """Return the first and (exclusive) last row any non-empty rectangle covers."""
    top, bottom = np.int64(2 ** 62), np.int64(0)
    for r in range(rects.shape[0]):
        if rects[r, 2] > rects[r, 0] and rects[r, 3] > rects[r, 1]:
            top, bottom = min(top, rects[r, 1]), max(bottom, rects[r, 3])
    return top, bottom


@njit(cache=True, nogil=True)
def _intervals_on_row(rects, y, starts, ends):
    """Put the x intervals of the rectangles covering row ``y`` in ``starts``/``ends``,
    sorted by start; return how many."""
    k = 0
    for r in range(rects.shape[0]):
        if rects[r, 1] <= y < rects[r, 3] and rects[r, 0] < rects[r, 2]:
            i = k
            while i > 0 and starts[i - 1] > rects[r, 0]:  # insertion sort: a few dozen at most
                starts[i], ends[i] = starts[i - 1], ends[i - 1]
                i -= 1
            starts[i], ends[i] = rects[r, 0], rects[r, 2]
            k += 1
    return k


@njit(cache=True, nogil=True)
def _grow(frame, y, x, lut, bounds, s_table, h_table, state, stamp, queue, stack):
    """Put the 8-connected label pixels joined to (y, x) in ``queue`` (y, x); return how many.

    A scanline fill: each run of label pixels along a row is taken whole, and the rows
    above and below are searched along it (one pixel wider, for 8-connectivity) for the
    runs that continue it, whose first pixels become seeds. A pixel joins the component,
    and ``queue``, when first reached, so ``stack`` (room for every pixel, like ``queue``)
    never holds one twice.
    The label tests are written out here and in :func:`find_blobs`: numba does not inline
    a helper taking these arrays, and such a call per pixel costs ~30x the test.
    """
    height, width = frame.shape[0], frame.shape[1]
    grown = 2 * stamp + 1
    queue[0, 0], queue[0, 1] = y, x
    stack[0, 0], stack[0, 1] = y, x
    n, top = 1, 1
    while top > 0:
        top -= 1
        ry, rx = np.int64(stack[top, 0]), np.int64(stack[top, 1])
        left, right = rx, rx
        for step in (-1, 1):
            cx = rx + step
            while 0 <= cx < width:
                known = state[ry, cx]
                if known >> STAMP_SHIFT == grown:
                    break
                if known >> STAMP_SHIFT == 2 * stamp:
                    label = known & LABEL_MASK
                else:
                    label = _label_of(frame, ry, cx, lut, bounds, s_table, h_table)
                state[ry, cx] = pack(stamp, label != 0, label)
                if not label:
                    break
                queue[n, 0], queue[n, 1] = ry, cx
                n += 1
                cx += step
            if step < 0:
                left = cx + 1
            else:
                right = cx - 1
        for ny in (ry - 1, ry + 1):
            if ny < 0 or ny >= height:
                continue
            in_run = False  # only the first pixel of each run is a seed: its fill takes the rest
            for nx in range(max(left - 1, 0), min(right + 2, width)):
                known = state[ny, nx]
                if known >> STAMP_SHIFT == grown:
                    in_run = False
                    continue
                if known >> STAMP_SHIFT == 2 * stamp:
                    label = known & LABEL_MASK
                else:
                    label = _label_of(frame, ny, nx, lut, bounds, s_table, h_table)
                    state[ny, nx] = pack(stamp, False, label)
                if label and not in_run:
                    state[ny, nx] = pack(stamp, True, label)
                    queue[n, 0], queue[n, 1] = ny, nx
                    stack[top, 0], stack[top, 1] = ny, nx
                    n += 1
                    top += 1
                in_run = label != 0
    return n
