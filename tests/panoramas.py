"""Synthetic panoramas whose regions are known exactly, written as a session's panorama.png and
panorama.json in a few milliseconds (the files ``make_panorama`` writes, same keys).

The region is an annular sector — the bean-curd block's shape in the twin: a slab bent about the
section's centre — bright (grey 200) over a speckle-free grey 50, inside a wider covered sector
(transparent outside it). Its true outline and area are analytic: :func:`sector_polygon`,
:func:`sector_area_mm2`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from sarco_gui.analysis.polygon import area_mm2


@dataclass(frozen=True)
class Sector:
    """r_in ≤ r ≤ r_out, a0 ≤ angle ≤ a1 (degrees from +y, clockwise: x = cx + r sin a,
    y = cy + r cos a) about (cx, cy), in robot-frame mm."""

    cx: float = 0.0
    cy: float = -40.0
    r_in: float = 30.0
    r_out: float = 40.0
    a0: float = -30.0
    a1: float = 30.0

    def area_mm2(self) -> float:
        return math.radians(self.a1 - self.a0) / 2 * (self.r_out ** 2 - self.r_in ** 2)

    def polygon(self, per_arc: int = 24) -> np.ndarray:
        """The outline: the outer arc from a0 to a1, the inner one back (``per_arc`` points
        each); a polygon on the arcs (its chords cut a little of the area: 0.2 % at 24)."""
        a = np.radians(np.linspace(self.a0, self.a1, per_arc))
        outer = np.c_[self.cx + self.r_out * np.sin(a), self.cy + self.r_out * np.cos(a)]
        inner = np.c_[self.cx + self.r_in * np.sin(a), self.cy + self.r_in * np.cos(a)][::-1]
        return np.vstack([outer, inner])

    def inside(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        r = np.hypot(x - self.cx, y - self.cy)
        a = np.degrees(np.arctan2(x - self.cx, y - self.cy))
        return (r >= self.r_in) & (r <= self.r_out) & (a >= self.a0) & (a <= self.a1)


TRUTH = Sector()
PIXEL_MM = 0.15
ORIGIN_MM = (-30.0, 6.0)  # the centre of pixel (0, 0)
SHAPE = (220, 401)  # rows (y 6 … −26.85 mm), columns (x −30 … 30 mm)
BUILT_AT = "2026-12-20T10:00:00+00:00"


def write_panorama(folder: Path, *, outlines: dict | None = None, sector: Sector = TRUTH,
                   shape: tuple[int, int] = SHAPE, pixel_mm: float = PIXEL_MM,
                   origin_mm: tuple[float, float] = ORIGIN_MM,
                   built_at: str = BUILT_AT) -> Path:
    """panorama.png + panorama.json of ``sector`` in ``folder``; ``outlines`` (region →
    polygon) become the automatic outlines of ``csa 1.0``."""
    rows, cols = shape
    c, r = np.meshgrid(np.arange(cols), np.arange(rows))
    x, y = origin_mm[0] + c * pixel_mm, origin_mm[1] - r * pixel_mm
    image = np.where(sector.inside(x, y), 200, 50).astype(np.uint8)
    covered = np.hypot(x - sector.cx, y - sector.cy) <= sector.r_out + 5.0
    la = np.dstack([image, np.where(covered, 255, 0).astype(np.uint8)])
    Image.fromarray(la, "LA").save(folder / "panorama.png")
    meta = {"format": "sarco panorama 1", "origin_mm": list(origin_mm), "pixel_mm": pixel_mm,
            "shape": [rows, cols], "z_mm": 150.0, "compounding": "synthetic",
            "n_frames": 12, "n_frames_used": 12, "frames_left_out": {},
            "calibration": {"source": "nominal"}, "built_at": built_at,
            "frame_indices": list(range(1, 13))}
    if outlines is not None:
        meta.update({"outline_algorithm": "csa 1.0", "subject": "bean-curd",
                     "outlines": {k: np.asarray(v).round(3).tolist()
                                  for k, v in outlines.items()},
                     "areas_cm2": {k: round(area_mm2(np.asarray(v).round(3).tolist()) / 100, 4)
                                   for k, v in outlines.items()}})
    (folder / "panorama.json").write_text(json.dumps(meta, indent=1), encoding="utf-8")
    return folder
