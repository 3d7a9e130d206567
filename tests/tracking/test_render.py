"""The label-video renderer: deterministic, occludes labels by the body, projects like recon."""

import threading

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from recon.camera import Camera, focal_from_fov, look_at, project_points
from recon.kinematics import forward_kinematics
from recon.skeleton import JOINT_INDEX, default_skeleton
from tracking.render import RenderError, blur_subframes, iter_render_frames
from tracking.markers import load_markers
from tracking.render_accuracy import track_accuracy
from tracking.render_video import RenderCancelled, VideoWriteError, check_video, write_video

# Seven well separated label colours (BGR), one per joint in turn.
PALETTE = np.array([[30, 30, 230], [30, 220, 235], [30, 230, 30], [230, 230, 30],
                    [230, 80, 30], [230, 30, 150], [180, 30, 230]])
COLOURS = PALETTE[np.arange(17) % len(PALETTE)]


def _camera(azimuth_deg: float) -> Camera:
    return Camera(focal_from_fov(640), camera_from_world=look_at([0, 0.95, 0], 3.5,
                                                                 azimuth_deg, 5.0))


def _poses(n_frames: int, arms_down_deg: float = 0.0, seed: int = 0) -> np.ndarray:
    """World positions (F, 17, 3) of a figure that sways its arms a little."""
    rng = np.random.default_rng(seed)
    rot = np.zeros((n_frames, 17, 3))
    swing = arms_down_deg + 10 * np.sin(np.linspace(0, np.pi, n_frames)) + rng.normal(0, 1)
    rot[:, JOINT_INDEX["l_shoulder"]] = Rotation.from_euler("z", -swing[:, None], degrees=True).as_rotvec()
    rot[:, JOINT_INDEX["r_shoulder"]] = Rotation.from_euler("z", swing[:, None], degrees=True).as_rotvec()
    root = np.tile([0.0, 0.98, 0.0], (n_frames, 1))
    root[:, 0] = np.linspace(0.0, 0.1, n_frames)
    return forward_kinematics(default_skeleton(1.75), root, rot)


def _render(camera: Camera, world: np.ndarray, **options) -> list:
    up = camera.camera_from_world[:3, :3] @ [0.0, 1.0, 0.0]
    frames = iter_render_frames(camera.camera_points_from_world(world), camera.focal_px,
                                camera.cx, camera.cy, COLOURS, up_camera=up, **options)
    return list(frames)


def test_same_seed_same_video_other_seed_other_noise():
    camera, world = _camera(20.0), _poses(2)
    first = _render(camera, world, seed=3)
    again = _render(camera, world, seed=3)
    other = _render(camera, world, seed=4)
    for (a, va, pa), (b, vb, pb) in zip(first, again):
        assert np.array_equal(a, b) and np.array_equal(va, vb) and np.array_equal(pa, pb)
    assert not np.array_equal(first[0][0], other[0][0])
    assert first[0][0].shape == (480, 640, 3) and first[0][0].dtype == np.uint8


def test_label_centres_are_the_recon_camera_projection():
    camera, world = _camera(-30.0), _poses(3)
    expected = project_points(camera.camera_points_from_world(world), camera.focal_px,
                              camera.cx, camera.cy)
    for (_, _, points), truth in zip(_render(camera, world, subframes=1), expected):
        np.testing.assert_allclose(points, truth, atol=1e-9)


def test_drawn_label_is_centred_on_its_point():
    camera, world = _camera(0.0), _poses(1, arms_down_deg=0.0)
    [(frame, visible, points)] = _render(camera, world, subframes=1, noise_dn=0.0)
    assert visible.all(), "in a frontal T-pose every label faces the camera"
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV).astype(float)
    for joint in ("l_wrist", "r_elbow", "l_knee", "head"):
        j = JOINT_INDEX[joint]
        u, v = points[j]
        ys, xs = np.mgrid[int(v) - 12:int(v) + 13, int(u) - 12:int(u) + 13]
        sat = hsv[ys, xs, 1]
        weight = np.where(sat > 120, sat, 0.0)
        centroid = np.array([(xs * weight).sum(), (ys * weight).sum()]) / weight.sum()
        assert np.linalg.norm(centroid - points[j]) < 0.35, joint


