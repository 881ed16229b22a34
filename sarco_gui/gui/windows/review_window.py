"""Review a saved session: scrub or play the frames, see where each was taken, measure thickness.

- The session is replayed into a :class:`ScanView` and shown by the scanning window's own
  panels (ultrasound, scan plane, 3D view, Fr / θ ψ / r plots), which follow the model.
- A frame slider (and Play) drives everything: the frame, a cursor on the Fr / θ ψ / r plots at the
  frame's time, and the probe's pose on the scan-plane and 3D views with the fitted arcs.
- Measurement: pick the site in the list, then click two points on the frame (or press and
  drag) to measure a thickness in mm from the frame's pixel spacing; the list then moves on to
  the next site of its group (bean curd 1 → 3 → 5 mm, fat → RF → VI, then back to the first).
  Each measurement is a line with two handles that can be dragged to move it, labelled beside
  its middle (on the corner's side when guides are shown, away from the next site); Delete
  removes the selected one; Ctrl+Z undoes, Ctrl+Shift+Z or Ctrl+Y redoes. Every edit is
  appended to ``measurements.jsonl`` in the session folder (the frames are never written).
- Guides: **Pick corner**, then click the bean-curd block's corner on the frame; dashed lines
  mark 1, 3 and 5 mm from it laterally, toward the frame's centre (where the block lies when its
  corner is in view); **Flip side** puts them on the other side. Saved per frame and operator.
- Zoom: the wheel (about the pointer), the +/−/Fit buttons or Ctrl+= / Ctrl+- / Ctrl+0; the right
  or middle button drags the frame.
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
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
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
from sarco_gui.store.catalog import SessionData, live_state
from sarco_gui.store.measurements import (
    GUIDE_OFFSETS_MM,
    SITES,
    Corner,
    Measurement,
    MeasurementBook,
    next_site,
)
from sarco_gui.view import ScanView
from sarco_gui.vocabulary import session_state_label

__all__ = ["ReviewWindow"]

SHORT = {"bean curd 1 mm": "1 mm", "bean curd 3 mm": "3 mm", "bean curd 5 mm": "5 mm",
         "subcutaneous fat": "fat", "rectus femoris": "RF", "vastus intermedius": "VI"}
"""Site names on the frame's labels (the list beside the frame has them in full)."""

