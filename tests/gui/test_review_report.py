"""The review window's Export report …: the PDF made off the GUI thread with a progress dialog
that cancels it, on a small layered session two clinicians measured."""

import pytest
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import QPushButton

from sarco_gui.gui.windows.review_window import ReviewWindow
from tests import layered
from tests.store.report_tools import ADA, SUBJECT, measured_session, pdf_text
from tests.test_cli_export_report import journal


@pytest.fixture
def session(tmp_path, monkeypatch):
    layered.fake_layers(monkeypatch)  # the window's own profile: the layered stand-in
    return measured_session(tmp_path / "20261220-100000_PX-7731_abc123")


def _review(qtbot, folder) -> ReviewWindow:
    win = ReviewWindow(folder, operator=ADA)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    return win


def test_export_report_runs_off_the_gui_thread_with_progress(qtbot, session, tmp_path):
    win = _review(qtbot, session)
    out = tmp_path / "report.pdf"
    job = win.export_report(out)
    assert job is not None and job.dialog.isVisible() and not win.report_btn.isEnabled()
    assert win.export_report(out) is None  # one at a time
    ticks = []  # the GUI thread's event loop while the report is made
    timer = QTimer()
    timer.timeout.connect(lambda: job.outcome is None and  # the dialog, until it is closed
                          ticks.append((job.dialog.value(), job.dialog.labelText())))
    timer.start(10)
    with qtbot.waitSignal(job.finished, timeout=20000) as sig:
        pass
    timer.stop()
    assert sig.args == ["written"] and win.report_export is None and win.report_btn.isEnabled()
    assert job._thread.name == "export-report" and not job.running()
    assert len(ticks) >= 10  # the GUI thread was free all along
    values = [v for v, _ in ticks]
    assert values == sorted(values) and any(0 < v < 1000 for v in values)
    assert any(t.startswith("Making the report: drawing frame") for _, t in ticks)
    msg = win.statusBar().currentMessage()
    assert msg.startswith(f"Report written: {out} (") and "pages)" in msg
    text = pdf_text(out)
    assert f"Subject {SUBJECT}" in text and f"{ADA} 6 15.20 0.95" in text
    ev = journal(tmp_path)  # audited under the review's operator
    assert [(e["kind"], e["outcome"], e["operator"], e["destination"]) for e in ev] == [
        ("report", "done", ADA, str(out))]


def test_cancel_in_the_progress_dialog_writes_nothing(qtbot, session, tmp_path):
    win = _review(qtbot, session)
    out = tmp_path / "report.pdf"
    job = win.export_report(out)
    cancel = next(b for b in job.dialog.findChildren(QPushButton) if b.text() == "Cancel")
    with qtbot.waitSignal(job.finished, timeout=20000) as sig:
        qtbot.mouseClick(cancel, Qt.MouseButton.LeftButton)
    assert sig.args == ["cancelled"]
    assert win.statusBar().currentMessage() == "Report cancelled: nothing was written"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["catalog-journal.jsonl",
                                                               session.name])
    assert [(e["kind"], e["outcome"], e["operator"]) for e in journal(tmp_path)] == [
        ("report", "cancelled", ADA)]


def test_a_report_that_cannot_be_written_says_why(qtbot, session, tmp_path):
    win = _review(qtbot, session)
    job = win.export_report(tmp_path / "missing" / "report.pdf")
    with qtbot.waitSignal(job.finished, timeout=20000) as sig:
        pass
    assert sig.args == ["failed"]
    assert win.statusBar().currentMessage() == (
        f"Report not written: {tmp_path / 'missing' / 'report.pdf'}: no folder "
        f"{tmp_path / 'missing'}")
    assert win.report_action.isEnabled()
    assert [e["outcome"] for e in journal(tmp_path)] == ["failed"]
