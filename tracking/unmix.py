"""A label's centre from how much of each pixel it covers (colour unmixing).

A pixel on a label's rim is a blend of the label's colour and what lies behind it (skin,
cloth, the room). The detector weighs rim pixels by their saturation, and a bright,
lit background dilutes a blend's saturation more than a dark one: the weights lean away
from the light, and the centroid with them (on the rendered videos by 0.1-0.2 px, always
the same way). Here each pixel's coverage is measured instead: with the label's colour L
(the mean of its middle) and the background B beside the pixel (the mean of a ring just
outside the label, in the pixel's direction; the median over directions where one is
empty), the pixel p covers

    alpha = clip((p - B) . (L - B) / |L - B|^2, 0, 1)

of it, and the centre is the alpha-weighted mean of the pixel positions, measured again
round the new centre if it moved :data:`AGAIN_PX` or more. Where the ring holds the
label's own colour (a same-coloured label beside it, or a background much like it) the
blend cannot be told and the detector's centroid stays.

The tracker measures every detected label so (not merged or rejected ones); one that
may be cut by something in front takes the new centre only where its coverage is round
(:data:`MIN_ROUNDNESS`), since the coverage would count its blend with what hides it.
``benchmarks/track_accuracy.py --extra`` measures what it changes (see the README).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .blob_measure import variance_ratio

BINS = 16
"""Directions round the label in which the background is taken apart."""
RING_PX = (1.0, 3.0)
"""The background ring, from the label's radius plus the first to plus the second, px."""
REACH_PX = 1.0
"""Pixels up to the radius plus this count towards the centre (a rim blurred by the lens,
the codec and motion)."""
MIN_CONTRAST = 0.35
"""A ring direction whose colour lies closer to the label's than this share of the
label's distance from the ring's overall colour leaves the detector's centroid."""
PASSES = 2
"""Measurements, each centred on the one before ..."""
AGAIN_PX = 0.25
"""... while the last moved the centre this far or more."""
MIN_ROUNDNESS = 0.8
"""A label that may be partly hidden takes its new centre only if its coverage spreads at
least this much across its narrowest direction as across its widest (a whole disc: 1)."""
MAX_SHIFT_PX = 1.5
"""A centre this far from the detector's is not trusted (something else is in the window)."""


def unmixed_centres(frame: np.ndarray, points: np.ndarray, areas: np.ndarray,
                    todo: np.ndarray, if_round: np.ndarray | None = None) -> np.ndarray:
    """Return the centres (J, 2) of the labels at ``points``, re-measured by coverage.

    Parameters
    ----------
    frame : ndarray, shape (H, W, 3), uint8 BGR
    points : ndarray, shape (J, 2), pixels, the detector's centroids (NaN where none)
    areas : ndarray, shape (J,), pixels, the blobs' areas (their radius is taken from it)
    todo : ndarray, shape (J,), bool, which labels to re-measure
    if_round : ndarray, shape (J,), bool, or None: labels that may be partly hidden, whose
        new centre counts only if their coverage is round (:data:`MIN_ROUNDNESS`)

    Labels not in ``todo``, too near the frame's edge, or whose blend cannot be told keep
    their point.
    """
    out = np.array(points, dtype=np.float64, copy=True)
    todo = np.asarray(todo, np.bool_)
    min_round = np.zeros(len(out)) if if_round is None else np.where(if_round, MIN_ROUNDNESS, 0.0)
    _unmix(np.ascontiguousarray(frame), out, np.asarray(areas, np.float64), todo, min_round,
           BINS, RING_PX[0], RING_PX[1], REACH_PX, MIN_CONTRAST, MAX_SHIFT_PX, PASSES, AGAIN_PX)
    return out


@njit(cache=True, nogil=True)
def _unmix(frame, points, areas, todo, min_round, bins, ring_in, ring_out, reach,
           min_contrast, max_shift, passes, again):
    for j in range(points.shape[0]):
        if not todo[j] or not (areas[j] > 0) or not np.isfinite(points[j, 0]):
            continue
        radius = math.sqrt(areas[j] / math.pi)
        x0, y0 = points[j, 0], points[j, 1]
        cx, cy, ok, roundness = x0, y0, True, 0.0
        for _ in range(passes):
            bx, by = cx, cy
            cx, cy, ok, roundness = _centre(frame, cx, cy, radius, bins, ring_in, ring_out,
                                            reach, min_contrast)
            if not ok or math.hypot(cx - bx, cy - by) < again:
                break
        if ok and math.hypot(cx - x0, cy - y0) <= max_shift and roundness >= min_round[j]:
            points[j, 0], points[j, 1] = cx, cy


