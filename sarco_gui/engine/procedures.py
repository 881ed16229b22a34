"""Procedures: lists of steps the engine runs. A new procedure (a calibration, a daily check)
is a new list."""

from __future__ import annotations

import numpy as np

from sarco_gui.config import Config
from sarco_gui.core.fitting import ArcsFit
from sarco_gui.engine.context import RunData
from sarco_gui.engine.steps import Step
from sarco_gui.engine.steps.capture import Capture, Fit, Plan, UseFit
from sarco_gui.engine.steps.contact import Approach, Sweep
from sarco_gui.engine.steps.leave import Retract, ReturnHome
from sarco_gui.engine.steps.setup import CalibrateForce, Connect, Home, ScanPlane

__all__ = ["expected_s", "scan_procedure", "scan_with_fit"]


def _setup() -> list[Step]:
    return [Connect(), Home(), ScanPlane(), CalibrateForce()]


def _contact() -> list[Step]:
    return [Plan(), Approach(), Sweep(), Retract(), ReturnHome()]


def scan_procedure(cfg: Config) -> list[Step]:
    """The whole scan: set-up, a capture per angle, fit, plan, approach, sweep, leave."""
    angles = cfg.capture.angles_deg
    captures = [Capture(a, i, len(angles)) for i, a in enumerate(angles)]
    return [*_setup(), *captures, Fit(), *_contact()]


def expected_s(cfg: Config, procedure: list[Step] | None = None) -> float:
    """How long a whole run of ``procedure`` (default: the scan) should take, in device
    seconds: what the window shows as the time left when Start is pressed."""
    data = RunData()
    return sum(s.expected_s(cfg, data) for s in procedure or scan_procedure(cfg))


def scan_with_fit(fit: ArcsFit, points_xy: np.ndarray) -> list[Step]:
    """A scan that sweeps arcs fitted before (no capture): a re-scan of the same subject in
    the same position, and the tests that start at the approach."""
    return [*_setup(), UseFit(fit, points_xy), *_contact()]
