"""Compiled (numba) kernels of the per-frame MTP solve: the numpy path, loop by loop.

The readable reference is :mod:`recon.mtp.solve`, :mod:`recon.mtp.deviation` and
:mod:`recon.mtp.translate`; these kernels do the same arithmetic in the same order
(the same candidate moves, step schedule, clipping to the limits, the same DF terms
and weights, sums over a joint's points in order, numpy's pairwise sum over bones,
the first candidate within ``solve.TIE_TOLERANCE`` of the best), one joint and one
candidate at a time instead of in batches. They differ from numpy only in rounding:
numpy's ``arctan2`` is vectorised, its 3x3 products go through BLAS (fused
multiply-adds) and the orientation angle here is Cephes' atan (:func:`abs_atan2`),
so single values differ in the last bits. The searches score a step's candidates side by
side (:func:`candidate_costs`: loops over the candidates that the compiler vectorizes,
branch-free, each candidate's operations those of :func:`candidate_cost` in its order, so
the same bits; about twice as fast). A search could only choose differently
where two candidates' DFs are within rounding of each other but not within the tie
tolerance, which random inputs practically never meet.

:mod:`recon.mtp.compiled` wraps the kernels in the signatures of the numpy functions.
The kernels that call each other live in this one module: numba's cache checks the
source file of the kernel it loads, not of the kernels compiled into it.

Topology arrays (built by :mod:`recon.mtp.compiled` from :mod:`recon.mtp.topology`),
``R`` rows, one per movable joint in solving order, ``P`` points each:

* ``order`` (R,) joint index; ``level_start`` (L + 1,) first row of each level;
* ``point_joint``, ``via_child`` (R, P) int, as :class:`recon.mtp.topology.Level`;
* ``paper_leaf`` (R, P) bool; ``dof`` (R, 3) 0/1 float; ``limits`` (R, 3, 2) degrees.

Weights ``wvec`` (7,): orientation, position, length, 3d, z, leaf, lookahead.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

W_ORI, W_POS, W_LEN, W_3D, W_Z, W_LEAF, W_LOOK = range(7)
T_ORI, T_POS, T_LEN, T_3D, T_Z, T_LEAF = range(6)   # rows of the terms table (TERM_NAMES)
_MOVE = (0.0, -1.0, 1.0)   # the values of one axis's move, in the order of solve.MOVES


@njit(cache=True, nogil=True, error_model="numpy")
def fk_into(root, local, offsets, parents, glob, pos):
    """Write global matrices (17, 3, 3) and positions (17, 3) of a posture (solve.fk_pose)."""
    for a in range(3):
        pos[0, a] = root[a]
        for b in range(3):
            glob[0, a, b] = local[0, a, b]
    for j in range(1, local.shape[0]):
        p = parents[j]
        for a in range(3):
            for b in range(3):
                glob[j, a, b] = ((glob[p, a, 0] * local[j, 0, b] + glob[p, a, 1] * local[j, 1, b])
                                 + glob[p, a, 2] * local[j, 2, b])
            pos[j, a] = pos[p, a] + ((glob[p, a, 0] * offsets[j, 0] + glob[p, a, 1] * offsets[j, 1])
                                     + glob[p, a, 2] * offsets[j, 2])


@njit(cache=True, nogil=True, error_model="numpy")
def _matmul3(a, b, out):
    for i in range(3):
        for k in range(3):
            out[i, k] = (a[i, 0] * b[0, k] + a[i, 1] * b[1, k]) + a[i, 2] * b[2, k]


@njit(cache=True, nogil=True, error_model="numpy")
def _copy_matrix(src, dst):
    for a in range(3):
        for b in range(3):
            dst[a, b] = src[a, b]


@njit(cache=True, nogil=True, error_model="numpy")
def _euler_entries(cx, sx, cy, sy, cz, sz):
    # R = Rz @ Rx @ Ry, written out as in kinematics.matrices_from_euler: its 9 entries by rows.
    return (cz * cy - sz * sx * sy, -sz * cx, cz * sy + sz * sx * cy,
            sz * cy + cz * sx * sy, cz * cx, sz * sy - cz * sx * cy,
            -cx * sy, sx, cx * cy)


@njit(cache=True, nogil=True, error_model="numpy")
def _euler_matrix(cx, sx, cy, sy, cz, sz, out):
    (out[0, 0], out[0, 1], out[0, 2], out[1, 0], out[1, 1], out[1, 2], out[2, 0], out[2, 1],
     out[2, 2]) = _euler_entries(cx, sx, cy, sy, cz, sz)


@njit(cache=True, nogil=True, error_model="numpy")
def _project(x, y, z, cam):
    """Return pixels (u, v) of a camera point, as FrameData.project."""
    zc = z if not z < 1e-6 else 1e-6     # np.maximum: NaN stays NaN
    t = cam[0] / zc
    return x * t + cam[1], y * t + cam[2]


@njit(cache=True, nogil=True, error_model="numpy")
def point_setup(r, local, offsets, visible, has_targets, wvec, lookahead, point_joint, via_child,
                paper_leaf, order, vecs, pw):
    """Fill a row's point vectors (P, 3) and weights (6, P) (deviation.point_weights); return P used."""
    j = order[r]
    n = 0
    for p in range(point_joint.shape[1]):
        pj = point_joint[r, p]
        for t in range(6):
            pw[t, p] = 0.0
        if pj < 0:       # a pad: no weight, and a finite vector
            for a in range(3):
                vecs[p, a] = 0.0
            continue
        n = p + 1
        via = via_child[r, p]
        seen = visible[pj]
        if via < 0:   # a child: its offset
            for a in range(3):
                vecs[p, a] = offsets[pj, a]
            pw[T_POS, p] = wvec[W_POS] if seen else 0.0
            if seen and visible[j]:
                pw[T_ORI, p] = wvec[W_ORI]
                pw[T_LEN, p] = wvec[W_LEN]
            if has_targets:
                pw[T_3D, p] = wvec[W_3D]
                pw[T_Z, p] = wvec[W_Z]
        else:         # a grandchild, the child held at its current rotation
            for a in range(3):
                held = ((local[via, a, 0] * offsets[pj, 0] + local[via, a, 1] * offsets[pj, 1])
                        + local[via, a, 2] * offsets[pj, 2])
                vecs[p, a] = offsets[via, a] + held
            leaf_w = wvec[W_LEAF] if paper_leaf[r, p] else (wvec[W_LOOK] if lookahead else 0.0)
            pw[T_LEAF, p] = leaf_w if seen else 0.0
    return n


