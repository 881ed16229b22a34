"""Table 4 statistics: per operator across angles, then the paper's Average row."""

import csv
import math

import numpy as np
import pytest

from sarco_gui.store.measurements import Measurement
from sarco_gui.store.statistics import (
    ALL_OPERATORS,
    StatRow,
    export_statistics_csv,
    format_table4,
    site_statistics,
    table4,
)

AX = 0.1  # axial mm per row
_n = iter(range(10**6))


def meas(op, site, frame, t_mm, label=""):
    """A measurement of t_mm straight down the frame (rows only: thickness = rows × AX)."""
    k = next(_n)
    return Measurement(f"{k:032x}", site, label, op, frame, f"frames/frame_{frame:06d}.png",
                       -10.0 + frame, (50.0, 10.0), (50.0, 10.0 + t_mm / AX), (AX, 0.2),
                       math.hypot(0.0, (t_mm / AX) * AX), "2026-01-01T00:00:00.000+00:00",
                       "2026-01-01T00:00:00.000+00:00")


# Five operators, SDs as in the paper's Table 4 (0.31 … 0.35, average 0.35); means chosen here.
OPS = {"op1": (12.10, 0.31), "op2": (12.30, 0.33), "op3": (11.90, 0.38), "op4": (12.00, 0.39),
       "op5": (12.20, 0.35)}


def paper_like():
    """Three angles per operator at m − s, m, m + s: mean m and sample SD s exactly. The first
    angle is measured twice, ±0.2 mm around m − s, to check per-frame averaging."""
    ms = []
    for op, (m, s) in OPS.items():
        ms += [meas(op, "bean curd 3 mm", 1, m - s - 0.2), meas(op, "bean curd 3 mm", 1,
                                                                 m - s + 0.2),
               meas(op, "bean curd 3 mm", 2, m), meas(op, "bean curd 3 mm", 3, m + s)]
    return ms


def test_per_operator_mean_and_sd_across_angles_and_the_average_row():
    rows = site_statistics(paper_like())
    assert [r.operator for r in rows] == [*OPS, ALL_OPERATORS]
    for r, (op, (m, s)) in zip(rows, OPS.items(), strict=False):
        assert (r.site, r.operator, r.n_angles, r.pooled_sd_mm) == ("bean curd 3 mm", op, 3,
                                                                    None)
        assert r.mean_mm == pytest.approx(m, abs=1e-12)
        assert r.sd_mm == pytest.approx(s, abs=1e-12)
    avg = rows[-1]
    assert avg.n_angles == 15
    assert avg.mean_mm == pytest.approx(np.mean([m for m, _ in OPS.values()]), abs=1e-12)
    assert avg.sd_mm == pytest.approx(0.352, abs=1e-12) and round(avg.sd_mm, 2) == 0.35
    pooled = [v for m, s in OPS.values() for v in (m - s, m, m + s)]
    assert avg.pooled_sd_mm == pytest.approx(np.std(pooled, ddof=1), abs=1e-12)
    assert avg.pooled_sd_mm == pytest.approx(0.33252282413607, abs=1e-12)


def test_fewer_than_two_angles_has_no_sd():
    rows = site_statistics([meas("ann", "rectus femoris", 4, 20.0),
                            meas("ann", "rectus femoris", 4, 21.0),
                            meas("ben", "rectus femoris", 1, 18.0),
                            meas("ben", "rectus femoris", 2, 19.0)])
    assert rows[0] == StatRow("rectus femoris", "ann", 1, pytest.approx(20.5), None, None)
    assert rows[1] == StatRow("rectus femoris", "ben", 2, pytest.approx(18.5),
                              pytest.approx(math.sqrt(0.5)), None)
    # the SD of the average row is over operators that have one; the pooled SD over all angles
    assert rows[2] == StatRow("rectus femoris", ALL_OPERATORS, 3, pytest.approx(19.5),
                              pytest.approx(math.sqrt(0.5)),
                              pytest.approx(np.std([20.5, 18.0, 19.0], ddof=1)))
    only = site_statistics([meas("ann", "subcutaneous fat", 1, 3.0)])
    assert only[-1] == StatRow("subcutaneous fat", ALL_OPERATORS, 1, 3.0, None, None)
    assert site_statistics([]) == []


