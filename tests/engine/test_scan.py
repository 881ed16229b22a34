"""Whole scans on the twin: the targets of the issue, the session on disk."""

import csv
import json

import numpy as np
import pytest

from sarco_gui import records as R
from sarco_gui.store.session import FRAME_COLUMNS, FRAME_TIMING_COLUMNS, SIM_TRUTH_FILE
from tests.engine.conftest import RETRACTED, config, scan


def _telemetry(folder):
    with open(folder / "telemetry.csv") as f:
        return list(csv.DictReader(f))


def test_full_scan_reaches_done_and_meets_the_targets(full_scan):
    s = full_scan.summary
    assert full_scan.outcome == ("done", "scan complete") and s["state"] == "done"
    assert s["problems"] == []
    # force: 2.50 N with SD ≤ 0.08 N during the sweep, never above the hard limit
    assert s["force"]["mean_n"] == pytest.approx(2.50, abs=0.02)
    assert s["force"]["sd_n"] <= 0.08
    assert s["force"]["max_n"] < 10.0
    # the paper's 71.5° in ≤ 60 s of device time, a frame at least every 0.5°
    assert s["sweep_device_time_s"] <= 60.0
    assert s["theta_range_deg"][0] <= -41.4 and s["theta_range_deg"][1] >= 29.9
    with open(full_scan.folder / "frames.csv") as f:
        theta = np.array([float(r["theta_deg"]) for r in csv.DictReader(f)])
    assert np.max(np.diff(theta)) <= 0.5
    # capture + fit ≤ 15 s of device time
    assert s["capture_fit_device_time_s"] <= 15.0
    assert full_scan.r_final_mm >= RETRACTED  # retracted


def test_frames_are_placed_where_the_probe_was_when_they_were_acquired(full_scan):
    """The scanner's clock 37.2 s off, 180 ± 10 ms of image latency (the host told): ≥ 95 % of
    the frames have a pose, within 0.05° of the twin's true θ at acquisition (p95), and the
    force on them is the force then."""
    d = full_scan.folder
    frames = np.genfromtxt(d / "frames.csv", delimiter=",", names=True, dtype=None,
                           encoding=None)
    truth = np.genfromtxt(d / SIM_TRUTH_FILE, delimiter=",", names=True)
    meta = json.loads((d / "session.json").read_text())
    dropped = sum(w.get("kind") == R.FRAME_DROPPED for w in meta["warnings"])
    assert dropped <= 0.05 * (dropped + len(frames))
    err = np.abs(frames["theta_deg"] - truth["theta_deg"])
    assert np.percentile(err, 95) <= 0.05
    # without the clocks (the frame at its arrival): about 0.23° off at 1.25°/s
    late = np.interp(frames["t_arrival_s"], truth["t_acquired_s"], truth["theta_deg"])
    assert np.median(np.abs(late - truth["theta_deg"])) > 0.15
    assert np.all(frames["t_sender_s"] > 1e9)  # the scanner's own epoch stamps, recorded
    f = frames["force_n"]
    assert np.mean(f) == pytest.approx(2.50, abs=0.03) and np.std(f) <= 0.08
    assert np.percentile(np.abs(f - truth["force_n"]), 95) <= 0.1  # noise and the sensor bias


