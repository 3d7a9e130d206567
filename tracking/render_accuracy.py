"""How well tracks match a rendered video's truth: label error, swaps, gap fills, false hits.

All arrays are in the canonical 17-joint order; pixels from the top-left, x right, y
down. The truth is every joint's projection ``true_points`` (F, J, 2) and how much of its
label the camera saw (``visible_fraction`` (F, J) in [0, 1], the renderer's; a label
counts as visible from half, as in :mod:`tracking.render`). The tracks are ``points``
(F, J, 2), NaN where missing, and ``confidence`` (F, J): 1 for a detection, between 0
and 1 for a filled gap, 0 for missing (see the tracks file in :mod:`recon.tracks`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

FILL_TOLERANCE_PX = 3.0
"""A filled or reported position this close to the truth counts as right."""
VISIBLE_FRACTION = 0.5
"""A label counts as visible when at least this share of it is seen (as the renderer)."""
WHOLE_FRACTION = 0.95
"""A label seen at least this much counts as seen whole."""
STRAY_PX = 10.0
"""A detection farther than this from every joint's truth is a false detection."""


@dataclass(frozen=True)
class TrackAccuracy:
    """Accuracy of one clip's tracks.

    Attributes
    ----------
    visible_label_frames : int, label-frames whose label the renderer shows
    detected_share : float, share of those the tracker detected (confidence 1)
    mean_error_px, max_error_px : float, label error on visible, detected labels
    mean_error_whole_px : float, the same on labels seen whole (at least 95 %): the
        error without the pull of a partial cover
    swap_events : int, identity swaps: runs of frames in which a detection lies nearer
        the truth of another joint *of its colour* than its own (and more than the fill
        tolerance from its own); an exchange of two labels over a run of frames is one
        event
    neighbour_pulls : int, the same runs towards a joint of another colour: the tracker
        never gives a joint a blob of another colour, so these are centroids pulled
        off by an overlapping or partly hidden label a few pixels away (their error
        counts in the label error), not identities taken
    occluded_label_frames : int, label-frames in the image whose label is hidden
    filled_within_tol_share : float, share of those with a position within 3 px
    short_gap_label_frames, short_gap_filled_share : int, float: the same, counting
        only occlusions of at most ``max_gap`` frames (the ones a tracker may fill)
    partly_seen_label_frames : int, occluded label-frames of which some part (under
        half) shows: a detection there is pulled off the centre
    long_gap_label_frames : int, occluded label-frames wholly hidden in longer gaps
    false_detections : int, label-frames reported (confidence > 0) where none of the
        label was seen and the position is more than 3 px off, plus detections more
        than 10 px from every joint's truth (a partly seen label, under half, pulls a
        detection off its centre: that counts against the fill share, not here)
    """

    visible_label_frames: int
    detected_share: float
    mean_error_px: float
    max_error_px: float
    mean_error_whole_px: float
    swap_events: int
    neighbour_pulls: int
    occluded_label_frames: int
    filled_within_tol_share: float
    short_gap_label_frames: int
    short_gap_filled_share: float
    partly_seen_label_frames: int
    long_gap_label_frames: int
    false_detections: int

    def as_dict(self) -> dict:
        """Return the figures as a plain dict (for JSON or a table)."""
        return asdict(self)


def _runs_started(mask: np.ndarray) -> int:
    """Return how many runs of True there are along axis 0 of ``mask`` (F, J), summed."""
    padded = np.vstack([np.zeros((1, mask.shape[1]), bool), mask])
    return int(np.count_nonzero(padded[1:] & ~padded[:-1]))


def swapped_pairs(points: np.ndarray, detected: np.ndarray, true_points: np.ndarray,
                  tolerance_px: float = FILL_TOLERANCE_PX) -> np.ndarray:
    """Return a mask (F, J, J): joint j's detection lies nearer joint k's truth than its
    own (by more than ``tolerance_px`` from its own), symmetrised so that an exchange of
    two labels marks one unordered pair (j < k)."""
    n_joints = points.shape[1]
    dist = np.linalg.norm(points[:, :, None, :] - true_points[:, None, :, :], axis=-1)
    own = np.einsum("fjj->fj", dist)
    others = np.where(np.eye(n_joints, dtype=bool), np.inf, np.nan_to_num(dist, nan=np.inf))
    partner = others.argmin(axis=2)
    with np.errstate(invalid="ignore"):
        is_swap = detected & (others.min(axis=2) < own) & (own > tolerance_px)
    pairs = np.zeros((points.shape[0], n_joints, n_joints), bool)
    f, j = np.nonzero(is_swap)
    k = partner[f, j]
    pairs[f, np.minimum(j, k), np.maximum(j, k)] = True
    return pairs


