"""The trunk's twist chosen over the clip (recon.mtp.twist): the upper body mirrored where it fits."""

import numpy as np
from scipy.spatial.transform import Rotation

from recon.mtp import twist
from recon.mtp.better_fit import W_OTHER, label_cost
from recon.mtp.branches import limb_rays
from recon.skeleton import JOINTS

from .mtp_synthetic import make_clip

CHEST = JOINTS.index("chest")


def _twisting(n: int = 60, degrees: float = 40.0, seed: int = 41):
    """Return a clip whose upper body twists +-degrees about the camera's vertical at 0.5 Hz,
    its positions, and its labels (0.5 px noise)."""
    clip = make_clip(n, seed=seed, amplitude_deg=1)
    x = clip.positions.copy()
    upper = list(twist.UPPER)
    for k in range(n):
        angle = np.radians(degrees) * np.sin(2 * np.pi * 0.5 * k / clip.fps)
        turn = Rotation.from_rotvec([0.0, angle, 0.0]).as_matrix()
        x[k, upper] = x[k, CHEST] + (x[k, upper] - x[k, CHEST]) @ turn.T
    points = clip.camera.project(x) + np.random.default_rng(seed).normal(scale=0.5,
                                                                        size=(n, 17, 2))
    return clip, x, points


def test_mirrored_upper_turns_the_shoulders_the_other_way_where_the_labels_stay():
    clip, x, points = _twisting()
    rays, seen = limb_rays(points, clip.confidence, clip.camera)
    mirror = twist.mirrored_upper(x, rays, seen)
    # the shoulder line's pointing in depth is the other way round (its image the same)
    ls, rs = twist.SHOULDERS
    depth = lambda p: (p[:, ls, 2] - p[:, rs, 2]) / np.linalg.norm(p[:, ls] - p[:, rs], axis=1)
    assert np.abs(depth(x)).max() > 0.5
    np.testing.assert_allclose(depth(mirror), -depth(x), atol=0.05)
    # the hips, legs and waist do not move; the upper body's labels stay within a few px
    lower = [j for j in range(17) if j not in twist.UPPER and j != CHEST]
    np.testing.assert_allclose(mirror[:, lower + [CHEST]], x[:, lower + [CHEST]])
    moved = np.linalg.norm(clip.camera.project(mirror) - clip.camera.project(x), axis=-1)
    assert moved[:, list(twist.UPPER)].max() < 15.0
    # the bones of the upper body keep their lengths (the arms' joints slid along rays: nearly)
    for a, b in (("chest", "neck"), ("neck", "head"), ("chest", "l_shoulder")):
        ia, ib = JOINTS.index(a), JOINTS.index(b)
        np.testing.assert_allclose(np.linalg.norm(mirror[:, ib] - mirror[:, ia], axis=1),
                                   np.linalg.norm(x[:, ib] - x[:, ia], axis=1), rtol=1e-9)


def test_choose_twist_takes_the_mirrored_stretch_whose_labels_fit_better():
    clip, truth, points = _twisting()
    rays, seen = limb_rays(points, clip.confidence, clip.camera)
    # the solve took the wrong way over one twist (frames 20-40, where the truth is negative)
    kept = truth.copy()
    wrong = slice(20, 40)
    kept[wrong] = twist.mirrored_upper(truth, rays, seen)[wrong]
    other = twist.mirrored_upper(kept, rays, seen)
    merged, took = twist.choose_twist(kept, other, points, seen, clip.camera)
    tw_true = twist.twist_angles(truth)
    deep = np.abs(tw_true) > 15
    assert took[wrong][deep[wrong]].all()                 # the wrong stretch is put back
    assert not took[:20][deep[:20]].any() and not took[40:][deep[40:]].any()
    err = lambda x: np.linalg.norm(x - truth, axis=-1)[:, list(twist.UPPER)].mean()
    assert err(merged) < 0.25 * err(kept)


def test_choose_twist_holds_an_operators_first_frame_and_changes_only_where_it_pays():
    clip, truth, points = _twisting()
    rays, seen = limb_rays(points, clip.confidence, clip.camera)
    other = twist.mirrored_upper(truth, rays, seen)
    # the truth kept: nothing to take
    _, took = twist.choose_twist(truth, other, points, seen, clip.camera)
    assert not took.any()
    # every frame mirrored: all taken, but frame 0 held where an operator gave it
    _, took = twist.choose_twist(other, truth, points, seen, clip.camera, hold_first=False)
    deep = np.abs(twist.twist_angles(truth)) > 15
    assert took[deep].all()
    _, held = twist.choose_twist(other, truth, points, seen, clip.camera, hold_first=True)
    assert not held[0]


