"""The floor under the subject (recon.mtp.floor) and its use in the "mtp+" refinement."""

import numpy as np

from recon.mtp.floor import ANKLES, FIT_SCALE_M, floor_plane, kept_standing, standing
from recon.mtp.positions import refine_positions
from recon.skeleton import JOINT_INDEX as JI

from .mtp_synthetic import make_clip


def _pitched_up(pitch_deg: float) -> np.ndarray:
    p = np.radians(pitch_deg)
    return np.array([0.0, -np.cos(p), -np.sin(p)])


def _walking_on_floor(rng, n, up, level, spine, across, depths, noise):
    """Positions (n, 17, 3): a subject wandering ``across`` m either way and walking over
    ``depths`` (m), its neck 0.6 m along ``spine`` and both ankles on the floor (``up``,
    ``level``), the left one with ``noise`` m of scatter; the other joints at the pelvis."""
    x = np.zeros((n, 17, 3))
    base = np.stack([rng.uniform(-across, across, n), np.zeros(n), np.linspace(*depths, n)], 1)
    x[:] = base[:, None]
    x[:, JI["neck"]] = base + 0.6 * spine
    ground = base - (base @ up)[:, None] * up + level * up           # on the floor
    x[:, ANKLES[0]] = ground + rng.normal(scale=noise, size=(n, 3))
    x[:, ANKLES[1]] = ground + [0.2, 0, 0]
    return x


def test_standing_flags_the_ankle_label_that_keeps_still():
    n = 30
    points = np.zeros((n, 17, 2))
    points[:, JI["l_ankle"]] = [300.0, 420.0]                       # stands
    points[:, JI["r_ankle"], 0] = 340.0 + 6.0 * np.arange(n)         # swings, 6 px per frame
    points[:, JI["r_ankle"], 1] = 410.0
    seen = np.ones((n, 17), bool)
    seen[12, JI["l_ankle"]] = False                                  # a frame unseen
    still = standing(points, seen)
    assert still.shape == (n, 2)
    assert not still[:, 1].any()
    assert still[2:10, 0].all() and not still[11:14, 0].any() and still[15:-1, 0].all()
    assert not still[0, 0] and not still[-1, 0]                      # no neighbours to tell


def test_floor_plane_finds_the_tilt_and_level_of_the_standing_ankles():
    rng = np.random.default_rng(5)
    n, up, level = 200, _pitched_up(8.0), -0.95
    # a subject walking in depth, spine up leaning 3 degrees off the floor's normal
    x = _walking_on_floor(rng, n, up, level, _pitched_up(5.0), 1.0, (3.0, 6.0), 0.01)
    x[::5, ANKLES[0]] += 0.3 * up                                    # wrong branches
    still = np.ones((n, 2), bool)
    got_up, got_level = floor_plane(x, still)
    assert np.degrees(np.arccos(got_up @ up)) < 1.0
    assert abs(got_level - level) < 0.02
    assert floor_plane(x, np.zeros((n, 2), bool)) is None


def test_kept_standing_drops_the_ankles_that_the_refined_clip_holds_off_the_floor():
    rng = np.random.default_rng(6)
    n, up = 120, _pitched_up(6.0)
    x = _walking_on_floor(rng, n, up, -0.9, up, 0.5, (4.0, 5.0), 0.005)
    # a foot swung towards the camera: its label keeps still, its ankle is well off the floor
    lifted = np.arange(40, 52)
    x[lifted, ANKLES[1]] += 0.12 * up
    x[lifted[:4], ANKLES[0]] -= 2.0 * FIT_SCALE_M * up               # held under the floor
    still = np.ones((n, 2), bool)
    still[::7, 0] = False
    kept = kept_standing(x, still)
    dropped = still & ~kept
    assert not kept[lifted, 1].any() and not kept[lifted[:4], 0].any()
    assert dropped.sum() == still[lifted, 1].sum() + still[lifted[:4], 0].sum()  # no other
    assert not (kept & ~still).any()                                 # nothing flagged anew
    few = np.zeros((n, 2), bool)
    few[:3] = True                                                   # too few for a floor
    assert np.array_equal(kept_standing(x, few), few)


