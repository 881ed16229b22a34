"""Help ▸ Log viewer: the tail of the log file (the GUI's, its scan processes' and the CLI's),
filtered by level, following the file as it grows (a file watcher, and a one-second check for
what a watcher misses: a rotated or re-created file)."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QFileSystemWatcher, Qt, QTimer, QUrl
from PySide6.QtGui import QDesktopServices, QFontDatabase
from PySide6.QtWidgets import (
    QComboBox,
    QHBoxLayout,
    QLabel,
    QPlainTextEdit,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.support import LEVELS, filter_log, read_log_tail

__all__ = ["LogViewer"]

POLL_MS = 1000


class LogViewer(QWidget):
    def __init__(self, path: Path, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.path = Path(path)
        self.setWindowTitle(f"Log — {self.path.name}")
        self.resize(1000, 600)
        self.where = QLabel(f"Log file: {self.path}")
        self.where.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.level = QComboBox()
        self.level.addItems(LEVELS[:-1])
        self.level.setCurrentText("INFO")
        self.level.currentTextChanged.connect(lambda _t: self.reload(force=True))
        self.open_btn = QPushButton("Open folder")
        self.open_btn.clicked.connect(self.open_folder)
        refresh = QPushButton("Refresh")
        refresh.clicked.connect(lambda: self.reload(force=True))
        self.view = QPlainTextEdit()
        self.view.setReadOnly(True)
        self.view.setFont(QFontDatabase.systemFont(QFontDatabase.SystemFont.FixedFont))
        self.view.setLineWrapMode(QPlainTextEdit.LineWrapMode.NoWrap)
        self.count = QLabel("")
        top = QHBoxLayout()
        top.addWidget(QLabel("Level"))
        top.addWidget(self.level)
        top.addWidget(self.count)
        top.addStretch(1)
        top.addWidget(refresh)
        top.addWidget(self.open_btn)
        v = QVBoxLayout(self)
        v.addWidget(self.where)
        v.addLayout(top)
        v.addWidget(self.view, 1)
        self._stamp: tuple | None = None
        self.watcher = QFileSystemWatcher(self)
        self.watcher.fileChanged.connect(lambda _p: self.reload())
        self.watcher.directoryChanged.connect(lambda _p: self.reload())
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.reload)
        self._timer.start(POLL_MS)
        self.reload(force=True)

    def _watch(self) -> None:
        for p in (self.path, self.path.parent):
            if p.exists() and str(p) not in self.watcher.files() + self.watcher.directories():
                self.watcher.addPath(str(p))

    def reload(self, force: bool = False) -> bool:
        """Read the tail again if the file changed (size, time or identity); True if it did."""
        try:
            st = self.path.stat()
            stamp = (st.st_ino, st.st_size, st.st_mtime_ns)
        except OSError:
            stamp = None
        if stamp == self._stamp and not force:
            return False
        self._stamp = stamp
        self._watch()
        entries = read_log_tail(self.path)
        shown = filter_log(entries, self.level.currentText())
        bar = self.view.verticalScrollBar()
        at_end = bar.value() >= bar.maximum() - 2
        if stamp is None:
            self.view.setPlainText(f"(no log file yet: {self.path})")
        else:
            self.view.setPlainText("\n".join(shown))
        self.count.setText(f"{len(shown)} of {len(entries)} entries")
        if at_end or force:
            bar.setValue(bar.maximum())
        return True

    def text(self) -> str:
        return self.view.toPlainText()

    def open_folder(self) -> None:
        QDesktopServices.openUrl(QUrl.fromLocalFile(str(self.path.parent)))
