"""Compiled (numba) kernels of the whole-clip refinement: residuals, Jacobian, normal matrix.

The readable reference is :class:`recon.mtp.positions._System`: :func:`evaluate` makes
the same residuals and Jacobian entries term by term (the rows in another order), as a
sparse matrix by rows (``indptr``, ``cols``, ``vals``) instead of scipy's COO, and
:func:`normal_band` adds ``J^T J`` into the banded lower triangle that the Cholesky takes,
without the sparse product. ``tests/recon/test_mtp_positions.py`` compares the two.

Variables (V = 51 F) are ordered frame by frame, joint by joint, axis by axis: column
``51 frame + 3 joint + axis``, as :meth:`recon.mtp.positions._System.var`.

``weights`` (13,): focal px, cx, cy, bone, acceleration, log-depth acceleration, lean,
floor, still, twist, pull, floor level m, frame 0's pull (:data:`WEIGHT_NAMES`); the lean's
reference is :func:`evaluate`'s ``lean_ref``, one per frame.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.sparse import csr_matrix, diags

WEIGHT_NAMES = ("focal", "cx", "cy", "bone", "accel", "depth_accel", "lean", "floor", "still",
                "twist", "pull", "level", "first_pull")
(W_F, W_CX, W_CY, W_BONE, W_ACCEL, W_DEPTH, W_LEAN, W_FLOOR, W_STILL, W_TWIST, W_PULL, W_LEVEL,
 W_FIRST_PULL) = range(len(WEIGHT_NAMES))
PELVIS_DEPTH = 2   # the pelvis depth's column in its frame's block (joint 0, axis 2)
_ACCEL_COEF = (1.0, -2.0, 1.0)
CANCELLED = 1e-9   # an entry of J T this much under its row's largest is rounding (normal_band)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _put(k, col, val, cols, vals, jac):
    # One Jacobian entry; returns the next entry's index.
    # Inlined by numba (inline="always"), not called: evaluate() on 01_01 x2000 took 5.1 ms
    # without the Jacobian and 6.1 with it when it was called, 1.2 and 2.2 inlined.
    if jac:
        cols[k] = col
        vals[k] = val
    return k + 1


@njit(cache=True, nogil=True, error_model="numpy")
def _reprojection(x, points, seen, s0, s1, weights, r, indptr, cols, vals, jac, row, k):
    f = weights[W_F]
    nv = x.shape[1] * 3
    for s in range(s0, s1):
        fr, jt = seen[s, 0], seen[s, 1]
        z = x[fr, jt, 2]
        zcol = fr * nv + jt * 3 + 2
        for axis in range(2):
            r[row] = f * x[fr, jt, axis] / z + weights[W_CX + axis] - points[fr, jt, axis]
            indptr[row] = k
            k = _put(k, fr * nv + jt * 3 + axis, f / z, cols, vals, jac)
            k = _put(k, zcol, -f * x[fr, jt, axis] / (z * z), cols, vals, jac)
            row += 1
    return row, k


@njit(cache=True, nogil=True, error_model="numpy")
def _rigid(x, fr, pairs, lengths, weights, r, indptr, cols, vals, jac, row, k):
    w = weights[W_BONE]
    base = fr * x.shape[1] * 3
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        d0 = x[fr, b, 0] - x[fr, a, 0]
        d1 = x[fr, b, 1] - x[fr, a, 1]
        d2 = x[fr, b, 2] - x[fr, a, 2]
        length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        r[row] = w * (length - lengths[p])
        indptr[row] = k
        if jac:
            inv = w / max(length, 1e-9)
            k = _put(k, base + b * 3, d0 * inv, cols, vals, jac)
            k = _put(k, base + a * 3, -d0 * inv, cols, vals, jac)
            k = _put(k, base + b * 3 + 1, d1 * inv, cols, vals, jac)
            k = _put(k, base + a * 3 + 1, -d1 * inv, cols, vals, jac)
            k = _put(k, base + b * 3 + 2, d2 * inv, cols, vals, jac)
            k = _put(k, base + a * 3 + 2, -d2 * inv, cols, vals, jac)
        else:
            k += 6
        row += 1
    return row, k


@njit(cache=True, nogil=True, error_model="numpy")
def _accelerations(x, kk, weights, accel_scale, r, indptr, cols, vals, jac, row, k):
    # Frames kk, kk + 1, kk + 2: each coordinate over its frame's pelvis depth, then the
    # pelvis's log depth (its own coordinate over itself stays 1: zero, as numpy's).
    # accel_scale (F - 2, 17) scales each joint's rows (the robust reweighting).
    nv = x.shape[1] * 3
    z0, z1, z2 = x[kk, 0, 2], x[kk + 1, 0, 2], x[kk + 2, 0, 2]
    for jt in range(x.shape[1]):
        for axis in range(3):
            w = weights[W_ACCEL] * accel_scale[kk, jt]
            c = jt * 3 + axis
            r[row] = (x[kk + 2, jt, axis] / z2 - 2 * (x[kk + 1, jt, axis] / z1)
                      + x[kk, jt, axis] / z0) * w
            indptr[row] = k
            if jac:
                for shift in range(3):
                    fr = kk + shift
                    z = x[fr, 0, 2]
                    coef = _ACCEL_COEF[shift] * w
                    k = _put(k, fr * nv + c, coef / z, cols, vals, jac)
                    k = _put(k, fr * nv + PELVIS_DEPTH, -coef * x[fr, jt, axis] / (z * z), cols,
                             vals, jac)
            else:
                k += 6
            row += 1
    w = weights[W_ACCEL] * weights[W_DEPTH]
    r[row] = (math.log(z2) - 2 * math.log(z1) + math.log(z0)) * w
    indptr[row] = k
    for shift in range(3):
        fr = kk + shift
        k = _put(k, fr * nv + PELVIS_DEPTH, _ACCEL_COEF[shift] * w / x[fr, 0, 2], cols, vals, jac)
    return row + 1, k


@njit(cache=True, nogil=True, error_model="numpy")
def _lean(x, fr, neck, weights, lean_ref, r, indptr, cols, vals, jac, row, k):
    w = weights[W_LEAN]
    base = fr * x.shape[1] * 3
    r[row] = w * (x[fr, neck, 2] - x[fr, 0, 2] - lean_ref[fr])
    indptr[row] = k
    k = _put(k, base + neck * 3 + 2, w, cols, vals, jac)
    k = _put(k, base + PELVIS_DEPTH, -w, cols, vals, jac)
    return row + 1, k


@njit(cache=True, nogil=True, error_model="numpy")
def _twist(x, fr, twist_joints, weights, twist_scale, r, indptr, cols, vals, jac, row, k):
    # The shoulder line's sine in depth minus the hip line's; twist_scale (F,) scales each
    # frame's row (the robust reweighting).
    w = weights[W_TWIST] * twist_scale[fr]
    base = fr * x.shape[1] * 3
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
        for axis in range(3):
            d = d0 if axis == 0 else (d1 if axis == 1 else d2)
            g = -(sine / length) * d / length + (1.0 / length if axis == 2 else 0.0)
            g *= sign * w
            k = _put(k, base + a * 3 + axis, g, cols, vals, jac)
            k = _put(k, base + b * 3 + axis, -g, cols, vals, jac)
    r[row] = w * total
    return row + 1, k


@njit(cache=True, nogil=True, error_model="numpy")
def _floor(x, floor_rows, floor_target, q0, q1, up, weights, r, indptr, cols, vals, jac,
           row, k):
    # Standing ankles on the floor, and any ankle not under it.
    w = weights[W_FLOOR]
    nv = x.shape[1] * 3
    for q in range(q0, q1):
        fr, jt = floor_rows[q, 0], floor_rows[q, 1]
        height = x[fr, jt, 0] * up[0] + x[fr, jt, 1] * up[1] + x[fr, jt, 2] * up[2]
        r[row] = w * (height - weights[W_LEVEL] - floor_target[q])
        indptr[row] = k
        for axis in range(3):
            k = _put(k, fr * nv + jt * 3 + axis, w * up[axis], cols, vals, jac)
        row += 1
    return row, k


@njit(cache=True, nogil=True, error_model="numpy")
def _still(x, still_rows, q0, q1, weights, r, indptr, cols, vals, jac, row, k):
    # A standing ankle's step from its frame to the next.
    w = weights[W_STILL]
    nv = x.shape[1] * 3
    for q in range(q0, q1):
        fr, jt = still_rows[q, 0], still_rows[q, 1]
        for axis in range(3):
            r[row] = (x[fr + 1, jt, axis] - x[fr, jt, axis]) * w
            indptr[row] = k
            k = _put(k, (fr + 1) * nv + jt * 3 + axis, w, cols, vals, jac)
            k = _put(k, fr * nv + jt * 3 + axis, -w, cols, vals, jac)
            row += 1
    return row, k


@njit(cache=True, nogil=True, error_model="numpy")
def _pull(x, start, fr, weights, r, indptr, cols, vals, jac, row, k):
    w = weights[W_FIRST_PULL] if fr == 0 else weights[W_PULL]
    base = fr * x.shape[1] * 3
    for jt in range(x.shape[1]):
        for axis in range(3):
            r[row] = (x[fr, jt, axis] - start[fr, jt, axis]) * w
            indptr[row] = k
            k = _put(k, base + jt * 3 + axis, w, cols, vals, jac)
            row += 1
    return row, k


@njit(cache=True, nogil=True, error_model="numpy")
def evaluate(x, start, points, seen, seen_ptr, pairs, lengths, twist_joints, neck, floor_rows,
             floor_ptr, floor_target, still_rows, still_ptr, up, weights, terms, accel_scale,
             twist_scale, lean_ref, r, indptr, cols, vals, jac):
    """Fill residuals r (R,) and, if ``jac``, the Jacobian rows; return (R, entries).

    The rows come frame by frame (every term whose last frame is that one), so that
    :func:`normal_band` adds into a window of the band.

    x, start (F, 17, 3) m; points (F, 17, 2) px; seen (S, 2) frame and joint of each seen
    label, by frame; pairs (P, 2), lengths (P,) m; twist_joints (4,) the shoulder and hip
    lines; floor_rows (Q, 2) frame and ankle joint, by frame, floor_target (Q,) m;
    still_rows (T, 2) frame and ankle joint of a standing ankle's step to the next frame;
    ``*_ptr`` (F + 1,) each frame's first of those rows (still rows: by their next frame);
    up (3,); terms (3,) 0/1: lean, twist, floor (the still steps only with it);
    accel_scale (F - 2, 17) each joint's acceleration rows' scale (the robust reweighting),
    twist_scale (F,) each frame's twist row's; lean_ref (F,) m each frame's lean reference.
    Without ``jac`` only r is filled (``cols``, ``vals`` may be empty).
    """
    row, k = 0, 0
    for fr in range(x.shape[0]):
        row, k = _reprojection(x, points, seen, seen_ptr[fr], seen_ptr[fr + 1], weights,
                               r, indptr, cols, vals, jac, row, k)
        row, k = _rigid(x, fr, pairs, lengths, weights, r, indptr, cols, vals, jac, row,
                        k)
        if fr >= 2:
            row, k = _accelerations(x, fr - 2, weights, accel_scale, r, indptr, cols, vals,
                                    jac, row, k)
        if terms[0]:
            row, k = _lean(x, fr, neck, weights, lean_ref, r, indptr, cols, vals, jac,
                           row, k)
        if terms[1]:
            row, k = _twist(x, fr, twist_joints, weights, twist_scale, r, indptr, cols, vals,
                            jac, row, k)
        if terms[2]:
            row, k = _floor(x, floor_rows, floor_target, floor_ptr[fr], floor_ptr[fr + 1], up,
                            weights, r, indptr, cols, vals, jac, row, k)
            row, k = _still(x, still_rows, still_ptr[fr], still_ptr[fr + 1], weights, r,
                            indptr, cols, vals, jac, row, k)
        row, k = _pull(x, start, fr, weights, r, indptr, cols, vals, jac, row, k)
    indptr[row] = k
    return row, k


@njit(cache=True, nogil=True, error_model="numpy")
def normal_band(indptr, cols, vals, scale, shear, depth_col, block, band, diag, single):
    """Write ``(J T)^T (J T)`` into band (V, k + 1), ``band[c, i - c]`` = entry (i, c) for
    c <= i <= c + k, and add the diagonal of ``J^T J`` in double precision into diag (V,);
    but rows of a single entry (the pull) only into diag and single (V,), a diagonal
    matrix that :func:`add_damping` adds as it adds the damping.

    The rows of J come by frame (a row's last column is in the frame of its last
    variables, :func:`evaluate`), ``block`` variables a frame: band's rows of a frame
    are zeroed as its first row comes (while they are in the cache; a fill of the whole
    band before costs a pass over its memory), so band may hold anything.

    ``band`` C-ordered is LAPACK's lower band storage ``(k + 1, V)`` in Fortran order.
    T maps coordinates over the pelvis depth to positions, frame by frame: ``dx_c =
    scale_c dy_c + shear_c dz``, z the pelvis depth of c's frame (its column
    ``depth_col[c]`` (V,)), scale (V,) that depth (1 at z itself), shear (V,) ``x_c / z``
    (0 at z); scale 1 and shear 0 keep J. With the pelvis depth's coordinates an
    acceleration's depth entries cancel, to rounding: entries of ``J T`` under
    :data:`CANCELLED` times their row's largest are left out (two thirds of the
    accelerations' products), and then no product is more than k = 2 x 51 apart (in
    positions, 150); any that were would be left out too.

    A row's entries are merged by column in their order (a repeated column adds to the
    first), its depth shares merged after them, the cancelled ones dropped, and every
    pair added in that order: the same sums in the same order as before this loop was
    written out by hand (2026-12-25: 20 to 15 ms on 01_01 x2000's band, the same bits;
    its helpers called, or inlined by numba, cost the difference).
    """
    k = band.shape[1] - 1
    n_rows = band.shape[0]
    oc, ov = np.empty(32, np.int64), np.empty(32)
    tc, tv = np.empty(64, np.int64), np.empty(64)
    zeroed = 0                                     # band rows zeroed so far
    for row in range(indptr.shape[0] - 1):
        p0, p1 = indptr[row], indptr[row + 1]
        last = 0
        for p in range(p0, p1):
            if cols[p] > last:
                last = cols[p]
        if last >= zeroed:                         # a new frame's rows: zero them
            zeroed = _zero_rows(band, zeroed, min((last // block + 1) * block, n_rows))
        if p1 - p0 == 1:                           # the pull: a diagonal, for add_damping
            c, v = cols[p0], vals[p0]
            diag[c] += v * v
            single[c] += v * v
            continue
        m = 0                                      # the row's entries, merged by column
        for p in range(p0, p1):
            c, v = cols[p], vals[p]
            i = 0
            while i < m and oc[i] != c:
                i += 1
            if i < m:
                ov[i] += v
            else:
                oc[m], ov[m] = c, v
                m += 1
        for i in range(m):                         # J T: each entry scaled ...
            c, v = oc[i], ov[i]
            diag[c] += v * v
            tc[i], tv[i] = c, v * scale[c]
        t = m
        for i in range(m):                         # ... and its share of the pelvis depth
            s = shear[oc[i]]
            if s != 0.0:
                c, v = depth_col[oc[i]], ov[i] * s
                q = 0
                while q < t and tc[q] != c:
                    q += 1
                if q < t:
                    tv[q] += v
                else:
                    tc[t], tv[t] = c, v
                    t += 1
        largest = 0.0                              # entries under CANCELLED x the largest
        for i in range(t):                         # are rounding: dropped
            largest = max(largest, abs(tv[i]))
        n = 0
        for i in range(t):
            if abs(tv[i]) > CANCELLED * largest:
                tc[n], tv[n] = tc[i], tv[i]
                n += 1
        # every pair once, by entry (columns unsorted: a comparison of them would mispredict)
        for i in range(n):
            ci, vi = tc[i], tv[i]
            band[ci, 0] += vi * vi
            for j in range(i + 1, n):
                cj = tc[j]
                if ci < cj:
                    if cj - ci <= k:
                        band[ci, cj - ci] += vi * tv[j]
                elif ci - cj <= k:
                    band[cj, ci - cj] += vi * tv[j]
    _zero_rows(band, zeroed, n_rows)


@njit(cache=True, nogil=True, error_model="numpy")
def _zero_rows(band, start, end):
    # Zero band rows start..end - 1; returns how many rows are zeroed now.
    for c in range(start, end):
        for d in range(band.shape[1]):
            band[c, d] = 0.0
    return max(start, end)


@njit(cache=True, nogil=True, error_model="numpy")
def add_damping(band, shift, scale, shear, depth_col):
    """Add ``T^T diag(shift) T`` (:func:`normal_band`'s T) into band (V, k + 1)."""
    for c in range(shift.shape[0]):
        zc = depth_col[c]
        if c == zc:
            band[c, 0] += shift[c]
            continue
        band[c, 0] += shift[c] * scale[c] * scale[c]
        band[zc, 0] += shift[c] * shear[c] * shear[c]
        lo, hi = min(c, zc), max(c, zc)
        band[lo, hi - lo] += shift[c] * scale[c] * shear[c]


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


class DampedNormal:
    """The damped normal matrix ``A = J^T J + diag(shift)`` of Jacobian rows, for
    :func:`recon.mtp.positions.solve_banded_spd`; ``J^T J`` is never formed as a sparse matrix.

    Its band is that of ``T^T A T`` (:func:`normal_band`), T the change from each frame's
    coordinates over its pelvis depth (and the depth) to positions at x: every
    acceleration of a frame touches its pelvis depth in positions (a half-bandwidth of
    2 x 51 + 48 = 150), none in those coordinates (2 x 51 = 102; the Cholesky's cost goes
    with its square). ``A^{-1} = T (T^T A T)^{-1} T^T``.

    jacobian : (indptr (R + 1,), cols, vals) rows of J (R, V), V = 51 F
    x : ndarray (F, 17, 3), the positions, m
    reuse : DampedNormal or None, a previous one whose band buffer this one takes over
    """

    def __init__(self, jacobian, x: np.ndarray, reuse=None):
        self.jacobian, self.n_vars = jacobian, x.size
        n, self.nv, self.pz = len(x), x[0].size, PELVIS_DEPTH
        self.k = 2 * self.nv
        positions = x.reshape(n, -1)
        depth = positions[:, self.pz:self.pz + 1]
        self.scale = np.repeat(depth, self.nv, axis=1)
        self.shear = positions / depth
        self.scale[:, self.pz], self.shear[:, self.pz] = 1.0, 0.0
        self._depth_col = np.repeat(np.arange(n) * self.nv + self.pz, self.nv)
        shape = (self.n_vars, self.k + 1)
        if reuse is not None and reuse._band.shape == shape:   # fresh memory is slower
            self._band = reuse._band
        else:
            self._band = np.empty(shape, np.float32)
        self._assemble(self._band)
        self._fresh = True          # the band holds J^T J (a factorization overwrites it)
        self.shift = np.zeros(self.n_vars)

    def _assemble(self, band: np.ndarray) -> np.ndarray:
        self.diagonal, self._single = np.zeros(self.n_vars), np.zeros(self.n_vars)
        normal_band(*self.jacobian, self.scale.ravel(), self.shear.ravel(), self._depth_col,
                    self.nv, band, self.diagonal, self._single)
        return band

    def band(self, dtype) -> np.ndarray:
        """Return the lower band (k + 1, V) of ``T^T A T``, Fortran-ordered; in single
        precision it is this object's buffer, which the next call overwrites.

        The first single-precision band is the one assembled with the Jacobian; a later
        one (a step tried again with more damping, after a factorization overwrote the
        buffer) is assembled again, the same sums in the same order: a retry is rarer
        than a copy of the band would be costly (40 MB on a 2,000-frame clip).
        """
        if dtype == np.float32:
            band = self._band if self._fresh else self._assemble(self._band)
            self._fresh = False
        else:
            band = self._assemble(np.empty((self.n_vars, self.k + 1), dtype))
        add_damping(band, self.shift + self._single, self.scale.ravel(), self.shear.ravel(),
                    self._depth_col)
        return band.T

    def to_band(self, v: np.ndarray) -> np.ndarray:
        """Return ``T^T v`` for v (V,)."""
        v = v.reshape(self.scale.shape)
        out = v * self.scale
        out[:, self.pz] += np.sum(v * self.shear, axis=1)
        return out.ravel()

    def from_band(self, v: np.ndarray) -> np.ndarray:
        """Return ``T v`` for v (V,)."""
        v = v.reshape(self.scale.shape)
        return (v * self.scale + self.shear * v[:, self.pz:self.pz + 1]).ravel()

    def matvec(self, v: np.ndarray) -> np.ndarray:
        return normal_times(*self.jacobian, self.shift, v, np.empty_like(v))

    def sparse(self):
        indptr, cols, vals = self.jacobian
        jac = csr_matrix((vals, cols, indptr), shape=(len(indptr) - 1, self.n_vars))
        return (jac.T @ jac + diags(self.shift)).tocsc()
