"""The panorama's compounding on frames with a known answer: each frame samples a known scene
of the plane through an off-nominal image-to-probe calibration, so the panorama must give the
scene back where the calibration puts it (and not where the nominal one would)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sarco_gui.analysis.csa import boundary_distances, polygon_area
from sarco_gui.analysis.panorama import (
    MAX_POSE_GAP_MS,
    Compounder,
    PlaneGrid,
    column_weights,
    compound,
    plan_grid,
    usable_frames,
)
from sarco_gui.core.calibration import NOMINAL_IMAGE_TO_PROBE, Rigid, rotation_about
from sarco_gui.core.tracking import image_to_reference, pixels_to_plane

SPACING = (0.2, 0.25)
SHAPE = (200, 120)  # rows, columns: 40 × 30 mm
CAL = Rigid(rotation_about((0, 0, 1), 1.5) @ np.diag([1.0, -1.0, -1.0]), (0.8, -0.6, 0.0))


def scene(xy: np.ndarray) -> np.ndarray:
    """Grey 40, a bright annulus between radii 40 and 50 mm, a thin ring at 30 mm."""
    r = np.hypot(xy[:, 0], xy[:, 1])
    g = np.full(len(xy), 40.0)
    g[(r >= 40) & (r < 50)] = 200.0
    g[np.abs(r - 30.0) < 0.3] = 255.0
    return g


def render(theta: float, cal: Rigid = CAL) -> tuple[np.ndarray, np.ndarray]:
    T = image_to_reference(cal, SPACING, SHAPE[1], theta, 62.0, 0.0)
    cc, rr = np.meshgrid(np.arange(SHAPE[1]), np.arange(SHAPE[0]))
    img = scene(pixels_to_plane(T, cc.ravel(), rr.ravel())).reshape(SHAPE)
    return img.astype(np.uint8), T


def sweep(thetas, cal: Rigid = CAL):
    frames = [render(t) for t in thetas]
    Ts = [image_to_reference(cal, SPACING, SHAPE[1], t, 62.0, 0.0) for t in thetas]
    return frames, Ts


def test_the_panorama_gives_the_scene_back_where_the_calibration_puts_it():
    thetas = np.linspace(-20, 20, 81)
    frames, Ts = sweep(thetas)
    grid = plan_grid(Ts, SHAPE, 0.2)
    pano = compound([(k, f[0], T) for k, (f, T) in enumerate(zip(frames, Ts, strict=True))],
                    grid, SHAPE)
    assert pano.n_frames_used == 81 and pano.left_out == {}
    rows, cols = np.nonzero(pano.coverage)
    xy = grid.to_plane(np.c_[cols, rows])
    r = np.hypot(xy[:, 0], xy[:, 1])
    want = scene(xy)
    got = pano.image[rows, cols].astype(float)
    away = (np.abs(r - 40) > 0.5) & (np.abs(r - 50) > 0.5) & (np.abs(r - 30) > 0.8)
    assert np.median(np.abs(got[away] - want[away])) < 1.0
    # the thin ring: its brightest radius, along many directions, within 0.1 mm of 30 mm
    ring = (np.abs(r - 30) < 1.5)
    peaks = []
    ang = np.degrees(np.arctan2(xy[ring, 0], xy[ring, 1]))
    for a0 in np.arange(-15, 16, 3):
        sel = np.abs(ang - a0) < 0.5
        if sel.sum() > 5:
            peaks.append(r[ring][sel][np.argmax(got[ring][sel])])
    assert len(peaks) >= 8
    assert abs(np.median(peaks) - 30.0) < 0.1


def test_the_nominal_calibration_misplaces_what_the_true_one_places():
    thetas = np.linspace(-10, 10, 41)
    frames, _ = sweep(thetas)
    Tn = [image_to_reference(NOMINAL_IMAGE_TO_PROBE, SPACING, SHAPE[1], t, 62.0, 0.0)
          for t in thetas]
    grid = plan_grid(Tn, SHAPE, 0.2)
    pano = compound([(k, f[0], T) for k, (f, T) in enumerate(zip(frames, Tn, strict=True))],
                    grid, SHAPE)
    rows, cols = np.nonzero(pano.coverage)
    xy = grid.to_plane(np.c_[cols, rows])
    got = pano.image[rows, cols].astype(float)
    # blurred and shifted: the pixels a correct panorama shows as grey 40 are not all 40
    r = np.hypot(xy[:, 0], xy[:, 1])
    edge = (np.abs(r - 40.3) < 0.2)
    assert np.median(np.abs(got[edge] - scene(xy[edge]))) > 20


def test_grid_maps_round_trip_and_has_robot_y_up():
    g = PlaneGrid((-10.0, 20.0), 0.5, (60, 40))
    cr = np.array([[0, 0], [3.5, 7.25], [39, 59]])
    np.testing.assert_allclose(g.to_pixels(g.to_plane(cr)), cr)
    assert g.to_plane([[0, 10]])[0, 1] < g.to_plane([[0, 0]])[0, 1]  # down the rows: −y
    H = g.plane_to_pixels_matrix()
    xy = g.to_plane(cr)
    np.testing.assert_allclose((H @ np.c_[xy, np.ones(3)].T).T[:, :2], cr)


def test_column_weights_favour_the_array_centre():
    w = column_weights(192)
    assert w.argmax() in (95, 96) and w.max() <= 1.0
    assert math.isclose(float(w[0]), 0.1, abs_tol=0.01)
    np.testing.assert_allclose(w, w[::-1], atol=1e-6)


def test_a_frame_of_another_size_is_refused_and_one_off_the_grid_is_reported():
    g = PlaneGrid((0.0, 0.0), 0.2, (50, 50))
    c = Compounder(g, SHAPE)
    with pytest.raises(ValueError, match="pixels"):
        c.add(np.zeros((10, 10), np.uint8), np.eye(4))
    far = np.eye(4)
    far[0, 3] = 1e4
    assert c.add(np.zeros(SHAPE, np.uint8), far) is False
    with pytest.raises(ValueError, match="no frame"):
        plan_grid([], SHAPE, 0.2)
    with pytest.raises(ValueError, match="positive"):
        plan_grid([far], SHAPE, 0.0)


def test_frames_are_left_out_for_each_rule_and_counted():
    n = 8
    th, r, ps = np.zeros(n), np.full(n, 60.0), np.zeros(n)
    f = np.full(n, 2.5)
    gap = np.full(n, 5.0)
    z = np.full(n, 150.0)
    th[1] = np.nan
    gap[2] = MAX_POSE_GAP_MS + 1
    z[3] = 152.0
    f[4] = 0.3
    ok, counts, why = usable_frames(th, r, ps, f, gap, z)
    assert ok.tolist() == [True, False, False, False, False, True, True, True]
    assert sum(counts.values()) == 4 and why[1] == "no pose"
    assert "ms" in why[2] and "plane" in why[3] and "contact" in why[4]


def test_polygon_area_and_distances():
    sq = np.array([[0, 0], [10, 0], [10, 5], [0, 5]], dtype=float)
    assert polygon_area(sq) == pytest.approx(50.0)
    assert polygon_area(sq[::-1]) == pytest.approx(50.0)
    assert polygon_area(sq[:2]) == 0.0
    d = boundary_distances([[5, 1], [12, 5], [5, 2.5]], sq)
    np.testing.assert_allclose(d, [1.0, 2.0, 2.5])
