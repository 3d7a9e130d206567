"""Accuracy metrics of a reconstruction against ground truth (issue 2, item 10).

Every function takes plain arrays and returns numbers in the units its name or
docstring states: pixels, millimetres, metres per second squared, or a fraction.

* Joints are in the order of :data:`recon.skeleton.JOINTS`; the root (pelvis) is
  joint 0 unless ``root_index`` says otherwise.
* 3D positions are in metres, in any right-handed frame shared by prediction and
  truth (the eval uses camera coordinates, :mod:`recon.camera`), except where a
  metric aligns them itself.
* A NaN coordinate marks a joint the reconstructor did not give (a frame it could
  not fit); such joints, and the frames they spoil, are left out of the means.
  A metric with nothing left to measure returns NaN.
"""

from __future__ import annotations

import numpy as np

from .skeleton import JOINT_INDEX

FLIP_THRESHOLD_M = 0.05
"""Depth difference (metres) beyond which a child is clearly in front of or behind its parent."""
STANDING_M_S = 0.1
"""An ankle of the truth slower than this (m/s) between two frames stands (:func:`foot_slide`)."""

FLIP_LIMBS: tuple[tuple[str, str], ...] = (
    ("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"),
    ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist"),
    ("l_hip", "l_knee"), ("l_knee", "l_ankle"),
    ("r_hip", "r_knee"), ("r_knee", "r_ankle"),
)
"""(parent, child) pairs checked by :func:`flip_rate`: elbows, wrists, knees, ankles."""


class MetricsError(ValueError):
    """Arrays that cannot be compared; the message names the shapes received."""


def _check_pair(pred: np.ndarray, truth: np.ndarray, dims: int, what: str) -> tuple:
    p, t = np.asarray(pred, dtype=float), np.asarray(truth, dtype=float)
    if p.shape != t.shape or p.ndim != 3 or p.shape[2] != dims:
        raise MetricsError(f"{what}: prediction and truth must both have shape (F, J, {dims}); "
                           f"got {p.shape} and {t.shape}")
    return p, t


def _finite_mean(values: np.ndarray) -> float:
    """Mean of the finite entries, NaN when there are none (and no warning)."""
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    return float(v[ok].mean()) if ok.any() else float("nan")


def residual_2d(points_pred: np.ndarray, points_ref: np.ndarray) -> np.ndarray:
    """Return the 2D distance per frame and joint, shape (F, J), pixels.

    Parameters
    ----------
    points_pred : ndarray, shape (F, J, 2), pixels (x right, y down)
        The reconstruction projected into the image.
    points_ref : ndarray, shape (F, J, 2), pixels
        The reference (in the eval: the noise-free projections of the truth);
        NaN where there is no reference.

    Returns
    -------
    ndarray, shape (F, J), pixels; NaN where either point is missing.
    """
    p, r = _check_pair(points_pred, points_ref, 2, "residual_2d")
    return np.linalg.norm(p - r, axis=2)


def rigid_transform(source: np.ndarray, target: np.ndarray, *,
                    scale: bool = False) -> tuple[np.ndarray, np.ndarray, float]:
    """Return ``(R, t, s)`` minimising ``sum |s R source_i + t - target_i|^2``.

    Kabsch's method (Umeyama's when ``scale``): R is a proper rotation (det +1).

    Parameters
    ----------
    source, target : ndarray, shape (N, 3)
        Corresponding points; rows with a NaN in either are ignored.
    scale : bool
        Also fit a uniform scale ``s`` (otherwise ``s = 1``).

    Returns
    -------
    R : ndarray, shape (3, 3); t : ndarray, shape (3,); s : float
    """
    src, dst = np.asarray(source, dtype=float), np.asarray(target, dtype=float)
    ok = np.isfinite(src).all(axis=1) & np.isfinite(dst).all(axis=1)
    src, dst = src[ok], dst[ok]
    if len(src) == 0:
        return np.eye(3), np.zeros(3), 1.0
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_s, dst - mu_d
    u, sigma, vt = np.linalg.svd(b.T @ a)
    # The sign correction keeps R a rotation, never a reflection.
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    rot = u @ d @ vt
    var = (a ** 2).sum()
    s = float((sigma * np.diag(d)).sum() / var) if scale and var > 0 else 1.0
    return rot, mu_d - s * rot @ mu_s, s


def _root_centred(positions: np.ndarray, root_index: int) -> np.ndarray:
    return positions - positions[:, root_index:root_index + 1]


def mpjpe_per_joint(pred: np.ndarray, truth: np.ndarray, root_index: int = 0) -> np.ndarray:
    """Return the MPJPE errors per frame and joint, shape (F, J), millimetres.

    Both clips are root-centred per frame (the pelvis subtracted), then ONE
    rotation for the whole clip (Kabsch over all frames and joints) turns the
    prediction onto the truth. This forgives an unknown camera orientation but
    not a per-frame error of the body's facing. The root joint's error is 0.

    Parameters
    ----------
    pred, truth : ndarray, shape (F, J, 3), metres
    root_index : int
        The joint subtracted per frame (pelvis).
    """
    p, t = _check_pair(pred, truth, 3, "mpjpe")
    pc, tc = _root_centred(p, root_index), _root_centred(t, root_index)
    rot, _, _ = rigid_transform(pc.reshape(-1, 3), tc.reshape(-1, 3))
    return 1000.0 * np.linalg.norm(pc @ rot.T - tc, axis=2)


