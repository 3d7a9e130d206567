"""Where the limb flips of "mtp+" come from, stage by stage and limb by limb.

For each clip (issue 3's conditions: 20 fps, camera unseen, focal 20 % off, 1 px
noise, true first frame) the mtp+ pipeline is run one stage at a time:

* ``solve``: the per-frame MTP solve plus the filter passes;
* ``branches``: after the depth scales (:mod:`recon.mtp.depth`) and the whole-clip branch
  choice (:mod:`recon.mtp.branches`);
* ``refine``: after the whole-clip position refinement (:mod:`recon.mtp.positions`);
* ``again``: after the second branch choice, on the refined clip's own rays, and its
  refinement, whose large accelerations cost linearly
  (:func:`recon.mtp.branches.choose_branches_again`, ``huber``);
* ``final``: the skeleton fitted to those positions and re-solved (the output);
* ``oracle``: the refinement started from the truth's branches instead (a bound:
  what a perfect branch choice would give);
* ``oracle_depth``: the depth scales replaced by the truth's depth, branches chosen and
  refined as mtp+ does (what a perfect depth start would give).

Each stage's ``depth`` is the median over frames of the pelvis depth over the truth's (as
the reconstructor's camera, whose focal is off, sees it: 1 is right, below 1 too near).

It prints, per stage, MPJPE and the flip rate, and, per flipped limb of the final
stage, the share of frames and the runs (first frame + length). Each flipped
(frame, bone) at the branch stage is classified:

* ``own``: the other ray-sphere point around the *predicted* parent lies on the
  truth's side: the bone's own front/back branch is wrong;
* ``carried``: neither point agrees with the truth: the parent's position (trunk
  lean or rotation, root depth) carried the bone over.

and for each limb whose Viterbi path differs from the truth's states, the path
cost of the truth's states minus the chosen one's, split into joint-limit and
smoothness terms: positive limits = the limit prior prefers the wrong branch,
positive smoothness = the truth's path is rougher (its states noisier).

    python benchmarks/flip_diagnosis.py [CLIP.bvh ...] [--cache DIR] [--noise-px 1] [--focal-error 0.2]
        [--elevation DEG] [--azimuth DEG]

What it found (December 2026, all 9 clips, seed 0):

* flips are the bone's own branch: "carried" is 0-15 % of the flipped (frame,
  bone) even on the turning clips; the trunk lean error (20-65 mm) is alike on
  flipped and other frames;
* they are long runs (10-40 frames: squats r_elbow 61-99, zombie r_elbow 451-480),
  on the knees (walking clips) and the elbows (stretches, squats, kick);
* the joint limits are 0 for all four states in most flipped frames (walking: the
  thigh forward or back are both in range), so smoothness decides, and the truth's
  states cost *more* than the chosen ones under it. A first-order cost prefers a
  bounce at the image plane to a crossing (fixed: accelerations); the truth is still
  rougher under accelerations, because near the image plane the two ray-sphere
  points meet at the ray's tangent point, centimetres from the truth, whenever
  1 px of noise makes the bone look longer than it is;
* with the truth's branches the refinement reaches 49 mm MPJPE and 8 % flips
  (``oracle``; mtp+ 63.5 mm, 42 %): the branches are worth ~14 mm, the rest is
  elsewhere (focal error, trunk, label noise), and the refinement itself re-flips
  limbs near the image plane.
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from recon import metrics  # noqa: E402
from recon.evaluate import (EvalConditions, first_frame_for, prior_context, recon_camera,  # noqa: E402
                            scene_from_bvh)
from recon.fit import motion_from_positions  # noqa: E402
from recon.mtp.depth import moved_in_depth  # noqa: E402
from recon.mtp.branches import (LABEL_SMOOTHING, LIMBS, limb_problem, limb_rays,  # noqa: E402
                                 seen_labels, smoothed_labels, viterbi2)
from recon.mtp.filter import default_cutoff  # noqa: E402
from recon.mtp.floor import kept_standing  # noqa: E402
from recon.mtp.weights import DEFAULT_WEIGHTS  # noqa: E402
from recon import reconstruct as rc  # noqa: E402
from recon.mtp.sequence import refine_frame  # noqa: E402
from recon.skeleton import JOINT_INDEX as JI  # noqa: E402

MOCAP = ROOT.parent / "shared" / "mocap"
THRESHOLD = metrics.FLIP_THRESHOLD_M
BONES = [(JI[a], JI[b]) for a, b in metrics.FLIP_LIMBS]
BONE_NAMES = [b for _, b in metrics.FLIP_LIMBS]


def solved_stage(scene, conditions, cache: Path | None):
    """Return (camera, first frame, fits after the per-frame solve and filter passes)."""
    path = cache / f"{scene.name}.pkl" if cache else None
    if path is not None and path.is_file():
        return pickle.loads(path.read_bytes())
    camera = recon_camera(scene, conditions)
    first = first_frame_for("true", scene, camera, conditions.height)
    t = scene.tracks
    fits = rc._solve_all(t, camera, first, DEFAULT_WEIGHTS, "mtp+", None, None, 0)
    fits = rc._filter_pass(fits, t, camera, first, DEFAULT_WEIGHTS, default_cutoff(t.fps),
                           None, None, 0, 0)
    out = (camera, first, fits)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(pickle.dumps(out))
    return out


def oracle_branches(start: np.ndarray, truth: np.ndarray, scene, camera, skeleton) -> np.ndarray:
    """Return ``start`` with every limb on the cheapest branch path that agrees with the truth."""
    x = np.array(start, dtype=float)
    rays, seen = _branch_rays(scene, camera)
    for limb in LIMBS:
        problem = limb_problem(x, rays, seen, skeleton, limb)
        path = viterbi2(problem.unary() + 1e6 * _disagrees(problem, truth), problem.step,
                        problem.accel)
        _, m, e = problem.joints
        moved = np.nonzero(path != problem.near)[0]
        x[moved, m] = problem.mids[moved, path[moved]]
        x[moved, e] = problem.ends[moved, path[moved]]
    return x


def _disagrees(problem, truth: np.ndarray) -> np.ndarray:
    """Return (F, 4): the states whose bones point in depth against the truth, where it is clear."""
    r, m, e = problem.joints
    ideal = truth_states(problem, truth)
    clear_m = np.abs(truth[:, m, 2] - truth[:, r, 2]) > THRESHOLD
    clear_e = np.abs(truth[:, e, 2] - truth[:, m, 2]) > THRESHOLD
    upper_bad = clear_m[:, None] & ((np.arange(4) // 2)[None] != (ideal // 2)[:, None])
    lower_bad = clear_e[:, None] & ((np.arange(4) % 2)[None] != (ideal % 2)[:, None])
    return upper_bad | lower_bad


def stages(scene, camera, first, fits) -> dict[str, np.ndarray]:
    """Return the positions (F, 17, 3) after each whole-clip stage of mtp+.

    ``oracle``: the refinement started from the truth's branches (``oracle_branches``),
    what a perfect branch choice would give.
    """
    t, w = scene.tracks, DEFAULT_WEIGHTS
    out = {"solve": np.array([f.positions for f in fits])}
    # as mtp+ does: every frame moved out along its rays by its depth scale first
    scaled = moved_in_depth(out["solve"], t.points, t.confidence, camera, first.skeleton)
    scaled[0] = first.positions()           # the operator's (the true) frame 0, as mtp+ holds it
    out["branches"] = rc.choose_branches(scaled, t.points, t.confidence, camera, first.skeleton)

    # the trunk lean's reference, as mtp+ takes it with the operator's (the true) first frame
    lean = rc.lean_reference(out["branches"], given_first=True)

    def refine(x):
        return rc.refine_clip_positions(x, t, camera, first.skeleton, w, lean=lean)

    out["refine"] = refine(out["branches"])
    again = out["refine"]
    for _ in range(rc.REBRANCH_PASSES):
        again = rc.refine_clip_positions(rc.choose_branches_again(again, first.skeleton), t,
                                         camera, first.skeleton, w,
                                         iterations=rc.REBRANCH_STEPS, huber=rc.ACCEL_HUBER,
                                         lean=lean)
    out["again"] = again
    oracle = refine(oracle_branches(scaled, scene.positions_truth, scene, camera,
                                    first.skeleton))
    # the depth scales replaced by the truth's depth (seen through the assumed focal)
    true_depth = out["solve"] * (truth_depth(scene, camera) / out["solve"][:, 0, 2])[:, None, None]
    oracle_depth = refine(rc.choose_branches(true_depth, t.points, t.confidence, camera,
                                             first.skeleton))
    # fitted along the rays, the standing ankles held, as mtp+ fits its refined clip
    still = kept_standing(out["refine"], rc.standing_ankles(t))
    motion = motion_from_positions(out["again"], t.fps, first.skeleton, on_rays=True,
                                   still=still)
    final = [refine_frame(camera, first.skeleton, w, motion.root_positions[k],
                          motion.local_rotations[k], t.points[k], t.confidence[k], steps=())
             for k in range(t.n_frames)]
    out["final"] = np.array([f.positions for f in final])
    out["oracle"] = oracle
    out["oracle_depth"] = oracle_depth
    return out


def truth_depth(scene, camera) -> np.ndarray:
    """Return the truth's pelvis depth per frame (F,) as the reconstructor's camera sees it.

    A focal length ``1 + e`` times the true one puts the same image ``1 + e`` times farther.
    """
    return scene.positions_truth[:, 0, 2] * camera.focal_px / scene.camera.focal_px


def runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """Return (first frame, length) of every run of True in flags (F,)."""
    padded = np.concatenate([[False], flags, [False]]).astype(int)
    edges = np.diff(padded)
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), (stops - starts).tolist()))


def classify(pred: np.ndarray, truth: np.ndarray, flips: np.ndarray, rays: np.ndarray):
    """Return counts {"own": n, "carried": n} of the flipped (frame, bone) of pred."""
    counts = {"own": 0, "carried": 0}
    for b, (p, c) in enumerate(BONES):
        frames = np.flatnonzero(flips[:, b])
        if not len(frames):
            continue
        length = np.linalg.norm(pred[frames, c] - pred[frames, p], axis=-1)
        centre = pred[frames, p]
        ray = rays[frames, c]
        along = np.sum(ray * centre, axis=-1)
        disc = np.maximum(along ** 2 - np.sum(centre ** 2, axis=-1) + length ** 2, 0.0)
        both = along[:, None] + np.array([-1.0, 1.0]) * np.sqrt(disc)[:, None]
        depth = both[..., None] * ray[:, None] - centre[:, None]           # (n, 2, 3)
        truth_dz = truth[frames, c, 2] - truth[frames, p, 2]
        agree = (np.sign(depth[..., 2]) == np.sign(truth_dz)[:, None]) \
            & (np.abs(depth[..., 2]) > THRESHOLD)
        own = agree.any(axis=1)
        counts["own"] += int(own.sum())
        counts["carried"] += int((~own).sum())
    return counts


def truth_states(problem, truth: np.ndarray) -> np.ndarray:
    """Return the state (F,) whose bones point in depth as the truth's (ties: the chosen)."""
    r, m, e = problem.joints
    upper = (truth[:, m, 2] - truth[:, r, 2]) > 0          # far branch of the middle joint
    lower = (truth[:, e, 2] - truth[:, m, 2]) > 0
    return 2 * upper.astype(int) + lower.astype(int)


