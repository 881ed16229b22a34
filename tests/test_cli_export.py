"""``sarco export``: the group and its ``slicer`` action, from the command line: what it
prints, its JSON, and one line with exit status 2 for every bad input, with no file left."""

from __future__ import annotations

import json
import types

import numpy as np
import pytest

from sarco_gui.cli import export, main
from tests.tracked_session import calibration_record, off_nominal, tmpfs, write_sweep


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture
def sweep(tmp_path):
    return write_sweep(tmp_path / "session", n=10, calibration=calibration_record(off_nominal()),
                       no_pose=(4, 5))


def _one_error(rc, out, err, *says):
    assert rc == 2 and out == "" and "Traceback" not in err
    errors = [ln for ln in err.splitlines() if ln.startswith("sarco: error: ")]
    assert len(errors) == 1 and err.rstrip().splitlines()[-1] == errors[0], err
    for s in says:
        assert s in errors[0], errors[0]
    return errors[0]


def test_it_prints_what_it_wrote(sweep, tmp_path, capsys):
    out = tmp_path / "sweep.seq.nrrd"
    rc, text, err = run(["export", "slicer", sweep, "--out", out], capsys)
    assert rc == 0 and out.is_file()
    lines = text.splitlines()
    assert lines[0].startswith(f"{out}: 10 frames of 16 x 24 px, NRRD, ")
    assert f"from session {sweep}" in lines[0]
    assert ("  transforms: ImageToProbe 10 OK; ProbeToReference 8 OK, 2 INVALID (frames 5, 6: "
            "no pose") in text
    assert "  spacing: 0.2 mm axial x 0.25 mm lateral per pixel" in text
    assert "  calibration: calibration file /etc/sarco/scanner-7.toml" in text
    assert "simulated device's clock" in text and "--tracked-only" in text
    assert "MetafileImporter" in text and "docs/exports.md" in text
    # progress on stderr, as the other long commands give it (not a terminal here: lines)
    assert err.splitlines()[-1] == "sarco: 100% written sweep.seq.nrrd"


def test_json_and_tracked_only(sweep, tmp_path, capsys):
    out = tmp_path / "sweep.seq.mha"
    rc, text, err = run(["export", "slicer", sweep, "--out", out, "--json", "--tracked-only"],
                        capsys)
    assert rc == 0 and err == ""  # --json: no progress
    d = json.loads(text)
    assert d["out"] == str(out) and d["format"] == "mha" and d["n_frames"] == 8
    assert d["transforms"]["ProbeToReference"] == {"ok": 8, "invalid": 0}
    assert [f["index"] for f in d["skipped_frames"]] == [5, 6]
    assert d["spacing_mm"] == [{"axial": 0.2, "lateral": 0.25}]
    assert d["calibration"]["source"] == "file" and d["image_size_px"] == [16, 24]
    assert d["bytes"] == out.stat().st_size


def test_a_session_without_calibration_says_nominal(tmp_path, capsys):
    folder = write_sweep(tmp_path / "s", n=2)
    rc, text, _ = run(["export", "slicer", folder, "--out", tmp_path / "a.seq.mha"], capsys)
    assert rc == 0
    assert ("  calibration: NOMINAL: nominal ImageToProbe, the probe's drawings (the session "
            "records no calibration)") in text


def test_bad_inputs_get_one_line_and_exit_2(sweep, tmp_path, capsys):
    (tmp_path / "plain").mkdir()
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    _one_error(*run(["export", "slicer", tmp_path / "plain", "--out", out_dir / "a.seq.nrrd"],
                    capsys), str(tmp_path / "plain"), "not a session folder")
    _one_error(*run(["export", "slicer", sweep, "--out", tmp_path / "no" / "a.seq.nrrd"],
                    capsys), f"no folder {tmp_path / 'no'}")
    _one_error(*run(["export", "slicer", sweep, "--out", out_dir / "a.nrrd.txt"], capsys),
               "must end in .seq.nrrd or .seq.mha")
    png = sweep / "frames" / "frame_000003.png"
    png.unlink()
    _one_error(*run(["export", "slicer", sweep, "--out", out_dir / "a.seq.nrrd"], capsys),
               f"{png}: frame file is missing")
    assert list(out_dir.iterdir()) == []


