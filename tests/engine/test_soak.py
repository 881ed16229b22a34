"""Soak: an operator who pauses and resumes again and again, in the approach and in the sweep,
must still get a complete, consistent session — and the robot must never push harder than its
limit, leave a thread behind or lose a frame."""

import random
import threading

from sarco_gui.devices.factory import open_devices
from sarco_gui.engine import records as R
from sarco_gui.engine.engine import ScanEngine
from sarco_gui.engine.states import State
from sarco_gui.store.catalog import open_session
from sarco_gui.store.session import SessionWriter

from .conftest import config

CYCLES = 15


def _wait(pred, timeout_s: float) -> bool:
    ev = threading.Event()
    for _ in range(int(timeout_s / 0.02)):
        if pred():
            return True
        ev.wait(0.02)
    return pred()


def test_many_pauses_and_resumes_still_give_a_complete_session(tmp_path):
    rng = random.Random(7)
    cfg = config()  # the whole default arc
    threads_before = set(threading.enumerate())
    devs = open_devices(cfg.devices, speed=None)
    states: list[str] = []
    tele: list[R.TelemetryRecord] = []
    clouds: list[float] = []
    try:
        eng = ScanEngine(devs, cfg)
        eng.interactive = True
        writer = SessionWriter(tmp_path / "s", cfg.hand_eye)
        eng.subscribe(writer)

        def watch(rec):
            if isinstance(rec, R.StateChanged):
                states.append(rec.new)
            elif isinstance(rec, R.TelemetryRecord):
                tele.append(rec)
            elif isinstance(rec, R.CloudRecord):
                clouds.append(rec.theta_deg)
        eng.subscribe(watch)
        eng.start()
        paused_in = []
        for k in range(CYCLES):
            # first in the capture, then alternately in the approach and some way into the sweep
            target = "Capture" if k == 0 else "Approach" if k % 3 == 1 else "Sweep"
            # (every resume goes back through Approach, then Sweep)
            assert _wait(lambda t=target: eng.state.value == t or eng.state == State.DONE,
                         300), (k, target, states[-5:])
            if eng.state == State.DONE:
                break
            threading.Event().wait(rng.uniform(0.0, 0.2))
            before = eng.state.value
            eng.pause()
            if not _wait(lambda: eng.state in (State.PAUSED, State.DONE), 60):
                raise AssertionError(f"cycle {k}: pause never took effect in {before}")
            if eng.state == State.DONE:
                break
            paused_in.append(before)
            threading.Event().wait(rng.uniform(0.05, 0.3))
            eng.resume()
            assert _wait(lambda: eng.state != State.PAUSED, 30)
        assert eng.wait(600)
        writer.close()
        assert eng.outcome[0] == "done", eng.outcome
        assert len(paused_in) >= CYCLES - 2, paused_in
        assert {"Capture", "Approach", "Sweep"} <= set(paused_in), paused_in
        assert states.count("Paused") == len(paused_in)
    finally:
        devs.close()

    # every cloud was taken at its angle, though a pause cut a capture move short
    assert len(clouds) == len(cfg.capture.angles_deg)
    assert max(abs(a - b) for a, b in zip(clouds, cfg.capture.angles_deg, strict=True)) < 0.5
    s = open_session(tmp_path / "s")
    assert s.problems == [] and s.meta["state"] == "done"
    th = s.frames["theta_deg"]
    # every part of the arc was imaged: no hole bigger than a few frames' spacing
    assert th.min() <= cfg.scan.theta_start_deg + 0.5 and th.max() >= cfg.scan.theta_end_deg - 0.5
    gaps = [b - a for a, b in zip(sorted(th), sorted(th)[1:], strict=False)]
    assert max(gaps) < 1.0, max(gaps)
    assert all((s.folder / f).is_file() for f in s.frames["file"])
    # the force limit held through every lift-off and re-approach
    assert max(t.force_n for t in tele) < cfg.scan.force_hard_limit_n
    assert not s.meta.get("faults")
    # the frames were taken in contact, at the set point
    assert abs(float(s.frames["force_n"].mean()) - cfg.scan.force_setpoint_n) < 0.3
    assert _wait(lambda: set(threading.enumerate()) <= threads_before, 10), \
        set(threading.enumerate()) - threads_before
