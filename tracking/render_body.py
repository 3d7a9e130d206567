"""A shaded human figure for the label-video renderer, built from spheres and z-buffered.

The figure is a set of tapered capsules (limbs, torso blocks, neck) and an elongated
head, each swept as a row of spheres whose radius changes linearly along the capsule.
Spheres are ray-traced exactly through the pinhole model of :mod:`recon.camera`
(camera coordinates x right, y down, z forward, metres; pixel centres at integer
coordinates from the top-left) into a per-pixel depth buffer, so depth order is right
wherever limbs cross. Spacing the spheres 0.4 radius apart keeps the scallops of the
swept outline to 2 % of the radius (about 1 mm).

Joint order is the canonical 17-joint order (pelvis, waist, chest, neck, head,
l_shoulder, l_elbow, l_wrist, r_shoulder, r_elbow, r_wrist, l_hip, l_knee, l_ankle,
r_hip, r_knee, r_ankle); this module takes plain arrays and does not import recon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_JOINTS = 17
(PELVIS, WAIST, CHEST, NECK, HEAD, L_SHOULDER, L_ELBOW, L_WRIST, R_SHOULDER, R_ELBOW,
 R_WRIST, L_HIP, L_KNEE, L_ANKLE, R_HIP, R_KNEE, R_ANKLE) = range(N_JOINTS)

# Materials: index into ALBEDO_BGR. Clothing and skin are kept at low saturation
# (HSV S <= ~55 of 255) so that no body pixel can pass for a colour label.
SHIRT, TROUSERS, SKIN, SHOES, HAIR = range(5)
ALBEDO_BGR = np.array([
    [172, 178, 182],   # shirt: light warm grey
    [96, 92, 88],      # trousers: dark grey, faintly blue
    [160, 176, 198],   # skin: low-saturation beige
    [60, 62, 66],      # shoes
    [58, 64, 72],      # hair: dark brown-grey
], dtype=float) / 255.0

NEAR_M = 0.05
"""Spheres closer to the camera plane than this (metres) are not drawn."""


@dataclass(frozen=True)
class Spheres:
    """Spheres of one frame of the figure.

    Attributes
    ----------
    centres : ndarray, shape (S, 3), metres, camera coordinates
    radii : ndarray, shape (S,), metres
    materials : ndarray, shape (S,), int, index into :data:`ALBEDO_BGR`
    axis_starts, axis_ends : ndarray, shape (S, 3), metres
        The axis of the capsule each sphere belongs to, for smooth normals.
    """

    centres: np.ndarray
    radii: np.ndarray
    materials: np.ndarray
    axis_starts: np.ndarray
    axis_ends: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-9)


def _body_frame(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the body's up and forward unit vectors (3,) from joints (17, 3)."""
    up = _unit(p[NECK] - p[PELVIS])
    left = p[L_HIP] - p[R_HIP] + p[L_SHOULDER] - p[R_SHOULDER]
    # The subject faces +Z with left = +X and up = +Y, so forward = left x up.
    return up, _unit(np.cross(left, up))


Capsule = tuple[np.ndarray, np.ndarray, float, float, int]
"""A tapered capsule: start (3,), end (3,), radius at the start, at the end (metres), material."""


def capsules_for_pose(p: np.ndarray) -> list[Capsule]:
    """Return the figure's capsules for one pose.

    Parameters
    ----------
    p : ndarray, shape (17, 3), metres
        Joint positions in camera coordinates. Radii are fixed in metres (a figure
        about 1.7 m tall); they do not scale with the skeleton.
    """
    up, forward = _body_frame(p)
    return _torso_capsules(p) + _head_capsules(p, forward) + _limb_capsules(p, forward)


def _torso_capsules(p: np.ndarray) -> list[Capsule]:
    """Hip block, belly, chest, shoulder girdle and flanks."""
    shoulder_mid = {s: 0.55 * p[s] + 0.45 * p[CHEST] for s in (L_SHOULDER, R_SHOULDER)}
    belt = 0.5 * (p[PELVIS] + p[WAIST])
    caps = [
        (p[L_HIP], p[R_HIP], 0.105, 0.105, TROUSERS),
        # Trousers up to a belt line between pelvis and waist, the shirt above.
        (p[PELVIS], belt, 0.115, 0.112, TROUSERS),
        (belt, p[WAIST], 0.113, 0.11, SHIRT),
        (p[WAIST], p[CHEST], 0.11, 0.12, SHIRT),
        (p[CHEST], 0.5 * (p[CHEST] + p[NECK]), 0.12, 0.11, SHIRT),
        (shoulder_mid[L_SHOULDER], shoulder_mid[R_SHOULDER], 0.095, 0.095, SHIRT),
    ]
    for shoulder, hip in ((L_SHOULDER, L_HIP), (R_SHOULDER, R_HIP)):
        caps += [(shoulder_mid[shoulder], 0.3 * p[hip] + 0.7 * p[WAIST], 0.085, 0.09, SHIRT),
                 (shoulder_mid[shoulder], p[shoulder], 0.08, 0.058, SHIRT)]
    return caps


