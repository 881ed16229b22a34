"""The engine's logic — states, steps, checkpoints, pause/resume, abort, e-stop, every fault
path, a failing session writer — on the instant fakes (tests/fakes.py): each whole procedure
takes well under a second. What only the faithful twin can show (control quality, transports,
the controller's own watchdog) is in test_scan.py, test_safety.py and tests/devices."""

import dataclasses
import threading

import numpy as np
import pytest

from sarco_gui import records as R
from sarco_gui.config import Config
from sarco_gui.engine.engine import ScanEngine
from sarco_gui.engine.procedures import scan_procedure
from sarco_gui.engine.steps.contact import Approach, Sweep
from sarco_gui.records import DeviceKind, FaultKind, Outcome, State
from sarco_gui.runner import run_scan
from sarco_gui.store.catalog import open_session
from tests.fakes import instant_devices

SC = Config().scan
RETRACTED = SC.retract_r_mm - 1.0


def config(**scan) -> Config:
    cfg = Config()
    return dataclasses.replace(cfg, scan=dataclasses.replace(cfg.scan, **scan))


SHORT = dict(theta_start_deg=-20.0, theta_end_deg=0.0)


class Run:
    """One procedure on the fakes, written by the session writer; ``records`` kept."""

    def __init__(self, folder, cfg=None, subscribers=(), devs=None, **engine_kw):
        self.cfg = cfg or config(**SHORT)
        self.devs = devs or instant_devices()
        self.records: list[R.Record] = []
        self.folder = folder
        self.engine = run_scan(self.devs, self.cfg, folder,
                               subscribers=(self.records.append, *subscribers), **engine_kw)

    def of(self, kind):
        return [r for r in self.records if isinstance(r, kind)]

    @property
    def states(self) -> list[str]:
        return [r.new for r in self.of(R.StateChanged)]

    @property
    def r_final(self) -> float:
        return self.devs.motion.pos["r"]


def when(pred, action):
    """A subscriber that runs ``action(rec)`` once, at the first record ``pred`` accepts."""
    done = []

    def sub(rec):
        if not done and pred(rec):
            done.append(rec)
            action(rec)
    sub.done = done
    return sub


def in_sweep_after(seconds):
    """True for the first telemetry record ``seconds`` into the sweep."""
    t0 = []

    def pred(rec):
        if isinstance(rec, R.StateChanged) and rec.new == State.SWEEP and not t0:
            t0.append(rec.t_s)
        return isinstance(rec, R.TelemetryRecord) and bool(t0) and rec.t_s >= t0[0] + seconds
    return pred


# --- the procedure ---------------------------------------------------------------------------
def test_the_scan_procedure_is_its_list_of_steps():
    names = [repr(s) for s in scan_procedure(Config())]
    assert names == ["Connect", "Home", "ScanPlane", "CalibrateForce",
                     *[f"Capture({a:g}°)" for a in Config().capture.angles_deg],
                     "Fit", "Plan", "Approach", "Sweep", "Retract", "ReturnHome"]


def test_a_whole_scan_on_the_fakes(tmp_path):
    run = Run(tmp_path / "s", config())
    assert run.engine.outcome == (Outcome.DONE, "scan complete")
    assert run.states == ["Connecting", "Homing", "MoveToScanPlane", "CalibrateForce",
                          "Capture", "Fit", "Plan", "Approach", "Sweep", "Retract",
                          "ReturnHome", "Done"]
    clouds = run.of(R.CloudRecord)
    assert [c.index for c in clouds] == list(range(8))
    assert np.allclose([c.theta_deg for c in clouds], Config().capture.angles_deg, atol=0.5)
    fit = run.of(R.FitRecord)[0].fit
    assert fit["arcs"] and abs(fit["algebraic"]["r"] - run.devs.subject.radius) < 1.0
    th = [f.theta_deg for f in run.of(R.FrameRecord)]
    assert min(th) <= SC.theta_start_deg + 0.5 and max(th) >= SC.theta_end_deg - 0.5
    assert max(np.diff(th)) < 1.0
    assert run.r_final >= RETRACTED
    s = open_session(tmp_path / "s")
    assert s.problems == [] and s.meta["state"] == "done" and s.n_frames == len(th)
    assert s.meta["procedure"][0] == "Connect" and not (tmp_path / "s" / ".space-reserve").exists()


