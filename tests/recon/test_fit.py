"""Fitting our skeleton to 3D positions: exact on generated motions, continuous, fast paths."""

import math

import numpy as np
import pytest

from recon import fit
from recon.fit import (FitError, continuous_rotvecs, fit_errors, motion_from_positions,
                       skeleton_for_positions)
from recon.kinematics import (forward_kinematics, matrices_from_euler, matrices_from_rotvecs,
                              unit_vectors)
from recon.skeleton import (DOF_AXES, JOINT_INDEX, Skeleton, SkeletonError, default_skeleton,
                            limits_array)


def generated_positions(n_frames=120, seed=0, bend_min_deg=10.0, height=1.7):
    """Positions of a random, smooth motion of our skeleton with our DOF, limbs bent."""
    rng = np.random.default_rng(seed)
    limits = limits_array()
    t = np.linspace(0, 1, n_frames)[:, None, None]
    start = rng.uniform(limits[:, :, 0], limits[:, :, 1])
    end = rng.uniform(limits[:, :, 0], limits[:, :, 1])
    angles = start + (end - start) * (0.5 - 0.5 * np.cos(np.pi * t))
    for name, axes in DOF_AXES.items():
        for i, axis in enumerate("xyz"):
            if axis not in axes:
                angles[:, JOINT_INDEX[name], i] = 0.0
    for name, axis, sign in (("l_elbow", 1, -1), ("r_elbow", 1, 1), ("l_knee", 0, 1),
                             ("r_knee", 0, 1)):
        a = angles[:, JOINT_INDEX[name], axis]
        angles[:, JOINT_INDEX[name], axis] = sign * np.maximum(np.abs(a), bend_min_deg)
    angles[:, 0] = np.linspace(0, 1, n_frames)[:, None] * rng.uniform(-400, 400, 3)
    root = np.cumsum(rng.normal(scale=0.01, size=(n_frames, 3)), axis=0) + [0, 1, 0]
    return forward_kinematics(default_skeleton(height), root, matrices_from_euler(angles))


def test_fit_is_exact_on_generated_motion():
    positions = generated_positions()
    motion = motion_from_positions(positions, fps=20.0)
    assert fit_errors(motion, positions).max() < 1e-6
    assert motion.n_frames == 120 and motion.fps == 20.0


def test_nearly_straight_limbs_stay_within_a_few_millimetres():
    positions = generated_positions(seed=1, bend_min_deg=0.0)
    motion = motion_from_positions(positions, fps=20.0)
    assert fit_errors(motion, positions).max() < 0.005


def test_skeleton_from_data_keeps_bone_lengths_and_hinge_axes():
    positions = generated_positions(seed=2)
    skeleton = skeleton_for_positions(positions)
    assert np.allclose(skeleton.bone_lengths, default_skeleton(1.7).bone_lengths, atol=1e-9)
    o = skeleton.offsets
    assert o[JOINT_INDEX["l_elbow"], 0] > 0 and o[JOINT_INDEX["r_wrist"], 0] < 0
    assert np.allclose(o[JOINT_INDEX["l_knee"], [0, 2]], 0) and o[JOINT_INDEX["l_knee"], 1] < 0
    assert skeleton.height == pytest.approx(default_skeleton(1.7).height, abs=0.02)


def test_hinge_joints_only_turn_about_their_axis():
    motion = motion_from_positions(generated_positions(seed=3), fps=20.0)
    local = matrices_from_rotvecs(motion.local_rotations)
    elbow = local[:, JOINT_INDEX["l_elbow"]]
    knee = local[:, JOINT_INDEX["r_knee"]]
    assert np.allclose(elbow[:, :, 1], [0, 1, 0], atol=1e-9)      # about local Y
    assert np.allclose(knee[:, :, 0], [1, 0, 0], atol=1e-9)       # about local X
    # Bends stay on the side the limits allow.
    assert np.all(elbow[:, 2, 0] >= -1e-9)   # left forearm turns towards +Z
    assert np.all(knee[:, 2, 1] >= -1e-9)     # sin(knee angle) >= 0: the shin turns backwards


def test_rotations_are_continuous_over_frames():
    motion = motion_from_positions(generated_positions(seed=4, n_frames=300), fps=60.0)
    jumps = np.linalg.norm(np.diff(motion.local_rotations, axis=0), axis=-1)
    assert jumps.max() < 0.5