def _head_capsules(p: np.ndarray, forward: np.ndarray) -> list[Capsule]:
    """Neck, head (a spheroid-like capsule along the neck-head axis) and hair."""
    axis = _unit(p[HEAD] - p[NECK])
    length = float(np.linalg.norm(p[HEAD] - p[NECK]))
    return [
        (p[NECK] - 0.1 * length * axis, p[NECK] + 0.45 * length * axis, 0.055, 0.05, SKIN),
        (p[HEAD] - 0.1 * length * axis, p[HEAD] + 0.25 * length * axis, 0.095, 0.09, SKIN),
        # Hair: a cap over the back and top of the head, a hairline from the front.
        (p[HEAD] + 0.3 * length * axis - 0.012 * forward,
         p[HEAD] - 0.05 * length * axis - 0.04 * forward, 0.092, 0.075, HAIR),
    ]


def _limb_capsules(p: np.ndarray, forward: np.ndarray) -> list[Capsule]:
    """Arms with hands, legs with shoes pointing the way the body faces."""
    caps = []
    for shoulder, elbow, wrist in ((L_SHOULDER, L_ELBOW, L_WRIST), (R_SHOULDER, R_ELBOW, R_WRIST)):
        hand_tip = p[wrist] + 0.55 * (p[wrist] - p[elbow])
        caps += [(p[shoulder], p[elbow], 0.056, 0.045, SHIRT),
                 (p[elbow], p[wrist], 0.045, 0.035, SHIRT),
                 (p[wrist], hand_tip, 0.035, 0.03, SKIN)]
    for hip, knee, ankle in ((L_HIP, L_KNEE, L_ANKLE), (R_HIP, R_KNEE, R_ANKLE)):
        shin = _unit(p[ankle] - p[knee])
        toe_dir = _unit(forward - np.dot(forward, shin) * shin)
        toe = p[ankle] + 0.15 * toe_dir + 0.06 * shin
        caps += [(p[hip], p[knee], 0.085, 0.058, TROUSERS),
                 (p[knee], p[ankle], 0.056, 0.042, TROUSERS),
                 (p[ankle] - 0.04 * toe_dir + 0.045 * shin, toe, 0.04, 0.035, SHOES)]
    return caps


JOINT_SURFACE_RADIUS_M = np.array([
    0.115, 0.11, 0.12, 0.055, 0.094,   # pelvis, waist, chest, neck, head
    0.058, 0.045, 0.035, 0.058, 0.045, 0.035,   # shoulders, elbows, wrists
    0.105, 0.058, 0.042, 0.105, 0.058, 0.042,   # hips, knees, ankles
])
"""Distance (17,) in metres from each joint centre to the body surface around it: the
capsule ends at the joint in :func:`capsules_for_pose`. A label lies on that surface."""


