"""The whole product on the sample videos: video -> ``monocap run`` -> 3D, against the truth.

    python benchmarks/video_to_bvh.py [VIDEO.mp4 ...] [--inits auto,true] [--keep DIR]
                                      [--moved N]

For each video (default: every ``sample_videos/*.mp4``) with ``NAME_truth.json`` beside
it, runs the README's main command, ``monocap run VIDEO -o OUT.bvh``, as a user would
(real colour tracking of the rendered video, then reconstruction), once with the first
frame solved from the labels (``auto``: the command's default) and once from the true
3D positions of frame 0 (``true``: ``--first-frame-3d``, the operator's ideal pose).
The 3D positions (``--positions-out``) are scored against the truth with the metrics of
``monocap eval``: 2D residual against the noise-free projections, MPJPE, PA-MPJPE, root
error, jitter and flip rate. Unlike ``monocap eval``, the 2D input here is what our
tracker made of the video, gaps and all. ``hid3 %`` is the share of the occluded
label-frames (the renderer showed under half the label; inside the image) whose
reconstructed joint projects within 3 px of the truth: the tracker's fill target,
asked of the 3D instead (``benchmarks/track_accuracy.py`` gives the tracker's own).

``--moved N`` reconstructs each video's tracks N more times (``monocap reconstruct``, the
same first frame), each label moved by :data:`MOVED_PX` of Gaussian noise (seeds 1..N),
and prints each video's MPJPE from the tracks as made, the mean and range over the moved
ones, and the mean row of each: how much of a change in the table a change of a few
hundredths of a pixel in the tracks can make (the reconstruction's choices of a limb's
branch or the torso's turn tip on less).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from recon.camera import Camera
from recon.metrics import summarize
from recon.mtp import pose_prior
from recon.skeleton import JOINTS
from recon.tracks import Tracks, read_tracks, write_tracks
from tracking.render_accuracy import FILL_TOLERANCE_PX, track_accuracy

ROOT = Path(__file__).resolve().parents[1]
MOVED_PX = 0.1
SAMPLES = ROOT / "sample_videos"
COLUMNS = (("residual_2d_mean_px", "2D mean", 1), ("residual_2d_max_px", "2D max", 1),
           ("mpjpe_mm", "MPJPE", 1), ("pa_mpjpe_mm", "PA", 1), ("root_error_mm", "root", 1),
           ("jitter_m_s2", "jitter", 2), ("jitter_truth_m_s2", "truth", 2),
           ("flip_rate", "flips %", 100), ("hidden_within_3px", "hid3 %", 100))


def read_positions_csv(path: Path, n_frames: int) -> np.ndarray:
    """Return positions (F, 17, 3), metres, from ``--positions-out`` CSV."""
    out = np.full((n_frames, len(JOINTS), 3), np.nan)
    index = {name: j for j, name in enumerate(JOINTS)}
    for line in path.read_text().splitlines():
        if line.startswith("#") or line.startswith("frame,"):
            continue
        f, name, x, y, z = line.split(",")
        out[int(f), index[name]] = float(x), float(y), float(z)
    return out


def camera_of(truth: dict) -> Camera:
    """Return the render camera of a truth file (identity pose: positions are in its frame)."""
    c = truth["camera"]
    return Camera(focal_px=c["focal_px"], width=c["width"], height=c["height"],
                  cx=c["cx"], cy=c["cy"])


def held_out_arguments(truth: dict) -> list[str]:
    """Return the options that keep the video's source clip out of the pose prior, if the
    shipped prior was fitted to it (else the video is scored with a prior that saw it)."""
    clip = Path(str(truth.get("source", ""))).stem
    if pose_prior.held_out_prior(clip) is None:
        return []
    return ["--pose-prior-without", clip]


def run_one(video: Path, truth: dict, init: str, workdir: Path) -> tuple[dict, float]:
    """Run ``monocap run`` on ``video``; return its metrics and the wall time (s)."""
    stem = f"{video.stem}_{init}"
    out, pos = workdir / f"{stem}.bvh", workdir / f"{stem}_positions.csv"
    cmd = [sys.executable, "-m", "app.cli", "run", str(video), "-o", str(out),
           "--positions-out", str(pos)]
    if init == "true":
        first = workdir / f"{video.stem}_first3d.json"
        first.write_text(json.dumps({"joints": truth["joints"],
                                     "positions": truth["positions_camera"][0]}))
        cmd += ["--first-frame-3d", str(first)]
    cmd += held_out_arguments(truth)
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stderr[-2000:]}")
    truth_pos = np.asarray(truth["positions_camera"], dtype=float)
    pred = read_positions_csv(pos, truth_pos.shape[0])
    projected = camera_of(truth).project(pred)
    clean = np.asarray(truth["points_2d_clean"], dtype=float)
    metrics = summarize(pred, truth_pos, truth["fps"], points_pred=projected, points_ref=clean)
    good, hidden = hidden_within(projected, clean, truth)
    metrics |= {"hidden_within_3px": good / hidden if hidden else float("nan"),
                "hidden_good": good, "hidden_frames": hidden}
    return metrics, seconds


def moved_runs(video: Path, truth: dict, init: str, workdir: Path, n: int) -> list[float]:
    """Return the MPJPE (mm) of ``n`` reconstructions of :func:`run_one`'s tracks moved by
    :data:`MOVED_PX` of noise (seeds 1..n), with the same first frame."""
    stem = f"{video.stem}_{init}"
    tracks = read_tracks(workdir / f"{stem}.tracks.csv")
    truth_pos = np.asarray(truth["positions_camera"], dtype=float)
    out = []
    for seed in range(1, n + 1):
        noise = np.random.default_rng(seed).normal(0.0, MOVED_PX, tracks.points.shape)
        moved = workdir / f"{stem}_moved{seed}.tracks.csv"
        write_tracks(moved, Tracks(tracks.points + noise, tracks.confidence, tracks.width,
                                   tracks.height, tracks.fps))
        pos = workdir / f"{stem}_moved{seed}_positions.csv"
        cmd = [sys.executable, "-m", "app.cli", "reconstruct", str(moved), "-o",
               str(workdir / f"{stem}_moved{seed}.bvh"), "--positions-out", str(pos)]
        cmd += (["--first-frame-3d", str(workdir / f"{video.stem}_first3d.json")]
                if init == "true" else ["--auto-init"])
        cmd += held_out_arguments(truth)
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stderr[-2000:]}")
        pred = read_positions_csv(pos, truth_pos.shape[0])
        out.append(summarize(pred, truth_pos, truth["fps"])["mpjpe_mm"])
    return out


def print_moved(rows: list[tuple[str, str, dict, float]], moved: dict) -> None:
    """Print each video's MPJPE as run and over its moved tracks (mean, range), per init."""
    width = max([5] + [len(r[0]) for r in rows])
    print(f"\nMPJPE mm from the tracks as made and moved by {MOVED_PX:g} px "
          f"({len(next(iter(moved.values())))} seeds)")
    print(f"{'video':<{width}} {'init':<5}{'as made':>9}{'moved':>9}{'min':>9}{'max':>9}")
    for init in sorted({r[1] for r in rows}):
        mine = [r for r in rows if r[1] == init]
        for name, _, m, _ in mine:
            runs = moved[(name, init)]
            print(f"{name:<{width}} {init:<5}{m['mpjpe_mm']:9.1f}{np.mean(runs):9.1f}"
                  f"{min(runs):9.1f}{max(runs):9.1f}")
        per_seed = np.mean([moved[(r[0], init)] for r in mine], axis=0)
        made = np.mean([r[2]["mpjpe_mm"] for r in mine])
        print(f"{'mean':<{width}} {init:<5}{made:9.1f}{per_seed.mean():9.1f}"
              f"{per_seed.min():9.1f}{per_seed.max():9.1f}  (min, max: of the seeds' means)")


