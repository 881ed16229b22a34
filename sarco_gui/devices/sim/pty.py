"""A pseudo-terminal that a firmware simulator listens on, as a real device's UART would.

The host side opens ``port`` (``/dev/pts/N``) with pyserial exactly as it opens a USB-serial
adapter; the simulator reads and writes the master end. Faults a cable can have are built in:
unplugged (nothing in, nothing out) and garbled (random bytes corrupted on the way out).
"""

from __future__ import annotations

import errno
import fcntl
import os
import random
import select
import struct
import termios
import threading
import time
import tty

__all__ = ["PtyDevice"]


class PtyDevice:
    """Base class of the firmware simulators: override :meth:`on_bytes`."""

    name = "device"

    def __init__(self, seed: int = 0) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: bytes pass as they are
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self.unplugged = False
        self.garble_probability = 0.0
        self.dropped_bytes = 0
        self.errors: list[BaseException] = []  # firmware bugs, kept for tests to inspect
        self._host_idle = False
        self.bytes_out = 0  # bytes handed to the host side (for lockstep synchronisation)
        self._rng = random.Random(seed)
        self._wlock = threading.Lock()
        self._running = True
        self._thread = threading.Thread(target=self._serve, name=f"{self.name}-pty", daemon=True)
        self._thread.start()

    def pending_out(self) -> int:
        """Bytes written to the host that it has not read yet."""
        try:
            return struct.unpack("i", fcntl.ioctl(self._slave, termios.FIONREAD, b"\0" * 4))[0]
        except OSError:
            return 0

    def wait_drained(self, timeout_s: float = 0.5) -> None:
        """Wait (wall clock) until the host has read everything; give up after ``timeout_s``
        and stop waiting while nobody reads (a port that no host has opened)."""
        if self.unplugged:
            return
        if self._host_idle:
            self._host_idle = self.pending_out() > 0
            return
        deadline = time.monotonic() + timeout_s
        while self.pending_out() > 0:
            if time.monotonic() > deadline:
                self._host_idle = True
                return
            time.sleep(0.0001)

    # --- to override ----------------------------------------------------------------------
    def on_bytes(self, data: bytes) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # --- I/O ------------------------------------------------------------------------------
    def write(self, data: bytes) -> None:
        """Send bytes to the host; when its buffer is full they are lost, like a UART overrun."""
        if self.unplugged or not self._running:
            return
        if self.garble_probability:
            b = bytearray(data)
            for i in range(len(b)):
                if self._rng.random() < self.garble_probability:
                    b[i] = self._rng.randrange(256)
            data = bytes(b)
        with self._wlock:
            try:
                n = os.write(self._master, data)
                self.bytes_out += n
                self.dropped_bytes += len(data) - n
            except BlockingIOError:
                self.dropped_bytes += len(data)
            except OSError as exc:
                if exc.errno not in (errno.EIO, errno.EBADF):
                    raise

    def _serve(self) -> None:
        while self._running:
            try:
                ready, _, _ = select.select([self._master], [], [], 0.05)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError:
                return
            if data and not self.unplugged:
                try:
                    self.on_bytes(data)
                except Exception as exc:  # noqa: BLE001 - firmware must not die on a bad byte
                    self.errors.append(exc)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
