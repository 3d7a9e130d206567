"""Numba kernels of blob-to-joint assignment: the cost matrix, and the unambiguous case.

:func:`cost_matrix` gives the costs of :func:`tracking.identity.assignment_costs` (the
numpy reference, which documents them) plus the tracker's blob-size term, in one pass over
the few same-coloured (joint, blob) pairs. :func:`unambiguous_choice` solves the common
case without the Hungarian algorithm: when every joint's cheapest blob within its gate is
a different blob, giving each joint that blob is the least-cost one-to-one assignment
(every joint is at its own minimum), which is what ``linear_sum_assignment`` would find.
"""

from __future__ import annotations

import numpy as np
from numba import njit

BARRED = 1e6
"""Cost of a pair that may never be chosen within a gate (another colour, beyond reach)."""


@njit(cache=True, nogil=True)
def cost_matrix(centroids, areas, blob_label, joint_label, predicted, bone_length, pairs,
                bone_reach, anchored, typical_area, bone_weight, area_cost_px):
    """Return the (J, N) costs of giving each blob to each joint, pixels of cost.

    Parameters
    ----------
    centroids : ndarray (N, 2), areas : ndarray (N,), blob_label : ndarray (N,) int
    joint_label : ndarray (J,) int, predicted : ndarray (J, 2) pixels
    bone_length, bone_reach : ndarray (J, J), pixels, NaN where unknown / unbounded
    pairs : ndarray (P, 2) int, (joint, neighbour), every bone from both ends
    anchored : ndarray (J,) bool, joints whose prediction limits their neighbours' reach
    typical_area : ndarray (J,), each joint's usual blob area, pixels (>= 1)
    bone_weight : weight of the mean bone-length change
    area_cost_px : cost per halving of a blob's area below the joint's usual area
    """
    n_joints, n_blobs = predicted.shape[0], centroids.shape[0]
    costs = np.empty((n_joints, n_blobs))
    # Each joint's bones (rows of ``pairs``, in their order): a few of the P per joint.
    first = np.zeros(n_joints + 1, np.int64)
    for p in range(pairs.shape[0]):
        first[pairs[p, 0] + 1] += 1
    for j in range(n_joints):
        first[j + 1] += first[j]
    own = np.empty(pairs.shape[0], np.int64)
    filled = first[:n_joints].copy()
    for p in range(pairs.shape[0]):
        own[filled[pairs[p, 0]]] = p
        filled[pairs[p, 0]] += 1
    for j in range(n_joints):
        for n in range(n_blobs):
            shrink = typical_area[j] / max(areas[n], 1.0)
            area_cost = area_cost_px * np.log2(max(shrink, 1.0))
            if joint_label[j] != blob_label[n]:  # another colour: barred, whatever the rest
                costs[j, n] = BARRED + area_cost
                continue
            cx, cy = centroids[n, 0], centroids[n, 1]
            dx, dy = cx - predicted[j, 0], cy - predicted[j, 1]
            cost = np.sqrt(dx * dx + dy * dy)
            change, known, too_far = 0.0, 0, False
            for i in range(first[j], first[j + 1]):
                nb = pairs[own[i], 1]
                if not np.isfinite(bone_length[j, nb]):
                    continue
                ex, ey = cx - predicted[nb, 0], cy - predicted[nb, 1]
                length = np.sqrt(ex * ex + ey * ey)
                change += abs(length - bone_length[j, nb])
                known += 1
                too_far |= anchored[nb] & (length > bone_reach[j, nb])  # False for NaN
            if known:
                cost += bone_weight * change / known
            if too_far or np.isnan(cost):
                cost = BARRED
            costs[j, n] = cost + area_cost
    return costs


@njit(cache=True, nogil=True)
def unambiguous_choice(costs, gates, rows, free):
    """Return each row's cheapest free column within its gate (-1: none) and whether no two
    rows chose the same column (then it is the least-cost one-to-one assignment).

    Parameters
    ----------
    costs : ndarray (J, N), gates : ndarray (J,)
    rows : ndarray (R,) int, the rows (joints) that choose now
    free : ndarray (N,) bool, the columns (blobs) still to be had
    """
    chosen = np.full(rows.shape[0], -1, np.int64)
    taken = np.zeros(costs.shape[1], np.bool_)
    unique = True
    for i in range(rows.shape[0]):
        j = rows[i]
        best, best_cost = -1, np.inf
        for n in range(costs.shape[1]):
            if free[n] and costs[j, n] <= gates[j] and costs[j, n] < best_cost:
                best, best_cost = n, costs[j, n]
        if best >= 0:
            unique &= not taken[best]
            taken[best] = True
        chosen[i] = best
    return chosen, unique