def mpjpe(pred: np.ndarray, truth: np.ndarray, root_index: int = 0) -> float:
    """Return the mean per-joint position error, millimetres (see :func:`mpjpe_per_joint`).

    The mean is over all frames and all J joints (the root's zero error included,
    as Human3.6M results are reported).
    """
    return _finite_mean(mpjpe_per_joint(pred, truth, root_index))


def pa_mpjpe_per_joint(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Return errors per frame and joint, shape (F, J), millimetres, after per-frame Procrustes.

    Each predicted frame gets its own rotation, translation and uniform scale
    (Umeyama) onto the true frame: what is left is the error of the posture.

    Parameters
    ----------
    pred, truth : ndarray, shape (F, J, 3), metres
    """
    p, t = _check_pair(pred, truth, 3, "pa_mpjpe")
    out = np.full(p.shape[:2], np.nan)
    for f in range(p.shape[0]):
        rot, trans, s = rigid_transform(p[f], t[f], scale=True)
        out[f] = np.linalg.norm(s * p[f] @ rot.T + trans - t[f], axis=1)
    return 1000.0 * out


def pa_mpjpe(pred: np.ndarray, truth: np.ndarray) -> float:
    """Return the mean per-joint error after per-frame Procrustes alignment, millimetres."""
    return _finite_mean(pa_mpjpe_per_joint(pred, truth))


def root_error(pred_root: np.ndarray, truth_root: np.ndarray) -> float:
    """Return the mean root trajectory error, millimetres, after one rigid alignment.

    One rotation and one translation for the whole clip (Kabsch, no scale) move
    the predicted trajectory onto the true one; the mean distance is reported.
    A depth that drifts or a wrong scale of the trajectory shows up here.

    Parameters
    ----------
    pred_root, truth_root : ndarray, shape (F, 3), metres
    """
    p, t = _check_pair(np.asarray(pred_root)[:, None], np.asarray(truth_root)[:, None], 3,
                       "root_error")
    p, t = p[:, 0], t[:, 0]
    rot, trans, _ = rigid_transform(p, t)
    return _finite_mean(1000.0 * np.linalg.norm(p @ rot.T + trans - t, axis=1))


def foot_slide(pred: np.ndarray, truth: np.ndarray, fps: float,
               standing_m_s: float = STANDING_M_S) -> tuple[float, float]:
    """Return how fast the standing feet slide: the median speed (m/s) of the predicted
    ankles, and of the truth's, over the steps between frames in which the truth's ankle
    moves slower than ``standing_m_s`` (foot skating, which animators see at once).

    Parameters
    ----------
    pred, truth : ndarray, shape (F, 17, 3), metres, the same coordinates
    fps : float, frames per second

    Returns
    -------
    (float, float), m/s; NaN where the truth never stands
    """
    p, t = _check_pair(pred, truth, 3, "foot_slide")
    if not fps > 0:
        raise MetricsError(f"foot_slide: fps must be positive, got {fps}")
    ankles = [JOINT_INDEX["l_ankle"], JOINT_INDEX["r_ankle"]]
    speed_t = np.linalg.norm(np.diff(t[:, ankles], axis=0), axis=2) * fps
    speed_p = np.linalg.norm(np.diff(p[:, ankles], axis=0), axis=2) * fps
    with np.errstate(invalid="ignore"):
        standing = (speed_t < standing_m_s) & np.isfinite(speed_p)
    if not standing.any():
        return float("nan"), float("nan")
    return float(np.median(speed_p[standing])), float(np.median(speed_t[standing]))


def jitter(positions: np.ndarray, fps: float) -> float:
    """Return the mean acceleration magnitude of the joints, metres per second squared.

    Acceleration by the central second difference ``(x[f+1] - 2 x[f] + x[f-1]) fps^2``,
    its norm averaged over frames 1..F-2 and all joints. Compare it with the
    truth's own value: real motion accelerates too.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3), metres
    fps : float, frames per second
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 3 or p.shape[2] != 3:
        raise MetricsError(f"jitter: positions must have shape (F, J, 3), got {p.shape}")
    if not fps > 0:
        raise MetricsError(f"jitter: fps must be positive, got {fps}")
    if p.shape[0] < 3:
        return float("nan")
    acc = (p[2:] - 2.0 * p[1:-1] + p[:-2]) * fps ** 2
    return _finite_mean(np.linalg.norm(acc, axis=2))


def limb_depth_flips(pred: np.ndarray, truth: np.ndarray,
                     depth_axis: np.ndarray = (0.0, 0.0, 1.0),
                     threshold_m: float = FLIP_THRESHOLD_M) -> np.ndarray:
    """Return which limbs are flipped in depth, boolean (F, 8), limbs as in :data:`FLIP_LIMBS`.

    For each (parent, child) limb and frame, ``d = (child - parent) . depth_axis``
    in the prediction and in the truth. The limb is flipped when the two ``d``
    have opposite signs and both exceed ``threshold_m`` in magnitude: the truth
    puts the child clearly in front of its parent and the prediction clearly
    behind it, or the reverse. No alignment is applied: prediction and truth must
    be in the same camera coordinates (z forward, the default ``depth_axis``).
    Limbs with a NaN are not flipped.

    Parameters
    ----------
    pred, truth : ndarray, shape (F, 17, 3), metres, camera coordinates
    depth_axis : array-like, shape (3,), the viewing direction in those coordinates
    threshold_m : float, metres
    """
    p, t = _check_pair(pred, truth, 3, "flip_rate")
    axis = np.asarray(depth_axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    parents = [JOINT_INDEX[a] for a, _ in FLIP_LIMBS]
    children = [JOINT_INDEX[b] for _, b in FLIP_LIMBS]
    with np.errstate(invalid="ignore"):
        dp = (p[:, children] - p[:, parents]) @ axis
        dt = (t[:, children] - t[:, parents]) @ axis
        clear = (np.abs(dp) > threshold_m) & (np.abs(dt) > threshold_m)
        return clear & (np.sign(dp) != np.sign(dt))


def flip_rate(pred: np.ndarray, truth: np.ndarray,
              depth_axis: np.ndarray = (0.0, 0.0, 1.0),
              threshold_m: float = FLIP_THRESHOLD_M) -> float:
    """Return the fraction of frames in which at least one limb is flipped in depth.

    A frame counts as flipped when any elbow, wrist, knee or ankle is on the wrong
    side in depth of its parent, as :func:`limb_depth_flips` defines it. The
    fraction is over the frames whose prediction is complete (no NaN).

    Parameters
    ----------
    pred, truth : ndarray, shape (F, 17, 3), metres, camera coordinates
    depth_axis : array-like, shape (3,)
    threshold_m : float, metres (5 cm)

    Returns
    -------
    float in [0, 1]
    """
    flips = limb_depth_flips(pred, truth, depth_axis, threshold_m)
    complete = np.isfinite(np.asarray(pred, dtype=float)).all(axis=(1, 2))
    if not complete.any():
        return float("nan")
    return float(flips[complete].any(axis=1).mean())


def summarize(positions_pred: np.ndarray, positions_truth: np.ndarray, fps: float, *,
              points_pred: np.ndarray | None = None, points_ref: np.ndarray | None = None,
              root_index: int = 0) -> dict[str, float]:
    """Return every metric of one clip as a flat dict of floats.

    Parameters
    ----------
    positions_pred, positions_truth : ndarray, shape (F, 17, 3), metres, camera coordinates
    fps : float
    points_pred, points_ref : ndarray, shape (F, 17, 2), pixels, optional
        The reconstruction's projection and the reference for the 2D residual;
        without them the residual keys are NaN.
    root_index : int

    Returns
    -------
    dict with keys ``residual_2d_mean_px``, ``residual_2d_max_px``, ``mpjpe_mm``,
    ``pa_mpjpe_mm``, ``root_error_mm``, ``jitter_m_s2``, ``jitter_truth_m_s2``,
    ``jitter_ratio`` (prediction over truth), ``flip_rate`` (fraction), ``foot_slide_m_s``
    and ``foot_slide_truth_m_s`` (:func:`foot_slide`) and ``frames``.
    """
    res = np.full((1, 1), np.nan)
    if points_pred is not None and points_ref is not None:
        res = residual_2d(points_pred, points_ref)
    finite = np.isfinite(res)
    jit, jit_truth = jitter(positions_pred, fps), jitter(positions_truth, fps)
    slide, slide_truth = foot_slide(positions_pred, positions_truth, fps)
    return {
        "frames": float(np.asarray(positions_pred).shape[0]),
        "residual_2d_mean_px": _finite_mean(res),
        "residual_2d_max_px": float(res[finite].max()) if finite.any() else float("nan"),
        "mpjpe_mm": mpjpe(positions_pred, positions_truth, root_index),
        "pa_mpjpe_mm": pa_mpjpe(positions_pred, positions_truth),
        "root_error_mm": root_error(np.asarray(positions_pred)[:, root_index],
                                    np.asarray(positions_truth)[:, root_index]),
        "jitter_m_s2": jit,
        "jitter_truth_m_s2": jit_truth,
        "jitter_ratio": jit / jit_truth if jit_truth > 0 else float("nan"),
        "flip_rate": flip_rate(positions_pred, positions_truth),
        "foot_slide_m_s": slide,
        "foot_slide_truth_m_s": slide_truth,
    }
