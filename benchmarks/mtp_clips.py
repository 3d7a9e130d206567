"""Quick accuracy and speed of the MTP reconstructor on the real clips in ../shared/mocap.

A stand-in for ``monocap eval`` while developing the solver: each clip is retargeted,
resampled to 20 fps, seen by a camera the reconstructor does not know (distance,
azimuth, elevation below), projected with 1 px noise, and reconstructed with the true
first frame and a focal length 20 % off. Prints one row per clip and mode, and a mean.

    python benchmarks/mtp_clips.py [--modes mtp,mtp+] [--frames 200] [--passes 1]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from recon import metrics  # noqa: E402
from recon.bvh import read_bvh  # noqa: E402
from recon.camera import Camera, look_at  # noqa: E402
from recon.mtp.init import first_frame_from_3d  # noqa: E402
from recon.auto_probe import probe_auto_init  # noqa: E402
from recon.reconstruct import reconstruct  # noqa: E402
from recon.retarget import retarget  # noqa: E402
from recon.mtp.weights import DEFAULT_WEIGHTS  # noqa: E402
from recon.tracks import Tracks  # noqa: E402

MOCAP = ROOT.parent / "shared" / "mocap"


def scene(path: Path, fps: float, frames: int, distance: float, azimuth: float,
          elevation: float, focal: float, noise: float, seed: int):
    ret = retarget(read_bvh(path))
    world = ret.positions
    times = np.arange(1.0 / ret.fps, world.shape[0] / ret.fps, 1.0 / fps)[:frames]
    idx = np.clip(np.round(times * ret.fps).astype(int), 0, world.shape[0] - 1)
    world = world[idx]
    target = world[:, 0].mean(axis=0)
    cam = Camera(focal_px=focal, camera_from_world=look_at(target, distance, azimuth, elevation))
    pos = cam.camera_points_from_world(world)
    clean = cam.project(pos)
    rng = np.random.default_rng(seed)
    noisy = clean + rng.normal(scale=noise, size=clean.shape)
    return pos, clean, Tracks(noisy, np.ones(noisy.shape[:2]), 640, 480, fps)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--modes", default="independent,mtp,mtp+")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--passes", type=int, default=1)
    ap.add_argument("--distance", type=float, default=3.5)
    ap.add_argument("--azimuth", type=float, default=30.0)
    ap.add_argument("--elevation", type=float, default=8.0)
    ap.add_argument("--noise", type=float, default=1.0)
    ap.add_argument("--focal-error", type=float, default=0.2)
    ap.add_argument("--auto", action="store_true", help="auto-init (proportions from the "
                    "track, 1.75 m) instead of the true frame 0")
    ap.add_argument("--clips", default="")
    ap.add_argument("--set", default="", help="weights overrides, e.g. w_smooth=0.5,velocity_gain=0")
    args = ap.parse_args()
    clips = sorted(MOCAP.glob("*/*.bvh"))
    changes = dict((k, float(v)) for k, v in (kv.split("=") for kv in args.set.split(",") if kv))
    weights = DEFAULT_WEIGHTS.replace(**changes)
    if args.clips:
        clips = [c for c in clips if any(k in c.name for k in args.clips.split(","))]
    rows = []
    keys = ("residual_2d_mean_px", "residual_2d_max_px", "mpjpe_mm", "pa_mpjpe_mm",
            "root_error_mm", "jitter_ratio", "flip_rate")
    print(f"{'clip':34s} {'mode':11s} " + " ".join(f"{k[:10]:>10s}" for k in keys) + "    fps")
    for i, clip in enumerate(clips):
        pos, clean, tracks = scene(clip, 20.0, args.frames, args.distance, args.azimuth,
                                   args.elevation, 554.3, args.noise, i)
        cam = Camera.default(focal_px=554.3 * (1 + args.focal_error))
        for mode in args.modes.split(","):
            t0 = time.perf_counter()
            if args.auto:
                first = probe_auto_init(tracks, cam)[0]
            else:
                first = first_frame_from_3d(pos[0], tracks.points[0], cam)
            rec = reconstruct(tracks, first_frame=first, focal_px=cam.focal_px, mode=mode,
                              filter_passes=args.passes, weights=weights)
            dt = time.perf_counter() - t0
            m = metrics.summarize(rec.positions_camera, pos, 20.0,
                                  points_pred=cam.project(rec.positions_camera), points_ref=clean)
            rows.append((mode, m))
            print(f"{clip.stem[:34]:34s} {mode:11s} " +
                  " ".join(f"{m[k]:10.3f}" for k in keys) + f" {tracks.n_frames / dt:6.0f}",
                  flush=True)
    for mode in args.modes.split(","):
        ms = [m for md, m in rows if md == mode]
        print(f"{'MEAN':34s} {mode:11s} " +
              " ".join(f"{np.mean([m[k] for m in ms]):10.3f}" for k in keys))


if __name__ == "__main__":
    main()
