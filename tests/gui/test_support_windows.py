"""The hospital engineer's windows, driven from the main window's menus: Help ▸ About, Help ▸ Log
viewer, Tools ▸ Check devices, Tools ▸ Configuration; and the session browser's state of a
session a scan is recording now."""

import dataclasses
import logging
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("PySide6")

from PySide6.QtCore import Qt  # noqa: E402
from PySide6.QtWidgets import QApplication, QLabel  # noqa: E402

from sarco_gui import __version__  # noqa: E402
from sarco_gui import records as R  # noqa: E402
from sarco_gui.app import parse_gui_args  # noqa: E402
from sarco_gui.config import Config  # noqa: E402
from sarco_gui.gui.windows.main_window import MainWindow  # noqa: E402
from sarco_gui.gui.windows.review_window import ReviewWindow  # noqa: E402
from sarco_gui.gui.windows.session_browser import COLUMNS, SessionBrowser  # noqa: E402
from sarco_gui.store.session import SessionWriter  # noqa: E402
from tests.conftest import fast_twin  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SHOTS = os.environ.get("SARCO_SHOTS")  # a folder: save each window's screenshot there


def _window(qtbot, tmp_path, config=None, *extra):
    win = MainWindow(config or Config(), parse_gui_args(["--sessions-dir", str(tmp_path / "s"),
                                                         "--settings",
                                                         str(tmp_path / "settings.toml"),
                                                         *extra]))
    qtbot.addWidget(win)
    return win


def _action(win, menu_title: str, text: str):
    """The menu bar's action ``menu_title ▸ text`` (the text without '&' and '…')."""
    def clean(s):
        return s.replace("&", "").replace("…", "").strip()
    for a in win.menuBar().actions():
        if clean(a.text()) == menu_title:
            menu = a.menu()
            menu.aboutToShow.emit()
            for b in menu.actions():
                if clean(b.text()).startswith(text):
                    return b
    raise AssertionError(f"no {menu_title} ▸ {text} in the menu bar")


def _opened(win, kind):
    found = [w for w in win.support_menus.windows if isinstance(w, kind)]
    assert found, f"no {kind.__name__} opened"
    return found[-1]


def _shot(qtbot, w, name):
    qtbot.waitExposed(w)
    if SHOTS:
        w.grab().save(str(Path(SHOTS) / f"screenshot-{name}.png"))


# --- Help ▸ About ----------------------------------------------------------------------------
def test_about_shows_versions_and_paths_and_copies_them(qtbot, tmp_path):
    from sarco_gui.gui.windows.about import AboutDialog

    cfg_file = tmp_path / "site.toml"
    cfg_file.write_text("[scan]\nforce_setpoint_n = 2.0\n")
    win = _window(qtbot, tmp_path, None, "--config", str(cfg_file))
    _action(win, "Help", "About").trigger()
    dlg = _opened(win, AboutDialog)
    _shot(qtbot, dlg, "about")
    shown = {}
    for i in range(dlg.tree.topLevelItemCount()):
        top = dlg.tree.topLevelItem(i)
        for j in range(top.childCount()):
            shown[top.child(j).text(0)] = top.child(j).text(1)
    assert shown["sarco_gui"] == __version__
    for lib in ("Python", "Qt (runtime)", "PySide6", "numpy", "scipy", "pyqtgraph", "open3d",
                "pyrealsense2", "pyserial"):
        assert shown[lib] and shown[lib][0].isdigit(), (lib, shown[lib])
    assert shown["configuration: --config"] == str(cfg_file)
    assert shown["sessions folder"] == str(tmp_path / "s")
    assert shown["settings file"].startswith(str(tmp_path / "settings.toml"))
    assert shown["log file"].endswith("sarco.log")
    assert Path(shown["installed in"]) == ROOT / "sarco_gui"
    qtbot.mouseClick(dlg.copy_btn, Qt.MouseButton.LeftButton)
    text = QApplication.clipboard().text()
    assert f"sarco_gui {__version__}" in text and str(cfg_file) in text and "numpy" in text


