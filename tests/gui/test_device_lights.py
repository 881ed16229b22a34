"""The device lights name the device a message is about."""

import pytest

from sarco_gui.gui.widgets.device_lights import DeviceLights


@pytest.mark.parametrize("message, key", [
    ("no data from the force sensor for 0.20 s (limit 0.1 s)", "force"),
    ("no data from the motion controller for 0.31 s (limit 0.1 s)", "motion"),
    ("no data from the ultrasound for 0.50 s (limit 0.35 s)", "ultrasound"),
    ("motion controller fault E_OVERCURRENT", "motion"),
    ("depth camera: no frame within 5 s", "camera"),
    ("force/torque sensor: /dev/ttyUSB1: could not open port", "force"),
    ("the motion controller stopped answering the force sensor's clock", "motion"),
    ("fit implausible", None),
])
def test_a_message_names_its_device(message, key):
    assert DeviceLights.device_named(message) == key


def test_lights_follow_the_scan(qtbot):
    lights = DeviceLights("simulated device")
    qtbot.addWidget(lights)
    assert set(lights.states.values()) == {"off"}
    lights.show_statuses([{"device": "motion controller", "ok": True, "state": "ok (v1)"},
                          {"device": "force/torque sensor", "ok": False,
                           "state": "FAILED: no such port"}])
    assert lights.states == {"motion": "ok", "force": "fault", "camera": "off",
                             "ultrasound": "off"}
    assert lights.fault("no data from the ultrasound for 0.50 s") == "ultrasound"
    assert lights.states["ultrasound"] == "fault"
    assert "0.50 s" in lights.labels["ultrasound"].text()
    lights.reset()
    assert set(lights.states.values()) == {"off"}
