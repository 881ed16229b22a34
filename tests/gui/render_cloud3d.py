"""Render a synthetic scan in CloudView3D and save the frame: ``python -m
tests.gui.render_cloud3d OUT.png`` (needs a GL platform, e.g. xcb under xvfb-run). Prints one
JSON line: points shown, redraws, the renderer."""

from __future__ import annotations

import json
import sys

import numpy as np

ANGLES = (-40.0, -30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0)
CENTRE, RADIUS = (17.8, -6.2), 65.0


def cylinder_cloud(theta_deg: float, n: int, rng, z=(100.0, 200.0)) -> np.ndarray:
    """The part of a thigh-like cylinder facing a camera at θ: surface angles θ ± 5°."""
    a = np.radians(rng.uniform(theta_deg - 5, theta_deg + 5, n))
    r = RADIUS + rng.normal(0, 0.3, n)
    return np.column_stack([CENTRE[0] + r * np.sin(a), CENTRE[1] + r * np.cos(a),
                            rng.uniform(*z, n)])


def demo_fit() -> dict:
    cx, cy = CENTRE
    return {"arcs": [dict(cx=cx, cy=cy, r=RADIUS, start_deg=-100.0, end_deg=0.0),
                     dict(cx=cx, cy=cy, r=RADIUS, start_deg=0.0, end_deg=100.0)]}


def build(view, n_per_cloud: int = 20_000) -> None:
    rng = np.random.default_rng(3)
    for th in ANGLES:
        view.add_cloud(th, cylinder_cloud(th, n_per_cloud, rng))
    view.set_fit(demo_fit(), 150.0)
    view.set_probe(75.0, -10.0, 4.0, 150.0)


def main(argv: list[str]) -> int:
    from OpenGL.GL import GL_RENDERER, glGetString
    from PySide6.QtWidgets import QApplication

    from sarco_gui.gui.views import CloudView3D

    app = QApplication.instance() or QApplication([])
    v = CloudView3D(ANGLES)
    if not v.available:
        print(json.dumps({"error": v.unavailable_reason}))
        return 3
    v.resize(800, 640)
    build(v)
    v.show()
    while v.paint_count < 3:  # let the first frames through (buffers uploaded)
        app.processEvents()
        v.view.update()
    img = v.grab_image()
    v.view.makeCurrent()
    renderer = glGetString(GL_RENDERER).decode()
    ok = img.save(argv[0])
    print(json.dumps({"saved": ok, "n_displayed": v.n_displayed(), "paints": v.paint_count,
                      "renderer": renderer, "colours": v.colours[:, :3].tolist()}))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