def test_session_folder_holds_what_the_format_says(full_scan):
    d = full_scan.folder
    meta = json.loads((d / "session.json").read_text())
    assert meta["schema_version"] == 1 and meta["state"] == "done"
    assert meta["config"]["scan"]["force_setpoint_n"] == 2.5
    assert meta["simulated"]["phantom"] == "bean-curd"
    assert {"algebraic", "arcs"} <= set(meta["fit"]) and len(meta["fit"]["arcs"]) == 2
    assert meta["transitions"][0]["to"] == "Connecting" and meta["transitions"][-1]["to"] == "Done"
    cal = meta["calibration"]["force"]
    assert cal["probe_mass_kg"] == pytest.approx(0.35, abs=0.02)  # the twin's probe
    # the hand-eye the clouds were placed with: the calibration in force (the twin's own)
    assert meta["calibration"]["hand_eye"] == meta["device_calibration"]["parameters"]["hand_eye"]
    assert meta["device_calibration"]["source"] == "file"
    assert meta["calibration"]["hand_eye"]["translation_mm"] != [0.0, 380.0, 40.0]
    assert len(list((d / "clouds").glob("theta_*.ply"))) == 8
    assert (d / "clouds" / "merged_robot.ply").exists()
    tele = _telemetry(d)
    assert list(tele[0]) == ["t_s", "state", "z_mm", "r_mm", "theta_deg", "psi_deg", "force_n",
                             "force_setpoint_n"]
    t = np.array([float(r["t_s"]) for r in tele])
    assert np.median(np.diff(t)) <= 0.01  # ≥ 100 Hz
    with open(d / "frames.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == FRAME_COLUMNS + FRAME_TIMING_COLUMNS
    with open(d / SIM_TRUTH_FILE) as f:
        truth = list(csv.DictReader(f))
    assert [r["index"] for r in truth] == [r["index"] for r in rows]
    assert all((d / r["file"]).exists() for r in rows[:: max(1, len(rows) // 20)])
    assert (d / rows[0]["file"].replace(".png", ".truth.json")).exists()


def test_bean_curd_thickness_in_the_frames_is_constant(full_scan):
    """Ground truth of the saved frames: 12.7 mm bean curd, SD ≤ 0.1 mm over the sweep."""
    th = []
    for f in sorted((full_scan.folder / "frames").glob("*.truth.json")):
        b = json.loads(f.read_text())["boundaries_mm"]
        if "bean curd top" in b and "bean curd bottom" in b:
            c = len(b["bean curd top"]) // 2
            top, bottom = b["bean curd top"][c], b["bean curd bottom"][c]
            if top is not None and bottom is not None:
                th.append(bottom - top)
    assert len(th) > 100
    assert np.std(th) <= 0.1 and np.mean(th) == pytest.approx(12.7, abs=0.3)


def test_probe_stays_normal_to_the_arc_during_the_sweep(full_scan):
    path = full_scan.engine.path
    tele = [r for r in full_scan.records if isinstance(r, R.TelemetryRecord)
            and r.state == "Sweep"]
    # ψ follows the fitted arc's normal where the face is (pressed in), not the planned ψ of
    # the arc's surface on the same ray
    err = [abs(r.psi_deg - path.normal_psi(r.theta_deg, r.r_mm)) for r in tele]
    assert np.percentile(err, 99) < 0.5


def test_the_probe_is_within_half_a_degree_of_the_true_skin_normal(full_scan):
    """Against the twin's truth (issue 11): the probe axis of every frame's true pose against
    the phantom's outline normal under the face (the bean curd's gelatin is a circle)."""
    from benchmarks._consequences import consequences  # noqa: PLC0415

    c = consequences(full_scan.folder, "bean-curd")
    assert c["frames"] > 500
    assert c["normal_angle_deg_max"] < 0.5, c
    assert c["theta_error_deg_max"] < 0.05, c  # every frame's θ against the true θ


def test_stepwise_mode(tmp_path):
    """The faithful twin's force quality in the paper's θ → ψ → r steps (13 points; every path
    point of a longer stepwise sweep is visited in tests/engine/test_steps.py)."""
    res = scan(tmp_path / "s", config(mode="stepwise", theta_start_deg=-6.0, theta_end_deg=0.0))
    s = res.summary
    assert s["state"] == "done", s["reason"]
    assert s["force"]["mean_n"] == pytest.approx(2.5, abs=0.05) and s["force"]["sd_n"] <= 0.08
    assert s["n_frames"] > 12 and res.r_final_mm >= 179
