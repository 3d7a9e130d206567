"""The colour-label tracker: a video in, 2D joint tracks (F, J, 2) out.

:func:`iter_track` streams the frames and yields each frame's detections as soon as it is
done (for a progress bar, and to be cancelled); :func:`finish_tracks` then rejects spikes
and fills short gaps over the whole clip; :func:`track_video` does both.

Per frame: every joint is predicted (:mod:`tracking.motion_state`); the labels are
searched in a window round each prediction (a joint lost for longer than ``max_gap`` also
within its bones' reach of its tracked neighbours), every blob reaching into a window being
measured whole, and over the whole frame when a joint has been missing a few frames and
every few frames while it stays lost, unless a tracked neighbour's bone bounds where it
may be (:data:`FALLBACK_EVERY`); blobs go to joints by one-to-one assignment on
prediction, bone-length and blob-size costs (:mod:`tracking.identity`; the Hungarian
algorithm only where two joints want one blob); a partly hidden label is placed by the
circle through its visible edge. Joint order and names are those of the marker set.
Positions are pixels, x right, y down, origin at the top-left pixel's centre.

Speed: the per-pixel and per-joint loops are numba kernels (:mod:`tracking.blob_kernels`,
:mod:`tracking.mixed_kernels`, :mod:`tracking.identity_kernels`,
:mod:`tracking.motion_kernels`, :mod:`tracking.disc_fit`) that release the GIL, and frames
are decoded ahead in a background thread (:data:`PREFETCH_FRAMES`), so decoding and
tracking share two cores. ``python benchmarks/track_speed.py`` measures it.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from .detect import Blobs, LabelDetector, fit_disc_centre
from .flags import TrackFlag
from .fills import fill_tracks
from .gaps import reject_spikes
from .identity import (BONE_WEIGHT, SPLIT_WINDOW, assign, bones, clean_bone_lengths,
                       directed_bones, initial_assignment, resolve_splits)
from .identity_kernels import (assign_frame, flag_merges, gather_fragments, needs_closer_look,
                               unambiguous_choice)
from .motion_kernels import search_rects, whole_frame_due
from .motion_state import JointMotion
from .markers import MarkerSet, load_markers
from .unmix import unmixed_centres
from .video import EXPECTED_SIZE, VideoInfo, iter_frames, read_video_info

FALLBACK_AFTER = 3
"""A joint missing this many frames is searched for over the whole frame ..."""

FALLBACK_EVERY = 6
"""... and again every this many frames while it stays missing. Before that, its search
window grows with every frame it is missing; a label hidden behind the body is usually
found again there. A joint with a neighbour seen in the last frame is not searched for
over the whole frame: it is already searched within that bone's reach, and it may not be
given a blob beyond it (:func:`tracking.motion_kernels.whole_frame_due`). On walk.mp4 this
leaves 4 of 26 full-frame searches."""

PARTIAL_SHARE = 0.75
"""A blob smaller than this share of its joint's usual area is a partly hidden label ..."""

ROUND_RATIO = 0.8
"""... unless it is round (:meth:`~tracking.detect.Blobs.roundness` at least this, and in
one piece): then the whole label shows, smaller than the size learnt for it (which motion
blur or a nearer pose inflated; zombie walk's wrist at 5 m: 210 px blurred, 70 px still),
and its centroid is its centre. A disc cut to 95 % of its area is this round; its centroid
is then 0.05 radius off."""

MIN_ROUND_AREA = 20.0
MIN_ROUND_SHARE = 0.35
"""A blob needs this many pixels, and this share of its joint's usual area, for its
roundness to tell a whole label from a cut one: a 4x4 fragment of a hidden label is round
too, and blur inflates a label's area two- or threefold, not more."""

TOO_PARTIAL_SHARE = 0.25
"""A label showing less than this share of its usual area is not placed at all."""

UNMIX_SHARE = 0.9
"""A label detected at this share of its usual area or more is taken as whole and
re-measured by its coverage (:mod:`tracking.unmix`); a smaller one may be cut by
something in front, whose blend with the label the coverage would count."""

AREA_COST_PX = 4.0
"""Assignment cost (px) per halving of a blob's area below its joint's usual area."""

