"""The 17-joint articulated skeleton of the paper (Section 2).

Conventions, written once here and referred to everywhere else:

* **World axes**: right-handed, metres, **Y up**. In the rest pose (a T-pose) the
  subject faces **+Z**, so the subject's left is **+X**. This is the BVH convention
  that Blender, Maya and Unity importers expect.
* **Local coordinate systems (LCS)**: in the rest pose every joint's LCS is parallel
  to the world axes. A joint's local rotation turns its children about its LCS.
* **Local rotation parameterisation**: three Euler angles ``(x, y, z)`` in degrees,
  composed intrinsically in the BVH order ``Zrotation Xrotation Yrotation``, i.e.
  ``R = Rz @ Rx @ Ry`` acting on column vectors, which is scipy's
  ``Rotation.from_euler('ZXY', [z, x, y], degrees=True)``. Joint limits are boxes on
  these angles. Storage elsewhere is rotation vectors ``(..., 3)`` in radians.
* With this LCS, Table 1 of the paper reads naturally: the left elbow bends its
  forearm forward with a negative Y angle, the knees bend the shin backward with a
  positive X angle, the chest flexes forward with a positive X angle.

Degrees of freedom (the paper's "37" does not add up, see READING.md; we use 31):
pelvis 3 translations + 3 rotations; waist, chest, neck, shoulders and hips 3
rotations each; elbows and knees 1 (their Table 1 axis); head, wrists, ankles none.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

JOINTS: tuple[str, ...] = (
    "pelvis", "waist", "chest", "neck", "head",
    "l_shoulder", "l_elbow", "l_wrist",
    "r_shoulder", "r_elbow", "r_wrist",
    "l_hip", "l_knee", "l_ankle",
    "r_hip", "r_knee", "r_ankle",
)
"""The 17 canonical joint names, in the order used by every (F, 17, ...) array."""

PARENTS: tuple[int, ...] = (
    -1, 0, 1, 2, 3,
    2, 5, 6,
    2, 8, 9,
    0, 11, 12,
    0, 14, 15,
)
"""Index of each joint's parent in ``JOINTS``; -1 for the root (pelvis)."""

JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINTS)}
LEAVES: tuple[str, ...] = ("head", "l_wrist", "r_wrist", "l_ankle", "r_ankle")

# Rest offsets as fractions of body height, T-pose, from anthropometric tables
# (Drillis & Contini segment lengths as tabulated by Winter, "Biomechanics and
# Motor Control of Human Movement", Fig. 4.1): hip joint at 0.530 H, knee 0.285 H,
# ankle 0.039 H, shoulder 0.818 H, upper arm 0.186 H, forearm 0.146 H,
# biacromial width 0.259 H, hip-joint spacing about 0.10 H.
_REST_OFFSET_FRACTIONS = np.array([
    [0.0, 0.560, 0.0],     # pelvis: root height above the floor
    [0.0, 0.060, 0.0],     # waist
    [0.0, 0.100, 0.0],     # chest
    [0.0, 0.100, 0.0],     # neck
    [0.0, 0.110, 0.0],     # head
    [0.1295, 0.0, 0.0],    # l_shoulder (from chest: half the biacromial width ...)
    [0.186, 0.0, 0.0],     # l_elbow
    [0.146, 0.0, 0.0],     # l_wrist
    [-0.1295, 0.0, 0.0],   # r_shoulder
    [-0.186, 0.0, 0.0],    # r_elbow
    [-0.146, 0.0, 0.0],    # r_wrist
    [0.050, -0.030, 0.0],  # l_hip
    [0.0, -0.245, 0.0],    # l_knee
    [0.0, -0.246, 0.0],    # l_ankle
    [-0.050, -0.030, 0.0],  # r_hip
    [0.0, -0.245, 0.0],    # r_knee
    [0.0, -0.246, 0.0],    # r_ankle
])
# ... and 0.098 H above the chest joint, so that the shoulders sit at 0.818 H.
_REST_OFFSET_FRACTIONS[5, 1] = _REST_OFFSET_FRACTIONS[8, 1] = 0.098

