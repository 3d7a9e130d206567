"""The "mtp+" whole-clip branch choice (recon.mtp.branches)."""

import numpy as np

from recon.camera import CAMERA_FROM_UPRIGHT, Camera
from recon.kinematics import forward_kinematics, matrices_from_euler, rotvecs_from_matrices
from recon.mtp import branches
from recon.mtp.branches import (accelerations_reference, body_axes, choose_branches,
                                 choose_branches_again, limit_penalty, ray_sphere, smoothed_labels, viterbi, viterbi2,
                                 viterbi2_reference, viterbi_reference)
from recon.mtp.compiled_paths import limb_accelerations
from recon.mtp.pose_prior import using_prior
from recon.skeleton import JOINT_INDEX as JI, JOINTS, default_skeleton

from .mtp_synthetic import BASE_EULER


def _high_knees(n_frames: int = 60, fps: float = 20.0):
    """Return (camera, skeleton, positions): a left thigh raised and lowered, seen from the front.

    The hip flexes from 5 to 75 degrees and the knee bends with it, so the thigh
    swings along the depth and comes near the image plane when lowered, where the
    branches meet and a per-frame choice can take the wrong one.
    """
    t = np.arange(n_frames) / fps
    euler = np.zeros((n_frames, len(JOINTS), 3))
    for name, value in BASE_EULER.items():
        euler[:, JI[name]] = value
    swing = np.sin(2 * np.pi * 0.8 * t)
    euler[:, JI["l_hip"], 0] = -40.0 + 35.0 * swing              # negative: thigh forward
    euler[:, JI["l_knee"], 0] = 10.0 + 40.0 * (1.0 - swing)
    return _posed_clip(euler)


def _posed_clip(euler):
    """Return (camera, skeleton, positions) of local Euler angles (F, 17, 3), facing the camera."""
    local = matrices_from_euler(euler)
    local[:, 0] = CAMERA_FROM_UPRIGHT
    skeleton = default_skeleton(1.75)
    root = np.tile([0.0, 0.0, 3.0], (euler.shape[0], 1))
    positions = forward_kinematics(skeleton, root, rotvecs_from_matrices(local))
    return Camera.default(focal_px=554.3), skeleton, positions


def _other_branch(positions, camera, frames):
    """Return positions with the left knee and ankle moved to their other ray-sphere points."""
    wrong = positions.copy()
    for parent, child in (("l_hip", "l_knee"), ("l_knee", "l_ankle")):
        p, c = JI[parent], JI[child]
        ray = wrong[frames, c] / np.linalg.norm(wrong[frames, c], axis=-1, keepdims=True)
        length = np.linalg.norm(positions[0, c] - positions[0, p])
        both = ray_sphere(ray, wrong[frames, p], length)
        far = np.linalg.norm(both - wrong[frames, c][:, None], axis=-1).argmax(axis=1)
        moved = both[np.arange(len(frames)), far]
        if child == "l_knee":
            # the ankle keeps its offset from the knee, then is put on its own wrong branch
            wrong[frames, JI["l_ankle"]] += moved - wrong[frames, c]
        wrong[frames, c] = moved
    return wrong


def test_true_motion_is_within_the_limits():
    camera, skeleton, truth = _high_knees()
    axes = body_axes(truth, "leg")
    pen = limit_penalty(truth[:, JI["l_hip"]], truth[:, JI["l_knee"]], truth[:, JI["l_ankle"]],
                        axes, "leg", 1.0)
    assert pen.max() < 1e-6


def test_posture_costs_charge_a_limb_on_its_wrong_branch():
    """A knee put on its other branch (bent forwards, the thigh behind) costs more under the
    limits and the shipped prior than the true motion; without a prior, the prior's part is 0."""
    camera, _, truth = _high_knees()
    wrong = _other_branch(truth, camera, np.arange(truth.shape[0]))
    prior, limits = branches.posture_costs(truth)
    wrong_prior, wrong_limits = branches.posture_costs(wrong)
    assert limits < 1e-6 < wrong_limits
    assert wrong_prior > prior + 1.0
    nan_frames = truth.copy()
    nan_frames[::2, JI["l_wrist"]] = np.nan            # frames with a NaN are left out
    assert np.isclose(branches.posture_costs(nan_frames)[1], 0.0)
    with using_prior(None):
        assert branches.posture_costs(wrong)[0] == 0.0
        assert branches.posture_costs(wrong)[1] == wrong_limits


