"""Filling hidden labels with what the rest of the body shows, at confidences that hold.

:func:`fill_tracks` takes the arguments of :func:`tracking.gaps.fill_gaps` and returns the
same two arrays, but fills more and says more precisely how far to trust each frame:

- **Short gaps** (up to ``max_gap`` frames) are filled as :func:`~tracking.gaps.fill_gaps`
  does: a torso joint moves with the rest of the torso (rigid-body fill), a limb joint
  with its parent or grandparent tracked through the gap, any other with the spline of
  its own track.
- **Longer gaps** (up to ``long_gap`` frames) are filled only where something tracked
  carries the joint: the torso, or the parent, whose offset to the joint is interpolated
  linearly between the gap ends (a cubic through a few frames each side swings wide over
  twenty frames; a line does not). A joint with nothing tracked beside it stays empty.
- **Gaps at the clip's start or end** (up to ``end_gap`` frames from the nearest sighting)
  are filled by the same carriers, holding the joint's place on them (its offset from the
  parent, or its place in the torso) as it was at the last sighting.

Each filled frame gets the confidence :func:`fill_confidence` gives its method at its
distance (frames) from the nearest frame where the joint was seen. The tables were
measured on the sample videos and the extra renders of ``benchmarks/track_accuracy.py``
(``benchmarks/track_fill_confidence.py --fills proposed`` checks them): a confidence is
the share of such fills that lay within 3 px of the truth. Frames whose confidence would
fall below :data:`MIN_CONFIDENCE` stay empty: a fill more often wrong than right is worse
for the reconstructor than a gap. Arrays follow :mod:`tracking.gaps`.
"""

from __future__ import annotations

import numpy as np

from .gaps import _carriers, _curve_through, rigid_blend, rigid_donors

LONG_GAP = 30
"""The longest gap (frames) filled by a tracked carrier."""

END_GAP = 10
"""How many frames past its last sighting (or before its first) a carried joint is filled."""

MIN_CONFIDENCE = 0.25
"""A fill whose measured chance of lying within 3 px is lower than this is left out."""

FILL_CONFIDENCE = {
    "rigid": (0.90, 0.93),
    "carried": (0.75, 0.75),
    "own": (0.85, 0.68),
    "rigid_long": (0.55, 0.85),
    "carried_long": (0.42, 0.90),
    "carried_end": (0.40, 0.95),
}
"""Per fill method: (confidence one frame from a sighting, factor per further frame)."""


def fill_confidence(method: str, distance: np.ndarray) -> np.ndarray:
    """Return the confidence of fills by ``method`` (a key of :data:`FILL_CONFIDENCE`)
    ``distance`` (int array) frames from the nearest frame where the joint was seen."""
    first, factor = FILL_CONFIDENCE[method]
    return first * factor ** (np.asarray(distance, float) - 1)


def fill_tracks(points: np.ndarray, valid: np.ndarray, max_gap: int = 10,
                parents: np.ndarray | None = None, rigid: np.ndarray | None = None, *,
                long_gap: int = LONG_GAP, end_gap: int = END_GAP
                ) -> tuple[np.ndarray, np.ndarray]:
    """Return positions filled over gaps and their confidence (see the module docstring).

    Parameters
    ----------
    points : ndarray, shape (F, J, 2), pixels; NaN or anything where not ``valid``
    valid : ndarray, shape (F, J), bool: the positions to trust
    max_gap : the longest gap (frames) filled by every method
    parents : ndarray, shape (J,), int: each joint's parent (-1: none); None: no parents
    rigid : ndarray, shape (J,), bool: the joints that move together (None: none)
    long_gap : the longest gap (frames) filled by a tracked carrier (at most ``max_gap``:
        none)
    end_gap : frames filled by a carrier beyond the first or last sighting (0: none)

    Returns
    -------
    filled : ndarray, shape (F, J, 2): ``points`` where valid, the fill in gaps, NaN elsewhere
    confidence : ndarray, shape (F, J): 1 where valid, in [MIN_CONFIDENCE, 1) where
        filled, 0 elsewhere
    """
    filled = np.where(valid[..., None], points, np.nan)
    confidence = valid.astype(float)
    context = _Context(points, valid, parents, rigid)
    for j in range(valid.shape[1]):
        for before, after in _gaps(valid[:, j]):
            fill = context.fill(j, before, after, max_gap, max(long_gap, max_gap), end_gap)
            if fill is None:
                continue
            span, values, method = fill
            distance = np.minimum(span - before if before >= 0 else np.inf,
                                  after - span if after < len(valid) else np.inf)
            score = fill_confidence(method, distance)
            keep = score >= MIN_CONFIDENCE
            filled[span[keep], j] = values[keep]
            confidence[span[keep], j] = score[keep]
    return filled, confidence


