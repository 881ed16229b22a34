"""The main window. In this first version: the frame of the scanning view, with the device mode
and the configuration in force; the live panels arrive with the scan engine."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QMainWindow, QVBoxLayout, QWidget

from sarco_gui import __version__
from sarco_gui.app import GuiOptions
from sarco_gui.config import Config


class MainWindow(QMainWindow):
    def __init__(self, config: Config, options: GuiOptions) -> None:
        super().__init__()
        self.config = config
        self.options = options
        device = "simulated device" if options.sim else "real device"
        self.setWindowTitle(f"sarco_gui {__version__} — {device}")
        self.resize(1280, 800)
        body = QWidget()
        lay = QVBoxLayout(body)
        title = QLabel("sarco_gui")
        title.setStyleSheet("font-size: 28pt; font-weight: bold;")
        angles = ", ".join(f"{a:g}" for a in config.capture.angles_deg)
        info = QLabel(
            f"Robotic ultrasound scanning for sarcopenia screening\n\n"
            f"Device: {device}\n"
            f"Capture angles θ: {angles} °\n"
            f"Arcs: {config.fit.n_arcs} ({config.fit.method}"
            f"{', robust' if config.fit.robust else ''})\n"
            f"Sessions folder: {options.sessions_dir}")
        info.setStyleSheet("font-size: 13pt;")
        for w in (title, info):
            w.setAlignment(Qt.AlignmentFlag.AlignCenter)
            lay.addWidget(w)
        self.setCentralWidget(body)
        self.statusBar().showMessage(f"Ready — {device}")

    def save_screenshot(self, path: Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if not self.grab().save(str(path)):
            raise OSError(f"could not save screenshot to {path}")
