"""A device's clock mapped onto the host's: the offset of the least-delayed recent sample.

A device stamps each sample with its own clock (the motion controller's milliseconds, the force
sensor's sample counter at its fixed rate); the host sees it arrive some time later, delayed by
the transport (a USB-serial adapter's latency timer, the operating system's tty work, a host
stalled by a loaded PC). The delay is never negative and is often close to its minimum, so the
smallest ``t_host - t_device`` over a recent window is the best estimate of the clocks' offset
(the one-way minimum-delay estimator of network time sync), and ``t_device + offset`` places
each sample at the host time it was *taken*, not when a stalled host happened to read it. The
window is short enough to follow the drift of a device's clock (crystals: tens of ppm).
"""

from __future__ import annotations

from collections import deque

__all__ = ["ClockMap"]


class ClockMap:
    """Maps device time to host time (both in seconds).

    Parameters
    ----------
    window : int
        How many recent samples the offset is the minimum over (a sliding-window minimum).
    """

    def __init__(self, window: int = 1000) -> None:
        self.window = window
        self._n = 0
        self._mins: deque[tuple[int, float]] = deque()  # (sample index, offset), increasing

    def add(self, t_device: float, t_host: float) -> float:
        """Take one sample; returns its host time (``t_device`` + the offset so far)."""
        off = t_host - t_device
        q = self._mins
        while q and q[-1][1] >= off:
            q.pop()
        q.append((self._n, off))
        if q[0][0] <= self._n - self.window:
            q.popleft()
        self._n += 1
        return t_device + q[0][1]
