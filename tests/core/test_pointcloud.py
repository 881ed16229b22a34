import numpy as np
import pytest

from sarco_gui.core.fitting import fit_arcs, fit_circle
from sarco_gui.core.frames import HandEye, apply, camera_pose
from sarco_gui.core.pointcloud import (
    Capture,
    merge_in_reference,
    merge_to_robot,
    scan_plane_points,
    to_reference_frame,
)
from sarco_gui.errors import CloudError, EmptyBandError
from tests.synthetic import render_cylinder_cloud

ANGLES = (-40, -30, -20, -10, 0, 10, 20, 30)
# A slightly rotated, shifted camera mount: the pipeline must use the calibration, not assume it.
HE = HandEye(rotation=tuple(map(tuple, np.array(
    [[1, 0, 0], [0, 0, -1], [0, 1, 0]], float) @ np.array(
    [[np.cos(0.05), 0, np.sin(0.05)], [0, 1, 0], [-np.sin(0.05), 0, np.cos(0.05)]]))),
    translation_mm=(4.0, 385.0, 35.0))
CX, CY, R = 16.932, -33.350, 67.464  # the paper's Table 3


@pytest.fixture(scope="module")
def captures():
    rng = np.random.default_rng(5)
    return [Capture(t, render_cylinder_cloud(t, HE, CX, CY, R, z_mm=120.0, hole_fraction=0.3,
                                             rng=rng), z_mm=120.0) for t in ANGLES]


def test_full_resolution_clouds_recover_the_cylinder(captures):
    assert all(c.points_mm.shape == (1280 * 720, 3) for c in captures)
    assert all((c.points_mm[:, 2] == 0).mean() > 0.3 for c in captures)  # invalid zero depths
    band = scan_plane_points(captures, HE, band_half_width_mm=0.5)
    assert band.scan_z_mm == 120.0
    assert np.all(np.abs(band.points_xyz[:, 2] - 120.0) <= 0.5 + 1e-3)
    assert band.n_points == sum(band.counts) and len(band.counts) == 8 and min(band.counts) > 100
    fit = fit_circle(band.points_xy)
    assert abs(fit.cx - CX) < 1e-3 and abs(fit.cy - CY) < 1e-3 and abs(fit.r - R) < 1e-3
    assert fit.max_error_mm < 1e-3  # float32 clouds: exact up to rounding
    arcs = fit_arcs(band.points_xy, n_arcs=2)
    assert all(abs(a.r - R) < 1e-3 for a in arcs.arcs)


def test_paper_route_through_theta0_camera_frame_agrees(captures):
    """Paper order: each cloud → θ = 0 camera frame, merge, → robot. Must equal the fused route."""
    merged_ref = merge_in_reference(captures, HE)
    via_ref = apply(camera_pose(0.0, HE, 120.0), merged_ref)
    direct = merge_to_robot(captures, HE)
    np.testing.assert_allclose(via_ref, direct, atol=1e-3)
    parts = to_reference_frame(captures, HE)
    assert sum(len(p) for p in parts) == len(merged_ref)
    band = scan_plane_points(captures, HE, band_half_width_mm=0.5)
    in_band = direct[np.abs(direct[:, 2] - 120.0) <= 0.5]
    assert abs(len(in_band) - band.n_points) <= 2  # float32 rounding at the band's edge


def test_source_index_tells_which_capture(captures):
    band = scan_plane_points(captures, HE, band_half_width_mm=0.5)
    for k, t in enumerate(ANGLES):
        pts = band.points_xy[band.source == k]
        ang = np.degrees(np.arctan2(pts[:, 0] - CX, pts[:, 1] - CY))
        # each camera sees the part of the surface around its own direction
        assert abs(np.median(ang) - t) < 25


def test_max_radius_and_depth_range_filter():
    cloud = np.array([[0, 0, 300.0], [0, 0, 0.0], [0, 0, np.nan], [0, 0, 5000.0]], np.float32)
    he = HandEye(translation_mm=(0.0, 380.0, 0.0))
    band = scan_plane_points([Capture(0.0, cloud)], he, band_half_width_mm=1.0)
    assert band.n_points == 1
    np.testing.assert_allclose(band.points_xy, [[0.0, 80.0]], atol=1e-4)
    with pytest.raises(EmptyBandError):
        scan_plane_points([Capture(0.0, cloud)], he, max_radius_mm=50.0)


def test_empty_band_and_bad_shapes_raise_typed_errors():
    he = HandEye()
    far = np.tile([[0.0, 500.0, 300.0]], (10, 1))  # all at z far from the scan plane
    with pytest.raises(EmptyBandError, match="no valid point"):
        scan_plane_points([Capture(0.0, far)], he)
    with pytest.raises(EmptyBandError):
        scan_plane_points([], he)
    with pytest.raises(CloudError, match=r"capture 0 .*\(N, 3\)"):
        scan_plane_points([Capture(0.0, np.zeros((5, 2)))], he)
    with pytest.raises(CloudError):
        scan_plane_points([Capture(0.0, far)], he, band_half_width_mm=0)