def test_a_full_disk_and_a_read_only_folder(sweep, tmp_path, capsys):
    with tmpfs(tmp_path / "full", "size=8k") as full:
        line = _one_error(*run(["export", "slicer", sweep, "--out", full / "a.seq.mha"],
                               capsys), "No space left on device")
        assert line == (f"sarco: error: cannot write {full / 'a.seq.mha'}: "
                        "No space left on device")
        assert list(full.iterdir()) == []  # no .part, no file that looks complete
    with tmpfs(tmp_path / "ro", "ro,size=1m") as ro:
        _one_error(*run(["export", "slicer", sweep, "--out", ro / "a.seq.nrrd"], capsys),
                   f"cannot write {ro / 'a.seq.nrrd'}: Read-only file system")


def test_the_group_needs_a_kind_and_takes_new_ones(sweep, tmp_path, capsys, monkeypatch):
    with pytest.raises(SystemExit) as e:  # argparse's own exit, with its one line
        main(["export"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "KIND" in err and err.count("\n") == 1

    def add_action(actions):  # what another engineer's new kind would add
        p = actions.add_parser("frames-csv", help="frames as CSV")
        p.add_argument("session")
        p.set_defaults(func=lambda args: print(f"csv of {args.session}") or 0)

    monkeypatch.setattr(export, "ACTIONS", export.ACTIONS + (
        types.SimpleNamespace(add_action=add_action),))
    rc, out, _ = run(["export", "frames-csv", sweep], capsys)
    assert rc == 0 and out == f"csv of {sweep}\n"
    rc, out, _ = run(["export", "slicer", sweep, "--out", tmp_path / "b.seq.nrrd", "--json"],
                     capsys)
    assert rc == 0 and json.loads(out)["n_frames"] == 10
    assert np.isfinite(json.loads(out)["timestamps_s"]).all()


def test_export_csv_writes_every_operators_measurements_and_audits_it(tmp_path, capsys):
    import csv as _csv

    from sarco_gui.store.measurements import MeasurementBook
    from sarco_gui.store.registry import Registry
    from tests.layered import SPACING, write_session

    root = tmp_path / "sessions"
    root.mkdir()
    s = write_session(root / "s", n_frames=4)
    for op, y in (("op A", 30.0), ("op B", 31.0)):
        MeasurementBook(s, op).add("rectus femoris", 2, "frames/frame_000002.png", 0.0,
                                   (40.0, 4.0), (40.0, y), SPACING)
    MeasurementBook(s, "op A").add_outline("bean curd", [[0, 0], [20, 0], [20, 10], [0, 10]])
    out = tmp_path / "m.csv"
    assert main(["export", "csv", str(s), "--out", str(out), "--operator", "Dr X",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_measurements"] == 2 and doc["operators"] == {"op A": 1, "op B": 1}
    csa = list(_csv.DictReader((tmp_path / "m-csa.csv").open()))
    assert doc["n_outlines"] == 1 and float(csa[0]["area_cm2"]) == pytest.approx(2.0)
    rows = list(_csv.DictReader(out.open()))
    assert sorted(r["operator"] for r in rows) == ["op A", "op B"]
    assert float(rows[0]["thickness_mm"]) > 0
    reg = Registry.open(root)
    try:
        ev = [a for a in reg.audit() if a.action.startswith("export")]
    finally:
        reg.close()
    assert ev and ev[-1].who == "Dr X" and "csv" in ev[-1].line()
    assert main(["export", "csv", str(s), "--out", str(tmp_path / "m.txt")]) == 2
    assert main(["export", "csv", str(tmp_path / "none"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("sarco: error:") for line in err)


def test_export_csv_on_a_full_disk_is_one_line_and_leaves_no_file(tmp_path, capsys):
    from sarco_gui.store.measurements import MeasurementBook
    from tests.layered import SPACING, write_session
    from tests.tmpfs import tmpfs

    s = write_session(tmp_path / "s", n_frames=4)
    book = MeasurementBook(s, "op A")
    book.add_many([{"site": "custom", "frame_index": 1, "frame_file": "frames/frame_000001.png",
                    "theta_deg": 0.0, "p1": (10.0, 4.0 + k % 50), "p2": (10.0, 90.0),
                    "spacing_mm": SPACING} for k in range(400)])  # a CSV of ~80 kB
    with tmpfs(tmp_path / "full", "size=16k") as full:
        out = full / "m.csv"
        assert main(["export", "csv", str(s), "--out", str(out)]) == 2
        assert list(full.iterdir()) == []
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left" in err[0] and "m.csv" in err[0]
