"""First-frame posing, Qt-free: a posture of the skeleton in camera coordinates.

The operator's first frame (the paper's manual adjustment, Section 3) is a
:class:`Pose`: bone offsets, the pelvis position and one set of local Euler angles
per joint, all in the reconstructor's frame, i.e. **camera coordinates** (metres,
x right, y down, z forward; see :mod:`recon.camera`). Joint angles follow
:mod:`recon.skeleton` (intrinsic ``'ZXY'``, limits ``LIMITS_DEG``, axes ``DOF_AXES``).

Row 0, the pelvis, is measured from a subject **standing upright and facing the
camera** (all zeros), about the axes of a level Y-up world: x leans forward (+) or
back, y turns about the vertical, z leans sideways. Its rotation relative to the
camera axes, as the reconstructor and the pose file take it, is
``CAMERA_FROM_UPRIGHT @ R(angles)`` (:data:`recon.camera.CAMERA_FROM_UPRIGHT`, half
a turn about x, since the camera's y points down).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from recon.camera import CAMERA_FROM_UPRIGHT, Camera
from recon.kinematics import (euler_from_matrices, forward_kinematics, global_matrices,
                              matrices_from_euler, matrices_from_rotvecs, rotvecs_from_matrices)
from recon.skeleton import DOF_AXES, JOINTS, LIMITS_DEG, PARENTS, Skeleton, default_skeleton


_AXES = "xyz"

FIT_STIFFNESS = 3e-3
"""Cost of turning a joint while fitting to labels, px^2 per deg^2: 30 degrees cost as
much as a 1.6 px miss, so a limb keeps its side (front or back) unless the labels
clearly ask for the other, and the body stays upright."""


class PoseError(ValueError):
    """A pose that cannot be used; the message says why and what to do."""


def angle_bounds(joint: int) -> np.ndarray:
    """Return the allowed (low, high) degrees per axis, shape (3, 2); locked axes are (0, 0)."""
    name = JOINTS[joint]
    if joint == 0:
        return np.array([(-180.0, 180.0)] * 3)
    bounds = np.array(LIMITS_DEG[name], dtype=float)
    for axis, letter in enumerate(_AXES):
        if letter not in DOF_AXES[name]:
            bounds[axis] = (0.0, 0.0)
    return bounds


def free_axes(joint: int) -> tuple[int, ...]:
    """Return the indices (0=x, 1=y, 2=z) of the axes ``joint`` may turn about."""
    bounds = angle_bounds(joint)
    return tuple(int(a) for a in np.flatnonzero(bounds[:, 1] > bounds[:, 0]))


def clamp_angles(joint: int, angles_deg: np.ndarray) -> np.ndarray:
    """Return ``angles_deg`` (3,) clipped to the joint's limits; locked axes become 0."""
    bounds = angle_bounds(joint)
    return np.clip(np.asarray(angles_deg, dtype=float), bounds[:, 0], bounds[:, 1])