def test_twists_tells_a_twisting_trunk_from_a_still_one():
    clip, x, _ = _twisting()
    assert twist.twists(x, clip.fps)
    assert not twist.twists(clip.positions, clip.fps)


def test_mtp_plus_tries_the_other_twist_only_on_a_twisting_clip(monkeypatch):
    import recon.reconstruct as rc
    from recon.mtp.init import first_frame_from_3d
    from recon.tracks import Tracks
    # 45 degrees: at 40 the refined clip twists past TWIST_TRY_DEG in 13 to 15 of the 60
    # frames, at the edge of TWIST_TRY_SHARE; at 45 in 21
    clip, truth, points = _twisting(n=60, degrees=45.0)
    tracks = Tracks(points, clip.confidence, 640, 480, clip.fps)
    first = first_frame_from_3d(truth[0], points[0], clip.camera)
    calls = []
    choose = rc.choose_twist

    def spy(kept, other, *args, **kwargs):
        calls.append(np.abs(twist.twist_angles(other) - twist.twist_angles(kept)).max())
        return choose(kept, other, *args, **kwargs)

    monkeypatch.setattr(rc, "choose_twist", spy)
    rec = rc.reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp+")
    assert len(calls) == 1 and calls[0] > 40      # once, with the upper body turned the other way
    assert np.isfinite(rec.positions_camera).all()
    # the report says which frames took the other twist: here, frames 10-19
    took = np.zeros(len(truth), dtype=bool)
    took[10:20] = True
    monkeypatch.setattr(rc, "choose_twist",
                        lambda kept, other, *a, **k: (np.where(took[:, None, None], other, kept),
                                                      took))
    rec = rc.reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp+")
    assert rec.report["summary"]["trunk_twisted_frames"] == 10
    assert rec.report["trunk_twisted"] == [{"first": 10, "last": 19}]
    calls.clear()
    still = make_clip(40, seed=11, noise_px=1.0)
    tracks = Tracks(still.points_2d, still.confidence, 640, 480, still.fps)
    first = first_frame_from_3d(still.positions[0], still.points_2d[0], still.camera)
    rec = rc.reconstruct(tracks, first_frame=first, focal_px=still.camera.focal_px, mode="mtp+")
    assert calls == []
    assert rec.report["summary"]["trunk_twisted_frames"] == 0 and rec.report["trunk_twisted"] == []


def test_choose_twist_does_not_turn_the_upper_body_round_on_the_hips():
    """A state twisted past the spine's limits (here 150 degrees) is not taken even where it
    fits the labels better (an auto-init lost at 120 degrees took such a state: 157 to 219 mm)."""
    clip, truth, _ = _twisting(degrees=10.0)
    upper = list(twist.UPPER)
    turn = Rotation.from_rotvec([0.0, np.radians(150.0), 0.0]).as_matrix()
    round_ = truth.copy()
    round_[:, upper] = truth[:, CHEST, None] + (truth[:, upper] - truth[:, CHEST, None]) @ turn.T
    assert np.abs(twist.twist_angles(round_)).min() > 120
    # the labels a little nearer the turned-round body's: it fits them better
    points = 0.45 * clip.camera.project(truth) + 0.55 * clip.camera.project(round_)
    seen = np.ones(truth.shape[:2], bool)
    fit = lambda x: label_cost(x, points, seen, clip.camera)
    assert np.all(fit(round_) < fit(truth) - 3 * W_OTHER)
    _, took = twist.choose_twist(truth, round_, points, seen, clip.camera, hold_first=False)
    assert not took.any()
    # within the limits the better fit is taken
    near = truth.copy()
    turn = Rotation.from_rotvec([0.0, np.radians(30.0), 0.0]).as_matrix()
    near[:, upper] = truth[:, CHEST, None] + (truth[:, upper] - truth[:, CHEST, None]) @ turn.T
    _, took = twist.choose_twist(truth, near, clip.camera.project(near), seen, clip.camera,
                                 hold_first=False)
    assert took.all()


