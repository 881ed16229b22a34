"""The live 3D view of a scan: point clouds coloured by capture angle, fitted arcs, the probe.

Everything is in robot coordinates (mm, docs/frames.md). The GL scene is turned so that the
robot's +y (up at the arch) is the screen's up and the camera starts in front of the device,
looking along −z. Clouds are down-sampled for display: llvmpipe (Xvfb, no GPU) draws a
50 000-point scatter at 30–50 fps but a 200 000-point one at about 10.

Without OpenGL (the ``offscreen`` Qt platform, or PyOpenGL missing) the widget shows a
placeholder label instead and every method still accepts and keeps the data.

pyqtgraph compiles each GL item's shaders once per process, in the first view's context, so a
second view at the same time only works when the contexts are shared: set
``Qt.AA_ShareOpenGLContexts`` before the QApplication is made (``gui/main.py`` does). Without it
a second view shows the placeholder rather than a scene that fails to draw.
"""

from __future__ import annotations

import colorsys
import math

import numpy as np
from PySide6.QtCore import QCoreApplication, Qt
from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import QLabel, QSizePolicy, QVBoxLayout, QWidget

from sarco_gui.config import CaptureConfig
from sarco_gui.core.kinematics import ProbePose, probe_pose, probe_wireframe

__all__ = ["CloudView3D", "angle_colours"]

FRAME_MARGIN = 1.08  # the framed scene fills this much less than the whole view
ARC_COLOURS = ((0.18, 0.49, 0.20, 1.0), (0.94, 0.42, 0.0, 1.0), (0.42, 0.11, 0.60, 1.0),
               (0.0, 0.51, 0.56, 1.0))
NEUTRAL = (0.75, 0.75, 0.75, 1.0)  # merged points without a capture angle
_NO_GL_PLATFORMS = ("offscreen", "minimal")
_gl_view_cls = None
_gl_views_made = 0  # in this process: the shader caches belong to the first one's context


def angle_colours(angles_deg) -> np.ndarray:
    """The fixed colour map: one RGBA (0–1) per configured angle, hues from red to violet in
    angle order, so neighbouring captures are told apart and the order reads off the colour."""
    n = len(angles_deg)
    order = np.argsort(angles_deg, kind="stable")
    out = np.empty((n, 4), np.float32)
    for rank, i in enumerate(order):
        h = 0.0 if n == 1 else 0.80 * rank / (n - 1)
        out[i] = (*colorsys.hsv_to_rgb(h, 0.85, 0.95), 1.0)
    return out


def _gl_view_class():
    """``GLViewWidget`` that counts its completed redraws (imported lazily: PyOpenGL)."""
    global _gl_view_cls
    if _gl_view_cls is None:
        import pyqtgraph.opengl  # noqa: F401 - fails here without PyOpenGL
        from pyqtgraph.opengl.GLViewWidget import GLViewMixin
        from PySide6.QtGui import QOpenGLContext
        from PySide6.QtOpenGL import QOpenGLWindow

        class CountingGLView(GLViewMixin, QOpenGLWindow):
            """pyqtgraph's GL view as a native window rather than a QOpenGLWidget: a
            QOpenGLWidget makes Qt compose the *whole* main window through OpenGL on every
            repaint of any widget, which costs tens of ms per repaint in software OpenGL; a
            window embedded with ``createWindowContainer`` only redraws itself."""

            paint_count = 0

            def __init__(self) -> None:
                share = QOpenGLContext.globalShareContext()
                if share is not None:
                    super().__init__(share, QOpenGLWindow.UpdateBehavior.NoPartialUpdate)
                else:
                    super().__init__()

            def paintGL(self):  # noqa: N802 - Qt API
                super().paintGL()
                self.paint_count += 1

        _gl_view_cls = CountingGLView
    return _gl_view_cls


def _as_points(points_mm, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(finite rows as float32 (n, 3), boolean mask of the rows kept); ValueError on a shape."""
    a = np.asarray(points_mm)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{what}: expected an (N, 3) array of x, y, z in mm, got shape "
                         f"{a.shape}")
    if not np.issubdtype(a.dtype, np.number):
        raise ValueError(f"{what}: expected numbers, got dtype {a.dtype}")
    a = a.astype(np.float32, copy=False)
    ok = np.isfinite(a).all(axis=1)
    return (a if ok.all() else a[ok]), ok


def _pick(n: int, k: int) -> np.ndarray | slice:
    """k of n rows, evenly spread (deterministic; fractional steps avoid locking onto the
    camera's row length)."""
    if k >= n:
        return slice(None)
    return np.linspace(0, n - 1, k).astype(np.int64)


def _framing_distance(pts: np.ndarray, opts: dict, width: int, height: int) -> float:
    """How far the camera must be from the centre to see every point (GL coordinates relative
    to the centre): pyqtgraph's ``fov`` is the horizontal angle, its camera sits at azimuth
    and elevation on a sphere around the centre, and a point nearer the camera needs more room.
    """
    e, a = math.radians(opts["elevation"]), math.radians(opts["azimuth"])
    toward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])
    right = np.cross(up, toward)
    tan_h = math.tan(math.radians(opts["fov"]) / 2)
    tan_v = tan_h * max(height, 1) / max(width, 1)
    need = np.maximum(np.abs(pts @ right) / tan_h, np.abs(pts @ up) / tan_v) + pts @ toward
    return float(max(need.max(), 1.0) * FRAME_MARGIN)


