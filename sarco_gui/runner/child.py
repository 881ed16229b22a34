"""The body of the scan process: devices, engine and session writer, far from the window's GIL.

Records go to the window in batches from a sender thread, so the control loop never waits on
the pipe; commands come back on the same pipe. If the window goes away (the pipe closes) the
scan is aborted, which retracts the probe and closes the session. A window that stops sending
its heartbeat while the probe is near the skin makes the scan pause (lift off). The child's
log records (INFO and above) go to the window's process the same way, into its log file.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import os
import threading
import time
from pathlib import Path

from sarco_gui import records as R
from sarco_gui.records import Command, State
from sarco_gui.runner.messages import (
    CommandMessage,
    Ended,
    Failed,
    LogRecords,
    OpenFailed,
    Records,
)
from sarco_gui.view.model import CLOUD_POINTS, display_points

__all__ = ["FORWARDED", "calibration_child", "for_display", "scan_child"]

# Records the display may skip when the window falls behind (the session has them all).
DROPPABLE = (R.TelemetryRecord, R.FrameRecord, R.ProgressRecord)
PAUSABLE = (State.APPROACH, State.SWEEP)  # the probe near or on the skin: the watchdog pauses
BACKLOG = 20_000  # records waiting for the window before the droppable ones are skipped
SEND_PERIOD_S = 0.05
FORWARDED = "sarco_forwarded"  # set on a log record sent to the window's process


def for_display(rec: R.Record) -> R.Record:
    """The record as the window needs it: a captured cloud (921 600 camera pixels, most of them
    invalid) thinned to at most ``CLOUD_POINTS`` valid points by the view model's own
    rule (so the window thins nothing again). The session writer always gets the full record."""
    if not isinstance(rec, R.CloudRecord):
        return rec
    return dataclasses.replace(rec, points_mm=display_points(rec.points_mm, CLOUD_POINTS),
                               depth_raw=None)  # the raw depth is for the session only


class _ToWindow:
    """The window's subscriber in the scan process: a deque a sender thread empties."""

    def __init__(self, conn) -> None:
        self.conn = conn
        self.out: collections.deque = collections.deque()
        self.wake = threading.Event()
        self.done = threading.Event()
        self.dropped = 0
        self.logs: collections.deque = collections.deque(maxlen=10_000)
        self.thread = threading.Thread(target=self._send_loop, name="scan-sender", daemon=True)

    def __call__(self, rec: R.Record) -> None:
        if len(self.out) > BACKLOG and isinstance(rec, DROPPABLE):
            self.dropped += 1
            return
        self.out.append(for_display(rec))
        self.wake.set()

    def _send_loop(self) -> None:
        while True:
            self.wake.wait(SEND_PERIOD_S)
            self.wake.clear()
            batch = []
            while self.out:
                batch.append(self.out.popleft())
            try:
                if batch:
                    self.conn.send(Records(batch))
                self.send_logs()
            except OSError:  # the window is gone; the command thread aborts the scan
                return
            if self.done.is_set() and not self.out and not self.logs:
                return

    def send_logs(self) -> None:
        """The log records waiting (from the sender thread, or before it runs)."""
        logs = []
        while self.logs:
            logs.append(self.logs.popleft())
        if logs:
            self.conn.send(LogRecords(logs))

    def finish(self) -> None:
        self.done.set()
        self.wake.set()
        if self.thread.is_alive():
            self.thread.join(10)


class _LogToWindow(logging.Handler):
    """The scan process's log records, into the window's log file: formatted here (arguments
    and tracebacks become text, so they pickle) and queued for the sender thread."""

    def __init__(self, window: _ToWindow) -> None:
        super().__init__(logging.INFO)
        self.window = window

    def emit(self, record: logging.LogRecord) -> None:
        if getattr(record, FORWARDED, False):  # came from this pipe (a scan run in process)
            return
        try:
            msg = record.getMessage()
            if record.exc_info:
                msg += "\n" + logging.Formatter().formatException(record.exc_info)
            elif record.exc_text:
                msg += "\n" + record.exc_text
            if record.stack_info:
                msg += "\n" + record.stack_info
            copy = logging.makeLogRecord({**record.__dict__, "msg": msg, "args": None,
                                          "exc_info": None, "exc_text": None,
                                          "stack_info": None, FORWARDED: True})
            self.window.logs.append(copy)
            self.window.wake.set()
        except Exception:  # noqa: BLE001 - logging must never break the scan
            self.handleError(record)


