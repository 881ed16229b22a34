"""Synthetic data with known answers, shared by tests and benchmarks.

Nothing here is used by the application: the simulated devices have their own, fuller models.
"""

from __future__ import annotations

import numpy as np

from sarco_gui.core.frames import HandEye, camera_pose

# D435i depth stream at 1280 × 720: 87° horizontal field of view.
WIDTH, HEIGHT = 1280, 720
FX = FY = (WIDTH / 2) / np.tan(np.deg2rad(87.0 / 2))
PPX, PPY = WIDTH / 2 - 0.5, HEIGHT / 2 - 0.5


def arc_points(n, cx, cy, r, start_deg, end_deg, *, sigma=0.0, band=0.0, rng=None):
    """n points on an arc (angles clockwise from vertical, like θ) with Gaussian noise of SD
    ``sigma`` along both axes and/or uniform radial noise in ±band.

    Returns (points, true points)."""
    rng = np.random.default_rng(0) if rng is None else rng
    t = np.deg2rad(rng.uniform(start_deg, end_deg, n))
    true = np.column_stack([cx + r * np.sin(t), cy + r * np.cos(t)])
    rr = r + (rng.uniform(-band, band, n) if band else 0.0)
    pts = np.column_stack([cx + rr * np.sin(t), cy + rr * np.cos(t)])
    if sigma:
        pts = pts + rng.normal(0.0, sigma, pts.shape)
    return pts, true


def paper_table1(rng=None):
    """The paper's Table 1 geometry: 1152 band points + 12 outliers in the upper left.

    Returns (points, outlier_rows, (cx, cy, r)).
    """
    rng = np.random.default_rng(1) if rng is None else rng
    cx, cy, r = 17.869, -6.114, 65.45
    pts, _ = arc_points(1152, cx, cy, r, -100, 100, band=3.5, sigma=0.3, rng=rng)
    t = np.deg2rad(rng.uniform(-75, -55, 12))
    ro = r + rng.uniform(12.0, 25.0, 12)
    out = np.column_stack([cx + ro * np.sin(t), cy + ro * np.cos(t)])
    allp = np.concatenate([pts, out])
    perm = rng.permutation(len(allp))
    rows = np.flatnonzero(perm >= 1152)
    return allp[perm], np.sort(rows), (cx, cy, r)


def render_cylinder_cloud(theta_deg, hand_eye: HandEye, cx, cy, r, *, z_mm=0.0,
                          z_range=(-150.0, 150.0), hole_fraction=0.0, rng=None):
    """Full-resolution camera-frame cloud (mm, float32, 1280·720 × 3) of a cylinder along z.

    Each pixel's ray is cast from the camera pose at θ; pixels that miss the cylinder (or fall
    in random holes) get (0, 0, 0) like the RealSense SDK's invalid depth.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    u, v = np.meshgrid(np.arange(WIDTH, dtype=np.float64), np.arange(HEIGHT, dtype=np.float64))
    dirs = np.stack([(u - PPX) / FX, (v - PPY) / FY, np.ones_like(u)], axis=-1).reshape(-1, 3)
    T = camera_pose(theta_deg, hand_eye, z_mm)
    R, o = T[:3, :3], T[:3, 3]
    d = dirs @ R.T  # ray directions in robot frame (camera z = 1 per unit step)
    ox, oy = o[0] - cx, o[1] - cy
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (ox * d[:, 0] + oy * d[:, 1])
    c = ox * ox + oy * oy - r * r
    disc = b * b - 4 * a * c
    hit = (disc > 0) & (a > 0)
    s = np.full(len(d), np.nan)
    s[hit] = (-b[hit] - np.sqrt(disc[hit])) / (2 * a[hit])
    zr = o[2] + s * d[:, 2]
    hit &= (s > 0) & (zr >= z_range[0]) & (zr <= z_range[1])
    if hole_fraction:
        hit &= rng.random(len(d)) >= hole_fraction
    pts = np.zeros((len(d), 3), dtype=np.float32)
    pts[hit] = (dirs[hit] * s[hit, None]).astype(np.float32)
    return pts
