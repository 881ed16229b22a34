"""What the status group says during a scan: progress that never goes back (pause and resume,
an emergency stop), the whole scan's time left from Start, "Paused — press Resume", plots that
go on while paused, and a second scan that starts with nothing of the first on screen."""


from PySide6.QtCore import Qt

from sarco_gui.vocabulary import State
from tests.gui.test_scan_window import _engine_in, _window


def test_progress_never_goes_back_and_the_time_left_shows_from_start(qtbot, tmp_path):
    win = _window(qtbot, tmp_path, theta_start_deg=-20.0, theta_end_deg=0.0)
    values = []
    win.status.progress.valueChanged.connect(values.append)
    finished = []
    win.scan_finished.connect(finished.append)
    qtbot.mouseClick(win.checked_btn, Qt.MouseButton.LeftButton)  # the subject is checked
    qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    # the whole scan's estimate, before any record has come (not only once the sweep starts)
    assert win.status.remaining.text().startswith("about ")
    assert "min" in win.status.remaining.text()
    qtbot.waitUntil(lambda: _engine_in(win, State.CAPTURE), timeout=300_000)
    qtbot.waitUntil(lambda: win.state == State.CAPTURE, timeout=60_000)
    win.redraw_all()
    assert win.status.remaining.text().startswith("about "), "no time left before the sweep"
    qtbot.waitUntil(lambda: _engine_in(win, State.SWEEP), timeout=300_000)
    qtbot.waitUntil(lambda: win.status.progress.value() > 300, timeout=60_000)
    qtbot.mouseClick(win.pause_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: win.state == State.PAUSED, timeout=60_000)
    win.redraw_all()
    assert win.status.stage_label.text() == "Paused — press Resume"
    rows = len(win.model.telemetry)  # the plots go on while paused
    qtbot.waitUntil(lambda: len(win.model.telemetry) > rows + 50, timeout=30_000)
    qtbot.mouseClick(win.pause_btn, Qt.MouseButton.LeftButton)  # resume: the re-approach
    qtbot.waitUntil(lambda: _engine_in(win, State.SWEEP), timeout=120_000)  # and the sweep
    qtbot.waitUntil(lambda: win.state == State.SWEEP, timeout=60_000)
    qtbot.mouseClick(win.abort_btn, Qt.MouseButton.LeftButton)  # the retract and return home
    qtbot.waitUntil(lambda: bool(finished), timeout=300_000)
    assert finished == ["aborted"]
    assert values == sorted(values), f"the progress bar went back: {values}"
    assert values[-1] > 300
    # retracted: the last frame's force is not the force on the subject any more
    win.redraw_all()
    title = win.us_panel.view.getPlotItem().titleLabel.text
    assert "θ" in title and "Fr" not in title, title


def test_an_emergency_stop_keeps_the_bar_and_the_next_scan_starts_clean(qtbot, tmp_path):
    win = _window(qtbot, tmp_path, theta_start_deg=-20.0, theta_end_deg=0.0)
    qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: _engine_in(win, State.SWEEP), timeout=300_000)
    qtbot.waitUntil(lambda: win.status.progress.value() > 300, timeout=60_000)
    with qtbot.waitSignal(win.scan_finished, timeout=120_000) as sig:
        at_stop = win.status.progress.value()
        qtbot.mouseClick(win.estop_btn, Qt.MouseButton.LeftButton)
    assert sig.args == ["emergency-stop"]
    win.redraw_all()
    assert win.status.progress.value() <= at_stop + 60, (at_stop, win.status.progress.value())
    assert win.status.state_label.text() == "Emergency stop"
    assert "saved in" in win.statusBar().currentMessage()

    finished = []
    win.scan_finished.connect(finished.append)
    qtbot.mouseClick(win.checked_btn, Qt.MouseButton.LeftButton)  # the subject is checked
    qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    win.redraw_all()
    s = win.status
    assert s.state_label.text() not in ("Emergency stop", "Fault")
    assert s.progress.value() == 0 and s.stage_label.text().startswith("Connecting")
    assert s.remaining.text().startswith("about ")
    bar = win.statusBar().currentMessage()
    assert "saved in" not in bar and not bar.startswith("Session"), bar
    assert not win.summary.isVisible() and win.message.text() == ""
    assert win.us_panel.view.getPlotItem().titleLabel.text == "Ultrasound"
    assert "fault" not in win.device_lights.states.values()
    assert not win.model.warnings and not win.model.faults
    qtbot.waitUntil(lambda: win.state != State.IDLE, timeout=300_000)
    win.abort_scan()
    qtbot.waitUntil(lambda: bool(finished), timeout=300_000)
