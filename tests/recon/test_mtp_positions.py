"""The "mtp+" additions: whole-clip position refinement and re-seeding a lost frame."""

import numpy as np
import pytest
import scipy.sparse as sp

from recon.mtp import compiled_normal as cn
from recon.mtp.floor import ANKLES
from recon.mtp.positions import _System, refine_positions, rigid_pairs
from recon.mtp.sequence import iter_reconstruct
from recon.skeleton import JOINTS
from scipy.spatial.transform import Rotation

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


def test_refinement_holds_the_first_frame_that_later_frames_pull_away():
    clip = make_clip(20, seed=36, noise_px=0.5, amplitude_deg=2)
    start = clip.positions.copy()
    # frames 1-19 start with the left leg 20 cm farther along its labels' rays (the labels
    # cannot tell), frame 0 as given
    leg = [JOINTS.index(n) for n in ("l_knee", "l_ankle")]
    z = start[1:, leg, 2]
    start[1:, leg] *= ((z + 0.2) / z)[..., None]
    args = (clip.points_2d, clip.confidence, clip.camera, clip.skeleton)
    moved = lambda x: np.linalg.norm(x[0] - start[0], axis=-1).max()
    held = refine_positions(start, *args, w_smooth=1.0)
    assert moved(held) < 0.01
    loose = refine_positions(start, *args, w_smooth=1.0, first_pull=1.0)
    assert moved(loose) > 3 * moved(held)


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
    # the lean prior alone: frame 0 not held (a held true frame 0 anchors the lean too)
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
    plain = refine_positions(start, clip.points_2d, clip.confidence, clip.camera, clip.skeleton,
                             first_pull=1.0)
    held = refine_positions(start, clip.points_2d, clip.confidence, clip.camera, clip.skeleton,
                            w_lean=3.0, first_pull=1.0)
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
    held = refine_positions(start, *args, w_bone=1.0, w_twist=3.0, twist_huber=0.0)
    assert err(plain) > 0.03
    assert err(held) < 0.2 * err(plain)
    res = np.linalg.norm(clip.camera.project(held) - clip.clean_2d, axis=-1)
    assert res.mean() < 1.0
    # the robust twist (linear beyond TWIST_HUBER px, the default) pulls less, but still
    # turns most of a twist that the labels do not show back
    robust = refine_positions(start, *args, w_bone=1.0, w_twist=3.0)
    assert err(held) < err(robust) < 0.35 * err(plain)


def test_robust_twist_lets_a_trunk_twist_that_its_labels_show():
    """A trunk twisted 40 degrees against the hips (a side twist): the quadratic twist
    prior pulls the shoulders back in line, the robust one (linear beyond TWIST_HUBER px,
    the default) keeps much of the twist that the labels show (at this weight they show
    it weakly: without the prior the twist is kept whole)."""
    from recon.mtp.positions import TWIST_HUBER
    assert TWIST_HUBER > 0
    clip = make_clip(30, seed=37, noise_px=0.5, amplitude_deg=1)
    truth = clip.positions.copy()
    chest = JOINTS.index("chest")
    turn = Rotation.from_rotvec([0.0, np.radians(40.0), 0.0]).as_matrix()   # about camera y
    upper = [JOINTS.index(n) for n in ("neck", "head", "l_shoulder", "l_elbow", "l_wrist",
                                        "r_shoulder", "r_elbow", "r_wrist")]
    truth[:, upper] = truth[:, chest, None] + (truth[:, upper] - truth[:, chest, None]) @ turn.T
    points = clip.camera.project(truth) + np.random.default_rng(3).normal(
        scale=0.5, size=truth.shape[:2] + (2,))
    ls, rs, lh, rh = (JOINTS.index(n) for n in ("l_shoulder", "r_shoulder", "l_hip", "r_hip"))

    def twist(x):
        a, b = x[:, ls] - x[:, rs], x[:, lh] - x[:, rh]
        return a[:, 2] / np.linalg.norm(a, axis=1) - b[:, 2] / np.linalg.norm(b, axis=1)

    err = lambda x: np.abs(twist(x) - twist(truth)).mean()
    args = (points, clip.confidence, clip.camera, clip.skeleton)
    start = truth + np.random.default_rng(4).normal(scale=0.01, size=truth.shape)
    square = refine_positions(start, *args, w_bone=1.0, w_twist=1.0, twist_huber=0.0)
    robust = refine_positions(start, *args, w_bone=1.0, w_twist=1.0)
    assert abs(twist(truth).mean()) > 0.5                  # sines: the twist is there
    kept = lambda x: float(np.mean(twist(x)[1:] / twist(truth)[1:]))   # frame 0 is held
    assert kept(square) < 0.15                              # the quadratic: all but gone
    assert kept(robust) > 0.4
    assert err(robust) < 0.65 * err(square)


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


