"""The compiled engine against the numpy reference: kernels, the per-frame solve, the frame loop."""

import math
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from recon.kinematics import matrices_from_euler, matrices_from_rotvecs, rotvecs_from_matrices
from recon.mtp import compiled, solve, translate
from recon import compiled_rotations as rk
from recon.mtp import compiled_solve as sk
from recon.mtp.angles import euler_within_limits
from recon.mtp.sequence import (ENGINES, FEW_LABELS, RESEED_STEPS, FrameSolver, InputError,
                                first_pose, frame_data, iter_reconstruct, refine_frame,
                                refine_frames)
from recon.mtp.weights import DEFAULT_WEIGHTS
from recon.skeleton import JOINT_INDEX

from .mtp_synthetic import make_clip

POSITION_TOL_M = 1e-9     # the engines differ in rounding only (see recon.mtp.compiled_solve)
TERM_TOL_PX = 1e-8


def _random_matrices(rng, n):
    rv = Rotation.random(n, random_state=int(rng.integers(1 << 31))).as_rotvec()
    rv[:5] *= 1e-7                                  # tiny angles: the series branch
    rv[5:10] *= np.pi / np.linalg.norm(rv[5:10], axis=1, keepdims=True)   # half turns
    gimbal = matrices_from_euler(np.column_stack([rng.choice([-90.0, 90.0], 10),
                                                  rng.uniform(-180, 180, (10, 2))]))
    return rv, np.concatenate([matrices_from_rotvecs(rv), gimbal])


def test_rotation_kernels_match_scipy_and_numpy():
    rng = np.random.default_rng(0)
    rv, mats = _random_matrices(rng, 400)
    out_m, out_rv, out_e = np.empty((len(rv), 3, 3)), np.empty((len(mats), 3)), np.empty((len(mats), 3))
    for i, v in enumerate(rv):
        rk.matrix_from_rotvec(v, out_m[i])
    for i, m in enumerate(mats):
        rk.rotvec_from_matrix(m, out_rv[i])
        rk.euler_from_matrix(m, out_e[i])
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        euler_ref = Rotation.from_matrix(mats).as_euler("ZXY", degrees=True)[:, [1, 2, 0]]
    assert np.abs(out_m - matrices_from_rotvecs(rv)).max() < 1e-15
    assert np.abs(out_rv - rotvecs_from_matrices(mats)).max() < 1e-14
    assert np.abs(out_e - euler_ref).max() < 1e-11


def test_euler_within_limits_and_rotvec_fallback():
    rng = np.random.default_rng(1)
    for _ in range(20):
        rv = rng.normal(scale=1.2, size=(17, 3))
        local = matrices_from_rotvecs(rv)
        out = np.empty((17, 3))
        rk.euler_within_limits_into(local, compiled._LIMITS, compiled._AXIS_CODE, out)
        assert np.abs(out - euler_within_limits(local)).max() < 1e-9
        pose = compiled.first_pose(rng.normal(size=3) + [0, 0, 3], rv, DEFAULT_SKELETON.offsets)
        ref = first_pose(pose.root, rv, DEFAULT_SKELETON.offsets)
        assert np.abs(pose.positions - ref.positions).max() < 1e-12
    # A matrix that is not quite a rotation: scipy orthogonalises it; so must we.
    off = matrices_from_rotvecs(rng.normal(size=(17, 3))) * (1 + 1e-9)
    assert np.allclose(compiled.rotvecs_from_matrices(off), rotvecs_from_matrices(off), atol=1e-15)


DEFAULT_SKELETON = make_clip(2, seed=0).skeleton


def test_numpy_order_sums_and_trend():
    rng = np.random.default_rng(2)
    for n in range(1, 40):
        values = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6, n)
        assert sk.pairwise_sum(values, n) == values.sum()
    for _ in range(50):
        history = list(rng.uniform(1.0, 6.0, rng.integers(0, 8)))
        assert compiled.depth_trend(history) == translate.depth_trend(history)


def test_abs_atan2_within_two_ulp_of_libm():
    rng = np.random.default_rng(4)
    y = rng.normal(size=3000) * 10.0 ** rng.uniform(-6, 6, 3000)
    x = rng.normal(size=3000) * 10.0 ** rng.uniform(-6, 6, 3000)
    y[:300] = x[:300] * rng.normal(size=300) * 1e-9      # (anti)parallel segments
    y[300:310], x[310:320] = 0.0, 0.0
    x[320:330], y[320:330] = -0.0, 0.0
    fast = np.array([sk.abs_atan2(a, b) for a, b in zip(y, x)])
    ref = np.abs([math.atan2(a, b) for a, b in zip(y, x)])
    assert np.all(np.abs(fast - ref) <= 2 * np.spacing(np.maximum(ref, 1e-300)))



