"""Per-frame MTP solve: pelvis translation, then joints root to leaves (Section 4).

Each joint minimises its own DF (:mod:`.deviation`) inside its joint limits by a
derivative-free pattern search over its Euler angles: the 27 moves
``{-s, 0, +s}^3`` (only along its DOF axes) evaluated at once with numpy, the step
``s`` halving from a few degrees to a fraction of one. The pelvis rotation is free,
so it searches small rotations composed onto its current one instead (no gimbal
lock). The joints of one tree level are evaluated as one batch.

Modes, one code path:

* ``"independent"``: no predictors and no depth trend (baseline a); each frame
  starts its search from the previous result, which is only a starting point.
* ``"mtp"``: the paper: predictors against K-1 in the RCS, leaf deviation for
  shoulders and hips, depth trend after 3 frames (baseline b).
* ``"mtp+"``: the same per-frame solve, optionally with predictors and starting
  point from a damped constant-velocity trend (``velocity_gain``) and grandchildren
  in every joint's DF (``w_lookahead``); both default to 0 because they measured
  worse on real clips. What "mtp+" adds: a frame whose labels are lost is re-seeded
  by a wide search of depth and posture (:mod:`recon.mtp.sequence`), and the whole
  clip is refined after the frame loop (:mod:`recon.reconstruct`,
  :mod:`recon.mtp.positions`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..kinematics import matrices_from_euler, rotvecs_from_matrices
from ..skeleton import JOINTS, PARENTS
from .deviation import (TERM_NAMES, FrameData, combined_weights, deviation_terms,
                        fast_deviation, point_weights, term_breakdown)
from .topology import LEVELS, ROOT_LEVEL, Level
from .weights import Weights

MODES = ("independent", "mtp", "mtp+")
COARSE_STEPS = (8.0, 4.0, 2.0, 1.0, 0.5, 0.25)
TIE_TOLERANCE = 1e-9
"""Candidates whose DF is within this fraction of the best tie; the first (the no-move
when it is among them) wins. Some ties are exact in theory but not in rounding: at a
gimbal lock (a shoulder at its x limit of 90 degrees) z and y turn about the same axis,
so two candidates are one posture, and only rounding would choose between them."""
MOVES = np.array([(a, b, c) for a in (0, -1, 1) for b in (0, -1, 1) for c in (0, -1, 1)],
                  dtype=float)   # (27, 3), the no-move first so that ties keep the current value
N_JOINTS = len(JOINTS)
PARENT_INDEX = np.array(PARENTS)


class ModeError(ValueError):
    """An unknown reconstruction mode."""


def check_mode(mode: str) -> str:
    """Return ``mode`` if it is one of :data:`MODES`, else raise ModeError."""
    if mode not in MODES:
        raise ModeError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")
    return mode


@dataclass
class Pose:
    """A posture being solved: local Euler angles (limited joints) and matrices."""

    root: np.ndarray                 # (3,) camera coordinates, metres
    euler: np.ndarray                # (17, 3) degrees (x, y, z); pelvis row unused
    local: np.ndarray                # (17, 3, 3)
    glob: np.ndarray = field(default=None)       # (17, 3, 3)
    positions: np.ndarray = field(default=None)  # (17, 3)

    def copy(self) -> "Pose":
        """Return an independent copy."""
        return Pose(self.root.copy(), self.euler.copy(), self.local.copy(),
                    None if self.glob is None else self.glob.copy(),
                    None if self.positions is None else self.positions.copy())


def pose_from_rotations(root: np.ndarray, local: np.ndarray, euler: np.ndarray) -> Pose:
    """Return a Pose from local matrices (17, 3, 3) and their Euler angles (17, 3)."""
    return Pose(np.array(root, float), np.array(euler, float), np.array(local, float))


def fk_pose(pose: Pose, offsets: np.ndarray) -> Pose:
    """Fill ``pose.glob`` and ``pose.positions`` by forward kinematics; return it."""
    glob = np.empty((N_JOINTS, 3, 3))
    pos = np.empty((N_JOINTS, 3))
    glob[0], pos[0] = pose.local[0], pose.root
    for j in range(1, N_JOINTS):
        p = PARENTS[j]
        glob[j] = glob[p] @ pose.local[j]
        pos[j] = pos[p] + glob[p] @ offsets[j]
    pose.glob, pose.positions = glob, pos
    return pose


@dataclass(frozen=True)
class FrameFit:
    """The solved posture of one frame; falsy when the frame could not be fitted.

    Attributes
    ----------
    root : ndarray (3,), pelvis position, camera coordinates, metres
    rotations : ndarray (17, 3), local rotation vectors, radians (root: camera axes)
    positions : ndarray (17, 3), joint positions, camera coordinates, metres
    residual_px : ndarray (17,), |label - projection|, px; NaN where the label is missing
    terms : dict name -> ndarray (17,), weighted DF terms per joint, px: the names of
        :data:`recon.mtp.deviation.TERM_NAMES`, ``translation`` (pelvis row: the
        translation DF of Eqs. 6-9) and ``total``
    ok : bool
    message : str, why the frame is not ok (empty when it is)
    """

    root: np.ndarray
    rotations: np.ndarray
    positions: np.ndarray
    residual_px: np.ndarray
    terms: dict
    ok: bool = True
    message: str = ""

    def __bool__(self) -> bool:
        return self.ok


def mean_residual(fits, empty: float = 0.0) -> float:
    """Return the mean distance (px) of ``fits``' projections from their labels (the
    finite ``residual_px`` of every :class:`FrameFit`), or ``empty`` where none is seen."""
    res = np.concatenate([f.residual_px.ravel() for f in fits])
    res = res[np.isfinite(res)]
    return float(res.mean()) if res.size else float(empty)


def _point_vectors(level: Level, pose: Pose, offsets: np.ndarray) -> np.ndarray:
    """Return (J, P, 3): each point of the level in its joint's LCS."""
    pj = np.maximum(level.point_joint, 0)
    via = level.via_child
    child_off = offsets[np.where(via >= 0, via, pj)]
    held = np.einsum("jpab,jpb->jpa", pose.local[np.maximum(via, 0)], offsets[pj])
    vec = child_off + np.where((via >= 0)[..., None], held, 0.0)
    return np.where((level.point_joint >= 0)[..., None], vec, 0.0)


