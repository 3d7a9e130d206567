"""The "mtp+" torso turn chosen by the way the subject walks (recon.mtp.facing)."""

import numpy as np
from scipy.spatial.transform import Rotation

from recon.camera import CAMERA_FROM_UPRIGHT, Camera
from recon.kinematics import forward_kinematics, matrices_from_euler, rotvecs_from_matrices
from recon.mtp.branches import limb_rays
from recon.mtp.facing import choose_facing, limbs_cost, mirrored, turn_angles
from recon.skeleton import JOINT_INDEX as JI, JOINTS, default_skeleton

from .mtp_synthetic import BASE_EULER

FPS = 20.0


def _walk(speed: float, end_deg: float = -50.0, n_frames: int = 40, start_deg: float = 20.0,
          distance: float = 5.0):
    """Return (camera, positions (F, 17, 3)): a subject turning from ``start_deg`` to ``end_deg``
    degrees about the vertical while walking forwards (towards the camera) at ``speed`` m/s,
    starting ``distance`` metres from the camera."""
    yaw = np.radians(np.linspace(start_deg, end_deg, n_frames))
    euler = np.zeros((n_frames, len(JOINTS), 3))
    for name, value in BASE_EULER.items():
        euler[:, JI[name]] = value
    local = matrices_from_euler(euler)
    turn = Rotation.from_euler("y", yaw[:, None]).as_matrix()                    # Y-up world
    local[:, 0] = CAMERA_FROM_UPRIGHT @ turn
    forward = np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], axis=1)
    world = np.cumsum(forward * speed / FPS, axis=0)
    root = world @ CAMERA_FROM_UPRIGHT.T + [0.0, 0.0, distance]
    positions = forward_kinematics(default_skeleton(1.75), root, rotvecs_from_matrices(local))
    return Camera.default(focal_px=554.3), positions


def _labels(camera, positions):
    return camera.project(positions), np.ones(positions.shape[:2])


def test_the_other_candidate_projects_alike_and_keeps_the_bones():
    camera, truth = _walk(1.2, end_deg=-30.0)
    points, confidence = _labels(camera, truth)
    other = mirrored(truth, *limb_rays(points, confidence, camera))
    spine, angle = turn_angles(truth)
    assert np.all(np.abs(angle) > 0) and np.allclose(turn_angles(other)[1], -angle, atol=0.02)
    torso = [JI[n] for n in ("pelvis", "neck", "l_shoulder", "r_shoulder", "l_hip", "r_hip")]
    # the torso turned about the spine lands near the same image points (perspective
    # moves them by up to 8 px here, 30 degrees turned and 1 m off the optical axis)
    assert np.abs(camera.project(other)[:, torso] - points[:, torso]).max() < 10.0
    # the limb joints are put on their rays
    limbs = [JI[n] for n in ("l_elbow", "l_wrist", "l_knee", "r_ankle")]
    assert np.abs(camera.project(other)[:, limbs] - points[:, limbs]).max() < 1e-6
    lengths = np.linalg.norm(other[:, JI["l_shoulder"]] - other[:, JI["r_shoulder"]], axis=-1)
    truth_lengths = np.linalg.norm(truth[:, JI["l_shoulder"]] - truth[:, JI["r_shoulder"]], axis=-1)
    assert np.allclose(lengths, truth_lengths)


def _mirrored_after_crossing(camera, truth):
    """Return the truth with its torso mirrored from where its turn crosses the image plane on:
    the per-frame solve bouncing back instead of turning through."""
    points, confidence = _labels(camera, truth)
    angle = turn_angles(truth)[1]
    cross = int(np.argmax(np.sign(angle) != np.sign(angle[0])))
    start = truth.copy()
    start[cross:] = mirrored(truth, *limb_rays(points, confidence, camera))[cross:]
    return start, cross


