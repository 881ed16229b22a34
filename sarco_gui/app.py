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
    subject: str | None = None  # pre-filled pseudonym and operator (demos, unattended runs)
    operator: str | None = None
    phantom: str | None = None  # the simulated subject (None: the configured one)
    self_test: bool = False  # check the installation on the twins and exit (gui/selftest.py)
    redraw_ms: int = 25  # the live panels' redraw tick (a third of them per tick)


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
    p.add_argument("--subject", default=None, metavar="PSEUDONYM",
                   help="the subject's pseudonym (pre-filled)")
    p.add_argument("--operator", default=None, metavar="NAME", help="the operator (pre-filled)")
    p.add_argument("--autostart", action="store_true", help="start a scan at once")
    p.add_argument("--quit-when-done", action="store_true",
                   help="quit when the scan ends (or at once if none was started)")
    p.add_argument("--speed", default="1", metavar="N|max",
                   help="simulated time: real time × N (default 1), or max")
    p.add_argument("--phantom", default=None, metavar="NAME",
                   help="simulated phantom: bean-curd (default), piggy-bank or thigh")
    p.add_argument("--redraw-ms", type=int, default=25, metavar="MS",
                   help="the scanning window's redraw tick (default 25 ms: each live panel "
                   "about 13 times a second); a longer one spares a slow PC or a remote "
                   "desktop (10 - 1000 ms)")
    p.add_argument("--self-test", action="store_true",
                   help="check this installation and exit: every simulated device opened "
                   "through its transport, a short scan without a display, its session read "
                   "back; prints one line, exit status 0 if it passed (other options and the "
                   "saved settings are not used)")
    a = p.parse_args(argv)
    from sarco_gui.devices.sim.clock import parse_speed  # noqa: PLC0415
    from sarco_gui.devices.sim.phantoms import MODELS  # noqa: PLC0415

    try:
        speed = parse_speed(a.speed)
    except ValueError as exc:
        p.error(f"--speed: {exc}")
    if not 10 <= a.redraw_ms <= 1000:
        p.error(f"--redraw-ms: must be between 10 and 1000 ms, got {a.redraw_ms}")
    if a.phantom is not None and a.phantom not in MODELS:
        p.error(f"--phantom: unknown phantom {a.phantom!r}: choose one of {', '.join(MODELS)}")
    return GuiOptions(sim=a.sim, sessions_dir=a.sessions_dir, config=a.config,
                      screenshot=a.screenshot, autostart=a.autostart,
                      quit_when_done=a.quit_when_done, speed=speed, settings=a.settings,
                      review=a.review, subject=a.subject, operator=a.operator,
                      phantom=a.phantom, self_test=a.self_test, redraw_ms=a.redraw_ms)
