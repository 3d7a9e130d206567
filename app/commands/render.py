"""``monocap render``: a colour-label video of a mocap clip, with its true tracks and 3D truth.

The clip is read and retargeted as ``monocap synth`` does it (:mod:`recon.synth`), the
camera placed by the same :func:`recon.synth.camera_for_clip`, so that the same options
give the same projection; the frames are drawn by :mod:`tracking.render` and streamed to
the video, which appears only once complete.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
import threading
from pathlib import Path
from typing import Iterator

import numpy as np
from tqdm import tqdm

from recon.motion import Motion
from recon.skeleton import JOINTS
from recon.camera import Camera
from recon.synth import SynthResult, camera_for_clip, synthesize, write_truth
from recon.tracks import Tracks, write_tracks
from tracking.markers import load_markers
from tracking.render import (LABEL_RADIUS_M, OCCLUSION_MARGIN_M, VISIBLE_FRACTION,
                             iter_rendered_frames)
from tracking.render_video import write_video

DESCRIPTION = """\
Render a video of a mocap clip: a shaded figure wearing the colour labels of a marker
set, in a textured room, with changing light, motion blur, sensor noise and mp4v
compression. The camera options mean what they mean in `monocap synth`. Beside the
video it can write the true tracks (every joint's projection; confidence 1 where its
label is visible, 0 where the body, a nearer label or the image edge hides it) and the truth JSON in synth's format
(its `points_2d_clean` holds every joint's projection, hidden ones too), plus
`label_visible` (frames x 17, 1 where at least half the label is seen),
`label_visible_fraction` (frames x 17, the share of each label seen) and the render
options.
"""


def add_parser(subparsers) -> None:
    """Add the ``render`` subcommand."""
    p = subparsers.add_parser("render", help="render a colour-label video from mocap (BVH)",
                              description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("motion", type=Path, metavar="MOTION.bvh", help="mocap clip")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="VIDEO.mp4",
                   help="video to write")
    p.add_argument("--markers", type=Path, metavar="MARKERS.toml",
                   help="marker set (default: the shipped set)")
    p.add_argument("--fps", type=float, default=20.0, help="frame rate of the video (20)")
    p.add_argument("--distance", type=float, help="camera distance, m (synth's default)")
    p.add_argument("--azimuth", type=float, default=0.0,
                   help="camera azimuth, degrees from the subject's front (0)")
    p.add_argument("--elevation", type=float, default=5.0, help="camera elevation, degrees (5)")
    p.add_argument("--focal-px", type=float, help="focal length, px (default: 60-degree FOV)")
    p.add_argument("--seed", type=int, default=0, help="seeds noise and lighting (0)")
    p.add_argument("--noise", type=float, default=2.0,
                   help="sensor noise, 8-bit steps at mid-grey (2)")
    p.add_argument("--truth-out", type=Path, metavar="TRUTH.json", help="truth to write")
    p.add_argument("--tracks-out", type=Path, metavar="TRUE_TRACKS.csv",
                   help="true tracks to write")
    p.add_argument("--joint-map", type=Path, metavar="MAP.toml",
                   help="joint map for a skeleton not recognised automatically")
    p.add_argument("--start", type=float, default=0.0,
                   help="seconds into the clip (after any T-pose) to start at (0); with "
                        "--start or --duration the camera is placed for the part rendered")
    p.add_argument("--duration", type=float, help="seconds to render (default: to the end)")
    p.set_defaults(run=run)


def plan_render(motion: Path, fps: float = 20.0, distance: float | None = None,
                azimuth: float = 0.0, elevation: float = 5.0, focal_px: float | None = None,
                joint_map: Path | None = None, start: float = 0.0,
                duration: float | None = None) -> SynthResult:
    """Return the truth a render of ``motion`` draws: synth's clip, noise-free.

    Without ``start`` and ``duration`` it is exactly what ``monocap synth`` makes with
    the same options, camera included. With them, the clip is cut to ``start`` ..
    ``start + duration`` seconds and the camera placed for the part kept (by the same
    :func:`recon.synth.camera_for_clip`: azimuth 0 faces the subject at the cut's first
    frame, the default distance frames the cut), so that a short piece of a long walk
    still fills the image.
    """
    result = synthesize(motion, fps=fps, distance=distance, azimuth=azimuth,
                        elevation=elevation, focal_px=focal_px, joint_map=joint_map)
    if start == 0 and duration is None:
        return result
    n = result.tracks.n_frames
    first = int(round(start * fps))
    last = n if duration is None else min(n, first + int(round(duration * fps)))
    if start < 0 or first >= n or last <= first:
        raise ValueError(f"--start {start} s / --duration {duration} s select no frames of "
                         f"{motion}, which lasts {n / fps:.2f} s at {fps:g} fps after its "
                         "T-pose; choose a start inside the clip")
    camera = camera_for_clip(result.positions_world[first:last], distance, azimuth,
                             elevation, focal_px, result.camera.width, result.camera.height)
    return _cut(result, first, last, camera)


def _cut(result: SynthResult, first: int, last: int, camera: Camera) -> SynthResult:
    """Return frames ``first:last`` of a synthesized clip, filmed by ``camera``."""
    m = result.motion
    world = result.positions_world[first:last]
    positions_camera = camera.camera_points_from_world(world)
    if np.any(positions_camera[..., 2] <= 0.3):
        raise ValueError("the camera is within 0.3 m of the subject or in front of it; "
                         "increase --distance or leave it out")
    points = camera.project(positions_camera)
    t = result.tracks
    tracks = Tracks(points, np.ones(points.shape[:2]), t.width, t.height, t.fps)
    motion = Motion(m.skeleton, m.root_positions[first:last], m.local_rotations[first:last],
                    m.fps)
    centre = camera.camera_from_world[:3, :3].T @ -camera.camera_from_world[:3, 3]
    info = result.info | {"start_frame": first, "start_s": first / t.fps,
                          "camera_position_world": centre.tolist(),
                          "camera_distance_m": float(np.linalg.norm(
                              centre - world.reshape(-1, 3).min(0) / 2
                              - world.reshape(-1, 3).max(0) / 2))}
    return SynthResult(tracks, points, camera, world, positions_camera, motion, info)


def iter_render_job(plan: SynthResult, video: Path, label_colours_bgr: np.ndarray,
                    seed: int = 0, noise: float = 2.0,
                    cancel: threading.Event | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """Render ``plan`` to ``video``; yield each frame's index and the visible fraction
    (17,) of each label (see :class:`tracking.render.RenderedFrame`).

    The video appears at ``video`` only after the last frame has been written and read
    back; a cancel (:class:`tracking.render_video.RenderCancelled`) or an error leaves
    no file behind.
    """
    cam = plan.camera
    up = cam.camera_from_world[:3, :3] @ np.array([0.0, 1.0, 0.0])
    fractions: list[np.ndarray] = []

    def frames():
        for rendered in iter_rendered_frames(
                plan.positions_camera, cam.focal_px, cam.cx, cam.cy, label_colours_bgr,
                cam.width, cam.height, seed=seed, fps=plan.tracks.fps, up_camera=up,
                noise_dn=noise, cancel=cancel):
            fractions.append(rendered.visible_fraction)
            yield rendered.frame_bgr

    with contextlib.closing(write_video(video, frames(), plan.tracks.fps, cam.width,
                                        cam.height)) as job:
        for index in job:
            yield index, fractions[index]


def true_tracks(plan: SynthResult, fraction: np.ndarray) -> Tracks:
    """Return the true tracks: every joint's projection, confidence 1 where its label is
    visible (``fraction`` (F, 17) >= :data:`~tracking.render.VISIBLE_FRACTION`) and 0
    (position left empty, as the tracks file has it) elsewhere."""
    t = plan.tracks
    visible = (fraction >= VISIBLE_FRACTION).astype(float)
    return Tracks(plan.points_clean, visible, t.width, t.height, t.fps)


def with_render_info(plan: SynthResult, fraction: np.ndarray, video: Path, seed: int,
                     noise: float) -> SynthResult:
    """Return ``plan`` whose truth also holds the labels' visibility and the render options."""
    info = plan.info | {"label_visible": (fraction >= VISIBLE_FRACTION).astype(int).tolist(),
                        "label_visible_fraction": np.round(fraction, 3).tolist(),
                        "video": str(video),
                        "render": {"seed": seed, "noise_dn": noise,
                                   "label_radius_m": LABEL_RADIUS_M,
                                   "occlusion_margin_m": OCCLUSION_MARGIN_M}}
    return dataclasses.replace(plan, info=info)


def label_colours(markers_path: Path | None) -> np.ndarray:
    """Return the display BGR (17, 3) of each canonical joint's label."""
    markers = load_markers(markers_path)
    missing = [j for j in JOINTS if j not in markers.joints]
    if missing:
        raise ValueError(f"marker set {markers_path} has no label for {', '.join(missing)}; "
                         "a render needs all 17 joints")
    return np.array([markers.display_bgr(j) for j in JOINTS])


def run(args: argparse.Namespace) -> int:
    """Render the video, then write the tracks and truth files asked for."""
    colours = label_colours(args.markers)
    plan = plan_render(args.motion, args.fps, args.distance, args.azimuth, args.elevation,
                       args.focal_px, args.joint_map, args.start, args.duration)
    n_frames = plan.tracks.n_frames
    fraction = np.zeros((n_frames, len(JOINTS)))
    with tqdm(total=n_frames, unit="frame", file=sys.stderr, desc="render") as bar:
        for index, seen in iter_render_job(plan, args.output, colours, args.seed, args.noise):
            fraction[index] = seen
            bar.update()
    if args.tracks_out is not None:
        write_tracks(args.tracks_out, true_tracks(plan, fraction))
    if args.truth_out is not None:
        write_truth(args.truth_out, with_render_info(plan, fraction, args.output, args.seed,
                                                     args.noise))
    hidden = np.mean(fraction < VISIBLE_FRACTION)
    print(f"wrote {args.output}: {n_frames} frames, {n_frames / plan.tracks.fps:.2f} s, "
          f"camera {plan.camera.focal_px:.1f} px at {plan.info['camera_distance_m']:.2f} m, "
          f"{100 * hidden:.1f} % of label-frames hidden", file=sys.stderr)
    return 0
