"""Outlines (CSA) in the measurement book: events, undo/redo with the lines, review of the
algorithm's, damage, old readers, statistics, reliability and the CSV exports."""

import csv
import importlib.util
import json
import re
import subprocess
import sys

import pytest

from sarco_gui.store.measurements import (
    OUTLINE_CSV_COLUMNS,
    MeasurementBook,
    Outline,
    csa_csv_path,
    export_outlines_csv,
    read_measurements,
    read_outlines,
)
from sarco_gui.store.reliability import (
    CSA_SCOPE,
    csa_rater_table,
    csa_reliability,
    reliability_rows,
)
from sarco_gui.store.statistics import (
    ALL_OPERATORS,
    CSA_COLUMNS,
    csa_statistics,
    csa_statistics_path,
    export_csa_statistics_csv,
    format_csa,
)

SQ = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]  # 1 cm²
AUTO = "auto (csa 1.0)"


def _events(folder):
    return [json.loads(x) for x in (folder / "measurements.jsonl").read_text().splitlines()]


def _line(book):
    return book.add("rectus femoris", 3, "frames/frame_000003.png", 1.0, (5, 5), (5, 50),
                    (0.2, 0.2))


def test_add_move_delete_are_outline_events_replayed_beside_the_lines(tmp_path):
    book = MeasurementBook(tmp_path, "alice")
    line = _line(book)
    o = book.add_outline("rectus femoris", SQ, panorama="p1")
    assert (o.area_cm2, o.region, o.operator, o.panorama) == (1.0, "rectus femoris", "alice",
                                                              "p1")
    moved = book.move_outline(o.id, [(0, 0), (20, 0), (20, 10), (0, 10)])
    assert moved.area_cm2 == 2.0 and moved.created_at == o.created_at
    c = book.add_outline("custom", [(0, 0), (3, 0), (0, 4)], label=" tendon ")
    assert c.label == "tendon" and c.area_cm2 == pytest.approx(0.06)
    book.delete_outline(c.id)
    ev = _events(tmp_path)
    assert [(e["event"], e.get("action")) for e in ev] == [
        ("add", None), ("outline", "add"), ("outline", "move"), ("outline", "add"),
        ("outline", "delete")]
    assert ev[2]["outline"]["polygon_mm"] == [[0.0, 0.0], [20.0, 0.0], [20.0, 10.0],
                                              [0.0, 10.0]]
    assert ev[2]["outline"]["area_cm2"] == 2.0 and ev[2]["operator"] == "alice"
    assert read_outlines(tmp_path) == ([moved], [])
    assert read_measurements(tmp_path) == ([line], [])  # the lines' reader: as before
    assert MeasurementBook(tmp_path, "bob").outlines() == [moved]


def test_outlines_and_lines_share_one_undo_stack(tmp_path):
    book = MeasurementBook(tmp_path, "alice")
    o = book.add_outline("bean curd", SQ)
    line = _line(book)
    book.move_outline(o.id, [(0, 0), (30, 0), (30, 10), (0, 10)])
    book.undo()  # the move
    assert book.get_outline(o.id) == o
    book.undo()  # the line
    assert book.all() == [] and book.outlines() == [o]
    book.undo()  # the outline
    assert book.outlines() == [] and not book.can_undo
    book.redo()
    book.redo()
    assert book.outlines() == [o] and book.all() == [line]
    assert [(e.get("action"), e["cause"]) for e in _events(tmp_path)][-5:] == [
        ("move", "undo"), (None, "undo"), ("delete", "undo"), ("add", "redo"), (None, "redo")]
    # another operator changed it meanwhile: the undo is refused, nothing is written
    MeasurementBook(tmp_path, "bob").delete_outline(o.id)
    book.undo()  # the line's redo
    n = len(_events(tmp_path))
    with pytest.raises(ValueError, match=r"outline \w{8} \(bean curd\) was changed by another"):
        book.undo()
    assert len(_events(tmp_path)) == n  # nothing written
    book2 = MeasurementBook(tmp_path, "carol")
    assert book2.outlines() == [] and book2.all() == []


