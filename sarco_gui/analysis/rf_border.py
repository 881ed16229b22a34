"""The rectus femoris's own deep border, and the vastus intermedius's side borders, in a
compounded panorama (issue 13). The vastus intermedius's (:func:`vi_curves`) reuse the band,
ridge map and minimal paths below with the differences its docstring gives.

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
from scipy.ndimage import gaussian_filter1d, map_coordinates

from sarco_gui.analysis.csa import BIN_DEG, BoundaryCurve

__all__ = ["DU_MM", "END_MM", "MIN_PATH_MM", "MIN_Z", "BorderPath", "rf_lower_curve",
           "vi_curves"]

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


def _ridge_z(band: np.ndarray, valid: np.ndarray, sigmas_mm=RIDGE_SIGMAS_MM,
             along_mm: float = 0.0) -> np.ndarray:
    from skimage.filters import sato  # noqa: PLC0415

    fill = float(np.median(band[valid])) if valid.any() else 0.0
    img = np.where(valid, band, fill)
    if along_mm > 0:
        img = gaussian_filter1d(img, along_mm / DU_MM, axis=0, mode="nearest")
    ridge = sato(img, sigmas=[s / DU_MM for s in sigmas_mm], black_ridges=False,
                 mode="reflect")
    v = ridge[valid]
    if v.size == 0:  # nothing of the band is covered: no evidence anywhere
        return np.zeros(band.shape)
    med = float(np.median(v))
    mad = float(np.median(np.abs(v - med))) * 1.4826 or 1.0
    return np.where(valid, (ridge - med) / mad, 0.0)


def _best_border(z: np.ndarray, inside: np.ndarray, bottom_row: np.ndarray,
                 descending: bool, column_depth: str = "deepest") -> BorderPath | None:
    """The cheapest path from the band's top row to its bottom (``bottom_row`` per column),
    moving one row down per step and sideways toward +columns (``descending``) or −columns;
    its depth in each column it passes the deepest of its points there or their mean."""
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
    if column_depth == "mean":
        n = np.bincount(cols, minlength=n_cols)
        tot = np.bincount(cols, weights=rows * DU_MM, minlength=n_cols)
        depth[n > 0] = tot[n > 0] / n[n > 0]
    else:
        for r, c in zip(rows, cols, strict=True):  # a column's deepest point of the path
            depth[c] = r * DU_MM if not np.isfinite(depth[c]) else max(depth[c], r * DU_MM)
    u = rows * DU_MM
    gap = bottom_row[cols] * DU_MM
    mid = (u >= END_MM) & (u <= gap - END_MM)
    if not mid.any():
        return None
    zz = z[rows[mid], cols[mid]]
    return BorderPath(depth, float(np.median(zz)), float(mid.sum() * DU_MM))


@dataclass(frozen=True)
class _Band:
    """The band between two curves, straightened (see the module): its bins ``ks`` (indices
    into the curves), the upper curve's radius over them (gaps interpolated), per
    sub-column the band's depth (mm), the last row inside, and the ridge z-scores."""

    ks: np.ndarray
    ru: np.ndarray
    gap: np.ndarray
    bottom_row: np.ndarray
    inside: np.ndarray
    z: np.ndarray


def _band(image, coverage, origin_mm, pixel_mm, upper: BoundaryCurve,
          lower: BoundaryCurve, sigmas_mm=RIDGE_SIGMAS_MM, along_mm: float = 0.0
          ) -> _Band | None:
    ru, rl = np.asarray(upper.radius_mm, float), np.asarray(lower.radius_mm, float)
    if (len(ru) != len(rl) or upper.centre != lower.centre
            or upper.angle0_deg != lower.angle0_deg):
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
    return _Band(ks, ru_f, gap, bottom_row, inside, _ridge_z(band, inside, sigmas_mm,
                                                             along_mm))