def test_label_behind_the_torso_is_hidden():
    # Seen from the subject's left, the right arm hangs behind the torso and the
    # right leg behind the left one.
    camera, world = _camera(90.0), _poses(1, arms_down_deg=75.0)
    [(frame, visible, points)] = _render(camera, world, subframes=1)
    for near, far in (("l_elbow", "r_elbow"), ("l_wrist", "r_wrist"), ("l_knee", "r_knee")):
        assert visible[JOINT_INDEX[near]] and not visible[JOINT_INDEX[far]], (near, far)
    # The hidden label's colour does not show at its centre.
    u, v = np.round(points[JOINT_INDEX["r_elbow"]]).astype(int)
    colour = COLOURS[JOINT_INDEX["r_elbow"]]
    assert np.abs(frame[v, u].astype(float) - colour).max() > 60


def test_label_outside_the_image_is_not_visible():
    camera, world = _camera(0.0), _poses(1)
    world = world + np.array([1.9, 0.0, 0.0])  # the subject's left hand leaves the frame
    [(_, visible, points)] = _render(camera, world, subframes=1)
    outside = (points[:, 0] < 0) | (points[:, 0] > 639)
    assert outside.any() and not visible[outside].any()


def test_bad_inputs_raise_render_error():
    camera, world = _camera(0.0), _poses(1)
    positions = camera.camera_points_from_world(world)
    with pytest.raises(RenderError, match=r"\(F, 17, 3\)"):
        next(iter_render_frames(positions[:, :5], 554.0, 320, 240, COLOURS))
    with pytest.raises(RenderError, match="odd"):
        next(iter_render_frames(positions, 554.0, 320, 240, COLOURS, subframes=2))
    with pytest.raises(RenderError, match="camera plane"):
        next(iter_render_frames(positions - [0, 0, 3.4], 554.0, 320, 240, COLOURS))


def test_video_round_trip(tmp_path):
    camera, world = _camera(10.0), _poses(4)
    frames = [f for f, _, _ in _render(camera, world, subframes=1)]
    path = tmp_path / "clip.mp4"
    assert list(write_video(path, iter(frames), fps=20)) == [0, 1, 2, 3]
    check_video(path, 4, 640, 480)
    capture = cv2.VideoCapture(str(path))
    ok, decoded = capture.read()
    capture.release()
    assert ok and np.abs(decoded.astype(float) - frames[0]).mean() < 6.0
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]


def test_cancelled_render_leaves_no_file(tmp_path):
    camera, world = _camera(0.0), _poses(5)
    cancel = threading.Event()
    up = camera.camera_from_world[:3, :3] @ [0.0, 1.0, 0.0]
    rendered = iter_render_frames(camera.camera_points_from_world(world), camera.focal_px,
                                  camera.cx, camera.cy, COLOURS, up_camera=up, subframes=1,
                                  cancel=cancel)
    path = tmp_path / "clip.mp4"
    path.write_bytes(b"old")
    with pytest.raises(RenderCancelled):
        for index in write_video(path, (frame for frame, _, _ in rendered), fps=20):
            if index == 1:
                cancel.set()
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]
    assert path.read_bytes() == b"old"


def test_video_writer_refuses_a_missing_folder(tmp_path):
    with pytest.raises(VideoWriteError, match="does not exist"):
        next(write_video(tmp_path / "nowhere" / "clip.mp4", iter([]), fps=20))


def _truth_tracks(n_frames: int = 30, seed: int = 0):
    rng = np.random.default_rng(seed)
    truth = rng.uniform(50, 400, (1, 17, 2)) + np.cumsum(rng.normal(0, 1, (n_frames, 17, 2)), 0)
    return truth, np.ones((n_frames, 17), bool)


