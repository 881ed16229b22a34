"""Soak: an operator who pauses and resumes again and again — in the middle of a capture move,
on the way to the skin, while the force settles at contact, and in the sweep — must still get a
complete, consistent session, and the robot must never push harder than its limit, leave a
thread behind or lose a frame. Pauses are asked for from the engine's own records, so each one
lands exactly where it is meant to."""

import random
import threading

from sarco_gui import records as R
from sarco_gui.devices.factory import open_devices
from sarco_gui.engine.engine import ScanEngine
from sarco_gui.engine.states import State
from sarco_gui.store.catalog import open_session
from sarco_gui.store.session import SessionWriter

from .conftest import config


def _wait(pred, timeout_s: float) -> bool:
    ev = threading.Event()
    for _ in range(int(timeout_s / 0.02)):
        if pred():
            return True
        ev.wait(0.02)
    return pred()


class Pauser:
    """Asks the engine to pause at planned moments, seen in its records (engine thread)."""

    def __init__(self, eng: ScanEngine, plan: list[str], rng: random.Random) -> None:
        self.eng, self.plan, self.rng = eng, list(plan), rng
        self.asked: list[str] = []  # what each pause was aimed at
        self._state, self._sweep_t0 = "", None
        self._asking = False

    def __call__(self, rec) -> None:
        if isinstance(rec, R.StateChanged):
            self._state = rec.new
            self._sweep_t0 = rec.t_s if rec.new == "Sweep" else None
            if rec.new == "Paused":
                self._asking = False
            return
        if not self.plan or self._asking or self._state == "Paused":
            return  # one pause at a time: the last one is still lifting off
        want = self.plan[0]
        hit = False
        if want == "capture-move" and isinstance(rec, R.ProgressRecord):
            hit = rec.stage.startswith("capturing at θ = -10")  # the move to −10° starts now
        elif want == "stand-off" and isinstance(rec, R.ProgressRecord):
            hit = rec.stage == "approaching the skin"
        elif want == "settling" and isinstance(rec, R.TelemetryRecord):
            hit = self._state == "Approach" and rec.force_n > 1.0  # in contact, settling
        elif want == "sweep" and isinstance(rec, R.TelemetryRecord) and self._sweep_t0:
            hit = rec.t_s - self._sweep_t0 > self.rng.uniform(0.5, 4.0)
        if hit:
            self.asked.append(self.plan.pop(0))
            self._asking = True
            self.eng.pause()


def test_many_pauses_and_resumes_still_give_a_complete_session(tmp_path):
    rng = random.Random(7)
    cfg = config()  # the whole default arc
    plan = ["capture-move", "stand-off", "settling", "sweep", "settling", "sweep", "stand-off",
            "sweep", "settling", "sweep", "sweep", "settling", "sweep"]
    threads_before = set(threading.enumerate())
    devs = open_devices(cfg.devices, speed=None)
    paused_from: list[str] = []
    tele: list[R.TelemetryRecord] = []
    clouds: list[float] = []
    states: list[str] = []
    contacts: list[tuple[int, float]] = []  # (which Approach, force) during every approach
    try:
        eng = ScanEngine(devs, cfg)
        eng.interactive = True
        writer = SessionWriter(tmp_path / "s", cfg.hand_eye)
        eng.subscribe(writer)
        pauser = Pauser(eng, plan, rng)

        def watch(rec):
            if isinstance(rec, R.StateChanged):
                states.append(rec.new)
                if rec.new == "Paused":
                    paused_from.append(rec.old)
            elif isinstance(rec, R.TelemetryRecord):
                tele.append(rec)
                if states and states[-1] == "Approach":
                    contacts.append((len(states), rec.force_n))
            elif isinstance(rec, R.CloudRecord):
                clouds.append(rec.theta_deg)
        eng.subscribe(watch)
        eng.subscribe(pauser)
        eng.start()
        resumed = 0
        while True:
            assert _wait(lambda: eng.state in (State.PAUSED, State.DONE, State.FAULT,
                                               State.EMERGENCY_STOP), 600), eng.state
            if eng.state != State.PAUSED:
                break
            threading.Event().wait(rng.uniform(0.05, 0.3))  # the operator looks, then resumes
            eng.resume()
            resumed += 1
            assert _wait(lambda: eng.state != State.PAUSED, 30)
        assert eng.wait(600)
        writer.close()
        assert eng.outcome[0] == "done", eng.outcome
    finally:
        devs.close()

    assert pauser.asked == plan, f"only {pauser.asked} happened"
    assert resumed == len(plan) == len(paused_from), f"{paused_from} {states}"
    expect = {"capture-move": "Capture", "stand-off": "Approach", "settling": "Approach",
              "sweep": "Sweep"}
    assert paused_from == [expect[p] for p in plan]
    # each approach made contact once: a settle loop that went on after its pause would have
    # driven the probe back onto the skin before the approach started again from its stand-off
    touches: dict[int, int] = {}
    low: dict[int, bool] = {}
    for k, f in contacts:
        if f < 0.3:
            low[k] = True
        elif f > 1.0 and low.get(k, True):
            touches[k] = touches.get(k, 0) + 1
            low[k] = False
    assert touches and max(touches.values()) == 1, touches
    # every cloud was taken at its angle, though a pause cut a capture move short
    assert len(clouds) == len(cfg.capture.angles_deg)
    assert max(abs(a - b) for a, b in zip(clouds, cfg.capture.angles_deg, strict=True)) < 0.5
    s = open_session(tmp_path / "s")
    assert s.problems == [] and s.meta["state"] == "done"
    # no settling went on in the air after a pause: no "did not settle" warning
    assert not [w for w in s.meta.get("warnings", []) if "settle" in w["message"]]
    th = s.frames["theta_deg"]
    # every part of the arc was imaged: no hole bigger than a few frames' spacing
    assert th.min() <= cfg.scan.theta_start_deg + 0.5
    assert th.max() >= cfg.scan.theta_end_deg - 0.5
    gaps = [b - a for a, b in zip(sorted(th), sorted(th)[1:], strict=False)]
    assert max(gaps) < 1.0, max(gaps)
    assert all((s.folder / f).is_file() for f in s.frames["file"])
    # the force limit held through every lift-off and re-approach, with no overshoot from a
    # settle loop that carried on after its pause
    assert max(t.force_n for t in tele) < cfg.scan.force_soft_limit_n
    assert not s.meta.get("faults")
    # the frames were taken in contact, at the set point
    assert abs(float(s.frames["force_n"].mean()) - cfg.scan.force_setpoint_n) < 0.3
    assert _wait(lambda: set(threading.enumerate()) <= threads_before, 10), \
        set(threading.enumerate()) - threads_before
