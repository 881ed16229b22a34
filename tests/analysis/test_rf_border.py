"""The rectus femoris's deep border found in a panorama (sarco_gui/analysis/rf_border.py), on
a synthetic compounded panorama whose truth is known: speckle, the fascia and the deep
aponeurosis as bright bands, and a lens under the fascia whose border (its epimysium) is a
faint thin echo — or no border at all."""

from __future__ import annotations

import numpy as np
import pytest

from sarco_gui.analysis.csa import BIN_DEG, BoundaryCurve, boundary_distances, region_outline
from sarco_gui.analysis.rf_border import MIN_Z, rf_lower_curve
from tests.analysis.synthetic_panorama import polar_grid, speckle

PX = 0.15
CENTRE = (0.0, -60.0)
R_FASCIA = 75.0  # the fascia's lower edge, a circle about the centre
A0, A1 = -30.0, 30.0  # the swept angles (°)
LENS_C, LENS_HALF, LENS_MAX = -4.0, 14.0, 13.0  # the lens: centre and half-width (°), mm
VASTI = 9.0  # the vasti's thickness beside the lens (mm)


def _lens(a):
    u = (np.asarray(a, float) - LENS_C) / LENS_HALF
    return LENS_MAX * np.clip(1.0 - u * u, 0.0, None)


def _gap(a):  # fascia to deep aponeurosis: the lens or the vasti, a rounded maximum
    t = _lens(a)
    return 0.5 * (t + VASTI + np.sqrt((t - VASTI) ** 2 + 9.0))


def _rf_depth(a):  # the lens's bottom, blending onto the aponeurosis where it is thick
    t = _lens(a)
    h = np.clip(0.5 + (t - VASTI) / 6.0, 0.0, 1.0)
    h = h * h * (3.0 - 2.0 * h)
    return np.where(t > 0, t + (_gap(a) - t) * h, 0.0)


def _panorama(border: float, seed: int = 3):
    """(image, coverage, origin): ``border`` the epimysium's peak over the speckle's mean."""
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = -45.0, 45.0, -8.0, 20.0
    xs = np.arange(x0, x1, PX)
    ys = np.arange(y1, y0, -PX)
    X, Y, R, A = polar_grid(xs, ys, CENTRE)
    img = speckle(X.shape, rng, PX)
    # the fascia (1 mm above R_FASCIA) and the deep aponeurosis (1 mm below the gap)
    r_apo = R_FASCIA - _gap(A)
    img[(R > R_FASCIA) & (R < R_FASCIA + 1.0)] += 160.0
    img[(R < r_apo) & (R > r_apo - 1.0)] += 160.0
    # the epimysium: a thin echo (σ 0.15 mm) along the lens's bottom, where it is above the
    # aponeurosis
    d = R - (R_FASCIA - _rf_depth(A))
    free = (_lens(A) > 0) & (_rf_depth(A) < _gap(A) - 0.3)
    img += np.where(free, border * 40.0 * np.exp(-0.5 * (d / 0.15) ** 2), 0.0)
    cover = (A > A0) & (A < A1) & (R > 45.0)
    img = np.clip(np.where(cover, img, 0.0), 0, 255).astype(np.uint8)
    return img, cover, (float(xs[0]), float(ys[0]))


def _curves():
    a = np.arange(A0, A1 + 1e-9, BIN_DEG)
    up = BoundaryCurve(CENTRE, A0, np.full(len(a), R_FASCIA))
    low = BoundaryCurve(CENTRE, A0, R_FASCIA - _gap(a))
    truth_low = BoundaryCurve(CENTRE, A0, R_FASCIA - _rf_depth(a))
    return up, low, truth_low


@pytest.mark.parametrize("seed", [3, 11])
def test_a_lens_with_a_faint_border_is_outlined_within_half_a_millimetre(seed):
    img, cover, origin = _panorama(border=1.0, seed=seed)
    up, low, truth_low = _curves()
    details = {}
    rf = rf_lower_curve(img, cover, origin, PX, up, low, details=details)
    assert rf is not None, details
    out = region_outline("rectus femoris", up, rf)
    truth = region_outline("rectus femoris", up, truth_low, min_bins=2)
    whole = region_outline("rectus femoris", up, low)  # fascia → aponeurosis (csa 1.0)
    assert out is not None and truth is not None
    assert abs(whole.area_cm2 / truth.area_cm2 - 1) > 0.3  # what the band alone would give
    assert abs(out.area_cm2 / truth.area_cm2 - 1) < 0.05, (out.area_cm2, truth.area_cm2)
    assert np.median(boundary_distances(out.polygon_mm, truth.polygon_mm)) < 0.5


def test_a_band_of_muscle_with_no_border_is_not_outlined():
    img, cover, origin = _panorama(border=0.0)
    up, low, _ = _curves()
    details = {}
    assert rf_lower_curve(img, cover, origin, PX, up, low, details=details) is None
    assert details["first"]["median_z"] < MIN_Z or details["second"]["median_z"] < MIN_Z


def test_curves_of_other_bins_are_refused():
    img, cover, origin = _panorama(border=1.0)
    up, low, _ = _curves()
    with pytest.raises(ValueError):
        rf_lower_curve(img, cover, origin, PX, up, BoundaryCurve(CENTRE, A0, low.radius_mm[1:]))


def test_curves_shifted_by_a_bin_are_refused():
    """The same number of bins starting at another angle are not the same bins."""
    img, cover, origin = _panorama(border=1.0)
    up, low, _ = _curves()
    with pytest.raises(ValueError):
        rf_lower_curve(img, cover, origin, PX, up,
                       BoundaryCurve(CENTRE, A0 + 0.25, low.radius_mm))
