"""Run one scan into a session folder in this process (``sarco scan``, benchmarks, tests)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from sarco_gui import records as R
from sarco_gui.config import Config
from sarco_gui.core.fitting import fit_arcs
from sarco_gui.devices.factory import DeviceSet
from sarco_gui.engine.engine import ScanEngine
from sarco_gui.engine.procedures import scan_with_fit
from sarco_gui.engine.steps import Step
from sarco_gui.errors import SessionFormatError
from sarco_gui.store.catalog import open_session
from sarco_gui.store.registry import session_closed
from sarco_gui.store.session import SessionWriter

__all__ = ["reuse_fit", "run_scan"]


def run_scan(devs: DeviceSet, cfg: Config, out: Path, *, subject: str = "anonymous",
             operator: str = "", progress: Callable[[str, float], None] | None = None,
             injector=None, subscribers=(), procedure=None) -> ScanEngine:
    """Scan synchronously (this thread paces a lockstep clock); returns the finished engine.

    The session writer is a critical subscriber: if it fails the scan faults and retracts.
    ``procedure`` replaces the whole scan's steps (e.g. :func:`~sarco_gui.engine.procedures.
    scan_with_fit`)."""
    from sarco_gui.runner.calibration import prepare  # noqa: PLC0415

    cfg, inforce = prepare(cfg, devs)
    engine = ScanEngine(devs, cfg, subject=subject, operator=operator, procedure=procedure)
    engine.start_warnings = inforce.warnings
    writer = SessionWriter(Path(out), hand_eye=cfg.hand_eye, device_calibration=inforce.record())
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
        session_closed(out)  # the root's catalog, if it has one, lists the scan now
    return engine


def reuse_fit(session: Path, cfg: Config) -> list[Step]:
    """The procedure that sweeps the arcs of an earlier session of the same subject in the same
    position, without capturing again: its scan-plane points fitted with ``cfg.fit``.

    Raises
    ------
    SessionFormatError
        The session has no readable scan-plane points (``clouds/scan_plane_xy.npy``).
    """
    pts = open_session(session).scan_plane_points()
    if pts is None:
        raise SessionFormatError(f"{session}: no scan-plane points to reuse "
                                 "(clouds/scan_plane_xy.npy is missing or damaged)")
    f = cfg.fit
    fit = fit_arcs(pts, n_arcs=f.n_arcs, robust=f.robust, method=f.method,
                   outlier_sigma=f.outlier_sigma)
    return scan_with_fit(fit, pts)
