"""The panorama view's model (Qt-free): the image's placement, the proposals recorded once
per panorama, what is shown to whom, picking, dragging a vertex, drawing, the build thread."""

import json
import threading

import numpy as np
import pytest

from sarco_gui.store.measurements import MeasurementBook
from sarco_gui.view.csa import (
    Drawing,
    PanoramaBuild,
    PanoramaModel,
    dragged,
    nearest_vertex,
    pick,
)
from tests import panoramas
from tests.panoramas import TRUTH

AUTO = "auto (csa 1.0)"


def test_the_image_is_placed_on_the_grid_and_shows_coverage(tmp_path):
    panoramas.write_panorama(tmp_path)
    m = PanoramaModel(tmp_path)
    assert m.load() and m.available and m.problem == ""
    sx, sy, tx, ty = m.image_transform()
    g = m.grid
    for c, r in ((0, 0), (400, 219), (17, 3)):
        assert (tx + sx * (c + 0.5), ty + sy * (r + 0.5)) == pytest.approx(
            tuple(g.to_plane([[c, r]])[0]))
    rgba = m.image_rgba()
    assert rgba.shape == (*g.shape, 4) and rgba.dtype == np.uint8
    assert set(np.unique(rgba[..., 3])) == {0, 255}
    x0, x1, y0, y1 = m.extent_mm()
    assert x0 >= -30.1 and x1 <= 30.1 and y1 == pytest.approx(5.025) and y0 < -20
    assert "401 × 220 px at 0.150 mm · 12 of 12 frames" in m.describe()


def test_no_panorama_and_a_damaged_one(tmp_path):
    m = PanoramaModel(tmp_path)
    assert not m.load() and m.problem == "" and "No panorama yet" in m.describe()
    panoramas.write_panorama(tmp_path)
    (tmp_path / "panorama.json").write_text("[1, 2")
    assert not m.load() and "panorama.json: damaged (JSONDecodeError" in m.problem
    assert "\n" not in m.problem and m.describe() == m.problem


def test_proposals_are_recorded_once_per_panorama_and_region(tmp_path):
    panoramas.write_panorama(tmp_path, outlines={"bean curd": TRUTH.polygon(20)})
    m = PanoramaModel(tmp_path)
    m.load()
    assert m.auto_operator == AUTO
    algo = MeasurementBook(tmp_path, AUTO)
    items = m.new_proposals(algo.outlines())
    assert [(i["region"], i["panorama"]) for i in items] == [("bean curd", panoramas.BUILT_AT)]
    algo.add_outlines(items)
    assert m.new_proposals(algo.outlines()) == []  # recorded: not again
    panoramas.write_panorama(tmp_path, outlines={"bean curd": TRUTH.polygon(20)},
                             built_at="2026-12-21T09:00:00+00:00")
    m.load()  # rebuilt: its own proposal; the old one is no longer shown
    algo.add_outlines(m.new_proposals(algo.outlines()))
    book = MeasurementBook(tmp_path, "dr A")
    shown = m.shown(book)
    assert [(s.kind, s.outline.panorama) for s in shown] == [
        ("proposal", "2026-12-21T09:00:00+00:00")]
    assert shown[0].text.startswith("auto bean curd ")
    mine = book.add_outline("rectus femoris", [(0, 0), (10, 0), (10, 10)])
    assert {s.id: s.kind for s in m.shown(book)}[mine.id] == "mine"
    assert {s.id: (s.kind, s.text) for s in m.shown(MeasurementBook(tmp_path, "dr B"))}[
        mine.id] == ("other", "")


def test_bad_automatic_outlines_are_not_proposed_and_named(tmp_path):
    panoramas.write_panorama(tmp_path, outlines={"rectus femoris": [[0, 0], [5, 5], [5, 0],
                                                                    [0, 5]],
                                                 "biceps": TRUTH.polygon(5)})
    meta = json.loads((tmp_path / "panorama.json").read_text())
    meta["outlines"]["vastus intermedius"] = "rubbish"
    (tmp_path / "panorama.json").write_text(json.dumps(meta))
    m = PanoramaModel(tmp_path)
    m.load()
    assert m.new_proposals([]) == []
    assert len(m.notes) == 3 and any("rectus femoris: the outline crosses itself" in n
                                     for n in m.notes)
    assert any("'biceps': not a known region" in n for n in m.notes)
    assert any("vastus intermedius is damaged" in n for n in m.notes)


