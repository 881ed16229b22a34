"""Real clicks drive the real window, when the scan cannot start or its window fails it: devices
that do not open, a session that cannot be written, a window that goes away or freezes."""

import dataclasses

from PySide6.QtCore import Qt

from sarco_gui import records as R
from sarco_gui.app import parse_gui_args
from sarco_gui.config import Config
from sarco_gui.gui.windows.main_window import MainWindow
from sarco_gui.vocabulary import State
from tests.gui.test_scan_window import _engine_in, _window


def test_devices_that_cannot_open_are_reported_and_nothing_is_left_running(qtbot, tmp_path):
    cfg = Config()
    cfg = dataclasses.replace(cfg, devices=dataclasses.replace(
        cfg.devices, motion_port=str(tmp_path / "no-such-port")))
    opts = parse_gui_args(["--sessions-dir", str(tmp_path / "sessions"), "--speed", "max",
                           "--subject", "S-test"])
    win = MainWindow(cfg, opts)
    qtbot.addWidget(win)
    with qtbot.waitSignal(win.scan_finished, timeout=120_000) as sig:
        qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    assert sig.args == ["fault"]
    assert "could not start" in win.message.text() and "no-such-port" in win.message.text()
    assert win.device_lights.states["motion"] == "fault"
    assert "no-such-port" in win.device_lights.labels["motion"].text()
    assert win.start_btn.isEnabled()
    assert list((tmp_path / "sessions").iterdir()) == []  # no empty session folder
    assert not win.summary.isVisible()  # nothing was recorded


def test_the_phantom_option_reaches_the_scan_process(qtbot, tmp_path):
    """``--phantom`` goes from the window to the scan process's devices: a phantom the twin
    does not have is refused there (a known one would only show after a whole scan)."""
    opts = parse_gui_args(["--sessions-dir", str(tmp_path), "--speed", "max",
                           "--phantom", "thigh", "--subject", "S-test"])
    assert opts.phantom == "thigh"
    win = MainWindow(Config(), dataclasses.replace(opts, phantom="no-such-phantom"))
    qtbot.addWidget(win)
    with qtbot.waitSignal(win.scan_finished, timeout=120_000) as sig:
        qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    assert sig.args == ["fault"]
    assert "unknown phantom 'no-such-phantom'" in win.message.text()


def test_a_window_that_goes_away_mid_sweep_aborts_the_scan_and_retracts(qtbot, tmp_path):
    import csv
    import json

    win = _window(qtbot, tmp_path, theta_start_deg=-20.0, theta_end_deg=0.0)
    qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: _engine_in(win, State.SWEEP), timeout=300_000)
    folder = win.launcher.folder
    win.launcher._conn.close()  # as if the window's process had crashed
    win.launcher.wait(120)
    assert win.launcher._proc.exitcode == 0
    meta = json.loads((folder / "session.json").read_text())
    assert meta["state"] == "aborted"
    with open(folder / "telemetry.csv", newline="") as f:
        last = list(csv.DictReader(f))[-1]
    assert float(last["r_mm"]) >= Config().scan.retract_r_mm - 1.0  # retracted


def test_a_scan_that_cannot_write_its_session_says_why(qtbot, tmp_path, monkeypatch):
    import sarco_gui.store.session as session

    real = session.new_session_dir

    def blocked(root, subject):  # a file where the frames folder must go
        d = real(root, subject)
        (d / "frames").write_text("not a folder")
        return d

    monkeypatch.setattr(session, "new_session_dir", blocked)
    win = _window(qtbot, tmp_path)
    with qtbot.waitSignal(win.scan_finished, timeout=120_000) as sig:
        qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    assert sig.args == ["fault"]
    assert "FileExistsError" in win.status.stage_label.text() and win.start_btn.isEnabled()


def test_a_window_that_stops_answering_pauses_the_scan(qtbot, tmp_path):
    """A frozen window cannot take an emergency stop from its button: the scan process lifts
    the probe off when the window's heartbeat stops, and the operator resumes."""
    import time

    win = _window(qtbot, tmp_path, window_timeout_s=2.0,  # a long sweep: 50°
                  theta_start_deg=-41.5, theta_end_deg=8.5)
    seen = []
    win.bridge.record.connect(seen.append)
    qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: _engine_in(win, State.SWEEP), timeout=300_000)
    time.sleep(3.5)  # the GUI thread does nothing: no heartbeat
    qtbot.waitUntil(lambda: win.state == State.PAUSED, timeout=60_000)
    assert "the window did not respond for" in win.message.text()
    assert win.pause_btn.text() == "Resume"
    paused = next(r for r in seen if isinstance(r, R.StateChanged) and r.new == State.PAUSED)
    assert paused.old == State.SWEEP
    # the probe was lifted off the skin (r + 10 mm) before the engine said Paused
    r = [(t.t_s, t.r_mm) for t in seen if isinstance(t, R.TelemetryRecord)
         and paused.t_s - 3.0 <= t.t_s <= paused.t_s]
    assert r[-1][1] - min(v for _, v in r) >= 9.0, r[-5:]
    # the operator resumes: the probe goes back on the skin and the sweep goes on (then the
    # test aborts: the rest of the sweep is the resume tests' business)
    qtbot.mouseClick(win.pause_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: _engine_in(win, State.SWEEP), timeout=120_000)
    with qtbot.waitSignal(win.scan_finished, timeout=300_000) as sig:
        qtbot.mouseClick(win.abort_btn, Qt.MouseButton.LeftButton)
    assert sig.args == ["aborted"]
    resumed = [r for r in seen if isinstance(r, R.StateChanged) and r.t_s > paused.t_s]
    assert [r.new for r in resumed][:2] == [State.APPROACH, State.SWEEP], resumed
