"""mtp+'s trunk lean: a bow towards the camera that the labels allow is kept."""

import numpy as np

from recon.camera import CAMERA_FROM_UPRIGHT, Camera
from recon.kinematics import forward_kinematics, matrices_from_euler, rotvecs_from_matrices
from recon.mtp.weights import DEFAULT_WEIGHTS
from recon.reconstruct import lean_reference, refine_clip_positions
from recon.skeleton import JOINT_INDEX as J, JOINTS, default_skeleton
from recon.tracks import Tracks

from .mtp_synthetic import BASE_EULER


def _bow(n: int = 60, lean_deg: float = 35.0):
    """Return (camera, skeleton, positions (n, 17, 3), bow (n,) 0..1): a subject facing the
    camera who crouches and bows ``lean_deg`` forward over frames 15-45, as a jump's crouch."""
    k = np.arange(n)
    bow = np.where((k >= 15) & (k < 45), np.sin(np.pi * (k - 15) / 30), 0.0)
    euler = np.zeros((n, len(JOINTS), 3))
    for name, value in BASE_EULER.items():
        euler[:, J[name]] = value
    for side in ("l", "r"):
        euler[:, J[f"{side}_hip"], 0] = -10.0 - 70.0 * bow
        euler[:, J[f"{side}_knee"], 0] = 10.0 + 90.0 * bow
    euler[:, J["waist"], 0] = euler[:, J["chest"], 0] = 0.5 * lean_deg * bow
    local = matrices_from_euler(euler)
    local[:, 0] = CAMERA_FROM_UPRIGHT
    skeleton = default_skeleton(1.75)
    root = np.stack([np.zeros(n), 0.3 * bow, np.full(n, 3.5)], axis=1)
    positions = forward_kinematics(skeleton, root, rotvecs_from_matrices(local))
    return Camera.default(focal_px=554.3), skeleton, positions, bow


def test_a_bow_towards_the_camera_is_kept_and_the_spine_stays_straight():
    # Towards the camera a bow hardly shortens the trunk's image (the neck comes nearer and
    # looks bigger), so the labels allow it; the lean's prior must not flatten it, nor the
    # refinement zigzag the spine to keep the neck's label with the trunk upright.
    camera, skeleton, truth, bow = _bow()
    rng = np.random.default_rng(1)
    points = camera.project(truth) + rng.normal(scale=1.0, size=(len(truth), 17, 2))
    tracks = Tracks(points, np.ones((len(truth), 17)), 640, 480, 20.0)
    out = refine_clip_positions(truth, tracks, camera, skeleton, DEFAULT_WEIGHTS,
                                lean=lean_reference(truth, True))
    bowing = bow > 0.5
    depth = lambda x: x[:, J["neck"], 2] - x[:, J["pelvis"], 2]   # noqa: E731
    assert depth(truth)[bowing].mean() < -0.12                       # the neck 12 cm nearer
    assert np.abs(depth(out) - depth(truth))[bowing].max() < 0.05
    spine = lambda x: np.linalg.norm(x[:, J["neck"]] - x[:, J["pelvis"]], axis=1)  # noqa: E731
    assert (spine(out) / spine(truth)).min() > 0.98
