"""Tracking throughput next to decode-only throughput, measured in the same run.

    python benchmarks/track_speed.py [VIDEO ...] [--repeats N]

Without arguments it uses sample_videos/*.mp4, or, while there are none, a synthetic
640x480 video (17 labels of the default set on a moving stick figure, 300 frames, mp4v).
Decode-only is a bare ``cv2.VideoCapture.read`` loop over the same file. Each figure is the
best of ``--repeats`` runs (the machine is shared; the best run is the least disturbed).
The target is tracking >= 1/2 of decode-only.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tracking.markers import load_markers  # noqa: E402
from tracking.synthetic import figure_positions, write_disc_video  # noqa: E402
from tracking.tracker import track_video  # noqa: E402


def decode_only_fps(path: Path) -> float:
    """Return frames per second of decoding every frame of ``path`` and nothing else."""
    capture = cv2.VideoCapture(str(path))
    start, frames = time.perf_counter(), 0
    while capture.read()[0]:
        frames += 1
    capture.release()
    return frames / (time.perf_counter() - start)


def track_fps(path: Path) -> tuple[float, int]:
    """Return frames per second of ``track_video`` on ``path`` (decode included), and frames."""
    start = time.perf_counter()
    result = track_video(path)
    return result.n_frames / (time.perf_counter() - start), result.n_frames


def synthetic_video(folder: Path) -> Path:
    """Write the synthetic benchmark video and return its path."""
    markers = load_markers()
    path = folder / "synthetic_figure.mp4"
    positions = figure_positions(markers.joints, 300, seed=3)
    colours = np.array([markers.display_bgr(j) for j in markers.joints])
    write_disc_video(path, positions, colours, radius=5, noise=3.0, seed=3)
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("videos", nargs="*", type=Path)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        videos = args.videos or sorted(p for p in (ROOT / "sample_videos").glob("*.mp4")
                                       if not p.name.startswith("."))  # skip partial writes
        if not videos:
            videos = [synthetic_video(Path(tmp))]
        print(f"{'video':28s} {'frames':>6s} {'decode fps':>11s} {'track fps':>10s} {'ratio':>6s}")
        ratios = []
        for path in videos:
            decode, track = 0.0, 0.0
            for _ in range(args.repeats):
                decode = max(decode, decode_only_fps(path))
                fps, frames = track_fps(path)
                track = max(track, fps)
            ratios.append(track / decode)
            print(f"{path.name:28s} {frames:6d} {decode:11.0f} {track:10.0f} {track / decode:6.2f}")
        print(f"mean ratio track/decode: {np.mean(ratios):.2f} (target >= 0.50)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