def test_floor_pulls_standing_ankles_back_to_their_depth():
    clip = make_clip(1, seed=41, amplitude_deg=3)
    n = 30
    truth = np.repeat(clip.positions, n, axis=0)                     # standing still
    rng = np.random.default_rng(41)
    points = clip.camera.project(truth) + rng.normal(scale=0.5, size=(n, 17, 2))
    confidence = np.ones((n, 17))
    still = np.ones((n, 2), bool)
    up = _pitched_up(0.0)                                            # the camera is level
    level = float(truth[0, ANKLES[0]] @ up)
    start = truth.copy()
    ankle = ANKLES[0]
    # the left ankle 15 cm too far along its ray in frames 10-19: the labels cannot tell
    z = start[10:20, ankle, 2]
    start[10:20, ankle] *= ((z + 0.15) / z)[:, None]
    err = lambda x: np.abs(x[10:20, ankle, 2] - truth[10:20, ankle, 2]).mean()
    args = (points, confidence, clip.camera, clip.skeleton)
    weak = dict(w_bone=0.1, w_smooth=0.1)       # bones and smoothness leave it to the floor
    plain = refine_positions(start, *args, **weak)
    held = refine_positions(start, *args, **weak, floor=(up, level), still=still,
                            w_floor=1.0, w_still=1.0)
    assert err(plain) > 0.05
    assert err(held) < 0.3 * err(plain)
    res = np.linalg.norm(clip.camera.project(held) - clip.camera.project(truth), axis=-1)
    assert res.mean() < 1.0
    # an ankle that does not stand is only kept off the floor, not pulled onto it
    far = truth.copy()
    z = far[1:, ankle, 2]                                           # frame 0 given, held
    far[1:, ankle] *= ((z + 0.4) / z)[:, None]                      # along the ray: under the floor
    moving = np.zeros((n, 2), bool)
    below = lambda x: (x[1:, ankle] @ up - level).min()
    loose = dict(w_bone=0.01, w_smooth=0.1)
    plain = refine_positions(far, *args, **loose)
    held = refine_positions(far, *args, **loose, floor=(up, level), still=moving, w_floor=1.0)
    assert below(plain) < -0.08
    assert below(held) > -0.05


def _leaning_walker(n: int = 200, seed: int = 6):
    """A subject walking 3 m in depth on a floor pitched 8 degrees in the camera, spine
    leaning 5 degrees forward of the floor's normal (towards the camera)."""
    rng = np.random.default_rng(seed)
    up = _pitched_up(8.0)
    base = np.stack([rng.uniform(-0.2, 0.2, n), np.zeros(n), np.linspace(6.0, 3.0, n)], 1)
    x = np.zeros((n, 17, 3))
    x[:] = base[:, None]
    x[:, JI["neck"]] = base + 0.6 * _pitched_up(3.0)
    ground = base - (base @ up)[:, None] * up - 0.95 * up
    x[:, ANKLES[0]] = ground + rng.normal(scale=0.01, size=(n, 3))
    x[:, ANKLES[1]] = ground + [0.2, 0, 0]
    return x, up


def test_the_world_is_levelled_on_the_floor_where_the_subject_walks_in_depth():
    from recon.reconstruct import estimate_tilt

    x, up = _leaning_walker()
    still = np.ones((len(x), 2), bool)
    assert abs(np.degrees(estimate_tilt(x, still)) - 8.0) < 1.0   # the floor
    # standing in one place, the feet do not tell the floor's tilt: no floor is fitted
    # (balance tells it then, tests/recon/test_mtp_balance.py)
    x[:] = x[:1]
    assert estimate_tilt(x, still) == estimate_tilt(x)
