"""The "mtp+" additions: whole-clip position refinement and re-seeding a lost frame."""

import numpy as np
import scipy.sparse as sp

from recon.mtp.positions import refine_positions, rigid_pairs
from recon.mtp.sequence import iter_reconstruct
from recon.skeleton import JOINTS

from .mtp_synthetic import make_clip


def test_refinement_removes_noise_and_keeps_bones():
    clip = make_clip(40, seed=31, noise_px=1.0)
    rng = np.random.default_rng(31)
    start = clip.positions + rng.normal(scale=0.02, size=clip.positions.shape)
    out = refine_positions(start, clip.points_2d, clip.confidence, clip.camera, clip.skeleton,
                           w_smooth=0.3)
    err = lambda p: np.linalg.norm(p - clip.positions, axis=-1).mean()
    assert err(out) < 0.75 * err(start)
    pairs, lengths = rigid_pairs(clip.skeleton)
    got = np.linalg.norm(out[:, pairs[:, 1]] - out[:, pairs[:, 0]], axis=-1)
    assert np.abs(got - lengths).max() < 0.01
    res = np.linalg.norm(clip.camera.project(out) - clip.clean_2d, axis=-1)
    assert res.mean() < 1.0


def test_refinement_ignores_missing_labels():
    clip = make_clip(20, seed=32)
    pts, conf = clip.points_2d.copy(), clip.confidence.copy()
    pts[5:9, 7], conf[5:9, 7] = np.nan, 0.0
    out = refine_positions(clip.positions, pts, conf, clip.camera, clip.skeleton, w_smooth=0.3)
    assert np.all(np.isfinite(out))
    err = np.linalg.norm(out - clip.positions, axis=-1)
    assert err.mean() < 0.01 and err[5:9, 7].max() < 0.08


def test_mtp_plus_reseeds_a_frame_that_lost_its_labels():
    clip = make_clip(4, seed=33, amplitude_deg=5)
    wrong_root = clip.root[0] * [1.0, 1.0, 1.3]   # a first frame 30 % too far away
    res = {}
    for mode in ("mtp", "mtp+"):
        fits = [f for _, f in iter_reconstruct(
            clip.points_2d, clip.confidence, camera=clip.camera, skeleton=clip.skeleton,
            first_root=wrong_root, first_rotations=clip.rotations[0], mode=mode)]
        res[mode] = np.nanmean(fits[1].residual_px)
    assert res["mtp+"] < 0.5 * res["mtp"]


def test_lean_prior_holds_the_trunk_that_the_labels_hardly_see():
    clip = make_clip(40, seed=34, noise_px=1.0, amplitude_deg=1)   # a nearly constant lean
    rng = np.random.default_rng(34)
    start = clip.positions.copy()
    # the trunk above the waist wandering in depth along the rays of its labels, as a
    # per-frame solve lets it: the labels cannot tell
    # (two whole periods: its median is 0)
    wobble = 0.12 * np.sin(np.linspace(0, 4 * np.pi, 40, endpoint=False) + rng.uniform(0, 6))
    upper = [j for j, name in enumerate(JOINTS)
             if name in ("chest", "neck", "head") or "shoulder" in name or "elbow" in name
             or "wrist" in name]
    z = start[:, upper, 2]
    start[:, upper] *= ((z + wobble[:, None]) / z)[..., None]
    neck = JOINTS.index("neck")
    lean = lambda x: x[:, neck, 2] - x[:, 0, 2]
    err = lambda x: np.abs(lean(x) - lean(clip.positions)).mean()
    plain = refine_positions(start, clip.points_2d, clip.confidence, clip.camera, clip.skeleton)
    held = refine_positions(start, clip.points_2d, clip.confidence, clip.camera, clip.skeleton,
                            w_lean=3.0)
    assert err(held) < 0.75 * err(plain) and err(held) < 0.3 * err(start)
    res = np.linalg.norm(clip.camera.project(held) - clip.clean_2d, axis=-1)
    assert res.mean() < 1.5


