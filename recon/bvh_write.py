"""Write a :class:`recon.motion.Motion` as BVH that Blender, Maya and Unity read as we mean it.

The file follows ``../shared/BVH.md`` exactly:

* every one of our 17 joints is a named ``JOINT`` (the pelvis is the ``ROOT``);
  leaves (head, wrists, ankles) carry three zero rotation channels and an
  ``End Site`` whose OFFSET continues the bone (:data:`END_SITE_M` metres long);
* the root has 6 channels, ``Xposition Yposition Zposition Zrotation Xrotation
  Yrotation``, OFFSET 0 0 0 (its position is in the channels); every other joint has
  ``Zrotation Xrotation Yrotation`` (intrinsic ``'ZXY'``, see :mod:`recon.skeleton`);
* numbers as ``%.6f``; Euler angles continuous from frame to frame (no 360-degree
  jumps, and the equivalent triplet nearer the previous frame near gimbal lock);
  ``Frames:`` equals the number of data lines; ``Frame Time:`` with at least 7
  significant digits; Y up, in centimetres (default) or metres; LF line endings.

Joint name presets (:data:`NAME_PRESETS`): ``conventional`` (default; Hips, Spine,
Chest, Neck, Head, LeftArm, LeftForeArm, LeftHand, RightArm, RightForeArm, RightHand,
LeftUpLeg, LeftLeg, LeftFoot, RightUpLeg, RightLeg, RightFoot: names that Blender,
Maya HumanIK and Unity's humanoid mapping recognise) and ``monocap`` (our canonical
names, :data:`recon.skeleton.JOINTS`).
"""

from __future__ import annotations

import math
import os

import numpy as np

from .atomic import atomic_text
from .kinematics import matrices_from_rotvecs
from .motion import Motion
from .skeleton import JOINTS, LEAVES, PARENTS, children_of

NAME_PRESETS: dict[str, tuple[str, ...]] = {
    "conventional": ("Hips", "Spine", "Chest", "Neck", "Head",
                     "LeftArm", "LeftForeArm", "LeftHand",
                     "RightArm", "RightForeArm", "RightHand",
                     "LeftUpLeg", "LeftLeg", "LeftFoot",
                     "RightUpLeg", "RightLeg", "RightFoot"),
    "monocap": JOINTS,
}
"""BVH joint names for our 17 joints (in :data:`recon.skeleton.JOINTS` order), by preset."""

UNITS: dict[str, float] = {"cm": 100.0, "m": 1.0}
"""File units per metre."""

END_SITE_M = {"head": 0.10, "l_wrist": 0.08, "r_wrist": 0.08, "l_ankle": 0.05, "r_ankle": 0.05}
"""Length in metres of each leaf's End Site, which continues the leaf's bone."""


class BvhWriteError(ValueError):
    """An option the BVH writer does not know; the message lists the choices."""


def depth_first_order() -> list[int]:
    """Return our joint indices in the order the BVH hierarchy lists them."""
    order, stack = [], [0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children_of(j)))
    return order


def euler_from_matrices(matrices: np.ndarray) -> np.ndarray:
    """Return our Euler angles (..., 3) = (x, y, z) degrees of rotations (..., 3, 3).

    R = Rz @ Rx @ Ry, so R[2, 1] = sin x. At gimbal lock (cos x = 0) y is set to 0
    and z takes the whole turn about the vertical; no warning is raised.
    """
    m = np.asarray(matrices, dtype=float)
    x = np.arcsin(np.clip(m[..., 2, 1], -1.0, 1.0))
    locked = np.hypot(m[..., 2, 0], m[..., 2, 2]) < 1e-9
    y = np.where(locked, 0.0, np.arctan2(-m[..., 2, 0], m[..., 2, 2]))
    z = np.where(locked, np.arctan2(m[..., 1, 0], m[..., 0, 0]),
                 np.arctan2(-m[..., 0, 1], m[..., 1, 1]))
    return np.degrees(np.stack([x, y, z], axis=-1))


def continuous_euler(angles_deg: np.ndarray) -> np.ndarray:
    """Return Euler angles (F, J, 3) = (x, y, z) degrees, continuous over frames.

    For each frame the triplet nearer the previous frame is kept among the two that
    give the same 'ZXY' rotation, (x, y, z) and (180 - x, y + 180, z + 180), each
    shifted by whole turns.
    """
    a = np.array(angles_deg, dtype=float)
    out = a.copy()
    for f in range(1, a.shape[0]):
        prev = out[f - 1]
        first = a[f]
        second = np.stack([180.0 - a[f, :, 0], a[f, :, 1] + 180.0, a[f, :, 2] + 180.0], axis=-1)
        options = [c + 360.0 * np.round((prev - c) / 360.0) for c in (first, second)]
        cost = [np.abs(c - prev).sum(axis=-1) for c in options]
        out[f] = np.where((cost[1] < cost[0])[:, None], options[1], options[0])
    return out