# Which of the local Euler angles (x, y, z) each joint may use.
DOF_AXES: dict[str, str] = {
    "pelvis": "xyz", "waist": "xyz", "chest": "xyz", "neck": "xyz", "head": "",
    "l_shoulder": "xyz", "l_elbow": "y", "l_wrist": "",
    "r_shoulder": "xyz", "r_elbow": "y", "r_wrist": "",
    "l_hip": "xyz", "l_knee": "x", "l_ankle": "",
    "r_hip": "xyz", "r_knee": "x", "r_ankle": "",
}

_FREE = (-180.0, 180.0)
# Joint limits in degrees, (low, high) for the x, y, z Euler angles of the LCS.
# chest, shoulders, elbows and knees: Table 1 of the paper.
# waist, neck, hips: published active ranges of motion (AAOS "Joint Motion: Method
# of Measuring and Recording", 1965; Roaas & Andersson 1982 for the hip), mapped to
# our axes: waist = lumbar flexion 45 / extension 25 / lateral 25 / twist 30;
# neck = flexion 50 / extension 60 / rotation 80 / lateral 45; hip = flexion 125
# (negative x moves the thigh forward) / extension 20 / abduction 45 /
# adduction 30 / rotation 45 each way.
# The pelvis (root) rotation is free.
LIMITS_DEG: dict[str, tuple[tuple[float, float], ...]] = {
    "pelvis": (_FREE, _FREE, _FREE),
    "waist": ((-25.0, 45.0), (-30.0, 30.0), (-25.0, 25.0)),
    "chest": ((-25.0, 30.0), (-30.0, 30.0), (-15.0, 15.0)),
    "neck": ((-60.0, 50.0), (-80.0, 80.0), (-45.0, 45.0)),
    "l_shoulder": ((-90.0, 90.0), (-135.0, 45.0), (-135.0, 90.0)),
    "l_elbow": ((0.0, 0.0), (-135.0, 0.0), (0.0, 0.0)),
    "r_shoulder": ((-90.0, 90.0), (-45.0, 135.0), (-90.0, 135.0)),
    "r_elbow": ((0.0, 0.0), (0.0, 135.0), (0.0, 0.0)),
    "l_hip": ((-125.0, 20.0), (-45.0, 45.0), (-30.0, 45.0)),
    "l_knee": ((0.0, 135.0), (0.0, 0.0), (0.0, 0.0)),
    "r_hip": ((-125.0, 20.0), (-45.0, 45.0), (-45.0, 30.0)),
    "r_knee": ((0.0, 135.0), (0.0, 0.0), (0.0, 0.0)),
    "head": ((0.0, 0.0),) * 3, "l_wrist": ((0.0, 0.0),) * 3,
    "r_wrist": ((0.0, 0.0),) * 3, "l_ankle": ((0.0, 0.0),) * 3,
    "r_ankle": ((0.0, 0.0),) * 3,
}


class SkeletonError(ValueError):
    """Raised for skeleton data that cannot describe our 17 joints."""


def children_of(joint: int) -> tuple[int, ...]:
    """Return the indices of the direct children of ``joint``."""
    return tuple(j for j, p in enumerate(PARENTS) if p == joint)


def limits_array() -> np.ndarray:
    """Return joint limits, shape (17, 3, 2), degrees, axes (x, y, z), (low, high)."""
    return np.array([LIMITS_DEG[name] for name in JOINTS], dtype=float)


@dataclass(frozen=True)
class Skeleton:
    """Rest offsets of the 17 joints.

    Attributes
    ----------
    offsets : ndarray, shape (17, 3), metres
        Offset of each joint from its parent in the parent's LCS, rest pose
        (T-pose, Y up, facing +Z). Row 0 (the pelvis) is the root's rest position
        and is not used by forward kinematics, which takes the root position.
    """

    offsets: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        offsets = np.array(self.offsets, dtype=float)
        if offsets.shape != (len(JOINTS), 3):
            raise SkeletonError(
                f"skeleton offsets must have shape (17, 3), got {offsets.shape}")
        if not np.all(np.isfinite(offsets)):
            raise SkeletonError("skeleton offsets contain NaN or infinity")
        offsets.setflags(write=False)
        object.__setattr__(self, "offsets", offsets)

    @property
    def bone_lengths(self) -> np.ndarray:
        """Length of the bone from each joint's parent, shape (17,), metres; 0 for the root."""
        lengths = np.linalg.norm(self.offsets, axis=1)
        lengths[0] = 0.0
        return lengths

    @property
    def height(self) -> float:
        """Rest standing height from the ankles to the head joint, metres."""
        rest = rest_positions(self)
        return float(rest[JOINT_INDEX["head"], 1] - rest[[13, 16], 1].min())

    def scaled(self, factor: float) -> "Skeleton":
        """Return the skeleton with every offset multiplied by ``factor``."""
        return Skeleton(self.offsets * factor)

    def bone_length_dict(self) -> dict[str, float]:
        """Return {joint name: length of the bone from its parent} in metres."""
        return {name: float(v) for name, v in zip(JOINTS[1:], self.bone_lengths[1:])}