def hidden_within(projected: np.ndarray, clean: np.ndarray, truth: dict) -> tuple[int, int]:
    """Return how many occluded label-frames have their projected joint (F, 17, 2) within
    the fill tolerance of the true point ``clean`` (F, 17, 2), and how many are occluded:
    :func:`tracking.render_accuracy.track_accuracy`'s fill count, every joint reported."""
    camera = truth["camera"]
    accuracy = track_accuracy(projected, np.ones(projected.shape[:2]), clean,
                              np.asarray(truth["label_visible_fraction"], dtype=float),
                              camera["width"], camera["height"])
    hidden = accuracy.occluded_label_frames
    return (round(accuracy.filled_within_tol_share * hidden) if hidden else 0), hidden


def print_table(rows: list[tuple[str, str, dict, float]]) -> None:
    """Print one row per (video, init) and a mean row per init."""
    width = max([5] + [len(r[0]) for r in rows])
    head = f"{'video':<{width}} {'init':<5}" + "".join(f"{title:>9}" for _, title, _ in COLUMNS)
    print(head + f"{'time s':>9}")
    for init in sorted({r[1] for r in rows}):
        mine = [r for r in rows if r[1] == init]
        for name, _, m, sec in mine:
            print(f"{name:<{width}} {init:<5}" + "".join(f"{m[k] * s:9.1f}" if s != 2 else
                                                    f"{m[k]:9.2f}" for k, _, s in COLUMNS)
                  + f"{sec:9.1f}")
        mean = {k: float(np.nanmean([r[2][k] for r in mine])) for k, _, _ in COLUMNS}
        print(f"{'mean':<{width}} {init:<5}" + "".join(f"{mean[k] * s:9.1f}" if s != 2 else
                                                  f"{mean[k]:9.2f}" for k, _, s in COLUMNS))
        good = sum(r[2]["hidden_good"] for r in mine)
        total = sum(r[2]["hidden_frames"] for r in mine)
        if total:
            print(f"  {init}: occluded label-frames whose 3D joint projects within "
                  f"{FILL_TOLERANCE_PX:g} px, all videos: {good} of {total} "
                  f"({100 * good / total:.1f} %)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("videos", nargs="*", type=Path, help="videos (default: sample_videos)")
    parser.add_argument("--inits", default="auto,true", help="auto, true or both (auto,true)")
    parser.add_argument("--keep", type=Path, help="keep the BVH, tracks and reports here")
    parser.add_argument("--moved", type=int, default=0, metavar="N",
                        help=f"also reconstruct each video's tracks moved by {MOVED_PX:g} px "
                             "of noise, N seeds (the spread of the table's numbers)")
    args = parser.parse_args(argv)
    videos = args.videos or sorted(SAMPLES.glob("*.mp4"))
    inits = [i for i in args.inits.split(",") if i]
    if not set(inits) <= {"auto", "true"}:
        parser.error(f"--inits: choose from auto, true; got {args.inits}")
    workdir = args.keep or Path(tempfile.mkdtemp(prefix="monocap_video_"))
    workdir.mkdir(parents=True, exist_ok=True)
    rows, moved = [], {}
    for video in videos:
        truth_path = video.with_name(video.stem + "_truth.json")
        if not truth_path.exists():
            parser.error(f"{video}: no {truth_path.name} beside it (monocap render --truth-out)")
        truth = json.loads(truth_path.read_text())
        for init in inits:
            metrics, seconds = run_one(video, truth, init, workdir)
            rows.append((video.stem, init, metrics, seconds))
            if args.moved > 0:
                moved[(video.stem, init)] = moved_runs(video, truth, init, workdir, args.moved)
    print_table(rows)
    if moved:
        print_moved(rows, moved)
    print(f"outputs in {workdir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
