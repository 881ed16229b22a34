"""The one bridge that carries engine records into the GUI thread.

The engine calls the bridge (a subscriber) from its worker thread. That call does nothing but
append the record to a thread-safe deque: the worker thread never touches a Qt object, so it can
neither stall on the GUI nor race a window that is being closed. A timer in the GUI thread drains
the deque every ``interval_ms`` and re-emits each record as the ``record`` signal, in order, so
every slot runs in the GUI thread. However fast the engine runs (``--speed max``), the GUI does
one bounded batch per tick instead of one queued event per record.
"""

from __future__ import annotations

import collections
import time

from PySide6.QtCore import QObject, QTimer, Signal

from sarco_gui import records as R

__all__ = ["EngineBridge"]


class EngineBridge(QObject):
    record = Signal(object)  # emitted in the GUI thread

    def __init__(self, parent: QObject | None = None, interval_ms: int = 20,
                 budget_s: float = 0.025) -> None:
        super().__init__(parent)
        self._q: collections.deque[R.Record] = collections.deque()
        self.budget_s = budget_s
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.drain)
        self._timer.start(interval_ms)

    def __call__(self, rec: R.Record) -> None:  # called in the engine's thread
        self._q.append(rec)

    def drain(self) -> int:
        """Deliver queued records (GUI thread) until the queue is empty or the time budget is
        spent, so a backlog is worked off over several ticks without freezing the window."""
        n, t_end = 0, time.perf_counter() + self.budget_s
        q = self._q
        while q:
            self.record.emit(q.popleft())
            n += 1
            if time.perf_counter() > t_end:
                break
        return n

    def connect_to(self, slot) -> None:
        self.record.connect(slot)
