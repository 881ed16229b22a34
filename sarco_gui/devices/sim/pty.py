"""A pseudo-terminal that a firmware twin listens on, as a real device's UART would.

The host side opens ``port`` (``/dev/pts/N``) with pyserial exactly as it opens a USB-serial
adapter; the server reads the master end in its own thread and hands the bytes to the
firmware's :meth:`~sarco_gui.devices.sim.endpoint.FirmwareEndpoint.receive`, and writes what
the firmware sends to the master end. This is the faithful link (the app and ``sarco scan
--sim`` use it): the host's bytes cross a real tty, its reader thread and pyserial.
"""

from __future__ import annotations

import errno
import fcntl
import math
import os
import select
import struct
import termios
import threading
import time
import tty
from collections import deque

import numpy as np

from sarco_gui.config import SimSerialConfig
from sarco_gui.devices.sim.clock import SimClock
from sarco_gui.devices.sim.endpoint import FirmwareEndpoint
from sarco_gui.devices.transport import SerialTransport
from sarco_gui.errors import DeviceError

__all__ = ["PtyServer", "UsbSerialDelay"]


class PtyServer:
    """Serve ``endpoint`` on a new pseudo-terminal; the host opens :attr:`port`.

    In lockstep mode (``clock.lockstep``) the clock waits after each ``sleep`` until the host
    has read what the twin wrote: first until the pty is drained (:meth:`wait_drained`), and
    once :meth:`host_transport` has made the host's transport, until that transport has handed
    every byte to its driver (:meth:`SerialTransport.wait_received`) and the twin has heard
    every byte the host wrote (:meth:`wait_heard`: a command that gets no reply, such as the
    force sensor's ``S500``, then takes effect before simulated time moves on, as it would on
    the wire). In the real-time modes
    the clock asks :meth:`host_lag_s` instead: how long ago the oldest byte the host's driver
    has not yet handled was written (the clock then runs no faster than real time).
    """

    kind = "pty"

    def __init__(self, endpoint: FirmwareEndpoint, clock: SimClock,
                 serial: SimSerialConfig | None = None, seed: int = 0) -> None:
        self.endpoint, self.clock = endpoint, clock
        self.adapter = (UsbSerialDelay(serial, clock, self._write, endpoint, seed)
                        if serial else None)
        self._fd_lock = threading.Lock()  # the serving thread's select/read against vanish()
        self._master: int | None = None
        self._slave: int | None = None
        self._new_pty()
        self.vanished = False
        self._skip = 0  # bytes written to the host that a vanished pty took with it
        self._heard = 0  # bytes from the host handed to the firmware
        self._skip_in = 0  # bytes the host wrote into a vanished pty
        self._host_idle = False
        self._wlock = threading.Lock()
        self._running = True
        self._sync = self.wait_drained
        self._host: SerialTransport | None = None  # the host's, for the lag probe
        self._host_tr: SerialTransport | None = None  # the host's, whatever the clock
        self._written = 0  # bytes the pty took towards the host
        self._base = 0  # of those, the ones written before the host's transport opened
        self._marks: deque[tuple[int, float]] = deque(maxlen=20_000)  # (written, sim t)
        endpoint.attach(self, self.adapter.write if self.adapter else self._write)
        clock.register_sync(self._sync)
        self._thread = threading.Thread(target=self._serve, name=f"{endpoint.name}-pty",
                                        daemon=True)
        if self.adapter is not None:
            self.adapter.reply_thread = self._thread
        self._thread.start()

    def _new_pty(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: bytes pass as they are
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)

    def _close_fds(self) -> None:
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    def vanish(self) -> None:
        """The adapter is pulled out: the pty closes (the host's reads fail), the firmware's
        bytes go nowhere and it hears nothing."""
        with self._fd_lock, self._wlock:
            self.vanished = True
            self._close_fds()

    def reappear(self) -> str:
        """Plugged back in: a new pty, usually under a new path (returned; :attr:`port`).
        What the host had not read when the old one vanished is lost, as on the real line."""
        with self._fd_lock, self._wlock:
            if self.vanished:
                self._new_pty()
                self.vanished = False
            tr = self._host_tr
            self._skip = self._written - (tr.bytes_in if tr is not None else 0)
            self._base = self._written - (tr.bytes_in if tr is not None else 0)
            self._skip_in = (tr.bytes_written if tr is not None else 0) - self._heard
            self._marks.clear()
        return self.port

    def _current_path(self, _spec: str) -> str:
        """The path the host opens: none while vanished, as a pulled adapter's device node is
        gone — the kernel may give the old pty's number to another process's new pty
        meanwhile, and a host reopening the old path would take that one (seen: a test's
        reopening transport held another test's motion port)."""
        if self.vanished:
            raise DeviceError(f"{self.port}: not plugged in")
        return self.port

    def host_transport(self, baudrate: int, reopen_s: float = 0.0) -> SerialTransport:
        """The host's transport to this pty (pyserial, with its reader thread); with
        ``reopen_s`` it reopens the pty's current path after :meth:`vanish`."""
        tr = SerialTransport(self.port, baudrate, reopen_s=reopen_s, resolve=self._current_path)
        self._host_tr = tr
        if self.clock.lockstep:
            # the host's driver handles each step's bytes before simulated time moves on (the
            # bytes the pty took: a USB-serial delay holds the rest back)
            self.clock.unregister(self._sync)

            def sync() -> None:
                tr.wait_received(lambda: self._written - self._skip)
                self.wait_heard(tr)
            self._sync = sync
            self.clock.register_sync(self._sync)
        else:
            self._base = self._written - self.pending_out()  # what is left is the host's
            self._host = tr
            self.clock.register_lag(self.host_lag_s)
        return tr

    def host_lag_s(self) -> float:
        """Simulated seconds since the oldest byte the host's driver has not handled yet was
        written (0 when it has handled everything, or has no open transport)."""
        tr = self._host
        if tr is None or not tr.connected:
            return 0.0
        done, marks = self._base + tr.bytes_in, self._marks
        while marks and marks[0][0] <= done:
            marks.popleft()
        return self.clock.now() - marks[0][1] if marks else 0.0

    def wait_heard(self, tr: SerialTransport, timeout_s: float = 1.0) -> None:
        """Wait (wall clock) until the firmware has been handed every byte ``tr`` wrote."""
        deadline = time.monotonic() + timeout_s
        while (not self.vanished and tr.connected
               and self._heard < tr.bytes_written - self._skip_in):
            if time.monotonic() > deadline:
                return
            time.sleep(0.00005)

    def pending_out(self) -> int:
        """Bytes written to the host that it has not read yet."""
        if self._slave is None:
            return 0
        try:
            return struct.unpack("i", fcntl.ioctl(self._slave, termios.FIONREAD, b"\0" * 4))[0]
        except OSError:
            return 0

    def wait_drained(self, timeout_s: float = 0.5) -> None:
        """Wait (wall clock) until the host has read everything; give up after ``timeout_s``
        and stop waiting while nobody reads (a port that no host has opened)."""
        if self.endpoint.unplugged:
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

    def _write(self, data: bytes) -> int:
        """The endpoint's sink: into the master end; a full buffer loses bytes (an overrun)."""
        if not self._running:
            return 0
        with self._wlock:
            if self._master is None:  # vanished: nobody to take them
                return 0
            try:
                n = os.write(self._master, data)
            except BlockingIOError:
                return 0
            except OSError as exc:
                if exc.errno not in (errno.EIO, errno.EBADF):
                    raise
                return 0
            self._written += n
            if self._host is not None:  # only the real-time clock's lag probe reads them
                self._marks.append((self._written, self.clock.now()))
            return n

    def _serve(self) -> None:
        while self._running:
            # under the lock: vanish() cannot close the fd (and a new file take its number)
            # between the select and the read
            with self._fd_lock:
                fd = self._master
                if fd is None:
                    data = b""
                else:
                    try:
                        ready, _, _ = select.select([fd], [], [], 0.02)
                        data = os.read(fd, 4096) if ready else b""
                    except BlockingIOError:
                        data = b""
                    except (OSError, ValueError):
                        if not self.vanished:
                            return
                        data = b""
            if fd is None:
                time.sleep(0.02)
            elif data:
                self.endpoint.receive(data)
                self._heard += len(data)

    def close(self) -> None:
        if self.adapter is not None:
            self.adapter.close()
        self.clock.unregister(self._sync)
        self.clock.unregister_lag(self.host_lag_s)
        self._running = False
        self._thread.join(timeout=1)
        with self._fd_lock, self._wlock:
            self._close_fds()