@njit(cache=True, nogil=True, error_model="numpy")
def point_data(r, j, n, point_joint, labels, visible, targets, has_targets, pw, pts_joint,
               pts_label, pts_target, pts_img):
    """Fill a row's point labels (missing: 0), RCS targets and image segments from the joint.

    Return whether the orientation / length terms and the predictors have any weight.
    """
    do_ol = n < 0      # False, typed bool (a literal False would compile the callees twice)
    do_pred = n < 0
    own_u = labels[j, 0] if visible[j] else 0.0
    own_v = labels[j, 1] if visible[j] else 0.0
    for p in range(n):
        pj = max(point_joint[r, p], 0)
        pts_joint[p] = pj
        for a in range(2):
            pts_label[p, a] = labels[pj, a] if visible[pj] else 0.0
        for a in range(3):
            pts_target[p, a] = targets[pj, a]
        ix, iy = pts_label[p, 0] - own_u, pts_label[p, 1] - own_v
        pts_img[p, 0], pts_img[p, 1], pts_img[p, 2] = ix, iy, math.sqrt(ix * ix + iy * iy)
        do_ol = do_ol or pw[T_ORI, p] != 0.0 or pw[T_LEN, p] != 0.0
        do_pred = do_pred or (has_targets and (pw[T_3D, p] != 0.0 or pw[T_Z, p] != 0.0))
    return do_ol, do_pred


@njit(cache=True, nogil=True, error_model="numpy")
def _atan_series(t):
    # Cephes' atan of a reduced argument t (|t| <= 0.66): t + t z P(z) / Q(z), z = t^2.
    z = t * t
    p = ((((-8.750608600031904122785e-1 * z - 1.615753718733365076637e1) * z
           - 7.500855792314704667340e1) * z - 1.228866684490136173410e2) * z
         - 6.485021904942025371773e1)
    q = (((((z + 2.485846490142306297962e1) * z + 1.650270098316988542046e2) * z
           + 4.328810604912902668951e2) * z + 4.853903996359136964868e2) * z
         + 1.945506571482613964425e2)
    return t * (z * p / q) + t


@njit(cache=True, nogil=True, error_model="numpy")
def abs_atan2(y, x):
    """Return |atan2(y, x)|, radians, within 2 ulp of libm's: Cephes' atan, twice as fast.

    numpy's own ``arctan2`` differs from libm's by an ulp too; the search only needs
    the angle to rounding (ties within solve.TIE_TOLERANCE are resolved alike).
    """
    ay, ax = abs(y), abs(x)
    if ay == 0.0 and ax == 0.0:
        return math.pi if math.copysign(1.0, x) < 0.0 else 0.0
    t = ay / ax
    if t > 2.41421356237309504880:           # tan(3 pi / 8)
        base, flag, t = math.pi / 2, 1, -(1.0 / t)
    elif t <= 0.66:
        base, flag = 0.0, 0
    else:
        base, flag, t = math.pi / 4, 2, (t - 1.0) / (t + 1.0)
    r = _atan_series(t)
    if flag == 2:
        r += 0.5 * 6.123233995736765886130e-17
    elif flag == 1:
        r += 6.123233995736765886130e-17
    angle = base + r
    return math.pi - angle if x < 0.0 else angle


@njit(cache=True, nogil=True, error_model="numpy")
def candidate_cost(g, xj, vecs, n, pts_label, pts_img, own_proj, pw, do_ol, do_pred, cam, droot,
                   pts_target, ppm):
    """Return the DF of one candidate: joint at ``xj``, its LCS ``g`` (deviation.fast_deviation).

    The readable form, one candidate at a time; the searches score a step's candidates
    together by :func:`candidate_costs`, the same arithmetic bit for bit (tested).
    """
    total_pos = 0.0
    total_ol = 0.0
    total_pred = 0.0
    for p in range(n):
        v0, v1, v2 = vecs[p, 0], vecs[p, 1], vecs[p, 2]
        x = xj[0] + ((g[0, 0] * v0 + g[0, 1] * v1) + g[0, 2] * v2)
        y = xj[1] + ((g[1, 0] * v0 + g[1, 1] * v1) + g[1, 2] * v2)
        z = xj[2] + ((g[2, 0] * v0 + g[2, 1] * v1) + g[2, 2] * v2)
        u, v = _project(x, y, z, cam)
        du, dv = pts_label[p, 0] - u, pts_label[p, 1] - v
        total_pos += math.sqrt(du * du + dv * dv) * (pw[T_POS, p] + pw[T_LEAF, p])
        w_ori, w_len = pw[T_ORI, p], pw[T_LEN, p]
        if do_ol and (w_ori != 0.0 or w_len != 0.0):
            ix, iy, img_len = pts_img[p, 0], pts_img[p, 1], pts_img[p, 2]
            qx, qy = u - own_proj[0], v - own_proj[1]
            prj_len = math.sqrt(qx * qx + qy * qy)
            angle = abs_atan2(ix * qy - iy * qx, ix * qx + iy * qy)
            total_ol += angle * img_len * w_ori + abs(img_len - prj_len) * w_len
        w3, wz = pw[T_3D, p], pw[T_Z, p]
        if do_pred and (w3 != 0.0 or wz != 0.0):
            r0 = (x - droot[0]) - pts_target[p, 0]
            r1 = (y - droot[1]) - pts_target[p, 1]
            r2 = (z - droot[2]) - pts_target[p, 2]
            total_pred += math.sqrt((r0 * r0 + r1 * r1) + r2 * r2) * w3 + abs(r2) * wz
    total = total_pos
    if do_ol:
        total = total + total_ol
    if do_pred:
        total = total + ppm * total_pred
    return total


