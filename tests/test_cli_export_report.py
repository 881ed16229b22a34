"""``sarco export report SESSION [--out FILE.pdf]``: the PDF report from the command line, its
one-line errors (exit 2) and a full disk through the real entry point."""

import json
import os
import subprocess
import sys

import pytest

from sarco_gui.cli import main
from tests.store.report_tools import (
    SUBJECT,
    fill,
    measured_session,
    pdf_pages,
    pdf_text,
)
from tests.store.report_tools import small_disk as _small_disk


@pytest.fixture
def small_disk(tmp_path):
    yield from _small_disk(tmp_path)


def run(argv, capsys):
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's usage errors
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def journal(root):
    """The export events of the sessions folder's audit trail (store/registry.py)."""
    path = root / "catalog-journal.jsonl"
    lines = path.read_text().splitlines() if path.exists() else []
    return [e for e in map(json.loads, lines) if e["event"] == "export"]


def test_export_report_writes_the_pdf_and_says_what_it_holds(tmp_path, capsys):
    folder = measured_session(tmp_path / "s")
    rc, out, err = run(["export", "report", folder, "--out", tmp_path / "r.pdf", "--json",
                        "--operator", "Dr Ada Quist"], capsys)
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert d["file"] == str(tmp_path / "r.pdf") and d["n_measurements"] == 24
    assert d["frames_shown"] == [1, 3, 5, 7] and d["problems"] == []
    assert len(pdf_pages(tmp_path / "r.pdf", tmp_path / "png")) == d["pages"]
    rc, out, err = run(["export", "report", folder, "--frames", "2"], capsys)  # the default
    assert rc == 0 and err == "" and out.startswith(f"{folder / 'report.pdf'}: ")
    assert "frames shown: 1, 7" in out
    assert f"Subject {SUBJECT}" in pdf_text(folder / "report.pdf")
    ev = journal(tmp_path)  # both exports audited, with who and where to
    assert [(e["kind"], e["outcome"], e["destination"]) for e in ev] == [
        ("report", "done", str(tmp_path / "r.pdf")),
        ("report", "done", str(folder / "report.pdf"))]
    assert ev[0]["operator"] == "Dr Ada Quist"


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    folder = measured_session(tmp_path / "s", profile=False)
    cases = [
        (["export", "report", tmp_path / "nope"], "nope: not a folder"),
        (["export", "report", tmp_path], "not a session folder"),
        (["export", "report", folder, "--out", tmp_path / "no" / "r.pdf"], "no folder"),
        (["export", "report", folder, "--frames", "9"], "between 0 and 8"),
        (["export"], "required: KIND"),
    ]
    for argv, message in cases:
        rc, out, err = run(argv, capsys)
        assert rc == 2 and out == "" and err.count("\n") == 1, (argv, err)
        assert err.startswith("sarco: error: ") and message in err, (argv, err)
    assert [e["outcome"] for e in journal(tmp_path)] == ["failed"]  # the --out without a folder
    assert "no folder" in journal(tmp_path)[0]["details"]["error"]
    (folder / "session.json").write_text("{ damaged")
    rc, out, err = run(["export", "report", folder], capsys)
    assert rc == 2 and "session.json is damaged" in err and err.count("\n") == 1
    assert not (folder / "report.pdf").exists()


def test_a_full_disk_is_exit_2_one_line_and_no_file(tmp_path, small_disk):
    folder = measured_session(tmp_path / "s", profile=False)
    fill(small_disk, 32 * 1024)
    out = small_disk / "report.pdf"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    r = subprocess.run([sys.executable, "-m", "sarco_gui.cli", "export", "report", str(folder),
                        "--out", str(out)], capture_output=True, text=True, timeout=120,
                       env=env)
    assert r.returncode == 2 and r.stdout == "", r.stderr
    assert r.stderr == (f"sarco: error: {out}: cannot write the report (No space left on "
                        "device); nothing was left there\n")
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler.bin"]
    assert [e["outcome"] for e in journal(tmp_path)] == ["failed"]