def spheres_for_pose(positions: np.ndarray) -> Spheres:
    """Return the spheres (about 300) that sweep the figure's capsules for one pose.

    Parameters
    ----------
    positions : ndarray, shape (17, 3), metres, camera coordinates
    """
    centres, radii, materials, starts, ends = [], [], [], [], []
    for start, end, r0, r1, material in capsules_for_pose(positions):
        length = float(np.linalg.norm(end - start))
        n = max(2, int(np.ceil(length / (0.4 * min(r0, r1)))) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        centres.append(start + s * (end - start))
        radii.append(r0 + s[:, 0] * (r1 - r0))
        materials.append(np.full(n, material))
        starts.append(np.tile(start, (n, 1)))
        ends.append(np.tile(end, (n, 1)))
    return Spheres(np.concatenate(centres), np.concatenate(radii),
                   np.concatenate(materials).astype(int), np.concatenate(starts),
                   np.concatenate(ends))


def pixel_rays(focal_px: float, cx: float, cy: float, width: int, height: int) -> np.ndarray:
    """Return unit ray directions (H, W, 3), camera coordinates, through pixel centres."""
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays = np.stack([(u - cx) / focal_px, (v - cy) / focal_px, np.ones_like(u)], axis=-1)
    return (rays / np.linalg.norm(rays, axis=-1, keepdims=True)).astype(np.float32)


@dataclass
class DepthBuffer:
    """Per-pixel nearest surface: depth z (H, W) metres (inf where empty), unit normal
    (H, W, 3) camera coordinates, and material (H, W) int (-1 where empty)."""

    depth: np.ndarray
    normal: np.ndarray
    material: np.ndarray

    @classmethod
    def empty(cls, height: int, width: int) -> "DepthBuffer":
        """Return a buffer with no surface."""
        return cls(np.full((height, width), np.inf, np.float32),
                   np.zeros((height, width, 3), np.float32),
                   np.full((height, width), -1, np.int16))


def _sphere_window(centre: np.ndarray, radius: float, focal_px: float, cx: float, cy: float,
                   width: int, height: int) -> tuple[int, int, int, int] | None:
    """Return the pixel window (x0, x1, y0, y1) that holds the sphere's image, or None."""
    z = centre[2]
    if z - radius < NEAR_M:
        return None
    u = cx + focal_px * centre[0] / z
    v = cy + focal_px * centre[1] / z
    # The outline of a sphere seen in perspective stays within f * r / (z - r) of
    # the projected centre for the off-axis angles of a 60-degree lens, plus a margin.
    half = focal_px * radius / (z - radius) * 1.15 + 2.0
    x0, x1 = max(0, int(u - half)), min(width, int(u + half) + 2)
    y0, y1 = max(0, int(v - half)), min(height, int(v + half) + 2)
    if x0 >= x1 or y0 >= y1:
        return None
    return x0, x1, y0, y1


def rasterize_spheres(spheres: Spheres, rays: np.ndarray, focal_px: float, cx: float,
                      cy: float) -> DepthBuffer:
    """Return the depth buffer of ``spheres`` seen along ``rays`` (H, W, 3)."""
    height, width = rays.shape[:2]
    depth = np.full((height, width), np.inf, np.float32)
    owner = np.full((height, width), -1, np.int32)
    for i, (centre, radius) in enumerate(zip(spheres.centres, spheres.radii)):
        window = _sphere_window(centre, radius, focal_px, cx, cy, width, height)
        if window is None:
            continue
        x0, x1, y0, y1 = window
        d = rays[y0:y1, x0:x1]
        c = centre.astype(np.float32)
        b = d @ c
        disc = b * b - np.float32(c @ c - radius * radius)
        z = (b - np.sqrt(np.maximum(disc, 0.0))) * d[..., 2]
        closer = (disc > 0) & (z < depth[y0:y1, x0:x1])
        np.copyto(depth[y0:y1, x0:x1], z, where=closer)
        np.copyto(owner[y0:y1, x0:x1], i, where=closer)
    return _buffer_from_owner(spheres, rays, depth, owner)


def _buffer_from_owner(spheres: Spheres, rays: np.ndarray, depth: np.ndarray,
                       owner: np.ndarray) -> DepthBuffer:
    """Return the depth buffer with normals and materials of the nearest spheres."""
    buf = DepthBuffer.empty(*depth.shape)
    buf.depth[:] = depth
    hit = owner >= 0
    if not hit.any():
        return buf
    idx = owner[hit]
    d = rays[hit]
    points = d * (depth[hit] / d[:, 2])[:, None]
    # Normals from the capsule's axis, not the sphere's centre: the swept spheres
    # would otherwise show as ripples in the shading.
    a = spheres.axis_starts.astype(np.float32)[idx]
    ab = spheres.axis_ends.astype(np.float32)[idx] - a
    s = np.einsum("ij,ij->i", points - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-9)
    axis_points = a + np.clip(s, 0.0, 1.0)[:, None] * ab
    normal = points - axis_points
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-9)
    buf.normal[hit] = normal
    buf.material[hit] = spheres.materials[idx]
    return buf


def ray_sphere_depth(ray: np.ndarray, centre: np.ndarray, radius: float) -> float:
    """Return the camera z (metres) where ``ray`` (3,) unit first meets a sphere; inf if not."""
    b = float(ray @ centre)
    disc = b * b - (float(centre @ centre) - radius * radius)
    if disc < 0:
        return float("inf")
    return float((b - np.sqrt(disc)) * ray[2])
