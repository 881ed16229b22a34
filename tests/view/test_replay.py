"""A saved session replayed into the view model shows what the live run showed.

The live model is fed the records the scanning window was sent during the shared short scan
(``scanned_run``) while the session writer wrote its folder; the replayed model reads that
folder. Everything the panels draw must agree, to the precision the writer keeps."""

import csv
import json
import math
import shutil

import numpy as np
import pytest

from sarco_gui import records as R
from sarco_gui.view import Light, ScanView, Topic
from sarco_gui.view.model import CSV_TIME_RESOLUTION_S
from sarco_gui.vocabulary import DeviceKind, Outcome, State


@pytest.fixture(scope="module")
def live(scanned_run):
    _folder, records, cfg = scanned_run
    model = ScanView(cfg)
    for rec in records:
        model.feed(rec)
    return model


@pytest.fixture(scope="module")
def replayed(scanned_run):
    return ScanView.from_session(scanned_run[0])


def test_telemetry_agrees_to_the_writers_precision(live, replayed):
    assert replayed.problems == []
    a, b = live.telemetry.view(), replayed.telemetry.view()
    assert a.shape == b.shape and len(a) > 1000
    # the CSV keeps 0.1 ms, 1 µm, 0.001° and 0.1 mN: half a unit of the last digit
    tol = {"t_s": 5e-5, "r_mm": 5e-4, "theta_deg": 5e-4, "psi_deg": 5e-4, "force_n": 5e-5,
           "force_setpoint_n": 5e-4, "z_mm": 5e-4}
    for name, atol in tol.items():
        x, y = live.columns(name)[0], replayed.columns(name)[0]
        assert np.array_equal(np.isnan(x), np.isnan(y)), name
        assert np.allclose(x, y, atol=atol + 1e-9, equal_nan=True), name


def test_force_before_the_calibration_is_left_out_live_and_replayed_alike(live, replayed):
    cal = live.calibration_t_s
    assert cal is not None and replayed.calibration_t_s == pytest.approx(cal)
    for m in (live, replayed):
        t, f = m.columns("t_s", "force_n")
        shown = np.isfinite(f)
        assert shown.any() and not shown[0]
        assert t[shown].min() > cal and np.all(shown[t > cal + 2 * CSV_TIME_RESOLUTION_S])
        assert np.abs(f[shown]).max() < 10.0  # never the probe's weight


def test_clouds_fit_and_path(live, replayed, scanned_run):
    cfg = scanned_run[2]
    assert len(live.clouds) == len(replayed.clouds) == len(cfg.capture.angles_deg)
    for a, b in zip(live.clouds, replayed.clouds, strict=True):
        assert a.theta_deg == b.theta_deg and a.z_mm == pytest.approx(b.z_mm)
        assert a.points_mm.shape == b.points_mm.shape  # the same points (PLY keeps float32)
        assert np.allclose(a.points_mm, b.points_mm, atol=1e-3)
        assert (np.hypot(a.points_mm[:, 0], a.points_mm[:, 1])
                <= cfg.capture.max_radius_mm + 1e-3).all()
    assert live.fit == replayed.fit and live.fit["arcs"]
    assert np.array_equal(live.points_xy, replayed.points_xy) and len(live.points_xy) > 100
    assert np.array_equal(live.outliers_xy, replayed.outliers_xy)
    # the planned path (path.csv keeps it to 1e-4 mm and degrees)
    assert live.path is not None and replayed.path is not None
    assert np.allclose(live.path.xy_mm, replayed.path.xy_mm, atol=1e-3)
    assert np.allclose(live.path.r_mm, replayed.path.r_mm, atol=1e-4)
    faces = np.hypot(live.path.xy_mm[:, 0], live.path.xy_mm[:, 1])
    assert faces == pytest.approx(live.path.r_mm)


def test_frames_and_the_probe_at_the_last_frame(live, replayed):
    assert live.n_frames == replayed.n_frames > 20
    last = live.frame
    shown = replayed.select_frame(replayed.n_frames - 1)
    assert (shown.position, shown.count, shown.index) == (last.position, last.count, last.index)
    assert np.array_equal(shown.image, last.image)  # PNG is lossless
    assert shown.spacing_mm == pytest.approx(last.spacing_mm)
    for name in ("t_s", "theta_deg", "psi_deg", "r_mm", "force_n"):
        assert getattr(shown, name) == pytest.approx(getattr(last, name), abs=5e-4), name
    p, q = live.frame_pose(), replayed.frame_pose()
    assert (q.x_mm, q.y_mm, q.z_mm, q.axis_deg) == pytest.approx(
        (p.x_mm, p.y_mm, p.z_mm, p.axis_deg), abs=1e-3)
    assert replayed.pose == q  # a review's probe is where the frame was taken