@njit(cache=True, nogil=True, error_model="numpy")
def abs_atan2_lane(y, x):
    """Return :func:`abs_atan2` bit for bit, without branches: every path is computed and
    the lane's own chosen (selects), so that a loop over candidates vectorizes."""
    ay, ax = abs(y), abs(x)
    t0 = ay / ax
    big = t0 > 2.41421356237309504880           # tan(3 pi / 8)
    small = t0 <= 0.66
    t_big, t_mid = -(1.0 / t0), (t0 - 1.0) / (t0 + 1.0)
    t = t_big if big else (t0 if small else t_mid)
    base = math.pi / 2 if big else (0.0 if small else math.pi / 4)
    r = _atan_series(t)
    r_big, r_mid = r + 6.123233995736765886130e-17, r + 0.5 * 6.123233995736765886130e-17
    r = r_big if big else (r if small else r_mid)
    angle = base + r
    angle = math.pi - angle if x < 0.0 else angle
    zero = math.pi if math.copysign(1.0, x) < 0.0 else 0.0
    return zero if (ay == 0.0 and ax == 0.0) else angle


CANDIDATE_ROWS = 8   # rows of candidate_costs' work array


@njit(cache=True, nogil=True, error_model="numpy")
def candidate_costs(gs, m_count, xj, vecs, n, pts_label, pts_img, own_proj, pw, do_ol, do_pred,
                    cam, droot, pts_target, ppm, work, costs):
    """Write the DFs of candidates 0..m_count - 1 into costs (M,): :func:`candidate_cost` of
    each, bit for bit, the candidates side by side (the loops over them vectorize).

    gs (9, M): each candidate's LCS ``g`` by columns, row ``3 a + b`` holding ``g[a, b]``;
    work (:data:`CANDIDATE_ROWS`, M) scratch. The other arguments are candidate_cost's.
    """
    f, cx, cy = cam[0], cam[1], cam[2]
    tp, tol, tpr = work[0], work[1], work[2]
    xs, ys, zs, us, vs = work[3], work[4], work[5], work[6], work[7]
    for m in range(m_count):
        tp[m], tol[m], tpr[m] = 0.0, 0.0, 0.0
    x0, x1, x2 = xj[0], xj[1], xj[2]
    for p in range(n):
        v0, v1, v2 = vecs[p, 0], vecs[p, 1], vecs[p, 2]
        lu, lv = pts_label[p, 0], pts_label[p, 1]
        w_pos = pw[T_POS, p] + pw[T_LEAF, p]
        for m in range(m_count):
            x = x0 + ((gs[0, m] * v0 + gs[1, m] * v1) + gs[2, m] * v2)
            y = x1 + ((gs[3, m] * v0 + gs[4, m] * v1) + gs[5, m] * v2)
            z = x2 + ((gs[6, m] * v0 + gs[7, m] * v1) + gs[8, m] * v2)
            zc = z if not z < 1e-6 else 1e-6     # _project
            t = f / zc
            u, v = x * t + cx, y * t + cy
            du, dv = lu - u, lv - v
            tp[m] += math.sqrt(du * du + dv * dv) * w_pos
            xs[m], ys[m], zs[m], us[m], vs[m] = x, y, z, u, v
        w_ori, w_len = pw[T_ORI, p], pw[T_LEN, p]
        if do_ol and (w_ori != 0.0 or w_len != 0.0):
            ix, iy, img_len = pts_img[p, 0], pts_img[p, 1], pts_img[p, 2]
            o0, o1 = own_proj[0], own_proj[1]
            for m in range(m_count):
                qx, qy = us[m] - o0, vs[m] - o1
                prj_len = math.sqrt(qx * qx + qy * qy)
                angle = abs_atan2_lane(ix * qy - iy * qx, ix * qx + iy * qy)
                tol[m] += angle * img_len * w_ori + abs(img_len - prj_len) * w_len
        w3, wz = pw[T_3D, p], pw[T_Z, p]
        if do_pred and (w3 != 0.0 or wz != 0.0):
            d0, d1, d2 = droot[0], droot[1], droot[2]
            g0, g1, g2 = pts_target[p, 0], pts_target[p, 1], pts_target[p, 2]
            for m in range(m_count):
                r0, r1, r2 = (xs[m] - d0) - g0, (ys[m] - d1) - g1, (zs[m] - d2) - g2
                tpr[m] += math.sqrt((r0 * r0 + r1 * r1) + r2 * r2) * w3 + abs(r2) * wz
    for m in range(m_count):
        total = tp[m]
        if do_ol:
            total = total + tol[m]
        if do_pred:
            total = total + ppm * tpr[m]
        costs[m] = total


@njit(cache=True, nogil=True, error_model="numpy")
def candidate_frames(pglob, trig, m_count, gs):
    """Write the LCS ``pglob @ R`` of candidates 0..m_count - 1 into the columns of gs (9, M)
    (:func:`candidate_costs`' layout), R the Euler matrix of the candidate's cosines and
    sines ``trig[:, c]`` (6, M: cos x, sin x, cos y, sin y, cos z, sin z).

    :func:`_euler_matrix` then :func:`_matmul3` of each, bit for bit, in one loop over the
    candidates that vectorizes.
    """
    a00, a01, a02 = pglob[0, 0], pglob[0, 1], pglob[0, 2]
    a10, a11, a12 = pglob[1, 0], pglob[1, 1], pglob[1, 2]
    a20, a21, a22 = pglob[2, 0], pglob[2, 1], pglob[2, 2]
    for c in range(m_count):
        b00, b01, b02, b10, b11, b12, b20, b21, b22 = _euler_entries(
            trig[0, c], trig[1, c], trig[2, c], trig[3, c], trig[4, c], trig[5, c])
        gs[0, c] = (a00 * b00 + a01 * b10) + a02 * b20
        gs[1, c] = (a00 * b01 + a01 * b11) + a02 * b21
        gs[2, c] = (a00 * b02 + a01 * b12) + a02 * b22
        gs[3, c] = (a10 * b00 + a11 * b10) + a12 * b20
        gs[4, c] = (a10 * b01 + a11 * b11) + a12 * b21
        gs[5, c] = (a10 * b02 + a11 * b12) + a12 * b22
        gs[6, c] = (a20 * b00 + a21 * b10) + a22 * b20
        gs[7, c] = (a20 * b01 + a21 * b11) + a22 * b21
        gs[8, c] = (a20 * b02 + a21 * b12) + a22 * b22


