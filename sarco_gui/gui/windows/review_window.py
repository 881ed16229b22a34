"""Review a saved session: scrub or play the frames, see where each was taken, measure thickness.

- A frame slider (and Play) drives everything: the frame, a cursor on the Fr / θ ψ / r plots at the
  frame's time, and the probe's pose on the scan-plane view with the fitted arcs.
- Measurement: with the tool on, click two points on the frame (or press and drag) to measure a
  thickness in mm from the frame's pixel spacing. Each measurement is a line with two handles that
  can be dragged to move it; Delete removes the selected one; Ctrl+Z / Ctrl+Shift+Z undo and redo.
  Every edit is appended to ``measurements.jsonl`` in the session folder (the frames are never
  written). Right-drag or the wheel pans and zooms the frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, Qt, QTimer, Signal
from PySide6.QtGui import QKeySequence, QShortcut
from PySide6.QtWidgets import (
    QAbstractItemView,
    QCheckBox,
    QComboBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QLineEdit,
    QMainWindow,
    QPushButton,
    QSlider,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.gui.drawing import (
    FitItems,
    frame_rect,
    probe_outline,
    scan_plane_view,
    set_time_span,
    time_plot,
    ultrasound_view,
)
from sarco_gui.store.catalog import SessionData, open_session
from sarco_gui.store.measurements import SITES, Measurement, MeasurementBook

__all__ = ["MeasureViewBox", "ReviewWindow"]


class MeasureViewBox(pg.ViewBox):
    """A ViewBox whose left button measures (click, click — or press, drag, release) while the
    tool is on; the right button and the wheel still pan and zoom."""

    picked = Signal(QPointF, QPointF)  # two points in view coordinates (mm)
    first_point = Signal(object)  # QPointF of a pending first click, or None when cleared

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.measuring = True
        self._pending: QPointF | None = None
        self._drag_start: QPointF | None = None

    def clear_pending(self) -> None:
        self._pending = None
        self.first_point.emit(None)

    def mouseClickEvent(self, ev) -> None:  # noqa: N802 - Qt API
        if not (self.measuring and ev.button() == Qt.MouseButton.LeftButton):
            super().mouseClickEvent(ev)
            return
        ev.accept()
        p = self.mapSceneToView(ev.scenePos())
        if self._pending is None:
            self._pending = p
            self.first_point.emit(p)
        else:
            p1, self._pending = self._pending, None
            self.first_point.emit(None)
            self.picked.emit(p1, p)

    def mouseDragEvent(self, ev, axis=None) -> None:  # noqa: N802 - Qt API
        if not (self.measuring and ev.button() == Qt.MouseButton.LeftButton):
            super().mouseDragEvent(ev, axis)
            return
        ev.accept()
        if ev.isStart():
            self._drag_start = self.mapSceneToView(ev.buttonDownScenePos())
            self.first_point.emit(self._drag_start)
        elif ev.isFinish() and self._drag_start is not None:
            p1, self._drag_start = self._drag_start, None
            self.first_point.emit(None)
            self.picked.emit(p1, self.mapSceneToView(ev.scenePos()))


class ReviewWindow(QMainWindow):
    frame_shown = Signal(int)

    def __init__(self, folder: str | Path, operator: str = "") -> None:
        super().__init__()
        self.data: SessionData = open_session(folder)
        self.book = MeasurementBook(self.data.folder, operator or "anonymous")
        self.index = -1
        self._spacing: tuple[float, float] = self.data.spacing_mm or (1.0, 1.0)
        self._shape: tuple[int, int] = (1, 1)
        self._rois: dict[str, pg.LineSegmentROI] = {}
        self._selected: str | None = None
        meta = self.data.meta
        self.setWindowTitle(f"Review — {meta.get('subject', '?')} — "
                            f"{meta.get('started_at', '')[:19]} ({self.data.folder.name})")
        self.resize(1500, 950)
        self._build(operator)
        self._draw_session()
        self._play = QTimer(self)
        self._play.timeout.connect(self._next_frame)
        if self.data.n_frames:
            self.show_frame(0)
        self._refresh_table()
        problems = list(self.data.problems) + list(self.book.problems)
        if problems:
            self.statusBar().showMessage("Note: " + "; ".join(problems))

    # --- layout -------------------------------------------------------------------------------
    def _build(self, operator: str) -> None:
        meta = self.data.meta
        sim = meta.get("simulated") or {}
        head = QLabel(
            f"<b>{meta.get('subject', '?')}</b> · operator {meta.get('operator') or '—'} · "
            f"{meta.get('started_at', '')[:19].replace('T', ' ')} · state "
            f"<b>{meta.get('state', '?')}</b> · {self.data.n_frames} frames"
            + (f" · simulated {sim.get('phantom', '')}" if sim else ""))
        head.setTextFormat(Qt.TextFormat.RichText)

        self.vb = MeasureViewBox()
        self.us_view, self.us_image = ultrasound_view("Ultrasound frame", self.vb)
        self.pending_item = pg.ScatterPlotItem(size=9, pen=pg.mkPen("y", width=2), brush=None)
        self.us_view.addItem(self.pending_item)
        self.vb.picked.connect(self._picked)
        self.vb.first_point.connect(self._show_pending)

        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setRange(0, max(0, self.data.n_frames - 1))
        self.slider.valueChanged.connect(self.show_frame)
        self.play_btn = QPushButton("▶ Play")
        self.play_btn.setCheckable(True)
        self.play_btn.toggled.connect(self.set_playing)
        self.frame_label = QLabel("")
        nav = QHBoxLayout()
        nav.addWidget(self.play_btn)
        nav.addWidget(self.slider, 1)
        left = QWidget()
        lv = QVBoxLayout(left)
        lv.addWidget(self.us_view, 1)
        lv.addLayout(nav)
        lv.addWidget(self.frame_label)

        self.arc_view = scan_plane_view()
        self.probe_item = self.arc_view.plot([], [], pen=pg.mkPen("r", width=4), name="probe")
        self.f_plot = time_plot("Radial force Fr", "force", "N")
        self.a_plot = time_plot("Arc angle θ and tilt ψ", "angle [°]")
        self.r_plot = time_plot("Radial axis r", "r", "mm")
        self.cursors = []
        for p in (self.f_plot, self.a_plot, self.r_plot):
            line = pg.InfiniteLine(0, angle=90, pen=pg.mkPen("#c62828", width=2))
            p.addItem(line)
            self.cursors.append(line)
        self.a_plot.setXLink(self.f_plot)
        self.r_plot.setXLink(self.f_plot)
        plots = QWidget()
        pv = QVBoxLayout(plots)
        pv.addWidget(self.arc_view, 2)
        for p in (self.f_plot, self.a_plot, self.r_plot):
            pv.addWidget(p, 1)

        tool = QGroupBox("Measure thickness")
        form = QFormLayout(tool)
        self.measure_on = QCheckBox("Measure with the left button")
        self.measure_on.setChecked(True)
        self.measure_on.toggled.connect(self._measure_toggled)
        self.operator = QLineEdit(operator or "anonymous")
        self.operator.editingFinished.connect(self._operator_changed)
        self.site = QComboBox()
        for s in SITES:
            self.site.addItem(s)
        self.label = QLineEdit("")
        self.label.setPlaceholderText("name of a custom site")
        form.addRow(self.measure_on)
        form.addRow("Operator", self.operator)
        form.addRow("Site", self.site)
        form.addRow("Custom name", self.label)
        self.table = QTableWidget(0, 5)
        self.table.setHorizontalHeaderLabels(["frame", "θ [°]", "site", "mm", "operator"])
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.verticalHeader().setVisible(False)
        hh = self.table.horizontalHeader()
        hh.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        hh.setSectionResizeMode(2, QHeaderView.ResizeMode.Stretch)
        self.table.itemSelectionChanged.connect(self._table_selected)
        self.delete_btn = QPushButton("Delete")
        self.undo_btn = QPushButton("Undo")
        self.redo_btn = QPushButton("Redo")
        self.stats_btn = QPushButton("Statistics …")
        self.delete_btn.clicked.connect(self.delete_selected)
        self.undo_btn.clicked.connect(self.undo)
        self.redo_btn.clicked.connect(self.redo)
        self.stats_btn.clicked.connect(self.open_statistics)
        row = QHBoxLayout()
        for b in (self.delete_btn, self.undo_btn, self.redo_btn):
            row.addWidget(b)
        side = QWidget()
        sv = QVBoxLayout(side)
        sv.addWidget(tool)
        sv.addWidget(QLabel("Measurements in this session"))
        sv.addWidget(self.table, 1)
        sv.addLayout(row)
        sv.addWidget(self.stats_btn)
        side.setMaximumWidth(400)
        QShortcut(QKeySequence.StandardKey.Undo, self, self.undo)
        QShortcut(QKeySequence.StandardKey.Redo, self, self.redo)
        QShortcut(QKeySequence("Ctrl+Shift+Z"), self, self.redo)
        QShortcut(QKeySequence.StandardKey.Delete, self, self.delete_selected)
        QShortcut(QKeySequence(Qt.Key.Key_Escape), self, self.vb.clear_pending)
        QShortcut(QKeySequence(Qt.Key.Key_Right), self, lambda: self.step(1))
        QShortcut(QKeySequence(Qt.Key.Key_Left), self, lambda: self.step(-1))
        QShortcut(QKeySequence(Qt.Key.Key_Space), self, self.play_btn.toggle)

        split = QSplitter(Qt.Orientation.Horizontal)
        split.addWidget(left)
        split.addWidget(plots)
        split.addWidget(side)
        split.setSizes([560, 560, 360])
        body = QWidget()
        bv = QVBoxLayout(body)
        bv.addWidget(head)
        bv.addWidget(split, 1)
        self.setCentralWidget(body)
        self._update_buttons()

    def _draw_session(self) -> None:
        tel = self.data.telemetry
        self.f_curve = None
        if len(tel.get("t_s", ())):
            t = tel["t_s"]
            force = np.array(tel["force_n"], dtype=float)
            cal = ((self.data.meta.get("calibration") or {}).get("force") or {}).get("t_s")
            shown = np.isfinite(force)
            if isinstance(cal, int | float):  # before it, the reading held the probe's weight
                # (the row stamped with the calibration's own time was read before it; the
                # CSV rounds times to 0.1 ms)
                shown &= t > cal + 1e-4
            self.f_curve = self.f_plot.plot(t[shown], force[shown], pen=pg.mkPen("k", width=1))
            self.f_plot.plot(t, tel["force_setpoint_n"],
                             pen=pg.mkPen("#2e7d32", style=Qt.PenStyle.DashLine))
            self.a_plot.addLegend(offset=(5, 5))
            self.a_plot.plot(t, tel["theta_deg"], pen=pg.mkPen("b", width=1), name="θ")
            self.a_plot.plot(t, tel["psi_deg"], pen=pg.mkPen("m", width=1), name="ψ")
            self.r_plot.plot(t, tel["r_mm"], pen=pg.mkPen("#00838f", width=1))
            set_time_span(self.f_plot, t[0], t[-1])  # the others are linked to it
        pts = self.data.scan_plane_points()
        if pts is not None and len(pts):
            step = max(1, len(pts) // 4000)
            self.arc_view.plot(pts[::step, 0], pts[::step, 1], pen=None, symbol="o",
                               symbolSize=2, symbolBrush=(90, 90, 90, 120), symbolPen=None,
                               name="points")
        fit = self.data.fit
        if fit and fit.get("algebraic"):
            self.fit_items = FitItems(self.arc_view, len(fit.get("arcs", [])))
            self.fit_items.show(fit)

    # --- frames -------------------------------------------------------------------------------
    def show_frame(self, i: int) -> None:
        if not (0 <= i < self.data.n_frames):
            return
        if self.slider.value() != i:
            self.slider.setValue(i)  # re-enters with the same i
            return
        self.index = i
        fr = self.data.frames
        try:
            img = self.data.frame_image(i)
        except Exception as exc:  # noqa: BLE001 - a damaged frame file must not close the window
            self.statusBar().showMessage(f"frame {fr['file'][i]}: cannot read ({exc})")
            img = None
        if img is not None:
            self._shape = img.shape[:2]
            self.us_image.setImage(img, autoLevels=False, levels=(0, 255))
            self.us_image.setRect(*frame_rect(img.shape, self._spacing))
        t, th, psi = fr["t_s"][i], fr["theta_deg"][i], fr["psi_deg"][i]
        r, f = fr["r_mm"][i], fr["force_n"][i]
        self.us_view.setTitle(f"Frame {int(fr['index'][i])} — θ {th:.1f}°, ψ {psi:.1f}°, "
                              f"Fr {f:.2f} N")
        self.frame_label.setText(f"frame {i + 1} of {self.data.n_frames} · t {t:.2f} s · "
                                 f"θ {th:.2f}° · ψ {psi:.2f}° · r {r:.1f} mm · Fr {f:.2f} N")
        for c in self.cursors:
            c.setValue(t)
        self.probe_item.setData(*probe_outline(r, th, psi))
        self.vb.clear_pending()
        self._draw_measurements()
        self.frame_shown.emit(i)

    def step(self, n: int) -> None:
        self.show_frame(min(max(self.index + n, 0), self.data.n_frames - 1))

    def set_playing(self, on: bool) -> None:
        self.play_btn.setText("❚❚ Pause" if on else "▶ Play")
        if on:
            t = self.data.frames["t_s"]
            dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.1
            self._play.start(int(min(max(dt, 0.02), 0.5) * 1000))
        else:
            self._play.stop()

    def _next_frame(self) -> None:
        if self.index + 1 >= self.data.n_frames:
            self.play_btn.setChecked(False)
            return
        self.step(1)

    # --- coordinates: view (mm) ↔ frame pixels (column, row; pixel i spans [i, i + 1)) -------
    def to_pixels(self, p: QPointF) -> tuple[float, float]:
        dz, dl = self._spacing
        w = self._shape[1]
        return (p.x() / dl + w / 2, p.y() / dz)

    def to_view(self, px: tuple[float, float]) -> tuple[float, float]:
        dz, dl = self._spacing
        w = self._shape[1]
        return ((px[0] - w / 2) * dl, px[1] * dz)

    # --- measurements -------------------------------------------------------------------------
    def _measure_toggled(self, on: bool) -> None:
        self.vb.measuring = on
        self.vb.clear_pending()

    def _operator_changed(self) -> None:
        name = self.operator.text().strip() or "anonymous"
        if name != self.book.operator:
            self.book = MeasurementBook(self.data.folder, name)
            self._update_buttons()

    def _show_pending(self, p) -> None:
        self.pending_item.setData([] if p is None else [p.x()],
                                  [] if p is None else [p.y()])

    def _picked(self, p1: QPointF, p2: QPointF) -> None:
        if self.index < 0 or self.us_image.image is None:
            return
        a, b = self.to_pixels(p1), self.to_pixels(p2)
        if a == b:
            self.statusBar().showMessage("Measurement ignored: both points are the same")
            return
        self.add_measurement(a, b)

    def add_measurement(self, p1_px, p2_px) -> Measurement | None:
        i = self.index
        fr = self.data.frames
        site = self.site.currentText()
        label = self.label.text().strip() if site == "custom" else ""
        try:
            m = self.book.add(site, int(fr["index"][i]), fr["file"][i],
                              float(fr["theta_deg"][i]), p1_px, p2_px, self._spacing,
                              label=label)
        except (OSError, ValueError) as exc:
            self.statusBar().showMessage(f"Measurement not saved: {exc}")
            return None
        self._selected = m.id
        self._after_edit(f"{m.site}: {m.thickness_mm:.2f} mm")
        return m

    def delete_selected(self) -> None:
        if self._selected is None:
            return
        try:
            self.book.delete(self._selected)
        except (OSError, KeyError, ValueError) as exc:
            self.statusBar().showMessage(f"Could not delete: {exc}")
            return
        self._selected = None
        self._after_edit("Measurement deleted")

    def undo(self) -> None:
        self._undo_redo(self.book.undo, "Undone", self.book.can_undo)

    def redo(self) -> None:
        self._undo_redo(self.book.redo, "Redone", self.book.can_redo)

    def _undo_redo(self, step, done: str, possible: bool) -> None:
        if not possible:
            return
        try:
            step()
        except (OSError, ValueError) as exc:  # e.g. another window changed it since
            self._after_edit(f"{done[:-2]} not possible: {exc}")
            return
        self._after_edit(done)

    def _after_edit(self, message: str) -> None:
        self._draw_measurements()
        self._refresh_table()
        self._update_buttons()
        self.statusBar().showMessage(message)

    def _update_buttons(self) -> None:
        self.undo_btn.setEnabled(self.book.can_undo)
        self.redo_btn.setEnabled(self.book.can_redo)
        self.delete_btn.setEnabled(self._selected is not None)

    def _roi_moved(self, roi: pg.LineSegmentROI) -> None:
        mid = roi.measurement_id
        pts = [roi.mapToParent(h["item"].pos()) for h in roi.handles]
        p1, p2 = (self.to_pixels(QPointF(p.x(), p.y())) for p in pts)
        try:
            m = self.book.move(mid, p1, p2)
        except (OSError, KeyError, ValueError) as exc:
            self.statusBar().showMessage(f"Could not move: {exc}")
            return
        self._selected = mid
        self._after_edit(f"{m.site}: {m.thickness_mm:.2f} mm")

    def _draw_measurements(self) -> None:
        for roi in self._rois.values():
            self.us_view.removeItem(roi)
            self.us_view.removeItem(roi.text)
        self._rois.clear()
        if self.index < 0:
            return
        ms = self.book.for_frame(int(self.data.frames["index"][self.index]))
        mine = [m for m in ms if m.operator == self.book.operator or m.id == self._selected]
        for m in ms:
            a, b = self.to_view(m.p1_px), self.to_view(m.p2_px)
            sel = m.id == self._selected
            colour = "#ffeb3b" if sel else "#00e5ff" if m in mine else "#80cbc4"
            roi = pg.LineSegmentROI([a, b], pen=pg.mkPen(colour, width=3 if sel else 2))
            roi.measurement_id = m.id
            roi.sigRegionChangeFinished.connect(self._roi_moved)
            roi.sigClicked.connect(lambda r, _ev: self._select(r.measurement_id))
            roi.setAcceptedMouseButtons(Qt.MouseButton.LeftButton)
            # labels for this operator's lines (others' are thinner and unlabelled), stacked
            # beside the topmost point so close lines do not hide each other
            text = f"{m.label or m.site}: {m.thickness_mm:.2f} mm" if m in mine else ""
            roi.text = pg.TextItem(text, color="#ffeb3b", anchor=(0, 0.5),
                                   fill=pg.mkBrush(0, 0, 0, 140) if text else None)
            k = mine.index(m) if m in mine else 0
            roi.text.setPos(max(a[0], b[0]) + 1.0, min(a[1], b[1]) + 2.5 * k)
            self.us_view.addItem(roi)
            self.us_view.addItem(roi.text)
            self._rois[m.id] = roi

    def _select(self, mid: str | None) -> None:
        self._selected = mid
        self._draw_measurements()
        self._update_buttons()
        for row in range(self.table.rowCount()):
            if self.table.item(row, 0).data(Qt.ItemDataRole.UserRole) == mid:
                self.table.blockSignals(True)
                self.table.selectRow(row)
                self.table.blockSignals(False)

    def _refresh_table(self) -> None:
        ms = sorted(self.book.all(), key=lambda m: (m.frame_index, m.site, m.created_at))
        self.table.blockSignals(True)
        self.table.setRowCount(len(ms))
        for row, m in enumerate(ms):
            cells = (str(m.frame_index), f"{m.theta_deg:.1f}", m.label or m.site,
                     f"{m.thickness_mm:.2f}", m.operator)
            for col, text in enumerate(cells):
                item = QTableWidgetItem(text)
                item.setData(Qt.ItemDataRole.UserRole, m.id)
                self.table.setItem(row, col, item)
            if m.id == self._selected:
                self.table.selectRow(row)
        self.table.blockSignals(False)

    def _table_selected(self) -> None:
        rows = self.table.selectionModel().selectedRows()
        if not rows:
            return
        mid = self.table.item(rows[0].row(), 0).data(Qt.ItemDataRole.UserRole)
        m = next((m for m in self.book.all() if m.id == mid), None)
        if m is None:
            return
        self._selected = mid
        where = np.flatnonzero(self.data.frames["index"] == m.frame_index)
        if len(where) and where[0] != self.index:
            self.show_frame(int(where[0]))
        else:
            self._draw_measurements()
        self._update_buttons()

    def open_statistics(self):
        from sarco_gui.gui.windows.statistics_window import StatisticsWindow  # noqa: PLC0415

        self._stats = StatisticsWindow(self.book.all(), self.data.folder, parent=self)
        self._stats.show()
        return self._stats
