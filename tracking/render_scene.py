"""The room behind the rendered figure, its lighting, and the camera's imperfections.

A static camera looks into a room: a textured floor and a textured back wall (the
grey textures bundled with scikit-image, tinted to low saturation so that nothing in
the room looks like a colour label), lit by a light that drifts slowly over the clip.
The figure casts a soft contact shadow on the floor. The sensor adds lens blur and
noise. Camera coordinates as in :mod:`recon.camera` (x right, y down, z forward).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import skimage.data

# Tints (BGR, 0-1) keep the room at HSV saturation of about 25-45 of 255.
WALL_TINT_BGR = np.array([0.80, 0.86, 0.92])
FLOOR_TINT_BGR = np.array([0.78, 0.80, 0.82])
WALL_TILE_M = 3.2     # the mirrored brick texture's 1024 px span this many metres of wall
FLOOR_TILE_M = 2.4    # the mirrored gravel texture's 1024 px span this many metres


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-9)


@dataclass(frozen=True)
class Room:
    """The room seen by a static camera.

    Attributes
    ----------
    up : ndarray, shape (3,), unit vector, camera coordinates: the room's up
    floor_height : float, metres: the floor is the plane ``x . up = floor_height``
    wall_normal : ndarray, shape (3,): horizontal unit vector pointing away from the camera
    wall_distance : float, metres: the back wall is the plane ``x . wall_normal = wall_distance``
    """

    up: np.ndarray
    floor_height: float
    wall_normal: np.ndarray
    wall_distance: float


def room_for_positions(positions_camera: np.ndarray, up: np.ndarray | None = None,
                       wall_behind_m: float = 2.5) -> Room:
    """Return a room whose floor meets the lowest ankles and whose wall stands behind.

    Parameters
    ----------
    positions_camera : ndarray, shape (F, 17, 3), metres, camera coordinates
    up : ndarray, shape (3,), optional
        The world's up direction in camera coordinates; estimated from the median
        pelvis-to-neck direction when not given.
    wall_behind_m : float
        Distance of the back wall behind the subject's farthest position, metres.
    """
    p = np.asarray(positions_camera, dtype=float)
    if up is None:
        up = np.median(p[:, 3] - p[:, 0], axis=0)
    up = _unit(np.asarray(up, dtype=float))
    ankles = p[:, [13, 16]] @ up
    # The ankle joint sits about 7 cm above the sole.
    floor = float(np.percentile(ankles, 2)) - 0.07
    forward = np.array([0.0, 0.0, 1.0])
    wall_normal = _unit(forward - (forward @ up) * up)
    wall = float((p.reshape(-1, 3) @ wall_normal).max()) + wall_behind_m
    return Room(up, floor, wall_normal, wall)


def _texture(name: str, tint_bgr: np.ndarray) -> np.ndarray:
    """Return a bundled grey texture, mirrored to (1024, 1024, 3) float32, tinted."""
    grey = getattr(skimage.data, name)().astype(np.float32) / 255.0
    if name == "brick":
        grey = np.rot90(grey)  # skimage's bricks run vertically; a wall's run across
    # Mirrored tiles wrap without seams.
    grey = np.block([[grey, grey[:, ::-1]], [grey[::-1], grey[::-1, ::-1]]])
    grey = 0.55 + 0.5 * (grey - grey.mean())
    # Softened: the camera's depth of field, and fewer bits for the codec's key frames.
    grey = cv2.GaussianBlur(grey, (0, 0), 1.6)
    return np.clip(grey[..., None] * tint_bgr[None, None, :], 0, 1).astype(np.float32)


@dataclass(frozen=True)
class RoomImage:
    """The unlit room as the camera sees it: albedo (H, W, 3) BGR 0-1 float32, the
    floor points (H, W, 3) camera coordinates (NaN off the floor) for shadows."""

    albedo: np.ndarray
    floor_points: np.ndarray


def render_room(room: Room, rays: np.ndarray, wall_texture: str = "brick",
                floor_texture: str = "gravel") -> RoomImage:
    """Return the room image seen along ``rays`` (H, W, 3) unit directions."""
    up, n = room.up, room.wall_normal
    side = _unit(np.cross(up, n))
    d_up = rays @ up.astype(np.float32)
    d_n = rays @ n.astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(d_up < -1e-6, room.floor_height / d_up, np.inf)
        t_wall = np.where(d_n > 1e-6, room.wall_distance / d_n, np.inf)
    on_floor = t_floor < t_wall
    t = np.minimum(t_floor, t_wall)
    t = np.where(np.isfinite(t), t, 1e3)
    points = rays * t[..., None]
    u_side = points @ side.astype(np.float32)
    wall_img = _sample(_texture(wall_texture, WALL_TINT_BGR), u_side / WALL_TILE_M,
                       -(points @ up.astype(np.float32)) / WALL_TILE_M)
    floor_img = _sample(_texture(floor_texture, FLOOR_TINT_BGR), u_side / FLOOR_TILE_M,
                        (points @ n.astype(np.float32)) / FLOOR_TILE_M)
    albedo = np.where(on_floor[..., None], floor_img, wall_img)
    # Skirting: a darker band where the wall meets the floor.
    height = points @ up.astype(np.float32) - room.floor_height
    skirting = (~on_floor) & (height < 0.12)
    albedo[skirting] *= 0.55
    floor_points = np.where(on_floor[..., None], points, np.nan)
    return RoomImage(albedo.astype(np.float32), floor_points.astype(np.float32))


def _sample(texture: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Return ``texture`` sampled at texture coordinates (tiles, wrapping)."""
    size = texture.shape[0]
    map_x = np.mod(u * size, size).astype(np.float32)
    map_y = np.mod(v * size, size).astype(np.float32)
    return cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