@pytest.mark.parametrize("poly, why", [
    ([(0, 0), (1, 1)], "at least 3 distinct points, got 2"),
    ([(0, 0), (1, 1), (1, 1), (0, 0)], "at least 3 distinct points, got 2"),
    ([(0, 0), (1, 0), (2, 0)], "encloses no area"),
    ([(0, 0), (10, 10), (10, 0), (0, 10)], "crosses itself near x = 5.0, y = 5.0 mm"),
    ([(0, 0), (1, float("nan")), (1, 1)], "must be finite"),
    ([(0, 0, 1), (1, 0, 1), (1, 1, 1)], "a list of (x, y) points"),
    ("not points", "a list of (x, y) points"),
])
def test_a_bad_outline_is_refused_with_one_line_and_nothing_is_written(tmp_path, poly, why):
    book = MeasurementBook(tmp_path, "alice")
    with pytest.raises(ValueError, match=why.replace("(", r"\(").replace(")", r"\)")) as e:
        book.add_outline("bean curd", poly)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "measurements.jsonl").exists()
    with pytest.raises(ValueError, match="unknown region 'biceps'"):
        book.add_outline("biceps", SQ)
    with pytest.raises(ValueError, match="a label is only for the custom region"):
        book.add_outline("bean curd", SQ, label="x")


def test_damaged_outline_lines_are_skipped_and_named_and_a_crossing_one_is_kept(tmp_path):
    book = MeasurementBook(tmp_path, "alice")
    o = book.add_outline("bean curd", SQ)
    good = _events(tmp_path)[0]
    bow = dict(good, outline=dict(good["outline"], id="b" * 32,
                                  polygon_mm=[[0, 0], [10, 10], [10, 0], [0, 10]]))
    path = tmp_path / "measurements.jsonl"
    with open(path, "a") as f:
        f.write(json.dumps(dict(good, action="twist")) + "\n")
        f.write(json.dumps(dict(good, outline=dict(good["outline"], polygon_mm=[[0, 0]]))) + "\n")
        f.write(json.dumps(dict(good, action="move", outline=dict(good["outline"],
                                                                   id="f" * 32))) + "\n")
        f.write(json.dumps(bow) + "\n")  # written by someone else: read, not lost
        f.write('{"event": "outline", "action": "add", "outl')  # killed mid-write
    outlines, problems = read_outlines(tmp_path)
    assert [x.id for x in outlines] == [o.id, "b" * 32]
    assert [p.replace(f"{path} ", "") for p in problems] == [
        "line 2: damaged (ValueError: unknown outline action 'twist'); skipped",
        "line 3: damaged (ValueError: an outline needs at least 3 points, got 1); skipped",
        f"line 4: outline move of unknown outline {'f' * 32}; skipped",
        "line 6: incomplete (the program was stopped mid-write?); skipped"]
    assert read_measurements(tmp_path)[0] == []  # and the lines' reader names them too
    assert len(read_measurements(tmp_path)[1]) == 3


def test_the_algorithms_outline_is_reviewed_never_edited(tmp_path):
    algo = MeasurementBook(tmp_path, AUTO)
    (auto,) = algo.add_outlines([{"region": "rectus femoris", "polygon_mm": SQ,
                                  "panorama": "p1"}])
    book = MeasurementBook(tmp_path, "alice")
    with pytest.raises(ValueError, match="is not edited: accept it"):
        book.move_outline(auto.id, SQ[::-1])
    with pytest.raises(ValueError, match="is not edited"):
        book.delete_outline(auto.id)
    assert book.review(auto.id) is None
    mine = book.accept_outline(auto.id, [(0, 0), (20, 0), (20, 10), (0, 10)])
    assert (mine.operator, mine.region, mine.area_cm2, mine.panorama) == \
        ("alice", "rectus femoris", 2.0, "p1")
    assert book.review(auto.id).accepted_as == mine.id
    assert book.get_outline(auto.id) == auto
    with pytest.raises(ValueError, match="already accepted by alice"):
        book.reject_outline(auto.id)
    book.undo()  # the accept, whole: the outline and the review
    assert book.review(auto.id) is None and book.outlines() == [auto]
    book.reject_outline(auto.id)
    assert book.review(auto.id).verdict == "reject"
    with pytest.raises(ValueError, match="only automatic outlines"):
        MeasurementBook(tmp_path, "bob").reject_outline(book.add_outline("bean curd", SQ).id)
    with pytest.raises(ValueError, match="does not review its own"):
        algo.accept_outline(auto.id)
    # an accepted outline deleted later: the automatic one waits for a verdict again
    bob = MeasurementBook(tmp_path, "bob")
    bobs = bob.accept_outline(auto.id)
    bob.delete_outline(bobs.id)
    assert bob.review(auto.id) is None