def path_cost(problem, path: np.ndarray) -> tuple[float, float]:
    """Return (limit + pull cost, smoothness cost) of a state path."""
    f = np.arange(len(path))
    unary = float((problem.limits + problem.pull)[f, path].sum())
    step = float(problem.step[f[:-1], path[:-1], path[1:]].sum())
    step += float(problem.accel[f[:-2], path[:-2], path[1:-1], path[2:]].sum())
    return unary, step


def _branch_rays(scene, camera):
    """Return the rays and seen labels that the branch choice uses (labels smoothed as there)."""
    t = scene.tracks
    smooth = smoothed_labels(t.points, seen_labels(t.points, t.confidence), LABEL_SMOOTHING)
    return limb_rays(smooth, t.confidence, camera)


def branch_costs(start: np.ndarray, truth: np.ndarray, scene, camera, skeleton) -> list[str]:
    """Return, per limb, the Viterbi path's cost against the truth states' (clear frames)."""
    rays, seen = _branch_rays(scene, camera)
    lines = []
    for limb in LIMBS:
        problem = limb_problem(start, rays, seen, skeleton, limb)
        chosen = viterbi2(problem.unary(), problem.step, problem.accel)
        # the cheapest path that agrees with the truth wherever the truth is clear (where it
        # is within the threshold of the image plane either branch will do: _disagrees)
        mixed = viterbi2(problem.unary() + 1e6 * _disagrees(problem, truth), problem.step,
                         problem.accel)
        wrong = int((mixed != chosen).sum())
        if not wrong:
            continue
        (u0, s0), (u1, s1) = path_cost(problem, chosen), path_cost(problem, mixed)
        lines.append(f"    {limb[1]:>10}: {wrong:3d} frames on the wrong states; truth path "
                     f"limits {u1 - u0:+8.1f}, smoothness {s1 - s0:+8.1f}")
    return lines


