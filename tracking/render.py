"""Label videos rendered from known 3D motion: the tracker's ground truth.

:func:`iter_render_frames` draws, frame by frame, a shaded human figure
(:mod:`tracking.render_body`) wearing a colour label at each of the 17 joints, in a
textured room under slowly changing light (:mod:`tracking.render_scene`), with motion
blur and sensor noise; :func:`tracking.render_video.write_video` streams the frames
into an mp4v video atomically. The camera is the pinhole model of :mod:`recon.camera`: camera coordinates
x right, y down, z forward, metres; pixels ``c + f * (x, y) / z`` from the top-left.

A label is a disc facing the camera, centred on its joint's projection and lying on
the body surface there (a band around the joint, seen from any side). Parts of it are
hidden where another part of the body is nearer the camera by more than
``occlusion_margin_m``, where a nearer label covers it, or outside the image; it counts
as visible while at least half of it shows (:data:`VISIBLE_FRACTION`).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .render_body import (ALBEDO_BGR, JOINT_SURFACE_RADIUS_M, N_JOINTS, DepthBuffer, Spheres,
                          pixel_rays, rasterize_spheres, ray_sphere_depth, spheres_for_pose)
from .render_scene import (Lighting, contact_shadow, lighting_at, render_room,
                           room_for_positions, sensor, SensorNoise, shade_room, vignette)
from .render_video import RenderCancelled

LABEL_RADIUS_M = 0.03
"""Label disc radius, metres: 5-8 px at the 2-3.3 m of a full-body shot (60-degree lens)."""
OCCLUSION_MARGIN_M = 0.04
"""A body part must be this much nearer (metres) than a label to hide it: a few cm,
so that the label's own body part, curving away under it, does not."""
VISIBLE_FRACTION = 0.5
"""A label counts as visible when at least this share of its disc is seen."""
LOCAL_REACH = 2.5
"""Body spheres within this many surface radii of a joint carry its label (see
:func:`label_depths`)."""
SUPERSAMPLE = 4
"""Label discs are anti-aliased with SUPERSAMPLE x SUPERSAMPLE samples per pixel."""


class RenderError(ValueError):
    """Rendering inputs that cannot make a video; the message says what to change."""


def check_positions_camera(positions_camera: np.ndarray) -> np.ndarray:
    """Return positions (F, 17, 3) as floats; raise :class:`RenderError` if unusable."""
    p = np.asarray(positions_camera, dtype=float)
    if p.ndim != 3 or p.shape[1:] != (N_JOINTS, 3):
        raise RenderError(f"positions_camera must have shape (F, 17, 3), got {p.shape}")
    if p.shape[0] == 0 or not np.all(np.isfinite(p)):
        raise RenderError("positions_camera must hold at least one frame of finite numbers")
    if np.any(p[..., 2] <= 0.3):
        frame = int(np.argmax((p[..., 2] <= 0.3).any(axis=1)))
        raise RenderError(f"frame {frame}: a joint is within 0.3 m of the camera plane or "
                          "behind it; move the camera back (a larger --distance)")
    return p


def _check_colours(label_colours_bgr: np.ndarray) -> np.ndarray:
    colours = np.asarray(label_colours_bgr, dtype=float)
    if colours.shape != (N_JOINTS, 3) or np.any((colours < 0) | (colours > 255)):
        raise RenderError(f"label_colours_bgr must be (17, 3) values in 0-255, "
                          f"got shape {colours.shape}")
    return colours / 255.0


def _pose_at(p: np.ndarray, time: float) -> np.ndarray:
    """Return joints (17, 3) at fractional frame ``time``, linear between frames."""
    time = min(max(time, 0.0), p.shape[0] - 1.0)
    i = min(int(np.floor(time)), p.shape[0] - 2) if p.shape[0] > 1 else 0
    s = time - i
    return p[i] if p.shape[0] == 1 else (1 - s) * p[i] + s * p[i + 1]


def project(points: np.ndarray, focal_px: float, cx: float, cy: float) -> np.ndarray:
    """Return pixels (..., 2) of camera points (..., 3); the formula of recon.camera."""
    return np.array([cx, cy]) + focal_px * points[..., :2] / points[..., 2:3]


