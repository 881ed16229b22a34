"""Every safety path on the twin, through its fault injection: the reaction, the retract, and
the session closed with its status and reason."""

import contextlib
import json
import threading

import pytest

from sarco_gui import records as R
from sarco_gui.engine.states import State
from tests.engine.conftest import SHORT, config, scan

CASES = [
    # fault, outcome, words in the reason, fault kind recorded
    ("force-spike", "fault", "hard limit", "force-limit"),
    ("force-dropout", "fault", "no data from the force sensor", "watchdog"),
    ("axis-stall", "fault", "FOLLOWING_THETA", "device"),
    ("us-loss", "fault", "no data from the ultrasound", "watchdog"),
    ("subject-moves", "aborted", "subject moved", "pause"),
    ("estop", "emergency-stop", "emergency stop", "estop"),
]


@pytest.mark.parametrize("fault,outcome,words,kind", CASES, ids=[c[0] for c in CASES])
def test_fault_reaction(tmp_path, fault, outcome, words, kind):
    res = scan(tmp_path / "s", config(**SHORT), fault=fault)
    state, reason = res.outcome
    assert state == outcome and words in reason, reason
    assert res.r_final_mm >= 179.0, "the probe must end retracted"
    meta = json.loads((res.folder / "session.json").read_text())
    assert meta["state"] == outcome and words in meta["reason"]
    assert any(f["kind"] == kind for f in meta["faults"])
    tele = [r for r in res.records if isinstance(r, R.TelemetryRecord)]
    assert max(t.force_n for t in tele) < 10.0 or fault == "force-spike"


def test_force_spike_retracts_within_a_control_period(tmp_path):
    res = scan(tmp_path / "s", config(**SHORT), fault="force-spike")
    tele = [r for r in res.records if isinstance(r, R.TelemetryRecord)]
    k = next(i for i, t in enumerate(tele) if t.force_n > 10.0)
    # the next samples already show r moving away from the skin
    assert tele[k + 5].r_mm > tele[k].r_mm


def test_serial_unplug_is_caught_and_the_controller_retracts_itself(tmp_path):
    res = scan(tmp_path / "s", config(**SHORT), fault="serial-unplug")
    state, reason = res.outcome
    # caught by the status watchdog or by a command going unanswered, whichever comes first
    assert state == "fault" and ("no data from the motion controller" in reason
                                 or "did not answer" in reason)
    assert "RETRACT FAILED" in reason  # the host cannot confirm it over a dead line ...
    assert res.r_final_mm >= 179.0  # ... but the controller's host watchdog took the probe off


def test_camera_frame_drop_is_retried(tmp_path):
    res = scan(tmp_path / "s", config(**SHORT), fault="camera-drop")
    assert res.outcome[0] == "done"
    warnings = [r.message for r in res.records if isinstance(r, R.WarningRecord)]
    assert any("camera frame lost" in w and "retrying" in w for w in warnings)


@contextlib.contextmanager
def interactive_engine(folder):
    """An engine with an operator (pauses wait for Resume) on the simulated devices, writing a
    session to ``folder``; the devices are closed afterwards."""
    from sarco_gui.devices.factory import open_devices
    from sarco_gui.engine.engine import ScanEngine
    from sarco_gui.store.session import SessionWriter

    cfg = config(**SHORT)
    devs = open_devices(cfg.devices, speed=None)
    try:
        eng = ScanEngine(devs, cfg)
        eng.interactive = True
        writer = SessionWriter(folder, cfg.hand_eye)
        eng.subscribe(writer)
        yield eng, devs, writer
    finally:
        devs.close()


def test_pause_resume_and_abort_from_another_thread(tmp_path):
    with interactive_engine(tmp_path / "s") as (eng, devs, _writer):
        states = []
        in_sweep = threading.Event()

        def watch(rec):
            if isinstance(rec, R.StateChanged):
                states.append(rec.new)
                if rec.new == "Sweep":
                    in_sweep.set()
        eng.subscribe(watch)
        eng.start()
        assert in_sweep.wait(120)
        eng.pause()
        for _ in range(400):
            if eng.state == State.PAUSED:
                break
            threading.Event().wait(0.05)
        assert eng.state == State.PAUSED
        eng.resume()
        for _ in range(400):
            if states.count("Sweep") >= 2:
                break
            threading.Event().wait(0.05)
        assert states[-2:] == ["Approach", "Sweep"]  # re-approached, sweeping again
        eng.abort()
        assert eng.wait(120)
        assert eng.outcome[0] == "aborted" and states[-1] == "Done"
        assert devs.world.motion.axes["r"].actual >= 179.0


