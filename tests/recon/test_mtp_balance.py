"""Up from balance (recon.mtp.balance): the centre of mass stands over the feet."""

import numpy as np
import pytest

from recon.kinematics import matrices_from_euler
from recon.mtp.balance import COM_AHEAD, balance_up, centre_of_mass
from recon.camera import CAMERA_FROM_UPRIGHT
from recon.reconstruct import _pitch_about_x, estimate_tilt
from recon.skeleton import JOINT_INDEX as JI, default_skeleton, rest_positions

UPPER = ["waist", "chest", "neck", "head", "l_shoulder", "l_elbow", "l_wrist",
         "r_shoulder", "r_elbow", "r_wrist"]


def _crouch(lean_deg: float, n: int = 60, seed: int = 2) -> np.ndarray:
    """Return a world-frame (Y up, facing +Z) subject (n, 17, 3) bobbing on the spot with
    its trunk leant ``lean_deg`` forward and its centre of mass balanced over its feet."""
    rng = np.random.default_rng(seed)
    rest = rest_positions(default_skeleton(1.7))
    out = np.empty((n, 17, 3))
    for k in range(n):
        x = rest.copy()
        lean = lean_deg + 4.0 * np.sin(k / 5.0)
        turn = matrices_from_euler(np.array([[lean, 0.0, 0.0]]))[0]     # about X: forward
        upper = [JI[j] for j in UPPER]
        x[upper] = (x[upper] - x[0]) @ turn.T + x[0]
        legs = np.linalg.norm(x[JI["l_knee"]] - x[JI["l_hip"]]) + np.linalg.norm(
            x[JI["l_ankle"]] - x[JI["l_knee"]])
        # the feet go where the centre of mass is COM_AHEAD of a leg ahead of the ankles
        com = centre_of_mass(x[None])[0]
        feet = [JI["l_ankle"], JI["r_ankle"]]
        x[feet, 2] += com[2] - COM_AHEAD * legs - x[feet, 2].mean()
        out[k] = x + rng.normal(scale=0.005, size=x.shape)
    return out


def _to_camera(world: np.ndarray, pitch_deg: float, yaw_deg: float = 0.0) -> np.ndarray:
    """Return ``world`` seen by a camera pitched down ``pitch_deg``, the body turned ``yaw_deg``."""
    yaw = matrices_from_euler(np.array([[0.0, yaw_deg, 0.0]]))[0]
    # the inverse of reconstruct's rotation from a camera pitched this much to the world
    world_from_cam = CAMERA_FROM_UPRIGHT @ _pitch_about_x(-np.radians(pitch_deg))
    return (world @ yaw.T) @ world_from_cam + [0.0, 0.0, 4.0]


@pytest.mark.parametrize("yaw", [0.0, 90.0, 180.0])
def test_a_crouching_subject_on_the_spot_levels_the_world_by_balance_not_by_the_spine(yaw):
    world = _crouch(30.0)
    cam = _to_camera(world, 12.0, yaw)
    still = np.ones((len(cam), 2), bool)             # on the spot: no floor to fit
    up = balance_up(cam, still)
    assert abs(np.degrees(np.arctan2(-up[2], -up[1])) - 12.0) < 1.0
    assert abs(np.degrees(estimate_tilt(cam, still)) - 12.0) < 1.0
    # the trunk's median direction would be far off when it leans towards the camera
    spine = cam[:, JI["neck"]] - cam[:, 0]
    spine = np.median(spine / np.linalg.norm(spine, axis=1, keepdims=True), axis=0)
    spine_tilt = np.degrees(np.arctan2(-spine[2], -spine[1]))
    if yaw != 90.0:
        assert abs(spine_tilt - 12.0) > 10.0


def test_the_weight_goes_on_the_standing_foot():
    world = _crouch(0.0)
    world[:, JI["r_ankle"]] += [0.0, 0.3, 0.4]        # the right foot kicks up and ahead
    cam = _to_camera(world, 6.0)
    still = np.zeros((len(cam), 2), bool)
    still[:, 0] = True                                # on the left foot
    tilt_left = np.degrees(estimate_tilt(cam, still))
    tilt_both = np.degrees(estimate_tilt(cam, np.zeros_like(still)))
    assert abs(tilt_left - 6.0) < abs(tilt_both - 6.0)


def test_balance_up_is_none_without_hips_and_survives_nan_frames():
    x = _to_camera(_crouch(10.0), 5.0)
    x[5] = np.nan
    up = balance_up(x)
    assert up is not None and np.all(np.isfinite(up))
    flat = np.zeros((10, 17, 3))
    assert balance_up(flat) is None


def test_a_kneeling_subject_is_levelled_by_the_spine_not_by_the_feet_behind_it():
    # kneeling upright: thighs down to the knees on the floor, shins back along it; the
    # weight is on the knees, 0.4 m ahead of the ankles, which would tilt "up" by 20 degrees
    rest = rest_positions(default_skeleton(1.7))
    x = rest.copy()
    for side in ("l", "r"):
        hip = x[JI[f"{side}_hip"]]
        x[JI[f"{side}_knee"]] = hip + [0.0, -0.45, 0.0]
        x[JI[f"{side}_ankle"]] = hip + [0.0, -0.45, -0.40]
    world = np.repeat(x[None], 30, axis=0)
    cam = _to_camera(world, 10.0)
    assert balance_up(cam) is None
    assert abs(np.degrees(estimate_tilt(cam)) - 10.0) < 1.0
