"""Forward kinematics and rotation conversions for the 17-joint skeleton.

Rotations follow the conventions in :mod:`recon.skeleton`: local rotations turn
a joint's children about its LCS; Euler angles are intrinsic ``'ZXY'``
(``R = Rz @ Rx @ Ry``), stored as ``(x, y, z)`` degrees in that order of axes.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from . import compiled_rotations
from .skeleton import JOINTS, PARENTS, Skeleton

EULER_ORDER = "ZXY"
"""scipy Euler sequence for our angles: intrinsic Z, then X, then Y (BVH ZXY)."""


def unit_vectors(v: np.ndarray) -> np.ndarray:
    """Return ``v`` (..., 3) scaled to unit length along the last axis (zero stays zero)."""
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def matrices_from_rotvecs(rotvecs: np.ndarray) -> np.ndarray:
    """Return rotation matrices, shape (..., 3, 3), from rotation vectors (..., 3) in radians."""
    rv = np.asarray(rotvecs, dtype=float)
    theta = np.linalg.norm(rv, axis=-1)[..., None, None]
    small = theta < 1e-12
    safe = np.where(small, 1.0, theta)
    k = rv / safe[..., 0]
    kx, ky, kz = k[..., 0], k[..., 1], k[..., 2]
    zero = np.zeros_like(kx)
    K = np.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], axis=-1)
    K = K.reshape(rv.shape[:-1] + (3, 3))
    eye = np.broadcast_to(np.eye(3), K.shape)
    R = eye + np.sin(safe) * K + (1.0 - np.cos(safe)) * (K @ K)
    return np.where(small, eye, R)


def rotvecs_from_matrices(matrices: np.ndarray) -> np.ndarray:
    """Return rotation vectors (..., 3), radians, from rotation matrices (..., 3, 3).

    scipy's ``Rotation.from_matrix(...).as_rotvec()``, by its arithmetic in a compiled
    kernel (the same values bit for bit, a tenth of the time); matrices that are not all
    rotations to 1e-12 go to scipy, which orthogonalises (or rejects) them.
    """
    m = np.asarray(matrices, dtype=float)
    flat = np.ascontiguousarray(m.reshape(-1, 3, 3))
    out = np.empty((flat.shape[0], 3))
    if not compiled_rotations.rotvecs_into(flat, out):
        out = Rotation.from_matrix(flat).as_rotvec()
    return out.reshape(m.shape[:-2] + (3,))


def matrices_from_euler(angles_deg: np.ndarray) -> np.ndarray:
    """Return rotation matrices (..., 3, 3) from our Euler angles (..., 3) = (x, y, z) degrees."""
    a = np.radians(np.asarray(angles_deg, dtype=float))
    cx, cy, cz = np.cos(a[..., 0]), np.cos(a[..., 1]), np.cos(a[..., 2])
    sx, sy, sz = np.sin(a[..., 0]), np.sin(a[..., 1]), np.sin(a[..., 2])
    # R = Rz @ Rx @ Ry, written out.
    R = np.empty(a.shape[:-1] + (3, 3))
    R[..., 0, 0] = cz * cy - sz * sx * sy
    R[..., 0, 1] = -sz * cx
    R[..., 0, 2] = cz * sy + sz * sx * cy
    R[..., 1, 0] = sz * cy + cz * sx * sy
    R[..., 1, 1] = cz * cx
    R[..., 1, 2] = sz * sy - cz * sx * cy
    R[..., 2, 0] = -cx * sy
    R[..., 2, 1] = sx
    R[..., 2, 2] = cx * cy
    return R


def euler_from_matrices(matrices: np.ndarray) -> np.ndarray:
    """Return our Euler angles (..., 3) = (x, y, z) degrees from rotation matrices (..., 3, 3)."""
    m = np.asarray(matrices, dtype=float)
    zxy = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_euler(EULER_ORDER, degrees=True)
    xyz = zxy[:, [1, 2, 0]]
    return xyz.reshape(m.shape[:-2] + (3,))


def global_matrices(local_matrices: np.ndarray) -> np.ndarray:
    """Return world rotations of each joint's LCS, shape (F, 17, 3, 3).

    Parameters
    ----------
    local_matrices : ndarray, shape (F, 17, 3, 3)
        Local rotation of each joint relative to its parent's LCS (root: world).
    """
    local = np.asarray(local_matrices, dtype=float)
    world = np.empty_like(local)
    world[:, 0] = local[:, 0]
    for j in range(1, len(JOINTS)):
        world[:, j] = world[:, PARENTS[j]] @ local[:, j]
    return world


def forward_kinematics(skeleton: Skeleton, root_positions: np.ndarray,
                       local_rotations: np.ndarray) -> np.ndarray:
    """Return world joint positions, shape (F, 17, 3), metres.

    Parameters
    ----------
    skeleton : Skeleton
        Rest offsets (the root offset is ignored; ``root_positions`` places the root).
    root_positions : ndarray, shape (F, 3), metres
        Pelvis position per frame in world (or camera) coordinates.
    local_rotations : ndarray, shape (F, 17, 3) rotation vectors (radians) or
        shape (F, 17, 3, 3) matrices
        Local rotation of every joint; leaves' rotations have no effect.
    """
    rot = np.asarray(local_rotations, dtype=float)
    local = rot if rot.shape[-2:] == (3, 3) else matrices_from_rotvecs(rot)
    root = np.asarray(root_positions, dtype=float)
    if local.ndim != 4 or local.shape[1] != len(JOINTS) or root.shape != (local.shape[0], 3):
        raise ValueError(
            f"expected root_positions (F, 3) and local_rotations (F, 17, 3[, 3]); "
            f"got {root.shape} and {rot.shape}")
    world = global_matrices(local)
    pos = np.empty((local.shape[0], len(JOINTS), 3))
    pos[:, 0] = root
    offsets = skeleton.offsets
    for j in range(1, len(JOINTS)):
        p = PARENTS[j]
        pos[:, j] = pos[:, p] + world[:, p] @ offsets[j]
    return pos
