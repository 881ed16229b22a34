"""The catalog of a sessions folder (store/registry.py): built from the folders, kept up to date
by sync, rebuilt with nothing lost when deleted or damaged, migrated, and its audit trail of who
scanned, measured, exported and deleted what, when."""

import datetime as dt
import json
import os
import shutil
import sqlite3

import pytest

from sarco_gui import records as R
from sarco_gui.errors import CatalogError
from sarco_gui.store import registry as reg_mod
from sarco_gui.store.catalog import parse_time
from sarco_gui.store.measurements import LOG_NAME, MeasurementBook
from sarco_gui.store.registry import (
    DB_NAME,
    IDENTITIES_NAME,
    JOURNAL_NAME,
    MIGRATIONS,
    SCHEMA_VERSION,
    Registry,
    record_export,
)
from sarco_gui.store.session import SessionWriter
from tests.catalog_sessions import measure, write_scan

A = "20260110-090000_s1_aaaaaa"
B = "20260214-100000_s2_bbbbbb"
C = "20260320-110000_s1_cccccc"
AUTO = "auto (layers 1.0)"


def _scans(root):
    a = write_scan(root, A, subject="s1", operator="op A", started_at="2026-01-10T09:00:00+0100",
                   ended_at="2026-01-10T09:20:00+0100")
    b = write_scan(root, B, subject="s2", operator="op B", state="aborted",
                   started_at="2026-02-14T10:00:00+0100", ended_at="2026-02-14T10:03:00+0100")
    c = write_scan(root, C, subject="s1", operator="op A", started_at="2026-03-20T11:00:00+0100",
                   ended_at="2026-03-20T11:30:00+0100")
    return a, b, c


@pytest.fixture()
def root(tmp_path):
    r = tmp_path / "sessions"
    r.mkdir()
    return r


@pytest.fixture()
def populated(root, tmp_path):
    """Three scans; measurements (an edit, a move, a delete and its undo; an automatic line
    accepted and one rejected); an export; one session moved to the trash; a hospital ID."""
    a, b, c = _scans(root)
    reg = Registry.open(root)
    measure(a, "dr M", 2)
    book = measure(b, "dr N", 1)
    m = book.all()[0]
    book.move(m.id, (4.0, 1.0), (4.0, 9.0))
    book.delete(m.id)
    book.undo()
    auto = MeasurementBook(c, AUTO)
    lines = [auto.add("rectus femoris", k, f"frames/frame_{k:06d}.png", 0.0, (2.0, 1.0),
                      (2.0, 7.0), (0.2, 0.25), confidence=0.8) for k in (1, 2)]
    clinician = MeasurementBook(c, "dr M")
    clinician.accept(lines[0].id)
    clinician.reject(lines[1].id)
    record_export(a, kind="slicer", destination=tmp_path / "out", operator="eng E",
                  details={"files": 3})
    reg.trash(b, "dr T", reason="test scan")
    reg.set_hospital_id("s1", "H-0042", "clerk K")
    reg.sync()
    yield root, reg
    reg.close()


def _snapshot(reg: Registry) -> dict:
    """Everything the catalog says, but its own rebuilds."""
    live, trash = reg.sessions(), reg.sessions(trashed=True)
    return {"sessions": live, "trash": trash,
            "audit": sorted((a.at, a.who, a.action, a.target, a.session,
                             json.dumps(a.details, sort_keys=True))
                            for a in reg.audit() if not a.action.startswith("catalog-")),
            "exports": reg.exports(), "subjects": reg.subjects(),
            "operators": reg.operators(), "hospital_id": reg.hospital_id("s1"),
            "summary": {e.path: reg.measurement_summary(e.folder) for e in live + trash},
            "problems": reg.problems()}


