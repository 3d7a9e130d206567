"""First-frame posing math: a pose faces the camera, respects limits, follows drags, lands on labels."""

import numpy as np
import pytest

from app.gui.posing import (Pose, PoseError, angle_bounds, default_pose, drag_joint, fit_to_labels,
                            free_axes,
                            place_on_labels, pose_from_rotvecs)
from recon.camera import Camera
from recon.skeleton import JOINT_INDEX, JOINTS, PARENTS

CAMERA = Camera.default()
J = JOINT_INDEX


def random_pose(rng) -> Pose:
    pose = default_pose()
    for j in range(1, len(JOINTS)):
        bounds = angle_bounds(j)
        pose = pose.with_angles(j, rng.uniform(bounds[:, 0], bounds[:, 1]) * 0.5)
    return pose


def test_default_pose_stands_upright_facing_the_camera():
    px = default_pose().projected(CAMERA)
    assert px[J["head"], 1] < px[J["pelvis"], 1] < px[J["l_ankle"], 1]  # image y is down
    assert px[J["l_wrist"], 0] > px[J["pelvis"], 0] > px[J["r_wrist"], 0]  # facing us: left on the right
    assert np.allclose(px[J["pelvis"]], [CAMERA.cx, CAMERA.cy])


def test_pelvis_angles_count_from_upright_facing_the_camera():
    pose = default_pose()
    assert np.allclose(np.abs(pose.rotvecs()[0]), [np.pi, 0, 0])  # as the reconstructor takes it
    lean = pose.with_angles(0, [20, 0, 0]).positions()
    assert lean[J["head"], 2] < pose.positions()[J["head"], 2] - 0.2  # forward: towards us
    turn = pose.with_angles(0, [0, 90, 0]).positions()
    assert abs(turn[J["l_shoulder"], 0] - turn[J["r_shoulder"], 0]) < 1e-9  # side on


def test_angles_are_clamped_to_the_joint_limits_and_locked_axes():
    pose = default_pose().with_angles(J["l_elbow"], [30.0, -300.0, 10.0])
    assert np.allclose(pose.euler_deg[J["l_elbow"]], [0.0, -135.0, 0.0])
    assert free_axes(J["l_knee"]) == (0,) and free_axes(J["head"]) == ()


def test_rotvec_round_trip_keeps_the_positions():
    pose = random_pose(np.random.default_rng(1))
    again = pose_from_rotvecs(pose.offsets, pose.root_position, pose.rotvecs())
    assert np.allclose(again.positions(), pose.positions(), atol=1e-9)


@pytest.mark.parametrize("joint", ["l_elbow", "r_knee", "l_wrist", "head"])
def test_dragging_a_joint_to_where_a_reachable_pose_puts_it(joint):
    rng = np.random.default_rng(JOINTS.index(joint))
    goal = random_pose(rng)
    start = goal.with_angles(PARENTS[J[joint]], [0.0, 0.0, 0.0])
    target = goal.projected(CAMERA)[J[joint]]
    moved = drag_joint(start, CAMERA, J[joint], target)
    assert np.linalg.norm(moved.projected(CAMERA)[J[joint]] - target) < 0.5
    others = [j for j in range(len(JOINTS)) if j != PARENTS[J[joint]]]
    assert np.allclose(moved.euler_deg[others], start.euler_deg[others])


def test_dragging_the_pelvis_translates_at_constant_depth():
    moved = drag_joint(default_pose(), CAMERA, 0, np.array([100.0, 50.0]))
    assert np.allclose(moved.projected(CAMERA)[0], [100.0, 50.0])
    assert moved.root_position[2] == pytest.approx(4.0)


def test_place_on_labels_recovers_position_and_depth():
    truth = default_pose().with_root([0.4, -0.2, 6.5])
    labels = truth.projected(CAMERA)
    labels[J["l_wrist"]] = np.nan  # a missing label drops its bones
    placed = place_on_labels(default_pose(), CAMERA, labels)
    assert np.allclose(placed.root_position, truth.root_position, rtol=0.01)


def test_place_on_labels_needs_the_pelvis():
    labels = default_pose().projected(CAMERA)
    labels[0] = np.nan
    with pytest.raises(PoseError, match="pelvis"):
        place_on_labels(default_pose(), CAMERA, labels)


def test_a_pose_behind_the_camera_is_refused():
    with pytest.raises(PoseError, match="behind the camera"):
        default_pose().with_root([0, 0, -1])


def test_fit_to_labels_matches_the_labels_of_a_reachable_pose():
    rng = np.random.default_rng(7)
    truth = random_pose(rng).with_root([0.2, 0.1, 5.0])
    labels = truth.projected(CAMERA)
    labels[J["r_wrist"]] = np.nan  # missing: skipped, not fatal
    fitted = fit_to_labels(default_pose(), CAMERA, labels)
    miss = np.linalg.norm(fitted.projected(CAMERA) - labels, axis=1)
    placed = np.linalg.norm(place_on_labels(default_pose(), CAMERA, labels).projected(CAMERA)
                            - labels, axis=1)
    # depth and foreshortening trade off in one view, so the fit is close, not exact
    assert np.nanmean(miss) < 4.0 and np.nanmean(miss) < np.nanmean(placed) / 4
    assert np.all(fitted.euler_deg[1:] >= [angle_bounds(j)[:, 0] for j in range(1, 17)])
