"""The real F/T driver against a scripted sensor on a pseudo-terminal pair."""

import os
import time
import tty

import pytest

from sarco_gui.devices.force import ForceSensor
from sarco_gui.devices.force_protocol import encode_frame
from sarco_gui.devices.transport import SerialTransport


@pytest.fixture()
def pty_pair():
    master, slave = os.openpty()
    tty.setraw(slave)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)


def _read_line(fd, timeout=2.0):
    buf, t_end = b"", time.monotonic() + timeout
    while not buf.endswith(b"\n") and time.monotonic() < t_end:
        try:
            buf += os.read(fd, 64)
        except BlockingIOError:
            time.sleep(0.01)
    return buf


def test_start_stream_parse_and_stop(pty_pair):
    master, port = pty_pair
    fs = ForceSensor(SerialTransport(port), rate_hz=250)
    fs.open()
    assert _read_line(master) == b"S250\n"  # the exact start command
    frames = [encode_frame(i, 0, (0.1 * i, 2.5, 0.0), (0.0, 0.0, 0.0)) for i in range(1, 6)]
    bad = bytearray(frames[2])
    bad[10] ^= 0xFF  # corrupt frame 3
    stream = frames[0] + b"\x00garbage" + frames[1] + bytes(bad) + frames[3] + frames[4][:10]
    os.write(master, stream)
    time.sleep(0.2)
    os.write(master, frames[4][10:])
    time.sleep(0.2)
    assert fs.latest.seq == 5 and fs.latest.fy == pytest.approx(2.5)
    assert fs.frames == 4 and fs.lost == 1 and fs.parser.crc_errors == 1
    assert fs.mean_force(10.0)[1] == pytest.approx(2.5)
    fs.close()
    assert _read_line(master) == b"X\n"
