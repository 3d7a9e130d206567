"""The frame loop of the MTP reconstructor: a Qt-free generator over frames.

Two engines run the same frame loop: ``"numpy"`` (:mod:`recon.mtp.solve`,
:mod:`recon.mtp.translate`: the readable reference, batched numpy) and ``"compiled"``
(:mod:`recon.mtp.compiled`: the same arithmetic in numba kernels, the default; its
frame loop is about 30 times faster). They agree to rounding; see
:mod:`recon.mtp.compiled_solve`.
"""

from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Iterator

import numpy as np

from ..camera import Camera
from ..kinematics import (matrices_from_euler, matrices_from_rotvecs,
                          rotvecs_from_matrices)
from ..skeleton import JOINTS, Skeleton, limits_array
from . import compiled, solve, translate
from .angles import euler_within_limits
from .deviation import FrameData
from .solve import COARSE_STEPS, FrameFit, Pose, check_mode, fk_pose
from .weights import DEFAULT_WEIGHTS, Weights

MIN_LABELS = 4
RESEED_PX = 8.0
RESEED_DEPTH_STEP = 0.3
RESEED_STEPS = (32.0, 16.0, 8.0, 4.0, 2.0, 1.0, 0.5, 0.25)
# The re-seed also starts from the solve turned about its spine by these (degrees): a turn
# away from the camera (the zombie walk from azimuth -20, 27 to -160 degrees in 14 frames)
# left the solve facing the camera with its labels lost, where a search from its own pose
# could not turn it (benchmarks/video_to_bvh.py --moved; docs/recon_measured.md, "mtp+'s
# re-seed also turns the body about its spine").
RESEED_TURNS_DEG = (45.0, -45.0, 90.0, -90.0)
RESEED_TURN_SHARE = 0.7  # a turned start is taken only if its labels fit this many times
                         # better than the search from the solve itself
BATCH_FRAMES = 100  # frames the compiled engine solves per call (iter_reconstruct)
FEW_LABELS = "only {} labels seen; the posture follows the trend"
DIVERGED = "the solve diverged; the previous posture is kept"
NECK = JOINTS.index("neck")
_LIMITS = limits_array()


class InputError(ValueError):
    """Reconstructor inputs of the wrong shape or meaning."""


@dataclass(frozen=True)
class Engine:
    """The per-frame operations the frame loop uses (the numpy or the compiled ones)."""

    fk_pose: Callable
    solve_posture: Callable
    translate_pelvis: Callable
    residuals: Callable
    frame_fit: Callable
    first_pose: Callable
    turned_root: Callable


def turned_root(pose: Pose, degrees: float, offsets: np.ndarray) -> Pose:
    """Return a copy of ``pose`` turned by ``degrees`` about its spine (the unit vector from
    the pelvis to the neck) through the pelvis: Rodrigues' rotation times the root's matrix
    (the pose itself where the spine has no length)."""
    axis = pose.positions[NECK] - pose.positions[0]
    length = np.sqrt((axis[0] * axis[0] + axis[1] * axis[1]) + axis[2] * axis[2])
    local = pose.local.copy()
    if length > 0:
        x, y, z = axis / length
        t = np.radians(degrees)
        c, s, k = np.cos(t), np.sin(t), 1.0 - np.cos(t)
        turn = np.array([[c + x * x * k, x * y * k - z * s, x * z * k + y * s],
                         [y * x * k + z * s, c + y * y * k, y * z * k - x * s],
                         [z * x * k - y * s, z * y * k + x * s, c + z * z * k]])
        local[0] = turn @ pose.local[0]
    return fk_pose(Pose(pose.root.copy(), pose.euler.copy(), local), offsets)


def first_pose(first_root: np.ndarray, first_rotations: np.ndarray, offsets: np.ndarray) -> Pose:
    """Return the Pose of frame 0 from a root (3,) and rotation vectors (17, 3)."""
    local = matrices_from_rotvecs(first_rotations)
    return fk_pose(Pose(first_root.copy(), euler_within_limits(local), local), offsets)


