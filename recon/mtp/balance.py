"""Which way is up, from balance: a person's centre of mass stands over their feet.

Where the standing feet do not spread in depth the floor they keep to does not tell the
camera's tilt (:func:`recon.reconstruct.estimate_tilt`). Balance does: standing, squatting,
stretching or jumping on the spot, the body's centre of mass stays over the middle of the
feet on average, a little ahead of the ankle joints, whatever the trunk does. The median
direction from the ankles to the centre of mass is "up", over the frames where the
subject stands on its feet (kneeling or sitting, the weight is elsewhere; with too few
such frames balance does not tell). The trunk's own direction is not: it leans forward in
a squat, back in jumping jacks.

Measured on the shared mocap under issue 3's conditions (mtp+ with the true first frame,
cameras 0-25 degrees above, azimuths -60 to 150; the clips whose feet do not spread 1 m in
depth, 33 runs, ``benchmarks/world_level.py``): the tilt is 2.7 degrees off the truth's (root
mean square, 6.5 at most) against 5.1 (13.6 at most) from the median pelvis-to-neck
direction (2.5 with every frame counted, but a kneeling subject then tilted 37 degrees);
on the truth itself the centre of mass stands 5-12 cm ahead of the ankle joints, 2 cm on
Meta's zombie walk.
"""

from __future__ import annotations

import numpy as np

from ..skeleton import JOINT_INDEX as JI
from .branches import body_axes

SEGMENT_MASSES = (("pelvis", "waist", 0.142), ("waist", "chest", 0.139),
                  ("chest", "neck", 0.216), ("neck", "head", 0.081),
                  ("l_shoulder", "l_elbow", 0.028), ("r_shoulder", "r_elbow", 0.028),
                  ("l_elbow", "l_wrist", 0.022), ("r_elbow", "r_wrist", 0.022),
                  ("l_hip", "l_knee", 0.100), ("r_hip", "r_knee", 0.100),
                  ("l_knee", "l_ankle", 0.061), ("r_knee", "r_ankle", 0.061))
"""Each segment's share of the body's mass, put at the segment's midpoint: pelvis, abdomen,
thorax, head and neck, upper arms, forearms with hands, thighs, legs with feet (Winter,
"Biomechanics and Motor Control of Human Movement", Table 4.1)."""
COM_AHEAD = 0.09
"""How far ahead of the ankle joints the centre of mass stands, as a share of the leg (hip
to knee to ankle): over the middle of the feet (the shared mocap: 5-12 cm on legs of
0.75-0.85 m; 0.06, 0.08 and 0.10 of a 0.8 m leg measured 2.5, 2.6 and 3.1 degrees)."""
STANDING_SHARE = 0.8
"""Frames count where the pelvis stands at least this share of a leg above the feet."""
MIN_FRAMES = 5
"""Fewer such frames: balance does not tell (a subject kneeling or sitting throughout)."""


def centre_of_mass(positions: np.ndarray) -> np.ndarray:
    """Return the body's centre of mass (F, 3), metres, from joint positions (F, 17, 3)."""
    x = np.asarray(positions, float)
    total = sum(share for _, _, share in SEGMENT_MASSES)
    return sum(share * 0.5 * (x[:, JI[a]] + x[:, JI[b]])
               for a, b, share in SEGMENT_MASSES) / total


def balance_up(positions: np.ndarray, still: np.ndarray | None = None) -> np.ndarray | None:
    """Return the unit "up" (3,) that puts the centre of mass over the feet, or None.

    Parameters
    ----------
    positions : ndarray (F, 17, 3), metres, any coordinates (camera coordinates here)
    still : ndarray (F, 2), bool, or None: the standing ankles (left, right,
        :func:`recon.mtp.floor.standing`); in a frame where some stand, the weight is on
        them, otherwise on both feet alike

    None when fewer than :data:`MIN_FRAMES` frames give a direction while the subject
    stands (NaN positions, a body without hips, a subject kneeling or sitting).
    """
    x = np.asarray(positions, float)
    ankles = x[:, [JI["l_ankle"], JI["r_ankle"]]]
    weight = np.ones(ankles.shape[:2]) if still is None else np.asarray(still, float).copy()
    weight[weight.sum(axis=1) == 0] = 1.0
    base = np.einsum("fa,fak->fk", weight, ankles) / weight.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        _, _, forward = body_axes(x, "leg")
        leg = (np.linalg.norm(x[:, JI["l_knee"]] - x[:, JI["l_hip"]], axis=1)       # the left
               + np.linalg.norm(x[:, JI["l_ankle"]] - x[:, JI["l_knee"]], axis=1))
        known = leg[np.isfinite(leg)]
        length = float(np.median(known)) if known.size else 0.0
        up = centre_of_mass(x) - (base + COM_AHEAD * length * forward)
        up /= np.linalg.norm(up, axis=1, keepdims=True)
        # standing on the feet: legs nearly straight under the pelvis (not kneeling,
        # sitting, or at the bottom of a squat, where the weight is elsewhere)
        standing = np.linalg.norm(x[:, 0] - base, axis=1) >= STANDING_SHARE * length
    good = np.isfinite(up).all(axis=1) & standing
    if good.sum() < MIN_FRAMES:
        return None
    median = np.median(up[good], axis=0)
    return median / np.linalg.norm(median)