def test_old_readers_read_every_line_and_verdict_and_name_outline_events(tmp_path):
    """The measurement book before outlines (the last commit without them) on a log with
    outlines: every line is read as before; each outline event is one 'unknown event' problem
    (skipped), and the reviews of outlines are harmless to it."""
    old = subprocess.run(["git", "show", "b556597:sarco_gui/store/measurements.py"],
                         capture_output=True, text=True, cwd=str(_repo()))
    if old.returncode != 0:
        pytest.skip("the pre-outline version is not in this checkout's history")
    src = tmp_path / "old_measurements.py"
    src.write_text(old.stdout)
    spec = importlib.util.spec_from_file_location("old_measurements", src)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["old_measurements"] = mod
    try:
        spec.loader.exec_module(mod)
        folder = tmp_path / "s"
        folder.mkdir()
        book = MeasurementBook(folder, "alice")
        line = _line(book)
        (auto,) = MeasurementBook(folder, AUTO).add_outlines([{"region": "bean curd",
                                                               "polygon_mm": SQ}])
        book.accept_outline(auto.id)
        ms, problems = mod.read_measurements(folder)
        assert [m.id for m in ms] == [line.id] and ms[0].thickness_mm == line.thickness_mm
        assert len(problems) == 2 and all("unknown event 'outline'" in p
                                          and p.endswith("; skipped") for p in problems)
        assert mod.MeasurementBook(folder, "alice").all()[0].id == line.id
    finally:
        del sys.modules["old_measurements"]


def _repo():
    from pathlib import Path

    return Path(__file__).resolve().parents[2]


def test_csa_statistics_per_region_and_operator(tmp_path):
    a, b = MeasurementBook(tmp_path, "alice"), MeasurementBook(tmp_path, "Bob")
    a.add_outline("rectus femoris", SQ)
    a.add_outline("rectus femoris", [(0, 0), (12, 0), (12, 10), (0, 10)])
    b.add_outline("rectus femoris", [(0, 0), (11, 0), (11, 10), (0, 10)])
    b.add_outline("custom", SQ, label="tendon")
    a.add_outline("subcutaneous fat", [(0, 0), (10, 0), (10, 5), (0, 5)])
    rows = csa_statistics(a.outlines())
    assert [(r.region, r.operator, r.n_outlines) for r in rows] == [
        ("subcutaneous fat", "alice", 1), ("subcutaneous fat", ALL_OPERATORS, 1),
        ("rectus femoris", "alice", 2), ("rectus femoris", "Bob", 1),
        ("rectus femoris", ALL_OPERATORS, 3),
        ("custom: tendon", "Bob", 1), ("custom: tendon", ALL_OPERATORS, 1)]
    rf_a, rf_b, rf = rows[2:5]
    assert (rf_a.mean_cm2, rf_a.sd_cm2) == (pytest.approx(1.1), pytest.approx(0.1414, 1e-3))
    assert (rf_b.mean_cm2, rf_b.sd_cm2) == (pytest.approx(1.1), None)
    assert (rf.mean_cm2, rf.sd_cm2, rf.n_operators) == (pytest.approx(1.1), 0.0, 2)
    assert rows[0].sd_cm2 is None and rows[1].sd_cm2 is None  # one outline, one operator
    out = tmp_path / "stats.csv"
    assert csa_statistics_path(out).name == "stats-csa.csv"
    export_csa_statistics_csv(rows, csa_statistics_path(out))
    with open(csa_statistics_path(out), newline="") as f:
        table = list(csv.reader(f))
    assert tuple(table[0]) == CSA_COLUMNS
    assert table[3] == ["rectus femoris", "alice", "2", "1.1", repr(rf_a.sd_cm2), "1"]
    assert "\nrectus femoris    alice " in format_csa(rows)


