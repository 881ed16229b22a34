"""The panorama: the frames of a sweep compounded into one image of the scan plane.

The robot knows every frame's pose, so the frames are placed by it (``ImageToReference``,
:mod:`sarco_gui.core.tracking`: the calibration's image-to-probe transform, then the axes'
forward kinematics) and need no image registration. Qt-free; numpy and OpenCV.

**The plane's grid** (:class:`PlaneGrid`): the scan plane seen from the front, robot x to the
right and y up; column j, row i of the panorama is at x = x₀ + j·p, y = y₀ − i·p, where
(x₀, y₀) = ``origin_mm`` is the centre of pixel (0, 0) and p = ``pixel_mm``, by default the
finer of the frames' two spacings (so no frame detail is lost in either direction).

**The compounding rule** (:data:`COMPOUNDING`): a *distance-weighted mean*. Each frame's pixel
is weighed by how near its column is to the middle of the array, w = 0.1 + 0.9 · sin²(π (c +
½) / W) — the beam is best formed and the probe face in best contact there; the edge columns
of the 38 mm array get a tenth. A point of the plane therefore takes mostly the frames whose
centre line passed closest to it, and the mean over the dozens of frames that overlap at each
point (spatial compounding) averages out their speckle while keeping every boundary where the
poses put it. Each frame is resampled onto the grid bilinearly (``cv2.warpAffine`` over the
frame's own bounding box of the grid). A mean, not a max: a max keeps every frame's speckle
peak and widens each boundary by the spread of the poses, which is what a CSA outline must
not see.

Which frames are used is the caller's choice (:func:`usable_frames` names the rules the
session reader applies: no pose, a pose interpolated over a long gap, off the scan plane, not
in contact), so every frame left out is counted with its reason.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import cv2
import numpy as np

__all__ = ["COMPOUNDING", "MAX_POSE_GAP_MS", "MAX_Z_OFF_MM", "MIN_CONTACT_FRACTION",
           "Compounder", "Panorama", "PlaneGrid", "column_weights", "compound", "plan_grid",
           "usable_frames"]

COMPOUNDING = ("distance-weighted mean: each frame's pixel weighed by 0.1 + 0.9 sin²(π (c + "
               "½) / W) of its column c of W (1 on the array's centre line, 0.1 at its "
               "edges), bilinear resampling")
MAX_POSE_GAP_MS = 100.0
"""A frame whose pose was interpolated between status lines more than this far apart is left
out: the axes move up to 2 mm in that time at the sweep's speed."""
MAX_Z_OFF_MM = 1.0
"""A frame taken more than this far along z from the sweep's plane is not in the plane."""
MIN_CONTACT_FRACTION = 0.4
"""A frame whose radial force is under this fraction of the sweep's median force was taken
with the probe barely touching (an image of the lens ringing in air, not of the tissue)."""


@dataclass(frozen=True)
class PlaneGrid:
    """Pixels of the scan plane: column j, row i at x = x₀ + j p, y = y₀ − i p (mm)."""

    origin_mm: tuple[float, float]  # (x₀, y₀): the centre of pixel (0, 0)
    pixel_mm: float
    shape: tuple[int, int]  # rows, columns

    def to_pixels(self, xy) -> np.ndarray:
        """(N, 2) fractional (column, row) of plane points (N, 2) in mm."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.stack([(xy[:, 0] - self.origin_mm[0]) / self.pixel_mm,
                         (self.origin_mm[1] - xy[:, 1]) / self.pixel_mm], axis=1)

    def to_plane(self, colrow) -> np.ndarray:
        """(N, 2) plane points in mm of (column, row) pixel coordinates."""
        cr = np.asarray(colrow, dtype=float).reshape(-1, 2)
        return np.stack([self.origin_mm[0] + cr[:, 0] * self.pixel_mm,
                         self.origin_mm[1] - cr[:, 1] * self.pixel_mm], axis=1)

    def plane_to_pixels_matrix(self) -> np.ndarray:
        """The 3 × 3 homogeneous map from plane (x, y) mm to (column, row)."""
        p = self.pixel_mm
        return np.array([[1 / p, 0.0, -self.origin_mm[0] / p],
                         [0.0, -1 / p, self.origin_mm[1] / p],
                         [0.0, 0.0, 1.0]])

    def as_dict(self) -> dict:
        return {"origin_mm": [float(v) for v in self.origin_mm], "pixel_mm": self.pixel_mm,
                "shape": [int(v) for v in self.shape]}


@dataclass
class Panorama:
    """A compounded sweep: ``image`` (uint8, the grid's shape), ``coverage`` (bool: some frame
    covers the pixel), its grid, and which frames made it."""

    image: np.ndarray
    coverage: np.ndarray
    grid: PlaneGrid
    frame_indices: list[int]
    left_out: dict[str, int] = field(default_factory=dict)
    compounding: str = COMPOUNDING

    @property
    def n_frames_used(self) -> int:
        return len(self.frame_indices)

    @property
    def n_left_out(self) -> int:
        return sum(self.left_out.values())


def column_weights(columns: int) -> np.ndarray:
    """The compounding weight of each column of a frame (see :data:`COMPOUNDING`)."""
    c = np.arange(columns, dtype=np.float64)
    return (0.1 + 0.9 * np.sin(math.pi * (c + 0.5) / columns) ** 2).astype(np.float32)


def _corners(shape: tuple[int, int]) -> np.ndarray:
    """A frame's outer pixel edges, as (column, row) points: its four corners."""
    h, w = shape
    return np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])