def _bits_equal(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return bool(np.all((a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))))


def test_abs_atan2_lane_is_abs_atan2_bit_for_bit():
    rng = np.random.default_rng(7)
    y = rng.normal(size=4000) * 10.0 ** rng.uniform(-8, 8, 4000)
    x = rng.normal(size=4000) * 10.0 ** rng.uniform(-8, 8, 4000)
    y[:400] = x[:400] * rng.choice([2.41421356237309504880, 0.66, 1.0, -1.0, 1e-9], 400)
    special = np.array([0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan])
    y = np.concatenate([y, np.repeat(special, len(special))])
    x = np.concatenate([x, np.tile(special, len(special))])
    lane = [sk.abs_atan2_lane(a, b) for a, b in zip(y, x)]
    assert _bits_equal(lane, [sk.abs_atan2(a, b) for a, b in zip(y, x)])


def test_candidate_costs_are_candidate_cost_bit_for_bit():
    rng = np.random.default_rng(8)
    cam = np.array([500.0, 320.0, 240.0])
    for trial in range(300):
        m_count, n = int(rng.choice([1, 3, 27])), int(rng.integers(1, 7))
        mats = rng.normal(size=(m_count, 3, 3))
        if trial % 5 == 0:
            mats[0] = np.nan                                      # a NaN candidate
        xj = rng.normal(size=3) + [0.0, 0.0, 3.0]
        if trial % 7 == 0:
            xj[2] = -1.0                                          # behind the camera
        vecs, labels = rng.normal(size=(6, 3)) * 0.3, rng.normal(size=(6, 2)) * 100 + 300
        img = rng.normal(size=(6, 3)) * 50
        img[:, 2] = np.hypot(img[:, 0], img[:, 1])
        pw = rng.uniform(size=(6, 6)) * (rng.uniform(size=(6, 6)) > 0.3)   # some weights 0
        own, droot, targets = rng.normal(size=2) * 100, rng.normal(size=3), rng.normal(size=(6, 3))
        do_ol, do_pred = bool(trial % 2), bool(trial // 2 % 2)
        gs = np.ascontiguousarray(mats.reshape(m_count, 9).T)
        costs = np.empty(m_count)
        sk.candidate_costs(gs, m_count, xj, vecs, n, labels, img, own, pw, do_ol, do_pred, cam,
                           droot, targets, 7.0, np.empty((sk.CANDIDATE_ROWS, m_count)), costs)
        ref = [sk.candidate_cost(g, xj, vecs, n, labels, img, own, pw, do_ol, do_pred, cam, droot,
                                 targets, 7.0) for g in mats]
        assert _bits_equal(costs, ref), trial


def test_candidate_frames_are_euler_matrix_then_matmul3_bit_for_bit():
    rng = np.random.default_rng(9)
    for m_count in (1, 3, 27):
        pglob = rng.normal(size=(3, 3))
        angles = rng.uniform(-np.pi, np.pi, (3, m_count))
        trig = np.ascontiguousarray(np.stack([np.cos(angles), np.sin(angles)], 1).reshape(6, -1))
        gs = np.empty((9, m_count))
        sk.candidate_frames(pglob, trig, m_count, gs)
        for c in range(m_count):
            local, g = np.empty((3, 3)), np.empty((3, 3))
            sk._euler_matrix(*trig[:, c], local)
            sk._matmul3(pglob, local, g)
            assert _bits_equal(gs[:, c], g.ravel()), (m_count, c)

def test_first_minimum_ties_and_nan():
    cost = np.array([[2.0, 1.0, 1.0 + 1e-13, 3.0],
                     [1.0, 1.0, 0.5, 0.5 * (1 + 1e-11)],
                     [1.0, np.nan, 0.0, 0.0]])
    expected = [1, 2, 0]
    assert list(solve.first_minimum(cost)) == expected
    assert [sk.first_minimum(row, len(row), solve.TIE_TOLERANCE) for row in cost] == expected
    # A real preference above the tolerance still wins.
    assert solve.first_minimum(np.array([[1.0, 1.0 - 1e-6]]))[0] == 1


def _frame(clip, k, drop=(), targets=True):
    pose = first_pose(clip.root[k - 1], clip.rotations[k - 1], clip.skeleton.offsets)
    conf = clip.confidence[k].copy()
    conf[list(drop)] = 0.0
    data = frame_data(clip.camera, clip.points_2d[k], conf, clip.root[k],
                      pose.positions - pose.root if targets else None)
    return pose, data


@pytest.mark.parametrize("steps", [(), (1.0,), solve.COARSE_STEPS, RESEED_STEPS])
def test_solve_posture_matches_numpy(steps):
    clip = make_clip(12, seed=11, noise_px=1.0, amplitude_deg=30)
    hidden = (JOINT_INDEX["l_wrist"], JOINT_INDEX["pelvis"], JOINT_INDEX["r_knee"])
    for k, drop, targets, lookahead in [(3, (), True, False), (6, hidden, True, True),
                                        (9, hidden[:1], False, True)]:
        pose, data = _frame(clip, k, drop, targets)
        weights = DEFAULT_WEIGHTS.replace(w_lookahead=0.3)
        a, b = pose.copy(), pose.copy()
        terms_np = solve.solve_posture(a, data, weights, clip.skeleton.offsets, steps, lookahead)
        terms_c = compiled.solve_posture(b, data, weights, clip.skeleton.offsets, steps, lookahead)
        assert np.abs(a.positions - b.positions).max() < POSITION_TOL_M
        assert np.abs(a.euler[1:] - b.euler[1:]).max() < 1e-9
        for name in solve.TERM_NAMES:
            assert np.abs(terms_np[name] - terms_c[name]).max() < TERM_TOL_PX, name


def test_translate_matches_numpy():
    clip = make_clip(6, seed=12, noise_px=1.0)
    for drop, history, max_step in [((), [], 0.06), ((), [3.0, 3.02, 3.05, 3.1], 0.06),
                                    ((JOINT_INDEX["pelvis"],), [3.0, 3.1, 3.2, 3.3], 0.3),
                                    (tuple(range(1, 17)), [3.0, 3.1, 3.2, 3.3], 0.06)]:
        pose, data = _frame(clip, 4, drop)
        args = (data, pose.positions - pose.root, clip.root[3] * [1, 1, 1.03], history, 0.5, True)
        root_np, cost_np = translate.translate_pelvis(*args, max_step=max_step)
        root_c, cost_c = compiled.translate_pelvis(*args, max_step=max_step)
        assert np.abs(root_np - root_c).max() < 1e-12
        assert cost_c == pytest.approx(cost_np, abs=1e-9)


def _fits(clip, mode, engine, points, confidence, weights=None):
    return [fit for _, fit in iter_reconstruct(
        points, confidence, camera=clip.camera, skeleton=clip.skeleton, first_root=clip.root[0],
        first_rotations=clip.rotations[0], mode=mode, engine=engine, weights=weights)]


def assert_fits_close(fits_a, fits_b):
    assert len(fits_a) == len(fits_b)
    for a, b in zip(fits_a, fits_b):
        assert (bool(a), a.message) == (bool(b), b.message)
        assert np.abs(a.positions - b.positions).max() < POSITION_TOL_M
        assert np.abs(a.root - b.root).max() < POSITION_TOL_M
        assert np.abs(matrices_from_rotvecs(a.rotations) - matrices_from_rotvecs(b.rotations)).max() < 1e-9
        assert np.array_equal(np.isnan(a.residual_px), np.isnan(b.residual_px))
        seen = np.isfinite(a.residual_px)
        assert np.abs(a.residual_px[seen] - b.residual_px[seen]).max(initial=0.0) < 1e-8
        assert a.terms.keys() == b.terms.keys()
        for name in a.terms:
            assert np.abs(a.terms[name] - b.terms[name]).max() < TERM_TOL_PX, name


@pytest.mark.parametrize("mode, weights", [
    ("independent", None), ("mtp", None), ("mtp+", None),
    ("mtp+", DEFAULT_WEIGHTS.replace(velocity_gain=0.5, w_lookahead=0.3))])
def test_frame_loop_matches_numpy(mode, weights):
    clip = make_clip(30, seed=13, noise_px=1.5, amplitude_deg=35)
    pts, conf = clip.points_2d.copy(), clip.confidence.copy()
    wrist, knee = JOINT_INDEX["r_wrist"], JOINT_INDEX["l_knee"]
    pts[10:15, wrist], conf[10:15, wrist] = np.nan, 0.0
    conf[18:20, [knee, 0]] = 0.0
    pts[22], conf[22] = np.nan, 0.0          # a frame that cannot be fitted
    pts[25:27, JOINT_INDEX["l_elbow"]] += 25.0   # a jump that makes mtp+ re-seed
    fits = {engine: _fits(clip, mode, engine, pts, conf, weights) for engine in ENGINES}
    assert not fits["compiled"][22]
    assert_fits_close(fits["compiled"], fits["numpy"])


def test_refine_frame_matches_numpy():
    clip = make_clip(5, seed=14, noise_px=1.0)
    rot = clip.rotations[3] + np.random.default_rng(3).normal(scale=0.05, size=(17, 3))
    for conf in (clip.confidence[3], np.where(np.arange(17) < 3, 1.0, 0.0)):
        fits = [refine_frame(clip.camera, clip.skeleton, DEFAULT_WEIGHTS, clip.root[3], rot,
                             clip.points_2d[3], conf, engine=engine) for engine in ENGINES]
        assert_fits_close(fits[:1], fits[1:])


def test_refine_frames_is_refine_frame_bit_for_bit():
    clip = make_clip(12, seed=16, noise_px=1.0)
    rot = clip.rotations + np.random.default_rng(4).normal(scale=0.05, size=clip.rotations.shape)
    pts, conf = clip.points_2d.copy(), clip.confidence.copy()
    conf[4, 3:] = 0.0                        # too few labels: not re-solved
    pts[7, 2] = np.nan
    for steps in ((1.0, 0.5, 0.25), ()):
        one = [refine_frame(clip.camera, clip.skeleton, DEFAULT_WEIGHTS, clip.root[k], rot[k],
                            pts[k], conf[k], steps=steps) for k in range(len(pts))]
        batch = refine_frames(clip.camera, clip.skeleton, DEFAULT_WEIGHTS, clip.root, rot, pts,
                              conf, steps=steps)
        assert not batch[4] and batch[4].message == one[4].message
        assert_fits_equal(one, batch)


def assert_fits_equal(fits_a, fits_b):
    assert len(fits_a) == len(fits_b)
    for a, b in zip(fits_a, fits_b):
        assert (a.ok, a.message) == (b.ok, b.message) and a.terms.keys() == b.terms.keys()
        for name in ("root", "rotations", "positions", "residual_px"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        for name in a.terms:
            np.testing.assert_array_equal(a.terms[name], b.terms[name])


def _solved_both_ways(clip, mode, points, confidence, first_root, batch):
    """Return the FrameFits of frames 1.. by FrameSolver.step one by one and by its
    compiled ``steps``, ``batch`` frames a call."""
    fits = []
    for batched in (False, True):
        solver = FrameSolver(clip.camera, clip.skeleton, DEFAULT_WEIGHTS, mode)
        solver.start(compiled.first_pose(first_root, clip.rotations[0], clip.skeleton.offsets),
                     points[0], confidence[0])
        out = []
        for k in range(1, len(points), batch if batched else 1):
            if batched:
                out += solver.steps(points[k:k + batch], confidence[k:k + batch])
            else:
                out.append(solver.step(points[k], confidence[k]))
        fits.append(out)
    return fits


@pytest.mark.parametrize("mode", ["independent", "mtp", "mtp+"])
def test_compiled_frame_loop_is_step_bit_for_bit(mode):
    clip = make_clip(40, seed=13, noise_px=1.5, amplitude_deg=35)
    pts, conf = clip.points_2d.copy(), clip.confidence.copy()
    pts[10:15, JOINT_INDEX["r_wrist"]], conf[10:15, JOINT_INDEX["r_wrist"]] = np.nan, 0.0
    conf[18:20, [JOINT_INDEX["l_knee"], 0]] = 0.0    # the pelvis unseen: its previous ray
    pts[22], conf[22] = np.nan, 0.0                 # too few labels
    conf[23, 3:] = 0.0                              # ... one too few
    for k in range(25, 33):                         # jumps that make mtp+ re-seed
        pts[k, JOINT_INDEX["l_elbow"] + k % 4] += 30.0 * (-1) ** k
    one, batch = _solved_both_ways(clip, mode, pts, conf, clip.root[0], 7)
    assert not batch[21] and batch[22].message == one[22].message == FEW_LABELS.format(3)
    assert_fits_equal(one, batch)
    # A pelvis so far away that its depth overflows: every solve diverges.
    far = clip.root[0] * [1.0, 1.0, 1.7e308 / clip.root[0, 2]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        one, batch = _solved_both_ways(clip, mode, pts[:5], conf[:5], far, 3)
    assert "diverged" in batch[2].message
    assert_fits_equal(one, batch)


def test_unknown_engine_is_named():
    clip = make_clip(3, seed=15)
    with pytest.raises(InputError, match="numpy"):
        _fits(clip, "mtp", "fortran", clip.points_2d, clip.confidence)
