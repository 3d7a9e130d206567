"""The trunk's twist over the whole clip ("mtp+"): which way the shoulders turn against the hips.

A shoulder line turned ``a`` out of the image plane and one turned ``-a`` project alike
to first order, so when a trunk that twists from side to side (side twists) passes
through the image plane, the per-frame solve may take the other way and keep it: the
shoulders twisted 45 degrees one way where the truth twists them 45 degrees the other,
150 mm per joint over those frames (``benchmarks/twist_clips.py``). The whole-clip
refinement cannot leave such a state: it is a local minimum.

The labels do tell, to second order (perspective, and where the arms then must go): a
mirrored stretch, refined as far as the solve's own, fits its labels worse. So where the
refined clip twists (:data:`TWIST_TRY_DEG` over at least :data:`TWIST_TRY_S`), the upper
body is mirrored about the spine (:func:`mirrored_upper`), both clips are refined alike,
and each frame takes the one whose labels fit better, changing where the two meet
(:func:`choose_twist`, :mod:`recon.mtp.better_fit`).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..kinematics import unit_vectors
from ..skeleton import JOINT_INDEX as JI
from .better_fit import choose_better_fit
from .facing import angle_about, mirrored_about

UPPER = tuple(JI[n] for n in ("neck", "head", "l_shoulder", "l_elbow", "l_wrist",
                              "r_shoulder", "r_elbow", "r_wrist"))
ARM_JOINTS = tuple(JI[n] for n in ("l_elbow", "l_wrist", "r_elbow", "r_wrist"))
SHOULDERS = (JI["l_shoulder"], JI["r_shoulder"])
HIPS = (JI["l_hip"], JI["r_hip"])
TWIST_TRY_DEG = 20.0    # the refined clip twists this much ...
TWIST_TRY_S = 0.5       # ... for this long (s, in all) ...
TWIST_TRY_SHARE = 0.25  # ... and in this share of the frames before the mirrored twist is tried
                        # (tried on every clip that twists 20 degrees for 0.5 s, it took the
                        # walks' mirrored trunks on video: the 15 videos 39.9 to 41.1 mm; no
                        # shared clip nor video reaches this share)
TWIST_LIMIT_DEG = 60.0  # the waist's and chest's twist limits together (recon.skeleton) ...
LIMIT_STEP_DEG = 10.0   # ... past which each such step costs W_LIMIT px^2, squared
W_LIMIT = 100.0         # (without the limit an auto-init lost at azimuth 120 took a trunk
                        # turned round on its hips: 157 to 219 mm; the other twist taken only
                        # where its labels fit 20 % better instead: twist_clips.py true 43.4
                        # mm against 31.2)


def twist_angles(x: np.ndarray) -> np.ndarray:
    """Return the shoulder line's turn against the hip line's about the camera's vertical
    (F,) degrees, in (-180, 180], of positions x (F, 17, 3)."""
    s = x[:, SHOULDERS[0]] - x[:, SHOULDERS[1]]
    h = x[:, HIPS[0]] - x[:, HIPS[1]]
    angle = np.degrees(np.arctan2(s[:, 2], s[:, 0]) - np.arctan2(h[:, 2], h[:, 0]))
    return (angle + 180.0) % 360.0 - 180.0


def twists(x: np.ndarray, fps: float) -> bool:
    """Return whether positions x (F, 17, 3) twist enough to try the mirrored twist: past
    :data:`TWIST_TRY_DEG` in :data:`TWIST_TRY_SHARE` of the frames, and :data:`TWIST_TRY_S`."""
    wide = int(np.sum(np.abs(twist_angles(x)) > TWIST_TRY_DEG))
    return wide >= max(1, round(TWIST_TRY_S * fps), TWIST_TRY_SHARE * len(x))


def mirrored_upper(x: np.ndarray, rays: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Return positions (F, 17, 3) with the upper body turned the other way out of the image.

    The neck, head, shoulders and arms turn about the spine (waist to neck) through the
    chest by ``-2a``, ``a`` the shoulder line's angle out of the image plane about it, so
    that the shoulders keep their places across the image; every seen arm joint is then
    put on its label's ray at the same distance along it.

    Parameters
    ----------
    x : ndarray (F, 17, 3), camera coordinates, metres
    rays : ndarray (F, 17, 3), unit rays through the labels
    seen : ndarray (F, 17), bool
    """
    spine = unit_vectors(x[:, JI["neck"]] - x[:, JI["waist"]])
    angle = angle_about(spine, x[:, SHOULDERS[0]] - x[:, SHOULDERS[1]])
    return mirrored_about(x, spine, angle, JI["chest"], UPPER, ARM_JOINTS, rays, seen)


def choose_twist(kept: np.ndarray, other: np.ndarray, points: np.ndarray, seen: np.ndarray,
                 camera: Camera, hold_first: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Return positions (F, 17, 3) taking ``other`` where it fits the labels better, and
    which frames (F,) took it (:func:`recon.mtp.better_fit.choose_better_fit`, a change
    costing the shoulders' jump from the chest), a twist past :data:`TWIST_LIMIT_DEG`
    costing :data:`W_LIMIT` per :data:`LIMIT_STEP_DEG` squared (the upper body turned
    round on the hips). The parameters are choose_better_fit's: kept, other (F, 17, 3)
    two refined clips in camera coordinates, m; points (F, 17, 2) px; seen (F, 17).
    """
    excess = [np.maximum(np.abs(twist_angles(x)) - TWIST_LIMIT_DEG, 0.0) / LIMIT_STEP_DEG
              for x in (kept, other)]
    extra = W_LIMIT * np.stack(excess, axis=1) ** 2
    return choose_better_fit(kept, other, points, seen, camera, SHOULDERS, JI["chest"],
                             hold_first, extra)
