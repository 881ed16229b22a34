"""Saved sessions, read back: the list for a session browser and one session for review.

:func:`list_sessions` reads only each folder's ``session.json`` and counts the lines of its
``frames.csv``, so a root with hundreds of sessions lists in well under a second; one damaged
session becomes an ``"unreadable"`` entry, never an exception. :func:`open_session` parses the
CSV files with numpy (90 000 telemetry rows in about 0.15 s), drops a last line cut off by a
killed run, and names everything it could not read in ``problems``. Frames, their ground truth
and the merged cloud are read on demand.
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sarco_gui.errors import InputFileError, SessionFormatError
from sarco_gui.store.ply import read_ply
from sarco_gui.store.session import FRAME_COLUMNS, TELEMETRY_COLUMNS, is_recording

__all__ = ["SessionData", "SessionInfo", "is_session_folder", "list_sessions", "live_state",
           "open_session", "parse_time", "read_folder", "sort_time"]

_FINAL_STATES = ("done", "aborted", "fault", "emergency-stop")
_TELEMETRY_FLOATS = [c for c in TELEMETRY_COLUMNS if c != "state"]
_FRAME_FLOATS = ["t_s", "theta_deg", "psi_deg", "r_mm", "force_n"]
INTERRUPTED_REASON = "the run ended without closing the session (killed or crashed)"
RECORDING_REASON = "a scan is recording this session now"


def live_state(folder: Path, state: str) -> str:
    """What a session's ``session.json`` state means now: ``running`` is ``recording`` while a
    writer holds the session's lock (:func:`~sarco_gui.store.session.is_recording`), and
    ``interrupted`` once no process does (the run was killed or crashed); other states stay."""
    if state != "running":
        return state
    return "recording" if is_recording(folder) else "interrupted"


def is_session_folder(folder: Path) -> bool:
    """True when the folder holds any of the files a session writer creates first."""
    return any((folder / n).is_file() for n in ("session.json", "telemetry.csv", "frames.csv"))


# --- the browser's list ----------------------------------------------------------------------
@dataclass(frozen=True)
class SessionInfo:
    """One row of the session browser."""

    folder: Path
    session_id: str
    started_at: str  # ISO 8601 wall clock, or "" when unknown
    subject: str
    operator: str
    state: str  # done, aborted, fault, emergency-stop, recording, interrupted or unreadable
    reason: str
    n_frames: int
    phantom: str | None  # the simulated phantom's name; None for a real subject
    problem: str | None  # one line: what could not be read


def _count_rows(path: Path) -> int | None:
    """Complete data rows of a CSV file (a last line without its newline is not counted)."""
    try:
        with open(path, "rb") as f:
            n = sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 20), b""))
    except OSError:
        return None
    return max(n - 1, 0)


def _sort_key(info: SessionInfo) -> tuple[float, str]:
    return (sort_time(info), info.folder.name)


def sort_time(info: SessionInfo) -> float:
    """When a session started, as a POSIX time: ``started_at``, else the folder's stamp
    (:func:`~sarco_gui.store.session.new_session_dir`), else the folder's mtime (0 if gone)."""
    t = parse_time(info.started_at)
    if t is None:  # unknown start: the folder's stamp (new_session_dir), else its mtime
        t = _parse_stamp(info.folder.name)
    if t is None:
        try:
            t = info.folder.stat().st_mtime
        except OSError:
            t = 0.0
    return t


def parse_time(iso: str) -> float | None:
    """An ISO 8601 time (with or without its UTC offset) as a POSIX time; None if it is not one."""
    if not iso:
        return None
    for fmt in ("%Y-%m-%dT%H:%M:%S%z", "%Y-%m-%dT%H:%M:%S"):
        try:
            return _dt.datetime.strptime(iso, fmt).timestamp()
        except ValueError:
            pass
    try:
        return _dt.datetime.fromisoformat(iso).timestamp()
    except ValueError:
        return None


def _parse_stamp(name: str) -> float | None:
    try:
        return _dt.datetime.strptime(name[:15], "%Y%m%d-%H%M%S").timestamp()
    except ValueError:
        return None


