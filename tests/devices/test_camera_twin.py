"""The depth-camera twin: geometry of what it captures, through the SDK's software device."""

import numpy as np
import pytest

from sarco_gui.config import Config
from sarco_gui.core.fitting import fit_arcs, fit_circle
from sarco_gui.core.frames import HandEye, apply, camera_pose
from sarco_gui.devices.camera import RealSenseCamera
from sarco_gui.devices.protocols import DepthCamera
from sarco_gui.engine.capture import capture_clouds, fit_captures, home, move_to_scan_plane
from sarco_gui.errors import DeviceError
from tests.devices.conftest import homed


def test_captured_points_lie_in_the_noise_band_of_the_model(sim_devices):
    d = homed(sim_devices)
    d.motion.move(z=150, theta=-20)
    d.motion.wait_idle()
    frame = d.camera.capture()
    assert isinstance(d.camera, DepthCamera)
    assert frame.points_mm.shape == (1280 * 720, 3) and frame.points_mm.dtype == np.float32
    valid = frame.points_mm[frame.points_mm[:, 2] > 0]
    assert 0.05 < len(valid) / len(frame.points_mm) < 0.9  # the phantom fills part of the view
    st = d.motion.status
    robot = apply(camera_pose(st.theta_deg, HandEye(), st.z_mm), valid)
    ol = d.world.model.outline
    resid = np.hypot(robot[:, 0] - ol.cx, robot[:, 1] - ol.cy) - ol.a
    assert np.median(np.abs(resid)) < 1.0  # D435i-like ≈ 1 mm at 30 cm
    assert np.mean(np.abs(resid) < 4.0) > 0.97  # the paper's ±3 – 4 mm band
    assert np.mean(resid < -10) > 0.001  # some flying pixels, pushed back (inwards)


@pytest.mark.parametrize("sim_devices,radius", [("piggy-bank", 65.5), ("bean-curd", 67.5)],
                         indirect=["sim_devices"])
def test_fitting_a_twin_capture_recovers_the_radius(sim_devices, radius):
    cfg = Config()
    home(sim_devices)
    move_to_scan_plane(sim_devices, cfg)
    caps = capture_clouds(sim_devices, cfg)
    assert [round(c.theta_deg) for c in caps] == [-40, -30, -20, -10, 0, 10, 20, 30]
    res = fit_captures(caps, cfg)
    whole = fit_circle(res.cleaned_xyz[:, :2])
    assert abs(whole.r - radius) < 0.5
    assert abs(res.fit.algebraic.r - radius) < 0.5
    for arc in res.fit.arcs:  # each arc's radius within 3 of its own standard errors
        assert abs(arc.r - radius) < 3 * arc.circle.se_r + 0.1



def test_dropped_frame_is_a_device_error(sim_devices):
    d = homed(sim_devices)
    d.world.inject("camera-drop", frames=1)
    with pytest.raises(DeviceError, match="no depth frame"):
        d.camera.capture()
    assert d.camera.capture().points_mm.shape[0] == 1280 * 720  # the next one comes


def test_real_camera_without_hardware_says_so():
    cam = RealSenseCamera()
    assert isinstance(cam, DepthCamera)
    with pytest.raises(DeviceError, match="no RealSense camera is connected"):
        cam.open()


@pytest.mark.parametrize("sim_devices", ["thigh"], indirect=True)
def test_thigh_capture_needs_piecewise_arcs(sim_devices):
    cfg = Config()
    home(sim_devices)
    move_to_scan_plane(sim_devices, cfg)
    res = fit_captures(capture_clouds(sim_devices, cfg), cfg)
    one = fit_circle(res.cleaned_xyz[:, :2])
    four = fit_arcs(res.cleaned_xyz[:, :2], n_arcs=4, robust=True)
    # an ellipse 164 × 132 mm seen from above: flatter on top (radius of curvature a²/b ≈
    # 102 mm) than at the sides (b²/a ≈ 53 mm), which piecewise arcs follow and one circle cannot
    r = [a.r for a in four.arcs]
    se = max(a.circle.se_r for a in four.arcs)
    assert min(r[1], r[2]) - max(r[0], r[3]) > 3 * se
    assert four.rms_error_mm < res.fit.rms_error_mm < one.rms_mm
