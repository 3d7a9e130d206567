"""Metrics against hand-computed answers and independent references (scipy)."""

import numpy as np
import pytest
from scipy.spatial import procrustes
from scipy.spatial.transform import Rotation

from recon.metrics import (FLIP_LIMBS, MetricsError, flip_rate, jitter, limb_depth_flips, mpjpe,
                           mpjpe_per_joint, pa_mpjpe, pa_mpjpe_per_joint, residual_2d,
                           rigid_transform, root_error, summarize)
from recon.skeleton import JOINT_INDEX


def _random_clip(rng, frames=12, joints=17):
    """A body-sized random point cloud per frame, pelvis near the origin, metres."""
    return rng.normal(scale=0.4, size=(frames, joints, 3)) + [0.0, 0.0, 4.0]


def test_residual_2d_is_euclidean_and_nan_where_missing():
    pred = np.zeros((2, 17, 2))
    ref = np.zeros((2, 17, 2))
    ref[0, 3] = [3.0, 4.0]
    ref[1, 5] = np.nan
    res = residual_2d(pred, ref)
    assert res.shape == (2, 17)
    assert res[0, 3] == pytest.approx(5.0)
    assert np.isnan(res[1, 5]) and np.nansum(res) == pytest.approx(5.0)


def test_shape_mismatch_is_rejected_with_shapes():
    with pytest.raises(MetricsError, match=r"\(3, 17, 3\)"):
        mpjpe(np.zeros((3, 17, 3)), np.zeros((4, 17, 3)))


def test_rigid_transform_matches_scipy_align_vectors():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(30, 3))
    rot_true = Rotation.random(random_state=2)
    dst = rot_true.apply(src) + rng.normal(scale=0.05, size=src.shape)
    rot, t, s = rigid_transform(src, dst)
    # align_vectors solves the same Wahba problem for centred points.
    ref, _ = Rotation.align_vectors(dst - dst.mean(0), src - src.mean(0))
    assert np.allclose(rot, ref.as_matrix(), atol=1e-9)
    assert s == 1.0 and np.allclose(t, dst.mean(0) - rot @ src.mean(0))


def test_rigid_transform_recovers_scale_and_never_reflects():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(20, 3))
    rot_true = Rotation.random(random_state=4).as_matrix()
    rot, t, s = rigid_transform(src, 1.7 * src @ rot_true.T + [1, 2, 3], scale=True)
    assert s == pytest.approx(1.7) and np.allclose(rot, rot_true) and np.allclose(t, [1, 2, 3])
    mirrored = src * [-1.0, 1.0, 1.0]
    rot, _, _ = rigid_transform(src, mirrored)
    assert np.linalg.det(rot) == pytest.approx(1.0)


def test_mpjpe_forgives_one_rotation_and_per_frame_translation():
    rng = np.random.default_rng(5)
    truth = _random_clip(rng)
    rot = Rotation.random(random_state=6).as_matrix()
    pred = truth @ rot.T + rng.normal(size=(truth.shape[0], 1, 3))
    assert mpjpe(pred, truth) == pytest.approx(0.0, abs=1e-9)


def test_mpjpe_does_not_forgive_per_frame_rotation_but_pa_mpjpe_does():
    rng = np.random.default_rng(7)
    truth = _random_clip(rng)
    rots = Rotation.random(truth.shape[0], random_state=8).as_matrix()
    scales = rng.uniform(0.8, 1.2, size=truth.shape[0])
    pred = np.einsum("f,fij,fkj->fki", scales, rots, truth) + rng.normal(size=(truth.shape[0], 1, 3))
    assert mpjpe(pred, truth) > 100.0
    assert pa_mpjpe(pred, truth) == pytest.approx(0.0, abs=1e-9)


