"""The review's measuring tools: the ultrasound view box (the left button measures or picks the
block's corner; the wheel zooms, the right or middle button drags the frame), the table of a
session's measurements (and of its outlines: :func:`record_table`) and the list a site or a
region is picked from (:func:`choice_list`)."""

from __future__ import annotations

import pyqtgraph as pg
from pyqtgraph import functions as fn
from PySide6.QtCore import QPointF, Qt, Signal
from PySide6.QtWidgets import (
    QAbstractItemView,
    QHeaderView,
    QListWidget,
    QListWidgetItem,
    QTableWidget,
)

__all__ = ["MeasureViewBox", "choice_list", "measurement_table", "pan_with", "record_table"]


def pan_with(vb: pg.ViewBox, ev) -> None:
    """Move ``vb``'s view with the pointer of a drag event (pyqtgraph's own left-button pan,
    for whichever button a view box gives it)."""
    ev.accept()
    tr = fn.invertQTransform(vb.childGroup.transform())
    d = tr.map(ev.lastPos() - ev.pos()) - tr.map(QPointF(0.0, 0.0))
    vb._resetTarget()
    vb.translateBy(x=d.x(), y=d.y())
    vb.sigRangeChangedManually.emit(vb.state["mouseEnabled"])


def record_table(headers, stretch: int) -> QTableWidget:
    """A read-only table of records, one per row, selected whole; the columns fit their
    contents but ``stretch``, which takes the rest of the width."""
    table = QTableWidget(0, len(headers))
    table.setHorizontalHeaderLabels(list(headers))
    table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
    table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
    table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
    table.verticalHeader().setVisible(False)
    hh = table.horizontalHeader()
    hh.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
    hh.setSectionResizeMode(stretch, QHeaderView.ResizeMode.Stretch)
    return table


def measurement_table() -> QTableWidget:
    """One row per measurement (frame, θ, site, mm, operator, review: an automatic line's
    verdict), selected whole, read-only."""
    return record_table(["frame", "θ [°]", "site", "mm", "operator", "review"], stretch=2)


def choice_list(names) -> QListWidget:
    """A list to pick one of ``names`` from (each item's user data is its name), all of them
    in view at once, the first picked: not a drop-down, whose pop-up could open with a
    neighbour under the pointer."""
    names = list(names)
    lst = QListWidget()
    lst.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
    for name in names:
        item = QListWidgetItem(name)
        item.setData(Qt.ItemDataRole.UserRole, name)
        lst.addItem(item)
    lst.setCurrentRow(0)
    lst.setFixedHeight(lst.sizeHintForRow(0) * len(names) + 6)
    return lst


class MeasureViewBox(pg.ViewBox):
    """A ViewBox whose left button measures (click, click — or press, drag, release) while the
    tool is on, or picks one point (the block's corner) while :attr:`picking_corner`; the wheel
    zooms about the pointer and the right or middle button drags the frame (pans)."""

    picked = Signal(QPointF, QPointF)  # two points in view coordinates (mm)
    first_point = Signal(object)  # QPointF of a pending first click, or None when cleared
    corner_picked = Signal(QPointF)  # the point clicked while picking_corner (then off again)

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.measuring = True
        self.picking_corner = False
        self._pending: QPointF | None = None
        self._drag_start: QPointF | None = None

    def zoom(self, factor: float) -> None:
        """Zoom about the view's centre: ``factor`` > 1 magnifies."""
        self.scaleBy((1.0 / factor, 1.0 / factor))

    def clear_pending(self) -> None:
        self._pending = None
        self.first_point.emit(None)

    def mouseClickEvent(self, ev) -> None:  # noqa: N802 - Qt API
        if self.picking_corner and ev.button() == Qt.MouseButton.LeftButton:
            ev.accept()
            self.picking_corner = False
            self.corner_picked.emit(self.mapSceneToView(ev.scenePos()))
            return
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
        if ev.button() in (Qt.MouseButton.RightButton, Qt.MouseButton.MiddleButton):
            self._pan(ev)
            return
        if self.picking_corner and ev.button() == Qt.MouseButton.LeftButton:
            ev.accept()  # a shaky click: the corner is where the button went down
            if ev.isFinish():
                self.picking_corner = False
                self.corner_picked.emit(self.mapSceneToView(ev.buttonDownScenePos()))
            return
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

    def _pan(self, ev) -> None:
        pan_with(self, ev)