def test_a_persisting_wrong_branch_is_put_back():
    camera, skeleton, truth = _high_knees()
    frames = np.arange(8, 40)
    start = _other_branch(truth, camera, frames)
    knee = JI["l_knee"]
    depth_sign = lambda x: np.sign(x[:, knee, 2] - x[:, JI["l_hip"], 2])
    clear = np.abs(truth[:, knee, 2] - truth[:, JI["l_hip"], 2]) > 0.05
    assert (depth_sign(start) != depth_sign(truth))[clear].sum() >= 10   # the wrong start flips
    with using_prior(None):     # the limits and smoothness alone (the prior: test_pose_prior)
        out = choose_branches(start, camera.project(truth), np.ones(truth.shape[:2]), camera,
                              skeleton)
    assert not (depth_sign(out) != depth_sign(truth))[clear].any()
    err = lambda x: np.linalg.norm(x - truth, axis=-1).mean()
    assert err(out) < 0.1 * err(start)


def test_a_wrong_branch_taken_while_the_label_is_hidden_is_put_back():
    """The knee's and ankle's labels are missing for a while, and the start (the per-frame
    solve, following its trend) took the other branch meanwhile and kept it after. A hidden
    label's joint keeps its two branches (its ray through the start's position), so the path
    can cross back where the limb comes near the image plane, as the truth does."""
    camera, skeleton, truth = _high_knees()
    frames = np.arange(8, 40)
    start = _other_branch(truth, camera, frames)
    points, confidence = camera.project(truth), np.ones(truth.shape[:2])
    hidden = np.arange(10, 22)
    for joint in ("l_knee", "l_ankle"):
        points[hidden, JI[joint]] = np.nan
        confidence[hidden, JI[joint]] = 0.0
    knee = JI["l_knee"]
    depth_sign = lambda x: np.sign(x[:, knee, 2] - x[:, JI["l_hip"], 2])
    clear = np.abs(truth[:, knee, 2] - truth[:, JI["l_hip"], 2]) > 0.05
    with using_prior(None):
        out = choose_branches(start, points, confidence, camera, skeleton)
    wrong = (depth_sign(out) != depth_sign(truth)) & clear
    assert (depth_sign(start) != depth_sign(truth))[clear].sum() >= 10
    assert not wrong.any()


def test_the_second_choice_puts_a_refined_clip_s_wrong_branch_back_and_keeps_the_right():
    """The second choice has no labels: its candidates lie on the rays through the
    (refined) positions themselves, so a mirrored stretch projects as the truth does."""
    camera, skeleton, truth = _high_knees()
    frames = np.arange(8, 40)
    start = truth.copy()
    hip, knee, ankle = JI["l_hip"], JI["l_knee"], JI["l_ankle"]
    rest = np.linalg.norm(truth[0, [knee, ankle]] - truth[0, [hip, knee]], axis=-1)
    rays = truth / np.linalg.norm(truth, axis=-1, keepdims=True)
    # the knee on its ray's other point around the hip, the ankle on its own ray around
    # the moved knee (or, where that ray passes out of the shin's reach, the nearest point)
    both = ray_sphere(rays[frames, knee], truth[frames, hip], rest[0])
    other = np.linalg.norm(both - truth[frames, knee][:, None], axis=-1).argmax(axis=1)
    start[frames, knee] = both[np.arange(len(frames)), other]
    both = ray_sphere(rays[frames, ankle], start[frames, knee], rest[1])
    start[frames, ankle] = both[:, 1]
    depth_sign = lambda x: np.sign(x[:, knee, 2] - x[:, hip, 2])
    clear = np.abs(truth[:, knee, 2] - truth[:, hip, 2]) > 0.05
    assert (depth_sign(start) != depth_sign(truth))[clear].sum() >= 10
    np.testing.assert_allclose(camera.project(start), camera.project(truth), atol=13.0)
    np.testing.assert_allclose(camera.project(start[:, knee]), camera.project(truth[:, knee]),
                               atol=1e-6)
    with using_prior(None):
        out = choose_branches_again(start, skeleton)
        kept = choose_branches_again(truth, skeleton)
    assert not (depth_sign(out) != depth_sign(truth))[clear].any()
    assert np.linalg.norm(out[:, knee] - truth[:, knee], axis=-1).max() < 0.01
    np.testing.assert_allclose(kept, truth, atol=1e-9)


def test_viterbi_finds_the_cheapest_path():
    rng = np.random.default_rng(41)
    unary = rng.random((5, 3))
    trans = rng.random((4, 3, 3))
    best = min(((unary[np.arange(5), p].sum() + trans[np.arange(4), p[:-1], p[1:]].sum(), tuple(p))
                for p in np.array(np.meshgrid(*[range(3)] * 5, indexing="ij")).reshape(5, -1).T))
    assert tuple(viterbi(unary, trans)) == best[1]


