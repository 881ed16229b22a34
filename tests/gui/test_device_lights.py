"""The device lights name the device a message is about (messages as the drivers and the engine
write them)."""

import pytest

from sarco_gui.gui.widgets.device_lights import DeviceLights

STATUSES = [
    {"device": "motion controller", "transport": "/dev/pts/0", "ok": True,
     "state": "ok (sarco-mc-sim 1.0, status streaming)"},
    {"device": "force/torque sensor", "transport": "/dev/pts/1", "ok": True,
     "state": "ok (26 frames, Fy -3.73 N raw)"},
    {"device": "depth camera", "transport": "pyrealsense2 software device", "ok": True,
     "state": "ok"},
    {"device": "ultrasound", "transport": "in-process", "ok": True, "state": "ok (12 frames/s)"},
]


@pytest.mark.parametrize("message, key", [
    ("no data from the force sensor for 0.20 s (limit 0.1 s)", "force"),
    ("no data from the motion controller for 0.31 s (limit 0.1 s)", "motion"),
    ("no data from the ultrasound for 0.50 s (limit 0.35 s)", "ultrasound"),
    ("motion controller fault E_OVERCURRENT", "motion"),
    ("motion controller line /dev/pts/0 lost: device reports readiness to read but returned "
     "no data", "motion"),
    ("calibrating the force sensor: axes still moving after 20 s", "motion"),
    ("no force readings in the last 0.5 s from /dev/pts/1", "force"),
    ("cannot write to /dev/pts/1: [Errno 5] Input/output error", "force"),
    ("no depth frame from camera 123456 within 5 s", "camera"),
    ("no OpenIGTLink server at 127.0.0.1:18944 (connection refused)", "ultrasound"),
    ("motion controller: cannot open serial port /tmp/x: [Errno 2] could not open port "
     "/tmp/x: [Errno 2] No such file or directory: '/tmp/x'", "motion"),
    ("force/torque sensor: cannot open serial port /tmp/x: [Errno 2] No such file or "
     "directory: '/tmp/x'", "force"),
])
def test_a_message_is_put_on_its_device(qtbot, message, key):
    lights = DeviceLights("simulated device")
    qtbot.addWidget(lights)
    lights.show_statuses(STATUSES)
    assert lights.fault(message) == key
    assert lights.states[key] == "fault"
    assert [k for k, v in lights.states.items() if v == "fault"] == [key]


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
    assert "0.50 s" in lights.labels["ultrasound"].text()
    assert lights.fault("fit implausible, no contact made") is None
    lights.reset()
    assert set(lights.states.values()) == {"off"}
