"""A session being written now reads "recording", not "interrupted": the writer holds a flock on
the session's lock file while it is open; a killed writer's lock is released by the kernel."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sarco_gui import records as R
from sarco_gui.store import session as S
from sarco_gui.store.catalog import list_sessions, open_session
from sarco_gui.store.session import SessionWriter
from sarco_gui.store.summary import summarize

ROOT = Path(__file__).resolve().parents[2]


def _start(writer):
    writer(R.SessionStarted(0.0, "abc123", {"subject": "s1", "operator": "op"}))


def test_an_open_writer_reads_recording_then_its_closed_state(tmp_path):
    folder = tmp_path / "20261215-040000_s1_abc123"
    writer = SessionWriter(folder)
    _start(writer)
    try:
        [info] = list_sessions(tmp_path)
        assert info.state == "recording" and "recording" in info.reason
        assert summarize(folder)["state"] == "recording"
        assert "still recording" in open_session(folder).problems[0]
        assert S.is_recording(folder)
    finally:
        writer(R.SessionClosed(1.0, "aborted", "operator pressed Abort"))
    assert not S.is_recording(folder) and not (folder / S.LOCK_NAME).exists()
    [info] = list_sessions(tmp_path)
    assert (info.state, info.reason) == ("aborted", "operator pressed Abort")


_WRITER = """
import sys, time
from pathlib import Path
from sarco_gui import records as R
from sarco_gui.store.session import SessionWriter
w = SessionWriter(Path(sys.argv[1]))
w(R.SessionStarted(0.0, "dead01", {"subject": "s2"}))
print("open", flush=True)
time.sleep(600)
"""


def test_a_killed_writer_reads_interrupted(tmp_path):
    folder = tmp_path / "20261215-040100_s2_dead01"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-c", _WRITER, str(folder)], env=env,
                         stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "open"
        assert list_sessions(tmp_path)[0].state == "recording"  # another process's lock
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.wait(30)
        p.stdout.close()
    deadline = time.monotonic() + 5
    while list_sessions(tmp_path)[0].state == "recording" and time.monotonic() < deadline:
        time.sleep(0.05)
    [info] = list_sessions(tmp_path)
    assert info.state == "interrupted" and "killed or crashed" in info.reason
    assert summarize(folder)["state"] == "interrupted"
    assert (folder / S.LOCK_NAME).exists()  # left behind by the kill, but no longer locked


def test_two_writers_cannot_share_a_session_folder(tmp_path):
    folder = tmp_path / "20261215-040200_s3_abc123"
    w = SessionWriter(folder)
    try:
        with pytest.raises(S.SessionWriteError, match="another session writer"):
            SessionWriter(folder)
    finally:
        w.close()


def test_a_file_system_without_flock_still_records(tmp_path, monkeypatch):
    """Some network mounts refuse flock: the scan records all the same (no lock, so while it
    runs the session reads as interrupted, as before there was a lock)."""
    import errno

    def no_locks(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(S.fcntl, "flock", no_locks)
    folder = tmp_path / "20261215-040300_s4_abc123"
    w = SessionWriter(folder)
    _start(w)
    assert not (folder / S.LOCK_NAME).exists()
    assert list_sessions(tmp_path)[0].state == "interrupted"
    w(R.SessionClosed(1.0, "done", "scan complete"))
    assert list_sessions(tmp_path)[0].state == "done"