def test_second_order_viterbi_finds_the_cheapest_path():
    rng = np.random.default_rng(43)
    n, s = 6, 3
    unary, step, accel = rng.random((n, s)), rng.random((n - 1, s, s)), rng.random((n - 2, s, s, s))

    def cost(p):
        return (sum(unary[k, p[k]] for k in range(n)) + sum(step[k, p[k], p[k + 1]] for k in range(n - 1))
                + sum(accel[k, p[k], p[k + 1], p[k + 2]] for k in range(n - 2)))

    paths = np.array(np.meshgrid(*[range(s)] * n, indexing="ij")).reshape(n, -1).T
    best = min(paths, key=cost)
    assert tuple(viterbi2(unary, step, accel)) == tuple(best)


def test_compiled_viterbis_agree_with_numpy_ties_and_all():
    # integer costs make ties: both take the first of equal costs, as numpy's argmin
    rng = np.random.default_rng(47)
    for n in (1, 2, 3, 40):
        unary = rng.integers(0, 3, (n, 4)).astype(float)
        step = rng.integers(0, 3, (max(n - 1, 0), 4, 4)).astype(float)
        accel = rng.integers(0, 3, (max(n - 2, 0), 4, 4, 4)).astype(float)
        np.testing.assert_array_equal(viterbi(unary, step), viterbi_reference(unary, step))
        np.testing.assert_array_equal(viterbi2(unary, step, accel),
                                      viterbi2_reference(unary, step, accel))
    unary, trans = rng.random((300, 7)), rng.random((299, 7, 7))
    np.testing.assert_array_equal(viterbi(unary, trans), viterbi_reference(unary, trans))


def _thigh_through_the_image_plane(n_frames: int = 40, fps: float = 20.0):
    """Return (camera, skeleton, positions): a straight left leg swung from flexed to extended.

    The hip goes from 35 degrees of flexion to 25 of extension at a constant speed,
    so the thigh crosses the image plane once, mid-clip, as in walking.
    """
    euler = np.zeros((n_frames, len(JOINTS), 3))
    for name, value in BASE_EULER.items():
        euler[:, JI[name]] = value
    euler[:, JI["l_hip"], 0] = np.linspace(-35.0, 25.0, n_frames)
    euler[:, JI["l_knee"], 0] = 5.0
    return _posed_clip(euler)


def test_compiled_accelerations_are_numpy_bit_for_bit():
    rng = np.random.default_rng(7)
    mids, ends = rng.normal(size=(2, 300, 4, 3)) * 0.3 + [0.1, 0.2, 3.0]
    unit_sq = branches.ACCEL_M ** 2
    expected = branches.W_ACCEL * (accelerations_reference(mids)
                                   + accelerations_reference(ends)) / unit_sq
    out = np.empty((298, 4, 4, 4))
    limb_accelerations(mids, ends, branches.W_ACCEL, unit_sq, out)
    np.testing.assert_array_equal(out, expected)


def test_a_thigh_that_crosses_the_image_plane_is_not_bounced_back():
    # The first-order cost of the earlier branch choice kept the bounce here: in
    # discrete frames bouncing moves the knee less than crossing does.
    camera, skeleton, truth = _thigh_through_the_image_plane()
    knee, hip = JI["l_knee"], JI["l_hip"]
    depth = truth[:, knee, 2] - truth[:, hip, 2]
    assert depth[0] < -0.1 and depth[-1] > 0.1                   # in front, then behind
    bounced = _other_branch(truth, camera, np.flatnonzero(depth > 0.02))
    clear = np.abs(depth) > 0.05
    flipped = lambda x: np.sign(x[:, knee, 2] - x[:, hip, 2]) != np.sign(depth)
    assert flipped(bounced)[clear].sum() >= 10
    # the smoothness alone (the learned pose prior, fitted to people whose extended thigh
    # bends the knee, would charge this straight leg's extension)
    with using_prior(None):
        out = choose_branches(bounced, camera.project(truth), np.ones(truth.shape[:2]),
                              camera, skeleton, label_smoothing=0.0)
    assert not flipped(out)[clear].any()


