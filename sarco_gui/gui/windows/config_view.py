"""Tools ▸ Configuration: every setting in force (every section and field, force limits and
watchdogs included) as the TOML a ``--config`` file would hold, with the files it came from;
read-only and copyable."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtGui import QFontDatabase, QGuiApplication
from PySide6.QtWidgets import (
    QHBoxLayout,
    QLabel,
    QPlainTextEdit,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.config import Config
from sarco_gui.support import config_text

__all__ = ["ConfigWindow"]


def _sources(layers) -> str:
    return " < ".join(label if path is None else f"{label} ({path})" for label, path in layers)


class ConfigWindow(QWidget):
    def __init__(self, config: Config, layers: list[tuple[str, Path | None]],
                 parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Configuration in force")
        self.resize(760, 820)
        self.text = config_text(config, layers)
        self.sources = QLabel(f"Sources, lowest first: {_sources(layers)}")
        self.sources.setWordWrap(True)
        self.view = QPlainTextEdit(self.text)
        self.view.setReadOnly(True)
        self.view.setFont(QFontDatabase.systemFont(QFontDatabase.SystemFont.FixedFont))
        self.view.setLineWrapMode(QPlainTextEdit.LineWrapMode.NoWrap)
        self.copy_btn = QPushButton("Copy to clipboard")
        self.copy_btn.clicked.connect(
            lambda: QGuiApplication.clipboard().setText(self.text))
        row = QHBoxLayout()
        row.addWidget(QLabel("Read only: change settings in File ▸ Settings or a --config "
                             "file"))
        row.addStretch(1)
        row.addWidget(self.copy_btn)
        v = QVBoxLayout(self)
        v.addWidget(self.sources)
        v.addWidget(self.view, 1)
        v.addLayout(row)