def test_stepwise_sweep_visits_every_path_point(tmp_path):
    run = Run(tmp_path / "s", config(mode="stepwise", **SHORT))
    assert run.engine.outcome[0] == Outcome.DONE
    th = sorted({round(f.theta_deg, 1) for f in run.of(R.FrameRecord)})
    assert th[0] == pytest.approx(-20.0, abs=0.1) and th[-1] == pytest.approx(0.0, abs=0.1)
    assert max(np.diff(th)) <= 0.5 + 1e-6


# --- pauses ----------------------------------------------------------------------------------
def test_a_pause_in_the_sweep_rewinds_to_the_approach_and_resumes_where_it_stopped(tmp_path):
    """Headless runs end at a pause; an interactive engine resumes (operator presses Resume
    when Paused)."""
    holder = {}
    resume = when(lambda r: isinstance(r, R.StateChanged) and r.new == State.PAUSED,
                  lambda r: holder["eng"].resume())
    pause = when(in_sweep_after(4.0), lambda r: holder["eng"].pause())
    devs = instant_devices()
    eng = ScanEngine(devs, config(**SHORT))
    eng.interactive = True
    holder["eng"] = eng
    recs = []
    for s in (recs.append, pause, resume):
        eng.subscribe(s)
    eng.run()
    assert eng.outcome[0] == Outcome.DONE
    states = [r.new for r in recs if isinstance(r, R.StateChanged)]
    assert states[states.index("Paused") - 1:][:4] == ["Sweep", "Paused", "Approach", "Sweep"]
    paused_at = pause.done[0].theta_deg
    resumed = [r for r in recs if isinstance(r, R.StateChanged) and r.reason == "resumed"][0]
    after = [r for r in recs if isinstance(r, R.TelemetryRecord) and r.t_s > resumed.t_s
             and r.state == State.SWEEP]
    assert after[0].theta_deg == pytest.approx(paused_at, abs=0.05)  # carried on from there
    paused = next(r for r in recs if isinstance(r, R.StateChanged) and r.new == State.PAUSED)
    lifting = [r.r_mm for r in recs if isinstance(r, R.TelemetryRecord)
               and pause.done[0].t_s < r.t_s <= paused.t_s]
    assert max(lifting) >= pause.done[0].r_mm + SC.lift_off_mm - 0.5  # lifted off first


def test_a_pause_where_there_is_nothing_to_pause_is_refused_with_a_warning():
    eng = ScanEngine(instant_devices(), config(**SHORT))
    recs = []
    eng.subscribe(recs.append)
    eng.subscribe(when(lambda r: isinstance(r, R.StateChanged)
                       and r.new == State.CALIBRATE_FORCE, lambda r: eng.pause()))
    eng.run()
    assert eng.outcome[0] == Outcome.DONE
    msgs = [r.message for r in recs if isinstance(r, R.WarningRecord)]
    assert "cannot pause in CalibrateForce; continuing" in msgs
    assert State.PAUSED not in [r.new for r in recs if isinstance(r, R.StateChanged)]


def test_a_headless_pause_ends_the_run_as_aborted_and_retracted(tmp_path):
    devs = instant_devices()
    moved = when(in_sweep_after(2.0), lambda r: setattr(devs.subject, "shift_xy", (0.0, 2.5)))
    run = Run(tmp_path / "s", subscribers=(moved,), devs=devs)
    state, reason = run.engine.outcome
    assert state == Outcome.ABORTED and "subject moved" in reason
    assert "no operator to resume" in reason and run.r_final >= RETRACTED


