"""Synthetic label videos with known answers: coloured discs over a textured background.

For tests and benchmarks of the tracker (the human-figure renderer is
:mod:`tracking.render`). Discs are drawn anti-aliased at sub-pixel positions, over a grey
texture with a faint tint, with a slow change of lighting and sensor noise, then written
with a lossy codec, so that the tracker meets what it meets in a real video.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

_SHIFT = 4  # fixed-point bits for sub-pixel drawing with cv2.circle


def textured_background(size: tuple[int, int] = (640, 480), seed: int = 0) -> np.ndarray:
    """Return a (H, W, 3) uint8 BGR background: a natural grey texture, faintly tinted."""
    from skimage import data

    width, height = size
    grey = cv2.resize(data.brick(), (width, height), interpolation=cv2.INTER_LINEAR)
    rng = np.random.default_rng(seed)
    tint = 0.9 + 0.2 * rng.random(3)  # low saturation: far below the labels' S >= 100
    image = grey[..., None].astype(np.float32) * tint * 0.8 + 25
    return np.clip(image, 0, 255).astype(np.uint8)


def draw_discs(background: np.ndarray, centres: np.ndarray, colours_bgr: np.ndarray,
               radius: float, visible: np.ndarray | None = None) -> np.ndarray:
    """Return a copy of ``background`` with anti-aliased discs drawn at ``centres``.

    Parameters
    ----------
    background : ndarray, shape (H, W, 3), uint8 BGR
    centres : ndarray, shape (K, 2), pixels, x right, y down
    colours_bgr : ndarray, shape (K, 3), 0-255
    radius : float, pixels (one for all, or shape (K,))
    visible : ndarray, shape (K,), bool; hidden discs are not drawn
    """
    image = background.copy()
    radii = np.broadcast_to(np.asarray(radius, float), (len(centres),))
    for k, (centre, colour) in enumerate(zip(centres, colours_bgr)):
        if visible is not None and not visible[k]:
            continue
        fixed = tuple(int(round(c * (1 << _SHIFT))) for c in centre)
        cv2.circle(image, fixed, int(round(radii[k] * (1 << _SHIFT))),
                   tuple(int(c) for c in colour), -1, cv2.LINE_AA, _SHIFT)
    return image


def write_disc_video(path: str | os.PathLike, centres: np.ndarray, colours_bgr: np.ndarray,
                     radius: float = 6.0, visible: np.ndarray | None = None, fps: float = 20.0,
                     size: tuple[int, int] = (640, 480), fourcc: str = "mp4v",
                     noise: float = 2.0, seed: int = 0) -> None:
    """Write a video of discs moving along ``centres``.

    Parameters
    ----------
    path : output file (``.mp4`` for 'mp4v', ``.avi`` for 'MJPG')
    centres : ndarray, shape (F, K, 2), pixels: disc k's centre in frame f
    colours_bgr : ndarray, shape (K, 3)
    radius : pixels
    visible : ndarray, shape (F, K), bool; None draws every disc in every frame
    noise : standard deviation of the sensor noise, grey levels
    """
    rng = np.random.default_rng(seed)
    background = textured_background(size, seed)
    writer = cv2.VideoWriter(os.fspath(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
    if not writer.isOpened():
        raise OSError(f"cannot write video {path} with codec {fourcc}")
    try:
        n_frames = len(centres)
        for f in range(n_frames):
            frame = draw_discs(background, centres[f], colours_bgr, radius,
                               None if visible is None else visible[f])
            light = 1.0 - 0.2 * f / max(1, n_frames - 1)  # light dims by a fifth over the clip
            noisy = frame * np.float32(light) + rng.normal(0, noise, frame.shape).astype(np.float32)
            writer.write(np.clip(noisy, 0, 255).astype(np.uint8))
    finally:
        writer.release()


# Bone of each canonical joint: (parent, length as a share of height, rest angle in
# degrees from straight down, swing amplitude in degrees). Image x right, y down; the
# subject faces the camera, so the subject's left is on the image's right.
_FIGURE = {
    "pelvis": (None, 0.0, 0, 0),
    "waist": ("pelvis", 0.060, 180, 0), "chest": ("waist", 0.100, 180, 4),
    "neck": ("chest", 0.100, 180, 4), "head": ("neck", 0.110, 180, 6),
    "l_shoulder": ("neck", 0.130, 90, 0), "l_elbow": ("l_shoulder", 0.186, 20, 35),
    "l_wrist": ("l_elbow", 0.146, 10, 45),
    "r_shoulder": ("neck", 0.130, -90, 0), "r_elbow": ("r_shoulder", 0.186, -20, 35),
    "r_wrist": ("r_elbow", 0.146, -10, 45),
    "l_hip": ("pelvis", 0.058, 70, 0), "l_knee": ("l_hip", 0.245, 0, 25),
    "l_ankle": ("l_knee", 0.246, 0, 30),
    "r_hip": ("pelvis", 0.058, -70, 0), "r_knee": ("r_hip", 0.245, 0, 25),
    "r_ankle": ("r_knee", 0.246, 0, 30),
}


def figure_positions(joints: tuple[str, ...], n_frames: int, height_px: float = 300.0,
                     seed: int = 0, travel_px: float = 80.0) -> np.ndarray:
    """Return (F, J, 2) pixel positions of a walking-like 2D stick figure.

    The pelvis sways sideways by ``travel_px`` and bobs; arms and legs swing in
    opposition with random phases and rates (seeded). Joints not in the canonical set
    are placed at the pelvis.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)[:, None]
    rate = rng.uniform(0.15, 0.3)
    pelvis = np.concatenate([320 + travel_px * np.sin(0.05 * t),
                             250 + 6 * np.sin(2 * rate * t)], axis=1)
    positions = {"pelvis": pelvis}
    for name, (parent, share, rest, swing) in _FIGURE.items():
        if parent is None:
            continue
        sign = -1 if name.startswith("r_") else 1
        phase = rng.uniform(0, 0.5) + (np.pi if name.startswith("r_") else 0)
        angle = np.radians(rest + sign * swing * np.sin(rate * t + phase))
        direction = np.concatenate([np.sin(angle), np.cos(angle)], axis=1)
        positions[name] = positions[parent] + share * height_px * direction
    return np.stack([positions.get(name, pelvis) for name in joints], axis=1)
