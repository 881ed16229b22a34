"""The end-of-scan summary: frames kept and dropped, θ range, force mean ± SD and range, the
folder, and every warning of the scan (alike ones once, with their count)."""

import json

from PySide6.QtCore import Qt

from sarco_gui import records as R
from sarco_gui.gui.widgets.status import SummaryBox
from sarco_gui.store.session import SessionWriter
from sarco_gui.store.summary import summarize
from tests.gui.test_scan_window import _window


def test_the_summary_lists_what_was_recorded_and_every_warning(qtbot, tmp_path):
    """A stepwise sweep whose force never settles within an impossible tolerance: a warning at
    the approach and one at every point — the summary lists them once, with their count."""
    win = _window(qtbot, tmp_path, mode="stepwise", theta_start_deg=-1.0, theta_end_deg=0.0,
                  settle_tolerance_n=1e-4, settle_timeout_s=1.0, point_settle_timeout_s=0.5)
    with qtbot.waitSignal(win.scan_finished, timeout=300_000) as sig:
        qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    assert sig.args == ["done"]
    (folder,) = tmp_path.iterdir()
    s = summarize(folder)
    meta = json.loads((folder / "session.json").read_text())
    box = win.summary
    assert box.isVisible() and " dropped" in box.text.text()
    lines = box.text.text().splitlines()
    th = s["theta_range_deg"]
    assert lines[1] == (f"{s['n_frames']} frames over θ {th[0]:.1f} … {th[1]:.1f}° kept, "
                        f"{s['n_frames_dropped']} dropped")
    assert s["n_frames_dropped"] == sum(w.get("kind") == R.FRAME_DROPPED
                                        for w in meta["warnings"])
    f = s["force"]
    assert lines[2] == (f"radial force in the sweep {f['mean_n']:.2f} ± {f['sd_n']:.2f} N "
                        f"(range {f['min_n']:.2f} – {f['max_n']:.2f} N)")
    assert box.folder_text.text() == str(folder) and box.folder_text.isReadOnly()
    assert box.open_folder_btn.isVisible()
    items = [box.warnings.item(i).text() for i in range(box.warnings.count())]
    assert box.warnings.isVisible() and items, items
    settles = sum("did not settle" in w["message"] for w in meta["warnings"])
    assert settles >= 3  # the approach's and every point's
    assert f"{settles}× force did not settle within … s (… N)" in items, items
    if s["n_frames_dropped"] > 1:
        assert (f"{s['n_frames_dropped']}× frame at t = … s has no pose within 40 ms: "
                "not recorded") in items, items
    assert sum(int(i.split("×")[0]) if "×" in i else 1 for i in items) == len(meta["warnings"])
    assert box.warnings_label.text() == f"Warnings ({len(meta['warnings'])}):"


def test_dropped_frames_are_counted_and_alike_warnings_grouped(qtbot, tmp_path):
    folder = tmp_path / "session"
    w = SessionWriter(folder)
    w(R.SessionStarted(0.0, "abc", {"subject": "s"}))
    for t in (10.0, 10.2, 11.4):
        w(R.WarningRecord(t, f"frame at t = {t:.2f} s has no pose within 40 ms: not recorded",
                          R.FRAME_DROPPED))
    w(R.WarningRecord(12.0, "force did not settle within 10 s (2.47 N)"))
    w(R.SessionClosed(13.0, "done", "scan complete"))
    s = summarize(folder)
    assert s["n_frames_dropped"] == 3 and s["warnings"] == 4
    box = SummaryBox()
    qtbot.addWidget(box)
    box.show_session(folder)
    assert box.text.text().splitlines()[1] == "0 frames kept, 3 dropped"
    assert [box.warnings.item(i).text() for i in range(box.warnings.count())] == [
        "3× frame at t = … s has no pose within 40 ms: not recorded",
        "force did not settle within 10 s (2.47 N)"]