@njit(cache=True, nogil=True, error_model="numpy")
def _nan_to_zero(x):
    return 0.0 if math.isnan(x) else x


@njit(cache=True, nogil=True, error_model="numpy")
def joint_terms(g, xj, j, vecs, n, labels, pts_joint, pw, has_targets, cam, droot, targets,
                ppm, terms):
    """Write the weighted DF terms of joint ``j`` at LCS ``g`` into ``terms[:, j]``.

    As deviation.deviation_terms + term_breakdown: NaN labels, ``hypot``, each
    weighted term summed over the points, NaN products counted as 0.
    """
    for t in range(6):
        terms[t, j] = 0.0
    own_u, own_v = _project(xj[0], xj[1], xj[2], cam)
    for p in range(n):
        pj = pts_joint[p]
        v0, v1, v2 = vecs[p, 0], vecs[p, 1], vecs[p, 2]
        x = xj[0] + ((g[0, 0] * v0 + g[0, 1] * v1) + g[0, 2] * v2)
        y = xj[1] + ((g[1, 0] * v0 + g[1, 1] * v1) + g[1, 2] * v2)
        z = xj[2] + ((g[2, 0] * v0 + g[2, 1] * v1) + g[2, 2] * v2)
        u, v = _project(x, y, z, cam)
        ix, iy = labels[pj, 0] - labels[j, 0], labels[pj, 1] - labels[j, 1]
        qx, qy = u - own_u, v - own_v
        img_len = math.hypot(ix, iy)
        position = math.hypot(labels[pj, 0] - u, labels[pj, 1] - v)
        if pw[T_ORI, p] != 0.0:
            angle = math.atan2(ix * qy - iy * qx, ix * qx + iy * qy)
            terms[T_ORI, j] += _nan_to_zero(abs(angle) * img_len * pw[T_ORI, p])
        if pw[T_POS, p] != 0.0:
            terms[T_POS, j] += _nan_to_zero(position * pw[T_POS, p])
        if pw[T_LEN, p] != 0.0:
            terms[T_LEN, j] += _nan_to_zero(abs(img_len - math.hypot(qx, qy)) * pw[T_LEN, p])
        if pw[T_LEAF, p] != 0.0:
            terms[T_LEAF, j] += _nan_to_zero(position * pw[T_LEAF, p])
        if has_targets:
            r0 = (x - droot[0]) - targets[pj, 0]
            r1 = (y - droot[1]) - targets[pj, 1]
            r2 = (z - droot[2]) - targets[pj, 2]
            if pw[T_3D, p] != 0.0:
                d3 = math.sqrt((r0 * r0 + r1 * r1) + r2 * r2) * ppm
                terms[T_3D, j] += _nan_to_zero(d3 * pw[T_3D, p])
            if pw[T_Z, p] != 0.0:
                terms[T_Z, j] += _nan_to_zero(abs(r2) * ppm * pw[T_Z, p])


@njit(cache=True, nogil=True, error_model="numpy")
def first_minimum(costs, n, tolerance):
    """Return the first index of ``costs[:n]`` within ``tolerance`` (relative) of their minimum.

    As solve.first_minimum: NaN anywhere keeps index 0.
    """
    low = costs[0]
    for i in range(1, n):
        c = costs[i]
        if math.isnan(c):
            return 0
        if c < low:
            low = c
    if math.isnan(low):
        return 0
    limit = low + tolerance * abs(low)
    for i in range(n):
        if costs[i] <= limit:
            return i
    return 0


@njit(cache=True, nogil=True, error_model="numpy")
def _axis_values(r, e, step, dof, limits, vals, cos_v, sin_v):
    """Fill the three candidate values (move 0, -1, +1) of each Euler axis, clipped, and their trig."""
    for a in range(3):
        lo, hi = limits[r, a, 0], limits[r, a, 1]
        for m in range(3 if dof[r, a] != 0.0 else 1):   # a masked axis has one value
            val = e[a] + (_MOVE[m] * dof[r, a]) * step
            val = min(max(val, lo), hi)
            rad = val * (math.pi / 180.0)      # np.radians
            vals[a, m] = val
            cos_v[a, m] = math.cos(rad)
            sin_v[a, m] = math.sin(rad)


@njit(cache=True, nogil=True, error_model="numpy")
def search_limited(r, j, steps, euler, local, pglob, xj, vecs, n, pts_label, pts_img, own_proj, pw,
                   do_ol, do_pred, cam, droot, pts_target, ppm, dof, limits, tolerance):
    """Pattern search of a limited joint's Euler angles, in place (solve._candidates, limits)."""
    vals, cos_v, sin_v = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    trig, costs, moves = np.empty((6, 27)), np.empty(27), np.empty((27, 3), np.int64)
    gs, work = np.empty((9, 27)), np.empty((CANDIDATE_ROWS, 27))
    e = np.empty(3)
    for a in range(3):
        e[a] = euler[j, a]
    for step in steps:
        _axis_values(r, e, step, dof, limits, vals, cos_v, sin_v)
        # A masked axis gives the same candidate for all its moves: only its first is
        # scored (the later copies cannot come before it under first_minimum).
        m = costs.shape[0] - costs.shape[0]   # 0, typed int64
        for ix in range(3 if dof[r, 0] != 0.0 else 1):
            for iy in range(3 if dof[r, 1] != 0.0 else 1):
                for iz in range(3 if dof[r, 2] != 0.0 else 1):
                    trig[0, m], trig[1, m] = cos_v[0, ix], sin_v[0, ix]
                    trig[2, m], trig[3, m] = cos_v[1, iy], sin_v[1, iy]
                    trig[4, m], trig[5, m] = cos_v[2, iz], sin_v[2, iz]
                    moves[m, 0], moves[m, 1], moves[m, 2] = ix, iy, iz
                    m += 1
        candidate_frames(pglob, trig, m, gs)
        candidate_costs(gs, m, xj, vecs, n, pts_label, pts_img, own_proj, pw, do_ol, do_pred,
                        cam, droot, pts_target, ppm, work, costs)
        best = first_minimum(costs, m, tolerance)
        for a in range(3):
            e[a] = vals[a, moves[best, a]]
        _euler_matrix(trig[0, best], trig[1, best], trig[2, best], trig[3, best], trig[4, best],
                      trig[5, best], local[j])
    for a in range(3):
        euler[j, a] = e[a]