def test_banded_solve_factors_on_one_blas_thread_and_gives_the_threads_back(monkeypatch):
    from threadpoolctl import threadpool_info, threadpool_limits
    import recon.mtp.positions as positions

    def blas_threads():
        return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]

    seen = []
    factor = positions.cholesky_banded
    monkeypatch.setattr(positions, "cholesky_banded",
                        lambda *a, **k: seen.append(blas_threads()) or factor(*a, **k))
    lhs = _banded_spd(300, 4, np.random.default_rng(8))
    rhs = np.random.default_rng(9).normal(size=300)
    # two threads first, so that the limit shows on a one-core machine too
    with threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        np.testing.assert_allclose(lhs @ positions.solve_banded_spd(lhs, rhs), rhs, atol=1e-10)
        after = blas_threads()
    assert 2 in before, before      # (a BLAS built single-threaded stays at 1)
    assert seen and all(n == 1 for n in seen[0]), seen
    assert after == before


def _every_term(n: int = 14, seed: int = 36):
    """Return a short clip's refinement problem with every term active, and its kwargs.

    Labels unseen in a few frames; the trunk lean and the twist; standing ankles on a
    floor (their steps held still), others more than 3 cm under it.
    """
    clip = make_clip(n, seed=seed, noise_px=1.0)
    rng = np.random.default_rng(seed)
    start = clip.positions + rng.normal(scale=0.02, size=clip.positions.shape)
    points, confidence = clip.points_2d.copy(), clip.confidence.copy()
    points[3:6, 7], confidence[3:6, 7] = np.nan, 0.0
    still = np.zeros((n, 2), bool)
    still[2:9, 0], still[5:8, 1] = True, True
    up = np.array([0.0, -1.0, 0.0])                           # camera y points down
    level = float(np.median(start[:, ANKLES] @ up)) + 0.03
    kwargs = dict(w_smooth=0.5, w_bone=5.0, w_lean=1.0, floor=(up, level), still=still,
                  w_floor=1.0, w_still=1.0, w_twist=2.0)
    return clip, start, points, confidence, kwargs


def _system(clip, start, points, confidence, kwargs) -> _System:
    visible = (confidence > 0) & np.isfinite(points).all(axis=-1)
    return _System(start, np.nan_to_num(points), visible, clip.camera, clip.skeleton,
                   kwargs["w_smooth"], kwargs["w_bone"], kwargs["w_lean"], kwargs["floor"],
                   kwargs["still"], kwargs["w_floor"], kwargs["w_still"], kwargs["w_twist"])