def _forward_logs(window: _ToWindow) -> logging.Handler | None:
    """In a spawned scan process (no logging configured): the root logger's INFO records go to
    the window. Where logging is configured already (the scan run in process, by a test), the
    records are left to it."""
    root = logging.getLogger()
    if root.handlers:
        return None
    handler = _LogToWindow(window)
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    return handler


def _listen(conn, engine, heard: list, operator=None) -> None:
    """Commands from the window; a closed pipe (window closed or crashed) aborts the scan.
    ``Command.PLACED`` (a calibration's target in place) goes to the window's ``operator``."""
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            engine.abort()
            return
        if not isinstance(msg, CommandMessage):
            continue  # nothing else is sent this way
        if msg.command == Command.ALIVE:
            heard[0] = time.monotonic()
        elif msg.command == Command.PLACED:
            if operator is not None:
                operator.confirm(msg.prompt)
        else:
            engine.command(msg.command)


def _window_watchdog(engine, heard: list, limit_s: float, done: threading.Event) -> None:
    """A window that stops answering cannot take an emergency stop from its button: lift the
    probe off (pause) while it is silent in contact; the operator resumes."""
    tripped = False
    while not done.wait(0.1):
        if heard[0] is None:
            continue
        silent = time.monotonic() - heard[0]
        if silent < limit_s:
            tripped = False
        elif not tripped and engine.state in PAUSABLE:
            tripped = True
            engine.pause(f"the window did not respond for {silent:.1f} s: probe lifted off; "
                         "press Resume when it answers again")


def scan_child(conn, config, folder: Path, speed, subject: str, operator: str,
               phantom: str | None = None) -> None:
    """The scan process's main function (started with ``spawn``)."""
    from sarco_gui.devices.factory import open_configured  # noqa: PLC0415 - heavy, child only
    from sarco_gui.engine.engine import ScanEngine  # noqa: PLC0415
    from sarco_gui.errors import SarcoError  # noqa: PLC0415
    from sarco_gui.runner.calibration import prepare  # noqa: PLC0415
    from sarco_gui.store.registry import session_closed  # noqa: PLC0415
    from sarco_gui.store.session import SessionWriter  # noqa: PLC0415

    prepared: list = []

    def open_devices():
        devs = open_configured(config, speed=speed, phantom=phantom)
        try:
            prepared.extend(prepare(config, devs))
        except SarcoError:
            devs.close()
            raise
        return devs

    def run(devs, window, serve) -> None:
        cfg, inforce = prepared
        writer = SessionWriter(folder, hand_eye=cfg.hand_eye,
                               device_calibration=inforce.record())
        try:
            engine = ScanEngine(devs, cfg, subject=subject, operator=operator)
            engine.start_warnings = inforce.warnings
            engine.interactive = True
            engine.subscribe(writer, critical=True)
            engine.subscribe(window)
            serve(engine)
            engine.run()
        finally:
            writer.close()
            session_closed(folder)  # the root's catalog, if it has one, lists the scan now

    _serve(conn, folder, speed, f"session {folder}, subject {subject}", open_devices, run)


