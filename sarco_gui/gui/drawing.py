"""Plot builders for the panels of ``gui/panels.py``: time plots, the scan plane, the
ultrasound view, the fitted arcs (the probe's shape comes from ``core/kinematics.py``)."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt

__all__ = ["ARC_COLOURS", "FitItems", "arc_xy", "circle_xy", "fix_axes", "frame_rect",
           "scan_plane_view", "set_time_span", "time_plot", "ultrasound_view"]

ARC_COLOURS = ("#2e7d32", "#ef6c00", "#6a1b9a", "#00838f")


def time_plot(title: str, ylabel: str, units: str | None = None) -> pg.PlotWidget:
    """A plot against time in s, down-sampled for display, whose time span is set by the
    caller (:func:`set_time_span`) and never follows the data by itself: pyqtgraph's auto-range
    on x with automatic down-sampling can ping-pong for ever (the down-sampled curve's ends
    depend on the range, the range on the curve's ends) and the GUI thread then repaints
    without end. The value axis still auto-ranges."""
    w = pg.PlotWidget(title=title)
    w.setLabel("left", ylabel, units=units)
    w.setLabel("bottom", "time", units="s")
    w.showGrid(x=True, y=True, alpha=0.3)
    w.setMinimumHeight(120)
    w.getPlotItem().setDownsampling(auto=True, mode="peak")  # minutes of 100 Hz samples
    vb = w.getPlotItem().getViewBox()
    vb.enableAutoRange(x=False, y=True)

    def keep_time_manual(*_) -> None:  # the "A" button or the menu's "X axis: Auto"
        if vb.autoRangeEnabled()[0]:
            vb.enableAutoRange(x=False)
            bounds = vb.childrenBounds()[0]  # show all the data instead, once
            if bounds is not None:
                set_time_span(w, bounds[0], bounds[1])

    vb.sigStateChanged.connect(keep_time_manual)
    fix_axes(w)
    return w


MIN_TIME_SPAN_S = 10.0


def set_time_span(w: pg.PlotWidget, t0: float, t1: float) -> None:
    """Show ``t0 … t1`` (at least :data:`MIN_TIME_SPAN_S` wide) on a :func:`time_plot`."""
    w.setXRange(float(t0), max(float(t1), float(t0) + MIN_TIME_SPAN_S), padding=0.0)


def scan_plane_view(title: str = "Scan plane (robot frame)") -> pg.PlotWidget:
    """The robot's scan plane in mm, to scale, with a legend (points, fit, arcs, probe)."""
    w = pg.PlotWidget(title=title)
    w.setAspectLocked(True)
    fix_axes(w)
    w.setLabel("bottom", "x", units="mm")
    w.setLabel("left", "y", units="mm")
    w.showGrid(x=True, y=True, alpha=0.3)
    w.addLegend(offset=(5, -5))  # bottom left: the arch and the probe are at the top
    return w


def ultrasound_view(title: str, view_box: pg.ViewBox | None = None
                    ) -> tuple[pg.PlotWidget, pg.ImageItem]:
    """A frame shown to scale in mm: lateral across, depth down from the probe face."""
    w = pg.PlotWidget(viewBox=view_box, title=title)
    w.setLabel("bottom", "lateral", units="mm")
    w.setLabel("left", "depth", units="mm")
    w.invertY(True)
    w.setAspectLocked(True)
    # depth starts at the probe face: a tall panel shows more depth, never negative depths
    w.getPlotItem().getViewBox().setLimits(yMin=-1.0)
    fix_axes(w)
    image = pg.ImageItem(axisOrder="row-major")
    w.addItem(image)
    return w, image


def frame_rect(shape: tuple[int, int], spacing_mm: tuple[float, float]
               ) -> tuple[float, float, float, float]:
    """(x, y, width, height) in mm of an (H, W) frame with (axial, lateral) pixel spacing,
    centred laterally on the probe axis."""
    h, w = shape[:2]
    dz, dl = spacing_mm
    return (-w * dl / 2, 0.0, w * dl, h * dz)


def fix_axes(w: pg.PlotWidget) -> pg.PlotWidget:
    """Fixed axis sizes and labels. Left to themselves, axes resize to their tick labels; in a
    view with a locked aspect ratio that changes the range, hence the labels, hence the size
    again — a layout loop that can keep the GUI thread repainting forever."""
    for name in ("left", "bottom", "right", "top"):
        # the units are chosen (mm, N, s, °): a prefix that follows the range would change
        # the label, hence the layout, from inside a paint (the hidden axes too: they follow
        # the range as well)
        w.getAxis(name).enableAutoSIPrefix(False)
    w.getAxis("left").setWidth(56)
    w.getAxis("bottom").setHeight(40)
    return w


class FitItems:
    """The fitted arcs on a scan-plane view: the algebraic circle (dashed), each arc in its
    colour with its centre marked (+, same colour), and the radius in the legend. There are
    as many arc items as the fit shown has arcs."""

    def __init__(self, view: pg.PlotWidget) -> None:
        self.view = view
        self.alg = view.plot([], [], pen=pg.mkPen("b", width=1, style=Qt.PenStyle.DashLine),
                             name="algebraic circle")
        self.arcs: list = []
        self.centres: list = []

    def _arc_items(self, n: int) -> None:
        while len(self.arcs) > n:
            self.view.removeItem(self.arcs.pop())  # and its legend entry
            self.view.removeItem(self.centres.pop())
        while len(self.arcs) < n:
            colour = ARC_COLOURS[len(self.arcs) % len(ARC_COLOURS)]
            self.arcs.append(self.view.plot([], [], pen=pg.mkPen(colour, width=3),
                                            name=f"arc {len(self.arcs) + 1}"))
            self.centres.append(self.view.plot([], [], pen=None, symbol="+", symbolSize=12,
                                               symbolPen=pg.mkPen(colour, width=2),
                                               symbolBrush=None))

    def show(self, fit: dict | None) -> None:
        """Draw a fit as stored (``FitRecord.fit`` / ``session.json`` ``fit``); None clears."""
        alg = (fit or {}).get("algebraic")
        self.alg.setData(*(circle_xy(alg["cx"], alg["cy"], alg["r"]) if alg else ([], [])))
        arcs = list((fit or {}).get("arcs", []))
        self._arc_items(len(arcs))
        legend = self.view.getPlotItem().legend
        for i, (arc, item, centre) in enumerate(zip(arcs, self.arcs, self.centres,
                                                    strict=True)):
            item.setData(*arc_xy(arc))
            centre.setData([arc["cx"]], [arc["cy"]])
            label = legend.getLabel(item) if legend is not None else None
            if label is not None:
                label.setText(f"arc {i + 1} (R {arc['r']:.1f} mm)")


def circle_xy(cx: float, cy: float, r: float, n: int = 361) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0, 2 * np.pi, n)
    return cx + r * np.sin(t), cy + r * np.cos(t)


def arc_xy(arc: dict, n: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """Points of a fitted arc (angles like θ: clockwise from +y)."""
    a = np.radians(np.linspace(arc["start_deg"], arc["end_deg"], n))
    return arc["cx"] + arc["r"] * np.sin(a), arc["cy"] + arc["r"] * np.cos(a)
