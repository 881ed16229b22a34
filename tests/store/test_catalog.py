"""Reading saved sessions back: the browser's list and a session opened for review."""

import csv
import json
import shutil
import time

import numpy as np
import pytest
from PIL import Image

from sarco_gui.errors import SessionFormatError
from sarco_gui.store.catalog import SessionInfo, list_sessions, open_session
from sarco_gui.store.session import TELEMETRY_COLUMNS


def _csv_rows(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _set_meta(folder, **kw):
    meta = json.loads((folder / "session.json").read_text())
    meta.update(kw)
    (folder / "session.json").write_text(json.dumps(meta))


# --- list_sessions ---------------------------------------------------------------------------
def test_list_sessions_of_a_real_scan(scanned_session):
    infos = list_sessions(scanned_session.parent)
    meta = json.loads((scanned_session / "session.json").read_text())
    n_rows = len(_csv_rows(scanned_session / "frames.csv"))
    assert n_rows > 20
    assert infos == [SessionInfo(folder=scanned_session, session_id=meta["session_id"],
                                 started_at=meta["started_at"], subject="subj",
                                 operator="op A", state="done", reason="scan complete",
                                 n_frames=n_rows, phantom="bean-curd", problem=None)]


def test_list_sessions_orders_newest_first_and_survives_bad_folders(scanned_session, tmp_path):
    root = tmp_path / "sessions"
    root.mkdir()
    names = {}
    for name, started in [("old", "2026-01-02T10:00:00+0000"),
                          ("new", "2026-03-04T09:00:00+0000"),
                          ("mid", "2026-02-01T23:30:00-0500")]:
        d = root / name
        shutil.copytree(scanned_session, d, ignore=shutil.ignore_patterns("*.ply", "*.png"))
        _set_meta(d, started_at=started)
        names[name] = d
    _set_meta(names["mid"], state="running", reason="")
    bad = root / "20261201-080000_x_123456"
    bad.mkdir()
    (bad / "session.json").write_text('{"state": "done", "subj')  # cut off
    (bad / "frames.csv").write_text("index,t_s\n1,0.1\n2,0.2\n3,")  # 2 complete rows
    nometa = root / "20250101-000000_y_654321"
    nometa.mkdir()
    (nometa / "telemetry.csv").write_text("t_s,state\n")
    (root / "not a session").mkdir()
    (root / "not a session" / "notes.txt").write_text("hello")
    (root / "loose file.txt").write_text("x")

    infos = list_sessions(root)
    # bad has no start time: its folder stamp (2026-12-01) makes it the newest
    assert [i.folder.name for i in infos] == [bad.name, "new", "mid", "old", nometa.name]
    b = infos[0]
    assert (b.state, b.n_frames, b.session_id, b.started_at) == ("unreadable", 2, "", "")
    assert b.problem.startswith(f"{bad / 'session.json'}: damaged session.json (")
    assert "\n" not in b.problem
    mid = infos[2]
    assert mid.state == "interrupted" and "without closing the session" in mid.reason
    assert infos[4].state == "unreadable"
    assert infos[4].problem == f"{nometa / 'session.json'}: session.json is missing"
    assert all(i.state == "done" and i.problem is None for i in (infos[1], infos[3]))


def test_list_sessions_of_a_missing_root_is_empty(tmp_path):
    assert list_sessions(tmp_path / "nowhere") == []


def test_list_sessions_is_fast_for_hundreds(scanned_session, tmp_path):
    meta = (scanned_session / "session.json").read_text()
    frames = (scanned_session / "frames.csv").read_bytes() * 20  # ~1700 lines
    for k in range(300):
        d = tmp_path / f"20260101-{k:06d}_s_{k:06x}"
        d.mkdir()
        (d / "session.json").write_text(meta)
        (d / "frames.csv").write_bytes(frames)
    t0 = time.perf_counter()
    infos = list_sessions(tmp_path)
    elapsed = time.perf_counter() - t0
    assert len(infos) == 300 and infos[0].n_frames == frames.count(b"\n") - 1
    assert elapsed < 1.5, f"{elapsed:.2f} s for 300 sessions"


# --- open_session ----------------------------------------------------------------------------
def test_open_session_reads_everything(scanned_session):
    s = open_session(scanned_session)
    meta = json.loads((scanned_session / "session.json").read_text())
    tele = _csv_rows(scanned_session / "telemetry.csv")
    frames = _csv_rows(scanned_session / "frames.csv")
    assert s.problems == [] and s.meta == meta and s.folder == scanned_session
    assert set(s.telemetry) == set(TELEMETRY_COLUMNS)
    for c in TELEMETRY_COLUMNS:
        if c == "state":
            assert s.telemetry[c].tolist() == [r[c] for r in tele]
        else:
            assert s.telemetry[c].dtype == np.float64
            np.testing.assert_array_equal(s.telemetry[c], [float(r[c]) for r in tele])
    assert "Sweep" in s.telemetry["state"]
    assert s.n_frames == len(frames)
    assert s.frames["index"].dtype == np.int64
    assert s.frames["index"].tolist() == [int(r["index"]) for r in frames]
    np.testing.assert_array_equal(s.frames["theta_deg"], [float(r["theta_deg"]) for r in frames])
    assert s.frames["file"] == [r["file"] for r in frames]
    assert s.spacing_mm == tuple(meta["frame_spacing_mm"]) == (0.15, 0.19791666666666666)
    assert s.fit == meta["fit"] and len(s.fit["arcs"]) == 2

    img = s.frame_image(3)
    with Image.open(scanned_session / frames[3]["file"]) as im:
        expected = np.asarray(im)
    assert img.dtype == np.uint8 and img.shape == expected.shape == (400, 192)
    np.testing.assert_array_equal(img, expected)
    with pytest.raises(IndexError, match="out of range"):
        s.frame_image(len(frames))

    truth = s.frame_truth(0)
    raw = json.loads((scanned_session / "frames" / "frame_000001.truth.json").read_text())
    assert truth["spacing_mm"] == (0.15, 0.19791666666666666)
    top = truth["boundaries_mm"]["bean curd top"]
    assert top.shape == (192,)
    assert np.isnan(top[0]) == (raw["boundaries_mm"]["bean curd top"][0] is None)
    assert top[1] == raw["boundaries_mm"]["bean curd top"][1]

    cloud = s.merged_cloud()
    assert cloud.shape == (meta["clouds"]["merged"]["n_points"], 3)
    assert s.merged_cloud() is cloud  # read once


def test_a_truncated_last_line_is_dropped(session_copy):
    tele_path = session_copy / "telemetry.csv"
    lines = tele_path.read_bytes().split(b"\r\n")[:-1]
    n = len(lines) - 1
    tele_path.write_bytes(b"\r\n".join(lines)[:-5])  # killed mid-line
    fr = session_copy / "frames.csv"
    fr_lines = fr.read_bytes().split(b"\r\n")[:-1]
    fr.write_bytes(b"\r\n".join(fr_lines[:-1]) + b"\r\n" + fr_lines[-1][:12])
    s = open_session(session_copy)
    assert len(s.telemetry["t_s"]) == len(s.telemetry["state"]) == n - 1
    assert s.telemetry["t_s"][-1] == float(lines[-2].split(b",")[0])
    assert s.n_frames == len(fr_lines) - 2
    assert s.problems == [f"telemetry.csv line {n + 1} is incomplete (the run was cut off?); "
                          "dropped",
                          f"frames.csv line {len(fr_lines)} is incomplete (the run was cut off?); "
                          "dropped"]


def test_damaged_middle_lines_are_dropped(session_copy):
    p = session_copy / "telemetry.csv"
    lines = p.read_text().splitlines()
    n = len(lines) - 1
    lines[10] = "3.2000,Sweep,0.000,garbage,1,2,3,4"
    lines[20] = "3.3000,Sweep,0.000"
    p.write_text("\n".join(lines) + "\n")
    s = open_session(session_copy)
    assert len(s.telemetry["t_s"]) == n - 2
    assert s.problems == ["telemetry.csv: 2 damaged lines dropped (first: line 11)"]
    assert s.telemetry["state"][10] == lines[12].split(",")[1]


def test_garbage_session_json_and_missing_files(session_copy):
    (session_copy / "session.json").write_bytes(b"\x00\xffnot json at all")
    (session_copy / "frames" / "frame_000002.png").unlink()
    s = open_session(session_copy)
    assert s.meta == {} and s.fit is None
    assert s.problems[0].startswith("session.json is damaged (")
    assert s.problems[1] == ("1 frame files listed in frames.csv are missing "
                             "(first: frames/frame_000002.png)")
    assert s.spacing_mm == (0.15, 0.19791666666666666)  # from the first truth file
    with pytest.raises(SessionFormatError, match="frame_000002.png: frame file is missing"):
        s.frame_image(1)


def test_missing_frames_csv_and_damaged_extras(session_copy):
    (session_copy / "frames.csv").unlink()
    (session_copy / "clouds" / "merged_robot.ply").write_bytes(b"ply\nformat binary")
    s = open_session(session_copy)
    assert s.problems == ["frames.csv is missing"]
    assert s.n_frames == 0 and s.frames["index"].shape == (0,) and s.frames["file"] == []
    assert s.spacing_mm == (0.15, 0.19791666666666666)  # from session.json
    with pytest.raises(SessionFormatError, match="merged_robot.ply: "):
        s.merged_cloud()


def test_damaged_truth_file_raises_one_line(session_copy):
    (session_copy / "frames" / "frame_000001.truth.json").write_text('{"spacing_mm": [1')
    (session_copy / "frames" / "frame_000002.truth.json").unlink()
    s = open_session(session_copy)
    with pytest.raises(SessionFormatError, match=r"frame_000001\.truth\.json: damaged") as e:
        s.frame_truth(0)
    assert "\n" not in str(e.value)
    assert s.frame_truth(1) is None


def test_interrupted_session_is_reported(session_copy):
    _set_meta(session_copy, state="running")
    assert open_session(session_copy).problems == ["the run ended without closing the session"]


def test_not_a_session_raises_one_line(tmp_path):
    (tmp_path / "holiday").mkdir()
    (tmp_path / "holiday" / "photo.png").write_bytes(b"x")
    with pytest.raises(SessionFormatError) as e:
        open_session(tmp_path / "holiday")
    assert str(e.value) == (f"{tmp_path / 'holiday'}: not a session folder (no session.json, "
                            "telemetry.csv or frames.csv)")
    with pytest.raises(SessionFormatError, match="nowhere: not a folder"):
        open_session(tmp_path / "nowhere")


def test_90k_telemetry_rows_parse_fast(tmp_path):
    rng = np.random.default_rng(1)
    n = 90_000
    states = np.array(["Approach", "Sweep", "Retract"])[rng.integers(0, 3, n)]
    r = np.round(rng.uniform(20, 40, n), 3)
    lines = [",".join(TELEMETRY_COLUMNS)]
    lines += [f"{0.01 * i:.4f},{states[i]},0.000,{r[i]:.3f},-9.953,-9.140,2.5180,2.500"
              for i in range(n)]
    (tmp_path / "telemetry.csv").write_text("\r\n".join(lines) + "\r\n")
    best = float("inf")
    for _ in range(2):
        t0 = time.perf_counter()
        s = open_session(tmp_path)
        best = min(best, time.perf_counter() - t0)
    assert len(s.telemetry["t_s"]) == n
    np.testing.assert_array_equal(s.telemetry["r_mm"], r)
    assert s.telemetry["state"].tolist() == states.tolist()
    assert s.telemetry["t_s"][-1] == pytest.approx(899.99)
    assert best < 0.5, f"{best:.2f} s for 90 000 rows"