def _to_plane_affine(T: np.ndarray) -> np.ndarray:
    """The 2 × 3 affine map of (column, row) pixels onto the plane under ``ImageToReference``
    (its out-of-plane part — z — is dropped: the plane is the sweep's)."""
    T = np.asarray(T, dtype=float)
    return np.array([[T[0, 0], T[0, 1], T[0, 3]], [T[1, 0], T[1, 1], T[1, 3]]])


def plan_grid(transforms: Iterable[np.ndarray], frame_shape: tuple[int, int],
              pixel_mm: float, margin_mm: float = 2.0) -> PlaneGrid:
    """The grid that holds every frame placed by ``transforms`` (``ImageToReference`` each)."""
    if not (pixel_mm > 0 and math.isfinite(pixel_mm)):
        raise ValueError(f"pixel size must be a positive number of mm, got {pixel_mm!r}")
    pts = [(_to_plane_affine(T) @ np.c_[_corners(frame_shape), np.ones(4)].T).T
           for T in transforms]
    if not pts:
        raise ValueError("no frame to place: the panorama needs at least one")
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0) - margin_mm, allp.max(axis=0) + margin_mm
    cols = int(math.ceil((hi[0] - lo[0]) / pixel_mm)) + 1
    rows = int(math.ceil((hi[1] - lo[1]) / pixel_mm)) + 1
    if rows * cols > 40_000_000:
        raise ValueError(f"the frames span {hi[0] - lo[0]:.0f} × {hi[1] - lo[1]:.0f} mm: "
                         f"too large a panorama at {pixel_mm:g} mm per pixel (are the poses "
                         "right?)")
    return PlaneGrid((float(lo[0]), float(hi[1])), float(pixel_mm), (rows, cols))