def _candidates(level: Level, pose: Pose, step: float, free: bool) -> tuple[np.ndarray, np.ndarray]:
    """Return candidate Euler angles (J, 27, 3) and local matrices (J, 27, 3, 3)."""
    if free:
        delta = matrices_from_euler(MOVES * step)
        local = pose.local[level.joints][:, None] @ delta[None]
        return np.broadcast_to(pose.euler[level.joints][:, None], local.shape[:-1]), local
    moves = MOVES[None] * level.dof_mask[:, None, :] * step
    cand = np.clip(pose.euler[level.joints][:, None] + moves,
                   level.limits[:, None, :, 0], level.limits[:, None, :, 1])
    return cand, matrices_from_euler(cand)


def _level_points(level: Level, pose: Pose, local: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Return the level's points (J, N, P, 3) for candidate local matrices (J, N, 3, 3)."""
    joints = level.joints
    parents = PARENT_INDEX[joints]
    parent_glob = np.where((parents >= 0)[:, None, None], pose.glob[np.maximum(parents, 0)],
                           np.eye(3))
    glob = parent_glob[:, None] @ local
    return pose.positions[joints][:, None, None, :] + np.einsum("jnab,jpb->jnpa", glob, vectors)


def first_minimum(cost: np.ndarray) -> np.ndarray:
    """Return per row of ``cost`` (J, N) the first index within TIE_TOLERANCE of the row's minimum.

    A row with a NaN keeps index 0 (the no-move).
    """
    low = cost.min(axis=1, keepdims=True)
    return np.argmax(cost <= low + TIE_TOLERANCE * np.abs(low), axis=1)


def solve_level(level: Level, pose: Pose, data: FrameData, pweights: dict, offsets: np.ndarray,
                steps: tuple[float, ...]) -> dict[str, np.ndarray]:
    """Solve the level's joints in place in ``pose``; return their DF terms, each (J,)."""
    free = level is ROOT_LEVEL
    vectors = _point_vectors(level, pose, offsets)
    joints = level.joints
    rows = np.arange(len(joints))
    xj = pose.positions[joints]
    combined = combined_weights(pweights)
    for step in steps:
        euler, local = _candidates(level, pose, step, free)
        cost = fast_deviation(_level_points(level, pose, local, vectors), xj, level, data, combined)
        best = first_minimum(cost)
        pose.euler[joints] = euler[rows, best]
        pose.local[joints] = local[rows, best]
    fk_pose(pose, offsets)
    points = _level_points(level, pose, pose.local[joints][:, None], vectors)
    return term_breakdown(deviation_terms(points, xj, level, data), pweights)


def solve_posture(pose: Pose, data: FrameData, weights: Weights, offsets: np.ndarray,
                  steps: tuple[float, ...], lookahead: bool) -> dict[str, np.ndarray]:
    """Solve every joint of ``pose`` root to leaves, in place; return DF terms (17,) each."""
    fk_pose(pose, offsets)
    terms = {name: np.zeros(N_JOINTS) for name in TERM_NAMES}
    for level in (ROOT_LEVEL,) + LEVELS:
        pw = point_weights(level, data, weights, lookahead)
        for name, values in solve_level(level, pose, data, pw, offsets, steps).items():
            terms[name][level.joints] = values
    return terms


def residuals(positions: np.ndarray, data: FrameData) -> np.ndarray:
    """Return |label - projection| (17,), px, NaN where the label is missing."""
    d = data.labels - data.project(positions)
    return np.where(data.visible, np.hypot(d[:, 0], d[:, 1]), np.nan)


def frame_fit(pose: Pose, data: FrameData, terms: dict, translation_df: float,
              message: str = "") -> FrameFit:
    """Return the FrameFit of a solved pose."""
    terms = dict(terms)
    terms["translation"] = np.zeros(N_JOINTS)
    terms["translation"][0] = translation_df
    terms["total"] = sum(terms[name] for name in TERM_NAMES) + terms["translation"]
    return FrameFit(root=pose.root.copy(), rotations=rotvecs_from_matrices(pose.local),
                    positions=pose.positions.copy(), residual_px=residuals(pose.positions, data),
                    terms=terms, ok=not message, message=message)
