"""The pelvis depth of every frame from the image lengths of the long rigid distances ("mtp+").

The per-frame solve loses depth towards the camera. A body placed too near fits its
labels by tilting its bones in depth; one placed too far cannot reach them, and
Eqs. 8-9 bring it nearer. So errors that bring it nearer mostly stay and the others do not
(a body whose K-1 posture lies flatter than its labels is put too far, below):
under issue 3's conditions the clips of ``../shared/mocap`` come out of the solve at
0.94-1.01 of their depth, 0.972 the median over clips (``benchmarks/flip_diagnosis.py``,
the ``solve`` row's depth), and the whole-clip refinement, started there, keeps the bones
tilted.

Here each rigid distance of :data:`MIN_LENGTH_M` or more (the bones, the pelvis and
chest's rigid pairs) votes for the frame's depth. Its image length is its length at
that depth times the cosine of its tilt out of the image plane, plus the label noise.
The tilt's prior is that of a direction uniform over the sphere, which puts much of
its weight near the image plane (a fifth of directions are within 11 degrees of it).
The log likelihoods of a grid of depth scales, summed over the distances, give each
frame's evidence, and a Viterbi path over the frames keeps the scale smooth.

:func:`moved_in_depth` puts the refinement's start :data:`START_FARTHER` farther than the
scales say: the likelihood's own error is nearer (the noise over a bone's length), and a
start a little too far has its bones in the image plane, from where the refinement tilts
them only as far as the labels ask; one too near keeps them tilted, on whichever side.

Measured (``monocap eval --all-shared --seeds 3``, mtp+ with the true first frame):
MPJPE 64.4 to 54.5 mm, flips 43.4 to 39.7 %, root 191 to 151 mm; auto-init 109.6 to 106.8 mm
(the scales then only moved the body farther; see :data:`START_FARTHER`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from ..camera import Camera
from ..skeleton import Skeleton
from .branches import seen_labels, smoothed_labels, viterbi
from .compiled_paths import add_depth_votes
from .positions import rigid_pairs

MIN_LENGTH_M = 0.15
LABEL_SMOOTHING = 1.5   # std (frames) of the Gaussian over frames applied to the labels
NOISE_PX = 2.5          # the std of a label (px, each axis) as assumed: above the 1 px of the
                        # eval, which the likelihood takes too literally (1.0, 1.5, 2.5 measured)
SCALES = np.exp(np.arange(np.log(0.75), np.log(1.34), 0.0075))
SCALE_STEP = 1000.0     # Viterbi cost of a change of log scale between frames, squared
_TABLE_STEP = 0.25      # grid of the likelihood table, in noise stds
_TABLE_MAX = 80.0       # 280 px at the assumed noise: a 0.45 m bone 1.1 m from a 640 px camera
_TILTS = 64
START_FARTHER = 1.035   # the refinement starts this much farther than the scales say. Over the
                        # 9 shared clips (eval seed 0, 1 px noise) the scales put the body a
                        # median 1.9 % nearer than the truth. With the scales only ever moving
                        # the body farther (before 2026-12-24, ninth session), eval --all-shared
                        # --seeds 3 gave seeds 0-2 / 3-5 40.0 / 40.6 mm and 18.6 / 20.0 % flips;
                        # without that rule 1.0 / 1.018 / 1.025 / 1.035 / 1.045 / 1.05 / 1.07
                        # gave 41.8 / 38.2 / 38.3 / 38.1 / 38.8 / 38.9 / 41.7 mm at seeds 0-2
                        # (and 43.5 / 39.2 / 38.5 / 38.0 / 38.9 / 39.5 / 41.0 at 3-5; 1.0,
                        # 1.018, 1.05 and 1.07 with the Viterbi's smoothness on the depth
                        # instead of the scale, which at 1.035 gave 37.8 / 38.3 mm but on the
                        # 12 azimuths' auto-init 81.1 against 78.2)


@lru_cache(maxsize=1)
def _table() -> np.ndarray:
    """Return log p(l | u) on a grid (n, n): an image length l given the frontal length u.

    Both in units of the noise std; the tilt integrated out under the uniform prior.
    """
    grid = np.arange(0.0, _TABLE_MAX + _TABLE_STEP, _TABLE_STEP)
    theta = (np.arange(_TILTS) + 0.5) * (np.pi / 2) / _TILTS
    cosine = np.cos(theta)
    weight = cosine / cosine.sum() / np.sqrt(2.0 * np.pi)   # uniform over the sphere; N(0, 1)
    out = np.empty((grid.size, grid.size))
    for i, u in enumerate(grid):
        d = grid[:, None] - u * cosine[None]
        out[:, i] = np.log(np.exp(-0.5 * d * d) @ weight + 1e-300)
    return out


def _lookup(table: np.ndarray, l: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Return the table's value at (l, u) (noise stds), bilinear; clipped to the grid.

    The reference of :func:`recon.mtp.compiled_paths.add_depth_votes`, which
    :func:`depth_scales` uses.
    """
    top = table.shape[0] - 1.001
    a = np.clip(l / _TABLE_STEP, 0.0, top)
    b = np.clip(u / _TABLE_STEP, 0.0, top)
    i, j = a.astype(int), b.astype(int)
    fa, fb = a - i, b - j
    return ((1 - fa) * (1 - fb) * table[i, j] + fa * (1 - fb) * table[i + 1, j]
            + (1 - fa) * fb * table[i, j + 1] + fa * fb * table[i + 1, j + 1])


