"""Pinhole camera with perspective projection.

Conventions, written once here:

* **Camera coordinates**: metres, x right, y down, z forward (along the optical axis).
* **Pixels**: origin at the top-left corner of the image, x right, y down; the centre
  of the top-left pixel is (0, 0).
* ``camera_from_world`` is a 4x4 rigid transform taking world points (Y up, see
  :mod:`recon.skeleton`) to camera coordinates.
* An uncalibrated 640x480 video gets the principal point at the image centre and a
  focal length from a horizontal field of view of 60 degrees (554.3 px);
  ``--focal-px`` overrides it everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

DEFAULT_WIDTH = 640
DEFAULT_HEIGHT = 480
DEFAULT_HFOV_DEG = 60.0


def focal_from_fov(width: int = DEFAULT_WIDTH, hfov_deg: float = DEFAULT_HFOV_DEG) -> float:
    """Return the focal length in pixels for an image ``width`` px wide and a horizontal FOV."""
    if not 1.0 < hfov_deg < 179.0:
        raise ValueError(f"horizontal field of view must be in (1, 179) degrees, got {hfov_deg}")
    return (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)


@dataclass(frozen=True)
class Camera:
    """Intrinsics and pose of a pinhole camera.

    Attributes
    ----------
    focal_px : float
        Focal length in pixels (square pixels).
    width, height : int
        Image size in pixels.
    cx, cy : float
        Principal point in pixels.
    camera_from_world : ndarray, shape (4, 4)
        Rigid transform from world to camera coordinates.
    """

    focal_px: float
    width: int = DEFAULT_WIDTH
    height: int = DEFAULT_HEIGHT
    cx: float = float("nan")
    cy: float = float("nan")
    camera_from_world: np.ndarray = field(default_factory=lambda: np.eye(4), repr=False)

    def __post_init__(self) -> None:
        if not (self.focal_px > 0 and math.isfinite(self.focal_px)):
            raise ValueError(f"focal length must be a positive number of pixels, got {self.focal_px}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if math.isnan(self.cx):
            object.__setattr__(self, "cx", (self.width - 1) / 2.0)
        if math.isnan(self.cy):
            object.__setattr__(self, "cy", (self.height - 1) / 2.0)
        m = np.array(self.camera_from_world, dtype=float)
        if m.shape != (4, 4):
            raise ValueError(f"camera_from_world must be 4x4, got {m.shape}")
        m.setflags(write=False)
        object.__setattr__(self, "camera_from_world", m)

    @classmethod
    def default(cls, width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
                focal_px: float | None = None) -> "Camera":
        """Return the camera assumed for an uncalibrated video (pose: identity)."""
        f = focal_from_fov(width) if focal_px is None else float(focal_px)
        return cls(focal_px=f, width=width, height=height)

    def to_dict(self) -> dict:
        """Return the camera as JSON-ready data (the truth file's ``camera`` key)."""
        return {"focal_px": self.focal_px, "width": self.width, "height": self.height,
                "cx": self.cx, "cy": self.cy,
                "camera_from_world": self.camera_from_world.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> "Camera":
        """Return a camera from :meth:`to_dict` data."""
        return cls(focal_px=float(data["focal_px"]), width=int(data["width"]),
                   height=int(data["height"]), cx=float(data["cx"]), cy=float(data["cy"]),
                   camera_from_world=np.array(data.get("camera_from_world", np.eye(4))))

    def project(self, points_camera: np.ndarray) -> np.ndarray:
        """Return pixel coordinates (..., 2) of camera-coordinate points (..., 3), metres."""
        return project_points(points_camera, self.focal_px, self.cx, self.cy)

    def camera_points_from_world(self, points_world: np.ndarray) -> np.ndarray:
        """Return points (..., 3) in camera coordinates from world points (..., 3)."""
        return transform_points(self.camera_from_world, points_world)


def project_points(points_camera: np.ndarray, focal_px: float, cx: float, cy: float) -> np.ndarray:
    """Return pixels (..., 2) of points (..., 3) in camera coordinates (metres, z > 0 in front)."""
    p = np.asarray(points_camera, dtype=float)
    z = p[..., 2:3]
    return np.array([cx, cy]) + focal_px * p[..., :2] / z


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Return ``matrix`` (4, 4) applied to points (..., 3)."""
    m = np.asarray(matrix, dtype=float)
    return np.asarray(points, dtype=float) @ m[:3, :3].T + m[:3, 3]


def look_at(target: np.ndarray, distance: float, azimuth_deg: float = 0.0,
            elevation_deg: float = 0.0) -> np.ndarray:
    """Return ``camera_from_world`` (4, 4) for a camera aimed at ``target``.

    The camera sits ``distance`` metres from ``target`` (world, Y up). Azimuth 0 puts
    it on the +Z side, in front of a subject who faces +Z; positive azimuth moves it
    towards +X (the subject's left), positive elevation raises it. The image stays
    upright (no roll).
    """
    if distance <= 0:
        raise ValueError(f"camera distance must be positive, got {distance}")
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    offset = distance * np.array([math.cos(el) * math.sin(az), math.sin(el),
                                  math.cos(el) * math.cos(az)])
    centre = np.asarray(target, dtype=float) + offset
    forward = -offset / distance
    right = np.cross(forward, [0.0, 1.0, 0.0])
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("camera elevation of +-90 degrees leaves 'up' undefined; use less")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rot = np.stack([right, down, forward])
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = -rot @ centre
    return m


CAMERA_FROM_UPRIGHT = np.diag([1.0, -1.0, -1.0])
"""Rotation from a Y-up world with the camera looking along -Z to camera coordinates
(its own inverse): used when the camera pose is unknown and assumed level."""