# --- building and syncing ------------------------------------------------------------------
def test_a_new_catalog_lists_the_folders_in_wal_mode_at_the_latest_schema(root):
    a, b, c = _scans(root)
    measure(a, "dr M", 3)
    (root / "notes").mkdir()  # not a session: not listed
    reg = Registry.open(root)
    assert reg.notices == [f"catalog: created {root / DB_NAME} (3 sessions)"]
    got = reg.sessions()
    assert [e.folder for e in got] == [c, b, a]  # newest first
    e = got[2]
    assert (e.subject, e.operator, e.state, e.n_frames, e.n_measurements, e.phantom,
            e.kind) == ("s1", "op A", "done", 3, 3, "bean-curd", "scan")
    assert got[1].state == "aborted" and not any(x.problems for x in got)
    assert reg._conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert [v for v, _ in reg.schema_versions()] == [m[0] for m in MIGRATIONS]
    assert reg.subjects() == ["s1", "s2"] and reg.session_operators() == ["op A", "op B"]
    assert reg.measurement_summary(a) == [
        {"operator": "dr M", "site": "subcutaneous fat", "label": "", "n": 3, "n_frames": 3,
         "mean_mm": pytest.approx(1.2), "min_mm": pytest.approx(1.0),
         "max_mm": pytest.approx(1.4), "last_at": reg.measurement_summary(a)[0]["last_at"]}]
    reg.close()
    again = Registry.open(root)
    assert again.notices == [] and again.sessions() == got


def test_sync_picks_up_a_session_written_outside_the_app_and_only_what_changed(root):
    a, b, c = _scans(root)
    reg = Registry.open(root)
    assert reg.sync().updated == 0  # nothing changed: no folder read again
    d = write_scan(root, "20260401-080000_s3_dddddd", subject="s3", operator="op C")
    book = measure(b, "dr N", 2)
    report = reg.sync()
    assert (report.added, report.updated) == (1, 1)
    assert report.audit_rows == 2 + 2  # d started and recorded; two measurements of b
    assert reg.sessions()[0].folder == d and reg.entry(b).n_measurements == 2
    book.delete(book.all()[0].id)  # the log is read on from where the last sync stopped
    report = reg.sync()
    assert (report.updated, report.audit_rows) == (1, 1)
    assert reg.entry(b).n_measurements == 1
    assert [x.action for x in reg.audit(session=B)][-3:] == ["measure-add", "measure-add",
                                                            "measure-delete"]


def test_filters_by_subject_date_operator_and_state(root):
    _scans(root)
    reg = Registry.open(root)
    names = lambda **kw: [e.folder.name for e in reg.sessions(**kw)]  # noqa: E731
    assert names(subject="S1") == [C, A]  # any case, contains
    assert names(subject="%") == [] and names(subject="s_") == []  # no wildcards
    assert names(operator="op B") == [B]
    assert names(state="aborted") == [B] and names(state="fault") == []
    assert names(since=dt.date(2026, 2, 14)) == [C, B]
    assert names(until=dt.date(2026, 2, 13)) == [A]
    assert names(since=dt.date(2026, 1, 10), until=dt.date(2026, 2, 14), operator="op A") == [A]


# --- deleted, damaged: rebuilt, nothing lost -----------------------------------------------
def test_deleted_catalog_is_rebuilt_with_nothing_lost(populated):
    root, reg = populated
    before = _snapshot(reg)
    assert len(before["trash"]) == 1 and before["hospital_id"] == "H-0042"
    assert len(before["exports"]) == 1
    reg.close()
    for name in (DB_NAME, DB_NAME + "-wal", DB_NAME + "-shm"):
        (root / name).unlink(missing_ok=True)
    again = Registry.open(root)
    assert len(again.notices) == 1
    assert again.notices[0].startswith(f"catalog: {root / DB_NAME} was missing; rebuilt from "
                                       "3 session folders in ")
    assert _snapshot(again) == before
    assert [a.action for a in again.audit(action="catalog-rebuilt")] == ["catalog-rebuilt"]
    again.close()


def test_catalog_deleted_while_in_use_is_rebuilt_and_the_open_one_follows(populated):
    """Deleted under an open catalog: its -wal is left behind, which must never be replayed into
    the new file; the registry still open (the window's) moves over to the rebuilt one."""
    root, reg = populated
    before = _snapshot(reg)
    assert (root / (DB_NAME + "-wal")).exists()
    (root / DB_NAME).unlink()
    other = Registry.open(root)
    assert "was missing; rebuilt" in other.notices[0]
    orphans = [p.name for p in root.iterdir() if ".orphaned-" in p.name]
    assert orphans and all(n.endswith(("-wal", "-shm")) for n in orphans)  # kept aside
    assert _snapshot(other) == before
    write_scan(root, "20260401-000000_s4_dddddd", subject="s4")
    reg.sync()  # the window's registry: now on the new file
    assert [e.subject for e in reg.sessions()][0] == "s4"
    other.sync()
    assert [e.subject for e in other.sessions()][0] == "s4"
    assert other.integrity_check() == [] and reg.integrity_check() == []
    other.close()


