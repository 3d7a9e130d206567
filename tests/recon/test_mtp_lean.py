"""The trunk's lean chosen over the clip ("mtp+", recon.mtp.lean) and the spine's bend term."""

import numpy as np
from scipy.spatial.transform import Rotation

from recon.mtp.lean import UPPER_ALL, choose_lean, forward_lean, mirrored_lean
from recon.mtp.positions import refine_positions
from recon.skeleton import JOINT_INDEX as JI

from .mtp_synthetic import make_clip


def _leaned(x, degrees):
    """Return positions with every joint above the pelvis turned forward (towards the face)
    by ``degrees`` (F,) about the hip line through the pelvis."""
    left = x[:, JI["l_hip"]] - x[:, JI["r_hip"]]
    left /= np.linalg.norm(left, axis=-1, keepdims=True)
    turn = Rotation.from_rotvec(left * np.radians(degrees)[:, None]).as_matrix()
    out = x.copy()
    up = list(UPPER_ALL)
    out[:, up] = x[:, :1] + np.einsum("fij,fkj->fki", turn, x[:, up] - x[:, :1])
    return out


def _facing_the_camera(x):
    """Return positions turned about the camera's vertical through the pelvis, frame by
    frame, so that the hip line lies across the image."""
    hips = x[:, JI["l_hip"]] - x[:, JI["r_hip"]]
    yaw = np.arctan2(hips[:, 2], hips[:, 0])
    turn = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0])).as_matrix()
    return x[:, :1] + np.einsum("fij,fkj->fki", turn, x - x[:, :1])


def _rays(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True), np.ones(x.shape[:2], bool)


def test_mirrored_lean_leans_the_other_way_and_keeps_the_labels_of_a_trunk_facing_the_camera():
    clip = make_clip(30, seed=3, amplitude_deg=2)
    x = _facing_the_camera(_leaned(clip.positions, np.full(30, 25.0)))
    rays, seen = _rays(x)
    m = mirrored_lean(x, rays, seen)
    lean, other = forward_lean(x), forward_lean(m)
    assert (lean > np.sin(np.radians(15))).all()
    np.testing.assert_allclose(other, -lean, atol=0.02)
    # the upper body turned rigidly: its distances kept (the arms' joints moved along rays)
    rigid = [JI[n] for n in ("waist", "chest", "neck", "head", "l_shoulder", "r_shoulder")]
    d = lambda p: np.linalg.norm(p[:, rigid, None] - p[:, None, rigid], axis=-1)
    np.testing.assert_allclose(d(m), d(x), atol=1e-9)
    # facing the camera the labels move little
    moved = np.linalg.norm(clip.camera.project(m) - clip.camera.project(x), axis=-1)
    arms = [JI[n] for n in ("l_elbow", "l_wrist", "r_elbow", "r_wrist")]
    assert moved[:, arms].max() < 1e-6
    # (the trunk's other joints by perspective only: a tenth of what the same 3D move
    # across the image would give)
    shift = np.linalg.norm(m[:, JI["neck"]] - x[:, JI["neck"]], axis=-1)
    across = clip.camera.focal_px * shift / x[:, JI["neck"], 2]
    assert (moved[:, JI["neck"]] < 0.25 * across).all()
    assert (m[:, :1] == x[:, :1]).all() and (m[:, JI["l_knee"]] == x[:, JI["l_knee"]]).all()


def test_mirrored_lean_leaves_a_subject_seen_side_on():
    clip = make_clip(10, seed=4, amplitude_deg=2)
    x = clip.positions.copy()
    # the hips' line along the pelvis's ray: turned 90 degrees
    centre = x[:, :1]
    turn = Rotation.from_rotvec([0.0, np.pi / 2, 0.0]).as_matrix()
    x = centre + np.einsum("ij,fkj->fki", turn, x - centre)
    x = _leaned(x, np.full(10, -20.0))
    rays, seen = _rays(x)
    np.testing.assert_allclose(mirrored_lean(x, rays, seen), x, atol=1e-12)


