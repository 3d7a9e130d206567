"""Compiled (numba) kernels of the whole-clip refinement: residuals, Jacobian, normal matrix.

The readable reference is :class:`recon.mtp.positions._System`: :func:`evaluate` makes
the same residuals and Jacobian entries term by term (the rows in another order), as a
sparse matrix by rows (``indptr``, ``cols``, ``vals``) instead of scipy's COO, and
:func:`normal_band` adds ``J^T J`` into the banded lower triangle that the Cholesky takes,
without the sparse product. ``tests/recon/test_mtp_positions.py`` compares the two.

Variables (V = 51 F) are ordered frame by frame, a frame's 17 x 3 coordinates in the order
``column_order`` gives (:func:`recon.mtp.positions.column_order`: the pelvis depth in the
middle, as every acceleration of its frame touches it).

``weights`` (13,): focal px, cx, cy, bone, acceleration, log-depth acceleration, lean,
lean median m, floor, still, twist, pull, floor level m (:data:`WEIGHT_NAMES`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

WEIGHT_NAMES = ("focal", "cx", "cy", "bone", "accel", "depth_accel", "lean", "lean_median",
                "floor", "still", "twist", "pull", "level")
(W_F, W_CX, W_CY, W_BONE, W_ACCEL, W_DEPTH, W_LEAN, W_LEAN_MEDIAN, W_FLOOR, W_STILL, W_TWIST,
 W_PULL, W_LEVEL) = range(len(WEIGHT_NAMES))
_ACCEL_COEF = (1.0, -2.0, 1.0)


@njit(cache=True, nogil=True, error_model="numpy")
def _put(k, col, val, cols, vals, jac):
    # One Jacobian entry; returns the next entry's index.
    if jac:
        cols[k] = col
        vals[k] = val
    return k + 1


@njit(cache=True, nogil=True, error_model="numpy")
def evaluate(x, start, points, seen, pairs, lengths, twist_joints, neck, floor_rows,
             floor_target, still_rows, up, weights, terms, local, r, indptr, cols, vals, jac):
    """Fill residuals r (R,) and, if ``jac``, the Jacobian rows (``indptr`` (R + 1,)).

    x, start (F, 17, 3) m; points (F, 17, 2) px; seen (S, 2) frame and joint of each seen
    label; pairs (P, 2), lengths (P,) m; twist_joints (4,) the shoulder and hip lines;
    floor_rows (Q, 2) frame and ankle joint, floor_target (Q,) m; still_rows (T, 2) frame
    and ankle joint of a standing ankle's step to the next frame; up (3,); terms (3,) 0/1:
    lean, twist, floor (the still steps only with it); local (51,) a frame's column order.
    """
    n = x.shape[0]
    nv = x.shape[1] * 3
    f = weights[W_F]
    row = 0
    k = 0
    # 2D reprojection
    for s in range(seen.shape[0]):
        fr, jt = seen[s, 0], seen[s, 1]
        z = x[fr, jt, 2]
        zcol = fr * nv + local[jt * 3 + 2]
        for axis in range(2):
            r[row] = f * x[fr, jt, axis] / z + weights[W_CX + axis] - points[fr, jt, axis]
            indptr[row] = k
            k = _put(k, fr * nv + local[jt * 3 + axis], f / z, cols, vals, jac)
            k = _put(k, zcol, -f * x[fr, jt, axis] / z ** 2, cols, vals, jac)
            row += 1
    # rigid distances
    w = weights[W_BONE]
    for fr in range(n):
        for p in range(pairs.shape[0]):
            a, b = pairs[p, 0], pairs[p, 1]
            d0 = x[fr, b, 0] - x[fr, a, 0]
            d1 = x[fr, b, 1] - x[fr, a, 1]
            d2 = x[fr, b, 2] - x[fr, a, 2]
            length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            r[row] = w * (length - lengths[p])
            indptr[row] = k
            inv = w / max(length, 1e-9)
            for axis, d in ((0, d0), (1, d1), (2, d2)):
                k = _put(k, fr * nv + local[b * 3 + axis], d * inv, cols, vals, jac)
                k = _put(k, fr * nv + local[a * 3 + axis], -d * inv, cols, vals, jac)
            row += 1
    # accelerations of the positions over the pelvis depth, then of the log depth
    w = weights[W_ACCEL]
    for kk in range(n - 2):
        for jt in range(x.shape[1]):
            for axis in range(3):
                acc = (x[kk + 2, jt, axis] / x[kk + 2, 0, 2]
                       - 2 * (x[kk + 1, jt, axis] / x[kk + 1, 0, 2])
                       + x[kk, jt, axis] / x[kk, 0, 2])
                r[row] = acc * w
                indptr[row] = k
                for shift in range(3):
                    fr = kk + shift
                    z0 = x[fr, 0, 2]
                    coef = _ACCEL_COEF[shift]
                    k = _put(k, fr * nv + local[jt * 3 + axis], coef * w / z0, cols, vals, jac)
                    k = _put(k, fr * nv + local[2], -coef * w * x[fr, jt, axis] / z0 ** 2,
                             cols, vals, jac)
                row += 1
    w = weights[W_ACCEL] * weights[W_DEPTH]
    for kk in range(n - 2):
        r[row] = (math.log(x[kk + 2, 0, 2]) - 2 * math.log(x[kk + 1, 0, 2])
                  + math.log(x[kk, 0, 2])) * w
        indptr[row] = k
        for shift in range(3):
            fr = kk + shift
            k = _put(k, fr * nv + local[2], _ACCEL_COEF[shift] * w / x[fr, 0, 2], cols, vals, jac)
        row += 1
    if terms[0]:       # trunk lean in depth
        w = weights[W_LEAN]
        for fr in range(n):
            r[row] = w * (x[fr, neck, 2] - x[fr, 0, 2] - weights[W_LEAN_MEDIAN])
            indptr[row] = k
            k = _put(k, fr * nv + local[neck * 3 + 2], w, cols, vals, jac)
            k = _put(k, fr * nv + local[2], -w, cols, vals, jac)
            row += 1
    if terms[1]:       # twist: the shoulder line's sine in depth minus the hip line's
        w = weights[W_TWIST]
        for fr in range(n):
            total = 0.0
            indptr[row] = k
            for line in range(2):
                a, b = twist_joints[2 * line], twist_joints[2 * line + 1]
                sign = 1.0 - 2.0 * line
                d0 = x[fr, a, 0] - x[fr, b, 0]
                d1 = x[fr, a, 1] - x[fr, b, 1]
                d2 = x[fr, a, 2] - x[fr, b, 2]
                length = max(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), 1e-9)
                sine = d2 / length
                total += sign * sine
                for axis, d in ((0, d0), (1, d1), (2, d2)):
                    g = -(sine / length) * d / length + (1.0 / length if axis == 2 else 0.0)
                    g *= sign * w
                    k = _put(k, fr * nv + local[a * 3 + axis], g, cols, vals, jac)
                    k = _put(k, fr * nv + local[b * 3 + axis], -g, cols, vals, jac)
            r[row] = w * total
            row += 1
    if terms[2]:       # standing ankles on the floor, any ankle not under it; their steps
        w = weights[W_FLOOR]
        for q in range(floor_rows.shape[0]):
            fr, jt = floor_rows[q, 0], floor_rows[q, 1]
            height = x[fr, jt, 0] * up[0] + x[fr, jt, 1] * up[1] + x[fr, jt, 2] * up[2]
            r[row] = w * (height - weights[W_LEVEL] - floor_target[q])
            indptr[row] = k
            for axis in range(3):
                k = _put(k, fr * nv + local[jt * 3 + axis], w * up[axis], cols, vals, jac)
            row += 1
        w = weights[W_STILL]
        for q in range(still_rows.shape[0]):
            fr, jt = still_rows[q, 0], still_rows[q, 1]
            for axis in range(3):
                r[row] = (x[fr + 1, jt, axis] - x[fr, jt, axis]) * w
                indptr[row] = k
                k = _put(k, (fr + 1) * nv + local[jt * 3 + axis], w, cols, vals, jac)
                k = _put(k, fr * nv + local[jt * 3 + axis], -w, cols, vals, jac)
                row += 1
    # pull to the start
    w = weights[W_PULL]
    for fr in range(n):
        for jt in range(x.shape[1]):
            for axis in range(3):
                r[row] = (x[fr, jt, axis] - start[fr, jt, axis]) * w
                indptr[row] = k
                k = _put(k, fr * nv + local[jt * 3 + axis], w, cols, vals, jac)
                row += 1
    indptr[row] = k
    return row, k


@njit(cache=True, nogil=True, error_model="numpy")
def normal_band(indptr, cols, vals, band, diag):
    """Add ``J^T J`` into band (V, k + 1), ``band[c, i - c]`` = entry (i, c), i >= c, and
    its diagonal in double precision into diag (V,).

    ``band`` C-ordered is LAPACK's lower band storage ``(k + 1, V)`` in Fortran order.
    A column repeated within a row (the pelvis depth of a pelvis-depth acceleration)
    counts once per pair of entries, as the product of the summed Jacobian would.
    """
    for row in range(indptr.shape[0] - 1):
        for p in range(indptr[row], indptr[row + 1]):
            cp, vp = cols[p], vals[p]
            for q in range(indptr[row], indptr[row + 1]):
                cq = cols[q]
                if cq <= cp:
                    product = vp * vals[q]
                    band[cq, cp - cq] += product
                    if cq == cp:
                        diag[cp] += product


@njit(cache=True, nogil=True, error_model="numpy")
def transpose_times(indptr, cols, vals, v, out):
    """Return out (V,) = ``J^T v`` for v (R,)."""
    out[:] = 0.0
    for row in range(indptr.shape[0] - 1):
        for p in range(indptr[row], indptr[row + 1]):
            out[cols[p]] += vals[p] * v[row]
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def normal_times(indptr, cols, vals, shift, v, out):
    """Return out (V,) = ``(J^T J + diag(shift)) v`` for v (V,), in one pass over the rows."""
    for c in range(v.shape[0]):
        out[c] = shift[c] * v[c]
    for row in range(indptr.shape[0] - 1):
        t = 0.0
        for p in range(indptr[row], indptr[row + 1]):
            t += vals[p] * v[cols[p]]
        for p in range(indptr[row], indptr[row + 1]):
            out[cols[p]] += vals[p] * t
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def half_bandwidth(indptr, cols):
    """Return the largest distance between two columns of one row."""
    k = 0
    for row in range(indptr.shape[0] - 1):
        lo, hi = 1 << 62, -1
        for p in range(indptr[row], indptr[row + 1]):
            lo = min(lo, cols[p])
            hi = max(hi, cols[p])
        k = max(k, hi - lo)
    return k
