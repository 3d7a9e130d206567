"""The order in which the MTP solver visits joints, and what each joint's DF looks at.

Joints with degrees of freedom are solved root to leaves in levels of equal tree
depth; the joints of one level do not influence each other, so a level is solved
as one batch. For joint ``j`` the DF looks at *points*: its direct children, and its
grandchildren reached through a child held at its predicted rotation (the paper's
leaf deviation, Eqs. 4-5, for shoulders and hips; "mtp+" uses it for every joint).
Each point is ``X_j + G_j @ v`` with ``v`` a vector in ``j``'s LCS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..skeleton import DOF_AXES, JOINT_INDEX, JOINTS, PARENTS, children_of, limits_array

MAX_POINTS = 6
PAPER_LEAF_JOINTS = ("l_shoulder", "r_shoulder", "l_hip", "r_hip")
"""Joints whose DF has the paper's leaf deviation (Eqs. 4-5)."""


def _depth(j: int) -> int:
    d = 0
    while PARENTS[j] >= 0:
        j, d = PARENTS[j], d + 1
    return d


@dataclass(frozen=True)
class Level:
    """One batch of joints solved together.

    Attributes
    ----------
    joints : ndarray (J,) int, joint indices
    point_joint : ndarray (J, P) int, joint whose label each point is compared to; -1 pads
    via_child : ndarray (J, P) int, the child a grandchild point hangs from; -1 for children
    is_child : ndarray (J, P) bool
    is_paper_leaf : ndarray (J, P) bool, grandchildren that the paper's DF uses
    dof_mask : ndarray (J, 3) bool, which Euler angles (x, y, z) the joint may use
    limits : ndarray (J, 3, 2), degrees
    """

    joints: np.ndarray
    point_joint: np.ndarray
    via_child: np.ndarray
    is_child: np.ndarray
    is_paper_leaf: np.ndarray
    dof_mask: np.ndarray
    limits: np.ndarray


def _points_of(j: int) -> list[tuple[int, int, bool]]:
    points = [(c, -1, False) for c in children_of(j)]
    paper = JOINTS[j] in PAPER_LEAF_JOINTS
    for c in children_of(j):
        points += [(g, c, paper) for g in children_of(c)]
    return points


def _level(joints: list[int]) -> Level:
    n = len(joints)
    point_joint = np.full((n, MAX_POINTS), -1)
    via_child = np.full((n, MAX_POINTS), -1)
    paper_leaf = np.zeros((n, MAX_POINTS), bool)
    for row, j in enumerate(joints):
        for k, (joint, via, paper) in enumerate(_points_of(j)):
            point_joint[row, k], via_child[row, k], paper_leaf[row, k] = joint, via, paper
    dof = np.array([[axis in DOF_AXES[JOINTS[j]] for axis in "xyz"] for j in joints])
    return Level(np.array(joints), point_joint, via_child,
                 (point_joint >= 0) & (via_child < 0), paper_leaf, dof,
                 limits_array()[joints])


def build_levels() -> tuple[Level, ...]:
    """Return the levels below the root, in solving order."""
    movable = [j for j in range(1, len(JOINTS)) if DOF_AXES[JOINTS[j]]]
    depths = sorted({_depth(j) for j in movable})
    return tuple(_level([j for j in movable if _depth(j) == d]) for d in depths)


LEVELS: tuple[Level, ...] = build_levels()
ROOT_LEVEL: Level = _level([JOINT_INDEX["pelvis"]])
BONES = np.array([(PARENTS[j], j) for j in range(1, len(JOINTS))])
"""(16, 2) parent, child index of every bone (the projected segments of Eqs. 8-9)."""
