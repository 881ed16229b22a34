"""Cross-sectional areas (CSA): outlines of the layers in the scan plane, and their areas.

The automatic outline of a region (fat, rectus femoris, vastus intermedius, a phantom's
block) comes from the frames, not from the compounded panorama: each analysed frame's
boundaries (:func:`sarco_gui.analysis.layers.analyse`, the inner edges its thickness sites
use) are placed in the plane by the frame's ``ImageToReference``, exactly where the panorama
puts that frame's pixels. Every boundary is then a curve about a centre inside the section
(the fitted skin circle's): its points are binned by angle (:data:`BIN_DEG`) and each bin
takes the median radius of the frames that saw the boundary there — a robust mean over the
dozens of frames that overlap at each angle. A bin counts as seen when at least half of the
analysed frames whose image covers it found the boundary there (:data:`MIN_SEEN`): a line one
frame made up does not become an outline, and a region ends where its lines end (the block's
end). A region is the longest run of bins where both its upper and its lower boundary are
seen, its outline the upper curve out and the lower one back, its area the polygon's
(shoelace).

Numpy only; the polygon tools (:func:`polygon_area`, :func:`boundary_distances`) serve the
clinician's outlines too.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter

__all__ = ["BIN_DEG", "MIN_SEEN", "REGIONS", "BoundaryCurve", "RegionOutline",
           "boundary_distances", "curve_from_points", "frame_edges", "outline_regions",
           "polygon_area", "region_outline"]

BIN_DEG = 0.25
"""Angular bin of a boundary curve: 0.26 mm of arc at the 60 mm radius of a thigh's skin."""
MIN_SEEN = 0.5
"""A bin is part of a boundary when at least this fraction of the frames covering it saw it."""
MIN_FRAMES = 3  # … and at least this many frames did
SMOOTH_BINS = 5  # a running median over this many bins takes out single-bin spikes

REGIONS = {
    "thigh": (("subcutaneous fat", "skin", "superficial aponeurosis"),
              ("rectus femoris", "superficial aponeurosis", "deep aponeurosis"),
              ("vastus intermedius", "deep aponeurosis", "bone")),
    "bean-curd": (("bean curd", "superficial aponeurosis", "deep aponeurosis"),),
}
"""Each subject's regions: (name, upper line kind, lower line kind), the upper line's lower
(inner) edge to the lower line's upper edge, as the thickness sites measure them."""


def polygon_area(poly) -> float:
    """Area (mm² for mm points) of a simple closed polygon (N, 2); the first point is not
    repeated (a repeated one adds nothing)."""
    p = np.asarray(poly, dtype=float).reshape(-1, 2)
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


def _angles(xy: np.ndarray, centre) -> tuple[np.ndarray, np.ndarray]:
    d = np.asarray(xy, dtype=float) - np.asarray(centre, dtype=float)
    return np.degrees(np.arctan2(d[:, 0], d[:, 1])), np.hypot(d[:, 0], d[:, 1])


@dataclass(frozen=True)
class BoundaryCurve:
    """A boundary as radius per angular bin about ``centre`` (NaN where not seen)."""

    centre: tuple[float, float]
    angle0_deg: float  # the first bin's centre
    radius_mm: np.ndarray

    @property
    def angles_deg(self) -> np.ndarray:
        return self.angle0_deg + BIN_DEG * np.arange(len(self.radius_mm))

    def points(self, mask=None) -> np.ndarray:
        a = np.radians(self.angles_deg)
        r = self.radius_mm
        keep = np.isfinite(r) if mask is None else (np.isfinite(r) & mask)
        return np.stack([self.centre[0] + r[keep] * np.sin(a[keep]),
                         self.centre[1] + r[keep] * np.cos(a[keep])], axis=1)


def _bin(a_deg: np.ndarray, a0: float) -> np.ndarray:
    return np.floor((a_deg - a0) / BIN_DEG + 0.5).astype(np.int64)


def frame_edges(edge_points: Sequence[np.ndarray], centre) -> np.ndarray:
    """A frame's image edges for :func:`curve_from_points`: ``edge_points`` are its first and
    last columns' A-lines as (K, 2) plane points from the top row down; returns (2, 2, K):
    per edge, the radius (rising) and the angle about ``centre`` of each point."""
    out = []
    for pts in edge_points:
        a, r = _angles(np.asarray(pts, dtype=float), centre)
        order = np.argsort(r)
        out.append(np.stack([r[order], a[order]]))
    return np.asarray(out)


