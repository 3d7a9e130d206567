"""Numba kernels of :class:`tracking.motion_state.JointMotion`: the per-frame arithmetic.

Each kernel is a loop over the 17 joints (or their 16 bones) doing what the method of the
same purpose documents; one compiled call replaces a few dozen numpy calls on arrays of 17
elements, whose per-call overhead was most of the tracker's time after detection.
Arrays are (J, ...) in the marker set's joint order; pixels, x right, y down; velocities in
pixels per frame; NaN where unknown.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def predict_positions(last, velocity, missing, drift, body_step, damping):
    """Return (J, 2): a seen joint moves on at its damped velocity (summed over the frames
    since it was seen, :func:`tracking.identity.predict`); a hidden one by its carried drift
    and this frame's body step (or its own decaying velocity, where it has none)."""
    n = last.shape[0]
    predicted = np.empty((n, 2))
    for j in range(n):
        steps = missing[j] + 1
        gain = (1 - damping ** steps) / (1 - damping) if steps > 1 else 1.0
        decay = damping ** missing[j]
        for a in range(2):
            v = 0.0 if np.isnan(velocity[j, a]) else velocity[j, a]
            if missing[j] == 0:
                predicted[j, a] = last[j, a] + v * gain
            else:
                step = body_step[j, a] if np.isfinite(body_step[j, a]) else v * decay
                predicted[j, a] = last[j, a] + drift[j, a] + step
    return predicted


@njit(cache=True, nogil=True)
def windows_and_gates(area, speed, missing, max_gap, reach_after, gate_px, tracked_gate_px):
    """Return (J,) search-window half-sizes and (J,) assignment gates, pixels (see
    :meth:`~tracking.motion_state.JointMotion.half_windows` and ``gates``)."""
    n = area.shape[0]
    half = np.empty(n)
    gates = np.empty(n)
    for j in range(n):
        radius = np.sqrt(max(area[j], 1.0) / np.pi)
        lost = min(missing[j], max_gap)
        half[j] = 2.5 * radius + 12 + 1.5 * speed[j] + 6 * lost
        if missing[j] > reach_after:
            gates[j] = 8 * gate_px
        elif missing[j] == 0:
            gates[j] = min(gate_px, tracked_gate_px + 2 * radius + 2 * speed[j])
        else:
            gates[j] = gate_px + 10 * lost
    return half, gates