def label_depths(positions: np.ndarray, spheres: Spheres) -> np.ndarray:
    """Return the camera z (17,) of each label: where its centre ray first meets the
    body near its joint.

    "Near" is within :data:`LOCAL_REACH` times the joint's surface radius
    (:data:`~tracking.render_body.JOINT_SURFACE_RADIUS_M`): the label lies on the
    surface of the joint's own neighbourhood, which cannot hide it, while farther
    parts of the body (even of the same limb) can.
    """
    rays = positions / np.linalg.norm(positions, axis=1, keepdims=True)
    b = rays @ spheres.centres.T
    disc = b * b - (np.sum(spheres.centres ** 2, axis=1) - spheres.radii ** 2)[None, :]
    with np.errstate(invalid="ignore"):
        z = (b - np.sqrt(disc)) * rays[:, 2:3]
    reach = LOCAL_REACH * JOINT_SURFACE_RADIUS_M[:, None]
    near = np.linalg.norm(spheres.centres[None] - positions[:, None], axis=2) < reach
    z = np.where(near & (disc > 0), z, np.inf).min(axis=1)
    own = np.array([ray_sphere_depth(r, c, rad)
                    for r, c, rad in zip(rays, positions, JOINT_SURFACE_RADIUS_M)])
    return np.minimum(z, own)


def _shade_body(image: np.ndarray, buf: DepthBuffer, light: Lighting) -> None:
    """Paint the figure's pixels of ``buf`` into ``image`` (H, W, 3) in place."""
    ys, xs = np.nonzero(buf.material >= 0)
    if ys.size == 0:
        return
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    mat = buf.material[y0:y1, x0:x1]
    normal = buf.normal[y0:y1, x0:x1]
    lambert = np.maximum(normal @ light.direction.astype(np.float32), 0.0)
    # A little rim light from behind keeps the dark side's outline readable.
    rim = np.clip(1.0 - np.abs(normal[..., 2]), 0, 1) ** 3 * 0.12
    shade = (light.ambient + light.diffuse * lambert + rim) * light.gain
    colour = ALBEDO_BGR.astype(np.float32)[np.maximum(mat, 0)] * shade[..., None]
    view = image[y0:y1, x0:x1]
    body = mat >= 0
    view[body] = colour[body]


def _disc_samples(u: float, v: float, radius: float, width: int, height: int):
    """Return the pixel window (x0, x1, y0, y1) of a disc and its sub-pixel sample
    coordinates gx (1, w, 1, S), gy (h, 1, S, 1), or None when the disc is off the image."""
    x0, x1 = max(0, int(u - radius - 1)), min(width, int(u + radius + 2))
    y0, y1 = max(0, int(v - radius - 1)), min(height, int(v + radius + 2))
    if x0 >= x1 or y0 >= y1:
        return None
    offsets = (np.arange(SUPERSAMPLE) + 0.5) / SUPERSAMPLE - 0.5
    gx = np.arange(x0, x1)[None, :, None, None] + offsets[None, None, None, :]
    gy = np.arange(y0, y1)[:, None, None, None] + offsets[None, None, :, None]
    return (x0, x1, y0, y1), gx, gy


def draw_labels(image: np.ndarray, buf: DepthBuffer, points_2d: np.ndarray,
                depths: np.ndarray, radii_px: np.ndarray, colours: np.ndarray,
                light: Lighting, margin: float) -> np.ndarray:
    """Composite anti-aliased label discs into ``image`` where the body allows; return
    the visible fraction (17,) of each disc's area.

    Labels are drawn far to near; a disc's sample counts as visible when no nearer body
    part (by more than ``margin`` m) and no nearer label's disc covers it, and it lies
    in the image.
    """
    height, width = buf.depth.shape
    shade = (light.ambient + light.diffuse * max(-light.direction[2], 0.0) + 0.1) * light.gain
    order = np.argsort(-depths)
    fraction = np.zeros(N_JOINTS)
    for rank, j in enumerate(order):
        (u, v), radius = points_2d[j], radii_px[j]
        window = _disc_samples(u, v, radius, width, height)
        if window is None:
            continue
        (x0, x1, y0, y1), gx, gy = window
        inside = (gx - u) ** 2 + (gy - v) ** 2 <= radius * radius
        uncovered = inside & (buf.depth[y0:y1, x0:x1] >= depths[j] - margin)[..., None, None]
        coverage = uncovered.mean(axis=(2, 3)).astype(np.float32)
        view = image[y0:y1, x0:x1]
        view *= 1.0 - coverage[..., None]
        view += coverage[..., None] * (colours[j] * shade).astype(np.float32)
        for k in order[rank + 1:]:
            (uk, vk), rk = points_2d[k], radii_px[k]
            if (uk - u) ** 2 + (vk - v) ** 2 < (rk + radius) ** 2:
                uncovered &= (gx - uk) ** 2 + (gy - vk) ** 2 > rk * rk
        fraction[j] = uncovered.sum() / (np.pi * radius * radius * SUPERSAMPLE ** 2)
    return np.clip(fraction, 0.0, 1.0)


