"""The catalog of a sessions root: an SQLite index of its session folders, and the audit trail.

The folders stay the source of truth; ``<root>/catalog.sqlite`` is an index of them that can be
thrown away and rebuilt at any time without losing anything (docs/catalog.md). Everything the
catalog holds is derived from files, each written append-only or atomically and fsynced:

- each session folder (``session.json``, ``frames.csv``, ``measurements.jsonl``): the sessions,
  subjects, operators, the measurement summary, and the audit of who scanned (the session's
  operator, its start and end) and who measured what when (every event of the measurement book,
  which already says who and when);
- ``<root>/catalog-journal.jsonl``: the actions no session folder can tell — exports
  (:func:`record_export`), moves to the trash and back (:meth:`Registry.trash`,
  :meth:`Registry.restore`), folders that disappeared, the catalog's own rebuilds — one JSON
  object a line, each written with a single ``write`` and fsynced;
- ``<root>/identities.jsonl``: the hospital IDs of subjects' pseudonyms, kept out of the session
  folders and out of the journal, so a de-identified copy of the root leaves this one file out.

The database is opened in WAL mode and checked (``PRAGMA quick_check``) every time it is opened;
one that is not a database, fails the check, or is not this program's is moved aside (kept,
never deleted) and rebuilt from the files, with one line in :attr:`Registry.notices`. Its schema
has ordered migrations (:data:`MIGRATIONS`, the ``schema_version`` table).

:meth:`Registry.sync` picks up what changed since it last looked, by the size and mtime of each
folder's ``session.json``, ``frames.csv`` and ``measurements.jsonl`` (a session written by
``sarco scan`` outside the app appears; a measurement log is read from where the last sync
stopped), and the journal from its last line. The audit table is append-only (triggers refuse
an UPDATE or DELETE); each row has a key made from its source, so deriving it again adds nothing.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import getpass
import hashlib
import json
import logging
import os
import re
import socket
import sqlite3
import time
import uuid
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from sarco_gui.errors import CatalogError
from sarco_gui.store.catalog import (
    is_session_folder,
    parse_time,
    read_folder,
    sort_time,
)
from sarco_gui.store.durable import append_json_lines, fsync_dir
from sarco_gui.store.measurements import LOG_NAME, read_measurements
from sarco_gui.store.session import is_recording

__all__ = ["DB_NAME", "IDENTITIES_NAME", "JOURNAL_NAME", "MIGRATIONS", "SCHEMA_VERSION",
           "hospital_id_of",
           "TRASH_DIR", "AuditEntry", "CatalogEntry", "Registry", "SyncReport", "catalog_path",
           "record_export", "root_of", "session_closed"]

log = logging.getLogger(__name__)

DB_NAME = "catalog.sqlite"
JOURNAL_NAME = "catalog-journal.jsonl"
IDENTITIES_NAME = "identities.jsonl"
TRASH_DIR = "trash"
BUSY_TIMEOUT_MS = 10_000  # another process syncing (the window, a CLI command, a scan's end)
OUTSIDE = "unknown (outside sarco)"  # who, for what happened to the folders behind our back
FINAL_STATES = ("done", "aborted", "fault", "emergency-stop")
STATES = (*FINAL_STATES, "recording", "interrupted", "unreadable", "missing")
"""Every state a catalogued session can be in (``missing``: the folder has gone)."""
EXPORT_OUTCOMES = ("done", "failed", "cancelled")

_SESSION_COLUMNS = ("path", "name", "uid", "session_id", "kind", "subject", "operator",
                    "started_at", "started_ts", "ended_at", "state", "reason", "phantom",
                    "n_frames", "n_measurements", "problems", "meas_problems", "trashed",
                    "json_sig", "frames_sig", "meas_sig", "meas_offset", "meas_line",
                    "synced_at")

# --- the schema, as ordered migrations -----------------------------------------------------
_V1 = """
CREATE TABLE sessions (
    path TEXT PRIMARY KEY,          -- relative to the root: NAME, or trash/NAME
    name TEXT NOT NULL,             -- the folder's name
    uid TEXT NOT NULL,              -- session_id, or the folder's name when it has none
    session_id TEXT NOT NULL DEFAULT '',
    kind TEXT NOT NULL DEFAULT 'scan',
    subject TEXT NOT NULL DEFAULT '',
    operator TEXT NOT NULL DEFAULT '',
    started_at TEXT NOT NULL DEFAULT '',
    started_ts REAL NOT NULL DEFAULT 0,
    ended_at TEXT NOT NULL DEFAULT '',
    state TEXT NOT NULL,
    reason TEXT NOT NULL DEFAULT '',
    phantom TEXT,
    n_frames INTEGER NOT NULL DEFAULT 0,
    problems TEXT NOT NULL DEFAULT '[]',  -- JSON list of one-line problems
    trashed INTEGER NOT NULL DEFAULT 0,
    json_sig TEXT, frames_sig TEXT, meas_sig TEXT,  -- size:mtime_ns of the files read
    meas_offset INTEGER NOT NULL DEFAULT 0,          -- bytes of measurements.jsonl audited
    meas_line INTEGER NOT NULL DEFAULT 1,            -- the line number at meas_offset
    synced_at TEXT NOT NULL DEFAULT ''
);
CREATE INDEX sessions_started ON sessions (started_ts);
CREATE INDEX sessions_uid ON sessions (uid);
CREATE TABLE subjects (pseudonym TEXT PRIMARY KEY, first_seen_at TEXT, last_seen_at TEXT);
CREATE TABLE operators (name TEXT PRIMARY KEY, first_seen_at TEXT, last_seen_at TEXT);
CREATE TABLE audit (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    key TEXT NOT NULL UNIQUE,       -- where it was derived from: deriving it again adds nothing
    at TEXT NOT NULL DEFAULT '',    -- ISO 8601, as the source says
    at_ts REAL,                     -- the same as a POSIX time (NULL: unknown)
    who TEXT NOT NULL DEFAULT '',
    action TEXT NOT NULL,
    target TEXT NOT NULL DEFAULT '',  -- the session folder's name (or the catalog, a subject)
    session TEXT NOT NULL DEFAULT '', -- the session's uid
    details TEXT NOT NULL DEFAULT '{}',
    source TEXT NOT NULL DEFAULT ''   -- the file it was read from, relative to the root
);
CREATE INDEX audit_at ON audit (at_ts);
CREATE INDEX audit_session ON audit (session);
CREATE TRIGGER audit_no_update BEFORE UPDATE ON audit
    BEGIN SELECT RAISE(ABORT, 'the audit trail is append-only'); END;
CREATE TRIGGER audit_no_delete BEFORE DELETE ON audit
    BEGIN SELECT RAISE(ABORT, 'the audit trail is append-only'); END;
