"""What the hospital engineer needs, without Qt: the log file (shared by the CLI, the GUI and the
GUI's scan process), versions and paths, the configuration as text, the device check."""

import dataclasses
import logging
import time
import tomllib

import pytest

from sarco_gui import records as R
from sarco_gui.config import Config
from sarco_gui.runner import ScanLauncher
from tests.conftest import fast_twin


@pytest.fixture()
def support():
    from sarco_gui import support  # noqa: PLC0415 - the launcher tests need none of it

    return support


def test_the_log_file_is_in_the_state_folder_and_rotates(tmp_path, support):
    handler = support.log_to_file(force=True)
    try:
        assert isinstance(handler, logging.handlers.RotatingFileHandler)
        assert support.log_to_file(force=True) is handler  # once
        assert handler.maxBytes == support.LOG_MAX_BYTES and handler.backupCount > 0
        logging.getLogger("sarco_gui.test").warning("a line for the engineer")
        handler.flush()
        text = support.log_file().read_text(encoding="utf-8")
        assert "WARNING MainProcess sarco_gui.test: a line for the engineer" in text
        assert "state" in str(support.log_file())  # XDG_STATE_HOME (tests/conftest.py)
    finally:
        logging.getLogger().removeHandler(handler)
        handler.close()


def test_the_scan_process_log_records_reach_this_process(tmp_path):
    """The GUI's scan runs in a spawned child: its log records come back over the pipe and go
    to this process's handlers (the log file), marked with the child's process name."""
    cfg = Config()
    cfg = dataclasses.replace(cfg, devices=dataclasses.replace(
        cfg.devices, motion_port="/dev/ttyNOPE0"))
    got: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record):
            got.append(record)

    keep = Keep(logging.INFO)
    logger = logging.getLogger("sarco_gui.runner")
    logger.addHandler(keep)
    try:
        la = ScanLauncher(cfg, tmp_path, speed=None)
        la.start()
        la.wait(120)
        assert not la.running()
    finally:
        logger.removeHandler(keep)
    msgs = [(r.processName, r.getMessage()) for r in got]
    assert any(p == "sarco-scan" and "did not open" in m and "/dev/ttyNOPE0" in m
               for p, m in msgs), msgs
    assert any(p == "sarco-scan" and m.startswith("scan process") for p, m in msgs), msgs


def test_a_scan_process_log_reaches_this_process_while_it_runs(tmp_path):
    """The records of a whole (short) scan: sent by the child's sender thread as it goes."""
    cfg = fast_twin(Config())  # 3° of sweep, the scan plane near the guide's home: short
    cfg = dataclasses.replace(cfg, scan=dataclasses.replace(cfg.scan, theta_start_deg=-3.0,
                                                            theta_end_deg=0.0),
                              capture=dataclasses.replace(cfg.capture, scan_z_mm=25.0))
    got: list[logging.LogRecord] = []
    ends: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record):
            got.append(record)

    keep = Keep(logging.INFO)
    logger = logging.getLogger("sarco_gui")
    level = logger.level  # INFO here whichever test ran before (one that set up logging, or none)
    logger.setLevel(logging.INFO)
    logger.addHandler(keep)
    try:
        la = ScanLauncher(cfg, tmp_path, speed=None, subscribers=[
            lambda rec: ends.append(rec.state) if isinstance(rec, R.SessionClosed) else None])
        la.start()
        la.wait(600)
        assert not la.running()
    finally:
        logger.removeHandler(keep)
        logger.setLevel(level)
    assert ends == ["done"]
    child = [r.getMessage() for r in got if r.processName == "sarco-scan"]
    assert any("Sweep → Retract" in m for m in child), child
    assert any(m.startswith("opened motion controller") for m in child), child
    assert any(r.processName == "MainProcess" and "ended (exit code 0)" in r.getMessage()
               for r in got)


def test_versions_name_every_library_and_missing_ones(monkeypatch, support):
    monkeypatch.setattr(support, "PACKAGES", support.PACKAGES + (("nothing", ("no-such-dist-x",)),))
    rows = dict(support.versions({"Qt": "6.x"}))
    for name in ("sarco_gui", "Python", "Qt", "PySide6", "numpy", "scipy", "pyqtgraph",
                 "open3d", "pyrealsense2", "pyserial"):
        assert name in rows
    assert rows["numpy"][0].isdigit() and rows["nothing"] == "not installed"


def test_config_text_holds_every_field_and_reads_back(tmp_path, support):
    cfg = Config()
    text = support.config_text(cfg, [("defaults", None), ("--config", tmp_path / "x.toml")])
    assert str(tmp_path / "x.toml") in text
    table = tomllib.loads(text)
    for f in dataclasses.fields(cfg):
        section = getattr(cfg, f.name)
        assert set(table[f.name]) == {g.name for g in dataclasses.fields(section)}
    assert table["scan"]["force_hard_limit_n"] == cfg.scan.force_hard_limit_n
    assert table["scan"]["watchdog_s"] == cfg.scan.watchdog_s


def test_check_devices_on_the_twin_and_a_missing_port(support):
    rows = support.check_devices(fast_twin(Config()))
    assert [r.device for r in rows][-1] == "phantom"
    assert all(r.ok for r in rows) and len(rows) == 5
    cfg = Config()
    cfg = dataclasses.replace(cfg, devices=dataclasses.replace(
        fast_twin(cfg).devices, force_port="/dev/ttyNOPE1"))
    t0 = time.monotonic()
    rows = {r.device: r for r in support.check_devices(cfg)}
    assert time.monotonic() - t0 < 60
    bad = rows["force/torque sensor"]
    assert not bad.ok and bad.state.startswith("FAILED") and "/dev/ttyNOPE1" in bad.state
    assert rows["motion controller"].ok
