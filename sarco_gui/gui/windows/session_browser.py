"""The session browser: the sessions folder's catalog (date, subject, operator, state, frames,
measurements), newest first, filtered by subject, date range, operator and state; open one to
review and measure it, or move it to the trash (kept, and recorded as deleted by whom).

The rows come from the catalog (``store/registry.py``), brought up to date with the folders at
each refresh (a session written by ``sarco scan`` meanwhile appears); filtering is a query of
the catalog, not a scan of the folders. If the catalog cannot be used at all (a read-only
folder, say) the browser lists the folders as before, unfiltered, and says why.
"""

from __future__ import annotations

import datetime as _dt
import time
from pathlib import Path

from PySide6.QtCore import QDate, Qt, QTimer
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QAbstractItemView,
    QCheckBox,
    QComboBox,
    QDateEdit,
    QDialog,
    QDialogButtonBox,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMainWindow,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.errors import SarcoError
from sarco_gui.gui.widgets.estop import EmergencyStop, EmergencyStopButton
from sarco_gui.store.catalog import list_sessions
from sarco_gui.store.registry import FINAL_STATES, Registry
from sarco_gui.vocabulary import Outcome, session_state_label

__all__ = ["SessionBrowser", "WhoDialog"]

COLUMNS = ("date", "subject", "operator", "state", "frames", "phantom", "measurements",
           "folder")
STATE_COLOURS = {Outcome.DONE: "#2e7d32", Outcome.ABORTED: "#ef6c00", Outcome.FAULT: "#c62828",
                 Outcome.EMERGENCY_STOP: "#c62828",
                 # the catalog's own words for a session being recorded now, one that did not
                 # close, one that cannot be read, and one whose folder has gone
                 "recording": "#1565c0", "interrupted": "#6a1b9a", "unreadable": "#757575",
                 "missing": "#757575"}
TRASH = "in the trash"  # the state filter's entry for the trash's sessions
FILTER_DELAY_MS = 150  # typing in the subject box: filter once the typing pauses
AUTO_REFRESH_S = 2.0  # coming back to the window refreshes, at most this often


class WhoDialog(QDialog):
    """Asks before a session is moved to the trash (or restored), and who does it."""

    def __init__(self, parent: QWidget, title: str, text: str, action: str,
                 operator: str) -> None:
        super().__init__(parent)
        self.setWindowTitle(title)
        self.setWindowModality(Qt.WindowModality.WindowModal)
        v = QVBoxLayout(self)
        label = QLabel(text)
        label.setWordWrap(True)
        v.addWidget(label)
        row = QHBoxLayout()
        row.addWidget(QLabel("By (operator):"))
        self.who = QLineEdit(operator)
        self.who.setPlaceholderText("your name (recorded in the audit trail)")
        row.addWidget(self.who, 1)
        v.addLayout(row)
        self.buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Cancel)
        self.ok = self.buttons.addButton(action, QDialogButtonBox.ButtonRole.AcceptRole)
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        v.addWidget(self.buttons)
        self.who.textChanged.connect(lambda t: self.ok.setEnabled(bool(t.strip())))
        self.ok.setEnabled(bool(operator.strip()))