def short_gap_mask(hidden: np.ndarray, max_gap: int) -> np.ndarray:
    """Return a mask (F, J): hidden label-frames in runs of at most ``max_gap`` frames
    that have a visible frame on both sides (gaps a tracker can bridge)."""
    out = np.zeros_like(hidden)
    n_frames = hidden.shape[0]
    for j in range(hidden.shape[1]):
        f = 0
        while f < n_frames:
            if not hidden[f, j]:
                f += 1
                continue
            end = f
            while end < n_frames and hidden[end, j]:
                end += 1
            if f > 0 and end < n_frames and end - f <= max_gap:
                out[f:end, j] = True
            f = end
    return out


def same_label_pairs(joint_label: np.ndarray | None, n_joints: int) -> np.ndarray:
    """Return (J, J) bool: the joints wear one colour (``joint_label`` (J,) label index per
    joint; None: every joint counts as one colour)."""
    if joint_label is None:
        return np.ones((n_joints, n_joints), bool)
    label = np.asarray(joint_label)
    return label[:, None] == label[None, :]


def track_accuracy(points: np.ndarray, confidence: np.ndarray, true_points: np.ndarray,
                   visible_fraction: np.ndarray, width: int = 640, height: int = 480,
                   max_gap: int = 10, joint_label: np.ndarray | None = None) -> TrackAccuracy:
    """Return the accuracy of tracks against a rendered video's truth.

    Parameters
    ----------
    points : ndarray, shape (F, J, 2), pixels; NaN where missing
    confidence : ndarray, shape (F, J), in [0, 1]
    true_points : ndarray, shape (F, J, 2), pixels: every joint's projection
    visible_fraction : ndarray, shape (F, J), in [0, 1] (or bool): share of the label seen
    width, height : int, image size (hidden labels outside it are not counted as occluded)
    max_gap : int, longest occlusion (frames) counted among the short gaps
    joint_label : ndarray, shape (J,), int, optional: each joint's colour label (the
        marker set's ``joint_label_index`` in this order), which tells identity swaps
        from neighbour pulls; without it every pair counts as a swap
    """
    pts, conf = np.asarray(points, float), np.asarray(confidence, float)
    truth, seen = np.asarray(true_points, float), np.asarray(visible_fraction, float)
    vis = seen >= VISIBLE_FRACTION
    if not (pts.shape == truth.shape and conf.shape == vis.shape == pts.shape[:2]):
        raise ValueError(f"tracks {pts.shape}/{conf.shape} and truth {truth.shape}/"
                         f"{vis.shape} differ in shape; track the same clip the truth is of")
    detected = (conf >= 1.0) & np.isfinite(pts).all(axis=2)
    reported = (conf > 0) & np.isfinite(pts).all(axis=2)
    error = np.linalg.norm(pts - truth, axis=2)
    hit = vis & detected
    inside = ((truth[..., 0] >= 0) & (truth[..., 0] <= width - 1)
              & (truth[..., 1] >= 0) & (truth[..., 1] <= height - 1))
    hidden = ~vis & inside
    good_fill = reported & (error <= FILL_TOLERANCE_PX)
    short = short_gap_mask(hidden, max_gap)
    nearest = np.linalg.norm(pts[:, :, None, :] - truth[:, None, :, :], axis=-1).min(axis=2)
    stray = detected & ~(nearest <= STRAY_PX)
    wrong_fill = reported & (seen == 0) & ~(error <= FILL_TOLERANCE_PX)
    pairs = swapped_pairs(pts, detected, truth)
    same = same_label_pairs(joint_label, pts.shape[1])[None]
    return TrackAccuracy(
        visible_label_frames=int(vis.sum()),
        detected_share=_share(hit.sum(), vis.sum()),
        mean_error_px=_mean(error[hit]),
        max_error_px=float(error[hit].max()) if hit.any() else float("nan"),
        mean_error_whole_px=_mean(error[hit & (seen >= WHOLE_FRACTION)]),
        swap_events=_runs_started((pairs & same).reshape(len(pts), -1)),
        neighbour_pulls=_runs_started((pairs & ~same).reshape(len(pts), -1)),
        occluded_label_frames=int(hidden.sum()),
        filled_within_tol_share=_share((good_fill & hidden).sum(), hidden.sum()),
        short_gap_label_frames=int(short.sum()),
        short_gap_filled_share=_share((good_fill & short).sum(), short.sum()),
        partly_seen_label_frames=int((hidden & (seen > 0)).sum()),
        long_gap_label_frames=int((hidden & (seen == 0) & ~short).sum()),
        false_detections=int((wrong_fill | stray).sum()),
    )


def _mean(values: np.ndarray) -> float:
    return float(values.mean()) if values.size else float("nan")


def _share(part, whole) -> float:
    return float(part) / float(whole) if whole else float("nan")