def _span_at(edges: np.ndarray, rho: float) -> tuple[float, float]:
    """The angles a frame's image spans on the circle of radius ``rho``."""
    a = [float(np.interp(rho, e[0], e[1])) for e in edges]
    return min(a), max(a)


def curve_from_points(per_frame: Sequence[np.ndarray], edges: Sequence[np.ndarray],
                      centre, angle_range: tuple[float, float]) -> BoundaryCurve:
    """A boundary's curve from each analysed frame's points (a list of (N, 2) plane mm
    arrays, or (N, 3) with a weight per point; empty where the frame did not see it; each
    bin takes the weighted median) and its image's edges
    (:func:`frame_edges`: what it covers is taken at the boundary's own median radius; see
    the module for the rule)."""
    a_lo, a_hi = angle_range
    a0 = math.floor(a_lo / BIN_DEG) * BIN_DEG
    n = int(math.ceil((a_hi - a0) / BIN_DEG)) + 1
    cover = np.zeros(n, np.int64)
    seen = np.zeros(n, np.int64)
    bins_all, radii_all = [], []
    found = [np.asarray(p, dtype=float)[:, :2] for p in per_frame if len(p)]
    rho = float(np.median(_angles(np.concatenate(found), centre)[1])) if found else math.nan
    weights_all = []
    for pts, e in zip(per_frame, edges, strict=True):
        if math.isfinite(rho):
            lo, hi = _span_at(e, rho)
            b0 = max(0, int(_bin(np.array([lo]), a0)[0]))
            b1 = min(n - 1, int(_bin(np.array([hi]), a0)[0]))
            if b1 >= b0:
                cover[b0:b1 + 1] += 1
        if len(pts):
            pts = np.asarray(pts, dtype=float)
            a, r = _angles(pts[:, :2], centre)
            w = pts[:, 2] if pts.shape[1] > 2 else np.ones(len(pts))
            b = _bin(a, a0)
            ok = (b >= 0) & (b < n)
            seen[np.unique(b[ok])] += 1
            bins_all.append(b[ok])
            radii_all.append(r[ok])
            weights_all.append(w[ok])
    radius = np.full(n, np.nan)
    if bins_all:
        b = np.concatenate(bins_all)
        r = np.concatenate(radii_all)
        w = np.concatenate(weights_all)
        order = np.lexsort((r, b))
        b, r, w = b[order], r[order], w[order]
        starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
        ends = np.r_[starts[1:], len(b)]
        for s0, e0 in zip(starts, ends, strict=True):  # the weighted median of each bin
            cw = np.cumsum(w[s0:e0])
            radius[b[s0]] = r[s0 + int(np.searchsorted(cw, 0.5 * cw[-1]))]
    ok = (seen >= MIN_FRAMES) & (seen >= MIN_SEEN * np.maximum(cover, 1))
    radius[~ok] = np.nan
    if np.isfinite(radius).sum() >= SMOOTH_BINS:
        fin = np.isfinite(radius)
        filled = np.interp(np.arange(n), np.flatnonzero(fin), radius[fin])
        sm = median_filter(filled, size=SMOOTH_BINS, mode="nearest")
        radius = np.where(fin, sm, np.nan)
    return BoundaryCurve((float(centre[0]), float(centre[1])), a0, radius)


@dataclass(frozen=True)
class RegionOutline:
    name: str
    polygon_mm: np.ndarray  # (N, 2) closed polygon, first point not repeated
    area_cm2: float
    angle_range_deg: tuple[float, float]

    def as_dict(self) -> dict:
        return {"area_cm2": round(self.area_cm2, 4),
                "angle_range_deg": [round(v, 3) for v in self.angle_range_deg],
                "polygon_mm": [[round(float(x), 3), round(float(y), 3)]
                               for x, y in self.polygon_mm]}


MAX_GAP_BINS = 12
"""A boundary unseen over up to this many bins (3°) between seen ones is bridged (a frame or
two whose analysis lost the line, a septum crossing it)."""


