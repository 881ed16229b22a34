"""The review's measuring tools: the ultrasound view box (the left button measures, the right
button and the wheel pan and zoom) and the table of a session's measurements."""

from __future__ import annotations

import pyqtgraph as pg
from PySide6.QtCore import QPointF, Qt, Signal
from PySide6.QtWidgets import QAbstractItemView, QHeaderView, QTableWidget

__all__ = ["MeasureViewBox", "measurement_table"]


def measurement_table() -> QTableWidget:
    """One row per measurement (frame, θ, site, mm, operator), selected whole, read-only."""
    table = QTableWidget(0, 5)
    table.setHorizontalHeaderLabels(["frame", "θ [°]", "site", "mm", "operator"])
    table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
    table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
    table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
    table.verticalHeader().setVisible(False)
    hh = table.horizontalHeader()
    hh.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
    hh.setSectionResizeMode(2, QHeaderView.ResizeMode.Stretch)
    return table


class MeasureViewBox(pg.ViewBox):
    """A ViewBox whose left button measures (click, click — or press, drag, release) while the
    tool is on; the right button and the wheel still pan and zoom."""

    picked = Signal(QPointF, QPointF)  # two points in view coordinates (mm)
    first_point = Signal(object)  # QPointF of a pending first click, or None when cleared

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.measuring = True
        self._pending: QPointF | None = None
        self._drag_start: QPointF | None = None

    def clear_pending(self) -> None:
        self._pending = None
        self.first_point.emit(None)

    def mouseClickEvent(self, ev) -> None:  # noqa: N802 - Qt API
        if not (self.measuring and ev.button() == Qt.MouseButton.LeftButton):
            super().mouseClickEvent(ev)
            return
        ev.accept()
        p = self.mapSceneToView(ev.scenePos())
        if self._pending is None:
            self._pending = p
            self.first_point.emit(p)
        else:
            p1, self._pending = self._pending, None
            self.first_point.emit(None)
            self.picked.emit(p1, p)

    def mouseDragEvent(self, ev, axis=None) -> None:  # noqa: N802 - Qt API
        if not (self.measuring and ev.button() == Qt.MouseButton.LeftButton):
            super().mouseDragEvent(ev, axis)
            return
        ev.accept()
        if ev.isStart():
            self._drag_start = self.mapSceneToView(ev.buttonDownScenePos())
            self.first_point.emit(self._drag_start)
        elif ev.isFinish() and self._drag_start is not None:
            p1, self._drag_start = self._drag_start, None
            self.first_point.emit(None)
            self.picked.emit(p1, self.mapSceneToView(ev.scenePos()))