@pytest.mark.parametrize("damage", ["header", "middle", "foreign"])
def test_corrupted_catalog_is_moved_aside_and_rebuilt(populated, damage):
    root, reg = populated
    before = _snapshot(reg)
    assert before["exports"] and before["trash"] and before["hospital_id"]
    reg.close()
    path = root / DB_NAME
    if damage == "foreign":  # a sound SQLite file, but not a catalog
        path.unlink()
        with sqlite3.connect(path) as other:
            other.execute("CREATE TABLE photos (name TEXT)")
        other.close()
    else:
        data = bytearray(path.read_bytes())
        at = 0 if damage == "header" else len(data) // 2 // 4096 * 4096
        data[at:at + 4096] = os.urandom(4096)
        path.write_bytes(data)
    damaged = path.read_bytes()
    again = Registry.open(root)
    assert len(again.notices) == 1 and "\n" not in again.notices[0]
    assert again.notices[0].startswith(f"catalog: {path} was damaged (")
    kept = [p for p in root.iterdir() if p.name.startswith(f"{DB_NAME}.damaged-")]
    assert len(kept) == 1 and kept[0].read_bytes() == damaged  # moved aside, never deleted
    assert kept[0].name in again.notices[0]
    assert _snapshot(again) == before
    assert again.integrity_check() == []
    again.close()


def test_a_catalog_in_use_is_never_taken_for_damaged(root, monkeypatch):
    _scans(root)
    Registry.open(root).close()
    monkeypatch.setattr(reg_mod, "BUSY_TIMEOUT_MS", 100)
    other = sqlite3.connect(root / DB_NAME, isolation_level=None)
    other.execute("PRAGMA journal_mode = WAL")
    other.execute("BEGIN EXCLUSIVE")  # another process writing, for longer than we wait
    try:
        with pytest.raises(CatalogError, match="cannot use the catalog .*locked"):
            Registry.open(root)
    finally:
        other.execute("ROLLBACK")
        other.close()
    assert sorted(p.name for p in root.iterdir() if p.name.startswith(DB_NAME)) == [DB_NAME]


# --- migrations ---------------------------------------------------------------------------
def _v1_catalog(root):
    """A catalog as version 1 wrote it: v1's tables, a session row, an audit row."""
    conn = sqlite3.connect(root / DB_NAME, isolation_level=None)
    conn.execute("CREATE TABLE schema_version (version INTEGER PRIMARY KEY, applied_at TEXT "
                 "NOT NULL, what TEXT NOT NULL)")
    for statement in reg_mod._statements(MIGRATIONS[0][2]):
        conn.execute(statement)
    conn.execute("INSERT INTO schema_version VALUES (1, '2025-12-01T00:00:00+00:00', 'v1')")
    a = root / A
    sig = reg_mod._sig
    conn.execute("INSERT INTO sessions (path, name, uid, session_id, subject, operator, "
                 "started_at, started_ts, state, n_frames, json_sig, frames_sig, meas_sig, "
                 "meas_offset, meas_line) VALUES (?, ?, ?, ?, 's1', 'op A', ?, ?, 'done', 3, "
                 "?, ?, ?, 0, 1)",
                 (A, A, A[-12:], A[-12:], "2026-01-10T09:00:00+0100",
                  parse_time("2026-01-10T09:00:00+0100"), sig(a / "session.json"),
                  sig(a / "frames.csv"), sig(a / LOG_NAME)))
    conn.execute("INSERT INTO audit (key, at, who, action, target) VALUES ('legacy:1', "
                 "'2025-12-01T00:00:00+00:00', 'op Z', 'legacy-note', 'catalog')")
    conn.close()