def lean_error(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Return per frame (F,) the error of the trunk's depth lean (neck - pelvis), metres."""
    return ((pred[:, JI["neck"], 2] - pred[:, 0, 2]) - (truth[:, JI["neck"], 2] - truth[:, 0, 2]))


def diagnose(clip: Path, conditions: EvalConditions, cache: Path | None) -> dict:
    """Print one clip's diagnosis (the clip held out of the pose prior, as eval does)."""
    with prior_context(Path(clip).stem, conditions.pose_prior):
        return _diagnose(clip, conditions, cache)


def _diagnose(clip: Path, conditions: EvalConditions, cache: Path | None) -> dict:
    scene = scene_from_bvh(clip, conditions)
    camera, first, fits = solved_stage(scene, conditions, cache)
    truth = scene.positions_truth
    pos = stages(scene, camera, first, fits)
    rays, _ = limb_rays(scene.tracks.points, scene.tracks.confidence, camera)
    print(f"\n== {scene.name} ({truth.shape[0]} frames)")
    summary = {}
    for name, x in pos.items():
        flips = metrics.limb_depth_flips(x, truth)
        depth = float(np.median(x[:, 0, 2] / truth_depth(scene, camera)))
        summary[name] = (metrics.mpjpe(x, truth), flips.any(axis=1).mean(), depth)
        cls = classify(x, truth, flips, rays)
        per = ", ".join(f"{BONE_NAMES[b]} {flips[:, b].mean():.0%}"
                        for b in range(len(BONES)) if flips[:, b].any())
        print(f"  {name:>12}: MPJPE {summary[name][0]:6.1f} mm, flips "
              f"{summary[name][1]:6.1%}, depth {depth:.3f}  own {cls['own']:4d} "
              f"carried {cls['carried']:4d}  [{per}]")
    flips = metrics.limb_depth_flips(pos["final"], truth)
    for b in range(len(BONES)):
        if flips[:, b].any():
            r = runs(flips[:, b])
            longest = sorted(r, key=lambda s: -s[1])[:5]
            print(f"    {BONE_NAMES[b]:>10}: runs {len(r):3d}, longest (start, len) {longest}")
    lean = lean_error(pos["final"], truth)
    any_flip = flips.any(axis=1)
    print(f"  trunk lean error |neck-pelvis depth|: {np.abs(lean).mean() * 1000:.0f} mm mean, "
          f"{np.abs(lean[any_flip]).mean() * 1000 if any_flip.any() else 0:.0f} mm on flipped "
          f"frames; root depth error {np.abs(pos['final'][:, 0, 2] - truth[:, 0, 2]).mean():.2f} m")
    print("  Viterbi (branch stage): truth states' cost minus the chosen path's")
    for line in branch_costs(pos["solve"], truth, scene, camera, first.skeleton):
        print(line)
    return summary


def _clip_path(clip: Path) -> Path:
    """Return ``clip`` if it is a file, else the shared clip whose name starts with it
    (``02_01`` or ``02_01_walk``); exit with the shared clips' names if none or several do."""
    if clip.is_file():
        return clip
    shared = sorted(MOCAP.rglob("*.bvh"))
    found = [c for c in shared if c.stem.startswith(clip.stem)]
    if len(found) == 1:
        return found[0]
    what = "matches several shared clips" if found else "is neither a file nor a shared clip"
    print(f"flip_diagnosis.py: {clip} {what}; give a .bvh path or one of: "
          + ", ".join(c.stem for c in (found or shared)), file=sys.stderr)
    sys.exit(2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clips", nargs="*", type=Path,
                    help="mocap .bvh files, or the start of a shared clip's name (02_01); default: every shared clip")
    ap.add_argument("--cache", type=Path, default=None,
                    help="keep the per-frame solve of each clip here (rerun the later stages only)")
    ap.add_argument("--noise-px", type=float, default=1.0, help="label noise, px (1)")
    ap.add_argument("--focal-error", type=float, default=0.2,
                    help="the reconstructor's focal is the true one times 1 + this (0.2)")
    ap.add_argument("--elevation", type=float, default=None,
                    help="camera elevation, degrees (synth's default, 5)")
    ap.add_argument("--azimuth", type=float, default=None,
                    help="camera azimuth, degrees (synth's default, 0)")
    args = ap.parse_args()
    clips = [_clip_path(c) for c in args.clips] or sorted(MOCAP.rglob("*.bvh"))
    conditions = EvalConditions(modes=("mtp+",), inits=("true",), noise_px=args.noise_px,
                                focal_error=args.focal_error, elevation=args.elevation,
                                azimuth=args.azimuth)
    start, cpu = time.perf_counter(), time.process_time()
    table = {c.stem: diagnose(c, conditions, args.cache) for c in clips}
    print("\nmean over clips:")
    for stage in ("solve", "branches", "refine", "again", "final", "oracle", "oracle_depth"):
        mp = np.mean([t[stage][0] for t in table.values()])
        fr = np.mean([t[stage][1] for t in table.values()])
        dp = np.median([t[stage][2] for t in table.values()])
        print(f"  {stage:>12}: MPJPE {mp:6.1f} mm, flips {fr:6.1%}, depth {dp:.3f} (median "
              "over clips of each clip's median against the truth's)")
    print(f"{time.perf_counter() - start:.0f} s wall, {time.process_time() - cpu:.0f} s CPU")


if __name__ == "__main__":
    main()
