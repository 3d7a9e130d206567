"""How level the BVH's world is: the standing ankles' height there, and its tilt, per clip.

    python benchmarks/world_level.py [CLIP.bvh ...] [--cameras 5:0,15:0] [--init true|auto]

For each shared mocap clip (issue 3's conditions, mtp+) and camera (``elevation:azimuth``,
degrees), the reconstruction is turned into its Y-up world as ``reconstruct`` does it
(:func:`recon.reconstruct.estimate_tilt`: on the floor the standing ankles keep to, where
they stand at least :data:`recon.reconstruct.FLOOR_SPAN_M` apart in depth; otherwise by
balance, the centre of mass over the feet) and, for comparison, levelled on the median
spine (pelvis to neck). It prints:

* the spread (5th to 95th percentile) of the standing ankles' heights in each world,
  metres, and their slope along the depth, degrees: a walker levelled on the spine climbs
  or sinks as they come nearer;
* each world's tilt against the truth's, degrees. The reconstructor's focal length is
  20 % off, so its depths are stretched and the true floor's normal and the true vertical
  no longer agree in its coordinates (4.2 and 6.0 degrees for a camera 5 degrees above);
  the tilt is measured against the mean of the two.

The last lines give the root mean square and largest tilt error of both, over all runs and
over the runs without a floor (feet that keep to one place).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from recon.evaluate import EvalConditions, first_frame_for, recon_camera, scene_from_bvh
from recon.camera import CAMERA_FROM_UPRIGHT
from recon.reconstruct import (FLOOR_SPAN_M, _pitch_about_x, _standing_span, estimate_tilt,
                               reconstruct, standing_ankles, world_from_camera)
from recon.skeleton import JOINT_INDEX

MOCAP = Path(__file__).resolve().parents[1].parent / "shared" / "mocap"
ANKLES = [JOINT_INDEX["l_ankle"], JOINT_INDEX["r_ankle"]]


def level(positions: np.ndarray, still: np.ndarray, rotation: np.ndarray) -> tuple[float, float]:
    """Return the standing ankles' height spread (m) and slope along the depth (degrees)."""
    world = positions @ rotation.T
    height, depth = world[:, ANKLES, 1][still], world[:, ANKLES, 2][still]
    if len(height) < 10:
        return float("nan"), float("nan")
    slope = np.degrees(np.arctan(np.polyfit(depth, height, 1)[0]))
    return float(np.subtract(*np.percentile(height, [95, 5]))), float(slope)


def _pitch(up: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(-up[2], -up[1])))


def true_tilt(scene, camera) -> float:
    """Return the truth's downward pitch (degrees) in the reconstructor's coordinates."""
    up = np.asarray(scene.camera.camera_from_world)[:3, 1]      # world Y in camera axes
    stretch = np.array([1.0, 1.0, camera.focal_px / scene.camera.focal_px])
    return 0.5 * (_pitch(up * stretch) + _pitch(up / stretch))  # a direction; a normal


def spine_tilt(positions: np.ndarray) -> float:
    """Return the downward pitch (degrees) that the median pelvis-to-neck direction gives."""
    spine = positions[:, JOINT_INDEX["neck"]] - positions[:, 0]
    return _pitch(np.median(spine / np.linalg.norm(spine, axis=1, keepdims=True), axis=0))


def _levelled(tilt_deg: float) -> np.ndarray:
    """Return the rotation (3, 3) from camera axes to the Y-up world of a camera this tilted."""
    return CAMERA_FROM_UPRIGHT @ _pitch_about_x(-np.radians(tilt_deg))


def _summary(name: str, errors: list[tuple[float, float]]) -> str:
    e = np.array(errors).reshape(-1, 2)
    if not len(e):
        return f"{name}: no runs"
    rms, top = np.sqrt(np.mean(e ** 2, axis=0)), np.abs(e).max(axis=0)
    return (f"{name} ({len(e)} runs): tilt off the truth's, reconstruct {rms[0]:.2f} degrees "
            f"rms, {top[0]:.1f} at most; the spine {rms[1]:.2f} rms, {top[1]:.1f} at most")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("clips", nargs="*", type=Path, help="mocap clips (default: all shared)")
    parser.add_argument("--cameras", default="5:0,15:0",
                        help="cameras as elevation:azimuth, degrees, comma separated")
    parser.add_argument("--init", default="true", choices=("true", "auto"),
                        help="the first frame: the truth's or auto-init")
    args = parser.parse_args(argv)
    clips = args.clips or sorted(MOCAP.glob("*/*.bvh"))
    print(f"{'clip':<34} {'elev':>4} {'azim':>4}  {'spine: spread m':>15} {'slope':>6} "
          f"{'tilt':>5}  {'reconstruct: spread m':>21} {'slope':>6} {'tilt':>5}  floor")
    every, no_floor = [], []
    for camera_text in args.cameras.split(","):
        elevation, azimuth = (float(v) for v in camera_text.split(":"))
        conditions = EvalConditions(elevation=elevation, azimuth=azimuth)
        for clip in clips:
            scene = scene_from_bvh(clip, conditions)
            camera = recon_camera(scene, conditions)
            first = first_frame_for(args.init, scene, camera, conditions.height)
            rec = reconstruct(scene.tracks, first_frame=first, focal_px=camera.focal_px,
                              mode="mtp+")
            positions = np.asarray(rec.positions_camera)
            still = standing_ankles(scene.tracks)
            spine = level(positions, still, _levelled(spine_tilt(positions)))
            ours = level(positions, still, world_from_camera(positions, still=still))
            truth = true_tilt(scene, camera)
            off = (np.degrees(estimate_tilt(positions, still)) - truth,
                   spine_tilt(positions) - truth)
            floor = _standing_span(positions, still) >= FLOOR_SPAN_M
            every.append(off)
            if not floor:
                no_floor.append(off)
            print(f"{scene.name:<34} {elevation:>4.0f} {azimuth:>4.0f}  {spine[0]:>15.3f} "
                  f"{spine[1]:>6.1f} {off[1]:>5.1f}  {ours[0]:>21.3f} {ours[1]:>6.1f} "
                  f"{off[0]:>5.1f}  {'yes' if floor else 'no'}")
    print(_summary("all", every))
    print(_summary("without a floor", no_floor))
    return 0


if __name__ == "__main__":
    sys.exit(main())
