"""Real clicks and keys on the real windows, for what keeps the subject safe: the emergency stop
from every window open during a scan, the pseudonym locked while scanning and asked for before
it, one wording for every emergency stop and no Start until the subject has been checked."""

import json
import shutil

import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QApplication, QDialog, QMessageBox

from sarco_gui import records as R
from sarco_gui.app import parse_gui_args
from sarco_gui.config import Config
from sarco_gui.gui.windows.main_window import MainWindow
from sarco_gui.vocabulary import FaultKind, Outcome, State
from tests.gui.test_scan_window import _engine_in, _window

LEFT = Qt.MouseButton.LeftButton
ESTOP_MESSAGE = ("Emergency stop: all axes stopped and the probe retracted. Check the subject "
                 "before the next scan.")


def _bring_to_front(qtbot, w) -> None:
    w.raise_()
    w.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is w, timeout=10_000)


# --- item: the emergency stop from every window -----------------------------------------------
@pytest.mark.parametrize("how", ["review-esc", "review-button", "browser-esc",
                                 "browser-button", "statistics-esc", "dialog-esc"])
def test_the_emergency_stop_works_from_the_windows_open_during_a_scan(qtbot, tmp_path,
                                                                      scanned_session, how):
    """"Review sessions …" stays enabled during a scan: with a window it opens in front, Esc
    and that window's own button stop the scan (they did nothing: the sweep went on)."""
    shutil.copytree(scanned_session, tmp_path / scanned_session.name)
    win = _window(qtbot, tmp_path, theta_start_deg=-20.0, theta_end_deg=0.0)
    qtbot.mouseClick(win.start_btn, LEFT)
    qtbot.mouseClick(win.review_btn, LEFT)  # open during the scan
    browser = win.review_windows[-1]
    qtbot.addWidget(browser)
    browser.table.selectRow(next(i for i, s in enumerate(browser.sessions)
                                 if s.folder.name == scanned_session.name))
    qtbot.mouseClick(browser.open_btn, LEFT)
    review = browser.reviews[-1]
    qtbot.addWidget(review)
    front = {"review": review, "browser": browser}.get(how.split("-")[0])
    if how.startswith("statistics"):
        qtbot.mouseClick(review.stats_btn, LEFT)
        front = review._stats
        qtbot.addWidget(front)
    elif how.startswith("dialog"):  # Esc would close a dialog: during a scan it stops first
        front = QDialog(review)
        front.open()
    qtbot.waitExposed(front)
    # one case stops the sweep itself; the others stop the scan as soon as it moves (the same
    # stop, and the test is not spent waiting for the sweep)
    stage = State.SWEEP if how == "review-esc" else State.CAPTURE
    qtbot.waitUntil(lambda: _engine_in(win, stage), timeout=300_000)
    _bring_to_front(qtbot, front)
    with qtbot.waitSignal(win.scan_finished, timeout=120_000) as sig:
        if how.endswith("esc"):
            qtbot.keyClick(front.focusWidget() or front, Qt.Key.Key_Escape)
        else:
            assert front.estop_btn.isEnabled()
            qtbot.mouseClick(front.estop_btn, LEFT)
    assert sig.args == [Outcome.EMERGENCY_STOP], win.outcome
    assert "retracted" in win.outcome[1]
    assert front.isVisible()  # Esc stopped the scan; it closed nothing
    # between scans the buttons are off and Esc is the windows' own again
    assert not review.estop_btn.isEnabled() and not browser.estop_btn.isEnabled()
    assert not win.estop.armed
    if how.startswith("dialog"):
        qtbot.keyClick(front, Qt.Key.Key_Escape)
        assert not front.isVisible()  # between scans Esc closes it again


def test_between_scans_esc_is_left_to_the_windows(qtbot, tmp_path):
    win = _window(qtbot, tmp_path, subject=None)
    qtbot.mouseClick(win.start_btn, LEFT)  # no pseudonym: a question box
    box = win.subject_question
    qtbot.waitExposed(box)
    qtbot.keyClick(box, Qt.Key.Key_Escape)  # closes it (No): no scan runs, nothing to stop
    qtbot.waitUntil(lambda: not box.isVisible())
    assert win.launcher is None and win.start_btn.isEnabled()


# --- item: the pseudonym --------------------------------------------------------------------
def test_subject_and_operator_cannot_be_edited_during_a_scan(qtbot, tmp_path):
    win = _window(qtbot, tmp_path, subject="S-001", theta_start_deg=-10.0, theta_end_deg=0.0)
    win.operator.setText("op A")
    qtbot.mouseClick(win.start_btn, LEFT)
    qtbot.waitUntil(lambda: _engine_in(win, State.CAPTURE), timeout=300_000)
    for field, text in ((win.subject, "S-001"), (win.operator, "op A")):
        qtbot.mouseClick(field, LEFT)
        qtbot.keyClicks(field, "X")
        qtbot.keyClick(field, Qt.Key.Key_Backspace)
        qtbot.keyClick(field, Qt.Key.Key_Backspace)
        assert field.text() == text and not field.isEnabled()
    with qtbot.waitSignal(win.scan_finished, timeout=300_000):
        qtbot.mouseClick(win.abort_btn, LEFT)
    meta = json.loads((win.launcher.folder / "session.json").read_text())
    assert (meta["subject"], meta["operator"]) == (win.subject.text(), win.operator.text())
    qtbot.keyClicks(win.subject, "b")  # editable again between scans
    assert win.subject.text() == "S-001b"