def _longest_run(mask: np.ndarray, max_gap: int = MAX_GAP_BINS) -> tuple[int, int] | None:
    """The longest run of True in ``mask``, bridging gaps of up to ``max_gap`` bins."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None
    breaks = np.flatnonzero(np.diff(idx) > max_gap + 1)
    starts = np.r_[idx[0], idx[breaks + 1]]
    ends = np.r_[idx[breaks], idx[-1]]
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k])


def _bridged(r: np.ndarray, max_gap: int = MAX_GAP_BINS) -> np.ndarray:
    """``r`` with its gaps of up to ``max_gap`` bins between seen bins interpolated."""
    fin = np.flatnonzero(np.isfinite(r))
    out = r.copy()
    for a, b in zip(fin[:-1], fin[1:], strict=True):
        if 1 < b - a <= max_gap + 1:
            out[a + 1:b] = np.interp(np.arange(a + 1, b), [a, b], [r[a], r[b]])
    return out


def region_outline(name: str, upper: BoundaryCurve, lower: BoundaryCurve,
                   min_bins: int = 8) -> RegionOutline | None:
    """The region between two curves of the same bins (upper: nearer the skin, so the larger
    radius); None if they are not both seen over at least ``min_bins`` bins."""
    ru, rl = _bridged(upper.radius_mm), _bridged(lower.radius_mm)
    both = np.isfinite(ru) & np.isfinite(rl)
    both[both] = ru[both] > rl[both]
    run = _longest_run(both)
    if run is None or run[1] - run[0] + 1 < min_bins:
        return None
    s, e = run
    sel = np.zeros(len(ru), bool)
    sel[s:e + 1] = True
    a = upper.angles_deg
    fill_u = np.interp(a[sel], a[sel & np.isfinite(ru)], ru[sel & np.isfinite(ru)])
    fill_l = np.interp(a[sel], a[sel & np.isfinite(rl)], rl[sel & np.isfinite(rl)])
    th = np.radians(a[sel])
    cx, cy = upper.centre
    out = np.stack([cx + fill_u * np.sin(th), cy + fill_u * np.cos(th)], axis=1)
    back = np.stack([cx + fill_l * np.sin(th), cy + fill_l * np.cos(th)], axis=1)[::-1]
    poly = np.vstack([out, back])
    return RegionOutline(name, poly, polygon_area(poly) / 100.0, (float(a[s]), float(a[e])))


def outline_regions(regions: Iterable[tuple[str, str, str]],
                    boundaries: dict[str, list[np.ndarray]],
                    edges: list[np.ndarray], centre,
                    angle_range: tuple[float, float]
                    ) -> tuple[dict[str, RegionOutline], dict[str, BoundaryCurve]]:
    """Every region whose two boundaries are seen, and the boundaries' curves: ``boundaries``
    maps a boundary's key (``"<line kind> bottom"`` for an upper line's inner edge,
    ``"<line kind> top"`` for a lower line's) to the per-frame point arrays."""
    curves: dict[str, BoundaryCurve] = {}

    def curve(key: str) -> BoundaryCurve:
        if key not in curves:
            curves[key] = curve_from_points(boundaries.get(key) or [np.empty((0, 2))] *
                                            len(edges), edges, centre, angle_range)
        return curves[key]

    out = {}
    for name, up, low in regions:
        r = region_outline(name, curve(f"{up} bottom"), curve(f"{low} top"))
        if r is not None:
            out[name] = r
    return out, curves


def boundary_distances(points, polygon) -> np.ndarray:
    """Each point's distance (mm) to the nearest edge of a closed polygon."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    q = np.asarray(polygon, dtype=float).reshape(-1, 2)
    a, b = q, np.roll(q, -1, axis=0)
    ab = b - a
    L2 = np.maximum((ab * ab).sum(axis=1), 1e-18)
    out = np.full(len(p), np.inf)
    for k in range(0, len(p), 2048):
        pp = p[k:k + 2048, None, :]
        t = np.clip(((pp - a[None]) * ab[None]).sum(axis=2) / L2[None], 0.0, 1.0)
        d = np.hypot(*(pp - (a[None] + t[..., None] * ab[None])).transpose(2, 0, 1))
        out[k:k + 2048] = d.min(axis=1)
    return out