def test_rows_are_ordered_by_site_then_operator():
    ms = [meas("zed", "vastus intermedius", 1, 9.0), meas("Amy", "custom", 1, 2.0, "tendon"),
          meas("bob", "subcutaneous fat", 1, 5.0), meas("amy", "subcutaneous fat", 1, 4.0),
          meas("bob", "bean curd 5 mm", 2, 12.0), meas("Amy", "custom", 1, 3.0)]
    assert [(r.site, r.operator) for r in site_statistics(ms)] == [
        ("bean curd 5 mm", "bob"), ("bean curd 5 mm", ALL_OPERATORS),
        ("subcutaneous fat", "amy"), ("subcutaneous fat", "bob"),
        ("subcutaneous fat", ALL_OPERATORS),
        ("vastus intermedius", "zed"), ("vastus intermedius", ALL_OPERATORS),
        ("custom", "Amy"), ("custom", ALL_OPERATORS),
        ("custom: tendon", "Amy"), ("custom: tendon", ALL_OPERATORS)]


def test_table4_wide_layout():
    ms = paper_like() + [meas("op1", "bean curd 1 mm", 1, 12.5), meas("op1", "bean curd 1 mm",
                                                                     2, 12.7)]
    t = table4(ms)
    assert [r["operator"] for r in t] == [*OPS, "Average"]
    assert list(t[0]) == ["operator", "bean curd 1 mm mean_mm", "bean curd 3 mm mean_mm",
                          "bean curd 1 mm sd_mm", "bean curd 3 mm sd_mm",
                          "bean curd 1 mm pooled_sd_mm", "bean curd 3 mm pooled_sd_mm"]
    assert t[0]["bean curd 1 mm mean_mm"] == pytest.approx(12.6)
    assert t[0]["bean curd 1 mm sd_mm"] == pytest.approx(np.std([12.5, 12.7], ddof=1))
    assert t[1]["bean curd 1 mm mean_mm"] is None and t[1]["bean curd 3 mm sd_mm"] == \
        pytest.approx(0.33)
    assert t[0]["bean curd 3 mm pooled_sd_mm"] is None
    avg = t[-1]
    assert avg["bean curd 3 mm mean_mm"] == pytest.approx(12.1)
    assert avg["bean curd 3 mm sd_mm"] == pytest.approx(0.352)
    assert avg["bean curd 1 mm mean_mm"] == pytest.approx(12.6)  # one operator only
    text = format_table4(t).splitlines()
    assert text[0].split() == ["operator", "bean", "curd", "1", "mm", "mean", "bean", "curd",
                               "3", "mm", "mean", "bean", "curd", "1", "mm", "SD", "bean",
                               "curd", "3", "mm", "SD", "bean", "curd", "1", "mm", "pooled",
                               "SD", "bean", "curd", "3", "mm", "pooled", "SD"]
    assert text[2].split() == ["op1", "12.60", "12.10", "0.14", "0.31", "–", "–"]
    assert text[7].split() == ["Average", "12.60", "12.10", "0.14", "0.35", "0.14", "0.33"]


def test_export_statistics_csv(tmp_path):
    rows = site_statistics(paper_like() + [meas("op9", "rectus femoris", 1, 20.0)])
    out = tmp_path / "stats.csv"
    export_statistics_csv(rows, out)
    with open(out, newline="", encoding="utf-8") as f:
        got = list(csv.reader(f))
    assert got[0] == ["site", "operator", "n_angles", "mean_mm", "sd_mm", "pooled_sd_mm"]
    assert len(got) == 1 + len(rows) == 1 + 6 + 2
    assert got[1][:3] == ["bean curd 3 mm", "op1", "3"] and got[1][5] == ""
    assert float(got[1][3]) == rows[0].mean_mm and float(got[1][4]) == rows[0].sd_mm
    assert got[6][1] == ALL_OPERATORS and float(got[6][5]) == rows[5].pooled_sd_mm
    assert got[-1] == ["rectus femoris", ALL_OPERATORS, "1", "20.0", "", ""]
    wide = tmp_path / "wide.csv"
    export_statistics_csv(table4(paper_like()), wide)
    with open(wide, newline="", encoding="utf-8") as f:
        w = list(csv.DictReader(f))
    assert [r["operator"] for r in w] == [*OPS, "Average"]
    assert float(w[-1]["bean curd 3 mm sd_mm"]) == pytest.approx(0.352)