def _evidence(b: BorderPath | None) -> dict | None:
    return None if b is None else {"median_z": round(b.median_z, 2),
                                   "evidence_mm": round(b.evidence_mm, 2)}


def _seen(b: BorderPath | None) -> bool:
    return b is not None and b.median_z >= MIN_Z and b.evidence_mm >= MIN_PATH_MM


def _continued(b: BorderPath, descending: bool, gap: np.ndarray) -> np.ndarray:
    """A border's depth per sub-column, continued by the band's top (0) on the side it
    starts from at the top and by its bottom (``gap``: no area) on the side it ends at."""
    cols = np.arange(len(gap))
    d = b.depth_mm
    on = np.flatnonzero(np.isfinite(d))
    first, last = int(on[0]), int(on[-1])
    fill = np.interp(cols, on, d[on])
    if descending:  # the top before it, the bottom after
        fill[cols < first] = 0.0
        fill[cols > last] = gap[cols > last]
    else:
        fill[cols < first] = gap[cols < first]
        fill[cols > last] = 0.0
    return np.minimum(fill, gap)


def _to_curve(upper: BoundaryCurve, bd: _Band, depth: np.ndarray) -> BoundaryCurve:
    # back to the bins: each bin the mean of its sub-columns
    depth_bins = depth.reshape(len(bd.ks), SUB).mean(axis=1)
    radius = np.full(len(upper.radius_mm), np.nan)
    radius[bd.ks] = bd.ru - depth_bins
    return BoundaryCurve(upper.centre, upper.angle0_deg, radius)


def rf_lower_curve(image: np.ndarray, coverage: np.ndarray, origin_mm, pixel_mm: float,
                   upper: BoundaryCurve, lower: BoundaryCurve,
                   details: dict | None = None) -> BoundaryCurve | None:
    """The rectus femoris's lower boundary as a curve of ``upper``'s bins (see the module):
    ``upper`` the fascia's lower edge, ``lower`` the deep aponeurosis's upper edge (the same
    bins and centre, :func:`sarco_gui.analysis.csa.curve_from_points`); the panorama's image,
    coverage and grid. None when its borders are not seen. ``details``, if given, receives
    the borders' evidence."""
    bd = _band(image, coverage, origin_mm, pixel_mm, upper, lower)
    if bd is None:
        return None
    first = _best_border(bd.z, bd.inside, bd.bottom_row, descending=True)  # lower angles
    second = _best_border(bd.z, bd.inside, bd.bottom_row, descending=False)
    if details is not None:
        details.update({"first": _evidence(first), "second": _evidence(second)})
    if not (_seen(first) and _seen(second)):
        return None
    top_1 = int(np.flatnonzero(np.isfinite(first.depth_mm))[0])
    top_2 = int(np.flatnonzero(np.isfinite(second.depth_mm))[-1])
    if top_1 >= top_2:
        return None
    depth = np.minimum(_continued(first, True, bd.gap), _continued(second, False, bd.gap))
    return _to_curve(upper, bd, depth)


VI_RIDGE_SIGMAS_MM = (0.3, 0.5)
"""The VI's side borders' ridge scales: a septum runs nearly along the beam, so its echo is as
wide as the beam (~1 mm at half its peak on the twin's panorama, against the pulse's
0.3 – 0.5 mm length for a border across it) …"""
VI_ALONG_MM = 1.5
"""… and continuous along the rays, where the speckle's grains are short: the band is smoothed
along the rays (a Gaussian of this σ) before the ridge filter."""


MIN_THICK_MM = 0.01
"""Where the VI's two curves are closer than this, beyond its borders' lower ends, it is not."""


def _bone_circle(lower: BoundaryCurve) -> tuple[float, float, float] | None:
    """A circle (x, y, radius) fitted (least squares, algebraic) to a bone curve's points."""
    p = lower.points()
    if len(p) < 8:
        return None
    A = np.c_[2 * p, np.ones(len(p))]
    sol, *_ = np.linalg.lstsq(A, (p * p).sum(axis=1), rcond=None)
    r2 = sol[2] + sol[0] ** 2 + sol[1] ** 2
    return None if r2 <= 0 else (float(sol[0]), float(sol[1]), float(math.sqrt(r2)))


