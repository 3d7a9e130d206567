"""What the trunk's lean is worth: mtp+ with its lean reference taken from the truth.

mtp+'s refinements hold the trunk's lean (the neck's depth from the pelvis) to one reference
for the whole clip (:func:`recon.reconstruct.lean_reference`: the per-frame solve's median,
and half of an operator's frame 0), because the labels hardly see it: a bow towards the
camera brings the neck nearer, where it looks bigger, and its image hardly shortens. Each
shared clip is synthesized as ``monocap eval`` does (issue 3's conditions) and reconstructed
in mode mtp+ from the true first frame three times:

* ``shipped``: as mtp+ runs;
* ``truth's median``: the reference the truth's median lean over the clip;
* ``truth per frame``: the reference in each frame the truth's lean in that frame.

The truth's lean is scaled to the reconstruction's depth (the median over frames of its
pelvis depth over the truth's: the focal length it is told is off). Neither variant is
possible on real input; the gap between them and ``shipped`` is what a better lean would
give, with the prior's weight as shipped (:data:`recon.reconstruct.W_LEAN`).

    python benchmarks/lean_bound.py [CLIP.bvh ...] [--seeds 1] [--seed 0] [--init true]

Measured (the fifth session of 2026-12-25; seed 0 in about 12 s, then seeds 0-2 and 3-5
after the /): shipped 35.7 / 37.5 / 37.0 mm, flips 13.9 / 16.4 / 15.2 %; the truth's median
34.4 / 35.7 / 35.5 mm; the truth per frame 27.6 / 28.8 / 28.7 mm, flips 11.3 / 13.7 / 11.9 %.
With auto-init (``--init auto``, seed 0): 49.3, 50.9 and 44.8 mm.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import recon.reconstruct as reconstruct  # noqa: E402
from recon.evaluate import (EvalConditions, first_frame_for, recon_camera, run_once,  # noqa: E402
                            scene_from_bvh)
from recon.skeleton import JOINT_INDEX  # noqa: E402

SHARED = ROOT.parent / "shared" / "mocap"
NECK = JOINT_INDEX["neck"]
VARIANTS = ("shipped", "truth's median", "truth per frame")


def truth_lean(truth: np.ndarray) -> np.ndarray:
    """Return the truth's lean (F,): the neck's depth from the pelvis, m."""
    return truth[:, NECK, 2] - truth[:, 0, 2]


def run_variant(scene, conditions: EvalConditions, init: str, first, variant: str) -> dict:
    """Return mode mtp+'s metrics on ``scene`` with the variant's lean reference."""
    shipped = reconstruct.lean_reference
    lean = truth_lean(scene.positions_truth)

    def from_truth(start: np.ndarray, given_first: bool):
        scale = float(np.median(start[:, 0, 2] / scene.positions_truth[:, 0, 2]))
        return lean * scale if variant == "truth per frame" else float(np.median(lean) * scale)

    if variant != "shipped":
        reconstruct.lean_reference = from_truth
    try:
        return run_once(scene, "mtp+", init, conditions, first_frame=first).metrics
    finally:
        reconstruct.lean_reference = shipped


def main(argv: list[str] | None = None) -> int:
    """Print each clip's MPJPE per variant, then the means."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("clips", nargs="*", type=Path, help="mocap clips (default: the shared ones)")
    parser.add_argument("--seeds", type=int, default=1, help="label-noise seeds per clip")
    parser.add_argument("--seed", type=int, default=0, help="the first seed")
    parser.add_argument("--init", default="true", choices=("true", "auto"),
                        help="the first frame: the truth's, or auto-init's")
    args = parser.parse_args(argv)
    clips = args.clips or sorted(SHARED.glob("*/*.bvh"))
    if not clips:
        print(f"no clips: none given and none under {SHARED}", file=sys.stderr)
        return 2
    rows: dict[str, list[dict]] = {name: [] for name in VARIANTS}
    for seed in range(args.seed, args.seed + args.seeds):
        conditions = EvalConditions(seed=seed)
        for clip in clips:
            scene = scene_from_bvh(clip, conditions)
            camera = recon_camera(scene, conditions)
            first = first_frame_for(args.init, scene, camera, conditions.height,
                                    conditions.pose_prior)
            cells = []
            for name in VARIANTS:
                metrics = run_variant(scene, conditions, args.init, first, name)
                rows[name].append(metrics)
                cells.append(f"{metrics['mpjpe_mm']:6.1f}")
            print(f"{scene.name[:32]:<32} seed {seed}  MPJPE mm: {' '.join(cells)}", flush=True)
    print(f"\nmode mtp+, first frame {args.init}, mean over {len(clips)} clip(s) x "
          f"{args.seeds} seed(s)")
    print(f"{'lean reference':<18} {'MPJPE mm':>9} {'PA-MPJPE mm':>12} {'flips %':>8}")
    for name, results in rows.items():
        mean = {k: float(np.nanmean([r[k] for r in results]))
                for k in ("mpjpe_mm", "pa_mpjpe_mm", "flip_rate")}
        print(f"{name:<18} {mean['mpjpe_mm']:9.1f} {mean['pa_mpjpe_mm']:12.1f} "
              f"{100 * mean['flip_rate']:8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
