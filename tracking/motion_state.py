"""What the tracker knows about each joint's motion between frames, and what follows from it.

:class:`JointMotion` holds, per joint, its last position, velocity, usual blob size and how
long it has been missing, and per bone its latest and longest 2D length. From these it
gives the next frame's predicted positions, search-window sizes, assignment gates and
bone reaches. Arrays are (J, ...) in the marker set's joint order; pixels, x right,
y down; velocities in pixels per frame.
"""

from __future__ import annotations

import numpy as np

from .flags import TrackFlag
from .identity import ACCELERATION_PX, BONE_SHARE, GATE_PX, bones
from .motion_kernels import (advance, bone_reach_matrix, plan_frame, predict_positions,
                             windows_and_gates)

TRACKED_GATE_PX = 15.0
"""Margin (px) of the gate of a joint seen in the last frame, beyond its size and speed."""

BONE_REACH_FACTOR = 1.3
BONE_REACH_PX = 6.0
"""A blob farther from a joint's tracked neighbour than 1.3 times the bone's estimated
length, plus 6 px and the neighbour's speed (its prediction may be off by that much),
cannot be that joint."""

REACH_AFTER_FRAMES = 1
"""A joint lost for longer than this (or than ``max_gap``, if shorter) may be found anywhere
its bones allow: searched within its bone reach of its tracked neighbours, its gate
widened. A fast limb seen again after an occlusion has a poor prediction (the kick's ankle:
44 px off one frame after it showed, then 80-115 px as it swung on)."""

STEADY_PARTIAL_FRAMES = 15
"""A label seen only in part this many frames running, its blob within 20 % of the size it
had at the start of the run, learns its usual size again (it is smaller now, not hidden)."""

HIDDEN_DAMPING = 0.7
"""A hidden joint with nothing to carry it keeps this share of its speed per frame."""


class JointMotion:
    """The motion state of every joint of one marker set, updated frame by frame."""

    def __init__(self, joints: tuple[str, ...], max_gap: int = 10):
        n = len(joints)
        self.max_gap = max_gap
        self.reach_after = min(max_gap, REACH_AFTER_FRAMES)
        self.bones = bones(joints)
        self.bone_share = np.array([BONE_SHARE.get(joints[c], np.nan) for c in self.bones[:, 0]])
        # Whom a hidden joint moves with: its parent (it carries the joint; a child swings
        # on its own). See _follow_body.
        self.carrier = np.zeros((n, n))
        self.carrier[self.bones[:, 0], self.bones[:, 1]] = 1.0
        self.last = np.full((n, 2), np.nan)
        self.velocity = np.full((n, 2), np.nan)
        self.speed = np.zeros(n)  # |velocity|, 0 where unknown
        self.suspect = np.zeros(n, bool)
        self.missing = np.zeros(n, int)
        self.area = np.zeros(n)
        self.bone_length = np.full((n, n), np.nan)
        self.bone_max = np.full((n, n), np.nan)
        self.drift = np.zeros((n, 2))
        self.body_step = np.full((n, 2), np.nan)
        self.partial_run = np.zeros(n, np.int64)  # frames seen only in part, running
        self.partial_ref = np.zeros(n)  # blob area at the start of that run
        self.started = False

    @property
    def radius(self) -> np.ndarray:
        """Return (J,) the usual radius (px) of each joint's blob."""
        return np.sqrt(np.maximum(self.area, 1.0) / np.pi)

    def predict(self) -> np.ndarray:
        """Return (J, 2): where each joint should be in the next frame.

        A joint seen in the last frame moves on at its own velocity. A hidden joint is
        carried by the body: it moves as its parent (or else the whole body) moved since
        it was lost (a walker's hidden shoulder keeps walking), or, with nothing to carry
        it, at its own velocity, decaying.
        """
        return predict_positions(self.last, self.velocity, self.missing, self.drift,
                                 self.body_step, HIDDEN_DAMPING)

    def plan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return the next frame's (J, 2) predictions, (J,) window half-sizes, (J,) gates
        and (J, J) bone reaches in one call (see :meth:`predict`, :meth:`half_windows`,
        :meth:`gates`, :meth:`bone_reach`)."""
        return plan_frame(self.last, self.velocity, self.missing, self.drift, self.body_step,
                          HIDDEN_DAMPING, self.area, self.speed, self.max_gap,
                          self.reach_after, GATE_PX, TRACKED_GATE_PX, self.bones, self.bone_share, self.bone_max,
                          BONE_REACH_FACTOR, BONE_REACH_PX)

    def half_windows(self) -> np.ndarray:
        """Return (J,) half-sizes (px) of each joint's search window: blob, speed, time lost."""
        return self.windows_and_gates()[0]

    def windows_and_gates(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (J,) search-window half-sizes and (J,) gates (see :meth:`half_windows`,
        :meth:`gates`), computed together."""
        return windows_and_gates(self.area, self.speed, self.missing, self.max_gap,
                                 self.reach_after, GATE_PX, TRACKED_GATE_PX)

    def gates(self) -> np.ndarray:
        """Return (J,) the largest assignment cost (px) each joint may take a blob at.

        A joint followed in the last frame moves about as fast as it did: its gate is its
        blob's size, twice its speed and a margin. A missing joint's gate widens with
        every frame it is missing, and one lost for longer than ``reach_after`` frames
        (:data:`REACH_AFTER_FRAMES`) may be found anywhere its bones allow.
        """
        return self.windows_and_gates()[1]

    def bone_reach(self) -> np.ndarray:
        """Return (J, J): how far (px) a joint may lie from each neighbour (NaN: no bound).

        A bone seen in 2D is never longer than in 3D. The 3D lengths are estimated from
        body proportions (:data:`~tracking.identity.BONE_SHARE`) scaled by the body height
        the bones seen so far imply, or from the bone's own longest 2D length if that is
        longer; room is left for the subject coming nearer and for measuring error.
        Column k is neighbour k, whose speed widens the bound.
        """
        return bone_reach_matrix(self.bones, self.bone_share, self.bone_max, self.speed,
                                 BONE_REACH_FACTOR, BONE_REACH_PX)

    def update(self, points: np.ndarray, flags: np.ndarray, areas: np.ndarray) -> None:
        """Advance the state by one frame's detections.

        Parameters
        ----------
        points : ndarray, shape (J, 2), pixels; NaN where the joint was not found
        flags : ndarray, shape (J,), uint8 TrackFlag bits (partial or merged blobs do not
            change a joint's usual size, but for a steady partial one: see
            :data:`STEADY_PARTIAL_FRAMES`)
        areas : ndarray, shape (J,), pixels of each joint's blob
        """
        not_whole = np.uint8(TrackFlag.MERGED | TrackFlag.PARTIAL)
        advance(points, flags, areas, self.started, not_whole, self.last, self.velocity,
                self.speed, self.suspect, self.missing, self.drift, self.body_step,
                self.carrier, self.area, self.bones, self.bone_length, self.bone_max,
                HIDDEN_DAMPING, ACCELERATION_PX, self.partial_run, self.partial_ref,
                STEADY_PARTIAL_FRAMES)
        self.started = True