class Compounder:
    """Accumulates frames onto a grid (see :data:`COMPOUNDING`); :meth:`result` gives the
    panorama's pixels."""

    def __init__(self, grid: PlaneGrid, frame_shape: tuple[int, int]) -> None:
        self.grid = grid
        self.frame_shape = (int(frame_shape[0]), int(frame_shape[1]))
        self._sum = np.zeros(grid.shape, np.float32)
        self._w = np.zeros(grid.shape, np.float32)
        w = column_weights(self.frame_shape[1])
        self._weight = np.broadcast_to(w, self.frame_shape).astype(np.float32)
        self._G = grid.plane_to_pixels_matrix()
        self.n = 0

    def add(self, image: np.ndarray, T_image_reference: np.ndarray) -> bool:
        """Place one frame (uint8 or float, the frame shape); False if it misses the grid."""
        img = np.asarray(image)
        if img.shape != self.frame_shape:
            raise ValueError(f"frame is {img.shape[1]} × {img.shape[0]} pixels, the sweep's "
                             f"are {self.frame_shape[1]} × {self.frame_shape[0]}")
        A = self._G @ np.vstack([_to_plane_affine(T_image_reference), [0.0, 0.0, 1.0]])
        corners = (A[:2] @ np.c_[_corners(self.frame_shape), np.ones(4)].T).T
        rows, cols = self.grid.shape
        c0 = max(0, int(math.floor(corners[:, 0].min())) - 1)
        c1 = min(cols, int(math.ceil(corners[:, 0].max())) + 2)
        r0 = max(0, int(math.floor(corners[:, 1].min())) - 1)
        r1 = min(rows, int(math.ceil(corners[:, 1].max())) + 2)
        if c1 <= c0 or r1 <= r0:
            return False
        shift = np.array([[1.0, 0.0, -c0], [0.0, 1.0, -r0], [0.0, 0.0, 1.0]])
        M = (shift @ A)[:2]
        size = (c1 - c0, r1 - r0)
        wimg = self._weight * img.astype(np.float32)
        acc = cv2.warpAffine(wimg, M, size, flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        wt = cv2.warpAffine(self._weight, M, size, flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        self._sum[r0:r1, c0:c1] += acc
        self._w[r0:r1, c0:c1] += wt
        self.n += 1
        return True

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(uint8 image, bool coverage): the weighted mean where some frame's weight is at
        least a twentieth of a full-weight pixel's, 0 elsewhere."""
        cover = self._w >= 0.05
        out = np.zeros(self.grid.shape, np.uint8)
        np.divide(self._sum, self._w, out=self._sum, where=cover)
        out[cover] = np.clip(np.rint(self._sum[cover]), 0, 255).astype(np.uint8)
        return out, cover


def compound(frames: Iterable[tuple[int, np.ndarray, np.ndarray]], grid: PlaneGrid,
             frame_shape: tuple[int, int], left_out: dict[str, int] | None = None
             ) -> Panorama:
    """Compound ``(frame index, image, ImageToReference)`` triples onto ``grid``."""
    comp = Compounder(grid, frame_shape)
    used: list[int] = []
    out = dict(left_out or {})
    for index, image, T in frames:
        if comp.add(image, T):
            used.append(int(index))
        else:
            out["outside the panorama"] = out.get("outside the panorama", 0) + 1
    image, cover = comp.result()
    return Panorama(image, cover, grid, used, out)


def usable_frames(theta_deg, r_mm, psi_deg, force_n, pose_gap_ms=None, z_mm=None
                  ) -> tuple[np.ndarray, dict[str, int], list[str]]:
    """Which frames may be placed: (bool array, {reason: count}, reason per frame ('' if
    used)). The rules, first that applies: no pose (a non-finite axis position); a pose
    interpolated over a gap of more than :data:`MAX_POSE_GAP_MS`; off the sweep's plane by
    more than :data:`MAX_Z_OFF_MM`; a force under :data:`MIN_CONTACT_FRACTION` of the
    sweep's median (not in contact)."""
    th, r, ps, f = (np.asarray(v, dtype=float) for v in (theta_deg, r_mm, psi_deg, force_n))
    n = len(th)
    why = [""] * n
    pose_ok = np.isfinite(th) & np.isfinite(r) & np.isfinite(ps)
    gap = np.full(n, np.nan) if pose_gap_ms is None else np.asarray(pose_gap_ms, dtype=float)
    z = np.full(n, np.nan) if z_mm is None else np.asarray(z_mm, dtype=float)
    zmed = float(np.nanmedian(z)) if np.isfinite(z).any() else math.nan
    fpos = f[np.isfinite(f)]
    fmed = float(np.median(fpos)) if fpos.size else math.nan
    for k in range(n):
        if not pose_ok[k]:
            why[k] = "no pose"
        elif np.isfinite(gap[k]) and gap[k] > MAX_POSE_GAP_MS:
            why[k] = f"pose interpolated over more than {MAX_POSE_GAP_MS:g} ms"
        elif np.isfinite(z[k]) and abs(z[k] - zmed) > MAX_Z_OFF_MM:
            why[k] = f"more than {MAX_Z_OFF_MM:g} mm off the sweep's plane"
        elif math.isfinite(fmed) and fmed > 0 and not (f[k] >= MIN_CONTACT_FRACTION * fmed):
            why[k] = "not in contact (force under 40 % of the sweep's)"
    ok = np.array([w == "" for w in why], dtype=bool)
    counts: dict[str, int] = {}
    for w in why:
        if w:
            counts[w] = counts.get(w, 0) + 1
    return ok, counts, why
