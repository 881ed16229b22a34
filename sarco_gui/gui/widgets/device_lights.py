"""Status lights for the four devices: grey before a scan opens them, green when open, red with
the reason when one failed to open or a fault names it (a watchdog, a controller fault)."""

from __future__ import annotations

import html

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QGroupBox, QLabel, QVBoxLayout

__all__ = ["DEVICES", "DeviceLights"]

# key, name shown, words by which the engine's and the drivers' messages name the device
DEVICES = (
    ("motion", "motion controller", ("motion controller", "motion", "axes", "controller")),
    ("force", "force/torque sensor", ("force/torque sensor", "force sensor", "force")),
    ("camera", "depth camera", ("depth camera", "camera", "realsense")),
    ("ultrasound", "ultrasound", ("ultrasound", "igtl")),
)
COLOURS = {"off": "#9e9e9e", "ok": "#2e7d32", "fault": "#c62828"}


class DeviceLights(QGroupBox):
    def __init__(self, where: str, parent=None) -> None:
        super().__init__(f"Devices ({where})", parent)
        lay = QVBoxLayout(self)
        lay.setSpacing(2)
        self.labels: dict[str, QLabel] = {}
        self.states: dict[str, str] = {}
        self.ports: dict[str, str] = {}  # transport (port, URL) → device key, once opened
        for key, _name, _words in DEVICES:
            lab = QLabel()
            lab.setTextFormat(Qt.TextFormat.RichText)
            lab.setWordWrap(True)
            lay.addWidget(lab)
            self.labels[key] = lab
        self.reset()

    def set(self, key: str, state: str, text: str) -> None:
        """``state`` is off, ok or fault."""
        name = next(n for k, n, _ in DEVICES if k == key)
        self.states[key] = state
        lab = self.labels[key]
        lab.setText(f"<span style='color:{COLOURS[state]}; font-size:14pt'>●</span> "
                    f"<b>{html.escape(name)}</b>: {html.escape(text)}")
        lab.setToolTip(text)

    def reset(self) -> None:
        for key, _name, _words in DEVICES:
            self.set(key, "off", "opened when the scan starts")

    def show_statuses(self, statuses: list[dict]) -> None:
        """The devices as the scan opened them (``SessionStarted.info["devices"]``)."""
        self.ports = {}
        for st in statuses:
            key = self.device_named(str(st.get("device", "")))
            if key is not None:
                self.set(key, "ok" if st.get("ok") else "fault", str(st.get("state", "")))
                port = str(st.get("transport") or "")  # a serial port, a URL, a serial no.
                if len(port) > 3:
                    self.ports[port] = key

    def fault(self, message: str) -> str | None:
        """Turn the light of the device a fault message is about red; its key, or None."""
        key = self.device_about(message)
        if key is not None:
            self.set(key, "fault", message)
        return key

    def device_about(self, message: str) -> str | None:
        """The device a message is about: the one whose port it names; else the one the last
        clause names (``"calibrating the force sensor: axes still moving"`` is about the
        axes); else the one named earliest."""
        for port, key in self.ports.items():
            if port in message:
                return key
        return self.device_named(message.rsplit(": ", 1)[-1]) or self.device_named(message)

    @staticmethod
    def device_named(text: str) -> str | None:
        """The device whose name appears earliest in ``text``."""
        low = text.lower()
        best: tuple[int, int, str] | None = None
        for key, _name, words in DEVICES:
            for rank, w in enumerate(words):
                i = low.find(w)
                if i >= 0 and (best is None or (i, rank) < best[:2]):
                    best = (i, rank, key)
        return None if best is None else best[2]
