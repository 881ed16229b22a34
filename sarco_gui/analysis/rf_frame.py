"""The rectus femoris's own deep border in one of the scanner's frames (issue 12).

Between the fascia (its lower edge) and the deep aponeurosis (its upper edge) of a thigh
frame lie the rectus femoris and, beside it, the vasti. The rectus femoris is a lens: its
deep border (its epimysium, a thin, faint echo) runs obliquely from the fascia down to the
aponeurosis at its sides, and it lies on the aponeurosis where it is thickest. Its thickness
is measured there, from the fascia to the aponeurosis, between the borders; where no border
is seen, the frame shows no rectus femoris that can be told from the vasti, and its site is
"not found". The per-frame counterpart of :mod:`sarco_gui.analysis.rf_border` (the
panorama's):

1. **The band, straightened**: each column shifted so that its row 0 is the fascia's lower
   edge, down to the deep aponeurosis's upper edge (the lines found by
   :mod:`sarco_gui.analysis.layers`).
2. **A ridge map of steep lines**: the most negative eigenvalue of the Hessian (Gaussian
   derivatives at :data:`RIDGE_SIGMA_MM`, in mm on the frame's anisotropic pixels) where its
   eigenvector lies within :data:`MAX_ACROSS_DEG` of the rows — a bright thin line steeper
   than 90° − that from the rows (the fascia, the aponeuroses and the muscle's fibre texture
   run flatter) — as a robust z-score over the band.
3. **The two borders as minimal paths** (dynamic programming): from the fascia down to the
   aponeurosis, one row down per step and at most one column sideways, the one descending
   toward the higher columns (the lens on its right) and the one rising; the cost is low on
   ridges. A border counts when the median ridge z along it, away from its ends
   (:data:`END_MM`), is at least :data:`MIN_Z` over at least :data:`MIN_PATH_MM` of depth.

Where the site is measured from the borders: :func:`sarco_gui.analysis.layers.site_lines`
(``_rf_site``); the method and its accuracy: ``docs/measurement.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["END_MM", "MIN_PATH_MM", "MIN_Z", "FrameBorder", "rf_borders"]

RIDGE_SIGMA_MM = 0.3
"""The ridge filter's scale: the epimysium's echo is the pulse's length thick."""
MAX_ACROSS_DEG = 60.0
"""A border's normal lies within this of the rows: the border is steeper than 30°."""
END_MM = 1.0
"""The part of a border this close to the fascia or the aponeurosis is not evidence."""
MIN_Z = 9.5
"""A border's median ridge z along its path between the ends. (The ridge map is zero for the
flatter lines, so its median and MAD are small and the z large.) On the twin's thigh sweep
the epimysium scores 10.9 – 22 and the best path through muscle without a border 4.7 – 8.2;
on a synthetic band (tests/analysis/test_rf_frame.py) 29.9 and at most 8.4: the margin to the
speckle is narrow."""
MIN_PATH_MM = 2.0
"""… over at least this much of its depth."""


@dataclass(frozen=True)
class FrameBorder:
    """A border found: its row per image column (NaN where the path does not pass), whether
    it descends toward the higher columns (the lens lies on its right), the column where it
    reaches the aponeurosis, and its evidence."""

    rows: np.ndarray
    descending: bool
    bottom_column: int
    median_z: float
    evidence_mm: float


def _ridge_z(band: np.ndarray, inside: np.ndarray, spacing) -> np.ndarray:
    import cv2  # noqa: PLC0415

    ax, lat = spacing
    sy, sx = RIDGE_SIGMA_MM / ax, RIDGE_SIGMA_MM / lat
    fill = float(np.median(band[inside])) if inside.any() else 0.0
    g = cv2.GaussianBlur(np.ascontiguousarray(np.where(inside, band, fill), np.float32),
                         (0, 0), sigmaX=sx, sigmaY=sy, borderType=cv2.BORDER_REPLICATE)
    # second derivatives per mm² (one-sided at the band's edges: nothing wraps around)
    gy, gx = np.gradient(g, ax, lat)
    gyy = np.gradient(gy, ax, axis=0)
    gxx = np.gradient(gx, lat, axis=1)
    gxy = np.gradient(gx, ax, axis=0)
    half = 0.5 * (gxx + gyy)
    root = np.sqrt(0.25 * (gxx - gyy) ** 2 + gxy * gxy)
    lam = half - root  # the most negative eigenvalue: across a bright line
    # its eigenvector (vx, vy) ∝ (gxy, lam − gxx); the angle of the normal from the rows
    vx, vy = gxy, lam - gxx
    flat = np.abs(vx) < 1e-12
    vx = np.where(flat & (np.abs(vy) < 1e-12), 1.0, vx)
    across = np.degrees(np.arctan2(np.abs(vy), np.abs(vx)))
    ridge = np.where(across <= MAX_ACROSS_DEG, np.maximum(-lam, 0.0), 0.0) * RIDGE_SIGMA_MM ** 2
    v = ridge[inside][::3]  # (a third of the band's pixels is enough for its median)
    if v.size == 0:
        return np.zeros_like(ridge)
    med = float(np.median(v))
    mad = float(np.median(np.abs(v - med))) * 1.4826 or 1.0
    return np.where(inside, (ridge - med) / mad, 0.0)


