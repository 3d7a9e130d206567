"""The evaluation from every side: ``monocap eval --all-shared`` at many camera azimuths.

    python benchmarks/azimuth_sweep.py [--azimuths -150,-120,...,180] [--modes mtp+]
                                       [--inits true,auto] [--seed 0] [--worst 8]
                                       [--elevation DEG]

Issue 3's conditions (20 fps, the reconstructor's focal 20 % off, 1 px noise) with the
camera at each azimuth in turn (0: in front of the subject as it faces at frame 0,
positive towards its left). It prints one mean row per azimuth, mode and init (each clip
counting once), the mean of those rows over the azimuths, and the worst clip runs: held-out
motions are seen from any side, and a view that sends one clip wrong (a torso turned the
wrong way, a walk read backwards) hides in a single azimuth's mean.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from recon.evaluate import EvalConditions, iter_evaluate, mean_rows

MOCAP = Path(__file__).resolve().parents[1].parent / "shared" / "mocap"
AZIMUTHS = "-150,-120,-90,-60,-30,0,30,60,90,120,150,180"
SHOWN = (("2D mean px", "residual_2d_mean_px", 1.0, 2), ("MPJPE mm", "mpjpe_mm", 1.0, 1),
         ("PA-MPJPE mm", "pa_mpjpe_mm", 1.0, 1), ("flips %", "flip_rate", 100.0, 1))
"""(column, metric, scale, decimals)"""


def _row(label: str, metrics: dict) -> str:
    return label + "".join(f"{metrics.get(key, float('nan')) * scale:>{len(name) + 2}.{digits}f}"
                           for name, key, scale, digits in SHOWN)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--azimuths", default=AZIMUTHS, help="degrees, comma separated")
    parser.add_argument("--modes", default="mtp+")
    parser.add_argument("--inits", default="true,auto")
    parser.add_argument("--seed", type=int, default=0, help="label noise seed")
    parser.add_argument("--elevation", type=float, default=None,
                        help="camera elevation, degrees (synth's default, 5)")
    parser.add_argument("--worst", type=int, default=8, help="clip runs to list, worst first")
    args = parser.parse_args(argv)
    clips = sorted(MOCAP.glob("*/*.bvh"))
    modes, inits = tuple(args.modes.split(",")), tuple(args.inits.split(","))
    header = f"{'azimuth':>8} {'mode':>5} {'init':>5}" + "".join(
        f"{name:>{len(name) + 2}}" for name, *_ in SHOWN)
    print(header)
    per_key: dict[tuple[str, str], list[dict]] = {}
    runs = []
    for azimuth in (float(a) for a in args.azimuths.split(",")):
        conditions = EvalConditions(azimuth=azimuth, elevation=args.elevation, modes=modes,
                                    inits=inits, seed=args.seed)
        results = list(iter_evaluate(clips, conditions))
        runs += [(azimuth, r) for r in results]
        for row in mean_rows(results):
            per_key.setdefault((row.mode, row.init), []).append(row.metrics)
            print(_row(f"{azimuth:>8.0f} {row.mode:>5} {row.init:>5}", row.metrics))
        sys.stdout.flush()
    for (mode, init), rows in per_key.items():
        mean = {key: float(np.nanmean([r[key] for r in rows])) for _, key, *_ in SHOWN}
        print(_row(f"{'mean':>8} {mode:>5} {init:>5}", mean))
    print("worst clip runs (MPJPE):")
    for azimuth, r in sorted(runs, key=lambda ar: -ar[1].metrics["mpjpe_mm"])[:args.worst]:
        print(f"  azimuth {azimuth:>5.0f}  {r.mode} {r.init:<5} {r.clip:<34} "
              f"{r.metrics['mpjpe_mm']:.1f} mm, flips {100 * r.metrics['flip_rate']:.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
