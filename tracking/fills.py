"""Filling hidden labels with what the rest of the body shows, at confidences that hold.

:func:`fill_tracks` takes the arguments of :func:`tracking.gaps.fill_gaps` and returns the
same two arrays (gaps of up to ``max_gap`` frames filled), but fills gaps longer than a
spline can bridge only where something tracked carries the joint, and gives each filled
frame the confidence measured for fills like it:

- **Short gaps** (up to ``spline_gap`` frames) are filled as
  :func:`~tracking.gaps.fill_gaps` fills them: a torso joint moves with the rest of the
  torso (rigid-body fill), a limb joint with its parent or grandparent tracked through
  the gap, any other joint follows the spline of its own track.
- **Longer gaps** (up to ``max_gap`` frames) are filled only where something tracked
  carries the joint: the torso, or the parent, whose offset to the joint is interpolated
  linearly between the gap ends (a cubic through a few frames each side swings wide over
  twenty frames; a line does not).
- **Gaps at the clip's start or end** stay empty: holding a joint's offset from its
  parent past the last sighting put 14 % of 81 such fills within 3 px, and its own
  constant velocity did no better after a frame or two.

A fill interpolates a *carried track* (the joint's offset from what carries it, or its
own position) between the sightings around the gap. It goes wrong when that track
strays from the interpolated path, which it does the more, the faster it moved at the
gap's ends and the farther the frame lies from them: :func:`fill_confidence` turns this
*drift* (speed at the ends times the distance to the nearest sighting, px) into the
share of such fills found within 3 px of the truth, per method. A frame whose
confidence falls below :data:`MIN_CONFIDENCE` stays empty: a fill more often wrong than
right does the reconstructor more harm than a gap. ``benchmarks/track_fill_confidence.py
--fit`` measures the table and without it checks it. Arrays follow
:mod:`tracking.gaps`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .gaps import _carriers, _curve_through, rigid_blend, rigid_donors

SPLINE_GAP = 10
"""The longest gap (frames) a spline may bridge (../shared/TRACKING.md: 10 frames to about
2 px, 20 frames to 16 px); longer gaps are filled only by a tracked carrier."""

MIN_CONFIDENCE = 0.25
"""A fill whose measured chance of lying within 3 px is lower than this is left out."""

FILL_CONFIDENCE = {
    "rigid": (0.90, 30.0),
    "carried": (0.70, 20.0),
    "own": (0.95, 15.0),
    "rigid_long": (0.90, 6.0),
    "carried_long": (0.80, 3.0),
}
"""Per fill method: (confidence of a fill with no drift, drift (px) that halves it),
fitted (least squares on hit or miss) to the fills of 15 renders by
``benchmarks/track_fill_confidence.py --fit``."""

UNKNOWN_SPEED_PX = 2.0
"""Speed (px per frame) assumed for a carried track whose speed at the gap ends is unknown."""


@dataclass(frozen=True)
class GapFill:
    """The fill of one joint over one gap.

    Attributes
    ----------
    joint : int, the joint's column
    frames : ndarray, shape (K,), int: the frames filled
    positions : ndarray, shape (K, 2), pixels
    method : str, a key of :data:`FILL_CONFIDENCE`
    drift_px : ndarray, shape (K,): how far the carried track might have strayed
    """

    joint: int
    frames: np.ndarray
    positions: np.ndarray
    method: str
    drift_px: np.ndarray

    @property
    def confidence(self) -> np.ndarray:
        """Return (K,): the measured chance of each frame lying within 3 px."""
        return fill_confidence(self.method, self.drift_px)


def fill_confidence(method: str, drift_px: np.ndarray) -> np.ndarray:
    """Return the confidence of fills by ``method`` (a key of :data:`FILL_CONFIDENCE`)
    whose carried track might have drifted ``drift_px`` (px) from the fill."""
    first, halving = FILL_CONFIDENCE[method]
    return first * 0.5 ** (np.asarray(drift_px, float) / halving)


def fill_tracks(points: np.ndarray, valid: np.ndarray, max_gap: int = 10,
                parents: np.ndarray | None = None, rigid: np.ndarray | None = None, *,
                spline_gap: int = SPLINE_GAP) -> tuple[np.ndarray, np.ndarray]:
    """Return positions filled over gaps and their confidence (see the module docstring).

    Parameters
    ----------
    points : ndarray, shape (F, J, 2), pixels; NaN or anything where not ``valid``
    valid : ndarray, shape (F, J), bool: the positions to trust
    max_gap : the longest gap (frames) that is filled; gaps at the clip's start or end
        stay empty
    parents : ndarray, shape (J,), int: each joint's parent (-1: none); None: no parents
    rigid : ndarray, shape (J,), bool: the joints that move together (None: none)
    spline_gap : the longest gap (frames) filled by every method; longer ones only by a
        tracked carrier

    Returns
    -------
    filled : ndarray, shape (F, J, 2): ``points`` where valid, the fill in gaps, NaN elsewhere
    confidence : ndarray, shape (F, J): 1 where valid, in [MIN_CONFIDENCE, 1) where
        filled, 0 elsewhere
    """
    filled = np.where(valid[..., None], points, np.nan)
    confidence = valid.astype(float)
    for fill in iter_fills(points, valid, max_gap, parents, rigid, spline_gap=spline_gap):
        score = fill.confidence
        keep = score >= MIN_CONFIDENCE
        filled[fill.frames[keep], fill.joint] = fill.positions[keep]
        confidence[fill.frames[keep], fill.joint] = score[keep]
    return filled, confidence


def iter_fills(points: np.ndarray, valid: np.ndarray, max_gap: int = 10,
               parents: np.ndarray | None = None, rigid: np.ndarray | None = None, *,
               spline_gap: int = SPLINE_GAP) -> Iterator[GapFill]:
    """Yield a :class:`GapFill` for every gap :func:`fill_tracks` fills (before its
    confidence floor); the arguments are those of :func:`fill_tracks`."""
    body = _Body(points, valid, parents, rigid)
    for j in range(valid.shape[1]):
        frames = np.flatnonzero(valid[:, j])
        for before, after in zip(frames[:-1], frames[1:]):
            gap = after - before - 1
            if gap == 0 or gap > max_gap:
                continue
            span = np.arange(before + 1, after)
            fill = (body.short(j, before, after, span) if gap <= spline_gap
                    else body.long(j, before, after, span))
            if fill is not None:
                positions, method, carriers = fill
                yield GapFill(j, span, positions, method,
                              body.drift(j, carriers, span, before, after))


class _Body:
    """The tracks and the skeleton, with one method per kind of fill.

    Each returns (positions (len(span), 2), method, carriers) or None; the carried track
    (the joint less the mean of its carriers, or itself with none) is what the fill
    interpolates.
    """

    def __init__(self, points: np.ndarray, valid: np.ndarray, parents: np.ndarray | None,
                 rigid: np.ndarray | None):
        self.points, self.valid = points, valid
        self.parents, self.rigid = parents, rigid
        self._rows = self._valid_rows = None

    @property
    def rows(self) -> list:
        """Return ``points`` as nested lists of floats (read a few at a time by :meth:`drift`)."""
        if self._rows is None:
            self._rows = self.points.tolist()
        return self._rows

    @property
    def valid_rows(self) -> list:
        """Return ``valid`` as nested lists of bools."""
        if self._valid_rows is None:
            self._valid_rows = self.valid.tolist()
        return self._valid_rows

    def _rigid(self, j: int, before: int, after: int, span: np.ndarray, method: str):
        """Return the fill from the joints rigid with ``j`` (see :func:`rigid_donors`), or None."""
        donors = rigid_donors(self.points, self.valid, j, self.rigid, before, after,
                              [before, after])
        if not donors:
            return None
        return rigid_blend(self.points, j, donors, before, after, span), method, donors

    def short(self, j: int, before: int, after: int, span: np.ndarray):
        rigid = self._rigid(j, before, after, span, "rigid")
        if rigid is not None:
            return rigid
        p = self.points
        for carrier in _carriers(self.parents, j):
            if self._tracked(carrier, before, after):
                both = np.flatnonzero(self.valid[:, j] & self.valid[:, carrier])
                offset = _curve_through(both, p[:, j] - p[:, carrier], before, after, span)
                return p[span, carrier] + offset, "carried", [carrier]
        own = _curve_through(np.flatnonzero(self.valid[:, j]), p[:, j], before, after, span)
        return own, "own", []

    def long(self, j: int, before: int, after: int, span: np.ndarray):
        rigid = self._rigid(j, before, after, span, "rigid_long")
        if rigid is not None:
            return rigid
        parent = -1 if self.parents is None else int(self.parents[j])
        if not self._tracked(parent, before, after):
            return None
        p = self.points
        w = ((span - before) / (after - before))[:, None]
        offset = (p[before, j] - p[before, parent]) * (1 - w) + (p[after, j] - p[after, parent]) * w
        return p[span, parent] + offset, "carried_long", [parent]

    def _tracked(self, k: int, start: int, stop: int) -> bool:
        return k >= 0 and bool(self.valid[start:stop + 1, k].all())

    def drift(self, j: int, carriers: list[int], span: np.ndarray, before: int,
              after: int) -> np.ndarray:
        """Return (len(span),) px: how far the track of ``j`` carried by ``carriers`` (the
        joint less their mean; none: itself) might stray over each frame of a gap, at the
        speed it had at the gap's ends."""
        speeds = []
        for f, g in ((before, before - 1), (after, after + 1)):
            if 0 <= g < len(self.valid) and all(self.valid_rows[g][k] for k in [j] + carriers):
                (fx, fy), (gx, gy) = self._carried(j, carriers, f), self._carried(j, carriers, g)
                speeds.append(math.sqrt((fx - gx) * (fx - gx) + (fy - gy) * (fy - gy)))
        speed = sum(speeds) / len(speeds) if speeds else UNKNOWN_SPEED_PX
        return np.minimum(span - before, after - span) * speed

    def _carried(self, j: int, carriers: list[int], frame: int) -> tuple[float, float]:
        """Return joint ``j`` less the mean of ``carriers`` (none: itself) at ``frame``, px.

        In Python floats: a few values, each as numpy's mean and difference give it.
        """
        row = self.rows[frame]
        x, y = row[j]
        if carriers:
            x -= sum(row[k][0] for k in carriers) / len(carriers)
            y -= sum(row[k][1] for k in carriers) / len(carriers)
        return x, y
