"""The outlines' polygon tools: area, crossings, thinning a trace, a label's point."""

import math
import time

import numpy as np
import pytest

from sarco_gui.analysis.csa import polygon_area
from sarco_gui.analysis.polygon import (
    area_mm2,
    crossing,
    deduplicated,
    interior_point,
    perimeter_mm,
    polygon_problem,
    simplify,
)
from tests.panoramas import Sector


def test_area_is_the_shoelace_of_csa_and_far_from_the_origin_too():
    rng = np.random.default_rng(1)
    a = np.radians(np.sort(rng.uniform(0, 360, 200)))
    star = np.c_[np.cos(a), np.sin(a)] * rng.uniform(5, 10, (200, 1))
    assert area_mm2(star.tolist()) == pytest.approx(polygon_area(star), rel=1e-12)
    far = (star + 1e6).tolist()  # robot-frame mm are small; still exact about the 1st point
    assert area_mm2(far) == pytest.approx(polygon_area(star), rel=1e-9)
    assert area_mm2([(0, 0), (1, 0)]) == 0.0
    assert perimeter_mm([(0, 0), (3, 0), (3, 4)]) == 12.0


def test_crossings_are_found_and_simple_polygons_pass():
    assert crossing([(0, 0), (10, 10), (10, 0), (0, 10)]) == pytest.approx((5.0, 5.0))
    assert crossing([(0, 0), (10, 0), (10, 10), (0, 10)]) is None
    assert crossing(Sector().polygon(200)) is None  # a thin curved band: simple
    # a vertex touching another edge counts (the outline would pinch)
    assert crossing([(0, 0), (10, 0), (10, 10), (5, 0.0), (0, 10)]) is not None
    # collinear edges that do not overlap are no crossing; overlapping ones are
    assert crossing([(0, 0), (4, 0), (6, 0), (10, 0), (10, 5), (0, 5)]) is None
    assert crossing([(0, 0), (10, 0), (10, 5), (5, 5), (5, 0), (3, 0), (3, -5), (0, -5)]) \
        is not None
    # a long traced outline with a small loop at its end
    p = Sector().polygon(600)
    loop = np.vstack([p, p[0] + [0.5, -0.5], p[0] + [0.5, 0.5]])
    assert crossing(p) is None and crossing(loop) is not None
    t0 = time.perf_counter()
    crossing(Sector().polygon(500))
    assert time.perf_counter() - t0 < 0.5  # 1 000 points: interactive


def test_polygon_problem_says_why_in_one_line():
    assert polygon_problem([(0, 0), (1, 0)]).startswith("an outline needs at least 3")
    assert "no area" in polygon_problem([(0, 0), (1, 1), (2, 2)])
    assert "crosses itself near x = 5.0, y = 5.0 mm" in polygon_problem(
        [(0, 0), (10, 10), (10, 0), (0, 10)])
    assert polygon_problem([(0, 0), (1, 0), (0, 1), (0, 0)]) is None  # the 1st point repeated
    assert deduplicated([(0, 0), (0, 0), (1, 0), (1, 1), (0, 0)]) == [(0, 0), (1, 0), (1, 1)]


def test_simplify_keeps_every_point_within_the_tolerance():
    s = Sector()
    dense = s.polygon(1000)
    thin = simplify(dense, 0.01)
    assert 50 < len(thin) < 400
    assert abs(area_mm2(thin) - area_mm2(dense.tolist())) / area_mm2(dense.tolist()) < 1e-3
    # every dropped point within the tolerance of the kept polyline
    from sarco_gui.analysis.csa import boundary_distances
    assert boundary_distances(dense, np.array(thin)).max() <= 0.01 + 1e-9
    assert simplify([(0, 0), (1, 0)], 0.1) == [(0, 0), (1, 0)]


def test_the_label_point_is_inside_even_a_curved_band():
    s = Sector(a0=-60, a1=60)  # its centroid is outside the band
    p = s.polygon(100)
    c = p.mean(axis=0)
    assert not s.inside(np.array([c[0]]), np.array([c[1]]))[0]
    x, y = interior_point(p)
    assert s.inside(np.array([x]), np.array([y]))[0]
    r = math.hypot(x - s.cx, y - s.cy)
    assert s.r_in + 2 < r < s.r_out - 2  # well inside, not on an edge