def test_compiled_residuals_and_jacobian_match_the_sparse_reference():
    clip, start, points, confidence, kwargs = _every_term()
    system = _system(clip, start, points, confidence, kwargs)
    x = start + np.random.default_rng(1).normal(scale=0.01, size=start.shape)
    system.reweigh(x, 8.0)                      # the robust accelerations' scales too
    assert (system.accel_scale < 1).any() and (system.accel_scale == 1).any()
    system.reweigh_twist(x, 0.5)                # and the robust twist's
    assert (system.twist_scale < 1).any()
    r_ref, jac_ref = system.build(x)
    r, (indptr, cols, vals) = system.evaluate(x)
    floor_rows, _ = system._floor_rows(x)
    assert 0 < len(floor_rows) and (~kwargs["still"]).sum() > 0 and len(system.still_rows)
    assert r.shape == r_ref.shape
    np.testing.assert_allclose(np.sort(r), np.sort(r_ref), rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(system.evaluate(x, jacobian=False), r, rtol=0, atol=0)
    jac = sp.csr_matrix((vals, cols, indptr), shape=(len(r), x.size)).toarray()
    ref = jac_ref.toarray()
    np.testing.assert_allclose(jac.T @ jac, ref.T @ ref, rtol=1e-12, atol=1e-7)
    np.testing.assert_allclose(jac.T @ r, ref.T @ r_ref, rtol=1e-12, atol=1e-7)
    grad = cn.transpose_times(indptr, cols, vals, r, np.empty(x.size))
    np.testing.assert_allclose(grad, ref.T @ r_ref, rtol=1e-12, atol=1e-7)


def test_damped_normal_band_and_solve_match_the_dense_matrix(monkeypatch):
    import recon.mtp.positions as positions
    clip, start, points, confidence, kwargs = _every_term()
    system = _system(clip, start, points, confidence, kwargs)
    r, jac = system.evaluate(start)
    normal = cn.DampedNormal(jac, start)
    normal.shift = 1e-3 * normal.diagonal + 1e-9
    dense = sp.csr_matrix((jac[2], jac[1], jac[0]), shape=(len(r), start.size)).toarray()
    lhs = dense.T @ dense + np.diag(normal.shift)
    np.testing.assert_allclose(normal.diagonal, np.diag(dense.T @ dense), rtol=1e-12)
    v = np.random.default_rng(2).normal(size=start.size)
    np.testing.assert_allclose(normal.matvec(v), lhs @ v, rtol=1e-12, atol=1e-6)
    # the band is T^T lhs T, T = d(positions) / d(coordinates over the pelvis depth)
    t = np.column_stack([normal.from_band(e) for e in np.eye(start.size)])
    np.testing.assert_allclose(normal.to_band(v), t.T @ v, rtol=1e-12, atol=1e-9)
    moved = t.T @ lhs @ t
    k = normal.k
    band = np.asarray(normal.band(np.float64))
    for d in range(k + 1):
        np.testing.assert_allclose(band[d, :start.size - d], np.diag(moved, -d),
                                   rtol=1e-9, atol=1e-9 * np.abs(moved).max())
    outside = np.tril(moved, -k - 1)        # what the band leaves out: rounding
    assert np.abs(outside).max() < 1e-12 * np.abs(moved).max()
    rhs = -(dense.T @ r)
    expected = np.linalg.solve(lhs, rhs)
    np.testing.assert_allclose(positions.solve_banded_spd(normal, rhs), expected, rtol=1e-8,
                               atol=1e-12)
    # the double-precision fallback solves the same system
    def fail(*args, **kwargs):
        raise positions.LinAlgError("not positive definite")
    monkeypatch.setattr(positions, "cholesky_banded", fail)
    np.testing.assert_allclose(positions.solve_banded_spd(normal, rhs), expected, rtol=1e-8,
                               atol=1e-12)
    monkeypatch.setattr(positions, "solveh_banded", fail)        # and LU, the last resort
    np.testing.assert_allclose(positions.solve_banded_spd(normal, rhs), expected, rtol=1e-8,
                               atol=1e-12)


def _refine_reference(start, points, confidence, camera, skeleton, iterations=None, huber=0.0,
                      twist_huber=None, **kwargs):
    """Return positions refined as before the compiled kernels: the Jacobian by scipy
    (:meth:`_System.build`), the normal matrix by sparse products, every trial point's
    Jacobian built, the steps solved to double's rounding; ``huber`` and ``twist_huber``
    as refine_positions'."""
    from recon.mtp.positions import (GAUSS_NEWTON_STEPS, START_DAMPING, STEP_FRACTIONS,
                                     TWIST_HUBER, solve_banded_spd)
    iterations = GAUSS_NEWTON_STEPS if iterations is None else iterations
    twist_huber = TWIST_HUBER if twist_huber is None else twist_huber
    visible = (confidence > 0) & np.isfinite(points).all(axis=-1)
    system = _System(start, np.nan_to_num(points), visible, camera, skeleton,
                     kwargs["w_smooth"], kwargs["w_bone"], kwargs["w_lean"], kwargs["floor"],
                     kwargs["still"], kwargs["w_floor"], kwargs["w_still"], kwargs["w_twist"])
    x = start.copy()
    damping = START_DAMPING
    system.reweigh(x, huber)
    system.reweigh_twist(x, twist_huber)
    r, jac = system.build(x)
    cost = float(r @ r)
    for _ in range(iterations):
        normal = (jac.T @ jac).tocsc()
        grad = jac.T @ r
        diag = normal.diagonal()
        for _attempt in range(4):
            lhs = normal + sp.identity(x.size, format="csc").multiply(damping * diag + 1e-9)
            step = solve_banded_spd(lhs, -grad).reshape(x.shape)
            for fraction in STEP_FRACTIONS:      # shortened before more damping
                trial = x + fraction * step
                trial[..., 2] = np.maximum(trial[..., 2], 0.05)
                r_trial, jac_trial = system.build(trial)
                trial_cost = float(r_trial @ r_trial)
                if trial_cost < cost:
                    break
            if trial_cost < cost:
                x, r, jac, cost = trial, r_trial, jac_trial, trial_cost
                damping = max(damping * 0.3, 1e-7)
                if huber > 0 or twist_huber > 0:   # the scales reweighted at x
                    system.reweigh(x, huber)
                    system.reweigh_twist(x, twist_huber)
                    r, jac = system.build(x)
                    cost = float(r @ r)
                break
            damping *= 10.0
    return x


def test_refinement_matches_the_sparse_reference(monkeypatch):
    import recon.mtp.positions as positions
    clip, start, points, confidence, kwargs = _every_term(n=40)
    args = (start, points, confidence, clip.camera, clip.skeleton)
    expected = _refine_reference(*args, **kwargs)
    got = refine_positions(*args, **kwargs)
    assert np.abs(got - start).max() > 0.01                 # it moved
    # its steps solved to 1e-5 (positions.STEP_RESIDUAL): within 10 um of exact ones
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)
    monkeypatch.setattr(positions, "STEP_RESIDUAL", positions.REFINED_RESIDUAL)
    np.testing.assert_allclose(refine_positions(*args, **kwargs), expected, rtol=0, atol=1e-9)
    # the robust accelerations, reweighted after each accepted step, as the reference does
    robust = refine_positions(*args, **kwargs, huber=positions.ACCEL_HUBER)
    assert np.abs(robust - got).max() > 1e-4
    np.testing.assert_allclose(robust, _refine_reference(*args, huber=positions.ACCEL_HUBER,
                                                         **kwargs), rtol=0, atol=1e-9)
    # the twist quadratic: the same as the reference's, and not the robust twist's
    square = refine_positions(*args, **kwargs, twist_huber=0.0)
    assert np.abs(square - got).max() > 1e-5
    np.testing.assert_allclose(square, _refine_reference(*args, twist_huber=0.0, **kwargs),
                               rtol=0, atol=1e-9)