def _pausing_engine(plan):
    """An interactive engine on the fakes that pauses at each planned moment (seen in its own
    records) and resumes as soon as it is Paused; returns (engine, records, pauser)."""
    devs = instant_devices()
    eng = ScanEngine(devs, config())
    eng.interactive = True
    recs = []
    state = {"s": "", "sweep_t": None, "asking": False}
    asked = []
    rng = np.random.default_rng(7)

    def pauser(rec):
        if isinstance(rec, R.StateChanged):
            state["s"] = rec.new
            state["sweep_t"] = rec.t_s if rec.new == State.SWEEP else None
            if rec.new == State.PAUSED:
                state["asking"] = False
                eng.resume()  # the operator looks, then resumes
            return
        if not plan or state["asking"] or state["s"] == State.PAUSED:
            return
        want, hit = plan[0], False
        if want == "capture-move" and isinstance(rec, R.ProgressRecord):
            hit = rec.stage.startswith("capturing at θ = -10")
        elif want == "stand-off" and isinstance(rec, R.ProgressRecord):
            hit = rec.stage == "approaching the skin"
        elif want == "settling" and isinstance(rec, R.TelemetryRecord):
            hit = state["s"] == State.APPROACH and rec.force_n > 1.0
        elif want == "sweep" and isinstance(rec, R.TelemetryRecord) and state["sweep_t"]:
            hit = rec.t_s - state["sweep_t"] > rng.uniform(0.5, 4.0)
        if hit:
            asked.append(plan.pop(0))
            state["asking"] = True
            eng.pause()
    eng.subscribe(recs.append)
    eng.subscribe(pauser)
    return eng, recs, asked


def test_many_pauses_and_resumes_still_give_a_complete_session():
    """Soak: 13 pauses — in a capture move, on the way to the skin, while the force settles at
    contact, and in the sweep — and still every cloud at its angle, the whole arc imaged, one
    contact per approach, the force below the soft limit, no fault, no warning."""
    plan = ["capture-move", "stand-off", "settling", "sweep", "settling", "sweep", "stand-off",
            "sweep", "settling", "sweep", "sweep", "settling", "sweep"]
    eng, recs, asked = _pausing_engine(list(plan))
    eng.run()
    assert eng.outcome[0] == Outcome.DONE, eng.outcome
    assert asked == plan
    changes = [r for r in recs if isinstance(r, R.StateChanged)]
    paused_from = [r.old for r in changes if r.new == State.PAUSED]
    expect = {"capture-move": "Capture", "stand-off": "Approach", "settling": "Approach",
              "sweep": "Sweep"}
    assert paused_from == [expect[p] for p in plan]
    # one contact per approach: a settle loop that went on after its pause would touch twice
    touches, k, low = {}, 0, True
    for r in recs:
        if isinstance(r, R.StateChanged):
            k += r.new == State.APPROACH
            low = True
        elif isinstance(r, R.TelemetryRecord) and r.state == State.APPROACH:
            if r.force_n < 0.3:
                low = True
            elif r.force_n > 1.0 and low:
                touches[k] = touches.get(k, 0) + 1
                low = False
    assert touches and max(touches.values()) == 1, touches
    clouds = [r for r in recs if isinstance(r, R.CloudRecord)]
    angles = Config().capture.angles_deg  # the capture a pause interrupted was taken again:
    assert [c.index for c in clouds] == list(range(len(angles)))  # once, at its angle
    assert max(abs(c.theta_deg - angles[c.index]) for c in clouds) < 0.5
    th = sorted(r.theta_deg for r in recs if isinstance(r, R.FrameRecord))
    assert th[0] <= SC.theta_start_deg + 0.5 and th[-1] >= SC.theta_end_deg - 0.5
    assert max(np.diff(th)) < 1.0
    tele = [r for r in recs if isinstance(r, R.TelemetryRecord)]
    assert max(t.force_n for t in tele) < SC.force_soft_limit_n
    assert not [r for r in recs if isinstance(r, (R.FaultRecord, R.WarningRecord))]


