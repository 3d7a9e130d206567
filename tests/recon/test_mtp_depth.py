"""The depth scales of "mtp+" (recon.mtp.depth) and the refinement's scale-free accelerations."""

import numpy as np

from recon.mtp import depth
from recon.mtp.compiled_paths import add_depth_votes
from recon.mtp.depth import depth_scales, moved_in_depth
from recon.mtp.positions import _System

from .mtp_synthetic import make_clip


def _scaled(positions: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """Return positions (F, 17, 3) moved along the camera rays by ``factor`` (F,)."""
    return positions * np.asarray(factor, float)[:, None, None]


def test_depth_scales_bring_a_body_placed_too_near_back_out():
    clip = make_clip(60, seed=41, noise_px=1.0, amplitude_deg=35)
    near = _scaled(clip.positions, np.full(60, 0.9))      # same labels, 10 % too near
    s = depth_scales(near, clip.points_2d, clip.confidence, clip.camera, clip.skeleton)
    assert s.shape == (60,)
    # the labels say: about 1 / 0.9 farther (within a few per cent), and never nearer
    assert abs(np.median(s) - 1 / 0.9) < 0.04
    assert s.min() > 1.02


def test_depth_scales_bring_a_body_placed_too_far_nearer():
    # the per-frame solve does this where its K-1 posture's bones lie flatter than the labels'
    clip = make_clip(60, seed=45, noise_px=1.0, amplitude_deg=35)
    far = _scaled(clip.positions, np.full(60, 1.1))
    s = depth_scales(far, clip.points_2d, clip.confidence, clip.camera, clip.skeleton)
    assert abs(np.median(s) - 1 / 1.1) < 0.04
    assert s.max() < 0.98


def test_the_refinement_starts_a_little_farther_than_the_scales_say():
    clip = make_clip(40, seed=46, noise_px=1.0, amplitude_deg=35)
    near = _scaled(clip.positions, np.full(40, 0.9))
    s = depth_scales(near, clip.points_2d, clip.confidence, clip.camera, clip.skeleton)
    moved = moved_in_depth(near, clip.points_2d, clip.confidence, clip.camera, clip.skeleton)
    ratio = moved[..., 2] / near[..., 2]                              # (F, 17)
    assert np.allclose(ratio, depth.START_FARTHER * s[:, None])
    assert depth.START_FARTHER > 1.0
    # the projections do not move
    assert np.allclose(clip.camera.project(moved), clip.camera.project(near), atol=1e-9)


def test_depth_scales_keep_the_true_depth():
    clip = make_clip(60, seed=42, noise_px=1.0, amplitude_deg=35)
    s = depth_scales(clip.positions, clip.points_2d, clip.confidence, clip.camera,
                     clip.skeleton)
    assert abs(np.median(s) - 1.0) < 0.03


def test_depth_scales_are_one_without_labels():
    clip = make_clip(10, seed=43)
    conf = np.zeros_like(clip.confidence)
    s = depth_scales(clip.positions, np.full_like(clip.points_2d, np.nan), conf, clip.camera,
                     clip.skeleton)
    assert np.array_equal(s, np.ones(10))


def test_depth_scales_follow_a_changing_depth_error():
    clip = make_clip(80, seed=44, noise_px=0.5, amplitude_deg=35)
    error = np.linspace(0.85, 1.0, 80)                    # the solve drifting nearer backwards
    s = depth_scales(_scaled(clip.positions, error), clip.points_2d, clip.confidence,
                     clip.camera, clip.skeleton)
    assert np.abs(s * error - 1.0).mean() < 0.03
    assert s[:20].mean() > s[-20:].mean() + 0.08


def test_lengths_past_the_table_widen_the_noise_instead_of_clipping(monkeypatch):
    # A table of 20 noise stds (70 px) against thighs and shins of 90-110 px: clipped to
    # the table they would all look frontal at any depth.
    clip = make_clip(60, seed=41, noise_px=1.0, amplitude_deg=35, depth=2.0)
    near = _scaled(clip.positions, np.full(60, 0.9))
    full = depth_scales(near, clip.points_2d, clip.confidence, clip.camera, clip.skeleton)
    monkeypatch.setattr(depth, "_TABLE_MAX", 20.0)
    depth._table.cache_clear()
    try:
        legs = np.linalg.norm(np.diff(clip.points_2d[:, [11, 12]], axis=1), axis=-1)
        assert np.median(legs) > 20.0 * np.sqrt(2) * depth.NOISE_PX
        small = depth_scales(near, clip.points_2d, clip.confidence, clip.camera, clip.skeleton)
    finally:
        monkeypatch.undo()
        depth._table.cache_clear()
    assert np.median(full) > 1.06 and np.median(small) > 1.04


def _accelerations(system: _System, x: np.ndarray) -> np.ndarray:
    """Return the acceleration residuals of ``system`` at ``x`` (they follow the bones')."""
    r, _ = system.build(x)
    start = 2 * int(system.visible.sum()) + system.n * len(system.pairs)
    count = (system.n - 2) * 17 * 3 + (system.n - 2)
    return r[start:start + count]


def test_accelerations_do_not_pull_the_body_towards_the_camera():
    clip = make_clip(30, seed=46, amplitude_deg=30)
    system = _System(clip.positions, clip.points_2d, clip.confidence > 0, clip.camera,
                     clip.skeleton, 1.0, 10.0)
    base = _accelerations(system, clip.positions)
    near = _accelerations(system, _scaled(clip.positions, np.full(30, 0.9)))
    np.testing.assert_allclose(near, base, atol=1e-9)
    # a depth that wobbles from frame to frame costs
    wobble = 1.0 + 0.02 * (-1.0) ** np.arange(30)
    assert np.sum(_accelerations(system, _scaled(clip.positions, wobble)) ** 2) \
        > 4 * np.sum(base ** 2)


def test_acceleration_jacobian_matches_finite_differences():
    clip = make_clip(6, seed=47, noise_px=1.0)
    x = clip.positions + np.random.default_rng(47).normal(scale=0.03, size=clip.positions.shape)
    system = _System(x, clip.points_2d, clip.confidence > 0, clip.camera, clip.skeleton,
                     1.0, 10.0)
    r, jac = system.build(x)
    jac = jac.toarray()
    start = 2 * int(system.visible.sum()) + system.n * len(system.pairs)
    rows = slice(start, start + (system.n - 2) * 52)
    eps = 1e-7
    for i in range(0, x.size, 7):
        xp = x.ravel().copy()
        xp[i] += eps
        numeric = (system.build(xp.reshape(x.shape))[0] - r)[rows] / eps
        np.testing.assert_allclose(numeric, jac[rows, i], atol=1e-4 * max(1.0, np.abs(jac).max()))


def test_compiled_depth_votes_agree_with_numpy_bit_for_bit():
    rng = np.random.default_rng(5)
    frames = np.sort(rng.integers(0, 20, 300))
    image, frontal = rng.uniform(-1.0, 90.0, 300), rng.uniform(0.0, 100.0, 300)
    evidence = np.zeros((20, len(depth.SCALES)))
    add_depth_votes(depth._table(), depth._TABLE_STEP, frames, image, frontal, depth.SCALES,
                    evidence)
    expected = np.zeros_like(evidence)
    np.add.at(expected, frames, depth._lookup(depth._table(), image[:, None],
                                              frontal[:, None] / depth.SCALES[None]))
    np.testing.assert_array_equal(evidence, expected)
