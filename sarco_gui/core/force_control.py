"""The radial force control law: PI on the gravity-compensated force, acting on r's velocity.

r is the distance from the arch centre to the probe face, so pressing harder means moving r
*down*. The output is a velocity set-point (mm/s) for the r axis:

    v_r = v_ff − (Kp e + Ki ∫e),   e = F_set − F_filtered

with the measured force low-pass filtered (the sensor's 0.05 N noise), the integral clamped
(anti-windup: it stops integrating while the output is saturated and never exceeds its own
limit), and the output limited in size and in rate of change. ``v_ff`` is the path's
feed-forward (dr/dθ · θ̇ in the continuous sweep). Numbers: docs/kinematics.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ForceGains", "RadialForceController"]


@dataclass(frozen=True)
class ForceGains:
    kp_mm_s_per_n: float = 1.6
    ki_mm_s2_per_n: float = 2.5
    integral_limit_mm_s: float = 2.0
    v_max_mm_s: float = 5.0
    a_max_mm_s2: float = 60.0
    filter_hz: float = 15.0


class RadialForceController:
    def __init__(self, setpoint_n: float = 2.5, gains: ForceGains = ForceGains()) -> None:
        self.setpoint_n = setpoint_n
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.filtered_n: float | None = None
        self.output = 0.0

    def update(self, force_n: float, dt: float, feedforward_mm_s: float = 0.0,
               setpoint_n: float | None = None) -> float:
        """One control period: the r velocity set-point (mm/s)."""
        g = self.gains
        sp = self.setpoint_n if setpoint_n is None else setpoint_n
        a = 1.0 - math.exp(-2 * math.pi * g.filter_hz * dt)
        self.filtered_n = force_n if self.filtered_n is None else \
            self.filtered_n + a * (force_n - self.filtered_n)
        e = sp - self.filtered_n
        raw = feedforward_mm_s - (g.kp_mm_s_per_n * e + self.integral)
        saturated = abs(raw) >= g.v_max_mm_s
        if not saturated or (raw > 0) == (e > 0):  # only integrate towards the limit's inside
            self.integral += g.ki_mm_s2_per_n * e * dt
            self.integral = max(-g.integral_limit_mm_s, min(g.integral_limit_mm_s, self.integral))
        raw = feedforward_mm_s - (g.kp_mm_s_per_n * e + self.integral)
        raw = max(-g.v_max_mm_s, min(g.v_max_mm_s, raw))
        dv = max(-g.a_max_mm_s2 * dt, min(g.a_max_mm_s2 * dt, raw - self.output))
        self.output += dv
        return self.output
