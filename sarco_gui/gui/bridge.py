"""The one QObject that carries engine records into the GUI thread.

The engine calls the bridge (a subscriber) from its worker thread; the signal is delivered to
slots in the GUI thread through Qt's queued connection. Nothing else in the GUI touches the
engine's thread.
"""

from __future__ import annotations

from PySide6.QtCore import QObject, Qt, Signal

from sarco_gui.engine import records as R

__all__ = ["EngineBridge"]


class EngineBridge(QObject):
    record = Signal(object)

    def __call__(self, rec: R.Record) -> None:  # called in the engine's thread
        self.record.emit(rec)

    def connect_to(self, slot) -> None:
        self.record.connect(slot, Qt.ConnectionType.QueuedConnection)