@njit(cache=True, nogil=True, error_model="numpy")
def search_free(steps_deltas, local, xj, vecs, n, pts_label, pts_img, own_proj, pw, do_ol, do_pred,
                cam, droot, pts_target, ppm, tolerance):
    """Search of the root's free rotation: 27 small rotations composed onto it, per step."""
    n_moves = steps_deltas.shape[1]
    mats, costs = np.empty((n_moves, 3, 3)), np.empty(n_moves)
    gs, work = np.empty((9, n_moves)), np.empty((CANDIDATE_ROWS, n_moves))
    for s in range(steps_deltas.shape[0]):
        for m in range(n_moves):
            _matmul3(local[0], steps_deltas[s, m], mats[m])
            for a in range(3):
                for b in range(3):
                    gs[3 * a + b, m] = mats[m, a, b]
        candidate_costs(gs, n_moves, xj, vecs, n, pts_label, pts_img, own_proj, pw, do_ol,
                        do_pred, cam, droot, pts_target, ppm, work, costs)
        _copy_matrix(mats[first_minimum(costs, n_moves, tolerance)], local[0])


@njit(cache=True, nogil=True, error_model="numpy")
def solve_posture_kernel(root, euler, local, glob, pos, offsets, parents, labels, visible, cam,
                         droot, targets, has_targets, wvec, lookahead, steps, root_deltas, order,
                         level_start, point_joint, via_child, paper_leaf, dof, limits, tolerance,
                         terms):
    """Solve every joint root to leaves in place (solve.solve_posture); write terms (6, 17).

    ``steps`` (S,) degrees; ``root_deltas`` (S, 27, 3, 3) the root's move matrices per step;
    ``glob`` and ``pos`` receive the final forward kinematics.
    """
    n_points = point_joint.shape[1]
    vecs, pw = np.zeros((n_points, 3)), np.zeros((6, n_points))
    pts_label, pts_target = np.zeros((n_points, 2)), np.zeros((n_points, 3))
    pts_img = np.zeros((n_points, 3))       # image segment joint -> point: du, dv, length
    pts_joint = np.zeros(n_points, np.int64)
    xj, own_proj = np.empty(3), np.empty(2)
    g = np.empty((3, 3))
    ppm = cam[0] / (droot[2] if not droot[2] < 1e-6 else 1e-6)
    for t in range(terms.shape[0]):
        for j in range(terms.shape[1]):
            terms[t, j] = 0.0
    fk_into(root, local, offsets, parents, glob, pos)
    for li in range(level_start.shape[0] - 1):
        for r in range(level_start[li], level_start[li + 1]):
            j = order[r]
            n = point_setup(r, local, offsets, visible, has_targets, wvec, lookahead, point_joint,
                            via_child, paper_leaf, order, vecs, pw)
            do_ol, do_pred = point_data(r, j, n, point_joint, labels, visible, targets,
                                        has_targets, pw, pts_joint, pts_label, pts_target, pts_img)
            for a in range(3):
                xj[a] = pos[j, a]
            own_proj[0], own_proj[1] = _project(xj[0], xj[1], xj[2], cam)
            p_of_j = parents[j]
            if p_of_j < 0:
                search_free(root_deltas, local, xj, vecs, n, pts_label, pts_img, own_proj, pw, do_ol,
                            do_pred, cam, droot, pts_target, ppm, tolerance)
                _copy_matrix(local[0], g)
            else:
                search_limited(r, j, steps, euler, local, glob[p_of_j], xj, vecs, n, pts_label,
                               pts_img, own_proj, pw, do_ol, do_pred, cam, droot, pts_target, ppm,
                               dof, limits, tolerance)
                _matmul3(glob[p_of_j], local[j], g)
            joint_terms(g, xj, j, vecs, n, labels, pts_joint, pw, has_targets, cam, droot,
                        targets, ppm, terms)
        fk_into(root, local, offsets, parents, glob, pos)


@njit(cache=True, nogil=True, error_model="numpy")
def pairwise_sum(values, n):
    """Return the sum of ``values[:n]`` in numpy's order (pairwise, 8 partial sums from n = 8)."""
    if n < 8:
        total = 0.0
        for i in range(n):
            total += values[i]
        return total
    r = np.empty(8)
    for k in range(8):
        r[k] = values[k]
    i = 8
    while i + 8 <= n:
        for k in range(8):
            r[k] += values[i + k]
        i += 8
    total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        total += values[i]
        i += 1
    return total


