"""Cleaning tracks after detection: rejecting spikes, filling short gaps.

Arrays follow the tracker's layout: ``points`` (F, J, 2) pixels, NaN where a joint has no
position; ``valid`` (F, J) bool. Both functions work on whole tracks at once, so they run
after the last frame has been detected.

Filling (../shared/TRACKING.md: a cubic spline fills gaps of up to 5 frames to under
0.3 px, 10 frames to about 2 px, 20 frames to 16 px) stops at ``max_gap`` frames, and the
confidence of a filled frame falls with the length of its gap. A hidden joint is moved
with what is still tracked where it can be: a torso joint with the rest of the torso (a
rigid-body fill), a limb joint with its parent or grandparent (the spline then runs
through its offset from them); only a joint with nothing tracked beside it gets the
spline of its own track. ``benchmarks/track_fill_confidence.py`` checks that the
confidence given matches the share of fills within 3 px. :func:`tracking.fills.fill_tracks`
fills the same short gaps the same way, longer ones only with a tracked carrier, at
confidences measured per method and drift.
"""

from __future__ import annotations

import numpy as np
from numba import njit

SPIKE_PX = 12.0
"""A detection this far (plus half the local speed) from its neighbours' curve is a spike."""

RIGID_DONORS = 2
"""Tracked joints of a rigid group needed to carry a hidden member through a gap."""

RIGID_SPREAD_PX = 10.0
"""... and how far (px, root mean square) from their centre they must lie at the gap ends."""

CONTEXT_FRAMES = 3
"""Valid frames used on each side of a gap to fit the curve through it."""


def _shift(a: np.ndarray, k: int) -> np.ndarray:
    """Return ``a`` moved by ``k`` frames along axis 0 (a[t - k] at t), NaN-padded."""
    out = np.full_like(a, np.nan)
    if k > 0:
        out[k:] = a[:-k]
    elif k < 0:
        out[:k] = a[-k:]
    else:
        out[:] = a
    return out


def _lagrange_estimate(p: np.ndarray, offsets: tuple[int, ...]) -> np.ndarray:
    """Return (F, J, 2): frame t as the cubic through frames t + ``offsets`` predicts it."""
    t = np.array(offsets, float)
    estimate = np.zeros_like(p)
    for k, offset in enumerate(offsets):
        weight = np.prod([(0 - t[m]) / (t[k] - t[m]) for m in range(len(t)) if m != k])
        estimate = estimate + weight * _shift(p, -offset)
    return estimate


def _excess(p: np.ndarray, estimate: np.ndarray, threshold: float) -> np.ndarray:
    """Return (F, J): how far each frame lies beyond the spike threshold (<= 0: not far)."""
    speed = np.linalg.norm(_shift(p, -1) - _shift(p, 1), axis=-1) / 2
    deviation = np.linalg.norm(p - estimate, axis=-1)
    return np.nan_to_num(deviation - threshold - 0.5 * np.nan_to_num(speed), nan=-1.0)


def _local_peaks(excess: np.ndarray, reach: int) -> np.ndarray:
    """Return (F, J) bool: far frames farther than their neighbours up to ``reach`` away.

    A spike also throws off its neighbours' estimates (they are computed through it),
    so only the worst frame of a neighbourhood is taken, then the test is repeated.
    """
    peaks = excess > 0
    for k in range(1, reach + 1):
        peaks &= ~(_shift(excess, k) > excess) & ~(_shift(excess, -k) > excess)
    return peaks


def _single_spikes(p: np.ndarray, threshold: float) -> np.ndarray:
    around = _lagrange_estimate(p, (-2, -1, 1, 2))
    around = np.where(np.isnan(around), _lagrange_estimate(p, (-1, 1)), around)
    return _local_peaks(_excess(p, around, threshold), reach=1)


def _double_spikes(p: np.ndarray, threshold: float) -> np.ndarray:
    """Return (F, J) bool: two-frame excursions t, t+1, each far from the cubic around them."""
    first = _excess(p, _lagrange_estimate(p, (-2, -1, 2, 3)), threshold)
    second = _excess(p, _lagrange_estimate(p, (-3, -2, 1, 2)), threshold)
    start = _local_peaks(np.minimum(first, _shift(second, -1)), reach=2)
    return start | (_shift(start.astype(float), 1) == 1)


def reject_spikes(points: np.ndarray, valid: np.ndarray,
                  threshold_px: float = SPIKE_PX, rounds: int = 3) -> np.ndarray:
    """Return a bool array (F, J): detections that jump away for one or two frames and return.

    Parameters
    ----------
    points : ndarray, shape (F, J, 2), pixels; NaN where there is no detection
    valid : ndarray, shape (F, J), bool; the detections to judge
    threshold_px : how far (px, plus half the local speed) a spike lies from the curve
        through its neighbours (frames t-2, t-1, t+1, t+2; t-1, t+1 when the others lack)
    rounds : how often the test is repeated after removing the spikes found
    """
    p = np.where(valid[..., None], points, np.nan)
    spikes = np.zeros(valid.shape, bool)
    for _ in range(rounds):
        found = _single_spikes(p, threshold_px)
        if not found.any():
            found = _double_spikes(p, threshold_px)
        if not found.any():
            break
        spikes |= found
        p = np.where(found[..., None], np.nan, p)
    return spikes & valid


