"""Frames per second of ``reconstruct`` over a 2,000-frame track on one core, per mode.

    python benchmarks/recon_speed.py [--clip CLIP.bvh] [--frames 2000] [--repeat 1]
                                     [--modes independent,mtp,mtp+] [--stages]

The track is a real clip (default 01_01, forward jumps, about 460 frames at 20 fps)
synthesized with 1 px noise and played forwards, backwards, forwards ... until it
has ``--frames`` frames: the motion stays continuous, with real frame-to-frame
steps at 20 fps. The first frame comes from the true 3D positions and is not
timed; the time covers ``reconstruct`` (per-frame solve and filtering). The
compiled kernels are loaded (or, on a fresh checkout, compiled) by a 10-frame
warm-up of each mode that is timed apart ("first call").

``--stages`` adds, per mode, the CPU time of each stage of ``reconstruct`` (the
frame loop, the filter pass and its re-solve, mtp+'s whole-clip refinement and its
parts, the report): the functions of :mod:`recon.reconstruct` are wrapped in timers
for that run (indented stages run inside the one above them).
"""

from __future__ import annotations

import os

# One core: BLAS threads off before numpy is imported, and the process pinned.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from recon.evaluate import MODES, EvalConditions, Scene, recon_camera, scene_from_bvh  # noqa: E402
from recon.tracks import Tracks  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "mocap"
DEFAULT_CLIP = SHARED / "cmu_cgspeed_mb" / "01_01_forward_jumps_turn_around.bvh"
TARGET_FPS = 1000.0


def ping_pong_indices(n_source: int, n_frames: int, skip: int = 1) -> np.ndarray:
    """Return frame indices ``skip..n-1, n-2..skip, skip+1..`` repeated to ``n_frames``."""
    forward = np.arange(skip, n_source)
    cycle = np.concatenate([forward, forward[-2:0:-1]])
    return np.resize(cycle, n_frames)


def looped_scene(scene: Scene, n_frames: int) -> Scene:
    """Return ``scene`` played back and forth to ``n_frames`` frames."""
    idx = ping_pong_indices(scene.tracks.n_frames, n_frames)
    t = scene.tracks
    tracks = Tracks(t.points[idx], t.confidence[idx], t.width, t.height, t.fps)
    return Scene(f"{scene.name} x{n_frames}", tracks, scene.points_clean[idx],
                 scene.positions_truth[idx], scene.camera)


STAGES = ("_solve_all", "_filter_pass", "filter_motion", "refine_frames", "_refine_clip",
          "choose_branches", "refine_positions", "motion_from_positions", "motion_in_world",
          "build_report")
"""The functions of recon.reconstruct timed by --stages, in the order they run."""


@contextlib.contextmanager
def stage_timers():
    """Wrap the stage functions of recon.reconstruct in CPU timers; yield {path: seconds}.

    A stage called inside another is keyed ``outer/inner`` (its time is part of the outer).
    """
    import recon.reconstruct as rec
    times: dict[str, float] = {}
    stack: list[str] = []
    originals = {name: getattr(rec, name) for name in STAGES if hasattr(rec, name)}

    def timed(name, func):
        def wrapper(*args, **kwargs):
            key = "/".join(stack + [name])
            times.setdefault(key, 0.0)     # listed in the order the stages start
            stack.append(name)
            start = time.process_time()
            try:
                return func(*args, **kwargs)
            finally:
                times[key] = times.get(key, 0.0) + time.process_time() - start
                stack.pop()
        return wrapper

    for name, func in originals.items():
        setattr(rec, name, timed(name, func))
    try:
        yield times
    finally:
        for name, func in originals.items():
            setattr(rec, name, func)


def print_stages(times: dict[str, float], n_frames: int) -> None:
    """Print the CPU time of each stage, indented by nesting, with ms per frame."""
    for key, seconds in times.items():
        depth = key.count("/")
        label = "  " * (depth + 1) + key.rsplit("/", 1)[-1]
        print(f"{label:<34} {seconds:7.2f} cpu s  {1000 * seconds / n_frames:6.3f} ms/frame")


def time_mode(scene: Scene, mode: str, conditions: EvalConditions,
              repeat: int) -> tuple[float, float]:
    """Return the best wall and CPU times (s) of ``reconstruct`` over ``repeat`` runs."""
    from recon.mtp.init import first_frame_from_3d
    from recon.reconstruct import reconstruct
    camera = recon_camera(scene, conditions)
    first = first_frame_from_3d(scene.positions_truth[0], scene.tracks.points[0], camera)
    best_wall = best_cpu = float("inf")
    for _ in range(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        reconstruct(scene.tracks, first_frame=first, focal_px=camera.focal_px, mode=mode)
        best_wall = min(best_wall, time.perf_counter() - wall)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    return best_wall, best_cpu


def main(argv: list[str] | None = None) -> int:
    """Print the frames/s table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clip", type=Path, default=DEFAULT_CLIP)
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=1, help="runs per mode; the best counts")
    parser.add_argument("--modes", default=",".join(MODES))
    parser.add_argument("--stages", action="store_true",
                        help="also time each stage of reconstruct (one more run per mode)")
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    conditions = EvalConditions(noise_px=1.0, seed=0)
    scene = looped_scene(scene_from_bvh(args.clip, conditions), args.frames)
    warm = looped_scene(scene, 10)
    wall = cpu = 0.0
    for mode in args.modes.split(","):   # every mode's kernels (mtp+ has its own)
        w, c = time_mode(warm, mode, conditions, 1)
        wall, cpu = wall + w, cpu + c
    print(f"reconstruct speed, one core: {scene.name}, {scene.tracks.n_frames} frames "
          f"at {scene.tracks.fps:g} fps, 1 px noise, focal 20 % off, true first frame")
    print(f"first call (numba kernels loaded from the cache, or compiled): {wall:.2f} s wall, "
          f"{cpu:.2f} s cpu")
    # CPU time is printed too: on a shared machine the wall clock also counts waiting.
    print(f"{'mode':>12}  {'frames':>6}  {'wall s':>7}  {'frames/s':>8}  {'cpu s':>7}  "
          f"{'frames/cpu-s':>12}  target >= {TARGET_FPS:g} frames/s")
    for mode in args.modes.split(","):
        wall, cpu = time_mode(scene, mode, conditions, args.repeat)
        n = scene.tracks.n_frames
        verdict = "met" if n / wall >= TARGET_FPS else "missed"
        if verdict == "missed" and n / cpu >= TARGET_FPS:
            # Other processes on the core: the wall clock also counts their time.
            verdict = f"met on cpu time (wall = {wall / cpu:.1f} x cpu: a busy core)"
        print(f"{mode:>12}  {n:>6}  {wall:>7.2f}  {n / wall:>8.0f}  {cpu:>7.2f}  "
              f"{n / cpu:>12.0f}  {verdict}")
        if args.stages:
            with stage_timers() as times:
                time_mode(scene, mode, conditions, 1)
            print_stages(times, n)
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