@njit(cache=True, nogil=True, inline="always")
def _median(values, n):
    """Return the median of values[:n] (sorted in place: a few dozen values, no allocation)."""
    for i in range(1, n):
        key = values[i]
        k = i - 1
        while k >= 0 and values[k] > key:
            values[k + 1] = values[k]
            k -= 1
        values[k + 1] = key
    if n % 2:
        return values[n // 2]
    return 0.5 * (values[n // 2 - 1] + values[n // 2])


@njit(cache=True, nogil=True, inline="always")
def _direction(dx, dy, bins):
    """Return the direction bin (0 .. bins - 1) of the offset (dx, dy), by its diamond angle
    (a monotonic stand-in for the angle, 0 to 4 round the circle, with no arctangent)."""
    total = abs(dx) + abs(dy)
    if total == 0.0:
        return 0
    if dy >= 0:
        turn = dy / total if dx >= 0 else 2.0 - dy / total
    else:
        turn = 4.0 + dy / total if dx >= 0 else 2.0 - dy / total
    return min(int(turn * bins / 4.0), bins - 1)


@njit(cache=True, nogil=True)
def _centre(frame, u, v, radius, bins, ring_in, ring_out, reach, min_contrast):
    """Return the coverage-weighted centre of the label round (u, v), whether it could be
    measured, and the coverage's roundness (:func:`~tracking.blob_measure.variance_ratio`
    of its spread): (x, y, ok, roundness)."""
    height, width = frame.shape[0], frame.shape[1]
    r_mid, r_in, r_out, r_use = 0.5 * radius, radius + ring_in, radius + ring_out, radius + reach
    half = int(math.ceil(r_out)) + 1
    ui, vi = int(round(u)), int(round(v))
    if ui - half < 0 or vi - half < 0 or ui + half >= width or vi + half >= height:
        return u, v, False, 0.0
    mid2, in2, out2, use2 = r_mid * r_mid, r_in * r_in, r_out * r_out, r_use * r_use
    rim = np.empty((4 * half * half + 4 * half + 1, 3), np.int64)   # x, y, direction
    back = np.zeros((bins, 3))             # each direction's ring colour (sums, then means)
    counts = np.zeros(bins, np.int64)
    label = np.zeros(3)                    # the middle's colour
    n_mid, n_rim = 0, 0
    mid_x, mid_y, mid_xx, mid_yy, mid_xy = 0.0, 0.0, 0.0, 0.0, 0.0
    for y in range(vi - half, vi + half + 1):
        dy = y - v
        if dy * dy > out2:
            continue
        span = math.sqrt(out2 - dy * dy)
        for x in range(int(math.ceil(u - span)), int(u + span) + 1):
            dx = x - u
            d2 = dx * dx + dy * dy
            if d2 <= mid2:
                for c in range(3):
                    label[c] += frame[y, x, c]
                n_mid += 1
                mid_x += x
                mid_y += y
                mid_xx += dx * dx
                mid_yy += dy * dy
                mid_xy += dx * dy
            elif d2 <= use2:
                rim[n_rim, 0], rim[n_rim, 1] = x, y
                rim[n_rim, 2] = _direction(dx, dy, bins)
                n_rim += 1
            elif d2 >= in2:
                k = _direction(dx, dy, bins)
                for c in range(3):
                    back[k, c] += frame[y, x, c]
                counts[k] += 1
    if counts.sum() < bins:
        return u, v, False, 0.0
    if n_mid == 0:      # a tiny label: its nearest pixel
        for c in range(3):
            label[c] = frame[vi, ui, c]
    else:
        for c in range(3):
            label[c] /= n_mid
    # each direction's mean; the median over directions stands in for an empty one
    scratch = np.empty(bins)
    overall = np.empty(3)
    for c in range(3):
        filled = 0
        for k in range(bins):
            if counts[k]:
                back[k, c] /= counts[k]
                scratch[filled] = back[k, c]
                filled += 1
        overall[c] = _median(scratch, filled)
        for k in range(bins):
            if not counts[k]:
                back[k, c] = overall[c]
    contrast = 0.0
    for c in range(3):
        contrast += (label[c] - overall[c]) ** 2
    if contrast < 1.0:
        return u, v, False, 0.0
    for k in range(bins):
        apart = 0.0
        for c in range(3):
            apart += (label[c] - back[k, c]) ** 2
        if apart < min_contrast * min_contrast * contrast:
            return u, v, False, 0.0
    # the middle weighs 1 a pixel; second moments about (u, v)
    sum_w, sum_x, sum_y = float(n_mid), mid_x, mid_y
    sum_xx, sum_yy, sum_xy = mid_xx, mid_yy, mid_xy
    for i in range(n_rim):
        x, y, k = rim[i, 0], rim[i, 1], rim[i, 2]
        num, den = 0.0, 0.0
        for c in range(3):
            diff = label[c] - back[k, c]
            num += (frame[y, x, c] - back[k, c]) * diff
            den += diff * diff
        alpha = min(max(num / den, 0.0), 1.0)
        sum_w += alpha
        sum_x += alpha * x
        sum_y += alpha * y
        dx, dy = x - u, y - v
        sum_xx += alpha * dx * dx
        sum_yy += alpha * dy * dy
        sum_xy += alpha * dx * dy
    if sum_w <= 0.0:
        return u, v, False, 0.0
    mx, my = sum_x / sum_w - u, sum_y / sum_w - v
    vxx, vyy = sum_xx / sum_w - mx * mx, sum_yy / sum_w - my * my
    vxy = sum_xy / sum_w - mx * my
    # the coverage's spread across its narrowest direction over its widest: 1 for a
    # whole disc, less for one cut by something in front (a half disc: 0.28)
    return sum_x / sum_w, sum_y / sum_w, True, variance_ratio(vxx, vyy, vxy)