# --- Help ▸ Log viewer -----------------------------------------------------------------------
def test_log_viewer_shows_the_gui_log_file_filters_and_follows(qtbot, tmp_path):
    from sarco_gui.gui.windows.log_viewer import LogViewer
    from sarco_gui.support import log_file, log_to_file

    handler = log_to_file(force=True)  # what sarco-gui's main() installs
    try:
        log = logging.getLogger("sarco_gui.test")
        log.info("the first line")
        log.warning("a warning line")
        handler.flush()
        win = _window(qtbot, tmp_path)
        _action(win, "Help", "Log viewer").trigger()
        viewer = _opened(win, LogViewer)
        _shot(qtbot, viewer, "log-viewer")
        assert viewer.path == log_file() and str(log_file()) in viewer.where.text()
        assert "the first line" in viewer.text() and "a warning line" in viewer.text()
        viewer.level.setCurrentText("WARNING")
        assert "the first line" not in viewer.text() and "a warning line" in viewer.text()
        try:
            raise ValueError("boom")
        except ValueError:
            log.exception("something failed")
        handler.flush()
        qtbot.waitUntil(lambda: "something failed" in viewer.text(), timeout=5000)
        assert "ValueError: boom" in viewer.text()  # the traceback belongs to its entry
    finally:
        logging.getLogger().removeHandler(handler)
        handler.close()


# --- Tools ▸ Check devices -------------------------------------------------------------------
def _device_check(win):
    from sarco_gui.gui.windows.device_check import DeviceCheckWindow

    _action(win, "Tools", "Check devices").trigger()
    dc = _opened(win, DeviceCheckWindow)
    assert dc.running() or dc.rows is not None  # in a worker thread: the window answers
    dc.wait(120)
    return dc


def _table(dc):
    from sarco_gui.gui.windows.device_check import STATE

    return {dc.table.item(i, 0).text(): dc.table.item(i, STATE).text()
            for i in range(dc.table.rowCount())}


def test_device_check_on_the_twin_shows_every_device_ok(qtbot, tmp_path):
    win = _window(qtbot, tmp_path, fast_twin(Config()))
    dc = _device_check(win)
    _shot(qtbot, dc, "device-check")
    rows = _table(dc)
    assert set(rows) == {"motion controller", "force/torque sensor", "depth camera",
                         "ultrasound", "phantom"}
    assert all(s.startswith("ok") or k == "phantom" for k, s in rows.items()), rows
    assert dc.status.text().startswith("All 5 ok")


def test_device_check_shows_the_reason_a_real_device_failed(qtbot, tmp_path):
    cfg = fast_twin(Config())
    cfg = dataclasses.replace(cfg, devices=dataclasses.replace(cfg.devices,
                                                               motion_port="/dev/ttyNOPE0"))
    win = _window(qtbot, tmp_path, cfg)
    dc = _device_check(win)
    rows = _table(dc)
    assert rows["motion controller"].startswith("FAILED")
    assert "cannot open serial port /dev/ttyNOPE0" in rows["motion controller"]
    assert "\n" not in rows["motion controller"]
    assert rows["force/torque sensor"].startswith("ok")
    assert "1 of 5 failed: motion controller: cannot open serial port /dev/ttyNOPE0" \
        in dc.status.text()


def test_device_check_is_refused_while_a_scan_runs(qtbot, tmp_path):
    class Running:  # a launcher whose scan process runs
        def running(self):
            return True

        def abort(self):
            pass

        def wait(self, timeout=None):
            pass

    win = _window(qtbot, tmp_path)
    win.launcher = Running()
    try:
        act = _action(win, "Tools", "Check devices")
        assert not act.isEnabled()
        assert win.support_menus.open_device_check() is None
        assert "when the scan has ended" in win.statusBar().currentMessage()
    finally:
        win.launcher = None