@njit(cache=True, nogil=True)
def choose_blobs(costs, gates, missing):
    """Return (joints, blobs, free, ok): each joint's cheapest blob within its gate, in two
    rounds (joints seen in the last frame first, then the missing ones from the blobs left).

    ``ok`` is False where two joints of a round want the same blob: then the caller solves
    that frame with ``linear_sum_assignment``. ``free`` (N,) bool marks the blobs left.
    """
    n_joints, n_blobs = costs.shape
    free = np.ones(n_blobs, np.bool_)
    joints = np.empty(n_joints, np.int64)
    blobs = np.empty(n_joints, np.int64)
    count = 0
    for seen_round in (True, False):
        start = count
        for j in range(n_joints):
            if (missing[j] == 0) != seen_round:
                continue
            best, best_cost = -1, np.inf
            for n in range(n_blobs):
                if free[n] and costs[j, n] <= gates[j] and costs[j, n] < best_cost:
                    best, best_cost = n, costs[j, n]
            if best < 0:
                continue
            for i in range(start, count):
                if blobs[i] == best:
                    return joints[:0], blobs[:0], free, False
            joints[count], blobs[count] = j, best
            count += 1
        for i in range(start, count):
            free[blobs[i]] = False
    return joints[:count], blobs[:count], free, True


@njit(cache=True, nogil=True)
def needs_closer_look(joints, blobs, free, centroids, areas, labels, usual_area,
                      partial_share, n_labels):
    """Return (len(joints),) bool: the joint's blob is much smaller than its usual area (a
    partly hidden label), or a spare blob of a colour just taken lies within two of the
    joint's radii (a fragment of it)."""
    taken = np.zeros(n_labels, np.bool_)
    for i in range(len(blobs)):
        taken[labels[blobs[i]]] = True
    closer = np.zeros(len(joints), np.bool_)
    for i in range(len(joints)):
        j, b = joints[i], blobs[i]
        closer[i] = areas[b] < partial_share * usual_area[j]
        reach = 2 * np.sqrt(max(usual_area[j], 1.0) / np.pi)
        for n in range(len(areas)):
            if free[n] and taken[labels[n]] and not closer[i]:
                dx, dy = centroids[b, 0] - centroids[n, 0], centroids[b, 1] - centroids[n, 1]
                closer[i] = np.sqrt(dx * dx + dy * dy) < reach
    return closer


@njit(cache=True, nogil=True)
def gather_fragments(col, free, labels, centroids, areas, reach):
    """Return the blobs making up one label: blob ``col`` and the free blobs of its colour
    within ``reach`` px of it (which are taken: ``free`` cleared), as (indices (K,), total
    area, x, y), the centroid area-weighted over them (``col``'s own where alone)."""
    parts = np.empty(len(areas) + 1, np.int64)
    parts[0] = col
    n = 1
    x, y = centroids[col, 0], centroids[col, 1]
    for k in range(len(areas)):  # usually none
        if free[k] and labels[k] == labels[col]:
            if np.hypot(centroids[k, 0] - x, centroids[k, 1] - y) < reach:
                parts[n] = k
                n += 1
                free[k] = False
    area, sum_x, sum_y = 0.0, 0.0, 0.0
    for i in range(n):
        area += areas[parts[i]]
        sum_x += centroids[parts[i], 0] * areas[parts[i]]
        sum_y += centroids[parts[i], 1] * areas[parts[i]]
    if n > 1:
        x, y = sum_x / area, sum_y / area
    return parts[:n], area, x, y


