"""Tracking throughput next to decode-only throughput, measured in the same run.

    python benchmarks/track_speed.py [VIDEO ...] [--repeats N] [--threads N] [--prefetch N]

Without arguments it uses sample_videos/*.mp4, or, while there are none, a synthetic
640x480 video (17 labels of the default set on a moving stick figure, 300 frames, mp4v).
Decode-only is a bare ``cv2.VideoCapture.read`` loop over the same file, the faster of
OpenCV's default capture (two decoding threads here) and the tracker's one-thread capture
(``tracking.video.DECODE_THREADS``), so that the baseline is the best decoding. Each figure
is the best of ``--repeats`` runs (the machine is shared; the best run is the least disturbed).
The target is tracking >= 1/2 of decode-only. Tracking decodes in a background thread
(``tracking.tracker.PREFETCH_FRAMES`` frames ahead; ``--prefetch 0`` decodes in line), so on
two cores decoding overlaps the tracking. CPU milliseconds per frame (all threads of the
process) are printed too: they vary less than wall time when other work shares the cores,
and the load averages before and after say how shared they were. "main thread" is the CPU
of tracking without the decoding thread: with a second core free, a frame takes about the
larger of it and decoding.
"""

from __future__ import annotations

import argparse
import os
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
import tracking.tracker  # noqa: E402
from tracking.tracker import track_video  # noqa: E402
from tracking.video import DECODE_THREADS  # noqa: E402


def decode_only_fps(path: Path, threads: int | None = None) -> tuple[float, float]:
    """Return frames per second of decoding ``path`` and nothing else, and CPU ms per frame.

    ``threads``: FFmpeg's decoding threads (None: OpenCV's default, two here).
    """
    capture = (cv2.VideoCapture(str(path)) if threads is None else
               cv2.VideoCapture(str(path), cv2.CAP_ANY, [cv2.CAP_PROP_N_THREADS, threads]))
    start, cpu, frames = time.perf_counter(), time.process_time(), 0
    while capture.read()[0]:
        frames += 1
    capture.release()
    return (frames / (time.perf_counter() - start),
            (time.process_time() - cpu) / frames * 1e3)


def track_fps(path: Path) -> tuple[float, float, float, int]:
    """Return frames per second of ``track_video`` on ``path`` (decode included), CPU ms per
    frame (all threads; of this thread, i.e. without the decoding thread), and the number
    of frames."""
    start, cpu, own = time.perf_counter(), time.process_time(), time.thread_time()
    result = track_video(path)
    n = result.n_frames
    return (n / (time.perf_counter() - start), (time.process_time() - cpu) / n * 1e3,
            (time.thread_time() - own) / n * 1e3, n)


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
    parser.add_argument("--threads", type=int, default=None,
                        help="cv2.setNumThreads(N) for decode and tracking alike (default: "
                             "OpenCV's own choice; 1 for single-core figures)")
    parser.add_argument("--prefetch", type=int, default=None,
                        help="frames decoded ahead in a background thread (default: "
                             f"the tracker's {tracking.tracker.PREFETCH_FRAMES}; 0: none)")
    args = parser.parse_args()
    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    if args.prefetch is not None:
        tracking.tracker.PREFETCH_FRAMES = args.prefetch
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        videos = args.videos or sorted(p for p in (ROOT / "sample_videos").glob("*.mp4")
                                       if not p.name.startswith("."))  # skip partial writes
        if not videos:
            videos = [synthetic_video(Path(tmp))]
        print(f"{'video':20s} {'frames':>6s} {'decode fps':>11s} {'track fps':>10s} {'ratio':>6s}"
              f" {'decode cpu ms':>14s} {'track cpu ms':>13s} {'main thread':>12s}")
        ratios = []
        for path in videos:
            decode, track, decode_cpu, track_cpu, main_cpu = 0.0, 0.0, np.inf, np.inf, np.inf
            for _ in range(args.repeats):
                # the faster of OpenCV's default capture and the tracker's one-thread one
                for threads in (None, DECODE_THREADS):
                    fps, cpu = decode_only_fps(path, threads)
                    decode, decode_cpu = max(decode, fps), min(decode_cpu, cpu)
                fps, cpu, own, frames = track_fps(path)
                track, track_cpu = max(track, fps), min(track_cpu, cpu)
                main_cpu = min(main_cpu, own)
            ratios.append(track / decode)
            print(f"{path.name:20s} {frames:6d} {decode:11.0f} {track:10.0f} {track / decode:6.2f}"
                  f" {decode_cpu:14.2f} {track_cpu:13.2f} {main_cpu:12.2f}")
        print(f"mean ratio track/decode: {np.mean(ratios):.2f} (target >= 0.50); "
              f"prefetch {tracking.tracker.PREFETCH_FRAMES}; OpenCV threads "
              f"{cv2.getNumThreads()}; load average {load_before:.1f} before, "
              f"{os.getloadavg()[0]:.1f} after, on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
