"""The app's one emergency stop, reachable from every window while a scan runs.

:class:`EmergencyStop` belongs to the scanning window, which arms it when a scan starts and
disarms it when the scan has ended. While armed, Esc stops the scan whichever of the app's
windows is in front (a review window, the session browser, the statistics, a file dialog …):
an event filter on the application takes the key before any shortcut or dialog sees it, so a
dialog's Esc (close) or a window's own Esc shortcut cannot swallow it. Disarmed, Esc is left to
the windows. :class:`EmergencyStopButton` is the visible button each window shows, enabled only
while a scan runs.
"""

from __future__ import annotations

from PySide6.QtCore import QEvent, QObject, Qt, Signal
from PySide6.QtWidgets import QApplication, QPushButton

__all__ = ["ESTOP_STYLE", "EmergencyStop", "EmergencyStopButton"]

ESTOP_STYLE = ("QPushButton { background: #c62828; color: white; font-weight: bold; }"
               "QPushButton:disabled { background: #e0a0a0; color: #f5f5f5; }")


class EmergencyStop(QObject):
    """Armed while a scan runs: Esc anywhere in the app, or :meth:`press`, emits ``pressed``."""

    pressed = Signal()
    armed_changed = Signal(bool)

    def __init__(self, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.armed = False

    def arm(self, on: bool) -> None:
        """Watch every key of the application (only while a scan runs: the filter sees every
        event of the GUI thread, so it is not installed between scans)."""
        on = bool(on)
        if on == self.armed:
            return
        self.armed = on
        app = QApplication.instance()
        if on:
            app.installEventFilter(self)
        else:
            app.removeEventFilter(self)
        self.armed_changed.emit(on)

    def press(self) -> None:
        if self.armed:
            self.pressed.emit()

    def eventFilter(self, _obj: QObject, event: QEvent) -> bool:  # noqa: N802 - Qt API
        kind = event.type()
        if kind not in (QEvent.Type.ShortcutOverride, QEvent.Type.KeyPress) or \
                event.key() != Qt.Key.Key_Escape:
            return False
        if kind == QEvent.Type.ShortcutOverride:  # no shortcut may take it: it comes as a key
            event.accept()
        elif not event.isAutoRepeat():
            self.press()
        return True


class EmergencyStopButton(QPushButton):
    """A window's EMERGENCY STOP button, enabled while ``estop`` is armed."""

    def __init__(self, estop: EmergencyStop, text: str = "EMERGENCY STOP (Esc)",
                 parent=None) -> None:
        super().__init__(text, parent)
        self.setStyleSheet(ESTOP_STYLE)
        self.setMinimumHeight(36)
        self.setToolTip("Stop the running scan: every axis at once, and retract (Esc, from "
                        "any window of the app)")
        self.setEnabled(estop.armed)
        estop.armed_changed.connect(self.setEnabled)
        self.clicked.connect(estop.press)
