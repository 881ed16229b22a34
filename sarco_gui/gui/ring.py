"""Preallocated ring buffer for live plots: appends are O(1), no allocation per sample."""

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

    def __len__(self) -> int:
        return min(self._n, len(self._a))

    def view(self) -> np.ndarray:
        """The rows in time order (a copy only when the buffer has wrapped)."""
        cap = len(self._a)
        if self._n <= cap:
            return self._a[: self._n]
        i = self._n % cap
        return np.concatenate([self._a[i:], self._a[:i]])
