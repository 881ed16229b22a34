"""Each ultrasound frame with the pose and the force at the moment it was taken.

The frame's timestamp is the scanner's; the pose comes from the motion controller's status
lines and the force from the sensor's readings, each placed at the host time it was *taken*
(device time mapped onto the host clock, :class:`~sarco_gui.core.timesync.ClockMap`), not at
the control tick that happened to read it. So a host stalled by a loaded PC, or a tty layer
that holds received bytes back, delays the pose but does not falsify it: a frame whose moment
no status line has reached yet waits (up to :data:`WAIT_S`) for the backlog, and is then
placed between the two status lines around it (linear in θ, ψ and r; 200 status lines a
second on the twin). Only a frame with no status line within :data:`GAP_S` of it is dropped,
with a warning.
"""

from __future__ import annotations

import numpy as np

from sarco_gui.devices.ultrasound import UltrasoundFrame
from sarco_gui.records import FRAME_DROPPED

__all__ = ["GAP_S", "WAIT_S", "FrameTagger"]

GAP_S = 0.04  # status lines further apart than this around a frame: its pose is unknown
WAIT_S = 1.0  # how long (s) a frame waits for the status lines of its moment to arrive


class FrameTagger:
    """Frames waiting for their pose; :meth:`tag` returns those that can be placed."""

    def __init__(self) -> None:
        self.pending: list[UltrasoundFrame] = []
        self.dropped = 0

    def discard(self, ctx) -> None:
        """Forget every frame so far (those from before the sweep are not the scan's)."""
        ctx.devs.ultrasound.frames()
        self.pending = []

    def waiting(self, ctx) -> bool:
        """Frames are waiting whose moment the status lines have not reached yet."""
        if not self.pending:
            return False
        trail = ctx.devs.motion.trail(self.pending[-1].timestamp_s)
        return not trail

    def tag(self, ctx, final: bool = False, fetch: bool = True):
        """``(frame, θ, ψ, r, radial force)`` for each frame that can be placed now, in order;
        a frame that cannot be placed is dropped with a warning (with ``final``: every frame
        still waiting is decided now; ``fetch`` False: only those already waiting)."""
        if fetch:
            self.pending.extend(ctx.devs.ultrasound.frames())
        if not self.pending:
            return []
        since = self.pending[0].timestamp_s - GAP_S
        mt = ctx.devs.motion.trail(since)
        ft = ctx.devs.force.trail(since)
        m_t = np.array([t for t, _ in mt])
        m_p = np.array([(s.theta_deg, s.psi_deg, s.r_mm) for _, s in mt]).reshape(-1, 3)
        f_t = np.array([t for t, _ in ft])
        now, out, keep = ctx.now(), [], []
        for f in self.pending:
            t = f.timestamp_s
            late = len(m_t) == 0 or m_t[-1] < t or len(f_t) == 0 or f_t[-1] < t
            if late and not final and now - t < WAIT_S:
                keep.append(f)
                continue
            pose = _pose_at(m_t, m_p, t)
            k = int(np.argmin(np.abs(f_t - t))) if len(f_t) else -1
            if pose is None or k < 0 or abs(f_t[k] - t) > GAP_S:
                self.dropped += 1
                ctx.warn(f"frame at t = {t:.2f} s has no pose or force within "
                         f"{GAP_S * 1000:.0f} ms: not recorded", FRAME_DROPPED)
                continue
            th, psi, r = pose
            force = ctx.data.gravity.radial(ft[k][1].force, th + psi)
            out.append((f, th, psi, r, force))
        self.pending = keep
        return out


def _pose_at(times: np.ndarray, poses: np.ndarray, t: float):
    """θ, ψ, r at ``t``: between the two status lines around it if they are at most
    :data:`GAP_S` apart, else the nearest within half of that, else None."""
    if len(times) == 0:
        return None
    k = int(np.searchsorted(times, t))
    if 0 < k < len(times) and times[k] - times[k - 1] <= GAP_S:
        t0, t1 = times[k - 1], times[k]
        w = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        return tuple(float(v) for v in poses[k - 1] + w * (poses[k] - poses[k - 1]))
    j = int(np.argmin(np.abs(times - t)))
    if abs(times[j] - t) <= GAP_S / 2:
        return tuple(float(v) for v in poses[j])
    return None
