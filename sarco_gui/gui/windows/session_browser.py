"""The session browser: every saved session (date, subject, operator, state, frames), newest
first; open one to review and measure it."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QAbstractItemView,
    QFileDialog,
    QHBoxLayout,
    QLabel,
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
from sarco_gui.vocabulary import Outcome, session_state_label

__all__ = ["SessionBrowser"]

COLUMNS = ("date", "subject", "operator", "state", "frames", "phantom", "folder")
STATE_COLOURS = {Outcome.DONE: "#2e7d32", Outcome.ABORTED: "#ef6c00", Outcome.FAULT: "#c62828",
                 Outcome.EMERGENCY_STOP: "#c62828",
                 # the catalog's own words for a session being recorded now, one that did not
                 # close, or one that cannot be read
                 "recording": "#1565c0", "interrupted": "#6a1b9a", "unreadable": "#757575"}


class SessionBrowser(QMainWindow):
    def __init__(self, root: Path, operator: str = "", parent: QWidget | None = None,
                 estop: EmergencyStop | None = None) -> None:
        super().__init__(parent)
        self.root, self.operator = Path(root), operator
        self.estop = estop  # the scanning window's: this window may hide it during a scan
        self.reviews: list = []
        self.setWindowTitle("Sessions")
        self.resize(980, 560)
        self.where = QLabel("")
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.cellDoubleClicked.connect(lambda row, _col: self.open_row(row))
        self.open_btn = QPushButton("Open for review")
        self.open_btn.clicked.connect(self.open_selected)
        refresh = QPushButton("Refresh")
        refresh.clicked.connect(self.refresh)
        other = QPushButton("Other folder …")
        other.clicked.connect(self._choose_root)
        row = QHBoxLayout()
        row.addWidget(other)
        row.addWidget(refresh)
        row.addStretch(1)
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
        v.addWidget(self.table, 1)
        v.addLayout(row)
        self.setCentralWidget(body)
        self.refresh()

    def _choose_root(self) -> None:
        d = QFileDialog.getExistingDirectory(self, "Sessions folder", str(self.root))
        if d:
            self.root = Path(d)
            self.refresh()

    def refresh(self) -> None:
        self.sessions = list_sessions(self.root)
        self.where.setText(f"{len(self.sessions)} sessions in {self.root}")
        self.table.setRowCount(len(self.sessions))
        for i, s in enumerate(self.sessions):
            cells = (s.started_at[:19].replace("T", " "), s.subject, s.operator or "—",
                     session_state_label(s.state),
                     str(s.n_frames), s.phantom or "—", s.folder.name)
            for j, text in enumerate(cells):
                item = QTableWidgetItem(text)
                if j == 3 and s.state in STATE_COLOURS:
                    item.setForeground(QColor(STATE_COLOURS[s.state]))
                if j == 4:
                    item.setTextAlignment(Qt.AlignmentFlag.AlignRight |
                                          Qt.AlignmentFlag.AlignVCenter)
                tip = s.problem or s.reason
                if tip:
                    item.setToolTip(tip)
                self.table.setItem(i, j, item)
        self.table.resizeColumnsToContents()
        if self.sessions:
            self.table.selectRow(0)
        self.open_btn.setEnabled(bool(self.sessions))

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
