"""Shared test set-up: Qt runs offscreen unless the caller chose a platform (xcb under Xvfb)."""

import dataclasses
import os
import tempfile

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

# Property tests draw the same examples on every run (hypothesis's derandomize): a suite that
# passes, passes again, and a case found by exploring (SARCO_HYPOTHESIS=explore draws new ones)
# becomes a fixed @example instead of a failure that comes and goes in CI.
from hypothesis import settings as _hypothesis  # noqa: E402

_hypothesis.register_profile("fixed", derandomize=True)
_hypothesis.register_profile("explore", derandomize=False)
_hypothesis.load_profile("explore" if os.environ.get("SARCO_HYPOTHESIS") == "explore"
                         else "fixed")
# Settings and default session folders go to a throw-away home, never the user's real one.
_home = tempfile.mkdtemp(prefix="sarco-test-home-")
os.environ["XDG_CONFIG_HOME"] = os.path.join(_home, "config")
os.environ["XDG_DATA_HOME"] = os.path.join(_home, "data")
os.environ["XDG_STATE_HOME"] = os.path.join(_home, "state")  # the CLI's log file
os.environ["XDG_CACHE_HOME"] = os.path.join(_home, "cache")


@pytest.fixture(scope="session")
def scanned_run(tmp_path_factory):
    """A short simulated scan of the bean-curd twin (θ −10 … 0°, the fast twin), run once: the
    session folder
    its writer wrote and the records the scanning window would have been sent meanwhile (the
    scan process's display copies). Read them only; copy the folder (``session_copy``) to
    damage it."""
    from sarco_gui.config import Config
    from sarco_gui.devices.factory import open_configured
    from sarco_gui.runner import run_scan
    from sarco_gui.runner.child import for_display

    cfg = fast_twin(Config())
    cfg = dataclasses.replace(cfg, scan=dataclasses.replace(cfg.scan, theta_start_deg=-10.0,
                                                            theta_end_deg=0.0))
    folder = tmp_path_factory.mktemp("scanned") / "20261213-120000_subj_abcdef"
    records = []
    devs = open_configured(cfg, speed=None, phantom="bean-curd")
    try:
        engine = run_scan(devs, cfg, folder, subject="subj", operator="op A",
                          subscribers=(lambda rec: records.append(for_display(rec)),))
    finally:
        devs.close()
    assert engine.outcome[0] == "done"
    return folder, tuple(records), cfg


@pytest.fixture(scope="session")
def scanned_session(scanned_run):
    """The folder of :func:`scanned_run`: a real session written by the session writer."""
    return scanned_run[0]


# The twin for tests of the scan's logic (state machine, pause/resume, abort, e-stop, faults):
# the same drivers, firmware protocol and physics, and engine, over the in-memory link with a
# 2 ms physics step, the D435i's 848 × 480 depth mode and B-mode at 5 fps (a frame every 0.2 s,
# inside the engine's 0.35 s ultrasound watchdog) — 0.33 – 0.42× the CPU time of the faithful
# defaults on a short scan (benchmarks/sim_bench.py). Tests of the device's fidelity (force
# accuracy, cloud density, frame rates, timing) keep the defaults.
FAST_TWIN = {"sim_link": "memory", "sim_step_ms": 2.0, "sim_camera_mode": "848x480",
             "sim_ultrasound_fps": 5.0}


def fast_twin(cfg):
    """``cfg`` (a :class:`sarco_gui.config.Config`) with :data:`FAST_TWIN` devices settings."""
    return dataclasses.replace(cfg, devices=dataclasses.replace(cfg.devices, **FAST_TWIN))


# pytest-xdist's --dist loadfile hands whole files to the workers, each worker taking the next
# when it is free; a long file collected last leaves one core idle at the end. So the longest
# files are collected first (the longest-processing-time-first rule; the others keep their
# order), and installer/setup.sh passes --no-loadscope-reorder: since xdist 3.8 the files are
# otherwise re-sorted by their number of tests, which put these last (measured: one worker idle
# for the last 130 s of a run on a busy machine, the other still in the scan-window files).
# Seconds of one worker, measured on a busy 2-core machine (only their order matters).
LONG_FILES = {
    "tests/engine/test_safety.py": 108, "tests/gui/test_scan_window.py": 64,
    "tests/test_benchmarks.py": 59, "tests/engine/test_scan.py": 58,
    "tests/gui/test_scan_safety.py": 42, "tests/test_loaded_scans.py": 34,
    "tests/engine/test_cli_scan.py": 34, "tests/engine/test_calibrate_force_axes.py": 31,
    "tests/store/test_panorama_thigh.py": 27, "tests/engine/test_steps.py": 26,
    "tests/gui/test_review.py": 23,
    "tests/gui/test_panorama_view.py": 19, "tests/engine/test_calibration_in_force.py": 18,
    "tests/engine/test_calibrate_probe.py": 15, "tests/devices/test_motion_twin.py": 15,
    "tests/devices/test_camera_replay.py": 14, "tests/devices/test_camera_twin.py": 14,
    "tests/engine/test_calibrate_all.py": 13, "tests/gui/test_scan_window_failures.py": 12,
    "tests/devices/test_links.py": 11, "tests/test_support.py": 11,
    "tests/gui/test_scan_progress.py": 10, "tests/gui/test_scan_summary.py": 10,
}


def pytest_collection_modifyitems(session, config, items):
    def weight(item):
        path = item.nodeid.split("::", 1)[0]
        return -LONG_FILES.get(path, 0)

    items.sort(key=weight)  # stable: within a file and among the rest, the collected order
