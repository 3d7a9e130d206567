"""Tracking accuracy on rendered label videos, against their true tracks.

Usage::

    python benchmarks/track_accuracy.py                 # the sample videos
    python benchmarks/track_accuracy.py --extra         # and renders of other motions (to /tmp)
    python benchmarks/track_accuracy.py VIDEO.mp4 ...   # videos with TRUTH beside them

Each video ``NAME.mp4`` needs ``NAME_truth.json`` beside it (``monocap render
--truth-out``), which holds every joint's position and whether its label was visible.
Prints per clip: the share of visible label-frames detected; label error on visible
labels (mean, max, px; "whole": the mean on labels seen whole), identity swaps (events),
the share of occluded label-frames filled within 3 px (all, and those in gaps of at most
10 frames), how many occluded label-frames show part of their label ("part") or lie in
longer gaps ("long"), and false detections. Targets: mean <= 0.5 px, zero swaps,
>= 95 % filled.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from recon.camera import Camera, project_points
from recon.skeleton import JOINTS
from tracking.markers import load_markers
from tracking.render_accuracy import track_accuracy
from tracking.tracker import track_video

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_videos"
MOCAP = ROOT.parent / "shared" / "mocap"
# Other motions, rendered to /tmp with --extra: (clip, seconds to start at, duration, azimuth).
EXTRA = (("cmu_cgspeed_max/14_14_jumping_jacks.bvh", 0.0, 4.0, 15.0),
         ("cmu_cgspeed_max/14_14_jog_in_place.bvh", 0.0, 3.5, -30.0),
         ("cmu_cgspeed_mb/01_01_forward_jumps_turn_around.bvh", 1.0, 8.0, 0.0),
         ("meta_fair1/fair1_zombie_walk.bvh", 2.0, 8.0, 30.0),
         ("cmu_cgspeed_mb/02_01_walk.bvh", 0.0, 2.8, 60.0))


def truth_of(video: Path) -> tuple[np.ndarray, np.ndarray]:
    """Return the true points (F, 17, 2) and the seen share of each label (F, 17) of a
    rendered video."""
    data = json.loads(video.with_name(video.stem + "_truth.json").read_text())
    camera = Camera.from_dict(data["camera"])
    points = project_points(np.array(data["positions_camera"]), camera.focal_px,
                            camera.cx, camera.cy)
    return points, np.array(data["label_visible_fraction"], dtype=float)


def evaluate(video: Path) -> dict:
    """Return the accuracy figures of tracking ``video`` against its truth."""
    true_points, visible = truth_of(video)
    markers = load_markers()
    start = time.perf_counter()
    result = track_video(video, markers)
    seconds = time.perf_counter() - start
    order = [markers.joints.index(name) for name in JOINTS]
    accuracy = track_accuracy(result.points[:, order], result.confidence[:, order],
                              true_points, visible)
    return accuracy.as_dict() | {"frames": result.n_frames, "seconds": seconds}


def _render(clip: str, video: Path, start: float, duration: float, azimuth: float) -> None:
    subprocess.run([sys.executable, "-m", "app.cli", "render", str(MOCAP / clip), "-o",
                    str(video), "--truth-out", str(video.with_name(video.stem + "_truth.json")),
                    "--start", f"{start:g}", "--duration", f"{duration:g}",
                    "--azimuth", f"{azimuth:g}", "--seed", "7"], check=True, cwd=ROOT)


def _first_whole_frame(video: Path) -> int:
    """Return the first frame in which every label is seen whole (the tracker starts there)."""
    _, seen = truth_of(video)
    whole = np.flatnonzero((seen >= 0.95).all(axis=1))
    return int(whole[0]) if whole.size else 0


def render_extra(out_dir: Path) -> list[Path]:
    """Render the extra motions into ``out_dir`` (once); return the video paths.

    A render whose first frame hides part of a label is made again from the first
    frame that shows every label whole, since the tracker needs them all to start.
    """
    videos = []
    for clip, start, duration, azimuth in EXTRA:
        video = out_dir / (Path(clip).stem + ".mp4")
        if not video.exists():
            _render(clip, video, start, duration, azimuth)
            skip = _first_whole_frame(video)
            if skip:
                _render(clip, video, start + skip / 20.0, duration, azimuth)
        videos.append(video)
    return videos


def print_table(rows: list[tuple[str, dict]]) -> None:
    """Print one line per clip."""
    print(f"{'clip':<34} {'frames':>6} {'detect%':>7} {'mean px':>7} {'whole':>6} {'max px':>7} "
          f"{'swaps':>5} {'occl':>5} {'fill3%':>6} {'short':>5} {'sfill%':>6} {'part':>5} "
          f"{'long':>5} {'false':>5}")
    for name, r in rows:
        print(f"{name:<34} {r['frames']:>6} {100 * r['detected_share']:>7.2f} "
              f"{r['mean_error_px']:>7.3f} {r['mean_error_whole_px']:>6.3f} "
              f"{r['max_error_px']:>7.2f} {r['swap_events']:>5} "
              f"{r['occluded_label_frames']:>5} {100 * r['filled_within_tol_share']:>6.1f} "
              f"{r['short_gap_label_frames']:>5} {100 * r['short_gap_filled_share']:>6.1f} "
              f"{r['partly_seen_label_frames']:>5} {r['long_gap_label_frames']:>5} "
              f"{r['false_detections']:>5}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("videos", nargs="*", type=Path, help="rendered videos (default: samples)")
    parser.add_argument("--extra", action="store_true",
                        help="also render other motions to /tmp/monocap_track_accuracy and track them")
    args = parser.parse_args(argv)
    videos = args.videos or sorted(SAMPLES.glob("*.mp4"))
    if args.extra:
        out_dir = Path("/tmp/monocap_track_accuracy")
        out_dir.mkdir(exist_ok=True)
        videos += render_extra(out_dir)
    rows = []
    for video in videos:
        try:
            rows.append((video.name, evaluate(video)))
        except (ValueError, OSError) as exc:
            print(f"{video.name}: not tracked: {exc}", file=sys.stderr)
    print_table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
