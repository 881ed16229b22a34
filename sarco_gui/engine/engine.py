"""The scan engine: capture → fit → scan as an explicit state machine, in a worker thread.

Commands (start, pause, resume, abort, emergency stop) may come from any thread at any time;
they are requests honoured at the next checkpoint (every control period), except the
emergency stop, which also stops the axes at once from the caller's thread. Out come immutable
records (:mod:`records`) to subscribers; a subscriber that raises is logged and never stops the
scan. Every way out of a run ends with the probe retracted and a ``SessionClosed`` record with
the outcome and its reason.
"""

from __future__ import annotations

import logging
import threading
import uuid
from collections.abc import Callable

import numpy as np

from sarco_gui.config import Config
from sarco_gui.devices.factory import DeviceSet
from sarco_gui.devices.force import GravityModel, calibrate_gravity
from sarco_gui.engine import records as R
from sarco_gui.engine.capture import capture_clouds, fit_captures
from sarco_gui.engine.path import ScanPath, plan_path
from sarco_gui.engine.states import TERMINAL, State, check_transition
from sarco_gui.engine.sweep import Sweeper
from sarco_gui.errors import DeviceError, SarcoError

__all__ = ["ScanEngine", "ScanStopped"]

log = logging.getLogger(__name__)


class ScanStopped(Exception):
    """Raised inside the worker to unwind to the outcome handling."""

    def __init__(self, outcome: str, kind: str, message: str) -> None:
        super().__init__(message)
        self.outcome, self.kind, self.message = outcome, kind, message


