"""The statistics view, like the paper's Table 4: per site and operator, the mean ± SD of the
thickness across the scan angles, the all-operator average, and a CSV export. Close (or Esc)
closes it."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence, QShortcut
from PySide6.QtWidgets import (
    QFileDialog,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QMainWindow,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.gui.widgets.estop import EmergencyStop, EmergencyStopButton
from sarco_gui.store.statistics import export_statistics_csv, site_statistics

__all__ = ["StatisticsWindow"]

COLUMNS = ("site", "operator", "angles", "mean [mm]", "SD [mm]", "pooled SD [mm]")


def _fmt(v) -> str:
    return "—" if v is None or v != v else f"{v:.2f}"  # v != v: NaN


class StatisticsWindow(QMainWindow):
    def __init__(self, measurements, folder: Path, parent: QWidget | None = None,
                 estop: EmergencyStop | None = None) -> None:
        super().__init__(parent)
        self.folder = Path(folder)
        self.rows = site_statistics(list(measurements))
        self.setWindowTitle(f"Thickness statistics — {self.folder.name}")
        self.resize(820, 520)
        self.table = QTableWidget(len(self.rows), len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.verticalHeader().setVisible(False)
        for i, r in enumerate(self.rows):
            cells = (r.site, r.operator, str(r.n_angles), _fmt(r.mean_mm), _fmt(r.sd_mm),
                     _fmt(r.pooled_sd_mm))
            for j, text in enumerate(cells):
                item = QTableWidgetItem(text)
                if j >= 2:
                    item.setTextAlignment(Qt.AlignmentFlag.AlignRight |
                                          Qt.AlignmentFlag.AlignVCenter)
                if r.operator == "all operators":
                    f = item.font()
                    f.setBold(True)
                    item.setFont(f)
                self.table.setItem(i, j, item)
        self.table.resizeColumnsToContents()
        self.table.horizontalHeader().setSectionResizeMode(0, QHeaderView.ResizeMode.Stretch)
        note = QLabel("Mean and sample SD across the scan angles θ (one value per frame: an "
                      "operator's repeated measurements of a site on the same frame are "
                      "averaged first). The all-operator row averages the operators' means "
                      "and SDs, as the paper's Table 4 does; pooled SD is over every angle "
                      "of every operator.")
        note.setWordWrap(True)
        self.export_btn = QPushButton("Export CSV …")
        self.export_btn.clicked.connect(self._export_clicked)
        self.export_btn.setEnabled(bool(self.rows))
        self.close_btn = QPushButton("Close")
        self.close_btn.setToolTip("Close this window (Esc)")
        self.close_btn.clicked.connect(self.close)
        QShortcut(QKeySequence(Qt.Key.Key_Escape), self, self.close)
        row = QHBoxLayout()
        if estop is not None:  # the scanning window's: this window may hide it during a scan
            self.estop_btn = EmergencyStopButton(estop)
            row.addWidget(self.estop_btn)
        row.addStretch(1)
        row.addWidget(self.export_btn)
        row.addWidget(self.close_btn)
        body = QWidget()
        v = QVBoxLayout(body)
        if not self.rows:
            v.addWidget(QLabel("No measurements yet: measure on the frames in the review "
                               "window first."))
        v.addWidget(self.table, 1)
        v.addWidget(note)
        v.addLayout(row)
        self.setCentralWidget(body)

    def _export_clicked(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Export statistics",
                                              str(self.folder / "statistics.csv"),
                                              "CSV files (*.csv)")
        if path:
            self.export(Path(path))

    def export(self, path: Path) -> bool:
        try:
            export_statistics_csv(self.rows, path)
        except OSError as exc:
            self.statusBar().showMessage(f"Could not write {path}: {exc.strerror or exc}")
            return False
        self.statusBar().showMessage(f"Saved {path}")
        return True