def test_continuous_rotvecs_removes_2pi_jumps():
    angle = np.linspace(0.5, 6.0, 50)                       # through pi
    rv = np.zeros((50, 1, 3))
    rv[:, 0, 2] = np.where(angle > np.pi, angle - 2 * np.pi, angle)
    smooth = continuous_rotvecs(rv)
    assert np.allclose(smooth[:, 0, 2], angle)
    assert np.allclose(matrices_from_rotvecs(smooth), matrices_from_rotvecs(rv))


def test_given_skeleton_and_bad_inputs():
    positions = generated_positions(seed=5, n_frames=10)
    motion = motion_from_positions(positions[0], fps=20.0, skeleton=default_skeleton(1.7))
    assert motion.n_frames == 1 and fit_errors(motion, positions[:1]).max() < 1e-6
    bad = positions.copy()
    bad[3, 4] = np.nan
    with pytest.raises(FitError, match="frame 3"):
        motion_from_positions(bad, fps=20.0)
    with pytest.raises(FitError, match=r"\(F, 17, 3\)"):
        motion_from_positions(positions[:, :16], fps=20.0)
    with pytest.raises(FitError, match="fps"):
        motion_from_positions(positions, fps=0.0)
    twisted = default_skeleton().offsets.copy()
    twisted[JOINT_INDEX["l_elbow"]] = [0.2, 0.1, 0.0]
    with pytest.raises(SkeletonError, match="l_elbow"):
        motion_from_positions(positions, 20.0, skeleton=Skeleton(twisted))


def test_straight_and_hyperextended_limbs_keep_their_twist():
    n = 80
    angles = np.zeros((n, 17, 3))
    phase = np.linspace(0, 2 * np.pi, n)
    angles[:, JOINT_INDEX["l_shoulder"]] = [20.0, -30.0, 10.0]
    angles[:, JOINT_INDEX["l_elbow"], 1] = -20 * np.cos(phase) - 12    # to +8: hyperextended
    angles[:, JOINT_INDEX["r_hip"]] = [-30.0, 20.0, 5.0]
    angles[:, JOINT_INDEX["r_knee"], 0] = 15 * np.cos(phase) + 10      # to -5
    positions = forward_kinematics(default_skeleton(1.7), np.zeros((n, 3)),
                                   matrices_from_euler(angles))
    motion = motion_from_positions(positions, fps=20.0)
    assert fit_errors(motion, positions).max() < 0.003
    for joint in ("l_shoulder", "r_hip"):
        turn = np.linalg.norm(np.diff(motion.local_rotations[:, JOINT_INDEX[joint]], axis=0),
                              axis=-1)
        assert turn.max() < np.radians(10), joint


def _bend_directions_in_python(u, w, b_fb, along):
    # The reference: fit._bend_directions's pass over the frames in Python floats.
    s = np.linalg.norm(w, axis=-1)
    blend = fit._STRAIGHT_SIN * np.clip(1.0 - s / fit._STRAIGHT_SIN, 0.0, 1.0) ** 2
    side = np.cross(u, b_fb)
    out, twist = [], 0.0
    rows = zip(w.tolist(), b_fb.tolist(), side.tolist(), blend.tolist(), s.tolist(),
               (along > fit._HYPER_COS).tolist())
    for f, (wf, bf, sf, k, size, may_flip) in enumerate(rows):
        c, d = math.cos(twist), math.sin(twist)
        r = [c * bf[i] + d * sf[i] for i in range(3)]
        n = [wf[i] + k * r[i] for i in range(3)]
        h = [k * r[i] - wf[i] for i in range(3)]
        if f == 0:
            flip = wf[0] * r[0] + wf[1] * r[1] + wf[2] * r[2] < fit._HYPER_DOT * size
        else:
            norm_h = math.sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]) or 1e-12
            norm_n = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) or 1e-12
            flip = ((h[0] * r[0] + h[1] * r[1] + h[2] * r[2]) / norm_h
                    > (n[0] * r[0] + n[1] * r[1] + n[2] * r[2]) / norm_n)
        x = h if flip and may_flip else n
        out.append(x)
        twist = math.atan2(x[0] * sf[0] + x[1] * sf[1] + x[2] * sf[2],
                           x[0] * bf[0] + x[1] * bf[1] + x[2] * bf[2])
    return unit_vectors(np.array(out))


