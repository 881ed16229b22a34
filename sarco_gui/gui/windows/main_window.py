"""The scanning window: subject and operator, Start / Pause / Abort / EMERGENCY STOP, the state
and progress, device status, and the live panels (scan-plane view with the fitted arcs and the
probe, r / θ ψ / Fr plots, the live ultrasound frame).

Fed only by engine records through :class:`EngineBridge`; the record slot only appends to ring
buffers, and a 40 Hz timer redraws one group of panels per tick.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPoint, QRect, Qt, QTimer, Signal
from PySide6.QtGui import QKeySequence, QPainter, QShortcut
from PySide6.QtWidgets import (
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMainWindow,
    QProgressBar,
    QPushButton,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from sarco_gui import __version__
from sarco_gui import records as R
from sarco_gui.app import GuiOptions, resolve_sessions_dir
from sarco_gui.config import Config
from sarco_gui.gui.bridge import EngineBridge
from sarco_gui.gui.dialogs.settings import SettingsDialog
from sarco_gui.gui.drawing import (
    FitItems,
    frame_rect,
    probe_outline,
    scan_plane_view,
    set_time_span,
    time_plot,
    ultrasound_view,
)
from sarco_gui.gui.ring import RingBuffer
from sarco_gui.gui.views.cloud3d import CloudView3D
from sarco_gui.gui.widgets.device_lights import DeviceLights
from sarco_gui.runner import ScanLauncher
from sarco_gui.settings import UserSettings, default_settings_path, save_settings

__all__ = ["MainWindow", "save_screenshot"]


def _set_text(label: QLabel, text: str) -> None:
    if label.text() != text:  # an unchanged label still repaints
        label.setText(text)


def save_screenshot(widget: QWidget, path: Path) -> None:
    """A PNG of ``widget`` as it is on screen."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pix = widget.grab()
    views = widget.findChildren(CloudView3D)
    if views:  # native GL windows are not in a widget grab: paint their frames in
        painter = QPainter(pix)
        for v in views:
            img = v.grab_image() if v.container is not None and v.isVisible() else None
            if img is not None and not img.isNull():
                r = v.container.rect()
                painter.drawImage(QRect(v.container.mapTo(widget, QPoint(0, 0)), r.size()),
                                  img)
        painter.end()
    if not pix.save(str(path)):
        raise OSError(f"could not save screenshot to {path}")

TELEMETRY_CAPACITY = 15 * 60 * 100  # 15 minutes of 100 Hz telemetry
LIVE_3D_POINTS = 40_000  # points drawn in the live 3D view (software OpenGL: ~25 ms a frame)
LIVE_SPAN_S = 120.0  # the telemetry plots show the last two minutes (a whole sweep and more)
DEVICE_FAULTS = ("watchdog", "device")  # fault kinds that are about a device (its light: red)
HEARTBEAT_MS = 250  # the scan pauses if the window is silent for scan.window_timeout_s
WORKSPACE_MM = 210.0  # half-width of the scan-plane view before a fit (r reaches 185 mm)
pg.setConfigOptions(antialias=True, background="w", foreground="k")


