import dataclasses
import shutil

import pytest

from sarco_gui.config import Config
from sarco_gui.devices.factory import open_devices
from sarco_gui.engine.scan_run import run_scan


@pytest.fixture(scope="session")
def scanned_session(tmp_path_factory):
    """A real session folder: a short simulated scan of the bean-curd twin (θ −10 … 0°),
    written once by the session writer. Read it only; copy it (``session_copy``) to damage it.
    """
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


@pytest.fixture()
def session_copy(scanned_session, tmp_path):
    """A private copy of the scanned session (without its large camera clouds)."""
    dst = tmp_path / scanned_session.name
    shutil.copytree(scanned_session, dst, ignore=shutil.ignore_patterns("theta_*.ply"))
    return dst
