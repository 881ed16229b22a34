"""Preallocated ring buffer for the telemetry a view model holds: appends are O(1), no allocation
per sample."""

from __future__ import annotations

import numpy as np

__all__ = ["RingBuffer"]


class RingBuffer:
    """The last ``capacity`` rows of ``width`` floats (e.g. 15 minutes of 100 Hz telemetry)."""

    def __init__(self, capacity: int, width: int) -> None:
        self._a = np.full((capacity, width), np.nan)
        self._n = 0  # total appended

    def append(self, row) -> None:
        self._a[self._n % len(self._a)] = row
        self._n += 1

    def extend(self, rows) -> None:
        """Append many rows at once (a replayed session's telemetry): one copy, no loop."""
        rows = np.asarray(rows, dtype=np.float64).reshape(-1, self._a.shape[1])
        cap, n = len(self._a), len(rows)
        keep = min(n, cap)  # more rows than the buffer holds: only the newest stay
        where = (self._n + n - keep + np.arange(keep)) % cap
        self._a[where] = rows[n - keep:]
        self._n += n

    @property
    def capacity(self) -> int:
        return len(self._a)

    def __len__(self) -> int:
        return min(self._n, len(self._a))

    def view(self) -> np.ndarray:
        """The rows in time order (a copy only when the buffer has wrapped)."""
        cap = len(self._a)
        if self._n <= cap:
            return self._a[: self._n]
        i = self._n % cap
        return np.concatenate([self._a[i:], self._a[:i]])
