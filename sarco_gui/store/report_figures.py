"""The figures of a session's PDF report (:mod:`sarco_gui.store.report`), drawn with matplotlib.

Every figure is a :class:`matplotlib.figure.Figure` on its own Agg canvas — never ``pyplot``,
whose global state is not safe in the review window's worker thread, and never a GUI backend —
rendered to PNG bytes at :data:`DPI`. Sizes are in millimetres of the printed page; the text
is 7–8 pt DejaVu Sans, the font the report's text uses too.

Drawing conventions (the review window's): a frame is shown in mm, lateral 0 at its centre,
depth down from the probe face, pixel ``i`` spanning ``[i, i + 1)``; a measurement's points
are ``(column, row)`` pixels. The scan plane is the robot frame seen from the front (x right,
y up), arcs' angles clockwise from +y like θ.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from sarco_gui.store.measurements import Measurement

__all__ = ["AUTO_COLOUR", "DPI", "bland_altman_png", "fit_png", "force_png", "frame_png",
           "operator_colours", "panorama_png", "profile_png"]

DPI = 220
MM = 1 / 25.4  # inches per mm
FONT = 7.5
AUTO_COLOUR = "#ff40ff"  # the algorithm's lines: dashed magenta, as in the review window
_ON_FRAME = ("#ffd600", "#00e5ff", "#76ff03", "#ff9100", "#ff8a80", "#b388ff")
"""Clinicians' line colours on a (dark) frame, in operator order."""
_ON_PAPER = ("#1565c0", "#c62828", "#2e7d32", "#ef6c00", "#6a1b9a", "#00838f")
"""Curves and markers on white paper."""
ARC_COLOURS = ("#1565c0", "#2e7d32", "#ef6c00", "#6a1b9a")
OUTLINE_COLOURS = ("#ffd600", "#00e5ff", "#ff6d00", "#76ff03")


def operator_colours(operators: Sequence[str]) -> dict[str, str]:
    """Each operator's colour on a frame; the algorithm always magenta."""
    out, k = {}, 0
    for op in operators:
        if op.startswith("auto (") and op.endswith(")"):
            out[op] = AUTO_COLOUR
        else:
            out[op] = _ON_FRAME[k % len(_ON_FRAME)]
            k += 1
    return out


def _figure(width_mm: float, height_mm: float) -> Figure:
    fig = Figure(figsize=(width_mm * MM, height_mm * MM), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _style(ax) -> None:
    ax.tick_params(labelsize=FONT - 0.5, length=2.5, width=0.6, pad=1.5)
    for s in ax.spines.values():
        s.set_linewidth(0.6)
    ax.grid(True, lw=0.4, alpha=0.35)


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, facecolor="white")
    return buf.getvalue()


