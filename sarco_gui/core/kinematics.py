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

__all__ = ["PROBE_BODY_LENGTH_MM", "PROBE_FACE_WIDTH_MM", "PROBE_THICKNESS_MM", "ProbePose",
           "probe_outline", "probe_pose", "probe_wireframe"]

# The probe as every view draws it: the 38 mm linear array's face and a body up its axis.
PROBE_FACE_WIDTH_MM = 38.0  # the linear array, across the scan plane
PROBE_BODY_LENGTH_MM = 30.0  # drawn length of the body along the probe axis
PROBE_THICKNESS_MM = 10.0  # elevation, along z (out of the scan plane)
PROBE_AXIS_LINE_MM = 80.0  # the 3D view's axis line from the face centre, away from the skin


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


def probe_outline(pose: ProbePose) -> np.ndarray:
    """The probe in the scan plane: a closed (5, 2) polygon of x, y in mm, from one end of the
    face to the other, up the body and back (the first vertex repeated last)."""
    c = np.array([pose.x_mm, pose.y_mm])
    u = np.array(pose.across) * PROBE_FACE_WIDTH_MM / 2
    a = np.array(pose.axis) * PROBE_BODY_LENGTH_MM
    return np.array([c - u, c + u, c + u + a, c - u + a, c - u])


def probe_wireframe(pose: ProbePose) -> np.ndarray:
    """The probe in 3D: (26, 3) end points of line segments in mm, pairwise: the 12 edges of
    the body (the :func:`probe_outline` box, :data:`PROBE_THICKNESS_MM` thick in z) and, last,
    the axis line from the face centre."""
    c = np.array([pose.x_mm, pose.y_mm, pose.z_mm])
    u = np.array([*pose.across, 0.0]) * PROBE_FACE_WIDTH_MM / 2
    a = np.array([*pose.axis, 0.0])
    e = np.array([0.0, 0.0, PROBE_THICKNESS_MM / 2])
    corners = [c + su * u + sa * a * PROBE_BODY_LENGTH_MM + se * e
               for sa in (0, 1) for su in (-1, 1) for se in (-1, 1)]  # index 4sa + 2su + se
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8)
             if bin(i ^ j).count("1") == 1]  # corners that differ in one sign: the 12 edges
    seg = [corners[k] for ij in edges for k in ij]
    return np.asarray([*seg, c, c + a * PROBE_AXIS_LINE_MM])


@dataclass(frozen=True)
class ArcTarget:
    """Axis positions that put the probe face on a fitted arc, normal to it.

    ``alpha_deg`` is the contact point's angle about the arc's centre (the probe axis angle φ),
    ``dpsi_dtheta`` and ``dr_dtheta`` the path's Jacobian: how ψ and r must change per degree
    of θ to stay normal and on the arc (the continuous sweep's feed-forward).
    """

    theta_deg: float
    r_mm: float
    psi_deg: float
    alpha_deg: float
    dpsi_dtheta: float
    dr_dtheta: float


def _face_on_ray(theta_deg: float, cx: float, cy: float, rho: float) -> tuple[float, float]:
    """Where the ray from the arch centre at θ crosses the circle (cx, cy, rho) farthest out:
    returns (distance along the ray, angle about (cx, cy) in degrees)."""
    t = math.radians(theta_deg)
    ux, uy = math.sin(t), math.cos(t)
    b = ux * cx + uy * cy  # |F|² − 2 F·C + |C|² = ρ² with F = s u
    disc = b * b - (cx * cx + cy * cy - rho * rho)
    if disc < 0:
        raise ValueError(f"θ = {theta_deg:g}° does not meet the arc (ray misses the circle)")
    s = b + math.sqrt(disc)
    fx, fy = s * ux, s * uy
    return s, math.degrees(math.atan2(fx - cx, fy - cy))


def arc_target(theta_deg: float, cx: float, cy: float, radius: float,
               indentation_mm: float = 0.0) -> ArcTarget:
    """Inverse kinematics on a fitted arc (see docs/kinematics.md).

    For the carriage at θ, the probe face centre must sit on the arc's circle shrunk by the
    indentation (radius − δ), on the ray at θ from the arch centre (the radial axis moves the
    probe only along that ray), and the probe axis must point along the arc's normal there:
    φ = α, so ψ = α − θ. The derivatives come from differentiating the ray–circle intersection.
    """
    rho = radius - indentation_mm
    s, alpha = _face_on_ray(theta_deg, cx, cy, rho)
    # d/dθ by central differences of the closed form (exact to ~1e-9 for smooth arcs)
    h = 1e-4
    s1, a1 = _face_on_ray(theta_deg + h, cx, cy, rho)
    s0, a0 = _face_on_ray(theta_deg - h, cx, cy, rho)
    da = ((a1 - a0 + 180.0) % 360.0 - 180.0) / (2 * h)
    return ArcTarget(theta_deg, s, alpha - theta_deg, alpha, da - 1.0, (s1 - s0) / (2 * h))
