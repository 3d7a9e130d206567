"""Stand-ins for the GUI tests: a small video, tracks and motion with known answers, a fake pipeline."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import cv2
import numpy as np

from app.gui.pipeline import Pipeline, Progress
from app.gui.results import ReviewData
from app.gui.posing import Pose, default_pose
from recon.camera import Camera
from recon.motion import Motion
from recon.skeleton import JOINTS, default_skeleton
from recon.tracks import Tracks, write_tracks

N_FRAMES = 12


def write_video(path: Path, n_frames: int = N_FRAMES, seed: int = 0) -> Path:
    """Write a 640x480 mp4v video whose frame k has a red disc at x = 100 + 10 k."""
    rng = np.random.default_rng(seed)
    background = rng.integers(60, 110, (480, 640, 3)).astype(np.uint8)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 20, (640, 480))
    for k in range(n_frames):
        frame = background.copy()
        cv2.circle(frame, (100 + 10 * k, 240), 10, (0, 0, 255), -1)
        writer.write(frame)
    writer.release()
    return path


def generated_motion(n_frames: int = N_FRAMES, seed: int = 0) -> Motion:
    """Return a smooth motion of the default skeleton: arms swinging, walking along +X."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / 20.0
    rot = np.zeros((n_frames, len(JOINTS), 3))
    rot[:, JOINTS.index("l_shoulder"), 2] = -0.6 + 0.3 * np.sin(2 * t + rng.uniform(0, 1))
    rot[:, JOINTS.index("r_shoulder"), 2] = 0.6 - 0.3 * np.sin(2 * t)
    rot[:, JOINTS.index("l_knee"), 0] = 0.4 + 0.3 * np.sin(3 * t)
    root = np.stack([0.5 * t, np.full(n_frames, 0.98), np.zeros(n_frames)], axis=1)
    return Motion(default_skeleton(1.75), root, rot, 20.0)


def tracks_of_pose(pose: Pose, camera: Camera, n_frames: int = N_FRAMES) -> Tracks:
    """Return tracks that show ``pose`` in every frame."""
    points = np.repeat(pose.projected(camera)[None], n_frames, axis=0)
    return Tracks(points, np.ones((n_frames, len(JOINTS))), camera.width, camera.height, 20.0)


def review_of(motion: Motion, camera: Camera) -> ReviewData:
    """Return a reconstruction 'result' made of ``motion`` placed 4 m in front of ``camera``."""
    world = motion.positions()
    cam = world * [1, -1, -1] + [0, 0.98, 4.0]
    residual = np.abs(np.sin(np.arange(motion.n_frames)))[:, None] * np.ones((1, 17))
    ok = np.ones(motion.n_frames, dtype=bool)
    ok[3] = False
    flagged = np.zeros(motion.n_frames, dtype=bool)
    flagged[7] = True
    turned = np.zeros(motion.n_frames, dtype=bool)
    turned[5:9] = True
    twisted = np.zeros(motion.n_frames, dtype=bool)
    twisted[9:11] = True
    return ReviewData(motion, cam, residual, residual.sum(axis=1), ok, flagged, turned, twisted)


class FakePipeline(Pipeline):
    """The pipeline with every step replaced by a quick stand-in with a known result."""

    def __init__(self, step_delay: float = 0.0):
        self.step_delay = step_delay
        self.calls: list[str] = []
        self.camera = Camera.default()

    def label_colours(self, markers_path):
        return np.tile([255.0, 0.0, 0.0], (17, 1))

    def calibrate(self, video_path, frame_index, points, out_path):
        self.calls.append("calibrate")
        Path(out_path).write_text(json.dumps({"frame": frame_index, "points": points}))
        return str(out_path), ["labels 'red'/'orange' were narrowed to meet halfway"]

    def track_job(self, video_path, markers_path, out_path, max_gap=10, start=0, stop=None):
        def job(cancel: threading.Event):
            self.calls.append("track")
            self.track_start, self.track_stop = start, stop
            for k in range(N_FRAMES):
                if cancel.is_set():
                    return None
                threading.Event().wait(self.step_delay)
                yield Progress(k + 1, N_FRAMES, f"frame {k}")
            write_tracks(out_path, tracks_of_pose(default_pose(), self.camera))
            return str(out_path)
        return job

    def auto_pose_job(self, tracks, camera, height):
        self.calls.append("auto_pose")

        def job(cancel):
            yield Progress(1, 1, "solved")
            return (default_pose(height).with_angles(JOINTS.index("l_elbow"), [0, -45, 0]),
                    ("l_arm",))
        return job

    def pose_from_3d(self, path, points_2d_frame0, camera):
        self.calls.append("pose_from_3d")
        return default_pose(1.6)

    def write_pose_file(self, path, pose):
        self.calls.append("write_pose_file")
        Path(path).write_text(json.dumps(pose.to_dict()))
        return str(path)

    def reconstruct_job(self, tracks_path, pose, focal_px, mode, out_path, report_path,
                        height_guessed=False, solved=False, **options):
        def job(cancel: threading.Event):
            self.calls.append("reconstruct")
            self.options = dict(options, mode=mode, focal_px=focal_px,
                                height_guessed=height_guessed, solved=solved)
            for k in range(N_FRAMES):
                if cancel.is_set():
                    return None
                threading.Event().wait(self.step_delay)
                yield Progress(k + 1, N_FRAMES)
            review = review_of(generated_motion(), self.camera)
            review.save(out_path)
            Path(report_path).write_text("{}")
            return review
        return job

    def bvh_name_presets(self):
        return ("conventional", "monocap")

    def export_bvh(self, path, motion, units, names):
        self.calls.append(f"export {units} {names}")
        Path(path).write_text(f"HIERARCHY {motion.n_frames} {units} {names}\n")
        return str(path)
