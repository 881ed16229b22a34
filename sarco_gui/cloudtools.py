"""open3d adapters: voxel down-sampling and statistical outlier removal of point clouds.

The one module that imports open3d, and only when one of its functions is called: open3d is
large and slow to import, and the geometry core stays numpy/scipy only. PLY files are read and
written by :mod:`sarco_gui.store.ply`, with plyfile, which reports damaged files properly.
Arrays in and out are plain (N, 3) numpy arrays in mm.
"""

from __future__ import annotations

import numpy as np

__all__ = ["clean_band", "preload", "remove_statistical_outliers", "voxel_down_sample"]


def _o3d():
    import open3d as o3d  # noqa: PLC0415 - deliberately lazy, see module docstring

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def preload() -> None:
    """Import open3d now (about a second), e.g. while the devices connect."""
    _o3d()


def _cloud(points: np.ndarray):
    o3d = _o3d()
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64))
    return pc


def voxel_down_sample(points: np.ndarray, voxel_mm: float) -> np.ndarray:
    """One point (the centroid) per occupied voxel of edge ``voxel_mm``."""
    if len(points) == 0:
        return np.empty((0, 3))
    return np.asarray(_cloud(points).voxel_down_sample(float(voxel_mm)).points).copy()


def remove_statistical_outliers(points: np.ndarray, nb_neighbors: int = 20,
                                std_ratio: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Drop points whose mean distance to their neighbours is unusually large.

    Returns the kept points and their row indices in ``points``.
    """
    if len(points) <= nb_neighbors:
        return np.asarray(points, dtype=np.float64), np.arange(len(points))
    _, kept = _cloud(points).remove_statistical_outlier(int(nb_neighbors), float(std_ratio))
    kept = np.asarray(kept, dtype=np.int64)
    return np.asarray(points, dtype=np.float64)[kept], kept


def clean_band(points_xyz: np.ndarray, voxel_mm: float = 0.5, nb_neighbors: int = 20,
               std_ratio: float = 2.0) -> np.ndarray:
    """Prepare scan-plane band points for fitting: voxel down-sampling, then statistical outlier
    removal (flying pixels at silhouette edges). ``voxel_mm = 0`` or ``nb_neighbors = 0`` skips
    that step. Returns the kept (M, 3) points.
    """
    pts = np.asarray(points_xyz, dtype=np.float64)
    if voxel_mm > 0:
        pts = voxel_down_sample(pts, voxel_mm)
    if nb_neighbors > 0:
        pts, _ = remove_statistical_outliers(pts, nb_neighbors, std_ratio)
    return pts