def test_pick_prefers_the_nearest_edge_then_the_smallest_around(tmp_path):
    panoramas.write_panorama(tmp_path)
    m = PanoramaModel(tmp_path)
    m.load()
    book = MeasurementBook(tmp_path, "a")
    big = book.add_outline("subcutaneous fat", [(-20, -20), (20, -20), (20, 20), (-20, 20)])
    small = book.add_outline("rectus femoris", [(-5, -5), (5, -5), (5, 5), (-5, 5)])
    shown = m.shown(book)
    assert pick(shown, (0, 0), 0.5) == small.id
    assert pick(shown, (10, 10), 0.5) == big.id
    assert pick(shown, (19.8, 0), 0.5) == big.id
    assert pick(shown, (40, 0), 0.5) is None
    assert nearest_vertex(small.polygon_mm, (5.2, 5.1), 0.5) == 2
    assert nearest_vertex(small.polygon_mm, (3, 3), 0.5) is None


def test_a_dragged_vertex_pulls_its_neighbours_along_the_outline_only():
    sparse = np.array([(0, 0), (10, 0), (10, 10), (0, 10)], float)
    out = dragged(sparse, 2, (5, 0), 3.0)
    assert out.tolist() == [[0, 0], [10, 0], [15, 10], [0, 10]]  # neighbours 10 mm away
    band = TRUTH.polygon(200)  # outer arc 0-199, inner arc back 200-399, 10 mm apart
    k = 100
    out = dragged(band, k, (0.0, 1.0), 3.0)
    moved = np.hypot(*(out - band).T)
    assert moved[k] == pytest.approx(1.0)
    assert 0 < moved[k + 3] < 1.0 and 0 < moved[k - 3] < 1.0  # bent smoothly
    assert moved[200:].max() == 0.0  # the inner arc, near in the plane, far along: not moved
    step = np.hypot(*np.diff(band[:200], axis=0).T).mean()
    assert moved[:200][np.abs(np.arange(200) - k) * step > 3.05].max() == 0.0
    t = np.linspace(0, 10, 40, endpoint=False)  # a dense square: the reach wraps round
    square = np.vstack([np.c_[t, 0 * t], np.c_[10 + 0 * t, t], np.c_[10 - t, 10 + 0 * t],
                        np.c_[0 * t, 10 - t]])
    wrap = np.hypot(*(dragged(square, 0, (1.0, 0.0), 1.0) - square).T)
    assert wrap[-1] > 0 and wrap[1] > 0 and wrap[-1] == pytest.approx(wrap[1])


def test_drawing_adds_points_thins_a_trace_and_says_what_is_wrong():
    d = Drawing("polygon", "bean curd")
    assert d.add((0, 0)) and not d.add((0.05, 0), 0.1) and d.add((10, 0), 0.1)
    assert d.problem().startswith("an outline needs at least 3")
    d.add((10, 10))
    assert d.area_cm2 == pytest.approx(0.5) and d.problem() is None
    assert d.take_back() and len(d.points) == 2
    f = Drawing("freehand", "bean curd")
    for xy in TRUTH.polygon(300):
        f.add(xy)
    poly = f.polygon(0.02)
    assert 20 < len(poly) < 600 and f.problem(0.02) is None


def test_the_build_runs_in_a_thread_reports_progress_and_cancels(tmp_path):
    go = threading.Event()
    seen = []

    def make(folder, progress, cancelled):
        progress("compounding the frames", 0.25)
        go.wait(5)
        if cancelled():
            from sarco_gui.errors import SarcoError
            raise SarcoError("panorama cancelled: nothing was written")
        seen.append(folder)
        return "info", folder / "panorama.png"

    b = PanoramaBuild(tmp_path, make)
    b.start()
    while b.poll()[1] < 0.25:
        pass
    assert b.poll() == ("compounding the frames", 0.25, False)
    go.set()
    b.join(5)
    assert b.poll()[2] and b.info == "info" and b.error == "" and not b.cancelled
    go.clear()
    c = PanoramaBuild(tmp_path, make)
    c.start()
    c.cancel()
    go.set()
    c.join(5)
    assert c.cancelled and "cancelled" in c.error and c.info is None

    def broken(folder, progress, cancelled):
        raise RuntimeError("boom")

    d = PanoramaBuild(tmp_path, broken)
    d.start()
    d.join(5)
    assert d.error.startswith("internal error (RuntimeError: boom)") and "\n" not in d.error
