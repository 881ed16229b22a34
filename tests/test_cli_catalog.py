"""``sarco catalog check|rebuild|audit|subject``: one line per problem, the catalog rebuilt
when lost, the audit trail printed, a bad root one error line."""

import json

from sarco_gui.cli import main
from sarco_gui.store.registry import DB_NAME, Registry, record_export
from tests.catalog_sessions import measure, write_scan


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def _root(tmp_path):
    root = tmp_path / "sessions"
    root.mkdir()
    a = write_scan(root, "20260110-090000_s1_aaaaaa", subject="s1", operator="op A")
    measure(a, "dr M", 2)
    write_scan(root, "20260111-090000_s2_bbbbbb", subject="s2", operator="op B")
    return root, a


def test_check_builds_the_catalog_and_exits_0_when_all_is_well(tmp_path, capsys):
    root, _ = _root(tmp_path)
    rc, out, err = run(["catalog", "check", "--root", root], capsys)
    assert (rc, err) == (0, "")
    lines = out.splitlines()
    assert lines[0] == f"catalog: created {root / DB_NAME} (2 sessions)"
    assert lines[1].startswith(f"catalog {root / DB_NAME}: 2 sessions (0 in the trash, 0 "
                               "missing), 2 subjects, 3 operators, 2 measurements, 0 exports, ")
    assert lines[1].endswith("; integrity ok") and len(lines) == 2


def test_check_prints_one_line_per_problem_and_exits_1(tmp_path, capsys):
    root, a = _root(tmp_path)
    bad = root / "20260112-090000_s3_cccccc"
    bad.mkdir()
    (bad / "session.json").write_text('{"state": "do')
    with open(a / "measurements.jsonl", "ab") as f:
        f.write(b"not json\n")
    rc, out, _ = run(["catalog", "check", "--root", root, "--json"], capsys)
    assert rc == 1
    d = json.loads(out)
    assert d["integrity"] == ["ok"] and d["counts"]["sessions"] == 3
    assert [v for v, _ in d["schema_versions"]] == [1, 2]
    log_line, meta = d["problems"]  # by folder
    assert log_line.startswith(f"{a / 'measurements.jsonl'} line 3: damaged")
    assert meta.startswith(f"{bad / 'session.json'}: damaged session.json (")
    rc, out, _ = run(["catalog", "check", "--root", root], capsys)
    problems = [ln for ln in out.splitlines() if ln.startswith("problem: ")]
    assert rc == 1 and len(problems) == 2


def test_rebuild_keeps_the_old_file_and_audit_prints_who_did_what(tmp_path, capsys):
    root, a = _root(tmp_path)
    Registry.open(root).close()
    record_export(a, kind="slicer", destination=tmp_path / "out", operator="eng E")
    rc, out, _ = run(["catalog", "rebuild", "--root", root, "--operator", "admin"], capsys)
    assert rc == 0
    assert out.splitlines()[0].startswith(f"catalog: {root / DB_NAME} rebuilt on request "
                                          f"(kept the old one as {DB_NAME}.replaced-")
    assert len([p for p in root.iterdir() if ".replaced-" in p.name]) == 1
    rc, out, _ = run(["catalog", "audit", "--root", root, "--action", "export"], capsys)
    (line,) = out.splitlines()
    assert rc == 0 and "  eng E  export  20260110-090000_s1_aaaaaa  (" in line
    assert "kind=slicer" in line
    rc, out, _ = run(["catalog", "audit", "--root", root, "--session",
                      "20260110-090000_s1_aaaaaa", "--json"], capsys)
    actions = [(r["who"], r["action"]) for r in json.loads(out)["audit"]]
    assert actions == [("op A", "scan-started"), ("op A", "scan-recorded"),
                       ("dr M", "measure-add"), ("dr M", "measure-add"), ("eng E", "export")]
    rc, out, _ = run(["catalog", "audit", "--root", root, "--action", "catalog-rebuilt"],
                     capsys)
    assert "  admin  catalog-rebuilt  catalog" in out


def test_subject_links_a_hospital_id_with_who_did_it(tmp_path, capsys):
    root, _ = _root(tmp_path)
    rc, _, err = run(["catalog", "subject", "s1", "--root", root, "--hospital-id", "H-9"],
                     capsys)
    assert rc == 2 and err == "sarco: error: s1: who links the hospital ID? an operator name " \
                              "is needed\n"
    rc, out, _ = run(["catalog", "subject", "s1", "--root", root, "--hospital-id", "H-9",
                      "--operator", "clerk K"], capsys)
    assert rc == 0 and out.splitlines()[-1].startswith("s1: hospital ID H-9; 1 session(s)")
    rc, out, _ = run(["catalog", "subject", "s1", "--root", root, "--json"], capsys)
    assert json.loads(out) == {"pseudonym": "s1", "hospital_id": "H-9"}
    rc, _, err = run(["catalog", "subject", "nobody", "--root", root], capsys)
    assert rc == 2 and err.startswith("sarco: error: nobody: no such subject in ")


def test_a_missing_root_is_one_error_line(tmp_path, capsys):
    rc, out, err = run(["catalog", "check", "--root", tmp_path / "nowhere"], capsys)
    assert (rc, out) == (2, "")
    assert err == f"sarco: error: {tmp_path / 'nowhere'}: the sessions folder does not exist\n"
