"""The twin's truth of a session's cross-section, for the panorama's benchmark and tests.

The twin writes, beside every frame, its tissues' boundaries per column at their *displayed*
depth (what a scanner assuming 1540 m/s shows, compression included), and ``sim_truth.csv``
the pose the probe truly had when the frame was acquired. Placed through the device's *true*
image-to-probe transform (``[sim] calibration_seed``, ``devices/sim/truth.py``), these are
where a perfect panorama would show each boundary. The app never reads any of this.
"""

from __future__ import annotations

import csv
import json

import numpy as np

from sarco_gui.analysis.csa import RegionOutline, curve_from_points, frame_edges, region_outline
from sarco_gui.core.calibration import Rigid
from sarco_gui.core.tracking import image_to_reference, pixels_to_plane
from sarco_gui.devices.sim.truth import draw_truth
from sarco_gui.store.catalog import SessionData
from sarco_gui.store.panorama_file import frame_edge_points, outline_columns

TRUTH_REGIONS = {
    "bean-curd": (("bean curd", "bean curd top", "bean curd bottom"),),
    "thigh": (("subcutaneous fat", "subcutaneous fat top", "subcutaneous fat bottom"),
              ("rectus femoris", "rectus femoris top", "rectus femoris bottom"),
              ("vastus intermedius", "vastus intermedius top", "vastus intermedius bottom")),
}


MASK_REGIONS = ("vastus intermedius",)
"""Regions whose truth is the twin's pixels, not a polar outline: the vastus intermedius ends
beside the femur in septa that run across the angular bins of a polar outline (up the
thigh's anteroposterior axis, not along its radii), which such an outline cannot follow; its
truth is every plane cell that at least half of the frames covering it show inside it
(:func:`_mask_outline`)."""
MASK_MM = 0.2  # the cells of a masked truth


def true_image_to_probe(data: SessionData) -> Rigid:
    p = data.folder / "sim_truth.json"
    if p.is_file():
        d = json.loads(p.read_text())["parameters"]["image_to_probe"]
        return Rigid(d["rotation"], d["translation_mm"])
    seed = int(data.meta["config"]["sim"]["calibration_seed"])
    return draw_truth(seed).calibration.image_to_probe


def true_poses(data: SessionData) -> dict[int, tuple[float, float, float]]:
    with open(data.folder / "sim_truth.csv", newline="") as fh:
        return {int(r["index"]): (float(r["theta_deg"]), float(r["r_mm"]), float(r["psi_deg"]))
                for r in csv.DictReader(fh)}


def truth_outlines(data: SessionData, subject: str, centre, z_mm: float = 0.0,
                   n_frames: int = 300) -> tuple[dict, dict]:
    """({region: RegionOutline}, {boundary key: BoundaryCurve}) of the twin's truth over the
    frames the sweep covered (evenly picked)."""
    cal = true_image_to_probe(data)
    poses = true_poses(data)
    spacing = data.spacing_mm
    fr = data.frames
    n = data.n_frames
    pick = np.unique(np.linspace(0, n - 1, min(n, n_frames)).round().astype(int))
    regions = TRUTH_REGIONS[subject]
    keys = sorted({k for _, a, b in regions for k in (a, b)})
    pts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    covered = []
    masked = {name: [] for name, _, _ in regions if name in MASK_REGIONS}
    h = data.frame_image(int(pick[0])).shape[0]
    for i in pick:
        idx = int(fr["index"][i])
        if idx not in poses:
            continue
        truth = data.frame_truth(int(i))
        if truth is None:
            continue
        th, r, ps = poses[idx]
        cols = None
        for k in keys:
            depth = truth["boundaries_mm"].get(k)
            if depth is None:
                pts[k].append(np.empty((0, 2)))
                continue
            cols = len(depth)
            T = image_to_reference(cal, spacing, cols, th, r, ps, z_mm)
            c = np.flatnonzero(np.isfinite(depth))
            lo_c, hi_c = outline_columns(cols)
            c = c[(c >= lo_c) & (c <= hi_c)]
            rows = depth[c] / spacing[0] - 0.5
            pts[k].append(pixels_to_plane(T, c, rows))
        if cols is None:
            cols = 192
            T = image_to_reference(cal, spacing, cols, th, r, ps, z_mm)
        covered.append(frame_edges(frame_edge_points(T, h, cols), centre))
        for name, top, bottom in regions:
            if name in masked:
                masked[name].append((T, truth["boundaries_mm"].get(top),
                                     truth["boundaries_mm"].get(bottom), cols))
    lo = min(float(e[:, 1].min()) for e in covered) - 1.0
    hi = max(float(e[:, 1].max()) for e in covered) + 1.0
    curves = {k: curve_from_points(v, covered, centre, (lo, hi)) for k, v in pts.items()}
    outs = {}
    for name, top, bottom in regions:
        o = (_mask_outline(name, masked[name], h, spacing, centre) if name in masked else
             region_outline(name, curves[top], curves[bottom]))
        if o is not None:
            outs[name] = o
    return outs, curves


def _mask_outline(name: str, frames, rows: int, spacing, centre) -> RegionOutline | None:
    """A region's truth as the plane cells (MASK_MM) that at least half of the frames
    whose outline columns cover them (and at least 3) show between its top and bottom;
    its outline the longest contour of those cells."""
    from skimage.measure import find_contours  # noqa: PLC0415

    pts_in, pts_all = [], []
    rr = np.arange(rows, dtype=float)
    for T, top, bottom, cols in frames:
        lo_c, hi_c = outline_columns(cols)
        c = np.arange(lo_c, hi_c + 1)
        C, R = np.meshgrid(c, rr, indexing="ij")
        pts_all.append(pixels_to_plane(T, C, R))
        if top is None or bottom is None:
            continue
        a, b = top[c] / spacing[0] - 0.5, bottom[c] / spacing[0] - 0.5
        inside = np.isfinite(a[:, None]) & np.isfinite(b[:, None]) & \
            (R >= a[:, None]) & (R <= b[:, None])
        pts_in.append(pixels_to_plane(T, C[inside], R[inside]))
    if not pts_in:
        return None
    allp = np.concatenate(pts_all)
    x0, y0 = allp.min(axis=0) - 1.0
    shape = tuple((np.ceil((allp.max(axis=0) - (x0, y0) + 1.0) / MASK_MM)).astype(int)[::-1])

    def votes(groups) -> np.ndarray:
        out = np.zeros(shape, np.int32)
        for p in groups:  # one vote per frame and cell
            ij = np.unique(np.floor((p - (x0, y0)) / MASK_MM).astype(np.int64), axis=0)
            np.add.at(out, (ij[:, 1], ij[:, 0]), 1)
        return out

    cover, seen = votes(pts_all), votes(pts_in)
    mask = (cover >= 3) & (seen >= 0.5 * cover)
    if mask.sum() < 8:
        return None
    cs = find_contours(np.pad(mask, 1).astype(float), 0.5)
    poly = max(cs, key=len)[:, ::-1] - 1.0  # (col, row) of the cells, from the padded grid
    poly = (poly + 0.5) * MASK_MM + (x0, y0)
    d = poly - np.asarray(centre, dtype=float)
    ang = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
    return RegionOutline(name, poly, float(mask.sum()) * MASK_MM ** 2 / 100.0,
                         (float(ang.min()), float(ang.max())))