def test_an_abort_during_a_pauses_lift_off_is_not_lost():
    """The window closes (abort) just after Pause: the engine must not wait in Paused for a
    Resume nobody will press, with the probe hovering over the skin."""
    devs = instant_devices()
    eng = ScanEngine(devs, config(**SHORT))
    eng.interactive = True
    recs = []
    eng.subscribe(recs.append)
    eng.subscribe(when(in_sweep_after(3.0), lambda r: eng.pause()))
    lifting = when(lambda r: isinstance(r, R.ProgressRecord) and r.stage == "lifting off",
                   lambda r: eng.abort())
    eng.subscribe(lifting)
    eng.start()
    assert eng.wait(30), f"still {eng.state} after the abort"
    assert lifting.done and eng.outcome[0] == Outcome.ABORTED
    assert [r.new for r in recs if isinstance(r, R.StateChanged)][-5:] == [
        "Paused", "Aborting", "Retract", "ReturnHome", "Done"]
    assert devs.motion.pos["r"] >= RETRACTED


def test_pause_resume_and_abort_from_another_thread():
    devs = instant_devices()
    eng = ScanEngine(devs, config(theta_start_deg=-41.5, theta_end_deg=30.0))
    eng.interactive = True
    in_sweep, paused, again = threading.Event(), threading.Event(), threading.Event()
    sweeps = []

    def watch(rec):
        if isinstance(rec, R.StateChanged):
            if rec.new == State.SWEEP:
                sweeps.append(rec)
                (again if len(sweeps) > 1 else in_sweep).set()
            paused.set() if rec.new == State.PAUSED else None
    eng.subscribe(watch)
    # the fakes run far faster than real time: hold the engine back so a thread can catch it
    real_sleep = devs.sleep
    devs.sleep = lambda dt: (threading.Event().wait(dt / 40), real_sleep(dt))
    eng.start()
    assert in_sweep.wait(30)
    eng.pause()
    assert paused.wait(30) and eng.state == State.PAUSED
    eng.resume()
    assert again.wait(30)
    eng.abort()
    assert eng.wait(30)
    assert eng.outcome[0] == Outcome.ABORTED and eng.state == State.DONE
    assert devs.motion.pos["r"] >= RETRACTED


# --- every fault path --------------------------------------------------------------------------
def _spike(devs, newtons):
    devs.force.spike_n = newtons


FAULTS = [
    # what happens 3 s into the sweep, outcome, words in the reason, fault kind, device
    ("force-spike", lambda d: _spike(d, 15.0), Outcome.FAULT, "hard limit",
     FaultKind.FORCE_LIMIT, DeviceKind.FORCE),
    ("force-dropout", lambda d: setattr(d.force, "silent", True), Outcome.FAULT,
     "no data from the force sensor", FaultKind.WATCHDOG, DeviceKind.FORCE),
    ("us-loss", lambda d: setattr(d.ultrasound, "lost", True), Outcome.FAULT,
     "no data from the ultrasound", FaultKind.WATCHDOG, DeviceKind.ULTRASOUND),
    ("axis-stall", lambda d: d.motion.stalled.add("theta"), Outcome.FAULT, "FOLLOWING_THETA",
     FaultKind.DEVICE, DeviceKind.MOTION),
    ("estop-input", lambda d: d.motion.emergency_stop(), Outcome.EMERGENCY_STOP,
     "emergency stop", FaultKind.ESTOP, None),
]


@pytest.mark.parametrize("name,act,outcome,words,kind,device", FAULTS,
                         ids=[f[0] for f in FAULTS])
def test_fault_reaction(tmp_path, name, act, outcome, words, kind, device):
    devs = instant_devices()
    run = Run(tmp_path / "s", devs=devs, subscribers=(when(in_sweep_after(3.0),
                                                           lambda r: act(devs)),))
    state, reason = run.engine.outcome
    assert state == outcome and words in reason, reason
    assert run.r_final >= RETRACTED, "the probe must end retracted"
    faults = run.of(R.FaultRecord)
    assert [f.kind for f in faults] == [kind]
    if device is not None:
        assert faults[0].device == device
    meta = open_session(tmp_path / "s").meta
    assert meta["state"] == outcome and meta["faults"][0]["kind"] == kind


