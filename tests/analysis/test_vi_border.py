"""The vastus intermedius's side borders found in a panorama (sarco_gui/analysis/rf_border.py,
``vi_curves``), on a synthetic compounded panorama whose truth is known: speckle, the deep
aponeurosis as a bright band, the femur (its bright top, its shadow) traced only where its
surface is not steep, and beside it the septa, faint lines nearly along the beam, rising
from the bone's widest points to the aponeurosis 3 mm outside them — or no septa at all."""

from __future__ import annotations

import numpy as np
import pytest

from sarco_gui.analysis.csa import BIN_DEG, BoundaryCurve, region_outline
from sarco_gui.analysis.rf_border import MIN_Z, vi_curves
from tests.analysis.synthetic_panorama import polar_grid, speckle

PX = 0.15
CENTRE = (0.0, -60.0)
R_APO = 60.0  # the deep aponeurosis's lower edge, a circle about the centre
BONE = (0.0, -26.0, 13.0)  # the femur: 34 mm above the centre, r 13 mm
BEYOND = 3.0  # each septum meets the aponeurosis this far outside the bone's widest point
TRACED_DEG = 19.0  # the bone's trace reaches this far from the axis (its sides are missed)
A0, A1 = -35.0, 35.0


def _septum_top_y() -> float:
    return CENTRE[1] + float(np.sqrt(R_APO ** 2 - (BONE[2] + BEYOND) ** 2))


def _septum_x(y):
    """The septum's distance from the axis at height y (from the bone's side up)."""
    y_top = _septum_top_y()
    return BONE[2] + BEYOND * (np.asarray(y, float) - BONE[1]) / (y_top - BONE[1])


def _panorama(septum: float, seed: int = 5):
    rng = np.random.default_rng(seed)
    xs = np.arange(-35.0, 35.0, PX)
    ys = np.arange(8.0, -48.0, -PX)
    X, Y, R, A = polar_grid(xs, ys, CENTRE)
    img = speckle(X.shape, rng, PX)
    img[(R > R_APO) & (R < R_APO + 1.0)] += 160.0
    bx, by, br = BONE
    rb = np.hypot(X - bx, Y - by)
    img[(rb <= br) & (rb > br - 1.0) & (Y > by - 6.0)] += 160.0
    img[(rb <= br - 1.0)] *= 0.1  # the bone's shadow
    # each septum: a faint line ~1 mm wide (the beam's width), from the bone's side up
    for side in (-1.0, 1.0):
        d = side * X - _septum_x(Y)
        along = (Y > by) & (Y < _septum_top_y())
        img += np.where(along, septum * 40.0 * np.exp(-0.5 * (d / 0.45) ** 2), 0.0)
    cover = (A > A0) & (A < A1) & (R > 25.0)
    img = np.clip(np.where(cover, img, 0.0), 0, 255).astype(np.uint8)
    return img, cover, (float(xs[0]), float(ys[0]))


def _curves():
    a = np.arange(A0, A1 + 1e-9, BIN_DEG)
    up = BoundaryCurve(CENTRE, A0, np.full(len(a), R_APO))
    u = np.stack([np.sin(np.radians(a)), np.cos(np.radians(a))], axis=1)
    c = np.array(BONE[:2]) - np.array(CENTRE)
    b = u @ c
    disc = b * b - (c @ c - BONE[2] ** 2)
    r_bone = np.where((disc > 0) & (np.abs(a) <= TRACED_DEG), b + np.sqrt(np.abs(disc)), np.nan)
    return up, BoundaryCurve(CENTRE, A0, r_bone)


def _truth_area_cm2() -> float:
    h = 0.05
    xs = np.arange(-25.0, 25.0, h)
    ys = np.arange(BONE[1], 5.0, h)
    X, Y = np.meshgrid(xs, ys)
    inside = ((np.hypot(X - CENTRE[0], Y - CENTRE[1]) < R_APO)
              & (np.hypot(X - BONE[0], Y - BONE[1]) > BONE[2]) & (np.abs(X) < _septum_x(Y)))
    return float(inside.sum()) * h * h / 100.0


@pytest.mark.parametrize("seed", [5, 13])
def test_the_vi_is_closed_by_its_septa_not_by_the_radial_lines(seed):
    img, cover, origin = _panorama(septum=1.0, seed=seed)
    up, bone = _curves()
    details = {}
    curves = vi_curves(img, cover, origin, PX, up, bone, details=details)
    assert curves is not None
    assert details["first"]["used"] and details["second"]["used"], details
    out = region_outline("vastus intermedius", *curves)
    radial = region_outline("vastus intermedius", up, bone)  # csa 1.1: the radial closure
    truth = _truth_area_cm2()
    assert radial.area_cm2 / truth - 1 > 0.05  # the radial lines lean out more than the septa
    assert abs(out.area_cm2 / truth - 1) < 0.03, (out.area_cm2, truth)
    # its ends follow the septa: the outline's points beside the bone lie on them
    p = out.polygon_mm
    side = (p[:, 1] > BONE[1] + 2.0) & (p[:, 1] < _septum_top_y() - 2.0) & (
        np.abs(p[:, 0]) > 0.5 * BONE[2]) & (np.hypot(p[:, 0] - BONE[0], p[:, 1] - BONE[1])
                                            > BONE[2] + 1.0)
    assert side.sum() > 20
    assert np.median(np.abs(np.abs(p[side, 0]) - _septum_x(p[side, 1]))) < 0.3


@pytest.mark.parametrize("seed", [1, 2, 5, 13])
def test_without_septa_the_radial_closure_stays(seed):
    """Speckle smoothed along the rays has its own streaks (their best paths reach z > MIN_Z
    here); none of them is taken for a septum."""
    img, cover, origin = _panorama(septum=0.0, seed=seed)
    up, bone = _curves()
    details = {}
    top, bottom = vi_curves(img, cover, origin, PX, up, bone, details=details)
    assert max(details[n]["median_z"] for n in ("first", "second")) > MIN_Z
    for name in ("first", "second"):
        assert not details[name]["used"], details
    out = region_outline("vastus intermedius", top, bottom)
    radial = region_outline("vastus intermedius", up, bone)
    assert out.area_cm2 == pytest.approx(radial.area_cm2, rel=1e-9)
