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

from sarco_gui.analysis.csa import curve_from_points, frame_edges, region_outline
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
    lo = min(float(e[:, 1].min()) for e in covered) - 1.0
    hi = max(float(e[:, 1].max()) for e in covered) + 1.0
    curves = {k: curve_from_points(v, covered, centre, (lo, hi)) for k, v in pts.items()}
    outs = {}
    for name, top, bottom in regions:
        o = region_outline(name, curves[top], curves[bottom])
        if o is not None:
            outs[name] = o
    return outs, curves