def test_a_force_spike_retracts_within_a_control_period(tmp_path):
    devs = instant_devices()
    run = Run(tmp_path / "s", devs=devs,
              subscribers=(when(in_sweep_after(3.0), lambda r: _spike(devs, 15.0)),))
    over = [c for c in devs.motion.commands if c[0] == "VEL" and c[1].get("r", 0) > 10.0]
    assert over, "no fast retract command"  # r away at 3× the loop's top speed, at once
    tele = run.of(R.TelemetryRecord)
    k = next(i for i, t in enumerate(tele) if t.force_n > SC.force_hard_limit_n)
    assert tele[k + 1].r_mm > tele[k].r_mm


def test_a_lost_camera_frame_is_retried(tmp_path):
    devs = instant_devices()
    devs.camera.drop_next = 1
    run = Run(tmp_path / "s", devs=devs)
    assert run.engine.outcome[0] == Outcome.DONE
    assert any("camera frame lost" in w.message and "retrying" in w.message
               for w in run.of(R.WarningRecord))


def test_a_controller_that_stops_answering_is_a_fault_and_says_the_retract_failed(tmp_path):
    devs = instant_devices()

    def unplug(_rec):
        devs.motion.silent = True
    run = Run(tmp_path / "s", devs=devs, subscribers=(when(in_sweep_after(3.0), unplug),))
    state, reason = run.engine.outcome
    assert state == Outcome.FAULT and "RETRACT FAILED" in reason
    assert run.of(R.FaultRecord)[0].device == DeviceKind.MOTION


@pytest.mark.parametrize("when_, words", [
    ("approach", "fitted surface: the subject"),  # gone before the probe reached the skin
    ("settling", "fitted surface while settling"),  # gone while the force settled at contact
])
def test_a_subject_gone_from_the_fitted_surface_is_a_no_contact_fault(tmp_path, when_, words):
    devs = instant_devices()
    seen = {"s": ""}

    def hit(rec):
        if isinstance(rec, R.StateChanged):
            seen["s"] = rec.new
        if when_ == "approach":
            return isinstance(rec, R.ProgressRecord) and rec.stage == "making contact"
        return (isinstance(rec, R.TelemetryRecord) and seen["s"] == State.APPROACH
                and rec.force_n > 1.0)
    away = when(hit, lambda r: setattr(devs.subject, "shift_xy", (0.0, -15.0)))
    run = Run(tmp_path / "s", devs=devs, subscribers=(away,))
    assert away.done
    assert run.engine.outcome[0] == Outcome.FAULT and words in run.engine.outcome[1]
    assert run.of(R.FaultRecord)[0].kind == FaultKind.NO_CONTACT
    assert run.r_final >= RETRACTED


def test_a_path_outside_the_workspace_stops_before_contact(tmp_path):
    run = Run(tmp_path / "s", config(theta_start_deg=-70.0, theta_end_deg=-50.0))
    assert run.engine.outcome[0] == Outcome.FAULT
    assert "outside the axis limits" in run.engine.outcome[1]
    assert max(t.force_n for t in run.of(R.TelemetryRecord)) < 0.5
    assert State.APPROACH not in run.states


@pytest.mark.parametrize("limit,words", [({"max_radius_mm": 60.0}, "radius 6"),
                                         ({"max_rms_mm": 1e-4}, "RMS"),
                                         ({"min_points": 100_000}, "only")])
