"""Make the hospital engineer's screenshots in docs/: About, the log viewer, the device check and
the configuration view, from a throw-away home folder (nothing of the user's is read or written).

    QT_QPA_PLATFORM=offscreen .venv/bin/python docs/make_support_screenshots.py

A short simulated scan (θ −10 … 0°) runs first through the app's scan process, so the log holds
what a scan writes to it (the window's lines and the scan process's). The device check uses the
twin with the motion controller configured on a serial port that is not there, to show a
failed device's line.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

HOME = Path(tempfile.mkdtemp(prefix="sarco-shots-"))
for var in ("CONFIG", "DATA", "STATE", "CACHE"):
    os.environ[f"XDG_{var}_HOME"] = str(HOME / var.lower())

from PySide6.QtWidgets import QApplication  # noqa: E402

from sarco_gui.app import parse_gui_args  # noqa: E402
from sarco_gui.config import load_config  # noqa: E402
from sarco_gui.gui.windows.main_window import MainWindow  # noqa: E402
from sarco_gui.runner import ScanLauncher  # noqa: E402
from sarco_gui.support import log_to_file  # noqa: E402

SITE = """\
# the site's configuration
[scan]
theta_start_deg = -10.0
theta_end_deg = 0.0
force_hard_limit_n = 9.0

[devices]
sim_link = "memory"
sim_step_ms = 2.0
sim_camera_mode = "848x480"
sim_ultrasound_fps = 5.0
"""


def main() -> None:
    docs = Path(__file__).resolve().parent
    app = QApplication.instance() or QApplication(sys.argv[:1])
    log_to_file()
    site = HOME / "site.toml"
    site.write_text(SITE, encoding="utf-8")
    cfg = load_config(site)
    sessions = HOME / "sessions"
    la = ScanLauncher(cfg, sessions, speed=None, subject="demo", operator="engineer")
    la.start()
    la.wait(600)
    win = MainWindow(cfg, parse_gui_args(["--config", str(site), "--sessions-dir",
                                          str(sessions)]))
    menus = win.support_menus

    def shot(w, name, size=None):
        if size:
            w.resize(*size)
        w.show()
        for _ in range(5):
            app.processEvents()
        w.grab().save(str(docs / f"screenshot-{name}.png"))
        print(f"saved docs/screenshot-{name}.png")

    shot(menus.open_about(), "about")
    viewer = menus.open_log()
    shot(viewer, "log-viewer", (1100, 560))
    shot(menus.open_config(), "configuration", (640, 900))
    import dataclasses  # noqa: PLC0415

    win.config = dataclasses.replace(cfg, devices=dataclasses.replace(
        cfg.devices, motion_port="/dev/ttyUSB0"))
    dc = menus.open_device_check()
    dc.wait(120)
    shot(dc, "device-check", (1200, 330))


if __name__ == "__main__":
    main()
