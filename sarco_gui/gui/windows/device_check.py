"""Tools ▸ Check devices: open every configured device, query it and close it again, as
``sarco devices`` does, in a worker thread (the window never waits on a serial port or a
camera), and show each device's state — ok, or the one-line reason it failed. Not while a scan
runs: its devices are in use."""

from __future__ import annotations

import threading
from collections.abc import Callable

from PySide6.QtCore import QTimer
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QAbstractItemView,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.config import Config
from sarco_gui.support import DeviceRow, check_devices

__all__ = ["DeviceCheckWindow"]

COLUMNS = ("device", "transport / port", "driver", "state")
STATE = COLUMNS.index("state")
POLL_MS = 50
OK, FAILED = "#2e7d32", "#c62828"


class DeviceCheckWindow(QWidget):
    """``busy()`` says whether a scan runs now (the check is refused then)."""

    def __init__(self, config: Config, *, phantom: str | None = None,
                 busy: Callable[[], bool] = lambda: False, parent: QWidget | None = None,
                 start: bool = True) -> None:
        super().__init__(parent)
        self.config, self.phantom, self.busy = config, phantom, busy
        self.setWindowTitle("Check devices")
        self.resize(1000, 300)
        self.rows: list[DeviceRow] | None = None
        self._result: list | None = None
        self._thread: threading.Thread | None = None
        self.status = QLabel("")
        self.status.setWordWrap(True)
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.setWordWrap(True)
        self.again_btn = QPushButton("Check again")
        self.again_btn.clicked.connect(self.start)
        row = QHBoxLayout()
        row.addStretch(1)
        row.addWidget(self.again_btn)
        v = QVBoxLayout(self)
        v.addWidget(self.status)
        v.addWidget(self.table, 1)
        v.addLayout(row)
        self._poll = QTimer(self)
        self._poll.timeout.connect(self._collect)
        self._busy_timer = QTimer(self)  # a scan may start or end while this window is open
        self._busy_timer.timeout.connect(self._update_button)
        self._busy_timer.start(250)
        if start:
            self.start()
        else:
            self._update_button()

    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _update_button(self) -> None:
        free = not self.busy() and not self.running()
        if self.again_btn.isEnabled() != free:
            self.again_btn.setEnabled(free)
        if self.busy() and not self.running():
            self.status.setText("A scan is running: its devices are in use. Check them when "
                                "it has ended.")

    def start(self) -> bool:
        """Check in a worker thread; False if a scan runs or a check is under way."""
        if self.running():
            return False
        if self.busy():
            self._update_button()
            return False
        self._result = None
        self.status.setText("Opening each device …")
        self.again_btn.setEnabled(False)
        config, phantom = self.config, self.phantom

        def work() -> None:
            try:
                self._result = check_devices(config, speed=None, phantom=phantom)
            except Exception as exc:  # noqa: BLE001 - one line in the window, never a crash
                self._result = [DeviceRow("devices", "", "", f"FAILED: {type(exc).__name__}: "
                                          f"{exc}", False)]

        self._thread = threading.Thread(target=work, name="device-check", daemon=True)
        self._thread.start()
        self._poll.start(POLL_MS)
        return True

    def wait(self, timeout: float | None = None) -> None:
        """For tests and closing: the worker's end, then its rows shown."""
        if self._thread is not None:
            self._thread.join(timeout)
        self._collect()

    def _collect(self) -> None:
        if self.running() or self._result is None:
            return
        self._poll.stop()
        self.rows, self._result = self._result, None
        self._show(self.rows)
        self._update_button()

    def _show(self, rows: list[DeviceRow]) -> None:
        self.table.setRowCount(len(rows))
        for i, r in enumerate(rows):
            for j, text in enumerate((r.device, r.transport, r.driver, r.state)):
                item = QTableWidgetItem(text)
                item.setToolTip(text)
                if j == STATE:
                    item.setForeground(QColor(OK if r.ok else FAILED))
                    f = item.font()
                    f.setBold(True)
                    item.setFont(f)
                self.table.setItem(i, j, item)
        self.table.resizeColumnsToContents()
        for j in range(STATE):  # the state (a failure's reason) gets the room left
            self.table.setColumnWidth(j, min(self.table.columnWidth(j), 330))
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.resizeRowsToContents()
        bad = [r for r in rows if not r.ok]
        if bad:
            self.status.setText(f"{len(bad)} of {len(rows)} failed: " +
                                "; ".join(f"{r.device}: {r.state.removeprefix('FAILED: ')}"
                                          for r in bad))
        else:
            self.status.setText(f"All {len(rows)} ok.")
        self.status.setStyleSheet(f"color: {FAILED if bad else OK}; font-weight: bold;")

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt API
        self._poll.stop()
        self._busy_timer.stop()
        super().closeEvent(event)
