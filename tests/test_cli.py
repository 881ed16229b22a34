import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sarco_gui.cli import main
from tests.synthetic import paper_table1


@pytest.fixture()
def table1_csv(tmp_path):
    pts, rows, _ = paper_table1()
    f = tmp_path / "piggy.csv"
    np.savetxt(f, pts, delimiter=",", header="x,y", comments="")
    return f, rows


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_fit_json(table1_csv, capsys):
    f, rows = table1_csv
    rc, out, err = run(["fit", f, "--robust", "--json"], capsys)
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert d["n_points"] == 1164 and d["method"] == "geometric" and len(d["arcs"]) == 2
    assert d["outliers"] == rows.tolist()
    assert abs(d["algebraic"]["r"] - 65.45) < 0.5
    for k in ("rms_error_mm", "total_error_mm", "paper_average_error_mm", "max_error_mm",
              "elapsed_ms"):
        assert isinstance(d[k], float) and d[k] >= 0
    assert d["paper_average_error_mm"] == pytest.approx(d["total_error_mm"] / 1152)


def test_fit_table(table1_csv, capsys):
    f, _ = table1_csv
    rc, out, _ = run(["fit", f, "--arcs", "3", "--method", "pratt"], capsys)
    assert rc == 0
    assert "1164 points, 3 arc(s), method pratt" in out
    assert out.count("arc ") == 3 and "algebraic" in out and "RMS distance" in out


@pytest.mark.parametrize("content,message", [
    ("x,y\n1,2\n3,abc\n", "line 3, column 2: 'abc' is not a number"),
    ("x,y\n", "header but no data rows"),
    ("", "contains no points"),
    ("1\n2\n3\n", "need at least 2 columns"),
    ("x,y\n1,2\n3,4\n", "need at least 3 points"),
    ("x,y\n0,0\n1,1\n2,2\n3,3\n", "collinear"),
    ("x,y\n0,0\n1,nan\n2,2\n3,1\n", "not finite"),
    ("x,y\n1,2\n3\n", "line 3: expected at least 2 columns, got 1"),
])
def test_bad_csv_gives_one_line_and_exit_2(tmp_path, capsys, content, message):
    f = tmp_path / "bad.csv"
    f.write_text(content)
    rc, out, err = run(["fit", f], capsys)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"sarco: error: {f}: ")
    assert message in err


def test_other_bad_files(tmp_path, capsys):
    cases = {}
    np.save(tmp_path / "wrong.npy", np.zeros((10, 4)))
    cases["wrong.npy"] = "shape (10, 4)"
    (tmp_path / "text.npy").write_text("not numpy")
    cases["text.npy"] = "NPY"
    (tmp_path / "bad.ply").write_text("hello")
    cases["bad.ply"] = "not a PLY file"
    (tmp_path / "pts.xyz").write_text("1 2 3")
    cases["pts.xyz"] = "unsupported file type"
    cases["missing.csv"] = "no such file"
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00garbage")
    cases["bin.csv"] = "not a text file"
    for name, message in cases.items():
        rc, _, err = run(["fit", tmp_path / name], capsys)
        assert rc == 2, name
        assert err.count("\n") == 1 and message in err, (name, err)


def test_usage_errors_are_one_line(capsys, table1_csv):
    f, _ = table1_csv
    with pytest.raises(SystemExit) as e:
        main(["fit", str(f), "--arcs", "two"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sarco: error: argument --arcs")
    rc, _, err = run(["fit", f, "--arcs", "0"], capsys)
    assert rc == 2 and "whole number" in err


def test_npy_and_ply_inputs(tmp_path, capsys):
    from sarco_gui.store.ply import write_ply

    pts, _, _ = paper_table1()
    xyz = np.column_stack([pts, np.full(len(pts), 12.0)])
    np.save(tmp_path / "p.npy", xyz)
    write_ply(tmp_path / "p.ply", xyz)
    results = []
    for name in ("p.npy", "p.ply"):
        rc, out, _ = run(["fit", tmp_path / name, "--json"], capsys)
        assert rc == 0
        results.append(json.loads(out)["algebraic"]["r"])
    assert results[0] == pytest.approx(results[1], abs=1e-9)


def test_console_script_is_installed(table1_csv):
    f, _ = table1_csv
    exe = Path(sys.executable).with_name("sarco")
    r = subprocess.run([str(exe), "fit", str(f), "--json"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["n_points"] == 1164
    r = subprocess.run([str(exe), "fit", str(f) + ".missing"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.count("\n") == 1


def test_scan_into_a_folder_that_cannot_be_written_is_one_line_and_exit_2(tmp_path, capsys):
    """Before: the writer's NotADirectoryError became 'internal error' (exit 70) after the
    devices had opened."""
    (tmp_path / "file.txt").write_text("not a folder")
    for out in (tmp_path / "file.txt" / "sessions", tmp_path / "file.txt"):
        rc, stdout, err = run(["scan", "--out", out], capsys)
        assert rc == 2 and stdout == "", err
        assert err.count("\n") == 1 and "Traceback" not in err
        assert err.startswith(f"sarco: error: cannot save the session in {out}: ")
        assert err.rstrip().endswith("choose another --out folder")