@njit(cache=True, nogil=True, error_model="numpy")
def translate_kernel(labels, visible, cam, posture, root_prev, has_trend, trend, w_trend,
                     max_step, units, counts, bones, out_root):
    """Write the pelvis position (3,) into ``out_root``; return its translation DF (px).

    As translate.translate_pelvis: ``units`` (3, N) holds ``1 + linspace(-span, span, n)``
    of the three rounds, ``counts`` (3,) their n; ``bones`` (16, 2) parent, child.
    """
    ray = np.empty(3)
    if visible[0]:
        ray[0] = (labels[0, 0] - cam[1]) / cam[0]
        ray[1] = (labels[0, 1] - cam[2]) / cam[0]
        ray[2] = 1.0
    else:
        for a in range(3):
            ray[a] = root_prev[a] / root_prev[2]
    seen = np.empty(bones.shape[0], np.int64)
    nb = bones.shape[0] - bones.shape[0]   # 0, typed int64 (see solve_posture_kernel)
    for b in range(bones.shape[0]):
        if visible[bones[b, 0]] and visible[bones[b, 1]]:
            seen[nb] = b
            nb += 1
    z_prev = root_prev[2]
    if nb == 0:
        z = trend if has_trend else z_prev
        for a in range(3):
            out_root[a] = ray[a] * z
        return 0.0
    lengths = np.empty(nb)
    for i in range(nb):
        b0, b1 = bones[seen[i], 0], bones[seen[i], 1]
        lengths[i] = math.hypot(labels[b1, 0] - labels[b0, 0], labels[b1, 1] - labels[b0, 1])
    s_img = pairwise_sum(lengths, nb)
    lo, hi = z_prev * (1 - max_step), z_prev * (1 + max_step)
    proj = np.empty((posture.shape[0], 2))
    z, cost = z_prev, 0.0
    for rnd in range(3):
        best_z, best_cost, first = 0.0, 0.0, True
        for i in range(counts[rnd]):
            c = min(max(z * units[rnd, i], lo), hi)
            for j in range(posture.shape[0]):
                proj[j, 0], proj[j, 1] = _project(c * ray[0] + posture[j, 0],
                                                  c * ray[1] + posture[j, 1],
                                                  c * ray[2] + posture[j, 2], cam)
            for k in range(nb):
                b0, b1 = bones[seen[k], 0], bones[seen[k], 1]
                lengths[k] = math.hypot(proj[b1, 0] - proj[b0, 0], proj[b1, 1] - proj[b0, 1])
            cost_i = abs(s_img - pairwise_sum(lengths, nb))
            if has_trend:
                cost_i = cost_i + w_trend * abs(c - trend) * cam[0] / c
            # np.argmin: the first minimum; a NaN wins
            if first or (not math.isnan(best_cost) and (math.isnan(cost_i) or cost_i < best_cost)):
                best_z, best_cost, first = c, cost_i, False
        z, cost = best_z, best_cost
    for a in range(3):
        out_root[a] = ray[a] * z
    return cost


@njit(cache=True, nogil=True, error_model="numpy")
def residuals_into(pos, labels, visible, cam, out):
    """Write |label - projection| (17,), px, NaN where the label is missing (solve.residuals)."""
    for j in range(pos.shape[0]):
        if visible[j]:
            u, v = _project(pos[j, 0], pos[j, 1], pos[j, 2], cam)
            out[j] = math.hypot(labels[j, 0] - u, labels[j, 1] - v)
        else:
            out[j] = math.nan


@njit(cache=True, nogil=True, error_model="numpy")
def fit_terms_into(table, translation_df):
    """Fill rows 6 (translation: pelvis only) and 7 (total) of a FrameFit's terms table (8, 17)."""
    n_terms = table.shape[0] - 2
    for j in range(table.shape[1]):
        table[n_terms, j] = translation_df if j == 0 else 0.0
        total = 0.0
        for t in range(n_terms):
            total += table[t, j]
        table[n_terms + 1, j] = total + table[n_terms, j]


@njit(cache=True, nogil=True, error_model="numpy")
def refine_frames_kernel(roots, euler, local, offsets, parents, labels, visible, cam, min_labels,
                         wvec, steps, root_deltas, order, level_start, point_joint, via_child,
                         paper_leaf, dof, limits, tolerance, glob, pos, table, residual, solved):
    """Re-solve F frames in place, each against its own forward kinematics (sequence.refine_frame).

    Per frame ``k``: forward kinematics of ``roots[k]`` (3,), ``local[k]`` (17, 3, 3) into
    ``glob[k]``, ``pos[k]``; the targets are those positions less the root; with at least
    ``min_labels`` of ``visible[k]`` the posture is solved over ``steps`` (and ``solved[k]``
    set), else only its terms are made; then ``residual[k]`` (17,) px and the FrameFit
    terms table ``table[k]`` (8, 17), translation DF 0.
    """
    targets = np.empty((local.shape[1], 3))
    no_steps, no_deltas = steps[:0], root_deltas[:0]
    for k in range(roots.shape[0]):
        fk_into(roots[k], local[k], offsets, parents, glob[k], pos[k])
        for j in range(local.shape[1]):
            for a in range(3):
                targets[j, a] = pos[k, j, a] - roots[k, a]
        n_seen = 0
        for j in range(visible.shape[1]):
            n_seen += 1 if visible[k, j] else 0
        solved[k] = n_seen >= min_labels
        # too few labels: no search steps, the terms of the pose as it is
        run, deltas = (steps, root_deltas) if solved[k] else (no_steps, no_deltas)
        solve_posture_kernel(roots[k], euler[k], local[k], glob[k], pos[k], offsets, parents,
                             labels[k], visible[k], cam, roots[k], targets, True, wvec, False,
                             run, deltas, order, level_start, point_joint, via_child,
                             paper_leaf, dof, limits, tolerance, table[k, :6])
        residuals_into(pos[k], labels[k], visible[k], cam, residual[k])
        fit_terms_into(table[k], 0.0)



@njit(cache=True, nogil=True, error_model="numpy")
def _copy_pose(root, euler, local, to_root, to_euler, to_local):
    for j in range(local.shape[0]):
        for a in range(3):
            to_euler[j, a] = euler[j, a]
        _copy_matrix(local[j], to_local[j])
    for a in range(3):
        to_root[a] = root[a]


@njit(cache=True, nogil=True, error_model="numpy")
def _nansum_residuals(pos, labels, visible, cam, scratch):
    # np.nansum of solve.residuals: the NaNs as 0, in numpy's pairwise order.
    residuals_into(pos, labels, visible, cam, scratch)
    for j in range(scratch.shape[0]):
        scratch[j] = _nan_to_zero(scratch[j])
    return pairwise_sum(scratch, scratch.shape[0])


