"""The scanning window's status group and its end-of-scan summary, drawn from a
:class:`~sarco_gui.view.ScanView` (state, stage, progress) and a session summary."""

from __future__ import annotations

import math
from pathlib import Path

from PySide6.QtCore import Qt, QUrl, Signal
from PySide6.QtGui import QDesktopServices
from PySide6.QtWidgets import (
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QProgressBar,
    QPushButton,
    QVBoxLayout,
)

from sarco_gui.errors import SarcoError
from sarco_gui.store.summary import summarize
from sarco_gui.view import ScanView, Topic, Versions
from sarco_gui.view.model import outcome_text
from sarco_gui.vocabulary import Outcome, State, session_state_label

__all__ = ["StatusPanel", "SummaryBox", "recorded_text", "set_text", "state_label",
           "time_left_text", "warning_lines"]


def state_label(state: str) -> str:
    """A state as the operator reads it ("Emergency stop"); a state of another version's
    session as it was written."""
    return State(state).label if state in State._value2member_map_ else str(state)


def set_text(label, text: str) -> None:
    if label.text() != text:  # an unchanged label still repaints
        label.setText(text)


class StatusPanel(QGroupBox):
    """The engine's state, the stage it reports, the progress of the whole run and the time
    left in it (estimated from the configuration at Start, refined as the scan goes)."""

    def __init__(self, model: ScanView, parent=None) -> None:
        super().__init__("Status", parent)
        self.model = model
        self._seen = Versions(model, Topic.STATUS)
        sv = QVBoxLayout(self)
        self.state_label = QLabel("")
        self.state_label.setStyleSheet("font-size: 15pt; font-weight: bold;")
        self.stage_label = QLabel("")
        self.stage_label.setWordWrap(True)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.remaining = QLabel("")
        for w in (self.state_label, self.stage_label, self.progress, self.remaining):
            sv.addWidget(w)
        self.refresh()

    def refresh(self) -> bool:
        """Show the model's status if it changed since the last call (whether it had)."""
        if not self._seen.changed():
            return False
        m = self.model
        set_text(self.state_label, state_label(m.state))
        set_text(self.stage_label, m.stage)
        value = int(m.fraction * 1000)
        if value != self.progress.value():
            self.progress.setValue(value)
        set_text(self.remaining, "" if m.remaining_s is None or m.outcome is not None
                 else time_left_text(m.remaining_s))
        return True


def time_left_text(seconds: float) -> str:
    """``about 1 min 50 s left`` (whole seconds, rounded up)."""
    s = max(math.ceil(seconds), 0)
    if s < 60:
        return f"about {s} s left"
    return f"about {s // 60} min {s % 60:02d} s left"


def recorded_text(s: dict) -> str:
    """A session summary (:func:`store.summary.summarize`) in three lines: the outcome, the
    frames kept and dropped and their θ range, the radial force during the sweep."""
    state, reason = s["state"], s.get("reason") or ""
    if state in Outcome._value2member_map_:
        lines = [outcome_text(state, reason)]  # "Done: scan complete", "Emergency stop (…) — …"
    else:  # a session that did not close: "Interrupted", "Recording"
        lines = [session_state_label(state) + (f": {reason}" if reason else "")]
    th = s.get("theta_range_deg")
    lines.append(f"{s['n_frames']} frames" + (f" over θ {th[0]:.1f} … {th[1]:.1f}°" if th
                                               else "") +
                 f" kept, {s.get('n_frames_dropped') or 0} dropped")
    f = s.get("force") or {}
    if f.get("mean_n") is not None:
        lines.append(f"radial force in the sweep {f['mean_n']:.2f} ± {f['sd_n']:.2f} N "
                     f"(range {f['min_n']:.2f} – {f['max_n']:.2f} N)")
    return "\n".join(lines)


def warning_lines(s: dict) -> list[str]:
    """The scan's warnings, alike ones once with their count (``17× frame at t = … s …``)."""
    return [g["message"] if g["count"] == 1 else f"{g['count']}× {g['message']}"
            for g in s.get("warning_groups", [])]


class SummaryBox(QGroupBox):
    """What the last scan recorded, read back from its files (the live view may have skipped
    updates): outcome, frames kept and dropped, θ range, force, the folder (selectable, and a
    button that opens it) and every warning of the scan, with a button to review it. A box, not
    a dialog: an unattended run (``--autostart --quit-when-done``) must never wait for a
    click."""

    review = Signal(Path)

    def __init__(self, parent=None) -> None:
        super().__init__("Last scan", parent)
        self.folder: Path | None = None
        bv = QVBoxLayout(self)
        self.text = QLabel("")
        self.text.setTextFormat(Qt.TextFormat.PlainText)
        self.text.setWordWrap(True)
        self.text.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.folder_text = QLineEdit("")  # selectable and copyable, however long the path
        self.folder_text.setReadOnly(True)
        self.open_folder_btn = QPushButton("Open folder")
        self.open_folder_btn.setToolTip("Show the session's files in the file manager")
        self.open_folder_btn.clicked.connect(self.open_folder)
        row = QHBoxLayout()
        row.addWidget(self.folder_text, 1)
        row.addWidget(self.open_folder_btn)
        self.warnings_label = QLabel("")
        self.warnings = QListWidget()
        self.warnings.setWordWrap(True)
        self.warnings.setMaximumHeight(110)
        self.review_btn = QPushButton("Open in review …")
        self.review_btn.clicked.connect(lambda: self.review.emit(self.folder))
        bv.addWidget(self.text)
        bv.addLayout(row)
        bv.addWidget(self.warnings_label)
        bv.addWidget(self.warnings)
        bv.addWidget(self.review_btn)
        self.hide()

    def show_session(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.folder_text.setText(str(self.folder))
        self.folder_text.setToolTip(str(self.folder))
        self.folder_text.end(False)  # the session's own name shows, not the common start
        self.warnings.clear()
        lines: list[str] = []
        try:
            s = summarize(folder)
        except SarcoError as exc:
            self.text.setText(f"The session cannot be read back: {exc}")
        else:
            self.text.setText(recorded_text(s))
            lines = warning_lines(s)
        self.warnings.addItems(lines)
        self.warnings_label.setText(f"Warnings ({s['warnings']}):" if lines else
                                    "No warnings")
        self.warnings.setVisible(bool(lines))
        self.show()

    def open_folder(self) -> None:
        if self.folder is not None:
            QDesktopServices.openUrl(QUrl.fromLocalFile(str(self.folder)))