ZOOM_STEP = 1.25
KEYS = {  # the review window's shortcuts (README, "Review sessions")
    "undo": ("Ctrl+Z",), "redo": ("Ctrl+Shift+Z", "Ctrl+Y"), "delete": ("Delete",),
    "cancel": ("Esc",), "next frame": ("Right",), "previous frame": ("Left",),
    "play": ("Space",), "zoom in": ("Ctrl+=", "Ctrl++"), "zoom out": ("Ctrl+-",),
    "fit": ("Ctrl+0",),
}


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
        self.guides: dict[str, pg.InfiniteLine] = {}  # site → its guide line on this frame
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
        self.us_view.setFocus()  # the keys (frames, undo, Delete) act on the frame at once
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
            f"<b>{session_state_label(live_state(self.data.folder, meta.get('state', '?')))}"
            f"</b> · {self.data.n_frames} frames"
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
        self.corner_item = pg.ScatterPlotItem(size=16, symbol="+", pen=pg.mkPen("#ff9800",
                                                                                width=2))
        self.corner_item.setZValue(30)  # over the lines' labels
        self.us_view.addItem(self.corner_item)
        self.vb.picked.connect(self._picked)
        self.vb.first_point.connect(self._show_pending)
        self.vb.corner_picked.connect(self._corner_picked)

        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setRange(0, max(0, self.data.n_frames - 1))
        self.slider.valueChanged.connect(self.show_frame)
        self.play_btn = QPushButton("▶ Play")
        self.play_btn.setCheckable(True)
        self.play_btn.toggled.connect(self.set_playing)
        nav = QHBoxLayout()
        nav.addWidget(self.play_btn)
        nav.addWidget(self.slider, 1)
        self.zoom_out_btn = QPushButton("−")
        self.zoom_in_btn = QPushButton("+")
        self.fit_btn = QPushButton("Fit")
        for b, tip in ((self.zoom_out_btn, "Zoom out (Ctrl+-)"),
                       (self.zoom_in_btn, "Zoom in (Ctrl+=)"),
                       (self.fit_btn, "Show the whole frame (Ctrl+0)")):
            b.setToolTip(tip)
            b.setMaximumWidth(44)
        self.zoom_out_btn.clicked.connect(self.zoom_out)
        self.zoom_in_btn.clicked.connect(self.zoom_in)
        self.fit_btn.clicked.connect(self.fit_frame)
        self.zoom_hint = QLabel("wheel: zoom · right- or middle-drag: pan")
        self.zoom_hint.setStyleSheet("color: #666;")
        zoom = QHBoxLayout()
        zoom.addWidget(QLabel("Zoom"))
        for b in (self.zoom_out_btn, self.zoom_in_btn, self.fit_btn):
            zoom.addWidget(b)
        zoom.addWidget(self.zoom_hint, 1)
        self.us_panel.add_below(zoom)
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
        # a list, not a drop-down: every site in view, the current one highlighted, one click
        # (a combo box's pop-up could open with a neighbour under the pointer)
        self.site_list = QListWidget()
        self.site_list.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        for name in SITES:
            item = QListWidgetItem(name)
            item.setData(Qt.ItemDataRole.UserRole, name)
            self.site_list.addItem(item)
        self.site_list.setCurrentRow(0)
        self.site_list.setFixedHeight(self.site_list.sizeHintForRow(0) * len(SITES) + 6)
        self.site_list.currentRowChanged.connect(self._site_changed)
        self.label = QLineEdit("")
        self.label.setPlaceholderText("name of a custom site")
        self.corner_btn = QPushButton("Pick corner")
        self.corner_btn.setCheckable(True)
        self.corner_btn.setToolTip("Then click the bean-curd block's corner on the frame: "
                                   "dashed guides mark 1, 3 and 5 mm from it")
        self.corner_btn.toggled.connect(self.pick_corner)
        self.flip_btn = QPushButton("Flip side")
        self.flip_btn.setToolTip("Put the guides on the other side of the corner")
        self.flip_btn.clicked.connect(self.flip_guides)
        self.clear_guides_btn = QPushButton("Clear")
        self.clear_guides_btn.setToolTip("Remove the corner and its guides from this frame")
        self.clear_guides_btn.clicked.connect(self.clear_guides)
        guides = QHBoxLayout()
        for b in (self.corner_btn, self.flip_btn, self.clear_guides_btn):
            guides.addWidget(b)
        form.addRow(self.measure_on)
        form.addRow("Operator", self.operator)
        form.addRow("Site", self.site_list)
        form.addRow("Custom name", self.label)
        form.addRow("Guides", guides)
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
        """One shortcut per key (:data:`KEYS`). Two shortcuts on one key (the platform's
        StandardKey.Redo is Ctrl+Shift+Z too) are ambiguous to Qt, and then neither runs."""
        actions = {"undo": self.undo, "redo": self.redo, "delete": self.delete_selected,
                   "cancel": self.cancel_pending, "next frame": lambda: self.step(1),
                   "previous frame": lambda: self.step(-1), "play": self.play_btn.toggle,
                   "zoom in": self.zoom_in, "zoom out": self.zoom_out, "fit": self.fit_frame}
        self.shortcuts: dict[str, QShortcut] = {}
        for name, keys in KEYS.items():
            for key in keys:
                self.shortcuts[key] = QShortcut(QKeySequence(key), self, actions[name])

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
        self._draw_guides()
        self._refresh_sites()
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

    # --- zoom ---------------------------------------------------------------------------------
    def zoom_in(self) -> None:
        self.vb.zoom(ZOOM_STEP)

    def zoom_out(self) -> None:
        self.vb.zoom(1.0 / ZOOM_STEP)

    def fit_frame(self) -> None:
        self.us_panel.fit_view()

    # --- coordinates: view (mm) ↔ frame pixels (column, row; pixel i spans [i, i + 1)) -------
    def to_pixels(self, p: QPointF) -> tuple[float, float]:
        dz, dl = self._spacing
        w = self._shape[1]
        return (p.x() / dl + w / 2, p.y() / dz)

    def to_view(self, px: tuple[float, float]) -> tuple[float, float]:
        dz, dl = self._spacing
        w = self._shape[1]
        return ((px[0] - w / 2) * dl, px[1] * dz)

    # --- sites --------------------------------------------------------------------------------
    def current_site(self) -> str:
        item = self.site_list.currentItem()
        return item.data(Qt.ItemDataRole.UserRole) if item is not None else SITES[0]

    def set_site(self, site: str) -> None:
        self.site_list.setCurrentRow(SITES.index(site))

    def _site_changed(self, _row: int) -> None:
        self._draw_guides()  # the current site's guide is the bold one

    def _refresh_sites(self) -> None:
        """Each site's own thickness on this frame (this operator's last), beside its name."""
        done: dict[str, float] = {}
        if self.index >= 0:
            for m in self.book.for_frame(int(self.data.frames["index"][self.index])):
                if m.operator == self.book.operator:
                    done[m.site] = m.thickness_mm
        for row, name in enumerate(SITES):
            item = self.site_list.item(row)
            item.setText(f"{name}  ✓ {done[name]:.2f} mm" if name in done else name)

    # --- measurements -------------------------------------------------------------------------
    def _measure_toggled(self, on: bool) -> None:
        self.vb.measuring = on
        self.vb.clear_pending()

    def cancel_pending(self) -> None:
        """Esc: forget a first point placed and stop picking a corner."""
        self.vb.clear_pending()
        self.corner_btn.setChecked(False)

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
        m = self.add_measurement(a, b)
        if m is not None:
            self.set_site(next_site(m.site))  # ready for the next one
            self.statusBar().showMessage(f"{m.label or m.site}: {m.thickness_mm:.2f} mm · "
                                         f"next: {self.current_site()}")

    def add_measurement(self, p1_px, p2_px) -> Measurement | None:
        i = self.index
        fr = self.data.frames
        site = self.current_site()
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
        self._draw_guides()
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
        frame = int(self.data.frames["index"][self.index])
        ms = self.book.for_frame(frame)
        mine = [m for m in ms if m.operator == self.book.operator or m.id == self._selected]
        corner = self.book.corner(frame)
        # the next bean-curd sites lie away from the corner: labels go on the corner's side
        side = -corner.toward if corner is not None else -1
        for m in ms:
            a, b = self.to_view(m.p1_px), self.to_view(m.p2_px)
            sel = m.id == self._selected
            colour = "#ffeb3b" if sel else "#00e5ff" if m in mine else "#80cbc4"
            roi = pg.LineSegmentROI([a, b], pen=pg.mkPen(colour, width=3 if sel else 2))
            roi.measurement_id = m.id
            roi.sigRegionChangeFinished.connect(self._roi_moved)
            roi.sigClicked.connect(lambda r, _ev: self._select(r.measurement_id))
            roi.setAcceptedMouseButtons(Qt.MouseButton.LeftButton)
            # this operator's lines are labelled (others' are thinner and unlabelled), beside
            # the line's middle, clear of both boundaries
            text = f"{m.label or SHORT.get(m.site, m.site)}: {m.thickness_mm:.2f} mm" \
                if m in mine else ""
            roi.text = self._line_label(text, a, b, side)
            self.us_view.addItem(roi)
            self.us_view.addItem(roi.text)
            self._rois[m.id] = roi

    def _line_label(self, text: str, a, b, side: int) -> pg.TextItem:
        """A label along the line a–b, beside its middle on ``side`` (-1: left, +1: right of
        a steep line; above or below a flat one): it covers neither end, where boundaries
        are clicked, nor the line."""
        dx, dy = b[0] - a[0], b[1] - a[1]
        steep = abs(dy) >= abs(dx)
        # read upward on the screen along a steep line (depth grows downward), rightward along
        # a flat one; the text's top then faces the screen's left (steep) or top (flat)
        flip = dy > 0 if steep else dx < 0
        axis = (-dx, -dy) if flip else (dx, dy)
        toward_top = side < 0 if steep else True
        item = pg.TextItem(text, color="#ffeb3b", anchor=(0.5, 1.1 if toward_top else -0.1),
                           rotateAxis=axis, angle=0,
                           fill=pg.mkBrush(0, 0, 0, 140) if text else None)
        item.setPos((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
        return item

    # --- guides: 1, 3 and 5 mm from the block's corner ---------------------------------------
    def _frame_index(self) -> int | None:
        return int(self.data.frames["index"][self.index]) if self.index >= 0 else None

    def pick_corner(self, on: bool) -> None:
        """The next left click on the frame places the corner (Esc cancels)."""
        self.vb.picking_corner = on
        self.vb.clear_pending()
        if on:
            self.statusBar().showMessage("Click the block's corner on the frame (Esc cancels)")

    def _corner_picked(self, p: QPointF) -> None:
        self.corner_btn.setChecked(False)
        frame = self._frame_index()
        if frame is None:
            return
        toward = 1 if p.x() < 0 else -1  # toward the frame's centre (x = 0 is its middle)
        self._set_corner(frame, self.to_pixels(p), toward)

    def _set_corner(self, frame: int, px: tuple[float, float], toward: int) -> None:
        try:
            self.book.set_corner(frame, px, toward)
        except (OSError, ValueError) as exc:
            self.statusBar().showMessage(f"Corner not saved: {exc}")
            return
        self._after_edit("Guides at 1, 3 and 5 mm " + ("right" if toward > 0 else "left")
                         + " of the corner (Flip side for the other side)")

    def flip_guides(self) -> None:
        frame = self._frame_index()
        c = self.book.corner(frame) if frame is not None else None
        if c is not None:
            self._set_corner(frame, (c.x_px, c.y_px), -c.toward)

    def clear_guides(self) -> None:
        frame = self._frame_index()
        if frame is None:
            return
        try:
            self.book.clear_corner(frame)
        except OSError as exc:
            self.statusBar().showMessage(f"Could not clear the guides: {exc}")
            return
        self._after_edit("Guides cleared")

    def _draw_guides(self) -> None:
        for line in self.guides.values():
            self.us_view.removeItem(line)
        self.guides.clear()
        frame = self._frame_index()
        corner: Corner | None = self.book.corner(frame) if frame is not None else None
        self.flip_btn.setEnabled(corner is not None)
        self.clear_guides_btn.setEnabled(corner is not None)
        if corner is None:
            self.corner_item.setData([], [])
            return
        cx, cy = self.to_view((corner.x_px, corner.y_px))
        self.corner_item.setData([cx], [cy])
        current = self.current_site()
        for k, (site, off) in enumerate(GUIDE_OFFSETS_MM.items()):  # nearest first
            now = site == current
            pen = pg.mkPen("#ffeb3b" if now else "#ff9800", width=2 if now else 1,
                           style=Qt.PenStyle.DashLine)
            # labelled like a ruler along the frame's bottom edge, clear of the block: "1",
            # "3", "5 mm", each just beyond its line away from the corner (guides 2 mm apart
            # leave no room for a unit on each)
            last = k == len(GUIDE_OFFSETS_MM) - 1
            ax = 0.0 if corner.toward > 0 else 1.0
            line = pg.InfiniteLine(pos=cx + corner.toward * off, angle=90, movable=False,
                                   pen=pen, label=f"{off:g} mm" if last else f"{off:g}",
                                   labelOpts={"position": 0.97, "color": pen.color(),
                                              "fill": pg.mkBrush(0, 0, 0, 160),
                                              "anchors": [(ax, 1), (ax, 1)]})
            self.us_view.addItem(line)
            self.guides[site] = line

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
        self._refresh_sites()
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
        self._stats.activateWindow()  # its keys (Esc closes it) go to it
        return self._stats
