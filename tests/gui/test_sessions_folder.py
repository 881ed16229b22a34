"""A sessions folder that cannot be written is said at once, with the fix, wherever it is met:
at launch, at the Settings dialog's Save, at Start scan, and in an unattended run."""

import os
import subprocess
import sys

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QDialogButtonBox, QMessageBox

from sarco_gui.app import parse_gui_args
from sarco_gui.config import Config
from sarco_gui.gui.dialogs.settings import SettingsDialog
from sarco_gui.gui.windows.main_window import MainWindow
from sarco_gui.settings import load_settings
from tests.conftest import fast_twin


def _bad_folder(tmp_path):
    """A folder nobody can create, root included: its parent is a regular file."""
    (tmp_path / "file.txt").write_text("not a folder")
    return tmp_path / "file.txt" / "sessions"


def _window(qtbot, tmp_path, sessions_dir=None):
    extra = ["--sessions-dir", str(sessions_dir)] if sessions_dir else []
    opts = parse_gui_args(["--settings", str(tmp_path / "settings.toml"), "--speed", "max",
                           "--subject", "S-test", *extra])
    win = MainWindow(fast_twin(Config()), opts, load_settings(opts.settings))
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    return win


def _shown_boxes(win):
    return [b for b in win.findChildren(QMessageBox) if b.isVisible()]


def test_start_with_an_unusable_folder_shows_why_and_starts_nothing(qtbot, tmp_path):
    bad = _bad_folder(tmp_path)
    win = _window(qtbot, tmp_path, bad)
    qtbot.waitUntil(lambda: bool(_shown_boxes(win)), timeout=5_000)  # said at launch
    box = _shown_boxes(win)[0]
    assert str(bad) in box.informativeText() and "Settings" in box.informativeText()
    qtbot.mouseClick(box.button(QMessageBox.StandardButton.Close), Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not _shown_boxes(win), timeout=5_000)

    refused = []
    win.start_refused.connect(refused.append)
    qtbot.mouseClick(win.start_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: bool(_shown_boxes(win)), timeout=5_000)
    box = _shown_boxes(win)[0]
    assert "no scan can start" in box.text()
    assert box.informativeText().startswith(f"cannot save sessions in {bad}: ")
    assert win.launcher is None and win.start_btn.isEnabled() and refused
    assert str(bad) in win.message.text() and str(bad) in win.statusBar().currentMessage()
    # the dialog leads to the fix
    settings = next(b for b in box.buttons() if b.text().startswith("Settings"))
    qtbot.mouseClick(settings, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: any(d.isVisible() for d in win.findChildren(SettingsDialog)),
                    timeout=5_000)
    dlg = next(d for d in win.findChildren(SettingsDialog) if d.isVisible())
    dlg.sessions.setText(str(tmp_path / "good"))
    qtbot.mouseClick(dlg.findChild(QDialogButtonBox).button(QDialogButtonBox.StandardButton.Save),
                     Qt.MouseButton.LeftButton)
    assert win.sessions_dir == tmp_path / "good"


def test_settings_refuse_to_save_a_folder_that_cannot_be_written(qtbot, tmp_path):
    win = _window(qtbot, tmp_path, tmp_path / "sessions")
    dlg = win.open_settings()
    bad = _bad_folder(tmp_path)
    dlg.sessions.setText(str(bad))
    save = dlg.findChild(QDialogButtonBox).button(QDialogButtonBox.StandardButton.Save)
    qtbot.mouseClick(save, Qt.MouseButton.LeftButton)
    assert dlg.isVisible(), "the dialog closed on an unusable folder"
    assert dlg.error.text().startswith(f"cannot save sessions in {bad}: a file is in the way")
    assert win.sessions_dir == tmp_path / "sessions"
    assert load_settings(tmp_path / "settings.toml").sessions_dir != bad  # not for next time


def test_an_unattended_run_with_an_unusable_folder_exits_2_at_once(tmp_path):
    bad = _bad_folder(tmp_path)
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    r = subprocess.run([sys.executable, "-m", "sarco_gui.gui.main", "--sim", "--autostart",
                        "--quit-when-done", "--speed", "max", "--sessions-dir", str(bad),
                        "--settings", str(tmp_path / "settings.toml")],
                       capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith(f"sarco-gui: error: cannot save sessions in {bad}: ")
    assert "--sessions-dir" in r.stderr
