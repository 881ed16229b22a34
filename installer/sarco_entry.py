"""The frozen bundle's one entry script, behind both of its executables (installer/sarco-gui.spec).

``sarco`` runs the command line, ``sarco-gui`` (or any other name) the desktop application: the
executable's own name decides. ``multiprocessing.freeze_support()`` comes first, before anything
is imported: the scan process, its fork server and the thickness profile's analysis process are
this same executable started again, and they must neither import Qt nor open a window.

From a source checkout, ``python installer/sarco_entry.py --self-test`` runs the desktop
application's self-test the same way (tests/test_selftest.py).
"""

import multiprocessing
import sys
from pathlib import Path


def _name() -> str:
    return Path(sys.executable if getattr(sys, "frozen", False) else sys.argv[0]).stem


if __name__ == "__main__":
    multiprocessing.freeze_support()
    if _name() == "sarco":
        from sarco_gui.cli import main
    else:
        from sarco_gui.gui.main import main
    sys.exit(main())
