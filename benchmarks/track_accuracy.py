"""Tracking accuracy on rendered label videos, against their true tracks.

Usage::

    python benchmarks/track_accuracy.py                 # the sample videos
    python benchmarks/track_accuracy.py --extra         # and renders of other motions (to /tmp)
    python benchmarks/track_accuracy.py VIDEO.mp4 ...   # videos with TRUTH beside them
    python benchmarks/track_accuracy.py --breakdown     # and where the occluded labels went
    python benchmarks/track_accuracy.py --max-gap 30    # the tracker's --max-gap

Each video ``NAME.mp4`` needs ``NAME_truth.json`` beside it (``monocap render
--truth-out``), which holds every joint's position and whether its label was visible.
Prints per clip: the share of visible label-frames detected; label error on visible
labels (mean, max, px; "whole": the mean on labels seen whole), identity swaps (events of a
joint on the label of another joint of its colour), neighbour pulls (the same towards a
label of another colour: a centroid pulled off by an overlapping label, not an identity),
the share of occluded label-frames filled within 3 px (all, and those in gaps of at most
10 frames), how many occluded label-frames show part of their label ("part") or lie in
longer gaps ("long"), and false detections. Targets: mean <= 0.5 px, zero swaps,
>= 95 % filled.

``--breakdown`` adds, per clip, where the occluded label-frames lie (runs of hidden frames
of at most 10 frames with the label seen on both sides, longer runs, runs reaching the
clip's start or end; labels wholly hidden or partly seen) and how each ended (within 3 px,
reported farther off, left empty), the misses per joint, and the frames per run length.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from recon.camera import Camera, project_points
from recon.skeleton import JOINTS
from tracking import tracker
from tracking.markers import load_markers
from tracking.render_accuracy import FILL_TOLERANCE_PX, VISIBLE_FRACTION, track_accuracy
from tracking.tracker import track_video

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_videos"
MOCAP = ROOT.parent / "shared" / "mocap"
# Other motions, rendered to /tmp with --extra: (video name, clip, seconds to start at,
# duration, azimuth). The later six see motions of the samples from other sides (and
# other stretches of them): gap fills were tuned on the first nine clips and checked there.
EXTRA = (("14_14_jumping_jacks", "cmu_cgspeed_max/14_14_jumping_jacks.bvh", 0.0, 4.0, 15.0),
         ("14_14_jog_in_place", "cmu_cgspeed_max/14_14_jog_in_place.bvh", 0.0, 3.5, -30.0),
         ("01_01_forward_jumps_turn_around", "cmu_cgspeed_mb/01_01_forward_jumps_turn_around.bvh",
          1.0, 8.0, 0.0),
         ("fair1_zombie_walk", "meta_fair1/fair1_zombie_walk.bvh", 2.0, 8.0, 30.0),
         ("02_01_walk", "cmu_cgspeed_mb/02_01_walk.bvh", 0.0, 2.8, 60.0),
         ("kick_az-50", "cmu_cgspeed_daz/10_01_soccer_kick.bvh", 0.5, 6.0, -50.0),
         ("jumps_az40", "cmu_cgspeed_mb/01_01_forward_jumps_turn_around.bvh", 3.0, 6.0, 40.0),
         ("start_walk_az-35", "cmu_cgspeed_max/131_01_start_walk_stop.bvh", 0.5, 7.0, -35.0),
         ("stretch_az40", "cmu_cgspeed_max/14_14_arm_stretches.bvh", 3.0, 7.0, 40.0),
         ("jacks_az-50", "cmu_cgspeed_max/14_14_jumping_jacks.bvh", 0.5, 4.0, -50.0),
         ("zombie_az-20", "meta_fair1/fair1_zombie_walk.bvh", 11.0, 7.0, -20.0))


def truth_of(video: Path) -> tuple[np.ndarray, np.ndarray]:
    """Return the true points (F, 17, 2) and the seen share of each label (F, 17) of a
    rendered video."""
    data = json.loads(video.with_name(video.stem + "_truth.json").read_text())
    camera = Camera.from_dict(data["camera"])
    points = project_points(np.array(data["positions_camera"]), camera.focal_px,
                            camera.cx, camera.cy)
    return points, np.array(data["label_visible_fraction"], dtype=float)


def tracked(video: Path, max_gap: int = 10) -> tracker.TrackResult:
    """Return the tracks of ``video`` as ``monocap track --max-gap`` makes them."""
    return track_video(video, load_markers(), max_gap)


def canonical(result: tracker.TrackResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return points (F, 17, 2), confidence and flags (F, 17) in the order of JOINTS."""
    order = [result.joints.index(name) for name in JOINTS]
    return result.points[:, order], result.confidence[:, order], result.flags[:, order]


