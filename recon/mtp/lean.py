"""The trunk's lean in depth over the whole clip ("mtp+"): forward or back.

A trunk leaning ``a`` towards the camera and one leaning ``a`` away project alike, to
first order. The per-frame solve keeps the side it took: on the shared forward jumps
(seen from the front) it leaned the trunk 10-17 degrees back where the truth leans it
up to 33 degrees forward, and the whole-clip refinement cannot leave such a state.

Here each frame has two states, the solved body and the body with its trunk leaning
the other way (:func:`mirrored_lean`), and a path through the clip (Viterbi) minimises

* the lean's plausibility: people lean forward, towards their face, far more than back
  (the shared mocap: -11 to +34 degrees, 2nd to 98th percentile); a lean back past
  :data:`BACK_FREE_DEG` costs, squared in steps of :data:`STEP_DEG`;
* :data:`MIRROR_COST` for each mirrored frame, so that a trunk that is upright or leans
  back a little stays as solved: the states cost alike there;
* the change of the neck's depth from the pelvis between frames, squared in steps of
  :data:`STEP_M`: the states meet where the trunk is upright, and the path changes there.

Measured (eval --all-shared --seeds 3, seeds 0-2 / 3-5, mtp+, W_LEAN 3, no bend term):
true first frame 38.1 / 38.0 mm without the choice, 37.1 / 37.7 with it; auto-init 73.6 /
76.5, 74.2 / 75.6. Without :data:`MIRROR_COST` the walk (upright) took the mirrored
state for 38 of its 57 frames and lost 3.1 mm.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..kinematics import unit_vectors
from ..skeleton import JOINT_INDEX as JI
from . import compiled_paths as cp

UPPER_ALL = tuple(JI[n] for n in ("waist", "chest", "neck", "head", "l_shoulder", "l_elbow",
                                  "l_wrist", "r_shoulder", "r_elbow", "r_wrist"))
ARM_JOINTS = tuple(JI[n] for n in ("l_elbow", "l_wrist", "r_elbow", "r_wrist"))
BACK_FREE_DEG = 10.0    # a lean back up to this costs nothing ...
STEP_DEG = 10.0         # ... and each step of this past it one unit, squared
STEP_M = 0.05           # the neck's depth change between frames that costs one unit
MIRROR_COST = 0.05      # the cost of a mirrored frame (units)
FIXED = 1e6             # the cost of mirroring a given first frame
SIDE_ON_DEG = 20.0      # a hip line this near the pelvis's ray is not mirrored


def forward_lean(x: np.ndarray) -> np.ndarray:
    """Return the pelvis-to-neck lean towards the face (F,), sine, of positions (F, 17, 3),
    camera coordinates with y down (the camera's up taken as the world's)."""
    up = np.array([0.0, -1.0, 0.0])
    left = x[:, JI["l_hip"]] - x[:, JI["r_hip"]]
    forward = unit_vectors(np.cross(left, up))
    trunk = unit_vectors(x[:, JI["neck"]] - x[:, 0])
    return np.sum(trunk * forward, axis=-1)


def mirrored_lean(x: np.ndarray, rays: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Return positions (F, 17, 3) with the trunk leaning the other way.

    Every joint above the pelvis turns about the hip line through the pelvis by ``-2a``,
    ``a`` the pelvis-to-neck line's angle from the camera's up about it (forward or back);
    every seen arm joint is then put on its label's ray (``rays`` (F, 17, 3), ``seen``
    (F, 17)) at the same distance along it. Facing the camera the labels see the trunk
    where they saw it; turned ``t`` from it, they see it moved across the image by ``sin
    t`` of the change, which the refinement takes back (mirrored in depth instead, about
    the image plane, eval --seeds 3 gave 37.7 / 38.5 mm against 36.7 / 37.4). A hip line
    within :data:`SIDE_ON_DEG` of the pelvis's ray (side-on: the image shows the lean) is
    left as it is.
    """
    axis = unit_vectors(x[:, JI["l_hip"]] - x[:, JI["r_hip"]])
    e1 = unit_vectors(np.array([0.0, -1.0, 0.0]) + axis[:, 1:2] * axis)   # up, across
    e2 = np.cross(axis, e1)
    trunk = x[:, JI["neck"]] - x[:, 0]
    angle = np.arctan2(np.sum(trunk * e2, axis=-1), np.sum(trunk * e1, axis=-1))
    side_on = np.linalg.norm(np.cross(axis, unit_vectors(x[:, 0])), axis=-1)
    angle = np.where(side_on > np.sin(np.radians(SIDE_ON_DEG)), angle, 0.0)
    turn = Rotation.from_rotvec(axis * (-2.0 * angle)[:, None]).as_matrix()
    out = np.array(x, dtype=float)
    middle = x[:, :1]
    picked = list(UPPER_ALL)
    out[:, picked] = middle + np.einsum("fij,fkj->fki", turn, x[:, picked] - middle)
    limbs = list(ARM_JOINTS)
    on_ray = rays[:, limbs] * np.sum(rays[:, limbs] * out[:, limbs], axis=-1, keepdims=True)
    out[:, limbs] = np.where(seen[:, limbs, None], on_ray, out[:, limbs])
    return out


def choose_lean(x: np.ndarray, rays: np.ndarray, seen: np.ndarray,
                hold_first: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Return positions (F, 17, 3) with each frame's lean chosen, and which were mirrored (F,).

    Parameters
    ----------
    x : ndarray (F, 17, 3), camera coordinates (y down), metres
    rays : ndarray (F, 17, 3), unit rays through the labels
    seen : ndarray (F, 17), bool
    hold_first : keep frame 0 as it is (a first frame given by the operator)
    """
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return x.copy(), np.zeros(len(x), bool)
    other = mirrored_lean(x, rays, seen)
    states = (x, other)
    unary = np.empty((len(x), 2))
    depth = np.empty((len(x), 2))
    back_free = np.sin(np.radians(BACK_FREE_DEG))
    step = np.sin(np.radians(STEP_DEG))
    for s, p in enumerate(states):
        back = np.maximum(-forward_lean(p) - back_free, 0.0) / step
        unary[:, s] = back ** 2
        depth[:, s] = p[:, JI["neck"], 2] - p[:, 0, 2]
    unary[:, 1] += MIRROR_COST
    if hold_first:
        unary[0, 1] += FIXED
    jump = (depth[1:, :, None] - depth[:-1, None, :]) / STEP_M      # (F-1, to?, from?)
    transition = np.ascontiguousarray(np.transpose(jump, (0, 2, 1)) ** 2)  # [k, from, to]
    path = np.zeros(len(x), np.int64)
    cp.viterbi_path(np.ascontiguousarray(unary), transition, path)
    chosen = path.astype(bool)
    out = np.where(chosen[:, None, None], other, x)
    return out, chosen
