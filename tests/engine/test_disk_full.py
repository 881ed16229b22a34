"""A sessions folder on a filesystem that fills up mid-sweep (a real ENOSPC from a small
tmpfs): the scan ends in a fault that names the write that failed, the probe retracts, and
everything written before is still readable."""

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sarco_gui import records as R
from sarco_gui.config import Config
from sarco_gui.records import FaultKind, Outcome, State
from sarco_gui.runner import run_scan
from sarco_gui.store.session import RESERVE_NAME
from sarco_gui.store.summary import summarize
from tests.engine.test_cli_scan import _short_config
from tests.engine.test_steps import SHORT, config, in_sweep_after, when
from tests.fakes import instant_devices
from tests.tmpfs import tmpfs

SARCO = str(Path(sys.executable).with_name("sarco"))


@pytest.fixture
def small_disk(tmp_path):
    """A 48 MiB tmpfs (root only: these machines and CI run as root): room for the 8 clouds
    (about 15 MiB) and the first frames; the tests fill the rest when they choose."""
    with tmpfs(tmp_path / "disk", "size=48m") as d:
        yield d


def fill(disk: Path, session: Path) -> int:
    """Take every free byte of ``disk`` (fallocate, in one go where it can), but nothing the
    session writer gives back: the bytes taken.

    While the scan writes beside it, the free space can shrink between the count and the
    fallocate: count again and retry, then take what is left in blocks. Each try first checks
    that the writer still holds its reserve (``.space-reserve``): once it is gone the writer's
    own write has failed — the disk was full — and the room it freed is for the closing
    session.json, which a filler that went on would take (the run then ends "interrupted")."""
    reserve = session / RESERVE_NAME
    taken = 0
    with open(disk / "filler.bin", "wb") as f:
        for _ in range(20):
            if not reserve.exists():
                return taken
            st = os.statvfs(disk)
            free = st.f_bavail * st.f_frsize
            try:
                os.posix_fallocate(f.fileno(), 0, taken + free)
                return taken + free
            except OSError:
                continue
        block = b"\0" * (1 << 16)
        f.seek(0, os.SEEK_END)
        while reserve.exists():
            try:
                k = os.write(f.fileno(), block)
            except OSError:
                break
            taken += k
            if k < len(block):
                break
    return taken


def test_a_full_disk_mid_sweep_is_a_fault_that_names_the_write_and_retracts(small_disk):
    devs = instant_devices()
    recs = []
    folder = small_disk / "session"
    filled = when(in_sweep_after(3.0), lambda r: fill(small_disk, folder))
    eng = run_scan(devs, config(**SHORT), folder, subscribers=(recs.append, filled))
    state, reason = eng.outcome
    assert filled.done
    assert state == Outcome.FAULT, reason
    assert "could not be saved" in reason and "No space left on device" in reason
    assert str(folder) in reason and "cannot write " in reason  # which file, where
    faults = [r for r in recs if isinstance(r, R.FaultRecord)]
    assert [f.kind for f in faults] == [FaultKind.WRITER]
    moves = [c for c in devs.motion.commands if c[0] == "MOVE" and "r" in c[1]]
    assert moves[-1][1]["r"] == Config().scan.retract_r_mm  # the last r commanded: retracted
    assert devs.motion.pos["r"] >= Config().scan.retract_r_mm - 1.0
    # the session was closed as far as the disk allowed: session.json says what happened
    meta = json.loads((folder / "session.json").read_text())
    assert meta["state"] == "fault" and "No space left" in meta["writer_error"]
    s = summarize(folder)
    assert s["state"] == "fault" and s["n_frames"] > 0
    assert not [p for p in s["problems"] if "missing" in p]  # every frame named is there
    frames_before = [r for r in recs if isinstance(r, R.FrameRecord)
                     and r.t_s < filled.done[0].t_s]
    assert s["n_frames"] >= len(frames_before) - 10  # at most the last second's lost


def test_sarco_scan_on_a_disk_that_fills_up_exits_with_the_fault_status(small_disk, tmp_path):
    cfg = _short_config(tmp_path)
    folder = small_disk / "session"
    p = subprocess.Popen([SARCO, "scan", "--sim", "--speed", "max", "--config", str(cfg),
                          "--out", str(folder)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    filled = threading.Event()

    def fill_when_sweeping():
        deadline = time.monotonic() + 600
        while p.poll() is None and time.monotonic() < deadline:
            f = folder / "frames.csv"
            if f.exists() and f.read_text().count("\n") > 10:
                fill(small_disk, folder)
                filled.set()
                return
            time.sleep(0.05)
    t = threading.Thread(target=fill_when_sweeping, daemon=True)
    t.start()
    out, err = p.communicate(timeout=900)
    assert filled.is_set(), "the scan never reached the sweep"
    assert p.returncode == 4, (p.returncode, out[-2000:], err[-2000:])
    assert "No space left on device" in out and "cannot write" in out
    assert "internal error" not in err
    r = subprocess.run([SARCO, "session", "summary", str(folder), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["state"] == "fault" and s["n_frames"] >= 10 and s["n_clouds"] == 8  # before the fill
    assert State.SWEEP in [t["to"] for t in json.loads(
        (folder / "session.json").read_text())["transitions"]]