def test_migration_from_schema_1_keeps_its_rows_and_fills_the_new_tables(root, tmp_path):
    a, _, _ = _scans(root)
    measure(a, "dr M", 2)
    record_export(a, kind="csv", destination=tmp_path / "m.csv", operator="eng E")
    _v1_catalog(root)
    reg = Registry.open(root)
    assert reg.notices == []  # migrated, not rebuilt
    assert [v for v, _ in reg.schema_versions()] == [1, 2] and SCHEMA_VERSION == 2
    assert reg.schema_versions()[0][1] == "2025-12-01T00:00:00+00:00"
    legacy = reg.audit(action="legacy-note")
    assert [(x.who, x.target) for x in legacy] == [("op Z", "catalog")]  # kept
    assert reg.entry(a).n_measurements == 2  # v2's column, filled from the log
    assert [r["n"] for r in reg.measurement_summary(a)] == [2]
    assert [(x["kind"], x["operator"]) for x in reg.exports()] == [("csv", "eng E")]
    assert len(reg.sessions()) == 3
    reg.close()


def test_a_newer_schema_is_refused_and_left_alone(root):
    _scans(root)
    Registry.open(root).close()
    with sqlite3.connect(root / DB_NAME) as conn:
        conn.execute("INSERT INTO schema_version VALUES (99, 'later', 'from the future')")
    conn.close()
    with pytest.raises(CatalogError, match="version 99, newer than this sarco knows"):
        Registry.open(root)
    assert not [p for p in root.iterdir() if ".damaged-" in p.name]


# --- the audit trail ----------------------------------------------------------------------
def test_audit_says_who_scanned_measured_exported_deleted_and_when(populated):
    root, reg = populated
    rows = reg.audit()
    assert all(parse_time(r.at) is not None for r in rows)  # every row says when
    times = [parse_time(r.at) for r in rows]
    assert times == sorted(times)  # oldest first

    def who(action, session=None):
        return [r.who for r in reg.audit(action=action, session=session)]

    assert who("scan-started") == ["op A", "op B", "op A"]
    assert [(r.who, r.target, r.details["outcome"]) for r in reg.audit(action="scan-recorded")] \
        == [("op A", A, "done"), ("op B", B, "aborted"), ("op A", C, "done")]
    assert who("measure-add", A) == ["dr M", "dr M"]
    assert [(r.action, r.details["cause"]) for r in reg.audit(action="measure-", session=B)] \
        == [("measure-add", "edit"), ("measure-move", "edit"), ("measure-delete", "edit"),
            ("measure-add", "undo")]
    assert who("measure-add", C) == [AUTO, AUTO, "dr M"]  # the lines, the accepted copy
    assert [(r.who, r.details["of"] is not None) for r in reg.audit(action="measure-accept")] \
        == [("dr M", True)]
    assert who("measure-reject") == ["dr M"]
    (export,) = reg.audit(action="export")
    assert (export.who, export.target, export.details["kind"], export.details["outcome"],
            export.details["details"]) == ("eng E", A, "slicer", "done", {"files": 3})
    (delete,) = reg.audit(action="delete")
    assert (delete.who, delete.target, delete.details["to"], delete.details["reason"]) == \
        ("dr T", B, f"trash/{B}", "test scan")
    assert delete.details["account"]  # the computer's login too
    assert who("hospital-id-set") == ["clerk K"]
    assert "H-0042" not in json.dumps([r.details for r in rows])  # the ID is not in the trail
    assert {"op A", "op B", "dr M", "dr N", "dr T", "eng E", "clerk K"} <= set(reg.operators())


def test_the_audit_trail_is_append_only(populated):
    _, reg = populated
    n = len(reg.audit())
    for sql in ("UPDATE audit SET who = 'someone else'", "DELETE FROM audit"):
        with pytest.raises(sqlite3.IntegrityError, match="append-only"):
            reg._conn.execute(sql)
    assert len(reg.audit()) == n
    reg.sync()
    assert len(reg.audit()) == n  # deriving it again adds nothing


