"""``sarco-gui --self-test``: does this installation work, on this machine, without hardware?

Meant for the frozen bundle (``installer/build.sh``, docs/installer.md) — it is what catches a
data file, a Qt plugin or a library the bundle lacks — and it runs the same from a source
checkout (``tests/test_selftest.py``). In order:

1. **Qt and resources**: the application on the ``offscreen`` platform (unless
   ``QT_QPA_PLATFORM`` says another), the PNG and SVG image plugins, every library's version
   as Help ▸ About shows it (the packages' metadata), the application icon and the twin's own
   calibration in ``resources/``.
2. **Devices**: every simulated device opened through its own transport, queried and closed
   again — the motion and force firmware twins on pseudo-terminals through pyserial (where
   the system has them: ``HAS_PTY``), the depth camera through pyrealsense2's software
   device, the ultrasound twin's image stream — the same check as **Tools ▸ Check devices**
   (:func:`sarco_gui.support.check_devices`).
3. **Window**: the scanning window created and drawn once (pyqtgraph's plots in it).
4. **Scan**: a short scan started from that window, exactly as its Start button does: a scan
   process from the fork server, every step of the real procedure (home, the force sensor's
   calibration, 8 captures, the fit, the plan, approach, sweep, retract) but a sweep of 5°
   (θ −5 … 0°, about 45 frames) in simulated time as fast as the host keeps up; the twins on
   their pseudo-terminals at the faithful defaults (1 ms physics, 1280 × 720 depth, 10 fps
   B-mode). The tests' fast twin was not taken: its time comes from the in-memory link, which
   skips pyserial and the tty altogether, and on the pty link its other settings saved less
   than the spread between runs (measured on a shared 2-core machine, short scans in one
   process: 8.5 s with all of them against 8.2 s with the defaults; the smaller depth mode
   alone 8.7 – 12.3 s against 11.1 – 12.1 s). The window's thickness-profile analysis
   process and the session writer run as in a scan; it must end *done*.
5. **Session**: the folder read back with the session reader
   (:func:`sarco_gui.store.catalog.open_session`): no problems, the frames, the telemetry, the
   captured clouds (PLY), the fit, and the twin's own calibration
   (``resources/twin-calibration``) recorded as in force.
6. **Measurement**: the automatic thickness measurement (the shipped line classifier,
   ``analysis/layers_model.json``) of a few of the frames read back; one must find the layer.

Everything goes to a temporary folder that is removed afterwards: no saved settings are read
or written, the site's configuration and calibration file are not used, no session is left
in the sessions folder. One line is printed, ``sarco-gui self-test: PASS (…) in N s`` (exit
status 0) or ``sarco-gui self-test: FAIL: what (…)`` (exit status 1); details go to the log
file (Help ▸ Log viewer).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

__all__ = ["PREFIX", "SCAN_TIMEOUT_S", "SelfTestFailed", "run_self_test", "self_test_config"]

log = logging.getLogger("sarco_gui.selftest")

PREFIX = "sarco-gui self-test"
SCAN_TIMEOUT_S = 300.0  # the short scan takes 10 – 20 s; a loaded PC gets ample room
THETA_DEG = (-5.0, 0.0)  # the sweep's range: a short scan, every step of the real one
SCAN_Z_MM = 25.0  # the scan plane near the linear guide's home: 1 s of travel, not 7.5 s
DEVICES = ("motion controller", "force/torque sensor", "depth camera", "ultrasound")
# The firmware twins are reached through pseudo-terminals where the system has them (POSIX);
# elsewhere (Windows) through the in-memory link — the same drivers and bytes, no pyserial —
# and the verdict says so (installer/WINDOWS.md).
HAS_PTY = hasattr(os, "openpty")


class SelfTestFailed(Exception):
    """A stage of the self-test failed; the message is the verdict's ``FAIL: …``."""


