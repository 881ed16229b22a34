"""Make the panorama screenshot in docs/: the review's Panorama · CSA page on a bean-curd session.

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python \\
        docs/make_panorama_screenshot.py SESSION_DIR

SESSION_DIR is a saved twin session of the bean-curd phantom (``sarco scan --sim --phantom
bean-curd``); it is copied (without its measurements), and its panorama is built in the copy if
it has none (``sarco panorama``). The page shows the automatic outline of the block, dashed,
waiting for a verdict, and an operator's own outline beside it, clicked as a polygon of 24
vertices along the block's edges (here: on the automatic outline's upper and lower curves),
selected, with its vertices and its area (docs/screenshot-panorama.png). The areas shown are
what the twin's frames give, whatever they are: the screenshot shows the app, not the
outline's accuracy (``benchmarks/`` has that).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PySide6.QtWidgets import QApplication

DOCS = Path(__file__).resolve().parent


def panorama(folder: str, out: Path = DOCS / "screenshot-panorama.png") -> None:
    import sarco_gui.gui.windows.main_window  # noqa: F401 - the app's pyqtgraph options
    from sarco_gui.gui.windows.main_window import save_screenshot
    from sarco_gui.gui.windows.review_window import ReviewWindow
    from sarco_gui.store.panorama_file import load_panorama, make_panorama

    app = QApplication.instance() or QApplication(sys.argv[:1])
    work = Path(tempfile.mkdtemp(prefix="sarco-panorama-shot-")) / Path(folder).name
    shutil.copytree(folder, work, ignore=shutil.ignore_patterns("measurements.jsonl"))
    try:
        if load_panorama(work) is None:
            print("building the panorama …")
            make_panorama(work)
        win = ReviewWindow(work, operator="op A")
        win.resize(1500, 950)
        win.show()
        panel = win.show_panorama()
        for _ in range(10):
            app.processEvents()
            time.sleep(0.02)
        auto = next((s for s in panel.shown if s.kind == "proposal"), None)
        if auto is None:
            raise SystemExit(f"no automatic outline to show: {panel.model.describe()}; "
                             f"{win.statusBar().currentMessage()}")
        # the operator's polygon: 12 clicks along each of the block's two long edges
        poly = auto.polygon
        half = len(poly) // 2
        upper = poly[np.linspace(0, half - 1, 12).round().astype(int)]
        lower = poly[np.linspace(half, len(poly) - 1, 12).round().astype(int)]
        panel.set_tool("polygon")
        panel.set_region(auto.outline.region)
        for xy in np.vstack([upper, lower]):
            panel.view_clicked(_point(xy), False)
        mine = panel.finish_drawing()
        panel.set_tool("select")
        panel.select(mine.id)
        for _ in range(10):
            app.processEvents()
            time.sleep(0.02)
        save_screenshot(win, out)
        print(f"saved {out}: automatic {auto.outline.area_cm2:.2f} cm², the operator's "
              f"{mine.area_cm2:.2f} cm² ({len(mine.polygon_mm)} points)")
        win.close()
    finally:
        shutil.rmtree(work.parent, ignore_errors=True)


def _point(xy):
    from PySide6.QtCore import QPointF

    return QPointF(float(xy[0]), float(xy[1]))


if __name__ == "__main__":
    if len(sys.argv) == 2:
        panorama(sys.argv[1])
    else:
        raise SystemExit(__doc__)
