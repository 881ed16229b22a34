"""The panels both windows show, tested the napari way: build a view model, wrap it in the
panel, change the model, look at the panel."""

import dataclasses
import math

import numpy as np
import pytest

from sarco_gui import records as R
from sarco_gui.config import Config
from sarco_gui.core.frames import apply, camera_pose
from sarco_gui.core.kinematics import probe_outline, probe_pose, probe_wireframe
from sarco_gui.gui.panels import CloudPanel, ScanPlanePanel, TelemetryPanel, UltrasoundPanel
from sarco_gui.gui.views.cloud3d import _framing_distance
from sarco_gui.view import ScanView


def _tele(t, theta=0.0, r=70.0, psi=0.0, force=2.4):
    return R.TelemetryRecord(t, "Sweep", 150.0, r, theta, psi, force, 2.5)


def _fit(cx=10.0, cy=-20.0, r=60.0):
    return {"algebraic": {"cx": cx, "cy": cy, "r": r}, "outliers": [0, 3],
            "arcs": [dict(cx=cx, cy=cy, r=r - 1, start_deg=-60.0, end_deg=0.0),
                     dict(cx=cx + 2, cy=cy, r=r + 1, start_deg=0.0, end_deg=60.0)]}


def _fit_record(fit):
    a = np.radians(np.linspace(-60, 60, 500))
    alg = fit["algebraic"]
    pts = np.column_stack([alg["cx"] + alg["r"] * np.sin(a), alg["cy"] + alg["r"] * np.cos(a)])
    return R.FitRecord(1.0, fit, pts, np.array(fit["outliers"]))


def _shows(view, x_range, y_range) -> None:
    """The view shows exactly this much in one direction and at least this much in the other
    (its aspect ratio is locked)."""
    (x0, x1), (y0, y1) = view.viewRange()
    assert x0 <= x_range[0] + 1e-6 and x1 >= x_range[1] - 1e-6
    assert y0 <= y_range[0] + 1e-6 and y1 >= y_range[1] - 1e-6
    assert (x0, x1) == pytest.approx(x_range) or (y0, y1) == pytest.approx(y_range)


def test_force_is_plotted_from_the_calibration_on_and_the_limits_follow_the_settings(qtbot):
    model = ScanView()
    panel = TelemetryPanel(model, span_s=120.0)
    qtbot.addWidget(panel)
    for k in range(100):  # before the calibration: the probe's weight is in the reading
        model.feed(_tele(k * 0.01, force=-3.9))
    model.feed(R.CalibrationRecord(0.99, (0.0, 0.0, 0.0), 0.4))
    for k in range(100, 300):
        model.feed(_tele(k * 0.01, theta=k * 0.01))
    assert panel.refresh() and not panel.refresh()  # drawn once, then nothing new
    t, f = panel.f_curve.getData()
    assert t[0] > 0.99 and f.min() == pytest.approx(2.4) and len(t) == 200
    assert len(panel.th_curve.getData()[0]) == 300
    assert list(panel.set_point.getData()[1][:2]) == [2.5, 2.5]
    assert [line.value() for line in panel.limits] == [6.0, 10.0]
    vb = panel.f_plot.getPlotItem().getViewBox()
    assert vb.viewRange()[0] == pytest.approx([0.0, 10.0])  # at least 10 s shown
    cfg = Config()
    model.configure(dataclasses.replace(cfg, scan=dataclasses.replace(
        cfg.scan, force_soft_limit_n=5.0, force_hard_limit_n=8.0)))
    panel.refresh()
    assert [line.value() for line in panel.limits] == [5.0, 8.0]


def test_a_following_panel_moves_its_cursor_with_the_selected_frame(qtbot, scanned_session):
    model = ScanView.from_session(scanned_session)
    panel = TelemetryPanel(model, cursor=True)
    qtbot.addWidget(panel)
    panel.follow()
    model.select_frame(7)
    assert [c.value() for c in panel.cursors] == [model.frame.t_s] * 3
    t = model.columns("t_s")[0]
    vb = panel.f_plot.getPlotItem().getViewBox()
    assert vb.viewRange()[0] == pytest.approx([t[0], t[-1]])  # the whole session


def test_scan_plane_shows_the_fit_and_the_probe_from_kinematics(qtbot):
    model = ScanView()
    panel = ScanPlanePanel(model)
    qtbot.addWidget(panel)
    panel.refresh()
    half = model.config.scan.retract_r_mm + 30.0
    _shows(panel.view, (-half, half), (15 - half, 15 + half))  # the workspace
    model.feed(_fit_record(_fit()))
    model.feed(_tele(2.0, theta=-12.0, r=58.0, psi=4.0))
    panel.refresh()
    assert len(panel.pts_item.getData()[0]) == 500 and len(panel.out_item.getData()[0]) == 2
    assert len(panel.fit_items.arcs) == 2
    legend = panel.view.getPlotItem().legend
    assert legend.getLabel(panel.fit_items.arcs[1]).text == "arc 2 (R 61.0 mm)"
    assert [c.getData()[0][0] for c in panel.fit_items.centres] == [10.0, 12.0]
    _shows(panel.view, (10.0 - 105.0, 10.0 + 105.0), (-20.0 - 105.0, -20.0 + 105.0))
    xs, ys = panel.probe_item.getData()
    assert np.allclose(np.column_stack([xs, ys]), probe_outline(probe_pose(-12.0, 58.0, 4.0)))
    model.reset()
    panel.refresh()
    assert panel.fit_items.arcs == [] and panel.probe_item.getData()[0] is None
    _shows(panel.view, (-half, half), (15 - half, 15 + half))