ENGINES = {
    "compiled": Engine(compiled.fk_pose, compiled.solve_posture, compiled.translate_pelvis,
                       compiled.residuals, compiled.frame_fit, compiled.first_pose,
                       compiled.turned_root),
    "numpy": Engine(fk_pose, solve.solve_posture, translate.translate_pelvis, solve.residuals,
                    solve.frame_fit, first_pose, turned_root),
}
"""The engines by name; "compiled" is the default, "numpy" the readable reference."""


def check_engine(engine: str) -> Engine:
    """Return the Engine called ``engine``; raise InputError naming the choices."""
    if engine not in ENGINES:
        raise InputError(f"unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")
    return ENGINES[engine]


def check_inputs(points_2d: np.ndarray, confidence: np.ndarray, first_root: np.ndarray,
                 first_rotations: np.ndarray) -> tuple[np.ndarray, ...]:
    """Return the inputs as float arrays; raise InputError naming a wrong shape."""
    pts = np.asarray(points_2d, dtype=float)
    conf = np.asarray(confidence, dtype=float)
    root = np.asarray(first_root, dtype=float)
    rot = np.asarray(first_rotations, dtype=float)
    if pts.ndim != 3 or pts.shape[1:] != (len(JOINTS), 2) or pts.shape[0] == 0:
        raise InputError(f"points_2d must have shape (F, 17, 2) with F >= 1, got {pts.shape}")
    if conf.shape != pts.shape[:2]:
        raise InputError(f"confidence must have shape {pts.shape[:2]}, got {conf.shape}")
    if root.shape != (3,) or not root[2] > 0:
        raise InputError(f"first_root must be (3,) in front of the camera (z > 0), got {root}")
    if rot.shape != (len(JOINTS), 3):
        raise InputError(f"first_rotations must be (17, 3) rotation vectors, got {rot.shape}")
    return pts, conf, root, rot


def frame_data(camera: Camera, points: np.ndarray, confidence: np.ndarray, root: np.ndarray,
               targets: np.ndarray | None) -> FrameData:
    """Return the FrameData of one frame; labels with confidence 0 or NaN are missing."""
    labels, visible = labels_seen(points, confidence)
    return FrameData(labels, visible, camera.focal_px, camera.cx, camera.cy, root, targets)


