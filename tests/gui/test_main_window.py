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
