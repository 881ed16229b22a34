"""Application composition without Qt: command-line options of ``sarco-gui`` and where things go.

Kept outside ``gui/`` so the options and defaults are testable (and reusable by the CLI) without a
display; ``sarco_gui.gui.main`` turns them into windows.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import platformdirs

from sarco_gui import __version__

__all__ = ["GuiOptions", "default_sessions_dir", "parse_gui_args", "resolve_sessions_dir"]


def default_sessions_dir() -> Path:
    """Where sessions go unless the settings or ``--sessions-dir`` say otherwise."""
    return Path(platformdirs.user_data_dir("sarco_gui", appauthor=False)) / "sessions"


@dataclass(frozen=True)
class GuiOptions:
    sim: bool
    sessions_dir: Path | None  # None: the saved setting, else default_sessions_dir()
    config: Path | None
    screenshot: Path | None
    autostart: bool
    quit_when_done: bool
    speed: float | None = 1.0
    settings: Path | None = None  # None: default_settings_path()
    review: Path | None = None  # open this session folder in the review window


def resolve_sessions_dir(options: GuiOptions, saved: Path | None) -> Path:
    """``--sessions-dir``, else the folder chosen in the settings, else the user's data dir."""
    return options.sessions_dir or saved or default_sessions_dir()


def parse_gui_args(argv: list[str] | None = None) -> GuiOptions:
    p = argparse.ArgumentParser(prog="sarco-gui", description="sarco_gui desktop application: "
                                "robotic ultrasound scanning for sarcopenia screening.")
    p.add_argument("--version", action="version", version=f"sarco-gui {__version__}")
    dev = p.add_mutually_exclusive_group()
    dev.add_argument("--sim", dest="sim", action="store_true", default=True,
                     help="use the simulated device (the default)")
    dev.add_argument("--real", dest="sim", action="store_false",
                     help="use the real device as configured")
    p.add_argument("--sessions-dir", type=Path, default=None, metavar="DIR",
                   help=f"where sessions are saved (default {default_sessions_dir()})")
    p.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="TOML configuration file overriding the defaults and saved settings")
    p.add_argument("--settings", type=Path, default=None, metavar="FILE",
                   help="where the settings are saved between runs (default: the user's "
                   "configuration folder)")
    p.add_argument("--review", type=Path, default=None, metavar="SESSION",
                   help="open a saved session folder in the review window")
    p.add_argument("--screenshot", type=Path, default=None, metavar="FILE",
                   help="save a PNG of the main window (at the end with --quit-when-done)")
    p.add_argument("--autostart", action="store_true", help="start a scan at once")
    p.add_argument("--quit-when-done", action="store_true",
                   help="quit when the scan ends (or at once if none was started)")
    p.add_argument("--speed", default="1", metavar="N|max",
                   help="simulated time: real time × N (default 1), or max")
    a = p.parse_args(argv)
    from sarco_gui.devices.sim.clock import parse_speed  # noqa: PLC0415

    try:
        speed = parse_speed(a.speed)
    except ValueError as exc:
        p.error(f"--speed: {exc}")
    return GuiOptions(sim=a.sim, sessions_dir=a.sessions_dir, config=a.config,
                      screenshot=a.screenshot, autostart=a.autostart,
                      quit_when_done=a.quit_when_done, speed=speed, settings=a.settings,
                      review=a.review)


class ScanLauncher:
    """Runs one scan for the GUI in a worker thread: opens the devices there (so the GUI thread
    never waits on a device), writes the session, and forwards the operator's commands."""

    def __init__(self, config, sessions_dir: Path, *, speed: float | None = 1.0,
                 subject: str = "anonymous", operator: str = "", subscribers=()) -> None:
        import threading  # noqa: PLC0415

        self.config, self.sessions_dir, self.speed = config, Path(sessions_dir), speed
        self.subject, self.operator = subject, operator
        self.subscribers = list(subscribers)
        self.engine = None
        self.folder: Path | None = None
        self.error: str | None = None
        self._ready = threading.Event()
        self._estop = False
        self._thread = threading.Thread(target=self._run, name="scan", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        from sarco_gui.devices.factory import open_devices  # noqa: PLC0415
        from sarco_gui.engine.engine import ScanEngine  # noqa: PLC0415
        from sarco_gui.errors import SarcoError  # noqa: PLC0415
        from sarco_gui.store.session import SessionWriter, new_session_dir  # noqa: PLC0415

        try:
            devs = open_devices(self.config.devices, speed=self.speed,
                                hand_eye=self.config.hand_eye)
        except SarcoError as exc:
            self.error = str(exc)
            self._ready.set()
            return
        try:
            self.folder = new_session_dir(self.sessions_dir, self.subject)
            writer = SessionWriter(self.folder, hand_eye=self.config.hand_eye)
            engine = ScanEngine(devs, self.config, subject=self.subject,
                                operator=self.operator)
            engine.interactive = True
            engine.subscribe(writer)
            for s in self.subscribers:
                engine.subscribe(s)
            self.engine = engine
            self._ready.set()
            if self._estop:
                engine.emergency_stop()
            try:
                engine.run()
            finally:
                writer.close()
        finally:
            devs.close()
            self._ready.set()

    def running(self) -> bool:
        return self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def pause(self) -> None:
        if self.engine:
            self.engine.pause()

    def resume(self) -> None:
        if self.engine:
            self.engine.resume()

    def abort(self) -> None:
        if self.engine:
            self.engine.abort()

    def emergency_stop(self) -> None:
        self._estop = True
        if self.engine:
            self.engine.emergency_stop()
