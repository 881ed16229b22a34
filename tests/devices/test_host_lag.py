"""The twins' clock never runs ahead of a stalled host faster than the world would."""

import threading
import time
from types import SimpleNamespace

from sarco_gui.devices.sim.clock import HOST_LAG_S, SimClock
from sarco_gui.devices.sim.endpoint import FirmwareEndpoint
from sarco_gui.devices.sim.pty import PtyServer


class Quiet(FirmwareEndpoint):
    name = "quiet"

    def on_bytes(self, data: bytes) -> None:  # the host's bytes: not needed here
        pass


def test_a_pty_says_how_long_ago_the_oldest_byte_its_host_has_not_handled_was_written():
    clock = SimClock(speed=None)  # lockstep: the test moves time
    fw = Quiet()
    server = PtyServer(fw, clock)
    try:
        host = SimpleNamespace(connected=True, bytes_in=0)
        server._host = host  # the host's transport, as host_transport() would keep it
        assert server.host_lag_s() == 0.0
        clock.sleep(1.0)
        fw.write(b"x" * 40)  # written at t = 1.0 s
        clock.sleep(0.05)
        fw.write(b"y" * 60)  # at t = 1.05 s
        clock.sleep(0.15)
        assert abs(server.host_lag_s() - 0.2) < 1e-9  # nothing handled yet: since 1.0 s
        host.bytes_in = 40
        assert abs(server.host_lag_s() - 0.15) < 1e-9  # the x's handled: since 1.05 s
        host.bytes_in = 100
        assert server.host_lag_s() == 0.0
        host.connected = False  # a closed port is nobody's backlog
        fw.write(b"z")
        clock.sleep(0.1)
        assert server.host_lag_s() == 0.0
    finally:
        server.close()


def _advance(clock: SimClock, wall_s: float) -> float:
    t0 = clock.now()
    time.sleep(wall_s)
    return clock.now() - t0


def test_the_clock_runs_at_real_time_while_the_host_is_behind():
    clock = SimClock(speed=10.0).start()
    behind = threading.Event()
    clock.register_lag(lambda: 1.0 if behind.is_set() else 0.0)
    try:
        free = _advance(clock, 0.3)
        behind.set()
        held = _advance(clock, 0.3)
        behind.clear()
        again = _advance(clock, 0.3)
    finally:
        clock.stop()
    # 10× while the host keeps up; real time (0.3 s, not 3 s) while it is behind
    assert held < 0.45 < 1.5 < free and again > 1.5, (free, held, again)
    assert clock.held_s > 0.2


def test_a_thread_late_back_to_its_sleep_holds_the_clock_too_and_a_busy_one_does_not():
    clock = SimClock(speed=10.0).start()
    try:
        clock.sleep(0.01)  # this thread paces itself on the clock ...
        stalled = _advance(clock, 0.3)  # ... and then does not come back to it for 0.3 s
        assert stalled < 0.45, stalled
        busy = _advance(clock, 0.6)  # after HOST_GIVE_UP_S it counts as busy: full speed
        assert busy > 2.0, busy
    finally:
        clock.stop()
    assert HOST_LAG_S < 0.05