def test_compiled_bend_directions_are_the_python_pass_bit_for_bit():
    rng = np.random.default_rng(9)
    u = unit_vectors(rng.normal(size=(400, 3)))
    lower = unit_vectors(rng.normal(size=(400, 3)) + u * 6.0 * rng.random((400, 1)))
    lower[::7] = u[::7]                         # straight: the carried twist
    lower[3::7] = -unit_vectors(lower[3::7])    # bent back
    along = np.sum(lower * u, axis=-1)
    w = lower - along[:, None] * u
    b_fb = unit_vectors(np.cross(u, rng.normal(size=(400, 3))))
    np.testing.assert_array_equal(fit._bend_directions(u, w, b_fb, along),
                                  _bend_directions_in_python(u, w, b_fb, along))


def test_a_move_along_the_ray_puts_the_point_a_bone_length_away():
    origin = np.array([[0.1, 0.0, 4.0], [0.1, 0.0, 4.0], [0.0, 0.0, 4.0]])
    seen = np.array([[0.38, 0.0, 4.12], [0.38, 0.0, 3.88], [2.0, 0.0, 4.0]])
    move = fit._ray_move(seen, origin, 0.3)
    moved = seen * (1 + move / np.linalg.norm(seen, axis=1))[:, None]
    # reachable: 0.3 m from the origin, on the nearer of the two points (the same side)
    assert np.allclose(np.linalg.norm(moved[:2] - origin[:2], axis=1), 0.3, atol=1e-9)
    assert moved[0, 2] > 4.1 and moved[1, 2] < 3.9 and np.all(np.abs(move[:2]) < 0.02)
    assert abs(move[2]) == pytest.approx(fit.RAY_MOVE_M)   # far off its length: capped


def test_the_fit_on_rays_keeps_the_joints_images_where_bone_lengths_are_off():
    # Positions in camera coordinates whose bones are up to 2 % off the skeleton's, as a
    # soft refinement leaves them: the plain fit moves the children's images with the
    # length errors; fitted along the rays they stay where the positions project.
    positions = generated_positions(seed=3) + [0.0, -1.0, 4.0]
    skeleton = skeleton_for_positions(positions)
    rng = np.random.default_rng(3)
    wobbly = positions.copy()
    for j in range(1, 17):
        par = fit.PARENTS[j]
        scale = 1 + 0.02 * np.sin(np.linspace(0, 3, len(positions)) + rng.uniform(0, 6))
        wobbly[:, j:] += ((positions[:, j] - positions[:, par]) * (scale[:, None] - 1))[:, None]
    image = lambda x: x[..., :2] / x[..., 2:]            # normalised image coordinates
    errors = {}
    for on_rays in (False, True):
        motion = motion_from_positions(wobbly, 20.0, skeleton, on_rays=on_rays)
        fitted = forward_kinematics(skeleton, motion.root_positions,
                                    matrices_from_rotvecs(motion.local_rotations))
        errors[on_rays] = np.linalg.norm(image(fitted) - image(wobbly), axis=-1).mean()
    assert errors[True] < 0.6 * errors[False]
    exact = motion_from_positions(positions, 20.0, skeleton, on_rays=True)   # nothing to move
    assert fit_errors(exact, positions).max() < 1e-6


def test_the_fit_on_rays_slides_no_standing_ankle():
    # One posture held for 40 frames, its bones wobbling by up to 2 % as a refinement leaves
    # them, the left ankle kept in place (it stands): fitted along the rays, that ankle moves
    # from frame to frame unless its stance is given.
    frame = generated_positions(seed=4)[60] + [0.0, -1.0, 4.0]
    positions = np.repeat(frame[None], 40, axis=0)
    skeleton = skeleton_for_positions(positions)
    wobbly = positions.copy()
    for j in range(1, 17):
        par = fit.PARENTS[j]
        scale = 1 + 0.02 * np.sin(np.linspace(0, 6, 40) + j)
        wobbly[:, j:] += ((positions[:, j] - positions[:, par]) * (scale[:, None] - 1))[:, None]
    ankle = JOINT_INDEX["l_ankle"]
    wobbly[:, ankle] = positions[:, ankle]
    still = np.zeros((40, 2), dtype=bool)
    still[:, 0] = True
    slide = {}
    for given in (False, True):
        motion = motion_from_positions(wobbly, 20.0, skeleton, on_rays=True,
                                       still=still if given else None)
        fitted = forward_kinematics(skeleton, motion.root_positions,
                                    matrices_from_rotvecs(motion.local_rotations))
        slide[given] = np.linalg.norm(np.diff(fitted[:, ankle], axis=0), axis=1).mean()
    assert slide[True] < 0.75 * slide[False]
