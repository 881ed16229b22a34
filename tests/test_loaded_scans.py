"""The loaded-scans benchmark's smoke run, in a file of its own: the longest of the benchmark
smoke tests, so that pytest-xdist can run it beside the others."""

from tests.test_benchmarks import _assert_met, _bench


def test_loaded_scans_quick_a_gui_scan_beside_busy_cores_ends_done_with_every_frame():
    """The app itself, at --speed 4, while a busy process per core competes for the CPU (the
    old watchdogs faulted on this within seconds: 'no data from the force sensor for 0.12 s')."""
    out = _bench("loaded_scans.py", timeout=600)
    _assert_met(out, ["scans at --speed 4 that end Done", "frames dropped at --speed 4"], [])
