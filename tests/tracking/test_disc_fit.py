"""The partial-disc fit against a plain numpy version of the same search."""

import cv2
import numpy as np

from tracking.disc_fit import fit_disc_centre


def numpy_fit(outline, radius, prior, tolerance=0.75):
    """The same grid search and Gauss-Newton steps, written with numpy arrays."""
    points = np.asarray(outline, float)
    if len(points) > 48:
        points = points[np.linspace(0, len(points) - 1, 48).astype(int)]

    def best_of(centre, half, step):
        ticks = np.arange(-half, half + 1) * step
        grid = centre + np.stack(np.meshgrid(ticks, ticks), axis=-1).reshape(-1, 2)
        dist = np.linalg.norm(points[None] - grid[:, None], axis=2)
        score = ((np.abs(dist - radius) <= tolerance).sum(axis=1)
                 - 3 * (dist > radius + tolerance).sum(axis=1)
                 - 0.01 * np.linalg.norm(grid - prior, axis=1))
        return grid[np.argmax(score)]

    centre = best_of(best_of(points.mean(axis=0), int(np.ceil(radius)), 1.0), 4, 0.25)
    inliers = points[np.abs(np.linalg.norm(points - centre, axis=1) - radius) <= tolerance]
    for _ in range(2 if len(inliers) >= 3 else 0):
        offsets = inliers - centre
        lengths = np.maximum(np.linalg.norm(offsets, axis=1), 1e-6)
        jacobian = -offsets / lengths[:, None]
        normal = jacobian.T @ jacobian
        if abs(np.linalg.det(normal)) < 1e-9:
            break
        centre = centre + np.linalg.solve(normal, -jacobian.T @ (lengths - radius))
    return centre


def partial_disc_outline(centre, radius, cut_x):
    mask = np.zeros((100, 100), np.uint8)
    cv2.circle(mask, (int(round(centre[0] * 16)), int(round(centre[1] * 16))),
               int(round(radius * 16)), 255, -1, shift=4)
    mask[:, cut_x:] = 0  # something in front hides the right part
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return max(contours, key=len).reshape(-1, 2)


def test_fit_agrees_with_the_numpy_search_and_finds_the_centre():
    rng = np.random.default_rng(2)
    for _ in range(40):
        radius = rng.uniform(4, 10)
        centre = rng.uniform(35, 65, 2)
        outline = partial_disc_outline(centre, radius, int(centre[0] + rng.uniform(-2, 3)))
        prior = centre + rng.normal(0, 1.0, 2)
        fitted = fit_disc_centre(outline, radius - 0.5, prior)
        assert np.allclose(fitted, numpy_fit(outline, radius - 0.5, prior), atol=1e-9)
        assert np.linalg.norm(fitted - centre) < 1.5


def test_an_empty_outline_keeps_the_prior():
    assert np.allclose(fit_disc_centre(np.zeros((0, 2)), 5.0, np.array([3.0, 4.0])), [3, 4])