MAX_SUBFRAMES = 9
BLUR_STEP_PX = 1.5


def blur_subframes(points_2d: np.ndarray, frame: int, shutter: float) -> int:
    """Return how many sub-frames (odd) draw frame ``frame``'s motion blur smoothly.

    Enough that no joint moves more than :data:`BLUR_STEP_PX` between sub-frames
    (a still pose needs one), at most :data:`MAX_SUBFRAMES`.
    """
    lo, hi = max(frame - 1, 0), min(frame + 1, len(points_2d) - 1)
    if hi == lo:
        return 1
    speed = np.linalg.norm(points_2d[hi] - points_2d[lo], axis=1).max() / (hi - lo)
    steps = int(np.ceil(speed * shutter / BLUR_STEP_PX))
    return int(min(MAX_SUBFRAMES, 2 * ((steps + 1) // 2) + 1))


def _subframe_times(frame: int, subframes: int, shutter: float) -> np.ndarray:
    if subframes <= 1:
        return np.array([float(frame)])
    return frame + shutter * (np.linspace(0.0, 1.0, subframes) - 0.5)


def _render_instant(pose: np.ndarray, background: np.ndarray, rays: np.ndarray,
                    light: Lighting, colours: np.ndarray, focal_px: float, cx: float, cy: float,
                    margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the image (H, W, 3) float of one instant's pose (17, 3) and the visible
    fraction (17,) of each label."""
    spheres = spheres_for_pose(pose)
    buf = rasterize_spheres(spheres, rays, focal_px, cx, cy)
    image = background.copy()
    _shade_body(image, buf, light)
    fraction = draw_labels(image, buf, project(pose, focal_px, cx, cy),
                           label_depths(pose, spheres), focal_px * LABEL_RADIUS_M / pose[:, 2],
                           colours, light, margin)
    return image, fraction


@dataclass(frozen=True)
class RenderedFrame:
    """One rendered frame and its truth.

    Attributes
    ----------
    frame_bgr : ndarray, shape (H, W, 3), uint8
    visible_fraction : ndarray, shape (17,), in [0, 1]: share of each label's disc that
        the camera sees (in the image, covered neither by the body nor a nearer label)
    points_2d : ndarray, shape (17, 2), pixels: each joint's projection (its label's centre)
    """

    frame_bgr: np.ndarray
    visible_fraction: np.ndarray
    points_2d: np.ndarray

    @property
    def visible(self) -> np.ndarray:
        """Boolean (17,): at least :data:`VISIBLE_FRACTION` of the label is seen."""
        return self.visible_fraction >= VISIBLE_FRACTION


def iter_rendered_frames(positions_camera: np.ndarray, focal_px: float, cx: float,
                         cy: float, label_colours_bgr: np.ndarray, width: int = 640,
                         height: int = 480, seed: int = 0, fps: float = 20.0,
                         up_camera: np.ndarray | None = None, noise_dn: float = 2.0,
                         subframes: int | None = None, shutter: float = 0.5,
                         occlusion_margin_m: float = OCCLUSION_MARGIN_M,
                         cancel: threading.Event | None = None) -> Iterator[RenderedFrame]:
    """Yield each rendered frame with the true label positions and how much of each shows.

    Parameters
    ----------
    positions_camera : ndarray, shape (F, 17, 3), metres, camera coordinates
        Joint positions in the canonical 17-joint order, x right, y down, z forward.
    focal_px, cx, cy : float
        Pinhole intrinsics in pixels (see :mod:`recon.camera`).
    label_colours_bgr : ndarray, shape (17, 3), 0-255
        Display colour of each joint's label (a marker set's BGR).
    width, height : int
        Image size in pixels.
    seed : int
        Seeds the sensor noise and the lighting's phase: same seed, same video.
    fps : float
        Frame rate: the lighting drifts over seconds, not frames.
    up_camera : ndarray, shape (3,), optional
        The world's up direction in camera coordinates (for the floor); estimated
        from the pose when not given.
    noise_dn : float
        Sensor noise, standard deviation in 8-bit steps at mid-grey.
    subframes, shutter : int or None, float
        Motion blur: the frame averages ``subframes`` renders (odd) spread over
        ``shutter`` of the frame interval, centred on the frame's instant; None
        chooses per frame from the joints' speed (:func:`blur_subframes`).
    occlusion_margin_m : float
        How much nearer (metres) another body part must be to hide a label.
    cancel : threading.Event, optional
        Set it to stop; the generator then raises :class:`RenderCancelled`.

    Yields
    ------
    RenderedFrame
    """
    p = check_positions_camera(positions_camera)
    colours = _check_colours(label_colours_bgr)
    if not (focal_px > 0 and width > 0 and height > 0):
        raise RenderError(f"focal_px, width and height must be positive, got {focal_px}, "
                          f"{width}, {height}")
    if subframes is not None and (subframes < 1 or subframes % 2 == 0):
        raise RenderError(f"subframes must be odd (1, 3, 5...) so that one falls on the "
                          f"frame's instant, got {subframes}")
    rng = np.random.default_rng(seed)
    light_phase = float(rng.uniform(0, 2 * np.pi))
    rays = pixel_rays(focal_px, cx, cy, width, height)
    room = room_for_positions(p, up_camera)
    room_image = render_room(room, rays)
    falloff = vignette(height, width)[..., None]
    noise = SensorNoise(height, width, rng)
    points_all = project(p, focal_px, cx, cy)
    for frame in range(p.shape[0]):
        if cancel is not None and cancel.is_set():
            raise RenderCancelled(f"rendering stopped at frame {frame} of {p.shape[0]}")
        light = lighting_at(frame / fps, room.up, light_phase)
        background = shade_room(room_image, light,
                                contact_shadow(room_image.floor_points, room, p[frame]))
        n_sub = subframes if subframes is not None else blur_subframes(points_all, frame, shutter)
        total = np.zeros((height, width, 3), np.float32)
        for k, time in enumerate(_subframe_times(frame, n_sub, shutter)):
            image, instant_fraction = _render_instant(
                _pose_at(p, time), background, rays, light, colours, focal_px, cx, cy,
                occlusion_margin_m)
            total += image
            if k == n_sub // 2:
                # The middle of an odd number of sub-frames is the frame's instant.
                fraction = instant_fraction
        yield RenderedFrame(sensor(total / n_sub * falloff, noise, noise_dn), fraction,
                            points_all[frame])


def iter_render_frames(positions_camera: np.ndarray, focal_px: float, cx: float, cy: float,
                       label_colours_bgr: np.ndarray, width: int = 640, height: int = 480,
                       seed: int = 0, **options,
                       ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Yield ``(frame_bgr, visible, points_2d)`` for each frame: :func:`iter_rendered_frames`
    as plain arrays (same parameters).

    Yields
    ------
    frame_bgr : ndarray, shape (height, width, 3), uint8
    visible : ndarray, shape (17,), bool: at least half the label's disc is in the image
        and covered neither by the body nor by a nearer label
    points_2d : ndarray, shape (17, 2), pixels: each joint's projection (its label's
        centre), for hidden labels too
    """
    for rendered in iter_rendered_frames(positions_camera, focal_px, cx, cy, label_colours_bgr,
                                         width, height, seed, **options):
        yield rendered.frame_bgr, rendered.visible, rendered.points_2d
