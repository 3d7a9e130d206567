"""The floor under the subject, and which ankles stand on it, from the labels and a 3D estimate.

The camera does not move, so a foot on the floor keeps its label in place
(:func:`standing`); the floor is the plane those ankles keep to (:func:`floor_plane`).
Used by "mtp+" (:mod:`recon.mtp.branches`, :mod:`recon.mtp.positions`): the ankle's
label fixes it on a ray that slopes down from the camera, so a wrong depth puts a
standing ankle above or under the floor, about 0.35 m of height per metre of depth
at 4 m.
"""

from __future__ import annotations

import numpy as np

from ..kinematics import unit_vectors
from ..skeleton import JOINT_INDEX as JI

ANKLES = (JI["l_ankle"], JI["r_ankle"])
STILL_PX = 1.5          # an ankle label moving less than this per frame stands on the floor
MIN_STANDING = 10       # fewer standing ankle-frames than this: no floor
FIT_SCALE_M = 0.05      # the robust floor fit counts an ankle at most 3 times this off
FLOOR_PITCH_RANGE_DEG = 12.0  # the floor's tilt searched around the spine's "up"
FLOOR_PITCH_PRIOR_DEG = 4.0   # the spine's "up" is this good a guess of the floor's normal



def _up_from_pitch(pitch: np.ndarray) -> np.ndarray:
    """Return camera-coordinate up vectors (..., 3) of a camera pitched down by ``pitch`` rad."""
    pitch = np.asarray(pitch, float)
    return np.stack([np.zeros_like(pitch), -np.cos(pitch), -np.sin(pitch)], axis=-1)


def standing(points: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Return which ankles (F, 2) stand still in the image: left, right.

    The camera does not move, so a foot on the floor keeps its label in place; a
    label seen in three frames in a row that moves less than :data:`STILL_PX` per
    frame (over the two frames around it) is taken as standing.

    Parameters
    ----------
    points : ndarray (F, 17, 2), labels (smoothed over frames), px
    seen : ndarray (F, 17), bool
    """
    p, ok = np.asarray(points, float)[:, list(ANKLES)], seen[:, list(ANKLES)]
    still = np.zeros(ok.shape, dtype=bool)
    if len(p) < 3:
        return still
    speed = np.linalg.norm(p[2:] - p[:-2], axis=-1) / 2.0
    both = ok[2:] & ok[:-2] & ok[1:-1]
    still[1:-1] = both & (np.nan_to_num(speed, nan=np.inf) < STILL_PX)
    return still


def floor_plane(x: np.ndarray, still: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Return the floor of a clip, its up normal (3,) and the ankles' level on it (m), or None.

    The camera is taken to have no roll. Its pitch is searched around the one the
    median spine (pelvis to neck) gives, for the plane that the standing ankles
    keep closest to (a robust fit: an ankle on a wrong branch counts at most
    ``3 FIT_SCALE_M``). The level is the ankle joint's height, not the sole's:
    ``height = point @ up - level``. None when fewer than :data:`MIN_STANDING`
    ankle-frames stand.

    Parameters
    ----------
    x : ndarray (F, 17, 3), joint positions, camera coordinates, metres
    still : ndarray (F, 2), standing ankles (:func:`standing`)
    """
    if still.sum() < MIN_STANDING:
        return None
    spine = unit_vectors(x[:, JI["neck"]] - x[:, JI["pelvis"]])
    median = np.median(spine, axis=0)
    pitch0 = float(np.arctan2(-median[2], -median[1]))
    span = np.radians(FLOOR_PITCH_RANGE_DEG)
    pitches = pitch0 + np.linspace(-span, span, 49)
    ups = _up_from_pitch(pitches)                                      # (P, 3)
    ankles = x[:, list(ANKLES)][still]             # (N, 3)
    heights = ankles @ ups.T                                           # (N, P)
    levels = np.median(heights, axis=0)
    cap = (3.0 * FIT_SCALE_M) ** 2
    cost = np.minimum((heights - levels) ** 2, cap).mean(axis=0)
    cost += cap * ((pitches - pitch0) / np.radians(FLOOR_PITCH_PRIOR_DEG)) ** 2 / len(ankles)
    best = int(np.argmin(cost))
    return ups[best], float(levels[best])


def kept_standing(x: np.ndarray, still: np.ndarray) -> np.ndarray:
    """Return the standing ankles (F, 2) of ``still`` that positions x keep on their floor.

    A label that stands still in the image may still move along its ray (a foot swung
    towards the camera), and :func:`standing` cannot tell. A refined clip can: an ankle
    that the floor's pull left more than :data:`FIT_SCALE_M` above or under the floor
    (:func:`floor_plane` of x) was held there against its labels and its bones, and is no
    longer taken as standing. No floor: ``still`` as it is.

    Parameters
    ----------
    x : ndarray (F, 17, 3), refined joint positions, camera coordinates, metres
    still : ndarray (F, 2), bool, standing ankles (:func:`standing`)
    """
    floor = floor_plane(x, still)
    if floor is None:
        return np.array(still, dtype=bool)
    up, level = floor
    height = x[:, list(ANKLES)] @ up - level
    return np.asarray(still, dtype=bool) & (np.abs(height) < FIT_SCALE_M)
