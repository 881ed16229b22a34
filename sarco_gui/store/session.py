"""Session folders, written as the scan happens (docs/session-format.md).

:class:`SessionWriter` is a subscriber of the engine's records. It appends to its CSV files and
flushes them at least once a second, writes each frame as a lossless PNG (and, for the twin,
its ground truth beside it) the moment it arrives, and rewrites ``session.json`` atomically
(temporary file + rename) whenever it changes, so killing the process loses at most the last
second and never leaves a half-written file behind.

While it is open the writer holds an exclusive ``flock`` on ``.writer.lock`` in the folder
(:func:`is_recording`): a reader tells a session being recorded now from one whose run was
killed (the kernel releases the lock of a dead process, whatever its PID becomes).

The engine subscribes it as *critical*: a write that fails (disk full, folder removed, no
permission) raises :class:`SessionWriteError` naming the file and the OS error, and the scan
faults and retracts. The writer then takes no more records but the closing one, for which it
gives back a small reserve of disk space it set aside at the start, so that even a full disk
still gets a ``session.json`` that says what happened. Nothing already written is touched.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import logging
import os
import time
import uuid
from pathlib import Path

import numpy as np

from sarco_gui import records as R
from sarco_gui.core.pointcloud import Capture
from sarco_gui.errors import SarcoError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no lock, a running session reads as
    fcntl = None  # interrupted

__all__ = ["LOCK_NAME", "SCHEMA_VERSION", "SessionWriteError", "SessionWriter", "is_recording",
           "new_session_dir"]

log = logging.getLogger(__name__)
RESERVE_NAME = ".space-reserve"
RESERVE_BYTES = 1 << 20  # enough for the closing session.json and the CSVs' last buffers
LOCK_NAME = ".writer.lock"  # flock-ed by the writer while it is open (is_recording)


class SessionWriteError(SarcoError):
    """A file of the session could not be written (the message names it and the OS error)."""

SCHEMA_VERSION = 1
TELEMETRY_COLUMNS = ["t_s", "state", "z_mm", "r_mm", "theta_deg", "psi_deg", "force_n",
                     "force_setpoint_n"]
FRAME_COLUMNS = ["index", "t_s", "theta_deg", "psi_deg", "r_mm", "force_n", "file"]
# written after those (readers need only FRAME_COLUMNS): when the frame arrived (t_s is when it
# was acquired), the scanner's own stamp, the status lines' gap the pose was interpolated over,
# and the frame's pixel spacing
FRAME_TIMING_COLUMNS = ["t_arrival_s", "t_sender_s", "pose_gap_ms", "spacing_axial_mm",
                        "spacing_lateral_mm"]
SIM_TRUTH_FILE = "sim_truth.csv"  # the twin's ground truth per frame; the app never reads it
OBSERVATIONS_FILE = "observations.jsonl"  # a calibration's measurements, one JSON per line
SIM_TRUTH_COLUMNS = ["index", "t_acquired_s", "theta_deg", "psi_deg", "r_mm", "force_n"]
PATH_FILE = "path.csv"  # the planned sweep: r and ψ for every θ
PATH_COLUMNS = ["theta_deg", "r_mm", "psi_deg"]


def new_session_dir(root: Path, subject: str) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in subject)[:40] or "anon"
    d = Path(root) / f"{stamp}_{safe}_{uuid.uuid4().hex[:6]}"
    d.mkdir(parents=True, exist_ok=False)
    return d


def _hold_lock(folder: Path):
    """Open ``folder/.writer.lock`` and take an exclusive flock on it; the open file (keep it
    open: closing it, or the process dying, releases the lock). None where flock is missing."""
    if fcntl is None:
        return None
    f = open(folder / LOCK_NAME, "a+b")  # noqa: SIM115 - held for the writer's lifetime
    try:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OSError(errno.EBUSY, "another session writer has this folder open") from None
        except OSError as exc:  # a file system without flock (some network mounts): record
            log.warning("session writer: no lock on %s (%s): while it runs the session "
                        "reads as interrupted", folder / LOCK_NAME, exc.strerror or exc)
            f.close()
            (folder / LOCK_NAME).unlink(missing_ok=True)
            return None
        f.truncate(0)
        f.write(f"{os.getpid()}\n".encode())  # for a person looking; the lock is what counts
        f.flush()
    except OSError:
        f.close()
        raise
    return f


def is_recording(folder: Path) -> bool:
    """True while a :class:`SessionWriter` (of any process) has ``folder`` open: its lock file
    is flock-ed. A writer that closed removed the file; one whose process was killed or crashed
    left it unlocked (the kernel releases a dead process's locks, so PID reuse cannot fool it).
    """
    if fcntl is None:
        return False
    try:
        f = open(Path(folder) / LOCK_NAME, "rb")  # noqa: SIM115
    except OSError:
        return False
    with f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as exc:
            return exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES)
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
        return False


def _atomic_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".part")
    try:
        tmp.write_text(json.dumps(data, indent=2, default=_jsonable), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)  # a partial copy; the previous file is intact
        raise


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


class SessionWriter:
    """Writes one session folder from the engine's records."""

    def __init__(self, folder: Path, hand_eye=None, flush_every_s: float = 0.5,
                 device_calibration: dict | None = None) -> None:
        self.folder = Path(folder)
        (self.folder / "frames").mkdir(parents=True, exist_ok=True)
        self._reserve = self.folder / RESERVE_NAME
        with self._writing(self.folder / LOCK_NAME):
            self._lock = _hold_lock(self.folder)
        with self._writing(self._reserve):
            self._reserve.write_bytes(b"\0" * RESERVE_BYTES)
        self.error: str | None = None  # the first failed write; no record is taken after it
        self.hand_eye = hand_eye
        self.flush_every_s = flush_every_s
        self.meta: dict = {"schema_version": SCHEMA_VERSION, "state": "running",
                           "reason": "", "transitions": [], "warnings": [], "faults": []}
        if device_calibration is not None:  # the calibration in force (store/calibration_file)
            self.meta["device_calibration"] = device_calibration
        self._tele_f = open(self.folder / "telemetry.csv", "w", newline="", encoding="utf-8")
        self._tele = csv.writer(self._tele_f)
        self._tele.writerow(TELEMETRY_COLUMNS)
        self._frames_f = open(self.folder / "frames.csv", "w", newline="", encoding="utf-8")
        self._frames = csv.writer(self._frames_f)
        self._frames.writerow(FRAME_COLUMNS + FRAME_TIMING_COLUMNS)
        self._truth_f = None  # sim_truth.csv, opened at the first frame that has a truth
        self._clouds: list[Capture] = []
        self._last_flush = time.monotonic()
        self.closed = False

    # --- the subscriber -------------------------------------------------------------------
    def __call__(self, rec: R.Record) -> None:
        if self.error is not None:  # failed: only the closing record, as far as the disk allows
            if isinstance(rec, R.SessionClosed):
                self._close_after_failure(rec)
            return
        try:
            handler = getattr(self, f"_on_{type(rec).__name__}", None)
            if handler is not None:
                handler(rec)
            if time.monotonic() - self._last_flush >= self.flush_every_s:
                self.flush()
        except SessionWriteError as exc:
            self._failed(exc)
            raise

    @contextlib.contextmanager
    def _writing(self, path: Path):
        """OS errors inside become a :class:`SessionWriteError` that names ``path``."""
        try:
            yield
        except OSError as exc:
            try:
                where = path.relative_to(self.folder)
            except ValueError:
                where = path
            raise SessionWriteError(f"cannot write {where} in {self.folder}: "
                                    f"{exc.strerror or exc}") from exc

    def _failed(self, exc: SessionWriteError) -> None:
        self.error = str(exc)
        log.error("session writer: %s", exc)
        self._reserve.unlink(missing_ok=True)  # the room the closing session.json needs

    def _close_after_failure(self, rec: R.SessionClosed) -> None:
        self.meta.update(state=rec.state, reason=rec.reason, ended_t_s=rec.t_s,
                         writer_error=self.error, ended_at=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        self.close()

    def flush(self) -> None:
        files = [(self._tele_f, "telemetry.csv"), (self._frames_f, "frames.csv")]
        if self._truth_f is not None:
            files.append((self._truth_f, SIM_TRUTH_FILE))
        for f, name in files:
            if not f.closed:
                with self._writing(self.folder / name):
                    f.flush()
                    os.fsync(f.fileno())
        self._last_flush = time.monotonic()

    def _save_meta(self) -> None:
        path = self.folder / "session.json"
        with self._writing(path):
            _atomic_json(path, self.meta)

    def _on_SessionStarted(self, rec: R.SessionStarted) -> None:  # noqa: N802
        self.meta.update(session_id=rec.session_id, started_t_s=rec.t_s,
                         started_at=time.strftime("%Y-%m-%dT%H:%M:%S%z"), **rec.info)
        self._save_meta()

    def _on_StateChanged(self, rec: R.StateChanged) -> None:  # noqa: N802
        self.meta["transitions"].append({"t_s": rec.t_s, "from": rec.old, "to": rec.new,
                                         "reason": rec.reason})
        self._save_meta()

    def _on_TelemetryRecord(self, r: R.TelemetryRecord) -> None:  # noqa: N802
        with self._writing(self.folder / "telemetry.csv"):
            self._tele.writerow([f"{r.t_s:.4f}", r.state, f"{r.z_mm:.3f}", f"{r.r_mm:.3f}",
                                 f"{r.theta_deg:.3f}", f"{r.psi_deg:.3f}",
                                 f"{r.force_n:.4f}", f"{r.force_setpoint_n:.3f}"])

    def _on_CloudRecord(self, rec: R.CloudRecord) -> None:  # noqa: N802
        self._clouds.append(Capture(rec.theta_deg, rec.points_mm, rec.z_mm, rec.depth_raw,
                                    rec.camera))

    def _on_FitRecord(self, rec: R.FitRecord) -> None:  # noqa: N802
        from sarco_gui.store.clouds import write_clouds  # noqa: PLC0415 - PLY writer

        if self._clouds and self.hand_eye is not None:
            with self._writing(self.folder / "clouds"):
                self.meta["clouds"] = write_clouds(self.folder, self._clouds, self.hand_eye)
            self._clouds = []  # written: free the memory
        xy = self.folder / "clouds" / "scan_plane_xy.npy"
        with self._writing(xy):
            xy.parent.mkdir(exist_ok=True)
            np.save(xy, rec.points_xy)
        self.meta["fit"] = rec.fit
        self._save_meta()

    def _on_PathRecord(self, rec: R.PathRecord) -> None:  # noqa: N802
        self.meta["path"] = {"mode": rec.mode, "n_points": int(len(rec.theta_deg)),
                             "theta_range_deg": [float(np.min(rec.theta_deg)),
                                                 float(np.max(rec.theta_deg))],
                             "file": PATH_FILE}
        path = self.folder / PATH_FILE
        with self._writing(path):
            np.savetxt(path, np.column_stack([rec.theta_deg, rec.r_mm, rec.psi_deg]),
                       fmt="%.4f", delimiter=",", header=",".join(PATH_COLUMNS), comments="")
        self._save_meta()

    def _on_FrameRecord(self, r: R.FrameRecord) -> None:  # noqa: N802
        from PIL import Image  # noqa: PLC0415

        name = f"frame_{r.index:06d}.png"
        png = self.folder / "frames" / name
        try:
            with self._writing(png):
                # zlib level 1: lossless like every level, ~3× faster to write than the default
                # 6 and barely larger on speckle (which hardly compresses at any level)
                Image.fromarray(r.image).save(png, compress_level=1)
        except SessionWriteError:
            png.unlink(missing_ok=True)  # a torn image that no row names
            raise
        if r.truth is not None:
            truth = {"spacing_mm": list(r.spacing_mm),
                     "boundaries_mm": {k: [None if v != v else round(v, 4)  # v != v: NaN
                                           for v in np.asarray(arr, dtype=float).tolist()]
                                       for k, arr in r.truth.items()}}
            tj = self.folder / "frames" / f"frame_{r.index:06d}.truth.json"
            with self._writing(tj):
                tj.write_text(json.dumps(truth))
        with self._writing(self.folder / "frames.csv"):
            self._frames.writerow([r.index, f"{r.t_s:.4f}", f"{r.theta_deg:.3f}",
                                   f"{r.psi_deg:.3f}", f"{r.r_mm:.3f}", f"{r.force_n:.4f}",
                                   f"frames/{name}", _num(r.t_arrival_s, 4),
                                   _num(r.t_sender_s, 4), _num(r.pose_gap_ms, 2),
                                   f"{r.spacing_mm[0]:.5f}", f"{r.spacing_mm[1]:.5f}"])
        self.meta.setdefault("frame_spacing_mm", list(r.spacing_mm))
        if r.sim_truth is not None:
            self._write_truth(r)

    def _write_truth(self, r: R.FrameRecord) -> None:
        path = self.folder / SIM_TRUTH_FILE
        with self._writing(path):
            if self._truth_f is None:
                self._truth_f = open(path, "w", newline="", encoding="utf-8")
                self._truth = csv.writer(self._truth_f)
                self._truth.writerow(SIM_TRUTH_COLUMNS)
            t, th, psi, rr, force = r.sim_truth
            self._truth.writerow([r.index, f"{t:.4f}", f"{th:.4f}", f"{psi:.4f}",
                                  f"{rr:.4f}", f"{force:.4f}"])

    def _on_CalibrationRecord(self, rec: R.CalibrationRecord) -> None:  # noqa: N802
        self.meta["calibration"] = {
            "hand_eye": self.meta.get("config", {}).get("hand_eye"),
            "force": {"bias_n": list(rec.force_bias_n), "probe_mass_kg": rec.probe_mass_kg,
                      "method": "least squares in air at psi = -20, 0, 20 deg",
                      "t_s": rec.t_s}}
        self._save_meta()

    def _on_PromptRecord(self, rec: R.PromptRecord) -> None:  # noqa: N802
        self.meta.setdefault("prompts", []).append(
            {"t_s": rec.t_s, "target": rec.target, "instruction": rec.instruction})
        self._save_meta()

    def _on_ObservationRecord(self, rec: R.ObservationRecord) -> None:  # noqa: N802
        path = self.folder / OBSERVATIONS_FILE
        with self._writing(path):
            with open(path, "a", encoding="utf-8") as f:
                f.write(json.dumps({"t_s": rec.t_s, "procedure": rec.procedure,
                                    "what": rec.what, **rec.values}, default=_jsonable) + "\n")

    def _on_CalibrationResult(self, rec: R.CalibrationResult) -> None:  # noqa: N802
        self.meta.setdefault("calibration_results", []).append(
            {"t_s": rec.t_s, "procedure": rec.procedure, "accepted": rec.accepted,
             "message": rec.message, "parameters": rec.parameters,
             "residuals": rec.residuals, "tolerances": rec.tolerances})
        self._save_meta()

    def _on_WarningRecord(self, rec: R.WarningRecord) -> None:  # noqa: N802
        self.meta["warnings"].append({"t_s": rec.t_s, "message": rec.message,
                                      **({"kind": rec.kind} if rec.kind else {})})

    def _on_FaultRecord(self, rec: R.FaultRecord) -> None:  # noqa: N802
        self.meta["faults"].append({"t_s": rec.t_s, "kind": rec.kind, "message": rec.message,
                                    "reaction": rec.reaction, "device": rec.device})
        self._save_meta()

    def _on_SessionClosed(self, rec: R.SessionClosed) -> None:  # noqa: N802
        self.meta.update(state=rec.state, reason=rec.reason, ended_t_s=rec.t_s,
                         ended_at=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        self.close()

    def close(self) -> None:
        """Flush and close everything, and write ``session.json`` a last time. Never raises: a
        failure here is logged and kept in ``error`` (the engine has already been told)."""
        if self.closed:
            return
        self.closed = True
        truth = self._truth_f.close if self._truth_f is not None else (lambda: None)
        steps = ((self.flush, None), (self._tele_f.close, "telemetry.csv"),
                 (self._frames_f.close, "frames.csv"), (truth, SIM_TRUTH_FILE),
                 (self._save_meta, None))
        for step, name in steps:
            try:
                if name is None:
                    step()
                else:
                    with self._writing(self.folder / name):
                        step()
            except SessionWriteError as exc:
                self.error = self.error or str(exc)
                log.error("session writer, closing: %s", exc)
        self._reserve.unlink(missing_ok=True)
        self._release_lock()

    def _release_lock(self) -> None:
        """Closed: remove the lock file, then let the lock go (in that order, so a reader never
        finds it unlocked while this writer is still open)."""
        if self._lock is None:
            return
        with contextlib.suppress(OSError):
            (self.folder / LOCK_NAME).unlink()
        with contextlib.suppress(OSError):
            self._lock.close()
        self._lock = None


def _num(v: float, digits: int) -> str:
    """A number for a CSV cell; empty for NaN (not known)."""
    return "" if v != v else f"{v:.{digits}f}"