def fill_gaps(points: np.ndarray, valid: np.ndarray, max_gap: int = 10,
              parents: np.ndarray | None = None,
              rigid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return positions filled over short gaps and their confidence.

    A joint whose parent is tracked through the whole gap is filled as the parent's
    position plus a spline of its offset from the parent: the parent carries it with the
    body (a walker's hidden elbow walks on), and the offset alone changes smoothly. On
    the sample videos and the extra renders this put 75 % of short-gap frames within
    3 px, against 62 % for a spline of the position on the same frames. Where the parent
    is hidden too, the grandparent carries it (measured better than the position spline;
    the whole chain of ancestors, or the child, measured worse). Other gaps get the
    spline of the position.

    A joint of the ``rigid`` group (the torso) hidden while at least
    :data:`RIGID_DONORS` others of the group are tracked through its gap moves with them
    instead: the 2D similarity (shift, turn, scale) that takes those others from each end
    of the gap to each frame is applied to the joint's position there, the two blended
    linearly over the gap (a rigid-body fill, as the optical mocap systems do). Measured on
    the torso's short gaps: 80 % within 3 px, against 74 % for the fills above.

    Parameters
    ----------
    points : ndarray, shape (F, J, 2), pixels; NaN or anything where not ``valid``
    valid : ndarray, shape (F, J), bool: the positions to trust
    max_gap : the longest gap (frames) that is filled; longer gaps and gaps at the start
        or end of the clip stay empty
    parents : ndarray, shape (J,), int: each joint's parent (-1: none); None: no parents
    rigid : ndarray, shape (J,), bool: the joints that move together (None: none)

    Returns
    -------
    filled : ndarray, shape (F, J, 2): ``points`` where valid, the fill in gaps, NaN elsewhere
    confidence : ndarray, shape (F, J): 1 where valid, in (0, 1) where filled (lower for
        longer gaps), 0 elsewhere
    """
    filled = np.where(valid[..., None], points, np.nan)
    confidence = valid.astype(float)
    for j in range(valid.shape[1]):
        carriers = _carriers(parents, j)
        frames = np.flatnonzero(valid[:, j])
        for before, after in zip(frames[:-1], frames[1:]):
            gap = after - before - 1
            if 0 < gap <= max_gap:
                span = np.arange(before + 1, after)
                moved = _rigid_fill(points, valid, j, rigid, before, after, span)
                filled[span, j] = (moved if moved is not None else
                                   _fill_one(points, valid, j, carriers, frames, before, after,
                                             span))
                confidence[span, j] = gap_confidence(gap)
    return filled, confidence


def _carriers(parents: np.ndarray | None, j: int) -> list[int]:
    """Return who may carry joint ``j`` through a gap: its parent, then its grandparent."""
    if parents is None or parents[j] < 0:
        return []
    parent = int(parents[j])
    return [parent] if parents[parent] < 0 else [parent, int(parents[parent])]


def _fill_one(points: np.ndarray, valid: np.ndarray, j: int, carriers: list[int],
              frames: np.ndarray, before: int, after: int, span: np.ndarray) -> np.ndarray:
    """Return (len(span), 2): joint ``j`` over one gap, carried by the first of ``carriers``
    tracked through it, or else a spline of its own track."""
    for carrier in carriers:
        if valid[before:after + 1, carrier].all():
            both = np.flatnonzero(valid[:, j] & valid[:, carrier])
            offset = points[:, j] - points[:, carrier]
            return points[span, carrier] + _curve_through(both, offset, before, after, span)
    return _curve_through(frames, points[:, j], before, after, span)


def _rigid_fill(points: np.ndarray, valid: np.ndarray, j: int, rigid: np.ndarray | None,
                before: int, after: int, span: np.ndarray) -> np.ndarray | None:
    """Return (len(span), 2): joint ``j`` moved with the tracked rest of its rigid group
    over one gap; None when ``j`` is not in the group or too few others are tracked."""
    donors = rigid_donors(points, valid, j, rigid, before, after, [before, after])
    return rigid_blend(points, j, donors, before, after, span) if donors else None


def rigid_donors(points: np.ndarray, valid: np.ndarray, j: int, rigid: np.ndarray | None,
                 start: int, stop: int, ends: list[int]) -> list[int]:
    """Return the joints of ``j``'s rigid group tracked over frames start..stop that can
    carry it: at least :data:`RIGID_DONORS`, spread apart at the frames ``ends``; else []."""
    if rigid is None or not rigid[j]:
        return []
    group = np.flatnonzero(rigid)
    donors = [k for k in group[valid[start:stop + 1, group].all(axis=0)] if k != j]
    if len(donors) < RIGID_DONORS:
        return []
    at_ends = points[ends][:, donors]
    spread = np.sqrt(((at_ends - at_ends.mean(axis=1, keepdims=True)) ** 2)
                     .sum(axis=2).mean(axis=1))
    # Donors nearly on one spot give no turn or scale to trust.
    return donors if spread.min() >= RIGID_SPREAD_PX else []


def rigid_blend(points: np.ndarray, j: int, donors: list[int], before: int, after: int,
                span: np.ndarray) -> np.ndarray:
    """Return (len(span), 2): joint ``j`` carried by ``donors`` from each end of a gap,
    the two carries blended linearly over it."""
    during = points[span][:, donors]
    start = _moved_like(points[before, donors], during, points[before, j])
    end = _moved_like(points[after, donors], during, points[after, j])
    w = ((span - before) / (after - before))[:, None]
    return start * (1 - w) + end * w


def _moved_like(reference: np.ndarray, moved: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Return (T, 2): ``point`` under the least-squares 2D similarity taking ``reference``
    (D, 2) to each frame of ``moved`` (T, D, 2)."""
    centre, centres = reference.mean(axis=0), moved.mean(axis=1)
    a = (reference - centre) @ np.array([1, 1j])
    b = (moved - centres[:, None]) @ np.array([1, 1j])
    scale_turn = (b @ np.conj(a)) / max(float(np.vdot(a, a).real), 1e-9)
    z = ((point - centre) @ np.array([1, 1j])) * scale_turn
    return np.stack([z.real, z.imag], axis=1) + centres


def gap_confidence(gap: int) -> float:
    """Return the confidence (0, 1) of a frame filled in a gap of ``gap`` frames."""
    return 0.9 * 0.5 ** ((gap - 1) / 5)


def _curve_through(frames: np.ndarray, track: np.ndarray, before: int, after: int,
                   span: np.ndarray) -> np.ndarray:
    """Return (len(span), 2): a cubic spline through the valid frames around a gap."""
    i = np.searchsorted(frames, before)
    context = np.concatenate([frames[max(0, i - CONTEXT_FRAMES + 1):i + 1],
                              frames[i + 1:i + 1 + CONTEXT_FRAMES]])
    if len(context) < 4:
        w = (span - before) / (after - before)
        return track[before] * (1 - w[:, None]) + track[after] * w[:, None]
    return not_a_knot_spline(context.astype(float), track[context], span.astype(float))


@njit(cache=True)
def not_a_knot_spline(x: np.ndarray, y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Return (len(t), D): the not-a-knot cubic spline through knots ``x`` (N,), N >= 4,
    increasing, and values ``y`` (N, D), evaluated at ``t`` (T,) inside [x[0], x[-1]].

    The spline of ``scipy.interpolate.CubicSpline`` (its default end condition), solved
    here as one small dense system, compiled: a fill has at most a few dozen knots, where
    scipy's set-up (or numpy's, call by call) costs more than the whole fill.
    """
    n = len(x)
    h = x[1:] - x[:-1]
    slope = (y[1:] - y[:-1]) / h.reshape(-1, 1)
    # Unknowns: second derivatives m (N, D). Rows 1..N-2: continuity of the first
    # derivative; rows 0 and N-1: a continuous third derivative at x[1] and x[-2].
    a = np.zeros((n, n))
    rhs = np.zeros((n, y.shape[1]))
    for i in range(1, n - 1):
        a[i, i - 1], a[i, i], a[i, i + 1] = h[i - 1], 2.0 * (h[i - 1] + h[i]), h[i]
        rhs[i] = 6.0 * (slope[i] - slope[i - 1])
    a[0, 0], a[0, 1], a[0, 2] = h[1], -(h[0] + h[1]), h[0]
    a[n - 1, n - 3], a[n - 1, n - 2], a[n - 1, n - 1] = h[n - 2], -(h[n - 3] + h[n - 2]), h[n - 3]
    m = np.linalg.solve(a, rhs)
    out = np.empty((len(t), y.shape[1]))
    for i in range(len(t)):
        k = min(max(np.searchsorted(x, t[i], side="right") - 1, 0), n - 2)
        hk = h[k]
        left, right = x[k + 1] - t[i], t[i] - x[k]
        for d in range(y.shape[1]):
            out[i, d] = ((m[k, d] * left ** 3 + m[k + 1, d] * right ** 3) / (6.0 * hk)
                         + (y[k, d] / hk - m[k, d] * hk / 6.0) * left
                         + (y[k + 1, d] / hk - m[k + 1, d] * hk / 6.0) * right)
    return out