def fit_png(points_xy: np.ndarray | None, fit: dict, outliers: Sequence[int] = (),
            width_mm: float = 84, height_mm: float = 74) -> bytes:
    """The scan plane: the points the arcs were fitted to (grey, outliers red), the algebraic
    circle (dashed) and each arc in its colour with its centre and radius."""
    fig = _figure(width_mm, height_mm)
    ax = fig.add_subplot(1, 1, 1)
    _style(ax)
    if points_xy is not None and len(points_xy):
        out = np.zeros(len(points_xy), dtype=bool)
        rows = np.asarray([i for i in outliers if 0 <= int(i) < len(points_xy)], dtype=int)
        out[rows] = True
        keep = np.flatnonzero(~out)[:: max(1, int((~out).sum()) // 4000)]
        ax.scatter(points_xy[keep, 0], points_xy[keep, 1], s=1.5, c="#9e9e9e", lw=0,
                   label="surface points", rasterized=True)
        if out.any():
            ax.scatter(points_xy[out, 0], points_xy[out, 1], s=2.5, c="#d32f2f", marker="x",
                       lw=0.5, label=f"outliers ({int(out.sum())})")
    alg = fit.get("algebraic") or {}
    if {"cx", "cy", "r"} <= set(alg):
        t = np.linspace(0, 2 * math.pi, 361)
        ax.plot(alg["cx"] + alg["r"] * np.sin(t), alg["cy"] + alg["r"] * np.cos(t), "--",
                color="#455a64", lw=0.7, label=f"circle R {alg['r']:.1f} mm")
    for i, arc in enumerate(fit.get("arcs") or []):
        c = ARC_COLOURS[i % len(ARC_COLOURS)]
        a = np.radians(np.linspace(arc["start_deg"], arc["end_deg"], 200))
        ax.plot(arc["cx"] + arc["r"] * np.sin(a), arc["cy"] + arc["r"] * np.cos(a), color=c,
                lw=1.6, label=f"arc {i + 1}: R {arc['r']:.1f} mm, RMS "
                f"{arc.get('rms_mm', float('nan')):.2f} mm")
        ax.plot([arc["cx"]], [arc["cy"]], "+", color=c, ms=5, mew=1)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (mm)", fontsize=FONT)
    ax.set_ylabel("y (mm)", fontsize=FONT)
    ax.legend(fontsize=FONT - 1.5, loc="lower center", frameon=True, framealpha=0.9,
              markerscale=3, handlelength=1.5)
    fig.tight_layout(pad=0.4)
    return _png(fig)


def force_png(t_s: np.ndarray, force_n: np.ndarray, setpoint_n: np.ndarray,
              theta_deg: np.ndarray, sweep: np.ndarray, width_mm: float = 84,
              height_mm: float = 74) -> bytes:
    """The radial contact force (and its set point) over the time the probe was in contact,
    the sweep shaded; below it, the arc angle θ over the same time."""
    fig = _figure(width_mm, height_mm)
    ax, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.6]})
    for a in (ax, ax2):
        _style(a)
    t0 = float(t_s[0]) if len(t_s) else 0.0
    t = t_s - t0
    if sweep.any():
        lo, hi = t[np.flatnonzero(sweep)[[0, -1]]]
        for a in (ax, ax2):
            a.axvspan(lo, hi, color="#e3f2fd", lw=0, zorder=0)
    ax.plot(t, force_n, color="#1565c0", lw=0.6, label="radial force Fr")
    ax.plot(t, setpoint_n, "--", color="#c62828", lw=0.8, label="set point")
    ax.set_ylabel("Fr (N)", fontsize=FONT)
    top = np.nanmax(np.r_[force_n, setpoint_n, 1.0]) if len(t) else 1.0
    ax.set_ylim(min(0.0, float(np.nanmin(np.r_[force_n, 0.0]))), top * 1.25)
    ax.legend(fontsize=FONT - 1.5, loc="upper right", ncols=2, handlelength=1.5)
    ax2.plot(t, theta_deg, color="#2e7d32", lw=0.8)
    ax2.set_ylabel("θ (°)", fontsize=FONT)
    ax2.set_xlabel("time in contact (s); shaded: the sweep", fontsize=FONT)
    fig.tight_layout(pad=0.4, h_pad=0.3)
    return _png(fig)


def frame_png(image: np.ndarray, spacing_mm: tuple[float, float],
              measurements: Sequence[Measurement], colours: dict[str, str],
              width_mm: float = 82, height_mm: float = 62) -> bytes:
    """A frame in mm with its measurements drawn: each line in its operator's colour (the
    algorithm's dashed), numbered 1, 2, … in the order given (the caption's table)."""
    dz, dl = spacing_mm
    h, w = image.shape[:2]
    fig = _figure(width_mm, height_mm)
    ax = fig.add_subplot(1, 1, 1)
    ax.tick_params(labelsize=FONT - 0.5, length=2.5, width=0.6, pad=1.5)
    ax.imshow(image, cmap="gray", vmin=0, vmax=255, interpolation="bilinear",
              extent=(-w / 2 * dl, w / 2 * dl, h * dz, 0.0))
    for k, m in enumerate(measurements, 1):
        (x1, y1), (x2, y2) = (((p[0] - w / 2) * dl, p[1] * dz) for p in (m.p1_px, m.p2_px))
        c = colours.get(m.operator, "#ffffff")
        ax.plot([x1, x2], [y1, y2], color=c, lw=1.1, ls="--" if m.automatic else "-",
                solid_capstyle="butt")
        ax.plot([x1, x2], [y1, y2], "_" if abs(x2 - x1) < abs(y2 - y1) else "|", color=c,
                ms=5, mew=1.1)
        # labels along the line at one of three heights, so that neighbours (the bean
        # curd's three sites, 2 mm apart) do not hide each other
        t = (0.25, 0.5, 0.75)[(k - 1) % 3]
        side = 1 if (x1 + x2) / 2 <= 0 else -1
        ax.annotate(str(k), (x1 + t * (x2 - x1), y1 + t * (y2 - y1)), xytext=(4 * side, 0),
                    textcoords="offset points", ha="left" if side > 0 else "right",
                    va="center", fontsize=FONT - 1, color="black", fontweight="bold",
                    bbox={"boxstyle": "circle,pad=0.12", "fc": c, "ec": "none"})
    ax.set_xlabel("lateral (mm)", fontsize=FONT)
    ax.set_ylabel("depth (mm)", fontsize=FONT)
    fig.tight_layout(pad=0.3)
    return _png(fig)


