"""``sarco-gui --self-test``: its failures, each one line and exit status 1, and how CI judges
its pass. The whole self-test's pass (every simulated device through its real transport, the
window, a short scan on the faithful twin, the session read back, 15 – 20 s of a core) is run
by CI's installer stage on the frozen bundle, offscreen and under X (installer/build.sh), or on
the source tree where the bundle cannot be built (.ci/run), and judged there by
installer/check_selftest.py, whose rules are tested here."""

import dataclasses
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sarco_gui.app import parse_gui_args
from sarco_gui.gui.selftest import PREFIX, run_self_test, self_test_config

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("check_selftest",
                                               REPO / "installer" / "check_selftest.py")
check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check)

GOOD = (f"{PREFIX}: PASS (Qt offscreen, devices 4/4, window drawn, scan done, 47 frames, "
        "session read back, auto thickness 12.7 mm) in 19 s")


def test_the_checker_passes_a_good_run_and_says_what_is_wrong_with_a_bad_one(tmp_path):
    assert check.judge(0, GOOD + "\n") is None
    assert check.judge(0, GOOD.replace("offscreen", "xcb")) is None
    for status, out, why in (
        (1, f"{PREFIX}: FAIL: devices: motion controller: FAILED", "exit status 1: "),
        (0, "", "0 lines printed"),
        (0, GOOD + "\nTraceback", "2 lines printed"),
        (0, GOOD.replace("PASS", "FAIL"), "not a PASS line"),
        (0, GOOD.replace("devices 4/4", "devices 3/4"), "not a PASS line"),
        (0, GOOD.replace("47 frames", "12 frames"), "12 frames recorded, fewer than 20"),
        (0, GOOD.replace("12.7 mm", "9.4 mm"), "auto thickness 9.4 mm, not the block's"),
    ):
        wrong = check.judge(status, out)
        assert wrong is not None and why in wrong and "\n" not in wrong, (out, wrong)
    (tmp_path / "sarco_gui").mkdir()
    assert check.judge(0, GOOD, tmp_path, ("sarco_gui",)) is None
    (tmp_path / "sarco-scan-x1").mkdir()
    assert "left behind in its temporary folder" in check.judge(0, GOOD, tmp_path, ("sarco_gui",))


def test_the_checker_is_a_command_with_one_line_and_its_status(tmp_path):
    verdict = tmp_path / "verdict"
    verdict.write_text(GOOD + "\n")
    ok = subprocess.run([sys.executable, str(REPO / "installer" / "check_selftest.py"), "0",
                         str(verdict)], capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.count("\n") == 1
    bad = subprocess.run([sys.executable, str(REPO / "installer" / "check_selftest.py"), "3",
                          str(verdict)], capture_output=True, text=True)
    assert bad.returncode == 1 and bad.stdout.startswith("check: self-test FAILED: exit status 3")


def test_ci_judges_every_self_test_pass_with_the_checker():
    """The frozen runs (build.sh) and the source tree's fallback (.ci/run) both go through it."""
    build = (REPO / "installer" / "build.sh").read_text()
    ci = (REPO / ".ci" / "run").read_text()
    assert re.search(r"check_selftest\.py \"\$rc\" \"\$checks/verdict\" \"\$tmp\"", build)
    assert "sarco_entry.py\" --self-test" in ci and "check_selftest.py \"$?\"" in ci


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