def _gaps(seen: np.ndarray) -> list[tuple[int, int]]:
    """Return (before, after) of each run of unseen frames: the seen frames around it
    (-1 before the first frame, F after the last); none if the joint is never seen."""
    frames = np.flatnonzero(seen)
    if not frames.size:
        return []
    bounds = np.concatenate([[-1], frames, [len(seen)]])
    return [(int(b), int(a)) for b, a in zip(bounds[:-1], bounds[1:]) if a - b > 1]


class _Context:
    """The tracks and the skeleton, with one method per kind of fill."""

    def __init__(self, points, valid, parents, rigid):
        self.points, self.valid = points, valid
        self.parents = parents
        self.rigid = rigid

    def fill(self, j: int, before: int, after: int, max_gap: int, long_gap: int,
             end_gap: int) -> tuple[np.ndarray, np.ndarray, str] | None:
        """Return (span, positions (len(span), 2), method) for one gap, or None."""
        n_frames = len(self.valid)
        if before < 0 or after >= n_frames:
            return self._end(j, before, after, end_gap)
        gap = after - before - 1
        span = np.arange(before + 1, after)
        if gap <= max_gap:
            return self._short(j, before, after, span)
        if gap <= long_gap:
            return self._long(j, before, after, span)
        return None

    def _tracked(self, k: int, start: int, stop: int) -> bool:
        return k >= 0 and bool(self.valid[start:stop + 1, k].all())

    def _donors(self, j: int, start: int, stop: int, ends: list[int]) -> list[int]:
        return rigid_donors(self.points, self.valid, j, self.rigid, start, stop, ends)

    def _short(self, j, before, after, span):
        donors = self._donors(j, before, after, [before, after])
        if donors:
            return span, rigid_blend(self.points, j, donors, before, after, span), "rigid"
        p = self.points
        for carrier in _carriers(self.parents, j):
            if self._tracked(carrier, before, after):
                both = np.flatnonzero(self.valid[:, j] & self.valid[:, carrier])
                offset = _curve_through(both, p[:, j] - p[:, carrier], before, after, span)
                return span, p[span, carrier] + offset, "carried"
        own = _curve_through(np.flatnonzero(self.valid[:, j]), p[:, j], before, after, span)
        return span, own, "own"

    def _long(self, j, before, after, span):
        donors = self._donors(j, before, after, [before, after])
        if donors:
            return span, rigid_blend(self.points, j, donors, before, after, span), "rigid_long"
        parent = -1 if self.parents is None else int(self.parents[j])
        if not self._tracked(parent, before, after):
            return None
        p = self.points
        w = ((span - before) / (after - before))[:, None]
        offset = (p[before, j] - p[before, parent]) * (1 - w) + (p[after, j] - p[after, parent]) * w
        return span, p[span, parent] + offset, "carried_long"

    def _end(self, j, before, after, end_gap):
        n_frames = len(self.valid)
        if end_gap <= 0 or (before < 0 and after >= n_frames):
            return None
        seen = after if before < 0 else before
        span = (np.arange(max(0, after - end_gap), after) if before < 0
                else np.arange(before + 1, min(n_frames, before + 1 + end_gap)))
        first, last = int(span.min()), int(span.max())
        p = self.points
        parent = -1 if self.parents is None else int(self.parents[j])
        if not self._tracked(parent, min(first, seen), max(last, seen)):
            return None
        return span, p[span, parent] + (p[seen, j] - p[seen, parent]), "carried_end"
