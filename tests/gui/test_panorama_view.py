"""The review's panorama page (CSA), driven with real mouse events on small synthetic
panoramas whose region is known exactly (tests/panoramas.py) in small layered sessions
(tests/layered.py)."""

import json
import math
import time

import numpy as np
import pytest
from PySide6.QtCore import QEvent, QPoint, QPointF, Qt
from PySide6.QtGui import QMouseEvent
from PySide6.QtWidgets import QApplication

from sarco_gui.gui.windows.review_window import ReviewWindow
from sarco_gui.store.measurements import MeasurementBook, read_measurements, read_outlines
from tests import layered, panoramas
from tests.panoramas import TRUTH

LEFT, NONE = Qt.MouseButton.LeftButton, Qt.MouseButton.NoButton
CTRL, SHIFT = Qt.KeyboardModifier.ControlModifier, Qt.KeyboardModifier.ShiftModifier


@pytest.fixture
def session(tmp_path, monkeypatch):
    layered.fake_layers(monkeypatch)
    return layered.write_session(tmp_path / "20261220-100000_subj_abc123", n_frames=6)


@pytest.fixture
def with_panorama(session):
    return panoramas.write_panorama(session)


def _review(qtbot, folder, operator="dr A") -> ReviewWindow:
    win = ReviewWindow(folder, operator=operator)
    qtbot.addWidget(win)
    win.resize(1400, 900)
    win.show()
    qtbot.waitExposed(win)
    return win


def _panorama(qtbot, win):
    p = win.show_panorama()
    qtbot.wait(30)  # the view settles its range before points are mapped
    return p


def _at(panel, xy) -> QPoint:
    """Where the panorama shows the plane point ``xy`` (mm), in the view's widget."""
    return QPoint(panel.plot.mapFromScene(panel.vb.mapViewToScene(QPointF(*xy))))


def _click(qtbot, panel, xy) -> None:
    qtbot.mouseClick(panel.plot.viewport(), LEFT, pos=_at(panel, xy))


def _send(panel, kind, p: QPoint, button, buttons) -> None:
    vp = panel.plot.viewport()
    pf = QPointF(p)
    QApplication.sendEvent(vp, QMouseEvent(kind, pf, vp.mapToGlobal(pf), button, buttons,
                                           Qt.KeyboardModifier.NoModifier))


def _drag(panel, path) -> None:
    """A real press, moves and release of the left button along ``path`` (mm points), the
    moves 11 ms apart (pyqtgraph takes at most one move every 10 ms, as from a real mouse)."""
    pts = [_at(panel, xy) for xy in path]
    _send(panel, QEvent.Type.MouseButtonPress, pts[0], LEFT, LEFT)
    for p in pts[1:]:
        time.sleep(0.011)
        _send(panel, QEvent.Type.MouseMove, p, NONE, LEFT)
    _send(panel, QEvent.Type.MouseButtonRelease, pts[-1], LEFT, NONE)


def _double_click(panel, xy) -> None:
    """A double-click as Qt delivers one to a widget: press, release, double-click, release."""
    p = _at(panel, xy)
    for kind, buttons in ((QEvent.Type.MouseButtonPress, LEFT),
                          (QEvent.Type.MouseButtonRelease, NONE),
                          (QEvent.Type.MouseButtonDblClick, LEFT),
                          (QEvent.Type.MouseButtonRelease, NONE)):
        _send(panel, kind, p, LEFT, buttons)


def _key(qtbot, win, key, modifiers=Qt.KeyboardModifier.NoModifier):
    qtbot.keyClick(win.focusWidget() or win, key, modifiers)