def test_the_ultrasound_view_is_fitted_to_the_frame(qtbot):
    """A 60 mm frame in a tall panel: the plot takes the frame's proportions and shows its
    depth, not 125 mm of blank axis below it."""
    model = ScanView()
    panel = UltrasoundPanel(model)
    qtbot.addWidget(panel)
    panel.resize(340, 900)
    panel.show()
    qtbot.waitExposed(panel)
    image = np.zeros((400, 192), np.uint8)  # 400 rows of 0.15 mm, 192 columns of 0.2 mm
    model.feed(R.FrameRecord(3.0, 7, -5.0, 2.0, 66.0, 2.45, image, (0.15, 0.2)))
    panel.refresh()
    qtbot.wait(50)  # the layout settles
    (x0, x1), (y0, y1) = panel.view.viewRange()
    assert (y0, y1) == pytest.approx((0.0, 60.0), abs=1.5)
    assert (x0, x1) == pytest.approx((-19.2, 19.2), abs=1.5)
    assert panel.view.height() < 700  # the rest of the panel is not a blank axis
    assert panel.info.text().startswith("frame 1 of 1 · t 3.00 s · θ -5.00°")
    assert "Fr 2.45 N" in panel.view.getPlotItem().titleLabel.text


def test_the_3d_panel_draws_the_model_clouds_fit_and_probe(qtbot):
    model = ScanView()
    panel = CloudPanel(model, max_points=5000, probe_interval_s=10.0)
    qtbot.addWidget(panel)
    rng = np.random.default_rng(0)
    cam = np.column_stack([rng.uniform(-50, 50, 3000), rng.uniform(-50, 50, 3000),
                           rng.uniform(300, 400, 3000)])
    cam[::3] = 0.0  # pixels without depth
    model.feed(R.CloudRecord(0.5, 0, 0.0, 150.0, cam))
    model.feed(_fit_record(_fit()))
    model.feed(_tele(2.0, theta=5.0, r=60.0, psi=-3.0))
    panel.refresh()
    expected = apply(camera_pose(0.0, model.config.hand_eye, 150.0), cam[np.any(cam, 1)])
    assert np.allclose(model.clouds[0].points_mm, expected, atol=1e-3)
    assert panel.view.n_displayed() == 2000
    assert len(panel.view.fit_lines()) == 2
    assert np.allclose(panel.view.probe_segments(), probe_wireframe(model.pose), atol=1e-4)
    model.feed(_tele(2.1, theta=25.0))  # within probe_interval_s: the probe waits
    panel.refresh()
    assert np.allclose(panel.view.probe_segments()[-2][:2], (60 * math.sin(math.radians(5)),
                                                             60 * math.cos(math.radians(5))))
    model.reset()
    panel.refresh()
    assert panel.view.n_displayed() == 0 and panel.view.probe_segments() is None


def test_the_3d_framing_keeps_the_retracted_probe_in_view():
    """The probe at its retracted pose reaches 290 mm above the arch centre (the top of the
    old view): every point must project inside pyqtgraph's frustum, and one near its edge."""
    arch = np.column_stack([65 * np.sin(np.linspace(-1.5, 1.5, 50)),
                            65 * np.cos(np.linspace(-1.5, 1.5, 50)), np.full(50, 150.0)])
    probe = probe_wireframe(probe_pose(0.0, 180.0, 0.0, 150.0))
    robot = np.vstack([arch, probe])
    gl = np.column_stack([robot[:, 0], -robot[:, 2], robot[:, 1]])
    centre = (gl.min(0) + gl.max(0)) / 2
    opts = {"elevation": 15.0, "azimuth": -90.0, "fov": 60.0}
    w, h = 420, 330
    d = _framing_distance(gl - centre, opts, w, h)
    e, a = np.radians(15.0), np.radians(-90.0)
    toward = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    up = np.array([-np.sin(e) * np.cos(a), -np.sin(e) * np.sin(a), np.cos(e)])
    right = np.cross(up, toward)
    p = gl - centre
    depth = d - p @ toward
    sx = (p @ right) / depth / np.tan(np.radians(30.0))
    sy = (p @ up) / depth / (np.tan(np.radians(30.0)) * h / w)
    edge = np.maximum(np.abs(sx), np.abs(sy))
    assert edge.max() <= 1.0 and edge.max() > 0.85