def test_accuracy_of_perfect_tracks_is_perfect():
    truth, visible = _truth_tracks()
    result = track_accuracy(truth, np.ones(visible.shape), truth, visible)
    assert result.mean_error_px == 0 and result.mean_error_whole_px == 0
    assert result.swap_events == 0
    assert result.detected_share == 1 and result.false_detections == 0


def test_accuracy_counts_an_exchange_of_two_labels_as_one_swap():
    truth, visible = _truth_tracks(seed=1)
    points = truth + np.random.default_rng(2).normal(0, 0.2, truth.shape)
    points[10:14, [3, 7]] = points[10:14, [7, 3]]
    points[20, 5] = truth[20, 9]
    result = track_accuracy(points, np.ones(visible.shape), truth, visible)
    assert result.swap_events == 2
    assert 0.1 < result.mean_error_px and result.max_error_px > 20


def test_accuracy_tells_identity_swaps_from_pulls_towards_another_colour():
    truth, visible = _truth_tracks(seed=4)
    points = truth.copy()
    points[10:12, [3, 7]] = points[10:12, [7, 3]]    # 3 and 7 wear one colour: a swap
    points[20, 5] = truth[20, 9]                      # 5 and 9 do not: a pull
    label = np.arange(17)
    label[7] = label[3]
    result = track_accuracy(points, np.ones(visible.shape), truth, visible, joint_label=label)
    assert result.swap_events == 1 and result.neighbour_pulls == 1
    unlabelled = track_accuracy(points, np.ones(visible.shape), truth, visible)
    assert unlabelled.swap_events == 2 and unlabelled.neighbour_pulls == 0


def test_accuracy_of_gap_fills_and_false_detections():
    truth, visible = _truth_tracks(seed=3)
    visible[5:9, 2] = False      # a short occlusion, filled well
    visible[12:15, 4] = False    # a short occlusion, filled badly
    visible[20:30, 6] = False    # runs to the end: no fill possible
    points, conf = truth.copy(), np.ones(visible.shape)
    conf[5:9, 2] = 0.5
    points[12:15, 4] += 8.0
    conf[12:15, 4] = 0.5
    points[20:30, 6], conf[20:30, 6] = np.nan, 0.0
    result = track_accuracy(points, conf, truth, visible)
    assert result.occluded_label_frames == 17 and result.short_gap_label_frames == 7
    assert result.filled_within_tol_share == pytest.approx(4 / 17)
    assert result.short_gap_filled_share == pytest.approx(4 / 7)
    assert result.false_detections == 3 and result.swap_events == 0
    assert result.long_gap_label_frames == 10 and result.partly_seen_label_frames == 0


def test_motion_blur_sub_frames_follow_the_speed():
    still = np.zeros((3, 17, 2))
    moving = still + np.arange(3)[:, None, None] * np.array([12.0, 0.0])
    racing = still + np.arange(3)[:, None, None] * np.array([200.0, 0.0])
    assert blur_subframes(still, 1, 0.5) == 1
    assert blur_subframes(moving, 1, 0.5) == 5
    assert blur_subframes(racing, 1, 0.5) == 9


def test_figure_and_room_never_look_like_a_label():
    camera, world = _camera(40.0), _poses(2, arms_down_deg=50.0)
    up = camera.camera_from_world[:3, :3] @ [0.0, 1.0, 0.0]
    grey = np.full((17, 3), 128)
    frames = list(iter_render_frames(camera.camera_points_from_world(world), camera.focal_px,
                                     camera.cx, camera.cy, grey, up_camera=up, seed=1))
    hsv = cv2.cvtColor(frames[-1][0], cv2.COLOR_BGR2HSV)
    for label in load_markers().labels:
        assert not label.hsv.contains(hsv).any(), label.name
