"""Body proportions estimated from the whole 2D track (recon.mtp.proportions)."""

import sys
from pathlib import Path

import numpy as np
import pytest

from recon.kinematics import forward_kinematics
from recon.mtp.proportions import (BONE_GROUPS, MIN_FOREARM_OVER_UPPER_ARM, MIN_SHIN_OVER_THIGH,
                                   ProportionsError, estimate_proportions,
                                   projected_bone_lengths)
from recon.skeleton import (JOINT_INDEX, Skeleton, default_skeleton, height_from_legs,
                            rest_positions)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mtp_synthetic import make_clip  # noqa: E402

SCALES = {"l_ankle": 1.12, "r_ankle": 1.12, "l_wrist": 0.85, "r_wrist": 0.85,
          "l_knee": 1.05, "r_knee": 1.05, "chest": 1.25, "neck": 0.6, "head": 0.55}


def _subject() -> Skeleton:
    """Return a skeleton whose proportions are not the default ones."""
    offsets = default_skeleton(1.75).offsets.copy()
    for name, factor in SCALES.items():
        offsets[JOINT_INDEX[name]] *= factor
    # Shoulders lower and narrower than the default, level with the chest joint's top.
    offsets[JOINT_INDEX["l_shoulder"]] = [0.19, 0.05, 0.0]
    offsets[JOINT_INDEX["r_shoulder"]] = [-0.19, 0.05, 0.0]
    offsets[0] = [0.0, -rest_positions(Skeleton(offsets))[[13, 16], 1].min(), 0.0]
    return Skeleton(offsets)


def _observe(skeleton, seed=3, noise_px=1.0, depth_ramp=0.0, n_frames=160):
    """Return (points, confidence, camera, height) of a swinging motion of ``skeleton``."""
    clip = make_clip(n_frames, seed=seed, amplitude_deg=35.0, depth=4.0)
    root = clip.root.copy()
    root[:, 2] += np.linspace(0.0, depth_ramp, n_frames)
    positions = forward_kinematics(skeleton, root, clip.rotations)
    rng = np.random.default_rng(seed)
    points = clip.camera.project(positions) + rng.normal(scale=noise_px, size=(n_frames, 17, 2))
    height = height_from_legs(skeleton)
    return points, np.ones((n_frames, 17)), clip.camera, height


def _group_errors_mm(estimated: Skeleton, truth: Skeleton) -> dict[str, float]:
    out = {}
    for group, joints in BONE_GROUPS.items():
        cols = [JOINT_INDEX[j] for j in joints]
        out[group] = 1000 * float(np.abs(estimated.bone_lengths[cols]
                                         - truth.bone_lengths[cols]).mean())
    return out


@pytest.fixture(scope="module")
def subject():
    return _subject()


def test_bone_lengths_come_out_near_the_subjects_and_far_better_than_the_default(subject):
    points, conf, camera, height = _observe(subject)
    est = estimate_proportions(points, conf, camera, height, fps=20.0)
    errors = _group_errors_mm(est.skeleton, subject)
    default_errors = _group_errors_mm(default_skeleton(height), subject)
    # The shin is the worst (about 28 mm here): a leg swung forward is nearer the camera
    # than the pelvis whose depth scales it, so it looks longer (weak perspective).
    assert max(errors.values()) < 30.0, errors
    assert np.mean(list(errors.values())) < 0.4 * np.mean(list(default_errors.values()))
    assert all(b.source.startswith("measured") for b in est.bones)
    assert est.summary() == "proportions from the labels (10/10 bone groups measured)"


def test_torso_offsets_put_the_shoulders_where_the_labels_are(subject):
    points, conf, camera, height = _observe(subject)
    est = estimate_proportions(points, conf, camera, height, fps=20.0)
    for name in ("l_shoulder", "r_shoulder"):
        got, want = est.skeleton.offsets[JOINT_INDEX[name]], subject.offsets[JOINT_INDEX[name]]
        assert np.abs(got[:2] - want[:2]).max() < 0.02, (name, got, want)