def test_state_outcome_messages_and_lights(live, replayed):
    for m in (live, replayed):
        assert m.state == State.DONE and m.outcome == (Outcome.DONE, "scan complete")
        assert m.stage == "Done: scan complete"
        assert {k: v.state for k, v in m.lights.items()} == dict.fromkeys(DeviceKind, "ok")
    assert live.lights == replayed.lights and live.ports == replayed.ports
    assert live.session_id == replayed.session_id
    assert (live.message, live.warnings, live.faults) == (replayed.message, [], [])


def test_a_doctored_session_obeys_the_same_force_rule(scanned_session, tmp_path):
    """The row stamped with the calibration's own time was read before it (it still holds the
    probe's weight); the CSV rounds that time, so it may sort either side of the float."""
    folder = tmp_path / scanned_session.name
    shutil.copytree(scanned_session, folder, ignore=shutil.ignore_patterns("theta_*.ply"))
    meta = json.loads((folder / "session.json").read_text())
    with open(folder / "telemetry.csv", newline="") as f:
        rows = list(csv.reader(f))
    cal = meta["calibration"]["force"]["t_s"]
    k = min(range(1, len(rows)), key=lambda i: abs(float(rows[i][0]) - cal))
    rows[k][6] = "-3.9000"  # the probe's weight, uncompensated
    with open(folder / "telemetry.csv", "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    meta["calibration"]["force"]["t_s"] = float(rows[k][0]) - 1e-12
    (folder / "session.json").write_text(json.dumps(meta))
    m = ScanView.from_session(folder)
    t, f = m.columns("t_s", "force_n")
    assert math.isnan(f[k - 1]) and np.nanmin(f) > -3.0
    assert any("theta_" in p for p in m.problems)  # the clouds were left out of the copy
    assert m.clouds == [] and m.fit is not None


def test_faults_name_their_device_and_the_port_is_only_a_fallback():
    m = ScanView()
    m.feed(R.SessionStarted(0.0, "s", {"devices": [
        {"device": "motion controller", "transport": "/dev/pts/0", "ok": True, "state": "ok"},
        {"device": "force/torque sensor", "transport": "/dev/pts/1", "ok": True,
         "state": "ok"}]}))
    seen = []
    m.changed.connect(seen.append)
    # the device field decides, whatever the message says
    m.feed(R.FaultRecord(1.0, "watchdog", "no data from the force sensor for 0.2 s (limit "
                         "0.1 s) on /dev/pts/0", "retracted", DeviceKind.ULTRASOUND))
    assert m.lights[DeviceKind.ULTRASOUND].state == "fault"
    assert m.lights[DeviceKind.MOTION].state == "ok"
    assert Topic.DEVICES in seen and Topic.MESSAGES in seen
    # no device field: the port the message names; no port either: no light
    m.feed(R.FaultRecord(2.0, "internal", "cannot write to /dev/pts/1: [Errno 5]", "x"))
    assert m.lights[DeviceKind.FORCE] == Light("fault", "cannot write to /dev/pts/1: [Errno 5]")
    before = dict(m.lights)
    m.feed(R.FaultRecord(3.0, "internal", "the scan process ended unexpectedly (exit code "
                         "-9)", "check the probe"))
    assert m.lights == before
    assert m.message == "Fault: the scan process ended unexpectedly (exit code -9) — check " \
                        "the probe."


def test_reset_forgets_the_scan_and_every_topic_changes():
    m = ScanView()
    m.feed(R.CalibrationRecord(0.0, (0.0, 0.0, 0.0), 0.1))
    m.feed(R.TelemetryRecord(1.0, "Sweep", 150.0, 70.0, 5.0, 1.0, 2.4, 2.5))
    before = dict(m.version)
    m.reset(stage="Connecting …")
    assert len(m.telemetry) == 0 and m.pose is None and m.calibration_t_s is None
    assert m.stage == "Connecting …" and m.state == State.IDLE
    assert all(m.version[t] > before[t] for t in Topic)
