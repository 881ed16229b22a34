"""The review window's exports, made off the GUI thread: DICOM, 3D Slicer, CSV, a PACS send
and the PDF report (:mod:`.report_export`).

:class:`BackgroundExport` runs one export's ``job(progress, cancelled)`` — a plain function
of the store layer, the same the ``sarco export`` commands call — in a worker thread and shows
a window-modal progress dialog that a 50 ms timer updates from what the worker last reported;
**Cancel** sets an event the job asks between its steps (frames, files), and a cancelled
export writes nothing (a PACS send stops before its next file: what was stored stays stored,
the rest is reported not sent). The worker also records the export — done, failed or
cancelled, by the review's operator — in the sessions folder's audit trail
(``store.registry.record_export``), as ``sarco export`` does. The dialog, the timer and the
``finished`` signal live in the GUI thread.

The job builders (:func:`dicom_job`, :func:`slicer_job`, :func:`csv_job`, :func:`send_job`)
say what each export runs and how its outcome reads in the status bar.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import QObject, Qt, QTimer, Signal
from PySide6.QtWidgets import QProgressDialog, QWidget

from sarco_gui.errors import SarcoError

__all__ = ["POLL_MS", "BackgroundExport", "ExportJob", "csv_job", "dicom_job", "send_job",
           "slicer_job"]

log = logging.getLogger(__name__)

POLL_MS = 50
STEPS = 1000  # the dialog's range: the job's fraction done × STEPS


class Cancelled(SarcoError):
    """The operator pressed Cancel: the job stopped, nothing was written."""


@dataclass
class ExportJob:
    """One export: its audit ``kind``, where it goes, what the dialog says while it runs
    (``doing``), the work ``run(progress(stage, fraction), cancelled()) -> result``, the
    exceptions that mean it was cancelled, and ``describe(result) -> (status line, audit
    details)`` for a result."""

    kind: str
    destination: Path | str
    doing: str
    run: Callable[[Callable[[str, float], None], Callable[[], bool]], object]
    describe: Callable[[object], tuple[str, dict]]
    cancelled_as: tuple[type[BaseException], ...] = ()
    title: str = "Export"


class BackgroundExport(QObject):
    """One export being made. ``finished`` is emitted once, in the GUI thread, with the
    outcome: ``"written"`` (then :attr:`result` and :attr:`message`), ``"cancelled"`` or
    ``"failed"`` (then :attr:`error`, one line)."""

    finished = Signal(str)

    def __init__(self, folder: Path, job: ExportJob, parent: QWidget, operator: str) -> None:
        super().__init__(parent)
        self.folder, self.job, self.operator = Path(folder), job, operator
        self.result = None
        self.message = ""
        self.error: str | None = None
        self.audit_warning: str | None = None  # the audit trail could not be written
        self.outcome: str | None = None
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self._stage, self._fraction = "starting", 0.0
        self._done: str | None = None
        dlg = QProgressDialog(f"{job.doing} …", "Cancel", 0, STEPS, parent)
        dlg.setWindowTitle(job.title)
        dlg.setWindowModality(Qt.WindowModality.WindowModal)
        dlg.setMinimumDuration(0)
        dlg.setAutoClose(False)
        dlg.setAutoReset(False)
        dlg.setMinimumWidth(420)
        dlg.canceled.connect(self.cancel)
        self.dialog = dlg
        self._timer = QTimer(self)
        self._timer.timeout.connect(self._poll)
        self._thread = threading.Thread(target=self._run, name=f"export-{job.kind}",
                                        daemon=True)

    def start(self) -> None:
        self.dialog.setValue(0)
        self.dialog.show()
        self._thread.start()
        self._timer.start(POLL_MS)

    def running(self) -> bool:
        return self._thread.is_alive()

    def cancel(self) -> None:
        """Ask the worker to stop at its next step (nothing is written then)."""
        self._cancel.set()

    def wait(self, timeout: float | None = None) -> None:
        """Join the worker (closing the window), then deliver its outcome."""
        if self._thread.is_alive():
            self._thread.join(timeout)
        self._poll()

    # --- the worker thread ------------------------------------------------------------------
    def _progress(self, stage: str, fraction: float) -> None:
        with self._lock:
            self._stage, self._fraction = stage, max(0.0, min(1.0, float(fraction)))

    def _run(self) -> None:
        from sarco_gui.errors import CatalogError  # noqa: PLC0415
        from sarco_gui.store.registry import record_export  # noqa: PLC0415

        job = self.job
        details: dict = {}
        try:
            self.result = job.run(self._progress, self._cancel.is_set)
            self.message, details = job.describe(self.result)
            done = "cancelled" if details.get("cancelled") else "written"
        except (Cancelled, *job.cancelled_as):
            done = "cancelled"
        except SarcoError as exc:
            self.error, done = str(exc), "failed"
        except Exception as exc:  # noqa: BLE001 - one line in the window, never a crash
            log.exception("the %s export of %s could not be made", job.kind, self.folder)
            self.error, done = f"{type(exc).__name__}: {exc} (details in the log)", "failed"
        if done == "failed":
            details = {"error": self.error or ""}
        if done == "written" and details.get("failed"):
            done = "failed" if not details.get("stored") else "written"
        outcome = {"written": "done"}.get(done, done)
        try:
            record_export(self.folder, kind=job.kind, destination=str(job.destination),
                          operator=self.operator, outcome=outcome, details=details)
        except CatalogError as exc:
            self.audit_warning = str(exc)
        with self._lock:
            self._done = done

    # --- the GUI thread ---------------------------------------------------------------------
    def _poll(self) -> None:
        with self._lock:
            stage, fraction, done = self._stage, self._fraction, self._done
        if self.outcome is not None:
            return
        if done is None:
            if not self._cancel.is_set():
                self.dialog.setLabelText(f"{self.job.doing}: {stage} …")
                self.dialog.setValue(int(fraction * STEPS))
            else:
                self.dialog.setLabelText("Cancelling …")
            return
        self._timer.stop()
        self.outcome = done
        self.dialog.close()
        self.dialog.deleteLater()
        self.finished.emit(done)


# --- what each export runs ------------------------------------------------------------------
def _cancel_check(cancelled):
    """A ``check()`` for the DICOM writer: raises :class:`Cancelled` when asked to stop."""
    def check() -> None:
        if cancelled():
            raise Cancelled("cancelled: nothing was written")
    return check


def dicom_job(folder: Path, out: Path, deidentify: bool) -> ExportJob:
    """The session as DICOM into the new folder ``out`` (``sarco export dicom``)."""
    from sarco_gui.store.dicom_export import export_session  # noqa: PLC0415

    def run(progress, cancelled):
        return export_session(folder, out, deidentify_files=deidentify,
                              check=_cancel_check(cancelled), progress=progress)

    def describe(res):
        how = " (de-identified)" if res.deidentified else ""
        return (f"DICOM written{how}: {len(res.files)} files, {res.n_frames} frames in "
                f"{res.out_dir}", {"files": len(res.files), "frames": res.n_frames,
                                   "deidentified": bool(res.deidentified)})
    return ExportJob("dicom (de-identified)" if deidentify else "dicom", out,
                     "Writing DICOM", run, describe, title="Export DICOM")


def slicer_job(folder: Path, out: Path) -> ExportJob:
    """The tracked sweep for 3D Slicer / PLUS (``sarco export slicer``)."""
    from sarco_gui.store.slicer_export import ExportCancelled, export_slicer  # noqa: PLC0415

    def run(progress, cancelled):
        return export_slicer(folder, out, progress=progress, cancelled=cancelled)

    def describe(res):
        bad = f", {len(res.invalid)} without a pose (INVALID)" if res.invalid else ""
        return (f"3D Slicer file written: {res.out} ({res.n_frames} frames{bad})",
                {"frames": res.n_frames, "invalid": len(res.invalid)})
    return ExportJob("slicer", out, "Writing the tracked sweep", run, describe,
                     (ExportCancelled,), title="Export for 3D Slicer")


def csv_job(folder: Path, out: Path) -> ExportJob:
    """Every operator's measurements (and outlines) as CSV (``sarco export csv``)."""
    from sarco_gui.store.measurements import export_session_csv  # noqa: PLC0415

    def run(progress, cancelled):
        if cancelled():
            raise Cancelled("cancelled: nothing was written")
        progress("reading the measurement book", 0.2)
        return export_session_csv(folder, out)

    def describe(res):
        n, k = len(res.measurements), len(res.outlines)
        more = f" and {k} outlines ({res.csa_path.name})" if k else ""
        return f"CSV written: {out} ({n} measurements{more})", {"measurements": n,
                                                                  "outlines": k}
    return ExportJob("csv", out, "Writing the CSV", run, describe, title="Export CSV")


