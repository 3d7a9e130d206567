"""Two refined clips, one path: each frame takes the clip whose labels fit better ("mtp+").

Where the labels cannot tell two states apart to first order (a torso turned ``a`` or
``-a`` out of the image plane, an upper body twisted either way), the whole-clip
refinement keeps whichever the per-frame solve took: it is a local search. Refined
alike from the other state, a wrong stretch fits its labels worse, to second order
(perspective, and where the limbs then must go). :func:`choose_better_fit` picks, frame
by frame, the better fit, changing between the clips where they meet
(:mod:`recon.mtp.twist`, :mod:`recon.mtp.facing`); the posture counts too: a mirrored torso
can fit its labels about as well while its limbs bend as no one's do
(:func:`recon.mtp.branches.frame_posture_costs`, :data:`W_POSTURE_PRIOR`,
:data:`W_POSTURE_LIMITS`).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from .branches import FIXED, frame_posture_costs, viterbi

APART_M = 0.05          # a change of clip that moves the compared joints this far costs W_SWITCH
W_OTHER = 2.0           # px^2 per frame: the other clip costs this more than the kept one
W_SWITCH = 1.0          # px^2 per APART_M^2 that the compared joints jump at a change of clip
                        # (benchmarks/twist_clips.py, true / auto-init: 1 31.2 / 88.7 mm, 3 30.8 /
                        # 92.1, 10 43.2 / 92.1; without the choice 44.4 / 92.1)
W_POSTURE_PRIOR = 0.2   # px^2 per frame per unit of the limbs' negative log density under the
                        # pose prior (eighth session of 2026-12-25, eval --all-shared --modes
                        # mtp+ --inits true, seeds 0-2 / 3-5: without 37.5 / 37.0 mm, flips 16.4
                        # / 15.2 %; 0.2 37.1 / 36.8, 15.6 / 14.9 %; 0.5 37.3 / -; 1.0 37.1 / -,
                        # each with W_POSTURE_LIMITS 20 times it; with the swing's trial from
                        # auto-init too, seeds 0-2 true / auto: 0.1 37.2 / 51.7, 0.2 37.1 / 51.2,
                        # 0.5 37.3 / 51.2)
W_POSTURE_LIMITS = 4.0  # px^2 per frame per unit of the limbs' joint-limit penalty


def label_cost(x: np.ndarray, points: np.ndarray, seen: np.ndarray, camera: Camera) -> np.ndarray:
    """Return each frame's squared label residual (F,) px^2 of positions x (F, 17, 3)."""
    err = np.sum((camera.project(x) - np.nan_to_num(points)) ** 2, axis=-1)
    return np.sum(np.where(seen, err, 0.0), axis=1)


def _posture(x: np.ndarray) -> np.ndarray:
    """Return each frame's posture cost (F,) px^2 of positions x (F, 17, 3)."""
    prior, limits = frame_posture_costs(x)
    return np.nan_to_num(W_POSTURE_PRIOR * prior + W_POSTURE_LIMITS * limits)


def choose_better_fit(kept: np.ndarray, other: np.ndarray, points: np.ndarray,
                      seen: np.ndarray, camera: Camera, joints: tuple[int, ...], anchor: int,
                      hold_first: bool = True, extra: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Return positions (F, 17, 3) taking ``other`` where it fits the labels better, and
    which frames (F,) took it.

    Two states per frame, by a first-order :func:`recon.mtp.branches.viterbi`: each costs
    its squared label residual (:func:`label_cost`, px^2), its posture (:data:`W_POSTURE_PRIOR`
    and :data:`W_POSTURE_LIMITS` times :func:`recon.mtp.branches.frame_posture_costs`; 0 in a
    frame with a NaN joint) and ``extra`` (F, 2), ``other`` :data:`W_OTHER` more; a change of
    state between frames costs :data:`W_SWITCH` per :data:`APART_M` squared that the two
    clips' ``joints`` (from ``anchor``) lie apart there, so the path changes where they meet.
    With ``hold_first`` frame 0 keeps ``kept`` (an operator's frame 0).

    Parameters
    ----------
    kept, other : ndarray (F, 17, 3), two refined clips, camera coordinates, metres
    points : ndarray (F, 17, 2), labels, px
    seen : ndarray (F, 17), bool
    camera : Camera, the reconstructor's camera (identity pose)
    joints, anchor : the joints whose jump a change costs, measured from joint ``anchor``
    """
    rel = lambda x: x[:, list(joints)] - x[:, anchor, None]
    apart = np.sum((rel(kept) - rel(other)) ** 2, axis=(-1, -2)) / APART_M ** 2     # (F,)
    unary = np.stack([label_cost(kept, points, seen, camera) + _posture(kept),
                      label_cost(other, points, seen, camera) + _posture(other) + W_OTHER],
                     axis=1)
    if extra is not None:
        unary += extra
    if hold_first:
        unary[0, 1] += FIXED
    switch = W_SWITCH * np.maximum(apart[1:], apart[:-1])
    step = np.zeros((max(len(kept) - 1, 0), 2, 2))
    step[:, 0, 1] = step[:, 1, 0] = switch
    took = viterbi(unary, step) == 1 if len(kept) > 1 else np.zeros(len(kept), dtype=bool)
    out = np.array(kept, dtype=float)
    out[took] = other[took]
    return out, took
