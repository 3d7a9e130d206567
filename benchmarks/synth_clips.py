"""Synthesize every clip in ../shared/mocap and print how faithful the truth is.

    python benchmarks/synth_clips.py [--fps 20] [CLIP.bvh ...]

Per clip: the joint map chosen, the unit, the T-pose frames skipped, the frames made,
the fit of our skeleton to the retargeted mocap (max, 99th percentile over frames of
the worst joint, and mean joint error, mm: how far the truth is from the mocap), the
largest bone-length spread of the retargeted mocap (max |L - median| / median over
bones and frames), the camera distance and the seconds taken.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from recon.synth import synthesize  # noqa: E402

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("clips", nargs="*", type=Path)
    parser.add_argument("--fps", type=float, default=20.0)
    args = parser.parse_args(argv)
    clips = args.clips or sorted(MOCAP.rglob("*.bvh"))
    print(f"{'clip':38s} {'joint map':28s} {'m/unit':>8s} {'skip':>4s} {'frames':>6s} "
          f"{'fit max':>7s} {'p99':>6s} {'mean':>6s} {'spread %':>8s} {'dist m':>6s} {'s':>5s}")
    for clip in clips:
        start = time.perf_counter()
        result = synthesize(clip, fps=args.fps)
        seconds = time.perf_counter() - start
        info = result.info
        spread = 100 * max(info["source_bone_length_spread"].values())
        print(f"{clip.name[:38]:38s} {info['joint_map'][:28]:28s} "
              f"{info['units_m_per_unit']:8.5f} {info['skipped_tpose_frames']:4d} "
              f"{result.tracks.n_frames:6d} {1000 * info['fit_max_error_m']:7.1f} "
              f"{1000 * info['fit_p99_error_m']:6.1f} {1000 * info['fit_mean_error_m']:6.2f} "
              f"{spread:8.2f} {info['camera_distance_m']:6.2f} {seconds:5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
