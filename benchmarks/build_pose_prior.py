"""Fit the pose prior of the branch choice (recon/mtp/pose_prior.py) to mocap clips.

    python benchmarks/build_pose_prior.py [CLIP.bvh ...] [--fps 60] [-o recon/data/pose_prior.npz]

Each clip (default: every BVH in ../shared/mocap) is read through ``synth`` (our 17
joints, T-pose frames skipped) at ``--fps``; one Gaussian mixture per limb kind is fitted
to all of them ("all", what ``monocap reconstruct`` uses), and one to every clip but one,
for each clip, so that ``monocap eval`` on a clip the prior was fitted to can leave that
clip out (:func:`recon.mtp.pose_prior.held_out_prior`). The file names the clips.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from recon.mtp import pose_prior  # noqa: E402
from recon.synth import synthesize  # noqa: E402

MOCAP = ROOT.parent / "shared" / "mocap"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("clips", nargs="*", type=Path)
    parser.add_argument("--fps", type=float, default=60.0)
    parser.add_argument("--components", type=int, default=pose_prior.COMPONENTS)
    parser.add_argument("-o", "--output", type=Path, default=pose_prior.PRIOR_PATH)
    args = parser.parse_args(argv)
    clips = args.clips or sorted(MOCAP.rglob("*.bvh"))
    start = time.perf_counter()
    positions = {c.stem: np.asarray(synthesize(c, fps=args.fps).positions_camera) for c in clips}
    for name, x in positions.items():
        print(f"{name:38s} {len(x):6d} frames")
    sets = {"all": pose_prior.fit_prior(list(positions.values()), components=args.components)}
    for name in positions:
        sets[name] = pose_prior.fit_prior([x for n, x in positions.items() if n != name],
                                          components=args.components)
        print(f"fitted without {name}")
    tmp = args.output.with_name(args.output.stem + ".partial.npz")
    pose_prior.save_prior(tmp, sets, list(positions))
    os.replace(tmp, args.output)
    print(f"wrote {args.output} ({len(sets)} sets, {time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
