"""The scanning window: subject and operator, Start / Pause / Abort / EMERGENCY STOP, the state
and progress, device status, the live panels (3D view, scan plane with the fitted arcs and the
probe, the ultrasound frame, Fr / θ ψ / r plots) and, when a scan ends, what it recorded.

Fed only by engine records through :class:`EngineBridge` into a :class:`ScanView` (the record
slot only updates the model), and a 40 Hz timer redraws one group of panels per tick from it.
"""

from __future__ import annotations

from pathlib import Path

import pyqtgraph as pg
from PySide6.QtCore import QPoint, QRect, Qt, QTimer, Signal
from PySide6.QtGui import QKeySequence, QPainter, QShortcut
from PySide6.QtWidgets import (
    QFormLayout,
    QFrame,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMainWindow,
    QMessageBox,
    QPushButton,
    QScrollArea,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from sarco_gui import __version__
from sarco_gui import records as R
from sarco_gui.app import GuiOptions, resolve_sessions_dir
from sarco_gui.config import Config
from sarco_gui.engine.procedures import expected_s
from sarco_gui.errors import SarcoError
from sarco_gui.gui.bridge import EngineBridge
from sarco_gui.gui.dialogs.settings import SettingsDialog
from sarco_gui.gui.panels import (
    CloudPanel,
    ProfilePanel,
    ScanPlanePanel,
    TelemetryPanel,
    UltrasoundPanel,
)
from sarco_gui.gui.views.cloud3d import CloudView3D
from sarco_gui.gui.widgets.device_lights import DeviceLights
from sarco_gui.gui.widgets.estop import EmergencyStop
from sarco_gui.gui.widgets.status import StatusPanel, SummaryBox, set_text
from sarco_gui.gui.windows.support_menus import SupportMenus
from sarco_gui.runner import ScanLauncher
from sarco_gui.settings import UserSettings, default_settings_path, save_settings
from sarco_gui.store.folders import check_folder
from sarco_gui.view import ScanView, Topic, Versions
from sarco_gui.vocabulary import Outcome, State

__all__ = ["MainWindow", "save_screenshot"]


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


def _scroll_from(layout: QVBoxLayout, first: QWidget) -> QScrollArea:
    """Move ``first`` and everything after it in ``layout`` into a vertical scroll area at
    its place: a column taller than the window (status, devices, a long end-of-scan summary)
    then scrolls instead of squeezing its labels unreadable, and what is above ``first`` (the
    commands, the EMERGENCY STOP) never leaves the screen."""
    inner = QWidget()
    iv = QVBoxLayout(inner)
    iv.setContentsMargins(0, 0, 0, 0)
    at = layout.indexOf(first)
    while layout.count() > at:
        item = layout.takeAt(at)
        if item.widget() is not None:
            iv.addWidget(item.widget())
        elif item.layout() is not None:
            iv.addLayout(item.layout())
        else:
            iv.addStretch(1)
    area = QScrollArea()
    area.setWidget(inner)
    area.setWidgetResizable(True)
    area.setFrameShape(QFrame.Shape.NoFrame)
    area.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
    layout.addWidget(area, 1)
    return area


LIVE_3D_POINTS = 40_000  # points drawn in the live 3D view (software OpenGL: ~25 ms a frame)
LIVE_SPAN_S = 120.0  # the telemetry plots show the last two minutes (a whole sweep and more)
PROBE_3D_INTERVAL_S = 0.2  # the live 3D probe moves at most 5 times a second
HEARTBEAT_MS = 250  # the scan pauses if the window is silent for scan.window_timeout_s
# records that change the status group: shown at once (rare); progress waits for the timer
_STATUS_RECORDS = (R.StateChanged, R.SessionStarted, R.WarningRecord, R.FaultRecord,
                   R.SessionClosed)
pg.setConfigOptions(antialias=True, background="w", foreground="k")
FOLDER_FIX = "choose another one in Settings … or start sarco-gui with --sessions-dir DIR"


class MainWindow(QMainWindow):
    scan_finished = Signal(str)
    start_refused = Signal(str)  # Start found no usable sessions folder: what is wrong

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
        self.model = ScanView(config)
        self.model.profile.remote = True  # the analysis in its own process (view/profile.py)
        self._messages = Versions(self.model, Topic.MESSAGES)
        self.bridge = EngineBridge(self)
        self.bridge.connect_to(self.on_record)
        self.estop = EmergencyStop(self)  # Esc and a button in every window, while a scan runs
        self.estop.pressed.connect(self.emergency_stop)
        self.subject_question: QMessageBox | None = None
        self._check_subject = False  # after an emergency stop, until the operator confirms
        self._phase = 0
        device = "simulated device" if options.sim else "real device"
        self.setWindowTitle(f"sarco_gui {__version__} — {device}")
        self.resize(1400, 900)
        self._build(device)
        self._menus()
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.redraw)
        self._timer.start(options.redraw_ms)
        self._alive = QTimer(self)  # tells the scan process that this window still answers
        self._alive.timeout.connect(self._heartbeat)
        self._alive.start(HEARTBEAT_MS)
        self.folder_dialog: QMessageBox | None = None
        self.folder_warning: str | None = None
        self._launch_timer = QTimer(self)  # Start waits for the last scan's process to end
        self._launch_timer.setSingleShot(True)
        self._launch_timer.setInterval(50)
        self._launch_timer.timeout.connect(self._launch)
        QTimer.singleShot(0, self, self.check_sessions_dir)  # at launch, once shown

    @property
    def state(self) -> State:
        """The engine's state as this window last drew it."""
        return self.model.state

    # --- layout -------------------------------------------------------------------------------
    def _build(self, device: str) -> None:
        left = self._controls(device)
        m = self.model
        self.cloud_panel = CloudPanel(m, max_points=LIVE_3D_POINTS,
                                      probe_interval_s=PROBE_3D_INTERVAL_S)
        self.cloud_panel.setMinimumHeight(220)
        self.scan_plane = ScanPlanePanel(m)
        self.us_panel = UltrasoundPanel(m)
        self.profile_panel = ProfilePanel(m)  # thickness along the sweep, as frames arrive
        self.telemetry = TelemetryPanel(m, span_s=LIVE_SPAN_S)
        views = QSplitter(Qt.Orientation.Vertical)
        views.addWidget(self.cloud_panel)
        views.addWidget(self.scan_plane)
        views.setSizes([420, 480])
        frame = QSplitter(Qt.Orientation.Vertical)
        frame.addWidget(self.us_panel)
        frame.addWidget(self.profile_panel)
        frame.setSizes([600, 300])
        split = QSplitter(Qt.Orientation.Horizontal)
        for w in (views, frame, self.telemetry):
            split.addWidget(w)
        split.setSizes([420, 340, 400])
        body = QWidget()
        h = QHBoxLayout(body)
        h.addWidget(left)
        h.addWidget(split, 1)
        self.setCentralWidget(body)
        self._set_buttons(running=False)
        self.statusBar().showMessage(f"Ready — {device}; sessions go to "
                                     f"{self.sessions_dir}")

    def _controls(self, device: str) -> QWidget:
        left = QWidget()
        lv = QVBoxLayout(left)
        who = QGroupBox("Subject")
        form = QFormLayout(who)
        # never remembered between launches (a pseudonym is the subject's), never pre-set
        self.subject = QLineEdit(self.options.subject or "")
        self.subject.setPlaceholderText("the subject's pseudonym")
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
        for b in (self.start_btn, self.pause_btn, self.abort_btn, self.estop_btn):
            lv.addWidget(b)
        self.start_btn.clicked.connect(self.request_start)
        self.pause_btn.clicked.connect(self.toggle_pause)
        self.abort_btn.clicked.connect(self.abort_scan)
        self.estop_btn.clicked.connect(self.emergency_stop)
        QShortcut(QKeySequence("Ctrl+P"), self, self.toggle_pause)
        self.pause_btn.setToolTip("Lift the probe off and wait (Ctrl+P); again to resume")
        self.estop_btn.setToolTip("Stop every axis at once and retract (Esc)")
        self.status = StatusPanel(self.model)
        lv.addWidget(self.status)
        self.device_lights = DeviceLights(self.model, device)
        lv.addWidget(self.device_lights)
        self.message = QLabel("")
        self.message.setWordWrap(True)
        lv.addWidget(self.message)
        self.checked_btn = QPushButton("Subject checked — ready for next scan")
        self.checked_btn.setToolTip("After an emergency stop, Start is offered again once the "
                                    "subject has been checked")
        self.checked_btn.clicked.connect(self.confirm_subject_checked)
        self.checked_btn.hide()
        lv.addWidget(self.checked_btn)
        self.summary = SummaryBox()
        self.summary.review.connect(self.open_review)
        lv.addWidget(self.summary)
        lv.addStretch(1)
        self.settings_btn = QPushButton("Settings …")
        self.review_btn = QPushButton("Review sessions …")
        self.settings_btn.clicked.connect(self.open_settings)
        self.review_btn.clicked.connect(self.open_browser)
        lv.addWidget(self.settings_btn)
        lv.addWidget(self.review_btn)
        # fixed: the panels must not shift when the end-of-scan summary appears (a resized GL
        # view is black until it repaints)
        left.setFixedWidth(300)
        self.left_scroll = _scroll_from(lv, self.status)
        return left

    def _menus(self) -> None:
        m = self.menuBar().addMenu("&File")
        m.addAction("&Review sessions …", QKeySequence.StandardKey.Open, self.open_browser)
        m.addAction("&Settings …", QKeySequence("Ctrl+,"), self.open_settings)
        m.addSeparator()
        m.addAction("&Quit", QKeySequence.StandardKey.Quit, self.close)
        self.support_menus = SupportMenus(self)  # Tools and Help: for the hospital engineer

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
        self.model.configure(config)  # the panels follow (limits, capture angles' colours)

    def open_browser(self):
        from sarco_gui.gui.windows.session_browser import SessionBrowser  # noqa: PLC0415

        browser = SessionBrowser(self.sessions_dir, operator=self.operator.text().strip(),
                                 estop=self.estop)
        browser.show()
        self.review_windows.append(browser)
        return browser

    def open_review(self, folder: Path):
        """A review window on one session folder (``sarco-gui --review DIR``)."""
        from sarco_gui.gui.windows.review_window import ReviewWindow  # noqa: PLC0415

        try:
            win = ReviewWindow(folder, operator=self.operator.text().strip(), estop=self.estop)
        except SarcoError as exc:
            self.message.setText(f"Cannot review {folder}: {exc}")
            return None
        win.show()
        self.review_windows.append(win)
        return win

    def _set_buttons(self, running: bool) -> None:
        self.settings_btn.setEnabled(not running)
        self.start_btn.setEnabled(not running and not self._check_subject)
        self.subject.setEnabled(not running)  # what the field shows is what the session saves
        self.operator.setEnabled(not running)
        self.estop.arm(running)
        self.pause_btn.setEnabled(running)
        self.abort_btn.setEnabled(running)
        self.estop_btn.setEnabled(True)  # always

    # --- the sessions folder -----------------------------------------------------------------
    def check_sessions_dir(self) -> bool:
        """Whether sessions can be saved in the sessions folder (at launch and at Start). If
        not: a dialog that says what is wrong and how to fix it (an unattended run only gets
        the message line: nobody would close a dialog)."""
        chk = check_folder(self.sessions_dir, fix=FOLDER_FIX)
        self.folder_warning = chk.warning  # usable but nearly full
        if chk.ok:
            if chk.warning:
                self.message.setText(chk.warning)
            return True
        self._folder_unusable(chk.error)
        return False

    def _folder_unusable(self, problem: str) -> None:
        self.statusBar().showMessage(f"Sessions cannot be saved in {self.sessions_dir}")
        self.message.setText(problem)
        if self.options.quit_when_done:
            return
        box = self.folder_dialog
        if box is None:
            box = QMessageBox(QMessageBox.Icon.Warning, "Sessions folder", "",
                              QMessageBox.StandardButton.Close, self)
            box.addButton("Settings …", QMessageBox.ButtonRole.ActionRole).clicked.connect(
                self.open_settings)
            self.folder_dialog = box
        box.setText("Sessions cannot be saved in this folder, so no scan can start.")
        box.setInformativeText(problem)
        box.open()  # not exec(): the window (and its e-stop) keeps answering

    def _refuse_start(self, problem: str) -> None:
        self._folder_unusable(problem)
        self.start_refused.emit(problem)

    # --- commands -----------------------------------------------------------------------------
    def request_start(self) -> QMessageBox | None:
        """Start (the button): a scan without a pseudonym only once the operator has said so
        (the question is not modal to the event loop; it is returned, and kept, for tests)."""
        if self.subject.text().strip().lower() not in ("", "anonymous"):
            self.start_scan()
            return None
        box = QMessageBox(QMessageBox.Icon.Question, "No subject pseudonym",
                          "Scan without a subject pseudonym?",
                          QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No, self)
        box.setInformativeText("The session will be saved as “anonymous”.")
        box.setDefaultButton(QMessageBox.StandardButton.No)
        box.finished.connect(lambda _r: self._answered(box))
        self.subject_question = box
        box.open()
        return box

    def _answered(self, box: QMessageBox) -> None:
        self.subject_question = None
        if box.clickedButton() is box.button(QMessageBox.StandardButton.Yes):
            self.start_scan()
        box.deleteLater()

    def start_scan(self) -> None:
        """Start now, with the pseudonym as it is (``--autostart``: the operator has chosen)."""
        if self._check_subject:  # after an emergency stop: the subject is checked first
            return
        if self._launch_timer.isActive() or (self.launcher is not None and
                                             self.launcher.running() and self.outcome is None):
            return  # a scan is under way, or about to start
        if self.support_menus.checking():  # the device check or a calibration has the ports
            self.statusBar().showMessage("The device check or a calibration is still running: "
                                         "start the scan when it has finished")
            self.start_refused.emit("the device check or a calibration is still running")
            return
        if not self.check_sessions_dir():  # no scan, not even a session folder
            self.start_refused.emit(self.message.text())
            return
        if not self.subject.text().strip():
            self.subject.setText("anonymous")  # the field shows what the session saves
        self.outcome = None
        # nothing of the last scan is left on screen: state, stage, progress, time left (the
        # whole scan's estimate), lights, panels, messages, the summary, the status bar
        self.model.reset(stage="Connecting to the devices …",
                         remaining_s=expected_s(self.config))
        self.summary.hide()
        self.message.setText("")
        self.device_lights.refresh()
        self.statusBar().showMessage(f"Scanning — the session goes to {self.sessions_dir}" +
                                     (f" · {self.folder_warning}" if self.folder_warning else ""))
        self.start_btn.setEnabled(False)
        self._show_status()
        self._launch()

    def _launch(self) -> None:
        """The scan process, once the last one has ended: its session closes (and Start is
        enabled) a moment before it has closed its devices, and a Start pressed meanwhile
        used to do nothing at all."""
        last = self.launcher
        if last is not None and last.running():
            last.dropped_reported = True  # a new scan is on screen: not its status bar
            self._launch_timer.start()
            return
        self.launcher = ScanLauncher(self.config, self.sessions_dir,
                                     speed=self.options.speed,
                                     subject=self.subject.text().strip() or "anonymous",
                                     operator=self.operator.text().strip(),
                                     subscribers=[self.bridge], phantom=self.options.phantom)
        try:
            self.launcher.start()  # creates the session's folder
        except OSError as exc:  # the folder went away, or filled up, since the check
            self.launcher = None
            self._set_buttons(running=False)
            self._refuse_start(f"cannot save sessions in {self.sessions_dir}: "
                               f"{exc.strerror or exc}; {FOLDER_FIX}")
            return
        self._set_buttons(running=True)
        self.pause_btn.setText("Pause")
        self._show_status()

    def _heartbeat(self) -> None:
        if self.launcher is not None and self.launcher.running():
            self.launcher.heartbeat()

    def toggle_pause(self) -> None:
        if self.launcher is None:
            return
        if self.state == State.PAUSED:
            self.launcher.resume()
        else:
            self.launcher.pause()

    def abort_scan(self) -> None:
        if self.launcher is not None:
            self.launcher.abort()

    def emergency_stop(self) -> None:
        if self.launcher is None or not self.launcher.running():
            return
        self.launcher.emergency_stop()
        self.message.setText("Emergency stop: stopping every axis and retracting the probe …")

    def confirm_subject_checked(self) -> None:
        """The operator has checked the subject after an emergency stop: Start again."""
        self._check_subject = False
        self.checked_btn.hide()
        self._set_buttons(running=False)  # offered only once the scan has ended

    # --- records (GUI thread) -----------------------------------------------------------------
    def on_record(self, rec: R.Record) -> None:
        """Into the model; the panels draw it on their next tick. What the operator acts on
        (state, faults, the end) is shown at once."""
        self.model.feed(rec)
        if isinstance(rec, _STATUS_RECORDS):
            self._show_status()
            self.device_lights.refresh()
        if isinstance(rec, R.SessionClosed):
            self._closed(rec)

    def _closed(self, rec: R.SessionClosed) -> None:
        self.outcome = (rec.state, rec.reason)
        self._check_subject = rec.state == Outcome.EMERGENCY_STOP
        self.checked_btn.setVisible(self._check_subject)
        self._set_buttons(running=False)
        where = self.launcher.folder if self.launcher else None
        if where is None:
            self.message.setText(f"The scan could not start: {rec.reason}")
            self.statusBar().showMessage("No session was recorded")
        else:
            self.statusBar().showMessage(f"Session {rec.state} — saved in {where}")
            self.summary.show_session(where)
            QTimer.singleShot(0, self, lambda: self.left_scroll.ensureWidgetVisible(
                self.summary))
        self.scan_finished.emit(rec.state)

    def _show_status(self) -> None:
        if self.status.refresh():
            set_text(self.pause_btn, "Resume" if self.state == State.PAUSED else "Pause")
        if self._messages.changed() and self.model.message:
            set_text(self.message, self.model.message)

    # --- the redraw timer ---------------------------------------------------------------------
    def redraw(self) -> None:
        """The redraw timer (every ``--redraw-ms``, 25 ms: 40 Hz), one group of panels per tick
        (each at about 13 Hz by default): the telemetry plots, then the 2D views and labels,
        then the 3D view. No single repaint draws them all, so the window never stops
        answering for the sum of their paints."""
        self._phase = (self._phase + 1) % 3
        (self._redraw_plots, self._redraw_views, self._redraw_3d)[self._phase]()

    def _redraw_plots(self) -> None:
        self.telemetry.refresh()
        self.model.poll()  # the thickness profile's measurements, from their thread
        self.profile_panel.refresh()

    def _redraw_views(self) -> None:
        self._show_status()
        self._report_dropped()
        self.scan_plane.refresh()
        self.us_panel.refresh()

    def _redraw_3d(self) -> None:
        self.cloud_panel.refresh()

    def redraw_all(self) -> None:
        self._redraw_plots()
        self._redraw_views()
        self._redraw_3d()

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

    # --- screenshots and closing --------------------------------------------------------------
    def save_screenshot(self, path: Path) -> None:
        self.redraw_all()
        save_screenshot(self, path)

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt API
        if self.launcher is not None and self.launcher.running():
            self.launcher.abort()
            self.launcher.wait(30)
        self.model.profile.close()
        self.estop.arm(False)
        super().closeEvent(event)
