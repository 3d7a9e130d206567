"""Bone lengths estimated from the labels (recon.mtp.proportions) against the truth.

Each shared clip is synthesized as ``monocap eval`` does (20 fps, camera unseen, 1 px
noise, the reconstructor's focal 20 % off) and its proportions are estimated from the
whole track. The height given is the truth's (the one at which ``default_skeleton``'s
thighs and shins are the truth's, as the estimate is sized), so that the table shows the
error of the proportions, not of the height. Torso bones are measured as their offset in
frames facing the camera, so their depth part (e.g. a chest joint set forward of the
spine) is missing from the length. Prints per clip and bone group the mean |error| in
mm of the estimate and, for comparison, of the default proportions at that height.

    python benchmarks/proportions.py [--clips squats,walk] [--noise 1.0]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from recon.evaluate import EvalConditions, recon_camera, scene_from_bvh  # noqa: E402
from recon.mtp.proportions import BONE_GROUPS, estimate_proportions  # noqa: E402
from recon.skeleton import JOINT_INDEX, default_skeleton, height_from_legs  # noqa: E402
from recon.synth import synthesize  # noqa: E402

MOCAP = ROOT.parent / "shared" / "mocap"
SHORT = {"waist": "waist", "chest": "chest", "neck": "neck", "head": "head",
         "shoulder": "shldr", "upper_arm": "uarm", "forearm": "farm", "hip": "hip",
         "thigh": "thigh", "shin": "shin"}


def truth_height(truth_skeleton) -> float:
    """Return the body height whose default skeleton has ``truth_skeleton``'s legs (the
    estimate is sized by them, ``recon.skeleton.LEG_BONES``)."""
    return height_from_legs(truth_skeleton)


def group_errors_mm(lengths: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Return |error| per bone group, mm (left and right averaged), shape (groups,)."""
    out = []
    for joints in BONE_GROUPS.values():
        cols = [JOINT_INDEX[j] for j in joints]
        out.append(1000 * np.mean(np.abs(lengths[cols] - truth[cols])))
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", default="", help="comma-separated parts of clip names")
    ap.add_argument("--noise", type=float, default=1.0, help="label noise, px")
    args = ap.parse_args()
    clips = sorted(MOCAP.glob("*/*.bvh"))
    if args.clips:
        clips = [c for c in clips if any(k in c.name for k in args.clips.split(","))]
    conditions = EvalConditions(noise_px=args.noise)
    head = f"{'clip':28s} {'H m':>5s} {'what':>5s} " + " ".join(
        f"{SHORT[g]:>6s}" for g in BONE_GROUPS) + f" {'mean':>6s}"
    print(head)
    est_rows, def_rows, cpu = [], [], 0.0
    for clip in clips:
        truth = synthesize(clip, **conditions.synth_kwargs()).motion.skeleton
        scene = scene_from_bvh(clip, conditions)
        height = truth_height(truth)
        t0 = time.process_time()
        est = estimate_proportions(scene.tracks.points, scene.tracks.confidence,
                                   recon_camera(scene, conditions), height, scene.tracks.fps)
        cpu += time.process_time() - t0
        for what, lengths, rows in (("est", est.skeleton.bone_lengths, est_rows),
                                    ("dflt", default_skeleton(height).bone_lengths, def_rows)):
            err = group_errors_mm(lengths, truth.bone_lengths)
            rows.append(err)
            print(f"{clip.stem[:28]:28s} {height:5.2f} {what:>5s} "
                  + " ".join(f"{e:6.1f}" for e in err) + f" {err.mean():6.1f}", flush=True)
    for what, rows in (("est", est_rows), ("dflt", def_rows)):
        mean = np.mean(rows, axis=0)
        print(f"{'MEAN':28s} {'':5s} {what:>5s} " + " ".join(f"{e:6.1f}" for e in mean)
              + f" {mean.mean():6.1f}")
    print(f"estimate CPU time {cpu:.2f} s for {len(clips)} clips")


if __name__ == "__main__":
    main()
