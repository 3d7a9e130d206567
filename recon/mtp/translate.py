"""Pelvis translation, Section 4.2, Eqs. (6)-(9).

Parallel to the image (Eqs. 6-7) the pelvis moves along the ray through its label,
so its projection lands on the label. In depth (Eqs. 8-9) it takes the distance at
which the summed projected segment lengths of the posture (K-1) equal the summed
image segment lengths; once more than 3 frames are done, the average depth step of
the recent frames adds a trend term.
"""

from __future__ import annotations

import numpy as np

from ..skeleton import JOINT_INDEX
from .deviation import FrameData
from .topology import BONES

PELVIS = JOINT_INDEX["pelvis"]
TREND_FRAMES = 3
TREND_GAIN = 0.5
"""The trend extrapolates half the average step: the full step (gain 1) feeds its own
errors back and was measured to let the depth run away on long walks."""
MAX_DEPTH_STEP = 0.06
"""Largest relative depth change per frame (a guard, not in the paper): with a wrong
K-1 posture, Eqs. 8-9 and the trend feed each other and the depth can run away."""


def depth_trend(depth_history: list[float]) -> float | None:
    """Return the predicted pelvis depth from the average step of the last frames, or None."""
    if len(depth_history) <= TREND_FRAMES:
        return None
    recent = np.asarray(depth_history[-(TREND_FRAMES + 1):])
    return float(recent[-1] + TREND_GAIN * np.diff(recent).mean())


def depth_search_rounds(max_step: float) -> tuple[tuple[float, int], ...]:
    """Return the (relative span, candidates) of each round of the depth search, coarse to fine."""
    return ((max_step, 41), (max_step / 15, 21), (max_step / 150, 21))


def _ray(data: FrameData, root_prev: np.ndarray) -> np.ndarray:
    """Return the direction (3,) with z = 1 on which the pelvis lies."""
    if data.visible[PELVIS]:
        u, v = data.labels[PELVIS]
        return np.array([(u - data.cx) / data.focal_px, (v - data.cy) / data.focal_px, 1.0])
    return root_prev / root_prev[2]


def _segment_sum(points: np.ndarray, data: FrameData, bones: np.ndarray) -> np.ndarray:
    """Return summed projected lengths (...,) of ``bones`` for points (..., 17, 3)."""
    proj = data.project(points)
    seg = proj[..., bones[:, 1], :] - proj[..., bones[:, 0], :]
    return np.hypot(seg[..., 0], seg[..., 1]).sum(-1)


def translate_pelvis(data: FrameData, posture: np.ndarray, root_prev: np.ndarray,
                     depth_history: list[float], w_depth_trend: float,
                     use_trend: bool, max_step: float = MAX_DEPTH_STEP) -> tuple[np.ndarray, float]:
    """Return the pelvis position (3,) and its translation DF (px).

    Parameters
    ----------
    data : FrameData (its ``root`` is ignored)
    posture : ndarray (17, 3), joint positions relative to the pelvis with the K-1
        rotations, camera axes, metres
    root_prev : ndarray (3,), pelvis position at K-1
    depth_history : pelvis depths of the frames done so far, metres
    max_step : largest relative change from ``root_prev``'s depth (auto-init: wider)
    """
    ray = _ray(data, root_prev)
    seen = data.visible[BONES].all(axis=1)
    bones = BONES[seen]
    trend = depth_trend(depth_history) if use_trend else None
    z_prev = float(root_prev[2])
    if len(bones) == 0:
        z = trend if trend is not None else z_prev
        return ray * z, 0.0
    img = data.labels[bones[:, 1]] - data.labels[bones[:, 0]]
    s_img = float(np.hypot(img[:, 0], img[:, 1]).sum())
    z, cost = z_prev, 0.0
    for span, n in depth_search_rounds(max_step):
        cand = z * (1.0 + np.linspace(-span, span, n))
        cand = np.clip(cand, z_prev * (1 - max_step), z_prev * (1 + max_step))
        pts = cand[:, None, None] * ray + posture
        cost_all = np.abs(s_img - _segment_sum(pts, data, bones))
        if trend is not None:
            cost_all = cost_all + w_depth_trend * np.abs(cand - trend) * data.focal_px / cand
        best = int(np.argmin(cost_all))
        z, cost = float(cand[best]), float(cost_all[best])
    return ray * z, cost