def test_twist_prior_turns_the_shoulders_back_in_line_with_the_hips():
    clip = make_clip(30, seed=35, noise_px=0.5, amplitude_deg=1)
    start = clip.positions.copy()
    # the left shoulder 8 cm nearer and the right 8 cm further along their rays, as a
    # per-frame solve may leave them: the labels cannot tell
    for name, dz in (("l_shoulder", -0.08), ("r_shoulder", 0.08)):
        j = JOINTS.index(name)
        z = start[:, j, 2]
        start[:, j] *= ((z + dz) / z)[:, None]
    ls, rs, lh, rh = (JOINTS.index(n) for n in ("l_shoulder", "r_shoulder", "l_hip", "r_hip"))

    def twist(x):
        a, b = x[:, ls] - x[:, rs], x[:, lh] - x[:, rh]
        return a[:, 2] / np.linalg.norm(a, axis=1) - b[:, 2] / np.linalg.norm(b, axis=1)

    err = lambda x: np.abs(twist(x) - twist(clip.positions)).mean()
    args = (clip.points_2d, clip.confidence, clip.camera, clip.skeleton)
    plain = refine_positions(start, *args, w_bone=1.0)
    held = refine_positions(start, *args, w_bone=1.0, w_twist=3.0)
    assert err(plain) > 0.03
    assert err(held) < 0.2 * err(plain)
    res = np.linalg.norm(clip.camera.project(held) - clip.clean_2d, axis=-1)
    assert res.mean() < 1.0


def _banded_spd(n: int, half_band: int, rng):
    diagonals = [rng.normal(size=n - k) * 0.3 for k in range(1, half_band + 1)]
    lower = sp.diags(diagonals, [-k for k in range(1, half_band + 1)], shape=(n, n))
    return (lower + lower.T + sp.identity(n) * (2.0 * half_band)).tocsr()


def test_banded_solve_matches_sparse_lu_on_a_positive_definite_system():
    from scipy.sparse.linalg import spsolve
    from recon.mtp.positions import solve_banded_spd
    rng = np.random.default_rng(3)
    lhs = _banded_spd(400, 7, rng)
    rhs = rng.normal(size=400)
    x = solve_banded_spd(lhs, rhs)
    np.testing.assert_allclose(x, spsolve(lhs.tocsc(), rhs), atol=1e-10)
    np.testing.assert_allclose(lhs @ x, rhs, atol=1e-10)


def test_banded_solve_falls_back_to_lu_when_not_positive_definite():
    from recon.mtp.positions import solve_banded_spd
    rng = np.random.default_rng(4)
    lhs = _banded_spd(200, 3, rng)
    lhs = (lhs - sp.identity(200) * 12.0).tocsr()      # every diagonal entry negative
    rhs = rng.normal(size=200)
    np.testing.assert_allclose(lhs @ solve_banded_spd(lhs, rhs), rhs, atol=1e-8)


def test_banded_solve_stays_exact_where_single_precision_cannot_factor_well(monkeypatch):
    import recon.mtp.positions as positions
    double = []
    solveh = positions.solveh_banded
    monkeypatch.setattr(positions, "solveh_banded",
                        lambda *a, **k: double.append(1) or solveh(*a, **k))
    # squared second differences (as the accelerations), barely damped: condition 1.6e8,
    # beyond what refining a float32 factor can repair
    n = 300
    d2 = sp.diags([np.ones(n - 2), -2 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2],
                  shape=(n - 2, n))
    lhs = (d2.T @ d2 + sp.identity(n) * 1e-7).tocsr()
    rhs = lhs @ np.random.default_rng(5).normal(size=n)
    x = positions.solve_banded_spd(lhs, rhs)
    assert double, "the double-precision solve was not used"
    assert np.linalg.norm(lhs @ x - rhs) <= 1e-12 * np.linalg.norm(rhs)
    # a well-conditioned system stays in single precision, refined to double's rounding
    double.clear()
    lhs = _banded_spd(300, 4, np.random.default_rng(6))
    rhs = np.random.default_rng(7).normal(size=300)
    x = positions.solve_banded_spd(lhs, rhs)
    assert not double and np.linalg.norm(lhs @ x - rhs) <= 1e-12 * np.linalg.norm(rhs)
