import numpy as np
import pytest

from sarco_gui.core.kinematics import arc_target, probe_pose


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