def default_skeleton(height: float = 1.75) -> Skeleton:
    """Return a T-pose skeleton with anthropometric proportions.

    Parameters
    ----------
    height : float
        Body height in metres (floor to top of the head); must be in (0.5, 2.5).
    """
    if not 0.5 < height < 2.5:
        raise SkeletonError(f"body height must be between 0.5 and 2.5 m, got {height}")
    return Skeleton(_REST_OFFSET_FRACTIONS * height)


LEG_BONES: tuple[str, ...] = ("l_knee", "l_ankle", "r_knee", "r_ankle")
"""The thighs and shins (named by their end joints), by which a body height sizes a skeleton
(:func:`height_from_legs`). The hip, knee and ankle centres sit alike on every mocap
skeleton; the head joint, and with it the ankle-to-head :attr:`Skeleton.height`, does not:
the shared CMU skeletons' head bone is half the default's, so their ankle-to-head height
says 1.44-1.58 m where their legs say 1.63-1.72 m
(``benchmarks/proportions.py``, its ``H m`` column)."""


def leg_length(bone_lengths: np.ndarray) -> float:
    """Return the lengths of the thighs and shins of ``bone_lengths`` (17,), summed over both
    sides, metres."""
    return float(np.sum(np.asarray(bone_lengths)[[JOINT_INDEX[j] for j in LEG_BONES]]))


def height_from_legs(skeleton: Skeleton) -> float:
    """Return the body height (m) at which :func:`default_skeleton`'s legs are as long as
    ``skeleton``'s (:data:`LEG_BONES`)."""
    return leg_length(skeleton.bone_lengths) / leg_length(default_skeleton(1.0).bone_lengths)


def rest_positions(skeleton: Skeleton) -> np.ndarray:
    """Return rest-pose joint positions, shape (17, 3), metres, root at its rest offset."""
    pos = np.zeros((len(JOINTS), 3))
    pos[0] = skeleton.offsets[0]
    for j in range(1, len(JOINTS)):
        pos[j] = pos[PARENTS[j]] + skeleton.offsets[j]
    return pos


def skeleton_from_positions(positions: np.ndarray) -> Skeleton:
    """Return a skeleton whose bone lengths are measured from 3D joint positions.

    Each bone keeps the direction of the default T-pose and takes its length from
    the data (median over frames, so single bad frames do not matter).

    Parameters
    ----------
    positions : ndarray, shape (17, 3) or (F, 17, 3), metres
        Joint positions in any frame; NaN rows are ignored.
    """
    pos = np.asarray(positions, dtype=float)
    if pos.ndim == 2:
        pos = pos[None]
    if pos.ndim != 3 or pos.shape[1:] != (len(JOINTS), 3):
        raise SkeletonError(
            f"joint positions must have shape (F, 17, 3), got {np.shape(positions)}")
    bones = pos[:, 1:] - pos[:, list(PARENTS[1:])]
    lengths = np.nanmedian(np.linalg.norm(bones, axis=2), axis=0)
    if not np.all(np.isfinite(lengths)):
        missing = [JOINTS[j + 1] for j in np.flatnonzero(~np.isfinite(lengths))]
        raise SkeletonError(f"no position for joints {missing}; cannot measure their bones")
    template = default_skeleton().offsets
    directions = template[1:] / np.linalg.norm(template[1:], axis=1, keepdims=True)
    offsets = np.vstack([[0.0, 0.0, 0.0], directions * lengths[:, None]])
    offsets[0] = [0.0, -rest_positions(Skeleton(offsets))[[13, 16], 1].min(), 0.0]
    return Skeleton(offsets)