def contact_shadow(floor_points: np.ndarray, room: Room, joints: np.ndarray,
                   step: int = 4) -> np.ndarray:
    """Return a multiplicative shadow (H, W) in (0, 1] cast by joints (17, 3) on the floor.

    Each joint darkens the floor below it in a soft disc that fades with its height,
    computed on a grid ``step`` pixels apart and scaled up: shadows are soft anyway.
    """
    coarse = floor_points[::step, ::step]
    heights = joints @ room.up - room.floor_height
    feet = joints - heights[:, None] * room.up[None, :]
    darkness = np.zeros(coarse.shape[:2], np.float32)
    for foot, h in zip(feet, heights):
        sigma = 0.12 + 0.25 * max(h, 0.0)
        weight = 0.10 * np.exp(-max(h, 0.0) / 0.6)
        dist2 = np.sum((coarse - foot.astype(np.float32)) ** 2, axis=-1)
        darkness += weight * np.exp(-dist2 / (2 * sigma * sigma))
    darkness = np.nan_to_num(np.minimum(darkness, 0.55), nan=0.0)
    h, w = floor_points.shape[:2]
    full = cv2.resize(darkness, (w, h), interpolation=cv2.INTER_LINEAR)
    return 1.0 - full


@dataclass(frozen=True)
class Lighting:
    """Lighting at one instant: unit direction (3,) towards the light, camera coordinates;
    ambient and diffuse strengths; an overall exposure gain."""

    direction: np.ndarray
    ambient: float
    diffuse: float
    gain: float


GAIN_PERIOD_S = 11.0
SWING_PERIOD_S = 17.0


def lighting_at(time_s: float, up: np.ndarray, phase: float = 0.0) -> Lighting:
    """Return the lighting ``time_s`` seconds into the clip.

    The light sits above and to one side of the camera and swings slowly (about 40
    degrees over 17 s) while the exposure drifts by about +-12 % over 11 s: a cloud
    passing a window. ``phase`` (radians) shifts both cycles.
    """
    angle = np.radians(-35.0 + 40.0 * np.sin(2 * np.pi * time_s / SWING_PERIOD_S + phase))
    side = _unit(np.cross(up, [0.0, 0.0, 1.0]))
    towards_camera = np.array([0.0, 0.0, -1.0])
    direction = _unit(0.8 * up + np.cos(angle) * towards_camera + np.sin(angle) * side)
    gain = 1.0 + 0.12 * np.sin(2 * np.pi * time_s / GAIN_PERIOD_S + phase)
    return Lighting(direction, 0.45, 0.65, float(gain))


def shade_room(room_image: RoomImage, lighting: Lighting, shadow: np.ndarray) -> np.ndarray:
    """Return the lit room (H, W, 3) BGR float32 0-1."""
    return room_image.albedo * (shadow * (lighting.ambient + 0.5 * lighting.diffuse)
                                * lighting.gain)[..., None]


def vignette(height: int, width: int, strength: float = 0.18) -> np.ndarray:
    """Return a radial fall-off (H, W) float32, 1 in the centre, 1 - strength at the corners."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    r2 = ((u - width / 2) / (width / 2)) ** 2 + ((v - height / 2) / (height / 2)) ** 2
    return (1.0 - strength * r2 / 2.0).astype(np.float32)


class SensorNoise:
    """Sensor noise drawn from a seeded bank, shifted at random each frame.

    Drawing 0.9 million normal numbers per frame costs more than the rest of the
    sensor model; a bank a little larger than the frame, cropped at a random offset,
    is as random to the eye and to a tracker.
    """

    def __init__(self, height: int, width: int, rng: np.random.Generator, margin: int = 64):
        self._bank = rng.standard_normal((height + margin, width + margin, 3), dtype=np.float32)
        self._rng = rng
        self._shape = (height, width)

    def sample(self) -> np.ndarray:
        """Return unit normal noise (H, W, 3) float32."""
        h, w = self._shape
        oy = int(self._rng.integers(0, self._bank.shape[0] - h + 1))
        ox = int(self._rng.integers(0, self._bank.shape[1] - w + 1))
        flip = self._rng.integers(0, 2)
        noise = self._bank[oy:oy + h, ox:ox + w]
        return -noise if flip else noise


def sensor(image: np.ndarray, noise: SensorNoise, noise_dn: float) -> np.ndarray:
    """Return ``image`` (H, W, 3) float 0-1 as a camera records it: lens blur, noise, uint8."""
    blurred = cv2.GaussianBlur(image, (0, 0), 0.7)
    # Shot noise grows with brightness; read noise sets a floor.
    sigma = np.sqrt(0.35 + blurred) * np.float32(noise_dn)
    noisy = blurred * np.float32(255.0) + sigma * noise.sample() + np.float32(0.5)
    return np.clip(noisy, 0, 255).astype(np.uint8)