def test_soft_force_limit_warns_and_slows_the_sweep(tmp_path):
    res = scan(tmp_path / "s", config(theta_start_deg=-10.0, theta_end_deg=0.0,
                                      force_soft_limit_n=2.55))
    assert res.outcome[0] == "done"
    warnings = [r.message for r in res.records if isinstance(r, R.WarningRecord)]
    assert any("soft limit" in w and "slowing down" in w for w in warnings)
    # slowed to 30 % part of the time: longer than 10° at full speed
    assert res.summary["sweep_device_time_s"] > 10.0 / 1.25 * 1.1


def test_path_outside_the_workspace_stops_before_contact(tmp_path):
    res = scan(tmp_path / "s", config(theta_start_deg=-70.0, theta_end_deg=-50.0))
    assert res.outcome[0] == "fault" and "outside the axis limits" in res.outcome[1]
    tele = [r for r in res.records if isinstance(r, R.TelemetryRecord)]
    assert max(t.force_n for t in tele) < 0.5


@pytest.mark.parametrize("slow", ["before-sending", "after-sending"])
def test_emergency_stop_from_another_thread_with_a_slow_stop_command(tmp_path, slow):
    """The operator's stop reaches the drives before the worker resets them for the retract,
    and a fault the worker sees because of it counts as the e-stop, however slowly the stop
    command travels or is acknowledged (the races that once ended an e-stop as a fault)."""
    from sarco_gui.devices.factory import open_devices
    from sarco_gui.engine.engine import ScanEngine

    cfg = config(**SHORT)
    devs = open_devices(cfg.devices, speed=None)
    try:
        eng = ScanEngine(devs, cfg)
        eng.interactive = True
        in_sweep = threading.Event()
        eng.subscribe(lambda rec: isinstance(rec, R.StateChanged) and rec.new == "Sweep"
                      and in_sweep.set())
        real_stop = devs.motion.emergency_stop

        def slow_stop():
            if slow == "before-sending":
                threading.Event().wait(0.3)  # the worker runs on meanwhile
            real_stop()
            if slow == "after-sending":
                threading.Event().wait(0.3)  # the drives are stopped, the flag not yet set

        devs.motion.emergency_stop = slow_stop
        eng.start()
        assert in_sweep.wait(120)
        eng.emergency_stop()
        assert eng.wait(120)
        assert eng.outcome[0] == "emergency-stop", eng.outcome
        assert "retracted" in eng.outcome[1]
        assert devs.world.motion.axes["r"].actual >= 179.0
    finally:
        devs.close()


def test_an_abort_during_a_pauses_lift_off_is_not_lost(tmp_path):
    """The window closes (abort) just after Pause: the engine must not wait in Paused for a
    Resume nobody will press, with the probe hovering over the skin."""
    with interactive_engine(tmp_path / "s") as (eng, devs, writer):
        in_sweep = threading.Event()
        eng.subscribe(lambda rec: isinstance(rec, R.StateChanged) and rec.new == "Sweep" and
                      in_sweep.set())
        eng.start()
        assert in_sweep.wait(120)
        eng.pause()
        for _ in range(2000):  # the sweep took the request: it is lifting off now
            if not eng._pause.is_set():
                break
            threading.Event().wait(0.001)
        assert eng.state == State.SWEEP  # still lifting off, not yet Paused
        eng.abort()
        assert eng.wait(60), f"still {eng.state.value} after the abort"
        writer.close()
        assert eng.outcome[0] == "aborted"
        assert devs.world.motion.axes["r"].actual >= 179.0


@pytest.mark.parametrize("when, words", [
    ("approach", "fitted surface: the subject"),  # gone before the probe reached the skin
    ("settling", "fitted surface while settling"),  # gone while the force settled at contact
])
def test_a_subject_gone_from_the_fitted_surface_is_a_no_contact_fault(tmp_path, when, words):
    """The probe goes no more than max_path_deviation_mm past the fitted surface looking for
    the skin, whether it is still making contact or already settling the force."""
    from sarco_gui.devices.factory import open_devices
    from sarco_gui.runner import run_scan

    cfg = config(**SHORT)
    devs = open_devices(cfg.devices, speed=None, hand_eye=cfg.hand_eye)
    state = {"s": "", "done": False}

    def move_the_subject_away(rec):
        if isinstance(rec, R.StateChanged):
            state["s"] = rec.new
        hit = (when == "approach" and isinstance(rec, R.ProgressRecord)
               and rec.stage == "making contact") or \
              (when == "settling" and isinstance(rec, R.TelemetryRecord)
               and state["s"] == "Approach" and rec.force_n > 1.0)
        if hit and not state["done"]:
            state["done"] = True
            devs.world.inject("subject-moves", shift_mm=(0.0, -15.0))  # 15 mm down, away

    try:
        eng = run_scan(devs, cfg, tmp_path / "s", subscribers=(move_the_subject_away,))
        assert state["done"]
        assert eng.outcome[0] == "fault" and words in eng.outcome[1], eng.outcome
        assert devs.world.motion.axes["r"].actual >= 179.0  # retracted
    finally:
        devs.close()
