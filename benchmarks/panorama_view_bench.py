"""Panorama view benchmark: the time of one pan or zoom redraw of the review's panorama page.

    python benchmarks/panorama_view_bench.py            # 60 pans and 60 zooms
    python benchmarks/panorama_view_bench.py --quick    # 15 of each
    python benchmarks/panorama_view_bench.py --check    # exit 1 if a target is missed

A synthetic session with a 1000 × 800 panorama (speckle, its coverage a sector) and outlines
on it — three automatic ones of 600 points (proposals, dashed), a freehand one of 400 and two
clicked polygons of the operator's — is opened in the review window (1400 × 900) on its
Panorama page. One redraw is: the range moved (a pan by a tenth of the view, or a zoom by
1.25 about the centre, alternately), the view's repaint, and one event-loop pass for what
pyqtgraph defers. The baseline, measured in the same run and the same window, is the same
redraw of the empty view (the image and the outlines hidden). Target: ≤ 50 ms per redraw
(p95), a timing target; what is drawn is load-independent.

Runs under Xvfb with the xcb platform when ``xvfb-run`` is there (the script re-executes
itself under it), else offscreen.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _targets import Targets  # noqa: E402

target = Targets()
_MARK = "SARCO_PANORAMA_BENCH_XVFB"
SHAPE = (800, 1000)  # rows, columns
PIXEL_MM = 0.1
TARGET_MS = 50.0


def _under_xvfb(argv: list[str]) -> int | None:
    if os.environ.get(_MARK) or shutil.which("xvfb-run") is None:
        return None
    env = dict(os.environ, QT_QPA_PLATFORM="xcb", **{_MARK: "1"})
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1600x1000x24", sys.executable,
           str(Path(__file__).resolve()), *argv]
    return subprocess.call(cmd, env=env)


def _session(folder: Path) -> Path:
    """A closed session of 4 frames (the review needs one) and a 1000 × 800 panorama."""
    from PIL import Image

    from sarco_gui import records as R
    from sarco_gui.store.session import SessionWriter

    w = SessionWriter(folder)
    w(R.SessionStarted(0.0, "bench1", {"subject": "bench", "operator": "op",
                                       "simulated": {"phantom": "bean-curd"}}))
    for k in range(40):
        w(R.TelemetryRecord(0.05 * k, "Sweep", 150.0, 60.0, -2.0 + 0.1 * k, 0.0, 2.5, 2.5))
    rng = np.random.default_rng(0)
    for k in range(4):
        w(R.FrameRecord(0.5 * k, k + 1, -2.0 + k, 0.0, 60.0, 2.5,
                        rng.integers(0, 255, (160, 96), dtype=np.uint8), (0.2, 0.25)))
    w(R.SessionClosed(2.0, "done", "scan complete"))
    w.close()
    rows, cols = SHAPE
    x0, y0 = -50.0, 40.0  # the centre of pixel (0, 0), mm
    c, r = np.meshgrid(np.arange(cols), np.arange(rows))
    x, y = x0 + c * PIXEL_MM, y0 - r * PIXEL_MM
    rad = np.hypot(x, y + 60.0)
    ang = np.degrees(np.arctan2(x, y + 60.0))
    speckle = rng.gamma(2.0, 25.0, SHAPE)
    layers = np.where((rad > 85) & (rad < 92), 120.0, 0.0) + np.where(rad > 98, 80.0, 0.0)
    image = np.clip(speckle + layers, 0, 255).astype(np.uint8)
    covered = (rad < 100) & (rad > 20) & (np.abs(ang) < 40)
    la = np.dstack([image, np.where(covered, 255, 0).astype(np.uint8)])
    Image.fromarray(la, "LA").save(folder / "panorama.png")

    def band(r_in, r_out, n):
        a = np.radians(np.linspace(-35, 35, n // 2))
        out = np.c_[r_out * np.sin(a), -60 + r_out * np.cos(a)]
        back = np.c_[r_in * np.sin(a), -60 + r_in * np.cos(a)][::-1]
        return np.vstack([out, back]).round(3).tolist()

    outlines = {"subcutaneous fat": band(92.5, 97.5, 600), "rectus femoris": band(70, 84.5, 600),
                "vastus intermedius": band(45, 69.5, 600)}
    meta = {"format": "sarco panorama 1", "origin_mm": [x0, y0], "pixel_mm": PIXEL_MM,
            "shape": list(SHAPE), "z_mm": 150.0, "compounding": "benchmark",
            "n_frames": 4, "n_frames_used": 4, "frames_left_out": {},
            "calibration": {"source": "nominal"}, "built_at": "bench",
            "outline_algorithm": "csa 1.0", "subject": "thigh", "outlines": outlines,
            "areas_cm2": {k: 0.0 for k in outlines}}
    (folder / "panorama.json").write_text(json.dumps(meta), encoding="utf-8")
    from sarco_gui.store.measurements import MeasurementBook

    book = MeasurementBook(folder, "op A")
    a = np.radians(np.linspace(-30, 30, 200))  # a freehand trace of 400 points
    book.add_outline("custom", np.vstack([np.c_[88 * np.sin(a), -60 + 88 * np.cos(a)],
                                          np.c_[86 * np.sin(a), -60 + 86 * np.cos(a)][::-1]]),
                     label="septum")
    book.add_outline("rectus femoris", [(-20, 8), (0, 10), (20, 8), (20, -5), (0, -3),
                                        (-20, -5)])
    book.add_outline("vastus intermedius", [(-10, -20), (10, -20), (10, -10), (-10, -10)])
    return folder


def _redraws(app, panel, reps: int) -> np.ndarray:
    """``reps`` pans and ``reps`` zooms, alternately: ms each."""
    vb, vp = panel.vb, panel.plot.viewport()
    out = []
    for k in range(2 * reps + 4):
        (x0, x1), _ = vb.viewRange()
        t0 = time.perf_counter()
        if k % 2:
            vb.scaleBy((1 / 1.25, 1 / 1.25) if (k // 2) % 2 else (1.25, 1.25))
        else:
            vb.translateBy(x=(x1 - x0) / 10 * (1 if (k // 4) % 2 else -1))
        vp.repaint()  # paint now, not at the next event-loop pass
        app.processEvents()  # and what pyqtgraph defers
        if k >= 4:  # the first redraws warm the caches
            out.append((time.perf_counter() - t0) * 1000)
    return np.array(out)


def _report(label: str, ms: np.ndarray) -> None:
    print(f"  {label:<34} mean {ms.mean():6.2f} ms  median {np.median(ms):6.2f} ms  "
          f"p95 {np.percentile(ms, 95):6.2f} ms  max {ms.max():6.2f} ms")


def bench(app, quick: bool, tmp: Path) -> None:
    import sarco_gui.gui.windows.main_window  # noqa: F401 - the app's pyqtgraph options
    from sarco_gui.gui.windows.review_window import ReviewWindow

    print("\n== panorama view: one pan or zoom redraw (1000 × 800 panorama with outlines) ==")
    folder = _session(tmp / "20261220-120000_bench_bench1")
    win = ReviewWindow(folder, operator="op A")
    win.resize(1400, 900)
    win.show()
    panel = win.show_panorama()
    for _ in range(20):
        app.processEvents()
        time.sleep(0.01)
    kinds = sorted(s.kind for s in panel.shown)
    w, h = panel.plot.viewport().width(), panel.plot.viewport().height()
    points = sum(len(s.polygon) for s in panel.shown)
    print(f"  view {w} × {h} px; {len(panel.shown)} outlines ({points} points): "
          f"{', '.join(kinds)}")
    target("the view draws the panorama and every outline",
           panel.image.image is not None and panel.image.image.shape[:2] == SHAPE
           and kinds == ["mine"] * 3 + ["proposal"] * 3,
           f"image {panel.image.image.shape[1]} × {panel.image.image.shape[0]}, "
           f"{len(panel.shown)} outlines", timing=False)
    reps = 15 if quick else 60
    panel.select(panel.shown[0].id)  # with a selected outline's vertices drawn too
    panel.fit_view()
    loaded = _redraws(app, panel, reps)
    hidden = [panel.image, *panel._paths, *panel._texts, panel.vertex_item]
    for item in hidden:
        item.setVisible(False)
    panel.fit_view()
    empty = _redraws(app, panel, reps)
    for item in hidden:
        item.setVisible(True)
    _report("with the panorama and outlines", loaded)
    _report("baseline: the empty view", empty)
    ratio = np.median(loaded) / max(np.median(empty), 1e-6)
    print(f"  ratio (medians): {ratio:.2f} × the empty view's redraw")
    p95 = float(np.percentile(loaded, 95))
    target(f"panorama view: pan/zoom redraw ≤ {TARGET_MS:g} ms (p95)", p95 <= TARGET_MS,
           f"p95 {p95:.1f} ms, median {np.median(loaded):.1f} ms; empty view median "
           f"{np.median(empty):.1f} ms ({ratio:.1f} ×)", timing=True)
    win.close()


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="15 pans and 15 zooms")
    Targets.add_arguments(ap)
    a = ap.parse_args(argv)
    rc = _under_xvfb(argv)
    if rc is not None:
        return rc
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    print(f"Qt platform {app.platformName()}")
    with tempfile.TemporaryDirectory() as tmp:
        bench(app, a.quick, Path(tmp))
    return target.finish(a.check, a.check_accuracy)


if __name__ == "__main__":
    sys.exit(main())