@njit(cache=True, nogil=True)
def bone_reach_matrix(bones, bone_share, bone_max, speed, factor, margin_px):
    """Return (J, J): the farthest (px) each joint may lie from each neighbour (NaN: no bound).

    The body height is the upper quartile of the heights the bones' longest 2D lengths
    imply (``bone_max / bone_share``); a bone reaches the larger of its share of that
    height and its own longest length, times ``factor``, plus ``margin_px`` and the
    neighbour's (column's) speed.
    """
    n = bone_max.shape[0]
    reach = np.full((n, n), np.nan)
    implied = np.empty(bones.shape[0])
    seen = 0
    for b in range(bones.shape[0]):
        longest = bone_max[bones[b, 0], bones[b, 1]]
        if np.isfinite(longest):
            implied[seen] = longest / bone_share[b]
            seen += 1
    if seen == 0:
        return reach
    height = _sorted(implied[:seen])[(3 * (seen - 1)) // 4]
    for b in range(bones.shape[0]):
        c, p = bones[b, 0], bones[b, 1]
        length = np.fmax(bone_share[b] * height, bone_max[c, p])
        reach[c, p] = factor * length + margin_px + speed[p]
        reach[p, c] = factor * length + margin_px + speed[c]
    return reach


@njit(cache=True, nogil=True)
def _sorted(values):
    """Return ``values`` sorted, NaN last (as ``np.sort``); an insertion sort, for the 16
    bones (numba compiles ``np.sort`` for seconds)."""
    out = values.copy()
    for i in range(1, len(out)):
        v = out[i]
        k = i
        while k > 0 and (np.isnan(out[k - 1]) and not np.isnan(v) or out[k - 1] > v):
            out[k] = out[k - 1]
            k -= 1
        out[k] = v
    return out


@njit(cache=True, nogil=True)
def follow_body(points, seen, last, missing, velocity, carrier, drift, body_step, damping):
    """Update, in place, each joint's body step and the drift of hidden joints.

    The body step of a joint is how its parent (``carrier`` row: whom it moves with) moved
    in this frame; where the parent was not seen in both frames, how the seen joints moved
    on average (the whole body walking on). A joint with no parent (the root, or a label
    outside the skeleton), or with nothing seen, is carried by its own velocity, decaying
    by ``damping`` per frame missing. A hidden joint's drift adds up its steps.
    """
    n = points.shape[0]
    both = seen & (missing == 0)
    everyone = np.zeros(2)
    n_both = 0
    for j in range(n):
        if both[j]:
            everyone += points[j] - last[j]
            n_both += 1
    everyone = everyone / n_both if n_both else np.full(2, np.nan)
    for j in range(n):
        count, has_parent = 0.0, False
        moved = np.zeros(2)
        for k in range(n):
            if carrier[j, k] != 0:
                has_parent = True
                if both[k]:
                    count += carrier[j, k]
                    moved += carrier[j, k] * (points[k] - last[k])
        decay = damping ** missing[j]
        for a in range(2):
            if count >= 1:
                body_step[j, a] = moved[a] / count
            else:
                body_step[j, a] = everyone[a] if has_parent else np.nan
            if seen[j]:
                drift[j, a] = 0.0
            else:
                v = 0.0 if np.isnan(velocity[j, a]) else velocity[j, a]
                step = body_step[j, a] if np.isfinite(body_step[j, a]) else v * decay
                drift[j, a] += step


@njit(cache=True, nogil=True)
def update_velocity_in_place(velocity, suspect, last, current, missing, max_change):
    """Update ``velocity`` and ``suspect`` in place as :func:`tracking.identity.update_velocity`
    returns them: a jump beyond ``max_change`` px/frame waits for a second frame."""
    for j in range(velocity.shape[0]):
        if not np.isfinite(current[j, 0]):
            continue
        nx = (current[j, 0] - last[j, 0]) / (missing[j] + 1)
        ny = (current[j, 1] - last[j, 1]) / (missing[j] + 1)
        dx, dy = nx - velocity[j, 0], ny - velocity[j, 1]
        change = np.hypot(0.0 if np.isnan(dx) else dx, 0.0 if np.isnan(dy) else dy)
        jump = missing[j] == 0 and np.isfinite(velocity[j, 0]) and change > max_change
        if not jump or suspect[j]:
            velocity[j, 0], velocity[j, 1] = nx, ny
        suspect[j] = jump and not suspect[j]


@njit(cache=True, nogil=True)
def record_sightings(points, seen, whole, areas, last, missing, area, bones, bone_length,
                     bone_max):
    """Update, in place, last positions, frames missing, usual areas (of labels seen whole)
    and the latest and longest 2D length of every bone seen at both ends."""
    for j in range(points.shape[0]):
        if seen[j]:
            last[j, 0], last[j, 1] = points[j, 0], points[j, 1]
            missing[j] = 0
        else:
            missing[j] += 1
        if whole[j]:
            area[j] = 0.8 * area[j] + 0.2 * areas[j] if area[j] > 0 else areas[j]
    for b in range(bones.shape[0]):
        c, p = bones[b, 0], bones[b, 1]
        if seen[c] and seen[p]:
            length = np.sqrt((points[c, 0] - points[p, 0]) ** 2
                             + (points[c, 1] - points[p, 1]) ** 2)
            bone_length[c, p] = bone_length[p, c] = length
            longest = np.fmax(bone_max[c, p], length)
            bone_max[c, p] = bone_max[p, c] = longest


@njit(cache=True, nogil=True)
def search_rects(predicted, half, missing, reach_after, pairs, reach, width, height):
    """Return (R, 4) int64 search rectangles (x0, y0, x1, y1), clipped to the image.

    One square of half-size ``half[j]`` round each predicted joint; a joint lost for longer
    than ``reach_after`` frames is also searched within its bone ``reach`` (J, J) of each
    neighbour (``pairs`` (P, 2): joint, neighbour) seen in the last frame, or, with none,
    over the box of all the squares.
    """
    n = predicted.shape[0]
    rects = np.empty((n + pairs.shape[0] + 1, 4), np.int64)
    count = 0
    box = np.array([np.inf, np.inf, -np.inf, -np.inf])
    for j in range(n):
        if not (np.isfinite(predicted[j, 0]) and np.isfinite(predicted[j, 1])):
            continue
        _put_rect(rects, count, predicted[j], half[j], width, height)
        for a in range(2):
            box[a] = min(box[a], predicted[j, a] - half[j])
            box[a + 2] = max(box[a + 2], predicted[j, a] + half[j])
        count += 1
    unbound = False
    for j in range(n):
        if missing[j] <= reach_after:
            continue
        bound = False
        for p in range(pairs.shape[0]):
            k = pairs[p, 1]
            if pairs[p, 0] == j and _bounds(k, j, predicted, missing, reach):
                _put_rect(rects, count, predicted[k], reach[j, k], width, height)
                count += 1
                bound = True
        unbound |= not bound
    if unbound and count:
        limits = (width, height, width, height)
        for a in range(4):
            edge = np.int64(np.floor(box[a] + (1 if a >= 2 else 0)))
            rects[count, a] = min(max(edge, 0), limits[a])
        count += 1
    return rects[:count]


@njit(cache=True, nogil=True)
def bound_by_bones(predicted, missing, pairs, reach):
    """Return (J,) bool: the joint has a neighbour seen in the last frame whose bone
    ``reach`` (J, J) bounds where it may be.

    The assignment bars a blob farther than that reach from the neighbour's prediction
    (:func:`tracking.identity_kernels.cost_matrix`), and :func:`search_rects` searches
    the square of that half-size round it: the whole frame holds no blob beyond those
    windows that such a joint could take.
    """
    bound = np.zeros(predicted.shape[0], np.bool_)
    for p in range(pairs.shape[0]):
        j, k = pairs[p, 0], pairs[p, 1]
        bound[j] |= _bounds(k, j, predicted, missing, reach)
    return bound


@njit(cache=True, nogil=True)
def whole_frame_due(points, missing, after, every, predicted, pairs, reach):
    """Return whether this frame needs a search of the whole frame: some joint not found in
    it (``points`` (J, 2), NaN) has been missing ``after - 1`` frames, or that and a
    multiple of ``every`` more, and no neighbour bounds where it may be
    (:func:`bound_by_bones`)."""
    bound = bound_by_bones(predicted, missing, pairs, reach)
    for j in range(points.shape[0]):
        if (not np.isfinite(points[j, 0]) and missing[j] % every == after - 1
                and not bound[j]):
            return True
    return False


@njit(cache=True, nogil=True)
def _bounds(k, j, predicted, missing, reach):
    """Return whether neighbour ``k``, seen in the last frame, bounds joint ``j``'s place."""
    return (missing[k] == 0 and np.isfinite(reach[j, k]) and np.isfinite(predicted[k, 0])
            and np.isfinite(predicted[k, 1]))


@njit(cache=True, nogil=True)
def _put_rect(rects, row, centre, half, width, height):
    rects[row, 0] = min(max(np.int64(np.floor(centre[0] - half)), 0), width)
    rects[row, 1] = min(max(np.int64(np.floor(centre[1] - half)), 0), height)
    rects[row, 2] = min(max(np.int64(np.floor(centre[0] + half + 1)), 0), width)
    rects[row, 3] = min(max(np.int64(np.floor(centre[1] + half + 1)), 0), height)


@njit(cache=True, nogil=True)
def plan_frame(last, velocity, missing, drift, body_step, damping, area, speed, max_gap,
               reach_after, gate_px, tracked_gate_px, bones, bone_share, bone_max,
               reach_factor, reach_margin_px):
    """Return (predicted, half windows, gates, bone reach) for the next frame in one call
    (:func:`predict_positions`, :func:`windows_and_gates`, :func:`bone_reach_matrix`)."""
    predicted = predict_positions(last, velocity, missing, drift, body_step, damping)
    half, gates = windows_and_gates(area, speed, missing, max_gap, reach_after, gate_px,
                                    tracked_gate_px)
    reach = bone_reach_matrix(bones, bone_share, bone_max, speed, reach_factor, reach_margin_px)
    return predicted, half, gates, reach


@njit(cache=True, nogil=True)
def advance(points, flags, areas, started, not_whole_flags, last, velocity, speed, suspect,
            missing, drift, body_step, carrier, area, bones, bone_length, bone_max, damping,
            max_change, partial_run, partial_ref, steady_frames):
    """Advance, in place, the motion state by one frame's detections (see
    :meth:`~tracking.motion_state.JointMotion.update`): body steps and drift, velocities,
    speeds, then the sightings. Blobs flagged with any of ``not_whole_flags`` (partial,
    merged) do not change a joint's usual area."""
    n = points.shape[0]
    seen = np.empty(n, np.bool_)
    whole = np.empty(n, np.bool_)
    for j in range(n):
        seen[j] = np.isfinite(points[j, 0])
        whole[j] = seen[j] and (flags[j] & not_whole_flags) == 0
        # A label seen only in part, at a steady size, for many frames running is most
        # likely just smaller now (the subject walked away): it learns its size again. A
        # label being covered or uncovered changes size and keeps its old one.
        if whole[j] or not seen[j]:
            partial_run[j] = 0
        elif partial_run[j] == 0 or abs(areas[j] - partial_ref[j]) > 0.2 * partial_ref[j]:
            partial_run[j], partial_ref[j] = 1, areas[j]  # a new run, or the cover changed
        else:
            partial_run[j] += 1
        if partial_run[j] >= steady_frames:
            whole[j] = True
    if started:
        follow_body(points, seen, last, missing, velocity, carrier, drift, body_step, damping)
        update_velocity_in_place(velocity, suspect, last, points, missing, max_change)
        for j in range(n):
            vx = 0.0 if np.isnan(velocity[j, 0]) else velocity[j, 0]
            vy = 0.0 if np.isnan(velocity[j, 1]) else velocity[j, 1]
            speed[j] = np.hypot(vx, vy)
    record_sightings(points, seen, whole, areas, last, missing, area, bones, bone_length,
                     bone_max)
