"""Synthetic motions for the MTP tests: smooth, within joint limits, seen by a known camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recon.camera import CAMERA_FROM_UPRIGHT, Camera
from recon.kinematics import forward_kinematics, matrices_from_euler, rotvecs_from_matrices
from recon.skeleton import DOF_AXES, JOINT_INDEX, JOINTS, default_skeleton, limits_array

# A relaxed standing posture: arms down and a little forward, knees and elbows slightly bent.
BASE_EULER = {
    "l_shoulder": (0.0, -10.0, -70.0), "r_shoulder": (0.0, 10.0, 70.0),
    "l_elbow": (0.0, -25.0, 0.0), "r_elbow": (0.0, 25.0, 0.0),
    "l_knee": (10.0, 0.0, 0.0), "r_knee": (10.0, 0.0, 0.0),
    "l_hip": (-10.0, 0.0, 0.0), "r_hip": (-10.0, 0.0, 0.0),
}


@dataclass(frozen=True)
class SyntheticClip:
    """A generated motion in camera coordinates and its labels."""

    skeleton: object
    camera: Camera
    root: np.ndarray          # (F, 3)
    rotations: np.ndarray     # (F, 17, 3) rotvecs, root relative to camera axes
    positions: np.ndarray     # (F, 17, 3)
    clean_2d: np.ndarray      # (F, 17, 2)
    points_2d: np.ndarray     # (F, 17, 2), with noise
    confidence: np.ndarray    # (F, 17)
    fps: float


def make_clip(n_frames: int = 60, fps: float = 20.0, seed: int = 0, noise_px: float = 0.0,
              amplitude_deg: float = 20.0, depth: float = 3.0, height: float = 1.75,
              focal_px: float = 554.3) -> SyntheticClip:
    """Return a smooth random motion (sums of sinusoids about a standing posture)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / fps
    limits = limits_array()
    euler = np.zeros((n_frames, 17, 3))
    for j, name in enumerate(JOINTS):
        base = np.array(BASE_EULER.get(name, (0.0, 0.0, 0.0)))
        for a, axis in enumerate("xyz"):
            if axis not in DOF_AXES[name] or name == "pelvis":
                continue
            freq = rng.uniform(0.2, 0.9, 2)
            phase = rng.uniform(0, 2 * np.pi, 2)
            amp = amplitude_deg * rng.uniform(0.3, 1.0, 2) * (0.5 if name in ("waist", "chest", "neck") else 1.0)
            wave = (amp[:, None] * np.sin(2 * np.pi * freq[:, None] * t + phase[:, None])).sum(0)
            euler[:, j, a] = np.clip(base[a] + wave, limits[j, a, 0] + 1, limits[j, a, 1] - 1)
    local = matrices_from_euler(euler)
    yaw = np.radians(25.0) * np.sin(2 * np.pi * 0.15 * t + rng.uniform(0, 6))
    tilt = np.radians(5.0) * np.sin(2 * np.pi * 0.3 * t)
    upright = matrices_from_euler(np.stack([np.degrees(tilt), np.degrees(yaw), 0 * t], 1))
    local[:, 0] = CAMERA_FROM_UPRIGHT @ upright
    root = np.stack([0.3 * np.sin(2 * np.pi * 0.1 * t), 0.05 * np.sin(2 * np.pi * 0.4 * t),
                     depth + 0.4 * np.sin(2 * np.pi * 0.12 * t)], 1)
    skeleton = default_skeleton(height)
    rotations = rotvecs_from_matrices(local)
    positions = forward_kinematics(skeleton, root, rotations)
    camera = Camera.default(focal_px=focal_px)
    clean = camera.project(positions)
    noisy = clean + rng.normal(scale=noise_px, size=clean.shape) if noise_px else clean.copy()
    return SyntheticClip(skeleton, camera, root, rotations, positions, clean, noisy,
                         np.ones((n_frames, 17)), fps)


def mpjpe_mm(estimate: np.ndarray, truth: np.ndarray) -> float:
    """Return the mean joint error after root alignment per frame, mm."""
    e = estimate - estimate[:, :1]
    g = truth - truth[:, :1]
    return float(np.linalg.norm(e - g, axis=-1).mean() * 1000)


def turned_squat(turn_deg: float, n_frames: int = 40):
    """Return (camera, skeleton, positions): a squat by a subject turned from the camera."""
    depth = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n_frames) / n_frames)     # 0 -> 1 -> 0
    euler = np.zeros((n_frames, len(JOINTS), 3))
    for name, value in BASE_EULER.items():
        euler[:, JOINT_INDEX[name]] = value
    for side in ("l", "r"):
        euler[:, JOINT_INDEX[f"{side}_hip"], 0] = -10.0 - 80.0 * depth          # thighs forward
        euler[:, JOINT_INDEX[f"{side}_knee"], 0] = 10.0 + 100.0 * depth
    euler[:, JOINT_INDEX["waist"], 0] = 30.0 * depth                          # leaning forward
    local = matrices_from_euler(euler)
    local[:, 0] = CAMERA_FROM_UPRIGHT @ matrices_from_euler(np.array([0.0, turn_deg, 0.0]))
    skeleton = default_skeleton(1.75)
    root = np.stack([np.zeros(n_frames), 0.35 * depth, np.full(n_frames, 3.5)], axis=1)
    positions = forward_kinematics(skeleton, root, rotvecs_from_matrices(local))
    return Camera.default(focal_px=554.3), skeleton, positions