def test_torso_offsets_are_measured_with_labels_missing_at_random(subject):
    """Each torso bone is measured from the frontal frames that show its own labels: with
    a label in five missing, one frame in twelve shows all eleven torso labels at once."""
    points, conf, camera, height = _observe(subject, n_frames=120)
    drop = np.random.default_rng(5).random(conf.shape) < 0.2
    points[drop], conf[drop] = np.nan, 0.0
    est = estimate_proportions(points, conf, camera, height, fps=20.0)
    assert {b.group: b for b in est.bones}["shoulder"].source.startswith("measured (offset")
    for name in ("l_shoulder", "r_shoulder", "neck"):
        got, want = est.skeleton.offsets[JOINT_INDEX[name]], subject.offsets[JOINT_INDEX[name]]
        assert np.abs(got[:2] - want[:2]).max() < 0.02, (name, got, want)


def test_a_subject_walking_away_is_not_sized_by_its_nearest_frames(subject):
    points, conf, camera, height = _observe(subject, depth_ramp=2.0)
    errors = _group_errors_mm(estimate_proportions(points, conf, camera, height).skeleton,
                              subject)
    assert max(errors.values()) < 30.0, errors


def test_the_size_comes_from_the_legs_whatever_the_head(subject):
    """Two subjects alike but for the head joint (mocap skeletons put it differently: the
    shared CMU ones' head bone is half the default's) get the same legs at the same height;
    by the ankle-to-head height the short-headed one's legs came out 4 % longer."""
    offsets = subject.offsets.copy()
    offsets[JOINT_INDEX["head"]] *= 0.4
    low_head = Skeleton(offsets)
    height = height_from_legs(subject)
    legs = [JOINT_INDEX[j] for j in ("l_knee", "l_ankle")]
    got = []
    for body in (subject, low_head):
        points, conf, camera, _ = _observe(body)
        est = estimate_proportions(points, conf, camera, height).skeleton
        assert height_from_legs(est) == pytest.approx(height)
        got.append(est.bone_lengths)
    np.testing.assert_allclose(got[1][legs], got[0][legs], rtol=0.01)
    head = JOINT_INDEX["head"]
    assert got[1][head] == pytest.approx(0.4 * got[0][head], rel=0.25)


def test_the_height_fixes_the_scale_and_left_equals_right(subject):
    points, conf, camera, height = _observe(subject, n_frames=80)
    small = estimate_proportions(points, conf, camera, height).skeleton
    tall = estimate_proportions(points, conf, camera, 1.1 * height).skeleton
    np.testing.assert_allclose(tall.bone_lengths, 1.1 * small.bone_lengths, rtol=1e-6)
    assert height_from_legs(small) == pytest.approx(height)      # sized by its legs
    lengths = small.bone_length_dict()
    for joint in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle"):
        assert lengths[f"l_{joint}"] == pytest.approx(lengths[f"r_{joint}"])


def test_the_focal_length_error_cancels_out(subject):
    points, conf, camera, height = _observe(subject, n_frames=80)
    from dataclasses import replace
    wrong = replace(camera, focal_px=camera.focal_px * 1.2)
    a = estimate_proportions(points, conf, camera, height).skeleton.bone_lengths
    b = estimate_proportions(points, conf, wrong, height).skeleton.bone_lengths
    np.testing.assert_allclose(a, b, atol=0.005)


def test_fills_are_not_measured_and_an_unseen_bone_keeps_its_default(subject):
    points, conf, camera, height = _observe(subject, n_frames=80)
    conf[:, [JOINT_INDEX["l_wrist"], JOINT_INDEX["r_wrist"]]] = 0.5
    assert np.isnan(projected_bone_lengths(points, conf, camera)[:, JOINT_INDEX["l_wrist"]]).all()
    est = estimate_proportions(points, conf, camera, height)
    forearm = {b.group: b for b in est.bones}["forearm"]
    assert forearm.source.startswith("default") and forearm.frames == 0
    assert "(9/10 bone groups measured)" in est.summary()
    ratio = np.ones(17)
    ratio[1:] = est.skeleton.bone_lengths[1:] / default_skeleton(height).bone_lengths[1:]
    # The default proportion, at the estimate's overall scale (the upper arm's neighbour).
    assert ratio[JOINT_INDEX["l_wrist"]] == pytest.approx(ratio[JOINT_INDEX["waist"]], rel=0.3)
    assert est.as_dict()["bones"]["forearm"]["source"].startswith("default")


