"""Compiled (numba) kernels of mtp+'s whole-clip path searches: the Viterbi recursions, the
branch choice's acceleration costs and the depth votes.

The readable references are :func:`recon.mtp.branches.viterbi_reference`,
:func:`recon.mtp.branches.viterbi2_reference`,
:func:`recon.mtp.branches.accelerations_reference` and the numpy lines of
:func:`recon.mtp.depth.depth_scales`; these kernels do the same arithmetic in the same
order one state at a time (the same sums, numpy's ``argmin``: the first of equal costs,
a NaN before any number), so they agree bit for bit (``tests/recon/test_mtp_branches.py``,
``tests/recon/test_mtp_depth.py``). numpy's versions loop over frames in Python, one
small array operation per frame: on a 2,000-frame clip the branch choice and the depth
path cost 0.12 and 0.17 ms per frame that way.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy")
def _better(value, best):
    # numpy's argmin order: a NaN is the minimum, the first of equal values wins.
    if math.isnan(best):
        return False
    return math.isnan(value) or value < best


@njit(cache=True, nogil=True, error_model="numpy")
def viterbi_path(unary, transition, path):
    """Fill path (F,) with the states minimising unary (F, S) plus transition (F-1, S, S)."""
    n, s = unary.shape
    cost = unary[0].copy()
    new = np.empty(s)
    back = np.zeros((n, s), np.int64)
    for k in range(1, n):
        for j in range(s):
            best, arg = cost[0] + transition[k - 1, 0, j], 0
            for i in range(1, s):
                total = cost[i] + transition[k - 1, i, j]
                if _better(total, best):
                    best, arg = total, i
            back[k, j] = arg
            new[j] = best + unary[k, j]
        cost[:] = new
    best, arg = cost[0], 0
    for j in range(1, s):
        if _better(cost[j], best):
            best, arg = cost[j], j
    path[n - 1] = arg
    for k in range(n - 1, 0, -1):
        path[k - 1] = back[k, path[k]]


@njit(cache=True, nogil=True, error_model="numpy")
def viterbi2_path(unary, step, accel, path):
    """Fill path (F,), F >= 3, with the states minimising unary (F, S), step (F-1, S, S) and
    accel (F-2, S, S, S) costs (the chain over pairs of states, as viterbi2_reference)."""
    n, s = unary.shape
    cost = np.empty((s, s))
    for i in range(s):
        for j in range(s):
            cost[i, j] = unary[0, i] + step[0, i, j] + unary[1, j]
    new = np.empty((s, s))
    back = np.zeros((n, s, s), np.int64)
    for k in range(2, n):
        for i in range(s):
            for j in range(s):
                best, arg = cost[0, i] + accel[k - 2, 0, i, j], 0
                for h in range(1, s):
                    total = cost[h, i] + accel[k - 2, h, i, j]
                    if _better(total, best):
                        best, arg = total, h
                back[k, i, j] = arg
                new[i, j] = best + step[k - 1, i, j] + unary[k, j]
        cost[:, :] = new
    best, arg = cost[0, 0], 0
    for flat in range(1, s * s):
        if _better(cost[flat // s, flat % s], best):
            best, arg = cost[flat // s, flat % s], flat
    path[n - 2], path[n - 1] = arg // s, arg % s
    for k in range(n - 1, 1, -1):
        path[k - 2] = back[k, path[k - 1], path[k]]


@njit(cache=True, nogil=True, error_model="numpy")
def add_depth_votes(table, table_step, frames, image, frontal, scales, evidence):
    """Add to evidence (F, S) each vote's log likelihood at every scale (recon.mtp.depth).

    A vote v, of frame ``frames[v]``, is the table (n, n) read bilinearly (clipped to its
    grid, in steps of ``table_step``) at ``(image[v], frontal[v] / scales[s])``, both in
    noise stds, as ``depth._lookup``; the votes are added in order, as ``np.add.at``.
    """
    top = table.shape[0] - 1.001
    for v in range(frames.shape[0]):
        a = min(max(image[v] / table_step, 0.0), top)
        i = int(a)
        fa = a - i
        for s in range(scales.shape[0]):
            b = min(max(frontal[v] / scales[s] / table_step, 0.0), top)
            j = int(b)
            fb = b - j
            evidence[frames[v], s] += ((1 - fa) * (1 - fb) * table[i, j]
                                       + fa * (1 - fb) * table[i + 1, j]
                                       + (1 - fa) * fb * table[i, j + 1]
                                       + fa * fb * table[i + 1, j + 1])


@njit(cache=True, nogil=True, error_model="numpy")
def _squared_acceleration(x, k, a, b, c):
    # |x[k, a] - 2 x[k + 1, b] + x[k + 2, c]|^2, summed over the axes in numpy's order.
    total = 0.0
    for axis in range(3):
        d = (x[k, a, axis] - 2.0 * x[k + 1, b, axis]) + x[k + 2, c, axis]
        total += d * d
    return total


@njit(cache=True, nogil=True, error_model="numpy")
def limb_accelerations(mids, ends, weight, unit_sq, out):
    """Write ``weight * (A(mids) + A(ends)) / unit_sq`` into out (F - 2, S, S, S), A the
    squared second differences of candidate positions (F, S, 3) over three frames' states
    (the numpy lines of :func:`recon.mtp.branches.limb_problem`, element by element)."""
    s = mids.shape[1]
    for k in range(mids.shape[0] - 2):
        for a in range(s):
            for b in range(s):
                for c in range(s):
                    out[k, a, b, c] = weight * (_squared_acceleration(mids, k, a, b, c)
                                                + _squared_acceleration(ends, k, a, b, c)) / unit_sq
