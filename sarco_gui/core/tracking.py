"""Where each ultrasound pixel is in the robot frame: the tracked-ultrasound transforms.

The names follow PLUS (the toolkit 3D Slicer's SlicerIGT reads tracked ultrasound in): a
transform ``AToB`` maps coordinates in frame A to frame B (4 × 4, homogeneous, mm).

``Image``
    The image in **pixels**: x along the columns, y down the rows, the centre of pixel
    (column c, row r) at (c, r) — PLUS's and ITK's image frame (origin at the first pixel's
    centre). ``ImageToImageMm`` scales and shifts it to the image's millimetre frame.
``ImageMm``
    The image's millimetre frame (:mod:`sarco_gui.core.calibration`, ``image_to_probe``):
    origin at the centre of the image's top edge, x along the columns, y down the rows into
    the tissue. Column c's centre is at x = (c + ½ − W/2) · lateral spacing, row r's at
    y = (r + ½) · axial spacing (what the twin renders, ``devices/sim/ultrasound._a_lines``).
``Probe``
    The probe: origin at the centre of its face, x along the array, y along the probe axis
    away from the skin, z = x × y (out of the scan plane). ``ImageToProbe`` is the
    calibration's ``image_to_probe`` composed with ``ImageToImageMm``.
``Reference``
    The robot frame (docs/frames.md): the arch centre, y up, z along the linear guide.
    ``ProbeToReference`` comes from the axis positions (θ, r, ψ, z) by the forward
    kinematics (:func:`sarco_gui.core.kinematics.probe_pose`).

numpy only.
"""

from __future__ import annotations

import numpy as np

from sarco_gui.core.calibration import Rigid
from sarco_gui.core.kinematics import probe_pose

__all__ = ["image_mm_points", "image_to_image_mm", "image_to_probe", "image_to_reference",
           "pixels_to_plane", "probe_to_reference"]


def image_to_image_mm(spacing_mm: tuple[float, float], columns: int) -> np.ndarray:
    """``ImageToImageMm`` (4 × 4) for an image ``columns`` wide with ``spacing_mm`` =
    (axial, lateral) mm per pixel."""
    axial, lateral = (float(v) for v in spacing_mm)
    T = np.eye(4)
    T[0, 0], T[0, 3] = lateral, (0.5 - columns / 2.0) * lateral
    T[1, 1], T[1, 3] = axial, 0.5 * axial
    return T


def image_to_probe(calibration_image_to_probe: Rigid, spacing_mm: tuple[float, float],
                   columns: int) -> np.ndarray:
    """``ImageToProbe`` (4 × 4): pixels to the probe frame through the calibration."""
    return calibration_image_to_probe.matrix() @ image_to_image_mm(spacing_mm, columns)


def probe_to_reference(theta_deg, r_mm, psi_deg, z_mm=0.0) -> np.ndarray:
    """``ProbeToReference`` for axis positions; scalars give (4, 4), arrays of N give
    (N, 4, 4)."""
    th, r, ps, z = np.broadcast_arrays(*(np.asarray(v, dtype=float)
                                         for v in (theta_deg, r_mm, psi_deg, z_mm)))
    out = np.zeros(th.shape + (4, 4))
    for idx in np.ndindex(th.shape):
        p = probe_pose(float(th[idx]), float(r[idx]), float(ps[idx]), float(z[idx]))
        out[idx][:3, :3] = p.rotation()
        out[idx][:3, 3] = (p.x_mm, p.y_mm, p.z_mm)
        out[idx][3, 3] = 1.0
    return out


def image_to_reference(calibration_image_to_probe: Rigid, spacing_mm, columns: int,
                       theta_deg, r_mm, psi_deg, z_mm=0.0) -> np.ndarray:
    """``ImageToReference`` = ProbeToReference · ImageToProbe, (4, 4) or (N, 4, 4)."""
    return probe_to_reference(theta_deg, r_mm, psi_deg, z_mm) @ image_to_probe(
        calibration_image_to_probe, spacing_mm, columns)


def image_mm_points(columns_px, rows_px, spacing_mm, columns: int) -> np.ndarray:
    """(N, 2) image-mm points of pixel coordinates (fractional columns and rows allowed)."""
    axial, lateral = (float(v) for v in spacing_mm)
    c = np.asarray(columns_px, dtype=float).reshape(-1)
    r = np.asarray(rows_px, dtype=float).reshape(-1)
    return np.stack([(c + 0.5 - columns / 2.0) * lateral, (r + 0.5) * axial], axis=1)


def pixels_to_plane(T_image_reference: np.ndarray, columns_px, rows_px) -> np.ndarray:
    """(N, 2) scan-plane (x, y) mm of pixel coordinates under one ``ImageToReference``."""
    c = np.asarray(columns_px, dtype=float).reshape(-1)
    r = np.asarray(rows_px, dtype=float).reshape(-1)
    T = np.asarray(T_image_reference, dtype=float)
    return np.stack([T[0, 0] * c + T[0, 1] * r + T[0, 3],
                     T[1, 0] * c + T[1, 1] * r + T[1, 3]], axis=1)
