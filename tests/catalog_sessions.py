"""Small real sessions for the catalog's tests: written by the app's own ``SessionWriter`` (a
few 8 × 8 frames) and measured through its ``MeasurementBook``, in a few milliseconds each.
The start and end times are then set in ``session.json`` where a test needs sessions of
other days (the writer stamps the present)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sarco_gui import records as R
from sarco_gui.store.measurements import MeasurementBook
from sarco_gui.store.session import SessionWriter


def write_scan(root: Path, name: str, *, subject: str = "subj", operator: str = "op A",
               session_id: str | None = None, started_at: str | None = None,
               ended_at: str | None = None, state: str = "done", n_frames: int = 3,
               phantom: str | None = "bean-curd") -> Path:
    """A closed session folder ``root/name`` (``state``: how the run ended)."""
    folder = Path(root) / name
    w = SessionWriter(folder)
    info = {"subject": subject, "operator": operator,
            "simulated": {"phantom": phantom} if phantom else None}
    w(R.SessionStarted(0.0, session_id or name[-12:], info))
    for k in range(n_frames):
        w(R.TelemetryRecord(0.1 * k, "Sweep", 150.0, 60.0, -5.0 + k, 0.0, 2.5, 2.5))
        w(R.FrameRecord(0.1 * k, k + 1, -5.0 + k, 0.0, 60.0, 2.5,
                        np.full((8, 8), 40 + k, dtype=np.uint8), (0.2, 0.25)))
    w(R.SessionClosed(0.1 * n_frames, state, "scan complete" if state == "done" else state))
    w.close()
    if started_at or ended_at:
        meta = json.loads((folder / "session.json").read_text())
        meta.update({k: v for k, v in (("started_at", started_at), ("ended_at", ended_at))
                     if v})
        (folder / "session.json").write_text(json.dumps(meta))
    return folder


def measure(folder: Path, operator: str, n: int = 2, site: str = "subcutaneous fat"):
    """``n`` measurements by ``operator`` (on frames 1, 2, …); returns the book."""
    book = MeasurementBook(folder, operator)
    for k in range(n):
        book.add(site, k % 3 + 1, f"frames/frame_{k % 3 + 1:06d}.png", -5.0 + k,
                 (4.0, 1.0), (4.0, 6.0 + k), (0.2, 0.25))
    return book
