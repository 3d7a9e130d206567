"""Numba kernels of label detection: OpenCV's 8-bit HSV per pixel, and blobs grown from seeds.

:func:`find_blobs` does in one pass what ``cvtColor``, a hue lookup table, ``inRange``, a
3x3 opening, ``findContours`` and ``moments`` did on a whole search window, but only where
labels are: it tests every third pixel of every third row of the search rectangles
(after a 3x3 opening a blob holds a 3x3 square, hence such a pixel), grows each hit to its
8-connected component of label pixels over the whole frame (a blob cut by a window edge is
measured whole), opens it, and measures each opened piece. Pixels are tested once per call,
remembered in frame-sized scratch arrays stamped with the call's number, so no array is
cleared per frame.

HSV is computed exactly as OpenCV's 8-bit ``COLOR_BGR2HSV`` (hue 0-179, fixed-point
division tables with 12 fractional bits; conventions in :mod:`tracking.markers`), so the
thresholds mean what they mean elsewhere.
"""

from __future__ import annotations

import numpy as np
from numba import njit

HSV_SHIFT = 12
"""Fractional bits of OpenCV's fixed-point HSV division tables."""

STATUS_OK = 0
STATUS_FULL = 1
""":func:`find_blobs` ran out of room in its output arrays; call again with bigger ones."""

SEED_STEP = 3
"""Seeds are tested on a grid of this step: after a 3x3 opening every blob holds a 3x3
square of label pixels, and every 3x3 square holds exactly one point of a 3-pixel grid."""

STAMP_SHIFT = 8
LABEL_MASK = 0xFF
"""A pixel's state packs ((2 * stamp + in a component) << 8) | (1 + label index): one
int32 per pixel, so that the few pixels round each blob touch few cache lines."""

MAX_STAMP = 2 ** 22 - 1
"""Calls with one state array before it must be cleared (stamps fit in the int32)."""

_NEIGHBOURS_Y = np.array([-1, -1, -1, 0, 0, 1, 1, 1], np.int64)
_NEIGHBOURS_X = np.array([-1, 0, 1, -1, 1, -1, 0, 1], np.int64)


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
                # pixels (the few that follow read the scratch arrays).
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


@njit(cache=True, nogil=True)
def _measure_component(frame, queue, n, state, s_table, rim_floor, min_area,
                       out_label, out_stats, out_box, masks, count, used):
    """Open one component of label pixels and measure each piece that survives.

    Returns (count, used, full): the blobs and mask bytes written so far, and whether the
    output ran out of room.
    """
    height, width = frame.shape[0], frame.shape[1]
    bx0, by0, bx1, by1 = width, height, -1, -1
    for i in range(n):
        py, px = np.int64(queue[i, 0]), np.int64(queue[i, 1])
        bx0, bx1, by0, by1 = min(bx0, px), max(bx1, px), min(by0, py), max(by1, py)
    if (bx1 - bx0 + 1) < 3 or (by1 - by0 + 1) < 3:
        return count, used, False  # nothing this thin survives the opening
    # Local arrays with a 2-pixel margin: the opening, the pieces, the hole fill and the
    # grown rim all stay inside.
    ox, oy = bx0 - 2, by0 - 2
    lw, lh = bx1 - bx0 + 5, by1 - by0 + 5
    inside = np.zeros((lh, lw), np.uint8)
    for i in range(n):
        inside[queue[i, 0] - oy, queue[i, 1] - ox] = 1
    opened = _opening(inside, ox, oy, width, height)
    piece = np.zeros((lh, lw), np.int32)
    local_queue = np.empty((lh * lw, 2), np.int64)
    stack = np.empty((lh * lw, 2), np.int64)
    pieces = 0
    for ly in range(lh):
        for lx in range(lw):
            if not opened[ly, lx] or piece[ly, lx]:
                continue
            pieces += 1
            m = _piece(opened, piece, pieces, ly, lx, local_queue, stack)
            if count >= out_label.shape[0]:
                return count, used, True
            ok, used = _measure_piece(frame, piece, pieces, local_queue, m, ox, oy,
                                      state, s_table, rim_floor, min_area,
                                      out_label, out_stats, out_box, masks, count, used)
            if used < 0:
                return count, 0, True
            if ok:
                count += 1
    return count, used, False