def test_swings_tells_a_turn_through_the_image_plane_in_a_few_frames():
    from recon.mtp.facing import swings, turn_angles
    clip = make_clip(40, seed=12, amplitude_deg=1)
    x = clip.positions.copy()
    pelvis = x[:, :1]

    def turned(degrees):                        # the whole body about the camera's vertical
        out = x.copy()
        for k, a in enumerate(np.radians(degrees)):
            r = Rotation.from_rotvec([0.0, a, 0.0]).as_matrix()
            out[k] = pelvis[k] + (x[k] - pelvis[k]) @ r.T
        return out

    base = np.degrees(turn_angles(x)[1])
    to = lambda target: turned(base - target)             # (a turn about +y lowers the angle)
    steady = to(np.full(40, 40.0))                        # held 40 degrees out of the plane
    np.testing.assert_allclose(np.degrees(turn_angles(steady)[1]), 40.0, atol=0.5)
    assert not swings(steady, clip.fps)
    assert swings(to(np.where(np.arange(40) < 20, 40.0, -40.0)), clip.fps)   # in one frame
    assert not swings(to(np.linspace(40.0, -40.0, 40)), clip.fps)   # 2 degrees a frame, 41 deg/s


def test_mtp_plus_tries_the_mirrored_body_after_a_swing_holding_only_an_operators_frame(
        monkeypatch):
    import dataclasses
    import recon.reconstruct as rc
    from recon.mtp.init import first_frame_from_3d
    from recon.tracks import Tracks
    clip = make_clip(40, seed=11, noise_px=1.0)
    tracks = Tracks(clip.points_2d, clip.confidence, 640, 480, clip.fps)
    given = first_frame_from_3d(clip.positions[0], clip.points_2d[0], clip.camera)
    monkeypatch.setattr(rc, "swings", lambda x, fps: True)
    calls = []
    took = np.zeros(40, dtype=bool)
    took[25:31] = True

    def spy(kept, other, points, seen, camera, joints, anchor, hold_first=True, extra=None):
        calls.append((hold_first, float(np.abs(other - kept).max())))
        return np.where(took[:, None, None], other, kept), took

    monkeypatch.setattr(rc, "choose_better_fit", spy)
    rec = rc.reconstruct(tracks, first_frame=given, focal_px=clip.camera.focal_px, mode="mtp+")
    assert len(calls) == 1 and calls[0][0] is True and calls[0][1] > 0.05
    # the frames taken from the mirrored body count as the torso turned back
    runs = rec.report["torso_turned"]
    assert any(r["first"] <= 25 and r["last"] >= 30 for r in runs)
    calls.clear()
    # from auto-init's frame 0 too, which is a guess: not held there
    auto = dataclasses.replace(given, solved_from_labels=True)
    rc.reconstruct(tracks, first_frame=auto, focal_px=clip.camera.focal_px, mode="mtp+")
    assert len(calls) == 1 and calls[0][0] is False and calls[0][1] > 0.05


def test_the_better_fit_counts_the_posture(monkeypatch):
    """Two clips of one motion, apart in frames 10-19: there the other one fits its labels
    exactly and the kept one is 1 px off, but the other one's limbs are bent the wrong ways
    (a joint-limit penalty of 50 a frame, which the posture cost weighs). By the labels alone
    the other one wins there; with its posture the kept one stays."""
    from recon.mtp import better_fit

    clip = make_clip(30, seed=3)
    frames = np.arange(10, 20)
    other = clip.positions.copy()
    kept = other.copy()
    kept[frames, :, :2] += kept[frames, :, 2:] / clip.camera.focal_px   # 1 px off its labels
    points = clip.camera.project(other)
    seen = np.ones(points.shape[:2], bool)

    def posture(x):
        limits = np.zeros(len(x))
        if x is other:
            limits[frames] = 50.0
        return np.zeros(len(x)), limits

    monkeypatch.setattr(better_fit, "frame_posture_costs", posture)
    choose = lambda: better_fit.choose_better_fit(kept, other, points, seen,  # noqa: E731
                                                  clip.camera, tuple(range(17)), 0)
    out, took = choose()
    assert not took.any() and np.array_equal(out, kept)
    monkeypatch.setattr(better_fit, "W_POSTURE_LIMITS", 0.0)
    assert choose()[1][frames].all()
