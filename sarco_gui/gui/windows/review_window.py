"""Review a saved session: scrub or play the frames, see where each was taken, measure thickness.

- The session is replayed into a :class:`ScanView` and shown by the scanning window's own
  panels (ultrasound, scan plane, 3D view, Fr / θ ψ / r plots), which follow the model.
- A frame slider (and Play) drives everything: the frame, a cursor on the Fr / θ ψ / r plots at the
  frame's time, and the probe's pose on the scan-plane and 3D views with the fitted arcs.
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
    QCheckBox,
    QComboBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMainWindow,
    QPushButton,
    QSlider,
    QSplitter,
    QTableWidgetItem,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.gui.panels import CloudPanel, ScanPlanePanel, TelemetryPanel, UltrasoundPanel
from sarco_gui.gui.widgets.estop import EmergencyStop, EmergencyStopButton
from sarco_gui.gui.widgets.measure import MeasureViewBox, measurement_table
from sarco_gui.store.catalog import SessionData
from sarco_gui.store.measurements import SITES, Measurement, MeasurementBook
from sarco_gui.view import ScanView

__all__ = ["ReviewWindow"]


class ReviewWindow(QMainWindow):
    frame_shown = Signal(int)

    def __init__(self, folder: str | Path, operator: str = "",
                 estop: EmergencyStop | None = None) -> None:
        super().__init__()
        self.estop = estop  # the scanning window's: this window may hide it during a scan
        self.model = ScanView.from_session(folder)
        self.data: SessionData = self.model.session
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
        for panel in self.panels:
            panel.refresh()
            panel.follow()
        self._play = QTimer(self)
        self._play.timeout.connect(self._next_frame)
        if self.data.n_frames:
            self.show_frame(0)
        self._refresh_table()
        problems = list(self.model.problems) + list(self.book.problems)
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
        top = QHBoxLayout()
        top.addWidget(head, 1)
        if self.estop is not None:
            self.estop_btn = EmergencyStopButton(self.estop)
            top.addWidget(self.estop_btn)
        split = QSplitter(Qt.Orientation.Horizontal)
        for w in (self._frame_panel(), self._session_panels(), self._measure_side(operator)):
            split.addWidget(w)
        split.setSizes([560, 560, 360])
        self._shortcuts()
        body = QWidget()
        bv = QVBoxLayout(body)
        bv.addLayout(top)
        bv.addWidget(split, 1)
        self.setCentralWidget(body)
        self._update_buttons()

    def _frame_panel(self) -> UltrasoundPanel:
        """The frame (the left button measures on it), its line and the frame slider."""
        self.vb = MeasureViewBox()
        self.us_panel = UltrasoundPanel(self.model, "Ultrasound frame", self.vb)
        self.us_view, self.us_image = self.us_panel.view, self.us_panel.image
        self.frame_label = self.us_panel.info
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
        nav = QHBoxLayout()
        nav.addWidget(self.play_btn)
        nav.addWidget(self.slider, 1)
        self.us_panel.add_below(nav)
        return self.us_panel

    def _session_panels(self) -> QSplitter:
        """The scanning window's panels, showing the whole session at the current frame."""
        self.scan_plane = ScanPlanePanel(self.model)
        self.cloud_panel = CloudPanel(self.model)
        self.views = QTabWidget()
        self.views.addTab(self.scan_plane, "Scan plane")
        self.views.addTab(self.cloud_panel, "3D view")
        self.telemetry = TelemetryPanel(self.model, cursor=True)  # the whole session
        self.panels = (self.us_panel, self.scan_plane, self.cloud_panel, self.telemetry)
        plots = QSplitter(Qt.Orientation.Vertical)
        plots.addWidget(self.views)
        plots.addWidget(self.telemetry)
        plots.setSizes([420, 480])
        return plots

    def _measure_side(self, operator: str) -> QWidget:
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
        self.table = measurement_table()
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
        return side

    def _shortcuts(self) -> None:
        QShortcut(QKeySequence.StandardKey.Undo, self, self.undo)
        QShortcut(QKeySequence.StandardKey.Redo, self, self.redo)
        QShortcut(QKeySequence("Ctrl+Shift+Z"), self, self.redo)
        QShortcut(QKeySequence.StandardKey.Delete, self, self.delete_selected)
        QShortcut(QKeySequence(Qt.Key.Key_Escape), self, self.vb.clear_pending)
        QShortcut(QKeySequence(Qt.Key.Key_Right), self, lambda: self.step(1))
        QShortcut(QKeySequence(Qt.Key.Key_Left), self, lambda: self.step(-1))
        QShortcut(QKeySequence(Qt.Key.Key_Space), self, self.play_btn.toggle)

    # --- frames -------------------------------------------------------------------------------
    def show_frame(self, i: int) -> None:
        if not (0 <= i < self.data.n_frames):
            return
        if self.slider.value() != i:
            self.slider.setValue(i)  # re-enters with the same i
            return
        self.index = i
        f = self.model.select_frame(i)  # the panels follow the model
        if f.image is not None:
            self._shape = f.image.shape[:2]
        else:
            self.statusBar().showMessage(f"frame {f.index}: {f.problem}")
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

        self._stats = StatisticsWindow(self.book.all(), self.data.folder, parent=self,
                                       estop=self.estop)
        self._stats.show()
        return self._stats
