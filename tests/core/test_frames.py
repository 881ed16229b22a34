import numpy as np
import pytest

from sarco_gui.core import frames as F
from sarco_gui.errors import ConfigError


def test_theta_is_clockwise_from_vertical():
    R = F.rot_clockwise_z(90.0)
    np.testing.assert_allclose(R @ [0, 1, 0], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(F.rot_clockwise_z(30.0) @ [0, 1, 0],
                               [np.sin(np.pi / 6), np.cos(np.pi / 6), 0], atol=1e-15)


def test_angle_about_centre_matches_theta_convention():
    pts = np.array([[0, 1], [1, 0], [0, -1], [-1, 0]], float) * 5 + [2, 3]
    np.testing.assert_allclose(F.angle_about_centre_deg(pts, 2, 3), [0, 90, 180, -90])


def test_default_camera_looks_at_the_arch_centre_from_above():
    he = F.HandEye()
    T = F.camera_pose(0.0, he)
    np.testing.assert_allclose(T[:3, 2], [0, -1, 0], atol=1e-15)  # optical axis points down
    np.testing.assert_allclose(T[:3, 0], [1, 0, 0], atol=1e-15)  # image x to the right
    # At θ = 90° the camera sits on the right of the arch looking left, at the same distance.
    T90 = F.camera_pose(90.0, he)
    np.testing.assert_allclose(T90[:3, 2], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(T90[:3, 3], [380, 0, 40], atol=1e-12)


def test_linear_guide_translates_along_z():
    he = F.HandEye()
    np.testing.assert_allclose(F.camera_pose(10, he, z_mm=55)[:3, 3] - F.camera_pose(10, he)[:3, 3],
                               [0, 0, 55])


def test_invert_and_relative_pose_compose():
    he = F.HandEye(translation_mm=(3.0, 350.0, 20.0))
    rng = np.random.default_rng(0)
    p = rng.normal(size=(50, 3)) * 100
    T = F.camera_pose(-27.0, he)
    np.testing.assert_allclose(F.apply(F.invert(T), F.apply(T, p)), p, atol=1e-9)
    rel = F.relative_camera_pose(-27.0, he)
    np.testing.assert_allclose(F.apply(F.camera_pose(0.0, he) @ rel, p), F.apply(T, p), atol=1e-9)


def test_apply_keeps_float32():
    p = np.ones((4, 3), np.float32)
    assert F.apply(np.eye(4), p).dtype == np.float32


@pytest.mark.parametrize("rot", [((1, 0, 0), (0, 1, 0), (0, 0, -1)),  # reflection
                                 ((2, 0, 0), (0, 1, 0), (0, 0, 1)),  # not orthonormal
                                 ((1, 0), (0, 1))])
def test_hand_eye_rejects_improper_rotations(rot):
    with pytest.raises(ConfigError):
        F.HandEye(rotation=rot)


def test_hand_eye_rejects_bad_translation():
    with pytest.raises(ConfigError):
        F.HandEye(translation_mm=(0.0, float("nan"), 0.0))
