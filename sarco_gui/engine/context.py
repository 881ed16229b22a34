"""What a step may use: the devices, the configuration, the record emitter, ``check()``, the
control loop and the data the steps before it produced — never the engine itself.

A step interrupts itself only through the two exceptions of :mod:`stops`, raised by
:meth:`StepContext.check` (or by the step for a reason of its own): :class:`Stopped` ends the
run (abort, e-stop, a fault), :class:`PauseRequested` hands the engine a pause, which lifts
off, waits and then runs the procedure again from its last checkpoint step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from sarco_gui import records as R
from sarco_gui.config import Config
from sarco_gui.devices.factory import DeviceSet
from sarco_gui.devices.force import GravityModel
from sarco_gui.engine.control import Control
from sarco_gui.engine.stops import PauseRequested, Stopped
from sarco_gui.records import State

__all__ = ["PauseRequested", "RunData", "StepContext", "Stopped"]


@dataclass
class RunData:
    """What steps hand on to the steps after them."""

    gravity: GravityModel = field(default_factory=GravityModel)
    calibrated: bool = False  # the gravity model has been fitted (the force is radial)
    captures: list = field(default_factory=list)  # core.pointcloud.Capture, in capture order
    fit: object = None  # core.fitting.ArcsFit
    path: object = None  # engine.path.ScanPath
    sweep_from_deg: float | None = None  # where the next approach and sweep start


class StepContext:
    """The narrow view of a run that steps get.

    Parameters
    ----------
    devices, config
        The opened devices and the configuration of the run.
    emit
        Hands a record to the subscribers.
    check
        Honours pending commands: raises :class:`Stopped` (abort, e-stop, a failed critical
        subscriber) or :class:`PauseRequested` (in a pausable step); returns otherwise.
    state
        The engine's current state.
    """

    def __init__(self, devices: DeviceSet, config: Config, emit: Callable[[R.Record], None],
                 check: Callable[[], None], state: Callable[[], State]) -> None:
        self.devs, self.cfg, self.emit, self.check = devices, config, emit, check
        self._state = state
        self.data = RunData()
        self.control = Control(self)

    @property
    def state(self) -> State:
        return self._state()

    def now(self) -> float:
        return self.devs.now()

    def progress(self, stage: str, fraction: float, remaining_s: float | None = None) -> None:
        self.emit(R.ProgressRecord(self.now(), stage, max(0.0, min(1.0, fraction)), remaining_s))

    def warn(self, message: str) -> None:
        self.emit(R.WarningRecord(self.now(), message))