def simulated_phantom(meta: dict) -> str | None:
    """The twin's phantom a session was scanned on (``session.json`` ``simulated``), or None
    (a real subject, or not said)."""
    sim = meta.get("simulated")
    return str(sim["phantom"]) if isinstance(sim, dict) and sim.get("phantom") else None


def _info(folder: Path) -> SessionInfo | None:
    return read_folder(folder)[0]


def read_folder(folder: Path) -> tuple[SessionInfo | None, dict]:
    """A session folder's browser row (None: not a session folder) and its ``session.json`` as
    read (``{}`` when it is missing or damaged: the row says so)."""
    meta_path = folder / "session.json"
    if not meta_path.is_file():
        if not is_session_folder(folder):
            return None, {}
        return SessionInfo(folder, "", "", "", "", "unreadable", "", _count_rows(
            folder / "frames.csv") or 0, None, f"{meta_path}: session.json is missing"), {}
    problem = None
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        if not isinstance(meta, dict):
            raise ValueError(f"expected a JSON object, got {type(meta).__name__}")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return SessionInfo(folder, "", "", "", "", "unreadable", "",
                           _count_rows(folder / "frames.csv") or 0, None,
                           f"{meta_path}: damaged session.json ({msg})"), {}
    state = str(meta.get("state", ""))
    reason = str(meta.get("reason", "") or "")
    if state == "running":
        state = live_state(folder, state)
        reason = reason or (RECORDING_REASON if state == "recording" else INTERRUPTED_REASON)
    elif state not in _FINAL_STATES:
        problem = f"{meta_path}: unknown state {state!r}"
        state = "unreadable"
    n = _count_rows(folder / "frames.csv")
    if n is None:
        problem = problem or f"{folder / 'frames.csv'}: frames.csv is missing"
        n = 0
    phantom = simulated_phantom(meta)
    return SessionInfo(folder=folder, session_id=str(meta.get("session_id") or ""),
                       started_at=str(meta.get("started_at") or ""),
                       subject=str(meta.get("subject") or ""),
                       operator=str(meta.get("operator") or ""), state=state, reason=reason,
                       n_frames=n, phantom=phantom, problem=problem), meta


def list_sessions(root: Path) -> list[SessionInfo]:
    """Every session folder directly under ``root``, newest first.

    Folders that hold none of a session's files are skipped; a session whose ``session.json``
    is missing or damaged is listed with state ``"unreadable"`` and the reason in ``problem``.
    A missing root gives an empty list.
    """
    root = Path(root)
    try:
        entries = [e for e in os.scandir(root) if e.is_dir() and not e.name.startswith(".")]
    except (FileNotFoundError, NotADirectoryError):
        return []
    infos = [i for i in (_info(Path(e.path)) for e in entries) if i is not None]
    return sorted(infos, key=_sort_key, reverse=True)


