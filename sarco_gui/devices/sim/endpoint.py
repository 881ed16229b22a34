"""The UART side of a firmware twin, whatever carries its bytes to the host.

A :class:`FirmwareEndpoint` is what the firmware simulators subclass: they override
:meth:`~FirmwareEndpoint.on_bytes` (bytes from the host) and call
:meth:`~FirmwareEndpoint.write` (bytes to the host). The faults a cable can have live here, so
every link shows them alike: unplugged (nothing in, nothing out) and garbled (random bytes
corrupted on the way out). The bytes themselves go through a *link* attached with
:meth:`~FirmwareEndpoint.attach`: a pseudo-terminal (:class:`~sarco_gui.devices.sim.pty.PtyServer`,
the faithful one: the host opens it with pyserial) or the in-memory link of
:mod:`sarco_gui.devices.sim.memory` (the same bytes, handed over in the calling thread).

Locking rule for subclasses: never call :meth:`write` while holding a lock that
:meth:`on_bytes` takes (the motion twin's ``_state_lock``): the memory link delivers replies
and status under its own lock, and a host thread holds that lock while it runs ``on_bytes``.
"""

from __future__ import annotations

import random
import threading
from collections.abc import Callable

__all__ = ["FirmwareEndpoint"]

Sink = Callable[[bytes], int]  # hands bytes towards the host, returns how many were taken


def _nowhere(data: bytes) -> int:
    return 0


class FirmwareEndpoint:
    """Base class of the firmware simulators: override :meth:`on_bytes`.

    Attributes
    ----------
    unplugged : bool
        Cable fault: nothing reaches the host and nothing from it reaches the firmware.
    garble_probability : float
        Cable fault: each byte sent to the host is replaced by a random one with this chance.
    bytes_out : int
        Bytes the link took towards the host (the lockstep clock waits for the host to have
        read as many).
    dropped_bytes : int
        Bytes lost on the way out because the link could not take them (a full buffer).
    errors : list of BaseException
        Exceptions raised by :meth:`on_bytes` (firmware bugs), kept for tests to inspect.
    """

    name = "device"

    def __init__(self, seed: int = 0) -> None:
        self.unplugged = False
        self.garble_probability = 0.0
        self.dropped_bytes = 0
        self.bytes_out = 0
        self.errors: list[BaseException] = []
        self.link = None  # the PtyServer or MemoryLink attached, for its port and close()
        self._sink: Sink = _nowhere
        self._rng = random.Random(seed)
        # a leaf lock for the counters: status (clock thread) and replies (a host thread) are
        # written concurrently, and the lockstep clock compares bytes_out with what the host read
        self._count_lock = threading.Lock()

    def attach(self, link, sink: Sink) -> None:
        """Connect a link: ``sink(data)`` carries bytes to the host and says how many it took."""
        self.link, self._sink = link, sink

    @property
    def port(self) -> str:
        """What the host opens (``/dev/pts/N``, or ``memory://name``)."""
        return "" if self.link is None else self.link.port

    # --- to override ----------------------------------------------------------------------
    def on_bytes(self, data: bytes) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # --- I/O ------------------------------------------------------------------------------
    def receive(self, data: bytes) -> None:
        """Bytes from the host, as the link got them: lost on an unplugged cable; a firmware
        exception is kept in ``errors`` (firmware must not die on a bad byte)."""
        if not data or self.unplugged:
            return
        try:
            self.on_bytes(data)
        except Exception as exc:  # noqa: BLE001
            self.errors.append(exc)

    def write(self, data: bytes) -> None:
        """Send bytes to the host; what the link cannot take is lost, like a UART overrun."""
        if self.unplugged:
            return
        if self.garble_probability:
            b = bytearray(data)
            for i in range(len(b)):
                if self._rng.random() < self.garble_probability:
                    b[i] = self._rng.randrange(256)
            data = bytes(b)
        n = self._sink(data)
        with self._count_lock:
            self.bytes_out += n
            self.dropped_bytes += len(data) - n

    def close(self) -> None:
        """Close the link (the twin's own resources: subclasses unregister from the clock)."""
        if self.link is not None:
            self.link.close()
