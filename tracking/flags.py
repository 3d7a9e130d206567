"""Per-joint, per-frame flags that say how a track position came about."""

from __future__ import annotations

import enum


class TrackFlag(enum.IntFlag):
    """Bits of the ``flags`` array (F, J) uint8 of a tracking result.

    DETECTED: a blob was assigned to the joint in this frame.
    REACQUIRED: that blob was found by the full-frame fallback, not in the search window.
    MERGED: the joint's blob had merged with that of another joint of the same colour;
        the merged centroid lies between the two, so the position is not used as detected.
    SPIKE: a detection far from where the track went before and after it; rejected.
    FILLED: the position was filled in over a gap (confidence between 0 and 1).
    PARTIAL: only part of the label showed (its blob was much smaller than usual); the
        position is the centre of the circle that fits the visible part of its edge.
    """

    NONE = 0
    DETECTED = 1
    REACQUIRED = 2
    MERGED = 4
    SPIKE = 8
    FILLED = 16
    PARTIAL = 32
