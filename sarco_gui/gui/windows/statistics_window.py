"""The statistics view, like the paper's Table 4: per site and operator, the mean ± SD of the
thickness across the scan angles, the all-operator average; below it the inter-rater
reliability (ICCs with their 95 % confidence intervals, SEM, MDC95, and a Bland–Altman plot of
a chosen pair of raters) of the operators who measured the same targets (a frame and a site),
the algorithm (``auto (…)``) among them; the cross-sectional areas of the panorama's outlines
per region and operator (and their reliability, the scope "CSA: all regions": a target is a
region); and a CSV export of all three. Close (or Esc) closes it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence, QShortcut
from PySide6.QtWidgets import (
    QComboBox,
    QFileDialog,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QMainWindow,
    QPushButton,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sarco_gui.errors import ReliabilityError
from sarco_gui.gui.drawing import fix_axes
from sarco_gui.gui.widgets.estop import EmergencyStop, EmergencyStopButton
from sarco_gui.store.reliability import (
    ALL_SITES,
    CSA_SCOPE,
    BlandAltman,
    Reliability,
    csa_reliability,
    export_reliability_csv,
    is_algorithm,
    reliability_csv_path,
    session_reliability,
)
from sarco_gui.store.statistics import (
    ALL_OPERATORS,
    csa_statistics,
    csa_statistics_path,
    export_csa_statistics_csv,
    export_statistics_csv,
    site_key,
    site_statistics,
)

__all__ = ["StatisticsWindow"]

COLUMNS = ("site", "operator", "angles", "mean [mm]", "SD [mm]", "pooled SD [mm]")
CSA_COLUMNS = ("region", "operator", "outlines", "mean [cm²]", "SD [cm²]")
RELIABILITY_COLUMNS = ("statistic", "value", "95 % CI")
RELIABILITY_ROWS = (("icc2_1", "ICC(2,1)", "two-way random, absolute agreement, one rater"),
                    ("icc3_1", "ICC(3,1)", "two-way mixed, consistency, one rater"),
                    ("icc2_k", "ICC(2,k)", "two-way random, absolute agreement, mean of k raters"),
                    ("icc3_k", "ICC(3,k)", "two-way mixed, consistency, mean of k raters"),
                    ("sem", "SEM [{unit}]", "SD of all values × √(1 − ICC(2,1))"),
                    ("mdc95", "MDC95 [{unit}]", "1.96 × √2 × SEM"))


def _fmt(v) -> str:
    return "—" if v is None or v != v else f"{v:.2f}"  # v != v: NaN


def fmt3(v: float) -> str:
    """How the reliability numbers are shown: 3 decimals."""
    return f"{v:.3f}"


def fmt_ci(lo: float, hi: float) -> str:
    return f"{lo:.3f} … {hi:.3f}"


def _right(item: QTableWidgetItem) -> QTableWidgetItem:
    item.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
    return item


class StatisticsWindow(QMainWindow):
    def __init__(self, measurements, folder: Path, parent: QWidget | None = None,
                 estop: EmergencyStop | None = None, outlines=()) -> None:
        super().__init__(parent)
        self.folder = Path(folder)
        self.measurements = list(measurements)
        self.outlines = list(outlines)
        self.rows = site_statistics(self.measurements)
        self.csa_rows = csa_statistics(self.outlines)
        self.unit = "mm"
        self.setWindowTitle(f"Thickness statistics — {self.folder.name}")
        self.resize(980, 820)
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
        self.reliability_box = self._reliability_box()
        self.export_btn = QPushButton("Export CSV …")
        self.export_btn.setToolTip("Write the statistics and, beside them "
                                   "(NAME-reliability.csv), the reliability")
        self.export_btn.clicked.connect(self._export_clicked)
        self.export_btn.setEnabled(bool(self.rows or self.csa_rows))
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
        top = QWidget()
        tv = QVBoxLayout(top)
        tv.setContentsMargins(0, 0, 0, 0)
        if not self.rows:
            tv.addWidget(QLabel("No measurements yet: measure on the frames in the review "
                                "window first."))
        tv.addWidget(self.table, 1)
        tv.addWidget(note)
        tv.addWidget(self._csa_box())
        split = QSplitter(Qt.Orientation.Vertical)
        split.addWidget(top)
        split.addWidget(self.reliability_box)
        split.setStretchFactor(0, 1)
        split.setStretchFactor(1, 1)
        split.setChildrenCollapsible(False)
        body = QWidget()
        v = QVBoxLayout(body)
        v.addWidget(split, 1)
        v.addLayout(row)
        self.setCentralWidget(body)
        self.set_site(ALL_SITES)

    # ------------------------------------------------------------------ cross-sectional areas

    def _csa_box(self) -> QGroupBox:
        box = QGroupBox("Cross-sectional areas (outlines on the panorama)")
        v = QVBoxLayout(box)
        self.csa_table = QTableWidget(len(self.csa_rows), len(CSA_COLUMNS))
        self.csa_table.setHorizontalHeaderLabels(CSA_COLUMNS)
        self.csa_table.verticalHeader().setVisible(False)
        for i, r in enumerate(self.csa_rows):
            cells = (r.region, r.operator, str(r.n_outlines), _fmt(r.mean_cm2), _fmt(r.sd_cm2))
            for j, text in enumerate(cells):
                item = _right(QTableWidgetItem(text)) if j >= 2 else QTableWidgetItem(text)
                if r.operator == ALL_OPERATORS:
                    f = item.font()
                    f.setBold(True)
                    item.setFont(f)
                self.csa_table.setItem(i, j, item)
        self.csa_table.resizeColumnsToContents()
        self.csa_table.horizontalHeader().setSectionResizeMode(
            0, QHeaderView.ResizeMode.Stretch)
        rows = max(len(self.csa_rows), 1)
        self.csa_table.setMaximumHeight(self.csa_table.horizontalHeader().sizeHint().height()
                                        + rows * self.csa_table.verticalHeader()
                                        .defaultSectionSize() + 6)
        note = QLabel("Area of each operator's outlines of a region, in cm² (mean and SD of "
                      "their outlines; the all-operator row: the mean of the operators' means "
                      "and the SD between them)." if self.csa_rows else
                      "No outlines yet: outline the regions on the review's Panorama page.")
        note.setWordWrap(True)
        v.addWidget(self.csa_table)
        v.addWidget(note)
        return box

    # ------------------------------------------------------------------ reliability

    def _reliability_box(self) -> QGroupBox:
        box = QGroupBox("Inter-rater reliability")
        self.site_combo = QComboBox()
        sites = list(dict.fromkeys(r.site for r in self.rows))
        self.site_combo.addItems([ALL_SITES, *sites] + ([CSA_SCOPE] if self.outlines else []))
        self.site_combo.setToolTip("The targets: every frame and site of the chosen sites that "
                                   "the operators measured")
        self.site_combo.currentTextChanged.connect(self.set_site)
        self.rel_info = QLabel()
        self.rel_info.setWordWrap(True)
        self.rel_table = QTableWidget(len(RELIABILITY_ROWS), len(RELIABILITY_COLUMNS))
        self.rel_table.setHorizontalHeaderLabels(RELIABILITY_COLUMNS)
        self.rel_table.verticalHeader().setVisible(False)
        for i, (_, name, tip) in enumerate(RELIABILITY_ROWS):
            item = QTableWidgetItem(name.format(unit="mm"))
            item.setToolTip(tip)
            self.rel_table.setItem(i, 0, item)
            self.rel_table.setItem(i, 1, _right(QTableWidgetItem("—")))
            self.rel_table.setItem(i, 2, _right(QTableWidgetItem("—")))
        self.rel_table.horizontalHeader().setSectionResizeMode(
            QHeaderView.ResizeMode.ResizeToContents)
        self.rel_table.horizontalHeader().setStretchLastSection(True)
        self.rel_table.setMinimumWidth(300)
        self.rel_table.resizeRowsToContents()
        self.rel_table.setFixedHeight(self.rel_table.horizontalHeader().sizeHint().height()
                                      + self.rel_table.verticalHeader().length()
                                      + 2 * self.rel_table.frameWidth())
        self.pair_combo = QComboBox()
        self.pair_combo.setToolTip("The two raters of the Bland–Altman plot: differences B − A "
                                   "against their means, over the targets both measured")
        self.pair_combo.currentIndexChanged.connect(self._pair_changed)
        self.ba_plot = pg.PlotWidget(background="w")
        fix_axes(self.ba_plot)
        for name in ("left", "bottom"):
            ax = self.ba_plot.getAxis(name)
            ax.setPen("k")
            ax.setTextPen("k")
        self.ba_plot.setLabel("bottom", "mean of the two raters", units="mm")
        self.ba_plot.setLabel("left", "difference B − A", units="mm")
        self.ba_plot.showGrid(x=True, y=True, alpha=0.25)
        self.ba_plot.setMinimumSize(340, 220)
        self.ba_points = pg.ScatterPlotItem(size=7, pen=pg.mkPen("#1565c0"),
                                            brush=pg.mkBrush(21, 101, 192, 150))
        self.ba_plot.addItem(self.ba_points)
        self.ba_bias = pg.InfiniteLine(angle=0, movable=False, pen=pg.mkPen("#2e7d32", width=2),
                                       label="bias", labelOpts={"position": 0.12,
                                                                "color": "#2e7d32"})
        self.ba_low, self.ba_high = (
            pg.InfiniteLine(angle=0, movable=False,
                            pen=pg.mkPen("#c62828", width=1.5, style=Qt.PenStyle.DashLine),
                            label=text, labelOpts={"position": 0.12, "color": "#c62828"})
            for text in ("−1.96 SD", "+1.96 SD"))
        self.ba_zero = pg.InfiniteLine(0.0, angle=0, movable=False,
                                       pen=pg.mkPen("#9e9e9e", width=1,
                                                    style=Qt.PenStyle.DotLine))
        # the 95 % confidence intervals of the bias and of each limit: bars at the right
        self.ba_bias_ci = pg.ErrorBarItem(x=np.zeros(0), y=np.zeros(0),
                                          pen=pg.mkPen("#2e7d32", width=2), beam=0.0)
        self.ba_loa_ci = pg.ErrorBarItem(x=np.zeros(0), y=np.zeros(0),
                                         pen=pg.mkPen("#c62828", width=2), beam=0.0)
        for item in (self.ba_zero, self.ba_bias, self.ba_low, self.ba_high, self.ba_bias_ci,
                     self.ba_loa_ci):
            self.ba_plot.addItem(item)
        self.ba_info = QLabel()
        self.ba_info.setWordWrap(True)
        left = QVBoxLayout()
        sites_row = QHBoxLayout()
        sites_row.addWidget(QLabel("Sites:"))
        sites_row.addWidget(self.site_combo, 1)
        left.addLayout(sites_row)
        left.addWidget(self.rel_info)
        left.addWidget(self.rel_table)
        left.addStretch(1)
        right = QVBoxLayout()
        pair_row = QHBoxLayout()
        pair_row.addWidget(QLabel("Bland–Altman:"))
        pair_row.addWidget(self.pair_combo, 1)
        right.addLayout(pair_row)
        right.addWidget(self.ba_plot, 1)
        right.addWidget(self.ba_info)
        h = QHBoxLayout(box)
        h.addLayout(left, 2)
        h.addLayout(right, 3)
        return box

    def set_site(self, scope: str) -> None:
        """Show the reliability of ``scope`` (:data:`ALL_SITES` or one site)."""
        if self.site_combo.currentText() != scope:
            self.site_combo.setCurrentText(scope)  # calls back here
            return
        csa = scope == CSA_SCOPE
        self.unit = "cm²" if csa else "mm"
        ms = self.measurements if scope == ALL_SITES else \
            [m for m in self.measurements if site_key(m) == scope]
        try:
            self.reliability: Reliability | None = csa_reliability(self.outlines) if csa \
                else session_reliability(ms)
            self.rel_error = ""
        except ReliabilityError as exc:
            self.reliability, self.rel_error = None, str(exc)
        rel = self.reliability
        for i, (key, name, _) in enumerate(RELIABILITY_ROWS):
            self.rel_table.item(i, 0).setText(name.format(unit=self.unit))
            if rel is None:
                value, ci = "—", "—"
            elif key in ("sem", "mdc95"):
                value, ci = fmt3(getattr(rel, key)), ""
            else:
                c = getattr(rel, key)
                value, ci = fmt3(c.value), fmt_ci(c.ci_low, c.ci_high)
            self.rel_table.item(i, 1).setText(value)
            self.rel_table.item(i, 2).setText(ci)
        if rel is None:
            self.rel_info.setText(f"No reliability here: {self.rel_error}. It needs at least 2 "
                                  + ("operators who outlined the same regions (2 at least) on "
                                     "the panorama." if csa else
                                     "operators who measured the same targets (a frame and a "
                                     "site)."))
        else:
            algo = [r for r in rel.raters if is_algorithm(r)]
            target = "region" if csa else "frame and site"
            self.rel_info.setText(
                f"{rel.n} targets ({target}) × {rel.k} raters: "
                f"{', '.join(rel.raters)}. {rel.n_dropped} target(s) not measured by every "
                f"rater left out of the ICCs."
                + (f" {algo[0]} is the automatic measurement, a rater like the others."
                   if algo else ""))
        self.pair_combo.blockSignals(True)
        self.pair_combo.clear()
        for ba in rel.bland_altman if rel is not None else ():
            self.pair_combo.addItem(f"{ba.rater_b} − {ba.rater_a}")
        self.pair_combo.blockSignals(False)
        self.pair_combo.setEnabled(rel is not None)
        self._pair_changed(0 if rel is not None else -1)

    def set_pair(self, a: str, b: str) -> None:
        """Plot the Bland–Altman of raters ``a`` and ``b`` (differences b − a)."""
        pairs = [(ba.rater_a, ba.rater_b) for ba in self.reliability.bland_altman]
        self.pair_combo.setCurrentIndex(pairs.index((a, b)))

    @property
    def pair(self) -> BlandAltman | None:
        """The pair the plot shows."""
        i = self.pair_combo.currentIndex()
        return self.reliability.bland_altman[i] if self.reliability is not None and i >= 0 \
            else None

    def _pair_changed(self, _index: int) -> None:
        ba = self.pair
        for item in (self.ba_bias, self.ba_low, self.ba_high, self.ba_bias_ci, self.ba_loa_ci):
            item.setVisible(ba is not None)
        if ba is None:
            self.ba_points.setData([], [])
            self.ba_info.setText("")
            return
        self.ba_points.setData(list(ba.means), list(ba.differences), data=list(ba.targets))
        for line, value, text in ((self.ba_bias, ba.bias, "bias"),
                                  (self.ba_low, ba.loa_low, "−1.96 SD"),
                                  (self.ba_high, ba.loa_high, "+1.96 SD")):
            line.setValue(value)
            line.label.setFormat(f"{text}  {fmt3(value)}")
        unit = "cm²" if self.unit == "cm²" else "mm"
        self.ba_plot.setLabel("left", f"{ba.rater_b} − {ba.rater_a}", units=unit)
        self.ba_plot.setLabel("bottom", "mean of the two raters", units=unit)
        x0, x1 = min(ba.means), max(ba.means)
        xpad = 0.08 * (x1 - x0 or 1.0)
        x_ci = x1 + 2.5 * xpad
        self.ba_bias_ci.setData(x=np.array([x_ci]), y=np.array([ba.bias]),
                                top=np.array([ba.bias_ci[1] - ba.bias]),
                                bottom=np.array([ba.bias - ba.bias_ci[0]]), beam=0.5 * xpad)
        y = np.array([ba.loa_low, ba.loa_high])
        ci = np.array([ba.loa_low_ci, ba.loa_high_ci])
        self.ba_loa_ci.setData(x=np.array([x_ci - 0.5 * xpad, x_ci + 0.5 * xpad]), y=y,
                               top=ci[:, 1] - y, bottom=y - ci[:, 0], beam=0.5 * xpad)
        lo = min(min(ba.differences), ba.loa_low_ci[0], 0.0)
        hi = max(max(ba.differences), ba.loa_high_ci[1], 0.0)
        pad = 0.08 * (hi - lo or 1.0)
        self.ba_plot.setRange(xRange=(x0 - xpad, x_ci + xpad), yRange=(lo - pad, hi + pad),
                              padding=0.0)
        self.ba_info.setText(
            f"{ba.n} targets both measured. Bias {fmt3(ba.bias)} {unit} (95 % CI "
            f"{fmt_ci(*ba.bias_ci)}), SD {fmt3(ba.sd)} {unit}; limits of agreement "
            f"{fmt3(ba.loa_low)} to {fmt3(ba.loa_high)} {unit} (95 % CIs "
            f"{fmt_ci(*ba.loa_low_ci)} and {fmt_ci(*ba.loa_high_ci)}: the bars at the right).")

    def _export_clicked(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Export statistics",
                                              str(self.folder / "statistics.csv"),
                                              "CSV files (*.csv)")
        if path:
            self.export(Path(path))

    def export(self, path: Path) -> bool:
        """Write the statistics to ``path``, the reliability (every site together, each site
        alone, and the CSA's) beside it, ``NAME-reliability.csv``, and the cross-sectional
        areas, ``NAME-csa.csv``."""
        path = Path(path)
        side = reliability_csv_path(path)
        csa = csa_statistics_path(path)
        try:
            export_statistics_csv(self.rows, path)
            export_reliability_csv(self.measurements, side, self.outlines)
            export_csa_statistics_csv(self.csa_rows, csa)
        except OSError as exc:
            self.statusBar().showMessage(f"Could not write {path}: {exc.strerror or exc}")
            return False
        self.statusBar().showMessage(f"Saved {path}, {side.name} and {csa.name}")
        return True
