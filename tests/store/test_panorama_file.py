"""A session's panorama: built from the frames the session writer wrote, saved, read back;
frames left out by reason; the twin's bean-curd block outlined against the twin's truth."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from benchmarks._panorama_truth import truth_outlines
from sarco_gui import records as R
from sarco_gui.analysis.csa import boundary_distances
from sarco_gui.cli import main
from sarco_gui.errors import SarcoError, SessionFormatError
from sarco_gui.store.catalog import open_session
from sarco_gui.store.panorama_file import (
    build_panorama,
    load_panorama,
    make_panorama,
    session_poses,
)
from sarco_gui.store.session import SessionWriter
from tests.analysis.test_panorama import CAL, SPACING, render


def _write(folder, thetas, *, calibration=True, nan_pose=(), slow_pose=()):
    cal = {"source": "file", "sha256": "0" * 64,
           "parameters": {"image_to_probe": CAL.as_dict()}} if calibration else None
    w = SessionWriter(folder, device_calibration=cal)
    w(R.SessionStarted(0.0, "abc123", {"subject": "subj", "operator": "op A",
                                       "simulated": {"phantom": "piggy-bank"}}))
    for k, th in enumerate(thetas):
        w(R.TelemetryRecord(0.1 * k, "Sweep", 150.0, 62.0, th, 0.0, 2.5, 2.5))
    for k, th in enumerate(thetas):
        img, _ = render(th)
        w(R.FrameRecord(0.1 * k + 0.05, k + 1, math.nan if k in nan_pose else th, 0.0, 62.0,
                        2.5, img, SPACING, pose_gap_ms=500.0 if k in slow_pose else 5.0))
    w(R.SessionClosed(0.1 * len(thetas), "done", "scan complete"))
    w.close()
    return folder


def test_a_session_panorama_is_saved_read_back_and_counts_what_it_left_out(tmp_path):
    d = _write(tmp_path / "s", np.linspace(-15, 15, 31), nan_pose=(3,), slow_pose=(7, 8))
    (d / "frames" / "frame_000011.png").write_bytes(b"not a png")
    info, png = make_panorama(d)
    assert png == d / "panorama.png" and (d / "panorama.json").is_file()
    m = info.meta
    assert m["n_frames"] == 31 and m["n_frames_used"] == 27
    assert m["frames_left_out"] == {"no pose": 1, "pose interpolated over more than 100 ms": 2,
                                    "frame file missing or damaged": 1}
    assert m["calibration"]["source"] == "file"
    assert m["pixel_mm"] == pytest.approx(min(SPACING))
    back = load_panorama(d)
    np.testing.assert_array_equal(back.panorama.image, info.panorama.image)
    np.testing.assert_array_equal(back.panorama.coverage, info.panorama.coverage)
    assert back.panorama.grid == info.panorama.grid
    assert not list(d.glob("*.part"))
    # the scene's thin ring at 30 mm, seen where the recorded calibration puts it
    g = back.panorama.grid
    rows, cols = np.nonzero(back.panorama.coverage)
    xy = g.to_plane(np.c_[cols, rows])
    r = np.hypot(xy[:, 0], xy[:, 1])
    near = np.abs(r - 30) < 1.5
    vals = back.panorama.image[rows[near], cols[near]]
    assert abs(np.median(r[near][vals > 200]) - 30.0) < 0.1


def test_without_a_recorded_calibration_the_nominal_is_used_and_said(tmp_path):
    d = _write(tmp_path / "s", np.linspace(-5, 5, 6), calibration=False)
    info = build_panorama(d)
    assert info.meta["calibration"]["source"] == "nominal"
    assert "nominal" in info.meta["calibration"]["note"]


def test_bad_sessions_and_files_get_one_line_errors(tmp_path, capsys):
    d = _write(tmp_path / "s", np.linspace(-5, 5, 6), nan_pose=range(6))
    with pytest.raises(SessionFormatError, match="no frame has a usable pose"):
        build_panorama(d)
    d2 = _write(tmp_path / "s2", np.linspace(-5, 5, 6))
    meta = json.loads((d2 / "session.json").read_text())
    meta.pop("frame_spacing_mm")
    (d2 / "session.json").write_text(json.dumps(meta))
    with pytest.raises(SessionFormatError, match="spacing"):
        build_panorama(d2)
    d3 = _write(tmp_path / "s3", np.linspace(-5, 5, 6))
    with pytest.raises(SarcoError, match="ending in .png"):
        make_panorama(d3, out=tmp_path / "x.jpg", outlines=False)
    make_panorama(d3, outlines=False)
    (d3 / "panorama.json").write_text("{not json")
    with pytest.raises(SessionFormatError, match="panorama.json: damaged"):
        load_panorama(d3)
    assert load_panorama(tmp_path / "s2") is None
    assert main(["panorama", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a folder" in err[0]


def test_cli_prints_the_geometry_and_areas_as_json(tmp_path, capsys):
    d = _write(tmp_path / "s", np.linspace(-10, 10, 11))
    out = tmp_path / "pano.png"
    assert main(["panorama", str(d), "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_frames_used"] == 11 and doc["pixel_mm"] == pytest.approx(0.2)
    assert doc["areas_cm2"] == {}  # a piggy bank has no layers to outline
    assert out.is_file() and out.with_suffix(".json").is_file()
    assert not (d / "panorama.png").exists()


def test_the_twins_bean_curd_block_outlined_in_the_panorama_matches_its_truth(
        scanned_session, tmp_path):
    """The short bean-curd sweep of the fast twin (θ −10 … 0°): the block's automatic outline
    against the twin's own boundaries placed by the true poses and the device's true
    image-to-probe transform (issue 13: area within 3 %, boundary within 0.3 mm median)."""
    d = tmp_path / "session"
    shutil.copytree(scanned_session, d)
    info, _ = make_panorama(d)
    data = open_session(d)
    assert info.meta["n_frames_used"] == data.n_frames > 30
    auto = info.outlines["bean curd"]
    truth, _ = truth_outlines(data, "bean-curd", info.meta["outline_centre_mm"],
                              session_poses(data).z_mm)
    t = truth["bean curd"]
    area = info.meta["areas_cm2"]["bean curd"]
    assert area == pytest.approx(t.area_cm2, rel=0.03)
    assert float(np.median(boundary_distances(auto, t.polygon_mm))) <= 0.3


def test_the_session_reader_gives_frames_csvs_optional_columns_by_frame(tmp_path):
    d = _write(tmp_path / "s", np.linspace(-5, 5, 6), slow_pose=(2,))
    data = open_session(d)
    gap = data.frame_column("pose_gap_ms")
    assert gap.tolist() == [5.0, 5.0, 500.0, 5.0, 5.0, 5.0]
    np.testing.assert_allclose(data.frame_column("spacing_axial_mm"), SPACING[0])
    assert np.isnan(data.frame_column("no such column")).all()