PREFETCH_FRAMES = 4
"""Frames decoded ahead in a background thread (0: none). Decoding releases the GIL, and so
do the compiled detection and assignment kernels, so on two cores decoding overlaps
tracking: measured on the sample videos (load 5-6 on 2 cores), 2.1 against 3.4 ms per
frame (best of 6 runs)."""

PARTIAL_SPIKE_PX = 3.0
"""Spike threshold (px, plus half the local speed) for partly hidden labels."""

TORSO = ("pelvis", "waist", "chest", "neck", "head", "l_shoulder", "r_shoulder", "l_hip",
         "r_hip")
"""Joints that move nearly as one rigid body: a hidden one is filled from the others
(:func:`tracking.fills.fill_tracks`)."""

MERGED_CONFIDENCE = 0.3
"""Confidence of a merged blob's centroid, used only where no gap fill replaces it."""


class TrackingError(ValueError):
    """The video cannot be tracked with this marker set; the message says what to change."""


class LabelsMissingError(TrackingError):
    """Labels missing in the first frame tracked, where every label must show (named)."""


@dataclass(frozen=True)
class FrameDetections:
    """What the tracker found in one frame, before spikes and gaps are handled.

    Attributes
    ----------
    points : ndarray, shape (J, 2), pixels; NaN where the joint was not detected
    flags : ndarray, shape (J,), uint8 :class:`~tracking.flags.TrackFlag` bits
    areas : ndarray, shape (J,), pixels of the assigned blob; 0 where none
    merged_points : ndarray, shape (J, 2), centroid of the merged blob of a MERGED joint
        (NaN elsewhere)
    """

    points: np.ndarray
    flags: np.ndarray
    areas: np.ndarray
    merged_points: np.ndarray

    @property
    def confidence(self) -> np.ndarray:
        """Return (J,): 1 where detected, 0 elsewhere."""
        return np.isfinite(self.points[:, 0]).astype(float)


@dataclass(frozen=True)
class TrackResult:
    """Tracks of one video.

    Attributes
    ----------
    points : ndarray, shape (F, J, 2), pixels, x right, y down; NaN where missing
    confidence : ndarray, shape (F, J): 1 detected, (0, 1) filled, 0 missing
    flags : ndarray, shape (F, J), uint8 :class:`~tracking.flags.TrackFlag` bits
    fps : float
    width, height : int, pixels
    joints : tuple of str, the joint of each column (the marker set's order)
    """

    points: np.ndarray = field(repr=False)
    confidence: np.ndarray = field(repr=False)
    flags: np.ndarray = field(repr=False)
    fps: float
    width: int
    height: int
    joints: tuple[str, ...]

    def __post_init__(self) -> None:
        f, j = self.confidence.shape
        if self.points.shape != (f, j, 2) or self.flags.shape != (f, j) or len(self.joints) != j:
            raise TrackingError(f"inconsistent track shapes: points {self.points.shape}, "
                                f"confidence {self.confidence.shape}, flags {self.flags.shape}, "
                                f"{len(self.joints)} joints")

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return self.confidence.shape[0]


