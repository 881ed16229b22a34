"""The device lights show the view model's lights: a fault turns the light of the device its
``device`` field names red; only a fault without one falls back to the port in its message."""

import pytest

from sarco_gui import records as R
from sarco_gui.gui.widgets.device_lights import DeviceLights
from sarco_gui.view import ScanView
from sarco_gui.vocabulary import DeviceKind, FaultKind

STATUSES = [
    {"device": "motion controller", "transport": "/dev/pts/0", "ok": True,
     "state": "ok (sarco-mc-sim 1.0, status streaming)"},
    {"device": "force/torque sensor", "transport": "/dev/pts/1", "ok": True,
     "state": "ok (26 frames, Fy -3.73 N raw)"},
    {"device": "depth camera", "transport": "pyrealsense2 software device", "ok": True,
     "state": "ok"},
    {"device": "ultrasound", "transport": "in-process", "ok": True, "state": "ok (12 frames/s)"},
]


@pytest.fixture
def lights(qtbot):
    model = ScanView()
    widget = DeviceLights(model, "simulated device")
    qtbot.addWidget(widget)
    model.feed(R.SessionStarted(0.0, "s1", {"devices": STATUSES}))
    widget.refresh()
    return model, widget


def _faulty(widget) -> list[str]:
    return [k for k, v in widget.states.items() if v == "fault"]


@pytest.mark.parametrize("message, device", [
    # the wording no longer matters: "calibrating the force sensor" is about the axes
    ("calibrating the force sensor: axes still moving after 20 s", DeviceKind.MOTION),
    ("no data from the motion controller for 0.31 s (limit 0.1 s)", DeviceKind.MOTION),
    ("no force readings in the last 0.5 s", DeviceKind.FORCE),
    ("no depth frame from camera 123456 within 5 s", DeviceKind.CAMERA),
    ("no OpenIGTLink server at 127.0.0.1:18944 (connection refused)", DeviceKind.ULTRASOUND),
])
def test_a_fault_lights_the_device_it_names(lights, message, device):
    model, widget = lights
    assert set(widget.states.values()) == {"ok"}
    model.feed(R.FaultRecord(5.0, FaultKind.DEVICE, message, "retracted", device))
    widget.refresh()
    assert _faulty(widget) == [device]
    assert message in widget.labels[device].text()


def test_without_a_device_the_port_in_the_message_decides(lights):
    model, widget = lights
    model.feed(R.FaultRecord(5.0, FaultKind.ERROR, "cannot write to /dev/pts/1: [Errno 5] "
                             "Input/output error", "retracted"))
    widget.refresh()
    assert _faulty(widget) == [DeviceKind.FORCE]
    model.feed(R.FaultRecord(6.0, FaultKind.INTERNAL, "the scan process ended unexpectedly "
                             "(exit code -9)", "check the probe before moving the subject"))
    assert not widget.refresh()  # no device, no port: no light changes
    assert _faulty(widget) == [DeviceKind.FORCE]


def test_lights_follow_the_scan(qtbot):
    model = ScanView()
    widget = DeviceLights(model, "simulated device")
    qtbot.addWidget(widget)
    assert set(widget.states.values()) == {"off"} and set(widget.states) == set(DeviceKind)
    model.feed(R.SessionStarted(0.0, "s1", {"devices": [
        {"device": "motion controller", "ok": True, "state": "ok (v1)"},
        {"device": "force/torque sensor", "ok": False, "state": "FAILED: no such port"}]}))
    assert widget.refresh()
    assert widget.states == {"motion": "ok", "force": "fault", "camera": "off",
                             "ultrasound": "off"}
    assert "FAILED: no such port" in widget.labels[DeviceKind.FORCE].text()
    model.feed(R.FaultRecord(1.0, FaultKind.FIT_IMPLAUSIBLE, "fit implausible", "no contact"))
    assert not widget.refresh()
    model.reset()
    widget.refresh()
    assert set(widget.states.values()) == {"off"}
