"""Euler angles of local rotations, decomposed to respect each joint's limits.

A rotation has two ZXY Euler triples, ``(x, y, z)`` and ``(180 - x, y + 180,
z + 180)`` (wrapped); scipy returns the one with x in [-90, 90]. A knee bent 100
degrees, or a hip flexed 110, only fits its limits in the other triple, so both are
computed and the one nearer the limits box (then nearer a reference) is kept.
Single-axis joints (elbows, knees) take their angle about that axis directly.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..kinematics import euler_from_matrices
from ..skeleton import DOF_AXES, JOINTS, limits_array

_LIMITS = limits_array()


def _wrap(deg: np.ndarray) -> np.ndarray:
    return (deg + 180.0) % 360.0 - 180.0


def _violation(euler: np.ndarray, limits: np.ndarray) -> np.ndarray:
    over = np.maximum(euler - limits[..., 1], 0) + np.maximum(limits[..., 0] - euler, 0)
    return over.sum(-1)


def euler_within_limits(matrices: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Return Euler angles (..., 17, 3), degrees, of local matrices (..., 17, 3, 3).

    Parameters
    ----------
    matrices : ndarray (..., 17, 3, 3)
    reference : ndarray (..., 17, 3) or None, angles to stay near when both triples
        fit the limits equally (e.g. the previous frame)
    """
    m = np.asarray(matrices, float)
    with warnings.catch_warnings():
        # At x = +-90 degrees (gimbal lock) z and y share one angle; any split is right.
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        first = euler_from_matrices(m)
    second = _wrap(np.stack([180.0 - first[..., 0], first[..., 1] + 180.0,
                             first[..., 2] + 180.0], axis=-1))
    second[..., 0] = _wrap(second[..., 0])
    v1, v2 = _violation(first, _LIMITS), _violation(second, _LIMITS)
    if reference is not None:
        ref = np.asarray(reference, float)
        d1 = np.abs(_wrap(first - ref)).sum(-1)
        d2 = np.abs(_wrap(second - ref)).sum(-1)
        take_second = (v2 < v1 - 1e-6) | ((np.abs(v2 - v1) <= 1e-6) & (d2 < d1))
    else:
        take_second = v2 < v1 - 1e-6
    out = np.where(take_second[..., None], second, first)
    for j, name in enumerate(JOINTS):
        axes = DOF_AXES[name]
        if len(axes) == 1:
            out[..., j, :] = 0.0
            if axes == "x":
                out[..., j, 0] = np.degrees(np.arctan2(m[..., j, 2, 1], m[..., j, 1, 1]))
            elif axes == "y":
                out[..., j, 1] = np.degrees(np.arctan2(m[..., j, 0, 2], m[..., j, 0, 0]))
    return out


def clip_to_limits(euler: np.ndarray) -> np.ndarray:
    """Return Euler angles (..., 17, 3) clipped into the joint limits (root and leaves free)."""
    out = np.clip(euler, _LIMITS[..., 0], _LIMITS[..., 1])
    out[..., 0, :] = euler[..., 0, :]
    return out
