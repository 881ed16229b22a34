"""The statistics view's reliability section: the numbers it shows are the module's
(store/reliability.py), on Shrout & Fleiss's (1979) worked example to 3 decimals and on a small
measurement book of 3 raters, the algorithm among them; the Bland–Altman plot draws the chosen
pair; the CSV export writes the reliability beside the statistics."""

import csv
from pathlib import Path

import numpy as np
import pytest

from sarco_gui.gui.windows.statistics_window import RELIABILITY_ROWS, StatisticsWindow
from sarco_gui.store.reliability import (
    ALL_SITES,
    RELIABILITY_COLUMNS,
    reliability_rows,
    session_reliability,
)
from sarco_gui.store.statistics import site_key
from tests.store.test_reliability import SF, SF_PSYCH_CI, _book_of_three, meas


def _window(qtbot, measurements) -> StatisticsWindow:
    win = StatisticsWindow(measurements, Path("/nonexistent/20260101-000000_S_000000"))
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    return win


def _shown(win) -> dict[str, tuple[str, str]]:
    return {key: (win.rel_table.item(i, 1).text(), win.rel_table.item(i, 2).text())
            for i, (key, _, _) in enumerate(RELIABILITY_ROWS)}


def _ci_text(lo, hi):
    return f"{lo:.3f} … {hi:.3f}"


def test_the_worked_example_to_three_decimals(qtbot):
    """Shrout & Fleiss's 6 targets (frames of one site) × 4 judges, one of them the algorithm."""
    judges = ("auto (v0)", "judge 2", "judge 3", "judge 4")
    ms = [meas(j, "rectus femoris", frame, float(v))
          for frame, row in enumerate(SF, 1) for j, v in zip(judges, row, strict=True)]
    win = _window(qtbot, ms)
    shown = _shown(win)
    assert [shown[k][0] for k in ("icc2_1", "icc3_1", "icc2_k", "icc3_k")] == \
        ["0.290", "0.715", "0.620", "0.909"]
    for key in ("icc2_1", "icc3_1", "icc2_k", "icc3_k"):  # psych::ICC's bounds
        lo, hi = (float(x) for x in shown[key][1].split(" … "))
        assert round(lo, 3) == SF_PSYCH_CI[key][0] and round(hi, 2) == SF_PSYCH_CI[key][1]
    assert shown["sem"] == ("2.284", "") and shown["mdc95"] == ("6.331", "")
    assert "6 targets (frame and site) × 4 raters" in win.rel_info.text()
    assert "auto (v0) is the automatic measurement" in win.rel_info.text()


def test_three_raters_show_the_modules_numbers(qtbot):
    ms = _book_of_three()
    win = _window(qtbot, ms)
    rel = session_reliability(ms)
    assert win.reliability == rel
    shown = _shown(win)
    for key in ("icc2_1", "icc3_1", "icc2_k", "icc3_k"):
        c = getattr(rel, key)
        assert shown[key] == (f"{c.value:.3f}", _ci_text(c.ci_low, c.ci_high)), key
    assert shown["sem"][0] == f"{rel.sem:.3f}" and shown["mdc95"][0] == f"{rel.mdc95:.3f}"
    assert win.rel_info.text().startswith(
        "7 targets (frame and site) × 3 raters: auto (v1), op A, op B. 1 target(s) not "
        "measured by every rater left out of the ICCs.")
    # the Bland–Altman plot: every pair offered, the first shown, another chosen
    assert [win.pair_combo.itemText(i) for i in range(win.pair_combo.count())] == \
        ["op A − auto (v1)", "op B − auto (v1)", "op B − op A"]
    for a, b in (("auto (v1)", "op A"), ("op A", "op B")):
        win.set_pair(a, b)
        ba = rel.pair(a, b)
        assert win.pair == ba
        x, y = win.ba_points.getData()
        assert x.tolist() == list(ba.means) and y.tolist() == list(ba.differences)
        assert (win.ba_bias.value(), win.ba_low.value(), win.ba_high.value()) == \
            (ba.bias, ba.loa_low, ba.loa_high)
        assert win.ba_bias_ci.opts["y"][0] == ba.bias
        assert win.ba_bias_ci.opts["top"][0] == pytest.approx(ba.bias_ci[1] - ba.bias)
        assert win.ba_loa_ci.opts["bottom"].tolist() == pytest.approx(
            [ba.loa_low - ba.loa_low_ci[0], ba.loa_high - ba.loa_high_ci[0]])
        assert win.ba_info.text().startswith(
            f"{ba.n} targets both measured. Bias {ba.bias:.3f} mm (95 % CI "
            f"{_ci_text(*ba.bias_ci)}), SD {ba.sd:.3f} mm; limits of agreement "
            f"{ba.loa_low:.3f} to {ba.loa_high:.3f} mm")
        assert win.ba_plot.getAxis("left").labelText == f"{b} − {a}"
    # one site alone
    win.set_site("bean curd 5 mm")
    assert win.site_combo.currentText() == "bean curd 5 mm"
    one = session_reliability([m for m in ms if site_key(m) == "bean curd 5 mm"])
    assert one.n == 3 and one.n_dropped == 1
    assert _shown(win)["icc2_1"][0] == f"{one.icc2_1.value:.3f}"
    assert win.pair == one.bland_altman[0]
    win.site_combo.setCurrentText(ALL_SITES)  # as a click in the list does
    assert _shown(win)["icc2_1"][0] == f"{rel.icc2_1.value:.3f}"


def test_one_rater_says_why_there_is_no_reliability(qtbot):
    win = _window(qtbot, [m for m in _book_of_three() if m.operator == "op A"])
    assert win.reliability is None
    assert win.rel_info.text() == ("No reliability here: need at least 2 raters, got 1. It "
                                   "needs at least 2 operators who measured the same targets (a "
                                   "frame and a site).")
    assert set(_shown(win).values()) == {("—", "—")}
    assert not win.pair_combo.isEnabled() and win.pair_combo.count() == 0
    assert win.ba_points.getData()[0].size == 0 and not win.ba_bias.isVisible()
    empty = _window(qtbot, [])
    assert empty.reliability is None and not empty.export_btn.isEnabled()
    # a clinician who kept the algorithm's every line: no error variance, said so
    ms = [m for m in _book_of_three() if m.operator == "auto (v1)"]
    same = _window(qtbot, ms + [meas("op A", site_key(m), m.frame_index, m.thickness_mm)
                                for m in ms])
    assert same.reliability is None and "no error variance" in same.rel_info.text()


def test_export_writes_the_reliability_beside_the_statistics(qtbot, tmp_path):
    ms = _book_of_three()
    win = _window(qtbot, ms)
    out = tmp_path / "statistics.csv"
    assert win.export(out)
    with open(out, newline="") as f:
        assert next(csv.reader(f)) == ["site", "operator", "n_angles", "mean_mm", "sd_mm",
                                       "pooled_sd_mm"]  # unchanged
    with open(tmp_path / "statistics-reliability.csv", newline="") as f:
        got = list(csv.DictReader(f))
    want = reliability_rows(ms)
    assert tuple(got[0]) == RELIABILITY_COLUMNS and len(got) == len(want)
    assert [float(r["value"]) for r in got] == [r["value"] for r in want]
    assert win.statusBar().currentMessage() == (f"Saved {out}, statistics-reliability.csv and "
                                                "statistics-csa.csv")
    assert not win.export(tmp_path / "missing" / "s.csv")
    assert np.all([r["n_raters"] == "3" for r in got])
