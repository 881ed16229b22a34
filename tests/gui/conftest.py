"""GUI test set-up: no scan thread outlives its test (a leaked scan would load the next one),
and no Qt object outlives it either, to be destroyed later by whichever thread happens to run
Python's garbage collector."""

import gc
import threading

import pytest


@pytest.fixture(autouse=True)
def _no_scan_thread_left():
    yield  # autouse: torn down after qtbot has closed the test's windows
    for t in threading.enumerate():
        if t.name == "scan":
            t.join(60)
            assert not t.is_alive(), "a scan thread was still running 60 s after its test"
    # Collect the test's Qt wrappers here, in the GUI thread. Left in reference cycles, they
    # were collected later by another thread (a device test's serial reader on the same
    # pytest-xdist worker): ~QObject then waited for a Qt mutex held by the main thread while
    # holding it, which waited for the GIL: a deadlock (seen with py-spy --native).
    gc.collect()
