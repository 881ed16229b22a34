"""The engine's control loops: safety checks every period, approach, sweep, lift-off, retract.

Every loop runs at the control period on the device set's clock and calls :meth:`Sweeper.tick`,
which reads the axes and the force, emits telemetry, and enforces the force limits and the
stream watchdogs; the engine's checkpoint then honours pause, abort and emergency stop.
"""

from __future__ import annotations

import logging
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from sarco_gui.core.force_control import RadialForceController
from sarco_gui.engine import records as R
from sarco_gui.errors import DeviceError

if TYPE_CHECKING:  # pragma: no cover
    from sarco_gui.engine.engine import ScanEngine

__all__ = ["Sweeper"]

log = logging.getLogger(__name__)
R_RETRACTED_MM = 180.0  # the r axis's home: well clear of any thigh
US_WATCHDOG_MIN_S = 0.35  # the twin streams at 10 fps by default: three frame periods


class Sweeper:
    def __init__(self, engine: ScanEngine) -> None:
        self.e = engine
        self.controller = RadialForceController(engine.cfg.scan.force_setpoint_n)
        self.force_n = 0.0
        # 2 s of (t, θ, ψ, r, F) to tag frames with the pose and force at their timestamp
        self._history: deque[tuple[float, float, float, float, float]] = deque(maxlen=200)
        self._soft_warned = False
        self.slow = 1.0
        self.frame_index = 0

    # --- every period -------------------------------------------------------------------------
    def tick(self, state: str | None = None, checks: bool = True):
        """Read the axes and the force, emit telemetry; with ``checks``, enforce the limits."""
        e, sc = self.e, self.e.cfg.scan
        st = e.devs.motion.status
        w = e.devs.force.latest
        if st is None or w is None:
            raise DeviceError("no data yet from the motion controller or the force sensor")
        phi = st.theta_deg + st.psi_deg
        self.force_n = e.gravity.radial(w.force, phi)
        t = e.now()
        self._history.append((t, st.theta_deg, st.psi_deg, st.r_mm, self.force_n))
        e.emit(R.TelemetryRecord(t, state or e.state.value, st.z_mm, st.r_mm, st.theta_deg,
                                 st.psi_deg, self.force_n, sc.force_setpoint_n))
        if not checks:
            return st
        if self.force_n > sc.force_hard_limit_n:
            self._emergency_retract()
            from sarco_gui.engine.engine import ScanStopped  # noqa: PLC0415

            raise ScanStopped("fault", "force-limit",
                              f"radial force {self.force_n:.1f} N above the hard limit "
                              f"{sc.force_hard_limit_n:g} N")
        if self.force_n > sc.force_soft_limit_n:
            self.slow = 0.3
            if not self._soft_warned:
                self._soft_warned = True
                e.emit(R.WarningRecord(t, f"radial force {self.force_n:.1f} N above the soft "
                                          f"limit {sc.force_soft_limit_n:g} N: slowing down"))
        elif self.force_n < sc.force_soft_limit_n * 0.8:
            self.slow, self._soft_warned = 1.0, False
        if st.flag("estop"):
            from sarco_gui.engine.engine import ScanStopped  # noqa: PLC0415

            raise ScanStopped("emergency-stop", "estop", "emergency stop (controller input)")
        if st.flag("fault"):
            raise DeviceError(f"motion controller fault {st.fault}")
        return st

    def watch_streams(self, in_contact: bool, strict: bool = False) -> None:
        """The watchdogs: no data from a stream for ``watchdog_s`` → fault (and retract)."""
        e, limit = self.e, self.e.cfg.scan.watchdog_s
        from sarco_gui.engine.engine import ScanStopped  # noqa: PLC0415

        if strict:  # at connection: give every stream a moment to start
            e.devs.sleep(max(limit, 0.2))
        for name, age, lim in (("motion controller", e.devs.motion.status_age_s(), limit),
                               ("force sensor", e.devs.force.age_s(), limit),
                               ("ultrasound", e.devs.ultrasound.age_s(),
                                max(limit, US_WATCHDOG_MIN_S) if (in_contact or strict)
                                else np.inf)):
            if age > lim:
                if in_contact:
                    self._emergency_retract()
                raise ScanStopped("fault", "watchdog",
                                  f"no data from the {name} for {min(age, 99):.2f} s "
                                  f"(limit {lim:g} s)")

    def _emergency_retract(self) -> None:
        try:
            self.e.devs.motion.velocity(r=self.controller.gains.v_max_mm_s * 3)
        except DeviceError as exc:
            log.error("immediate retract command failed: %s", exc)

    def period(self, in_contact: bool) -> None:
        sc = self.e.cfg.scan
        self.e.devs.sleep(sc.control_period_s)
        self.tick()
        self.watch_streams(in_contact)
        self.e.checkpoint()

    def wait_motion(self, timeout_s: float, stage: str, fraction: float | None,
                    checks: bool = True) -> None:
        """Wait for the axes to come to rest, ticking and honouring commands meanwhile
        (``fraction`` None: report no progress of its own)."""
        m, e = self.e.devs.motion, self.e
        fresh_ms = m.fresh_after_ms()
        t_end = e.now() + timeout_s
        if fraction is not None:
            e.progress(stage, fraction)
        while True:
            e.devs.sleep(e.cfg.scan.control_period_s)
            if checks:
                st = self.tick()
                self.watch_streams(in_contact=False)
                e.checkpoint()
            else:  # leaving the skin after a fault: record, but let nothing stop the retract
                try:
                    st = self.tick(checks=False)
                except DeviceError:
                    st = m.status
            if st is not None and st.flag("fault"):
                raise DeviceError(f"motion controller fault {st.fault}")
            if m.at_rest(st, fresh_ms):
                return
            if e.now() > t_end:
                raise DeviceError(f"{stage}: axes still moving after {timeout_s:g} s")

    # --- approach ----------------------------------------------------------------------------
    def approach(self, theta0: float) -> None:
        """Stand off, then move in until contact, then settle the force at the set point. A
        pause on the way (it lifts off and stops the axes) starts the approach again."""
        while not self._approach_once(theta0, self.e.pauses):
            pass

    def _approach_once(self, theta0: float, pauses: int) -> bool:
        """One try; False when a pause (the engine's count is no longer ``pauses``) cut it
        short."""
        e, sc, m = self.e, self.e.cfg.scan, self.e.devs.motion

        def paused() -> bool:
            return e.pauses != pauses

        r0, psi0, _, _ = e.path.at(theta0)
        r_min = r0 - sc.max_path_deviation_mm  # deeper than this: the skin is not where fitted
        m.move(theta=theta0, psi=psi0, r=min(r0 + sc.approach_standoff_mm, R_RETRACTED_MM))
        self.wait_motion(30, "approaching the skin", 0.22)
        if paused():  # the move to the stand-off was cut short
            return False
        self.controller.reset()
        e.progress("making contact", 0.23)
        while self.force_n < sc.contact_threshold_n:
            m.velocity(r=-sc.approach_speed_mm_s)
            self.period(in_contact=True)
            if paused():
                return False
            self._check_depth(r_min)
        self.settle(timeout_s=10.0, paused=paused, r_min_mm=r_min)
        return not paused()  # lifted off while settling: make contact again

    def _check_depth(self, r_min_mm: float, when: str = "") -> None:
        """r below ``r_min_mm`` (past the fitted surface) without the force reached: stop r
        and fault — the subject is not where the fit put it."""
        m, sc = self.e.devs.motion, self.e.cfg.scan
        if m.status.r_mm < r_min_mm:
            from sarco_gui.engine.engine import ScanStopped  # noqa: PLC0415

            m.velocity(r=0.0)
            raise ScanStopped("fault", "no-contact",
                              f"no skin contact {sc.max_path_deviation_mm:g} mm past the "
                              f"fitted surface{when}: the subject may have moved")

    def settle(self, timeout_s: float, ff_mm_s: float = 0.0, paused=None,
               r_min_mm: float | None = None) -> bool:
        """Force loop on r alone until within tolerance for settle_time_s (or timeout).

        ``paused()`` true ends it at once (a pause lifted the probe off: there is nothing to
        settle); r below ``r_min_mm`` is a no-contact fault, as in the approach."""
        e, sc, m = self.e, self.e.cfg.scan, self.e.devs.motion

        good_since, t_end = None, e.now() + timeout_s
        while e.now() < t_end:
            v = self.controller.update(self.force_n, sc.control_period_s, ff_mm_s)
            m.velocity(r=v)
            self.period(in_contact=True)
            if paused is not None and paused():
                return False
            if r_min_mm is not None:
                self._check_depth(r_min_mm, " while settling")
            if abs(self.force_n - sc.force_setpoint_n) <= sc.settle_tolerance_n:
                good_since = e.now() if good_since is None else good_since
                if e.now() - good_since >= sc.settle_time_s:
                    return True
            else:
                good_since = None
        e.emit(R.WarningRecord(e.now(), f"force did not settle within {timeout_s:g} s "
                                        f"({self.force_n:.2f} N)"))
        return False

    # --- sweep -------------------------------------------------------------------------------
    def sweep(self, theta0: float) -> float | None:
        """Sweep from θ0 to the end. Returns None when done, or the θ to resume from after a
        pause (the engine re-approaches there)."""
        self.e.devs.ultrasound.frames()  # frames from before the sweep are not the scan's
        if self.e.cfg.scan.mode == "stepwise":
            return self._sweep_stepwise(theta0)
        return self._sweep_continuous(theta0)

    def _pause_requested(self) -> str | None:
        e, sc = self.e, self.e.cfg.scan
        if e._pause.is_set():
            e._pause.clear()
            return e._pause_reason
        h = self._history
        if len(h) >= 6 and abs(h[-1][4] - h[-6][4]) > sc.subject_jump_n:
            return (f"the subject moved: force jumped {h[-6][4]:.1f} → {h[-1][4]:.1f} N "
                    "within 50 ms")
        st = e.devs.motion.status
        r_path, *_ = e.path.at(st.theta_deg)
        if abs(st.r_mm - r_path) > sc.max_path_deviation_mm:
            return (f"the subject moved: the skin is {st.r_mm - r_path:+.1f} mm from the "
                    "fitted arc")
        return None

    def _sweep_continuous(self, theta0: float) -> float | None:
        e, sc, m = self.e, self.e.cfg.scan, self.e.devs.motion
        end = sc.theta_end_deg
        span = end - sc.theta_start_deg
        while True:
            st = m.status
            th = st.theta_deg
            if th >= end - 1e-3:
                break
            speed = sc.sweep_speed_deg_s * self.slow
            speed = min(speed, max((end - th) / 0.2, 0.05))  # ease into the end point
            r_p, psi_p, dpsi, dr = e.path.at(th)
            v_psi = dpsi * speed + 8.0 * (psi_p - st.psi_deg)
            v_r = self.controller.update(self.force_n, sc.control_period_s, dr * speed)
            m.velocity(theta=speed, psi=v_psi, r=v_r)
            self.period(in_contact=True)
            self._frames()
            frac = (th - sc.theta_start_deg) / span
            e.progress(f"sweeping θ = {th:.1f}°", 0.25 + 0.7 * frac, (end - th) / speed)
            why = self._pause_requested()
            if why:
                m.velocity(theta=0.0, psi=0.0, r=0.0)
                e.enter_pause(why)
                return m.status.theta_deg
        m.velocity(theta=0.0, psi=0.0, r=0.0)
        m.stop()
        self._frames()
        return None

    def _sweep_stepwise(self, theta0: float) -> float | None:
        """The paper's sequence: step θ by 0.5°, set ψ normal, then settle the force on r."""
        e, sc, m = self.e, self.e.cfg.scan, self.e.devs.motion
        thetas = e.path.theta_deg[e.path.theta_deg >= theta0 - 1e-9]
        span = sc.theta_end_deg - sc.theta_start_deg
        for th in thetas:
            r_p, psi_p, _, _ = e.path.at(th)
            st = m.status
            # r follows the arc's change over the step, so the indentation (and the force)
            # barely changes while θ moves; the force loop then trims what is left
            r_was, _, _, _ = e.path.at(st.theta_deg)
            m.velocity(r=0.0)
            m.move(theta=float(th), r=st.r_mm + (r_p - r_was))
            self.wait_motion(10, f"stepping to θ = {th:.1f}°", 0.25 + 0.7 *
                             (th - sc.theta_start_deg) / span)
            m.move(psi=psi_p)
            self.wait_motion(10, f"normal at θ = {th:.1f}°", 0.25)
            self.settle(timeout_s=3.0)
            self._frames()
            why = self._pause_requested()
            if why:
                m.velocity(r=0.0)
                e.enter_pause(why)
                return float(th)
        m.velocity(r=0.0)
        return None

    def _frames(self) -> None:
        """Queue every ultrasound frame with the pose and force nearest its timestamp."""
        e = self.e
        hist = list(self._history)
        if not hist:
            return
        times = np.array([h[0] for h in hist])
        for f in e.devs.ultrasound.frames():
            k = int(np.argmin(np.abs(times - f.timestamp_s)))
            if abs(times[k] - f.timestamp_s) > 2 * e.cfg.scan.control_period_s + 0.02:
                e.emit(R.WarningRecord(e.now(), f"frame at t = {f.timestamp_s:.2f} s has no "
                                                "pose within 40 ms: not recorded"))
                continue
            _, th, psi, r, force = hist[k]
            self.frame_index += 1
            e.emit(R.FrameRecord(f.timestamp_s, self.frame_index, th, psi, r, force, f.image,
                                 f.spacing_mm, f.truth))

    # --- leaving the skin ----------------------------------------------------------------------
    def lift_off(self) -> None:
        m, sc = self.e.devs.motion, self.e.cfg.scan
        m.velocity(theta=0.0, psi=0.0, r=0.0)
        st = m.status
        m.move(r=min(st.r_mm + sc.lift_off_mm, R_RETRACTED_MM))
        self.wait_motion(20, "lifting off", 0.5, checks=False)

    def retract(self) -> None:
        self.e.devs.motion.move(r=R_RETRACTED_MM)
        self.wait_motion(30, "retracting", 0.96, checks=False)

    def safe_retract(self, after_estop: bool) -> bool:
        """Retract whatever happened; True when the probe is confirmed away from the skin."""
        m = self.e.devs.motion

        def reenable() -> None:
            with self.e.estop_lock:  # the stop has reached the drives before this
                m.reset()
                m.enable()

        try:
            if after_estop or (m.status is not None and not m.status.flag("enabled")):
                reenable()
            try:
                m.velocity(theta=0.0, psi=0.0, r=0.0)
            except DeviceError as exc:  # the drives were stopped after the status we read
                log.warning("retract: %s; resetting the drives and retrying", exc)
                reenable()
                m.velocity(theta=0.0, psi=0.0, r=0.0)
            m.move(r=R_RETRACTED_MM)
            self.wait_motion(30, "retracting", 0.97, checks=False)
            return m.status is not None and m.status.r_mm >= R_RETRACTED_MM - 1.0
        except DeviceError as exc:
            log.error("retract failed: %s", exc)
            return False
