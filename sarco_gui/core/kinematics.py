"""Planar kinematics of the 4-DOF scanner: where the probe is for given axis positions.

The carriage turns by θ about the robot z axis (clockwise from vertical, as seen from the front)
and slides along z on the linear guide. On it, the radial axis sets r, the distance from the arch
centre to the centre of the probe face, and ψ tilts the probe about an axis parallel to z
through the face centre (positive clockwise, like θ). The probe axis, pointing away from the
skin, is therefore at angle φ = θ + ψ from vertical. Lengths in mm, angles in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ProbePose", "probe_pose"]


@dataclass(frozen=True)
class ProbePose:
    """Probe face centre (robot frame) and its axes."""

    x_mm: float
    y_mm: float
    z_mm: float
    axis_deg: float  # φ = θ + ψ: direction of the probe axis (away from the skin)

    @property
    def axis(self) -> tuple[float, float]:
        """Unit vector of the probe axis in the scan plane (pointing away from the skin)."""
        p = math.radians(self.axis_deg)
        return math.sin(p), math.cos(p)

    @property
    def across(self) -> tuple[float, float]:
        """Unit vector along the array (probe x), the axis turned 90° clockwise."""
        p = math.radians(self.axis_deg)
        return math.cos(p), -math.sin(p)

    def rotation(self) -> np.ndarray:
        """``R_robot_probe``: columns are the probe's x (array), y (axis) and z in robot axes."""
        (ax, ay), (xx, xy) = self.axis, self.across
        return np.array([[xx, ax, 0.0], [xy, ay, 0.0], [0.0, 0.0, 1.0]])


def probe_pose(theta_deg: float, r_mm: float, psi_deg: float, z_mm: float = 0.0) -> ProbePose:
    """Forward kinematics: the probe pose for axis positions (θ, r, ψ, z)."""
    t = math.radians(theta_deg)
    return ProbePose(r_mm * math.sin(t), r_mm * math.cos(t), z_mm, theta_deg + psi_deg)