class ScanEngine:
    """One scan of one subject on one device set."""

    def __init__(self, devices: DeviceSet, config: Config, *, subject: str = "anonymous",
                 operator: str = "", info: dict | None = None) -> None:
        self.devs = devices
        self.cfg = config
        self.subject, self.operator = subject, operator
        self.info = info or {}
        self.state = State.IDLE
        self.session_id = uuid.uuid4().hex[:12]
        self.gravity = GravityModel()
        self.path: ScanPath | None = None
        self.outcome: tuple[str, str] | None = None
        self._subscribers: list[Callable[[R.Record], None]] = []
        self._pause = threading.Event()
        self._resume = threading.Event()
        self._abort = threading.Event()
        self._estop = threading.Event()
        self.estop_lock = threading.Lock()
        self._pause_reason = "paused by the operator"
        self.pauses = 0  # pauses so far: a step a pause interrupted starts again
        self._thread: threading.Thread | None = None
        self.sweeper = Sweeper(self)

    # --- records --------------------------------------------------------------------------
    def subscribe(self, callback: Callable[[R.Record], None]) -> None:
        self._subscribers.append(callback)

    def emit(self, rec: R.Record) -> None:
        for cb in list(self._subscribers):
            try:
                cb(rec)
            except Exception:  # noqa: BLE001 - a subscriber must never stop a scan
                log.exception("subscriber %r failed on %s", cb, type(rec).__name__)

    def now(self) -> float:
        return self.devs.now()

    def _to(self, new: State, reason: str) -> None:
        check_transition(self.state, new)
        log.info("state %s → %s (%s)", self.state.value, new.value, reason)
        old, self.state = self.state, new
        self.emit(R.StateChanged(self.now(), old.value, new.value, reason))

    def progress(self, stage: str, fraction: float, remaining_s: float | None = None) -> None:
        self.emit(R.ProgressRecord(self.now(), stage, max(0.0, min(1.0, fraction)), remaining_s))

    # --- commands (any thread) ------------------------------------------------------------
    def start(self) -> None:
        if self._thread is not None:
            raise SarcoError("this scan has already been started")
        self._thread = threading.Thread(target=self.run, name="scan-engine", daemon=True)
        self._thread.start()

    def pause(self, reason: str = "paused by the operator") -> None:
        self._pause_reason = reason
        self._pause.set()

    def resume(self) -> None:
        self._resume.set()

    def abort(self) -> None:
        self._abort.set()
        self._resume.set()

    def emergency_stop(self) -> None:
        """Stop every axis now (from this thread), then let the worker retract and close.

        The stop command goes out before the worker learns of it, under ``estop_lock``, which
        the worker's retract takes too: so the drives are never reset and re-enabled for the
        retract before the stop has reached them."""
        with self.estop_lock:
            try:
                self.devs.motion.emergency_stop()
            except DeviceError as exc:
                log.error("e-stop command failed (%s): the worker retries", exc)
            self._estop.set()
            self._resume.set()

    def wait(self, timeout: float | None = None) -> bool:
        if self._thread is not None:
            self._thread.join(timeout)
        return self.state in TERMINAL

    # --- checkpoints ----------------------------------------------------------------------
    def checkpoint(self) -> None:
        """Honour pending requests; called every control period and between steps."""
        if self._estop.is_set():
            raise ScanStopped("emergency-stop", "estop", "emergency stop pressed")
        if self._abort.is_set():
            raise ScanStopped("aborted", "abort", "aborted by the operator")
        if self._pause.is_set() and self.state != State.SWEEP:  # the sweep pauses itself, so
            self._pause.clear()                                 # it can resume where it was
            self.enter_pause(self._pause_reason)

    def enter_pause(self, reason: str) -> None:
        """Lift off, wait for resume (or abort); on resume go back through Approach/Capture.

        The lift-off stops the axes, so the step that was interrupted (a capture move, the
        approach) sees ``pauses`` change and does its move again."""
        here = self.state
        if here not in (State.CAPTURE, State.APPROACH, State.SWEEP):
            self.emit(R.WarningRecord(self.now(), f"cannot pause in {here.value}; continuing"))
            return
        # a Resume pressed before this pause has nothing to resume; an abort (which also sets
        # _resume) pressed during the lift-off must not be lost, so it is checked on its own
        self._resume.clear()
        self.sweeper.lift_off()  # stops every axis: whatever move was under way is cut short
        self.pauses += 1
        self._to(State.PAUSED, reason)
        if self.cfg.scan.headless_pause_aborts and not self.interactive:
            raise ScanStopped("aborted", "pause", f"{reason}; no operator to resume the scan")
        while not (self._resume.is_set() or self._abort.is_set() or self._estop.is_set()):
            self.devs.sleep(self.cfg.scan.control_period_s)
            self.sweeper.watch_streams(in_contact=False)
        self._pause.clear()  # pauses asked for while pausing or paused are answered by this one
        if self._estop.is_set() or self._abort.is_set():
            self.checkpoint()
        back = State.CAPTURE if here == State.CAPTURE else State.APPROACH
        self._to(back, "resumed")

    interactive = False  # the GUI sets this: someone can press Resume

    # --- the run --------------------------------------------------------------------------
    def run(self) -> None:
        """The whole procedure (the worker thread's body; callable directly when headless)."""
        self.emit(R.SessionStarted(self.now(), self.session_id, self._session_info()))
        try:
            self._procedure()
            self.outcome = ("done", "scan complete")
        except ScanStopped as stop:
            self._stop(stop)
        except DeviceError as exc:
            with self.estop_lock:  # an e-stop in flight (its command sent, not yet flagged)
                estop = self._estop.is_set()
            if estop:  # a command refused, or a fault seen, because the axes were just stopped
                self._stop(ScanStopped("emergency-stop", "estop", "emergency stop pressed"))
            else:
                self._stop(ScanStopped("fault", "device", str(exc)))
        except SarcoError as exc:
            self._stop(ScanStopped("fault", "error", str(exc)))
        except Exception as exc:  # noqa: BLE001 - a bug must still leave the probe retracted
            log.exception("engine failure")
            self._stop(ScanStopped("fault", "internal", f"{type(exc).__name__}: {exc}"))
        self.emit(R.SessionClosed(self.now(), *self.outcome))

    def _session_info(self) -> dict:
        import dataclasses  # noqa: PLC0415

        world = self.devs.world
        return {"subject": self.subject, "operator": self.operator,
                "config": dataclasses.asdict(self.cfg),
                "devices": [dataclasses.asdict(s) for s in self.devs.statuses],
                "simulated": None if world is None else {
                    "phantom": world.model.name, "description": world.model.description,
                    "params": world.model.params, "speed": world.info.speed},
                **self.info}

    def _procedure(self) -> None:
        c, m = self.cfg, self.devs.motion
        self._to(State.CONNECTING, "start")
        self.progress("connecting", 0.0)
        from sarco_gui.cloudtools import preload  # noqa: PLC0415

        preload()  # open3d takes a second to import: now, not in the middle of the fit
        self.sweeper.watch_streams(in_contact=False, strict=True)
        self._to(State.HOMING, "devices ready")
        m.enable()
        m.home()
        self.sweeper.wait_motion(60, "homing", 0.02)
        self._to(State.MOVE_TO_SCAN_PLANE, "homed")
        m.move(z=c.capture.scan_z_mm, theta=0.0, psi=0.0)
        self.sweeper.wait_motion(60, "moving to the scan plane", 0.04)
        self.gravity = self._calibrate_gravity()
        self._to(State.CAPTURE, f"at z = {c.capture.scan_z_mm:g} mm")
        caps = self._capture()
        self._to(State.FIT, f"{len(caps)} clouds")
        res = fit_captures(caps, c)
        self.emit(R.FitRecord(self.now(), {**res.fit.to_dict(), "compute_s": res.compute_s},
                              res.cleaned_xyz[:, :2], res.fit.outliers))
        self._check_fit(res)
        self._to(State.PLAN, "fit plausible")
        self.path = plan_path(res.fit, c.scan, self.devs.motion.soft_limits())
        self.emit(R.PathRecord(self.now(), self.path.theta_deg, self.path.r_mm,
                               self.path.psi_deg, c.scan.mode))
        self._to(State.APPROACH, f"{len(self.path.theta_deg)} path points")
        start = self.path.theta_deg[0]
        while True:
            self.sweeper.approach(start)
            self._to(State.SWEEP, "in contact")
            done_at = self.sweeper.sweep(start)
            if done_at is None:
                break
            start = done_at  # paused and resumed: approach again where we stopped
        self._to(State.RETRACT, "sweep complete")
        self.sweeper.retract()
        self._to(State.RETURN_HOME, "retracted")
        m.move(theta=0.0, psi=0.0)
        self.sweeper.wait_motion(60, "returning home", 0.99)
        self._to(State.DONE, "scan complete")
        self.progress("done", 1.0)

    def _calibrate_gravity(self) -> GravityModel:
        """Probe in air at three tilts: least-squares bias and probe weight."""
        forces, angles = [], []
        for psi in (-20.0, 0.0, 20.0):
            self.checkpoint()
            self.devs.motion.move(psi=psi)
            self.sweeper.wait_motion(20, "calibrating the force sensor", 0.05)
            self.devs.sleep(0.15)
            forces.append(self.devs.force.mean_force(0.1))
            st = self.devs.motion.status
            angles.append(st.theta_deg + st.psi_deg)
        self.devs.motion.move(psi=0.0)
        self.sweeper.wait_motion(20, "calibrating the force sensor", 0.05)
        g = calibrate_gravity(np.array(forces), np.array(angles))
        if not 0.05 < g.mass_kg < 2.0:  # a probe weighs a few hundred grams
            raise ScanStopped("fault", "force-calibration",
                              f"force sensor calibration gave a probe of {g.mass_kg:.2f} kg: "
                              "check the sensor and its cable")
        self.emit(R.CalibrationRecord(self.now(), tuple(g.bias_n), g.mass_kg))
        self.progress("force sensor calibrated", 0.06)
        return g

    def _capture(self):
        c = self.cfg
        n = len(c.capture.angles_deg)

        def progress(stage: str, f: float) -> None:
            self.checkpoint()
            if "retrying" in stage:
                self.emit(R.WarningRecord(self.now(), stage))
            self.progress(stage, 0.06 + 0.14 * f)

        caps = capture_clouds(self.devs, c, progress,
                              wait=lambda: self.sweeper.wait_motion(30, "capturing", None),
                              pauses=lambda: self.pauses)
        for i, cap in enumerate(caps):
            self.emit(R.CloudRecord(self.now(), i, cap.theta_deg, cap.z_mm, cap.points_mm))
        self.sweeper.wait_motion(30, "capture done", 0.2)
        if len(caps) != n:
            raise ScanStopped("fault", "capture", f"only {len(caps)} of {n} clouds captured")
        return caps

    def _check_fit(self, res) -> None:
        f, fit = self.cfg.fit, res.fit
        problems = []
        for i, a in enumerate(fit.arcs, 1):
            if not f.min_radius_mm <= a.r <= f.max_radius_mm:
                problems.append(f"arc {i} radius {a.r:.1f} mm outside "
                                f"{f.min_radius_mm:g}–{f.max_radius_mm:g} mm")
        if fit.rms_error_mm > f.max_rms_mm:
            problems.append(f"RMS {fit.rms_error_mm:.2f} mm above {f.max_rms_mm:g} mm")
        if fit.n_fitted < f.min_points:
            problems.append(f"only {fit.n_fitted} points (need {f.min_points})")
        if problems:
            raise ScanStopped("fault", "fit-implausible",
                              "fit implausible, no contact made: " + "; ".join(problems))

    # --- every way out ---------------------------------------------------------------------
    def _stop(self, stop: ScanStopped) -> None:
        log.warning("scan stopping: %s (%s)", stop.message, stop.kind)
        if stop.outcome == "emergency-stop":
            self._to(State.EMERGENCY_STOP, stop.message)
            reaction = "all axes stopped; drives reset and probe retracted"
        elif stop.outcome == "fault":
            self._to(State.FAULT, stop.message)
            reaction = "probe retracted"
        else:
            self._to(State.ABORTING, stop.message)
            reaction = "probe retracted and returned home"
        ok = self.sweeper.safe_retract(after_estop=stop.outcome == "emergency-stop")
        if not ok:
            reaction = "RETRACT FAILED: check the probe before moving the subject"
        if stop.outcome == "aborted" and ok:
            self._to(State.RETRACT, "aborting")
            self._to(State.RETURN_HOME, "retracted")
            try:
                self.devs.motion.move(theta=0.0, psi=0.0)
                self.sweeper.wait_motion(60, "returning home", 1.0, checks=False)
            except DeviceError as exc:
                reaction += f"; return home failed ({exc})"
            self._to(State.DONE, "aborted")
        if stop.kind not in ("abort",):
            self.emit(R.FaultRecord(self.now(), stop.kind, stop.message, reaction))
        self.outcome = (stop.outcome, f"{stop.message} — {reaction}")
