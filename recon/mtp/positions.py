"""Whole-clip refinement of joint positions ("mtp+"), soft constraints over all frames.

Near the image plane 1 px of label noise moves a limb in depth by centimetres, and
a hard per-frame decision can be wrong (READING.md, "Depth ambiguity, measured").
Here the constraints act softly and together over the clip: the joint positions
``X`` (F, 17, 3) of every frame minimise, by damped Gauss-Newton with a sparse
Jacobian, the sum of squares of

* the 2D residual, label minus projection, px (seen labels only);
* ``w_bone`` times the error of each bone length and of each distance that the
  rigid pelvis and chest keep (hips, waist; neck, shoulders), in px at the pelvis
  depth;
* ``w_smooth`` times the acceleration (second difference) of each joint's position
  divided by its frame's pelvis depth, in px, and :data:`DEPTH_ACCEL` times as much
  that of the pelvis's log depth. Moving a stretch of frames along the camera's rays
  leaves these unchanged; accelerations in metres would not: a body nearer the camera
  moves fewer metres for the same labels, so they pull it nearer, its bones tilted in
  depth to keep their projected lengths;
  with ``huber`` (mtp+'s refinements after the first, :data:`ACCEL_HUBER`) a seen joint's
  acceleration above it costs linearly instead (Huber's cost, by iteratively reweighted
  least squares): a kicking foot keeps its labels instead of being smoothed off them by
  12-15 px, while the noise is smoothed as before;
* ``w_lean`` times the depth of the neck from the pelvis minus a reference (``lean``; by
  default its median over the clip, from the starting positions), px: the labels hardly
  see the trunk lean towards or away from the camera, and a per-frame solve lets it
  wander far more than people lean (mtp+ gives half an operator's frame 0 as the
  reference, :func:`recon.reconstruct.lean_reference`);
* ``w_floor`` times the height above the floor of each standing ankle (its label
  stands still, :mod:`recon.mtp.floor`), and of any ankle more than
  :data:`BELOW_TOLERANCE_M` under it, px; ``w_still`` times a standing ankle's
  displacement between frames, px. The ankle's ray slopes down from the camera,
  so the floor fixes its depth, and with it the legs' and the pelvis's;
* ``w_twist`` times the difference between the shoulder line's and the hip line's
  pointing in depth (sines, times :data:`TWIST_ARM_M`), px: the spine twists
  little, and the labels hardly see which shoulder is nearer; above :data:`TWIST_HUBER`
  it costs linearly (Huber's cost, reweighted as the accelerations are), so that a
  trunk that does twist (side twists) is not pulled back in line as hard;
* a weak pull to the starting positions, which keeps unseen joints in place, and
  :data:`FIRST_PULL` times as strong at frame 0: the first frame is given (the operator's
  pose, or auto-init's), and the branch choice already holds its branches
  (:data:`recon.mtp.branches.FIXED`); a weak pull there let the accelerations carry a
  knee the next frames put on the other branch back into frame 0 (``first_pull``; mtp+'s
  refinements after the first release auto-init's frame 0, a guess, to its labels).

All residuals are in pixels (metres times focal / pelvis depth), so the weights are
dimensionless.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import LinAlgError, cho_solve_banded, cholesky_banded, solveh_banded
from scipy.sparse import coo_matrix, csc_matrix, issparse
from scipy.sparse.linalg import spsolve

from ..blas import one_blas_thread
from ..camera import Camera
from ..skeleton import JOINT_INDEX, JOINTS, PARENTS, Skeleton, rest_positions
from . import compiled_normal as cn
from .floor import ANKLES

N_J = len(JOINTS)
PULL = 0.02
FIRST_PULL = 300.0      # frame 0's pull, relative to the others' (eval seed 0, before the
                        # hinge tolerance went to 0: 30 gave 49.3 mm, 300 49.2; 1, as before, 49.9)
NECK = JOINT_INDEX["neck"]
BELOW_TOLERANCE_M = 0.03
DEPTH_ACCEL = 12.0      # weight of the pelvis log depth's acceleration, relative to a joint's
                        # (before the depth scales, 4 gave jitter 4.58 against 4.08 m/s2,
                        # truth 4.89, and the same MPJPE)
TWIST_ARM_M = 0.2       # the twist residual is a depth at this distance from the spine
REFINE_ROUNDS = 4       # refinements of a single-precision banded solve ...
REFINED_RESIDUAL = 1e-12  # ... until its residual, relative to the right-hand side, is this
STEP_RESIDUAL = 1e-5    # ... or this for a Gauss-Newton step: the first solve mostly is (5e-7 to
                        # 3e-6 on 01_01); 1e-12 (two more solves and products a step) moved the
                        # runs of eval --all-shared --seeds 3 by 0.16 mm at most, no mean row
START_DAMPING = 1e-2    # Marquardt's damping of the first Gauss-Newton step, of the diagonal
STEP_FRACTIONS = (1.0, 0.5, 0.25)  # a step that does not lower the cost is tried shorter (an
                        # evaluation each) before the damping goes up (a factorization each)
GAUSS_NEWTON_STEPS = 7  # eval --all-shared --seeds 3, mtp+: 6 / 7 / 8 steps give true first
                        # frame 51.8 / 51.4 / 51.3 mm, auto-init 101.3 / 100.8 / 100.6 mm; a step
                        # is one factorization on 01_01 x2000 (refine_positions 0.57 ms per frame
                        # at 8 steps, 0.48 at 7)
ACCEL_HUBER = 1.0       # px: above it an acceleration costs linearly in mtp+'s refinements
                        # after the first (with one such, eval --all-shared --seeds 3: 0.5 /
                        # 0.7 / 1 / 2 gave true 48.1 / 48.1 / 48.1 / 48.2 mm, jitter 5.19 /
                        # 4.92 / 4.73 / 4.53 m/s2, truth 4.89; quadratic: 48.4, 4.45; the
                        # image axes only at 1: 48.3)
TWIST_HUBER = 0.25      # px: above it the twist residual costs linearly, in every refinement
                        # (benchmarks/twist_clips.py, four shared clips twisted 45 degrees,
                        # true / auto-init: quadratic 51.6 / 97.4 mm, 2 px 49.3 / 95.3, 0.5
                        # 46.1 / 92.7, 0.25 44.4 / 92.1, no twist term 43.8 / 86.1; eval
                        # --all-shared --seeds 3, seeds 0-2 / 3-5, true: 41.9 / 42.8, 41.9 /
                        # 42.8, 42.2 / 42.9, 42.2 / 43.0, 43.0 / 43.8; auto 76.5 / 78.1 to
                        # 76.2 / 77.2 at 0.25)
TWIST_LINES = ((JOINT_INDEX["l_shoulder"], JOINT_INDEX["r_shoulder"]),
               (JOINT_INDEX["l_hip"], JOINT_INDEX["r_hip"]))


def rigid_pairs(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """Return joint pairs (P, 2) whose distance the skeleton keeps, and the distances (P,)."""
    pairs = [(PARENTS[j], j) for j in range(1, N_J)]
    groups = (("pelvis", "waist", "l_hip", "r_hip"), ("chest", "neck", "l_shoulder", "r_shoulder"))
    for group in groups:
        idx = [JOINT_INDEX[n] for n in group]
        pairs += [(a, b) for i, a in enumerate(idx) for b in idx[i + 1:]
                  if (a, b) not in pairs and (b, a) not in pairs]
    pairs = np.array(pairs)
    rest = rest_positions(skeleton)
    return pairs, np.linalg.norm(rest[pairs[:, 1]] - rest[pairs[:, 0]], axis=1)


def _line_sines(x: np.ndarray):
    """Yield, for the shoulder line (sign +1) and the hip line (-1) of :data:`TWIST_LINES`,
    (sign, joint a, joint b, d = x_a - x_b (F, 3), its length (F,), its sine in depth (F,))."""
    for sign, (a, b) in zip((1.0, -1.0), TWIST_LINES):
        d = x[:, a] - x[:, b]
        length = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        yield sign, a, b, d, length, d[:, 2] / length


class _System:
    """Residuals and sparse Jacobian of the position problem."""

    def __init__(self, start, points, visible, camera, skeleton, w_smooth, w_bone, w_lean=0.0,
                 floor=None, still=None, w_floor=0.0, w_still=0.0, w_twist=0.0,
                 first_pull=FIRST_PULL, lean=None):
        self.n = start.shape[0]
        self.f, self.c = camera.focal_px, np.array([camera.cx, camera.cy])
        self.points, self.visible = points, visible
        self.pairs, self.lengths = rigid_pairs(skeleton)
        self.start = start
        self.scale = self.f / max(float(np.median(start[:, 0, 2])), 0.1)
        self.w_bone = w_bone * self.scale
        self.pull = PULL * self.scale
        self.w_accel = w_smooth * self.f          # px per unit of position / pelvis depth
        self.w_lean = w_lean * self.scale
        lean = (np.median(start[:, NECK, 2] - start[:, 0, 2]) if lean is None
                else np.asarray(lean, float))
        self.lean_ref = np.ascontiguousarray(np.broadcast_to(lean, (self.n,)), dtype=float)
        self.floor, self.still = floor, still
        self.w_floor, self.w_still = w_floor * self.scale, w_still * self.scale
        self.w_twist = w_twist * self.scale * TWIST_ARM_M
        self.accel_scale = np.ones((max(self.n - 2, 0), N_J))
        self.twist_scale = np.ones(self.n)
        self.first_pull = first_pull
        self._compiled_setup()

    def var(self, frame, joint, axis):
        return (frame * N_J + joint) * 3 + axis

    def build(self, x: np.ndarray):
        """Return residual vector r and Jacobian J (sparse) at positions x (F, 17, 3)."""
        rows, cols, vals, res = [], [], [], []
        offset = 0
        # 2D reprojection
        fr, jt = np.nonzero(self.visible)
        p = x[fr, jt]
        z = p[:, 2]
        proj = self.f * p[:, :2] / z[:, None] + self.c
        r = (proj - self.points[fr, jt]).ravel()
        m = len(fr)
        ru = offset + 2 * np.arange(m)
        rv = ru + 1
        for rr, axis in ((ru, 0), (rv, 1)):
            rows += [rr, rr]
            cols += [self.var(fr, jt, axis), self.var(fr, jt, 2)]
            vals += [self.f / z, -self.f * p[:, axis] / z ** 2]
        res.append(r)
        offset += 2 * m
        # rigid distances
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        d = x[:, b] - x[:, a]                                  # (F, P, 3)
        length = np.linalg.norm(d, axis=2)
        unit = d / np.maximum(length[..., None], 1e-9)
        res.append((self.w_bone * (length - self.lengths)).ravel())
        npairs = len(a)
        rr = offset + np.arange(self.n * npairs)
        frames = np.repeat(np.arange(self.n), npairs)
        aa, bb = np.tile(a, self.n), np.tile(b, self.n)
        u = unit.reshape(-1, 3) * self.w_bone
        for axis in range(3):
            rows += [rr, rr]
            cols += [self.var(frames, bb, axis), self.var(frames, aa, axis)]
            vals += [u[:, axis], -u[:, axis]]
        offset += self.n * npairs
        # accelerations
        if self.n >= 3:
            offset = self._accel_terms(x, rows, cols, vals, res, offset)
        # trunk lean in depth
        if self.w_lean > 0:
            res.append(self.w_lean * (x[:, NECK, 2] - x[:, 0, 2] - self.lean_ref))
            rr = offset + np.arange(self.n)
            k = np.arange(self.n)
            rows += [rr, rr]
            cols += [self.var(k, NECK, 2), self.var(k, 0, 2)]
            vals += [np.full(self.n, self.w_lean), np.full(self.n, -self.w_lean)]
            offset += self.n
        if self.w_twist > 0:
            offset = self._twist_terms(x, rows, cols, vals, res, offset)
        if self.floor is not None and self.w_floor > 0:
            offset = self._floor_terms(x, rows, cols, vals, res, offset)
        # pull to the start, held at frame 0
        pull = np.full(x.shape, self.pull)
        pull[0] *= self.first_pull
        res.append(((x - self.start) * pull).ravel())
        rr = offset + np.arange(x.size)
        rows.append(rr)
        cols.append(np.arange(x.size))
        vals.append(pull.ravel())
        offset += x.size
        jac = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(offset, x.size)).tocsr()
        return np.concatenate(res), jac


    def _accel_terms(self, x, rows, cols, vals, res, offset):
        z0 = x[:, 0, 2]
        w = self.w_accel
        y = x / z0[:, None, None]
        acc = (y[2:] - 2 * y[1:-1] + y[:-2]) * w * self.accel_scale[..., None]
        res.append(acc.ravel())
        k = np.arange(self.n - 2)
        kk, jj, ax = np.meshgrid(k, np.arange(N_J), np.arange(3), indexing="ij")
        rr = offset + np.arange(acc.size)
        kk, jj, ax = kk.ravel(), jj.ravel(), ax.ravel()
        ws = w * self.accel_scale[kk, jj]
        for shift, coef in ((0, 1.0), (1, -2.0), (2, 1.0)):
            f = kk + shift
            rows += [rr, rr]
            cols += [self.var(f, jj, ax), self.var(f, 0, 2)]
            vals += [coef * ws / z0[f], -coef * ws * x[f, jj, ax] / z0[f] ** 2]
        offset += acc.size
        # the pelvis's own depth (y keeps its z at 1)
        w = w * DEPTH_ACCEL
        logz = np.log(z0)
        res.append((logz[2:] - 2 * logz[1:-1] + logz[:-2]) * w)
        rr = offset + k
        for shift, coef in ((0, 1.0), (1, -2.0), (2, 1.0)):
            rows.append(rr)
            cols.append(self.var(k + shift, 0, 2))
            vals.append(coef * w / z0[k + shift])
        return offset + len(k)

    def reweigh(self, x: np.ndarray, huber: float) -> None:
        """Set :attr:`accel_scale` (F - 2, 17) for Huber's cost of each joint's acceleration
        at x (F, 17, 3): quadratic up to ``huber`` (px, the residual's units, a 3-vector's
        length), linear beyond (iteratively reweighted least squares: the row scaled by
        ``sqrt(huber / size)``). A joint whose label is missing in any of the acceleration's
        three frames stays quadratic: it has no label to keep, only the smoothness to follow.
        ``huber`` 0: every scale 1.
        """
        self.accel_scale[:] = 1.0
        if self.n < 3 or huber <= 0:
            return
        y = x / x[:, 0, 2][:, None, None]
        size = np.linalg.norm((y[2:] - 2 * y[1:-1] + y[:-2]) * self.w_accel, axis=-1)
        seen = self.visible[2:] & self.visible[1:-1] & self.visible[:-2]
        self.accel_scale[seen] = np.sqrt(huber / np.maximum(size[seen], huber))

    def reweigh_twist(self, x: np.ndarray, huber: float) -> None:
        """Set :attr:`twist_scale` (F,) for Huber's cost of each frame's twist residual at x
        (F, 17, 3): quadratic up to ``huber`` px, linear beyond (as :meth:`reweigh`); 0:
        every scale 1."""
        self.twist_scale[:] = 1.0
        if huber <= 0 or self.w_twist <= 0:
            return
        total = sum(sign * sine for sign, *_, sine in _line_sines(x))
        size = np.abs(self.w_twist * total)
        self.twist_scale[:] = np.sqrt(huber / np.maximum(size, huber))

    def _twist_terms(self, x, rows, cols, vals, res, offset):
        k = np.arange(self.n)
        rr = offset + k
        total = np.zeros(self.n)
        for sign, a, b, d, length, sine in _line_sines(x):
            total += sign * sine
            # d(sine)/dd = (e_z - sine * d / |d|) / |d|
            grad = -(sine / length)[:, None] * d / length[:, None]
            grad[:, 2] += 1.0 / length
            grad *= sign * (self.w_twist * self.twist_scale)[:, None]
            for axis in range(3):
                rows += [rr, rr]
                cols += [self.var(k, a, axis), self.var(k, b, axis)]
                vals += [grad[:, axis], -grad[:, axis]]
        res.append(self.w_twist * self.twist_scale * total)
        return offset + self.n

    def _floor_terms(self, x, rows, cols, vals, res, offset):
        up, level = self.floor
        ankles = np.array(ANKLES)
        height = x[:, ankles] @ up - level                      # (F, 2)
        on = self.still | (height < -BELOW_TOLERANCE_M)
        fr, side = np.nonzero(on)
        target = np.where(self.still[fr, side], 0.0, -BELOW_TOLERANCE_M)
        res.append(self.w_floor * (height[fr, side] - target))
        rr = offset + np.arange(len(fr))
        for axis in range(3):
            rows.append(rr)
            cols.append(self.var(fr, ankles[side], axis))
            vals.append(np.full(len(fr), self.w_floor * up[axis]))
        offset += len(fr)
        if self.w_still > 0:
            fr, side = np.nonzero(self.still[1:] & self.still[:-1])
            joint = ankles[side]
            step = (x[fr + 1, joint] - x[fr, joint]) * self.w_still   # (n, 3)
            res.append(step.ravel())
            rr = offset + np.arange(step.size).reshape(-1, 3)
            for axis in range(3):
                rows += [rr[:, axis], rr[:, axis]]
                cols += [self.var(fr + 1, joint, axis), self.var(fr, joint, axis)]
                vals += [np.full(len(fr), self.w_still), np.full(len(fr), -self.w_still)]
            offset += step.size
        return offset

    def _compiled_setup(self) -> None:
        """Arrange the problem's constants for :func:`compiled_normal.evaluate`."""
        self.seen = np.argwhere(self.visible).astype(np.int64)
        self.seen_ptr = self._frame_pointers(self.seen[:, 0])
        self.twist_joints = np.array(TWIST_LINES, np.int64).ravel()
        self.on_floor = self.floor is not None and self.w_floor > 0
        up, level = self.floor if self.on_floor else (np.zeros(3), 0.0)
        self.up = np.asarray(up, float)
        self.weights = np.array([self.f, self.c[0], self.c[1], self.w_bone, self.w_accel,
                                 DEPTH_ACCEL, self.w_lean, self.w_floor,
                                 self.w_still, self.w_twist, self.pull, level,
                                 self.pull * self.first_pull])
        self.terms = np.array([self.w_lean > 0, self.w_twist > 0, self.on_floor], np.int64)
        self.still_rows = np.zeros((0, 2), np.int64)
        if self.on_floor and self.w_still > 0:
            fr, side = np.nonzero(self.still[1:] & self.still[:-1])
            self.still_rows = np.stack([fr, np.array(ANKLES)[side]], 1).astype(np.int64)
        self.still_ptr = self._frame_pointers(self.still_rows[:, 0] + 1)
        self._buffers = {}

    def _frame_pointers(self, frames: np.ndarray) -> np.ndarray:
        """Return each frame's first index (F + 1,) into ``frames`` (sorted)."""
        return np.searchsorted(frames, np.arange(self.n + 1)).astype(np.int64)

    def _floor_rows(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the (frame, ankle) (Q, 2) held to the floor at x, and their heights' targets."""
        if not self.on_floor:
            return np.zeros((0, 2), np.int64), np.zeros(0)
        ankles = np.array(ANKLES)
        height = x[:, ankles] @ self.up - self.weights[cn.W_LEVEL]
        fr, side = np.nonzero(self.still | (height < -BELOW_TOLERANCE_M))
        target = np.where(self.still[fr, side], 0.0, -BELOW_TOLERANCE_M)
        return np.stack([fr, ankles[side]], 1).astype(np.int64), target

    def evaluate(self, x: np.ndarray, jacobian: bool = True):
        """Return residuals (R,) at x (F, 17, 3) and, if ``jacobian``, the Jacobian's rows.

        The same residuals as :meth:`build` (in another order) by a compiled kernel; the
        Jacobian is ``(indptr (R + 1,), cols, vals)``, its columns those of :meth:`var`. The
        arrays are views of this system's buffers (fresh memory
        costs as much as the kernel), which the next call of the same kind overwrites.
        """
        floor_rows, floor_target = self._floor_rows(x)
        rows, nnz = self._sizes(len(floor_rows))
        if jacobian not in self._buffers:      # room for every ankle on or under the floor
            most_rows, most_nnz = self._sizes(2 * self.n)
            self._buffers[jacobian] = (np.empty(most_rows), np.empty(most_rows + 1, np.int64),
                                       np.empty(most_nnz if jacobian else 0, np.int32),
                                       np.empty(most_nnz if jacobian else 0))
        r, indptr, cols, vals = self._buffers[jacobian]
        cn.evaluate(x, self.start, self.points, self.seen, self.seen_ptr, self.pairs,
                    self.lengths, self.twist_joints, NECK, floor_rows,
                    self._frame_pointers(floor_rows[:, 0]), floor_target, self.still_rows,
                    self.still_ptr, self.up, self.weights, self.terms, self.accel_scale,
                    self.twist_scale, self.lean_ref, r,
                    indptr, cols, vals, jacobian)
        if not jacobian:
            return r[:rows]
        return r[:rows], (indptr[:rows + 1], cols[:nnz], vals[:nnz])

    def _sizes(self, n_floor: int) -> tuple[int, int]:
        """Return the rows and Jacobian entries of the residuals with n_floor floor rows."""
        n, accel, v = self.n, max(self.n - 2, 0), 3 * N_J
        lean, twist = self.terms[0] * n, self.terms[1] * n
        # an acceleration triple: v coordinates of 3 frames, each with its frame's pelvis
        # depth (2 entries), and the pelvis log depth (3 entries)
        rows = (2 * len(self.seen) + n * len(self.pairs) + (v + 1) * accel + lean + twist
                + n_floor + 3 * len(self.still_rows) + n * v)
        nnz = (4 * len(self.seen) + 6 * n * len(self.pairs) + (6 * v + 3) * accel + 2 * lean
               + 12 * twist + 3 * n_floor + 6 * len(self.still_rows) + n * v)
        return int(rows), int(nnz)


class _SparseLhs:
    """A sparse symmetric matrix in the interface of :class:`compiled_normal.DampedNormal`."""

    def __init__(self, lhs):
        self.lhs = csc_matrix(lhs)
        # scipy's sums are not marked canonical: sort, so that no entry repeats
        self.lhs.sum_duplicates()
        col = np.repeat(np.arange(self.lhs.shape[1]), np.diff(self.lhs.indptr))
        keep = self.lhs.indices >= col                 # the lower triangle, diagonal included
        self.col, self.offset = col[keep], self.lhs.indices[keep] - col[keep]
        self.values = self.lhs.data[keep]

    def band(self, dtype) -> np.ndarray:
        band = np.zeros((int(self.offset.max(initial=0)) + 1, self.lhs.shape[0]), dtype)
        band[self.offset, self.col] = self.values
        return band

    def matvec(self, v: np.ndarray) -> np.ndarray:
        return self.lhs @ v

    def to_band(self, v: np.ndarray) -> np.ndarray:
        return v

    from_band = to_band

    def sparse(self):
        return self.lhs


def solve_banded_spd(lhs, rhs: np.ndarray, tolerance: float = REFINED_RESIDUAL) -> np.ndarray:
    """Return the solution of the sparse symmetric positive definite system ``lhs x = rhs``.

    The variables are ordered frame by frame and couple at most two frames apart (the
    accelerations), so ``lhs`` is banded (half-bandwidth 2 x 51 here): a banded Cholesky
    costs about a tenth of a general sparse LU on a 2,000 frame clip. It is factored in
    single precision (half the time again) and the solution refined against ``lhs`` in
    double precision until its residual is ``tolerance`` times the right-hand side's (by
    default :data:`REFINED_RESIDUAL`, double's rounding); a system where that fails is
    solved in double precision, and one that is not numerically positive definite by LU.

    ``lhs`` is a scipy sparse matrix or a :class:`compiled_normal.DampedNormal` (which
    hands the Cholesky ``T^T lhs T`` and maps vectors by T).
    """
    lhs = _SparseLhs(lhs) if issparse(lhs) else lhs
    with one_blas_thread():
        return _solve_banded(lhs, rhs, tolerance)


def _solve_banded(lhs, rhs: np.ndarray, tolerance: float) -> np.ndarray:
    """Return :func:`solve_banded_spd`'s solution, ``lhs`` a band-providing matrix."""
    scale = max(float(np.linalg.norm(rhs)), 1e-300)
    try:
        band = lhs.band(np.float32)
        factor = (cholesky_banded(band, lower=True, overwrite_ab=True, check_finite=False), True)
        x, residual = np.zeros_like(rhs), rhs
        for _ in range(1 + REFINE_ROUNDS):     # the solve, then its refinements
            x += lhs.from_band(cho_solve_banded(factor, lhs.to_band(residual).astype(np.float32),
                                                check_finite=False))
            residual = rhs - lhs.matvec(x)
            if np.linalg.norm(residual) <= tolerance * scale:
                return x
    except LinAlgError:
        pass
    try:
        return lhs.from_band(solveh_banded(lhs.band(np.float64), lhs.to_band(rhs), lower=True,
                                           overwrite_ab=True, check_finite=False))
    except LinAlgError:
        return spsolve(lhs.sparse(), rhs)


def _shortened_step(system: _System, x: np.ndarray, step: np.ndarray,
                    cost: float) -> tuple[np.ndarray, float]:
    """Return the first of ``x + a step`` (a in :data:`STEP_FRACTIONS`, depths kept 5 cm in
    front of the camera) that costs less than ``cost``, and its cost; else the last one tried.

    A Gauss-Newton step that overshoots mostly points the right way: shortening it costs
    an evaluation where more damping costs a factorization (eval --all-shared --seeds 3,
    mtp+, against damping alone from 1e-4: true first frame 51.9 to 51.3 mm, flips 37.0
    to 36.3 %; auto-init 103.9 to 100.6 mm; factorizations on 01_01 x2000 14 to 8).
    """
    for fraction in STEP_FRACTIONS:
        trial = x + fraction * step
        trial[..., 2] = np.maximum(trial[..., 2], 0.05)
        trial_cost = float(np.sum(system.evaluate(trial, jacobian=False) ** 2))
        if trial_cost < cost:
            break
    return trial, trial_cost


def refine_positions(start: np.ndarray, points: np.ndarray, confidence: np.ndarray,
                     camera: Camera, skeleton: Skeleton, *, w_smooth: float = 1.0,
                     w_bone: float = 10.0, w_lean: float = 0.0,
                     floor: tuple[np.ndarray, float] | None = None,
                     still: np.ndarray | None = None, w_floor: float = 0.0,
                     w_still: float = 0.0, w_twist: float = 0.0,
                     iterations: int = GAUSS_NEWTON_STEPS, on_step=None,
                     huber: float = 0.0, first_pull: float = FIRST_PULL,
                     lean: float | None = None,
                     twist_huber: float | None = None) -> np.ndarray:
    """Return joint positions (F, 17, 3) refined over the whole clip.

    Parameters
    ----------
    start : ndarray (F, 17, 3), starting positions, camera coordinates, metres
    points : ndarray (F, 17, 2), labels, px; NaN where missing
    confidence : ndarray (F, 17), 0 where missing
    camera : Camera, the reconstructor's camera (identity pose)
    skeleton : Skeleton, its bone lengths and rigid pelvis and chest
    w_smooth, w_bone : weights of accelerations and rigid distances against 1 px
    w_lean : weight of the neck's depth from the pelvis against ``lean``
    lean : m, that depth's reference, one for the clip or (F,) one per frame; None for its
        median over ``start``
    floor : (up (3,), level m) of :func:`recon.mtp.floor.floor_plane`, or None
    still : ndarray (F, 2), bool, the standing ankles (:func:`recon.mtp.floor.standing`)
    w_twist : weight of the shoulder line's twist in depth from the hip line's
    w_floor, w_still : weights of a standing ankle's height and displacement, m against
        1 px at the pelvis depth
    iterations : Gauss-Newton steps (:data:`GAUSS_NEWTON_STEPS`)
    on_step : callable(step, iterations) or None, called after each Gauss-Newton step
        (progress; it may raise to stop the refinement)
    huber : px; above it a seen joint's acceleration costs linearly, not quadratically
        (:meth:`_System.reweigh`, reweighted after every accepted step); 0 for none
    first_pull : frame 0's pull to its start, relative to the other frames'
        (:data:`FIRST_PULL`; 1: frame 0 is held no more than the others)
    """
    twist_huber = TWIST_HUBER if twist_huber is None else float(twist_huber)
    start = np.asarray(start, float)
    visible = (np.asarray(confidence) > 0) & np.isfinite(points).all(axis=-1)
    system = _System(start, np.nan_to_num(np.asarray(points, float)), visible, camera,
                     skeleton, w_smooth, w_bone, w_lean, floor,
                     None if still is None else np.asarray(still, bool), w_floor, w_still,
                     w_twist, first_pull, lean)
    x = start.copy()
    damping = START_DAMPING
    system.reweigh(x, huber)
    system.reweigh_twist(x, twist_huber)
    normal, moved = None, True
    for it in range(iterations):
        if moved:                      # the Jacobian only at accepted points
            r, jac = system.evaluate(x)
            # the cost at x under the scales reweighted there (the residuals are those of
            # evaluate(x, jacobian=False), to the bit: no evaluation of its own)
            cost = float(r @ r)
            normal = cn.DampedNormal(jac, x, reuse=normal)
            grad = cn.transpose_times(*jac, r, np.empty(x.size))
            moved = False
        for _attempt in range(4):
            # Marquardt: damping scaled by the diagonal, so every variable is damped alike.
            normal.shift = damping * normal.diagonal + 1e-9
            step = solve_banded_spd(normal, -grad, STEP_RESIDUAL).reshape(x.shape)
            trial, trial_cost = _shortened_step(system, x, step, cost)
            if trial_cost < cost:
                x, cost, moved = trial, trial_cost, True
                damping = max(damping * 0.3, 1e-7)
                if huber > 0 or twist_huber > 0:   # the scales follow the accepted point
                    system.reweigh(x, huber)   # (its cost: the next step's evaluation)
                    system.reweigh_twist(x, twist_huber)
                break
            damping *= 10.0
        if on_step is not None:
            on_step(it + 1, iterations)
    return x
