import numpy as np

from sarco_gui.cloudtools import clean_band, remove_statistical_outliers, voxel_down_sample


def test_voxel_down_sample_keeps_one_point_per_voxel():
    g = np.stack(np.meshgrid(np.arange(10), np.arange(10), np.arange(2), indexing="ij"), -1)
    pts = (g.reshape(-1, 3) * 0.25).astype(float)  # 200 points in a 2.5 × 2.5 × 0.5 mm block
    out = voxel_down_sample(pts, 1.0)
    assert 9 <= len(out) <= 16
    assert len(voxel_down_sample(np.empty((0, 3)), 1.0)) == 0


def test_statistical_outliers_drop_flying_pixels():
    rng = np.random.default_rng(0)
    surface = np.column_stack([rng.uniform(0, 50, 2000), rng.uniform(0, 50, 2000),
                               rng.normal(0, 0.2, 2000)])
    flying = np.column_stack([rng.uniform(0, 50, 20), rng.uniform(0, 50, 20),
                              rng.uniform(15, 40, 20)])
    pts = np.concatenate([surface, flying])
    kept, idx = remove_statistical_outliers(pts, 20, 2.0)
    assert not np.isin(np.arange(2000, 2020), idx).any()
    assert len(kept) > 1900
    cleaned = clean_band(pts, voxel_mm=0.0)
    assert cleaned[:, 2].max() < 5
    assert len(clean_band(pts, voxel_mm=5.0, nb_neighbors=0)) < 400
