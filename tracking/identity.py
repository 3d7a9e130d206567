"""Which blob is which joint: prediction, bone plausibility and one-to-one assignment.

Where several joints wear one colour, a blob's identity comes from three things
(../shared/TRACKING.md: motion alone swaps labels on approach-and-retreat):

* a constant-velocity prediction of every joint (:func:`predict`, :func:`update_velocity`;
  the tracker's :mod:`tracking.motion_state` carries hidden joints with the body);
* bone plausibility: a joint stays near its skeleton neighbours, at about the 2D bone
  length of the last frames, and never beyond what the bone can reach
  (:data:`PARENT_OF`, :data:`BONE_SHARE`, :func:`assignment_costs`);
* one-to-one assignment with ``scipy.optimize.linear_sum_assignment`` (:func:`assign`),
  blobs of another colour being barred.

In the first frame there is no prediction; :func:`initial_assignment` picks the
permutation per colour that makes the skeleton most compact (bones short relative to their
expected share of body height).

Joint names are the 17 canonical ones (``recon.skeleton.JOINTS``; tracking does not
import recon, so the tree is written here by name and a test checks it against recon).
Joints with other names simply have no bones.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import linear_sum_assignment

from .identity_kernels import combination_costs, exchange_splits

PARENT_OF: dict[str, str] = {
    "waist": "pelvis", "chest": "waist", "neck": "chest", "head": "neck",
    "l_shoulder": "chest", "l_elbow": "l_shoulder", "l_wrist": "l_elbow",
    "r_shoulder": "chest", "r_elbow": "r_shoulder", "r_wrist": "r_elbow",
    "l_hip": "pelvis", "l_knee": "l_hip", "l_ankle": "l_knee",
    "r_hip": "pelvis", "r_knee": "r_hip", "r_ankle": "r_knee",
}
"""The skeleton tree by canonical name: child -> parent (pelvis is the root)."""

BONE_SHARE: dict[str, float] = {
    "waist": 0.060, "chest": 0.100, "neck": 0.100, "head": 0.110,
    "l_shoulder": 0.162, "l_elbow": 0.186, "l_wrist": 0.146,
    "r_shoulder": 0.162, "r_elbow": 0.186, "r_wrist": 0.146,
    "l_hip": 0.058, "l_knee": 0.245, "l_ankle": 0.246,
    "r_hip": 0.058, "r_knee": 0.245, "r_ankle": 0.246,
}
"""Rest length of the bone ending at each joint, as a share of body height (recon's skeleton)."""

GATE_PX = 60.0
"""Default gate of :func:`assign` (pixels of cost: prediction plus bone terms); the tracker
sets each joint's own (:meth:`tracking.motion_state.JointMotion.gates`)."""

ACCELERATION_PX = 20.0
"""A change of velocity beyond this (px/frame, in one frame) waits for a second frame."""

BONE_WEIGHT = 0.5
"""Weight of the bone-length change, relative to the distance from the prediction."""


def bones(joints: tuple[str, ...]) -> np.ndarray:
    """Return an int array (B, 2) of (child, parent) joint indices for the known bones."""
    index = {name: i for i, name in enumerate(joints)}
    pairs = [(index[c], index[p]) for c, p in PARENT_OF.items() if c in index and p in index]
    return np.array(pairs, dtype=int).reshape(-1, 2)


def predict(last: np.ndarray, velocity: np.ndarray, frames_missing: np.ndarray,
            damping: float = 0.7) -> np.ndarray:
    """Return constant-velocity predictions (J, 2) for the next frame.

    Parameters
    ----------
    last : ndarray, shape (J, 2), last known position of each joint, pixels
    velocity : ndarray, shape (J, 2), pixels per frame at the last sighting (NaN: none)
    frames_missing : ndarray, shape (J,), frames since ``last`` was seen (0: last frame)
    damping : the velocity decays by this factor per missing frame, since a joint that
        is hidden rarely keeps its speed
    """
    steps = frames_missing + 1
    # Sum of the damped velocity over the frames since the last sighting.
    gain = np.where(steps > 1, (1 - damping ** steps) / (1 - damping), 1.0)
    return last + np.where(np.isnan(velocity), 0.0, velocity) * gain[:, None]


def update_velocity(velocity: np.ndarray, suspect: np.ndarray, last: np.ndarray,
                    current: np.ndarray, frames_missing: np.ndarray,
                    max_change: float = ACCELERATION_PX) -> tuple[np.ndarray, np.ndarray]:
    """Return the new velocity (J, 2) and which joints' latest jump is still suspect (J,).

    A velocity that changes by more than ``max_change`` px/frame in one frame is not
    believed at once: a single wrong detection would otherwise throw every later
    prediction off. If the next frame confirms it, it is taken. A joint seen again after
    missing frames gets the mean velocity over its gap.

    Parameters
    ----------
    velocity, last : ndarray, shape (J, 2), before this frame
    suspect : ndarray, shape (J,), bool, before this frame
    current : ndarray, shape (J, 2), this frame's detections (NaN: not seen)
    frames_missing : ndarray, shape (J,), frames missing before this one
    """
    seen = np.isfinite(current[:, 0])
    new = (current - last) / (frames_missing[:, None] + 1)
    difference = new - velocity
    change = np.hypot(*np.where(np.isnan(difference), 0.0, difference).T)
    jump = seen & (frames_missing == 0) & np.isfinite(velocity[:, 0]) & (change > max_change)
    take = seen & (~jump | suspect)
    velocity = np.where(take[:, None], new, velocity)
    return velocity, np.where(seen, jump & ~suspect, suspect)


def directed_bones(joints: tuple[str, ...]) -> np.ndarray:
    """Return an int array (2B, 2) of (joint, neighbour) pairs: every bone seen from both ends."""
    pairs = bones(joints)
    return np.concatenate([pairs, pairs[:, ::-1]]).reshape(-1, 2)


def assignment_costs(candidates: np.ndarray, candidate_label: np.ndarray,
                     joint_label: np.ndarray, predicted: np.ndarray, bone_length: np.ndarray,
                     pairs: np.ndarray, bone_reach: np.ndarray | None = None,
                     anchored: np.ndarray | None = None) -> np.ndarray:
    """Return the cost matrix (J, N) of giving each candidate blob to each joint.

    The cost is the distance from the joint's prediction plus ``BONE_WEIGHT`` times the
    mean change (px) of its bone lengths, measured to its neighbours' predictions. A blob
    of another colour than the joint's costs 1e6 (never chosen within a gate), and so does
    a blob farther from an anchored neighbour than that bone can reach.

    Parameters
    ----------
    candidates : ndarray, shape (N, 2), blob centroids, pixels
    candidate_label : ndarray, shape (N,), label index of each blob
    joint_label : ndarray, shape (J,), label index of each joint
    predicted : ndarray, shape (J, 2), predicted positions, pixels
    bone_length : ndarray, shape (J, J), last 2D length of each bone (NaN: unknown)
    pairs : ndarray, shape (P, 2), from :func:`directed_bones`
    bone_reach : ndarray, shape (J, J), the farthest (px) a joint can be from a neighbour
        (NaN: unknown); None for no such limit
    anchored : ndarray, shape (J,), bool: joints whose prediction is trusted enough to
        limit their neighbours' reach (seen in the last frame)
    """
    dist = np.sqrt(((candidates[None, :, :] - predicted[:, None, :]) ** 2).sum(axis=2))
    known_length = bone_length[pairs[:, 0], pairs[:, 1]]
    known = np.isfinite(known_length)
    if known.any():
        p = pairs[known]
        lengths = np.sqrt(((candidates[None, :, :] - predicted[p[:, 1], None, :]) ** 2).sum(axis=2))
        change = np.abs(lengths - known_length[known][:, None])
        share = np.zeros((len(predicted), len(p)))
        share[p[:, 0], np.arange(len(p))] = 1.0
        share /= np.maximum(share.sum(axis=1, keepdims=True), 1.0)
        dist = dist + BONE_WEIGHT * (share @ change)
        if bone_reach is not None and anchored is not None:
            reach = bone_reach[p[:, 0], p[:, 1]]
            limit = np.isfinite(reach) & anchored[p[:, 1]]
            too_far = lengths[limit] > reach[limit][:, None]
            rows = np.repeat(p[limit, 0], too_far.shape[1])
            cols = np.tile(np.arange(too_far.shape[1]), len(too_far))
            dist[rows[too_far.ravel()], cols[too_far.ravel()]] = 1e6
    dist[joint_label[:, None] != candidate_label[None, :]] = 1e6
    return np.where(np.isnan(dist), 1e6, dist)


def assign(costs: np.ndarray, gate: float | np.ndarray = GATE_PX) -> list[tuple[int, int]]:
    """Return the one-to-one (row, column) pairs of least total cost, each within its gate.

    ``gate`` is one cost limit for all rows or an array (rows,) of limits per row.
    """
    if costs.size == 0:
        return []
    gates = np.broadcast_to(np.asarray(gate, float), (costs.shape[0],))
    # Each row may also take "no blob", at one price for all rows (the widest gate): a
    # refused pair never steals a blob another row could take, and a row with a wider
    # gate gets no advantage from it; only the costs decide who takes a blob.
    none = np.full((len(gates), len(gates)), np.inf)
    np.fill_diagonal(none, gates.max())
    limited = np.where(costs <= gates[:, None], costs, np.inf)
    rows, cols = linear_sum_assignment(np.concatenate([limited, none], axis=1))
    return [(int(r), int(c)) for r, c in zip(rows, cols) if c < costs.shape[1]]


def initial_assignment(joints: tuple[str, ...], joint_label: np.ndarray,
                       blobs_per_label: list[np.ndarray], max_combinations: int = 200_000
                       ) -> np.ndarray:
    """Return first-frame positions (J, 2) (NaN where no blob is left) from the blobs per colour.

    Chooses how each colour's blobs go to its joints so that the bones, divided by their
    expected share of body height, have the least sum of squares: a wrong identity makes
    some bone far too long. All combinations are tried when there are at most
    ``max_combinations``; otherwise one colour at a time is re-chosen until nothing changes.

    Parameters
    ----------
    joints : joint names
    joint_label : ndarray, shape (J,), each joint's label index
    blobs_per_label : per label, an array (N, 2) of blob centroids (largest blobs first)
    """
    labels = [(np.flatnonzero(joint_label == k), np.asarray(b, float).reshape(-1, 2))
              for k, b in enumerate(blobs_per_label)]
    options = [_label_options(ids, blobs) for ids, blobs in labels]
    pairs = bones(joints)
    share = np.array([BONE_SHARE.get(joints[c], 0.15) for c, _ in pairs])

    # Every label's options, padded to one array for the compiled scoring of combinations.
    most_options = max(len(o) for o in options)
    most_joints = max(max(len(ids) for ids, _ in labels), 1)
    option_points = np.full((len(labels), most_options, most_joints, 2), np.nan)
    option_joints = np.full((len(labels), most_joints), -1)
    for k, (ids, _) in enumerate(labels):
        option_points[k, :len(options[k]), :len(ids)] = options[k]
        option_joints[k, :len(ids)] = ids

    def costs(choices: np.ndarray) -> np.ndarray:  # (C, L) option indices -> (C,)
        return combination_costs(np.ascontiguousarray(choices, dtype=np.int64), option_points,
                                 option_joints, pairs, share, len(joints))

    sizes = [len(o) for o in options]
    if np.prod(sizes, dtype=float) <= max_combinations:
        grid = np.indices(sizes).reshape(len(sizes), -1).T
        best = grid[np.argmin(costs(grid))]
    else:
        best = _coordinate_descent(sizes, costs)
    points = np.full((len(joints), 2), np.nan)
    for k, (ids, _) in enumerate(labels):
        if ids.size:
            points[ids] = options[k][best[k]]
    return points


def _label_options(ids: np.ndarray, blobs: np.ndarray) -> np.ndarray:
    """Return (n_options, len(ids), 2): every one-to-one way of giving blobs to joints ``ids``.

    Joints left without a blob (fewer blobs than joints) get NaN.
    """
    blobs = blobs[:len(ids) + 2]  # false blobs are small: keep the largest few
    padded = np.concatenate([blobs, np.full((max(0, len(ids) - len(blobs)), 2), np.nan)])
    perms = list(itertools.permutations(range(len(padded)), len(ids)))
    return padded[np.array(perms, int).reshape(len(perms), len(ids))]


def _coordinate_descent(sizes: list[int], costs, sweeps: int = 6) -> np.ndarray:
    choice = np.zeros(len(sizes), int)
    for _ in range(sweeps):
        before = choice.copy()
        for label, n in enumerate(sizes):
            trials = np.repeat(choice[None], n, axis=0)
            trials[:, label] = np.arange(n)
            choice[label] = int(np.argmin(costs(trials)))
        if np.array_equal(before, choice):
            break
    return choice


SPLIT_WINDOW = 10
"""Frames after a merge of two same-coloured labels in which their split is checked."""

SPLIT_MARGIN_PX = 3.0
"""An exchange of two split labels must fit the bones better by this much (px)."""


def clean_bone_lengths(clean: np.ndarray, bone_length: np.ndarray,
                       recently_merged: np.ndarray) -> None:
    """Copy, in place, into ``clean`` (J, J) the bone lengths (J, J) of bones neither of
    whose joints merged recently (``recently_merged`` (J,) bool): the lengths a split is
    judged by, since a merged blob's centroid makes its joints' bones wrong."""
    both = ~recently_merged[:, None] & ~recently_merged[None, :] & np.isfinite(bone_length)
    clean[both] = bone_length[both]


def resolve_splits(points: np.ndarray, areas: np.ndarray, flags: np.ndarray,
                   joint_label: np.ndarray,
                   recently_merged: np.ndarray, predicted: np.ndarray, pairs: np.ndarray,
                   clean_length: np.ndarray) -> list[tuple[int, int]]:
    """Exchange, in place, the blobs of two same-coloured joints that split the wrong way.

    While two labels of one colour are merged, the one joint still placed sits on the
    merged centroid and its velocity points at the other; when the blobs part, the
    prediction then gives each joint the other's blob, and since bone lengths follow the
    tracks the exchange would last. So for every pair of same-coloured joints both found,
    at least one merged within :data:`SPLIT_WINDOW` frames, the two ways of giving them
    their blobs are compared by how well each joint keeps the bone lengths it had before
    the merge (``clean_length``) to its other neighbours (this frame's positions, else
    predictions); the bone between the two is left out, as it is the same either way.

    Parameters
    ----------
    points : ndarray, shape (J, 2), this frame's detections, pixels (NaN: none); changed
    areas, flags : ndarray, shape (J,), their blob areas and flags; exchanged with them
    joint_label : ndarray, shape (J,), label index of each joint
    recently_merged : ndarray, shape (J,), bool
    predicted : ndarray, shape (J, 2), this frame's predictions, pixels
    pairs : ndarray, shape (P, 2), (joint, neighbour) from :func:`directed_bones`
    clean_length : ndarray, shape (J, J), px (NaN: unknown)

    Returns
    -------
    list of (j, k), the pairs exchanged
    """
    exchanged = exchange_splits(points, areas, flags, joint_label, recently_merged, predicted,
                                pairs, clean_length, SPLIT_MARGIN_PX)
    return [(int(j), int(k)) for j, k in exchanged]