def labels_seen(points: np.ndarray, confidence: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the labels (..., 17, 2) px, NaN where missing, and which are seen (..., 17),
    of points (..., 17, 2) and confidences (..., 17): a label of confidence 0 or NaN is not."""
    points = np.asarray(points, float)
    visible = (np.asarray(confidence) > 0) & np.isfinite(points).all(axis=-1)
    return np.where(visible[..., None], points, np.nan), visible


def _camera_px(camera: Camera) -> np.ndarray:
    """Return the compiled kernels' camera (3,): focal px, cx, cy."""
    return np.array([camera.focal_px, camera.cx, camera.cy])


def _relative_rotvec(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return rotation vectors (..., 3) of a^T b for matrices (..., 3, 3)."""
    return rotvecs_from_matrices(np.swapaxes(a, -1, -2) @ b)


def predict_pose(prev: Pose, prev2: Pose | None, gain: float, offsets: np.ndarray,
                 fk: Callable = fk_pose) -> Pose:
    """Return the starting pose of frame K: K-1, plus ``gain`` times the last step."""
    pose = prev.copy()
    if prev2 is not None and gain > 0:
        pose.root = prev.root + gain * (prev.root - prev2.root)
        euler = prev.euler + gain * (prev.euler - prev2.euler)
        pose.euler = np.clip(euler, _LIMITS[..., 0], _LIMITS[..., 1])
        pose.local = matrices_from_euler(pose.euler)
        step = _relative_rotvec(prev2.local[0], prev.local[0]) * gain
        pose.local[0] = prev.local[0] @ matrices_from_rotvecs(step)
    return fk(pose, offsets)


class FrameSolver:
    """Solves frame after frame, keeping the history the predictors need."""

    def __init__(self, camera: Camera, skeleton: Skeleton, weights: Weights, mode: str,
                 engine: str = "compiled", reseed_turns: tuple[float, ...] | None = None):
        self.camera, self.weights, self.mode = camera, weights, check_mode(mode)
        self.reseed_turns = RESEED_TURNS_DEG if reseed_turns is None else tuple(reseed_turns)
        self.ops = check_engine(engine)
        self.offsets = skeleton.offsets
        self.skeleton = skeleton
        self.history: list[Pose] = []
        self.depths: list[float] = []

    def start(self, pose: Pose, points: np.ndarray, confidence: np.ndarray) -> FrameFit:
        """Take ``pose`` as frame 0 and return its fit (evaluated, not solved)."""
        self.history, self.depths = [pose], [float(pose.root[2])]
        data = frame_data(self.camera, points, confidence, pose.root, None)
        terms = self.ops.solve_posture(pose.copy(), data, self.weights, self.offsets, (), False)
        return self.ops.frame_fit(pose, data, terms, 0.0)

    def step(self, points: np.ndarray, confidence: np.ndarray) -> FrameFit:
        """Solve the next frame from its labels (17, 2) and confidences (17,)."""
        plus = self.mode == "mtp+"
        prev = self.history[-1]
        prev2 = self.history[-2] if len(self.history) > 1 else None
        pose = predict_pose(prev, prev2, self.weights.velocity_gain if plus else 0.0,
                            self.offsets, self.ops.fk_pose)
        targets = None if self.mode == "independent" else pose.positions - pose.root
        data = frame_data(self.camera, points, confidence, pose.root.copy(), targets)
        n_seen = int(data.visible.sum())
        if n_seen < MIN_LABELS:
            return self._keep(pose, data, FEW_LABELS.format(n_seen))
        terms, tdf, data = self._solve(pose, data, prev, COARSE_STEPS, plus)
        if plus:
            pose, terms, tdf, data = self._reseed_if_lost(pose, terms, tdf, data, prev)
        if not np.all(np.isfinite(pose.positions)) or pose.root[2] <= 0:
            return self._keep(predict_pose(prev, None, 0.0, self.offsets, self.ops.fk_pose), data,
                              DIVERGED)
        return self._accept(pose, data, terms, tdf)

    def steps(self, points: np.ndarray, confidence: np.ndarray) -> list[FrameFit]:
        """Return :meth:`step` of each of the next M frames: labels (M, 17, 2), confidences (M, 17).

        The compiled engine solves them in one call (the same FrameFits, without the
        per-frame Python); with velocity prediction ("mtp+", ``velocity_gain`` > 0) they
        are solved one by one.
        """
        if self.ops is not ENGINES["compiled"] or (self.mode == "mtp+"
                                                   and self.weights.velocity_gain > 0):
            return [self.step(p, c) for p, c in zip(points, confidence)]
        labels, visible = labels_seen(points, confidence)
        fits, last = compiled.solve_frames(
            self.history[-1], self.depths, labels, visible, _camera_px(self.camera), self.offsets,
            self.weights, self.mode, min_labels=MIN_LABELS, reseed_px=RESEED_PX,
            coarse_steps=COARSE_STEPS, reseed_steps=(RESEED_STEPS, RESEED_STEPS[3:]),
            reseed_depth_step=RESEED_DEPTH_STEP, reseed_turns=self.reseed_turns,
            turn_share=RESEED_TURN_SHARE, few_labels=FEW_LABELS, diverged=DIVERGED)
        self.history = [last]    # the frame before it only serves velocity prediction
        self.depths += [float(f.root[2]) for f in fits]
        return fits

    def _solve(self, pose: Pose, data: FrameData, prev: Pose, steps: tuple[float, ...],
               plus: bool) -> tuple[dict, float, FrameData]:
        posture = pose.positions - pose.root
        root, tdf = self.ops.translate_pelvis(data, posture, prev.root, self.depths,
                                              self.weights.w_depth_trend, self.mode != "independent")
        pose.root = root
        data = dataclasses.replace(data, root=root)
        terms = self.ops.solve_posture(pose, data, self.weights, self.offsets, steps, plus)
        return terms, tdf, data

    def _reseed_if_lost(self, pose: Pose, terms: dict, tdf: float, data: FrameData,
                        prev: Pose) -> tuple:
        """Return the better of the solve and wide searches without predictors ("mtp+").

        When a label ends up far from its projection, the predictors are holding the
        posture on a wrong branch; the wide search finds the labels again. It starts
        from the solve and from the solve turned about its spine by each of
        ``reseed_turns`` (:data:`RESEED_TURNS_DEG` by default); a turned start counts only
        if its labels fit :data:`RESEED_TURN_SHARE` times better than the plain search's,
        and the best of them is kept if it fits clearly better than the solve.
        """
        ops = self.ops
        worst = np.nanmax(np.where(data.visible, ops.residuals(pose.positions, data), np.nan))
        if not worst > RESEED_PX:
            return pose, terms, tdf, data
        best, best_tdf, best_cost, plain_cost = None, 0.0, np.inf, np.inf
        starts = [pose] + [ops.turned_root(pose, a, self.offsets) for a in self.reseed_turns]
        for c, start in enumerate(starts):
            wide, wide_tdf = self._wide_search(start, data)
            if not np.all(np.isfinite(wide.positions)) or not wide.root[2] > 0:
                continue
            cost = np.nansum(ops.residuals(wide.positions, data))
            if c == 0:
                plain_cost = cost
            if cost < best_cost and (c == 0 or cost < RESEED_TURN_SHARE * plain_cost):
                best, best_tdf, best_cost = wide, wide_tdf, cost
        if best is not None and best_cost < 0.7 * np.nansum(ops.residuals(pose.positions, data)):
            data = dataclasses.replace(data, root=best.root.copy())
            terms = ops.solve_posture(best.copy(), data, self.weights, self.offsets, (), False)
            return best, terms, best_tdf, data
        return pose, terms, tdf, data

    def _wide_search(self, start: Pose, data: FrameData) -> tuple[Pose, float]:
        """Return ``start`` searched again without predictors, depth and posture, and the
        last translation DF."""
        ops = self.ops
        wide = start.copy()
        free = dataclasses.replace(data, targets=None)
        wide_tdf = 0.0
        for steps in (RESEED_STEPS, RESEED_STEPS[3:]):
            # The depth is searched again too: a wrong depth alone can lose the labels.
            wide.root, wide_tdf = ops.translate_pelvis(free, wide.positions - wide.root, wide.root,
                                                       [], 0.0, False, max_step=RESEED_DEPTH_STEP)
            free = dataclasses.replace(free, root=wide.root.copy())
            ops.solve_posture(wide, free, self.weights, self.offsets, steps, False)
        return wide, wide_tdf

    def _keep(self, pose: Pose, data: FrameData, message: str) -> FrameFit:
        terms = self.ops.solve_posture(pose.copy(), data, self.weights, self.offsets, (), False)
        return self._accept(pose, data, terms, 0.0, message)

    def _accept(self, pose: Pose, data: FrameData, terms: dict, tdf: float,
                message: str = "") -> FrameFit:
        self.history = self.history[-1:] + [pose]
        self.depths.append(float(pose.root[2]))
        return self.ops.frame_fit(pose, data, terms, tdf, message)


def iter_reconstruct(points_2d: np.ndarray, confidence: np.ndarray, *, camera: Camera,
                     skeleton: Skeleton, first_root: np.ndarray, first_rotations: np.ndarray,
                     weights: Weights | None = None, mode: str = "mtp",
                     cancel: threading.Event | None = None, engine: str = "compiled",
                     reseed_turns: tuple[float, ...] | None = None
                     ) -> Iterator[tuple[int, FrameFit]]:
    """Yield ``(frame_index, FrameFit)`` for every frame, solving them in order.

    Parameters
    ----------
    points_2d : ndarray, shape (F, 17, 2), pixels, x right, y down; NaN where missing
    confidence : ndarray, shape (F, 17); 0 marks a missing label
    camera : Camera, the reconstructor's camera; its pose is ignored (identity): all
        results are in camera coordinates (x right, y down, z forward, metres)
    skeleton : Skeleton, bone lengths of the subject
    first_root : ndarray (3,), pelvis position at frame 0, camera coordinates, metres
    first_rotations : ndarray (17, 3), local rotation vectors at frame 0, radians; the
        root's is relative to the camera axes
    weights : Weights, default :data:`recon.mtp.weights.DEFAULT_WEIGHTS`
    mode : "independent", "mtp" (the paper) or "mtp+"
    cancel : threading.Event; when set, the generator stops before the next frame
    engine : "compiled" (numba kernels) or "numpy" (the reference); they agree to rounding.
        The compiled engine solves :data:`BATCH_FRAMES` frames a call
        (:meth:`FrameSolver.steps`) and yields them one by one; a cancel is seen before
        each frame either way.
    reseed_turns : degrees, the turns about the spine that mtp+'s re-seed also starts from;
        None for :data:`RESEED_TURNS_DEG`, () for none
    """
    pts, conf, root, rot = check_inputs(points_2d, confidence, first_root, first_rotations)
    solver = FrameSolver(camera, skeleton, weights or DEFAULT_WEIGHTS, mode, engine,
                         reseed_turns)
    yield 0, solver.start(solver.ops.first_pose(root, rot, skeleton.offsets), pts[0], conf[0])
    batch = BATCH_FRAMES if engine == "compiled" else 1
    for start in range(1, pts.shape[0], batch):
        if cancel is not None and cancel.is_set():
            return
        end = min(start + batch, pts.shape[0])
        for k, fit in enumerate(solver.steps(pts[start:end], conf[start:end]), start):
            if cancel is not None and cancel.is_set():
                return
            yield k, fit


REFINE_STEPS = (1.0, 0.5, 0.25)


@lru_cache(maxsize=32)
def refine_weights(weights: Weights) -> Weights:
    """Return the re-solve's weights: the 3D predictor pulls (``w_refine_prior``), no depth term."""
    return weights.replace(w_3d=weights.w_refine_prior, w_z=0.0)


def refine_frame(camera: Camera, skeleton: Skeleton, weights: Weights, root: np.ndarray,
                 rotations: np.ndarray, points: np.ndarray, confidence: np.ndarray,
                 steps: tuple[float, ...] = REFINE_STEPS, engine: str = "compiled") -> FrameFit:
    """Return a short re-solve of a filtered frame against its labels.

    The predictors pull towards the filtered pose itself (weight ``w_refine_prior``),
    so the re-solve only corrects what the filter moved off the labels.
    """
    ops = check_engine(engine)
    pose = ops.first_pose(np.asarray(root, float), np.asarray(rotations, float), skeleton.offsets)
    targets = pose.positions - pose.root
    pull = refine_weights(weights)
    data = frame_data(camera, points, confidence, pose.root.copy(), targets)
    if int(data.visible.sum()) < MIN_LABELS:
        terms = ops.solve_posture(pose.copy(), data, pull, skeleton.offsets, (), False)
        return ops.frame_fit(pose, data, terms, 0.0, "too few labels to re-solve")
    terms = ops.solve_posture(pose, data, pull, skeleton.offsets, steps, False)
    return ops.frame_fit(pose, data, terms, 0.0)


def refine_frames(camera: Camera, skeleton: Skeleton, weights: Weights, roots: np.ndarray,
                  rotations: np.ndarray, points: np.ndarray, confidence: np.ndarray,
                  steps: tuple[float, ...] = REFINE_STEPS) -> list[FrameFit]:
    """Return :func:`refine_frame` of every frame, by the compiled engine in one pass.

    roots (F, 3) m, rotations (F, 17, 3) rotation vectors, points (F, 17, 2) px,
    confidence (F, 17): those of F frames. The FrameFits are those of ``refine_frame(...,
    engine="compiled")`` frame by frame, bit for bit, without its Python overhead (the
    half of its time on a 2,000-frame clip).
    """
    labels, visible = labels_seen(points, confidence)
    return compiled.refine_frames(roots, rotations, labels, visible, _camera_px(camera),
                                  skeleton.offsets, refine_weights(weights), steps, MIN_LABELS,
                                  "too few labels to re-solve")
