"""The deviation function (DF) of a joint, Section 4.1, Eqs. (1)-(5), vectorised.

For joint i at frame K and each child c, with labels P and projections p:

* orientation: angle between the image segment P_i P_c and the projected segment
  p_i p_c (radians), times |P_i P_c| so that it is in pixels;
* position: |P_c - p_c|;
* length: | |P_i P_c| - |p_i p_c| |;
* predictor_3d (Eq. 1): |X_c(K) - T_c| and predictor_z (Eq. 2): |z_c(K) - T_c,z|, in the
  pelvis-centred RCS, where T_c is X_c(K-1) (the paper) or a trend; metres are
  converted to pixels at the pelvis depth;
* leaf (Eqs. 4-5): |P_g - p_g| for a grandchild g (wrist, ankle, ...) with the
  child segment held at its predicted configuration.

A term whose labels are missing is dropped (weight 0 for that point).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .topology import Level
from .weights import Weights

TERM_NAMES = ("orientation", "position", "length", "predictor_3d", "predictor_z", "leaf")


@dataclass(frozen=True)
class FrameData:
    """What one frame's DFs compare against.

    Attributes
    ----------
    labels : ndarray (17, 2), px; NaN where missing
    visible : ndarray (17,) bool
    focal_px, cx, cy : float, the reconstructor's camera (identity pose)
    root : ndarray (3,), pelvis position this frame, camera coordinates, metres
    targets : ndarray (17, 3) or None, predictor targets in the RCS (X - root), metres
    """

    labels: np.ndarray
    visible: np.ndarray
    focal_px: float
    cx: float
    cy: float
    root: np.ndarray
    targets: np.ndarray | None

    @cached_property
    def filled(self) -> np.ndarray:
        """The labels (17, 2) with missing ones as 0: their terms have weight 0, and 0 keeps
        the sums finite. Made on first use (the compiled engine never asks)."""
        return np.nan_to_num(np.asarray(self.labels, float))

    @property
    def px_per_m(self) -> float:
        """Pixels per metre at the pelvis depth."""
        return self.focal_px / max(float(self.root[2]), 1e-6)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Return pixels (..., 2) of camera points (..., 3)."""
        z = np.maximum(points[..., 2:3], 1e-6)
        return points[..., :2] * (self.focal_px / z) + np.array([self.cx, self.cy])


def point_weights(level: Level, data: FrameData, weights: Weights,
                  lookahead: bool) -> dict[str, np.ndarray]:
    """Return per-point weights (J, P) of each term, zero where the labels are missing."""
    pj = np.maximum(level.point_joint, 0)
    valid = level.point_joint >= 0
    seen = valid & data.visible[pj]
    own_seen = data.visible[level.joints][:, None]
    child = level.is_child
    grand = valid & ~child
    leaf_w = np.where(level.is_paper_leaf, weights.w_leaf,
                      weights.w_lookahead if lookahead else 0.0)
    has_pred = data.targets is not None
    return {
        "orientation": weights.w_orientation * (child & seen & own_seen),
        "position": weights.w_position * (child & seen),
        "length": weights.w_length * (child & seen & own_seen),
        "predictor_3d": weights.w_3d * child * has_pred,
        "predictor_z": weights.w_z * child * has_pred,
        "leaf": leaf_w * (grand & seen),
    }