def test_a_polygon_clicked_on_the_true_outline_gives_its_area_within_2_percent(
        qtbot, with_panorama):
    win = _review(qtbot, with_panorama)
    panel = _panorama(qtbot, win)
    assert panel.model.available and panel.image.isVisible()
    panel.set_tool("polygon")
    panel.set_region("bean curd")
    truth = TRUTH.polygon(per_arc=24)
    for xy in truth:
        _click(qtbot, panel, xy)
    assert len(panel.drawing.points) == len(truth)
    assert "cm²" in panel.draw_text.toPlainText()  # the area so far, live
    _key(qtbot, win, Qt.Key.Key_Return)  # Enter closes the outline
    (o,) = win.book.outlines()
    true_cm2 = TRUTH.area_mm2() / 100
    assert o.region == "bean curd" and o.operator == "dr A" and len(o.polygon_mm) == 48
    assert abs(o.area_cm2 - true_cm2) / true_cm2 < 0.02
    ev = json.loads((with_panorama / "measurements.jsonl").read_text().splitlines()[-1])
    assert (ev["event"], ev["action"], ev["outline"]["panorama"]) == \
        ("outline", "add", panoramas.BUILT_AT)
    assert read_measurements(with_panorama) == ([], [])  # lines readers see no change
    assert panel.table.rowCount() == 1 and "bean curd" in panel.table.item(0, 0).text()
    assert panel.table.item(0, 1).text() == f"{o.area_cm2:.2f}"


