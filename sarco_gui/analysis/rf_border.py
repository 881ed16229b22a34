"""The rectus femoris's own deep border in a compounded panorama (issue 13).

Between the fascia (the superficial aponeurosis's lower edge) and the deep aponeurosis (its
upper edge) lie the rectus femoris and, beside it, the vasti; the rectus femoris is a lens
whose deep border lies on the deep aponeurosis where it is thick and rises to the fascia at
its ends, where the vasti take its place. That border (the rectus femoris's epimysium) is a
thin echo running obliquely through the muscle band. It is found here in the compounded
panorama, in the band between the two curves:

1. **The band, straightened**: the panorama resampled (bilinear, ``scipy.ndimage.
   map_coordinates``) along the rays from the curves' centre, one column per angular bin
   (:data:`sarco_gui.analysis.csa.BIN_DEG`, split into :data:`SUB` sub-columns so a pixel is
   about as wide as it is deep) and one row every :data:`DU_MM` below the fascia, down to the
   deep aponeurosis.
2. **A ridge map**: bright thin structures of 0.2 – 0.4 mm (``skimage.filters.sato``), as a
   robust z-score over the band (its median and MAD).
3. **The two borders as minimal paths** (``skimage.graph.MCP``) from the fascia to
   the deep aponeurosis through a cost that is low on ridges: the one at the lower angles
   descending as the angle grows, the other rising (medial and lateral on the twin's thigh,
   where the angle grows laterally; which is which depends on the leg and the view); each
   step goes one row down and at most :data:`MAX_SIDEWAYS` sub-columns sideways, so a path
   is an oblique line, not a septum or the central aponeurosis running along the band.
4. **Found, or not**: a border counts only if its ridge evidence along the path, away from
   the fascia and the aponeurosis (:data:`END_MM`), is strong (median z ≥ :data:`MIN_Z`) over
   at least :data:`MIN_PATH_MM`, and the two borders enclose a region (the first border's
   top at a lower angle than the second's). Otherwise there is no outline: a band of muscle with no
   border seen in it is not guessed into a lens.

The region's lower boundary is then, per angle, the shallower of the two borders (each
continued by the deep aponeurosis past its lower end and by the fascia past its upper one):
where the lens lies on the aponeurosis, the aponeurosis; beside it, its border; beyond its
ends, the fascia (no area).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import map_coordinates

from sarco_gui.analysis.csa import BIN_DEG, BoundaryCurve

__all__ = ["DU_MM", "END_MM", "MIN_PATH_MM", "MIN_Z", "BorderPath", "rf_lower_curve"]

DU_MM = 0.15
"""The straightened band's row step (mm below the fascia): the panorama's pixel."""
SUB = 2
"""Sub-columns per angular bin: 0.125° is 0.15 mm of arc at a 70 mm radius."""
RIDGE_SIGMAS_MM = (0.2, 0.3, 0.4)
"""The ridge filter's scales: a border echo is the pulse's length thick (~0.3 – 0.5 mm)."""
MAX_SIDEWAYS = 1
"""A border's step: one row (0.15 mm) down and at most this many sub-columns (0.15 mm)
sideways: from straight down to 45° from the band's direction. A path let further sideways
chases the speckle's own short ridges; the rectus femoris's borders are steeper than 45° until they
flatten onto the aponeurosis (where the path cuts the corner a little)."""
END_MM = 1.0
"""The part of a border this close to the fascia or the aponeurosis is not evidence (their
own echoes' ridge spills over it)."""
MIN_Z = 2.0
"""A border's median ridge z-score along its path between the ends. The best path through
muscle with no border in it (speckle, septa, the central aponeurosis crossed) scores 1.0 –
1.6 (the twin's thigh without an epimysium, 1.04 and 1.54; synthetic panoramas 1.1 – 1.5);
an epimysium scores 2.2 – 3.2 (the twin's, 2.23 at the lower angles (medial) and 3.16 at the
higher; a synthetic faint border as bright as the speckle's mean, ~3)."""
MIN_PATH_MM = 2.0
"""… over at least this much of its depth."""


@dataclass(frozen=True)
class BorderPath:
    """A border found: per band sub-column, its depth below the fascia (mm; NaN where the
    path does not pass), and its evidence."""

    depth_mm: np.ndarray
    median_z: float
    evidence_mm: float


def _straighten(image, coverage, origin_mm, pixel_mm, centre, angles_deg, r_top, n_rows):
    a = np.radians(angles_deg)[None, :]
    r = r_top[None, :] - DU_MM * np.arange(n_rows)[:, None]
    x = centre[0] + r * np.sin(a)
    y = centre[1] + r * np.cos(a)
    col = (x - origin_mm[0]) / pixel_mm
    row = (origin_mm[1] - y) / pixel_mm
    img = map_coordinates(np.asarray(image, np.float32), [row, col], order=1, cval=np.nan)
    cov = map_coordinates(np.asarray(coverage, np.float32), [row, col], order=0, cval=0.0)
    return img, cov > 0.5


def _ridge_z(band: np.ndarray, valid: np.ndarray) -> np.ndarray:
    from skimage.filters import sato  # noqa: PLC0415

    fill = float(np.median(band[valid])) if valid.any() else 0.0
    img = np.where(valid, band, fill)
    ridge = sato(img, sigmas=[s / DU_MM for s in RIDGE_SIGMAS_MM], black_ridges=False,
                 mode="reflect")
    v = ridge[valid]
    med = float(np.median(v))
    mad = float(np.median(np.abs(v - med))) * 1.4826 or 1.0
    return np.where(valid, (ridge - med) / mad, 0.0)


def _best_border(z: np.ndarray, inside: np.ndarray, bottom_row: np.ndarray,
                 descending: bool) -> BorderPath | None:
    """The cheapest path from the band's top row to its bottom (``bottom_row`` per column),
    moving one row down per step and sideways toward +columns (``descending``) or −columns."""
    from skimage.graph import MCP  # noqa: PLC0415

    n_rows, n_cols = z.shape
    cost = 1.0 / (1.0 + np.exp(np.clip(z - 1.0, -30, 30)))  # ~1 in speckle, → 0 on a ridge
    cost = np.where(inside, cost + 0.02, np.inf)
    step = 1 if descending else -1
    offsets = [(1, step * k) for k in range(MAX_SIDEWAYS + 1)]
    starts = [(0, c) for c in range(n_cols) if inside[0, c]]
    ends = [(int(b), c) for c, b in enumerate(bottom_row) if b > 0 and inside[int(b), c]]
    if not starts or not ends:
        return None
    mcp = MCP(cost, offsets=np.array(offsets))
    cum, _ = mcp.find_costs(starts, ends, find_all_ends=True)
    # every path to an end has one node per row: the cheapest on average
    ends_cost = np.array([cum[e] / (e[0] + 1) for e in ends])
    if not np.isfinite(ends_cost).any():
        return None
    end = ends[int(np.argmin(ends_cost))]
    path = np.array(mcp.traceback(end))
    rows, cols = path[:, 0], path[:, 1]
    depth = np.full(n_cols, np.nan)
    for r, c in zip(rows, cols, strict=True):  # a column's deepest point of the path
        depth[c] = r * DU_MM if not np.isfinite(depth[c]) else max(depth[c], r * DU_MM)
    u = rows * DU_MM
    gap = bottom_row[cols] * DU_MM
    mid = (u >= END_MM) & (u <= gap - END_MM)
    if not mid.any():
        return None
    zz = z[rows[mid], cols[mid]]
    return BorderPath(depth, float(np.median(zz)), float(mid.sum() * DU_MM))


def rf_lower_curve(image: np.ndarray, coverage: np.ndarray, origin_mm, pixel_mm: float,
                   upper: BoundaryCurve, lower: BoundaryCurve,
                   details: dict | None = None) -> BoundaryCurve | None:
    """The rectus femoris's lower boundary as a curve of ``upper``'s bins (see the module):
    ``upper`` the fascia's lower edge, ``lower`` the deep aponeurosis's upper edge (the same
    bins and centre, :func:`sarco_gui.analysis.csa.curve_from_points`); the panorama's image,
    coverage and grid. None when its borders are not seen. ``details``, if given, receives
    the borders' evidence."""
    ru, rl = np.asarray(upper.radius_mm, float), np.asarray(lower.radius_mm, float)
    if len(ru) != len(rl) or upper.centre != lower.centre:
        raise ValueError("the two curves must share their bins and centre")
    ok = np.isfinite(ru) & np.isfinite(rl) & (ru > rl)
    if ok.sum() < 8:
        return None
    k0, k1 = int(np.flatnonzero(ok)[0]), int(np.flatnonzero(ok)[-1])
    ks = np.arange(k0, k1 + 1)
    good = ok[ks]  # the band between: the curves interpolated over the bins they missed
    ru_f = np.interp(ks, ks[good], ru[ks][good])
    rl_f = np.interp(ks, ks[good], rl[ks][good])
    # sub-columns: SUB per bin, centred on it
    sub = (np.arange(len(ks) * SUB) - (SUB - 1) / 2) / SUB
    a_sub = upper.angles_deg[k0] + BIN_DEG * sub
    kk = np.arange(len(ks))
    top = np.interp(sub, kk, ru_f)
    gap = np.interp(sub, kk, ru_f - rl_f)
    n_rows = int(math.ceil(float(gap.max()) / DU_MM)) + 1
    band, cov = _straighten(image, coverage, origin_mm, pixel_mm, upper.centre, a_sub, top,
                            n_rows)
    bottom_row = np.floor(gap / DU_MM).astype(int)
    inside = cov & (np.arange(n_rows)[:, None] <= bottom_row[None, :])
    z = _ridge_z(band, inside)
    first = _best_border(z, inside, bottom_row, descending=True)  # at the lower angles
    second = _best_border(z, inside, bottom_row, descending=False)
    if details is not None:
        details.update({name: None if b is None else {"median_z": round(b.median_z, 2),
                                                      "evidence_mm": round(b.evidence_mm, 2)}
                        for name, b in (("first", first), ("second", second))})
    seen = [b is not None and b.median_z >= MIN_Z and b.evidence_mm >= MIN_PATH_MM
            for b in (first, second)]
    if not all(seen):
        return None
    n_sub = len(sub)
    cols = np.arange(n_sub)

    def continued(b: BorderPath, descending: bool) -> np.ndarray:
        d = b.depth_mm.copy()
        on = np.flatnonzero(np.isfinite(d))
        first, last = int(on[0]), int(on[-1])
        fill = np.interp(cols, on, d[on])
        if descending:  # fascia before it, aponeurosis after
            fill[cols < first] = 0.0
            fill[cols > last] = gap[cols > last]
        else:
            fill[cols < first] = gap[cols < first]
            fill[cols > last] = 0.0
        return np.minimum(fill, gap)

    d1, d2 = continued(first, True), continued(second, False)
    top_1 = int(np.flatnonzero(np.isfinite(first.depth_mm))[0])
    top_2 = int(np.flatnonzero(np.isfinite(second.depth_mm))[-1])
    if top_1 >= top_2:
        return None
    depth = np.minimum(d1, d2)
    # back to the bins: each bin the mean of its sub-columns
    depth_bins = depth.reshape(len(ks), SUB).mean(axis=1)
    radius = np.full(len(ru), np.nan)
    radius[ks] = ru_f - depth_bins
    return BoundaryCurve(upper.centre, upper.angle0_deg, radius)