def self_test_config(workdir: Path):
    """The built-in configuration (not the saved settings, not a ``--config`` file) with every
    device the twin on its faithful link, a short sweep, and a calibration file that does not
    exist in ``workdir`` — so the scan runs with the twin's own calibration from
    ``resources/``, as on a freshly installed machine. The scan plane is near the guide's
    home (:data:`SCAN_Z_MM`): the z move is tested, its length is not the point."""
    from sarco_gui.config import Config  # noqa: PLC0415

    cfg = Config()
    return dataclasses.replace(
        cfg,
        devices=dataclasses.replace(cfg.devices, motion_port="sim", force_port="sim",
                                    camera="sim", ultrasound="sim",
                                    sim_link="pty" if HAS_PTY else "memory"),
        scan=dataclasses.replace(cfg.scan, theta_start_deg=THETA_DEG[0],
                                 theta_end_deg=THETA_DEG[1]),
        capture=dataclasses.replace(cfg.capture, scan_z_mm=SCAN_Z_MM),
        calibration=dataclasses.replace(cfg.calibration,
                                        file=str(workdir / "no-calibration.toml")))


def run_self_test(config=None, *, timeout_s: float = SCAN_TIMEOUT_S) -> tuple[int, str]:
    """Run every stage; returns (exit status, the one-line verdict). ``config`` replaces
    :func:`self_test_config` (tests: a device that is not there)."""
    t0 = time.monotonic()
    passed: list[str] = []
    try:
        with tempfile.TemporaryDirectory(prefix="sarco-self-test-") as tmp:
            work = Path(tmp)
            cfg = config if config is not None else self_test_config(work)
            _run(cfg, work, timeout_s, passed)
    except SelfTestFailed as exc:
        what = str(exc)
    except Exception as exc:  # noqa: BLE001 - an unexpected error is a failure, said in one line
        log.exception("self-test: unexpected error")
        traceback.print_exc(file=sys.stderr)
        what = f"unexpected {type(exc).__name__}: {exc}".splitlines()[0]
    else:
        line = f"{PREFIX}: PASS ({', '.join(passed)}) in {time.monotonic() - t0:.0f} s"
        log.info(line)
        return 0, line
    done = f"passed: {', '.join(passed)}; " if passed else ""
    line = f"{PREFIX}: FAIL: {what} ({done}after {time.monotonic() - t0:.0f} s)"
    log.error(line)
    return 1, line


def _run(cfg, work: Path, timeout_s: float, passed: list[str]) -> None:
    from PySide6.QtCore import QCoreApplication, QEvent  # noqa: PLC0415

    from sarco_gui.gui.main import GuiThreadCollector  # noqa: PLC0415

    app = _qt()
    passed.append(f"Qt {app.platformName()}")
    n = _devices(cfg)
    passed.append(f"devices {n}/{n}" + ("" if HAS_PTY else " (in-memory link: no pty here)"))
    collector = GuiThreadCollector()  # as the application runs: Qt objects die in this thread
    try:
        win = _window(cfg, work)
        try:
            passed.append("window drawn")
            folder = _scan(app, win, timeout_s)
            passed.append("scan done")
            session = _read_back(folder)
            passed.append(f"{session.n_frames} frames")
            passed.append("session read back")
            passed.append(f"auto thickness {_measure(session):.1f} mm")
        finally:
            win.close()  # aborts a scan still running, stops the analysis process
            app.processEvents()
            if win.launcher is not None and win.launcher.running():
                win.launcher.wait(30)
            # the window (its OpenGL view too) goes now, while the application runs: left to
            # the interpreter's exit, destroying it crashed the process under xcb after the
            # verdict
            win.deleteLater()
            QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    finally:
        collector.stop()