CREATE TABLE state (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""

_V2 = """
CREATE TABLE measurements (
    session_path TEXT NOT NULL, operator TEXT NOT NULL, site TEXT NOT NULL,
    label TEXT NOT NULL DEFAULT '',
    n INTEGER NOT NULL, n_frames INTEGER NOT NULL,
    mean_mm REAL, min_mm REAL, max_mm REAL, last_at TEXT NOT NULL DEFAULT '',
    PRIMARY KEY (session_path, operator, site, label)
);
CREATE TABLE exports (
    id TEXT PRIMARY KEY, at TEXT NOT NULL, at_ts REAL, operator TEXT NOT NULL DEFAULT '',
    kind TEXT NOT NULL, session TEXT NOT NULL DEFAULT '', session_name TEXT NOT NULL DEFAULT '',
    destination TEXT NOT NULL DEFAULT '', outcome TEXT NOT NULL, details TEXT NOT NULL DEFAULT '{}'
);
CREATE TABLE subject_identity (
    pseudonym TEXT PRIMARY KEY, hospital_id TEXT NOT NULL, set_at TEXT, set_by TEXT
);
ALTER TABLE sessions ADD COLUMN n_measurements INTEGER NOT NULL DEFAULT 0;
ALTER TABLE sessions ADD COLUMN meas_problems TEXT NOT NULL DEFAULT '[]';
-- the new tables are filled from the files: read every measurement log and the journal again
UPDATE sessions SET meas_sig = NULL;
DELETE FROM state WHERE key IN ('journal_offset', 'journal_line', 'identities_sig');
"""

MIGRATIONS: tuple[tuple[int, str, str], ...] = (
    (1, "sessions, subjects, operators, the audit trail", _V1),
    (2, "measurement summary, exports, hospital IDs apart from the pseudonyms", _V2),
)
"""``(version, what it adds, SQL)``, applied in order, each in one transaction with its row in
``schema_version``."""
SCHEMA_VERSION = MIGRATIONS[-1][0]


# --- small helpers --------------------------------------------------------------------------
def _now() -> str:
    return _dt.datetime.now().astimezone().isoformat(timespec="milliseconds")


def _sig(path: Path) -> str | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return f"{st.st_size}:{st.st_mtime_ns}"


def _account() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no login name (a container without a passwd entry)
        return f"uid {os.getuid()}" if hasattr(os, "getuid") else "unknown"


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _digest(raw: bytes) -> str:
    return hashlib.sha1(raw).hexdigest()[:16]


def catalog_path(root: str | Path) -> Path:
    return Path(root) / DB_NAME


def root_of(folder: str | Path) -> Path:
    """The sessions root a session folder belongs to (its parent; for a folder in the trash,
    the trash's parent)."""
    folder = Path(folder).absolute()
    parent = folder.parent
    return parent.parent if parent.name == TRASH_DIR else parent




def _append_line(path: Path, obj: dict) -> None:
    """One JSON line, with one ``write``, fsynced (lines of two processes never interleave);
    a line a killed program left half-written is ended first."""
    append_json_lines(path, [obj])


def _journal(root: Path, event: str, operator: str = "", **fields) -> dict:
    """Append one event to the root's journal (raises OSError); returns it as written."""
    ev = {"id": uuid.uuid4().hex, "event": event, "at": _now(), "operator": operator,
          "account": _account(), "host": socket.gethostname(), **fields}
    _append_line(root / JOURNAL_NAME, ev)
    return ev


def _read_lines(path: Path, offset: int, line: int) -> tuple[list[tuple[int, bytes]], int, int]:
    """The complete lines of ``path`` from byte ``offset`` (numbered from ``line``), and the
    offset and line number after them. A last line without its newline is left for later (a
    writer may be writing it now; a killed one's is ended by the next write)."""
    try:
        with open(path, "rb") as f:
            f.seek(offset)
            data = f.read()
    except FileNotFoundError:
        return [], offset, line
    chunks = data.split(b"\n")
    tail = chunks.pop()
    out = [(line + k, raw) for k, raw in enumerate(chunks)]
    return out, offset + len(data) - len(tail), line + len(chunks)


# --- what the catalog gives back ------------------------------------------------------------
@dataclass(frozen=True)
class CatalogEntry:
    """One session as the catalog has it (the session browser's row). The same fields as
    :class:`~sarco_gui.store.catalog.SessionInfo`, and more."""

    folder: Path
    path: str  # relative to the root
    session_id: str
    kind: str  # scan or calibration
    started_at: str
    ended_at: str
    subject: str
    operator: str
    state: str  # one of STATES
    reason: str
    n_frames: int
    n_measurements: int
    phantom: str | None
    problems: tuple[str, ...]
    trashed: bool

    @property
    def problem(self) -> str | None:
        return self.problems[0] if self.problems else None


@dataclass(frozen=True)
class AuditEntry:
    at: str
    who: str
    action: str
    target: str
    session: str
    details: dict
    source: str

    def line(self) -> str:
        extra = ", ".join(f"{k}={v}" for k, v in self.details.items()
                          if v not in (None, "", [], {}))
        return (f"{self.at or '(time unknown)'}  {self.who or '(no one named)'}  {self.action}  "
                f"{self.target}" + (f"  ({extra})" if extra else ""))


@dataclass
class SyncReport:
    added: int = 0
    updated: int = 0
    missing: int = 0
    moved: int = 0
    audit_rows: int = 0
    seconds: float = 0.0
    problems: list[str] = field(default_factory=list)


# --- the registry ---------------------------------------------------------------------------
class Registry:
    """The catalog of one sessions root. Open it with :meth:`open`; one instance per thread."""

    def __init__(self, root: Path, conn: sqlite3.Connection, notices: list[str]) -> None:
        self.root = root
        self.path = root / DB_NAME
        self._conn = conn
        self._inode = _inode(self.path)
        self.notices = notices  # one line each: the catalog was created, rebuilt, moved aside

    # --- opening, checking, rebuilding ----------------------------------------------------
    @classmethod
    def open(cls, root: str | Path, *, create: bool = True, repair: bool = True,
             sync: bool = True) -> Registry:
        """The catalog of ``root``, checked and migrated, and (``sync``) brought up to date.

        A missing catalog is created (``create``) — rebuilt, if the journal shows there was
        one; a damaged one is moved aside and rebuilt (``repair``; else CatalogError).

        Raises
        ------
        CatalogError
            The root is not a folder, the catalog cannot be created or is of a newer version,
            or it is damaged and ``repair`` is False.
        """
        root = Path(root).absolute()
        if not root.is_dir():
            raise CatalogError(f"{root}: the sessions folder does not exist")
        path = root / DB_NAME
        notices: list[str] = []
        existed = path.exists()
        if not existed and not create:
            raise CatalogError(f"{path}: no catalog here (sarco catalog rebuild makes one)")
        lost = not existed and _journal_mentions_catalog(root)
        if not existed:  # a -wal left without its database must not be replayed into a new one
            _move_aside(path, "orphaned")
        damage = None
        try:
            conn = _connect(path)
            try:
                _check(conn, "quick_check")
                _migrate(conn, path)
                _wal(conn)
            except BaseException:
                conn.close()
                raise
        except _Damaged as exc:
            damage = str(exc)
        except sqlite3.Error as exc:  # busy, cannot create, read-only: never "damaged"
            if _is_damage(exc):
                damage = _one_line(exc)
            else:
                raise CatalogError(f"{path}: cannot use the catalog ({_one_line(exc)})") \
                    from None
        if damage is not None:
            if not repair:
                raise CatalogError(f"{path}: the catalog is damaged ({damage})")
            kept = _move_aside(path, "damaged")
            conn = _connect(path)
            _wal(conn)
            _migrate(conn, path)
            reg = cls(root, conn, notices)
            reg._rebuilt(f"was damaged ({damage}); kept as {kept.name} and rebuilt",
                         {"why": "damaged", "damage": damage, "kept_as": kept.name})
            return reg
        reg = cls(root, conn, notices)
        if lost:
            reg._rebuilt("was missing; rebuilt", {"why": "missing"})
        elif not existed:
            reg._created()
        elif sync:
            reg.sync()
        return reg

    @classmethod
    def rebuild(cls, root: str | Path, operator: str = "") -> Registry:
        """Move the catalog aside (kept) and build it again from the files."""
        root = Path(root).absolute()
        if not root.is_dir():
            raise CatalogError(f"{root}: the sessions folder does not exist")
        path = root / DB_NAME
        kept = _move_aside(path, "replaced") if path.exists() else None
        conn = _connect(path)
        _wal(conn)
        _migrate(conn, path)
        reg = cls(root, conn, [])
        what = f"kept the old one as {kept.name}" if kept else "there was none"
        reg._rebuilt(f"rebuilt on request ({what})",
                     {"why": "asked", "kept_as": kept.name if kept else None}, operator)
        return reg

    def _created(self) -> None:
        n = self.sync()
        try:
            _journal(self.root, "catalog-created", "", sessions=n.added)
        except OSError as exc:
            self.notices.append(f"{self.root / JOURNAL_NAME}: cannot write "
                                f"({exc.strerror or exc})")
        self.sync()
        self.notices.append(f"catalog: created {self.path} ({n.added} sessions)")

    def _rebuilt(self, what: str, details: dict, operator: str = "") -> None:
        t0 = time.perf_counter()
        report = self.sync()
        dt = time.perf_counter() - t0
        try:
            _journal(self.root, "catalog-rebuilt", operator, sessions=report.added,
                     seconds=round(dt, 3), **details)
        except OSError as exc:
            self.notices.append(f"{self.root / JOURNAL_NAME}: cannot write "
                                f"({exc.strerror or exc})")
        self.sync()
        self.notices.append(f"catalog: {self.path} {what} from {report.added} session "
                            f"folders in {dt:.2f} s")
        log.warning("%s", self.notices[-1])

    def integrity_check(self) -> list[str]:
        """The full ``PRAGMA integrity_check``: [] when the file is sound, else its lines."""
        try:
            rows = [r[0] for r in self._conn.execute("PRAGMA integrity_check")]
        except sqlite3.DatabaseError as exc:
            return [_one_line(exc)]
        return [] if rows == ["ok"] else rows

    def schema_versions(self) -> list[tuple[int, str]]:
        return [(v, at) for v, at in self._conn.execute(
            "SELECT version, applied_at FROM schema_version ORDER BY version")]

    def close(self) -> None:
        with contextlib.suppress(sqlite3.Error):
            self._conn.close()

    def __enter__(self) -> Registry:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- sync -------------------------------------------------------------------------------
    def sync(self, folders: Iterable[str | Path] | None = None) -> SyncReport:
        """Bring the catalog up to date with the files: every folder of the root and its
        trash (or only ``folders``), the journal and the identities file."""
        t0 = time.perf_counter()
        report = SyncReport()
        self._reconnect_if_replaced()
        try:
            with self._write():
                if folders is None:
                    found = self._folders()
                else:
                    found = {}
                    for f in folders:
                        f = Path(f).absolute()
                        found[self._rel(f)] = f
                known = {r["path"]: r for r in self._conn.execute("SELECT * FROM sessions")}
                for rel, folder in found.items():
                    self._sync_folder(rel, folder, known.get(rel), report)
                if folders is None:
                    self._sync_gone(known, found, report)
                self._sync_journal(report)
                self._sync_identities()
        except sqlite3.DatabaseError as exc:
            raise CatalogError(f"{self.path}: {_one_line(exc)}") from None
        report.seconds = time.perf_counter() - t0
        return report

    def _reconnect_if_replaced(self) -> None:
        """Another process rebuilt the catalog (moved this file aside): use the new one."""
        if _inode(self.path) == self._inode:
            return
        fresh = Registry.open(self.root, repair=True, sync=False)
        self._conn.close()
        self._conn, self._inode = fresh._conn, fresh._inode
        self.notices += fresh.notices

    @contextlib.contextmanager
    def _write(self):
        self._conn.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self._conn.execute("ROLLBACK")
            raise
        self._conn.execute("COMMIT")

    def _rel(self, folder: Path) -> str:
        try:
            return folder.relative_to(self.root).as_posix()
        except ValueError:
            raise CatalogError(f"{folder}: not a session folder of {self.root}") from None

    def _folders(self) -> dict[str, Path]:
        out: dict[str, Path] = {}
        for base, prefix in ((self.root, ""), (self.root / TRASH_DIR, f"{TRASH_DIR}/")):
            try:
                entries = list(os.scandir(base))
            except (FileNotFoundError, NotADirectoryError):
                continue
            for e in entries:
                if e.name.startswith(".") or (not prefix and e.name == TRASH_DIR):
                    continue
                if e.is_dir():
                    out[prefix + e.name] = Path(e.path)
        return out

    def _sync_folder(self, rel: str, folder: Path, row, report: SyncReport) -> None:
        sigs = (_sig(folder / "session.json"), _sig(folder / "frames.csv"),
                _sig(folder / LOG_NAME))
        if row is not None and row["state"] != "recording" and \
                (row["json_sig"], row["frames_sig"], row["meas_sig"]) == sigs:
            return
        if row is None and not is_session_folder(folder):
            return  # not a session (yet): a folder someone made, a writer not started
        info, meta = read_folder(folder)
        if info is None:
            return
        if row is not None and row["state"] == "recording" and info.state == "recording" and \
                (row["json_sig"], row["frames_sig"], row["meas_sig"]) == sigs:
            return  # still recording, nothing new
        uid = info.session_id or folder.name
        kind = str(meta.get("kind") or "scan")
        problems = [info.problem] if info.problem else []
        started_ts = sort_time(info)
        ended_at = str(meta.get("ended_at") or "")
        if row is None:
            moved = self._moved_from(uid, rel)
            if moved is not None:
                row = moved
                report.moved += 1
                self._note(report, "session-moved", OUTSIDE, session=moved["path"], to=rel,
                           session_id=info.session_id)  # by hand (trash() moves its row)
            else:
                report.added += 1
        else:
            report.updated += 1
            if row["state"] == "missing":
                self._note(report, "session-returned", OUTSIDE, session=rel,
                           session_id=info.session_id)
        if row is None or row["meas_sig"] != sigs[2]:
            offset, line = (row["meas_offset"], row["meas_line"]) if row is not None else (0, 1)
            offset, line, n_meas, meas_problems = self._sync_measurements(
                rel, folder, uid, offset, line, report)
        else:  # the log as it was: its place, count and problems stay
            offset, line, n_meas = row["meas_offset"], row["meas_line"], row["n_measurements"]
            meas_problems = json.loads(row["meas_problems"])
        values = {"path": rel, "name": folder.name, "uid": uid, "session_id": info.session_id,
                  "kind": kind, "subject": info.subject, "operator": info.operator,
                  "started_at": info.started_at, "started_ts": started_ts,
                  "ended_at": ended_at, "state": info.state, "reason": info.reason,
                  "phantom": info.phantom, "n_frames": info.n_frames,
                  "n_measurements": n_meas, "problems": json.dumps(problems),
                  "meas_problems": json.dumps(meas_problems),
                  "trashed": int(rel.startswith(f"{TRASH_DIR}/")), "json_sig": sigs[0],
                  "frames_sig": sigs[1], "meas_sig": sigs[2], "meas_offset": offset,
                  "meas_line": line, "synced_at": _now()}
        cols = ", ".join(_SESSION_COLUMNS)
        marks = ", ".join(f":{c}" for c in _SESSION_COLUMNS)
        self._conn.execute(f"INSERT OR REPLACE INTO sessions ({cols}) VALUES ({marks})", values)
        when = info.started_at or ended_at
        for who, table in ((info.subject, "subjects"), (info.operator, "operators")):
            if who:
                key = "pseudonym" if table == "subjects" else "name"
                self._seen(table, key, who, when)
        target = folder.name
        details = {"subject": info.subject, "kind": kind, "phantom": info.phantom}
        if info.started_at:
            report.audit_rows += self._audit(
                f"start:{uid}", info.started_at, info.operator, f"{kind}-started", target, uid,
                details, f"{rel}/session.json")
        if info.state in FINAL_STATES and ended_at:
            report.audit_rows += self._audit(
                f"end:{uid}", ended_at, info.operator, f"{kind}-recorded", target, uid,
                {**details, "outcome": info.state, "reason": info.reason,
                 "frames": info.n_frames}, f"{rel}/session.json")
        elif info.state == "interrupted":
            last = max((p.stat().st_mtime for p in (folder / "telemetry.csv",
                                                    folder / "session.json") if p.exists()),
                       default=None)
            at = "" if last is None else _dt.datetime.fromtimestamp(last).astimezone() \
                .isoformat(timespec="seconds")
            report.audit_rows += self._audit(
                f"interrupted:{uid}", at, info.operator, f"{kind}-interrupted", target, uid,
                {**details, "reason": info.reason, "frames": info.n_frames},
                f"{rel}/session.json")

    def _moved_from(self, uid: str, rel: str):
        """A catalogued session of the same uid whose folder has gone: this is it, moved (to
        the trash or back, by us or by hand). Its row is taken over (its log's place too)."""
        for r in self._conn.execute("SELECT * FROM sessions WHERE uid = ? AND path != ?",
                                    (uid, rel)).fetchall():
            if not (self.root / r["path"]).is_dir():
                self._conn.execute("DELETE FROM sessions WHERE path = ?", (r["path"],))
                self._conn.execute("UPDATE measurements SET session_path = ? WHERE "
                                   "session_path = ?", (rel, r["path"]))
                return r
        return None

    def _sync_measurements(self, rel: str, folder: Path, uid: str, offset: int, line: int,
                           report: SyncReport) -> tuple[int, int, int, list[str]]:
        """The measurement log's new events into the audit, and the summary recomputed."""
        path = folder / LOG_NAME
        try:
            size = path.stat().st_size
        except OSError:
            size = 0
        if size < offset:  # replaced by a shorter file: audit it again from the start
            offset, line = 0, 1
        lines, offset, line = _read_lines(path, offset, line)
        for n, raw in lines:
            if not raw.strip():
                continue
            try:
                ev = json.loads(raw.decode("utf-8"))
                if not isinstance(ev, dict) or "event" not in ev:
                    raise ValueError
            except (ValueError, UnicodeDecodeError):
                continue  # read_measurements names it in the problems
            action, details = _measurement_action(ev)
            report.audit_rows += self._audit(
                f"m:{uid}:{n}:{_digest(raw)}", str(ev.get("at") or ""),
                str(ev.get("operator") or ""), action, folder.name, uid, details,
                f"{rel}/{LOG_NAME}")
        ms, problems = read_measurements(folder)
        self._conn.execute("DELETE FROM measurements WHERE session_path = ?", (rel,))
        groups: dict[tuple[str, str, str], list] = {}
        for m in ms:
            groups.setdefault((m.operator, m.site, m.label), []).append(m)
        for (op, site, label), group in groups.items():
            t = [m.thickness_mm for m in group]
            self._conn.execute(
                "INSERT INTO measurements VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (rel, op, site, label, len(group), len({m.frame_index for m in group}),
                 sum(t) / len(t), min(t), max(t), max(m.modified_at for m in group)))
            self._seen("operators", "name", op, max(m.modified_at for m in group))
        return offset, line, len(ms), problems

    def _sync_gone(self, known: dict, found: dict, report: SyncReport) -> None:
        for rel, r in known.items():
            if rel in found or r["state"] == "missing":
                continue
            if (self.root / rel).is_dir():
                continue  # not a session folder any more, but there: left as it was
            if not self._conn.execute("SELECT 1 FROM sessions WHERE path = ?",
                                      (rel,)).fetchone():
                continue  # taken over by its moved folder meanwhile
            report.missing += 1
            summary = {"session": rel, "session_id": r["session_id"], "subject": r["subject"],
                       "scanned_by": r["operator"], "started_at": r["started_at"],
                       "state": r["state"], "frames": r["n_frames"]}
            self._note(report, "session-missing", OUTSIDE, **summary)
            self._conn.execute("UPDATE sessions SET state = 'missing', reason = ?, "
                               "json_sig = NULL, synced_at = ? WHERE path = ?",
                               (f"the folder {rel} has gone (deleted or moved outside sarco)",
                                _now(), rel))

    def _note(self, report: SyncReport, event: str, operator: str, **fields) -> None:
        """Something a sync found (a folder gone, moved, back): into the journal."""
        try:
            _journal(self.root, event, operator, **fields)
        except OSError as exc:
            report.problems.append(f"{self.root / JOURNAL_NAME}: cannot write "
                                   f"({exc.strerror or exc})")

    def _sync_journal(self, report: SyncReport) -> None:
        offset = int(self._state("journal_offset", "0"))
        line = int(self._state("journal_line", "1"))
        path = self.root / JOURNAL_NAME
        try:
            if path.stat().st_size < offset:
                offset, line = 0, 1
        except OSError:
            return
        lines, offset, line = _read_lines(path, offset, line)
        bad = json.loads(self._state("journal_problems", "[]"))
        for n, raw in lines:
            if not raw.strip():
                continue
            try:
                ev = json.loads(raw.decode("utf-8"))
                kind, eid = str(ev["event"]), str(ev["id"])
            except (ValueError, UnicodeDecodeError, KeyError, TypeError):
                bad.append(f"{path} line {n}: damaged; skipped")
                continue
            report.audit_rows += self._journal_event(kind, eid, ev)
        self._set_state("journal_offset", str(offset))
        self._set_state("journal_line", str(line))
        self._set_state("journal_problems", json.dumps(bad[-100:]))

    def _journal_event(self, kind: str, eid: str, ev: dict) -> int:
        who = str(ev.get("operator") or ev.get("account") or "")
        at = str(ev.get("at") or "")
        skip = {"id", "event", "at", "operator"}
        details = {k: v for k, v in ev.items() if k not in skip}
        session = str(ev.get("session") or "")
        uid = str(ev.get("session_id") or "") or Path(session).name
        target = Path(session).name if session else \
            ("catalog" if kind.startswith("catalog") else str(ev.get("pseudonym") or ""))
        if kind == "export":
            self._conn.execute(
                "INSERT OR IGNORE INTO exports VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (eid, at, parse_time(at), who, str(ev.get("kind") or ""), uid,
                 Path(session).name, str(ev.get("destination") or ""),
                 str(ev.get("outcome") or ""), json.dumps(ev.get("details") or {})))
            if who:
                self._seen("operators", "name", who, at)
        elif (kind in ("delete", "restore") or kind.startswith("hospital-id")) and who:
            self._seen("operators", "name", who, at)
        elif kind == "session-missing":  # the folder is gone: its row stays (state missing)
            self._missing_row(ev, uid)
        return self._audit(f"j:{eid}", at, who, kind, target, uid if session else "", details,
                           JOURNAL_NAME)

    def _missing_row(self, ev: dict, uid: str) -> None:
        """A rebuilt catalog still lists a session whose folder disappeared (from the
        journal's note of it), unless its folder is back."""
        rel = str(ev.get("session") or "")
        if not rel or self._conn.execute("SELECT 1 FROM sessions WHERE uid = ? OR path = ?",
                                         (uid, rel)).fetchone():
            return
        started = str(ev.get("started_at") or "")
        self._conn.execute(
            "INSERT INTO sessions (path, name, uid, session_id, subject, operator, started_at, "
            "started_ts, state, reason, n_frames, trashed, synced_at) VALUES "
            "(?, ?, ?, ?, ?, ?, ?, ?, 'missing', ?, ?, ?, ?)",
            (rel, Path(rel).name, uid, str(ev.get("session_id") or ""),
             str(ev.get("subject") or ""), str(ev.get("scanned_by") or ""), started,
             parse_time(started) or 0.0,
             f"the folder {rel} has gone (deleted or moved outside sarco)",
             int(ev.get("frames") or 0), int(rel.startswith(f"{TRASH_DIR}/")), _now()))

    def _sync_identities(self) -> None:
        path = self.root / IDENTITIES_NAME
        sig = _sig(path)
        if sig == self._state("identities_sig", None):
            return
        current: dict[str, tuple[str, str, str]] = {}
        lines, _, _ = _read_lines(path, 0, 1)
        bad = []
        for n, raw in lines:
            if not raw.strip():
                continue
            try:
                ev = json.loads(raw.decode("utf-8"))
                pseudonym, hid = str(ev["pseudonym"]), ev["hospital_id"]
            except (ValueError, UnicodeDecodeError, KeyError, TypeError):
                bad.append(f"{path} line {n}: damaged; skipped")
                continue
            if hid is None:
                current.pop(pseudonym, None)
            else:
                current[pseudonym] = (str(hid), str(ev.get("at") or ""),
                                      str(ev.get("operator") or ""))
        self._conn.execute("DELETE FROM subject_identity")
        self._conn.executemany("INSERT INTO subject_identity VALUES (?, ?, ?, ?)",
                               [(p, *v) for p, v in current.items()])
        self._set_state("identities_sig", sig or "")
        self._set_state("identities_problems", json.dumps(bad))

    # --- rows -------------------------------------------------------------------------------
    def _audit(self, key: str, at: str, who: str, action: str, target: str, session: str,
               details: dict, source: str) -> int:
        cur = self._conn.execute(
            "INSERT OR IGNORE INTO audit (key, at, at_ts, who, action, target, session, "
            "details, source) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (key, at, parse_time(at), who, action, target, session,
             json.dumps(details, ensure_ascii=False, default=str), source))
        return cur.rowcount

    def _seen(self, table: str, key: str, value: str, at: str) -> None:
        self._conn.execute(
            f"INSERT INTO {table} ({key}, first_seen_at, last_seen_at) VALUES (?, ?, ?) "
            f"ON CONFLICT ({key}) DO UPDATE SET "
            "first_seen_at = CASE WHEN excluded.first_seen_at != '' AND (first_seen_at = '' "
            "OR excluded.first_seen_at < first_seen_at) THEN excluded.first_seen_at "
            "ELSE first_seen_at END, "
            "last_seen_at = CASE WHEN excluded.last_seen_at > last_seen_at "
            "THEN excluded.last_seen_at ELSE last_seen_at END", (value, at or "", at or ""))

    def _state(self, key: str, default):
        row = self._conn.execute("SELECT value FROM state WHERE key = ?", (key,)).fetchone()
        return default if row is None else row[0]

    def _set_state(self, key: str, value: str) -> None:
        self._conn.execute("INSERT OR REPLACE INTO state VALUES (?, ?)", (key, value))

    # --- queries ----------------------------------------------------------------------------
    def sessions(self, *, subject: str = "", operator: str | None = None,
                 state: str | None = None, since: _dt.date | None = None,
                 until: _dt.date | None = None, trashed: bool = False,
                 limit: int | None = None) -> list[CatalogEntry]:
        """Catalogued sessions, newest first: those whose subject contains ``subject`` (any
        case), by ``operator``, in ``state``, started from the day ``since`` to the day
        ``until`` (local dates, both included); in the trash instead (``trashed``)."""
        where, args = ["trashed = ?"], [int(trashed)]
        if subject:
            escaped = subject.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
            where.append("subject LIKE ? ESCAPE '\\'")
            args.append(f"%{escaped}%")
        if operator is not None:
            where.append("operator = ?")
            args.append(operator)
        if state is not None:
            where.append("state = ?")
            args.append(state)
        if since is not None:
            where.append("started_ts >= ?")
            args.append(_day_start(since))
        if until is not None:
            where.append("started_ts < ?")
            args.append(_day_start(until + _dt.timedelta(days=1)))
        sql = f"SELECT * FROM sessions WHERE {' AND '.join(where)} " \
              "ORDER BY started_ts DESC, name DESC"
        if limit is not None:
            sql += f" LIMIT {int(limit)}"
        try:
            rows = self._conn.execute(sql, args).fetchall()
        except sqlite3.DatabaseError as exc:
            raise CatalogError(f"{self.path}: {_one_line(exc)}") from None
        return [self._entry(r) for r in rows]

    def _entry(self, r) -> CatalogEntry:
        return CatalogEntry(folder=self.root / r["path"], path=r["path"],
                            session_id=r["session_id"], kind=r["kind"],
                            started_at=r["started_at"], ended_at=r["ended_at"],
                            subject=r["subject"], operator=r["operator"], state=r["state"],
                            reason=r["reason"], n_frames=r["n_frames"],
                            n_measurements=r["n_measurements"], phantom=r["phantom"],
                            problems=tuple(json.loads(r["problems"]) +
                                           json.loads(r["meas_problems"])),
                            trashed=bool(r["trashed"]))

    def entry(self, folder: str | Path) -> CatalogEntry | None:
        row = self._conn.execute("SELECT * FROM sessions WHERE path = ?",
                                 (self._rel(Path(folder).absolute()),)).fetchone()
        return None if row is None else self._entry(row)

    def subjects(self) -> list[str]:
        return [r[0] for r in self._conn.execute("SELECT pseudonym FROM subjects ORDER BY 1")]

    def operators(self) -> list[str]:
        """Everyone who scanned, measured, exported or deleted (as the catalog has seen)."""
        return [r[0] for r in self._conn.execute("SELECT name FROM operators ORDER BY 1")]

    def session_operators(self) -> list[str]:
        """The operators of catalogued sessions (the browser's operator filter)."""
        return [r[0] for r in self._conn.execute(
            "SELECT DISTINCT operator FROM sessions WHERE operator != '' ORDER BY 1")]

    def hospital_id(self, pseudonym: str) -> str | None:
        row = self._conn.execute("SELECT hospital_id FROM subject_identity WHERE pseudonym = ?",
                                 (pseudonym,)).fetchone()
        return None if row is None else row[0]

    def audit(self, *, session: str | None = None, who: str | None = None,
              action: str | None = None, since: float | None = None) -> list[AuditEntry]:
        """The audit trail, oldest first. ``session``: a folder's name or a session id;
        ``action``: exact, or a prefix ending in ``-`` (``measure-``)."""
        where, args = [], []
        if session:
            where.append("(target = ? OR session = ?)")
            args += [session, session]
        if who is not None:
            where.append("who = ?")
            args.append(who)
        if action:
            if action.endswith("-"):
                where.append("action LIKE ?")
                args.append(action + "%")
            else:
                where.append("action = ?")
                args.append(action)
        if since is not None:
            where.append("at_ts >= ?")
            args.append(since)
        sql = "SELECT at, who, action, target, session, details, source FROM audit" + \
              (f" WHERE {' AND '.join(where)}" if where else "") + \
              " ORDER BY at_ts IS NULL, at_ts, seq"
        return [AuditEntry(at, w, a, t, s, json.loads(d), src)
                for at, w, a, t, s, d, src in self._conn.execute(sql, args)]

    def exports(self, session: str | None = None) -> list[dict]:
        sql = "SELECT * FROM exports" + (" WHERE session = ? OR session_name = ?"
                                         if session else "") + " ORDER BY at_ts, at"
        rows = self._conn.execute(sql, (session, session) if session else ())
        return [{**dict(r), "details": json.loads(r["details"])} for r in rows]

    def measurement_summary(self, folder: str | Path) -> list[dict]:
        rel = self._rel(Path(folder).absolute())
        return [dict(r) for r in self._conn.execute(
            "SELECT operator, site, label, n, n_frames, mean_mm, min_mm, max_mm, last_at "
            "FROM measurements WHERE session_path = ? ORDER BY site, label, operator", (rel,))]

    def problems(self) -> list[str]:
        """One line per problem the files have (sessions that cannot be read, damaged lines of
        measurement logs, the journal or the identities file, folders that have gone)."""
        out = []
        for path, state, reason, probs, more in self._conn.execute(
                "SELECT path, state, reason, problems, meas_problems FROM sessions "
                "ORDER BY path"):
            out += json.loads(probs) + json.loads(more)
            if state == "missing":
                out.append(f"{self.root / path}: {reason}")
        out += json.loads(self._state("journal_problems", "[]"))
        out += json.loads(self._state("identities_problems", "[]"))
        return out

    def counts(self) -> dict[str, int]:
        q = self._conn.execute
        return {"sessions": q("SELECT count(*) FROM sessions WHERE trashed = 0").fetchone()[0],
                "trashed": q("SELECT count(*) FROM sessions WHERE trashed = 1").fetchone()[0],
                "missing": q("SELECT count(*) FROM sessions WHERE state = 'missing'")
                .fetchone()[0],
                "subjects": q("SELECT count(*) FROM subjects").fetchone()[0],
                "operators": q("SELECT count(*) FROM operators").fetchone()[0],
                "measurements": q("SELECT coalesce(sum(n), 0) FROM measurements")
                .fetchone()[0],
                "exports": q("SELECT count(*) FROM exports").fetchone()[0],
                "audit": q("SELECT count(*) FROM audit").fetchone()[0]}

    # --- actions ----------------------------------------------------------------------------
    def trash(self, folder: str | Path, operator: str, reason: str = "") -> Path:
        """Move a session folder into ``<root>/trash`` (kept whole: :meth:`restore` brings
        it back), recorded in the journal as deleted by ``operator``. Returns where it went.

        Raises
        ------
        CatalogError
            No operator named, the folder is not a session of this root (or already in the
            trash), it is being recorded, or it cannot be moved.
        """
        operator = str(operator).strip()
        folder = Path(folder).absolute()
        if not operator:
            raise CatalogError(f"{folder.name}: who deletes it? an operator name is needed")
        if folder.parent != self.root:
            raise CatalogError(f"{folder}: not a session folder of {self.root}")
        self._movable(folder)
        (self.root / TRASH_DIR).mkdir(exist_ok=True)
        dest = _free_name(self.root / TRASH_DIR / folder.name)
        return self._move(folder, dest, "delete", operator, reason)

    def restore(self, folder: str | Path, operator: str) -> Path:
        """Bring a session back from the trash (recorded as restored by ``operator``)."""
        operator = str(operator).strip()
        folder = Path(folder).absolute()
        if not operator:
            raise CatalogError(f"{folder.name}: who restores it? an operator name is needed")
        if folder.parent != self.root / TRASH_DIR:
            raise CatalogError(f"{folder}: not in the trash of {self.root}")
        self._movable(folder)
        dest = self.root / _TRASH_SUFFIX.sub("", folder.name)  # its name before the trash
        if dest.exists():
            raise CatalogError(f"{folder.name}: a folder of that name is already in "
                               f"{self.root}; rename one of them first")
        return self._move(folder, dest, "restore", operator, "")

    def _movable(self, folder: Path) -> None:
        if not folder.is_dir() or not is_session_folder(folder):
            raise CatalogError(f"{folder}: not a session folder")
        if is_recording(folder):
            raise CatalogError(f"{folder.name}: a scan is recording this session now; it "
                               "can be deleted once it has ended")

    def _move(self, folder: Path, dest: Path, event: str, operator: str, reason: str) -> Path:
        row = self.entry(folder)
        info = read_folder(folder)[0]
        try:
            os.rename(folder, dest)
        except OSError as exc:
            raise CatalogError(f"{folder}: cannot move it to {dest} "
                               f"({exc.strerror or exc})") from None
        try:
            _journal(self.root, event, operator, session=self._rel(folder),
                     to=self._rel(dest), session_id=info.session_id if info else "",
                     subject=info.subject if info else "",
                     started_at=info.started_at if info else "", reason=reason)
        except OSError as exc:  # unrecorded: put it back, say why
            with contextlib.suppress(OSError):
                os.rename(dest, folder)
            raise CatalogError(f"{self.root / JOURNAL_NAME}: cannot record the {event} "
                               f"({exc.strerror or exc}); {folder.name} left where it was") \
                from None
        fsync_dir(folder.parent)
        fsync_dir(dest.parent)
        if row is not None:  # the row follows the folder (its place in the log too)
            old_rel, new_rel = self._rel(folder), self._rel(dest)
            with self._write():
                self._conn.execute("UPDATE sessions SET path = ?, name = ?, trashed = ? "
                                   "WHERE path = ?", (new_rel, dest.name,
                                                      int(new_rel.startswith(f"{TRASH_DIR}/")),
                                                      old_rel))
                self._conn.execute("UPDATE measurements SET session_path = ? WHERE "
                                   "session_path = ?", (new_rel, old_rel))
        self.sync()
        return dest

    def set_hospital_id(self, pseudonym: str, hospital_id: str | None, operator: str) -> None:
        """Link a subject's pseudonym to a hospital ID (None: remove the link). Kept in
        ``identities.jsonl``, never in a session folder; the journal records who did it, not
        the ID."""
        pseudonym, operator = str(pseudonym).strip(), str(operator).strip()
        if not pseudonym:
            raise CatalogError("a pseudonym is needed")
        if not operator:
            raise CatalogError(f"{pseudonym}: who links the hospital ID? an operator name is "
                               "needed")
        hid = None if hospital_id is None else str(hospital_id).strip() or None
        try:
            _append_line(self.root / IDENTITIES_NAME, {"pseudonym": pseudonym,
                                                        "hospital_id": hid, "at": _now(),
                                                        "operator": operator})
            _journal(self.root, "hospital-id-set" if hid else "hospital-id-removed", operator,
                     pseudonym=pseudonym)
        except OSError as exc:
            raise CatalogError(f"{self.root}: cannot record the hospital ID "
                               f"({exc.strerror or exc})") from None
        self.sync([])


