import pytest

pytest.importorskip("PySide6")

from sarco_gui.app import parse_gui_args  # noqa: E402
from sarco_gui.config import Config  # noqa: E402
from sarco_gui.gui.windows.main_window import MainWindow  # noqa: E402


def test_main_window_opens_on_the_simulated_device(qtbot, tmp_path):
    opts = parse_gui_args(["--sessions-dir", str(tmp_path)])
    assert opts.sim and opts.sessions_dir == tmp_path
    win = MainWindow(Config(), opts)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    assert "simulated device" in win.windowTitle()
    shot = tmp_path / "shot.png"
    win.save_screenshot(shot)
    assert shot.stat().st_size > 1000


def test_gui_entry_point_screenshot_and_quit(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("sarco-gui")
    shot = tmp_path / "s.png"
    r = subprocess.run([str(exe), "--quit-when-done", "--screenshot", str(shot)],
                       capture_output=True, text=True, timeout=120,
                       env={**__import__("os").environ, "QT_QPA_PLATFORM": "offscreen"})
    assert r.returncode == 0, r.stderr
    assert shot.stat().st_size > 1000


def test_gui_bad_config_is_reported(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    bad = tmp_path / "bad.toml"
    bad.write_text("[fit]\nn_arcs = 0\n")
    exe = Path(sys.executable).with_name("sarco-gui")
    r = subprocess.run([str(exe), "--config", str(bad)],
                       capture_output=True, text=True, timeout=120,
                       env={**os.environ, "QT_QPA_PLATFORM": "offscreen"})
    assert r.returncode == 2
    assert "n_arcs must be ≥ 1" in r.stderr and "Traceback" not in r.stderr


def test_skipped_live_updates_are_reported_once_the_scan_process_ends(qtbot, tmp_path):
    from sarco_gui.runner import ScanLauncher

    win = MainWindow(Config(), parse_gui_args(["--sessions-dir", str(tmp_path)]))
    qtbot.addWidget(win)
    la = ScanLauncher(Config(), tmp_path)  # never started: not running
    win.launcher = la
    la.dropped = 1234
    win.statusBar().showMessage("Session done — saved in X")
    win.redraw_all()
    assert win.statusBar().currentMessage() == (
        "Session done — saved in X · the live view skipped 1234 updates to keep up (the "
        "session has every record)")
    win.redraw_all()  # said once
    assert win.statusBar().currentMessage().count("skipped") == 1


def test_an_unknown_phantom_is_refused_before_any_window_opens(capsys):
    with pytest.raises(SystemExit):
        parse_gui_args(["--phantom", "watermelon"])
    assert "unknown phantom 'watermelon'" in capsys.readouterr().err
    assert parse_gui_args([]).phantom is None  # the configured phantom


def test_a_scan_that_ends_says_what_it_recorded_and_offers_the_review(qtbot, tmp_path,
                                                                      scanned_session):
    import shutil

    from PySide6.QtCore import Qt

    from sarco_gui import records as R
    from sarco_gui.gui.widgets.status import recorded_text
    from sarco_gui.runner import ScanLauncher
    from sarco_gui.store.summary import summarize

    folder = tmp_path / scanned_session.name
    shutil.copytree(scanned_session, folder)
    win = MainWindow(Config(), parse_gui_args(["--sessions-dir", str(tmp_path)]))
    qtbot.addWidget(win)
    win.show()
    win.launcher = ScanLauncher(Config(), tmp_path)  # as if it had run: never started
    win.launcher.folder = folder
    with qtbot.waitSignal(win.scan_finished) as sig:
        win.on_record(R.SessionClosed(99.0, "done", "scan complete"))
    assert sig.args == ["done"]
    s = summarize(folder)
    assert win.summary.text.text() == recorded_text(s)
    assert win.summary.text.text().splitlines() == [
        "Done: scan complete",
        f"{s['n_frames']} frames over θ {s['theta_range_deg'][0]:.1f} … "
        f"{s['theta_range_deg'][1]:.1f}° kept, 0 dropped",
        f"radial force in the sweep {s['force']['mean_n']:.2f} ± {s['force']['sd_n']:.2f} N "
        f"(range {s['force']['min_n']:.2f} – {s['force']['max_n']:.2f} N)"]
    qtbot.mouseClick(win.summary.review_btn, Qt.MouseButton.LeftButton)
    review = win.review_windows[-1]
    qtbot.addWidget(review)
    assert review.isVisible() and review.data.folder == folder


def test_the_summary_of_a_session_without_frames_or_force():
    from sarco_gui.gui.widgets.status import recorded_text

    s = {"state": "fault", "reason": "no contact", "n_frames": 0, "theta_range_deg": None,
         "force": {"mean_n": None, "sd_n": None}}
    assert recorded_text(s) == "Fault: no contact\n0 frames kept, 0 dropped"