def _bone_extended(upper: BoundaryCurve, lower: BoundaryCurve, sides: tuple[bool, bool]
                   ) -> BoundaryCurve:
    """``lower`` (the bone's upper edge) continued beyond its first / last seen bin (``sides``)
    by the circle fitted to it (:func:`_bone_circle`), where the rays from the centre meet
    that circle and ``upper`` is seen: the bone's steep sides, which its trace misses."""
    rl = np.asarray(lower.radius_mm, float).copy()
    fin = np.flatnonzero(np.isfinite(rl))
    circ = _bone_circle(lower)
    if circ is None or fin.size == 0:
        return lower
    bx, by, br = circ
    a = np.radians(lower.angles_deg)
    ux, uy = np.sin(a), np.cos(a)
    dx, dy = lower.centre[0] - bx, lower.centre[1] - by
    b = dx * ux + dy * uy
    disc = b * b - (dx * dx + dy * dy - br * br)
    exit_ = np.where(disc >= 0, -b + np.sqrt(np.maximum(disc, 0.0)), np.nan)  # the far root
    ok_up = np.isfinite(np.asarray(upper.radius_mm, float))
    for side, idx in ((sides[0], np.arange(fin[0] - 1, -1, -1)),
                      (sides[1], np.arange(fin[-1] + 1, len(rl)))):
        if not side:
            continue
        for k in idx:
            if not (np.isfinite(exit_[k]) and ok_up[k]):
                break
            rl[k] = exit_[k]
    return BoundaryCurve(lower.centre, lower.angle0_deg, rl)


VI_SIDE_DEG = 45.0
"""A side border meets the bone on its side, not on its top: where it ends, the bone's
surface (its fitted circle) is at least this steep to the ray from the centre. Speckle
smoothed along the rays has straight streaks of its own, and the best of them through muscle
with no septum (a synthetic panorama's) reaches z 2.2 – 4.7 over 11 – 15 mm, from the
aponeurosis down to the bone's top."""


VI_MIN_DZ = 1.0
"""… and a side border's median z must exceed, by this much, that of the best path in the same
half leaning the other way (which no septum there can guide: the speckle's own best, the
same selection): through muscle with no septum the two differ by −0.9 … +1.4 (synthetic
panoramas, 14 paths, the two above +0.8 ending on the bone's top; the twin's sweep without
septa, −0.7 and +0.2), with a septum by +1.8 … +13 (synthetic, 28 paths) and on the twin
+4.1 medial, +1.3 lateral. Neither rule alone keeps every septum-less band out; together
they kept all 14 out and took all 28 septa (and the twin's two)."""


def _foot_deg(upper: BoundaryCurve, bd: _Band, b: BorderPath, descending: bool,
              circ: tuple[float, float, float]) -> float:
    """The angle (°) between the bone's surface normal (its circle's) and the ray from the
    centre where a border's path ends (its deepest point)."""
    on = np.flatnonzero(np.isfinite(b.depth_mm))
    c = int(on[-1] if descending else on[0])
    sub = (c - (SUB - 1) / 2) / SUB
    a = math.radians(upper.angles_deg[bd.ks[0]] + BIN_DEG * sub)
    r = float(np.interp(sub, np.arange(len(bd.ks)), bd.ru)) - float(b.depth_mm[c])
    u = np.array([math.sin(a), math.cos(a)])
    p = np.asarray(upper.centre) + r * u
    n = p - np.array(circ[:2])
    n /= max(float(np.hypot(*n)), 1e-9)
    return math.degrees(math.acos(min(1.0, abs(float(n @ u)))))


