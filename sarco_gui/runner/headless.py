"""Run one scan into a session folder in this process (``sarco scan``, benchmarks, tests)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from sarco_gui import records as R
from sarco_gui.config import Config
from sarco_gui.devices.factory import DeviceSet
from sarco_gui.engine.engine import ScanEngine
from sarco_gui.store.session import SessionWriter

__all__ = ["run_scan"]


def run_scan(devs: DeviceSet, cfg: Config, out: Path, *, subject: str = "anonymous",
             operator: str = "", progress: Callable[[str, float], None] | None = None,
             injector=None, subscribers=(), procedure=None) -> ScanEngine:
    """Scan synchronously (this thread paces a lockstep clock); returns the finished engine.

    The session writer is a critical subscriber: if it fails the scan faults and retracts.
    ``procedure`` replaces the whole scan's steps (e.g. :func:`~sarco_gui.engine.procedures.
    scan_with_fit`)."""
    engine = ScanEngine(devs, cfg, subject=subject, operator=operator, procedure=procedure)
    writer = SessionWriter(Path(out), hand_eye=cfg.hand_eye)
    engine.subscribe(writer, critical=True)
    for s in subscribers:
        engine.subscribe(s)
    if progress is not None:
        engine.subscribe(lambda r: progress(r.stage, r.fraction)
                         if isinstance(r, R.ProgressRecord) else None)
    if injector is not None:
        injector.attach(engine)
    try:
        engine.run()
    finally:
        writer.close()
    return engine
