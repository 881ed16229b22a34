"""Serial transport handed to the drivers (composition, not inheritance).

Wraps a pyserial port (a device path such as ``/dev/ttyUSB0`` or a simulator's ``/dev/pts/N``,
or any pyserial URL: ``loop://``, ``socket://host:port``) with a reader thread that hands every
chunk of bytes to the driver's callback, so drivers never block the caller to wait for data.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import serial

from sarco_gui.errors import DeviceError

__all__ = ["SerialTransport", "Transport"]


@runtime_checkable
class Transport(Protocol):
    """What a driver needs of its byte pipe: :class:`SerialTransport`, or the twins'
    in-memory link (:class:`sarco_gui.devices.sim.memory.MemoryTransport`)."""

    port: str
    connected: bool
    bytes_in: int

    def open(self, on_data: Callable[[bytes], None],
             on_lost: Callable[[Exception], None] | None = None) -> None: ...

    def write(self, data: bytes) -> None: ...

    def close(self) -> None: ...

    def wait_received(self, total: Callable[[], int], timeout_s: float = 1.0) -> None: ...

log = logging.getLogger(__name__)


class SerialTransport:
    """A byte pipe to a device.

    Parameters
    ----------
    port : str
        Device path or pyserial URL.
    baudrate : int
        Line speed (ignored by pseudo-terminals).
    """

    def __init__(self, port: str, baudrate: int = 921_600) -> None:
        self.port = port
        self.baudrate = baudrate
        self._ser: serial.Serial | None = None
        self._thread: threading.Thread | None = None
        self._on_data: Callable[[bytes], None] | None = None
        self._on_lost: Callable[[Exception], None] | None = None
        self._wlock = threading.Lock()
        self.connected = False
        self.bytes_in = 0  # bytes received and handed to the driver

    def open(self, on_data: Callable[[bytes], None],
             on_lost: Callable[[Exception], None] | None = None) -> None:
        """Open the port and start delivering received bytes to ``on_data`` (reader thread)."""
        try:
            self._ser = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=0.02,
                                              write_timeout=1.0, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceError(f"cannot open serial port {self.port}: {exc}") from None
        self._on_data, self._on_lost = on_data, on_lost
        self.connected = True
        self._thread = threading.Thread(target=self._read_loop, name=f"rx {self.port}",
                                        daemon=True)
        self._thread.start()

    def _read_loop(self) -> None:
        ser = self._ser
        while self.connected and ser is not None:
            try:
                data = ser.read(max(1, ser.in_waiting))
            except (serial.SerialException, OSError, TypeError) as exc:
                if self.connected:
                    self.connected = False
                    log.warning("serial port %s lost: %s", self.port, exc)
                    if self._on_lost:
                        self._on_lost(exc)
                return
            if data and self._on_data is not None:
                try:
                    self._on_data(data)
                except Exception:  # noqa: BLE001 - a driver bug must not kill the reader
                    log.exception("driver callback failed on %d bytes from %s", len(data),
                                  self.port)
                self.bytes_in += len(data)

    def wait_received(self, total: Callable[[], int], timeout_s: float = 1.0) -> None:
        """Wait (wall clock) until ``bytes_in`` reaches ``total()``: the lockstep clock calls
        this so the driver has handled every byte a twin wrote before time moves on."""
        deadline = time.monotonic() + timeout_s
        while self.connected and self.bytes_in < total():
            if time.monotonic() > deadline:
                log.warning("%s: host is %d bytes behind the twin", self.port,
                            total() - self.bytes_in)
                return
            time.sleep(0.00005)

    def write(self, data: bytes) -> None:
        if not self.connected or self._ser is None:
            raise DeviceError(f"serial port {self.port} is not open")
        try:
            with self._wlock:
                self._ser.write(data)
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"cannot write to {self.port}: {exc}") from None

    def close(self) -> None:
        self.connected = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1)
        if self._ser is not None:
            try:
                self._ser.close()
            except (serial.SerialException, OSError):
                pass
        self._ser = None