# --- Tools ▸ Configuration -------------------------------------------------------------------
def test_configuration_view_shows_every_field_and_its_sources(qtbot, tmp_path):
    import tomllib

    from sarco_gui.gui.windows.config_view import ConfigWindow

    cfg_file = tmp_path / "site.toml"
    cfg_file.write_text("[scan]\nforce_hard_limit_n = 9.0\n")
    from sarco_gui.config import load_config

    win = _window(qtbot, tmp_path, load_config(cfg_file), "--config", str(cfg_file))
    _action(win, "Tools", "Configuration").trigger()
    cv = _opened(win, ConfigWindow)
    _shot(qtbot, cv, "configuration")
    assert cv.view.isReadOnly()
    assert str(cfg_file) in cv.sources.text() and "defaults" in cv.sources.text()
    table = tomllib.loads(cv.view.toPlainText())
    for f in dataclasses.fields(win.config):
        section = getattr(win.config, f.name)
        assert set(table[f.name]) == {g.name for g in dataclasses.fields(section)}, f.name
    s = table["scan"]
    assert s["force_hard_limit_n"] == 9.0 and s["force_soft_limit_n"] == 6.0
    assert s["watchdog_s"] == 0.1 and s["ultrasound_watchdog_s"] == 0.35
    assert table["capture"]["max_radius_mm"] == 200.0
    qtbot.mouseClick(cv.copy_btn, Qt.MouseButton.LeftButton)
    assert QApplication.clipboard().text() == cv.view.toPlainText()


# --- the session browser: recording, not interrupted -----------------------------------------
def _browser_state(browser) -> str:
    browser.refresh()
    assert browser.table.rowCount() == 1
    return browser.table.item(0, COLUMNS.index("state")).text()


def test_browser_says_recording_while_a_writer_is_open(qtbot, tmp_path):
    folder = tmp_path / "20261215-041000_s1_abc123"
    writer = SessionWriter(folder)
    writer(R.SessionStarted(0.0, "abc123", {"subject": "s1"}))
    browser = SessionBrowser(tmp_path)
    qtbot.addWidget(browser)
    try:
        assert _browser_state(browser) == "Recording"
        review = ReviewWindow(folder)  # the review window's header says so too (not "running")
        qtbot.addWidget(review)
        head = " ".join(w.text() for w in review.findChildren(QLabel))
        assert "<b>Recording</b>" in head and "running" not in head
    finally:
        writer(R.SessionClosed(2.0, "done", "scan complete"))
    assert _browser_state(browser) == "Done"


_WRITER = """
import sys, time
from pathlib import Path
from sarco_gui import records as R
from sarco_gui.store.session import SessionWriter
w = SessionWriter(Path(sys.argv[1]))
w(R.SessionStarted(0.0, "dead01", {"subject": "s2"}))
print("open", flush=True)
time.sleep(600)
"""


def test_browser_says_interrupted_once_the_writer_is_killed(qtbot, tmp_path):
    folder = tmp_path / "20261215-041100_s2_dead01"
    p = subprocess.Popen([sys.executable, "-c", _WRITER, str(folder)], stdout=subprocess.PIPE,
                         text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    browser = SessionBrowser(tmp_path)
    qtbot.addWidget(browser)
    try:
        assert p.stdout.readline().strip() == "open"
        assert _browser_state(browser) == "Recording"
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.wait(30)
        p.stdout.close()
    qtbot.waitUntil(lambda: _browser_state(browser) == "Interrupted", timeout=5000)


def test_the_app_writes_its_log_file(tmp_path):
    """``sarco-gui`` itself logs to the rotating file the log viewer shows (in the user's state
    folder); before, only the CLI had a log file."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "QT_QPA_PLATFORM": "offscreen",
           "XDG_STATE_HOME": str(tmp_path / "state")}
    r = subprocess.run([sys.executable, "-m", "sarco_gui.gui.main", "--quit-when-done",
                        "--sessions-dir", str(tmp_path / "s"), "--settings",
                        str(tmp_path / "settings.toml")],
                       capture_output=True, text=True, timeout=180, env=env)
    assert r.returncode == 0, r.stderr
    log = tmp_path / "state" / "sarco_gui" / "log" / "sarco.log"
    assert "INFO MainProcess sarco_gui: sarco-gui started: --quit-when-done" in \
        log.read_text(encoding="utf-8")
