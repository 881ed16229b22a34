"""The review's panorama page: the session's sweep compounded into one image of the scan plane,
drawn to scale in the robot frame (x to the right, y up, mm; the aspect locked), and the
outlines of the regions whose cross-sectional area (CSA) is measured on it.

- **Build panorama …** (or Rebuild) compounds the session's frames and outlines its layers
  (``make_panorama``, in a thread, with a progress dialog that can cancel it).
- Tools: **Select / edit** (click an outline to select it; drag one of its vertices to move it,
  the outline's neighbouring points following smoothly; the left button elsewhere pans),
  **Polygon** (click the vertices; double-click or Enter closes, Backspace takes the last one
  back, Esc drops the drawing) and **Freehand** (press, trace, release: the path closes). The
  wheel zooms about the pointer; the right or middle button pans in every tool.
- The operator's outlines are solid cyan (yellow when selected) labelled with their area in
  cm², live while a vertex is dragged and while a polygon is drawn; other operators' are thin
  and unlabelled; the algorithm's outlines (``auto (csa …)``) that wait for this operator's
  verdict are dashed magenta: **Accept** (their own outline at its points), edit it (a vertex
  dragged: accepted as edited) or **Reject** (or Delete).
- Every edit is the operator's, in the session's measurement book with the thickness lines
  (undone and redone on the same stack: Ctrl+Z, Ctrl+Shift+Z).

The view model is :mod:`sarco_gui.view.csa`; this module only draws it and forwards the mouse.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pyqtgraph as pg
from pyqtgraph import functions as fn
from PySide6.QtCore import QPointF, Qt, QTimer
from PySide6.QtGui import QBrush, QColor, QKeySequence, QShortcut, QTransform
from PySide6.QtWidgets import (
    QApplication,
    QButtonGroup,
    QFormLayout,
    QGraphicsPathItem,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QProgressDialog,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.gui.drawing import fix_axes
from sarco_gui.gui.widgets.measure import choice_list, pan_with, record_table
from sarco_gui.store.measurements import REGIONS, MeasurementBook, Outline
from sarco_gui.view.csa import (
    FREEHAND,
    POLYGON,
    Drawing,
    PanoramaBuild,
    PanoramaModel,
    ShownOutline,
    dragged,
    listed_region,
    nearest_vertex,
    outline_text,
    pick,
    review_texts,
)

__all__ = ["PanoramaPanel", "PanoramaViewBox"]

AUTO_COLOUR = "#ff40ff"  # the algorithm's: dashed magenta, as its lines on the frames
MINE, SELECTED, OTHER, DRAWING = "#00e5ff", "#ffeb3b", "#80cbc4", "#ffeb3b"
BACKGROUND = (24, 28, 40)  # where no frame covers the plane (transparent pixels)
PICK_PX = 8  # a click this close (screen pixels) to an outline's edge or vertex is on it
REACH_PX = 30  # a dragged vertex pulls the outline's points this far along it (screen px)
SIMPLIFY_PX = 0.5  # a traced path is kept to within half a screen pixel
STEP_PX = 1.5  # a polygon's click this close to its last point adds none (a double-click)
MARKER_SPACING_PX = 6  # vertices closer than this on the screen get no handles
BUILD_POLL_MS = 100
ZOOM_STEP = 1.25


class PanoramaViewBox(pg.ViewBox):
    """A ViewBox whose left button is the panel's (:meth:`PanoramaPanel.view_clicked`,
    :meth:`~PanoramaPanel.view_dragged`; a drag the panel does not take pans); the right or
    middle button pans, the wheel zooms about the pointer."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.handler: PanoramaPanel | None = None  # set to None when the panel closes

    def mouseClickEvent(self, ev) -> None:  # noqa: N802 - Qt API
        if ev.button() == Qt.MouseButton.LeftButton and self.handler is not None:
            ev.accept()
            self.handler.view_clicked(self.mapSceneToView(ev.scenePos()), ev.double())
            return
        super().mouseClickEvent(ev)

    def mouseDragEvent(self, ev, axis=None) -> None:  # noqa: N802 - Qt API
        if ev.button() in (Qt.MouseButton.RightButton, Qt.MouseButton.MiddleButton):
            pan_with(self, ev)
            return
        if ev.button() == Qt.MouseButton.LeftButton and self.handler is not None:
            phase = "start" if ev.isStart() else "finish" if ev.isFinish() else "move"
            if self.handler.view_dragged(phase, self.mapSceneToView(ev.buttonDownScenePos()),
                                         self.mapSceneToView(ev.scenePos())):
                ev.accept()
                return
        super().mouseDragEvent(ev, axis)

    def zoom(self, factor: float) -> None:
        self.scaleBy((1.0 / factor, 1.0 / factor))