# --- the stages ----------------------------------------------------------------------------
def _qt():
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")  # no display needed
    from PySide6.QtCore import QCoreApplication, Qt  # noqa: PLC0415
    from PySide6.QtGui import QIcon, QImageReader  # noqa: PLC0415
    from PySide6.QtWidgets import QApplication  # noqa: PLC0415

    app = QApplication.instance()
    if app is None:
        QCoreApplication.setAttribute(Qt.ApplicationAttribute.AA_ShareOpenGLContexts)
        app = QApplication(sys.argv[:1])
    formats = {bytes(f).decode() for f in QImageReader.supportedImageFormats()}
    missing = [f for f in ("png", "svg") if f not in formats]
    if missing:
        raise SelfTestFailed(f"Qt: no image plugin for {', '.join(missing)} (Qt's imageformats "
                             f"plugins are missing here; it has: {', '.join(sorted(formats))})")
    from sarco_gui.support import NOT_INSTALLED, versions  # noqa: PLC0415

    unknown = [name for name, v in versions() if v == NOT_INSTALLED]
    if unknown:  # Help ▸ About would say "not installed" of a library the app runs on
        raise SelfTestFailed(f"versions: no version found for {', '.join(unknown)} (their "
                             "package metadata is not in this installation)")
    icon = _icon_path()
    if not icon.is_file():
        raise SelfTestFailed(f"resources: the application icon {icon} is missing")
    if QIcon(str(icon)).pixmap(32, 32).isNull():
        raise SelfTestFailed(f"resources: the application icon {icon} cannot be drawn")
    calibration = _twin_calibration()
    if not calibration.is_file():  # the twin would scan on its drawings' geometry, and fault
        raise SelfTestFailed(f"resources: the twin's own calibration {calibration} is missing")
    return app


def _twin_calibration() -> Path:
    from sarco_gui.config import SimConfig  # noqa: PLC0415
    from sarco_gui.runner.calibration import twin_calibration_path  # noqa: PLC0415

    return twin_calibration_path(SimConfig().calibration_seed)


def _icon_path() -> Path:
    from sarco_gui.gui import main  # noqa: PLC0415

    return Path(main.__file__).resolve().parents[2] / "resources" / "icons" / "sarco_gui.svg"


def _devices(cfg) -> int:
    """Open every device through its transport, query it, close it."""
    from sarco_gui.support import check_devices  # noqa: PLC0415

    rows = {r.device: r for r in check_devices(cfg, speed=None)}
    bad = [f"{r.device}: {r.state}" for r in rows.values() if not r.ok]
    if bad:
        raise SelfTestFailed("devices: " + "; ".join(bad))
    absent = [d for d in DEVICES if d not in rows]
    if absent:
        raise SelfTestFailed(f"devices: {', '.join(absent)} not checked (got "
                             f"{', '.join(rows) or 'none'})")
    for kind in DEVICES[:2] if HAS_PTY else ():  # the firmware twins: bytes through a tty
        r = rows[kind]
        if "pyserial" not in r.driver or not r.transport.startswith("/dev/"):
            raise SelfTestFailed(f"devices: the {kind} was not reached over a serial port "
                                 f"({r.driver}, {r.transport})")
    if "pyrealsense2" not in rows["depth camera"].driver:
        raise SelfTestFailed(f"devices: the depth camera is not pyrealsense2's "
                             f"({rows['depth camera'].driver})")
    for r in rows.values():
        log.info("self-test: %s: %s, %s: %s", r.device, r.driver, r.transport, r.state)
    return len(DEVICES)


def _window(cfg, work: Path):
    from sarco_gui.app import parse_gui_args  # noqa: PLC0415
    from sarco_gui.gui.windows.main_window import MainWindow  # noqa: PLC0415

    opts = parse_gui_args(["--sim", "--speed", "max", "--sessions-dir", str(work / "sessions"),
                           "--settings", str(work / "settings.toml"),
                           "--subject", "self-test", "--operator", "self-test"])
    (work / "sessions").mkdir()
    win = MainWindow(cfg, opts)
    win.show()
    win.redraw_all()
    shot = win.grab()  # the widgets and pyqtgraph's plots, drawn
    if shot.isNull() or shot.width() < 100:
        win.close()
        raise SelfTestFailed("window: the scanning window could not be drawn")
    return win