@dataclass(frozen=True)
class Pose:
    """A posture of the 17-joint skeleton in camera coordinates.

    Attributes
    ----------
    offsets : ndarray, shape (17, 3), metres
        Rest offsets of the skeleton (:class:`recon.skeleton.Skeleton`).
    root_position : ndarray, shape (3,), metres, camera coordinates
    euler_deg : ndarray, shape (17, 3), degrees, local (x, y, z) Euler angles; row 0
        (the pelvis) from upright facing the camera (see the module docstring)
    """

    offsets: np.ndarray = field(repr=False)
    root_position: np.ndarray = field(repr=False)
    euler_deg: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        checked = {"offsets": (17, 3), "root_position": (3,), "euler_deg": (17, 3)}
        for name, shape in checked.items():
            value = np.array(getattr(self, name), dtype=float)
            if value.shape != shape or not np.all(np.isfinite(value)):
                raise PoseError(f"pose {name} must be finite with shape {shape}, "
                                f"got {value.shape}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if self.root_position[2] <= 0:
            raise PoseError(f"the pelvis is {self.root_position[2]:.2f} m deep, behind the "
                            "camera; move it in front (positive depth)")

    @property
    def skeleton(self) -> Skeleton:
        """The skeleton with this pose's bone offsets."""
        return Skeleton(self.offsets)

    def rotvecs(self) -> np.ndarray:
        """Return the local rotations as rotation vectors, shape (17, 3), radians."""
        return rotvecs_from_matrices(self.local_matrices())

    def local_matrices(self) -> np.ndarray:
        """Return the local rotations (17, 3, 3); the pelvis's relative to the camera axes."""
        local = matrices_from_euler(self.euler_deg)
        local[0] = CAMERA_FROM_UPRIGHT @ local[0]
        return local

    def positions(self) -> np.ndarray:
        """Return joint positions, shape (17, 3), metres, camera coordinates."""
        return forward_kinematics(self.skeleton, self.root_position[None],
                                  self.local_matrices()[None])[0]

    def projected(self, camera: Camera) -> np.ndarray:
        """Return the joints' pixel positions through ``camera``, shape (17, 2)."""
        return camera.project(self.positions())

    def with_angles(self, joint: int, angles_deg: np.ndarray) -> "Pose":
        """Return the pose with ``joint``'s angles set (clamped to its limits)."""
        euler = self.euler_deg.copy()
        euler[joint] = clamp_angles(joint, angles_deg)
        return replace(self, euler_deg=euler)

    def with_root(self, root_position: np.ndarray) -> "Pose":
        """Return the pose with the pelvis moved to ``root_position`` (3,), metres."""
        return replace(self, root_position=np.asarray(root_position, dtype=float))

    def to_dict(self) -> dict:
        """Return JSON-ready data (the project file's ``pose``)."""
        return {"offsets": self.offsets.tolist(), "root_position": self.root_position.tolist(),
                "euler_deg": self.euler_deg.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> "Pose":
        """Return the pose in :meth:`to_dict` data."""
        return cls(np.array(data["offsets"]), np.array(data["root_position"]),
                   np.array(data["euler_deg"]))


def default_pose(height: float = 1.75, depth: float = 4.0) -> Pose:
    """Return a T-pose of a ``height`` m skeleton standing ``depth`` m in front of the camera."""
    euler = np.zeros((len(JOINTS), 3))
    return Pose(default_skeleton(height).offsets, np.array([0.0, 0.0, depth]), euler)


def pose_from_rotvecs(offsets: np.ndarray, root_position: np.ndarray,
                      rotvecs: np.ndarray) -> Pose:
    """Return a pose from local rotation vectors (17, 3), radians, clamped to the limits.

    The pelvis's rotation vector is relative to the camera axes (as in a pose file).
    """
    local = matrices_from_rotvecs(np.asarray(rotvecs, dtype=float))
    local[0] = CAMERA_FROM_UPRIGHT.T @ local[0]
    euler = euler_from_matrices(local)
    euler = np.array([clamp_angles(j, euler[j]) if j else euler[j] for j in range(len(JOINTS))])
    return Pose(offsets, root_position, euler)


def drag_joint(pose: Pose, camera: Camera, joint: int, target_px: np.ndarray) -> Pose:
    """Return the pose with ``joint`` moved towards pixel ``target_px`` (2,).

    The pelvis translates parallel to the image at its depth. Any other joint is
    reached by turning its parent within the parent's limits (see :func:`turn_joint`).
    """
    target = np.asarray(target_px, dtype=float)
    if joint == 0:
        depth = pose.root_position[2]
        xy = (target - [camera.cx, camera.cy]) * depth / camera.focal_px
        return pose.with_root([xy[0], xy[1], depth])
    return turn_joint(pose, camera, PARENTS[joint], {joint: target})


def turn_joint(pose: Pose, camera: Camera, joint: int, targets: dict,
               stiffness: float = 1e-4) -> Pose:
    """Return the pose with ``joint`` turned so that its children land on ``targets``.

    A coarse-to-fine grid search over the joint's free angles, within its limits,
    minimises the summed squared pixel misses of the children in ``targets``
    ({child index: pixel (2,)}); a grid, because at a straight elbow or knee the
    image gives no gradient. Where the image leaves the turn undecided (twist,
    front or back), the angles stay closest to the current ones: ``stiffness`` is
    the cost of turning, px^2 per deg^2 (the default only breaks ties).
    """
    axes = list(free_axes(joint))
    children = [c for c, t in targets.items() if np.all(np.isfinite(t))]
    if not axes or not children:
        return pose
    goal = np.array([targets[c] for c in children], dtype=float)
    start = pose.euler_deg[joint].copy()
    bounds = angle_bounds(joint)[axes]
    children_at = _children_position_function(pose, joint, children)

    def cost(free: np.ndarray) -> np.ndarray:  # (N, len(axes)) -> (N,)
        angles = np.repeat(start[None], len(free), axis=0)
        angles[:, axes] = free
        miss = camera.project(children_at(angles)) - goal
        return (np.sum(miss ** 2, axis=(1, 2))
                + stiffness * np.sum((free - start[axes]) ** 2, axis=1))

    first = 31 if len(axes) == 1 else 11
    step = (bounds[:, 1] - bounds[:, 0]) / (first - 1)
    ticks = [np.linspace(lo, hi, first) for lo, hi in bounds]
    best = start[axes]
    for level in range(7):
        if level:  # each finer grid covers the error left by the one before
            half = step * 0.75 * 0.4 ** (level - 1)
            ticks = [np.linspace(b - h, b + h, 7) for b, h in zip(best, half)]
        grid = np.stack(np.meshgrid(*ticks, indexing="ij"), axis=-1).reshape(-1, len(axes))
        grid = np.clip(np.vstack([best, grid]), bounds[:, 0], bounds[:, 1])
        best = grid[int(np.argmin(cost(grid)))]
    angles = start.copy()
    angles[axes] = best
    return pose.with_angles(joint, angles) if joint else _with_root_angles(pose, angles)


def fit_to_labels(pose: Pose, camera: Camera, points_2d: np.ndarray, rounds: int = 3) -> Pose:
    """Return the pose placed on one frame's labels and turned, root to leaves, to fit them.

    Each joint with freedom is turned so that its children land on their labels
    (missing labels are skipped). Depth stays ambiguous: a limb keeps the front or
    back side it had, so the operator checks the result.

    Parameters
    ----------
    points_2d : ndarray, shape (17, 2), pixels; NaN where a label is missing
    """
    pts = np.asarray(points_2d, dtype=float)
    fitted = pose
    # The depth from bone lengths is only as good as the posture it assumes, so
    # placing and turning alternate a few rounds.
    for _ in range(rounds):
        fitted = place_on_labels(fitted, camera, pts)
        for joint in range(len(JOINTS)):
            kids = [c for c in range(len(JOINTS)) if PARENTS[c] == joint]
            fitted = turn_joint(fitted, camera, joint, {c: pts[c] for c in kids},
                                stiffness=FIT_STIFFNESS)
    return fitted


def _children_position_function(pose: Pose, joint: int, children: list[int]):
    """Return f(angles (N, 3) of ``joint``) -> positions (N, C, 3) of its ``children``."""
    local = pose.local_matrices()[None]
    world = global_matrices(local)[0]
    positions = forward_kinematics(pose.skeleton, pose.root_position[None], local)[0]
    above = world[PARENTS[joint]] if joint else CAMERA_FROM_UPRIGHT
    offsets = pose.offsets[children]  # (C, 3)

    def at(angles: np.ndarray) -> np.ndarray:
        turned = above @ matrices_from_euler(angles)  # (N, 3, 3)
        return positions[joint] + np.einsum("nab,cb->nca", turned, offsets)
    return at


def _with_root_angles(pose: Pose, angles: np.ndarray) -> Pose:
    euler = pose.euler_deg.copy()
    euler[0] = angles
    return replace(pose, euler_deg=euler)


def place_on_labels(pose: Pose, camera: Camera, points_2d: np.ndarray) -> Pose:
    """Return the pose moved so that it covers the labels of one frame.

    The depth makes the total projected bone length equal to the total length
    between the labels (the paper's Eqs. 8-9); the pelvis then lands on its label.

    Parameters
    ----------
    points_2d : ndarray, shape (17, 2), pixels; NaN where a label is missing
    """
    pts = np.asarray(points_2d, dtype=float)
    if pts.shape != (len(JOINTS), 2):
        raise PoseError(f"labels of one frame must have shape (17, 2), got {pts.shape}")
    if np.isnan(pts[0]).any():
        raise PoseError("the pelvis label is missing in this frame; pose it by hand")
    child = np.arange(1, len(JOINTS))
    seen = ~(np.isnan(pts[child]).any(axis=1) | np.isnan(pts[list(PARENTS[1:])]).any(axis=1))
    if seen.sum() < 3:
        raise PoseError("fewer than 3 bones are visible in this frame; pose it by hand")
    proj = pose.projected(camera)
    parents = np.array(PARENTS[1:])[seen]
    image_len = np.linalg.norm(pts[child[seen]] - pts[parents], axis=1).sum()
    proj_len = np.linalg.norm(proj[child[seen]] - proj[parents], axis=1).sum()
    depth = pose.root_position[2] * proj_len / max(image_len, 1e-6)
    moved = pose.with_root([pose.root_position[0], pose.root_position[1], depth])
    return drag_joint(moved, camera, 0, pts[0])
