"""Settings dialog: the scan settings a clinician may change, with units, saved between runs."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.config import Config, with_overrides
from sarco_gui.devices.sim.phantoms import MODELS
from sarco_gui.errors import ConfigError
from sarco_gui.store.folders import check_folder

__all__ = ["SettingsDialog", "parse_angles"]


def parse_angles(text: str) -> list[float]:
    """``"-40, -30, -20"`` → ``[-40.0, -30.0, -20.0]`` (commas or spaces; the minus sign may be
    typed as − too)."""
    parts = text.replace("−", "-").replace(",", " ").replace("°", " ").split()
    if not parts:
        raise ConfigError("capture angles: give at least one angle in degrees")
    try:
        return [float(p) for p in parts]
    except ValueError:
        bad = next(p for p in parts if not _is_number(p))
        raise ConfigError(f"capture angles: {bad!r} is not a number of degrees") from None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


class SettingsDialog(QDialog):
    """Edits a copy of the configuration; :attr:`result_config` holds the checked result."""

    def __init__(self, config: Config, sessions_dir: Path, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Scan settings")
        self.base = config
        self.result_config: Config | None = None
        self.result_sessions_dir: Path = sessions_dir
        self.result_warning: str | None = None  # the chosen folder is nearly full
        sc = config.scan
        form = QFormLayout()
        self.force = QDoubleSpinBox(suffix=" N", decimals=2, singleStep=0.1)
        self.force.setRange(0.5, max(0.6, sc.force_soft_limit_n - 0.05))
        self.force.setValue(sc.force_setpoint_n)
        self.force.setToolTip(f"Radial force held on the skin; soft limit "
                              f"{sc.force_soft_limit_n:g} N, hard limit "
                              f"{sc.force_hard_limit_n:g} N")
        form.addRow("Force set point", self.force)
        self.angles = QLineEdit(", ".join(f"{a:g}" for a in config.capture.angles_deg))
        self.angles.setToolTip("Camera capture angles θ in degrees, e.g. -40, -30, …, 30")
        form.addRow("Capture angles [°]", self.angles)
        self.step = QDoubleSpinBox(suffix=" °", decimals=2, singleStep=0.1)
        self.step.setRange(0.05, 5.0)
        self.step.setValue(sc.theta_step_deg)
        form.addRow("θ step", self.step)
        self.mode = QComboBox()
        self.mode.addItem("continuous (about 1 min)", "continuous")
        self.mode.addItem("stepwise (the paper's sequence, about 12 min)", "stepwise")
        self.mode.setCurrentIndex(max(0, self.mode.findData(sc.mode)))
        form.addRow("Sweep mode", self.mode)
        self.arcs = QSpinBox()
        self.arcs.setRange(1, 8)
        self.arcs.setValue(config.fit.n_arcs)
        form.addRow("Number of arcs", self.arcs)
        self.phantom = QComboBox()
        for name in MODELS:
            self.phantom.addItem(name, name)
        self.phantom.setCurrentIndex(max(0, self.phantom.findData(config.devices.phantom)))
        self.phantom.setEnabled(config.devices.any_simulated)
        form.addRow("Simulated phantom", self.phantom)
        row = QHBoxLayout()
        self.sessions = QLineEdit(str(sessions_dir))
        browse = QPushButton("Browse …")
        browse.clicked.connect(self._browse)
        row.addWidget(self.sessions, 1)
        row.addWidget(browse)
        form.addRow("Sessions folder", row)
        self.error = QLabel("")
        self.error.setStyleSheet("color: #c62828;")
        self.error.setWordWrap(True)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Save |
                                   QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        v = QVBoxLayout(self)
        v.addLayout(form)
        v.addWidget(self.error)
        v.addWidget(buttons)

    def _browse(self) -> None:
        d = QFileDialog.getExistingDirectory(self, "Sessions folder", self.sessions.text())
        if d:
            self.sessions.setText(d)

    def build(self) -> Config:
        """The configuration the dialog describes. Raises ConfigError with a one-line reason."""
        table = {
            "scan": {"force_setpoint_n": self.force.value(), "theta_step_deg": self.step.value(),
                     "mode": self.mode.currentData()},
            "capture": {"angles_deg": parse_angles(self.angles.text())},
            "fit": {"n_arcs": self.arcs.value()},
            "devices": {"phantom": self.phantom.currentData()},
        }
        cfg = with_overrides(self.base, table, "settings")
        if not self.sessions.text().strip():
            raise ConfigError("sessions folder: choose a folder")
        return cfg

    def accept(self) -> None:
        try:
            self.result_config = self.build()
        except ConfigError as exc:
            self.error.setText(str(exc))
            return
        folder = Path(self.sessions.text().strip()).expanduser()
        usable = check_folder(folder, fix="choose another sessions folder")
        if not usable.ok:  # never saved: the next launch would start with it
            self.error.setText(usable.error)
            return
        self.result_sessions_dir = folder
        self.result_warning = usable.warning
        super().accept()
