"""The compiled per-frame solve (engine ``"compiled"``) behind the numpy path's signatures.

Every function here takes and returns what its namesake in :mod:`recon.mtp.solve`,
:mod:`recon.mtp.translate` or :mod:`recon.mtp.sequence` does, so the frame loop swaps
one set for the other (:data:`recon.mtp.sequence.ENGINES`). The numpy functions stay
the readable reference; the kernels (:mod:`.compiled_solve`,
:mod:`recon.compiled_rotations`) repeat their arithmetic in the same order and agree with
them to rounding (``tests/recon/test_compiled.py`` compares the two on generated
motions; on the 459 frames of 01_01 every mode's positions agree to 4e-15 m).
:func:`refine_frames` and :func:`solve_frames` run a frame loop in one kernel call: the
FrameFits of the per-frame calls, bit for bit, without their Python.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..kinematics import matrices_from_euler
from ..kinematics import rotvecs_from_matrices as scipy_rotvecs
from ..skeleton import DOF_AXES, JOINT_INDEX, JOINTS, PARENTS, limits_array
from .. import compiled_rotations as rk
from . import compiled_solve as sk
from .deviation import TERM_NAMES, FrameData
from .solve import MOVES, TIE_TOLERANCE, FrameFit, Pose
from .topology import BONES, LEVELS, ROOT_LEVEL
from .translate import MAX_DEPTH_STEP, TREND_FRAMES, TREND_GAIN, depth_search_rounds
from .weights import Weights

N_JOINTS = len(JOINTS)
NECK = JOINT_INDEX["neck"]
FIT_TERM_NAMES = TERM_NAMES + ("translation", "total")
_PARENTS = np.array(PARENTS, dtype=np.int64)
_BONES = np.ascontiguousarray(BONES, dtype=np.int64)
_LIMITS = limits_array()
_NO_TARGETS = np.zeros((N_JOINTS, 3))
_SINGLE = {"x": rk.SINGLE_X, "y": rk.SINGLE_Y, "z": rk.SINGLE_Z}
_AXIS_CODE = np.array([_SINGLE.get(DOF_AXES[n], rk.GENERAL) for n in JOINTS], dtype=np.int64)


def _topology() -> tuple[np.ndarray, ...]:
    """Return the solving order flattened to rows: the arrays of compiled_solve's docstring."""
    levels = (ROOT_LEVEL,) + LEVELS
    order = np.concatenate([lv.joints for lv in levels]).astype(np.int64)
    level_start = np.cumsum([0] + [len(lv.joints) for lv in levels]).astype(np.int64)
    point_joint = np.concatenate([lv.point_joint for lv in levels]).astype(np.int64)
    via_child = np.concatenate([lv.via_child for lv in levels]).astype(np.int64)
    paper_leaf = np.concatenate([lv.is_paper_leaf for lv in levels])
    dof = np.concatenate([lv.dof_mask for lv in levels]).astype(float)
    limits = np.ascontiguousarray(np.concatenate([lv.limits for lv in levels]), dtype=float)
    return order, level_start, point_joint, via_child, paper_leaf, dof, limits


TOPOLOGY = _topology()


@lru_cache(maxsize=32)
def weights_vector(weights: Weights) -> np.ndarray:
    """Return the DF weights (7,) in the order of compiled_solve's ``wvec``."""
    return np.array([weights.w_orientation, weights.w_position, weights.w_length, weights.w_3d,
                     weights.w_z, weights.w_leaf, weights.w_lookahead])


