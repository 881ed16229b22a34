"""Review and measurement, driven with real mouse clicks on a saved twin session."""

import csv
import hashlib
import json
import shutil

import numpy as np
import pytest
from PySide6.QtCore import QPoint, QPointF, Qt

from sarco_gui.gui.windows.review_window import ReviewWindow
from sarco_gui.gui.windows.session_browser import SessionBrowser


@pytest.fixture
def session(scanned_session, tmp_path):
    """A private copy of the shared scan, so the tests' measurements do not meet."""
    dst = tmp_path / "sessions" / scanned_session.name
    shutil.copytree(scanned_session, dst)
    return dst


def _review(qtbot, folder, operator="op1") -> ReviewWindow:
    win = ReviewWindow(folder, operator=operator)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    return win


def _click_at(qtbot, win: ReviewWindow, x_mm: float, y_mm: float) -> None:
    """A real left click where the frame shows (x_mm, y_mm)."""
    qtbot.wait(20)  # let the view settle its range before mapping
    scene = win.vb.mapViewToScene(QPointF(x_mm, y_mm))
    pos = win.us_view.mapFromScene(scene)
    qtbot.mouseClick(win.us_view.viewport(), Qt.MouseButton.LeftButton, pos=QPoint(pos))


def _bean_curd_column(truth: dict, spacing, offset_mm: float = 1.0):
    """The column ``offset_mm`` in from the bean curd's upper-right corner (or the centre column
    when the corner is outside the frame) and the ground-truth top and bottom there."""
    top = truth["boundaries_mm"]["bean curd top"]
    bot = truth["boundaries_mm"]["bean curd bottom"]
    have = np.flatnonzero(np.isfinite(top) & np.isfinite(bot))
    assert len(have), "the frame shows no bean curd"
    dl = spacing[1]
    c = have[-1] - round(offset_mm / dl) if have[-1] < len(top) - 1 else len(top) // 2
    return int(c), float(top[c]), float(bot[c])