def test_run_scan_puts_the_session_in_the_catalog_as_it_closes(root):
    """The runner's hook: a scan run outside the window (``sarco scan``) is in the catalog,
    with its operator, as soon as its session closes."""
    from sarco_gui.config import Config
    from sarco_gui.devices.factory import open_configured
    from sarco_gui.runner import run_scan
    from tests.conftest import fast_twin

    class AbortAtHoming:  # the operator's Abort, as soon as the axes start homing
        def attach(self, engine):
            engine.subscribe(lambda r: engine.abort() if isinstance(r, R.StateChanged)
                             and r.new == "Homing" else None)

    reg = Registry.open(root)
    cfg = fast_twin(Config())
    devs = open_configured(cfg, speed=None, phantom="bean-curd")
    folder = root / "20260501-120000_hook_eeeeee"
    try:
        run_scan(devs, cfg, folder, subject="hook", operator="op H", injector=AbortAtHoming())
    finally:
        devs.close()
    with Registry.open(root, sync=False) as other:  # no sync: the hook wrote it
        (e,) = other.sessions()
        assert (e.folder, e.subject, e.operator, e.state) == (folder, "hook", "op H", "aborted")
        assert [(r.who, r.action) for r in other.audit(session=folder.name)] == \
            [("op H", "scan-started"), ("op H", "scan-recorded")]
    reg.close()


# --- trash, restore, folders that go ------------------------------------------------------
def test_trash_and_restore_move_the_folder_whole_and_refuse_what_they_must(root, tmp_path):
    a, b, c = _scans(root)
    measure(a, "dr M", 2)
    reg = Registry.open(root)
    files = sorted(p.relative_to(a).as_posix() for p in a.rglob("*"))
    with pytest.raises(CatalogError, match="an operator name is needed"):
        reg.trash(a, "  ")
    with pytest.raises(CatalogError, match="not a session folder of"):
        reg.trash(tmp_path, "dr T")
    live = root / "20260601-000000_live_ffffff"
    w = SessionWriter(live)
    w(R.SessionStarted(0.0, "ffffff", {"subject": "live"}))
    try:
        with pytest.raises(CatalogError, match="recording this session now"):
            reg.trash(live, "dr T")
    finally:
        w(R.SessionClosed(1.0, "done", "scan complete"))
    dest = reg.trash(a, "dr T")
    assert dest == root / "trash" / A and not a.exists()
    assert sorted(p.relative_to(dest).as_posix() for p in dest.rglob("*")) == files
    assert A not in [e.folder.name for e in reg.sessions()]
    (t,) = reg.sessions(trashed=True)
    assert (t.folder, t.n_measurements, t.trashed) == (dest, 2, True)
    write_scan(root, A)  # a new folder of the same name meanwhile
    with pytest.raises(CatalogError, match="already in"):
        reg.restore(dest, "dr R")
    shutil.rmtree(root / A)
    assert reg.restore(dest, "dr R") == a and a.is_dir()
    assert reg.entry(a).n_measurements == 2 and reg.sessions(trashed=True) == []
    assert [(r.action, r.who) for r in reg.audit(session=A)
            if r.action in ("delete", "restore")] == [("delete", "dr T"), ("restore", "dr R")]
    # the measurements were audited once, whatever the folder's moves
    assert len(reg.audit(session=A, action="measure-add")) == 2
    reg.close()


def test_an_unreadable_session_goes_to_the_trash_and_back_too(root):
    """No session id (its session.json is damaged): the row still follows the folder, also
    to ``trash/NAME~2`` when the trash has one of that name already."""
    _scans(root)
    bad = root / "20260105-000000_bad_000000"
    bad.mkdir()
    (bad / "session.json").write_text("{ damaged")
    (root / "trash" / bad.name).mkdir(parents=True)
    (root / "trash" / bad.name / "notes.txt").write_text("someone's")
    reg = Registry.open(root)
    dest = reg.trash(bad, "dr T")
    assert dest == root / "trash" / f"{bad.name}~2"
    assert [e.folder for e in reg.sessions(trashed=True)] == [dest]
    assert reg.sessions(state="missing") == [] and reg.audit(action="session-") == []
    assert reg.restore(dest, "dr R") == bad
    assert [e.state for e in reg.sessions() if e.folder == bad] == ["unreadable"]
    assert reg.sessions(trashed=True) == []
    reg.close()