def test_an_implausible_fit_stops_before_any_contact(tmp_path, limit, words):
    cfg = config(**SHORT)
    cfg = dataclasses.replace(cfg, fit=dataclasses.replace(cfg.fit, **limit))
    run = Run(tmp_path / "s", cfg)
    assert run.engine.outcome[0] == Outcome.FAULT
    assert "fit implausible" in run.engine.outcome[1] and words in run.engine.outcome[1]
    assert run.of(R.FaultRecord)[0].kind == FaultKind.FIT_IMPLAUSIBLE
    assert max(t.force_n for t in run.of(R.TelemetryRecord)) < 0.5
    assert not {State.APPROACH, State.SWEEP} & {t.state for t in run.of(R.TelemetryRecord)}


def test_a_probe_of_implausible_weight_stops_at_the_force_calibration(tmp_path):
    devs = instant_devices()
    devs.force.mass_kg = 5.0  # a cable pulling on the sensor, say
    run = Run(tmp_path / "s", devs=devs)
    assert run.engine.outcome[0] == Outcome.FAULT
    assert run.of(R.FaultRecord)[0].kind == FaultKind.FORCE_CALIBRATION
    assert State.CAPTURE not in run.states


# --- subscribers ------------------------------------------------------------------------------
def test_a_failing_display_subscriber_is_counted_and_never_stops_the_scan(tmp_path, caplog):
    def broken(rec):
        raise RuntimeError("a broken display")
    run = Run(tmp_path / "s", subscribers=(broken,))
    assert run.engine.outcome[0] == Outcome.DONE
    assert run.engine.subscriber_errors == len(run.records)
    logged = [r for r in caplog.records if "a broken display" in (r.exc_text or "")]
    assert len(logged) == 1  # its first failure, with the traceback; the rest counted


def test_a_failing_critical_subscriber_is_a_fault_that_retracts(tmp_path):
    devs = instant_devices()
    eng = ScanEngine(devs, config(**SHORT))
    recs = []
    eng.subscribe(recs.append)
    fail = when(in_sweep_after(2.0), lambda r: (_ for _ in ()).throw(OSError(28, "disk full")))
    eng.subscribe(fail, critical=True)
    eng.run()
    state, reason = eng.outcome
    assert state == Outcome.FAULT and "could not be saved" in reason and "disk full" in reason
    assert [r.kind for r in recs if isinstance(r, R.FaultRecord)] == [FaultKind.WRITER]
    assert devs.motion.pos["r"] >= RETRACTED
    failed_at = fail.done[0].t_s
    # stopped within a control period or two of the failure
    stop = next(r for r in recs if isinstance(r, R.StateChanged) and r.new == State.FAULT)
    assert stop.t_s - failed_at <= 2 * SC.control_period_s + 1e-9


def test_the_approach_and_sweep_rule_for_pauses():
    assert Approach.pausable and Approach.checkpoint
    assert Sweep.pausable and not Sweep.checkpoint  # rewinds to the approach before it


def test_a_fault_before_homing_says_the_probe_is_retracted_not_that_the_retract_failed(tmp_path):
    """An unhomed controller refuses every move; a probe that never left its home needs none."""
    devs = instant_devices()
    devs.force.silent = True  # no force readings from the start
    run = Run(tmp_path / "s", devs=devs)
    state, reason = run.engine.outcome
    assert state == Outcome.FAULT and "no data from the force sensor" in reason
    assert reason.endswith("probe retracted") and "RETRACT FAILED" not in reason
    assert not [c for c in devs.motion.commands if c[0] in ("MOVE", "VEL")]


def _reader_that_stalls_with_the_host(devs):
    """The force readings reach the host through a reader that runs only while the host does;
    returns ``stall(seconds)``: the host descheduled that long (the readings wait meanwhile, to
    be read after it)."""
    last, stalled = {"t": 0.0}, []

    def reader(t, dt):
        if not stalled:
            last["t"] = t
    devs.motion.clock.steppers.append(reader)
    devs.force.age_s = lambda: devs.now() - last["t"]

    def stall(seconds):
        stalled.append(True)
        devs.motion.clock.sleep(seconds)
        stalled.clear()
    return stall


