"""The review window's exports besides the report — DICOM, 3D Slicer, CSV, a PACS send — made
off the GUI thread with a progress dialog, each one line in the status bar and one row of the
audit trail; Cancel writes nothing."""

from __future__ import annotations

import json

import pytest
from PySide6.QtCore import QTimer

from sarco_gui.gui.windows.review_window import ReviewWindow
from tests import layered
from tests.store.report_tools import ADA, measured_session

pynetdicom = pytest.importorskip("pynetdicom")


@pytest.fixture
def session(tmp_path, monkeypatch):
    layered.fake_layers(monkeypatch)
    return measured_session(tmp_path / "20261220-100000_PX-7731_abc123")


def _review(qtbot, folder) -> ReviewWindow:
    win = ReviewWindow(folder, operator=ADA)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    return win


def _journal(session):
    path = session.parent / "catalog-journal.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _finish(qtbot, job):
    with qtbot.waitSignal(job.finished, timeout=30000) as sig:
        pass
    return sig.args[0]


def test_csv_and_slicer_exports_write_their_files_and_are_audited(qtbot, session, tmp_path):
    win = _review(qtbot, session)
    job = win.export_csv(tmp_path / "m.csv")
    assert job is not None and job.dialog.isVisible()
    assert win.export_slicer(tmp_path / "x.seq.mha") is None  # one export at a time
    assert not any(a.isEnabled() for a in win.export_actions)
    assert _finish(qtbot, job) == "written"
    assert (tmp_path / "m.csv").read_text().count("\n") > 2
    assert "CSV written" in win.statusBar().currentMessage()
    assert all(a.isEnabled() for a in win.export_actions)
    job = win.export_slicer(tmp_path / "x.seq.mha")
    assert _finish(qtbot, job) == "written" and (tmp_path / "x.seq.mha").is_file()
    kinds = [(e["kind"], e["outcome"], e["operator"]) for e in _journal(session)]
    assert ("csv", "done", ADA) in kinds and ("slicer", "done", ADA) in kinds


def test_cancel_writes_no_dicom_and_says_so(qtbot, session, tmp_path):
    win = _review(qtbot, session)
    out = tmp_path / "dicom"
    job = win.export_dicom(out, deidentify=True)
    job.cancel()  # before the worker's first frame
    assert _finish(qtbot, job) == "cancelled"
    assert not out.exists()
    assert "cancelled" in win.statusBar().currentMessage()
    assert ("dicom (de-identified)", "cancelled") in [
        (e["kind"], e["outcome"]) for e in _journal(session)]


def test_send_to_a_pacs_stores_every_file_and_a_bad_address_is_one_line(qtbot, session):
    from sarco_gui.store.dicom_export import SECONDARY_CAPTURE, US_MULTIFRAME
    from tests.store.test_pacs_scp import Scp

    comprehensive_sr = "1.2.840.10008.5.1.4.1.1.88.33"
    scp = Scp([US_MULTIFRAME, SECONDARY_CAPTURE, comprehensive_sr]).start()
    try:
        win = _review(qtbot, session)
        assert win.send_to_pacs("no-port-here", "NARROW") is None
        assert "PACS address" in win.statusBar().currentMessage()
        ticks = []
        timer = QTimer()
        job = win.send_to_pacs(f"127.0.0.1:{scp.port}", "NARROW")
        timer.timeout.connect(lambda: job.outcome is None and ticks.append(job.dialog.value()))
        timer.start(10)
        assert _finish(qtbot, job) == "written"
        timer.stop()
        assert len(scp.stored) == len(job.result.outcomes) >= 2
        assert "files stored" in win.statusBar().currentMessage()
        assert ticks  # the GUI thread's event loop ran while it sent
    finally:
        scp.stop()
    assert ("pacs", "done") in [(e["kind"], e["outcome"]) for e in _journal(session)]