def test_folders_removed_or_moved_by_hand_are_recorded_and_survive_a_rebuild(root):
    a, b, c = _scans(root)
    measure(c, "dr M", 1)
    reg = Registry.open(root)
    shutil.rmtree(a)
    (root / "trash").mkdir()
    os.rename(c, root / "trash" / C)
    report = reg.sync()
    assert (report.missing, report.moved) == (1, 1)
    (gone,) = reg.sessions(state="missing")
    assert gone.folder == a and "has gone" in gone.reason
    assert [e.folder.name for e in reg.sessions(trashed=True)] == [C]
    assert [(r.action, r.who) for r in reg.audit(action="session-")] == \
        [("session-missing", reg_mod.OUTSIDE), ("session-moved", reg_mod.OUTSIDE)] or \
        [(r.action, r.who) for r in reg.audit(action="session-")] == \
        [("session-moved", reg_mod.OUTSIDE), ("session-missing", reg_mod.OUTSIDE)]
    assert len(reg.audit(session=C, action="measure-add")) == 1
    assert any(f"{a}: the folder {A} has gone" in p for p in reg.problems())
    reg.close()
    (root / DB_NAME).unlink()
    again = Registry.open(root)
    (gone2,) = again.sessions(state="missing")  # the journal remembers it
    assert (gone2.folder, gone2.subject, gone2.operator, gone2.started_at) == \
        (a, "s1", "op A", "2026-01-10T09:00:00+0100")
    again.close()


# --- exports, identities, damaged lines ---------------------------------------------------
def test_record_export_checks_its_arguments_in_one_line(root, tmp_path):
    a, _, _ = _scans(root)
    with pytest.raises(CatalogError, match="outcome 'ok' is not one of done, failed"):
        record_export(a, kind="dicom", destination="pacs://x", operator="eng", outcome="ok")
    with pytest.raises(CatalogError, match="needs its kind"):
        record_export(a, kind=" ", destination="x", operator="eng")
    with pytest.raises(CatalogError, match="not JSON"):
        record_export(a, kind="dicom", destination="x", operator="eng", details={"f": object()})
    with pytest.raises(CatalogError, match="not a session folder"):
        record_export(tmp_path / "nowhere", kind="dicom", destination="x", operator="eng")
    assert not (root / JOURNAL_NAME).exists()  # nothing recorded of what was refused
    ev = record_export(a, kind="dicom", destination="pacs://x", operator="eng", outcome="failed",
                       details={"error": "association rejected"})
    reg = Registry.open(root)  # made after the export: the journal has it
    (row,) = reg.exports()
    assert (row["id"], row["kind"], row["outcome"], row["session_name"], row["details"]) == \
        (ev["id"], "dicom", "failed", A, {"error": "association rejected"})
    reg.close()


def test_the_hospital_id_is_kept_apart_from_the_pseudonym(root):
    a, _, _ = _scans(root)
    reg = Registry.open(root)
    with pytest.raises(CatalogError, match="operator name is needed"):
        reg.set_hospital_id("s1", "H-77", "")
    reg.set_hospital_id("s1", "H-77", "clerk K")
    assert reg.hospital_id("s1") == "H-77" and reg.hospital_id("s2") is None
    assert "H-77" in (root / IDENTITIES_NAME).read_text()
    for p in [root / JOURNAL_NAME, *a.rglob("*")]:  # nowhere else
        assert p.is_dir() or b"H-77" not in p.read_bytes()
    cols = [r[1] for r in reg._conn.execute("PRAGMA table_info(sessions)")]
    assert not [c for c in cols if "hospital" in c]
    reg.close()
    (root / DB_NAME).unlink()
    again = Registry.open(root)
    assert again.hospital_id("s1") == "H-77"
    again.set_hospital_id("s1", None, "clerk K")
    assert again.hospital_id("s1") is None
    again.close()


def test_damaged_lines_are_problems_named_in_one_line_and_the_rest_is_audited(root):
    a, _, _ = _scans(root)
    measure(a, "dr M", 2)
    with open(a / LOG_NAME, "ab") as f:
        f.write(b"{ garbage\n")
    reg = Registry.open(root)
    with open(root / JOURNAL_NAME, "ab") as f:
        f.write(b"\x00\x01 not json\n")
    measure(a, "dr M", 1)
    reg.sync()
    problems = reg.problems()
    assert any(f"{a / LOG_NAME} line 3: damaged" in p for p in problems)
    assert any(f"{root / JOURNAL_NAME} line 2: damaged; skipped" in p for p in problems)
    assert all("\n" not in p for p in problems)
    assert len(reg.audit(session=A, action="measure-add")) == 3
    assert reg.entry(a).n_measurements == 3
    reg.close()


def test_a_missing_root_is_one_line(tmp_path):
    with pytest.raises(CatalogError, match="the sessions folder does not exist"):
        Registry.open(tmp_path / "nowhere")