def test_mpjpe_by_hand_with_errors_that_leave_the_rotation_alone():
    # Frames 0 and 1 are the same pose; joint 4 is off by +10 cm in one and -10 cm in
    # the other, so the clip's cross-covariance, hence the rotation, is unchanged.
    rng = np.random.default_rng(9)
    truth = _random_clip(rng, frames=6)
    truth[1] = truth[0]
    pred = truth.copy()
    pred[0, 4] += [0.1, 0.0, 0.0]
    pred[1, 4] -= [0.1, 0.0, 0.0]
    errors = mpjpe_per_joint(pred, truth)
    assert errors[0, 4] == pytest.approx(100.0) and errors[1, 4] == pytest.approx(100.0)
    assert mpjpe(pred, truth) == pytest.approx(2 * 100.0 / (6 * 17))


def test_mpjpe_subtracts_the_pelvis_per_frame():
    rng = np.random.default_rng(10)
    truth = _random_clip(rng, frames=4)
    # With the pelvis at the centroid of the other joints, a shift of the pelvis
    # leaves the clip's cross-covariance symmetric, so the best rotation is the identity.
    truth[:, 0] = truth[:, 1:].mean(axis=1)
    pred = truth.copy()
    pred[:, JOINT_INDEX["pelvis"]] += [0.0, 0.05, 0.0]  # only the pelvis is off
    # Root-centring moves the error onto the 16 other joints, 50 mm each.
    errors = mpjpe_per_joint(pred, truth)
    assert errors[:, 0] == pytest.approx(np.zeros(4), abs=1e-9)
    assert np.allclose(errors[:, 1:], 50.0, atol=1e-6)


def test_pa_mpjpe_matches_scipy_procrustes_disparity():
    rng = np.random.default_rng(11)
    truth = _random_clip(rng, frames=5)
    pred = truth + rng.normal(scale=0.03, size=truth.shape)
    errors = pa_mpjpe_per_joint(pred, truth) / 1000.0
    for f in range(truth.shape[0]):
        # scipy standardises both sets; its disparity is our squared residual over
        # the truth's centred sum of squares (the scale on the prediction is free).
        _, _, disparity = procrustes(truth[f], pred[f])
        centred = truth[f] - truth[f].mean(axis=0)
        assert (errors[f] ** 2).sum() == pytest.approx(disparity * (centred ** 2).sum(), rel=1e-9)


def test_pa_mpjpe_leaves_out_nan_frames():
    rng = np.random.default_rng(12)
    truth = _random_clip(rng, frames=4)
    pred = truth.copy()
    pred[2] = np.nan
    assert np.isnan(pa_mpjpe_per_joint(pred, truth)[2]).all()
    assert pa_mpjpe(pred, truth) == pytest.approx(0.0, abs=1e-9)
    assert mpjpe(pred, truth) == pytest.approx(0.0, abs=1e-9)


def test_root_error_by_hand_for_a_scaled_square():
    # Truth: the corners of a 2 m square; prediction 10 % larger about the centre.
    # By symmetry the best rigid fit is the identity, leaving 0.1 * sqrt(2) m per corner.
    truth = np.array([[1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], [-1.0, 0.0, -1.0], [1.0, 0.0, -1.0]])
    pred = 1.1 * truth
    assert root_error(pred, truth) == pytest.approx(100.0 * np.sqrt(2.0))
    rot = Rotation.from_euler("y", 30, degrees=True).as_matrix()
    assert root_error(truth @ rot.T + [3.0, 1.0, -2.0], truth) == pytest.approx(0.0, abs=1e-9)


def test_jitter_of_constant_acceleration_is_that_acceleration():
    fps = 20.0
    t = np.arange(10) / fps
    accel = np.array([0.0, -1.2, 1.6])  # |a| = 2 m/s^2
    offsets = np.random.default_rng(13).normal(size=(1, 17, 3))
    pos = offsets + 0.5 * t[:, None, None] ** 2 * accel + t[:, None, None] * [0.3, 0, 0]
    assert jitter(pos, fps) == pytest.approx(2.0)
    still = offsets + t[:, None, None] * [1.0, 2.0, 3.0]
    assert jitter(still, fps) == pytest.approx(0.0, abs=1e-9)


