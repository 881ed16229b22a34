"""Run one scan into a session folder (used by ``sarco scan`` and by tests)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from sarco_gui.config import Config
from sarco_gui.devices.factory import DeviceSet
from sarco_gui.engine import records as R
from sarco_gui.engine.engine import ScanEngine
from sarco_gui.store.session import SessionWriter

__all__ = ["run_scan"]


def run_scan(devs: DeviceSet, cfg: Config, out: Path, *, subject: str = "anonymous",
             operator: str = "", progress: Callable[[str, float], None] | None = None,
             injector=None, subscribers=()) -> ScanEngine:
    """Scan synchronously (this thread paces a lockstep clock); returns the finished engine."""
    engine = ScanEngine(devs, cfg, subject=subject, operator=operator)
    writer = SessionWriter(Path(out), hand_eye=cfg.hand_eye)
    engine.subscribe(writer)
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
