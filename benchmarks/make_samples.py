"""Regenerate sample_videos/: label videos rendered from ../shared/mocap with their truth.

Usage::

    python benchmarks/make_samples.py            # all clips
    python benchmarks/make_samples.py kick walk  # some of them

Each clip NAME gives ``NAME.mp4`` (640x480, 20 fps, mp4v), ``NAME_tracks.csv`` (the
true tracks) and ``NAME_truth.json`` (3D truth in synth's format, with label
visibility), by running the ``monocap render`` command printed for it; then prints the
folder's total size, which must stay under 5 MB.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

from app.cli import main as monocap

ROOT = Path(__file__).resolve().parents[1]
MOCAP = ROOT.parent / "shared" / "mocap"
OUT = ROOT / "sample_videos"

# name: (clip under ../shared/mocap, extra render options)
SAMPLES = {
    "kick": ("cmu_cgspeed_daz/10_01_soccer_kick.bvh", ["--azimuth", "35", "--seed", "1"]),
    "walk": ("cmu_cgspeed_max/131_01_start_walk_stop.bvh", ["--azimuth", "40", "--seed", "2"]),
    "squat": ("cmu_cgspeed_max/14_14_squats.bvh", ["--azimuth", "25", "--seed", "3"]),
    "stretch": ("cmu_cgspeed_max/14_14_arm_stretches.bvh", ["--azimuth", "10", "--seed", "4"]),
}
SIZE_LIMIT_BYTES = 5 * 1024 * 1024


def command_for(name: str) -> list[str]:
    """Return the ``monocap render`` arguments that make sample ``name`` (paths relative
    to the repository root)."""
    clip, options = SAMPLES[name]
    return ["render", f"../shared/mocap/{clip}", "-o", f"sample_videos/{name}.mp4",
            "--tracks-out", f"sample_videos/{name}_tracks.csv",
            "--truth-out", f"sample_videos/{name}_truth.json", *options]


def main(argv: list[str] | None = None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or list(SAMPLES)
    unknown = [n for n in names if n not in SAMPLES]
    if unknown:
        print(f"unknown sample(s) {unknown}; choose from {', '.join(SAMPLES)}", file=sys.stderr)
        return 2
    import os
    os.chdir(ROOT)
    for name in names:
        args = command_for(name)
        print("monocap " + shlex.join(args), flush=True)
        code = monocap(args)
        if code:
            return code
    total = sum(p.stat().st_size for p in OUT.iterdir() if p.is_file())
    print(f"sample_videos/: {total / 1e6:.2f} MB in all (limit {SIZE_LIMIT_BYTES / 1e6:.2f} MB)")
    return 0 if total < SIZE_LIMIT_BYTES else 1


if __name__ == "__main__":
    sys.exit(main())
