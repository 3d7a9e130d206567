"""Numba kernels measuring one component of label pixels: opening, pieces, holes, centroid.

:func:`_measure_component` gets the pixels of one 8-connected component that
:func:`tracking.blob_kernels.find_blobs` grew, opens it with a 3x3 square (noise and thin
links go), splits what is left into 8-connected pieces, fills each piece's holes (a
highlight inside a label is still the label) and gives its area and saturation-weighted
centroid over the piece grown by one pixel, so that the soft edge a codec leaves counts too.
All work is on small local arrays round the component, with a two-pixel margin.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .pixel_kernels import HSV_SHIFT, LABEL_MASK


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


@njit(cache=True, nogil=True)
def mask_roundness(mask):
    """Return the ratio (0-1) of the smaller to the larger variance of the non-zero pixels
    of ``mask`` (h, w), 0 for an empty mask; the moments as ``cv2.moments(mask, True)``
    gives them."""
    m00, m10, m01, m20, m11, m02 = 0, 0, 0, 0, 0, 0
    for y in range(mask.shape[0]):
        for x in range(mask.shape[1]):
            if mask[y, x]:
                m00 += 1
                m10 += x
                m01 += y
                m20 += x * x
                m11 += x * y
                m02 += y * y
    if m00 <= 0:
        return 0.0
    inv_m00 = 1.0 / m00
    cx, cy = m10 * inv_m00, m01 * inv_m00
    return variance_ratio((m20 - m10 * cx) / m00, (m02 - m01 * cy) / m00, (m11 - m10 * cy) / m00)


@njit(cache=True, nogil=True)
def variance_ratio(vxx, vyy, vxy):
    """Return the smaller over the larger eigenvalue (0-1) of the covariance
    ``[[vxx, vxy], [vxy, vyy]]``: 1 for a round spread, less for an elongated or cut one."""
    spread = np.hypot(vxx - vyy, 2 * vxy)
    return (vxx + vyy - spread) / max(vxx + vyy + spread, 1e-12)
