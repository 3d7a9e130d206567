"""The prior of natural limb postures (recon.mtp.pose_prior) and its use in the branch choice."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from recon.mtp import branches, pose_prior
from recon.mtp.pose_prior import Mixture, fit_mixture, limb_features, using_prior
from recon.skeleton import JOINT_INDEX as JI

from .test_mtp_branches import _high_knees


def test_mixture_logpdf_matches_scipy():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 3))
    cov = a @ a.T + 0.1 * np.eye(3)
    means = np.array([[0.0, 1.0, -1.0], [2.0, 0.0, 0.5]])
    mix = Mixture(np.array([0.3, 0.7]), means, np.stack([cov, 2 * cov]))
    x = rng.normal(size=(5, 3))
    want = np.log(0.3 * multivariate_normal(means[0], cov).pdf(x)
                  + 0.7 * multivariate_normal(means[1], 2 * cov).pdf(x))
    np.testing.assert_allclose(mix.logpdf(x), want, rtol=1e-10)


def test_fit_mixture_finds_two_clusters():
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.normal([0, 0], 0.1, size=(600, 2)),
                        rng.normal([3, 1], 0.2, size=(200, 2))])
    mix = fit_mixture(x, components=2)
    order = np.argsort(mix.means[:, 0])
    np.testing.assert_allclose(mix.means[order], [[0, 0], [3, 1]], atol=0.05)
    np.testing.assert_allclose(mix.weights[order], [0.75, 0.25], atol=0.02)


def test_limb_features_mirror_left_onto_right():
    _, _, x = _high_knees(5)
    x = x.copy()
    left, up, forward = branches.body_axes(x, "leg")
    # mirror the right leg to the left one's pose about the body's sagittal plane
    centre = 0.5 * (x[:, JI["l_hip"]] + x[:, JI["r_hip"]])
    for lj, rj in (("l_knee", "r_knee"), ("l_ankle", "r_ankle")):
        d = x[:, JI[lj]] - centre
        x[:, JI[rj]] = centre + d - 2 * np.sum(d * left, axis=-1, keepdims=True) * left
    axes = branches.body_axes(x, "leg")
    fl = limb_features(x[:, JI["l_hip"]], x[:, JI["l_knee"]], x[:, JI["l_ankle"]], axes, 1.0)
    fr = limb_features(x[:, JI["r_hip"]], x[:, JI["r_knee"]], x[:, JI["r_ankle"]], axes, -1.0)
    np.testing.assert_allclose(fl, fr, atol=1e-9)
    assert np.all(fl[:, 1] < -0.5)          # the thigh points down


def _forward_knee_prior():
    """A prior fitted to legs whose thighs swing in front of the body (the _high_knees clip)."""
    _, _, x = _high_knees(200)
    return pose_prior.fit_prior([x], components=3)


def test_branch_states_behind_cost_more_under_a_forward_prior():
    camera, skeleton, x = _high_knees(40)
    rays, seen = branches.limb_rays(camera.project(x), np.ones(x.shape[:2]), camera)
    limb = branches.LIMBS[0]                                     # the left leg
    with using_prior(None):
        bare = branches.limb_problem(x, rays, seen, skeleton, limb)
    with using_prior(_forward_knee_prior()):
        primed = branches.limb_problem(x, rays, seen, skeleton, limb)
    extra = primed.limits - bare.limits
    assert np.all(extra >= 0)
    # in the frames where the thigh is well out of the image plane, the state nearest the
    # true pose is the prior's best (cost 0) and the knee on the other side costs more
    raised = np.nonzero(np.abs(x[:, JI["l_knee"], 2] - x[:, JI["l_hip"], 2]) > 0.15)[0]
    assert len(raised) > 5
    truth = primed.near[raised]
    np.testing.assert_allclose(extra[raised, truth], 0.0, atol=1e-9)
    other_mid = np.where(truth < 2, truth + 2, truth - 2)      # the knee on the other branch
    assert np.all(extra[raised, other_mid] > 1.0)


def test_using_prior_nests_and_restores():
    outer, inner = _forward_knee_prior(), None
    before = pose_prior.active_prior()
    with using_prior(outer):
        assert pose_prior.active_prior() is outer
        with using_prior(inner):
            assert pose_prior.active_prior() is None
        assert pose_prior.active_prior() is outer
    assert pose_prior.active_prior() is before


def test_shipped_prior_has_a_held_out_set_per_clip():
    sets, clips = pose_prior.read_prior(pose_prior.PRIOR_PATH)
    assert set(sets) == {"all", *clips} and len(clips) >= 5
    for clip in clips:
        held = pose_prior.held_out_prior(clip)
        assert held is not None and held is not pose_prior.shipped_prior()
        # a set fitted without the clip differs from the one fitted with it
        assert not np.allclose(held["leg"].means, pose_prior.shipped_prior()["leg"].means)
    assert pose_prior.held_out_prior("not_a_clip") is None
    assert pose_prior.held_out_prior("all") is None


def test_eval_holds_the_clip_out_of_its_prior():
    from recon.evaluate import prior_context
    _, clips = pose_prior.read_prior(pose_prior.PRIOR_PATH)
    with prior_context(clips[0], "held-out"):
        assert pose_prior.active_prior() is pose_prior.held_out_prior(clips[0])
    with prior_context("a_clip_of_my_own", "held-out"):
        assert pose_prior.active_prior() is pose_prior.shipped_prior()
    with prior_context(clips[0], "none"):
        assert pose_prior.active_prior() is None
    with prior_context(clips[0], "shipped"):
        assert pose_prior.active_prior() is pose_prior.shipped_prior()


def test_fit_mixture_refuses_too_few_samples():
    with pytest.raises(ValueError, match="too few"):
        fit_mixture(np.zeros((10, 6)), components=24)


def test_a_window_of_a_clip_is_held_out_too():
    from recon.evaluate import prior_context
    _, clips = pose_prior.read_prior(pose_prior.PRIOR_PATH)
    with prior_context(f"{clips[1]}[40:240]", "held-out"):
        assert pose_prior.active_prior() is pose_prior.held_out_prior(clips[1])


def test_a_prior_set_in_one_thread_does_not_leak_into_another():
    import threading
    seen = []
    with using_prior(None):
        worker = threading.Thread(target=lambda: seen.append(pose_prior.active_prior()))
        worker.start()
        worker.join()
        assert pose_prior.active_prior() is None
    assert seen == [pose_prior.shipped_prior()]


def test_a_prior_fitted_in_other_body_axes_is_refused(tmp_path, monkeypatch):
    sets, clips = pose_prior.read_prior(pose_prior.PRIOR_PATH)
    assert pose_prior.prior_axes(pose_prior.PRIOR_PATH) == branches.AXES
    path = tmp_path / "prior.npz"
    pose_prior.save_prior(path, {"all": sets["all"]}, clips)
    again, _ = pose_prior.read_prior(path)          # the same axes: read back as written
    np.testing.assert_array_equal(again["all"]["arm"].means, sets["all"]["arm"].means)
    monkeypatch.setattr(branches, "AXES", "arms: shoulder line, pelvis to neck")
    with pytest.raises(ValueError, match="build_pose_prior.py"):
        pose_prior.read_prior(path)
