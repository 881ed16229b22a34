"""GUI test set-up: no scan thread outlives its test (a leaked scan would load the next one)."""

import threading

import pytest


@pytest.fixture(autouse=True)
def _no_scan_thread_left():
    yield  # autouse: torn down after qtbot has closed the test's windows
    for t in threading.enumerate():
        if t.name == "scan":
            t.join(60)
            assert not t.is_alive(), "a scan thread was still running 60 s after its test"
