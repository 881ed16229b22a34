"""Contact model, gravity compensation, and the F/T twin through the real driver."""

import numpy as np
import pytest

from sarco_gui.core.kinematics import probe_pose
from sarco_gui.devices.force import GravityModel, calibrate_gravity
from sarco_gui.devices.sim.phantoms import GELATIN_3PCT, SKIN, get_model
from sarco_gui.devices.sim.tissue import ContactModel, indentation
from tests.devices.conftest import both_links, homed


@pytest.mark.parametrize("tissue", [GELATIN_3PCT, SKIN])
def test_contact_model_gives_2_5_n_at_its_predicted_indentation(tissue):
    m = ContactModel(tissue)
    delta = m.indentation_for(2.5)
    assert 1.0 < delta < 5.0  # a few mm, as an ultrasound probe at 2.5 N
    assert m.static_force(delta) == pytest.approx(2.5, rel=1e-12)
    # held at that indentation, the viscoelastic force relaxes to it
    f = [m.step(delta, 0.001) for _ in range(20000)]
    assert f[0] > 2.5 * 1.1 and f[-1] == pytest.approx(2.5, rel=1e-3)
    assert m.step(-1.0, 0.001) == 0.0  # no contact, no pull


def test_softer_gelatin_indents_more_than_thigh_skin():
    assert ContactModel(GELATIN_3PCT).indentation_for(2.5) > ContactModel(SKIN).indentation_for(2.5)


def test_indentation_geometry_of_a_normal_probe():
    model = get_model("bean-curd")
    cx, cy = model.outline.cx, model.outline.cy
    # straight above the phantom centre, face 2 mm below the surface
    pose = probe_pose(0.0, 0.0, 0.0)
    pose = type(pose)(cx, cy + model.outline.a - 2.0, 0.0, 0.0)
    d, (nx, ny) = indentation(pose, model.outline)
    assert d == pytest.approx(2.0, abs=1e-6)  # the face centre is the deepest point
    assert (nx, ny) == pytest.approx((0.0, 1.0), abs=1e-6)


def test_gravity_calibration_recovers_mass_and_bias():
    rng = np.random.default_rng(0)
    true = GravityModel((0.2, -0.3, 0.1), 0.35)
    angles = np.linspace(-60, 60, 13)
    # in air the reading is bias + weight, i.e. what compensation would subtract
    raw = np.array([-true.compensate((0, 0, 0), a) for a in angles])
    raw += rng.normal(0, 0.05, raw.shape)
    est = calibrate_gravity(raw, angles)
    assert est.mass_kg == pytest.approx(0.35, abs=0.01)
    np.testing.assert_allclose(est.bias_n, true.bias_n, atol=0.05)
    for a, f in zip(angles, raw, strict=True):
        assert abs(est.radial(f, a)) < 0.2
    with pytest.raises(ValueError):
        calibrate_gravity(raw[:3], [0, 1, 2])


@both_links
def test_twin_in_air_reads_weight_bias_and_noise(sim_devices):
    d = homed(sim_devices)
    d.sleep(0.5)
    f = d.force
    samples = np.array([w.force for _, w in list(f._recent)[-200:]])
    assert samples[:, 1].std() == pytest.approx(0.05, rel=0.3)  # σ ≈ 0.05 N
    # θ = ψ = 0: the probe's weight pulls along −y of the sensor
    assert samples[:, 1].mean() == pytest.approx(-0.35 * 9.81 - 0.34, abs=0.1)
    assert f.lost == 0 and f.parser.crc_errors == 0


@both_links
def test_twin_calibrate_then_press_to_2_5_n(sim_devices):
    d = homed(sim_devices)
    readings, angles = [], []
    for psi in (-30, -15, 0, 15, 30):  # in air, r retracted
        d.motion.move(psi=psi)
        d.motion.wait_idle()
        d.sleep(0.2)
        readings.append(d.force.mean_force(0.1))
        angles.append(d.motion.status.theta_deg + d.motion.status.psi_deg)
    grav = calibrate_gravity(np.array(readings), np.array(angles))
    assert grav.mass_kg == pytest.approx(0.35, abs=0.02)
    model = d.world.model
    delta = ContactModel(model.surface).indentation_for(2.5)
    # On the line through the arch centre O and the phantom centre C the surface normal is
    # radial, so with ψ = 0 the r axis moves the probe straight along the normal: there r
    # sets the indentation directly (elsewhere ψ must tilt the probe and r is not along it).
    ol = model.outline
    theta = float(np.degrees(np.arctan2(-ol.cx, -ol.cy)))
    r_surface = ol.a - float(np.hypot(ol.cx, ol.cy))
    psi = 0.0
    d.motion.move(theta=theta, psi=psi, z=150)
    d.motion.wait_idle()
    d.motion.move(r=r_surface - delta)
    d.motion.wait_idle()
    d.sleep(10.0)  # let the gelatin relax
    radial = grav.radial(d.force.mean_force(0.5), theta + psi)
    assert radial == pytest.approx(2.5, abs=0.08)
    assert d.world.force.last_indentation_mm == pytest.approx(delta, abs=0.01)


@both_links
def test_force_spike_and_dropout_faults(sim_devices):
    d = homed(sim_devices)
    d.world.inject("force-spike", newtons=15.0, duration_s=0.02)
    d.sleep(0.01)
    assert d.force.latest.fy > 8
    d.world.inject("force-dropout", duration_s=0.3)
    d.sleep(0.2)
    assert d.force.age_s() >= 0.19
    d.sleep(0.2)
    assert d.force.age_s() < 0.01


@both_links
def test_subject_moving_changes_the_contact(sim_devices):
    d = homed(sim_devices)
    ol = d.world.model.outline
    theta = float(np.degrees(np.arctan2(-ol.cx, -ol.cy)))
    r_surface = ol.a - float(np.hypot(ol.cx, ol.cy))
    d.motion.move(theta=theta, psi=0.0, z=150, r=r_surface - 2.0)
    d.motion.wait_idle()
    d.sleep(1.0)
    before = d.world.force.last_indentation_mm
    # the subject shifts 3 mm towards the probe along its axis: 3 mm deeper
    t = np.deg2rad(theta)
    d.world.inject("subject-moves", shift_mm=(3.0 * np.sin(t), 3.0 * np.cos(t)))
    d.sleep(0.1)
    assert d.world.force.last_indentation_mm == pytest.approx(before + 3.0, abs=0.05)
    assert d.force.latest.fy > 2.0  # a jump the engine's subject-moved check can see


def test_centre_ray_is_the_general_ray_intersection():
    """The force twin's shortcut gives ray_hit's numbers exactly, rotated outline included."""
    rng = np.random.default_rng(3)
    for name in ("bean-curd", "thigh"):
        ol = get_model(name).outline
        a = rng.uniform(0, 2 * np.pi, 500)
        dx, dy = np.cos(a), np.sin(a)
        assert np.array_equal(ol.centre_ray(dx, dy), ol.ray_hit(ol.cx, ol.cy, dx, dy))