def test_a_walk_turns_the_mirrored_torso_back():
    camera, truth = _walk(1.2)
    start, cross = _mirrored_after_crossing(camera, truth)
    points, confidence = _labels(camera, truth)
    out, flipped = choose_facing(start, points, confidence, camera, FPS)
    assert 5 < cross < 30 and flipped[cross + 3:].all() and not flipped[:cross - 2].any()
    truth_angle = np.degrees(turn_angles(truth)[1])
    error = np.abs(np.degrees(turn_angles(out)[1]) - truth_angle)
    # within a few degrees of the image plane the candidates meet and the solve's stays
    assert error.max() < 8.0 and error[np.abs(truth_angle) > 10.0].max() < 0.1
    assert np.abs(np.degrees(turn_angles(start)[1]) - truth_angle)[-10:].min() > 40.0


def test_a_far_walk_across_the_image_turns_the_mirrored_torso_back_through_depth_noise():
    # side-on 12 m away (the zombie walk from its side): the per-frame depth jitters by
    # 7 % (84 cm; the zombie walk's solve there: 3.6 % std, in bursts), which a pelvis path
    # smoothed as little in depth as across reads as no walk
    camera, truth = _walk(1.0, end_deg=90.0, start_deg=90.0, n_frames=80, distance=12.0)
    truth[..., 0] -= truth[40, 0, 0]                         # across the middle of the image
    points, confidence = _labels(camera, truth)
    rng = np.random.default_rng(3)
    jitter = 1.0 + 0.07 * rng.standard_normal(len(truth))
    start = mirrored(truth, *limb_rays(points, confidence, camera)) * jitter[:, None, None]
    out, flipped = choose_facing(start, points, confidence, camera, FPS, hold_first=False)
    assert flipped[10:-10].all()
    hips = out[:, JI["l_hip"]] - out[:, JI["r_hip"]]
    truth_hips = truth[:, JI["l_hip"]] - truth[:, JI["r_hip"]]
    assert np.all(np.sign(hips[10:-10, 2]) == np.sign(truth_hips[10:-10, 2]))


def test_standing_still_the_solved_turn_is_kept():
    """Even where the solve's torso jumps to the mirrored turn (and back would be smoother):
    without a walk nothing tells which turn is right."""
    camera, truth = _walk(0.0)
    points, confidence = _labels(camera, truth)
    start = truth.copy()
    start[30:] = mirrored(truth, *limb_rays(points, confidence, camera))[30:]
    out, flipped = choose_facing(start, points, confidence, camera, FPS)
    assert not flipped.any() and np.array_equal(out, start)


def test_auto_inits_turn_of_frame_0_may_be_turned_back():
    """A first frame solved from the labels (auto-init) guessed the turn; a given one did not."""
    camera, truth = _walk(1.2, start_deg=50.0)
    points, confidence = _labels(camera, truth)
    start = mirrored(truth, *limb_rays(points, confidence, camera))     # wrong from frame 0
    _, held = choose_facing(start, points, confidence, camera, FPS)
    out, released = choose_facing(start, points, confidence, camera, FPS, hold_first=False)
    assert not held[0] and released[0] and released[-10:].all()
    truth_angle = np.degrees(turn_angles(truth)[1])
    error = np.abs(np.degrees(turn_angles(out)[1]) - truth_angle)
    assert error.max() < 8.0 and error[np.abs(truth_angle) > 10.0].max() < 0.1


def test_the_turn_taken_on_a_walk_lasts_through_a_stop():
    """A subject who walks, turning, then stands: the mirrored torso the solve kept while
    standing goes with the turn the walk chose (a change is only allowed near a walk)."""
    camera, walking = _walk(1.2)
    truth = np.concatenate([walking, np.repeat(walking[-1:], 40, axis=0)])
    start, cross = _mirrored_after_crossing(camera, truth)
    points, confidence = _labels(camera, truth)
    out, flipped = choose_facing(start, points, confidence, camera, FPS)
    assert flipped[cross + 3:].all()
    error = np.abs(np.degrees(turn_angles(out)[1] - turn_angles(truth)[1]))
    assert error[len(walking):].max() < 0.1


