"""A synthetic compounded panorama's grid and speckle, for the border finders' tests
(test_rf_border.py, test_vi_border.py)."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter


def polar_grid(xs, ys, centre):
    """(X, Y, R, A) of the plane's pixel centres: their radius (mm) and angle (°, clockwise
    from +y) about ``centre``."""
    X, Y = np.meshgrid(xs, ys)
    dx, dy = X - centre[0], Y - centre[1]
    return X, Y, np.hypot(dx, dy), np.degrees(np.arctan2(dx, dy))


def speckle(shape, rng, px: float) -> np.ndarray:
    """Speckle of mean 40: complex Gaussian fields blurred like a pulse (0.2 mm axial, 0.4 mm
    lateral, at ``px`` mm pixels), four of them compounded."""
    speck = np.zeros(shape)
    for _ in range(4):
        re, im = (gaussian_filter(rng.standard_normal(shape), (0.2 / px, 0.4 / px))
                  for _ in range(2))
        speck += np.hypot(re, im)
    return 40.0 * speck / speck.mean()