def _scan(app, win, timeout_s: float) -> Path:
    """Start a scan from the window and run its event loop until the session closes."""
    from PySide6.QtCore import QEventLoop, QTimer  # noqa: PLC0415

    loop = QEventLoop()
    ended: list[str] = []

    def finished(state: str) -> None:
        ended.append(state)
        loop.quit()

    win.scan_finished.connect(finished)
    refused: list[str] = []
    win.start_refused.connect(lambda why: (refused.append(why), loop.quit()))
    win.start_scan()  # as the Start button does; an error starting it is raised here
    if not refused and not ended:
        QTimer.singleShot(int(timeout_s * 1000), loop.quit)
        loop.exec()
    if refused:
        raise SelfTestFailed(f"scan: refused to start: {refused[0]}")
    if not ended:
        raise SelfTestFailed(f"scan: not finished after {timeout_s:g} s (stage: "
                             f"{win.model.stage or 'none'})")
    state, reason = win.outcome or (ended[0], "")
    if state != "done":
        raise SelfTestFailed(f"scan: ended {state}: {reason}")
    lights = {str(k): v for k, v in win.device_lights.states.items()}
    if any(v != "ok" for v in lights.values()):
        raise SelfTestFailed(f"scan: device lights not all ok after the scan: {lights}")
    if win.launcher is None or win.launcher.folder is None:
        raise SelfTestFailed("scan: done, but the window knows no session folder")
    win.launcher.wait(30)  # until the scan process has closed its devices
    return win.launcher.folder


def _read_back(folder: Path):
    """Read the session back as the review window does (a SessionData)."""
    from sarco_gui.errors import SarcoError  # noqa: PLC0415
    from sarco_gui.store.catalog import open_session  # noqa: PLC0415

    try:
        s = open_session(folder)
        if s.problems:
            raise SelfTestFailed(f"session: {'; '.join(s.problems)}")
        if s.meta.get("state") != "done":
            raise SelfTestFailed(f"session: session.json says {s.meta.get('state')!r}, not "
                                 "done")
        if s.n_frames == 0:
            raise SelfTestFailed("session: no ultrasound frames recorded")
        img = s.frame_image(s.n_frames // 2)
        if img.ndim != 2 or not img.any():
            raise SelfTestFailed(f"session: frame {s.n_frames // 2} is empty")
        if len(s.telemetry.get("t_s", ())) < 100:
            raise SelfTestFailed("session: under 100 rows of telemetry")
        clouds = s.captured_clouds()
        if not clouds or any(len(pts) == 0 for _, _, pts in clouds):
            raise SelfTestFailed("session: no captured clouds read back")
        if not s.fit or not s.fit.get("arcs"):
            raise SelfTestFailed("session: no fitted arcs")
        cal = s.meta.get("device_calibration") or {}
        if cal.get("source") != "file":
            raise SelfTestFailed("session: the twin's own calibration was not in force "
                                 "(resources/twin-calibration missing?)")
    except SarcoError as exc:
        raise SelfTestFailed(f"session: {exc}") from None
    log.info("self-test: session %s: %d frames, %d telemetry rows, %d clouds", folder,
             s.n_frames, len(s.telemetry["t_s"]), len(clouds))
    return s


def _measure(s, tries: int = 6) -> float:
    """The automatic measurement (scikit-image, the shipped line classifier
    ``analysis/layers_model.json``) of a few frames spread over the sweep, as the thickness
    profile and Auto-measure run it; the first thickness found."""
    from sarco_gui.analysis import layers  # noqa: PLC0415
    from sarco_gui.store.catalog import simulated_phantom  # noqa: PLC0415

    try:
        layers.load_model()
    except (OSError, ValueError) as exc:
        raise SelfTestFailed(f"measurement: the line classifier {layers.MODEL_PATH} cannot be "
                             f"read ({exc})") from None
    subject = simulated_phantom(s.meta) or "thigh"
    found = []
    for i in sorted({round(k * (s.n_frames - 1) / max(tries - 1, 1)) for k in range(tries)}):
        a = layers.analyse(s.frame_image(i), s.spacing_mm, scan_subject=subject)
        log.info("self-test: frame %d measured: muscle %s mm, fat %s mm %s", i,
                 a.muscle.thickness_mm, a.fat.thickness_mm, "; ".join(a.notes))
        if a.muscle.thickness_mm is not None:
            found.append(a.muscle.thickness_mm)
    if not found:
        raise SelfTestFailed(f"measurement: no thickness found in {tries} frames of the "
                             f"{subject}")
    return float(found[0])
