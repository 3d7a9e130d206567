"""Numba kernel for a blob of several colours: each colour's pieces measured apart.

Where labels of different colours touch, :func:`tracking.blob_kernels.find_blobs` returns
one blob holding both. :func:`measure_pieces` splits it: on a patch round the blob (a margin
of a few pixels, to see the labels beside it) every 8-connected piece of one label inside
the blob is measured with a saturation-weighted centroid over the piece grown by one pixel,
the growth going into background only, never into a touching label of another colour. It
also reports which labels lie within the margin of each piece, so that the caller can tell
the blended edge between two labels (which can take a third label's hue) from a label.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .pixel_kernels import HSV_SHIFT, _label_of

_NEIGHBOURS_Y = np.array([-1, -1, -1, 0, 0, 1, 1, 1], np.int64)
_NEIGHBOURS_X = np.array([-1, 0, 1, -1, 1, -1, 0, 1], np.int64)


@njit(cache=True, nogil=True)
def measure_pieces(frame, box, filled, margin, lut, bounds, s_table, h_table, rim_floor,
                   min_area):
    """Return the pieces of each label inside one blob of several colours.

    Parameters
    ----------
    frame : ndarray (H, W, 3) uint8 BGR
    box : ndarray (4,) int64, x0, y0, width, height of the blob's mask
    filled : ndarray (height, width) uint8, the blob's filled mask (non-zero inside)
    margin : pixels round the blob in which neighbouring labels are seen
    lut, bounds, s_table, h_table, rim_floor, min_area : as for
        :func:`tracking.blob_kernels.find_blobs`

    Returns
    -------
    labels : ndarray (P,) int64, label index of each piece
    stats : ndarray (P, 3), x, y (full-frame pixels) and area of each piece
    touching : ndarray (P, L) bool, the labels within ``margin`` of each piece
    regions : ndarray (P, ph, pw) uint8, each piece's pixels (255) on the patch
    origin : ndarray (2,) int64, the patch's top-left pixel (x, y)
    """
    height, width = frame.shape[0], frame.shape[1]
    x0, y0, w, h = box[0], box[1], box[2], box[3]
    sx0, sy0 = max(x0 - margin, 0), max(y0 - margin, 0)
    sx1, sy1 = min(x0 + w + margin, width), min(y0 + h + margin, height)
    ph, pw = sy1 - sy0, sx1 - sx0
    ids = np.zeros((ph, pw), np.int64)
    weights = np.zeros((ph, pw))
    inside = np.zeros((ph, pw), np.bool_)
    for i in range(ph):
        for j in range(pw):
            fy, fx = sy0 + i, sx0 + j
            ids[i, j] = _label_of(frame, fy, fx, lut, bounds, s_table, h_table)
            b, g, r = (np.int64(frame[fy, fx, 0]), np.int64(frame[fy, fx, 1]),
                       np.int64(frame[fy, fx, 2]))
            v = max(b, g, r)
            saturation = ((v - min(b, g, r)) * s_table[v] + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT
            weights[i, j] = max(saturation - rim_floor, 0)
            by, bx = fy - y0, fx - x0
            inside[i, j] = 0 <= by < h and 0 <= bx < w and filled[by, bx] != 0
    n_labels = bounds.shape[0] - 1
    piece = np.zeros((ph, pw), np.int64)
    queue = np.empty(ph * pw, np.int64)
    starts = np.empty(ph * pw, np.int64)
    sizes = np.empty(ph * pw, np.int64)
    n_pieces = 0
    for i in range(ph):
        for j in range(pw):
            if inside[i, j] and ids[i, j] and not piece[i, j]:
                sizes[n_pieces] = _flood(ids, inside, piece, n_pieces + 1, i, j, queue)
                starts[n_pieces] = i * pw + j
                n_pieces += 1
    labels = np.empty(n_pieces, np.int64)
    stats = np.empty((n_pieces, 3))
    touching = np.zeros((n_pieces, n_labels), np.bool_)
    regions = np.zeros((n_pieces, ph, pw), np.uint8)
    kept = 0
    near = np.empty((ph, pw), np.bool_)
    ring = np.empty((ph, pw), np.bool_)
    for k in range(n_pieces):
        if sizes[k] < min_area:
            continue
        number = k + 1
        own = ids[starts[k] // pw, starts[k] % pw]
        _mark_round(piece, number, margin, near, ring, regions[kept])
        sum_w, sum_x, sum_y, plain_n, plain_x, plain_y = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for i in range(ph):
            for j in range(pw):
                if near[i, j] and ids[i, j]:
                    touching[kept, ids[i, j] - 1] = True
                # The rim grows into background only, never into another colour.
                if ring[i, j] and (ids[i, j] == own or ids[i, j] == 0):
                    sum_w += weights[i, j]
                    sum_x += weights[i, j] * (sx0 + j)
                    sum_y += weights[i, j] * (sy0 + i)
                    plain_n += 1.0
                    plain_x += sx0 + j
                    plain_y += sy0 + i
        labels[kept] = own - 1
        if sum_w > 0:
            stats[kept, 0], stats[kept, 1] = sum_x / sum_w, sum_y / sum_w
        else:
            stats[kept, 0], stats[kept, 1] = plain_x / plain_n, plain_y / plain_n
        stats[kept, 2] = sizes[k]
        kept += 1
    origin = np.array([sx0, sy0], np.int64)
    return labels[:kept], stats[:kept], touching[:kept], regions[:kept], origin


@njit(cache=True, nogil=True)
def split_mixed(frame, labels, stats, boxes, masks, margin, lut, bounds, s_table, h_table,
                rim_floor, min_area, hue_centres, fringe_share, blend_share):
    """Return the blobs of one search with each blob of several colours split into its labels.

    ``labels``, ``stats``, ``boxes`` and ``masks`` are what
    :func:`tracking.blob_kernels.find_blobs` gave (label -1: several colours); the other
    arguments are those of :func:`measure_pieces` and :func:`labels_kept`. The blobs of one
    colour come first, in their order, then the labels kept of each mixed blob, in order.

    Returns
    -------
    centroids : ndarray (N, 2), areas : ndarray (N,), labels : ndarray (N,) int64
    boxes : ndarray (N, 5) int64, as ``boxes``; a split label's mask is its piece
        (:func:`measure_pieces` ``regions``) on the patch round its blob
    masks : ndarray (M,) uint8, ``masks`` followed by the split labels' masks
    """
    plain = np.flatnonzero(labels >= 0)
    mixed = np.flatnonzero(labels < 0)
    parts = []
    total, used = len(plain), len(masks)
    for k in mixed:
        x0, y0, w, h, offset = boxes[k]
        filled = masks[offset:offset + w * h].reshape(h, w)
        part = measure_pieces(frame, boxes[k, :4], filled, margin, lut, bounds, s_table,
                              h_table, rim_floor, min_area)
        kept = np.flatnonzero(labels_kept(part[0], part[1][:, 2].copy(), part[2],
                                          hue_centres, fringe_share, blend_share))
        parts.append((part, kept))
        total += len(kept)
        used += len(kept) * part[3].shape[1] * part[3].shape[2]
    out_centroids = np.empty((total, 2))
    out_areas = np.empty(total)
    out_labels = np.empty(total, np.int64)
    out_boxes = np.empty((total, 5), np.int64)
    out_masks = np.empty(used, np.uint8)
    out_masks[:len(masks)] = masks
    for i in range(len(plain)):
        k = plain[i]
        out_centroids[i, 0], out_centroids[i, 1], out_areas[i] = stats[k, 0], stats[k, 1], stats[k, 2]
        out_labels[i] = labels[k]
        out_boxes[i] = boxes[k]
    row, used = len(plain), len(masks)
    for (piece_labels, piece_stats, _, regions, origin), kept in parts:
        ph, pw = regions.shape[1], regions.shape[2]
        for k in kept:
            out_centroids[row, 0], out_centroids[row, 1] = piece_stats[k, 0], piece_stats[k, 1]
            out_areas[row], out_labels[row] = piece_stats[k, 2], piece_labels[k]
            out_boxes[row, 0], out_boxes[row, 1] = origin[0], origin[1]
            out_boxes[row, 2], out_boxes[row, 3], out_boxes[row, 4] = pw, ph, used
            out_masks[used:used + ph * pw] = regions[k].ravel()
            row += 1
            used += ph * pw
    return out_centroids, out_areas, out_labels, out_boxes, out_masks


@njit(cache=True, nogil=True)
def _flood(ids, inside, piece, number, i, j, queue):
    """Mark the 8-connected pixels of label ``ids[i, j]`` inside the blob; return how many."""
    ph, pw = ids.shape
    value = ids[i, j]
    queue[0] = i * pw + j
    piece[i, j] = number
    head, n = 0, 1
    while head < n:
        py, px = queue[head] // pw, queue[head] % pw
        head += 1
        for d in range(8):
            ny, nx = py + _NEIGHBOURS_Y[d], px + _NEIGHBOURS_X[d]
            if (0 <= ny < ph and 0 <= nx < pw and inside[ny, nx] and ids[ny, nx] == value
                    and not piece[ny, nx]):
                piece[ny, nx] = number
                queue[n] = ny * pw + nx
                n += 1
    return n


@njit(cache=True, nogil=True)
def _mark_round(piece, number, margin, near, ring, region):
    """Mark the pixels of piece ``number`` (``region``, 255), those within one pixel of it
    (``ring``) and those within ``margin`` (``near``, a square neighbourhood)."""
    ph, pw = piece.shape
    near[:] = False
    ring[:] = False
    for i in range(ph):
        for j in range(pw):
            if piece[i, j] != number:
                continue
            region[i, j] = 255
            near[max(i - margin, 0):i + margin + 1, max(j - margin, 0):j + margin + 1] = True
            ring[max(i - 1, 0):i + 2, max(j - 1, 0):j + 2] = True


@njit(cache=True, nogil=True)
def labels_kept(labels, areas, touching, hue_centres, fringe_share, blend_share):
    """Return (P,) bool: which pieces of a blob of several colours are labels.

    A piece smaller than ``fringe_share`` of the blob's largest is the blended edge
    between two labels, and so is one smaller than ``blend_share`` of it whose hue
    (``hue_centres``, OpenCV units, per label) lies between the hues of two labels it
    touches (the short way round the hue circle).
    """
    largest = 0.0
    for k in range(len(areas)):
        largest = max(largest, areas[k])
    kept = np.zeros(len(areas), np.bool_)
    for k in range(len(areas)):
        if areas[k] < fringe_share * largest:
            continue
        kept[k] = not (areas[k] < blend_share * largest
                       and _is_blend(labels[k], touching[k], hue_centres))
    return kept


@njit(cache=True, nogil=True)
def _is_blend(label, touching, hue_centres):
    hue = hue_centres[label]
    for a in range(len(touching)):
        if not touching[a] or a == label:
            continue
        for b in range(a + 1, len(touching)):
            if not touching[b] or b == label:
                continue
            ha, hb = hue_centres[a], hue_centres[b]
            span = (hb - ha) % 180
            if span > 90:  # the short way round goes from b to a
                ha, span = hb, 180 - span
            if 0 < (hue - ha) % 180 < span:
                return True
    return False