class CloudView3D(QWidget):
    """3D scan view. ``max_points`` bounds the scatter over all clouds together."""

    def __init__(self, angles_deg=None, *, max_points: int = 60_000, point_size: float = 2.0,
                 parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.angles_deg = tuple(float(a) for a in (CaptureConfig().angles_deg
                                                   if angles_deg is None else angles_deg))
        if not self.angles_deg:
            raise ValueError("CloudView3D: at least one capture angle is needed")
        if max_points < 1:
            raise ValueError("CloudView3D: max_points must be at least 1")
        self.max_points = int(max_points)
        self.point_size = float(point_size)
        self.colours = angle_colours(self.angles_deg)
        # one entry per cloud: (points float32 (n, 3), colour index: int or per-point int array;
        # -1 = neutral); each kept at ≤ max_points rows, all a display could ever need
        self._entries: list[tuple[np.ndarray, int | np.ndarray]] = []
        self._arcs: list[np.ndarray] = []  # (m, 3) polylines in the scan plane
        self._probe: np.ndarray | None = None  # (2k, 3) segment end points
        self._n_shown = 0
        self._centred = False

        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.view = None  # the GL view (a QOpenGLWindow), when OpenGL is available
        self.container: QWidget | None = None  # the widget that holds it
        self.unavailable_reason = self._why_no_gl()
        if self.unavailable_reason is None:
            self._build_gl()
            self.container = QWidget.createWindowContainer(self.view, self)
            self.container.setMinimumSize(120, 120)
            lay.addWidget(self.container, 1)
            self.placeholder = None
        else:
            self.placeholder = QLabel(self.unavailable_reason)
            self.placeholder.setWordWrap(True)
            self.placeholder.setStyleSheet("color: #555; font-size: 12pt; padding: 20px;")
            self.placeholder.setSizePolicy(QSizePolicy.Policy.Expanding,
                                           QSizePolicy.Policy.Expanding)
            lay.addWidget(self.placeholder, 1)
        self.legend = QLabel(self._legend_html())
        self.legend.setWordWrap(True)
        lay.addWidget(self.legend)

    # --- set-up -------------------------------------------------------------------------------
    @staticmethod
    def _why_no_gl() -> str | None:
        name = QGuiApplication.platformName()
        if name in _NO_GL_PLATFORMS:  # QOpenGLWidget would fail: decide before creating one
            return f"3D view needs OpenGL (not available on the {name} platform)"
        try:
            _gl_view_class()
        except ImportError as exc:
            return f"3D view needs OpenGL (PyOpenGL could not be imported: {exc})"
        shared = QCoreApplication.testAttribute(Qt.ApplicationAttribute.AA_ShareOpenGLContexts)
        if _gl_views_made and not shared:
            return ("a second 3D view needs shared OpenGL contexts (Qt.AA_ShareOpenGLContexts "
                    "set before the QApplication is created)")
        return None

    @property
    def available(self) -> bool:
        """Whether the 3D scene is drawn (False: placeholder shown, data only kept)."""
        return self.view is not None

    def _build_gl(self) -> None:
        import pyqtgraph.opengl as gl

        global _gl_views_made
        v = self.view = _gl_view_class()()
        _gl_views_made += 1
        v.setBackgroundColor((28, 28, 32))
        v.setCameraPosition(distance=450, elevation=15, azimuth=-90)
        self._gl = gl
        grid = gl.GLGridItem()
        grid.setSize(400, 400)
        grid.setSpacing(20, 20)
        grid.translate(0, 0, -150)  # robot y = −150 mm, under the thigh, in the x–z plane
        v.addItem(grid)  # (drawn in GL axes: grid lies in GL x–y = robot x, −z)
        self._grid = grid
        self._scatter = self._robot_item(gl.GLScatterPlotItem(
            pos=np.zeros((0, 3), np.float32), size=self.point_size, pxMode=True,
            glOptions="opaque"))
        self._probe_item = self._robot_item(gl.GLLinePlotItem(
            pos=np.zeros((0, 3)), mode="lines", color=(1.0, 0.2, 0.2, 1.0), width=3,
            antialias=False, glOptions="opaque"))
        self._arc_items: list = []

    def _robot_item(self, item):
        """Add ``item`` in robot coordinates: GL z (the camera's up) is robot +y."""
        item.rotate(90, 1, 0, 0)  # robot (x, y, z) → GL (x, −z, y)
        self.view.addItem(item)
        return item

    def _legend_html(self) -> str:
        parts = []
        for a, c in sorted(zip(self.angles_deg, self.colours, strict=True)):
            hexc = "#" + "".join(f"{int(round(255 * x)):02x}" for x in c[:3])
            parts.append(f"<span style='color:{hexc}; font-size:14pt'>■</span>&nbsp;{a:g}°")
        return ("<b>capture θ:</b>&nbsp; " + " &nbsp;".join(parts) +
                " &nbsp; <span style='color:#c62828'>▬</span> probe"
                " &nbsp; <span style='color:#2e7d32'>▬</span> fitted arcs")

    # --- data ---------------------------------------------------------------------------------
    def colour_index(self, theta_deg) -> np.ndarray:
        """Index of the configured capture angle nearest to each θ (its colour)."""
        t = np.atleast_1d(np.asarray(theta_deg, dtype=np.float64))
        return np.abs(t[:, None] - np.asarray(self.angles_deg)[None, :]).argmin(axis=1)

    def add_cloud(self, theta_deg: float, points_mm) -> int:
        """Add one cloud (robot frame, mm) captured at ``theta_deg``. Rows with NaN or inf are
        dropped; returns how many rows were kept."""
        if not math.isfinite(theta_deg):
            raise ValueError(f"add_cloud: capture angle must be finite, got {theta_deg!r}")
        pts, _ = _as_points(points_mm, "add_cloud")
        kept = len(pts)
        pts = pts[_pick(len(pts), self.max_points)]
        self._entries.append((pts, int(self.colour_index(theta_deg)[0])))
        self._refresh_points()
        return kept

    def set_merged(self, points_mm, theta_per_point=None) -> int:
        """Replace all clouds by one merged cloud; coloured per point by ``theta_per_point``
        (nearest configured angle) or neutral grey. Returns how many rows were kept."""
        pts, ok = _as_points(points_mm, "set_merged")
        if theta_per_point is None:
            idx: int | np.ndarray = -1
        else:
            th = np.asarray(theta_per_point, dtype=np.float64).reshape(-1)
            if len(th) != len(ok):
                raise ValueError(f"set_merged: theta_per_point has {len(th)} values for "
                                 f"{len(ok)} points")
            th = th[ok]
            good = np.isfinite(th)
            if not good.all():  # unknown angle: neutral colour, the point is still shown
                th = np.where(good, th, 0.0)
            idx = np.where(good, self.colour_index(th), -1).astype(np.int16)
        sel = _pick(len(pts), self.max_points)
        pts = pts[sel]
        if isinstance(idx, np.ndarray):
            idx = idx[sel]
        self._entries = [(pts, idx)]
        self._refresh_points()
        return int(ok.sum())

    def _budgets(self) -> list[int]:
        sizes = [len(p) for p, _ in self._entries]
        total = sum(sizes)
        if total <= self.max_points:
            return sizes
        return [self.max_points * n // total for n in sizes]

    def n_displayed(self) -> int:
        """Points in the scatter (or that would be, without OpenGL); ≤ ``max_points``."""
        return sum(self._budgets())

    def _refresh_points(self) -> None:
        if self.view is None:
            return  # nothing drawn: the data is kept, the selection is made when needed
        pos, col = [], []
        for (pts, idx), k in zip(self._entries, self._budgets(), strict=True):
            sel = _pick(len(pts), k)
            pos.append(pts[sel])
            if isinstance(idx, np.ndarray):
                i = idx[sel]
                c = self.colours[np.clip(i, 0, None)]
                c[i < 0] = NEUTRAL
            else:
                c = np.broadcast_to(self.colours[idx] if idx >= 0 else
                                    np.asarray(NEUTRAL, np.float32), (len(pos[-1]), 4))
            col.append(c)
        if pos:
            p, c = np.concatenate(pos), np.concatenate(col)
        else:
            p, c = np.zeros((0, 3), np.float32), np.zeros((0, 4), np.float32)
        self._n_shown = len(p)
        self._scatter.setData(pos=p, color=c, size=self.point_size)
        if len(p) and not self._centred:
            self.frame_scene()

    def frame_scene(self) -> bool:
        """Aim the camera at the middle of everything drawn (clouds, arcs, probe) from as
        close as keeps it all in view, from the camera's present direction (an operator who
        turned the scene keeps the turn). Whether there was anything to frame."""
        parts = [p[:: max(1, len(p) // 2000)] for p, _ in self._entries]
        parts += list(self._arcs) + ([self._probe] if self._probe is not None else [])
        parts = [p for p in parts if len(p)]
        if self.view is None or not parts:
            return False
        from pyqtgraph import Vector

        robot = np.concatenate(parts).astype(np.float64)
        gl = np.column_stack([robot[:, 0], -robot[:, 2], robot[:, 1]])  # as _robot_item
        centre = (gl.min(0) + gl.max(0)) / 2
        self.view.opts["center"] = Vector(*(float(c) for c in centre))
        self.view.opts["distance"] = _framing_distance(gl - centre, self.view.opts,
                                                       self.view.width(), self.view.height())
        self._grid.resetTransform()
        self._grid.translate(0, float(centre[1]), -150)
        self._centred = True
        self.view.update()
        return True

    def set_fit(self, fit: dict, z_mm: float) -> None:
        """Draw the fitted arcs (``FitRecord.fit``) in the scan plane z = ``z_mm``."""
        try:
            arcs = [(float(a["cx"]), float(a["cy"]), float(a["r"]), float(a["start_deg"]),
                     float(a["end_deg"])) for a in fit["arcs"]]
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError("set_fit: expected a fit dict with 'arcs', each with cx, cy, r, "
                             f"start_deg, end_deg ({type(exc).__name__}: {exc})") from None
        if not math.isfinite(z_mm):
            raise ValueError(f"set_fit: z_mm must be finite, got {z_mm!r}")
        lines = []
        for cx, cy, r, a0, a1 in arcs:
            if not all(map(math.isfinite, (cx, cy, r, a0, a1))):
                continue  # a failed arc is not drawn
            a = np.radians(np.linspace(a0, a1, 121))
            lines.append(np.column_stack([cx + r * np.sin(a), cy + r * np.cos(a),
                                          np.full(a.shape, z_mm)]).astype(np.float32))
        self._arcs = lines
        if self.view is None:
            return
        while len(self._arc_items) < len(lines):
            i = len(self._arc_items)
            self._arc_items.append(self._robot_item(self._gl.GLLinePlotItem(
                pos=np.zeros((0, 3)), mode="line_strip", color=ARC_COLOURS[i % 4], width=3,
                antialias=False, glOptions="opaque")))
        for i, item in enumerate(self._arc_items):
            if i < len(lines):
                item.setData(pos=lines[i])
                item.setVisible(True)
            else:
                item.setVisible(False)

    def fit_lines(self) -> list[np.ndarray]:
        """The arcs as drawn: (m, 3) polylines in robot mm."""
        return list(self._arcs)

    def set_probe(self, r_mm: float, theta_deg: float, psi_deg: float, z_mm: float) -> None:
        """Show the probe at the axis positions (docs/frames.md): its wireframe from
        :func:`~sarco_gui.core.kinematics.probe_wireframe`. Non-finite values hide the probe
        (a telemetry gap must not stop the GUI). Each call schedules a GL redraw: call it
        from the window's redraw timer, not once per 100 Hz telemetry row."""
        vals = (r_mm, theta_deg, psi_deg, z_mm)
        if not all(math.isfinite(float(x)) for x in vals):
            self.set_probe_pose(None)
        else:
            self.set_probe_pose(probe_pose(float(theta_deg), float(r_mm), float(psi_deg),
                                           float(z_mm)))

    def set_probe_pose(self, pose: ProbePose | None) -> None:
        """Show the probe at ``pose`` (None, or a pose with a non-finite value, hides it)."""
        ok = pose is not None and all(math.isfinite(v) for v in (
            pose.x_mm, pose.y_mm, pose.z_mm, pose.axis_deg))
        self._probe = probe_wireframe(pose).astype(np.float32) if ok else None
        if self.view is not None:
            if self._probe is None:
                self._probe_item.setVisible(False)
            else:
                self._probe_item.setData(pos=self._probe)
                self._probe_item.setVisible(True)

    def probe_segments(self) -> np.ndarray | None:
        """The probe as drawn: pairs of (x, y, z) end points, or None when hidden."""
        return None if self._probe is None else self._probe.copy()

    def clear(self) -> None:
        """Remove clouds, arcs and the probe."""
        self._entries = []
        self._centred = False
        self._refresh_points()
        self.set_fit({"arcs": []}, 0.0)
        self._probe = None
        if self.view is not None:
            self._probe_item.setVisible(False)

    # --- for benchmarks and tests ---------------------------------------------------------------
    @property
    def paint_count(self) -> int:
        """Completed GL redraws so far (0 without OpenGL)."""
        return 0 if self.view is None else self.view.paint_count

    def grab_image(self):
        """The rendered frame as a QImage (None without OpenGL)."""
        return None if self.view is None else self.view.grabFramebuffer()