@njit(cache=True, nogil=True)
def exchange_splits(points, areas, flags, joint_label, recently_merged, predicted, pairs,
                    clean_length, margin_px):
    """Exchange, in place, the blobs of same-coloured joints that split the wrong way, as
    :func:`tracking.identity.resolve_splits` documents; return the pairs exchanged (E, 2)
    int64, in the order they were judged (j < k, by j then k).

    An exchange must fit the bones better than keeping them by ``margin_px``.
    """
    n = points.shape[0]
    found = np.empty(n, np.bool_)
    for j in range(n):
        found[j] = np.isfinite(points[j, 0])
    exchanged = np.empty((n * n, 2), np.int64)
    count = 0
    reference = np.empty((n, 2))
    for j in range(n):
        for k in range(j + 1, n):
            if not (found[j] and found[k]) or joint_label[j] != joint_label[k] or not (
                    recently_merged[j] or recently_merged[k]):
                continue
            for i in range(n):  # this frame's positions (as exchanged so far), else predictions
                source = points if found[i] else predicted
                reference[i, 0], reference[i, 1] = source[i, 0], source[i, 1]
            # A joint with no known bone counts 0 both ways: the other decides.
            kept = (_zero_nan(_bone_misfit(j, points[j], k, reference, pairs, clean_length))
                    + _zero_nan(_bone_misfit(k, points[k], j, reference, pairs, clean_length)))
            swapped = (_zero_nan(_bone_misfit(j, points[k], k, reference, pairs, clean_length))
                       + _zero_nan(_bone_misfit(k, points[j], j, reference, pairs, clean_length)))
            if swapped + margin_px < kept:
                for a in range(2):
                    points[j, a], points[k, a] = points[k, a], points[j, a]
                areas[j], areas[k] = areas[k], areas[j]
                flags[j], flags[k] = flags[k], flags[j]
                exchanged[count, 0], exchanged[count, 1] = j, k
                count += 1
    return exchanged[:count]


@njit(cache=True, nogil=True)
def _bone_misfit(j, position, other, reference, pairs, clean_length):
    """Return the summed change (px) of joint j's bones (but the one to ``other``) were it
    at ``position`` (2,); NaN where no bone of it is known."""
    total, known = 0.0, False
    for p in range(pairs.shape[0]):
        nb = pairs[p, 1]
        length = clean_length[j, nb]
        if (pairs[p, 0] != j or nb == other or not np.isfinite(length)
                or not np.isfinite(reference[nb, 0])):
            continue
        total += abs(np.hypot(position[0] - reference[nb, 0], position[1] - reference[nb, 1])
                     - length)
        known = True
    return total if known else np.nan


@njit(cache=True, nogil=True)
def _zero_nan(value):
    return 0.0 if np.isnan(value) else value


MERGE_BOTH_SHARE = 0.75
"""A blob at least this share of two same-coloured labels' usual sizes together holds both."""


@njit(cache=True, nogil=True)
def flag_merges(joint_label, predicted, points, areas, flags, merged_points, missing,
                usual_area, speed, merged_flag, continuing):
    """Flag, in place, joints whose blob swallowed that of another joint of its colour.

    A joint j lost this frame (and seen at most two frames ago) has merged with a
    same-coloured joint k when k's blob is 1.3 times k's usual size and j's prediction
    lies within 2.5 radii (+3 px) of it; or when k's blob holds both labels (at least
    :data:`MERGE_BOTH_SHARE` of their usual sizes together, and 1.6 times k's) and j's
    prediction lies within that reach plus twice j's speed (px/frame, ``speed`` (J,)): a
    fast limb's prediction is off by about its speed (a walker's knee passing the other
    side's wrist). Both get the merged centroid and ``merged_flag``, and no position.
    A joint merged in the last frame (``continuing`` (J,) bool) stays merged while its
    prediction lies within 4 radii, however long: hidden in the merge, its prediction
    drifts from the merged blob, and the joint left on it would sit on the merged
    centroid and carry its velocity into the split.
    """
    n = len(joint_label)
    for j in range(n):
        if np.isfinite(points[j, 0]) or (missing[j] > 2 and not continuing[j]):
            continue
        radii = 4.0 if continuing[j] else 2.5
        for k in range(n):
            if k == j or joint_label[k] != joint_label[j] or not np.isfinite(points[k, 0]):
                continue
            radius = np.sqrt(max(usual_area[k], 1.0) / np.pi)
            dx, dy = predicted[j, 0] - points[k, 0], predicted[j, 1] - points[k, 1]
            distance = np.sqrt(dx * dx + dy * dy)
            near = distance < radii * radius + 3 and areas[k] > 1.3 * usual_area[k]
            both = (areas[k] >= MERGE_BOTH_SHARE * (usual_area[j] + usual_area[k])
                    and areas[k] > 1.6 * usual_area[k] and usual_area[j] > 0
                    and distance < radii * radius + 3 + 2.0 * speed[j])
            if near or both:
                for i in (j, k):
                    merged_points[i, 0], merged_points[i, 1] = points[k, 0], points[k, 1]
                    flags[i] = merged_flag
                for i in (j, k):
                    points[i, 0] = points[i, 1] = np.nan


