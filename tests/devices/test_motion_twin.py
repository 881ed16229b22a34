"""The motion controller twin through the real driver: dynamics, limits, safety, stream."""

import pytest

from sarco_gui.errors import DeviceError
from tests.devices.conftest import both_links, homed

pytestmark = both_links  # every test here is a contract test of the driver and the twin


def test_home_and_move_reach_targets(sim_devices):
    d = homed(sim_devices)
    d.motion.move(z=150, theta=-40, r=120, psi=5)
    st = d.motion.wait_idle(30)
    d.sleep(0.2)  # servo lag settles
    st = d.motion.status
    assert st.z_mm == pytest.approx(150, abs=0.01) and st.theta_deg == pytest.approx(-40, abs=0.01)
    assert st.r_mm == pytest.approx(120, abs=0.01) and st.psi_deg == pytest.approx(5, abs=0.01)
    assert not st.flag("fault") and st.flag("homed")


def test_motion_respects_velocity_limit(sim_devices):
    d = homed(sim_devices)
    t0 = d.now()
    d.motion.move(theta=-40)
    d.motion.wait_idle(30)
    assert d.now() - t0 >= 40 / 15.0  # θ v_max 15°/s


def test_status_stream_is_at_least_100_hz(sim_devices):
    d = sim_devices
    n0, t0 = d.motion.stats.status_lines, d.now()
    d.sleep(1.0)
    rate = (d.motion.stats.status_lines - n0) / (d.now() - t0)
    assert rate >= 100
    assert d.motion.stats.lost == 0 and d.motion.stats.corrupted == 0


def test_commands_beyond_soft_limits_are_refused(sim_devices):
    d = homed(sim_devices)
    with pytest.raises(DeviceError, match="LIMIT theta"):
        d.motion.move(theta=75)
    with pytest.raises(ValueError, match="unknown axis"):
        d.motion.move(x=3)


def test_not_homed_and_not_enabled_are_refused(sim_devices):
    with pytest.raises(DeviceError, match="NOTENABLED"):
        sim_devices.motion.home()
    sim_devices.motion.enable()
    with pytest.raises(DeviceError, match="NOTHOMED"):
        sim_devices.motion.move(theta=1)


def test_velocity_command_lapses_without_refresh(sim_devices):
    d = homed(sim_devices)
    d.motion.velocity(r=-5.0)
    d.sleep(0.05)
    assert d.motion.status.vr_mm_s < -1
    d.sleep(0.3)
    assert abs(d.motion.status.vr_mm_s) < 0.01  # stopped by the firmware's 100 ms deadline
    assert d.motion.status.fault == "NONE"


def test_host_lost_during_velocity_control_retracts_r(sim_devices):
    d = homed(sim_devices)
    d.motion.move(r=100)
    d.motion.wait_idle()
    d.motion.velocity(r=-2.0)  # the host is controlling r ...
    d.sleep(0.6)  # ... and then says nothing for 0.5 s
    assert d.motion.status.fault == "HOST_LOST"
    d.sleep(8.0)
    assert d.motion.status.r_mm == pytest.approx(180.0, abs=0.1)  # off the skin, on its own


def test_stalled_axis_gives_following_error_fault(sim_devices):
    d = homed(sim_devices)
    d.world.inject("axis-stall", axis="theta")
    d.motion.move(theta=-30)
    with pytest.raises(DeviceError, match="FOLLOWING_THETA"):
        d.motion.wait_idle(10)


def test_emergency_stop_within_one_control_period(sim_devices):
    d = homed(sim_devices)
    d.motion.move(theta=-40)
    d.sleep(1.0)
    assert abs(d.motion.status.vtheta_deg_s) > 10
    d.motion.emergency_stop()
    d.sleep(0.01)
    st = d.motion.status
    assert st.flag("estop") and not st.flag("enabled") and abs(st.vtheta_deg_s) < 0.5
    with pytest.raises(DeviceError, match="FAULT ESTOP"):
        d.motion.enable()
    d.motion.reset()
    d.motion.enable()


def test_unplugged_line_stops_the_stream(sim_devices):
    d = sim_devices
    d.sleep(0.05)
    assert d.motion.status_age_s() < 0.02
    d.world.inject("serial-unplug")
    d.sleep(0.2)
    assert d.motion.status_age_s() >= 0.19  # the engine's watchdog reads this
    with pytest.raises(DeviceError, match="did not answer"):
        d.motion.stop()


def test_garbled_line_is_detected(sim_devices):
    d = sim_devices
    d.world.inject("serial-garble", p=0.01)
    d.sleep(1.0)
    assert d.motion.stats.corrupted > 10
    assert d.motion.status is not None  # good lines still come through