@njit(cache=True, nogil=True)
def _opening(inside, ox, oy, width, height):
    """Return the 3x3 opening of ``inside`` (local pixels; (ox, oy) is its corner in the
    frame). Pixels beyond the image count as set for the erosion, as OpenCV's default
    border does; the opening keeps only pixels in the image. Both steps are separable.
    """
    lh, lw = inside.shape
    in_image = np.zeros((lh, lw), np.uint8)
    in_image[max(-oy, 0):min(height - oy, lh), max(-ox, 0):min(width - ox, lw)] = 1
    solid = inside | (1 - in_image)
    rows = np.zeros((lh, lw), np.uint8)
    for ly in range(lh):
        for lx in range(1, lw - 1):
            rows[ly, lx] = solid[ly, lx - 1] & solid[ly, lx] & solid[ly, lx + 1]
    core = np.zeros((lh, lw), np.uint8)
    for ly in range(1, lh - 1):
        for lx in range(lw):
            core[ly, lx] = rows[ly - 1, lx] & rows[ly, lx] & rows[ly + 1, lx] & inside[ly, lx]
    for ly in range(lh):
        for lx in range(1, lw - 1):
            rows[ly, lx] = core[ly, lx - 1] | core[ly, lx] | core[ly, lx + 1]
    opened = np.zeros((lh, lw), np.uint8)
    for ly in range(1, lh - 1):
        for lx in range(lw):
            opened[ly, lx] = (rows[ly - 1, lx] | rows[ly, lx] | rows[ly + 1, lx]) & in_image[ly, lx]
    return opened


@njit(cache=True, nogil=True)
def _piece(opened, piece, number, ly, lx, local_queue, stack):
    """Mark the 8-connected piece of ``opened`` holding (ly, lx) with ``number``, listing its
    pixels in ``local_queue``; return its size.

    A scanline fill, as :func:`_grow`. Opened pixels never lie on the border of the local
    arrays (their margin is two pixels), so neighbours need no bounds checks.
    """
    local_queue[0, 0], local_queue[0, 1] = ly, lx
    stack[0, 0], stack[0, 1] = ly, lx
    piece[ly, lx] = number
    n, top = 1, 1
    while top > 0:
        top -= 1
        ry, rx = stack[top, 0], stack[top, 1]
        left = rx
        while opened[ry, left - 1] and not piece[ry, left - 1]:
            left -= 1
            piece[ry, left] = number
            local_queue[n, 0], local_queue[n, 1] = ry, left
            n += 1
        right = rx
        while opened[ry, right + 1] and not piece[ry, right + 1]:
            right += 1
            piece[ry, right] = number
            local_queue[n, 0], local_queue[n, 1] = ry, right
            n += 1
        for ny in (ry - 1, ry + 1):
            in_run = False
            for nx in range(left - 1, right + 2):
                free = opened[ny, nx] and not piece[ny, nx]
                if free and not in_run:
                    piece[ny, nx] = number
                    local_queue[n, 0], local_queue[n, 1] = ny, nx
                    stack[top, 0], stack[top, 1] = ny, nx
                    n += 1
                    top += 1
                in_run = free
    return n


