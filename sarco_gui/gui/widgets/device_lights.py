"""Status lights for the four devices, drawn from a :class:`~sarco_gui.view.ScanView`: grey
before a scan opens them, green when open, red with the reason when one failed to open or a
fault is about it. Which device a fault is about is the model's business (the fault's
``device`` field), never this widget's."""

from __future__ import annotations

import html

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QGroupBox, QLabel, QVBoxLayout

from sarco_gui.view import ScanView, Topic, Versions
from sarco_gui.vocabulary import DeviceKind

__all__ = ["DeviceLights"]

COLOURS = {"off": "#9e9e9e", "ok": "#2e7d32", "fault": "#c62828"}


class DeviceLights(QGroupBox):
    """One light per :class:`DeviceKind`; ``states`` holds each one's off, ok or fault."""

    def __init__(self, model: ScanView, where: str, parent=None) -> None:
        super().__init__(f"Devices ({where})", parent)
        self.model = model
        self._seen = Versions(model, Topic.DEVICES)
        lay = QVBoxLayout(self)
        lay.setSpacing(2)
        self.labels: dict[DeviceKind, QLabel] = {}
        self.states: dict[DeviceKind, str] = {}
        for kind in DeviceKind:
            lab = QLabel()
            lab.setTextFormat(Qt.TextFormat.RichText)
            lab.setWordWrap(True)
            lay.addWidget(lab)
            self.labels[kind] = lab
        self.refresh()

    def refresh(self) -> bool:
        """Show the model's lights if they changed since the last call."""
        if not self._seen.changed():
            return False
        for kind, light in self.model.lights.items():
            self.states[kind] = light.state
            lab = self.labels[kind]
            lab.setText(f"<span style='color:{COLOURS[light.state]}; font-size:14pt'>●</span> "
                        f"<b>{html.escape(kind.label)}</b>: {html.escape(light.text)}")
            lab.setToolTip(light.text)
        return True
