import numpy as np
import pytest
import scipy.linalg

from sarco_gui.core import circles
from sarco_gui.core.fitting import as_xy, fit_arcs, fit_circle
from sarco_gui.errors import FitError
from tests.synthetic import arc_points, paper_table1

# Gander, Golub & Strebel (1994), "Least-squares fitting of circles and ellipses", BIT 34:558.
GGS = np.array([[1, 7], [2, 6], [5, 8], [7, 7], [9, 5], [3, 7]], float)
GGS_GEOMETRIC = (4.7398, 2.9835, 4.7142)  # their published geometric fit


def test_gander_golub_strebel_geometric_fit():
    fit = fit_circle(GGS, method="geometric")
    np.testing.assert_allclose((fit.cx, fit.cy, fit.r), GGS_GEOMETRIC, atol=6e-5)
    assert fit.converged and fit.n_points == 6


def _pratt_reference(P):
    """Pratt by the textbook route, independent of ours: scipy's generalised eigensolver on the
    raw (uncentred, unscaled) moment matrix."""
    x, y = P[:, 0], P[:, 1]
    Z = np.column_stack([x * x + y * y, x, y, np.ones_like(x)])
    M = Z.T @ Z
    N = np.array([[0, 0, 0, -2], [0, 1, 0, 0], [0, 0, 1, 0], [-2, 0, 0, 0]], float)
    w, V = scipy.linalg.eig(M, N)
    w, V = w.real, V.real
    q = np.einsum("ij,ik,kj->j", V, N, V)
    j = np.flatnonzero(q > 0)[np.argmin(w[q > 0])]
    a, b, c, d = V[:, j]
    return -b / (2 * a), -c / (2 * a), np.sqrt(b * b + c * c - 4 * a * d) / (2 * abs(a))


def test_pratt_matches_the_textbook_eigenproblem():
    np.testing.assert_allclose(
        [fit_circle(GGS, "pratt").cx, fit_circle(GGS, "pratt").cy, fit_circle(GGS, "pratt").r],
        _pratt_reference(GGS), rtol=1e-9)
    pts, _ = arc_points(500, 10, -20, 70, -60, 45, sigma=2.0)
    f = fit_circle(pts, "pratt")
    np.testing.assert_allclose([f.cx, f.cy, f.r], _pratt_reference(pts), rtol=1e-8)


def test_pratt_newton_and_eigen_paths_agree():
    rng = np.random.default_rng(3)
    for _ in range(50):
        span = rng.uniform(20, 360)
        pts, _ = arc_points(int(rng.integers(5, 400)), *rng.normal(0, 50, 2),
                            rng.uniform(5, 200), 0, span, sigma=rng.uniform(0, 3), rng=rng)
        m = circles.centred_moments(as_xy(pts))
        newton = circles._pratt_newton(m)
        assert newton is not None
        np.testing.assert_allclose(newton, circles._pratt_eig(m), rtol=1e-7, atol=1e-7)


