"""The view model layer: what the windows show, without Qt (napari's model/widget split).

:class:`ScanView` is fed live records or a replayed session; the widgets in ``gui/panels.py``
take it and draw from it. Nothing here imports Qt or pyqtgraph (an import-linter contract).
"""

from sarco_gui.view.events import Event, Topic, Versions
from sarco_gui.view.model import (
    TELEMETRY_CAPACITY,
    TELEMETRY_FIELDS,
    Cloud,
    FrameView,
    Light,
    PathView,
    ScanView,
    display_points,
    force_is_radial,
)
from sarco_gui.view.ring import RingBuffer

__all__ = ["TELEMETRY_CAPACITY", "TELEMETRY_FIELDS", "Cloud", "Event", "FrameView", "Light",
           "PathView", "RingBuffer", "ScanView", "Topic", "Versions", "display_points",
           "force_is_radial"]