def vi_curves(image: np.ndarray, coverage: np.ndarray, origin_mm, pixel_mm: float,
              upper: BoundaryCurve, lower: BoundaryCurve, details: dict | None = None
              ) -> tuple[BoundaryCurve, BoundaryCurve] | None:
    """The vastus intermedius's upper and lower boundaries as curves of ``upper``'s bins:
    ``upper`` the deep aponeurosis's lower edge, ``lower`` the bone's upper edge. Beside the
    bone the VI ends in a septum (its epimysium against the vastus lateralis / medialis)
    rising from the bone's side to the aponeurosis, leaning outward less than the rays from
    the centre, and meeting the bone at its steep side, beyond the last angle its trace
    reaches: the bone is continued there by the circle fitted to its trace
    (:func:`_bone_extended`) and the two borders are found in the band as for the rectus
    femoris (ridges after smoothing along the rays, :data:`VI_RIDGE_SIGMAS_MM`,
    :data:`VI_ALONG_MM`), except that they diverge as they descend (the one in the band's
    lower-angle half moving to lower angles, the other to higher), each searched in its own
    half. The upper boundary is, per angle, the deeper of the two borders (each continued by
    the aponeurosis inward of its top and by the bone beyond its lower end); the lower one
    the bone, continued by its circle on a side whose border was seen. A border counts when
    it is seen as the RF's are (:data:`MIN_Z`, :data:`MIN_PATH_MM`), stands above the
    speckle's own best path (:data:`VI_MIN_DZ`) and ends on the bone's side
    (:data:`VI_SIDE_DEG`). A border not seen
    leaves that end as it was: the aponeurosis down to the bone's last traced angle (the
    radial closure). None when the band is not there; ``details`` receives each border's
    evidence and whether it was used."""
    ext = _bone_extended(upper, lower, (True, True))
    bd = _band(image, coverage, origin_mm, pixel_mm, upper, ext,
               sigmas_mm=VI_RIDGE_SIGMAS_MM, along_mm=VI_ALONG_MM)
    if bd is None:
        return None
    n_cols = bd.z.shape[1]
    fin = np.flatnonzero(np.isfinite(np.asarray(lower.radius_mm, float)))
    mid_bin = 0.5 * (fin[0] + fin[-1]) if fin.size else 0.5 * (bd.ks[0] + bd.ks[-1])
    half = np.arange(n_cols) < int(round((mid_bin - bd.ks[0]) * SUB))
    circ = _bone_circle(lower)
    found = {}
    for name, cols, descending in (("first", half, False), ("second", ~half, True)):
        here = bd.inside & cols[None, :]
        b = _best_border(bd.z, here, bd.bottom_row, descending, column_depth="mean")
        null = _best_border(bd.z, here, bd.bottom_row, not descending)
        foot = None if b is None or circ is None else _foot_deg(upper, bd, b, descending, circ)
        above = None if b is None or null is None else b.median_z - null.median_z
        found[name] = (b, descending) if (_seen(b) and foot is not None
                                          and foot >= VI_SIDE_DEG and above is not None
                                          and above >= VI_MIN_DZ) else None
        if details is not None:
            ev = _evidence(b)
            details[name] = None if ev is None else {
                **ev, "null_z": None if null is None else round(null.median_z, 2),
                "foot_deg": None if foot is None else round(foot, 1),
                "used": found[name] is not None}
    depth = np.zeros(n_cols)
    for f in found.values():
        if f is not None:
            depth = np.maximum(depth, _continued(f[0], f[1], bd.gap))
    top = _to_curve(upper, bd, depth)
    bottom = _bone_extended(upper, lower, (found["first"] is not None,
                                           found["second"] is not None))
    # beyond a border's lower end the band is closed (no area): not part of the region
    rt = np.asarray(top.radius_mm, float).copy()
    rb = np.asarray(bottom.radius_mm, float)
    with np.errstate(invalid="ignore"):
        rt[~(rt - rb > MIN_THICK_MM)] = np.nan
    return BoundaryCurve(top.centre, top.angle0_deg, rt), bottom