# --- one session, for review -----------------------------------------------------------------
def _read_lines(path: Path, problems: list[str]) -> tuple[list[str], list[str]] | None:
    """(header fields, data lines) of a CSV file, without a last line cut off mid-write."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        problems.append(f"{path.name} is missing")
        return None
    except OSError as exc:
        problems.append(f"{path.name} cannot be read ({exc.strerror})")
        return None
    lines = text.splitlines()
    if not lines:
        problems.append(f"{path.name} is empty")
        return None
    if not text.endswith("\n") and len(lines) > 1:
        problems.append(f"{path.name} line {len(lines)} is incomplete (the run was cut off?); "
                        "dropped")
        lines.pop()
    header = [h.strip() for h in lines[0].split(",")]
    return header, [ln for ln in lines[1:] if ln.strip()]


def _bad_rows_problem(name: str, bad: list[int]) -> str:
    if len(bad) == 1:
        return f"{name} line {bad[0]} is damaged; dropped"
    return f"{name}: {len(bad)} damaged lines dropped (first: line {bad[0]})"


def _parse_slowly(lines: list[str], use: list[int], ncols: int, name: str,
                  problems: list[str]) -> tuple[np.ndarray, list[str]]:
    rows, good, bad = [], [], []
    for k, ln in enumerate(lines, 2):
        parts = ln.split(",")
        try:
            if len(parts) != ncols:
                raise ValueError
            rows.append([float(parts[i]) for i in use])
            good.append(ln)
        except ValueError:
            bad.append(k)
    problems.append(_bad_rows_problem(name, bad))
    return np.array(rows, dtype=np.float64).reshape(-1, len(use)), good


def _read_telemetry(path: Path, problems: list[str]) -> dict:
    empty = {c: np.empty(0) for c in _TELEMETRY_FLOATS}
    empty["state"] = np.empty(0, dtype=str)
    got = _read_lines(path, problems)
    if got is None:
        return empty
    header, lines = got
    missing = [c for c in TELEMETRY_COLUMNS if c not in header]
    if missing:
        problems.append(f"{path.name} has no column {', '.join(missing)}")
    present = [c for c in _TELEMETRY_FLOATS if c in header]
    use = [header.index(c) for c in present]
    si = header.index("state") if "state" in header else None
    data, good = np.empty((0, len(use))), lines
    if lines and use:
        try:  # the fast path: every line complete
            if any(ln.count(",") != len(header) - 1 for ln in lines):
                raise ValueError("a line has the wrong number of fields")
            data = np.loadtxt(lines, delimiter=",", usecols=use, ndmin=2, dtype=np.float64,
                              comments=None)
        except ValueError:  # some damaged line: find and drop it
            data, good = _parse_slowly(lines, use, len(header), path.name, problems)
    out = {c: data[:, j].copy() for j, c in enumerate(present)}
    for c in _TELEMETRY_FLOATS:
        out.setdefault(c, np.full(len(good), np.nan))
    if si is None:
        out["state"] = np.full(len(good), "", dtype=str)
    else:
        out["state"] = np.array([ln.split(",", si + 1)[si] for ln in good], dtype=str)
    return out


def _read_frames(path: Path, problems: list[str]) -> dict:
    out: dict = {c: [] for c in FRAME_COLUMNS}
    got = _read_lines(path, problems)
    if got is not None:
        header, lines = got
        missing = [c for c in FRAME_COLUMNS if c not in header]
        if missing:
            problems.append(f"{path.name} has no column {', '.join(missing)}")
        else:
            idx = {c: header.index(c) for c in FRAME_COLUMNS}
            bad = []
            for k, row in enumerate(csv.reader(lines), 2):
                try:
                    if len(row) != len(header) or not row[idx["file"]]:
                        raise ValueError
                    vals = {c: float(row[idx[c]]) for c in _FRAME_FLOATS}
                    vals["index"] = int(row[idx["index"]])
                except ValueError:
                    bad.append(k)
                    continue
                vals["file"] = row[idx["file"]]
                for c in FRAME_COLUMNS:
                    out[c].append(vals[c])
            if bad:
                problems.append(_bad_rows_problem(path.name, bad))
    frames = {c: np.array(out[c], dtype=np.float64) for c in _FRAME_FLOATS}
    frames["index"] = np.array(out["index"], dtype=np.int64)
    frames["file"] = list(out["file"])
    return frames


def _read_frame_extras(path: Path) -> dict[str, dict[int, float]]:
    """frames.csv's columns beyond :data:`FRAME_COLUMNS`: column → {frame index → value}."""
    out: dict[str, dict[int, float]] = {}
    try:
        with open(path, newline="", encoding="utf-8", errors="replace") as fh:
            rows = csv.reader(fh)
            header = next(rows, [])
            if "index" not in header:
                return out
            ic = header.index("index")
            extra = [(k, c) for k, c in enumerate(header) if c not in FRAME_COLUMNS]
            for c in (c for _, c in extra):
                out[c] = {}
            for row in rows:
                try:
                    idx = int(row[ic])
                except (ValueError, IndexError):
                    continue
                for k, c in extra:
                    try:
                        out[c][idx] = float(row[k])
                    except (ValueError, IndexError):
                        continue
    except (OSError, csv.Error):
        pass
    return out


def _spacing(value) -> tuple[float, float] | None:
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        return None
    return (a, b) if a > 0 and b > 0 and np.isfinite(a) and np.isfinite(b) else None