def deviation_terms(points: np.ndarray, joint_positions: np.ndarray, level: Level,
                    data: FrameData) -> dict[str, np.ndarray]:
    """Return the unweighted DF terms per point, each (J, N, P), pixels.

    Parameters
    ----------
    points : ndarray (J, N, P, 3), candidate child / grandchild positions, camera, metres
    joint_positions : ndarray (J, 3), the solved joints' own positions
    """
    pj = np.maximum(level.point_joint, 0)
    label = data.labels[pj]                                    # (J, P, 2)
    proj = data.project(points)                                # (J, N, P, 2)
    own_label = data.labels[level.joints][:, None, None, :]    # (J, 1, 1, 2)
    own_proj = data.project(joint_positions)[:, None, None, :]
    img = label[:, None] - own_label
    prj = proj - own_proj
    img_len = np.hypot(img[..., 0], img[..., 1])
    prj_len = np.hypot(prj[..., 0], prj[..., 1])
    cross = img[..., 0] * prj[..., 1] - img[..., 1] * prj[..., 0]
    dot = (img * prj).sum(-1)
    diff = label[:, None] - proj
    terms = {
        "orientation": np.abs(np.arctan2(cross, dot)) * img_len,
        "position": np.hypot(diff[..., 0], diff[..., 1]),
        "length": np.abs(img_len - prj_len),
    }
    if data.targets is not None:
        rel = points - data.root - data.targets[pj][:, None]
        terms["predictor_3d"] = np.sqrt((rel ** 2).sum(-1)) * data.px_per_m
        terms["predictor_z"] = np.abs(rel[..., 2]) * data.px_per_m
    terms["leaf"] = terms["position"]
    return terms


def combined_weights(pweights: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
    """Return (orientation, position + leaf, length, predictor_3d, predictor_z) weights (J, 1, P)."""
    return tuple(w[:, None, :] for w in (
        pweights["orientation"], pweights["position"] + pweights["leaf"], pweights["length"],
        pweights["predictor_3d"], pweights["predictor_z"]))


def fast_deviation(points: np.ndarray, joint_positions: np.ndarray, level: Level,
                   data: FrameData, combined: tuple[np.ndarray, ...]) -> np.ndarray:
    """Return the DF (J, N) of candidate points (J, N, P, 3): the search's inner loop.

    The same sum as :func:`total_deviation` of :func:`deviation_terms`, without the
    per-term bookkeeping, and skipping terms whose weights are all zero.
    """
    w_ori, w_pos, w_len, w_3d, w_z = combined
    label = data.filled[np.maximum(level.point_joint, 0)][:, None]      # (J, 1, P, 2)
    z = np.maximum(points[..., 2:3], 1e-6)
    proj = points[..., :2] * (data.focal_px / z) + np.array([data.cx, data.cy])
    diff = label - proj
    total = (np.sqrt((diff ** 2).sum(-1)) * w_pos).sum(-1)
    if w_ori.any() or w_len.any():
        own = data.filled[level.joints][:, None, None, :]
        own_proj = data.project(joint_positions)[:, None, None, :]
        img = label - own
        prj = proj - own_proj
        img_len = np.sqrt((img ** 2).sum(-1))
        prj_len = np.sqrt((prj ** 2).sum(-1))
        cross = img[..., 0] * prj[..., 1] - img[..., 1] * prj[..., 0]
        dot = (img * prj).sum(-1)
        total = total + (np.abs(np.arctan2(cross, dot)) * img_len * w_ori
                         + np.abs(img_len - prj_len) * w_len).sum(-1)
    if data.targets is not None and (w_3d.any() or w_z.any()):
        rel = points - data.root - data.targets[np.maximum(level.point_joint, 0)][:, None]
        total = total + data.px_per_m * (np.sqrt((rel ** 2).sum(-1)) * w_3d
                                         + np.abs(rel[..., 2]) * w_z).sum(-1)
    return total


def total_deviation(terms: dict[str, np.ndarray], weights: dict[str, np.ndarray]) -> np.ndarray:
    """Return the DF (J, N): weighted terms summed over points; NaN terms count as 0."""
    total = 0.0
    for name, w in weights.items():
        if name in terms and np.any(w):
            total = total + np.nan_to_num(terms[name] * w[:, None, :]).sum(-1)
    return total


def term_breakdown(terms: dict[str, np.ndarray], weights: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Return each weighted term summed over points, (J,), for the single candidate N = 1."""
    out = {}
    for name in TERM_NAMES:
        if name in terms:
            out[name] = np.nan_to_num(terms[name][:, 0] * weights[name]).sum(-1)
        else:
            out[name] = np.zeros(weights[name].shape[0])
    return out