@njit(cache=True, nogil=True)
def assign_frame(centroids, areas, blob_label, joint_label, predicted, bone_length, pairs,
                 bone_reach, missing, usual_area, gates, bone_weight, area_cost_px,
                 partial_share, n_labels, detected_flag):
    """Return one frame's assignment in one call: :func:`cost_matrix`, :func:`choose_blobs`,
    the detections they give and :func:`needs_closer_look`.

    Returns
    -------
    points : ndarray (J, 2), the chosen blobs' centroids, NaN where none
    found_areas : ndarray (J,), their areas, 0 where none
    flags : ndarray (J,) uint8, ``detected_flag`` where a blob was chosen
    joints, blobs, free, closer, ok : as :func:`choose_blobs` and :func:`needs_closer_look`
        return them (``ok`` False: two joints want one blob; nothing is filled in)
    costs : ndarray (J, N), for the caller's ``linear_sum_assignment`` where not ``ok``
    """
    n_joints = predicted.shape[0]
    typical = np.empty(n_joints)
    for j in range(n_joints):
        typical[j] = max(usual_area[j], 1.0)
    costs = cost_matrix(centroids, areas, blob_label, joint_label, predicted, bone_length,
                        pairs, bone_reach, missing == 0, typical, bone_weight, area_cost_px)
    joints, blobs, free, ok = choose_blobs(costs, gates, missing)
    points = np.full((n_joints, 2), np.nan)
    found_areas = np.zeros(n_joints)
    flags = np.zeros(n_joints, np.uint8)
    closer = np.zeros(len(joints), np.bool_)
    if ok:
        for i in range(len(joints)):
            j, b = joints[i], blobs[i]
            points[j, 0], points[j, 1] = centroids[b, 0], centroids[b, 1]
            found_areas[j] = areas[b]
            flags[j] = detected_flag
        closer = needs_closer_look(joints, blobs, free, centroids, areas, blob_label,
                                   usual_area, partial_share, n_labels)
    return points, found_areas, flags, joints, blobs, free, closer, ok, costs


@njit(cache=True, nogil=True)
def combination_costs(choices, option_points, option_joints, pairs, share, n_joints):
    """Return (C,): for each combination of per-colour options, the sum of squared bone
    lengths divided by their share of body height (bones with an end missing skipped),
    as :func:`tracking.identity.initial_assignment` scores the first frame.

    Parameters
    ----------
    choices : ndarray (C, L) int, an option index per label
    option_points : ndarray (L, max options, max joints, 2), each option's joint positions
    option_joints : ndarray (L, max joints) int, the joints of each label (-1: padding)
    pairs : ndarray (B, 2) int, (child, parent); share : ndarray (B,)
    """
    costs = np.empty(choices.shape[0])
    points = np.empty((n_joints, 2))
    for c in range(choices.shape[0]):
        points[:] = np.nan
        for k in range(choices.shape[1]):
            for i in range(option_joints.shape[1]):
                j = option_joints[k, i]
                if j >= 0:
                    points[j, 0] = option_points[k, choices[c, k], i, 0]
                    points[j, 1] = option_points[k, choices[c, k], i, 1]
        total = 0.0
        for b in range(pairs.shape[0]):
            dx = points[pairs[b, 0], 0] - points[pairs[b, 1], 0]
            dy = points[pairs[b, 0], 1] - points[pairs[b, 1], 1]
            length = np.sqrt(dx * dx + dy * dy) / share[b]
            if not np.isnan(length):
                total += length * length
        costs[c] = total
    return costs
