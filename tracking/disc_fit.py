"""The centre of a partly hidden round label, from the visible part of its edge.

A label partly hidden (by the body or by another label) keeps a piece of its round edge:
those boundary pixels lie ``radius`` from the true centre, the edge of what hides it lies
closer. :func:`fit_disc_centre` searches the centre on a grid and refines it by least
squares; the loops are compiled with numba (a few thousand distance tests per label).
"""

from __future__ import annotations

import numpy as np
from numba import njit

FIT_POINTS = 48
"""Boundary pixels used, evenly spaced along the outline: a few dozen place a circle as
well as all of them."""


def fit_disc_centre(outline: np.ndarray, radius: float, prior: np.ndarray,
                    tolerance: float = 0.75) -> np.ndarray:
    """Return the centre (2,) of a disc of known ``radius`` of which ``outline`` is what shows.

    Centres within ``radius`` of the visible part are tried on a 1 px grid, then on a grid
    four times finer around the best; the one with the most boundary pixels on the circle
    (and none far outside it) wins, ties going to the one nearest ``prior`` (the
    prediction). The winner is refined by Gauss-Newton on its circle's pixels.

    Parameters
    ----------
    outline : ndarray, shape (M, 2), boundary pixel centres in contour order, pixels
    radius : float, the disc's radius measured at boundary pixel centres, pixels
    prior : ndarray, shape (2,), where the centre is expected, pixels
    tolerance : float, pixels: how far from the circle a boundary pixel still lies on it
    """
    points = np.ascontiguousarray(outline, dtype=float).reshape(-1, 2)
    if not len(points):
        return np.asarray(prior, float).copy()
    return _fit(points, float(radius), float(prior[0]), float(prior[1]), float(tolerance))


@njit(cache=True, nogil=True)
def _fit(outline, radius, prior_x, prior_y, tolerance):
    points = _spread(outline)
    middle_x, middle_y = points[:, 0].mean(), points[:, 1].mean()
    half = int(np.ceil(radius))
    cx, cy = _best_on_grid(points, middle_x, middle_y, half, 1.0, radius, prior_x, prior_y,
                           tolerance)
    cx, cy = _best_on_grid(points, cx, cy, 4, 0.25, radius, prior_x, prior_y, tolerance)
    inliers = np.zeros(len(points), np.bool_)
    for i in range(len(points)):
        dx, dy = points[i, 0] - cx, points[i, 1] - cy
        inliers[i] = abs(np.sqrt(dx * dx + dy * dy) - radius) <= tolerance
    if inliers.sum() >= 3:
        for _ in range(2):  # Gauss-Newton on the fixed-radius circle
            a, b, d, r0, r1 = 0.0, 0.0, 0.0, 0.0, 0.0
            for i in np.flatnonzero(inliers):
                ox, oy = points[i, 0] - cx, points[i, 1] - cy
                length = max(np.hypot(ox, oy), 1e-6)
                jx, jy = -ox / length, -oy / length
                a += jx * jx
                b += jx * jy
                d += jy * jy
                r0 -= jx * (length - radius)
                r1 -= jy * (length - radius)
            det = a * d - b * b
            if abs(det) < 1e-9:  # the visible edge is too short to steer
                break
            cx += (d * r0 - b * r1) / det
            cy += (a * r1 - b * r0) / det
    centre = np.empty(2)
    centre[0], centre[1] = cx, cy
    return centre


@njit(cache=True, nogil=True)
def _spread(outline):
    """Return at most FIT_POINTS of ``outline``'s points, evenly spaced along it."""
    m = len(outline)
    if m <= FIT_POINTS:
        return outline
    step = (m - 1) / (FIT_POINTS - 1)
    picked = np.empty((FIT_POINTS, 2))
    for i in range(FIT_POINTS):
        k = m - 1 if i == FIT_POINTS - 1 else int(i * step)
        picked[i, 0], picked[i, 1] = outline[k, 0], outline[k, 1]
    return picked


@njit(cache=True, nogil=True)
def _best_on_grid(points, x0, y0, half, step, radius, prior_x, prior_y, tolerance):
    """Return the grid centre round (x0, y0) whose circle holds the most boundary pixels."""
    best_x, best_y, best_score = x0, y0, -np.inf
    for iy in range(-half, half + 1):
        gy = y0 + iy * step
        for ix in range(-half, half + 1):
            gx = x0 + ix * step
            on_circle, outside = 0, 0
            for i in range(len(points)):
                dx, dy = points[i, 0] - gx, points[i, 1] - gy
                dist = np.sqrt(dx * dx + dy * dy)
                outside += dist > radius + tolerance
                on_circle += abs(dist - radius) <= tolerance
            score = on_circle - 3 * outside - 0.01 * np.hypot(gx - prior_x, gy - prior_y)
            if score > best_score:
                best_x, best_y, best_score = gx, gy, score
    return best_x, best_y
