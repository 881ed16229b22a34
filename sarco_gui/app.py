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
    a = p.parse_args(argv)
    from sarco_gui.devices.sim.clock import parse_speed  # noqa: PLC0415

    try:
        speed = parse_speed(a.speed)
    except ValueError as exc:
        p.error(f"--speed: {exc}")
    return GuiOptions(sim=a.sim, sessions_dir=a.sessions_dir, config=a.config,
                      screenshot=a.screenshot, autostart=a.autostart,
                      quit_when_done=a.quit_when_done, speed=speed, settings=a.settings,
                      review=a.review, subject=a.subject, operator=a.operator)


# Records the display may skip when the window falls behind (the session has them all).
_DROPPABLE = ("TelemetryRecord", "FrameRecord", "ProgressRecord")
_PAUSABLE = ("Approach", "Sweep")  # the probe near or on the skin: the window watchdog pauses
_BACKLOG = 20_000  # records waiting for the window before the droppable ones are skipped
DISPLAY_CLOUD_POINTS = 8_000  # the window shows at most this many points of each cloud


def for_display(rec):
    """The record as the window needs it: a captured cloud (921 600 camera pixels, most of them
    invalid) thinned to its valid points, evenly spread, at most ``DISPLAY_CLOUD_POINTS``.
    The session writer always gets the full record."""
    import dataclasses  # noqa: PLC0415

    import numpy as np  # noqa: PLC0415

    from sarco_gui.engine import records as R  # noqa: PLC0415

    if not isinstance(rec, R.CloudRecord):
        return rec
    pts = rec.points_mm.reshape(-1, 3)
    valid = np.flatnonzero(pts[:, 2] > 0)
    if len(valid) > DISPLAY_CLOUD_POINTS:
        valid = valid[np.linspace(0, len(valid) - 1, DISPLAY_CLOUD_POINTS).astype(np.int64)]
    return dataclasses.replace(rec, points_mm=np.ascontiguousarray(pts[valid]))


def _scan_child(conn, config, folder: Path, speed, subject: str, operator: str) -> None:
    """The scan process: devices, engine and session writer, far from the window's GIL.

    Records go to the window in batches from a sender thread, so the control loop never waits
    on the pipe; commands come back on the same pipe. If the window goes away (the pipe
    closes) the scan is aborted, which retracts the probe and closes the session.
    """
    import collections  # noqa: PLC0415
    import threading  # noqa: PLC0415
    import time  # noqa: PLC0415

    from sarco_gui.devices.factory import open_devices  # noqa: PLC0415
    from sarco_gui.engine.engine import ScanEngine  # noqa: PLC0415
    from sarco_gui.errors import SarcoError  # noqa: PLC0415
    from sarco_gui.store.session import SessionWriter  # noqa: PLC0415

    if speed is None:  # "as fast as the machine allows": but never at the window's expense
        import os  # noqa: PLC0415

        os.nice(10)
    out: collections.deque = collections.deque()
    wake = threading.Event()
    done = threading.Event()
    dropped = [0]

    def send_loop() -> None:
        while True:
            wake.wait(0.05)
            wake.clear()
            batch = []
            while out:
                batch.append(out.popleft())
            if batch:
                try:
                    conn.send(("records", batch))
                except OSError:  # the window is gone; the command thread aborts the scan
                    return
            if done.is_set() and not out:
                return

    def to_window(rec) -> None:
        if len(out) > _BACKLOG and type(rec).__name__ in _DROPPABLE:
            dropped[0] += 1
            return
        out.append(for_display(rec))
        wake.set()

    try:
        devs = open_devices(config.devices, speed=speed, hand_eye=config.hand_eye)
    except SarcoError as exc:
        folder.rmdir()  # nothing was recorded
        conn.send(("error", str(exc)))
        conn.close()
        return
    sender = threading.Thread(target=send_loop, name="scan-sender", daemon=True)
    try:
        writer = SessionWriter(folder, hand_eye=config.hand_eye)
        engine = ScanEngine(devs, config, subject=subject, operator=operator)
        engine.interactive = True
        engine.subscribe(writer)
        engine.subscribe(to_window)

        heard = [None]  # when the window last said it was alive (None: it never did)

        def command_loop() -> None:
            while True:
                try:
                    cmd = conn.recv()
                except (EOFError, OSError):
                    engine.abort()  # the window closed or crashed: retract and close
                    return
                if cmd == "alive":
                    heard[0] = time.monotonic()
                elif cmd == "emergency-stop":
                    engine.emergency_stop()
                elif cmd in ("pause", "resume", "abort"):
                    getattr(engine, cmd)()

        def window_watchdog() -> None:
            """A window that stops answering cannot take an emergency stop from its button:
            lift the probe off (pause) while it is silent in contact; the operator resumes."""
            limit = config.scan.window_timeout_s
            tripped = False
            while not done.wait(0.1):
                if heard[0] is None:
                    continue
                silent = time.monotonic() - heard[0]
                if silent < limit:
                    tripped = False
                elif not tripped and engine.state.value in _PAUSABLE:
                    tripped = True
                    engine.pause(f"the window did not respond for {silent:.1f} s: probe lifted "
                                 "off; press Resume when it answers again")

        threading.Thread(target=command_loop, name="scan-commands", daemon=True).start()
        threading.Thread(target=window_watchdog, name="scan-window-watchdog",
                         daemon=True).start()
        sender.start()
        try:
            engine.run()
        finally:
            writer.close()
    except Exception as exc:  # the scan could not start (or its files not close): say why
        try:
            conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        except OSError:
            pass
        raise
    finally:
        devs.close()
        done.set()
        wake.set()
        if sender.is_alive():
            sender.join(10)
        try:
            conn.send(("end", dropped[0]))
        except OSError:
            pass