def _frame_with_bean_curd(win: ReviewWindow) -> int:
    for i in range(win.data.n_frames // 3, win.data.n_frames):
        t = win.data.frame_truth(i)
        b = t["boundaries_mm"] if t else {}
        if "bean curd top" in b and np.isfinite(b["bean curd top"]).any():
            return i
    raise AssertionError("no frame crosses the bean curd")


def _hashes(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((folder / "frames").iterdir())}


def test_review_scrubs_frames_with_cursor_and_probe_pose(qtbot, session):
    win = _review(qtbot, session)
    n = win.data.n_frames
    assert n > 20 and win.index == 0
    qtbot.keyClick(win.slider, Qt.Key.Key_End)
    assert win.index == n - 1
    fr = win.data.frames
    assert win.telemetry.cursors[0].value() == pytest.approx(fr["t_s"][n - 1])
    xs, ys = win.scan_plane.probe_item.getData()
    th = np.radians(fr["theta_deg"][n - 1])
    face_centre = ((xs[0] + xs[1]) / 2, (ys[0] + ys[1]) / 2)
    assert face_centre == pytest.approx((fr["r_mm"][n - 1] * np.sin(th),
                                         fr["r_mm"][n - 1] * np.cos(th)), abs=1e-6)
    qtbot.keyClick(win.slider, Qt.Key.Key_Home)
    qtbot.keyClick(win.slider, Qt.Key.Key_PageUp)  # a page forward
    assert 0 < win.index < n - 1
    assert f"frame {win.index + 1} of {n}" in win.frame_label.text()
    with qtbot.waitSignal(win.frame_shown, timeout=5000):
        qtbot.mouseClick(win.play_btn, Qt.MouseButton.LeftButton)
    qtbot.mouseClick(win.play_btn, Qt.MouseButton.LeftButton)
    assert not win._play.isActive()
    # the force plot starts at the sensor's calibration: compensated, in air, about 0 N
    cal = win.data.meta["calibration"]["force"]["t_s"]
    ts, fs = win.telemetry.f_curve.getData()
    assert ts[0] > cal and abs(fs[0]) < 1.0 and abs(fs).max() < 10.0
    # the scan-plane view: the fitted arcs with their centres
    arcs = win.data.fit["arcs"]
    assert len(win.scan_plane.fit_items.centres) == len(arcs) > 0
    assert [tuple(c.getData()[i][0] for i in (0, 1)) for c in win.scan_plane.fit_items.centres] == [
        (a["cx"], a["cy"]) for a in arcs]


def test_bean_curd_measurement_by_clicks_matches_ground_truth_and_undoes(qtbot, session):
    before = _hashes(session)
    win = _review(qtbot, session, operator="op1")
    i = _frame_with_bean_curd(win)
    win.show_frame(i)
    truth = win.data.frame_truth(i)
    spacing = win.data.spacing_mm
    c, top, bot = _bean_curd_column(truth, spacing)
    w = win._shape[1]
    x = (c + 0.5 - w / 2) * spacing[1]
    win.set_site("bean curd 1 mm")
    _click_at(qtbot, win, x, top)
    assert len(win.pending_item.getData()[0]) == 1  # the first point is shown
    _click_at(qtbot, win, x, bot)
    ms = win.book.all()
    assert len(ms) == 1
    m = ms[0]
    assert m.site == "bean curd 1 mm" and m.operator == "op1"
    assert m.frame_index == int(win.data.frames["index"][i])
    assert m.theta_deg == pytest.approx(win.data.frames["theta_deg"][i])
    assert abs(m.thickness_mm - (bot - top)) < 0.2
    assert win.table.rowCount() == 1 and len(win._rois) == 1
    log = (session / "measurements.jsonl").read_text().splitlines()
    assert json.loads(log[-1])["event"] == "add"

    qtbot.keyClick(win, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)  # undo
    assert win.book.all() == [] and win.table.rowCount() == 0 and not win._rois
    qtbot.mouseClick(win.redo_btn, Qt.MouseButton.LeftButton)
    assert [x.id for x in win.book.all()] == [m.id]
    # a second window (another operator, a later day) sees it from the file
    again = _review(qtbot, session, operator="op2")
    assert [(x.id, x.thickness_mm) for x in again.book.all()] == [(m.id, m.thickness_mm)]
    assert _hashes(session) == before  # frames are never touched


def test_move_and_delete_a_measurement(qtbot, session):
    win = _review(qtbot, session)
    i = _frame_with_bean_curd(win)
    win.show_frame(i)
    m = win.add_measurement((100.5, 50.0), (100.5, 150.0))
    dz = win.data.spacing_mm[0]
    assert m.thickness_mm == pytest.approx(100 * dz)
    roi = win._rois[m.id]
    h = roi.handles[1]["item"]
    h.setPos(h.pos() + QPointF(0.0, 10 * dz))  # drag the lower handle 10 rows down
    roi.sigRegionChangeFinished.emit(roi)
    moved = win.book.all()[0]
    assert moved.id == m.id and moved.thickness_mm == pytest.approx(110 * dz, rel=1e-6)
    win.undo()
    assert win.book.all()[0].thickness_mm == pytest.approx(100 * dz)
    win._select(m.id)
    qtbot.mouseClick(win.delete_btn, Qt.MouseButton.LeftButton)
    assert win.book.all() == []
    win.undo()
    assert len(win.book.all()) == 1


def test_statistics_view_and_csv_export(qtbot, session, tmp_path):
    win = _review(qtbot, session, operator="op1")
    fr = win.data.frames
    for op, extra in (("op1", 0.0), ("op2", 2.0)):
        win.operator.setText(op)
        win._operator_changed()
        for k, i in enumerate((5, 10, 15)):
            win.show_frame(i)
            win.add_measurement((50.5, 10.0), (50.5, 100.0 + 10 * k + extra))
    stats = win.open_statistics()
    qtbot.addWidget(stats)
    rows = [(r.site, r.operator) for r in stats.rows]
    assert rows == [("bean curd 1 mm", "op1"), ("bean curd 1 mm", "op2"),
                    ("bean curd 1 mm", "all operators")]
    dz = win.data.spacing_mm[0]
    op1 = stats.rows[0]
    assert op1.n_angles == 3 and op1.mean_mm == pytest.approx(100 * dz)
    assert op1.sd_mm == pytest.approx(10 * dz)
    assert stats.rows[2].mean_mm == pytest.approx(101 * dz)
    assert stats.table.rowCount() == 3 and stats.table.item(2, 1).text() == "all operators"
    out = tmp_path / "stats.csv"
    assert stats.export(out)
    with open(out, newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 3 and float(table[0]["mean_mm"]) == pytest.approx(100 * dz, abs=1e-3)
    assert len(np.unique(fr["theta_deg"][[5, 10, 15]])) == 3


def test_session_browser_lists_and_opens(qtbot, session):
    browser = SessionBrowser(session.parent, operator="op1")
    qtbot.addWidget(browser)
    (session.parent / "not-a-session").mkdir()
    bad = session.parent / "20261212-080000_broken_000000"
    bad.mkdir()
    (bad / "session.json").write_text("{ not json")
    browser.refresh()
    assert browser.table.rowCount() == 2
    texts = {browser.table.item(r, 3).text() for r in range(2)}
    assert texts == {"Done", "Unreadable"}
    row = next(r for r in range(2) if browser.table.item(r, 1).text() == "subj")
    assert browser.table.item(row, 2).text() == "op A"
    assert int(browser.table.item(row, 4).text()) > 20
    win = browser.open_row(row)
    qtbot.addWidget(win)
    assert win.data.n_frames > 20


def test_press_and_drag_measures_too(qtbot, session):
    from PySide6.QtCore import QEvent
    from PySide6.QtGui import QMouseEvent
    from PySide6.QtWidgets import QApplication

    win = _review(qtbot, session)
    win.show_frame(3)
    qtbot.wait(20)
    vp = win.us_view.viewport()
    a = win.us_view.mapFromScene(win.vb.mapViewToScene(QPointF(0.0, 5.0)))
    b = win.us_view.mapFromScene(win.vb.mapViewToScene(QPointF(0.0, 25.0)))
    left, none = Qt.MouseButton.LeftButton, Qt.MouseButton.NoButton

    def send(kind, p, button, buttons):
        pf = QPointF(p)
        ev = QMouseEvent(kind, pf, vp.mapToGlobal(pf), button, buttons,
                         Qt.KeyboardModifier.NoModifier)
        QApplication.sendEvent(vp, ev)

    send(QEvent.Type.MouseButtonPress, a, left, left)
    for k in range(1, 11):
        send(QEvent.Type.MouseMove, a + (b - a) * (k / 10), none, left)
    send(QEvent.Type.MouseButtonRelease, b, left, none)
    ms = win.book.all()
    assert len(ms) == 1 and ms[0].thickness_mm == pytest.approx(20.0, abs=0.2)


def test_force_before_the_calibration_is_not_plotted(qtbot, session):
    """The reading stamped with the calibration's own time was taken before it (it still holds
    the probe's weight); the CSV rounds that time, so it may sort either side of the float."""
    meta = json.loads((session / "session.json").read_text())
    with open(session / "telemetry.csv", newline="") as f:
        rows = list(csv.reader(f))
    cal = meta["calibration"]["force"]["t_s"]
    k = min(range(1, len(rows)), key=lambda i: abs(float(rows[i][0]) - cal))  # its row
    raw = float(rows[k][0])
    rows[k][6] = "-3.9000"  # the probe's weight, uncompensated
    with open(session / "telemetry.csv", "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    meta["calibration"]["force"]["t_s"] = raw - 1e-12  # as the engine's clock had it
    (session / "session.json").write_text(json.dumps(meta))
    win = _review(qtbot, session)
    ts, fs = win.telemetry.f_curve.getData()
    assert ts[0] > raw and fs.min() > -3.0


# --- measuring aids: guides, site list, labels, zoom, shortcuts (issue 15 item 6) ----------

def _send_mouse(win, kind, p, button, buttons):
    from PySide6.QtCore import QEvent  # noqa: F401 - kind is a QEvent.Type
    from PySide6.QtGui import QMouseEvent
    from PySide6.QtWidgets import QApplication

    vp = win.us_view.viewport()
    pf = QPointF(p)
    QApplication.sendEvent(vp, QMouseEvent(kind, pf, vp.mapToGlobal(pf), button, buttons,
                                           Qt.KeyboardModifier.NoModifier))


def _key(qtbot, win, key, modifiers=Qt.KeyboardModifier.NoModifier):
    """A key press where the keyboard is: the window's focus widget (the frame on opening)."""
    qtbot.keyClick(win.focusWidget() or win, key, modifiers)


def _boundaries_at(win, x_mm):
    """The bean curd's top and bottom depth (mm) at lateral x_mm on the shown frame."""
    truth = win.data.frame_truth(win.index)
    c = int(np.floor(x_mm / win.data.spacing_mm[1] + win._shape[1] / 2))
    b = truth["boundaries_mm"]
    return float(b["bean curd top"][c]), float(b["bean curd bottom"][c])


def _pick_corner(qtbot, win, x_mm, y_mm):
    qtbot.mouseClick(win.corner_btn, Qt.MouseButton.LeftButton)
    assert win.corner_btn.isChecked()
    _click_at(qtbot, win, x_mm, y_mm)


def _scene_x(win, x_mm):
    return win.vb.mapViewToScene(QPointF(x_mm, 0.0)).x()


def test_pick_corner_draws_1_3_5_mm_guides_toward_the_block_saved_per_frame(qtbot, session):
    win = _review(qtbot, session, operator="op1")
    i = _frame_with_bean_curd(win)
    win.show_frame(i)
    assert win.guides == {} and not win.flip_btn.isEnabled()
    xc = -8.0  # left of the frame's centre: the block lies toward the right
    top, _ = _boundaries_at(win, xc)
    _pick_corner(qtbot, win, xc, top)
    assert not win.corner_btn.isChecked() and win.book.all() == []  # a corner, not a point
    assert len(win.pending_item.getData()[0]) == 0
    cx = win.corner_item.getData()[0][0]
    assert cx == pytest.approx(xc, abs=0.1)  # where the click landed, to the screen's pixel
    pos = {s: g.value() for s, g in win.guides.items()}
    assert pos == pytest.approx({"bean curd 1 mm": cx + 1, "bean curd 3 mm": cx + 3,
                                 "bean curd 5 mm": cx + 5}, abs=1e-6)
    labels = [win.guides[s].label.toPlainText() for s in ("bean curd 1 mm", "bean curd 3 mm",
                                                           "bean curd 5 mm")]
    assert labels == ["1", "3", "5 mm"]
    assert all(g.isVisible() for g in win.guides.values())
    qtbot.mouseClick(win.flip_btn, Qt.MouseButton.LeftButton)  # the block is on the left
    assert win.guides["bean curd 5 mm"].value() == pytest.approx(cx - 5, abs=1e-6)
    assert win.guides["bean curd 1 mm"].value() == pytest.approx(cx - 1, abs=1e-6)
    # a corner picked right of the centre puts them toward the left by itself
    _pick_corner(qtbot, win, 6.0, top)
    cx = win.corner_item.getData()[0][0]
    assert win.guides["bean curd 3 mm"].value() == pytest.approx(cx - 3, abs=1e-6)
    # kept in the session, per frame and operator
    log = [json.loads(x) for x in (session / "measurements.jsonl").read_text().splitlines()]
    assert [e["event"] for e in log] == ["corner"] * 3
    win.step(1)
    assert win.guides == {}
    win.step(-1)
    assert win.guides["bean curd 3 mm"].value() == pytest.approx(cx - 3, abs=1e-6)
    again = _review(qtbot, session, operator="op1")
    again.show_frame(i)
    assert again.guides["bean curd 3 mm"].value() == pytest.approx(cx - 3, abs=1e-6)
    other = _review(qtbot, session, operator="op2")
    other.show_frame(i)
    assert other.guides == {}
    qtbot.mouseClick(win.clear_guides_btn, Qt.MouseButton.LeftButton)
    assert win.guides == {} and win.corner_item.getData()[0].size == 0


def test_measuring_along_the_guides_advances_the_site_and_labels_beside_each_line(qtbot,
                                                                               session):
    win = _review(qtbot, session, operator="op1")
    win.show_frame(_frame_with_bean_curd(win))
    xc = -8.0
    _pick_corner(qtbot, win, xc, _boundaries_at(win, xc)[0])
    assert win.current_site() == "bean curd 1 mm"
    order = ("bean curd 1 mm", "bean curd 3 mm", "bean curd 5 mm")
    for k, site in enumerate(order):
        x = win.guides[site].value()
        top, bot = _boundaries_at(win, x)
        _click_at(qtbot, win, x, top)
        _click_at(qtbot, win, x, bot)
        m = win.book.all()[-1]
        assert m.site == site and abs(m.thickness_mm - (bot - top)) < 0.2
        # the list moved on to the next site (after the last, back to the first)
        assert win.current_site() == order[(k + 1) % 3]
        assert win.site_list.currentItem().isSelected()
        assert f"✓ {m.thickness_mm:.2f} mm" in win.site_list.item(k).text()
        # the label is beside its line: on the corner's side, clear of both ends (where the
        # boundaries are clicked) and of the line, and short of the next site's guide
        qtbot.wait(10)
        box = win._rois[m.id].text.sceneBoundingRect()
        assert win._rois[m.id].text.toPlainText() == f"{site[10:]}: {m.thickness_mm:.2f} mm"
        line_x = _scene_x(win, x)
        assert box.right() < line_x  # left of the line, toward the corner at the left
        for depth in (top, bot):
            end = win.vb.mapViewToScene(QPointF(x, depth))
            assert not box.adjusted(-4, -4, 4, 4).contains(end)
        assert box.top() > win.vb.mapViewToScene(QPointF(x, top)).y()
        assert box.bottom() < win.vb.mapViewToScene(QPointF(x, bot)).y()
        if k < 2:  # the next site's boundaries, where the next clicks go, are not covered
            nx = _scene_x(win, win.guides[order[k + 1]].value())
            assert not (box.left() <= nx <= box.right())
    assert [m.site for m in win.book.all()] == list(order)


def test_the_site_list_picks_the_site_clicked(qtbot, session):
    """No drop-down: every site is in view and a click takes the one under the pointer."""
    win = _review(qtbot, session)
    win.show_frame(3)
    lst = win.site_list
    for row in (4, 3, 6, 5, 0, 2):
        rect = lst.visualItemRect(lst.item(row))
        qtbot.mouseClick(lst.viewport(), Qt.MouseButton.LeftButton, pos=rect.center())
        assert lst.currentRow() == row and win.current_site() == lst.item(row).data(
            Qt.ItemDataRole.UserRole)
        assert rect.height() > 8 and lst.viewport().rect().contains(rect)  # all in view
    # the thigh's layers advance in order too; a custom site stays
    qtbot.mouseClick(lst.viewport(), Qt.MouseButton.LeftButton,
                     pos=lst.visualItemRect(lst.item(4)).center())  # rectus femoris
    _click_at(qtbot, win, 0.0, 5.0)
    _click_at(qtbot, win, 0.0, 15.0)
    assert win.book.all()[-1].site == "rectus femoris"
    assert win.current_site() == "vastus intermedius"
    qtbot.mouseClick(lst.viewport(), Qt.MouseButton.LeftButton,
                     pos=lst.visualItemRect(lst.item(6)).center())  # custom
    win.label.setText("tendon")
    _click_at(qtbot, win, 2.0, 5.0)
    _click_at(qtbot, win, 2.0, 9.0)
    assert (win.book.all()[-1].site, win.book.all()[-1].label) == ("custom", "tendon")
    assert win.current_site() == "custom"


def test_zoom_controls_wheel_and_pan(qtbot, session):
    from PySide6.QtCore import QEvent
    from PySide6.QtGui import QWheelEvent
    from PySide6.QtWidgets import QApplication

    win = _review(qtbot, session)
    win.show_frame(3)
    qtbot.wait(20)
    assert win.zoom_hint.isVisible() and "wheel: zoom" in win.zoom_hint.text()
    assert "drag: pan" in win.zoom_hint.text()
    assert all(b.isVisible() for b in (win.zoom_in_btn, win.zoom_out_btn, win.fit_btn))

    def width():
        (x0, x1), _ = win.vb.viewRange()
        return x1 - x0

    full = width()
    qtbot.mouseClick(win.zoom_in_btn, Qt.MouseButton.LeftButton)
    assert width() == pytest.approx(full / 1.25, rel=0.02)
    qtbot.mouseClick(win.zoom_out_btn, Qt.MouseButton.LeftButton)
    qtbot.mouseClick(win.zoom_out_btn, Qt.MouseButton.LeftButton)
    assert width() == pytest.approx(full * 1.25, rel=0.02)
    qtbot.mouseClick(win.fit_btn, Qt.MouseButton.LeftButton)
    assert width() == pytest.approx(full, rel=0.01)
    # the wheel zooms about the pointer
    vp = win.us_view.viewport()
    at = QPointF(win.us_view.mapFromScene(win.vb.mapViewToScene(QPointF(0.0, 20.0))))
    QApplication.sendEvent(vp, QWheelEvent(at, vp.mapToGlobal(at), QPoint(0, 0), QPoint(0, 240),
                                           Qt.MouseButton.NoButton,
                                           Qt.KeyboardModifier.NoModifier,
                                           Qt.ScrollPhase.NoScrollPhase, False))
    zoomed = width()
    assert zoomed < 0.9 * full
    # the right button drags the frame: same zoom, moved
    (x0, _), _ = win.vb.viewRange()
    right, none = Qt.MouseButton.RightButton, Qt.MouseButton.NoButton
    a = win.us_view.mapFromScene(win.vb.mapViewToScene(QPointF(0.0, 20.0)))
    b = a + QPoint(60, 0)
    _send_mouse(win, QEvent.Type.MouseButtonPress, a, right, right)
    for k in range(1, 7):
        _send_mouse(win, QEvent.Type.MouseMove, a + (b - a) * (k / 6), none, right)
    _send_mouse(win, QEvent.Type.MouseButtonRelease, b, right, none)
    (x0b, _), _ = win.vb.viewRange()
    assert width() == pytest.approx(zoomed, rel=0.01) and x0b < x0 - 1.0  # content moved right
    assert win.book.all() == []  # panning measured nothing
    qtbot.mouseClick(win.fit_btn, Qt.MouseButton.LeftButton)
    assert width() == pytest.approx(full, rel=0.01)


def test_every_shortcut_the_readme_names_works(qtbot, session):
    win = _review(qtbot, session)
    win.show_frame(5)
    qtbot.wait(20)
    ctrl, shift = Qt.KeyboardModifier.ControlModifier, Qt.KeyboardModifier.ShiftModifier
    m = win.add_measurement((50.5, 10.0), (50.5, 100.0))
    _key(qtbot, win, Qt.Key.Key_Z, ctrl)  # Ctrl+Z: undo
    assert win.book.all() == []
    _key(qtbot, win, Qt.Key.Key_Z, ctrl | shift)  # Ctrl+Shift+Z: redo
    assert [x.id for x in win.book.all()] == [m.id]
    _key(qtbot, win, Qt.Key.Key_Z, ctrl)
    _key(qtbot, win, Qt.Key.Key_Y, ctrl)  # Ctrl+Y: redo too
    assert [x.id for x in win.book.all()] == [m.id]
    win._select(m.id)
    _key(qtbot, win, Qt.Key.Key_Delete)  # Delete: the selected line
    assert win.book.all() == []
    _key(qtbot, win, Qt.Key.Key_Right)  # → / ←: next and previous frame
    assert win.index == 6
    _key(qtbot, win, Qt.Key.Key_Left)
    assert win.index == 5
    _key(qtbot, win, Qt.Key.Key_Space)  # Space: play and pause
    assert win.play_btn.isChecked() and win._play.isActive()
    _key(qtbot, win, Qt.Key.Key_Space)
    assert not win.play_btn.isChecked() and not win._play.isActive()
    win.show_frame(5)
    _click_at(qtbot, win, 0.0, 5.0)  # Esc: forget a first point ...
    assert len(win.pending_item.getData()[0]) == 1
    _key(qtbot, win, Qt.Key.Key_Escape)
    assert len(win.pending_item.getData()[0]) == 0
    _click_at(qtbot, win, 0.0, 15.0)
    assert win.book.all() == []  # a new first point, not a measurement
    _key(qtbot, win, Qt.Key.Key_Escape)
    qtbot.mouseClick(win.corner_btn, Qt.MouseButton.LeftButton)  # ... or stop picking a corner
    _key(qtbot, win, Qt.Key.Key_Escape)
    assert not win.corner_btn.isChecked() and not win.vb.picking_corner

    def width():
        (x0, x1), _ = win.vb.viewRange()
        return x1 - x0

    full = width()
    _key(qtbot, win, Qt.Key.Key_Equal, ctrl)  # Ctrl+= zooms in, Ctrl+− out, Ctrl+0 fits
    assert width() == pytest.approx(full / 1.25, rel=0.02)
    _key(qtbot, win, Qt.Key.Key_Minus, ctrl)
    _key(qtbot, win, Qt.Key.Key_Minus, ctrl)
    assert width() == pytest.approx(full * 1.25, rel=0.02)
    _key(qtbot, win, Qt.Key.Key_0, ctrl)
    assert width() == pytest.approx(full, rel=0.01)


def test_statistics_window_closes_with_its_button_and_with_esc(qtbot, session):
    from PySide6.QtWidgets import QApplication

    win = _review(qtbot, session)
    win.show_frame(5)
    win.add_measurement((50.5, 10.0), (50.5, 100.0))
    stats = win.open_statistics()
    qtbot.addWidget(stats)
    qtbot.waitUntil(lambda: QApplication.activeWindow() is stats)  # it has the keyboard
    qtbot.keyClick(stats.focusWidget() or stats, Qt.Key.Key_Escape)
    assert not stats.isVisible()
    stats = win.open_statistics()
    qtbot.addWidget(stats)
    qtbot.waitExposed(stats)
    assert stats.close_btn.isVisible()
    qtbot.mouseClick(stats.close_btn, Qt.MouseButton.LeftButton)
    assert not stats.isVisible()