def _best_paths(z: np.ndarray, inside: np.ndarray, bottom: np.ndarray):
    """The cheapest path from row 0 to a column's ``bottom`` row, one row down per step and
    one column sideways or none, descending (toward +columns) and rising (toward −columns):
    for each, (rows, cols) of its nodes, or None. Both by one pass of dynamic programming."""
    n_rows, n_cols = z.shape
    cost = 1.0 / (1.0 + np.exp(np.clip(z - 1.0, -30, 30))) + 0.02
    cost = np.where(inside, cost, np.inf)
    cum = np.empty((2, n_rows, n_cols))
    came = np.zeros((2, n_rows, n_cols), bool)  # True: from the column beside
    cum[:, 0] = cost[0]
    side = np.full((2, n_cols), np.inf)
    best = np.empty((2, n_cols))
    for r in range(1, n_rows):
        prev = cum[:, r - 1]
        side[0, 1:] = prev[0, :-1]  # descending: from c − 1
        side[1, :-1] = prev[1, 1:]  # rising: from c + 1
        np.less(side, prev, out=came[:, r])
        np.minimum(side, prev, out=best)
        np.add(cost[r], best, out=cum[:, r])
    cols = np.flatnonzero((bottom > 0) & (bottom < n_rows))
    if cols.size == 0:
        return None, None
    out = []
    for k, step in ((0, +1), (1, -1)):
        ends = cum[k, bottom[cols], cols] / (bottom[cols] + 1)
        if not np.isfinite(ends).any():
            out.append(None)
            continue
        c = int(cols[int(np.argmin(ends))])
        r = int(bottom[c])
        cs = np.empty(r + 1, np.intp)
        cs[r] = c
        cc = c
        for rr in range(r, 0, -1):
            if came[k, rr, cc]:
                cc -= step
            cs[rr - 1] = cc
        out.append((np.arange(r + 1), cs))
    return out[0], out[1]


def rf_borders(img: np.ndarray, fascia: np.ndarray, deep: np.ndarray, spacing
               ) -> list[FrameBorder]:
    """The rectus femoris's borders seen in ``img`` (grey, rows × columns) between
    ``fascia`` (the fascia's lower edge, row per column, NaN where unseen) and ``deep`` (the
    deep aponeurosis's upper edge); ``spacing`` (axial, lateral) mm per pixel. Empty when
    none is seen."""
    H, W = img.shape
    ax, lat = float(spacing[0]), float(spacing[1])
    f = np.asarray(fascia, float)
    d = np.asarray(deep, float)
    seen_f = np.flatnonzero(np.isfinite(f))
    both = np.isfinite(f) & np.isfinite(d) & (d > f)
    if seen_f.size < W // 4 or both.sum() < 8:
        return []
    cols = np.arange(W)
    f_full = np.interp(cols, seen_f, f[seen_f])  # the fascia carried on beyond its ends
    gap = np.where(both, d - f_full, np.nan)
    n_rows = int(math.ceil(float(np.nanmax(gap)))) + 1
    top = np.rint(f_full).astype(np.intp)
    rr = top[None, :] + np.arange(n_rows)[:, None]
    band = img[np.clip(rr, 0, H - 1), cols[None, :]].astype(np.float32)
    bottom = np.where(both, np.floor(np.nan_to_num(gap)), -1).astype(np.intp)
    # the band's depth where the aponeurosis is not seen: as deep as it is where it is
    limit = np.where(both, bottom, int(np.nanmax(gap)))
    inside = (np.arange(n_rows)[:, None] <= limit[None, :]) & (rr < H)
    z = _ridge_z(band, inside, (ax, lat))
    out = []
    end_rows = END_MM / ax
    for step, p in zip((+1, -1), _best_paths(z, inside, bottom), strict=True):
        if p is None:
            continue
        rows, cs = p
        mid = (rows >= end_rows) & (rows <= bottom[cs[-1]] - end_rows)
        if not mid.any():
            continue
        mz = float(np.median(z[rows[mid], cs[mid]]))
        ev = float(mid.sum() * ax)
        if mz < MIN_Z or ev < MIN_PATH_MM:
            continue
        line = np.full(W, np.nan)
        np.fmax.at(line, cs, (rows + top[cs]).astype(float))  # a column's deepest node
        out.append(FrameBorder(line, step > 0, int(cs[-1]), mz, ev))
    return out