def _limb_poses(frames: int) -> np.ndarray:
    """Poses whose every child is 10 cm further from the camera than its parent."""
    pos = np.zeros((frames, 17, 3))
    pos[..., 2] = 4.0
    depth = {"l_shoulder": 0, "l_elbow": 1, "l_wrist": 2, "r_shoulder": 0, "r_elbow": 1,
             "r_wrist": 2, "l_hip": 0, "l_knee": 1, "l_ankle": 2, "r_hip": 0, "r_knee": 1,
             "r_ankle": 2}
    for name, level in depth.items():
        pos[:, JOINT_INDEX[name], 2] += 0.1 * level
        pos[:, JOINT_INDEX[name], 0] = 0.2 * level  # apart in the image, as limbs are
    return pos


def test_flip_rate_by_hand():
    truth = _limb_poses(4)
    pred = truth.copy()
    wrist, elbow = JOINT_INDEX["l_wrist"], JOINT_INDEX["l_elbow"]
    pred[1, wrist, 2] = pred[1, elbow, 2] - 0.08   # clearly flipped: counts
    pred[2, wrist, 2] = pred[2, elbow, 2] - 0.03   # wrong side by 3 cm only: does not
    knee, hip = JOINT_INDEX["r_knee"], JOINT_INDEX["r_hip"]
    pred[3, knee, 2] = pred[3, hip, 2] - 0.10      # flipped knee...
    pred[3, JOINT_INDEX["r_ankle"], 2] = pred[3, knee, 2] + 0.10  # ...its shin stays right
    flips = limb_depth_flips(pred, truth)
    assert flips.shape == (4, len(FLIP_LIMBS))
    assert flips.sum() == 2
    assert flip_rate(pred, truth) == pytest.approx(0.5)


def test_flip_rate_ignores_limbs_the_truth_holds_near_parallel_to_the_image():
    truth = _limb_poses(2)
    truth[:, JOINT_INDEX["l_wrist"], 2] = truth[:, JOINT_INDEX["l_elbow"], 2] + 0.02
    pred = truth.copy()
    pred[:, JOINT_INDEX["l_wrist"], 2] = pred[:, JOINT_INDEX["l_elbow"], 2] - 0.2
    assert flip_rate(pred, truth) == 0.0
    # Along another depth axis the same arrays are judged in that direction.
    assert flip_rate(pred, truth, depth_axis=(0.0, 0.0, -1.0)) == 0.0


def test_summarize_collects_every_metric():
    rng = np.random.default_rng(14)
    truth = _random_clip(rng, frames=8)
    pred = truth + rng.normal(scale=0.01, size=truth.shape)
    ref = truth[..., :2] / truth[..., 2:] * 500.0
    pts = pred[..., :2] / pred[..., 2:] * 500.0
    out = summarize(pred, truth, 20.0, points_pred=pts, points_ref=ref)
    assert out["mpjpe_mm"] == pytest.approx(mpjpe(pred, truth))
    assert out["pa_mpjpe_mm"] == pytest.approx(pa_mpjpe(pred, truth))
    assert out["residual_2d_max_px"] == pytest.approx(residual_2d(pts, ref).max())
    assert out["jitter_ratio"] == pytest.approx(jitter(pred, 20.0) / jitter(truth, 20.0))
    assert 0.0 <= out["flip_rate"] <= 1.0 and out["frames"] == 8
    assert np.isnan(summarize(pred, truth, 20.0)["residual_2d_mean_px"])


def test_foot_slide_is_the_predicted_ankles_speed_where_the_truths_stand():
    from recon.metrics import foot_slide
    rng = np.random.default_rng(0)
    truth = np.repeat(rng.normal(size=(1, 17, 3)), 21, axis=0)
    left, right = JOINT_INDEX["l_ankle"], JOINT_INDEX["r_ankle"]
    truth[:, right, 0] += np.linspace(0.0, 2.0, 21)         # the right foot swings: 2 m/s
    pred = truth.copy()
    pred[:, left, 2] += np.linspace(0.0, 0.15, 21)          # the standing foot slides 0.15 m/s
    slide, slide_truth = foot_slide(pred, truth, fps=20.0)
    assert slide == pytest.approx(0.15) and slide_truth == pytest.approx(0.0)
    assert np.isnan(foot_slide(truth, truth + np.linspace(0, 5, 21)[:, None, None], 20.0)[0])