def test_normal_band_merges_repeated_columns_and_matches_the_dense_product():
    # Rows of the kinds normal_band must handle: a repeated column (merged), entries in
    # up to three frames with their pelvis depth's shares, and single-entry pulls.
    rng = np.random.default_rng(5)
    n_frames, nv = 4, 51
    x = rng.normal(size=(n_frames, 17, 3))
    x[:, :, 2] = 3.0 + rng.uniform(size=(n_frames, 17))
    normal = cn.DampedNormal((np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0)), x)
    rows = []
    for frame in range(n_frames):
        for _ in range(40):          # rows whose last column is in this frame, by frame
            first = max(0, frame - 2) * nv
            row = list(rng.integers(first, (frame + 1) * nv, size=rng.integers(2, 7)))
            row.append(frame * nv + rng.integers(nv))
            if rng.uniform() < 0.3:
                row.append(row[0])   # a repeated column
            rows.append(row)
        rows += [[c] for c in range(frame * nv, (frame + 1) * nv)]      # the pulls
    indptr = np.cumsum([0] + [len(r) for r in rows]).astype(np.int64)
    cols = np.concatenate(rows).astype(np.int64)
    vals = rng.normal(size=cols.size)
    band = np.full((x.size, normal.k + 1), np.nan, np.float32)   # anything: it is zeroed
    diag, single = np.zeros(x.size), np.zeros(x.size)
    cn.normal_band(indptr, cols, vals, normal.scale.ravel(), normal.shear.ravel(),
                   normal._depth_col, nv, band, diag, single)
    jac = sp.csr_matrix((vals, cols, indptr), shape=(len(rows), x.size)).toarray()
    pulls = np.diff(indptr) == 1
    t = np.column_stack([normal.from_band(e) for e in np.eye(x.size)])
    moved = (jac[~pulls] @ t).T @ (jac[~pulls] @ t)
    np.testing.assert_allclose(diag, np.diag(jac.T @ jac), rtol=1e-12)
    np.testing.assert_allclose(single, np.diag(jac[pulls].T @ jac[pulls]), rtol=1e-12)
    for d in range(normal.k + 1):
        np.testing.assert_allclose(band[:x.size - d, d], np.diag(moved, -d), rtol=1e-5,
                                   atol=1e-5 * np.abs(moved).max())