def test_a_stalled_host_is_not_a_silent_device(tmp_path):
    """A loaded PC stops the scan's process for 2.5 s mid-sweep, over twice the force stream's
    limit: the streams' ages say 2.5 s, but the devices were not silent while the host could
    look (the old watchdog faulted)."""
    devs = instant_devices()
    stall_for = _reader_that_stalls_with_the_host(devs)
    stall = when(in_sweep_after(3.0), lambda r: stall_for(2.5))
    run = Run(tmp_path / "s", devs=devs, subscribers=(stall,))
    assert stall.done and run.engine.outcome[0] == Outcome.DONE, run.engine.outcome
    assert run.engine.ctx.control.streams.stalls >= 1


def test_a_stream_that_really_stops_still_trips_at_its_limit(tmp_path):
    devs = instant_devices()
    gone = when(in_sweep_after(3.0), lambda r: setattr(devs.force, "silent", True))
    run = Run(tmp_path / "s", devs=devs, subscribers=(gone,))
    state, reason = run.engine.outcome
    assert state == Outcome.FAULT and "no data from the force sensor" in reason
    fault = next(r for r in run.of(R.StateChanged) if r.new == State.FAULT)
    control = run.engine.ctx.control
    limit = control.limit_s(DeviceKind.FORCE)  # 3 samples + USB latency + the longest stall
    assert limit == pytest.approx(3 * devs.force.stream_period_s + SC.serial_latency_s
                                  + SC.serial_stall_s)
    assert f"(limit {limit:.2f} s)" in reason
    took = fault.t_s - gone.done[0].t_s
    assert limit - SC.control_period_s <= took <= limit + 3 * SC.control_period_s
    # meanwhile the axes were held still: the force loop did not act on an old force
    assert control.holds == 1
    held = [c for c in devs.motion.commands if c == ("VEL", {"theta": 0.0, "psi": 0.0, "r": 0.0})]
    assert held


def test_late_data_on_the_skin_holds_the_axes_until_it_is_back(tmp_path):
    """A force stream 0.15 s late mid-sweep (under the limit): the axes wait, nothing faults,
    and the sweep goes on (before, the force loop kept driving r on the old force)."""
    devs = instant_devices()

    def drop(_r):
        devs.force.silent = True
        back_at = devs.motion.clock.now() + 0.15
        devs.motion.clock.steppers.append(
            lambda t, dt: setattr(devs.force, "silent", False) if t >= back_at else None)

    late = when(in_sweep_after(3.0), drop)
    run = Run(tmp_path / "s", devs=devs, subscribers=(late,))
    assert late.done and run.engine.outcome[0] == Outcome.DONE, run.engine.outcome
    control = run.engine.ctx.control
    assert control.holds == 1
    assert 0.15 - control.late_after_s(DeviceKind.FORCE) - SC.control_period_s \
        <= control.longest_hold_s <= 0.15 + 2 * SC.control_period_s


@pytest.mark.parametrize("source", ["app", "controller"])
def test_every_emergency_stop_is_worded_alike_with_its_source_as_a_detail(source):
    """The app's stop also raises the controller's e-stop flag, which the control loop may see
    first: the words must not depend on which the steps saw (they did: "emergency stop pressed"
    or "emergency stop (controller input)" for the same press)."""
    devs = instant_devices()
    eng = ScanEngine(devs, config(**SHORT))
    recs = []
    eng.subscribe(recs.append)
    press = eng.emergency_stop if source == "app" else devs.motion.emergency_stop
    eng.subscribe(when(in_sweep_after(3.0), lambda r: press()))
    eng.run()
    detail = {"app": "pressed in the app", "controller": "the controller's e-stop input"}[source]
    assert eng.outcome == (Outcome.EMERGENCY_STOP,
                           f"emergency stop ({detail}) — all axes stopped and the probe retracted")
    [fault] = [r for r in recs if isinstance(r, R.FaultRecord)]
    assert fault.kind == FaultKind.ESTOP and fault.message == f"emergency stop ({detail})"
    assert fault.reaction == "all axes stopped and the probe retracted"
    assert devs.motion.pos["r"] >= RETRACTED