@njit(cache=True, nogil=True)
def _measure_piece(frame, piece, number, local_queue, m, ox, oy, state, s_table,
                   rim_floor, min_area, out_label, out_stats, out_box, masks, count, used):
    """Measure one opened piece into row ``count`` of the outputs; return (kept, mask bytes used).

    The piece's holes are filled (a highlight inside a label is still the label), its area
    counted, and its centroid weighted by saturation above ``rim_floor`` over the filled
    piece grown by one pixel, so that the soft edge a codec leaves counts too.
    """
    height, width = frame.shape[0], frame.shape[1]
    lh, lw = piece.shape
    px0, py0, px1, py1 = lw, lh, -1, -1
    label = -2
    for i in range(m):
        py, px = local_queue[i, 0], local_queue[i, 1]
        px0, px1, py0, py1 = min(px0, px), max(px1, px), min(py0, py), max(py1, py)
        value = np.int64(state[py + oy, px + ox] & LABEL_MASK) - 1
        label = value if label == -2 or label == value else -1
    filled = _filled(piece, number, px0, py0, px1, py1)
    fh, fw = filled.shape
    area = 0
    for i in range(fh):
        for j in range(fw):
            area += filled[i, j]
    if area < min_area:
        return False, used
    if used + fh * fw > masks.shape[0]:
        return False, -1
    grown = _dilated(filled)
    sum_w, sum_x, sum_y, plain_n, plain_x, plain_y = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for gy in range(fh + 2):
        fy = gy - 1 + py0 + oy
        for gx in range(fw + 2):
            fx = gx - 1 + px0 + ox
            if not grown[gy, gx] or fy < 0 or fx < 0 or fy >= height or fx >= width:
                continue
            b, g, r = (np.int64(frame[fy, fx, 0]), np.int64(frame[fy, fx, 1]),
                       np.int64(frame[fy, fx, 2]))
            v = max(b, g, r)
            saturation = ((v - min(b, g, r)) * s_table[v] + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT
            w = max(saturation - rim_floor, 0)
            sum_w += w
            sum_x += w * fx
            sum_y += w * fy
            plain_n += 1.0
            plain_x += fx
            plain_y += fy
    if sum_w > 0:
        cx, cy = sum_x / sum_w, sum_y / sum_w
    else:
        cx, cy = plain_x / plain_n, plain_y / plain_n
    out_label[count] = label
    out_stats[count, 0], out_stats[count, 1], out_stats[count, 2] = cx, cy, area
    out_box[count, 0], out_box[count, 1] = px0 + ox, py0 + oy
    out_box[count, 2], out_box[count, 3], out_box[count, 4] = fw, fh, used
    for i in range(fh):
        for j in range(fw):
            masks[used + i * fw + j] = 255 * filled[i, j]
    return True, used + fh * fw


@njit(cache=True, nogil=True)
def _dilated(mask):
    """Return the (h + 2, w + 2) 3x3 dilation of a (h, w) 0/1 mask, one pixel larger a side."""
    fh, fw = mask.shape
    out = np.zeros((fh + 2, fw + 2), np.uint8)
    for i in range(fh):
        for j in range(fw):
            if mask[i, j]:
                for dy in range(3):
                    for dx in range(3):
                        out[i + dy, j + dx] = 1
    return out


@njit(cache=True, nogil=True)
def _filled(piece, number, px0, py0, px1, py1):
    """Return the (h, w) uint8 mask (0/1) of piece ``number`` in its box, holes filled.

    A piece whose every row is one run of pixels has no holes (a hole's row would hold
    piece pixels on both sides of it); that is most labels. Otherwise background is
    whatever a 4-connected walk from outside the box reaches without crossing the piece
    (the complement of 8-connected foreground); the rest is the piece.
    """
    fh, fw = py1 - py0 + 1, px1 - px0 + 1
    filled = np.zeros((fh, fw), np.uint8)
    runs = True
    for i in range(fh):
        first, last, count = -1, -1, 0
        for j in range(fw):
            if piece[py0 + i, px0 + j] == number:
                filled[i, j] = 1
                first = j if first < 0 else first
                last = j
                count += 1
        runs &= count == last - first + 1
    if runs:
        return filled
    outside = np.zeros((fh + 2, fw + 2), np.uint8)  # 1-pixel frame: the walk starts there
    walk = np.empty((fh + 2) * (fw + 2), np.int64)
    walk[0] = 0
    outside[0, 0] = 1
    head, n = 0, 1
    while head < n:
        wy, wx = divmod(walk[head], fw + 2)
        head += 1
        for d in range(4):
            ny = wy + (-1 if d == 0 else 1 if d == 1 else 0)
            nx = wx + (-1 if d == 2 else 1 if d == 3 else 0)
            if ny < 0 or nx < 0 or ny >= fh + 2 or nx >= fw + 2 or outside[ny, nx]:
                continue
            inner = 1 <= ny <= fh and 1 <= nx <= fw
            if inner and piece[py0 + ny - 1, px0 + nx - 1] == number:
                continue
            outside[ny, nx] = 1
            walk[n] = ny * (fw + 2) + nx
            n += 1
    filled = np.empty((fh, fw), np.uint8)
    for i in range(fh):
        for j in range(fw):
            filled[i, j] = 1 - outside[i + 1, j + 1]
    return filled
