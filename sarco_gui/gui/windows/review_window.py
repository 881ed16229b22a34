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
- Thickness profile: muscle and fat thickness against θ, measured automatically on every frame
  (in the background after the window opens), a line at the current frame's θ; a click in it shows
  the frame taken nearest that θ.
- Automatic measurement (**Auto-measure frame**, Ctrl+M; **All frames …**, Ctrl+Shift+M, with a
  progress dialog that can be cancelled): the algorithm's lines, recorded as its own operator
  (``auto (…)``), drawn dashed in magenta and labelled "auto". Each waits for the clinician:
  **Accept** (their own measurement at its points), drag it (accepted at the moved points) or
  **Reject** (or Delete) — buttons, the Measure menu or the line's right-click menu; each is an
  edit of theirs that Ctrl+Z undoes. The automatic line itself is never changed.
- Cross-sectional areas: the **Panorama · CSA** page (``gui/views/panorama.py``) shows the
  session's panorama in the robot frame, builds it if the session has none, and outlines
  regions on it (polygon, freehand, vertices dragged; the automatic outlines proposed for a
  verdict); outlines are in the same measurement book, on the same undo stack (Ctrl+Z and
  Ctrl+Shift+Z undo and redo whichever edit was last, a line or an outline).
- **Export report …** (the button under Statistics, or Session ▸ Export report): the
  session's PDF report for the physician (:mod:`sarco_gui.store.report`), made off the GUI
  thread with a progress dialog that can cancel it (:mod:`.report_export`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPoint, QPointF, Qt, QTimer, Signal
from PySide6.QtGui import QKeySequence, QShortcut
from PySide6.QtWidgets import (
    QCheckBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMainWindow,
    QMenu,
    QMessageBox,
    QProgressDialog,
    QPushButton,
    QSlider,
    QSplitter,
    QTableWidgetItem,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.errors import SarcoError
from sarco_gui.gui.panels import (
    CloudPanel,
    ProfilePanel,
    ScanPlanePanel,
    TelemetryPanel,
    UltrasoundPanel,
)
from sarco_gui.gui.views.panorama import PanoramaPanel
from sarco_gui.gui.widgets.estop import EmergencyStop, EmergencyStopButton
from sarco_gui.gui.widgets.measure import MeasureViewBox, choice_list, measurement_table
from sarco_gui.gui.windows.report_export import ReportExport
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
from sarco_gui.view.auto import (
    OPERATOR,
    SHORT,
    auto_label,
    is_clinician,
    new_automatic,
    pending_automatic,
    review_texts,
)
from sarco_gui.vocabulary import session_state_label

__all__ = ["ReviewWindow"]

AUTO_COLOUR = "#ff40ff"  # the algorithm's lines: dashed magenta, labelled "auto"
PROFILE_POLL_MS = 250  # the profile, measured in the background, is redrawn this often
AUTO_ALL_SLICE_S = 0.05  # Auto-measure all frames: this long per turn (the dialog stays live)

ZOOM_STEP = 1.25
KEYS = {  # the review window's shortcuts (README, "Review sessions")
    "undo": ("Ctrl+Z",), "redo": ("Ctrl+Shift+Z", "Ctrl+Y"), "delete": ("Delete",),
    "cancel": ("Esc",), "next frame": ("Right",), "previous frame": ("Left",),
    "play": ("Space",), "zoom in": ("Ctrl+=", "Ctrl++"), "zoom out": ("Ctrl+-",),
    "fit": ("Ctrl+0",),
    "auto-measure frame": ("Ctrl+M",), "auto-measure all": ("Ctrl+Shift+M",),
}


class ReviewWindow(QMainWindow):
    frame_shown = Signal(int)

    def __init__(self, folder: str | Path, operator: str = "",
                 estop: EmergencyStop | None = None) -> None:
        super().__init__()
        self.estop = estop  # the scanning window's: this window may hide it during a scan
        self.model = ScanView.from_session(folder)
        self.data: SessionData = self.model.session
        operator = operator if is_clinician(operator) else ""  # never the algorithm's name
        self.book = MeasurementBook(self.data.folder, operator or "anonymous")
        self._auto_book: MeasurementBook | None = None  # the algorithm's, when it writes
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
        self.progress_dialog: QProgressDialog | None = None
        self.report_export: ReportExport | None = None  # a report being made
        self.export_job = None  # a DICOM / Slicer / CSV export or a PACS send under way
        # an automatic line's right-click menu: one for the window's life, its child, acting
        # on the line it was last opened on (menus made per click and deleted on closing
        # crashed PySide6's garbage collection of their wrappers now and then)
        self.context_menu = QMenu(self)
        self.context_menu.setTitle("Automatic line")
        self._menu_target: str | None = None
        self.context_menu.addAction("Accept", self._accept_menu_target)
        self.context_menu.addAction("Reject", self._reject_menu_target)
        self._profile_timer = QTimer(self)  # the profile, measured in the model's thread
        self._profile_timer.timeout.connect(self._profile_poll)
        if self.data.n_frames:
            self.model.profile.remote = True  # the analysis in its own process
            self.model.profile.start()
            self._profile_timer.start(PROFILE_POLL_MS)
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
        # the frames and their lines; the panorama and its outlines (loaded when first shown)
        self.pages = QTabWidget()
        self.pages.addTab(split, "Frames")
        self.panorama = PanoramaPanel(self)
        self.pages.addTab(self.panorama, "Panorama · CSA")
        self.pages.currentChanged.connect(self._page_changed)
        self._shortcuts()
        self._menus()
        body = QWidget()
        bv = QVBoxLayout(body)
        bv.addLayout(top)
        bv.addWidget(self.pages, 1)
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
        for marker in (self.pending_item, self.corner_item):  # a click near one still counts
            marker.setAcceptedMouseButtons(Qt.MouseButton.NoButton)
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
        # muscle and fat along the sweep; a click shows the frame nearest the θ clicked
        self.profile_panel = ProfilePanel(self.model, marker=True)
        self.profile_panel.frame_picked.connect(self.show_frame)
        self.panels = (self.us_panel, self.scan_plane, self.cloud_panel, self.telemetry,
                       self.profile_panel)
        plots = QSplitter(Qt.Orientation.Vertical)
        plots.addWidget(self.views)
        plots.addWidget(self.telemetry)
        plots.addWidget(self.profile_panel)
        plots.setSizes([330, 390, 240])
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
        self.site_list = choice_list(SITES)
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
        self.report_btn = QPushButton("Export report …")
        self.report_btn.setToolTip("The session's PDF report for the physician: the scan, "
                                   "frames with their measurements, statistics")
        self.report_btn.clicked.connect(self.choose_report_file)
        row = QHBoxLayout()
        for b in (self.delete_btn, self.undo_btn, self.redo_btn):
            row.addWidget(b)
        side = QWidget()
        sv = QVBoxLayout(side)
        sv.addWidget(tool)
        sv.addWidget(self._auto_group())
        sv.addWidget(QLabel("Measurements in this session"))
        sv.addWidget(self.table, 1)
        sv.addLayout(row)
        sv.addWidget(self.stats_btn)
        sv.addWidget(self.report_btn)
        side.setMaximumWidth(400)
        return side

    def _auto_group(self) -> QGroupBox:
        box = QGroupBox("Automatic measurement")
        v = QVBoxLayout(box)
        self.auto_frame_btn = QPushButton("Auto-measure frame")
        self.auto_frame_btn.setToolTip("The algorithm's lines on this frame (Ctrl+M), dashed, "
                                       "each to accept, move or reject")
        self.auto_all_btn = QPushButton("All frames …")
        self.auto_all_btn.setToolTip("The algorithm's lines on every frame (Ctrl+Shift+M)")
        self.auto_frame_btn.clicked.connect(self.auto_measure_frame)
        self.auto_all_btn.clicked.connect(self.auto_measure_all)
        run = QHBoxLayout()
        run.addWidget(self.auto_frame_btn)
        run.addWidget(self.auto_all_btn)
        self.auto_info = QLabel("")
        self.auto_info.setWordWrap(True)
        self.accept_btn = QPushButton("Accept")
        self.accept_btn.setToolTip("Make the selected automatic line your measurement")
        self.reject_btn = QPushButton("Reject")
        self.reject_btn.setToolTip("Record that the selected automatic line is wrong (Delete)")
        self.accept_all_btn = QPushButton("Accept all on frame")
        self.accept_btn.clicked.connect(lambda: self.accept_auto(self._selected))
        self.reject_btn.clicked.connect(lambda: self.reject_auto(self._selected))
        self.accept_all_btn.clicked.connect(self.accept_all_on_frame)
        verdict = QHBoxLayout()
        for b in (self.accept_btn, self.reject_btn, self.accept_all_btn):
            verdict.addWidget(b)
        v.addLayout(run)
        v.addWidget(self.auto_info)
        v.addLayout(verdict)
        return box

    def _menus(self) -> None:
        session = self.menuBar().addMenu("&Session")
        self.report_action = session.addAction("&Export report (PDF) …",
                                               self.choose_report_file)
        self.export_actions = [
            session.addAction("Export &DICOM …", self.choose_dicom_folder),
            session.addAction("Export for 3D &Slicer …", self.choose_slicer_file),
            session.addAction("Export &CSV …", self.choose_csv_file),
            session.addAction("Se&nd to PACS …", self.choose_pacs),
        ]
        m = self.menuBar().addMenu("&Measure")
        self.menu_actions = {
            "auto frame": m.addAction("&Auto-measure this frame\tCtrl+M",
                                      self.auto_measure_frame),
            "auto all": m.addAction("Auto-measure &all frames …\tCtrl+Shift+M",
                                    self.auto_measure_all),
        }
        m.addSeparator()
        self.menu_actions["accept"] = m.addAction(
            "A&ccept the automatic line", lambda: self.accept_auto(self._selected))
        self.menu_actions["reject"] = m.addAction(
            "&Reject the automatic line", lambda: self.reject_auto(self._selected))
        self.menu_actions["accept all"] = m.addAction("Accept all automatic lines on this "
                                                      "&frame", self.accept_all_on_frame)
        self.measure_menu = m

    def _shortcuts(self) -> None:
        """One shortcut per key (:data:`KEYS`). Two shortcuts on one key (the platform's
        StandardKey.Redo is Ctrl+Shift+Z too) are ambiguous to Qt, and then neither runs."""
        actions = {"undo": self.undo, "redo": self.redo, "delete": self.delete_selected,
                   "cancel": self.cancel_pending, "next frame": lambda: self.step(1),
                   "previous frame": lambda: self.step(-1), "play": self.play_btn.toggle,
                   "zoom in": self.zoom_in, "zoom out": self.zoom_out, "fit": self.fit_frame,
                   "auto-measure frame": self.auto_measure_frame,
                   "auto-measure all": self.auto_measure_all}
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
        """Esc: forget a first point placed and stop picking a corner (on the panorama: drop
        the outline being drawn)."""
        if self.on_panorama():
            self.panorama.cancel_drawing()
            return
        self.vb.clear_pending()
        self.corner_btn.setChecked(False)

    # --- the panorama page ---------------------------------------------------------------------
    def on_panorama(self) -> bool:
        return self.pages.currentWidget() is self.panorama

    def show_panorama(self) -> PanoramaPanel:
        """Show the panorama page (reading the panorama the first time)."""
        self.pages.setCurrentWidget(self.panorama)
        return self.panorama

    def _page_changed(self, _index: int) -> None:
        if self.on_panorama():
            self.set_playing(False)
            self.play_btn.setChecked(False)
            self.panorama.activate()
            self.panorama.plot.setFocus()
        else:
            self.us_view.setFocus()

    def edited(self, message: str) -> None:
        """After an edit of the panorama page: redraw everything that shows the book."""
        self._after_edit(message)

    def message(self, text: str) -> None:
        self.statusBar().showMessage(text)

    def _operator_changed(self) -> None:
        name = self.operator.text().strip() or "anonymous"
        if not is_clinician(name):  # the algorithm's name: its lines would pass as reviewed
            self.operator.setText(self.book.operator)
            self.statusBar().showMessage(f"{name!r} is the automatic measurement's name, not "
                                         "an operator's")
            return
        if name != self.book.operator:
            self.book = MeasurementBook(self.data.folder, name)
            self._after_edit(f"Measuring as {name}")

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
        if self.on_panorama():
            self.panorama.delete_selected()
            return
        if self._selected is None:
            return
        if self._is_auto(self._selected):  # never deleted: rejected
            self.reject_auto(self._selected)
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
        self.panorama.refresh()  # the same book: an undo may have been an outline's
        self.statusBar().showMessage(message)

    def _update_buttons(self) -> None:
        self.undo_btn.setEnabled(self.book.can_undo)
        self.redo_btn.setEnabled(self.book.can_redo)
        self.delete_btn.setEnabled(self._selected is not None)
        auto = self._selected_auto()
        pending = self._pending_here()
        for w in (self.accept_btn, self.reject_btn):
            w.setEnabled(auto is not None)
        self.menu_actions["accept"].setEnabled(auto is not None)
        self.menu_actions["reject"].setEnabled(auto is not None)
        self.accept_all_btn.setEnabled(bool(pending))
        self.menu_actions["accept all"].setEnabled(bool(pending))
        if auto is not None:
            conf = "" if auto.confidence is None else f", confidence {auto.confidence:.2f}"
            self.auto_info.setText(f"Selected: {auto.label or auto.site} "
                                   f"{auto.thickness_mm:.2f} mm ({auto.operator}{conf}) — "
                                   "accept, drag to correct, or reject")
        elif pending:
            self.auto_info.setText(f"{len(pending)} automatic line"
                                   f"{'s' if len(pending) > 1 else ''} on this frame to "
                                   "review: click one")
        else:
            self.auto_info.setText("")

    # --- automatic lines ---------------------------------------------------------------------
    @property
    def auto_book(self) -> MeasurementBook:
        """The algorithm's book: its lines are recorded under its own name."""
        if self._auto_book is None:
            self._auto_book = MeasurementBook(self.data.folder, OPERATOR)
        return self._auto_book

    def _is_auto(self, mid: str | None) -> bool:
        try:
            return mid is not None and self.book.get(mid).automatic
        except KeyError:
            return False

    def _selected_auto(self):
        """The selected automatic line if it waits for this operator's verdict."""
        if not self._is_auto(self._selected) or self.book.review(self._selected) is not None:
            return None
        return self.book.get(self._selected)

    def _pending_here(self) -> list[Measurement]:
        frame = self._frame_index()
        return [] if frame is None else pending_automatic(self.book, self.book.for_frame(frame))

    def _profile_poll(self) -> None:
        """The profile's newly measured frames (the panels follow the model)."""
        self.model.poll()
        if self.model.profile.complete:
            self._profile_timer.stop()

    def _record_auto(self, results) -> list[Measurement]:
        items = new_automatic(results, self.data.frames, self._spacing,
                              self.auto_book.all())
        return self.auto_book.add_many(items)

    def auto_measure_frame(self) -> list[Measurement]:
        """The algorithm's lines on the current frame (recorded once per site)."""
        if self.index < 0:
            return []
        r = self.model.profile.result(self.index)
        self.model.poll()
        if r.problem or r.sites_problem:
            self.statusBar().showMessage("No automatic measurement: "
                                         f"{r.problem or r.sites_problem}")
            return []
        try:
            added = self._record_auto([r])
        except (OSError, ValueError) as exc:
            self.statusBar().showMessage(f"Automatic lines not saved: {exc}")
            return []
        found = ", ".join(SHORT.get(x.site, x.site) for x in r.sites) or "no site"
        self._after_edit(f"Automatic measurement: {found} found"
                         + ("" if added or not r.sites else " (already recorded)")
                         + " — accept, drag or reject each dashed line")
        return added

    def auto_measure_all(self) -> QProgressDialog | None:
        """The algorithm's lines on every frame, with a progress dialog that can cancel it
        (what was recorded before Cancel stays: it is the algorithm's record)."""
        n = self.data.n_frames
        if not n or self.progress_dialog is not None:
            return None
        self.set_playing(False)
        self.play_btn.setChecked(False)
        dlg = QProgressDialog("Measuring every frame automatically …", "Cancel", 0, n, self)
        dlg.setWindowTitle("Auto-measure all frames")
        dlg.setWindowModality(Qt.WindowModality.WindowModal)
        dlg.setMinimumDuration(0)
        dlg.setAutoClose(False)
        dlg.setAutoReset(False)
        dlg.setValue(0)
        self.progress_dialog = dlg
        state = {"next": 0, "added": 0, "problems": 0}
        timer = QTimer(dlg)

        def finish(cancelled: bool) -> None:
            timer.stop()
            self.progress_dialog = None
            dlg.close()
            dlg.deleteLater()
            self.activateWindow()  # the keys (frames, undo) act on the review again
            done = state["next"]
            self._after_edit(("Stopped: " if cancelled else "Automatic measurement: ")
                             + f"{state['added']} lines recorded on {done} of {n} frames"
                             + (f"; {state['problems']} frames could not be measured"
                                if state["problems"] else ""))

        def step() -> None:
            if dlg.wasCanceled():
                finish(True)
                return
            t0, batch = time.monotonic(), []
            while state["next"] < n and (not batch or time.monotonic() - t0 < AUTO_ALL_SLICE_S):
                r = self.model.profile.result(state["next"])
                state["problems"] += bool(r.problem or r.sites_problem)
                batch.append(r)
                state["next"] += 1
            try:
                state["added"] += len(self._record_auto(batch))
            except (OSError, ValueError) as exc:
                self.statusBar().showMessage(f"Automatic lines not saved: {exc}")
                finish(True)
                return
            self.model.poll()
            dlg.setValue(state["next"])
            if state["next"] >= n:
                finish(False)

        timer.timeout.connect(step)
        timer.start(0)
        dlg.show()
        return dlg

    def accept_auto(self, mid: str | None, p1=None, p2=None) -> Measurement | None:
        """Accept an automatic line as this operator's measurement (at moved points if
        given); the automatic line stays as it was."""
        if not self._is_auto(mid):
            return None
        try:
            m = self.book.accept(mid, p1, p2)
        except (OSError, KeyError, ValueError) as exc:
            self.statusBar().showMessage(f"Not accepted: {exc}")
            self._draw_measurements()  # a dragged line goes back
            return None
        self._selected = m.id
        moved = "" if p1 is None else " at the moved points"
        self._after_edit(f"Accepted{moved}: {m.site} {m.thickness_mm:.2f} mm, now yours "
                         f"({m.operator})")
        return m

    def reject_auto(self, mid: str | None) -> bool:
        if not self._is_auto(mid):
            return False
        try:
            self.book.reject(mid)
        except (OSError, KeyError, ValueError) as exc:
            self.statusBar().showMessage(f"Not rejected: {exc}")
            return False
        self._selected = None
        self._after_edit(f"Rejected the automatic line (by {self.book.operator}); Ctrl+Z "
                         "takes it back")
        return True

    def accept_all_on_frame(self) -> list[Measurement]:
        out = []
        for a in self._pending_here():
            try:
                out.append(self.book.accept(a.id))
            except (OSError, KeyError, ValueError) as exc:
                self.statusBar().showMessage(f"Not accepted: {exc}")
                break
        if out:
            self._selected = None
            self._after_edit(f"Accepted {len(out)} automatic lines on this frame")
        return out

    def _roi_moved(self, roi: pg.LineSegmentROI) -> None:
        mid = roi.measurement_id
        pts = [roi.mapToParent(h["item"].pos()) for h in roi.handles]
        p1, p2 = (self.to_pixels(QPointF(p.x(), p.y())) for p in pts)
        if self._is_auto(mid):  # an automatic line is not moved: accepted where it was put
            self.accept_auto(mid, p1, p2)
            return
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
            _release(roi)
        self._rois.clear()
        if self.index < 0:
            return
        frame = int(self.data.frames["index"][self.index])
        ms = self.book.for_frame(frame)
        mine = [m for m in ms if m.operator == self.book.operator or m.id == self._selected]
        corner = self.book.corner(frame)
        # the next bean-curd sites lie away from the corner: labels go on the corner's side
        side = -corner.toward if corner is not None else -1
        pending = {a.id for a in pending_automatic(self.book, ms)}
        for m in ms:
            if m.automatic:
                if m.id in pending:  # reviewed ones: the operator's own line is what counts
                    self._draw_auto(m)
                continue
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

    def _draw_auto(self, m: Measurement) -> None:
        """An automatic line waiting for this operator: dashed magenta, labelled "auto",
        movable (a move accepts it there), with Accept / Reject on its right-click menu."""
        a, b = self.to_view(m.p1_px), self.to_view(m.p2_px)
        sel = m.id == self._selected
        pen = pg.mkPen(AUTO_COLOUR, width=3 if sel else 2, style=Qt.PenStyle.DashLine)
        roi = AutoLineROI([a, b], self, pen=pen)
        roi.measurement_id = m.id
        roi.sigRegionChangeFinished.connect(self._roi_moved)
        roi.sigClicked.connect(lambda r, _ev: self._select(r.measurement_id))
        # beside the line on the other side from the operator's labels
        roi.text = self._line_label(auto_label(m), a, b, +1, colour=AUTO_COLOUR, gap=0.35)
        self.us_view.addItem(roi)
        self.us_view.addItem(roi.text)
        self._rois[m.id] = roi

    def _line_label(self, text: str, a, b, side: int, colour: str = "#ffeb3b",
                    gap: float = 0.1) -> pg.TextItem:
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
        item = pg.TextItem(text, color=colour,
                           anchor=(0.5, 1.0 + gap if toward_top else -gap),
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
        review = review_texts(self.book, ms)
        self.table.blockSignals(True)
        self.table.setRowCount(len(ms))
        for row, m in enumerate(ms):
            cells = (str(m.frame_index), f"{m.theta_deg:.1f}", m.label or m.site,
                     f"{m.thickness_mm:.2f}", m.operator, review[m.id])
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

    def _accept_menu_target(self) -> None:
        if self._menu_target is not None:
            self.accept_auto(self._menu_target)

    def _reject_menu_target(self) -> None:
        if self._menu_target is not None:
            self.reject_auto(self._menu_target)

    # --- the PDF report -----------------------------------------------------------------------
    def choose_report_file(self) -> None:
        from sarco_gui.store.report import default_report_path  # noqa: PLC0415 - matplotlib

        path, _ = QFileDialog.getSaveFileName(self, "Export report",
                                              str(default_report_path(self.data.folder)),
                                              "PDF files (*.pdf)")
        if path:
            if not path.lower().endswith(".pdf"):
                path += ".pdf"
            self.export_report(Path(path))

    def export_report(self, path: str | Path) -> ReportExport | None:
        """Make the session's PDF report into ``path`` in a worker thread, with a progress
        dialog that can cancel it; None while a report or Auto-measure all is under way."""
        if self.report_export is not None or self.progress_dialog is not None:
            return None
        self.set_playing(False)
        self.play_btn.setChecked(False)
        job = ReportExport(self.data.folder, Path(path), self, self.book.operator)
        job.finished.connect(self._report_finished)
        self.report_export = job
        self.report_btn.setEnabled(False)
        self.report_action.setEnabled(False)
        job.start()
        return job

    def _report_finished(self, outcome: str) -> None:
        job, self.report_export = self.report_export, None
        self.report_btn.setEnabled(True)
        self.report_action.setEnabled(True)
        self.activateWindow()
        if job is None:
            return
        audit = (f" (not recorded in the audit trail: {job.audit_warning})"
                 if job.audit_warning else "")
        if outcome == "written" and job.result is not None:
            r = job.result
            more = (f"; {len(r.problems)} data problem(s) named in it" if r.problems else "")
            self.statusBar().showMessage(f"Report written: {r.path} ({r.pages} pages){more}"
                                         + audit)
        elif outcome == "cancelled":
            self.statusBar().showMessage("Report cancelled: nothing was written" + audit)
        else:
            self.statusBar().showMessage(f"Report not written: {job.error}" + audit)
        job.deleteLater()

    # --- the other exports (DICOM, 3D Slicer, CSV, PACS) ----------------------------------
    def choose_dicom_folder(self) -> None:
        parent = QFileDialog.getExistingDirectory(self, "Export DICOM into a new folder in …",
                                                  str(self.data.folder.parent))
        if not parent:
            return
        ask = QMessageBox.question(
            self, "Export DICOM", "De-identify the files (DICOM PS3.15 basic profile: no "
            "pseudonym, operator, dates or identifiers of this session in them)?",
            QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No
            | QMessageBox.StandardButton.Cancel, QMessageBox.StandardButton.No)
        if ask == QMessageBox.StandardButton.Cancel:
            return
        self.export_dicom(Path(parent) / f"{self.data.folder.name}-dicom",
                          ask == QMessageBox.StandardButton.Yes)

    def choose_slicer_file(self) -> None:
        path, chosen = QFileDialog.getSaveFileName(
            self, "Export for 3D Slicer", str(self.data.folder.parent /
                                              f"{self.data.folder.name}.seq.mha"),
            "PLUS sequence metafile (*.seq.mha);;NRRD sequence (*.seq.nrrd)")
        if path:
            if not path.lower().endswith((".seq.mha", ".seq.nrrd")):
                path += ".seq.nrrd" if "nrrd" in chosen else ".seq.mha"
            self.export_slicer(Path(path))

    def choose_csv_file(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Export CSV", str(self.data.folder.parent /
                                    f"{self.data.folder.name}-measurements.csv"),
            "CSV files (*.csv)")
        if path:
            self.export_csv(Path(path if path.lower().endswith(".csv") else path + ".csv"))

    def choose_pacs(self) -> None:
        from sarco_gui.gui.dialogs.pacs_dialog import PacsDialog  # noqa: PLC0415

        dlg = PacsDialog(self)
        if dlg.exec():
            self.send_to_pacs(*dlg.values())

    def export_dicom(self, out: str | Path, deidentify: bool = False):
        from sarco_gui.gui.windows.session_export import dicom_job  # noqa: PLC0415

        return self._start_export(lambda: dicom_job(self.data.folder, Path(out), deidentify))

    def export_slicer(self, out: str | Path):
        from sarco_gui.gui.windows.session_export import slicer_job  # noqa: PLC0415

        return self._start_export(lambda: slicer_job(self.data.folder, Path(out)))

    def export_csv(self, out: str | Path):
        from sarco_gui.gui.windows.session_export import csv_job  # noqa: PLC0415

        return self._start_export(lambda: csv_job(self.data.folder, Path(out)))

    def send_to_pacs(self, pacs: str, aet: str, calling_aet: str = "",
                     deidentify: bool = False):
        from sarco_gui.gui.windows.session_export import send_job  # noqa: PLC0415

        return self._start_export(lambda: send_job(self.data.folder, pacs, aet, calling_aet,
                                                   deidentify))

    def _start_export(self, make):
        """Start one export (``make()`` builds its job; a bad address or name is said in the
        status bar); None while another export, a report or Auto-measure all runs."""
        from sarco_gui.gui.windows.session_export import BackgroundExport  # noqa: PLC0415

        if (self.export_job is not None or self.report_export is not None
                or self.progress_dialog is not None):
            return None
        try:
            job_spec = make()
        except SarcoError as exc:
            self.statusBar().showMessage(f"Not exported: {exc}")
            return None
        self.set_playing(False)
        self.play_btn.setChecked(False)
        job = BackgroundExport(self.data.folder, job_spec, self, self.book.operator)
        job.finished.connect(self._export_finished)
        self.export_job = job
        for a in self.export_actions:
            a.setEnabled(False)
        job.start()
        return job

    def _export_finished(self, outcome: str) -> None:
        job, self.export_job = self.export_job, None
        for a in self.export_actions:
            a.setEnabled(True)
        self.activateWindow()
        if job is None:
            return
        audit = (f" (not recorded in the audit trail: {job.audit_warning})"
                 if job.audit_warning else "")
        if outcome == "written":
            self.statusBar().showMessage(job.message + audit)
        elif outcome == "cancelled":
            self.statusBar().showMessage(f"{job.job.title} cancelled: "
                                         + (job.message or "nothing was written") + audit)
        else:
            self.statusBar().showMessage(f"{job.job.title} failed: "
                                         f"{job.error or job.message}" + audit)
        job.deleteLater()

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt API
        if self.report_export is not None:  # a report being made: stopped, nothing written
            self.report_export.cancel()
            self.report_export.wait(10)
        if self.export_job is not None:
            self.export_job.cancel()
            self.export_job.wait(10)
        self._profile_timer.stop()
        self._play.stop()
        self.model.profile.close()
        for roi in self._rois.values():
            _release(roi)
        self._rois.clear()
        self.panorama.close_down()
        super().closeEvent(event)

    def open_statistics(self):
        from sarco_gui.gui.windows.statistics_window import StatisticsWindow  # noqa: PLC0415

        self._stats = StatisticsWindow(self.book.all(), self.data.folder, parent=self,
                                       estop=self.estop, outlines=self.book.outlines())
        self._stats.show()
        self._stats.activateWindow()  # its keys (Esc closes it) go to it
        return self._stats


def _release(roi: pg.ROI) -> None:
    """Dispose of a line taken off the view, now and in order: its signals disconnected (their
    lambdas hold the window, the window held the line) and the line and its label deleted by
    Qt (``deleteLater``) with their child items (the handles, the label's text). Left to
    Python's garbage collector, such a cycle of wrappers of graphics items and their children
    was freed in whatever order the collector took, and a child freed after its parent
    crashed PySide6 now and then."""
    for sig in (roi.sigClicked, roi.sigRegionChangeFinished):
        try:
            sig.disconnect()
        except (RuntimeError, TypeError):  # nothing connected
            pass
    text, roi.text = roi.text, None
    if isinstance(roi, AutoLineROI):
        roi._owner = None
    for item in (text, roi):
        if item is not None:
            item.deleteLater()


class AutoLineROI(pg.LineSegmentROI):
    """An automatic line: a line segment whose right-click menu (the window's
    ``context_menu``) accepts or rejects it."""

    def __init__(self, positions, owner: QWidget, **kwargs) -> None:
        super().__init__(positions, **kwargs)
        self.setAcceptedMouseButtons(Qt.MouseButton.LeftButton | Qt.MouseButton.RightButton)
        self._owner = owner

    def contextMenuEnabled(self) -> bool:  # noqa: N802 - pyqtgraph API
        return True

    def getMenu(self) -> QMenu:  # noqa: N802 - pyqtgraph API
        self._owner._menu_target = self.measurement_id
        return self._owner.context_menu

    def raiseContextMenu(self, ev) -> None:  # noqa: N802 - pyqtgraph API
        """Only Accept and Reject (not the view's menu of axes and export)."""
        pos = ev.screenPos()
        self.getMenu().popup(QPoint(int(pos.x()), int(pos.y())))
