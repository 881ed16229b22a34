"""On the skin: the approach (stand off, make contact, settle the force) and the sweep along
the fitted arcs at a constant radial force, normal to the skin, recording every frame.

The approach is a checkpoint: a pause anywhere in it (which lifts the probe off) starts it
again from its stand-off. The sweep is not: a pause in it rewinds to the approach, which
re-approaches at the θ the sweep last recorded, and the sweep carries on from there.
"""

from __future__ import annotations

import itertools

from sarco_gui import records as R
from sarco_gui.engine.context import StepContext
from sarco_gui.engine.steps import Step
from sarco_gui.engine.stops import PauseRequested, Stopped
from sarco_gui.engine.tagging import WAIT_S, FrameTagger
from sarco_gui.records import FaultKind, Outcome, State
from sarco_gui.vocabulary import DeviceKind

__all__ = ["Approach", "Sweep", "settle"]


def check_depth(ctx: StepContext, r_min_mm: float, when: str = "") -> None:
    """r below ``r_min_mm`` (past the fitted surface) without the force reached: stop r and
    fault — the subject is not where the fit put it."""
    m, sc = ctx.devs.motion, ctx.cfg.scan
    if m.status.r_mm < r_min_mm:
        m.velocity(r=0.0)
        raise Stopped(Outcome.FAULT, FaultKind.NO_CONTACT,
                      f"no skin contact {sc.max_path_deviation_mm:g} mm past the fitted "
                      f"surface{when}: the subject may have moved")


def settle(ctx: StepContext, timeout_s: float, ff_mm_s: float = 0.0,
           r_min_mm: float | None = None) -> bool:
    """Force loop on r alone until within tolerance for ``settle_time_s`` (or a warning at
    ``timeout_s``); r below ``r_min_mm`` is a no-contact fault, as in the approach."""
    c, sc, m = ctx.control, ctx.cfg.scan, ctx.devs.motion
    good_since, t_end = None, ctx.now() + timeout_s
    while ctx.now() < t_end:
        m.velocity(r=c.controller.update(c.force_n, sc.control_period_s, ff_mm_s))
        c.period(in_contact=True)
        if r_min_mm is not None:
            check_depth(ctx, r_min_mm, " while settling")
        if abs(c.force_n - sc.force_setpoint_n) <= sc.settle_tolerance_n:
            good_since = ctx.now() if good_since is None else good_since
            if ctx.now() - good_since >= sc.settle_time_s:
                return True
        else:
            good_since = None
    ctx.warn(f"force did not settle within {timeout_s:g} s ({c.force_n:.2f} N)")
    return False


class Approach(Step):
    """Stand off at the θ the sweep starts (or resumes) from, move in until contact, settle."""

    state = State.APPROACH
    pausable = True
    typical_s = 15.0  # θ and ψ to the start, r in to contact, the force settled

    def run(self, ctx: StepContext) -> str:
        c, sc, m = ctx.control, ctx.cfg.scan, ctx.devs.motion
        theta0 = ctx.data.sweep_from_deg
        r0, psi0, _, _ = ctx.data.path.at(theta0)
        r_min = r0 - sc.max_path_deviation_mm  # deeper than this: the skin is not where fitted
        m.move(theta=theta0, psi=psi0, r=min(r0 + sc.approach_standoff_mm, sc.retract_r_mm))
        c.wait_motion(30, "approaching the skin", 0.22)
        c.controller.reset()
        ctx.progress("making contact", 0.23)
        while c.force_n < sc.contact_threshold_n:
            m.velocity(r=-sc.approach_speed_mm_s)
            c.period(in_contact=True)
            check_depth(ctx, r_min)
        settle(ctx, sc.settle_timeout_s, r_min_mm=r_min)
        return "in contact"