def test_choose_lean_puts_forward_a_stretch_that_the_solve_leaned_back():
    clip = make_clip(60, seed=5, amplitude_deg=2)
    t = np.arange(60)
    lean_deg = 30.0 * np.exp(-0.5 * ((t - 30) / 8.0) ** 2)      # a forward bend and back up
    truth = _leaned(clip.positions, lean_deg)
    rays, seen = _rays(truth)
    solved = truth.copy()
    wrong = (t >= 22) & (t <= 38)                                 # leaned back, 19-30 degrees
    solved[wrong] = mirrored_lean(truth, rays, seen)[wrong]
    assert (forward_lean(solved[wrong]) < -np.sin(np.radians(15))).all()
    out, mirrored = choose_lean(solved, rays, seen)
    assert mirrored[wrong].all()
    assert (forward_lean(out) > -np.sin(np.radians(10))).all()
    trunk = [JI[n] for n in ("waist", "chest", "neck", "head", "l_shoulder", "r_shoulder")]
    np.testing.assert_allclose(out[wrong][:, trunk], truth[wrong][:, trunk], atol=1e-6)
    assert not mirrored[0]


def test_choose_lean_keeps_an_upright_trunk_and_a_given_first_frame():
    clip = make_clip(40, seed=6, amplitude_deg=2)
    x = _leaned(clip.positions, np.full(40, -6.0))                # a little back: as solved
    rays, seen = _rays(x)
    out, mirrored = choose_lean(x, rays, seen)
    assert not mirrored.any() and (out == x).all()
    # a first frame leaning 40 degrees back is held when given, turned when not
    x[:] = _leaned(clip.positions, np.full(40, -40.0))
    _, held = choose_lean(x, rays, seen, hold_first=True)
    _, free = choose_lean(x, rays, seen, hold_first=False)
    assert not held[0] and free.all()


def test_bend_residual_is_the_chord_past_its_free_part_and_its_jacobian_is_exact():
    from recon.mtp.positions import BEND_ARM_M, BEND_FREE, _System
    clip = make_clip(6, seed=7, amplitude_deg=2)
    x = clip.positions.copy()
    # frames 0-2 bent 40 degrees at the chest (the neck turned about the chest), 3-5 straight
    chest, neck = JI["chest"], JI["neck"]
    left = x[:, JI["l_hip"]] - x[:, JI["r_hip"]]
    left /= np.linalg.norm(left, axis=-1, keepdims=True)
    turn = Rotation.from_rotvec(left[:3] * np.radians(40.0)).as_matrix()
    x[:3, neck] = x[:3, chest] + np.einsum("fij,fj->fi", turn, x[:3, neck] - x[:3, chest])
    visible = np.zeros(x.shape[:2], bool)           # the bend's rows alone (and the pull)
    system = _System(x, np.zeros(x.shape[:2] + (2,)), visible, clip.camera, clip.skeleton,
                     0.0, 0.0, w_bend=2.0)
    r, jac = system.build(x)
    bend = r[-x.size - 6:-x.size]
    u = x[:, chest] - x[:, JI["waist"]]
    v = x[:, neck] - x[:, chest]
    chord = np.linalg.norm(v / np.linalg.norm(v, axis=-1, keepdims=True)
                           - u / np.linalg.norm(u, axis=-1, keepdims=True), axis=-1)
    expected = 2.0 * system.scale * BEND_ARM_M * np.maximum(chord - BEND_FREE, 0.0)
    np.testing.assert_allclose(bend, expected, rtol=1e-12, atol=1e-12)
    assert (bend[:3] > 0).all() and (bend[3:] == 0).all()
    dense, step = jac.toarray(), 1e-6
    for col in range(x.size):
        hi, lo = x.ravel().copy(), x.ravel().copy()
        hi[col] += step
        lo[col] -= step
        numeric = (system.build(hi.reshape(x.shape))[0] - system.build(lo.reshape(x.shape))[0])
        np.testing.assert_allclose(dense[:, col], numeric / (2 * step), atol=1e-5)
    # the compiled kernel makes the same rows
    compiled = system.evaluate(x, jacobian=False)
    np.testing.assert_allclose(np.sort(compiled), np.sort(r), rtol=1e-12, atol=1e-12)