@lru_cache(maxsize=32)
def step_tables(steps: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Return the steps (S,) and the root's move matrices (S, 27, 3, 3), as solve._candidates."""
    deltas = np.array([matrices_from_euler(MOVES * step) for step in steps]).reshape(-1, 27, 3, 3)
    return np.array(steps, dtype=float).reshape(-1), np.ascontiguousarray(deltas)


@lru_cache(maxsize=8)
def depth_grids(max_step: float) -> tuple[np.ndarray, np.ndarray]:
    """Return ``1 + linspace(-span, span, n)`` (3, N) of translate_pelvis's rounds and the n's."""
    rounds = depth_search_rounds(max_step)
    units = np.zeros((len(rounds), max(n for _, n in rounds)))
    for i, (span, n) in enumerate(rounds):
        units[i, :n] = 1.0 + np.linspace(-span, span, n)
    return units, np.array([n for _, n in rounds], dtype=np.int64)


def _readonly(offsets: np.ndarray) -> np.ndarray:
    # Skeleton offsets are read-only; one array type means one compiled specialisation.
    if not offsets.flags.writeable:
        return offsets
    view = np.asarray(offsets, dtype=float).view()
    view.flags.writeable = False
    return view


def _camera(data: FrameData) -> np.ndarray:
    return np.array([data.focal_px, data.cx, data.cy])


def _contiguous(pose: Pose) -> None:
    pose.root = np.ascontiguousarray(pose.root, dtype=float)
    pose.euler = np.ascontiguousarray(pose.euler, dtype=float)
    pose.local = np.ascontiguousarray(pose.local, dtype=float)


def fk_pose(pose: Pose, offsets: np.ndarray) -> Pose:
    """Fill ``pose.glob`` and ``pose.positions`` by forward kinematics; return it."""
    _contiguous(pose)
    glob, pos = np.empty((N_JOINTS, 3, 3)), np.empty((N_JOINTS, 3))
    sk.fk_into(pose.root, pose.local, _readonly(offsets), _PARENTS, glob, pos)
    pose.glob, pose.positions = glob, pos
    return pose


def solve_posture(pose: Pose, data: FrameData, weights: Weights, offsets: np.ndarray,
                  steps: tuple[float, ...], lookahead: bool) -> dict[str, np.ndarray]:
    """Solve every joint of ``pose`` root to leaves, in place; return DF terms (17,) each."""
    _contiguous(pose)
    steps_arr, deltas = step_tables(tuple(steps))
    glob, pos = np.empty((N_JOINTS, 3, 3)), np.empty((N_JOINTS, 3))
    terms = np.empty((len(TERM_NAMES), N_JOINTS))
    has_targets = data.targets is not None
    targets = np.ascontiguousarray(data.targets, dtype=float) if has_targets else _NO_TARGETS
    sk.solve_posture_kernel(pose.root, pose.euler, pose.local, glob, pos, _readonly(offsets),
                            _PARENTS, np.ascontiguousarray(data.labels, dtype=float),
                            np.ascontiguousarray(data.visible, dtype=bool), _camera(data),
                            np.ascontiguousarray(data.root, dtype=float), targets, has_targets,
                            weights_vector(weights), bool(lookahead), steps_arr, deltas,
                            *TOPOLOGY, TIE_TOLERANCE, terms)
    pose.glob, pose.positions = glob, pos
    return dict(zip(TERM_NAMES, terms))


def depth_trend(depth_history: list[float]) -> float | None:
    """Return translate.depth_trend in plain floats (the same sums in numpy's order)."""
    if len(depth_history) <= TREND_FRAMES:
        return None
    r0, r1, r2, r3 = (float(d) for d in depth_history[-4:])
    return r3 + TREND_GAIN * ((((r1 - r0) + (r2 - r1)) + (r3 - r2)) / 3)


def translate_pelvis(data: FrameData, posture: np.ndarray, root_prev: np.ndarray,
                     depth_history: list[float], w_depth_trend: float, use_trend: bool,
                     max_step: float = MAX_DEPTH_STEP) -> tuple[np.ndarray, float]:
    """Return the pelvis position (3,) and its translation DF (px) (translate.translate_pelvis)."""
    trend = depth_trend(depth_history) if use_trend else None
    units, counts = depth_grids(float(max_step))
    root = np.empty(3)
    cost = sk.translate_kernel(np.ascontiguousarray(data.labels, dtype=float),
                               np.ascontiguousarray(data.visible, dtype=bool), _camera(data),
                               np.ascontiguousarray(posture, dtype=float),
                               np.ascontiguousarray(root_prev, dtype=float), trend is not None,
                               0.0 if trend is None else trend, float(w_depth_trend),
                               float(max_step), units, counts, _BONES, root)
    return root, float(cost)


def residuals(positions: np.ndarray, data: FrameData) -> np.ndarray:
    """Return |label - projection| (17,), px, NaN where the label is missing."""
    out = np.empty(N_JOINTS)
    sk.residuals_into(np.ascontiguousarray(positions, dtype=float),
                      np.ascontiguousarray(data.labels, dtype=float),
                      np.ascontiguousarray(data.visible, dtype=bool), _camera(data), out)
    return out


def rotvecs_from_matrices(local: np.ndarray) -> np.ndarray:
    """Return rotation vectors (17, 3) of local matrices (17, 3, 3), as scipy's."""
    out = np.empty((local.shape[0], 3))
    if not rk.rotvecs_into(np.ascontiguousarray(local, dtype=float), out):
        return scipy_rotvecs(local)   # scipy orthogonalises (or rejects) such a matrix
    return out


def frame_fit(pose: Pose, data: FrameData, terms: dict, translation_df: float,
              message: str = "") -> FrameFit:
    """Return the FrameFit of a solved pose (solve.frame_fit)."""
    table = np.empty((len(FIT_TERM_NAMES), N_JOINTS))
    for i, name in enumerate(TERM_NAMES):
        table[i] = terms[name]
    sk.fit_terms_into(table, float(translation_df))
    return FrameFit(root=pose.root.copy(), rotations=rotvecs_from_matrices(pose.local),
                    positions=pose.positions.copy(), residual_px=residuals(pose.positions, data),
                    terms=dict(zip(FIT_TERM_NAMES, table)), ok=not message, message=message)


def turned_root(pose: Pose, degrees: float, offsets: np.ndarray) -> Pose:
    """Return a copy of ``pose`` turned by ``degrees`` about its spine through the pelvis
    (sequence.turned_root)."""
    _contiguous(pose)
    local = pose.local.copy()
    sk.turn_root(pose.local[0], pose.positions[NECK], pose.positions[0], float(degrees), local[0])
    return fk_pose(Pose(pose.root.copy(), pose.euler.copy(), local), offsets)


def first_pose(first_root: np.ndarray, first_rotations: np.ndarray, offsets: np.ndarray) -> Pose:
    """Return the Pose of frame 0 from a root (3,) and rotation vectors (17, 3) (sequence.first_pose)."""
    root = np.array(first_root, dtype=float)
    local, euler = np.empty((N_JOINTS, 3, 3)), np.empty((N_JOINTS, 3))
    rk.pose_from_rotvecs(np.ascontiguousarray(first_rotations, dtype=float), _LIMITS, _AXIS_CODE,
                         local, euler)
    return fk_pose(Pose(root, euler, local), offsets)


def refine_frames(roots: np.ndarray, rotations: np.ndarray, labels: np.ndarray,
                  visible: np.ndarray, camera: np.ndarray, offsets: np.ndarray, weights: Weights,
                  steps: tuple[float, ...], min_labels: int, message: str) -> list[FrameFit]:
    """Return the FrameFits of F frames re-solved in one compiled pass (sequence.refine_frames).

    roots (F, 3) m and rotations (F, 17, 3) rotation vectors: the poses to start from (and
    the targets); labels (F, 17, 2) px, NaN where missing; visible (F, 17); camera (3,)
    focal px, cx, cy; ``weights`` those of the re-solve itself. A frame with fewer than
    ``min_labels`` labels is not solved: its FrameFit is not ok and says ``message``.
    """
    n = len(roots)
    roots = np.array(roots, dtype=float)
    local, euler = np.empty((n, N_JOINTS, 3, 3)), np.empty((n, N_JOINTS, 3))
    rk.poses_from_rotvecs(np.ascontiguousarray(rotations, dtype=float), _LIMITS, _AXIS_CODE,
                          local, euler)
    glob, pos = np.empty((n, N_JOINTS, 3, 3)), np.empty((n, N_JOINTS, 3))
    table = np.empty((n, len(FIT_TERM_NAMES), N_JOINTS))
    residual, solved = np.empty((n, N_JOINTS)), np.empty(n, dtype=bool)
    steps_arr, deltas = step_tables(tuple(steps))
    sk.refine_frames_kernel(roots, euler, local, _readonly(offsets), _PARENTS,
                            np.ascontiguousarray(labels, dtype=float),
                            np.ascontiguousarray(visible, dtype=bool),
                            np.ascontiguousarray(camera, dtype=float), int(min_labels),
                            weights_vector(weights), steps_arr, deltas, *TOPOLOGY, TIE_TOLERANCE,
                            glob, pos, table, residual, solved)
    rotvecs = frames_rotvecs(local)
    return [FrameFit(root=roots[k], rotations=rotvecs[k], positions=pos[k],
                     residual_px=residual[k], terms=dict(zip(FIT_TERM_NAMES, table[k])),
                     ok=bool(solved[k]), message="" if solved[k] else message)
            for k in range(n)]


def frames_rotvecs(local: np.ndarray) -> np.ndarray:
    """Return rotation vectors (F, 17, 3) of local matrices (F, 17, 3, 3), as scipy's."""
    rotvecs, rotations_ok = np.empty(local.shape[:-1]), np.empty(len(local), dtype=bool)
    rk.frames_rotvecs_into(np.ascontiguousarray(local), rotvecs, rotations_ok)
    for k in np.nonzero(~rotations_ok)[0]:
        rotvecs[k] = scipy_rotvecs(local[k])   # as rotvecs_from_matrices
    return rotvecs


def solve_frames(prev: Pose, depths: list[float], labels: np.ndarray, visible: np.ndarray,
                 camera: np.ndarray, offsets: np.ndarray, weights: Weights, mode: str, *,
                 min_labels: int, reseed_px: float, coarse_steps: tuple[float, ...],
                 reseed_steps: tuple[tuple[float, ...], tuple[float, ...]],
                 reseed_depth_step: float, reseed_turns: tuple[float, ...], turn_share: float,
                 few_labels: str, diverged: str) -> tuple[list, Pose]:
    """Return the FrameFits of M frames solved one after the other from ``prev``, and the last
    Pose, in one compiled pass (sequence.FrameSolver.step without velocity prediction).

    depths : the pelvis depths (m) of the frames before (the depth trend's history)
    labels (M, 17, 2) px, NaN where missing; visible (M, 17); camera (3,) focal px, cx, cy;
    ``reseed_turns`` (degrees) the turns about the spine the re-seed also starts from, each
    taken only if its labels fit ``turn_share`` times better than the plain search's;
    ``few_labels`` the message of a frame with fewer than ``min_labels`` labels (formatted
    with their number), ``diverged`` that of a frame whose solve diverged.
    """
    n = len(labels) + 1
    root, euler, local = np.empty((n, 3)), np.empty((n, N_JOINTS, 3)), np.empty((n, N_JOINTS, 3, 3))
    root[0], euler[0], local[0] = prev.root, prev.euler, prev.local
    pos, table = np.empty((n, N_JOINTS, 3)), np.empty((n, len(FIT_TERM_NAMES), N_JOINTS))
    residual, status = np.empty((n, N_JOINTS)), np.zeros(n, np.int64)
    all_depths = np.concatenate([np.asarray(depths, dtype=float), np.empty(n - 1)])
    visible = np.ascontiguousarray(visible, dtype=bool)
    settings = (int(min_labels), float(reseed_px), float(weights.w_depth_trend),
                float(MAX_DEPTH_STEP), float(reseed_depth_step), TREND_FRAMES, float(TREND_GAIN))
    sk.solve_frames_kernel(np.ascontiguousarray(labels, dtype=float), visible, camera,
                           _readonly(offsets), _PARENTS, weights_vector(weights),
                           (mode != "independent", mode != "independent", mode == "mtp+"),
                           settings, step_tables(tuple(coarse_steps)),
                           tuple(step_tables(tuple(s)) for s in reseed_steps),
                           np.array(reseed_turns, dtype=float), float(turn_share), NECK,
                           (depth_grids(float(MAX_DEPTH_STEP)),
                            depth_grids(float(reseed_depth_step))),
                           _BONES, TOPOLOGY, TIE_TOLERANCE, all_depths, len(depths), root, euler,
                           local, pos, table, residual, status)
    rotvecs = frames_rotvecs(local[1:])
    seen = visible.sum(axis=1)
    messages = [""] * (n - 1)
    for k in np.nonzero(status[1:])[0]:
        messages[k] = diverged if status[k + 1] == sk.FRAME_DIVERGED else few_labels.format(seen[k])
    fits = [FrameFit(root=root[k + 1], rotations=rotvecs[k], positions=pos[k + 1],
                     residual_px=residual[k + 1], terms=dict(zip(FIT_TERM_NAMES, table[k + 1])),
                     ok=not messages[k], message=messages[k])
            for k in range(n - 1)]
    return fits, fk_pose(Pose(root[-1].copy(), euler[-1].copy(), local[-1].copy()), offsets)