def _path(poly: np.ndarray, closed: bool = True):
    if closed and len(poly):
        poly = np.vstack([poly, poly[:1]])
    return fn.arrayToQPath(poly[:, 0], poly[:, 1], connect="all")


class _Markers(pg.ScatterPlotItem):
    """Points drawn over the panorama that never take a click (pyqtgraph's scatter accepts a
    click on one of its points, whatever its accepted buttons): a click on a vertex is the
    view's — a polygon's closing double-click, a selection."""

    def mouseClickEvent(self, ev) -> None:  # noqa: N802 - pyqtgraph API
        ev.ignore()


def _passive(item):
    """An overlay the mouse goes through to the view box (clicks are the panel's)."""
    item.setAcceptedMouseButtons(Qt.MouseButton.NoButton)
    item.setAcceptHoverEvents(False)
    return item


class PanoramaPanel(QWidget):
    """The review window's panorama page (see the module). ``window`` is the
    :class:`~sarco_gui.gui.windows.review_window.ReviewWindow`: its ``book`` (the operator's),
    ``edited(message)`` after an edit, ``message(text)``, ``undo``, ``redo``."""

    def __init__(self, window, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.window_ = window
        self.model = PanoramaModel(window.data.folder)
        self.tool = "select"
        self.drawing: Drawing | None = None
        self.selected: str | None = None
        self.shown: list[ShownOutline] = []
        self.build_job: PanoramaBuild | None = None
        self.progress_dialog: QProgressDialog | None = None
        self._drag: tuple[str, int, np.ndarray] | None = None  # outline id, vertex, polygon
        self._auto_books: dict[str, MeasurementBook] = {}
        self._last_click: tuple[float, tuple[float, float]] | None = None
        self._double_s = QApplication.doubleClickInterval() / 1000.0
        self._paths: list[QGraphicsPathItem] = []
        self._texts: list[pg.TextItem] = []
        self._items: dict[str, tuple[QGraphicsPathItem, pg.TextItem]] = {}
        self._build_ui()

    # --- layout -------------------------------------------------------------------------------
    def _build_ui(self) -> None:
        self.vb = PanoramaViewBox()
        self.vb.handler = self
        self.plot = pg.PlotWidget(viewBox=self.vb, title="Panorama (robot frame, scan plane)")
        self.vb.setBackgroundColor(BACKGROUND)  # the plane no frame covers
        self.plot.setAspectLocked(True)
        self.plot.setLabel("bottom", "x", units="mm")
        self.plot.setLabel("left", "y", units="mm")
        self.plot.showGrid(x=True, y=True, alpha=0.15)
        fix_axes(self.plot)
        self.image = pg.ImageItem(axisOrder="row-major")
        self.plot.addItem(self.image)
        self.vb.sigRangeChanged.connect(self._range_changed)
        # the outline being drawn: its edges, the closing edge dashed, its points, its area
        self.draw_curve = _passive(pg.PlotCurveItem(pen=pg.mkPen(DRAWING, width=2)))
        self.draw_close = _passive(pg.PlotCurveItem(
            pen=pg.mkPen(DRAWING, width=1, style=Qt.PenStyle.DashLine)))
        self.draw_points = _passive(_Markers(size=7, pen=pg.mkPen(DRAWING),
                                                       brush=pg.mkBrush(DRAWING)))
        self.draw_text = _passive(pg.TextItem("", color=DRAWING, anchor=(0, 1.2),
                                              fill=pg.mkBrush(0, 0, 0, 160)))
        self.vertex_item = _passive(_Markers(size=7, pen=pg.mkPen(SELECTED),
                                                       brush=pg.mkBrush(0, 0, 0, 0)))
        for z, item in enumerate((self.vertex_item, self.draw_curve, self.draw_close,
                                  self.draw_points, self.draw_text)):
            item.setZValue(40 + z)
            self.plot.addItem(item, ignoreBounds=True)
        self.info = QLabel("")
        self.info.setWordWrap(True)
        self.hint = QLabel("")
        self.hint.setWordWrap(True)
        self.hint.setStyleSheet("color: #666;")
        self.zoom_out_btn, self.zoom_in_btn, self.fit_btn = (QPushButton(t)
                                                             for t in ("−", "+", "Fit"))
        for b, slot, tip in ((self.zoom_out_btn, self.zoom_out, "Zoom out"),
                             (self.zoom_in_btn, self.zoom_in, "Zoom in"),
                             (self.fit_btn, self.fit_view, "Show the whole panorama")):
            b.setMaximumWidth(44)
            b.setToolTip(tip)
            b.clicked.connect(slot)
        zoom = QHBoxLayout()
        zoom.addWidget(QLabel("Zoom"))
        for b in (self.zoom_out_btn, self.zoom_in_btn, self.fit_btn):
            zoom.addWidget(b)
        zoom.addWidget(QLabel("wheel: zoom · right- or middle-drag: pan"), 1)
        left = QVBoxLayout()
        left.addWidget(self.plot, 1)
        left.addLayout(zoom)
        left.addWidget(self.info)
        left.addWidget(self.hint)
        h = QHBoxLayout(self)
        h.addLayout(left, 1)
        side = QWidget()
        side.setMaximumWidth(400)
        sv = QVBoxLayout(side)
        sv.setContentsMargins(0, 0, 0, 0)
        sv.addWidget(self._panorama_box())
        sv.addWidget(self._tools_box())
        sv.addWidget(QLabel("Outlines in this session"))
        sv.addWidget(self._outline_table(), 1)
        sv.addLayout(self._verdict_row())
        h.addWidget(side)
        for key, slot in (("Return", self.finish_drawing), ("Enter", self.finish_drawing),
                          ("Backspace", self.take_back_point)):
            sc = QShortcut(QKeySequence(key), self, slot)
            sc.setContext(Qt.ShortcutContext.WidgetWithChildrenShortcut)
        self._update_controls()

    def _panorama_box(self) -> QGroupBox:
        box = QGroupBox("Panorama")
        v = QVBoxLayout(box)
        self.build_btn = QPushButton("Build panorama …")
        self.build_btn.setToolTip("Compound the session's frames into one image of the scan "
                                  "plane and outline its layers (sarco panorama SESSION)")
        self.build_btn.clicked.connect(self.build)
        self.pano_info = QLabel("")
        self.pano_info.setWordWrap(True)
        v.addWidget(self.build_btn)
        v.addWidget(self.pano_info)
        return box

    def _tools_box(self) -> QGroupBox:
        box = QGroupBox("Outline a region (CSA)")
        form = QFormLayout(box)
        self.tool_btns: dict[str, QPushButton] = {}
        self.tool_group = QButtonGroup(self)
        row = QHBoxLayout()
        for name, text, tip in (
                ("select", "Select / edit", "Click an outline to select it, drag a vertex "
                 "to move it (the left button elsewhere pans)"),
                (POLYGON, "Polygon", "Click the vertices; double-click or Enter closes the "
                 "outline, Backspace takes the last point back, Esc drops it"),
                (FREEHAND, "Freehand", "Press, trace the region's edge, release: the path "
                 "closes")):
            b = QPushButton(text)
            b.setCheckable(True)
            b.setToolTip(tip)
            self.tool_group.addButton(b)
            self.tool_btns[name] = b
            row.addWidget(b)
        self.tool_btns["select"].setChecked(True)
        self.tool_group.buttonClicked.connect(self._tool_clicked)
        self.region_list = choice_list(REGIONS)
        self.label_edit = QLineEdit("")
        self.label_edit.setPlaceholderText("name of a custom region")
        self.operator_label = QLabel("")
        self.operator_label.setToolTip("Outlines are recorded under this name (change it on the "
                                       "Frames page)")
        form.addRow("Operator", self.operator_label)
        form.addRow(row)
        form.addRow("Region", self.region_list)
        form.addRow("Custom name", self.label_edit)
        return box

    def _outline_table(self) -> QTableWidget:
        t = record_table(["region", "cm²", "operator", "review"], stretch=0)
        t.itemSelectionChanged.connect(self._table_selected)
        self.table = t
        return t

    def _verdict_row(self) -> QVBoxLayout:
        self.accept_btn = QPushButton("Accept")
        self.accept_btn.setToolTip("Make the selected automatic outline yours")
        self.reject_btn = QPushButton("Reject")
        self.reject_btn.setToolTip("Record that the selected automatic outline is wrong")
        self.delete_btn = QPushButton("Delete")
        self.delete_btn.setToolTip("Delete the selected outline (Delete)")
        self.undo_btn = QPushButton("Undo")
        self.redo_btn = QPushButton("Redo")
        self.accept_btn.clicked.connect(self.accept_selected)
        self.reject_btn.clicked.connect(self.reject_selected)
        self.delete_btn.clicked.connect(self.delete_selected)
        self.undo_btn.clicked.connect(self.window_.undo)
        self.redo_btn.clicked.connect(self.window_.redo)
        self.stats_btn = QPushButton("Statistics …")
        self.stats_btn.clicked.connect(self.window_.open_statistics)
        v = QVBoxLayout()
        r1, r2 = QHBoxLayout(), QHBoxLayout()
        for b in (self.accept_btn, self.reject_btn, self.delete_btn):
            r1.addWidget(b)
        for b in (self.undo_btn, self.redo_btn, self.stats_btn):
            r2.addWidget(b)
        v.addLayout(r1)
        v.addLayout(r2)
        return v

    # --- the panorama -------------------------------------------------------------------------
    @property
    def book(self) -> MeasurementBook:
        return self.window_.book

    def activate(self) -> None:
        """Shown for the first time: read the panorama (and record its automatic outlines)."""
        if not self.model.loaded:
            self.reload()

    def reload(self) -> None:
        """Read the panorama from the session folder again and show it."""
        ok = self.model.load()
        if ok:
            self.image.setImage(self.model.image_rgba(), autoLevels=False)
            sx, sy, tx, ty = self.model.image_transform()
            self.image.setTransform(QTransform(sx, 0.0, 0.0, sy, tx, ty))
            self.image.setVisible(True)
            self._record_proposals()
            self.fit_view()
        else:
            self.image.clear()
            self.image.setVisible(False)
            if self.model.problem:
                self.window_.message(f"Panorama not shown: {self.model.problem}")
        self.pano_info.setText(self.model.describe())
        self.build_btn.setText("Rebuild panorama …" if ok else "Build panorama …")
        self.cancel_drawing()
        self.refresh()

    def _auto_book(self, operator: str) -> MeasurementBook:
        if operator not in self._auto_books:
            self._auto_books[operator] = MeasurementBook(self.model.folder, operator)
        return self._auto_books[operator]

    def _record_proposals(self) -> None:
        """The panorama's automatic outlines, recorded as the algorithm's once per panorama
        and region (like its lines, they then wait for each clinician's verdict)."""
        op = self.model.auto_operator
        if op is None:
            return
        try:
            book = self._auto_book(op)
            items = self.model.new_proposals(book.outlines())
            if items:
                book.add_outlines(items)
        except (OSError, ValueError) as exc:
            self.window_.message(f"Automatic outlines not recorded: {exc}")
        if self.model.notes:
            self.window_.message("Note: " + "; ".join(self.model.notes))

    def build(self) -> QProgressDialog | None:
        """Build (or rebuild) the panorama in a thread, with a progress dialog and Cancel."""
        if self.build_job is not None:
            return None
        self.cancel_drawing()
        job = PanoramaBuild(self.model.folder)
        dlg = QProgressDialog("Building the panorama …", "Cancel", 0, 1000, self)
        dlg.setWindowTitle("Panorama")
        dlg.setWindowModality(Qt.WindowModality.WindowModal)
        dlg.setMinimumDuration(0)
        dlg.setAutoClose(False)
        dlg.setAutoReset(False)
        dlg.setValue(0)
        self.build_job, self.progress_dialog = job, dlg
        self._build_timer = QTimer(dlg)
        self._build_timer.timeout.connect(self._build_step)
        job.start()
        self._build_timer.start(BUILD_POLL_MS)
        dlg.show()
        return dlg

    def _build_step(self) -> None:
        job, dlg = self.build_job, self.progress_dialog
        if job is None or dlg is None:
            return
        if dlg.wasCanceled():
            job.cancel()
        stage, fraction, done = job.poll()
        if not done:
            dlg.setLabelText(f"Building the panorama: {stage} …")
            dlg.setValue(int(round(1000 * min(max(fraction, 0.0), 1.0))))
            return
        self._build_timer.stop()
        self.build_job, self.progress_dialog = None, None
        dlg.close()
        dlg.deleteLater()
        if job.cancelled:
            self.window_.message("Panorama not built: cancelled (nothing was written)")
            return
        if job.error:
            self.window_.message(f"Panorama not built: {job.error}")
            self.pano_info.setText(f"Not built: {job.error}")
            return
        self.reload()
        if self.model.available:
            areas = self.model.info.meta.get("areas_cm2") or {}
            found = ", ".join(f"{k} {v:.2f} cm²" for k, v in areas.items())
            self.window_.message("Panorama built" + (f"; automatic outlines: {found} — accept, "
                                                     "edit or reject each" if found else ""))

    # --- drawing what the book has ------------------------------------------------------------
    def refresh(self) -> None:
        """Draw the outlines as the book has them now, and the list."""
        if not self.model.loaded:
            self._update_controls()
            return
        self.shown = self.model.shown(self.book) if self.model.available else []
        ids = {s.id for s in self.shown}
        if self.selected is not None and self.selected not in ids:
            self.selected = None
        self._items = {}
        for k, s in enumerate(self.shown):
            self._items[s.id] = self._item(k)
            self._style(*self._items[s.id], s)
        for path, text in zip(self._paths[len(self.shown):], self._texts[len(self.shown):],
                              strict=True):
            path.setVisible(False)
            text.setVisible(False)
        self._show_vertices()
        self._refresh_table()
        self._update_controls()

    def _item(self, k: int) -> tuple[QGraphicsPathItem, pg.TextItem]:
        """The k-th outline's items (kept and reused: none is deleted while the view lives)."""
        while len(self._paths) <= k:
            path = _passive(QGraphicsPathItem())
            text = _passive(pg.TextItem("", anchor=(0.5, 0.5), fill=pg.mkBrush(0, 0, 0, 150)))
            self.plot.addItem(path, ignoreBounds=True)
            self.plot.addItem(text, ignoreBounds=True)
            self._paths.append(path)
            self._texts.append(text)
        return self._paths[k], self._texts[k]

    def _style(self, path: QGraphicsPathItem, text: pg.TextItem, s: ShownOutline,
               polygon: np.ndarray | None = None, label: str | None = None) -> None:
        sel = s.id == self.selected
        if s.kind == "proposal":
            pen = pg.mkPen(AUTO_COLOUR, width=3 if sel else 2, style=Qt.PenStyle.DashLine)
            colour = AUTO_COLOUR
        else:
            colour = SELECTED if sel else MINE if s.kind == "mine" else OTHER
            pen = pg.mkPen(colour, width=3 if sel else 2 if s.kind == "mine" else 1)
        path.setPen(pen)
        fill = QColor(colour)
        fill.setAlpha(45 if sel else 0)
        path.setBrush(QBrush(fill))
        path.setPath(_path(s.polygon if polygon is None else polygon))
        path.setZValue(20 if sel else 10 if s.kind != "other" else 5)
        path.setVisible(True)
        words = s.text if label is None else label
        text.setText(words, color=colour)
        # a proposal's label below the point, the operator's above: the two outlines of one
        # region (the algorithm's and the clinician's) have their labels at the same point
        text.setAnchor((0.5, -0.15) if s.kind == "proposal" else (0.5, 1.15))
        text.setPos(*s.anchor)
        text.setZValue(30)
        text.setVisible(bool(words))

    def _show_vertices(self, polygon: np.ndarray | None = None) -> None:
        """The selected outline's vertices, as handles — unless they lie closer than a few
        screen pixels (a traced or automatic outline seen whole): then the edge itself is
        the handle (a press near it takes the nearest vertex)."""
        s = self._shown(self.selected)
        if s is None or self.tool != "select" or s.kind == "other":
            self.vertex_item.setData([], [])
            return
        p = s.polygon if polygon is None else polygon
        spacing = float(np.median(np.hypot(*np.diff(p, axis=0).T))) / self._px_mm()
        if spacing < MARKER_SPACING_PX:
            self.vertex_item.setData([], [])
        else:
            self.vertex_item.setData(p[:, 0], p[:, 1])

    def _range_changed(self, *_) -> None:
        """Zoomed: the selected outline's handles shown or not (see :meth:`_show_vertices`)."""
        if self.selected is not None and self._drag is None:
            self._show_vertices()

    def _shown(self, oid: str | None) -> ShownOutline | None:
        return next((s for s in self.shown if s.id == oid), None)

    def _refresh_table(self) -> None:
        outlines = sorted(self.book.outlines(), key=lambda o: (
            REGIONS.index(o.region), o.label, o.operator.casefold(), o.created_at))
        review = review_texts(self.book, self.model if self.model.available else None)
        self.table.blockSignals(True)
        self.table.setRowCount(len(outlines))
        for row, o in enumerate(outlines):
            for col, text in enumerate((listed_region(o), f"{o.area_cm2:.2f}", o.operator,
                                        review[o.id])):
                item = QTableWidgetItem(text)
                item.setData(Qt.ItemDataRole.UserRole, o.id)
                if col == 1:
                    item.setTextAlignment(Qt.AlignmentFlag.AlignRight
                                          | Qt.AlignmentFlag.AlignVCenter)
                self.table.setItem(row, col, item)
            if o.id == self.selected:
                self.table.selectRow(row)
        self.table.blockSignals(False)

    def _table_selected(self) -> None:
        rows = self.table.selectionModel().selectedRows()
        if rows:
            oid = self.table.item(rows[0].row(), 0).data(Qt.ItemDataRole.UserRole)
            self.select(oid if self._shown(oid) is not None else None)

    def _update_controls(self) -> None:
        have = self.model.available
        for b in self.tool_btns.values():
            b.setEnabled(have)
        s = self._shown(self.selected)
        proposal = s is not None and s.kind == "proposal"
        self.accept_btn.setEnabled(proposal)
        self.reject_btn.setEnabled(proposal)
        self.delete_btn.setEnabled(s is not None and s.kind != "other")
        self.undo_btn.setEnabled(self.book.can_undo)
        self.redo_btn.setEnabled(self.book.can_redo)
        self.build_btn.setEnabled(self.build_job is None and self.window_.data.n_frames > 0)
        self.operator_label.setText(self.book.operator)
        self.hint.setText(self._hint())
        if s is not None:
            o = s.outline
            what = {"proposal": f"automatic ({o.operator}), waiting for your verdict: accept, "
                                "drag its edge to correct it, or reject",
                    "mine": "yours: drag its edge (a vertex) to move it, Delete removes it",
                    "other": f"{o.operator}'s"}[s.kind]
            self.info.setText(f"Selected: {listed_region(o)} {o.area_cm2:.2f} cm², "
                              f"{len(o.polygon_mm)} points — {what}")
        elif self.drawing is None:
            pending = sum(x.kind == "proposal" for x in self.shown)
            self.info.setText(f"{pending} automatic outline{'s' if pending != 1 else ''} to "
                              "review: click one" if pending else "")

    def _hint(self) -> str:
        if not self.model.available:
            return ""
        return {"select": "Select / edit: click an outline; drag a vertex to move it (its "
                          "neighbours follow); the left button elsewhere pans",
                POLYGON: "Polygon: click the vertices; double-click or Enter closes, "
                         "Backspace takes the last point back, Esc drops the outline",
                FREEHAND: "Freehand: press, trace the region's edge and release: the path "
                          "closes; Esc drops it"}[self.tool]

    # --- tools --------------------------------------------------------------------------------
    def set_tool(self, tool: str) -> None:
        self.cancel_drawing()
        self.tool = tool
        self.tool_btns[tool].setChecked(True)
        self._show_vertices()
        self._update_controls()

    def _tool_clicked(self, button) -> None:
        tool = next(k for k, b in self.tool_btns.items() if b is button)
        if tool != self.tool:
            self.set_tool(tool)

    def current_region(self) -> str:
        item = self.region_list.currentItem()
        return item.data(Qt.ItemDataRole.UserRole) if item is not None else REGIONS[0]

    def set_region(self, region: str) -> None:
        self.region_list.setCurrentRow(REGIONS.index(region))

    def select(self, oid: str | None) -> None:
        self.selected = oid
        self.refresh()

    def _px_mm(self) -> float:
        """One screen pixel in mm at the current zoom."""
        w, h = self.vb.viewPixelSize()
        return float(max(abs(w), abs(h), 1e-6))

    # --- the mouse (from the view box) --------------------------------------------------------
    def view_clicked(self, p: QPointF, double: bool) -> None:
        if not self.model.available:
            return
        xy = (p.x(), p.y())
        if self.tool == POLYGON:
            # a double-click: Qt 6 delivers its second press as a press too, and pyqtgraph
            # then reports a single click; so two clicks at one spot in the double-click
            # interval are a double-click here, whichever way they came
            now = time.monotonic()
            last, self._last_click = self._last_click, (now, xy)
            step = STEP_PX * self._px_mm()
            if double or (last is not None and now - last[0] <= self._double_s
                          and math.hypot(xy[0] - last[1][0], xy[1] - last[1][1]) <= 3 * step):
                self._last_click = None
                self.finish_drawing()
                return
            if self.drawing is None:
                self.drawing = Drawing(POLYGON, self.current_region(), self._label())
            self.drawing.add(xy, step)
            self._draw_drawing()
        elif self.tool == FREEHAND:
            self.window_.message("Freehand: press and trace the outline (a click draws none)")
        else:
            self.select(pick(self.shown, xy, PICK_PX * self._px_mm()))

    def view_dragged(self, phase: str, p0: QPointF, p: QPointF) -> bool:
        """A left-button drag; False lets the view pan."""
        if not self.model.available:
            return False
        xy0, xy = (p0.x(), p0.y()), (p.x(), p.y())
        if self.tool == POLYGON:
            if phase == "finish":  # a shaky click: the point is where the button went down
                self.view_clicked(p0, False)
            return True
        if self.tool == FREEHAND:
            if phase == "start":
                self.drawing = Drawing(FREEHAND, self.current_region(), self._label())
                self.drawing.add(xy0)
            if self.drawing is None:
                return True
            self.drawing.add(xy, SIMPLIFY_PX * self._px_mm())
            if phase == "finish":
                self.finish_drawing()
            else:
                self._draw_drawing()
            return True
        return self._drag_vertex(phase, xy0, xy)

    def _drag_vertex(self, phase: str, xy0, xy) -> bool:
        if phase == "start":
            s = self._shown(self.selected)
            if s is None or s.kind == "other":
                return False
            k = nearest_vertex(s.polygon, xy0, PICK_PX * self._px_mm())
            if k is None:
                return False
            self._drag = (s.id, k, s.polygon.copy())
            self._reach = REACH_PX * self._px_mm()
            return True
        if self._drag is None:
            return False
        oid, k, poly0 = self._drag
        s = self._shown(oid)
        poly = dragged(poly0, k, (xy[0] - xy0[0], xy[1] - xy0[1]), self._reach)
        if phase != "finish":
            if s is not None:  # live: the outline and its area follow the pointer
                from sarco_gui.analysis.polygon import area_mm2  # noqa: PLC0415

                path, text = self._items[oid]
                name = outline_text(s.outline, proposal=s.kind == "proposal").rsplit(" ", 2)[0]
                self._style(path, text, s, poly, f"{name} {area_mm2(poly) / 100:.2f} cm²")
                self._show_vertices(poly)
            return True
        self._drag = None
        if s is None:
            return True
        if s.kind == "proposal":
            self.accept_outline(oid, poly)
        else:
            self.move_outline(oid, poly)
        return True

    def move_outline(self, oid: str, polygon) -> Outline | None:
        """Give one of this operator's outlines new points (a vertex dragged)."""
        try:
            o = self.book.move_outline(oid, polygon)
        except (OSError, KeyError, ValueError) as exc:
            self.window_.message(f"Outline not moved: {exc}")
            self.refresh()  # the dragged outline goes back
            return None
        self.selected = o.id
        self.window_.edited(f"{listed_region(o)}: {o.area_cm2:.2f} cm²")
        return o

    def _label(self) -> str:
        return self.label_edit.text().strip() if self.current_region() == "custom" else ""

    def _draw_drawing(self) -> None:
        d = self.drawing
        if d is None or not d.points:
            for c in (self.draw_curve, self.draw_close):
                c.setData([], [])
            self.draw_points.setData([], [])
            self.draw_text.setVisible(False)
            return
        p = np.asarray(d.points)
        self.draw_curve.setData(p[:, 0], p[:, 1])
        ends = p[[-1, 0]] if len(p) > 1 else p[:0]
        self.draw_close.setData(ends[:, 0], ends[:, 1])
        if d.tool == POLYGON:
            self.draw_points.setData(p[:, 0], p[:, 1])
        else:  # a traced path's points are too many to show
            self.draw_points.setData([], [])
        name = d.label or d.region
        self.draw_text.setText(f"{name}: {d.area_cm2:.2f} cm² ({len(p)} points)")
        self.draw_text.setPos(*p[-1])
        self.draw_text.setVisible(True)
        self.info.setText(f"Drawing {name}: {len(p)} points, {d.area_cm2:.2f} cm² so far")

    def finish_drawing(self) -> Outline | None:
        """Close the outline being drawn and record it (Enter, a double-click, the end of a
        freehand trace). An outline that is not one (under 3 points, crossing itself) is not
        recorded: the message says why, and a polygon stays open to be corrected."""
        d = self.drawing
        if d is None:
            return None
        poly = d.polygon(SIMPLIFY_PX * self._px_mm())
        from sarco_gui.analysis.polygon import polygon_problem  # noqa: PLC0415

        problem = polygon_problem(poly)
        if problem:
            keep = d.tool == POLYGON
            self.window_.message(f"Outline not saved: {problem}"
                                 + ("; add points, Backspace to take one back, Esc to drop it"
                                    if keep else "; trace it again"))
            if not keep:
                self.cancel_drawing()
            return None
        self.drawing = None
        self._draw_drawing()
        try:
            o = self.book.add_outline(d.region, poly, label=d.label,
                                      panorama=self.model.panorama_id)
        except (OSError, ValueError) as exc:
            self.window_.message(f"Outline not saved: {exc}")
            return None
        self.selected = o.id
        self.window_.edited(f"{listed_region(o)}: {o.area_cm2:.2f} cm² ({len(o.polygon_mm)} "
                            "points)")
        return o

    def take_back_point(self) -> None:
        if self.drawing is not None and self.drawing.take_back():
            if not self.drawing.points:
                self.drawing = None
            self._draw_drawing()

    def cancel_drawing(self) -> bool:
        """Esc: drop the outline being drawn (and a vertex being dragged)."""
        had = self.drawing is not None or self._drag is not None
        self.drawing = None
        if self._drag is not None:
            self._drag = None
            self.refresh()
        self._draw_drawing()
        if had:
            self._update_controls()
        return had

    # --- edits --------------------------------------------------------------------------------
    def accept_outline(self, oid: str, polygon=None) -> Outline | None:
        """Accept an automatic outline (edited if ``polygon``) as this operator's."""
        try:
            o = self.book.accept_outline(oid, polygon)
        except (OSError, KeyError, ValueError) as exc:
            self.window_.message(f"Not accepted: {exc}")
            self.refresh()
            return None
        self.selected = o.id
        edited = "" if polygon is None else " as edited"
        self.window_.edited(f"Accepted{edited}: {listed_region(o)} {o.area_cm2:.2f} cm², now "
                            f"yours ({o.operator})")
        return o

    def accept_selected(self) -> Outline | None:
        s = self._shown(self.selected)
        return self.accept_outline(s.id) if s is not None and s.kind == "proposal" else None

    def reject_selected(self) -> bool:
        s = self._shown(self.selected)
        if s is None or s.kind != "proposal":
            return False
        try:
            self.book.reject_outline(s.id)
        except (OSError, KeyError, ValueError) as exc:
            self.window_.message(f"Not rejected: {exc}")
            return False
        self.selected = None
        self.window_.edited(f"Rejected the automatic outline of {s.outline.region} (by "
                            f"{self.book.operator}); Ctrl+Z takes it back")
        return True

    def delete_selected(self) -> bool:
        s = self._shown(self.selected)
        if s is None or s.kind == "other":
            return False
        if s.kind == "proposal":  # never deleted: rejected
            return self.reject_selected()
        try:
            self.book.delete_outline(s.id)
        except (OSError, KeyError, ValueError) as exc:
            self.window_.message(f"Could not delete: {exc}")
            return False
        self.selected = None
        self.window_.edited(f"Outline of {listed_region(s.outline)} deleted")
        return True

    # --- zoom ---------------------------------------------------------------------------------
    def zoom_in(self) -> None:
        self.vb.zoom(ZOOM_STEP)

    def zoom_out(self) -> None:
        self.vb.zoom(1.0 / ZOOM_STEP)

    def fit_view(self) -> None:
        if self.model.available:
            x0, x1, y0, y1 = self.model.extent_mm()
            self.vb.setRange(xRange=(x0, x1), yRange=(y0, y1), padding=0.02)

    def close_down(self) -> None:
        """The window closes: stop a build, let go of the view box's handler and the items."""
        if self.build_job is not None:
            self.build_job.cancel()
            self.build_job.join(5.0)
            self.build_job = None
        self.vb.handler = None
        try:
            self.vb.sigRangeChanged.disconnect(self._range_changed)
        except (RuntimeError, TypeError):
            pass
        for text in self._texts:
            text.deleteLater()
        self._texts.clear()
        self._paths.clear()
        self._items.clear()