def _reaching(yaw_deg: float, n_frames: int = 40, speed: float = 0.0):
    """Return (camera, positions): a subject turned ``yaw_deg`` from the camera, both arms
    reaching forward, walking forward at ``speed`` m/s (0: standing)."""
    euler = np.zeros((n_frames, len(JOINTS), 3))
    for name, value in BASE_EULER.items():
        euler[:, JI[name]] = value
    euler[:, JI["l_shoulder"]] = (0.0, -80.0, -10.0)        # upper arms forward, ...
    euler[:, JI["r_shoulder"]] = (0.0, 80.0, 10.0)
    euler[:, JI["l_elbow"]] = (0.0, -40.0, 0.0)             # ... forearms bent up
    euler[:, JI["r_elbow"]] = (0.0, 40.0, 0.0)
    local = matrices_from_euler(euler)
    yaw = np.radians(yaw_deg)
    local[:, 0] = CAMERA_FROM_UPRIGHT @ Rotation.from_euler("y", yaw).as_matrix()
    forward = np.array([np.sin(yaw), 0.0, np.cos(yaw)])
    world = np.arange(n_frames)[:, None] * forward * speed / FPS
    root = world @ CAMERA_FROM_UPRIGHT.T + [0.0, 0.0, 4.0]
    skeleton = default_skeleton(1.75)
    return skeleton, Camera.default(focal_px=554.3), forward_kinematics(
        skeleton, root, rotvecs_from_matrices(local))


def test_a_torso_turned_the_wrong_way_puts_the_limbs_where_people_seldom_hold_them():
    skeleton, camera, truth = _reaching(-40.0)
    points, confidence = _labels(camera, truth)
    rays, seen = limb_rays(points, confidence, camera)
    right = limbs_cost(truth, rays, seen, skeleton)
    wrong = limbs_cost(mirrored(truth, rays, seen), rays, seen, skeleton)
    assert np.all(right < 0.5) and np.all(wrong > right + 2.0)


def _drifted_through_the_plane(truth, rays, seen, first: int, frames: int):
    """Return ``truth`` with the torso turned about the spine from frame ``first`` on, by a
    share of its mirror turn growing to 1 over ``frames`` frames, limbs on their rays: the
    per-frame solve drifting through the image plane while labels are lost."""
    spine, angle = turn_angles(truth)
    share = np.clip((np.arange(len(truth)) - first) / frames, 0.0, 1.0)
    turn = Rotation.from_rotvec(spine * (-2.0 * angle * share)[:, None]).as_matrix()
    out = truth[:, :1] + np.einsum("fij,fkj->fki", turn, truth - truth[:, :1])
    limbs = [JI[n] for n in ("l_elbow", "l_wrist", "r_elbow", "r_wrist", "l_knee", "l_ankle",
                             "r_knee", "r_ankle")]
    on_ray = rays[:, limbs] * np.sum(rays[:, limbs] * out[:, limbs], axis=-1, keepdims=True)
    out[:, limbs] = np.where(seen[:, limbs, None], on_ray, out[:, limbs])
    return out


def test_near_a_walk_the_limbs_turn_the_torso_back(monkeypatch):
    """A subject stepping slowly (too slowly for the walk to tell the facing) whose solved
    torso drifts through the image plane to the mirrored turn: the arms reaching forward
    say which turn is right."""
    import recon.mtp.facing as facing

    skeleton, camera, truth = _reaching(-40.0, n_frames=60, speed=0.52)
    points, confidence = _labels(camera, truth)
    rays, seen = limb_rays(points, confidence, camera)
    start = _drifted_through_the_plane(truth, rays, seen, 20, 10)
    out, flipped = choose_facing(start, points, confidence, camera, FPS, skeleton=skeleton)
    error = np.abs(np.degrees(turn_angles(out)[1] - turn_angles(truth)[1]))
    assert error[32:].max() < 1.0 and not flipped[:20].any()
    monkeypatch.setattr(facing, "W_LIMBS", 0.0)
    unaided, _ = choose_facing(start, points, confidence, camera, FPS, skeleton=skeleton)
    assert np.abs(np.degrees(turn_angles(unaided)[1] - turn_angles(truth)[1]))[32:].min() > 60.0
