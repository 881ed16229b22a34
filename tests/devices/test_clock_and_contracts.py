import time

import pytest

from sarco_gui.devices.camera import RealSenseCamera
from sarco_gui.devices.force import ForceSensor
from sarco_gui.devices.motion import MotionController
from sarco_gui.devices.protocols import DepthCamera, ForceTorqueSensor, MotionAxes
from sarco_gui.devices.sim.clock import SimClock, parse_speed
from sarco_gui.devices.transport import SerialTransport
from tests.devices.conftest import both_links


def test_lockstep_clock_steps_every_registered_twin():
    c = SimClock(None, step_s=0.001)
    seen = []
    c.register(lambda t, dt: seen.append(dt))
    c.sleep(0.0105)
    assert c.now() == pytest.approx(0.0105)
    assert len(seen) == 11 and sum(seen) == pytest.approx(0.0105)


def test_fast_clock_runs_in_the_background():
    c = SimClock(20.0).start()
    try:
        t0 = c.now()
        c.sleep(0.5)  # half a simulated second
        assert c.now() - t0 >= 0.5
        time.sleep(0.05)
        assert c.now() > t0 + 0.5
    finally:
        c.stop()


def test_a_failing_twin_does_not_stop_time():
    c = SimClock(None)
    c.register(lambda t, dt: 1 / 0)
    c.sleep(0.003)
    assert c.now() == pytest.approx(0.003) and len(c.errors) == 3


@pytest.mark.parametrize("text,value", [("max", None), ("MAX", None), ("10", 10.0), (2, 2.0)])
def test_parse_speed(text, value):
    assert parse_speed(text) == value


@pytest.mark.parametrize("text", ["0", "fast", "-1", "5000"])
def test_parse_speed_rejects(text):
    with pytest.raises(ValueError):
        parse_speed(text)


@both_links
def test_real_drivers_and_twins_satisfy_the_same_protocols(sim_devices):
    assert isinstance(sim_devices.motion, MotionAxes)
    assert isinstance(sim_devices.force, ForceTorqueSensor)
    assert isinstance(sim_devices.camera, DepthCamera)
    assert isinstance(MotionController(SerialTransport("/dev/null")), MotionAxes)
    assert isinstance(ForceSensor(SerialTransport("/dev/null")), ForceTorqueSensor)
    assert isinstance(RealSenseCamera(), DepthCamera)
