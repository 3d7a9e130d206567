"""Regenerate sample_videos/: label videos rendered from ../shared/mocap with their truth.

Usage::

    python benchmarks/make_samples.py            # all clips
    python benchmarks/make_samples.py kick walk  # some of them
    python benchmarks/make_samples.py --readme   # only rewrite sample_videos/README.md

Each clip NAME gives ``NAME.mp4`` (640x480, 20 fps, mp4v), ``NAME_tracks.csv`` (the
true tracks) and ``NAME_truth.json`` (3D truth in synth's format, with label
visibility), by running the ``monocap render`` command printed for it; then prints the
folder's total size, which must stay under 5 MB.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
from pathlib import Path

import numpy as np

from app.cli import main as monocap
from recon.atomic import write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
MOCAP = ROOT.parent / "shared" / "mocap"
OUT = ROOT / "sample_videos"

# name: (clip under ../shared/mocap, extra render options)
SAMPLES = {
    "kick": ("cmu_cgspeed_daz/10_01_soccer_kick.bvh", ["--azimuth", "15", "--seed", "1"]),
    "walk": ("cmu_cgspeed_max/131_01_start_walk_stop.bvh", ["--azimuth", "20", "--seed", "2"]),
    "squat": ("cmu_cgspeed_max/14_14_squats.bvh", ["--azimuth", "25", "--seed", "3"]),
    "stretch": ("cmu_cgspeed_max/14_14_arm_stretches.bvh", ["--azimuth", "10", "--seed", "4"]),
}
SIZE_LIMIT_BYTES = 5_000_000


def command_for(name: str) -> list[str]:
    """Return the ``monocap render`` arguments that make sample ``name`` (paths relative
    to the repository root)."""
    clip, options = SAMPLES[name]
    return ["render", f"../shared/mocap/{clip}", "-o", f"sample_videos/{name}.mp4",
            "--tracks-out", f"sample_videos/{name}_tracks.csv",
            "--truth-out", f"sample_videos/{name}_truth.json", *options]


def main(argv: list[str] | None = None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or list(SAMPLES)
    if names == ["--readme"]:
        write_text_atomic(OUT / "README.md", readme_text())
        return 0
    unknown = [n for n in names if n not in SAMPLES]
    if unknown:
        print(f"unknown sample(s) {unknown}; choose from {', '.join(SAMPLES)}", file=sys.stderr)
        return 2
    os.chdir(ROOT)
    for name in names:
        args = command_for(name)
        print("monocap " + shlex.join(args), flush=True)
        code = monocap(args)
        if code:
            return code
        _warn_first_frame(name)
    write_text_atomic(OUT / "README.md", readme_text())
    total = sum(p.stat().st_size for p in OUT.iterdir() if p.is_file())
    print(f"sample_videos/: {total / 1e6:.2f} MB in all (limit {SIZE_LIMIT_BYTES / 1e6:.2f} MB)")
    return 0 if total < SIZE_LIMIT_BYTES else 1


def _warn_first_frame(name: str) -> None:
    """Warn when a label is partly hidden in frame 0: the tracker needs all of them there."""
    truth = json.loads((OUT / f"{name}_truth.json").read_text())
    seen = np.array(truth["label_visible_fraction"][0])
    partial = [f"{j} ({s:.0%})" for j, s in zip(truth["joints"], seen) if s < 0.9]
    if partial:
        print(f"warning: {name}: frame 0 shows these labels only in part: "
              f"{', '.join(partial)}; the tracker may not start", file=sys.stderr)


def _clip_line(name: str) -> str:
    truth = json.loads((OUT / f"{name}_truth.json").read_text())
    frames = len(truth["positions_camera"])
    hidden = 1.0 - np.mean(truth["label_visible"])
    size = sum((OUT / f).stat().st_size for f in
               (f"{name}.mp4", f"{name}_tracks.csv", f"{name}_truth.json"))
    return (f"| `{name}.mp4` | `{SAMPLES[name][0]}` | {frames / truth['fps']:.2f} s, {frames} "
            f"| {truth['camera_distance_m']:.2f} m, azimuth {truth['options']['azimuth']:g} deg "
            f"| {100 * hidden:.1f} % | {size / 1e6:.2f} MB |")


def readme_text() -> str:
    """Return sample_videos/README.md, listing every clip present and its command."""
    names = [n for n in SAMPLES if (OUT / f"{n}_truth.json").exists()]
    lines = [
        "# Sample videos",
        "",
        "Colour-label videos rendered by `monocap render` from the mocap clips in",
        "`../shared/mocap` (640x480, 20 fps, mp4v): a shaded figure wearing the default",
        "marker set (`tracking/data/markers.toml`) in a textured room, with slowly changing",
        "light, motion blur, sensor noise and lossy compression. Each `NAME.mp4` comes with",
        "`NAME_tracks.csv`, the true tracks (every joint's projection; confidence 1 where at",
        "least half its label is seen, 0 where the body or a nearer label hides it), and",
        "`NAME_truth.json`, the 3D truth in `monocap synth`'s format plus `label_visible`",
        "and `label_visible_fraction` (frames x 17).",
        "",
        "| video | mocap clip | length, frames | camera | label-frames hidden | size |",
        "| --- | --- | --- | --- | --- | --- |",
        *(_clip_line(n) for n in names),
        "",
        "Regenerate them all with `python benchmarks/make_samples.py` (about a minute per",
        "clip); each was made by:",
        "",
        "```",
        *("monocap " + shlex.join(command_for(n)) for n in names),
        "```",
        "",
        "Tracking accuracy on them: `python benchmarks/track_accuracy.py`.",
        "",
        "The mocap data was obtained from mocap.cs.cmu.edu; the database was created with",
        "funding from NSF EIA-0196217.",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