def test_damped_normal_band_is_assembled_again_after_a_factorization():
    clip, start, points, confidence, kwargs = _every_term()
    system = _system(clip, start, points, confidence, kwargs)
    normal = cn.DampedNormal(system.evaluate(start)[1], start)
    normal.shift = 1e-3 * normal.diagonal + 1e-9
    first = normal.band(np.float32).copy()
    normal.band(np.float32)[:] = 7.0          # as a factorization overwrites it
    np.testing.assert_array_equal(normal.band(np.float32), first)
    np.testing.assert_allclose(normal.band(np.float64), first, rtol=1e-6,
                               atol=1e-6 * np.abs(first).max())


def _swinging_forearm(n: int = 40, seed: int = 5):
    """Return a smooth clip whose right forearm swings 90 degrees in about 3 frames
    (sideways, in the image) halfway through, with its labels (1 px noise) and a start."""
    clip = make_clip(n, seed=seed)
    truth = clip.positions.copy()
    elbow, wrist = JOINTS.index("r_elbow"), JOINTS.index("r_wrist")
    angle = np.radians(90.0) / (1 + np.exp(-(np.arange(n) - n // 2) / 0.6))
    for k in range(n):
        fore = truth[k, wrist] - truth[k, elbow]
        axis = np.cross(fore, [0.0, 0.0, 1.0])
        axis /= np.linalg.norm(axis)
        c, s = np.cos(angle[k]), np.sin(angle[k])
        truth[k, wrist] = truth[k, elbow] + fore * c + np.cross(axis, fore) * s
    rng = np.random.default_rng(seed)
    clean = clip.camera.project(truth)
    points = clean + rng.normal(scale=1.0, size=clean.shape)
    start = truth + rng.normal(scale=0.02, size=truth.shape)
    return clip, truth, clean, points, start


def test_robust_accelerations_let_a_fast_swing_keep_its_labels():
    import recon.mtp.positions as positions
    clip, truth, clean, points, start = _swinging_forearm()
    n, wrist = len(truth), JOINTS.index("r_wrist")
    swing = slice(n // 2 - 3, n // 2 + 4)

    def residuals(huber):
        out = refine_positions(start, points, clip.confidence, clip.camera, clip.skeleton,
                               w_smooth=0.8, huber=huber)
        return np.linalg.norm(clip.camera.project(out) - clean, axis=-1)

    robust = residuals(positions.ACCEL_HUBER)
    plain = residuals(0.0)                      # every acceleration quadratic
    # the swing's wrist: the quadratic accelerations pull it off its labels by 2-3.4 px
    assert robust[swing, wrist].mean() < 0.75 * plain[swing, wrist].mean()
    assert robust[swing, wrist].max() < plain[swing, wrist].max() - 0.5
    # where the motion is smooth, the noise is smoothed as much as before
    calm = np.r_[0:n // 2 - 5, n // 2 + 6:n]
    assert robust[calm].mean() < 1.1 * plain[calm].mean()


def test_mtp_plus_refines_robustly_only_after_choosing_the_branches_again(monkeypatch):
    import dataclasses
    import recon.reconstruct as rc
    from recon.mtp.init import first_frame_from_3d
    from recon.mtp.positions import FIRST_PULL
    from recon.tracks import Tracks
    clip = make_clip(30, seed=8, noise_px=1.0)
    calls, leans = [], []
    real = rc.refine_positions

    def spy(*args, **kwargs):
        calls.append((kwargs.get("huber", 0.0), kwargs.get("first_pull", FIRST_PULL)))
        leans.append(kwargs.get("lean"))
        return real(*args, **kwargs)

    monkeypatch.setattr(rc, "refine_positions", spy)
    # (the refinements of a mirrored body or twist tried: tests/recon/test_mtp_twist.py)
    monkeypatch.setattr(rc, "swings", lambda x, fps: False)
    monkeypatch.setattr(rc, "twists", lambda x, fps: False)
    tracks = Tracks(clip.points_2d, clip.confidence, 640, 480, clip.fps)
    given = first_frame_from_3d(clip.positions[0], clip.points_2d[0], clip.camera)
    for first, last_pull in ((given, FIRST_PULL),
                             (dataclasses.replace(given, solved_from_labels=True),
                              rc.RELEASED_FIRST_PULL)):
        calls.clear()
        leans.clear()
        rc.reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp+")
        # the first refinement, whose result the second branch choice reads, stays
        # quadratic and holds frame 0; the last releases auto-init's frame 0 (a guess from
        # its labels), not an operator's pose
        assert calls == ([(0.0, FIRST_PULL)]
                         + [(rc.ACCEL_HUBER, last_pull)] * rc.REBRANCH_PASSES)
        # every refinement holds the trunk to one lean, chosen before the first
        assert leans[0] is not None and leans == [leans[0]] * len(leans)
    assert rc.ACCEL_HUBER > 0 and rc.RELEASED_FIRST_PULL < FIRST_PULL


def test_lean_reference_takes_a_share_of_an_operators_first_frame_only():
    from recon.reconstruct import LEAN_FIRST_SHARE, lean_reference
    x = np.zeros((5, len(JOINTS), 3))
    neck = JOINTS.index("neck")
    x[:, neck, 2] = [0.10, -0.02, 0.0, 0.01, 0.03]      # frame 0 leans 10 cm; median 1 cm
    assert lean_reference(x, given_first=False) == pytest.approx(0.01)
    assert 0 < LEAN_FIRST_SHARE < 1
    assert lean_reference(x, given_first=True) == pytest.approx(
        0.01 + LEAN_FIRST_SHARE * 0.09)


def test_a_lean_reference_moves_a_trunk_whose_median_is_off():
    # a per-frame solve's trunk off by 6 cm in depth all clip: its median is no reference
    clip = make_clip(40, seed=36, noise_px=1.0, amplitude_deg=1)
    start = clip.positions.copy()
    upper = [j for j, name in enumerate(JOINTS)
             if name in ("chest", "neck", "head") or "shoulder" in name or "elbow" in name
             or "wrist" in name]
    z = start[:, upper, 2]
    start[:, upper] *= ((z + 0.06) / z)[..., None]
    neck = JOINTS.index("neck")
    lean = lambda x: x[:, neck, 2] - x[:, 0, 2]
    err = lambda x: np.abs(lean(x) - lean(clip.positions)).mean()
    args = (clip.points_2d, clip.confidence, clip.camera, clip.skeleton)
    median = refine_positions(start, *args, w_lean=3.0, first_pull=1.0)
    told = refine_positions(start, *args, w_lean=3.0, first_pull=1.0,
                            lean=float(np.median(lean(clip.positions))))
    assert err(median) > 0.03
    assert err(told) < 0.4 * err(median)


def test_a_released_first_frame_moves_onto_its_labels():
    from recon.mtp.positions import FIRST_PULL
    clip = make_clip(20, seed=12, noise_px=0.5)
    start = clip.positions.copy()
    knee = JOINTS.index("l_knee")
    start[0, knee, 0] += 0.04                   # frame 0's knee 4 cm off its label
    res = lambda x: np.linalg.norm(clip.camera.project(x[0, knee]) - clip.clean_2d[0, knee])
    held = refine_positions(start, clip.points_2d, clip.confidence, clip.camera,
                            clip.skeleton, first_pull=FIRST_PULL)
    released = refine_positions(start, clip.points_2d, clip.confidence, clip.camera,
                                clip.skeleton, first_pull=1.0)
    assert res(held) > 4.0 and res(released) < 2.0


def test_reweigh_relaxes_only_large_accelerations_of_seen_joints():
    clip, start, points, confidence, kwargs = _every_term()
    system = _system(clip, start, points, confidence, kwargs)
    x = start.copy()
    x[6, 3] += 0.2                                # a 20 cm jump: frames 4-6 accelerate it
    x[4, 7] += 0.2                                # joint 7's label is hidden in frames 3-5
    assert not system.visible[4, 7] and system.visible[4:9, 3].all()
    system.reweigh(x, 1.0)
    scale = system.accel_scale                    # (F - 2, 17): triples from frame k
    assert (scale[4:7, 3] < 0.5).all()            # seen and large: linear
    assert (scale[2:5, 7] == 1.0).all()           # hidden: quadratic however large
    system.reweigh(x, 0.0)
    assert (system.accel_scale == 1.0).all()


def test_mtp_plus_smooths_as_hard_per_second_at_any_frame_rate(monkeypatch):
    """The refinement's accelerations are per frame: at 60 fps the same w_smooth left the
    labels' noise in the motion (the shared clips' jitter 18.6 against the truth's 8.1 m/s2);
    it grows as fps / SMOOTH_FPS."""
    import recon.reconstruct as rc
    from recon.metrics import jitter
    from recon.mtp.init import first_frame_from_3d
    from recon.tracks import Tracks

    def output_jitter(clip, smooth_fps):
        monkeypatch.setattr(rc, "SMOOTH_FPS", smooth_fps)
        tracks = Tracks(clip.points_2d, clip.confidence, 640, 480, clip.fps)
        first = first_frame_from_3d(clip.positions[0], clip.points_2d[0], clip.camera)
        rec = rc.reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px,
                             mode="mtp+")
        return jitter(rec.positions_camera, clip.fps)

    fast = make_clip(120, fps=60.0, seed=7, noise_px=1.0, amplitude_deg=25)
    scaled, unscaled = output_jitter(fast, 20.0), output_jitter(fast, 60.0)
    assert scaled < 0.5 * unscaled          # 6.8 against 17.5 m/s2 (the truth's 2.8)
    # the weight each refinement gets: w_smooth itself at the frame rate it was tuned at
    seen = []
    real = rc.refine_positions
    monkeypatch.setattr(rc, "refine_positions",
                        lambda *a, **k: seen.append(k["w_smooth"]) or real(*a, **k))
    monkeypatch.setattr(rc, "SMOOTH_FPS", 20.0)
    w = rc.DEFAULT_WEIGHTS.w_smooth
    for fps, want in ((20.0, w), (60.0, 3.0 * w)):
        seen.clear()
        clip = make_clip(30, fps=fps, seed=8, noise_px=1.0)
        tracks = Tracks(clip.points_2d, clip.confidence, 640, 480, fps)
        first = first_frame_from_3d(clip.positions[0], clip.points_2d[0], clip.camera)
        rc.reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp+")
        assert seen and np.allclose(seen, want, rtol=1e-12)


def test_a_lean_reference_per_frame_is_followed_frame_by_frame():
    clip, start, points, confidence, kwargs = _every_term()
    neck = JOINTS.index("neck")
    lean = lambda x: x[:, neck, 2] - x[:, 0, 2]          # noqa: E731
    per_frame = lean(clip.positions) + np.linspace(-0.05, 0.05, len(start))
    visible = (confidence > 0) & np.isfinite(points).all(axis=-1)
    system = _System(start, np.nan_to_num(points), visible, clip.camera, clip.skeleton,
                     kwargs["w_smooth"], kwargs["w_bone"], kwargs["w_lean"], kwargs["floor"],
                     kwargs["still"], kwargs["w_floor"], kwargs["w_still"], kwargs["w_twist"],
                     lean=per_frame)
    r_ref, _ = system.build(start)
    r = system.evaluate(start, jacobian=False)
    np.testing.assert_allclose(np.sort(r), np.sort(r_ref), rtol=1e-12, atol=1e-10)
    # the same reference in every frame is the clip's one reference, to the bit
    args = (points, confidence, clip.camera, clip.skeleton)
    one = refine_positions(start, *args, **kwargs, lean=0.1)
    every = refine_positions(start, *args, **kwargs, lean=np.full(len(start), 0.1))
    assert np.array_equal(one, every)
    # a reference that changes over the clip is followed where the labels hardly see it
    held = refine_positions(start, *args, **{**kwargs, "w_lean": 3.0}, lean=per_frame)
    flat = refine_positions(start, *args, **{**kwargs, "w_lean": 3.0},
                            lean=float(np.median(per_frame)))
    assert np.abs(lean(held) - per_frame).mean() < 0.5 * np.abs(lean(flat) - per_frame).mean()
