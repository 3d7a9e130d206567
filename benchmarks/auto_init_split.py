"""What auto-init's error is made of: the body's size, its proportions, frame 0's posture.

Every shared clip (or those given) is synthesized as ``monocap eval`` does (issue 3's
conditions: 20 fps, camera unseen, focal 20 % off, 1 px noise) and reconstructed in mode
mtp+ from five first frames:

* ``true``: the true first frame;
* ``auto``: auto-init as shipped, its proportions measured from the labels
  (:mod:`recon.mtp.proportions`) and its legs sized to a 1.75 m body;
* ``auto, truth's size``: the same proportions sized to the truth's legs (eval's
  ``--height 0``);
* ``auto, truth's proportions``: the truth's own skeleton, scaled so that its legs are a
  1.75 m body's;
* ``auto, truth's skeleton``: the truth's own skeleton at its own size.

Each auto-init row solves frame 0 (and probes its turn, :mod:`recon.auto_probe`) on that
skeleton; the mean over clips (and seeds) of each row is printed. ``true`` against ``auto,
truth's skeleton`` is what frame 0's posture costs; against the others, what the size and
the proportions add.

    python benchmarks/auto_init_split.py [CLIP.bvh ...] [--seeds 1] [--seed 0]

Measured (the fourth session of 2026-12-25, seed 0, about a minute; seeds 0-2 after the /):
true 35.7 / 37.5 mm; auto 49.3 / 52.2; truth's size 45.7 / 47.7; truth's proportions 44.7 /
49.7; truth's skeleton 39.7 / 44.2.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import recon.mtp.proportions as proportions  # noqa: E402
from recon.evaluate import (EvalConditions, first_frame_for, recon_camera, run_once,  # noqa: E402
                            scene_from_bvh)
from recon.skeleton import height_from_legs  # noqa: E402

SHARED = ROOT.parent / "shared" / "mocap"
HEIGHT = 1.75   # auto-init's guess when no height is told
VARIANTS = (   # (name, init, height told (0: the truth's), skeleton: None measured, else how)
    ("true", "true", None, None),
    ("auto", "auto", None, None),
    ("auto, truth's size", "auto", 0.0, None),
    ("auto, truth's proportions", "auto", None, "guessed size"),
    ("auto, truth's skeleton", "auto", 0.0, "own size"),
)


@contextlib.contextmanager
def truth_proportions(truth_skeleton, own_size: bool):
    """Make auto-init's measured proportions the truth's skeleton, at its own size or with
    its legs a :data:`HEIGHT` body's, for the duration."""
    measure = proportions.estimate_proportions
    skeleton = (truth_skeleton if own_size
                else truth_skeleton.scaled(HEIGHT / height_from_legs(truth_skeleton)))

    def truth(*args, **kwargs):
        return dataclasses.replace(measure(*args, **kwargs), skeleton=skeleton)

    proportions.estimate_proportions = truth
    try:
        yield
    finally:
        proportions.estimate_proportions = measure


def run_variant(scene, conditions: EvalConditions, init: str, height, how) -> dict:
    """Return the metrics of mode mtp+ on ``scene`` from the variant's first frame."""
    conditions = dataclasses.replace(conditions, height=height, inits=(init,), modes=("mtp+",))
    camera = recon_camera(scene, conditions)
    context = (contextlib.nullcontext() if how is None
               else truth_proportions(scene.truth_skeleton, how == "own size"))
    with context:
        first = first_frame_for(init, scene, camera, conditions.height, conditions.pose_prior)
    return run_once(scene, "mtp+", init, conditions, first_frame=first).metrics


def main(argv: list[str] | None = None) -> int:
    """Print a row per variant: the mean over clips and seeds."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("clips", nargs="*", type=Path, help="mocap clips (default: the shared ones)")
    parser.add_argument("--seeds", type=int, default=1, help="label-noise seeds per clip")
    parser.add_argument("--seed", type=int, default=0, help="the first seed")
    args = parser.parse_args(argv)
    clips = args.clips or sorted(SHARED.glob("*/*.bvh"))
    if not clips:
        print(f"no clips: none given and none under {SHARED}", file=sys.stderr)
        return 2
    rows: dict[str, list[dict]] = {name: [] for name, *_ in VARIANTS}
    for seed in range(args.seed, args.seed + args.seeds):
        conditions = EvalConditions(seed=seed)
        for clip in clips:
            scene = scene_from_bvh(clip, conditions)
            cells = []
            for name, init, height, how in VARIANTS:
                metrics = run_variant(scene, conditions, init, height, how)
                rows[name].append(metrics)
                cells.append(f"{metrics['mpjpe_mm']:6.1f}")
            print(f"{scene.name[:32]:<32} seed {seed}  MPJPE mm: {' '.join(cells)}", flush=True)
    print(f"\nmode mtp+, mean over {len(clips)} clip(s) x {args.seeds} seed(s)")
    print(f"{'first frame':<28} {'MPJPE mm':>9} {'PA-MPJPE mm':>12} {'flips %':>8} "
          f"{'2D mean px':>11}")
    for name, results in rows.items():
        mean = {k: float(np.nanmean([r[k] for r in results]))
                for k in ("mpjpe_mm", "pa_mpjpe_mm", "flip_rate", "residual_2d_mean_px")}
        print(f"{name:<28} {mean['mpjpe_mm']:9.1f} {mean['pa_mpjpe_mm']:12.1f} "
              f"{100 * mean['flip_rate']:8.1f} {mean['residual_2d_mean_px']:11.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