def profile_png(theta_deg: np.ndarray, curves: dict[str, np.ndarray],
                points: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
                width_mm: float = 170, height_mm: float = 62) -> bytes:
    """Thickness against θ: the automatic profile's curves (gaps where a layer was not
    found) and, as markers, the clinicians' measurements by site."""
    fig = _figure(width_mm, height_mm)
    ax = fig.add_subplot(1, 1, 1)
    _style(ax)
    order = np.argsort(theta_deg)
    for i, (name, v) in enumerate(curves.items()):
        ax.plot(theta_deg[order], np.asarray(v, dtype=float)[order], lw=1.0,
                color=_ON_PAPER[i % len(_ON_PAPER)], label=name)
    for j, (name, (th, v)) in enumerate((points or {}).items()):
        ax.plot(th, v, "o", ms=3.2, mfc="none", mew=0.9,
                color=_ON_PAPER[(len(curves) + j) % len(_ON_PAPER)], label=name)
    ax.set_xlabel("θ (°)", fontsize=FONT)
    ax.set_ylabel("thickness (mm)", fontsize=FONT)
    ax.legend(fontsize=FONT - 1, loc="best", ncols=min(3, max(1, len(curves) + len(points or
                                                                                    {}))))
    fig.tight_layout(pad=0.4)
    return _png(fig)


def panorama_png(image: np.ndarray, coverage: np.ndarray, origin_mm: tuple[float, float],
                 pixel_mm: float, outlines: Sequence[tuple], width_mm: float = 120,
                 height_mm: float = 100) -> bytes:
    """The compounded panorama in robot mm (x right, y up; white where no frame covers the
    plane) with outlines: ``(label, (N, 2) polygon mm, area cm² or None, colour, dashed)``."""
    rows, cols = image.shape
    x0, y0 = origin_mm
    p = pixel_mm
    extent = (x0 - p / 2, x0 + (cols - 0.5) * p, y0 - (rows - 0.5) * p, y0 + p / 2)
    rgba = np.empty((rows, cols, 4), dtype=np.uint8)
    rgba[..., :3] = image[..., None]
    rgba[..., 3] = np.where(coverage, 255, 0)
    fig = _figure(width_mm, height_mm)
    ax = fig.add_subplot(1, 1, 1)
    _style(ax)
    ax.grid(False)
    ax.imshow(rgba, extent=extent, interpolation="bilinear")
    handles = []
    for label, poly, area, colour, dashed in outlines:
        poly = np.asarray(poly, dtype=float).reshape(-1, 2)
        if not len(poly):
            continue
        xy = np.vstack([poly, poly[:1]])
        ls = "--" if dashed else "-"
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.0, ls=ls)
        handles.append(Line2D([], [], color=colour, lw=1.5, ls=ls,
                              label=f"{label}: {area:.2f} cm²" if area is not None else label))
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)", fontsize=FONT)
    ax.set_ylabel("y (mm)", fontsize=FONT)
    if handles:
        ax.legend(handles=handles, fontsize=FONT - 1.5, loc="lower center", framealpha=0.9)
    fig.tight_layout(pad=0.4)
    return _png(fig)


def bland_altman_png(means: Sequence[float], differences: Sequence[float], bias: float,
                     loa: tuple[float, float], title: str, width_mm: float = 84,
                     height_mm: float = 60) -> bytes:
    """A Bland–Altman plot: the difference of two raters against their mean, with the bias and
    the 95 % limits of agreement."""
    fig = _figure(width_mm, height_mm)
    ax = fig.add_subplot(1, 1, 1)
    _style(ax)
    ax.plot(means, differences, "o", ms=2.5, mfc="none", mew=0.7, color="#1565c0")
    ax.axhline(bias, color="#c62828", lw=0.9, label=f"bias {bias:+.2f} mm")
    for v in loa:
        ax.axhline(v, color="#c62828", lw=0.7, ls="--")
    ax.axhline(0, color="black", lw=0.5)
    ax.plot([], [], "--", color="#c62828", lw=0.7,
            label=f"limits of agreement {loa[0]:+.2f} … {loa[1]:+.2f} mm")
    ax.set_xlabel("mean of the two (mm)", fontsize=FONT)
    ax.set_ylabel("difference (mm)", fontsize=FONT)
    ax.set_title(title, fontsize=FONT)
    ax.legend(fontsize=FONT - 1.5, loc="best")
    fig.tight_layout(pad=0.4)
    return _png(fig)