def test_the_image_is_placed_in_robot_mm_with_y_up_and_the_aspect_locked(qtbot, with_panorama):
    win = _review(qtbot, with_panorama)
    panel = _panorama(qtbot, win)
    grid = panel.model.grid
    rows, cols = grid.shape
    for c, r in ((0, 0), (cols - 1, 0), (0, rows - 1), (cols - 1, rows - 1), (123, 45)):
        q = panel.image.mapToParent(QPointF(c + 0.5, r + 0.5))  # the pixel's centre
        assert (q.x(), q.y()) == pytest.approx(tuple(grid.to_plane([[c, r]])[0]), abs=1e-9)
    assert not panel.vb.yInverted() and panel.vb.state["aspectLocked"]
    # what is bright on the screen is the region: a point inside it and one outside
    img = panel.image.image
    for xy, bright in (((0.0, -5.0), True), ((0.0, -12.0), False)):
        c, r = grid.to_pixels([xy])[0]
        assert (img[int(round(r)), int(round(c)), 0] == 200) == bright
    # transparent where no frame covers the plane
    assert img[0, 0, 3] == 0 and img[rows // 2, cols // 2, 3] == 255
    px_w, px_h = panel.vb.viewPixelSize()
    assert px_w == pytest.approx(px_h, rel=1e-6)


def test_a_freehand_trace_closes_and_is_thinned(qtbot, with_panorama):
    win = _review(qtbot, with_panorama)
    panel = _panorama(qtbot, win)
    panel.set_tool("freehand")
    panel.set_region("custom")
    qtbot.keyClicks(panel.label_edit, "blocks")
    qtbot.keyClick(panel.label_edit, Qt.Key.Key_Backspace)  # the name's, not the outline's
    assert panel.label_edit.text() == "block"
    dense = TRUTH.polygon(per_arc=40)  # a trace: 80 mouse moves
    _drag(panel, [*dense, dense[0]])
    (o,) = win.book.outlines()
    assert o.region == "custom" and o.label == "block" and panel.operator_label.text() == "dr A"
    assert 8 < len(o.polygon_mm) < len(dense)  # thinned, to half a screen pixel
    assert abs(o.area_cm2 - TRUTH.area_mm2() / 100) / (TRUTH.area_mm2() / 100) < 0.02
    assert panel.selected == o.id


def test_undo_and_redo_are_one_stack_with_the_lines(qtbot, with_panorama):
    win = _review(qtbot, with_panorama)
    panel = _panorama(qtbot, win)
    panel.set_tool("polygon")
    for xy in ((-10, -10), (10, -10), (10, 0)):
        _click(qtbot, panel, xy)
    _key(qtbot, win, Qt.Key.Key_Return)
    (tri,) = win.book.outlines()
    assert tri.area_cm2 == pytest.approx(1.0, rel=0.01)  # clicks land on screen pixels
    win.pages.setCurrentIndex(0)
    line = win.add_measurement((40.5, 4.0), (40.5, 30.0))
    _key(qtbot, win, Qt.Key.Key_Z, CTRL)  # the line first ...
    assert win.book.all() == [] and len(win.book.outlines()) == 1
    win.show_panorama()
    _key(qtbot, win, Qt.Key.Key_Z, CTRL)  # ... then the outline
    assert win.book.outlines() == [] and panel.shown == [] and panel.table.rowCount() == 0
    _key(qtbot, win, Qt.Key.Key_Z, CTRL | SHIFT)  # redo: the outline is back
    assert [o.id for o in win.book.outlines()] == [tri.id] and len(panel.shown) == 1
    qtbot.mouseClick(panel.redo_btn, LEFT)  # and the line
    assert [m.id for m in win.book.all()] == [line.id]
    events = [json.loads(x) for x in (with_panorama / "measurements.jsonl").read_text()
              .splitlines()]
    assert [(e["event"], e.get("action"), e["cause"]) for e in events] == [
        ("outline", "add", "edit"), ("add", None, "edit"), ("delete", None, "undo"),
        ("outline", "delete", "undo"), ("outline", "add", "redo"), ("add", None, "redo")]


def test_a_dragged_vertex_moves_the_outline_and_its_area_follows(qtbot, with_panorama):
    win = _review(qtbot, with_panorama)
    panel = _panorama(qtbot, win)
    sq = win.book.add_outline("rectus femoris", [(-10, -20), (10, -20), (10, 0), (-10, 0)])
    panel.refresh()
    _click(qtbot, panel, (0.0, -20.0))  # on its lower edge: selected
    assert panel.selected == sq.id and len(panel.vertex_item.getData()[0]) == 4
    # drag the corner (10, 0) to (20, 0): the square becomes a trapezoid of 5 cm²
    path = [(10.0 + k, 0.0) for k in np.linspace(0, 10, 11)]
    pts = [_at(panel, xy) for xy in path]
    _send(panel, QEvent.Type.MouseButtonPress, pts[0], LEFT, LEFT)
    for p in pts[1:6]:
        time.sleep(0.011)
        _send(panel, QEvent.Type.MouseMove, p, NONE, LEFT)
    path_item, text = panel._items[sq.id]
    assert "RF 4.5" in text.toPlainText()  # live, half-way: (20 + 25) / 2 · 20 / 100
    for p in pts[6:]:
        time.sleep(0.011)
        _send(panel, QEvent.Type.MouseMove, p, NONE, LEFT)
    _send(panel, QEvent.Type.MouseButtonRelease, pts[-1], LEFT, NONE)
    moved = win.book.get_outline(sq.id)
    assert moved.area_cm2 == pytest.approx(5.0, abs=0.02)
    assert moved.polygon_mm[3] == (-10.0, 0.0) and moved.polygon_mm[0] == (-10.0, -20.0)
    assert moved.polygon_mm[2][0] == pytest.approx(20.0, abs=0.1)
    _key(qtbot, win, Qt.Key.Key_Z, CTRL)
    assert win.book.get_outline(sq.id).area_cm2 == pytest.approx(4.0)
    # the left button away from the outline pans the view (and edits nothing)
    (x0, _), _ = panel.vb.viewRange()
    _drag(panel, [(-25.0, 3.0), (-20.0, 3.0), (-15.0, 3.0)])
    (x0b, _), _ = panel.vb.viewRange()
    assert x0b < x0 - 5 and win.book.get_outline(sq.id).area_cm2 == pytest.approx(4.0)


def test_outlines_are_back_after_the_review_is_closed_and_opened_again(qtbot, with_panorama):
    win = _review(qtbot, with_panorama, operator="dr A")
    panel = _panorama(qtbot, win)
    panel.set_tool("polygon")
    for xy in ((-10, -10), (10, -10), (10, 0)):
        _click(qtbot, panel, xy)
    _double_click(panel, (-10, 0))  # the last point, and the outline closes
    (o,) = win.book.outlines()
    assert len(o.polygon_mm) == 4 and o.area_cm2 == pytest.approx(2.0, rel=0.01)  # no double
    win.close()
    again = _review(qtbot, with_panorama, operator="dr A")
    p2 = _panorama(qtbot, again)
    assert [(s.id, s.kind) for s in p2.shown] == [(o.id, "mine")]
    assert p2._items[o.id][1].toPlainText() == f"bean curd {o.area_cm2:.2f} cm²"
    other = _review(qtbot, with_panorama, operator="dr B")
    p3 = _panorama(qtbot, other)
    assert [(s.id, s.kind, s.text) for s in p3.shown] == [(o.id, "other", "")]
    _click(qtbot, p3, (0.0, -10.0))
    assert p3.selected == o.id and not p3.delete_btn.isEnabled()  # not theirs to delete


def test_bad_outlines_are_refused_with_a_message_and_nothing_is_recorded(qtbot, with_panorama):
    win = _review(qtbot, with_panorama)
    panel = _panorama(qtbot, win)
    panel.set_tool("polygon")
    _click(qtbot, panel, (-10, -10))
    _click(qtbot, panel, (10, -10))
    _key(qtbot, win, Qt.Key.Key_Return)
    assert "at least 3" in win.statusBar().currentMessage() and panel.drawing is not None
    for xy in ((-10, 0), (10, 0)):  # a bow tie: the edges cross
        _click(qtbot, panel, xy)
    _key(qtbot, win, Qt.Key.Key_Return)
    msg = win.statusBar().currentMessage()
    assert "crosses itself near x = 0.0, y = -5.0 mm" in msg and "\n" not in msg
    _key(qtbot, win, Qt.Key.Key_Backspace)  # the last point taken back: a triangle
    _key(qtbot, win, Qt.Key.Key_Return)
    (o,) = win.book.outlines()
    assert o.area_cm2 == pytest.approx(1.0, rel=0.01)
    panel.set_tool("polygon")
    _click(qtbot, panel, (0, 0))
    _key(qtbot, win, Qt.Key.Key_Escape)  # Esc drops a drawing
    assert panel.drawing is None and len(win.book.outlines()) == 1
    with pytest.raises(ValueError, match="crosses itself"):
        win.book.move_outline(o.id, [(-10, -10), (10, 0), (10, -10), (-10, 0)])


def _proposed(session):
    return panoramas.write_panorama(session, outlines={"bean curd": TRUTH.polygon(40)})


def test_the_automatic_outline_is_proposed_once_and_accepted_or_rejected(qtbot, session):
    _proposed(session)
    win = _review(qtbot, session, operator="dr A")
    panel = _panorama(qtbot, win)
    (auto,) = win.book.outlines()
    assert auto.operator == "auto (csa 1.0)" and auto.panorama == panoramas.BUILT_AT
    assert [(s.id, s.kind) for s in panel.shown] == [(auto.id, "proposal")]
    assert panel._items[auto.id][1].toPlainText().startswith("auto bean curd 3.6")
    _click(qtbot, panel, (0.0, -5.0))  # inside it: selected
    assert panel.selected == auto.id and panel.accept_btn.isEnabled()
    qtbot.mouseClick(panel.accept_btn, LEFT)
    mine = next(o for o in win.book.outlines() if o.operator == "dr A")
    assert mine.polygon_mm == auto.polygon_mm and mine.region == "bean curd"
    assert [(s.id, s.kind) for s in panel.shown] == [(mine.id, "mine")]
    review = {panel.table.item(r, 2).text(): panel.table.item(r, 3).text()
              for r in range(panel.table.rowCount())}
    assert review == {"auto (csa 1.0)": "accepted", "dr A": "accepted auto"}
    _key(qtbot, win, Qt.Key.Key_Z, CTRL)  # undo the accept: pending again
    assert [s.kind for s in panel.shown] == ["proposal"]
    panel.select(auto.id)
    _key(qtbot, win, Qt.Key.Key_Delete)  # Delete rejects a proposal
    assert win.book.review(auto.id).verdict == "reject" and panel.shown == []
    win.close()
    again = _review(qtbot, session, operator="dr A")  # recorded once: not proposed again
    p2 = _panorama(qtbot, again)
    assert [o.id for o in again.book.outlines()] == [auto.id] and p2.shown == []
    other = _review(qtbot, session, operator="dr B")  # another clinician: theirs to review
    assert [s.kind for s in _panorama(qtbot, other).shown] == ["proposal"]


def test_editing_an_automatic_outline_accepts_it_as_edited(qtbot, session):
    _proposed(session)
    win = _review(qtbot, session)
    panel = _panorama(qtbot, win)
    (auto,) = win.book.outlines()
    panel.select(auto.id)
    corner = auto.polygon_mm[0]  # the outer arc's first point: pulled outward by 2 mm
    _drag(panel, [corner, (corner[0] - 1, corner[1] + 1), (corner[0] - 2, corner[1] + 2)])
    mine = next(o for o in win.book.outlines() if not o.automatic)
    assert win.book.review(auto.id).accepted_as == mine.id
    assert mine.area_cm2 > auto.area_cm2 and win.book.get_outline(auto.id) == auto
    assert mine.polygon_mm[0][0] == pytest.approx(corner[0] - 2, abs=0.1)


def test_a_damaged_panorama_json_or_png_gives_one_clear_line(qtbot, with_panorama):
    (with_panorama / "panorama.json").write_text('{"origin_mm": [0, 0], "pixel_mm": ', "utf-8")
    win = _review(qtbot, with_panorama)
    panel = _panorama(qtbot, win)
    msg = win.statusBar().currentMessage()
    assert msg.startswith("Panorama not shown: ") and "panorama.json: damaged" in msg
    assert "\n" not in msg and "Traceback" not in msg
    assert not panel.model.available and not panel.tool_btns["polygon"].isEnabled()
    assert panel.build_btn.isEnabled() and panel.build_btn.text() == "Build panorama …"
    assert "damaged" in panel.pano_info.text()
    panoramas.write_panorama(with_panorama)
    (with_panorama / "panorama.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    panel.reload()
    assert "panorama.png: cannot be read" in win.statusBar().currentMessage()
    panoramas.write_panorama(with_panorama, shape=(10, 10))  # png and json disagree
    js = json.loads((with_panorama / "panorama.json").read_text())
    js["shape"] = [20, 10]
    (with_panorama / "panorama.json").write_text(json.dumps(js))
    panel.reload()
    assert "10 × 10 pixels, but panorama.json says 10 × 20" in win.statusBar().currentMessage()
    # a damaged automatic outline is not proposed, and says so
    panoramas.write_panorama(with_panorama, outlines={"bean curd": [[0, 0], [1, 1]],
                                                      "biceps": TRUTH.polygon(8)})
    panel.reload()
    assert panel.model.available and panel.shown == []
    msg = win.statusBar().currentMessage()
    assert "outline of bean curd: an outline needs at least 3" in msg and "'biceps'" in msg


def test_build_panorama_runs_off_the_gui_thread_with_progress_and_cancel(qtbot, session,
                                                                         monkeypatch):
    win = _review(qtbot, session)
    panel = _panorama(qtbot, win)
    assert not panel.model.available and panel.build_btn.text() == "Build panorama …"
    assert "No panorama yet" in panel.pano_info.text()
    dlg = panel.build()
    assert dlg is not None and dlg.isVisible()
    qtbot.waitUntil(lambda: panel.build_job is None, timeout=20000)
    assert (session / "panorama.png").is_file() and panel.model.available
    assert panel.build_btn.text() == "Rebuild panorama …"
    assert win.statusBar().currentMessage().startswith("Panorama built")
    proposals = [s for s in panel.shown if s.kind == "proposal"]
    assert {s.outline.region for s in proposals} == set(
        panel.model.info.meta["areas_cm2"])  # the layered frames' fat and RF, proposed
    before = (session / "panorama.json").read_bytes()

    import threading
    started = threading.Event()

    def slow(folder, progress, cancelled):  # a build that only ends when cancelled
        from sarco_gui.errors import SarcoError
        started.set()
        while not cancelled():
            progress("compounding the frames", 0.3)
            threading.Event().wait(0.01)
        raise SarcoError("panorama cancelled: nothing was written")

    from sarco_gui.view import csa
    monkeypatch.setattr(csa.PanoramaBuild, "__init__", _with_make(slow))
    dlg = panel.build()
    assert started.wait(5)
    qtbot.waitUntil(lambda: dlg.value() == 300, timeout=3000)
    assert "compounding the frames" in dlg.labelText()
    dlg.cancel()
    qtbot.waitUntil(lambda: panel.build_job is None, timeout=5000)
    assert "cancelled" in win.statusBar().currentMessage()
    assert (session / "panorama.json").read_bytes() == before and panel.model.available


def _with_make(make):
    from sarco_gui.view.csa import PanoramaBuild

    original = PanoramaBuild.__init__

    def init(self, folder, make_=None):
        original(self, folder, make)
    return init


def test_statistics_show_the_csa_per_region_and_operator_and_export_it(qtbot, with_panorama,
                                                                       tmp_path):
    a, b = MeasurementBook(with_panorama, "dr A"), MeasurementBook(with_panorama, "dr B")
    sq = [(-10, -20), (10, -20), (10, 0), (-10, 0)]
    a.add_outline("rectus femoris", sq)
    a.add_outline("rectus femoris", [(x * 1.1, y) for x, y in sq])
    b.add_outline("rectus femoris", [(x * 1.05, y) for x, y in sq])
    a.add_outline("subcutaneous fat", [(x, y * 0.5) for x, y in sq])
    b.add_outline("subcutaneous fat", [(x, y * 0.45) for x, y in sq])
    win = _review(qtbot, with_panorama, operator="dr A")
    stats = win.panorama.window_.open_statistics()
    qtbot.addWidget(stats)
    cells = [[stats.csa_table.item(r, c).text() for c in range(5)]
             for r in range(stats.csa_table.rowCount())]
    assert cells[:3] == [["subcutaneous fat", "dr A", "1", "2.00", "—"],
                         ["subcutaneous fat", "dr B", "1", "1.80", "—"],
                         ["subcutaneous fat", "all operators", "2", "1.90", "0.14"]]
    assert cells[3] == ["rectus femoris", "dr A", "2", "4.20", "0.28"]
    stats.set_site("CSA: all regions")
    assert stats.reliability is not None and stats.reliability.raters == ("dr A", "dr B")
    assert stats.rel_table.item(4, 0).text() == "SEM [cm²]"
    assert "2 targets (region) × 2 raters" in stats.rel_info.text()
    out = tmp_path / "stats.csv"
    assert stats.export(out)
    csa = (tmp_path / "stats-csa.csv").read_text().splitlines()
    assert csa[0] == "region,operator,n_outlines,mean_cm2,sd_cm2,n_operators"
    assert csa[3].startswith("subcutaneous fat,all operators,2,1.9")
    rel = (tmp_path / "stats-reliability.csv").read_text()
    assert "CSA: all regions,icc2_1," in rel and "CSA: all regions,sem_cm2," in rel
    assert read_outlines(with_panorama)[1] == []
    assert math.isfinite(stats.reliability.icc2_1.value)


def test_the_right_button_pans_the_panorama_and_draws_nothing(qtbot, with_panorama):
    win = _review(qtbot, with_panorama)
    panel = _panorama(qtbot, win)
    (x0, x1), _ = panel.vb.viewRange()
    right = Qt.MouseButton.RightButton
    c = ((x0 + x1) / 2, sum(panel.vb.viewRange()[1]) / 2)
    a = _at(panel, c)
    b = a + QPoint(80, 0)
    _send(panel, QEvent.Type.MouseButtonPress, a, right, right)
    for k in range(1, 7):
        time.sleep(0.011)
        _send(panel, QEvent.Type.MouseMove, a + (b - a) * (k / 6), NONE, right)
    _send(panel, QEvent.Type.MouseButtonRelease, b, right, NONE)
    (y0, y1), _ = panel.vb.viewRange()
    assert y1 - y0 == pytest.approx(x1 - x0, rel=0.01) and y0 < x0 - 1.0  # same zoom, moved
    assert win.book.outlines() == []