def test_csa_reliability_takes_regions_as_targets(tmp_path):
    books = {op: MeasurementBook(tmp_path, op) for op in ("alice", "bob", AUTO)}
    sizes = {"subcutaneous fat": 3.0, "rectus femoris": 8.0, "vastus intermedius": 5.0}
    for k, (op, book) in enumerate(books.items()):
        for region, side in sizes.items():
            s = side + 0.1 * k + (0.05 if region == "rectus femoris" and op == "bob" else 0)
            poly = [(0, 0), (10 * s, 0), (10 * s, 10), (0, 10)]
            if op == AUTO:
                book.add_outlines([{"region": region, "polygon_mm": poly}])
            else:
                book.add_outline(region, poly)
    outlines = books["alice"].outlines()
    t = csa_rater_table(outlines)
    assert t.targets == ("subcutaneous fat", "rectus femoris", "vastus intermedius")
    assert t.raters == ("alice", AUTO, "bob")
    rel = csa_reliability(outlines)
    assert rel.n == 3 and rel.k == 3 and rel.icc2_1.value > 0.9
    rows = reliability_rows([], outlines)
    assert {r["sites"] for r in rows} == {CSA_SCOPE}
    assert {r["statistic"] for r in rows} >= {"icc2_1", "sem_cm2", "mdc95_cm2", "ba_bias_cm2"}
    assert reliability_rows([]) == []  # no outlines: the thickness rows only, as before


def test_outlines_csv_beside_the_measurements_csv(tmp_path):
    book = MeasurementBook(tmp_path, "alice")
    o = book.add_outline("vastus intermedius", [(0.5, 0.25), (10, 0), (10, 10)], panorama="p")
    path = csa_csv_path(tmp_path / "measurements.csv")
    assert path.name == "measurements-csa.csv"
    export_outlines_csv(book.outlines(), path)
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == OUTLINE_CSV_COLUMNS
    r = dict(zip(rows[0], rows[1], strict=True))
    assert (r["id"], r["region"], r["operator"], r["n_points"], r["panorama"]) == \
        (o.id, "vastus intermedius", "alice", "3", "p")
    assert float(r["area_cm2"]) == o.area_cm2
    assert r["polygon_mm"] == "0.5 0.25;10.0 0.0;10.0 10.0"
    assert Outline.from_dict(o.to_dict()) == o


def test_sarco_session_stats_prints_and_writes_the_csa(tmp_path, capsys):
    from sarco_gui.cli import main
    from tests import layered

    d = layered.write_session(tmp_path / "20261220-100000_subj_abc123", n_frames=2)
    for op, k in (("alice", 1.0), ("bob", 1.1)):
        b = MeasurementBook(d, op)
        b.add_outline("rectus femoris", [(0, 0), (10 * k, 0), (10 * k, 10), (0, 10)])
        b.add_outline("vastus intermedius", [(0, 0), (20, 0), (20, 10 * k), (0, 10 * k)])
    out = tmp_path / "s.csv"
    assert main(["session", "stats", str(d), "--csv", str(out)]) == 0
    text = capsys.readouterr().out
    assert "4 outlines on the panorama:" in text
    assert re.search(r"\nrectus femoris +alice +1 +1\.00", text)
    assert "wrote 6 cross-sectional area rows to" in text
    assert (tmp_path / "s-csa.csv").read_text().splitlines()[1].startswith(
        "rectus femoris,alice,1,1.0,")
    assert "CSA: all regions,icc2_1" in (tmp_path / "s-reliability.csv").read_text()
    assert main(["session", "stats", str(d), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["n_outlines"] == 4 and len(js["csa"]) == 6
    assert js["csa_reliability"]["n_targets"] == 2 and js["csa_reliability_error"] is None
