"""The review window's **Export report …**: the session's PDF report made off the GUI thread.

:class:`ReportExport` is a :class:`~.session_export.BackgroundExport` of
:func:`sarco_gui.store.report.render_report` (matplotlib's Agg canvas and reportlab, no Qt,
imported with the first report, not with the window): a window-modal progress dialog,
**Cancel** between the report's steps (a cancelled report writes nothing), and the export
recorded — done, failed or cancelled, by the review's operator — in the sessions folder's audit
trail, as ``sarco export report`` does.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtWidgets import QWidget

from sarco_gui.gui.windows.session_export import POLL_MS, BackgroundExport, Cancelled, ExportJob

__all__ = ["POLL_MS", "ReportExport"]


def _job(folder: Path, out: Path) -> ExportJob:
    def run(progress, cancelled):
        from sarco_gui.store.report import ReportCancelled, render_report  # noqa: PLC0415

        try:
            return render_report(folder, out, progress=progress, cancelled=cancelled)
        except ReportCancelled as exc:
            raise Cancelled(str(exc)) from None

    def describe(res):
        return "", {"pages": res.pages, "problems": len(res.problems)}
    return ExportJob("report", out, "Making the report", run, describe, title="Export report")


class ReportExport(BackgroundExport):
    """One report being made (see :class:`BackgroundExport`; :attr:`result` is the
    ``ReportResult`` once written)."""

    def __init__(self, folder: Path, out: Path, parent: QWidget, operator: str) -> None:
        super().__init__(Path(folder), _job(Path(folder), Path(out)), parent, operator)
