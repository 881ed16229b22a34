"""The tracked-ultrasound transforms against the twin: a pixel the twin rendered at a known
place, through ImageToReference, lands at that place."""

from __future__ import annotations

import math

import numpy as np

from sarco_gui.core.calibration import Rigid, rotation_about
from sarco_gui.core.kinematics import probe_pose
from sarco_gui.core.tracking import (
    image_mm_points,
    image_to_image_mm,
    image_to_reference,
    pixels_to_plane,
    probe_to_reference,
)
from sarco_gui.devices.sim.phantoms import get_model
from sarco_gui.devices.sim.ultrasound import ProbeSpec, render_frame


def _off_nominal() -> Rigid:
    R = rotation_about((0, 0, 1), 0.8) @ np.diag([1.0, -1.0, -1.0])
    return Rigid(R, (0.7, -0.4, 0.2))


def test_the_cylinders_echo_lands_on_the_cylinder_through_an_off_nominal_calibration():
    model = get_model("reference-cylinder")  # 50 mm radius about the arch axis, in water
    spec = ProbeSpec()
    cal = _off_nominal()
    for theta, r, psi in ((0.0, 62.0, 0.0), (25.0, 60.0, 4.0), (-30.0, 64.0, -3.0)):
        pose = probe_pose(theta, r, psi)
        _, truth, _ = render_frame(model, pose, spec, np.random.default_rng(1),
                                   image_to_probe=cal)
        top = truth[f"{model.surface.name} top"]
        cols = np.flatnonzero(np.isfinite(top))
        assert cols.size > 100
        rows = top[cols] / spec.spacing_mm[0] - 0.5  # displayed mm → row coordinate
        T = image_to_reference(cal, spec.spacing_mm, spec.columns, theta, r, psi)
        xy = pixels_to_plane(T, cols, rows)
        np.testing.assert_allclose(np.hypot(xy[:, 0], xy[:, 1]), 50.0, atol=0.02)
        # the nominal calibration puts the same echo elsewhere: the test can tell them apart
        T0 = image_to_reference(Rigid(np.diag([1.0, -1.0, -1.0])), spec.spacing_mm,
                                spec.columns, theta, r, psi)
        xy0 = pixels_to_plane(T0, cols, rows)
        assert np.max(np.abs(np.hypot(xy0[:, 0], xy0[:, 1]) - 50.0)) > 0.1


def test_image_mm_and_pixel_frames_agree():
    spacing, W = (0.15, 0.198), 192
    T = image_to_image_mm(spacing, W)
    pts = image_mm_points([0, 95.5, 191], [0, 10, 399], spacing, W)
    hom = T @ np.array([[0, 95.5, 191], [0, 10, 399], [0, 0, 0], [1, 1, 1]], dtype=float)
    np.testing.assert_allclose(hom[:2].T, pts)
    assert math.isclose(pts[1, 0], 0.0, abs_tol=1e-12)  # the middle of the array
    assert math.isclose(pts[0, 1], 0.075)


def test_probe_to_reference_is_the_forward_kinematics_and_vectorises():
    th, r, ps, z = np.array([0.0, 30.0]), np.array([70.0, 65.0]), np.array([0.0, -5.0]), 12.0
    Ts = probe_to_reference(th, r, ps, z)
    assert Ts.shape == (2, 4, 4)
    for k in range(2):
        p = probe_pose(th[k], r[k], ps[k], z)
        np.testing.assert_allclose(Ts[k][:3, 3], (p.x_mm, p.y_mm, z))
        np.testing.assert_allclose(Ts[k][:3, 1], (*p.axis, 0.0), atol=1e-12)
        np.testing.assert_allclose(Ts[k][:3, :3] @ Ts[k][:3, :3].T, np.eye(3), atol=1e-12)
        assert np.linalg.det(Ts[k][:3, :3]) > 0
