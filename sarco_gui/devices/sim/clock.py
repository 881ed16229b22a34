"""One simulated clock for every simulated device.

The twins' physics (axis motion, tissue contact, sensor drift) advances in fixed steps of
simulated time, and each twin registers a *stepper* that the clock calls for every step.

``speed=1``
    Real time: a background thread steps the world to keep up with the wall clock.
``speed=N``
    N times faster than real time, same thread.
``speed=None`` (``--speed max``)
    As fast as possible, in lockstep: time advances only when the controlling thread (the scan
    engine, the CLI) calls :meth:`SimClock.sleep`, which runs the steps inline and returns at
    once. Status streams are written as the steps run, so after ``sleep(dt)`` the host finds
    ``dt`` worth of data waiting. Exactly one thread should pace the clock this way.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

__all__ = ["SimClock", "parse_speed"]

Stepper = Callable[[float, float], None]  # (t_s after the step, dt_s)


def parse_speed(text: str | float | None) -> float | None:
    """``"max"`` → None, ``"10"`` → 10.0; raises ValueError for anything else."""
    if text is None or (isinstance(text, str) and text.strip().lower() == "max"):
        return None
    v = float(text)
    if not 0.01 <= v <= 1000:
        raise ValueError(f"speed must be between 0.01 and 1000, or 'max'; got {text}")
    return v


class SimClock:
    """Simulated time in seconds, shared by all twins."""

    def __init__(self, speed: float | None = 1.0, step_s: float = 0.001) -> None:
        self.speed = speed
        self.step_s = step_s
        self._t = 0.0
        self._steppers: list[Stepper] = []
        self._syncs: list[Callable[[], None]] = []
        self._lock = threading.RLock()
        self._advanced = threading.Condition(self._lock)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.errors: list[BaseException] = []

    @property
    def lockstep(self) -> bool:
        return self.speed is None

    def now(self) -> float:
        """Simulated seconds since the clock started."""
        return self._t

    def register(self, stepper: Stepper) -> None:
        with self._lock:
            self._steppers.append(stepper)

    def unregister(self, stepper: Stepper) -> None:
        with self._lock:
            if stepper in self._steppers:
                self._steppers.remove(stepper)
            if stepper in self._syncs:
                self._syncs.remove(stepper)

    def register_sync(self, wait: Callable[[], None]) -> None:
        """In lockstep mode, ``wait()`` runs after each :meth:`sleep` until the host has taken
        what the twins wrote (see :class:`~sarco_gui.devices.sim.pty.PtyServer`), so the host
        never falls behind simulated time. The in-memory link registers none: it delivers as
        the twins write."""
        with self._lock:
            self._syncs.append(wait)

    def _step_to(self, target: float) -> None:
        with self._lock:
            while self._t + 1e-12 < target:
                dt = min(self.step_s, target - self._t)
                self._t += dt
                for s in list(self._steppers):
                    try:
                        s(self._t, dt)
                    except Exception as exc:  # noqa: BLE001 - a twin's bug must not stop time
                        self.errors.append(exc)
            self._advanced.notify_all()

    def sleep(self, dt: float) -> None:
        """Let ``dt`` simulated seconds pass."""
        if dt <= 0:
            return
        if self.lockstep:
            self._step_to(self._t + dt)
            for wait in list(self._syncs):
                wait()
            return
        target = self._t + dt
        with self._lock:
            while self._t + 1e-12 < target and not self._stop.is_set():
                self._advanced.wait(timeout=0.05)

    def start(self) -> SimClock:
        """Start the background thread (not needed, and not started, in lockstep mode)."""
        if self.lockstep or self._thread is not None:
            return self
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="sim-clock", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        wall0, t0 = time.monotonic(), self._t
        while not self._stop.is_set():
            target = t0 + (time.monotonic() - wall0) * self.speed
            # never fall more than 50 ms of sim time behind in one go (a stalled machine)
            self._step_to(min(target, self._t + 0.05))
            time.sleep(0.001)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
            self._thread = None
        with self._lock:
            self._advanced.notify_all()