def calibration_child(conn, config, folder: Path, speed, names: list[str], start,
                      phantom: str | None = "reference-cylinder", setup=None) -> None:
    """The calibration process's main function: the procedures ``names`` run from the
    calibration file ``start`` (a :class:`~sarco_gui.store.calibration_file.CalibrationFile`
    as the window read it; None: the nominal values) into the session ``folder``, exactly as
    ``sarco calibrate`` runs them (:func:`~sarco_gui.runner.calibration.run_calibration`), the
    technician at the window placing each target. Nothing is written into the calibration
    file here: the window writes it once the technician has accepted the results.
    ``setup()``, if given, runs first (see :class:`~sarco_gui.runner.launcher.CalibrationLauncher`).
    """
    from sarco_gui.devices.factory import open_configured  # noqa: PLC0415 - heavy, child only
    from sarco_gui.runner.calibration import WindowOperator, run_calibration  # noqa: PLC0415

    def open_devices():
        from sarco_gui.engine.calibration_procedures import procedure_names  # noqa: PLC0415

        if setup is not None:
            setup()
        for n in names:  # one this process does not have: said before anything opens
            procedure_names(n)
        return open_configured(config, speed=speed, phantom=phantom)

    def run(devs, window, serve) -> None:
        technician = WindowOperator(devs.world)

        def ready(engine) -> None:
            technician.check = engine.check
            engine.interactive = True
            serve(engine, technician)

        run_calibration(devs, config, folder, names, start=start, operator=technician,
                        subscribers=(window,), ready=ready)

    _serve(conn, folder, speed, f"calibration session {folder}: {', '.join(names)}",
           open_devices, run)


def _serve(conn, folder: Path, speed, what: str, open_devices, run) -> None:
    """What every run in a child process shares: the pipe to the window (records out, log
    records with them, commands in), the devices opened (``open_devices()``; a
    :class:`SarcoError` then is :class:`OpenFailed`: nothing recorded, the folder removed) and
    closed whatever happens, and ``run(devs, window, serve)``, which subscribes ``window`` to
    its engine and calls ``serve(engine[, operator])`` before running it: the command listener,
    the window's watchdog and the sender thread start there."""
    from sarco_gui.errors import SarcoError  # noqa: PLC0415

    if speed is None:  # "as fast as the machine allows": but never at the window's expense
        os.nice(10)
    window = _ToWindow(conn)
    forwarding = _forward_logs(window)
    log = logging.getLogger("sarco_gui.runner")
    log.info("scan process %d: %s", os.getpid(), what)
    try:
        devs = open_devices()
    except SarcoError as exc:
        log.error("the devices did not open: %s", exc)
        try:
            folder.rmdir()  # nothing was recorded
        except OSError:
            log.warning("could not remove the empty session folder %s", folder)
        _stop_forwarding(forwarding)
        try:
            window.send_logs()  # the sender thread never ran: send them here
            conn.send(OpenFailed(str(exc), getattr(exc, "device", None)))
        except OSError:
            pass
        conn.close()
        return
    for st in devs.statuses:
        log.info("opened %s: %s, %s: %s", st.device, st.driver, st.transport, st.state)

    def serve(engine, operator=None) -> None:
        heard = [None]  # when the window last said it was alive (None: it never did)
        threading.Thread(target=_listen, args=(conn, engine, heard, operator),
                         name="scan-commands", daemon=True).start()
        threading.Thread(target=_window_watchdog, name="scan-window-watchdog", daemon=True,
                         args=(engine, heard, engine.cfg.scan.window_timeout_s,
                               window.done)).start()
        window.thread.start()

    try:
        run(devs, window, serve)
    except Exception as exc:  # the run could not start (or its files not close): say why
        try:
            conn.send(Failed(f"{type(exc).__name__}: {exc}"))
        except OSError:
            pass
        raise
    finally:
        devs.close()
        log.info("scan process %d: done", os.getpid())
        _stop_forwarding(forwarding)
        window.finish()
        try:
            if not window.thread.is_alive():  # it never ran, or sent all it had
                window.send_logs()
            conn.send(Ended(window.dropped))
        except OSError:
            pass


def _stop_forwarding(handler: logging.Handler | None) -> None:
    if handler is not None:
        logging.getLogger().removeHandler(handler)
