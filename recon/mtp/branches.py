"""Front/back branch choice for every bone over the whole clip ("mtp+").

With its parent placed, a child joint lies on a sphere of the bone's length around
the parent and on the ray through its label: the two intersections are its front
and back branches (one point, the nearest on the ray, when noise makes the ray miss
the sphere). Choosing the branch closest to the previous frame keeps a wrong
branch forever once it is taken; choosing the branch sequence of least
acceleration over the clip (Viterbi over the pairs of consecutive branches)
recovers it (READING.md, "Depth ambiguity, measured"). Bones are placed root to
leaves; the pelvis stays where the per-frame solve put it. A child without a
label keeps its direction from the starting positions.
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..skeleton import JOINTS, PARENTS, Skeleton

N_J = len(JOINTS)
SWITCH_PENALTY_M2 = 0.0


def ray_sphere(origin_rays: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """Return the two points (F, 2, 3) where rays through the origin meet spheres.

    Parameters
    ----------
    origin_rays : ndarray (F, 3), ray directions (any length), camera coordinates
    centres : ndarray (F, 3), sphere centres; radius : float
    """
    d = origin_rays / np.linalg.norm(origin_rays, axis=1, keepdims=True)
    b = (d * centres).sum(1)
    disc = b ** 2 - (centres ** 2).sum(1) + radius ** 2
    root = np.sqrt(np.maximum(disc, 0.0))
    t = np.stack([b - root, b + root], axis=1)           # (F, 2), near then far
    return t[..., None] * d[:, None, :]


def least_acceleration_path(candidates: np.ndarray, first: int) -> np.ndarray:
    """Return the branch index (F,) per frame that minimises the summed squared acceleration.

    Parameters
    ----------
    candidates : ndarray (F, 2, 3), the two possible positions per frame
    first : int, the branch of frame 0 (known)
    """
    n = candidates.shape[0]
    if n < 3:
        return np.full(n, first)
    big = 1e18
    # state (b_k, b_{k-1}) at frame k; cost[b_k, b_km1]
    cost = np.full((2, 2), big)
    for b1 in range(2):
        cost[b1, first] = 0.0 + SWITCH_PENALTY_M2 * (b1 != first)
    back = np.zeros((n, 2, 2), dtype=np.int8)
    for k in range(2, n):
        # acc[b_k, b_km1, b_km2]
        acc = (candidates[k][:, None, None, :] - 2 * candidates[k - 1][None, :, None, :]
               + candidates[k - 2][None, None, :, :])
        step = (acc ** 2).sum(-1)
        total = cost[None, :, :] + step                     # (b_k, b_km1, b_km2)
        back[k] = np.argmin(total, axis=2)
        cost = np.min(total, axis=2)
    path = np.empty(n, dtype=int)
    path[-1], path[-2] = np.unravel_index(np.argmin(cost), cost.shape)
    for k in range(n - 1, 1, -1):
        path[k - 2] = back[k, path[k], path[k - 1]]
    path[0] = first
    return path


def lift_branches(start: np.ndarray, points: np.ndarray, visible: np.ndarray,
                  camera: Camera, skeleton: Skeleton) -> np.ndarray:
    """Return positions (F, 17, 3) re-placed bone by bone on their least-acceleration branch.

    Parameters
    ----------
    start : ndarray (F, 17, 3), positions from the per-frame solve (frame 0 trusted)
    points : ndarray (F, 17, 2), labels, px; visible : ndarray (F, 17) bool
    """
    out = np.array(start, dtype=float)
    lengths = skeleton.bone_lengths
    for c in range(1, N_J):
        p = PARENTS[c]
        seen = visible[:, c]
        direction = start[:, c] - start[:, p]
        direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-12)
        fallback = out[:, p] + direction * lengths[c]
        if not seen.any():
            out[:, c] = fallback
            continue
        rays = np.ones((start.shape[0], 3))
        pts = np.where(seen[:, None], points[:, c], camera.cx)
        rays[:, 0] = (pts[:, 0] - camera.cx) / camera.focal_px
        rays[:, 1] = (np.where(seen, points[:, c, 1], camera.cy) - camera.cy) / camera.focal_px
        cand = ray_sphere(rays, out[:, p], lengths[c])
        cand = np.where(seen[:, None, None], cand, fallback[:, None, :])
        first = int(np.argmin(np.linalg.norm(cand[0] - start[0, c], axis=1)))
        path = least_acceleration_path(cand, first)
        out[:, c] = cand[np.arange(len(path)), path]
    return out