@njit(cache=True, nogil=True, error_model="numpy")
def _posture(pos, root, out):
    for j in range(pos.shape[0]):
        for a in range(3):
            out[j, a] = pos[j, a] - root[a]


@njit(cache=True, nogil=True, error_model="numpy")
def _depth_trend(depths, n, trend_frames, gain):
    # compiled.depth_trend of depths[:n]: NaN for none (too few frames).
    if n <= trend_frames:
        return math.nan
    r0, r1, r2, r3 = depths[n - 4], depths[n - 3], depths[n - 2], depths[n - 1]
    return r3 + gain * ((((r1 - r0) + (r2 - r1)) + (r3 - r2)) / 3)


@njit(cache=True, nogil=True, error_model="numpy")
def _labels_lost(pos, labels, visible, cam, reseed_px):
    # Whether np.nanmax of solve.residuals is above reseed_px (all NaN: not).
    res = np.empty(pos.shape[0])
    residuals_into(pos, labels, visible, cam, res)
    worst = math.nan
    for j in range(res.shape[0]):
        if not math.isnan(res[j]) and (math.isnan(worst) or res[j] > worst):
            worst = res[j]
    return worst > reseed_px


@njit(cache=True, nogil=True, error_model="numpy")
def _wide_search(wide, labels, visible, cam, offsets, parents, wvec, reseeds, max_step,
                 depth_grid, bones, topo, tolerance):
    """Search the pose ``wide`` (root, euler, local, glob, pos) again in place, without
    predictors: depth and posture, once per (steps, root_deltas) of ``reseeds``; return the
    last translation DF (sequence.FrameSolver._reseed_if_lost)."""
    root, euler, local, glob, pos = wide
    order, level_start, point_joint, via_child, paper_leaf, dof, limits = topo
    posture, free_root = np.empty((pos.shape[0], 3)), np.empty(3)
    no_targets, terms = np.zeros((pos.shape[0], 3)), np.empty((6, pos.shape[0]))
    tdf = 0.0
    for steps, deltas in reseeds:
        _posture(pos, root, posture)
        tdf = translate_kernel(labels, visible, cam, posture, root.copy(), False, 0.0, 0.0,
                               max_step, depth_grid[0], depth_grid[1], bones, root)
        for a in range(3):
            free_root[a] = root[a]
        solve_posture_kernel(root, euler, local, glob, pos, offsets, parents, labels, visible,
                             cam, free_root, no_targets, False, wvec, False, steps, deltas, order,
                             level_start, point_joint, via_child, paper_leaf, dof, limits,
                             tolerance, terms)
    return tdf


@njit(cache=True, nogil=True, error_model="numpy")
def turn_root(local0, neck, pelvis, degrees, out):
    """Write into ``out`` (3, 3) the root matrix ``local0`` (3, 3) turned by ``degrees``
    about the spine (the unit vector from ``pelvis`` (3,) to ``neck`` (3,)), Rodrigues'
    rotation times ``local0``; ``local0`` itself where the spine has no length
    (sequence.turned_root)."""
    ax, ay, az = neck[0] - pelvis[0], neck[1] - pelvis[1], neck[2] - pelvis[2]
    n = math.sqrt((ax * ax + ay * ay) + az * az)
    if not n > 0.0:
        _copy_matrix(local0, out)
        return
    ax, ay, az = ax / n, ay / n, az / n
    t = degrees * (math.pi / 180.0)
    c, s = math.cos(t), math.sin(t)
    k = 1.0 - c
    r = np.empty((3, 3))
    r[0, 0], r[0, 1], r[0, 2] = c + ax * ax * k, ax * ay * k - az * s, ax * az * k + ay * s
    r[1, 0], r[1, 1], r[1, 2] = ay * ax * k + az * s, c + ay * ay * k, ay * az * k - ax * s
    r[2, 0], r[2, 1], r[2, 2] = az * ax * k - ay * s, az * ay * k + ax * s, c + az * az * k
    _matmul3(r, local0, out)


@njit(cache=True, nogil=True, error_model="numpy")
def _frame_terms(pose, offsets, parents, labels, visible, cam, droot, targets, has_targets,
                 wvec, topo, tolerance, terms):
    # The DF terms (6, 17) of a pose as it is: solve_posture with no search steps, on copies.
    root, euler, local, glob, pos = pose
    order, level_start, point_joint, via_child, paper_leaf, dof, limits = topo
    solve_posture_kernel(root.copy(), euler.copy(), local.copy(), glob.copy(), pos.copy(),
                         offsets, parents, labels, visible, cam, droot, targets, has_targets,
                         wvec, False, np.empty(0), np.empty((0, 27, 3, 3)), order, level_start,
                         point_joint, via_child, paper_leaf, dof, limits, tolerance, terms)


FRAME_OK, FRAME_FEW_LABELS, FRAME_DIVERGED = 0, 1, 2   # solve_frames_kernel's status codes


@njit(cache=True, nogil=True, error_model="numpy")
def _finite_in_front(root, pos):
    for j in range(pos.shape[0]):
        for a in range(3):
            if not math.isfinite(pos[j, a]):
                return False
    return root[2] > 0