def test_outliers_in_a_few_frames_do_not_lengthen_the_bones(subject):
    points, conf, camera, height = _observe(subject)
    clean = estimate_proportions(points, conf, camera, height).skeleton.bone_lengths
    rng = np.random.default_rng(5)
    bad = rng.choice(points.shape[0], size=4, replace=False)
    points[bad, JOINT_INDEX["l_ankle"]] += 60.0
    spoiled = estimate_proportions(points, conf, camera, height).skeleton.bone_lengths
    assert abs(spoiled[JOINT_INDEX["l_ankle"]] - clean[JOINT_INDEX["l_ankle"]]) < 0.015


def test_wrong_shapes_are_rejected_with_the_shapes():
    with pytest.raises(ProportionsError, match=r"\(F, 17, 2\)"):
        estimate_proportions(np.zeros((5, 16, 2)), np.ones((5, 16)),
                             make_clip(2).camera)


def test_an_auto_init_that_misses_a_label_is_solved_again_and_the_closest_kept(monkeypatch):
    from recon.mtp import auto, init, proportions
    clip = make_clip(30, seed=4, noise_px=0.5)
    good = init.first_frame_from_3d(clip.positions[0], clip.points_2d[0], clip.camera)
    bent = good.rotations.copy()
    bent[JOINT_INDEX["r_shoulder"]] += [0.0, 0.0, 1.2]       # the right arm off its labels
    bad = init.FirstFrame(good.skeleton, good.root, bent, source="auto-init, height 1.75 m")
    seeds = []
    monkeypatch.setattr(init, "auto_init", lambda *a, **k: bad)
    monkeypatch.setattr(auto, "solve_first_frame",
                        lambda *a, seed=0, **k: seeds.append(seed) or good)
    first, sized = proportions.auto_init_with_proportions(clip.points_2d, clip.confidence,
                                                          clip.camera, 1.75)
    assert seeds == [1] and np.allclose(first.rotations, good.rotations)
    assert "proportions from the labels" in first.source and sized.frames == 30
    monkeypatch.setattr(init, "auto_init", lambda *a, **k: good)
    seeds.clear()
    proportions.auto_init_with_proportions(clip.points_2d, clip.confidence, clip.camera, 1.75)
    assert seeds == []                                       # a good fit is not solved again


def test_a_subject_never_facing_the_camera_keeps_the_default_torso_directions(subject):
    clip = make_clip(80, seed=3, amplitude_deg=35.0, depth=4.0)
    positions = forward_kinematics(subject, clip.root, clip.rotations)
    quarter = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # 90 deg about y
    side_on = (positions - clip.root[:, None]) @ quarter.T + clip.root[:, None]
    points = clip.camera.project(side_on)
    height = height_from_legs(subject)
    est = estimate_proportions(points, np.ones((80, 17)), clip.camera, height)
    shoulder = {b.group: b for b in est.bones}["shoulder"]
    assert shoulder.source.startswith("measured length, default direction")
    direction = est.skeleton.offsets[JOINT_INDEX["l_shoulder"]]
    default = default_skeleton(1.0).offsets[JOINT_INDEX["l_shoulder"]]
    np.testing.assert_allclose(direction / np.linalg.norm(direction),
                               default / np.linalg.norm(default), atol=1e-9)


def test_the_running_median_of_the_scale_matches_a_plain_loop():
    from recon.mtp.proportions import _running_median
    rng = np.random.default_rng(8)
    values = rng.normal(size=40)
    values[[3, 4, 5, 6, 7, 8, 9, 20]] = np.nan
    loop = [np.nanmedian(values[max(0, f - 2):f + 3])
            if np.isfinite(values[max(0, f - 2):f + 3]).any() else np.nan for f in range(40)]
    np.testing.assert_allclose(_running_median(values, 2), loop)


