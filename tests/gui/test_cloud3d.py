"""CloudView3D: offscreen it shows a placeholder and keeps the data; under Xvfb it draws."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sarco_gui.gui.views import CloudView3D
from tests.gui.render_cloud3d import ANGLES, cylinder_cloud, demo_fit

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def view(qtbot):
    v = CloudView3D(ANGLES, max_points=1000)
    qtbot.addWidget(v)
    return v


def test_offscreen_shows_the_placeholder_and_keeps_the_data(view):
    assert not view.available and view.view is None
    assert view.placeholder.text() == \
        "3D view needs OpenGL (not available on the offscreen platform)"
    assert "-40°" in view.legend.text() and "30°" in view.legend.text()
    rng = np.random.default_rng(0)
    for th in ANGLES[:4]:
        assert view.add_cloud(th, cylinder_cloud(th, 600, rng)) == 600
    assert view.n_displayed() == 1000  # 2 400 kept, 1 000 at most for display
    view.set_fit(demo_fit(), 150.0)
    lines = view.fit_lines()
    assert len(lines) == 2 and np.allclose(lines[0][:, 2], 150.0)
    d = np.hypot(lines[1][:, 0] - 17.8, lines[1][:, 1] + 6.2)
    assert np.allclose(d, 65.0, atol=1e-3)
    assert lines[1][0, 1] > lines[1][-1, 1]  # 0° is the top (+y), 100° past the right side
    view.set_probe(80.0, 0.0, 0.0, 150.0)
    seg = view.probe_segments()
    assert seg.shape == (26, 3)  # 12 box edges and the axis
    assert np.allclose(seg[-2], (0.0, 80.0, 150.0)) and np.allclose(seg[-1], (0, 160, 150))
    assert np.ptp(seg[:-2, 0]) == pytest.approx(38.0)  # the array lies across the axis at θ=0
    view.set_merged(np.zeros((5000, 3)), theta_per_point=np.full(5000, 10.0))
    assert view.n_displayed() == 1000
    assert view.paint_count == 0 and view.grab_image() is None
    view.clear()
    assert view.n_displayed() == 0 and view.fit_lines() == [] and view.probe_segments() is None


def test_probe_follows_theta_and_psi(view):
    view.set_probe(70.0, 30.0, 10.0, 5.0)
    seg = view.probe_segments()
    face, tip = seg[-2], seg[-1]
    assert np.allclose(face, (70 * np.sin(np.radians(30)), 70 * np.cos(np.radians(30)), 5.0),
                       atol=1e-4)
    axis = (tip - face) / np.linalg.norm(tip - face)
    assert np.allclose(axis, (np.sin(np.radians(40)), np.cos(np.radians(40)), 0), atol=1e-6)
    view.set_probe(float("nan"), 0, 0, 0)
    assert view.probe_segments() is None


def test_bad_input_is_rejected_or_cleaned(view):
    pts = np.ones((10, 3))
    pts[2, 1] = np.nan
    pts[7, 0] = np.inf
    assert view.add_cloud(0.0, pts) == 8 and view.n_displayed() == 8
    with pytest.raises(ValueError, match=r"\(N, 3\) array.*shape \(10, 2\)"):
        view.add_cloud(0.0, np.ones((10, 2)))
    with pytest.raises(ValueError, match="shape"):
        view.add_cloud(0.0, np.ones(30))
    with pytest.raises(ValueError, match="finite"):
        view.add_cloud(float("nan"), np.ones((3, 3)))
    with pytest.raises(ValueError, match="3 values for 10 points"):
        view.set_merged(pts, theta_per_point=[0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="'arcs'"):
        view.set_fit({"algebraic": {}}, 0.0)
    with pytest.raises(ValueError, match="cx, cy, r"):
        view.set_fit({"arcs": [{"cx": 1.0}]}, 0.0)
    assert view.n_displayed() == 8  # nothing above changed the scene
    assert view.set_merged(pts, theta_per_point=np.linspace(-40, 30, 10)) == 8


def test_colour_map_is_fixed_and_distinct(view):
    c = view.colours
    assert c.shape == (8, 4)
    d = np.linalg.norm(c[:, None, :3] - c[None, :, :3], axis=-1)
    assert d[~np.eye(8, dtype=bool)].min() > 0.2
    assert list(view.colour_index([-41.0, -34.0, 4.9, 29.0, 90.0])) == [0, 1, 4, 7, 7]


@pytest.mark.skipif(shutil.which("xvfb-run") is None,
                    reason="xvfb-run not installed (installer/setup.sh test installs xvfb)")
def test_renders_clouds_in_distinct_colours_under_xvfb(tmp_path):
    from PySide6.QtGui import QImage

    png = tmp_path / "cloud3d.png"
    env = dict(os.environ, QT_QPA_PLATFORM="xcb")
    r = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", sys.executable, "-m",
                        "tests.gui.render_cloud3d", str(png)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]
    info = json.loads(r.stdout.strip().splitlines()[-1])
    assert info["n_displayed"] == 60_000 and info["paints"] >= 3
    img = QImage(str(png)).convertToFormat(QImage.Format.Format_RGB888)
    w, h = img.width(), img.height()
    a = np.frombuffer(img.constBits(), np.uint8).reshape(h, img.bytesPerLine())[:, :3 * w]
    a = a.reshape(h, w, 3).astype(np.int16)
    assert (w, h) == (800, 640) or w * h > 100_000
    background = np.median(a.reshape(-1, 3), axis=0)
    lit = np.abs(a - background).sum(-1) > 40
    assert lit.mean() > 0.01, "the frame is (nearly) blank"
    found = [int((np.abs(a - np.round(255 * np.array(c))).max(-1) <= 12).sum())
             for c in info["colours"]]
    assert all(n >= 50 for n in found), f"pixels of each angle's colour: {found}"