class UsbSerialDelay:
    """What a USB-serial adapter does to the bytes a device sends: each message reaches the
    host's tty ``latency_ms`` later (uniform between the two bounds: FTDI's latency timer
    holds a short message for up to 16 ms, 1 ms at its lowest setting), and with
    ``stall_probability`` a message is held 50 – 100 ms longer (a busy USB host controller or
    hub); messages never overtake each other, so a stall holds back everything behind it.
    Simulated time, stepped by the clock; the endpoint is told the adapter took every byte
    (its buffer is far larger than a message)."""

    STALL_MS = (50.0, 100.0)

    def __init__(self, cfg: SimSerialConfig, clock: SimClock, sink,
                 endpoint: FirmwareEndpoint, seed: int = 0) -> None:
        self.cfg, self.clock, self.sink, self.endpoint = cfg, clock, sink, endpoint
        self._rng = np.random.default_rng(seed + 7)
        self._q: deque[tuple[float, bytes]] = deque()
        self._lock = threading.Lock()
        self._last = 0.0
        self.stalls = 0
        self.reply_thread: threading.Thread | None = None  # the thread replies are written in
        clock.register(self._release)

    def write(self, data: bytes) -> int:
        if self.clock.lockstep and threading.current_thread() is self.reply_thread:
            # lockstep: a reply to the host's command while the host waits for it in wall
            # time and simulated time stands still — it (and what is queued before it) goes
            # now; the latency applies to the streams, which simulated time carries
            self._release(math.inf, 0.0)
            return self.sink(data)
        lo, hi = self.cfg.latency_ms
        delay = self._rng.uniform(lo, hi) if hi > lo else lo
        if self._rng.random() < self.cfg.stall_probability:
            delay += self._rng.uniform(*self.STALL_MS)
            self.stalls += 1
        with self._lock:
            self._last = max(self.clock.now() + delay / 1000.0, self._last)
            self._q.append((self._last, data))
        return len(data)

    def _release(self, t: float, dt: float) -> None:
        while True:
            with self._lock:
                if not self._q or self._q[0][0] > t + 1e-9:
                    return
                _, data = self._q.popleft()
            lost = len(data) - self.sink(data)
            if lost:  # the tty's buffer was full: an overrun, as at the UART
                self.endpoint.dropped_bytes += lost

    def close(self) -> None:
        self.clock.unregister(self._release)