def canonical_labels() -> np.ndarray:
    """Return (17,) each joint's colour label index in the default marker set (the one
    :func:`tracked` uses), in JOINTS order."""
    markers = load_markers()
    return np.array([markers.joint_label_index[markers.joints.index(n)] for n in JOINTS])


def evaluate(video: Path, max_gap: int = 10
             ) -> tuple[dict, tracker.TrackResult]:
    """Return the accuracy figures of tracking ``video`` against its truth, and the tracks."""
    true_points, visible = truth_of(video)
    start = time.perf_counter()
    result = tracked(video, max_gap)
    seconds = time.perf_counter() - start
    points, confidence, _ = canonical(result)
    accuracy = track_accuracy(points, confidence, true_points, visible,
                              joint_label=canonical_labels())
    return accuracy.as_dict() | {"frames": result.n_frames, "seconds": seconds}, result


def _hidden_runs(hidden: np.ndarray) -> list[tuple[int, int, int]]:
    """Return (joint, first, stop) of every run of hidden frames of a (F, J) mask."""
    runs = []
    for j in range(hidden.shape[1]):
        edges = np.diff(np.concatenate([[0], hidden[:, j].astype(int), [0]]))
        runs += [(j, int(a), int(b)) for a, b in zip(np.flatnonzero(edges == 1),
                                                     np.flatnonzero(edges == -1))]
    return runs


def occlusion_breakdown(points: np.ndarray, confidence: np.ndarray, true_points: np.ndarray,
                        seen: np.ndarray, max_gap: int = 10, size: tuple[int, int] = (640, 480)
                        ) -> dict:
    """Return where the occluded label-frames of a clip lie and how each was reported.

    Returns a dict: ``outcomes`` Counter of ((run kind, "whole" or "part"), outcome) with
    run kind "short" (at most ``max_gap`` frames, seen on both sides), "long" or "end"
    (reaching the clip's first or last frame) and outcome "good" (within 3 px), "wrong"
    (reported farther off; "wrong det" at confidence 1) or "empty"; ``misses`` Counter of
    joint names; ``lengths`` Counter of (run kind, run length) -> frames.
    """
    inside = ((true_points >= 0) & (true_points <= np.array(size) - 1)).all(axis=2)
    hidden = (seen < VISIBLE_FRACTION) & inside
    error = np.linalg.norm(points - true_points, axis=2)
    reported = (confidence > 0) & np.isfinite(error)
    out = {"outcomes": Counter(), "misses": Counter(), "lengths": Counter()}
    for j, first, stop in _hidden_runs(hidden):
        kind = ("end" if first == 0 or stop == len(hidden) else
                "short" if stop - first <= max_gap else "long")
        out["lengths"][(kind, stop - first)] += stop - first
        for f in range(first, stop):
            cover = "part" if seen[f, j] > 0 else "whole"
            outcome = ("good" if reported[f, j] and error[f, j] <= FILL_TOLERANCE_PX else
                       "empty" if not reported[f, j] else
                       "wrong det" if confidence[f, j] >= 1 else "wrong")
            out["outcomes"][((kind, cover), outcome)] += 1
            if outcome != "good":
                out["misses"][JOINTS[j]] += 1
    return out