class FrameTracker:
    """Tracks the labels of one marker set frame by frame (holds the motion state)."""

    def __init__(self, markers: MarkerSet, max_gap: int = 10):
        self.markers = markers
        self.max_gap = max_gap
        self.detector = LabelDetector(markers)
        self.joint_label = markers.joint_label_index
        self.label_joints = [np.flatnonzero(self.joint_label == k)
                             for k in range(len(markers.labels))]
        self.pairs = directed_bones(markers.joints)
        self.motion = JointMotion(markers.joints, max_gap)
        n = len(markers.joints)
        # Frames since each joint was last flagged merged, and the bone lengths from
        # before merges, by which a split of two same-coloured labels is judged.
        self.since_merge = np.full(n, SPLIT_WINDOW, int)
        self.clean_length = np.full((n, n), np.nan)

    def step(self, frame: np.ndarray, index: int = 0) -> FrameDetections:
        """Return the detections in ``frame`` (H, W, 3) uint8 BGR, and advance the state."""
        motion = self.motion
        if not motion.started:
            return self._first(frame, index)
        predicted, half, gates, reach = motion.plan()
        blobs = self._window_blobs(frame, predicted, half, reach)
        found = self._assign(blobs, predicted, gates, reach)
        if whole_frame_due(found.points, motion.missing, FALLBACK_AFTER, FALLBACK_EVERY,
                           predicted, self.pairs, reach):
            lost = ~np.isfinite(found.points[:, 0])
            everywhere = self.detector.detect_rest(frame, blobs)
            again = self._assign(everywhere, predicted, gates, reach)
            again.flags[lost & np.isfinite(again.points[:, 0])] |= np.uint8(TrackFlag.REACQUIRED)
            found = again
        recently_merged = self.since_merge < SPLIT_WINDOW
        if recently_merged.any():
            resolve_splits(found.points, found.areas, found.flags, self.joint_label,
                           recently_merged, predicted, self.pairs, self.clean_length)
        flag_merges(self.joint_label, predicted, found.points, found.areas, found.flags,
                    found.merged_points, motion.missing, motion.area, motion.speed,
                    np.uint8(TrackFlag.MERGED),
                    self.since_merge == 0)
        self._unmix(frame, found, motion.area)
        motion.update(found.points, found.flags, found.areas)
        merged = (found.flags & np.uint8(TrackFlag.MERGED)) > 0
        if merged.any() or recently_merged.any():
            self.since_merge = np.where(merged, 0, np.minimum(self.since_merge + 1, SPLIT_WINDOW))
            clean_bone_lengths(self.clean_length, motion.bone_length,
                               self.since_merge < SPLIT_WINDOW)
        else:  # the usual frame: no merge near, every bone length is clean
            np.copyto(self.clean_length, motion.bone_length)
        return found

    # -- first frame -------------------------------------------------------------------
    def _first(self, frame: np.ndarray, index: int) -> FrameDetections:
        blobs = self.detector.detect(frame)
        self._check_all_found(blobs, index)
        ordered = [b.centroids[np.argsort(-b.areas, kind="stable")] for b in blobs]
        points = initial_assignment(self.markers.joints, self.joint_label, ordered)
        areas = np.zeros(len(points))
        for k, b in enumerate(blobs):
            for j in self.label_joints[k]:
                areas[j] = b.areas[np.argmin(np.linalg.norm(b.centroids - points[j], axis=1))]
        flags = np.full(len(points), TrackFlag.DETECTED | TrackFlag.REACQUIRED, np.uint8)
        found = FrameDetections(points, flags, areas, np.full_like(points, np.nan))
        self._unmix(frame, found, found.areas)
        self.motion.update(found.points, found.flags, found.areas)
        return found

    @staticmethod
    def _unmix(frame: np.ndarray, found: FrameDetections, usual_area: np.ndarray) -> None:
        """Re-measure the labels detected by their coverage (:mod:`tracking.unmix`): those
        seen whole, at :data:`UNMIX_SHARE` of their ``usual_area`` (J,) px or more, always;
        smaller or partly hidden ones only where their coverage comes out round."""
        flags = found.flags
        usable = ((flags & np.uint8(TrackFlag.DETECTED)) > 0) & (
            (flags & np.uint8(TrackFlag.MERGED | TrackFlag.SPIKE)) == 0)
        whole = usable & ((flags & np.uint8(TrackFlag.PARTIAL)) == 0) & (
            found.areas >= UNMIX_SHARE * usual_area)
        if usable.any():
            np.copyto(found.points, unmixed_centres(frame, found.points, found.areas, usable,
                                                    usable & ~whole))

    def _check_all_found(self, blobs: list[Blobs], index: int) -> None:
        problems = []
        for k, ids in enumerate(self.label_joints):
            if ids.size and len(blobs[k]) < ids.size:
                names = ", ".join(self.markers.joints[j] for j in ids)
                problems.append(f"label {self.markers.labels[k].name!r} ({names}): "
                                f"{len(blobs[k])} of {ids.size} found")
        if problems:
            raise LabelsMissingError(
                f"labels missing in frame {index}, where every label must be visible: "
                + "; ".join(problems) + ". Start the video where all labels show, or "
                "recalibrate the colours with `monocap calibrate`")

    # -- search and assignment ---------------------------------------------------------
    def _window_blobs(self, frame: np.ndarray, predicted: np.ndarray, half: np.ndarray,
                      reach: np.ndarray) -> Blobs:
        """Return the blobs that reach into a window of half-size ``half`` (J,) px round
        any predicted joint.

        A joint lost for longer than ``motion.reach_after`` frames may be found anywhere its
        bones allow (its gate): it is searched within its bone ``reach`` (J, J) of every
        neighbour seen in the last frame, or, with none, over the box of all windows.
        """
        motion = self.motion
        rects = search_rects(predicted, half, motion.missing, motion.reach_after, self.pairs, reach,
                             frame.shape[1], frame.shape[0])
        return self.detector.detect_all(frame, rects, clipped=True)

    def _assign(self, blobs: Blobs, predicted: np.ndarray, gates: np.ndarray,
                reach: np.ndarray) -> FrameDetections:
        """Return the detections: every label's blobs given one-to-one to its joints.

        ``gates`` (J,) are the largest costs each joint may take a blob at, ``reach``
        (J, J) how far a joint may lie from each neighbour (see
        :class:`~tracking.motion_state.JointMotion`).
        """
        n = len(predicted)
        if not len(blobs):
            return FrameDetections(np.full((n, 2), np.nan), np.zeros(n, np.uint8), np.zeros(n),
                                   np.full((n, 2), np.nan))
        motion = self.motion
        # A fragment of a label (cut by something in front of it) is a worse match than
        # the label itself: a blob far smaller than the joint's usual size costs more
        # (AREA_COST_PX). Most labels show whole, alone: only partial ones, or ones with a
        # same-coloured fragment left over nearby, need a closer look (_place).
        points, areas, flags, joints, cols, free, closer, ok, costs = assign_frame(
            blobs.centroids, blobs.areas, blobs.labels, self.joint_label, predicted,
            motion.bone_length, self.pairs, reach, motion.missing, motion.area, gates,
            BONE_WEIGHT, AREA_COST_PX, PARTIAL_SHARE, len(self.markers.labels),
            np.uint8(TrackFlag.DETECTED))
        found = FrameDetections(points, flags, areas, np.full((n, 2), np.nan))
        if not ok:
            joints, cols, free = self._choose_with_hungarian(costs, gates)
            found.points[joints] = blobs.centroids[cols]
            found.areas[joints] = blobs.areas[cols]
            found.flags[joints] = TrackFlag.DETECTED
            closer = needs_closer_look(joints, cols, free, blobs.centroids, blobs.areas,
                                       blobs.labels, motion.area, PARTIAL_SHARE,
                                       len(self.markers.labels))
        for j, col in zip(joints[closer], cols[closer]):
            self._place(j, col, blobs, blobs.labels, free, predicted, found)
        return found

    def _choose_with_hungarian(self, costs: np.ndarray, gates: np.ndarray
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the joints given a blob, their blobs (columns) and which blobs are left,
        where some joints want the same blob.

        Joints seen in the last frame choose first; joints that were missing, with their
        wider gates, then take from the blobs left, so they never steal a tracked blob.
        A round where no two joints want the same blob gives each its cheapest;
        otherwise ``linear_sum_assignment`` decides (:func:`tracking.identity.assign`).
        """
        missing = self.motion.missing
        free = np.ones(costs.shape[1], bool)
        joints, cols = [], []
        for rows in (np.flatnonzero(missing == 0), np.flatnonzero(missing > 0)):
            if not rows.size or not free.any():
                continue
            chosen, unique = unambiguous_choice(costs, gates, rows, free)
            if unique:
                pairs = [(r, c) for r, c in zip(rows, chosen) if c >= 0]
            else:
                columns = np.flatnonzero(free)
                pairs = [(rows[r], columns[c])
                         for r, c in assign(costs[np.ix_(rows, columns)], gates[rows])]
            for r, c in pairs:
                joints.append(r)
                cols.append(c)
                free[c] = False
        return np.array(joints, int), np.array(cols, int), free

    def _place(self, j: int, col: int, blobs: Blobs, labels: np.ndarray, free: np.ndarray,
               predicted: np.ndarray, found: FrameDetections) -> None:
        """Put joint ``j`` on blob ``col``, with the fragments of it that lie beside it."""
        usual = float(self.motion.area[j])
        radius = np.sqrt(max(usual, 1.0) / np.pi)
        parts, area, x, y = gather_fragments(col, free, labels, blobs.centroids, blobs.areas,
                                             2 * radius)
        found.points[j] = (x, y)
        found.areas[j] = area
        found.flags[j] = TrackFlag.DETECTED
        if area >= PARTIAL_SHARE * usual or (
                len(parts) == 1 and area >= max(MIN_ROUND_AREA, MIN_ROUND_SHARE * usual)
                and blobs.roundness(parts[0]) >= ROUND_RATIO):
            return
        if area < TOO_PARTIAL_SHARE * usual:
            found.points[j] = np.nan  # too little shows to place it; the gap filler will
            found.flags[j] = TrackFlag.PARTIAL
            return
        outline = np.concatenate([blobs.outline(k) for k in parts])
        found.points[j] = fit_disc_centre(outline, radius - 0.5, predicted[j])
        found.flags[j] |= np.uint8(TrackFlag.PARTIAL)


def iter_track(video_path: str | os.PathLike, markers: MarkerSet | None = None,
               max_gap: int = 10, cancel: threading.Event | None = None,
               expected_size: tuple[int, int] | None = EXPECTED_SIZE,
               start: int = 0, stop: int | None = None
               ) -> Iterator[tuple[int, FrameDetections]]:
    """Yield ``(frame_index, FrameDetections)`` for every frame of a video, streaming it.

    Parameters
    ----------
    video_path : the video
    markers : the marker set (None: the default set)
    max_gap : frames a joint may stay missing before its prediction is dropped
    cancel : set it to stop after the current frame
    expected_size : (width, height) the video must have; None accepts any
    start, stop : track frames ``start`` to ``stop - 1`` (None: to the end); frame
        ``start`` is the one where every label must show

    Raises
    ------
    tracking.video.VideoError : a missing, unreadable or truncated video, or another size
    TrackingError : labels missing in the first frame (named)
    """
    tracker = FrameTracker(markers if markers is not None else load_markers(), max_gap)
    for index, frame in iter_frames(video_path, expected_size, cancel, stop,
                                    prefetch=PREFETCH_FRAMES, start=start):
        yield index, tracker.step(frame, index)


def finish_tracks(detections: list[FrameDetections], info: VideoInfo,
                  joints: tuple[str, ...], max_gap: int = 10) -> TrackResult:
    """Return the tracks of a clip: detections, spikes rejected, gaps up to ``max_gap`` filled."""
    if not detections:
        raise TrackingError(f"no frames were tracked in {info.path}")
    points = np.stack([d.points for d in detections])
    flags = np.stack([d.flags for d in detections]).astype(np.uint8)
    merged = np.stack([d.merged_points for d in detections])
    detected = np.isfinite(points[..., 0])
    # A partly hidden label, placed by the circle through a short piece of edge, must
    # agree more closely with the frames around it than a whole one.
    partial = (flags & np.uint8(TrackFlag.PARTIAL)) > 0
    spikes = reject_spikes(points, detected) | (reject_spikes(points, detected, PARTIAL_SPIKE_PX)
                                                & partial)
    flags[spikes] = (flags[spikes] & ~np.uint8(TrackFlag.DETECTED)) | np.uint8(TrackFlag.SPIKE)
    valid = detected & ~spikes
    parents = np.full(len(joints), -1)
    pairs = bones(tuple(joints))
    parents[pairs[:, 0]] = pairs[:, 1]
    rigid = np.isin(np.array(joints), TORSO)
    filled, confidence = fill_tracks(points, valid, max_gap, parents, rigid)
    gap = ~valid & (confidence > 0)
    flags[gap] |= np.uint8(TrackFlag.FILLED)
    # A merge that lasts too long to fill keeps the merged centroid, at low confidence.
    fallback = ~valid & ~gap & np.isfinite(merged[..., 0])
    filled[fallback] = merged[fallback]
    confidence[fallback] = MERGED_CONFIDENCE
    return TrackResult(filled, confidence, flags, info.fps, info.width, info.height,
                       tuple(joints))


def track_video(video_path: str | os.PathLike, markers: MarkerSet | None = None,
                max_gap: int = 10, cancel: threading.Event | None = None,
                expected_size: tuple[int, int] | None = EXPECTED_SIZE) -> TrackResult | None:
    """Return the tracks of a video (see :func:`iter_track`); None when cancelled."""
    markers = markers if markers is not None else load_markers()
    info = read_video_info(video_path, expected_size)
    detections = [d for _, d in iter_track(video_path, markers, max_gap, cancel, expected_size)]
    if cancel is not None and cancel.is_set():
        return None
    return finish_tracks(detections, info, markers.joints, max_gap)