def test_the_pseudonym_starts_empty_and_start_asks_before_scanning_without_one(qtbot, tmp_path):
    win = _window(qtbot, tmp_path, subject=None)
    assert win.subject.text() == "" and win.subject.placeholderText()  # nothing remembered
    qtbot.mouseClick(win.start_btn, LEFT)
    box = win.subject_question
    assert isinstance(box, QMessageBox) and box.isVisible()
    assert box.text() == "Scan without a subject pseudonym?"
    qtbot.mouseClick(box.button(QMessageBox.StandardButton.No), LEFT)
    assert win.launcher is None and win.start_btn.isEnabled()  # no scan
    qtbot.keyClicks(win.subject, "anonymous")  # the old default is no pseudonym either
    qtbot.mouseClick(win.start_btn, LEFT)
    box = win.subject_question
    assert box is not None and box.isVisible()
    with qtbot.waitSignal(win.scan_finished, timeout=300_000) as sig:
        qtbot.mouseClick(box.button(QMessageBox.StandardButton.Yes), LEFT)
        assert win.launcher is not None and win.launcher.subject == "anonymous"
        qtbot.waitUntil(lambda: win.launcher.state != State.IDLE, timeout=300_000)
        qtbot.mouseClick(win.abort_btn, LEFT)
    assert sig.args == [Outcome.ABORTED]


def test_autostart_without_a_pseudonym_does_not_ask(qtbot, tmp_path):
    """``--autostart`` calls ``start_scan``: the operator chose to start, nothing may wait for
    a click (an unattended run); the field then shows what the session saves."""
    win = _window(qtbot, tmp_path, subject=None)
    with qtbot.waitSignal(win.scan_finished, timeout=300_000):
        win.start_scan()
        assert win.subject_question is None and not win.findChildren(QMessageBox)
        assert win.launcher.subject == "anonymous" == win.subject.text()
        win.abort_scan()


# --- item: one wording, and the subject checked before the next scan ---------------------------
def test_after_an_emergency_stop_start_waits_until_the_subject_is_checked(qtbot, tmp_path):
    win = _window(qtbot, tmp_path, theta_start_deg=-20.0, theta_end_deg=0.0)
    qtbot.mouseClick(win.start_btn, LEFT)
    qtbot.waitUntil(lambda: _engine_in(win, State.SWEEP), timeout=300_000)
    with qtbot.waitSignal(win.scan_finished, timeout=120_000):
        qtbot.mouseClick(win.estop_btn, LEFT)
    win.redraw_all()
    assert win.status.state_label.text() == "Emergency stop"
    assert win.message.text() == ESTOP_MESSAGE
    stage = win.status.stage_label.text()
    assert stage.startswith("Emergency stop (pressed in the app)"), stage
    assert "FAULT" not in win.message.text() + stage and "→" not in win.message.text()
    assert not win.start_btn.isEnabled() and win.checked_btn.isVisible()
    stopped = win.launcher
    qtbot.mouseClick(win.start_btn, LEFT)  # disabled: nothing happens
    assert win.launcher is stopped and win.subject_question is None
    qtbot.mouseClick(win.checked_btn, LEFT)
    assert win.start_btn.isEnabled() and not win.checked_btn.isVisible()
    assert not win.pause_btn.isEnabled() and not win.estop.armed


def test_the_controllers_emergency_stop_reads_the_same(qtbot, tmp_path, scanned_session):
    """The controller's own e-stop input (fed as the scan process reports it) reads as the
    app's does; only the source, a detail, differs."""
    from sarco_gui.runner import ScanLauncher

    win = MainWindow(Config(), parse_gui_args(["--sessions-dir", str(tmp_path)]))
    qtbot.addWidget(win)
    win.show()
    win.launcher = ScanLauncher(Config(), tmp_path)  # as if it had run: never started
    win.launcher.folder = scanned_session
    why = "emergency stop (the controller's e-stop input)"
    for rec in (R.StateChanged(1.0, State.SWEEP, State.EMERGENCY_STOP, why),
                R.FaultRecord(1.1, FaultKind.ESTOP, why,
                              "all axes stopped and the probe retracted", "motion"),
                R.SessionClosed(2.0, Outcome.EMERGENCY_STOP,
                                f"{why} — all axes stopped and the probe retracted")):
        win.on_record(rec)
    win.redraw_all()
    assert win.status.state_label.text() == "Emergency stop"
    assert win.message.text() == ESTOP_MESSAGE
    assert win.status.stage_label.text().startswith("Emergency stop (the controller's")
    assert not win.start_btn.isEnabled()
    qtbot.mouseClick(win.checked_btn, LEFT)
    assert win.start_btn.isEnabled()
