"""Shared test set-up: Qt runs offscreen unless the caller chose a platform (xcb under Xvfb)."""

import dataclasses
import os
import tempfile

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
# Settings and default session folders go to a throw-away home, never the user's real one.
_home = tempfile.mkdtemp(prefix="sarco-test-home-")
os.environ["XDG_CONFIG_HOME"] = os.path.join(_home, "config")
os.environ["XDG_DATA_HOME"] = os.path.join(_home, "data")
os.environ["XDG_STATE_HOME"] = os.path.join(_home, "state")  # the CLI's log file
os.environ["XDG_CACHE_HOME"] = os.path.join(_home, "cache")


@pytest.fixture(scope="session")
def scanned_session(tmp_path_factory):
    """A real session folder: a short simulated scan of the bean-curd twin (θ −10 … 0°),
    written once by the session writer. Read it only; copy it (``session_copy``) to damage it.
    """
    from sarco_gui.config import Config
    from sarco_gui.devices.factory import open_devices
    from sarco_gui.runner import run_scan

    cfg = Config()
    cfg = dataclasses.replace(cfg, scan=dataclasses.replace(cfg.scan, theta_start_deg=-10.0,
                                                            theta_end_deg=0.0))
    folder = tmp_path_factory.mktemp("scanned") / "20261213-120000_subj_abcdef"
    devs = open_devices(cfg.devices, speed=None, phantom="bean-curd", hand_eye=cfg.hand_eye)
    try:
        engine = run_scan(devs, cfg, folder, subject="subj", operator="op A")
    finally:
        devs.close()
    assert engine.outcome[0] == "done"
    return folder