class MainWindow(QMainWindow):
    scan_finished = Signal(str)

    def __init__(self, config: Config, options: GuiOptions,
                 settings: UserSettings | None = None) -> None:
        super().__init__()
        self.config, self.options = config, options
        settings = settings or UserSettings({})
        self.settings_path = options.settings or default_settings_path()
        self.sessions_dir = resolve_sessions_dir(options, settings.sessions_dir)
        self._saved_operator = options.operator or settings.operator
        self.review_windows: list = []
        self.launcher: ScanLauncher | None = None
        self.outcome: tuple[str, str] | None = None
        self.state = "Idle"
        self.bridge = EngineBridge(self)
        self.bridge.connect_to(self.on_record)
        self.tele = RingBuffer(TELEMETRY_CAPACITY, 6)  # t, r, θ, ψ, F, set point
        self._frame = None
        self._fit = None
        self._dirty = False
        self._z_mm = config.capture.scan_z_mm
        self._progress: R.ProgressRecord | None = None
        self._probe_3d_last: tuple[float, float, float, float] | None = None
        self._us_geometry: tuple | None = None
        self._calibrated = False
        self._phase = 0
        self._pose: tuple[float, float, float] | None = None  # for the 2D view, then None
        self._pose_3d: tuple[float, float, float] | None = None  # for the 3D view, then None
        device = "simulated device" if options.sim else "real device"
        self.setWindowTitle(f"sarco_gui {__version__} — {device}")
        self.resize(1400, 900)
        self._build(device)
        self._menus()
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.redraw)
        self._timer.start(25)
        self._alive = QTimer(self)  # tells the scan process that this window still answers
        self._alive.timeout.connect(self._heartbeat)
        self._alive.start(HEARTBEAT_MS)

    # --- layout -------------------------------------------------------------------------------
    def _build(self, device: str) -> None:
        left = QWidget()
        lv = QVBoxLayout(left)
        who = QGroupBox("Subject")
        form = QFormLayout(who)
        self.subject = QLineEdit(self.options.subject or "anonymous")
        self.operator = QLineEdit(self._saved_operator)
        form.addRow("Pseudonym", self.subject)
        form.addRow("Operator", self.operator)
        lv.addWidget(who)
        self.start_btn = QPushButton("Start scan")
        self.pause_btn = QPushButton("Pause")
        self.abort_btn = QPushButton("Abort")
        self.estop_btn = QPushButton("EMERGENCY STOP\n(Esc)")
        self.start_btn.setMinimumHeight(56)
        self.start_btn.setStyleSheet("font-size: 16pt; font-weight: bold;")
        self.estop_btn.setMinimumHeight(80)
        self.estop_btn.setStyleSheet("background: #c62828; color: white; font-size: 15pt; "
                                     "font-weight: bold;")
        for b in (self.start_btn, self.pause_btn, self.abort_btn):
            lv.addWidget(b)
        self.settings_btn = QPushButton("Settings …")
        self.review_btn = QPushButton("Review sessions …")
        self.settings_btn.clicked.connect(self.open_settings)
        self.review_btn.clicked.connect(self.open_browser)
        lv.addWidget(self.estop_btn)
        self.start_btn.clicked.connect(self.start_scan)
        self.pause_btn.clicked.connect(self.toggle_pause)
        self.abort_btn.clicked.connect(self.abort_scan)
        self.estop_btn.clicked.connect(self.emergency_stop)
        QShortcut(QKeySequence(Qt.Key.Key_Escape), self, self.emergency_stop)
        QShortcut(QKeySequence("Ctrl+P"), self, self.toggle_pause)
        self.pause_btn.setToolTip("Lift the probe off and wait (Ctrl+P); again to resume")
        self.estop_btn.setToolTip("Stop every axis at once and retract (Esc)")
        status = QGroupBox("Status")
        sv = QVBoxLayout(status)
        self.state_label = QLabel("Idle")
        self.state_label.setStyleSheet("font-size: 15pt; font-weight: bold;")
        self.stage_label = QLabel("Ready")
        self.stage_label.setWordWrap(True)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.remaining = QLabel("")
        for w in (self.state_label, self.stage_label, self.progress, self.remaining):
            sv.addWidget(w)
        lv.addWidget(status)
        self.device_lights = DeviceLights(device)
        lv.addWidget(self.device_lights)
        self.message = QLabel("")
        self.message.setWordWrap(True)
        lv.addWidget(self.message)
        lv.addStretch(1)
        lv.addWidget(self.settings_btn)
        lv.addWidget(self.review_btn)
        left.setMaximumWidth(330)

        self.arc_view = scan_plane_view()
        # a fixed range (the workspace, then the fitted circle): a moving probe must not make
        # the view re-range, re-lay out its axes and repaint everything 30 times a second
        self.arc_view.disableAutoRange()
        self.arc_view.setRange(xRange=(-WORKSPACE_MM, WORKSPACE_MM),
                               yRange=(-WORKSPACE_MM, WORKSPACE_MM + 30), padding=0)
        self.pts_item = self.arc_view.plot([], [], pen=None, symbol="s", symbolSize=2,
                                           symbolBrush=(90, 90, 90, 140), symbolPen=None,
                                           name="points", antialias=False)
        self.out_item = self.arc_view.plot([], [], pen=None, symbol="x", symbolSize=7,
                                           symbolPen="m", name="outliers")
        self.fit_items = FitItems(self.arc_view, self.config.fit.n_arcs)
        self.probe_item = self.arc_view.plot([], [], pen=pg.mkPen("r", width=4), name="probe")

        self.f_plot = time_plot("Radial force Fr", "force [N]")
        sc = self.config.scan
        for y, color, style in ((sc.force_setpoint_n, "#2e7d32", Qt.PenStyle.DashLine),
                                (sc.force_soft_limit_n, "#ef6c00", Qt.PenStyle.DotLine),
                                (sc.force_hard_limit_n, "#c62828", Qt.PenStyle.SolidLine)):
            self.f_plot.addItem(pg.InfiniteLine(y, angle=0, pen=pg.mkPen(color, style=style)))
        self.f_curve = self.f_plot.plot([], [], pen=pg.mkPen("k", width=1), antialias=False)
        self.a_plot = time_plot("Arc angle θ and tilt ψ", "angle [°]")
        self.a_plot.addLegend(offset=(5, 5))
        self.th_curve = self.a_plot.plot([], [], pen=pg.mkPen("b", width=1), name="θ",
                                         antialias=False)
        self.psi_curve = self.a_plot.plot([], [], pen=pg.mkPen("m", width=1), name="ψ",
                                          antialias=False)
        self.r_plot = time_plot("Radial axis r", "r [mm]")
        self.r_curve = self.r_plot.plot([], [], pen=pg.mkPen("#00838f", width=1),
                                        antialias=False)
        for p in (self.f_plot, self.a_plot, self.r_plot):
            p.getPlotItem().setClipToView(True)  # only the visible samples are drawn
        self.a_plot.setXLink(self.f_plot)  # one time axis: the window sets its span
        self.r_plot.setXLink(self.f_plot)

        self.us_view, self.us_image = ultrasound_view("Ultrasound")

        self.cloud_view = CloudView3D(self.config.capture.angles_deg, max_points=LIVE_3D_POINTS)
        self.cloud_view.setMinimumHeight(220)
        views = self._views = QSplitter(Qt.Orientation.Vertical)
        views.addWidget(self.cloud_view)
        views.addWidget(self.arc_view)
        views.setSizes([420, 480])

        plots = QWidget()
        pv = QVBoxLayout(plots)
        for p in (self.f_plot, self.a_plot, self.r_plot):
            pv.addWidget(p)
        split = QSplitter(Qt.Orientation.Horizontal)
        split.addWidget(views)
        split.addWidget(self.us_view)
        split.addWidget(plots)
        split.setSizes([420, 300, 420])
        body = QWidget()
        h = QHBoxLayout(body)
        h.addWidget(left)
        h.addWidget(split, 1)
        self.setCentralWidget(body)
        self._set_buttons(running=False)
        self.statusBar().showMessage(f"Ready — {device}; sessions go to "
                                     f"{self.sessions_dir}")

    def _menus(self) -> None:
        m = self.menuBar().addMenu("&File")
        m.addAction("&Review sessions …", QKeySequence.StandardKey.Open, self.open_browser)
        m.addAction("&Settings …", QKeySequence("Ctrl+,"), self.open_settings)
        m.addSeparator()
        m.addAction("&Quit", QKeySequence.StandardKey.Quit, self.close)

    def open_settings(self) -> SettingsDialog | None:
        """The settings dialog (only between scans: a running scan keeps its settings)."""
        if self.launcher is not None and self.launcher.running():
            self.statusBar().showMessage("Settings can be changed when the scan has ended")
            return None
        dlg = SettingsDialog(self.config, self.sessions_dir, self)
        dlg.accepted.connect(lambda: self.apply_settings(dlg.result_config,
                                                         dlg.result_sessions_dir))
        dlg.open()
        return dlg

    def apply_settings(self, config: Config, sessions_dir: Path) -> None:
        self.config, self.sessions_dir = config, sessions_dir
        try:
            save_settings(self.settings_path, config, sessions_dir=sessions_dir,
                          operator=self.operator.text().strip())
        except OSError as exc:
            self.message.setText(f"Settings apply to this run but could not be saved to "
                                 f"{self.settings_path}: {exc.strerror or exc}")
        else:
            self.statusBar().showMessage(f"Settings saved; sessions go to {sessions_dir}")
        self._rebuild_arc_items()
        if config.capture.angles_deg != self.cloud_view.angles_deg:  # new colour key
            old = self.cloud_view
            self.cloud_view = CloudView3D(config.capture.angles_deg, max_points=LIVE_3D_POINTS)
            self._views.replaceWidget(0, self.cloud_view)
            old.deleteLater()

    def open_browser(self):
        from sarco_gui.gui.windows.session_browser import SessionBrowser  # noqa: PLC0415

        browser = SessionBrowser(self.sessions_dir, operator=self.operator.text().strip())
        browser.show()
        self.review_windows.append(browser)
        return browser

    def open_review(self, folder: Path):
        """A review window on one session folder (``sarco-gui --review DIR``)."""
        from sarco_gui.errors import SarcoError  # noqa: PLC0415
        from sarco_gui.gui.windows.review_window import ReviewWindow  # noqa: PLC0415

        try:
            win = ReviewWindow(folder, operator=self.operator.text().strip())
        except SarcoError as exc:
            self.message.setText(f"Cannot review {folder}: {exc}")
            return None
        win.show()
        self.review_windows.append(win)
        return win

    def _set_buttons(self, running: bool) -> None:
        self.settings_btn.setEnabled(not running)
        self.start_btn.setEnabled(not running)
        self.pause_btn.setEnabled(running)
        self.abort_btn.setEnabled(running)
        self.estop_btn.setEnabled(True)  # always

    # --- commands -----------------------------------------------------------------------------
    def start_scan(self) -> None:
        if self.launcher is not None and self.launcher.running():
            return
        self.tele = RingBuffer(TELEMETRY_CAPACITY, 6)
        self._fit, self._frame, self.outcome = None, None, None
        self.cloud_view.clear()
        self.device_lights.reset()
        self.fit_items.show(None)
        self.pts_item.setData([], [])
        self.out_item.setData([], [])
        self._calibrated = False
        self.arc_view.setRange(xRange=(-WORKSPACE_MM, WORKSPACE_MM),
                               yRange=(-WORKSPACE_MM, WORKSPACE_MM + 30), padding=0)
        self.message.setText("")
        self.launcher = ScanLauncher(self.config, self.sessions_dir,
                                     speed=self.options.speed,
                                     subject=self.subject.text().strip() or "anonymous",
                                     operator=self.operator.text().strip(),
                                     subscribers=[self.bridge])
        self.launcher.start()
        self._set_buttons(running=True)
        self.pause_btn.setText("Pause")
        self.stage_label.setText("Connecting to the devices …")

    def _heartbeat(self) -> None:
        if self.launcher is not None and self.launcher.running():
            self.launcher.heartbeat()

    def toggle_pause(self) -> None:
        if self.launcher is None:
            return
        if self.state == "Paused":
            self.launcher.resume()
        else:
            self.launcher.pause()

    def abort_scan(self) -> None:
        if self.launcher is not None:
            self.launcher.abort()

    def emergency_stop(self) -> None:
        if self.launcher is not None:
            self.launcher.emergency_stop()
        self.message.setText("EMERGENCY STOP pressed")

    # --- records (GUI thread) -----------------------------------------------------------------
    def on_record(self, rec: R.Record) -> None:
        if isinstance(rec, R.TelemetryRecord):
            self._z_mm = rec.z_mm
            # before the sensor's calibration the force still holds the probe's weight: the
            # engine watches it, the plot leaves it out (it is not the radial force yet)
            force = rec.force_n if self._calibrated else math.nan
            self.tele.append((rec.t_s, rec.r_mm, rec.theta_deg, rec.psi_deg, force,
                              rec.force_setpoint_n))
            self._dirty = True
        elif isinstance(rec, R.FrameRecord):
            self._frame = rec
        elif isinstance(rec, R.StateChanged):
            self.state = rec.new
            self.state_label.setText(rec.new)
            self.pause_btn.setText("Resume" if rec.new == "Paused" else "Pause")
            if rec.new == "Paused":
                self.message.setText(f"Paused: {rec.reason}")
        elif isinstance(rec, R.ProgressRecord):
            self._progress = rec  # shown by the redraw timer: labels repaint the window
        elif isinstance(rec, R.CalibrationRecord):
            self._calibrated = True
        elif isinstance(rec, R.CloudRecord):
            self.cloud_view.show_camera_cloud(rec.theta_deg, rec.points_mm, rec.z_mm,
                                              self.config.hand_eye,
                                              self.config.capture.max_radius_mm)
        elif isinstance(rec, R.FitRecord):
            self._fit = rec
            self._draw_fit()
            self.cloud_view.set_fit(rec.fit, self._z_mm)
        elif isinstance(rec, R.SessionStarted):
            self.device_lights.show_statuses(rec.info.get("devices", []))
        elif isinstance(rec, (R.WarningRecord, R.FaultRecord)):
            text = rec.message if isinstance(rec, R.WarningRecord) else \
                f"FAULT: {rec.message} → {rec.reaction}"
            self.message.setText(text)
            if isinstance(rec, R.FaultRecord) and rec.kind in DEVICE_FAULTS:
                self.device_lights.fault(rec.message)
        elif isinstance(rec, R.SessionClosed):
            self._show_progress()
            self.outcome = (rec.state, rec.reason)
            self._set_buttons(running=False)
            self.stage_label.setText(f"{rec.state}: {rec.reason}")
            where = self.launcher.folder if self.launcher else None
            if where is None:
                self.device_lights.fault(rec.reason)
                self.message.setText(f"The scan could not start: {rec.reason}")
                self.statusBar().showMessage("No session was recorded")
            else:
                self.statusBar().showMessage(f"Session {rec.state} — saved in {where}")
            self.scan_finished.emit(rec.state)

    def _rebuild_arc_items(self) -> None:
        """One curve (and legend entry) per configured arc."""
        self.fit_items.remove()
        self.fit_items = FitItems(self.arc_view, self.config.fit.n_arcs)

    def _draw_fit(self) -> None:
        rec = self._fit
        pts = rec.points_xy
        step = max(1, len(pts) // 2500)  # the view needs no more to show the band
        self.pts_item.setData(pts[::step, 0], pts[::step, 1])
        rows = np.asarray(rec.outliers, dtype=np.int64).ravel()  # rows of points_xy
        rows = rows[(rows >= 0) & (rows < len(pts))]
        self.out_item.setData(pts[rows, 0], pts[rows, 1])
        alg = rec.fit["algebraic"]
        half = alg["r"] + 45.0
        self.arc_view.setRange(xRange=(alg["cx"] - half, alg["cx"] + half),
                               yRange=(alg["cy"] - half, alg["cy"] + half), padding=0)
        self.fit_items.show(rec.fit)

    def _probe_3d(self, r: float, th: float, psi: float) -> None:
        """Move the probe in the 3D view at most 5 times a second, and only when it moved: each
        move re-renders the whole cloud, which software OpenGL does in tens of ms."""
        now = time.monotonic()
        last = self._probe_3d_last
        if last is not None and (now - last[0] < 0.2 or max(
                abs(r - last[1]), abs(th - last[2]), abs(psi - last[3])) < 0.5):
            return
        self._probe_3d_last = (now, r, th, psi)
        self.cloud_view.set_probe(r, th, psi, self._z_mm)

    def _show_progress(self) -> None:
        rec, self._progress = self._progress, None
        if rec is None:
            return
        _set_text(self.stage_label, rec.stage)
        value = int(rec.fraction * 1000)
        if value != self.progress.value():
            self.progress.setValue(value)
        _set_text(self.remaining, "" if rec.remaining_s is None else
                  f"about {math.ceil(rec.remaining_s)} s left in the sweep")

    def redraw(self) -> None:
        """The 40 Hz timer, one group of panels per tick (each at about 13 Hz): the telemetry
        plots, then the 2D views, then the 3D view. No single repaint draws them all, so the
        window never stops answering for the sum of their paints."""
        self._phase = (self._phase + 1) % 3
        if self._phase == 0:
            self._redraw_plots()
        elif self._phase == 1:
            self._redraw_views()
        else:
            self._redraw_3d()

    def _redraw_3d(self) -> None:
        if self._pose_3d is not None:
            self._probe_3d(*self._pose_3d)
            self._pose_3d = None

    def _report_dropped(self) -> None:
        """Once a scan process has ended: say if the live panels skipped updates (the session
        on disk has every record; only the display was thinned under a backlog)."""
        la = self.launcher
        if la is None or la.dropped_reported or la.running():
            return
        la.dropped_reported = True
        if la.dropped:
            self.statusBar().showMessage(
                self.statusBar().currentMessage() + f" · the live view skipped {la.dropped} "
                "updates to keep up (the session has every record)")

    def redraw_all(self) -> None:
        self._redraw_plots()
        self._redraw_views()
        self._redraw_3d()

    def _redraw_plots(self) -> None:
        if self._dirty and len(self.tele):
            d = self.tele.view()
            t = d[:, 0]
            # readings before the calibration are NaN; pyqtgraph must never see only NaNs (its
            # auto-range then re-ranges on every paint and the GUI thread repaints forever)
            ok = np.isfinite(d[:, 4])
            self.f_curve.setData(t[ok], d[ok, 4])
            self.th_curve.setData(t, d[:, 2])
            self.psi_curve.setData(t, d[:, 3])
            self.r_curve.setData(t, d[:, 1])
            set_time_span(self.f_plot, max(t[0], t[-1] - LIVE_SPAN_S), t[-1])  # scrolls
            self._pose = self._pose_3d = tuple(d[-1, 1:4])
            self._dirty = False

    def _redraw_views(self) -> None:
        self._show_progress()
        self._report_dropped()
        if self._pose is not None:
            r, th, psi = self._pose
            self.probe_item.setData(*probe_outline(r, th, psi))
            self._pose = None
        f = self._frame
        if f is not None:
            self.us_image.setImage(f.image, autoLevels=False, levels=(0, 255))
            geometry = frame_rect(f.image.shape, f.spacing_mm)
            if geometry != self._us_geometry:  # frame the image once, not on every frame
                self._us_geometry = geometry
                x, y, w, h = geometry
                self.us_image.setRect(x, y, w, h)
                self.us_view.disableAutoRange()
                self.us_view.setRange(xRange=(x, x + w), yRange=(y, y + h), padding=0.02)
            self.us_view.setTitle(f"θ {f.theta_deg:.1f}° · Fr {f.force_n:.2f} N")
            self._frame = None

    # --- screenshots and closing --------------------------------------------------------------
    def save_screenshot(self, path: Path) -> None:
        self.redraw_all()
        save_screenshot(self, path)

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt API
        if self.launcher is not None and self.launcher.running():
            self.launcher.abort()
            self.launcher.wait(30)
        super().closeEvent(event)