@dataclass(eq=False)
class SessionData:
    """One session folder, read for review (see :func:`open_session`).

    ``telemetry`` holds float arrays ``t_s, z_mm, r_mm, theta_deg, psi_deg, force_n,
    force_setpoint_n`` and a str array ``state``; ``frames`` holds ``index`` (int64), float
    arrays ``t_s, theta_deg, psi_deg, r_mm, force_n`` and ``file`` (list of paths relative to
    the folder). Frame accessors take the row position in ``frames`` (0-based).
    """

    folder: Path
    meta: dict
    telemetry: dict
    frames: dict
    spacing_mm: tuple[float, float] | None
    fit: dict | None
    problems: list[str] = field(default_factory=list)
    _cloud: np.ndarray | None = field(default=None, repr=False)
    _extra: dict[str, dict[int, float]] | None = field(default=None, repr=False)

    @property
    def n_frames(self) -> int:
        return len(self.frames["file"])

    def frame_column(self, name: str) -> np.ndarray:
        """frames.csv's optional column ``name`` (one written after :data:`FRAME_COLUMNS`:
        ``pose_gap_ms``, ``spacing_axial_mm``, …) as floats, one per row of ``frames``; NaN
        where the file has no such column or the value is empty or unreadable. The file is
        read once for all of them."""
        if self._extra is None:
            self._extra = _read_frame_extras(self.folder / "frames.csv")
        col = self._extra.get(name, {})
        return np.array([col.get(int(i), np.nan) for i in self.frames["index"]], dtype=float)

    def frame_path(self, i: int) -> Path:
        if not -self.n_frames <= i < self.n_frames:
            raise IndexError(f"frame {i} is out of range: the session has {self.n_frames} "
                             "frames")
        return self.folder / self.frames["file"][i]

    def frame_image(self, i: int) -> np.ndarray:
        """Frame ``i`` as an (H, W) uint8 array (rows = depth from the probe face).

        Raises
        ------
        SessionFormatError
            The PNG is missing or cannot be decoded.
        """
        from PIL import Image, UnidentifiedImageError  # noqa: PLC0415 - only for review

        path = self.frame_path(i)
        try:
            with Image.open(path) as im:
                if im.mode != "L":
                    im = im.convert("L")  # noqa: PLW2901
                return np.array(im, dtype=np.uint8)
        except FileNotFoundError:
            raise SessionFormatError(f"{path}: frame file is missing") from None
        except (OSError, UnidentifiedImageError, ValueError) as exc:
            raise SessionFormatError(f"{path}: frame cannot be read ({exc})") from None

    def frame_truth(self, i: int) -> dict | None:
        """The simulated device's ground truth beside frame ``i``, or None if there is none.

        Returns ``{"spacing_mm": (axial, lateral), "boundaries_mm": {name: float array with
        NaN where the column does not cross the boundary}}``; a damaged file raises
        :class:`SessionFormatError`.
        """
        path = _truth_path(self.frame_path(i))
        if not path.is_file():
            return None
        return _read_truth(path)

    def planned_path(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``path.csv``: the planned sweep's (θ, r, ψ) arrays; None if the session did not
        keep it (sessions before it was saved) or it cannot be read."""
        try:
            rows = np.loadtxt(self.folder / "path.csv", delimiter=",", skiprows=1, ndmin=2)
        except (OSError, ValueError):
            return None
        if rows.shape[1] != 3 or not len(rows) or not np.isfinite(rows).all():
            return None
        return rows[:, 0], rows[:, 1], rows[:, 2]

    def scan_plane_points(self) -> np.ndarray | None:
        """``clouds/scan_plane_xy.npy``, the (N, 2) mm points the arcs were fitted to; None if
        the session did not keep them or the file cannot be read."""
        try:
            pts = np.load(self.folder / "clouds" / "scan_plane_xy.npy", allow_pickle=False)
        except (OSError, ValueError):
            return None
        return pts if pts.ndim == 2 and pts.shape[1] == 2 else None

    def captured_clouds(self) -> list[tuple[float, float, np.ndarray]]:
        """The captures as ``clouds/clouds.json`` lists them: (θ deg, z mm, (N, 3) camera-frame
        points in mm) each, in capture order; empty if the session kept none.

        Raises
        ------
        SessionFormatError
            ``clouds.json`` or one of its PLY files is damaged or missing.
        """
        d = self.folder / "clouds"
        if not (d / "clouds.json").is_file():
            return []
        try:
            entries = json.loads((d / "clouds.json").read_text(encoding="utf-8"))["clouds"]
            listed = [(str(e["file"]), float(e["theta_deg"]), float(e["z_mm"]))
                      for e in entries if e.get("frame", "camera") == "camera"]
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
            raise SessionFormatError(f"{d / 'clouds.json'}: damaged ({exc})") from None
        out = []
        for name, theta, z in listed:
            try:
                out.append((theta, z, read_ply(d / name)))
            except InputFileError as exc:
                raise SessionFormatError(f"{d / name}: {exc}") from None
        return out

    def merged_cloud(self) -> np.ndarray | None:
        """``clouds/merged_robot.ply`` as (N, 3) mm in robot coordinates; None if absent."""
        if self._cloud is None:
            path = self.folder / "clouds" / "merged_robot.ply"
            if not path.is_file():
                return None
            try:
                self._cloud = read_ply(path)
            except InputFileError as exc:
                raise SessionFormatError(f"{path}: {exc}") from None
        return self._cloud


def _truth_path(frame: Path) -> Path:
    name = frame.name[:-4] if frame.name.lower().endswith(".png") else frame.name
    return frame.with_name(name + ".truth.json")


def _read_truth(path: Path) -> dict:
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        spacing = _spacing(d["spacing_mm"])
        bounds = {str(k): np.array([np.nan if v is None else float(v) for v in arr])
                  for k, arr in d["boundaries_mm"].items()}
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) \
            as exc:
        raise SessionFormatError(f"{path}: damaged ground-truth file "
                                 f"({type(exc).__name__}: {exc})") from None
    return {"spacing_mm": spacing, "boundaries_mm": bounds}


def open_session(folder: str | Path) -> SessionData:
    """Read a session folder for review; whatever cannot be read is named in ``problems``.

    Raises
    ------
    SessionFormatError
        The folder does not exist or holds none of a session's files.
    """
    d = Path(folder)
    if not d.is_dir():
        raise SessionFormatError(f"{d}: not a folder")
    if not is_session_folder(d):
        raise SessionFormatError(f"{d}: not a session folder (no session.json, telemetry.csv "
                                 "or frames.csv)")
    problems: list[str] = []
    meta: dict = {}
    try:
        loaded = json.loads((d / "session.json").read_text(encoding="utf-8"))
        if not isinstance(loaded, dict):
            raise ValueError(f"expected a JSON object, got {type(loaded).__name__}")
        meta = loaded
    except FileNotFoundError:
        problems.append("session.json is missing")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        problems.append(f"session.json is damaged ({str(exc).splitlines()[0]})")
    if meta.get("state") == "running":
        problems.append("a scan is still recording this session: this is what it has written "
                        "so far" if is_recording(d) else
                        "the run ended without closing the session")
    telemetry = _read_telemetry(d / "telemetry.csv", problems)
    frames = _read_frames(d / "frames.csv", problems)
    missing = [f for f in frames["file"] if not (d / f).is_file()]
    if missing:
        problems.append(f"{len(missing)} frame files listed in frames.csv are missing "
                        f"(first: {missing[0]})")
    spacing = _spacing(meta.get("frame_spacing_mm"))
    if spacing is None:
        first = [_truth_path(d / f) for f in frames["file"][:1]]
        truths = first if first and first[0].is_file() else \
            sorted((d / "frames").glob("*.truth.json"))[:1]
        for t in truths:
            try:
                spacing = _read_truth(t)["spacing_mm"]
            except SessionFormatError as exc:
                problems.append(str(exc))
    fit = meta.get("fit") if isinstance(meta.get("fit"), dict) else None
    return SessionData(folder=d, meta=meta, telemetry=telemetry, frames=frames,
                       spacing_mm=spacing, fit=fit, problems=problems)