class ScanLauncher:
    """Runs one scan for the GUI in a child process (the devices, their twins, the engine and the
    session writer), so neither the serial threads nor the simulated world compete with the
    window for Python's GIL; forwards the operator's commands and delivers the records to the
    subscribers from a reader thread in this process.

    A closed or crashed window closes the pipe, and the child then aborts the scan (retract,
    close the session). ``state`` is the engine's state as last reported, ahead of the window.
    """

    def __init__(self, config, sessions_dir: Path, *, speed: float | None = 1.0,
                 subject: str = "anonymous", operator: str = "", subscribers=()) -> None:
        import threading  # noqa: PLC0415

        self.config, self.sessions_dir, self.speed = config, Path(sessions_dir), speed
        self.subject, self.operator = subject, operator
        self.subscribers = list(subscribers)
        self.folder: Path | None = None
        self.error: str | None = None
        self.state = "Idle"
        self.dropped = 0  # display records the child skipped under a backlog (known at the end)
        self.dropped_reported = False
        self._conn = None
        self._proc = None
        self._thread = threading.Thread(target=self._read, name="scan", daemon=True)

    def start(self) -> None:
        import multiprocessing as mp  # noqa: PLC0415

        from sarco_gui.store.session import new_session_dir  # noqa: PLC0415

        ctx = mp.get_context("spawn")  # never fork a process that runs Qt
        self.folder = new_session_dir(self.sessions_dir, self.subject)
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(target=_scan_child, name="sarco-scan",
                                 args=(child, self.config, self.folder, self.speed,
                                       self.subject, self.operator))
        self._proc.start()
        child.close()
        self._thread.start()

    def _deliver(self, rec) -> None:
        from sarco_gui.engine import records as R  # noqa: PLC0415

        if isinstance(rec, R.StateChanged):
            self.state = rec.new
        for s in self.subscribers:
            s(rec)

    def _read(self) -> None:
        from sarco_gui.engine import records as R  # noqa: PLC0415

        closed = False
        try:
            while True:
                try:
                    kind, body = self._conn.recv()
                except (EOFError, OSError, TypeError, ValueError):  # closed (TypeError: by
                    break  # another thread of this process, mid-read)
                if kind == "records":
                    for rec in body:
                        closed = closed or isinstance(rec, R.SessionClosed)
                        self._deliver(rec)
                elif kind == "error":  # nothing recorded: the devices did not open
                    self.error = body
                    self.folder = None
                elif kind == "failed":
                    self.error = body
                elif kind == "end":
                    self.dropped = body
                    break
        finally:
            self._proc.join(30)
            if not closed:  # never opened, or the scan process died: say so, never hang
                why = self.error or (f"the scan process ended unexpectedly (exit code "
                                     f"{self._proc.exitcode})")
                self._deliver(R.SessionClosed(0.0, "fault", why))

    def running(self) -> bool:
        return self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def _send(self, cmd: str) -> None:
        if self._conn is not None and self.running():
            try:
                self._conn.send(cmd)
            except OSError:
                pass

    def pause(self) -> None:
        self._send("pause")

    def heartbeat(self) -> None:
        """The window is alive (its GUI thread calls this on a timer): the scan process lifts
        the probe off if these stop coming while the probe is on the skin."""
        self._send("alive")

    def resume(self) -> None:
        self._send("resume")

    def abort(self) -> None:
        self._send("abort")

    def emergency_stop(self) -> None:
        self._send("emergency-stop")
