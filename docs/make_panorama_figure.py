"""docs/panorama-twin.png: the twin's bean-curd and thigh panoramas with their automatic
outlines (coloured) and the twin's true outlines (white, dashed).

    python docs/make_panorama_figure.py BEAN_SESSION THIGH_SESSION

Each session must have its panorama (``sarco panorama SESSION``)."""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks._panorama_truth import truth_outlines  # noqa: E402
from sarco_gui.store.catalog import open_session  # noqa: E402
from sarco_gui.store.panorama_file import load_panorama, session_poses, session_subject  # noqa: E402

COLOURS = {"bean curd": "tab:orange", "subcutaneous fat": "gold", "rectus femoris": "tab:red",
           "vastus intermedius": "tab:cyan"}


def panel(ax, folder: Path) -> None:
    info = load_panorama(folder)
    data = open_session(folder)
    subject = session_subject(data.meta)
    p = info.panorama
    g = p.grid
    rows, cols = g.shape
    x0, y0 = g.origin_mm
    ext = (x0 - g.pixel_mm / 2, x0 + (cols - 0.5) * g.pixel_mm,
           y0 - (rows - 0.5) * g.pixel_mm, y0 + g.pixel_mm / 2)
    ax.imshow(p.image, cmap="gray", extent=ext, vmin=0, vmax=255)
    truth, _ = truth_outlines(data, subject, info.meta["outline_centre_mm"],
                              session_poses(data).z_mm)
    for t in truth.values():
        q = t.polygon_mm
        ax.plot([*q[:, 0], q[0, 0]], [*q[:, 1], q[0, 1]], "w--", lw=0.8)
    for name, poly in info.outlines.items():
        a = info.meta["areas_cm2"][name]
        tr = truth.get(name)
        lab = f"{name}: {a:.2f} cm²" + (f" (truth {tr.area_cm2:.2f})" if tr else "")
        ax.plot([*poly[:, 0], poly[0, 0]], [*poly[:, 1], poly[0, 1]], color=COLOURS[name],
                lw=1.2, label=lab)
    ax.set_title(f"{subject}: {info.meta['n_frames_used']} frames, "
                 f"{g.pixel_mm:.2f} mm pixels")
    ax.set_xlabel("robot x (mm)")
    ax.set_ylabel("robot y (mm)")
    ax.legend(loc="lower left", fontsize=7)
    ax.set_aspect("equal")


def main() -> None:
    fig, axes = plt.subplots(1, 2, figsize=(13, 6), dpi=110)
    for ax, f in zip(axes, sys.argv[1:3], strict=True):
        panel(ax, Path(f))
    fig.suptitle("Panoramas of the twin's sweeps: automatic outlines (colour) and the twin's "
                 "truth (white dashed)", fontsize=10)
    fig.tight_layout()
    fig.savefig(Path(__file__).with_name("panorama-twin.png"))


if __name__ == "__main__":
    main()