@njit(cache=True, nogil=True, error_model="numpy")
def solve_frames_kernel(labels, visible, cam, offsets, parents, wvec, modes, settings, coarse,
                        reseeds, turns, turn_share, neck, depth_grids, bones, topo, tolerance,
                        depths, n_depths, root, euler, local, pos, table, residual, status):
    """Solve frames 1..M one after the other from frame 0 (sequence.FrameSolver.step, no
    velocity prediction); write each one's FrameFit arrays.

    labels (M, 17, 2) px, NaN where missing, and visible (M, 17): frames 1..M. root (M + 1, 3),
    euler (M + 1, 17, 3), local (M + 1, 17, 3, 3): row 0 the previous pose (given), rows 1..M
    the solved ones, with pos (M + 1, 17, 3), the terms tables (M + 1, 8, 17) (FrameFit's,
    ``fit_terms_into``), residual (M + 1, 17) px and status (M + 1,) (``FRAME_*``).
    ``modes`` (targets and depth trend: not "independent"; lookahead and re-seeding:
    "mtp+"); ``settings`` (min labels, re-seed px, depth trend weight, depth step, re-seed
    depth step, trend frames, trend gain); ``coarse`` and each of ``reseeds``: (steps (S,),
    root_deltas (S, 27, 3, 3)); ``turns`` (T,) degrees: the re-seed also searches from the
    solve turned about its spine by each (joint ``neck`` to the pelvis), a turned one taken
    only if its labels fit ``turn_share`` times better than the plain search's, the best of
    them kept if it fits clearly better than the solve; ``depth_grids``: (units, counts) of
    the depth step and of the re-seed's (compiled.depth_grids). depths (N + M,): the pelvis
    depths of the N = ``n_depths`` frames before, the solved ones written after them.
    """
    has_targets, use_trend, plus = modes
    min_labels, reseed_px, w_trend, max_step, reseed_step, trend_frames, trend_gain = settings
    order, level_start, point_joint, via_child, paper_leaf, dof, limits = topo
    n_j = local.shape[1]
    glob, targets, droot = np.empty((n_j, 3, 3)), np.empty((n_j, 3)), np.empty(3)
    wide = (np.empty(3), np.empty((n_j, 3)), np.empty((n_j, 3, 3)), np.empty((n_j, 3, 3)),
            np.empty((n_j, 3)))
    best = (np.empty(3), np.empty((n_j, 3)), np.empty((n_j, 3, 3)), np.empty((n_j, 3, 3)),
            np.empty((n_j, 3)))
    res = np.empty(n_j)
    for i in range(1, root.shape[0]):
        lab, vis, terms = labels[i - 1], visible[i - 1], table[i, :6]
        pose = (root[i], euler[i], local[i], glob, pos[i])
        _copy_pose(root[i - 1], euler[i - 1], local[i - 1], root[i], euler[i], local[i])
        fk_into(root[i], local[i], offsets, parents, glob, pos[i])
        _posture(pos[i], root[i], targets)     # the predictors' targets, and the posture
        for a in range(3):
            droot[a] = root[i, a]
        n_seen = 0
        for j in range(n_j):
            n_seen += 1 if vis[j] else 0
        tdf, status[i] = 0.0, FRAME_OK
        if n_seen < min_labels:
            _frame_terms(pose, offsets, parents, lab, vis, cam, droot, targets, has_targets,
                         wvec, topo, tolerance, terms)
            status[i] = FRAME_FEW_LABELS
        else:
            trend = _depth_trend(depths, n_depths + i - 1, trend_frames, trend_gain)
            has_trend = use_trend and not math.isnan(trend)
            tdf = translate_kernel(lab, vis, cam, targets, root[i - 1], has_trend,
                                   trend if has_trend else 0.0, w_trend, max_step,
                                   depth_grids[0][0], depth_grids[0][1], bones, root[i])
            for a in range(3):
                droot[a] = root[i, a]
            solve_posture_kernel(root[i], euler[i], local[i], glob, pos[i], offsets, parents,
                                 lab, vis, cam, droot, targets, has_targets, wvec, plus,
                                 coarse[0], coarse[1], order, level_start, point_joint,
                                 via_child, paper_leaf, dof, limits, tolerance, terms)
            if plus and _labels_lost(pos[i], lab, vis, cam, reseed_px):
                # The wide search from the solve, then from it turned about the spine.
                best_cost, best_tdf, plain_cost = math.inf, 0.0, math.inf
                for c in range(1 + turns.shape[0]):
                    _copy_pose(root[i], euler[i], local[i], wide[0], wide[1], wide[2])
                    if c == 0:
                        wide[3][:], wide[4][:] = glob, pos[i]
                    else:
                        turn_root(local[i][0], pos[i][neck], pos[i][0], turns[c - 1],
                                  wide[2][0])
                        fk_into(wide[0], wide[2], offsets, parents, wide[3], wide[4])
                    wide_tdf = _wide_search(wide, lab, vis, cam, offsets, parents, wvec,
                                            reseeds, reseed_step, depth_grids[1], bones, topo,
                                            tolerance)
                    if not _finite_in_front(wide[0], wide[4]):
                        continue
                    cost = _nansum_residuals(wide[4], lab, vis, cam, res)
                    if c == 0:
                        plain_cost = cost
                    if cost < best_cost and (c == 0 or cost < turn_share * plain_cost):
                        best_cost, best_tdf = cost, wide_tdf
                        _copy_pose(wide[0], wide[1], wide[2], best[0], best[1], best[2])
                        best[3][:], best[4][:] = wide[3], wide[4]
                if best_cost < 0.7 * _nansum_residuals(pos[i], lab, vis, cam, res):
                    for a in range(3):
                        droot[a] = best[0][a]
                    _frame_terms(best, offsets, parents, lab, vis, cam, droot, targets,
                                 has_targets, wvec, topo, tolerance, terms)
                    _copy_pose(best[0], best[1], best[2], root[i], euler[i], local[i])
                    glob[:], pos[i][:] = best[3], best[4]
                    tdf = best_tdf
            if not _finite_in_front(root[i], pos[i]):
                _copy_pose(root[i - 1], euler[i - 1], local[i - 1], root[i], euler[i], local[i])
                fk_into(root[i], local[i], offsets, parents, glob, pos[i])
                _frame_terms(pose, offsets, parents, lab, vis, cam, droot, targets, has_targets,
                             wvec, topo, tolerance, terms)
                tdf, status[i] = 0.0, FRAME_DIVERGED
        residuals_into(pos[i], lab, vis, cam, residual[i])
        fit_terms_into(table[i], tdf)
        depths[n_depths + i - 1] = root[i, 2]
