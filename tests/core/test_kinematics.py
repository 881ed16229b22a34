import numpy as np
import pytest

from sarco_gui.core.kinematics import (
    PROBE_BODY_LENGTH_MM,
    PROBE_FACE_WIDTH_MM,
    PROBE_THICKNESS_MM,
    arc_target,
    probe_outline,
    probe_pose,
    probe_wireframe,
)


def test_forward_kinematics_conventions():
    p = probe_pose(90.0, 50.0, 0.0)
    assert (p.x_mm, p.y_mm) == pytest.approx((50.0, 0.0), abs=1e-12)
    assert p.axis == pytest.approx((1.0, 0.0), abs=1e-12)  # pointing away from the centre
    assert p.across == pytest.approx((0.0, -1.0), abs=1e-12)
    R = probe_pose(30.0, 10.0, 15.0).rotation()
    assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)


@pytest.mark.parametrize("arc", [(16.932, -33.350, 67.454), (17.9, -6.1, 65.45), (0, 0, 80)])
def test_probe_axis_stays_normal_to_the_arc_along_the_whole_path(arc):
    cx, cy, R = arc
    worst = 0.0
    for theta in np.arange(-41.5, 30.0001, 0.5):
        t = arc_target(theta, cx, cy, R, indentation_mm=3.0)
        pose = probe_pose(t.theta_deg, t.r_mm, t.psi_deg)
        # the face centre is on the (indented) arc, on the carriage's ray
        assert np.hypot(pose.x_mm - cx, pose.y_mm - cy) == pytest.approx(R - 3.0, abs=1e-9)
        # and the probe axis is along the arc's outward normal there
        nx, ny = pose.x_mm - cx, pose.y_mm - cy
        normal_deg = np.degrees(np.arctan2(nx, ny))
        worst = max(worst, abs((pose.axis_deg - normal_deg + 180) % 360 - 180))
    assert worst < 0.5 and worst < 1e-9


def test_jacobian_matches_finite_steps():
    cx, cy, R = 16.932, -33.350, 67.454
    t0, t1 = arc_target(-10.0, cx, cy, R), arc_target(-9.5, cx, cy, R)
    assert (t1.psi_deg - t0.psi_deg) / 0.5 == pytest.approx(t0.dpsi_dtheta, rel=0.02)
    assert (t1.r_mm - t0.r_mm) / 0.5 == pytest.approx(t0.dr_dtheta, rel=0.02, abs=1e-3)


def test_ray_that_misses_the_arc():
    with pytest.raises(ValueError, match="does not meet"):
        arc_target(0.0, 500.0, 0.0, 10.0)


@pytest.mark.parametrize("theta, r, psi", [(0.0, 80.0, 0.0), (30.0, 70.0, 10.0),
                                          (-41.5, 66.0, -7.0)])
def test_probe_outline_sits_on_the_face_centre_across_the_axis(theta, r, psi):
    pose = probe_pose(theta, r, psi, 150.0)
    out = probe_outline(pose)
    assert out.shape == (5, 2) and np.array_equal(out[0], out[-1])  # closed
    face_centre = (out[0] + out[1]) / 2
    assert face_centre == pytest.approx((pose.x_mm, pose.y_mm), abs=1e-9)
    assert np.linalg.norm(out[1] - out[0]) == pytest.approx(PROBE_FACE_WIDTH_MM)
    body = out[2] - out[1]  # up the probe axis, away from the skin
    assert body == pytest.approx(np.array(pose.axis) * PROBE_BODY_LENGTH_MM)
    assert np.dot(out[1] - out[0], body) == pytest.approx(0.0, abs=1e-9)


def test_probe_wireframe_is_the_outline_box_with_its_axis():
    pose = probe_pose(30.0, 70.0, 10.0, 5.0)
    seg = probe_wireframe(pose)
    assert seg.shape == (26, 3)
    face, tip = seg[-2], seg[-1]
    assert face == pytest.approx((pose.x_mm, pose.y_mm, 5.0))
    axis = (tip - face) / np.linalg.norm(tip - face)
    assert axis == pytest.approx((np.sin(np.radians(40)), np.cos(np.radians(40)), 0.0))
    box = seg[:-2]
    assert np.ptp(box[:, 2]) == pytest.approx(PROBE_THICKNESS_MM)
    # seen along z the box is the scan-plane outline
    corners = {tuple(np.round(p, 9)) for p in box[:, :2]}
    assert corners == {tuple(np.round(p, 9)) for p in probe_outline(pose)[:4]}
