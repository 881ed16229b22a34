"""``sarco-gui --self-test`` from the source tree, run as the frozen bundle runs it (through
``installer/sarco_entry.py``, in its own process): every simulated device through its real
transport (the firmware twins on pseudo-terminals, pyrealsense2's software device, the
ultrasound stream), the window, a short scan from its process (θ −5 … 0°, the faithful twin:
1 ms physics, 1280 × 720 depth, 10 fps B-mode) and the session read back; and its failures,
each one line and exit status 1. The frozen bundle's own run is installer/build.sh's (CI)."""

import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sarco_gui.app import parse_gui_args
from sarco_gui.gui.selftest import PREFIX, run_self_test, self_test_config

REPO = Path(__file__).resolve().parents[1]
ENTRY = REPO / "installer" / "sarco_entry.py"
PASS = re.compile(rf"^{PREFIX}: PASS \(Qt offscreen, devices 4/4, window drawn, scan done, "
                  r"(\d+) frames, session read back, auto thickness (\d+\.\d) mm\) in \d+ s$")


def test_self_test_passes_in_one_line_from_source(tmp_path):
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen",
           "PYTHONPATH": str(REPO), "TMPDIR": str(tmp_path)}
    r = subprocess.run([sys.executable, str(ENTRY), "--self-test"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    lines = r.stdout.splitlines()
    assert r.returncode == 0, r.stdout + r.stderr
    assert len(lines) == 1, r.stdout
    m = PASS.match(lines[0])
    assert m, lines[0]
    assert int(m.group(1)) >= 20  # 5° of sweep at 10 frames a second
    assert abs(float(m.group(2)) - 12.7) < 1.0  # the bean curd block (12.7 mm), measured
    assert list(tmp_path.iterdir()) == []  # its temporary folder is gone, nothing left behind


def test_the_option_is_parsed():
    assert parse_gui_args(["--self-test"]).self_test
    assert not parse_gui_args([]).self_test


def _cfg(tmp_path, **devices):
    cfg = self_test_config(tmp_path)
    return dataclasses.replace(cfg, devices=dataclasses.replace(cfg.devices, **devices))


def test_a_device_that_does_not_open_fails_in_one_line(qapp, tmp_path):
    rc, line = run_self_test(_cfg(tmp_path, motion_port=str(tmp_path / "ttyUSB9")))
    assert rc == 1
    assert line.startswith(f"{PREFIX}: FAIL: devices: motion controller: FAILED: ")
    assert "ttyUSB9" in line and "(passed: Qt offscreen; after" in line
    assert "\n" not in line


def test_the_in_memory_link_is_not_a_serial_transport(qapp, tmp_path):
    """The self-test insists on the pty: the tests' fast in-memory link would skip pyserial."""
    rc, line = run_self_test(_cfg(tmp_path, sim_link="memory"))
    assert rc == 1 and "was not reached over a serial port" in line, line


@pytest.mark.timeout(120)
def test_a_scan_that_does_not_finish_in_time_fails_and_is_stopped(qapp, tmp_path):
    rc, line = run_self_test(self_test_config(tmp_path), timeout_s=0.5)
    assert rc == 1
    assert re.match(rf"{PREFIX}: FAIL: scan: not finished after 0.5 s \(stage: .+\) \(passed: "
                    r"Qt offscreen, devices 4/4, window drawn; after \d+ s\)$", line), line


def test_a_missing_resource_fails_before_anything_opens(qapp, tmp_path, monkeypatch):
    import sarco_gui.gui.selftest as st

    monkeypatch.setattr(st, "_twin_calibration", lambda: tmp_path / "seed-7.toml")
    rc, line = run_self_test(self_test_config(tmp_path))
    assert rc == 1
    assert line.startswith(f"{PREFIX}: FAIL: resources: the twin's own calibration "
                           f"{tmp_path / 'seed-7.toml'} is missing (after ")
