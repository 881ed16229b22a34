"""The review window's **Export report …**: the session's PDF report made off the GUI thread.

:class:`ReportExport` runs :func:`sarco_gui.store.report.render_report` in a worker thread
(matplotlib's Agg canvas and reportlab, no Qt) and shows a window-modal progress dialog that
a 50 ms timer updates from what the worker last reported; **Cancel** sets an event the report
checks between its steps, and a cancelled report writes nothing. The worker only computes,
writes the file and records the export — done, failed or cancelled, by the review's operator —
in the sessions folder's audit trail (``store.registry.record_export``, as ``sarco export``
does); the dialog, the timer and the ``finished`` signal live in the GUI thread.
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path

from PySide6.QtCore import QObject, Qt, QTimer, Signal
from PySide6.QtWidgets import QProgressDialog, QWidget

from sarco_gui.errors import SarcoError

__all__ = ["POLL_MS", "ReportExport"]

log = logging.getLogger(__name__)

POLL_MS = 50
STEPS = 1000  # the dialog's range: the report's fraction done × STEPS


class ReportExport(QObject):
    """One report being made. ``finished`` is emitted once, in the GUI thread, with the
    outcome: ``"written"`` (then :attr:`result`), ``"cancelled"`` or ``"failed"`` (then
    :attr:`error`, one line)."""

    finished = Signal(str)

    def __init__(self, folder: Path, out: Path, parent: QWidget, operator: str) -> None:
        super().__init__(parent)
        self.folder, self.out, self.operator = Path(folder), Path(out), operator
        self.result = None  # the ReportResult once written
        self.error: str | None = None
        self.audit_warning: str | None = None  # the audit trail could not be written
        self.outcome: str | None = None
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self._stage, self._fraction = "starting", 0.0
        self._done: str | None = None
        dlg = QProgressDialog("Making the report …", "Cancel", 0, STEPS, parent)
        dlg.setWindowTitle("Export report")
        dlg.setWindowModality(Qt.WindowModality.WindowModal)
        dlg.setMinimumDuration(0)
        dlg.setAutoClose(False)
        dlg.setAutoReset(False)
        dlg.setMinimumWidth(420)
        dlg.canceled.connect(self.cancel)
        self.dialog = dlg
        self._timer = QTimer(self)
        self._timer.timeout.connect(self._poll)
        self._thread = threading.Thread(target=self._run, name="pdf-report", daemon=True)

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
            self._stage, self._fraction = stage, fraction

    def _run(self) -> None:
        # matplotlib and reportlab are imported by the first report, not with the window
        from sarco_gui.errors import CatalogError  # noqa: PLC0415
        from sarco_gui.store.registry import record_export  # noqa: PLC0415
        from sarco_gui.store.report import ReportCancelled, render_report  # noqa: PLC0415

        try:
            self.result = render_report(self.folder, self.out, progress=self._progress,
                                        cancelled=self._cancel.is_set)
            done = "written"
        except ReportCancelled:
            done = "cancelled"
        except SarcoError as exc:
            self.error, done = str(exc), "failed"
        except Exception as exc:  # noqa: BLE001 - one line in the window, never a crash
            log.exception("the report of %s could not be made", self.folder)
            self.error, done = f"{type(exc).__name__}: {exc} (details in the log)", "failed"
        outcome = {"written": "done"}.get(done, done)
        details = ({"pages": self.result.pages, "problems": len(self.result.problems)}
                   if self.result is not None else {"error": self.error or ""})
        try:
            record_export(self.folder, kind="report", destination=self.out,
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
                self.dialog.setLabelText(f"Making the report: {stage} …")
                self.dialog.setValue(int(fraction * STEPS))
            else:
                self.dialog.setLabelText("Cancelling …")
            return
        self._timer.stop()
        self.outcome = done
        self.dialog.close()
        self.dialog.deleteLater()
        self.finished.emit(done)