def test_frame_scales_follow_the_subjects_depth(subject):
    from recon.mtp.proportions import frame_scales
    clip = make_clip(120, seed=3, amplitude_deg=35.0, depth=4.0)
    root = clip.root.copy()
    root[:, 2] += np.linspace(0.0, 2.0, 120)
    points = clip.camera.project(forward_kinematics(subject, root, clip.rotations))
    projected = projected_bone_lengths(points, np.ones((120, 17)), clip.camera)
    scales = frame_scales(projected, subject.bone_lengths, clip.camera.focal_px, 5)
    # With the true lengths, the scale is the pelvis depth (metres per normalised unit);
    # a little over it where no bone lies parallel to the image (it is an upper bound).
    ratio = scales / root[:, 2]
    assert abs(np.median(ratio) - 1.0) < 0.03 and np.all(np.abs(ratio - 1.0) < 0.1)


def test_a_subject_too_small_to_measure_gets_the_default_proportions(monkeypatch):
    import json

    from recon.mtp import init, proportions
    clip = make_clip(20, seed=2)
    tiny = (clip.points_2d - clip.points_2d[:, :1]) * 0.05 + clip.points_2d[:, :1]
    with pytest.raises(ProportionsError, match="too small"):
        estimate_proportions(tiny, clip.confidence, clip.camera)
    monkeypatch.setattr(init, "auto_init", lambda *a, skeleton=None, **k: init.first_frame_from_3d(
        clip.positions[0], clip.points_2d[0], clip.camera))
    monkeypatch.setattr(proportions, "RETRY_SEEDS", ())
    _, sized = proportions.auto_init_with_proportions(tiny, clip.confidence, clip.camera, 1.6)
    np.testing.assert_allclose(sized.skeleton.offsets, default_skeleton(1.6).offsets)
    data = json.loads(json.dumps(sized.as_dict(), allow_nan=False))
    assert all(b["source"].startswith("default: ") and b["spread"] is None
               for b in data["bones"].values())


def _drawn_short(points: np.ndarray, side: str, factor: float) -> np.ndarray:
    """Return points with both lower limb bones of ``side`` ("leg" or "arm") drawn
    ``factor`` of their length from the middle joint in every frame."""
    pairs = ((("l_knee", "l_ankle"), ("r_knee", "r_ankle")) if side == "leg" else
             (("l_elbow", "l_wrist"), ("r_elbow", "r_wrist")))
    short = points.copy()
    for middle, end in pairs:
        m, e = JOINT_INDEX[middle], JOINT_INDEX[end]
        short[:, e] = points[:, m] + factor * (points[:, e] - points[:, m])
    return short


# A shin kept tilted 40 degrees out of the image looks 25 % short (the shared 14_14 clips'
# bent knees); a jogger's forearms, bent towards the camera all clip long, 40 % short.
@pytest.mark.parametrize("side, factor, group, upper, lower, ratio, upper_name", [
    ("leg", 0.75, "shin", "l_knee", "l_ankle", MIN_SHIN_OVER_THIGH, "thigh"),
    ("arm", 0.6, "forearm", "l_elbow", "l_wrist", MIN_FOREARM_OVER_UPPER_ARM, "upper arm"),
])
def test_a_lower_limb_bone_never_parallel_to_the_image_is_raised_to_its_floor(
        subject, side, factor, group, upper, lower, ratio, upper_name):
    points, conf, camera, height = _observe(subject)
    est = estimate_proportions(_drawn_short(points, side, factor), conf, camera, height)
    lengths = est.skeleton.bone_lengths
    raised = lengths[JOINT_INDEX[lower]]
    assert raised == pytest.approx(ratio * lengths[JOINT_INDEX[upper]])
    source = {b.group: b.source for b in est.bones}[group]
    assert "raised" in source and upper_name in source
    # the floor brings the bone back towards the subject's, and the other bones with it
    true = subject.bone_lengths[JOINT_INDEX[lower]]
    assert abs(raised - true) < min(0.12 * true, abs(factor * true - true))
    errors = _group_errors_mm(est.skeleton, subject)
    assert errors["thigh"] < 25.0 and errors["upper_arm"] < 25.0
    # where the bones are seen whole, nothing is raised
    whole = estimate_proportions(points, conf, camera, height)
    assert {b.group: b.source for b in whole.bones}[group] == "measured"
