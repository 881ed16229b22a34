"""`sarco scan` and `sarco session summary` as a user runs them, including a killed run."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sarco_gui.cli import main
from sarco_gui.store.summary import summarize
from tests.conftest import FAST_TWIN

SARCO = str(Path(sys.executable).with_name("sarco"))


def _fast_twin_toml() -> str:
    """tests/conftest.py FAST_TWIN as a [devices] section of a configuration file."""
    return "[devices]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in FAST_TWIN.items())


def _short_config(tmp_path, scan: bool = True):
    cfg = tmp_path / "short.toml"
    short = "[scan]\ntheta_start_deg = -15.0\ntheta_end_deg = 0.0\n" if scan else ""
    cfg.write_text(short + _fast_twin_toml())
    return cfg


def test_scan_with_a_fault_exits_non_zero_and_says_why(tmp_path, capsys):
    rc = main(["scan", "--sim", "--config", str(_short_config(tmp_path)), "--fault",
               "force-spike", "--out", str(tmp_path / "s")])
    out = capsys.readouterr().out
    assert rc == 4
    assert "FAULT force-limit" in out and "hard limit" in out and "probe retracted" in out
    assert "injected fault: force-spike at" in out


def test_headless_pause_ends_as_aborted(tmp_path, capsys):
    rc = main(["scan", "--sim", "--config", str(_short_config(tmp_path)), "--fault",
               "subject-moves", "--out", str(tmp_path / "s"), "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 3 and s["state"] == "aborted" and "no operator to resume" in s["reason"]


def test_session_summary_json(tmp_path, capsys):
    folder = tmp_path / "s"
    assert main(["scan", "--sim", "--config", str(_short_config(tmp_path)), "--out",
                 str(folder)]) == 0
    capsys.readouterr()
    assert main(["session", "summary", str(folder), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert {"state", "reason", "n_clouds", "fit", "force", "theta_range_deg", "n_frames",
            "device_time_s", "capture_fit_device_time_s", "sweep_device_time_s"} <= set(s)
    assert s["state"] == "done" and s["n_clouds"] == 8 and s["n_frames"] > 50
    assert set(s["fit"]) == {"algebraic", "arcs"} and set(s["force"]) == {"mean_n", "sd_n",
                                                                         "min_n", "max_n"}


def test_existing_session_folder_is_refused(tmp_path, capsys):
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "x").write_text("keep me")
    rc = main(["scan", "--sim", "--out", str(tmp_path / "s")])
    assert rc == 2 and "exists and is not empty" in capsys.readouterr().err
    assert (tmp_path / "s" / "x").read_text() == "keep me"


def test_summary_of_something_that_is_not_a_session(tmp_path, capsys):
    rc = main(["session", "summary", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "not a session folder" in err and err.count("\n") == 1


def test_a_killed_scan_leaves_a_readable_session(tmp_path):
    folder = tmp_path / "killed"
    p = subprocess.Popen([SARCO, "scan", "--sim", "--speed", "max", "--config",
                          str(_short_config(tmp_path, scan=False)), "--out", str(folder)],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:  # wait until it is sweeping and saving frames
            if (folder / "frames.csv").exists() and \
                    (folder / "frames.csv").read_text().count("\n") > 20:
                break
            if p.poll() is not None:  # ended by itself before the sweep: say why
                pytest.fail(f"the scan ended before the sweep: {p.stdout.read()[-500:]}")
            time.sleep(0.5)
        else:
            pytest.fail("the scan never reached the sweep")
        time.sleep(1.5)
        os.kill(p.pid, signal.SIGKILL)
        p.wait(10)
    finally:
        if p.poll() is None:
            p.kill()
    s = summarize(folder)
    assert s["state"] == "interrupted"
    assert s["n_frames"] > 20 and s["n_clouds"] == 8 and s["fit"]["algebraic"] is not None
    # the sweep had begun (force held near the set point; the control quality itself is
    # measured by test_scan and scan_bench)
    assert s["force"]["mean_n"] == pytest.approx(2.5, abs=0.4)
    assert not any("missing" in p for p in s["problems"])
    meta = json.loads((folder / "session.json").read_text())  # never half written
    assert meta["state"] == "running"


def test_summary_of_a_damaged_session(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "session.json").write_text('{"state": "done", "fit": {')  # cut off
    (d / "telemetry.csv").write_text("t_s,state,z_mm,r_mm,theta_deg,psi_deg,force_n,"
                                     "force_setpoint_n\n0.0,Sweep,150,30,-1,2,2.5,2.5\n"
                                     "0.01,Sweep,150,30,-1,2,2.")
    s = summarize(d)
    assert any("session.json is damaged" in p for p in s["problems"])
    assert any("incomplete" in p for p in s["problems"])
    assert s["force"]["mean_n"] == pytest.approx(2.5)


def test_summary_of_telemetry_without_a_force_column_is_valid_json(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "session.json").write_text('{"state": "done"}')
    (d / "telemetry.csv").write_text("t_s,state,z_mm,r_mm,theta_deg,psi_deg\n"
                                     "0.0,Sweep,150,30,-1,2\n0.01,Sweep,150,30,-1,2\n")
    s = summarize(d)
    assert s["force"] == {"mean_n": None, "sd_n": None, "min_n": None, "max_n": None}
    assert any("no column force_n" in p for p in s["problems"])
    json.loads(json.dumps(s, allow_nan=False))  # what --json prints is valid JSON


def test_scan_reusing_an_earlier_fit_skips_the_capture(tmp_path, capsys, scanned_session):
    folder = tmp_path / "s"
    rc = main(["scan", "--sim", "--config", str(_short_config(tmp_path)), "--reuse-fit",
               str(scanned_session), "--out", str(folder), "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["state"] == "done" and s["n_frames"] > 20
    meta = json.loads((folder / "session.json").read_text())
    assert "Capture" not in [t["to"] for t in meta["transitions"]]
    assert "UseFit" in meta["procedure"] and meta["fit"]["recorded"] is True


def test_reusing_the_fit_of_a_session_without_points_is_a_clear_error(tmp_path, capsys):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "session.json").write_text('{"state": "done"}')
    rc = main(["scan", "--sim", "--reuse-fit", str(tmp_path / "old"), "--out",
               str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert rc == 2 and "no scan-plane points to reuse" in err and err.count("\n") == 1
