"""The tracker's motion state: its compiled arithmetic against the numpy functions it
replaces, and how hidden joints are carried."""

import numpy as np

from recon.skeleton import JOINTS
from tracking.flags import TrackFlag
from tracking.identity import BONE_SHARE, predict, update_velocity
from tracking.motion_kernels import update_velocity_in_place
from tracking.motion_state import (BONE_REACH_FACTOR, BONE_REACH_PX, STEADY_PARTIAL_FRAMES,
                                   JointMotion)


def moving_state(seed: int, frames: int = 6) -> tuple[JointMotion, np.ndarray]:
    """Return a JointMotion fed ``frames`` frames of a drifting figure, and its last points."""
    rng = np.random.default_rng(seed)
    motion = JointMotion(JOINTS)
    points = rng.uniform(100, 400, (len(JOINTS), 2))
    flags = np.full(len(JOINTS), TrackFlag.DETECTED, np.uint8)
    for _ in range(frames):
        points = points + rng.normal(0, 3, points.shape)
        seen = points.copy()
        seen[rng.random(len(JOINTS)) < 0.2] = np.nan
        motion.update(seen, flags, rng.uniform(60, 90, len(JOINTS)))
    return motion, points


def test_seen_joints_are_predicted_as_by_constant_velocity():
    motion, _ = moving_state(0)
    expected = predict(motion.last, motion.velocity, motion.missing, 0.7)
    seen = motion.missing == 0
    assert seen.any() and (~seen).any()
    assert np.allclose(motion.predict()[seen], expected[seen])


def test_a_hidden_joint_moves_with_its_seen_parent():
    motion = JointMotion(JOINTS)
    flags = np.full(len(JOINTS), TrackFlag.DETECTED, np.uint8)
    points = np.stack([np.arange(len(JOINTS)) * 20.0 + 50, np.full(len(JOINTS), 200.0)], 1)
    areas = np.full(len(JOINTS), 80.0)
    motion.update(points, flags, areas)
    elbow, wrist = JOINTS.index("l_elbow"), JOINTS.index("l_wrist")
    step = np.array([5.0, -3.0])
    for k in range(1, 4):
        moved = points + k * step
        moved[wrist] = np.nan  # hidden in every later frame
        motion.update(moved, flags, areas)
    # The elbow moved 3 steps and goes on; the hidden wrist went, and goes, with it.
    assert np.allclose(motion.predict()[elbow], points[elbow] + 4 * step)
    assert np.allclose(motion.predict()[wrist], points[wrist] + 4 * step)


def test_velocity_update_matches_the_numpy_rule():
    rng = np.random.default_rng(3)
    for _ in range(20):
        velocity = rng.normal(0, 15, (17, 2))
        velocity[rng.random(17) < 0.2] = np.nan
        suspect = rng.random(17) < 0.3
        last = rng.uniform(0, 600, (17, 2))
        current = last + rng.normal(0, 20, (17, 2))
        current[rng.random(17) < 0.2] = np.nan
        missing = rng.integers(0, 3, 17)
        expected_v, expected_s = update_velocity(velocity, suspect, last, current, missing)
        update_velocity_in_place(velocity, suspect, last, current, missing, 20.0)
        assert np.allclose(velocity, expected_v, equal_nan=True)
        assert np.array_equal(suspect, expected_s)


def test_bone_reach_follows_the_body_height_the_bones_imply():
    motion, _ = moving_state(5)
    child, parent = motion.bones[:, 0], motion.bones[:, 1]
    longest = motion.bone_max[child, parent]
    share = np.array([BONE_SHARE[JOINTS[c]] for c in child])
    height = np.sort(longest / share)[(3 * (len(share) - 1)) // 4]
    bone = np.fmax(share * height, longest)
    reach = motion.bone_reach()
    assert np.allclose(reach[child, parent],
                       BONE_REACH_FACTOR * bone + BONE_REACH_PX + motion.speed[parent])
    assert np.allclose(reach[parent, child],
                       BONE_REACH_FACTOR * bone + BONE_REACH_PX + motion.speed[child])
    assert np.isnan(reach[0, JOINTS.index("head")])


def test_windows_and_gates_widen_while_a_joint_is_missing():
    motion, _ = moving_state(1, frames=2)
    half, gates = motion.windows_and_gates()
    lost = JointMotion(JOINTS)
    lost.__dict__.update({k: v.copy() if isinstance(v, np.ndarray) else v
                          for k, v in motion.__dict__.items()})
    tracked = motion.missing == 0
    assert tracked.sum() >= 10
    lost.missing = np.where(tracked, lost.reach_after, motion.missing)
    lost_half, lost_gates = lost.windows_and_gates()
    assert np.all(lost_half[tracked] > half[tracked]) and np.all(lost_gates[tracked] > gates[tracked])
    lost.missing = motion.missing + 3
    assert np.all(lost.half_windows() > half)
    # lost for longer than reach_after: found anywhere its bones allow
    lost.missing = motion.missing + lost.reach_after + 1
    assert np.all(lost.gates() == lost.gates().max())


def _partial_run(blob_areas: np.ndarray) -> float:
    """Return the usual area of a joint first seen whole at 120 px, then in part at
    ``blob_areas`` (one per frame)."""
    motion = JointMotion(JOINTS)
    points = np.full((len(JOINTS), 2), 200.0) + np.arange(len(JOINTS))[:, None]
    whole = np.full(len(JOINTS), TrackFlag.DETECTED, np.uint8)
    areas = np.full(len(JOINTS), 120.0)
    motion.update(points, whole, areas)
    partial = whole.copy()
    partial[0] |= np.uint8(TrackFlag.PARTIAL)
    for area in blob_areas:
        areas[0] = area
        motion.update(points, partial, areas)
    return float(motion.area[0])


def test_a_label_seen_smaller_for_long_at_a_steady_size_learns_its_size():
    rng = np.random.default_rng(3)
    steady = 60.0 + rng.uniform(-3, 3, STEADY_PARTIAL_FRAMES + 20)
    assert _partial_run(steady) < 70.0  # it learnt a size near 60 px
    assert _partial_run(steady[:STEADY_PARTIAL_FRAMES - 2]) == 120.0  # too short: kept


def test_a_label_being_covered_keeps_its_size():
    shrinking = np.linspace(110.0, 30.0, 3 * STEADY_PARTIAL_FRAMES)  # a cover sliding over
    assert _partial_run(shrinking) == 120.0
