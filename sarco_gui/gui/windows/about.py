"""Help ▸ About: the app's version, the libraries it runs on and every path it uses, with a
button that copies it all as text for a support ticket."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt, qVersion
from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import (
    QDialog,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QTreeWidget,
    QTreeWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sarco_gui import __version__
from sarco_gui.support import paths_report, support_report, versions

__all__ = ["AboutDialog", "qt_versions"]


def qt_versions() -> dict[str, str]:
    """What only a Qt import can tell: the Qt runtime's version (PySide6's is the package's)."""
    return {"Qt (runtime)": qVersion()}


class AboutDialog(QDialog):
    def __init__(self, *, config_files, settings_file: Path, sessions_dir: Path,
                 parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("About sarco_gui")
        self.resize(860, 520)
        self.version_rows = versions(qt_versions())
        self.path_rows = paths_report(config_files=config_files, settings_file=settings_file,
                                      sessions_dir=sessions_dir)
        self.text = support_report(self.version_rows, self.path_rows)
        title = QLabel(f"<h2>sarco_gui {__version__}</h2>Robotic ultrasound scanner for "
                       "sarcopenia screening")
        self.tree = QTreeWidget()
        self.tree.setColumnCount(2)
        self.tree.setHeaderLabels(["", ""])
        self.tree.setHeaderHidden(True)
        self.tree.setRootIsDecorated(False)
        for name, rows in (("Versions", self.version_rows), ("Paths", self.path_rows)):
            top = QTreeWidgetItem([name])
            f = top.font(0)
            f.setBold(True)
            top.setFont(0, f)
            self.tree.addTopLevelItem(top)
            for k, v in rows:
                item = QTreeWidgetItem([k, v])
                item.setToolTip(1, v)
                top.addChild(item)
            top.setExpanded(True)
        self.tree.resizeColumnToContents(0)
        self.tree.setTextElideMode(Qt.TextElideMode.ElideMiddle)
        self.copy_btn = QPushButton("Copy to clipboard")
        self.copy_btn.setToolTip("Versions and paths as text, for a support ticket")
        self.copy_btn.clicked.connect(self.copy)
        self.copied = QLabel("")
        close = QPushButton("Close")
        close.clicked.connect(self.accept)
        row = QHBoxLayout()
        row.addWidget(self.copy_btn)
        row.addWidget(self.copied)
        row.addStretch(1)
        row.addWidget(close)
        v = QVBoxLayout(self)
        v.addWidget(title)
        v.addWidget(self.tree, 1)
        v.addLayout(row)

    def copy(self) -> None:
        QGuiApplication.clipboard().setText(self.text)
        self.copied.setText("copied")