def print_breakdown(name: str, breakdown: dict) -> None:
    """Print one clip's breakdown (see :func:`occlusion_breakdown`)."""
    outcomes = breakdown["outcomes"]
    print(f"{name}: occluded label-frames by run (kind, label cover) -> outcome")
    for where in sorted({w for w, _ in outcomes}):
        counts = {o: n for (w, o), n in outcomes.items() if w == where}
        print(f"  {where[0]:>5} {where[1]:<5} {sum(counts.values()):>4}: "
              + ", ".join(f"{o} {n}" for o, n in sorted(counts.items())))
    print("  misses by joint: " + ", ".join(f"{j} {n}" for j, n in
                                            breakdown["misses"].most_common()))
    print("  frames per run length: " + ", ".join(
        f"{kind} {length}: {n}" for (kind, length), n in sorted(breakdown["lengths"].items())))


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


EXTRA_DIR = Path("/tmp/monocap_track_accuracy")


def videos_to_check(videos: list[Path], extra: bool) -> list[Path]:
    """Return ``videos`` (default: the samples), plus the extra renders when ``extra``."""
    out = list(videos) or sorted(SAMPLES.glob("*.mp4"))
    if extra:
        EXTRA_DIR.mkdir(exist_ok=True)
        out += render_extra(EXTRA_DIR)
    return out


def render_extra(out_dir: Path) -> list[Path]:
    """Render the extra motions into ``out_dir`` (once); return the video paths.

    A render whose first frame hides part of a label is made again from the first
    frame that shows every label whole, since the tracker needs them all to start.
    """
    videos = []
    for name, clip, start, duration, azimuth in EXTRA:
        video = out_dir / (name + ".mp4")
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
          f"{'swaps':>5} {'pulls':>5} {'occl':>5} {'fill3%':>6} {'short':>5} {'sfill%':>6} {'part':>5} "
          f"{'long':>5} {'false':>5}")
    for name, r in rows:
        print(f"{name:<34} {r['frames']:>6} {100 * r['detected_share']:>7.2f} "
              f"{r['mean_error_px']:>7.3f} {r['mean_error_whole_px']:>6.3f} "
              f"{r['max_error_px']:>7.2f} {r['swap_events']:>5} {r['neighbour_pulls']:>5} "
              f"{r['occluded_label_frames']:>5} {100 * r['filled_within_tol_share']:>6.1f} "
              f"{r['short_gap_label_frames']:>5} {100 * r['short_gap_filled_share']:>6.1f} "
              f"{r['partly_seen_label_frames']:>5} {r['long_gap_label_frames']:>5} "
              f"{r['false_detections']:>5}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("videos", nargs="*", type=Path, help="rendered videos (default: samples)")
    parser.add_argument("--extra", action="store_true",
                        help="also render other motions to /tmp/monocap_track_accuracy and track them")
    parser.add_argument("--max-gap", type=int, default=10,
                        help="the tracker's --max-gap (longest gap filled; default 10)")
    parser.add_argument("--breakdown", action="store_true",
                        help="print where the occluded label-frames lie and how they ended")
    args = parser.parse_args(argv)
    videos = videos_to_check(args.videos, args.extra)
    rows, total = [], Counter()
    for video in videos:
        try:
            figures, result = evaluate(video, args.max_gap)
        except (ValueError, OSError) as exc:
            print(f"{video.name}: not tracked: {exc}", file=sys.stderr)
            continue
        rows.append((video.name, figures))
        occluded = figures["occluded_label_frames"]
        total["occluded"] += occluded
        total["good"] += round(np.nan_to_num(figures["filled_within_tol_share"]) * occluded)
        if args.breakdown:
            points, confidence, _ = canonical(result)
            print_breakdown(video.name, occlusion_breakdown(points, confidence,
                                                            *truth_of(video)))
    print_table(rows)
    print(f"all clips: {total['good']} of {total['occluded']} occluded label-frames within "
          f"3 px ({100 * total['good'] / max(total['occluded'], 1):.1f} %), max gap "
          f"{args.max_gap}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