def send_job(folder: Path, pacs: str, aet: str, calling_aet: str,
             deidentify: bool) -> ExportJob:
    """The session's DICOM stored in a PACS (``sarco send``): C-ECHO, then the export into a
    temporary folder, then C-STORE of each file (cancel stops before the next one)."""
    from sarco_gui.store.pacs import (  # noqa: PLC0415
        DEFAULT_CALLING_AET,
        PacsAddress,
        echo,
        parse_address,
        send_session,
    )

    host, port = parse_address(pacs, "PACS address")
    address = PacsAddress(host, port, aet.strip(), calling_aet.strip() or DEFAULT_CALLING_AET)

    def run(progress, cancelled):
        progress("C-ECHO", 0.02)
        echo(address)
        report, _ = send_session(folder, address, deidentify=deidentify,
                                 check=_cancel_check(cancelled),
                                 export_progress=lambda s, f: progress(s, 0.5 * f),
                                 progress=lambda i, n, name: progress(
                                     f"storing {name}", 0.5 + 0.5 * i / max(n, 1)),
                                 cancelled=cancelled)
        return report

    def describe(rep):
        not_sent = [o for o in rep.outcomes if not o.stored]
        why = f"; not stored: {not_sent[0].file}: {not_sent[0].message}" if not_sent else ""
        return (f"Sent to {address}: {len(rep.stored)} of {len(rep.outcomes)} files stored"
                + (" (cancelled)" if rep.cancelled else "") + why,
                {"stored": len(rep.stored), "failed": len(not_sent),
                 "cancelled": rep.cancelled})
    return ExportJob("pacs", str(address), f"Sending to {address}", run, describe,
                     title="Send to PACS")
