"""Real clicks drive the real window: a whole simulated scan, and the emergency stop key."""

import dataclasses
import json
import math

import pytest
from PySide6.QtCore import Qt

from sarco_gui import records as R
from sarco_gui.app import parse_gui_args
from sarco_gui.config import Config
from sarco_gui.gui.windows.main_window import MainWindow
from sarco_gui.store.summary import summarize
from sarco_gui.vocabulary import State
from tests.conftest import fast_twin

SCAN_Z_MM = 25.0
# The panels redrawn 4 times less often than live (each at about 3 Hz): the GUI process's
# redraws were most of a GUI scan test's CPU time; tests that read a panel redraw it first
REDRAW_MS = "100"


def _window(qtbot, tmp_path, subject: str | None = "S-test", **scan):
    """The window on the fast twin; ``subject`` pre-filled (None: the field starts empty, and
    Start asks before scanning without a pseudonym)."""
    cfg = fast_twin(Config())  # the scan's logic and the window, not the device's fidelity
    # the scan plane near the linear guide's home: 1 s of travel there instead of 7.5 s
    cfg = dataclasses.replace(cfg, scan=dataclasses.replace(cfg.scan, **scan),
                              capture=dataclasses.replace(cfg.capture, scan_z_mm=SCAN_Z_MM))
    opts = parse_gui_args(["--sessions-dir", str(tmp_path), "--speed", "max",
                           "--redraw-ms", REDRAW_MS]
                          + (["--subject", subject] if subject else []))
    win = MainWindow(cfg, opts)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    return win


def _engine_in(win, state: str) -> bool:
    """The engine (as its process last reported, not the window's view, which may lag) is in
    ``state``."""
    return win.launcher is not None and win.launcher.state == state


def test_start_button_runs_a_scan_to_done_and_writes_a_session(qtbot, tmp_path):
    win = _window(qtbot, tmp_path, subject=None, theta_start_deg=-10.0, theta_end_deg=0.0)
    qtbot.keyClicks(win.subject, "S-001")
    with qtbot.waitSignal(win.scan_finished, timeout=300_000) as sig:
        qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
        assert not win.start_btn.isEnabled() and win.estop_btn.isEnabled()
    assert sig.args == ["done"]
    assert win.status.state_label.text() == "Done" and win.status.progress.value() == 1000
    sessions = list(tmp_path.iterdir())
    assert len(sessions) == 1 and "S-001" in sessions[0].name
    assert (sessions[0] / "session.json").exists() and len(win.model.telemetry) > 1000
    force = win.model.columns("force_n")[0]  # plotted only once the sensor is calibrated
    assert math.isnan(force[0]) and abs(force[-1]) < 1.0
    assert win.start_btn.isEnabled()
    assert win.device_lights.states == dict.fromkeys(
        ("motion", "force", "camera", "ultrasound"), "ok")
    # the scan-plane view shows each fitted arc with its centre and radius
    fit = json.loads((sessions[0] / "session.json").read_text())["fit"]
    legend = win.scan_plane.view.getPlotItem().legend
    items = win.scan_plane.fit_items
    for arc, item, centre in zip(fit["arcs"], items.arcs, items.centres, strict=True):
        assert list(centre.getData()[0]) == [arc["cx"]] and list(centre.getData()[1]) == [
            arc["cy"]]
        assert f"R {arc['r']:.1f} mm" in legend.getLabel(item).text
        assert len(item.getData()[0]) > 10
    # what was recorded, and the way to review it
    s = summarize(sessions[0])
    assert win.summary.isVisible() and f"{s['n_frames']} frames over θ" in win.summary.text.text()
    qtbot.mouseClick(win.summary.review_btn, Qt.MouseButton.LeftButton)
    review = win.review_windows[-1]
    qtbot.addWidget(review)
    assert review.data.folder == sessions[0] and review.model.n_frames == s["n_frames"]
    win.save_screenshot(tmp_path / "shot.png")


@pytest.mark.parametrize("how", ["button", "shortcut"])
def test_emergency_stop_from_the_button_and_the_shortcut(qtbot, tmp_path, how):
    win = _window(qtbot, tmp_path, theta_start_deg=-20.0, theta_end_deg=0.0)
    qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: _engine_in(win, State.SWEEP), timeout=300_000)
    with qtbot.waitSignal(win.scan_finished, timeout=120_000) as sig:
        if how == "button":
            qtbot.mouseClick(win.estop_btn, Qt.MouseButton.LeftButton)
        else:
            qtbot.keyClick(win, Qt.Key.Key_Escape)
    assert sig.args == ["emergency-stop"], win.outcome
    assert win.status.state_label.text() == "Emergency stop"
    assert "retracted" in win.outcome[1]


def test_pause_and_resume_from_the_button_and_the_shortcut(qtbot, tmp_path):
    """One scan, paused and resumed twice: by the button then Ctrl+P, by Ctrl+P then the
    button (every way of pressing, each as a pause and as a resume)."""
    win = _window(qtbot, tmp_path, theta_start_deg=-30.0, theta_end_deg=0.0)

    def press(how):
        if how == "button":
            qtbot.mouseClick(win.pause_btn, Qt.MouseButton.LeftButton)
        else:
            qtbot.keyClick(win, Qt.Key.Key_P, Qt.KeyboardModifier.ControlModifier)

    seen, finished = [], []
    win.bridge.record.connect(seen.append)
    win.scan_finished.connect(finished.append)
    qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    for pause, resume in (("button", "shortcut"), ("shortcut", "button")):
        sweeps = sum(isinstance(r, R.StateChanged) and r.new == State.SWEEP for r in seen)
        qtbot.waitUntil(lambda n=sweeps: _engine_in(win, State.SWEEP) and sum(
            isinstance(r, R.StateChanged) and r.new == State.SWEEP for r in seen) > n,
            timeout=300_000)
        press(pause)
        qtbot.waitUntil(lambda: win.state == State.PAUSED, timeout=60_000)
        assert win.pause_btn.text() == "Resume"
        press(resume)
        qtbot.waitUntil(lambda: win.state != State.PAUSED, timeout=60_000)
        assert win.pause_btn.text() == "Pause"
    # the second resume reaches the sweep again; the rest of it is the fakes' soak test's
    qtbot.waitUntil(lambda: sum(isinstance(r, R.StateChanged) and r.new == State.SWEEP
                                for r in seen) == 3 and _engine_in(win, State.SWEEP),
                    timeout=300_000)
    qtbot.mouseClick(win.abort_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: bool(finished), timeout=300_000)
    assert finished == ["aborted"]
    assert [r.old for r in seen if isinstance(r, R.StateChanged)
            and r.new == State.PAUSED] == [State.SWEEP, State.SWEEP]