class Sweep(Step):
    """θ from where the approach made contact to the end of the path, continuously or in the
    paper's steps. Resumes (after a pause and a new approach) from the last θ it recorded."""

    state = State.SWEEP
    pausable = True
    checkpoint = False

    STEPWISE_POINT_S = 5.0  # a step of θ, ψ normal, the force settled (≤ 3 s), a frame

    def __init__(self) -> None:
        self.frame_index = 0  # frames recorded so far, over every resumption
        self.thetas: list[float] = []  # their θ, for the coverage check at the end
        self.tagger = FrameTagger()

    def expected_s(self, cfg, data) -> float:
        sc = cfg.scan
        start = sc.theta_start_deg if data.sweep_from_deg is None else data.sweep_from_deg
        span = max(sc.theta_end_deg - start, 0.0)
        if sc.mode == "stepwise":
            return (span / sc.theta_step_deg + 1) * self.STEPWISE_POINT_S
        return span / sc.sweep_speed_deg_s

    def run(self, ctx: StepContext) -> str:
        if self.tagger.pending:  # taken before a pause: placed now that their poses are in
            self._frames(ctx, final=True, fetch=False)
        self.tagger.discard(ctx)  # frames from before the sweep (or the re-approach): not ours
        if ctx.cfg.scan.mode == "stepwise":
            self._stepwise(ctx)
        else:
            self._continuous(ctx)
        t_end = ctx.now()
        for _ in range(int(WAIT_S / ctx.cfg.scan.control_period_s)):
            # the frames of the sweep's last moments (an image latency away) and their status
            # lines still on the way
            if not self.tagger.waiting(ctx, until_s=t_end):
                break
            ctx.control.still_period()  # still on the skin
        self._frames(ctx, final=True)
        self._check_coverage(ctx)
        return "sweep complete"

    def _check_coverage(self, ctx: StepContext) -> None:
        """A sweep is complete only with a frame at least every ``max_frame_gap_deg`` of θ
        from its start to its end: no frame at all, or a wider gap, is a fault that says
        where (never "done" with a hole in the data)."""
        sc = ctx.cfg.scan
        th = sorted(self.thetas)
        if not th:
            raise Stopped(Outcome.FAULT, FaultKind.INCOMPLETE,
                          "the sweep recorded no ultrasound frame", DeviceKind.ULTRASOUND)
        edges = [sc.theta_start_deg, *th, sc.theta_end_deg]
        gaps = [(b - a, a, b) for a, b in itertools.pairwise(edges)]
        width, a, b = max(gaps)
        if width > sc.max_frame_gap_deg + 1e-6:
            raise Stopped(Outcome.FAULT, FaultKind.INCOMPLETE,
                          f"the sweep recorded {len(th)} frames but none over θ {a:.1f} … "
                          f"{b:.1f}° (it needs one at least every {sc.max_frame_gap_deg:g}°)",
                          DeviceKind.ULTRASOUND)

    # --- pauses of the sweep's own ---------------------------------------------------------
    def _subject_moved(self, ctx: StepContext) -> str | None:
        sc, h = ctx.cfg.scan, ctx.control.history
        if len(h) >= 6 and abs(h[-1][4] - h[-6][4]) > sc.subject_jump_n:
            return (f"the subject moved: force jumped {h[-6][4]:.1f} → {h[-1][4]:.1f} N "
                    "within 50 ms")
        st = ctx.devs.motion.status
        r_path, *_ = ctx.data.path.at(st.theta_deg)
        if abs(st.r_mm - r_path) > sc.max_path_deviation_mm:
            return (f"the subject moved: the skin is {st.r_mm - r_path:+.1f} mm from the "
                    "fitted arc")
        return None

    def _pause_if_moved(self, ctx: StepContext) -> None:
        why = self._subject_moved(ctx)
        if why:
            ctx.devs.motion.velocity(theta=0.0, psi=0.0, r=0.0)
            raise PauseRequested(why)

    # --- the two ways of sweeping ----------------------------------------------------------
    def _continuous(self, ctx: StepContext) -> None:
        c, sc, m, path = ctx.control, ctx.cfg.scan, ctx.devs.motion, ctx.data.path
        end, span = sc.theta_end_deg, sc.theta_end_deg - sc.theta_start_deg
        while (th := (st := m.status).theta_deg) < end - 1e-3:
            ctx.data.sweep_from_deg = th  # a pause from here on resumes here
            speed = sc.sweep_speed_deg_s * c.slow
            speed = min(speed, max((end - th) / 0.2, 0.05))  # ease into the end point
            r_p, _, dpsi, dr = path.at(th)
            psi_p = path.normal_psi(th, st.r_mm)  # normal where the face is, pressed in
            v_psi = dpsi * speed + 8.0 * (psi_p - st.psi_deg)
            v_r = c.controller.update(c.force_n, sc.control_period_s, dr * speed)
            m.velocity(theta=speed, psi=v_psi, r=v_r)
            c.period(in_contact=True)
            self._frames(ctx)
            ctx.progress(f"sweeping θ = {th:.1f}°", 0.25 + 0.7 * (th - sc.theta_start_deg) / span,
                         (end - th) / speed)
            self._pause_if_moved(ctx)
        m.velocity(theta=0.0, psi=0.0, r=0.0)
        m.stop()

    def _stepwise(self, ctx: StepContext) -> None:
        """The paper's sequence: step θ by 0.5°, set ψ normal, then settle the force on r."""
        c, sc, m, path = ctx.control, ctx.cfg.scan, ctx.devs.motion, ctx.data.path
        span = sc.theta_end_deg - sc.theta_start_deg
        for th in path.theta_deg[path.theta_deg >= ctx.data.sweep_from_deg - 1e-9]:
            ctx.data.sweep_from_deg = float(th)  # a pause redoes this point
            r_p, psi_p, _, _ = path.at(th)
            st = m.status
            # r follows the arc's change over the step, so the indentation (and the force)
            # barely changes while θ moves; the force loop then trims what is left
            r_was, _, _, _ = path.at(st.theta_deg)
            m.velocity(r=0.0)
            m.move(theta=float(th), r=st.r_mm + (r_p - r_was))
            c.wait_motion(10, f"stepping to θ = {th:.1f}°",
                          0.25 + 0.7 * (th - sc.theta_start_deg) / span)
            m.move(psi=path.normal_psi(float(th), m.status.r_mm))  # normal where the face is
            c.wait_motion(10, f"normal at θ = {th:.1f}°", 0.25)
            settle(ctx, sc.point_settle_timeout_s)
            self._frames(ctx)
            self._pause_if_moved(ctx)
        m.velocity(r=0.0)

    def _frames(self, ctx: StepContext, final: bool = False, fetch: bool = True) -> None:
        """Record every ultrasound frame with the pose and force at its acquisition."""
        for f, th, psi, r, force, gap in self.tagger.tag(ctx, final, fetch):
            self.frame_index += 1
            self.thetas.append(th)
            ctx.emit(R.FrameRecord(f.timestamp_s, self.frame_index, th, psi, r, force, f.image,
                                   f.spacing_mm, f.truth, t_arrival_s=f.arrival_s,
                                   t_sender_s=f.sender_s, pose_gap_ms=gap * 1000.0,
                                   sim_truth=f.true_pose))
