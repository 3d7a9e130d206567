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
from .identity import BONE_SHARE, GATE_PX, bones, predict, update_velocity

TRACKED_GATE_PX = 15.0
"""Margin (px) of the gate of a joint seen in the last frame, beyond its size and speed."""

BONE_REACH_FACTOR = 1.3
BONE_REACH_PX = 6.0
"""A blob farther from a joint's tracked neighbour than 1.3 times the bone's estimated
length, plus 6 px and the neighbour's speed (its prediction may be off by that much),
cannot be that joint."""

HIDDEN_DAMPING = 0.7
"""A hidden joint with nothing to carry it keeps this share of its speed per frame."""


class JointMotion:
    """The motion state of every joint of one marker set, updated frame by frame."""

    def __init__(self, joints: tuple[str, ...], max_gap: int = 10):
        n = len(joints)
        self.max_gap = max_gap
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
        predicted = predict(self.last, self.velocity, self.missing, HIDDEN_DAMPING)
        hidden = self.missing > 0
        step = np.where(np.isfinite(self.body_step), self.body_step, self._own_step())
        predicted[hidden] = (self.last + self.drift + step)[hidden]
        return predicted

    def half_windows(self) -> np.ndarray:
        """Return (J,) half-sizes (px) of each joint's search window: blob, speed, time lost."""
        return (2.5 * self.radius + 12 + 1.5 * self.speed
                + 6 * np.minimum(self.missing, self.max_gap))

    def gates(self) -> np.ndarray:
        """Return (J,) the largest assignment cost (px) each joint may take a blob at.

        A joint followed in the last frame moves about as fast as it did: its gate is its
        blob's size, twice its speed and a margin. A missing joint's gate widens with
        every frame it is missing, and one lost for longer than ``max_gap`` frames may be
        found anywhere its bones allow.
        """
        tracked = np.minimum(GATE_PX, TRACKED_GATE_PX + 2 * self.radius + 2 * self.speed)
        missing = np.minimum(self.missing, self.max_gap)
        return np.where(self.missing > self.max_gap, 8 * GATE_PX,
                        np.where(self.missing == 0, tracked, GATE_PX + 10 * missing))

    def bone_reach(self) -> np.ndarray:
        """Return (J, J): how far (px) a joint may lie from each neighbour (NaN: no bound).

        A bone seen in 2D is never longer than in 3D. The 3D lengths are estimated from
        body proportions (:data:`~tracking.identity.BONE_SHARE`) scaled by the body height
        the bones seen so far imply, or from the bone's own longest 2D length if that is
        longer; room is left for the subject coming nearer and for measuring error.
        Column k is neighbour k, whose speed widens the bound.
        """
        child, parent = self.bones[:, 0], self.bones[:, 1]
        seen_max = self.bone_max[child, parent]
        if not np.isfinite(seen_max).any():
            return np.full_like(self.bone_max, np.nan)
        # Labels sit on the body surface, so some label pairs span more than their bone:
        # the upper quartile of the heights the bones imply is a robust estimate.
        implied = np.sort((seen_max / self.bone_share)[np.isfinite(seen_max)])
        height = implied[(3 * (len(implied) - 1)) // 4]
        reach = np.full_like(self.bone_max, np.nan)
        reach[child, parent] = reach[parent, child] = np.fmax(self.bone_share * height, seen_max)
        return BONE_REACH_FACTOR * reach + BONE_REACH_PX + self.speed[None, :]

    def update(self, points: np.ndarray, flags: np.ndarray, areas: np.ndarray) -> None:
        """Advance the state by one frame's detections.

        Parameters
        ----------
        points : ndarray, shape (J, 2), pixels; NaN where the joint was not found
        flags : ndarray, shape (J,), uint8 TrackFlag bits (partial or merged blobs do not
            change a joint's usual size)
        areas : ndarray, shape (J,), pixels of each joint's blob
        """
        seen = np.isfinite(points[:, 0])
        if self.started:
            self._follow_body(points, seen)
            self.velocity, self.suspect = update_velocity(
                self.velocity, self.suspect, self.last, points, self.missing)
            self.speed = np.hypot(*self._known_velocity().T)
        self.started = True
        self.last[seen] = points[seen]
        self.missing[seen] = 0
        self.missing[~seen] += 1
        whole = seen & ~(flags & (TrackFlag.MERGED | TrackFlag.PARTIAL)).astype(bool)
        self.area[whole] = np.where(self.area[whole] > 0,
                                    0.8 * self.area[whole] + 0.2 * areas[whole], areas[whole])
        self._measure_bones(points, seen)

    def _measure_bones(self, points: np.ndarray, seen: np.ndarray) -> None:
        child, parent = self.bones[:, 0], self.bones[:, 1]
        both = seen[child] & seen[parent]
        c, p = child[both], parent[both]
        lengths = np.linalg.norm(points[c] - points[p], axis=1)
        self.bone_length[c, p] = self.bone_length[p, c] = lengths
        longest = np.fmax(self.bone_max[c, p], lengths)
        self.bone_max[c, p] = self.bone_max[p, c] = longest

    def _known_velocity(self) -> np.ndarray:
        return np.where(np.isnan(self.velocity), 0.0, self.velocity)

    def _own_step(self) -> np.ndarray:
        # The k-th frame after the last sighting (k = frames missing so far) moves v * d^k.
        return self._known_velocity() * HIDDEN_DAMPING ** self.missing[:, None]

    def _follow_body(self, points: np.ndarray, seen: np.ndarray) -> None:
        """Update each joint's body step and, for hidden joints, their drift.

        The body step of a joint is how its parent moved in this frame; where the parent
        was not seen in both frames, how the seen joints moved on average (the whole body
        walking on). A joint with no parent (the root, or a label outside the skeleton),
        or with nothing seen, is carried by its own velocity, decaying.
        """
        both = seen & (self.missing == 0)
        moved = np.where(both[:, None], points - self.last, 0.0)
        counts = self.carrier @ both
        everyone = moved[both].mean(axis=0) if both.any() else np.full(2, np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            from_parent = (self.carrier @ moved) / counts[:, None]
        has_parent = self.carrier.sum(axis=1) > 0
        self.body_step = np.where(counts[:, None] >= 1, from_parent,
                                  np.where(has_parent[:, None], everyone, np.nan))
        step = np.where(np.isfinite(self.body_step), self.body_step, self._own_step())
        self.drift = np.where(seen[:, None], 0.0, self.drift + step)