def test_geometric_fit_is_the_least_squares_optimum():
    from scipy.optimize import least_squares

    pts, _ = arc_points(1164, 17.8, -6.2, 65.5, -100, 100, sigma=1.5)
    fit = fit_circle(pts)
    ref = least_squares(lambda p: np.hypot(pts[:, 0] - p[0], pts[:, 1] - p[1]) - p[2],
                        [0, 0, 50], xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    np.testing.assert_allclose([fit.cx, fit.cy, fit.r], ref, atol=1e-6)


def test_error_measures_follow_the_paper_definitions():
    pts, _ = arc_points(1164, 17.8, -6.2, 65.5, -100, 100, band=3.5)
    fit = fit_circle(pts)
    d = np.hypot(pts[:, 0] - fit.cx, pts[:, 1] - fit.cy) - fit.r
    assert fit.total_error_mm == pytest.approx(np.sqrt(np.sum(d**2)))  # Eq. 1
    assert fit.rms_mm == pytest.approx(np.sqrt(np.mean(d**2)))  # Eq. 2 as written
    assert fit.paper_average_error_mm == pytest.approx(fit.total_error_mm / 1164)  # as printed
    assert fit.max_error_mm == pytest.approx(np.abs(d).max())
    # a ±3.5 mm uniform band: RMS ≈ 3.5/√3 — the paper's "≈ 2.35 mm" scale, not its 0.069
    assert 1.9 < fit.rms_mm < 2.2 and fit.paper_average_error_mm < 0.07


def test_standard_errors_match_monte_carlo_spread():
    rng = np.random.default_rng(11)
    est, ses = [], []
    for _ in range(300):
        pts, _ = arc_points(300, 0, 0, 60, -70, 70, sigma=1.0, rng=rng)
        f = fit_circle(pts)
        est.append((f.cx, f.cy, f.r))
        ses.append((f.se_cx, f.se_cy, f.se_r))
    ratio = np.std(est, axis=0) / np.mean(ses, axis=0)
    assert np.all((ratio > 0.85) & (ratio < 1.15)), ratio


def test_table1_geometry_robust_arcs_find_the_12_outliers():
    pts, outlier_rows, (cx, cy, r) = paper_table1()
    res = fit_arcs(pts, n_arcs=2, robust=True)
    np.testing.assert_array_equal(res.outliers, outlier_rows)
    assert res.n_points == 1164 and res.n_fitted == 1152
    for a in res.arcs:
        assert abs(a.cx - cx) < 4 * a.circle.se_cx and abs(a.cy - cy) < 4 * a.circle.se_cy
        assert abs(a.r - r) < 4 * a.circle.se_r
    assert abs(res.algebraic.r - r) < 0.5
    assert res.paper_average_error_mm == pytest.approx(res.total_error_mm / 1152)
    # without --robust the outliers stay in (as in the paper) and pull the error up
    plain = fit_arcs(pts, n_arcs=2)
    assert plain.outliers.size == 0 and plain.n_fitted == 1164
    assert plain.max_error_mm > 10 and res.max_error_mm < 4.5


def test_table3_bean_curd_geometry_recovered_within_noise():
    cx, cy, r = 16.932, -33.350, 67.464
    pts, _ = arc_points(985, cx, cy, r, -95, 85, band=3.5, rng=np.random.default_rng(8))
    res = fit_arcs(pts, n_arcs=2)
    assert [a.n_points for a in res.arcs] == [493, 492]
    for a in res.arcs:
        assert abs(a.r - r) < 4 * a.circle.se_r
        assert np.hypot(a.cx - cx, a.cy - cy) < 4 * np.hypot(a.circle.se_cx, a.circle.se_cy)
    assert abs(res.algebraic.cx - cx) < 0.5 and abs(res.algebraic.r - r) < 0.5


def test_arcs_are_ordered_by_theta_and_split_evenly():
    pts, _ = arc_points(800, 5, -30, 70, -40, 30)
    res = fit_arcs(pts, n_arcs=4)
    starts = [a.start_deg for a in res.arcs]
    assert starts == sorted(starts)
    assert res.arcs[0].start_deg == pytest.approx(-40, abs=0.5)
    assert res.arcs[-1].end_deg == pytest.approx(30, abs=0.5)
    pairs = zip(res.arcs, res.arcs[1:], strict=False)
    assert all(a.end_deg <= b.start_deg + 1e-9 for a, b in pairs)
    assert sorted(np.concatenate([a.indices for a in res.arcs]).tolist()) == list(range(800))


def test_arc_across_the_bottom_does_not_wrap():
    pts, _ = arc_points(300, 0, 0, 50, 150, 210)  # straddles ±180°
    (arc,) = fit_arcs(pts, n_arcs=1).arcs
    assert arc.start_deg == pytest.approx(150, abs=0.5)
    assert arc.end_deg == pytest.approx(210, abs=0.5)


def test_elliptical_outline_needs_piecewise_arcs():
    t = np.linspace(-1.5, 1.5, 1000)
    pts = np.column_stack([80 * np.sin(t), 60 * np.cos(t)])  # thigh-like ellipse
    one = fit_arcs(pts, n_arcs=1)
    four = fit_arcs(pts, n_arcs=4)
    assert four.rms_error_mm < one.rms_error_mm / 3


def test_paper_steepest_descent_reference():
    pts, _ = arc_points(1164, 17.8, -6.2, 65.5, -100, 100, sigma=1.5)
    geo = fit_circle(pts)
    ref = fit_circle(pts, "paper")  # mean gradient: converges slowly towards the optimum
    assert ref.method == "paper" and ref.iterations == 500
    assert abs(ref.r - geo.r) < 0.01 and np.hypot(ref.cx - geo.cx, ref.cy - geo.cy) < 0.01
    with pytest.raises(FitError, match="diverged"):
        fit_circle(pts, "paper", paper_gradient="sum")  # the printed step, summed: diverges


def test_fit_arcs_method_choice_and_bad_arguments():
    pts, _ = arc_points(100, 0, 0, 50, -60, 60, sigma=0.5)
    assert fit_arcs(pts, method="pratt").arcs[0].circle.method == "pratt"
    with pytest.raises(FitError, match="too few"):
        fit_arcs(pts[:8], n_arcs=3)
    with pytest.raises(FitError, match="whole number"):
        fit_arcs(pts, n_arcs=0)
    with pytest.raises(FitError, match="unknown method"):
        fit_circle(pts, method="ransac")


def test_json_dict_has_the_documented_keys():
    pts, _ = arc_points(200, 0, 0, 50, -60, 60, sigma=0.5)
    d = fit_arcs(pts, robust=True).to_dict()
    assert set(d) == {"n_points", "method", "algebraic", "arcs", "rms_error_mm",
                      "total_error_mm", "paper_average_error_mm", "max_error_mm", "outliers"}
    assert set(d["algebraic"]) == {"cx", "cy", "r"}
    assert {"cx", "cy", "r", "start_deg", "end_deg", "n_points"} <= set(d["arcs"][0])