def moved_in_depth(positions: np.ndarray, points: np.ndarray, confidence: np.ndarray,
                   camera: Camera, skeleton: Skeleton) -> np.ndarray:
    """Return ``positions`` (F, 17, 3) moved along the camera's rays by :func:`depth_scales`,
    and :data:`START_FARTHER` farther."""
    x = np.asarray(positions, float)
    scales = START_FARTHER * depth_scales(x, points, confidence, camera, skeleton)
    return x * scales[:, None, None]


def depth_scales(positions: np.ndarray, points: np.ndarray, confidence: np.ndarray,
                 camera: Camera, skeleton: Skeleton) -> np.ndarray:
    """Return per frame (F,) the factor by which the labels put the body farther than ``positions``.

    Parameters
    ----------
    positions : ndarray (F, 17, 3), camera coordinates, metres (the per-frame solve's)
    points : ndarray (F, 17, 2), labels, px; NaN where missing
    confidence : ndarray (F, 17), 0 where missing
    camera : Camera, the reconstructor's
    skeleton : Skeleton, its bone lengths and rigid pelvis and chest

    Returns
    -------
    ndarray (F,): 1 where no rigid distance is seen in any frame. Multiplying a frame's
    positions by it (about the camera centre) keeps their projections.
    """
    x = np.asarray(positions, float)
    pairs, lengths = rigid_pairs(skeleton)
    keep = lengths >= MIN_LENGTH_M
    pairs, lengths = pairs[keep], lengths[keep]
    seen = seen_labels(points, confidence)
    smooth = smoothed_labels(points, seen, LABEL_SMOOTHING)
    a, b = pairs[:, 0], pairs[:, 1]
    image = np.linalg.norm(smooth[:, b] - smooth[:, a], axis=-1)             # (F, P) px
    both = seen[:, a] & seen[:, b] & np.isfinite(image)
    if not both.any():
        return np.ones(len(x))
    mid = 0.5 * (x[:, a, 2] + x[:, b, 2])
    frontal = camera.focal_px * lengths[None] / np.maximum(mid, 1e-3)        # (F, P) px
    f, p = np.nonzero(both)
    image, frontal = image[f, p], frontal[f, p]
    # a length's noise: two labels along its axis; wider for lengths past the table
    sigma = np.maximum(np.sqrt(2.0) * NOISE_PX,
                       np.maximum(image, frontal / SCALES[0]) / (_TABLE_MAX - 1.0))
    # a farther body (scale s) has its frontal lengths divided by s
    evidence = np.zeros((len(x), len(SCALES)))
    add_depth_votes(_table(), _TABLE_STEP, f, image / sigma, frontal / sigma, SCALES, evidence)
    # Nearer too: the solve does place a body too far where the K-1 posture's bones lie
    # flatter than the labels' (the walk sample's video: up to 11 % in frames 73-76, after
    # its pelvis and hips were hidden for ten frames).
    log_s = np.log(SCALES)
    step = SCALE_STEP * (log_s[:, None] - log_s[None, :]) ** 2
    path = viterbi(-evidence, np.broadcast_to(step, (max(len(x) - 1, 0),) + step.shape))
    return SCALES[path]
