"""The real motion driver against a scripted controller on a pseudo-terminal pair: the exact
bytes it sends, and how it takes replies, errors, silence and a lost line (PyMeasure-style
expected exchange: an unconsumed expectation fails the test)."""

import os
import threading
import tty

import pytest

from sarco_gui.devices.motion import MotionController
from sarco_gui.devices.motion_protocol import encode
from sarco_gui.devices.transport import SerialTransport
from sarco_gui.errors import DeviceError


class Scripted:
    def __init__(self, exchange):
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.port = os.ttyname(slave)
        self._slave = slave
        self.exchange = list(exchange)  # (expected bytes, reply bytes or None)
        self.unexpected = []
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        buf = b""
        while self.exchange:
            try:
                buf += os.read(self.master, 1024)
            except OSError:
                return
            while b"\n" in buf and self.exchange:
                line, buf = buf.split(b"\n", 1)
                want, reply = self.exchange[0]
                if line + b"\n" != want:
                    self.unexpected.append(line)
                    continue
                self.exchange.pop(0)
                if reply:
                    os.write(self.master, reply)

    def close(self):
        os.close(self.master)
        os.close(self._slave)


def test_exact_bytes_replies_and_errors():
    dev = Scripted([
        (encode("#1 PING"), encode("#1 OK fake-mc 0.1")),
        (encode("#2 ENABLE"), encode("#2 OK")),
        (encode("#3 MOVE theta=-40.0000 psi=2.5000"), encode("#3 OK")),
        (encode("#4 MOVE theta=99.0000"), encode("#4 ERR LIMIT theta=99 outside -60..60")),
        (encode("#5 STOP"), None),  # lost reply: the driver retries once with a new seq
        (encode("#6 STOP"), encode("#6 OK")),
    ])
    mc = MotionController(SerialTransport(dev.port), reply_timeout_s=0.3)
    try:
        mc.open()
        assert mc.firmware == "fake-mc 0.1"
        mc.enable()
        mc.move(theta=-40, psi=2.5)
        with pytest.raises(DeviceError, match="refused MOVE: LIMIT theta=99"):
            mc.move(theta=99)
        mc.stop()
        assert mc.stats.retries == 1
        assert dev.exchange == [] and dev.unexpected == []
    finally:
        mc.close()
        dev.close()


def test_silence_is_a_clear_error():
    dev = Scripted([(encode("#1 PING"), None), (encode("#2 PING"), None)])
    mc = MotionController(SerialTransport(dev.port), reply_timeout_s=0.1)
    try:
        with pytest.raises(DeviceError, match="did not answer PING"):
            mc.open()
    finally:
        mc.close()
        dev.close()


def test_status_stream_counts_corrupt_and_lost_lines():
    dev = Scripted([(encode("#1 PING"), encode("#1 OK fake"))])
    mc = MotionController(SerialTransport(dev.port), reply_timeout_s=0.3)
    try:
        mc.open()
        line = "!S {} 10 1 2 3 4 0 0 0 0 3 NONE"
        data = encode(line.format(1)) + encode(line.format(2))[:-5] + b"ZZ\n" + \
            encode(line.format(5)) + b"\x00\xff garbage\n"
        os.write(dev.master, data)
        for _ in range(100):
            if mc.status is not None and mc.status.tick == 5:
                break
            threading.Event().wait(0.01)
        assert mc.status.tick == 5 and mc.status.r_mm == 2.0
        assert mc.stats.lost == 3 and mc.stats.corrupted >= 2
    finally:
        mc.close()
        dev.close()


def test_unopenable_port():
    with pytest.raises(DeviceError, match="cannot open serial port /dev/nonexistent"):
        MotionController(SerialTransport("/dev/nonexistent")).open()