def test_the_second_choice_no_longer_charges_a_crossing_for_the_gap_near_the_image_plane():
    # A refinement does not take a limb through the image plane: it rounds the crossing
    # into a bounce that keeps 6 cm from it, where the two ray-sphere points stay 12 cm
    # apart. Crossing to the other branch there jumps that gap: unshrunk, the
    # accelerations price the crossing at 7 times the bounce; shrunk (and a tenth of the
    # unshrunk cost added, REAL_SHARE) within half again of it.
    camera, skeleton, truth = _thigh_through_the_image_plane()
    hip, knee, ankle = JI["l_hip"], JI["l_knee"], JI["l_ankle"]
    lengths = [np.linalg.norm(truth[0, c] - truth[0, p]) for p, c in ((hip, knee), (knee, ankle))]
    u = (truth[:, knee] - truth[:, hip]) / lengths[0]
    uz = -np.sqrt(u[:, 2] ** 2 + 0.14 ** 2)                      # always in front, rounded
    u[:, :2] *= np.sqrt((1 - uz ** 2) / np.sum(u[:, :2] ** 2, axis=1))[:, None]
    u[:, 2] = uz
    bounced = truth.copy()
    bounced[:, knee] = truth[:, hip] + lengths[0] * u
    bounced[:, ankle] = bounced[:, knee] + lengths[1] * u
    depth = bounced[:, knee, 2] - bounced[:, hip, 2]
    assert -0.065 < depth.max() < -0.055
    vertex = int(np.argmax(depth))
    rays, seen = bounced / np.linalg.norm(bounced, axis=-1, keepdims=True), np.ones((40, 17), bool)

    def accelerations(shrink, path):
        problem = branches.limb_problem(bounced, rays, seen, skeleton, branches.LIMBS[0], None,
                                        shrink)
        return sum(problem.accel[k, path[k], path[k + 1], path[k + 2]] for k in range(38))

    with using_prior(None):
        near = branches.limb_problem(bounced, rays, seen, skeleton, branches.LIMBS[0]).near
    crossing = near.copy()
    crossing[vertex + 1:] = 3                                    # both joints' other points
    shrink = branches.GAP_SHRINK_AGAIN_M
    assert shrink > 0
    assert accelerations(0.0, crossing) > 5 * accelerations(0.0, near)
    assert accelerations(shrink, crossing) < 1.5 * accelerations(shrink, near)


def test_gap_shrunk_draws_each_pair_of_branches_together():
    rng = np.random.default_rng(3)
    mids = rng.normal(size=(50, 2, 3)) * 0.2 + [0.0, 0.0, 3.0]
    ends = rng.normal(size=(50, 2, 2, 3)) * 0.2 + [0.0, 0.3, 3.0]
    mid_s, end_s = np.repeat(mids, 2, axis=1), ends.reshape(50, 4, 3)
    mid_q, end_q = branches.gap_shrunk(mid_s, end_s, 0.1)
    gap = lambda m: np.linalg.norm(m[:, 0] - m[:, 1], axis=-1)
    before, after = gap(mids), gap(mid_q[:, ::2])
    np.testing.assert_allclose(after, np.maximum(before - 0.1, 0.0), atol=1e-12)
    np.testing.assert_allclose(mid_q[:, ::2].mean(axis=1), mids.mean(axis=1), atol=1e-12)
    ends_q = end_q.reshape(50, 2, 2, 3)
    np.testing.assert_allclose(gap(ends_q.reshape(100, 2, 3)),
                               np.maximum(gap(ends.reshape(100, 2, 3)) - 0.1, 0.0), atol=1e-12)
    # each end pair moves with its middle joint, then closes about its own centre
    shift = mid_q[:, ::2] - mids
    np.testing.assert_allclose(ends_q.mean(axis=2), ends.mean(axis=2) + shift, atol=1e-12)
    same = branches.gap_shrunk(mid_s, end_s, 0.0)
    assert same[0] is mid_s and same[1] is end_s


def test_smoothed_labels_average_the_seen_frames_only():
    rng = np.random.default_rng(53)
    points = rng.normal(size=(30, len(JOINTS), 2)) + np.arange(30)[:, None, None]
    seen = rng.random((30, len(JOINTS))) > 0.2
    points[~seen] = np.nan
    out = smoothed_labels(points, seen, 1.0)
    assert np.isnan(out[~seen]).all() and np.isfinite(out[seen]).all()
    # a linear trend survives the averaging; the noise shrinks
    trend = np.arange(30)[:, None, None] * np.ones((1, len(JOINTS), 2))
    inner = seen.copy()
    inner[:3], inner[-3:] = False, False
    assert np.std((out - trend)[inner]) < 0.8 * np.std((points - trend)[inner])
