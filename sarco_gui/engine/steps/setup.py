"""Getting ready: connect, home, move to the scan plane, calibrate the force sensor in air."""

from __future__ import annotations

import numpy as np

from sarco_gui import records as R
from sarco_gui.devices.force import calibrate_gravity
from sarco_gui.engine.context import StepContext
from sarco_gui.engine.steps import Step
from sarco_gui.engine.stops import Stopped
from sarco_gui.records import DeviceKind, FaultKind, Outcome, State

__all__ = ["CalibrateForce", "Connect", "Home", "ScanPlane"]


class Connect(Step):
    """Every stream delivering (the watchdogs, strictly), open3d imported ahead of the fit."""

    state = State.CONNECTING
    typical_s = 0.5

    def run(self, ctx: StepContext) -> str:
        from sarco_gui.cloudtools import preload  # noqa: PLC0415 - open3d: seconds to import

        ctx.progress("connecting", 0.0)
        preload()  # now, not in the middle of the fit
        ctx.control.watch_streams(in_contact=False, strict=True)
        return "devices ready"


class Home(Step):
    state = State.HOMING
    typical_s = 1.0

    def run(self, ctx: StepContext) -> str:
        m = ctx.devs.motion
        m.enable()
        m.home()
        ctx.control.wait_motion(60, "homing", 0.02)
        return "homed"


class ScanPlane(Step):
    """The linear guide to the scan plane, θ and ψ to zero."""

    state = State.MOVE_TO_SCAN_PLANE
    typical_s = 8.0  # the linear guide from home to the scan plane

    def run(self, ctx: StepContext) -> str:
        z = ctx.cfg.capture.scan_z_mm
        ctx.devs.motion.move(z=z, theta=0.0, psi=0.0)
        ctx.control.wait_motion(60, "moving to the scan plane", 0.04)
        return f"at z = {z:g} mm"


class CalibrateForce(Step):
    """Probe in air at a few tilts: least-squares sensor bias and probe weight, so that the
    force the loops see is the radial contact force alone."""

    state = State.CALIBRATE_FORCE
    MASS_RANGE_KG = (0.05, 2.0)  # a probe weighs a few hundred grams

    def expected_s(self, cfg, data) -> float:
        return 0.3 + 1.1 * len(cfg.scan.force_calibration_tilts_deg)

    def run(self, ctx: StepContext) -> str:
        m, wait = ctx.devs.motion, ctx.control.wait_motion
        forces, angles = [], []
        for psi in ctx.cfg.scan.force_calibration_tilts_deg:
            m.move(psi=psi)
            wait(20, "calibrating the force sensor", 0.05)
            ctx.devs.sleep(0.15)  # the sensor's filter settles
            forces.append(ctx.control.mean_force(0.1))
            st = m.status
            angles.append(st.theta_deg + st.psi_deg)
        m.move(psi=0.0)
        wait(20, "calibrating the force sensor", 0.05)
        g = calibrate_gravity(np.array(forces), np.array(angles))
        lo, hi = self.MASS_RANGE_KG
        if not lo < g.mass_kg < hi:
            raise Stopped(Outcome.FAULT, FaultKind.FORCE_CALIBRATION,
                          f"force sensor calibration gave a probe of {g.mass_kg:.2f} kg: "
                          "check the sensor and its cable", DeviceKind.FORCE)
        ctx.data.gravity, ctx.data.calibrated = g, True
        ctx.emit(R.CalibrationRecord(ctx.now(), tuple(g.bias_n), g.mass_kg))
        ctx.progress("force sensor calibrated", 0.06)
        return f"force sensor calibrated (probe {g.mass_kg:.3f} kg)"
