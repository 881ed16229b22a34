"""Inject one simulated fault at the stage of a scan where it matters (``sarco scan --fault``):
camera faults during the capture, everything else a few seconds into the sweep.

Part of the twin: it watches the engine's records (it subscribes like any display) and acts on
the simulated world, or presses the operator's e-stop. The engine knows nothing of it.
"""

from __future__ import annotations

from sarco_gui import records as R
from sarco_gui.devices.sim.world import SimWorld
from sarco_gui.records import State

__all__ = ["FaultInjector"]


class FaultInjector:
    def __init__(self, world: SimWorld, fault: str, after_s: float = 5.0) -> None:
        self.world, self.fault, self.after_s = world, fault, after_s
        self.engine = None
        self.injected_at: float | None = None
        self._sweep_t: float | None = None

    def attach(self, engine) -> None:
        """``engine``: anything with ``subscribe(callback)`` and ``emergency_stop()``."""
        self.engine = engine
        engine.subscribe(self)

    def __call__(self, rec: R.Record) -> None:
        if self.injected_at is not None:
            return
        if isinstance(rec, R.StateChanged):
            if rec.new == State.CAPTURE and self.fault == "camera-drop":
                self._inject(rec.t_s)
            elif rec.new == State.SWEEP and self._sweep_t is None:
                self._sweep_t = rec.t_s
        elif (isinstance(rec, R.TelemetryRecord) and self._sweep_t is not None
              and rec.t_s >= self._sweep_t + self.after_s and self.fault != "camera-drop"):
            self._inject(rec.t_s)

    def _inject(self, t: float) -> None:
        self.injected_at = t
        if self.fault == "estop":
            self.engine.emergency_stop()  # the operator's button
        elif self.fault == "subject-moves":
            self.world.inject(self.fault, shift_mm=(0.0, 2.5))  # a clear jump, below the hard limit
        elif self.fault == "force-spike":
            self.world.inject(self.fault, newtons=15.0, duration_s=0.03)
        elif self.fault == "force-dropout":  # longer than the watchdog's limit (about 1 s):
            self.world.inject(self.fault, duration_s=3.0)  # a shorter one is only a hold
        else:
            self.world.inject(self.fault)

    def report(self) -> dict:
        return {"fault": self.fault, "injected_at_s": self.injected_at}
