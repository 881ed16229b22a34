"""Running a scan: in this process (:func:`run_scan`, the CLI), or in a child process for the
window (:class:`ScanLauncher`), with a typed pipe between them (Qt-free).

``ScanLauncher`` (the window's side) starts :func:`child.scan_child` in a spawned process and
talks to it only in :mod:`messages`. See docs/architecture.md for why the scan has its own
process.
"""

from sarco_gui.runner.headless import reuse_fit, run_scan
from sarco_gui.runner.launcher import ScanLauncher

__all__ = ["ScanLauncher", "reuse_fit", "run_scan"]