def _frame_time_text(fps: float) -> str:
    frame_time = 1.0 / fps
    decimals = max(6, 6 - math.floor(math.log10(frame_time)))
    return f"{frame_time:.{decimals}f}"


def _hierarchy_lines(motion: Motion, names: tuple[str, ...], scale: float) -> list[str]:
    lines = ["HIERARCHY"]
    offsets = motion.skeleton.offsets * scale

    def joint(j: int, depth: int) -> None:
        pad = "  " * depth
        keyword = "ROOT" if PARENTS[j] < 0 else "JOINT"
        offset = np.zeros(3) if PARENTS[j] < 0 else offsets[j]
        channels = ("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
                    if PARENTS[j] < 0 else "CHANNELS 3 Zrotation Xrotation Yrotation")
        lines.extend([f"{pad}{keyword} {names[j]}", f"{pad}{{",
                      f"{pad}  OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}",
                      f"{pad}  {channels}"])
        for c in children_of(j):
            joint(c, depth + 1)
        if JOINTS[j] in LEAVES:
            length = np.linalg.norm(offsets[j])
            direction = offsets[j] / length if length > 0 else np.array([0.0, 1.0, 0.0])
            end = direction * END_SITE_M[JOINTS[j]] * scale
            lines.extend([f"{pad}  End Site", f"{pad}  {{",
                          f"{pad}    OFFSET {end[0]:.6f} {end[1]:.6f} {end[2]:.6f}",
                          f"{pad}  }}"])
        lines.append(f"{pad}}}")

    joint(0, 0)
    return lines


def motion_channels(motion: Motion, units: str = "cm") -> np.ndarray:
    """Return the BVH channel values (F, 6 + 3 * 16) in :func:`depth_first_order`.

    Root position in ``units``, then (Z, X, Y) rotation degrees of each joint.
    """
    scale = _scale(units)
    local = matrices_from_rotvecs(motion.local_rotations)
    leaves = [JOINTS.index(leaf) for leaf in LEAVES]
    local[:, leaves] = np.eye(3)
    xyz = continuous_euler(euler_from_matrices(local))
    order = depth_first_order()
    zxy = xyz[:, order][..., [2, 0, 1]].reshape(motion.n_frames, -1)
    return np.hstack([motion.root_positions * scale, zxy])


def _check_finite(motion: Motion) -> None:
    bad = ~(np.isfinite(motion.root_positions).all(axis=1)
            & np.isfinite(motion.local_rotations).all(axis=(1, 2)))
    if bad.any():
        raise BvhWriteError(f"the motion has NaN or infinite values at frame "
                            f"{int(np.flatnonzero(bad)[0])}; fill or drop those frames first")


def _scale(units: str) -> float:
    if units not in UNITS:
        raise BvhWriteError(f"unknown BVH units {units!r}; choose one of {', '.join(UNITS)}")
    return UNITS[units]


def _names(preset: str) -> tuple[str, ...]:
    if preset not in NAME_PRESETS:
        raise BvhWriteError(f"unknown BVH name preset {preset!r}; "
                            f"choose one of {', '.join(NAME_PRESETS)}")
    return NAME_PRESETS[preset]


def bvh_text(motion: Motion, units: str = "cm", names: str = "conventional") -> str:
    """Return the BVH file text of ``motion`` (see the module docstring for the format)."""
    lines = _hierarchy_lines(motion, _names(names), _scale(units))
    _check_finite(motion)
    lines += ["MOTION", f"Frames: {motion.n_frames}",
              f"Frame Time: {_frame_time_text(motion.fps)}"]
    values = motion_channels(motion, units)
    values[np.abs(values) < 5e-7] = 0.0          # no '-0.000000'
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


def write_bvh(path: str | os.PathLike, motion: Motion, units: str = "cm",
              names: str = "conventional") -> None:
    """Write ``motion`` to ``path`` as BVH, atomically.

    Parameters
    ----------
    path : file to write (its folder must exist)
    motion : Motion, root in metres in a Y-up world
    units : "cm" (default) or "m"
    names : a key of :data:`NAME_PRESETS`
    """
    text = bvh_text(motion, units, names)
    with atomic_text(path) as stream:
        stream.write(text)