def _inode(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


_TRASH_SUFFIX = re.compile(r"~\d+$")  # NAME~2: the trash had a NAME already


def _free_name(dest: Path) -> Path:
    if not dest.exists():
        return dest
    k = 2
    while dest.with_name(f"{dest.name}~{k}").exists():
        k += 1
    return dest.with_name(f"{dest.name}~{k}")


def _day_start(day: _dt.date) -> float:
    return _dt.datetime(day.year, day.month, day.day).timestamp()  # local midnight


def _measurement_action(ev: dict) -> tuple[str, dict]:
    """The audit's action and details of one event of a measurement book."""
    kind = str(ev["event"])
    details: dict = {"cause": ev.get("cause")}
    m = ev.get("measurement")
    if isinstance(m, dict):
        t = m.get("thickness_mm")
        details.update(id=m.get("id"), site=m.get("site"), label=m.get("label") or None,
                       frame_index=m.get("frame_index"),
                       thickness_mm=round(t, 4) if isinstance(t, int | float) else t,
                       placed_by=m.get("operator"))
    if kind == "review":
        verdict = ev.get("verdict")
        details.update(of=ev.get("of"), accepted_as=ev.get("accepted_as"))
        return (f"measure-{verdict}" if verdict else "measure-review-withdrawn"), details
    if kind == "corner":
        details.update(frame_index=ev.get("frame_index"), cleared=ev.get("corner") is None)
        return "measure-corner", details
    # add, move, delete, and whatever a later version writes: its plain fields
    for k, v in ev.items():
        if k not in ("event", "at", "operator", "measurement") and k not in details and \
                isinstance(v, str | int | float | bool | type(None)):
            details[k] = v
    return f"measure-{kind}", details


# --- the database file ------------------------------------------------------------------
def _connect(path: Path) -> sqlite3.Connection:
    conn = sqlite3.connect(path, timeout=BUSY_TIMEOUT_MS / 1000, isolation_level=None)
    conn.row_factory = sqlite3.Row
    conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
    return conn


class _Damaged(Exception):
    """The catalog file is not a sound database of ours (the message says what is wrong)."""


_DAMAGE_CODES = (11, 26)  # SQLITE_CORRUPT, SQLITE_NOTADB


def _is_damage(exc: sqlite3.Error) -> bool:
    code = getattr(exc, "sqlite_errorcode", None)
    return code is not None and code & 0xFF in _DAMAGE_CODES


def _check(conn: sqlite3.Connection, pragma: str) -> None:
    """Raises :class:`_Damaged` unless the file is a sound SQLite database."""
    try:
        rows = [r[0] for r in conn.execute(f"PRAGMA {pragma}")]
    except sqlite3.DatabaseError as exc:
        if _is_damage(exc):
            raise _Damaged(_one_line(exc)) from None
        raise
    if rows != ["ok"]:
        first = " ".join(str(rows[0]).replace("*** in database main ***", "").split())
        raise _Damaged(f"{pragma}: {first}" + (f" (+{len(rows) - 1} more)"
                                               if len(rows) > 1 else ""))


def _wal(conn: sqlite3.Connection) -> None:
    """WAL, once the file is known to be ours (a foreign file is moved aside untouched)."""
    mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
    if str(mode).lower() != "wal":
        log.warning("catalog: journal mode %s, not WAL (the file system may not allow it)",
                    mode)
    conn.execute("PRAGMA synchronous = NORMAL")  # an index of fsynced files: WAL's default


def _migrate(conn: sqlite3.Connection, path: Path) -> None:
    """Apply the migrations the file does not have yet, each in its own transaction."""
    while True:
        conn.execute("BEGIN IMMEDIATE")
        try:
            tables = {r[0] for r in conn.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
            if "schema_version" not in tables:
                if tables - {"sqlite_sequence"}:
                    raise _Damaged("not a sarco catalog (no schema_version table)")
                conn.execute("CREATE TABLE schema_version (version INTEGER PRIMARY KEY, "
                             "applied_at TEXT NOT NULL, what TEXT NOT NULL)")
            have = conn.execute("SELECT coalesce(max(version), 0) FROM schema_version") \
                .fetchone()[0]
            if have > SCHEMA_VERSION:
                raise CatalogError(f"{path}: the catalog is of version {have}, newer than this "
                                   f"sarco knows ({SCHEMA_VERSION}); use the newer sarco")
            todo = [m for m in MIGRATIONS if m[0] > have]
            if not todo:
                conn.execute("COMMIT")
                return
            version, what, sql = todo[0]
            for statement in _statements(sql):
                conn.execute(statement)
            conn.execute("INSERT INTO schema_version VALUES (?, ?, ?)", (version, _now(), what))
            conn.execute("COMMIT")
            log.info("catalog %s: migrated to version %d (%s)", path, version, what)
        except sqlite3.DatabaseError as exc:
            with contextlib.suppress(sqlite3.Error):
                conn.execute("ROLLBACK")
            if _is_damage(exc):
                raise _Damaged(_one_line(exc)) from None
            raise
        except BaseException:
            with contextlib.suppress(sqlite3.Error):
                conn.execute("ROLLBACK")
            raise


def _statements(sql: str) -> list[str]:
    """The statements of a migration script (a trigger's body keeps its semicolons)."""
    out, buf = [], ""
    for chunk in sql.split(";"):
        buf += chunk + ";"
        if sqlite3.complete_statement(buf):
            if buf.strip(" \n;"):
                out.append(buf.strip())
            buf = ""
    return out


def _move_aside(path: Path, why: str) -> Path:
    """Rename the catalog and its -wal, -shm (those there) to ``catalog.sqlite.<why>-<stamp>``
    (+ -wal, -shm): kept, never deleted."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    kept = _free_name(path.with_name(f"{path.name}.{why}-{stamp}"))
    try:
        if path.exists():
            os.rename(path, kept)
        for ext in ("-wal", "-shm"):
            side = path.with_name(path.name + ext)
            if side.exists():
                os.rename(side, kept.with_name(kept.name + ext))
    except OSError as exc:
        raise CatalogError(f"{path}: the catalog is damaged and cannot be moved aside "
                           f"({exc.strerror or exc})") from None
    return kept


def _journal_mentions_catalog(root: Path) -> bool:
    try:
        with open(root / JOURNAL_NAME, "rb") as f:
            return any(b'"catalog-' in ln for ln in f)
    except OSError:
        return False


# --- what other modules call ------------------------------------------------------------
def hospital_id_of(pseudonym: str, root: str | Path) -> str | None:
    """The hospital ID linked to ``pseudonym`` in the sessions folder ``root``
    (``identities.jsonl``: the last line for it wins; an unlinked one is None), read without
    opening the catalog — what an export needs, and only when it is not de-identified."""
    path = Path(root) / IDENTITIES_NAME
    if not path.is_file():
        return None
    found: str | None = None
    lines, _, _ = _read_lines(path, 0, 1)
    for _n, raw in lines:
        try:
            ev = json.loads(raw.decode("utf-8"))
            if str(ev["pseudonym"]) == pseudonym:
                found = None if ev["hospital_id"] is None else str(ev["hospital_id"])
        except (ValueError, UnicodeDecodeError, KeyError, TypeError):
            continue
    return found


def record_export(session: str | Path, *, kind: str, destination: str | Path, operator: str,
                  outcome: str = "done", details: dict | None = None) -> dict:
    """Record that ``session`` (a session folder) was exported: what (``kind``, e.g.
    ``"slicer"``, ``"dicom"``, ``"pacs"``, ``"csv"``), where to, by whom, how it ended
    (``outcome``: done, failed or cancelled) and anything else (``details``, JSON-able; leave
    out identifying data). Written to the root's journal (the catalog, if there is one, picks it
    up at once). Returns the journal event.

    Raises
    ------
    CatalogError
        A bad argument, or the journal cannot be written (the export itself is not undone).
    """
    folder = Path(session).absolute()
    kind, operator = str(kind).strip(), str(operator).strip()
    if not kind:
        raise CatalogError(f"{folder.name}: an export needs its kind (slicer, dicom, ...)")
    if outcome not in EXPORT_OUTCOMES:
        raise CatalogError(f"{folder.name}: export outcome {outcome!r} is not one of "
                           f"{', '.join(EXPORT_OUTCOMES)}")
    try:
        json.dumps(details or {})
    except (TypeError, ValueError) as exc:
        raise CatalogError(f"{folder.name}: export details are not JSON ({exc})") from None
    if not folder.is_dir():
        raise CatalogError(f"{folder}: not a session folder")
    root = root_of(folder)
    info = read_folder(folder)[0]
    try:
        ev = _journal(root, "export", operator, session=folder.relative_to(root).as_posix(),
                      session_id=info.session_id if info else "", kind=kind,
                      destination=str(destination), outcome=outcome, details=details or {})
    except OSError as exc:
        raise CatalogError(f"{root / JOURNAL_NAME}: cannot record the export of "
                           f"{folder.name} ({exc.strerror or exc})") from None
    _update_if_catalogued(root, [])
    return ev


def session_closed(folder: str | Path) -> None:
    """The runner's call once a session's writer has closed: the catalog of its root, if it
    has one, takes the session in now (its scan in the audit). Never raises: the catalog
    reads the folder at its next sync anyway."""
    folder = Path(folder).absolute()
    _update_if_catalogued(root_of(folder), [folder])


def _update_if_catalogued(root: Path, folders: list[Path]) -> None:
    if not (root / DB_NAME).exists():
        return
    try:
        with Registry.open(root, create=False, repair=False, sync=False) as reg:
            reg.sync(folders)
    except Exception as exc:  # noqa: BLE001 - never fail a scan or an export for the index
        log.warning("catalog %s not updated now (%s); its next sync will", root / DB_NAME,
                    _one_line(exc))