class SessionBrowser(QMainWindow):
    def __init__(self, root: Path, operator: str = "", parent: QWidget | None = None,
                 estop: EmergencyStop | None = None) -> None:
        super().__init__(parent)
        self.root, self.operator = Path(root), operator
        self.estop = estop  # the scanning window's: this window may hide it during a scan
        self.reviews: list = []
        self.registry: Registry | None = None
        self.sessions: list = []
        self.who_dialog: WhoDialog | None = None
        self._synced = 0.0
        self.setWindowTitle("Sessions")
        self.resize(1080, 600)
        self.where = QLabel("")
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.cellDoubleClicked.connect(lambda row, _col: self.open_row(row))
        self.table.itemSelectionChanged.connect(self._selection_changed)
        self.open_btn = QPushButton("Open for review")
        self.open_btn.clicked.connect(self.open_selected)
        self.trash_btn = QPushButton("Move to trash …")
        self.trash_btn.setToolTip("Move the session into the trash folder of the sessions "
                                  "folder (kept whole; it can be restored)")
        self.trash_btn.clicked.connect(self.ask_trash)
        self.restore_btn = QPushButton("Restore")
        self.restore_btn.clicked.connect(self.ask_restore)
        self.refresh_btn = QPushButton("Refresh")
        self.refresh_btn.clicked.connect(self.refresh)
        other = QPushButton("Other folder …")
        other.clicked.connect(self._choose_root)
        row = QHBoxLayout()
        row.addWidget(other)
        row.addWidget(self.refresh_btn)
        row.addStretch(1)
        row.addWidget(self.trash_btn)
        row.addWidget(self.restore_btn)
        row.addWidget(self.open_btn)
        body = QWidget()
        v = QVBoxLayout(body)
        if estop is not None:
            top = QHBoxLayout()
            top.addWidget(self.where, 1)
            self.estop_btn = EmergencyStopButton(estop)
            top.addWidget(self.estop_btn)
            v.addLayout(top)
        else:
            v.addWidget(self.where)
        v.addLayout(self._filters())
        v.addWidget(self.table, 1)
        v.addLayout(row)
        self.setCentralWidget(body)
        self.refresh()

    # --- the filters ------------------------------------------------------------------------
    def _filters(self) -> QHBoxLayout:
        self.subject_filter = QLineEdit()
        self.subject_filter.setPlaceholderText("subject contains …")
        self.subject_filter.setClearButtonEnabled(True)
        self._filter_timer = QTimer(self)
        self._filter_timer.setSingleShot(True)
        self._filter_timer.setInterval(FILTER_DELAY_MS)
        self._filter_timer.timeout.connect(self.apply_filters)
        self.subject_filter.textChanged.connect(lambda _t: self._filter_timer.start())
        self.operator_filter = QComboBox()
        self.operator_filter.setMinimumContentsLength(12)
        self.state_filter = QComboBox()
        self.state_filter.addItem("any state", None)
        for s in (*FINAL_STATES, "recording", "interrupted", "unreadable", "missing"):
            self.state_filter.addItem(session_state_label(s), s)
        self.state_filter.addItem(TRASH.capitalize(), TRASH)
        today = QDate.currentDate()
        self.from_check, self.from_date = QCheckBox("from"), QDateEdit(today.addMonths(-1))
        self.to_check, self.to_date = QCheckBox("to"), QDateEdit(today)
        for check, date in ((self.from_check, self.from_date), (self.to_check, self.to_date)):
            date.setCalendarPopup(True)
            date.setDisplayFormat("yyyy-MM-dd")
            date.setEnabled(False)
            check.toggled.connect(date.setEnabled)
            check.toggled.connect(lambda _on: self.apply_filters())
            date.dateChanged.connect(lambda _d, c=check: c.isChecked() and self.apply_filters())
        self.operator_filter.currentIndexChanged.connect(lambda _i: self.apply_filters())
        self.state_filter.currentIndexChanged.connect(lambda _i: self.apply_filters())
        self.all_btn = QPushButton("All sessions")
        self.all_btn.setToolTip("Clear the filters")
        self.all_btn.clicked.connect(self.clear_filters)
        h = QHBoxLayout()
        h.addWidget(QLabel("Subject"))
        h.addWidget(self.subject_filter, 2)
        h.addWidget(QLabel("Operator"))
        h.addWidget(self.operator_filter, 1)
        h.addWidget(QLabel("State"))
        h.addWidget(self.state_filter, 1)
        for w in (self.from_check, self.from_date, self.to_check, self.to_date, self.all_btn):
            h.addWidget(w)
        return h

    def clear_filters(self) -> None:
        widgets = (self.subject_filter, self.operator_filter, self.state_filter,
                   self.from_check, self.to_check)
        for w in widgets:
            w.blockSignals(True)
        self.subject_filter.clear()
        self.operator_filter.setCurrentIndex(0)
        self.state_filter.setCurrentIndex(0)
        self.from_check.setChecked(False)
        self.to_check.setChecked(False)
        for w in widgets:
            w.blockSignals(False)
        self.from_date.setEnabled(False)
        self.to_date.setEnabled(False)
        self.apply_filters()

    def _filter_args(self) -> dict:
        state = self.state_filter.currentData()
        args = {"subject": self.subject_filter.text().strip(),
                "operator": self.operator_filter.currentData(),
                "state": None if state == TRASH else state, "trashed": state == TRASH}
        if self.from_check.isChecked():
            args["since"] = _date(self.from_date.date())
        if self.to_check.isChecked():
            args["until"] = _date(self.to_date.date())
        return args

    def _set_operators(self, names: list[str]) -> None:
        keep = self.operator_filter.currentData()
        self.operator_filter.blockSignals(True)
        self.operator_filter.clear()
        self.operator_filter.addItem("any operator", None)
        for n in names:
            self.operator_filter.addItem(n, n)
        i = self.operator_filter.findData(keep) if keep is not None else 0
        self.operator_filter.setCurrentIndex(max(i, 0))
        self.operator_filter.blockSignals(False)

    # --- the catalog ------------------------------------------------------------------------
    def _choose_root(self) -> None:
        d = QFileDialog.getExistingDirectory(self, "Sessions folder", str(self.root))
        if d:
            self.root = Path(d)
            self._close_registry()
            self.refresh()

    def _close_registry(self) -> None:
        if self.registry is not None:
            self.registry.close()
            self.registry = None

    def _catalog(self) -> Registry | None:
        """The catalog, brought up to date with the folders; None (said in the status bar)
        when it cannot be used."""
        try:
            if self.registry is None:
                self.registry = Registry.open(self.root)
            else:
                self.registry.sync()
        except SarcoError:
            self._close_registry()
            try:  # damaged since it was opened: opening again rebuilds it
                self.registry = Registry.open(self.root)
            except SarcoError as exc:
                self.statusBar().showMessage(f"The catalog cannot be used ({exc}); listing "
                                             "the folders unfiltered")
                return None
        for n in self.registry.notices:
            self.statusBar().showMessage(n)
        self.registry.notices.clear()
        self._synced = time.monotonic()
        return self.registry

    def refresh(self) -> None:
        """Bring the catalog up to date with the folders and show what the filters select."""
        reg = self._catalog() if self.root.is_dir() else None
        for w in (self.subject_filter, self.operator_filter, self.state_filter,
                  self.from_check, self.to_check):
            w.setEnabled(reg is not None)
        if reg is not None:
            self._set_operators(reg.session_operators())
        self.apply_filters()

    def apply_filters(self) -> None:
        """The catalog's sessions that the filters select, into the table (no folder read)."""
        self._filter_timer.stop()
        if self.registry is not None:
            try:
                self.sessions = self.registry.sessions(**self._filter_args())
            except SarcoError as exc:
                self.statusBar().showMessage(str(exc))
                self.sessions = []
            total = self.registry.counts()["sessions"]
            shown = f"{len(self.sessions)} of {total} sessions" \
                if len(self.sessions) != total or self._filter_args()["trashed"] else \
                f"{total} sessions"
        else:
            self.sessions = list_sessions(self.root)
            shown = f"{len(self.sessions)} sessions"
        self.where.setText(f"{shown} in {self.root}")
        self._fill()

    def _fill(self) -> None:
        self.table.setUpdatesEnabled(False)
        try:
            self.table.clearContents()
            self.table.setRowCount(len(self.sessions))
            for i, s in enumerate(self.sessions):
                n_meas = getattr(s, "n_measurements", None)
                cells = (s.started_at[:19].replace("T", " "), s.subject, s.operator or "—",
                         session_state_label(s.state), str(s.n_frames), s.phantom or "—",
                         "—" if n_meas is None else str(n_meas), s.folder.name)
                tip = s.problem or s.reason
                for j, text in enumerate(cells):
                    item = QTableWidgetItem(text)
                    if j == 3 and s.state in STATE_COLOURS:
                        item.setForeground(QColor(STATE_COLOURS[s.state]))
                    if j in (4, 6):
                        item.setTextAlignment(Qt.AlignmentFlag.AlignRight |
                                              Qt.AlignmentFlag.AlignVCenter)
                    if tip:
                        item.setToolTip(tip)
                    self.table.setItem(i, j, item)
            self.table.resizeColumnsToContents()
        finally:
            self.table.setUpdatesEnabled(True)
        if self.sessions:
            self.table.selectRow(0)
        self._selection_changed()

    def _selected(self):
        rows = self.table.selectionModel().selectedRows()
        return self.sessions[rows[0].row()] if rows and rows[0].row() < len(self.sessions) \
            else None

    def _selection_changed(self) -> None:
        s = self._selected()
        trashed = bool(getattr(s, "trashed", False))
        usable = s is not None and s.state != "missing"
        self.open_btn.setEnabled(usable)
        self.trash_btn.setEnabled(usable and not trashed and self.registry is not None)
        self.restore_btn.setEnabled(usable and trashed and self.registry is not None)
        self.restore_btn.setVisible(trashed)
        self.trash_btn.setVisible(not trashed)

    def changeEvent(self, event) -> None:  # noqa: N802 - Qt API
        """Coming back to the window (from a review, a scan) shows what changed meanwhile."""
        super().changeEvent(event)
        if event.type() == event.Type.ActivationChange and self.isActiveWindow() and \
                time.monotonic() - self._synced > AUTO_REFRESH_S:
            self.refresh()

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt API
        self._close_registry()
        super().closeEvent(event)

    # --- open, trash, restore ---------------------------------------------------------------
    def open_selected(self):
        rows = self.table.selectionModel().selectedRows()
        return self.open_row(rows[0].row()) if rows else None

    def open_row(self, row: int):
        from sarco_gui.gui.windows.review_window import ReviewWindow  # noqa: PLC0415

        s = self.sessions[row]
        try:
            win = ReviewWindow(s.folder, operator=self.operator, estop=self.estop)
        except SarcoError as exc:
            self.statusBar().showMessage(f"Cannot open {s.folder.name}: {exc}")
            return None
        win.show()
        self.reviews.append(win)
        return win

    def _open_in_review(self, folder: Path) -> bool:
        return any(w.isVisible() and Path(w.data.folder).absolute() == folder.absolute()
                   for w in self.reviews)

    def ask_trash(self) -> WhoDialog | None:
        """Asks (a window-modal dialog) before moving the selected session to the trash."""
        s = self._selected()
        if s is None or self.registry is None:
            return None
        if self._open_in_review(s.folder):
            self.statusBar().showMessage(f"{s.folder.name} is open for review: close its "
                                         "review window first")
            return None
        text = (f"Move the session of {s.subject or 'an unnamed subject'} "
                f"({s.started_at[:16].replace('T', ' ') or 'date unknown'}, "
                f"{s.n_frames} frames, {getattr(s, 'n_measurements', 0)} measurements) to the "
                f"trash?\n\nIts folder {s.folder.name} is moved into "
                f"{self.root / 'trash'}, whole; it can be restored. The audit trail records "
                "who deleted it and when.")
        dlg = WhoDialog(self, "Move to trash", text, "Move to trash", self.operator)
        dlg.accepted.connect(lambda: self._do(self.registry.trash, s, dlg.who.text(),
                                              "moved to the trash"))
        self.who_dialog = dlg
        dlg.open()
        return dlg

    def ask_restore(self) -> WhoDialog | None:
        s = self._selected()
        if s is None or self.registry is None:
            return None
        dlg = WhoDialog(self, "Restore", f"Bring {s.folder.name} back from the trash?",
                        "Restore", self.operator)
        dlg.accepted.connect(lambda: self._do(self.registry.restore, s, dlg.who.text(),
                                              "restored"))
        self.who_dialog = dlg
        dlg.open()
        return dlg

    def _do(self, action, s, who: str, done: str) -> None:
        try:
            action(s.folder, who.strip())
        except SarcoError as exc:
            self.statusBar().showMessage(str(exc))
        else:
            self.statusBar().showMessage(f"{s.folder.name} {done} by {who.strip()}")
        self.refresh()


def _date(q: QDate) -> _dt.date:
    return _dt.date(q.year(), q.month(), q.day())
