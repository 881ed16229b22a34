"""Small sessions of layered frames with known thicknesses, written in a few milliseconds, and a
stand-in for the automatic measurement that reads them back exactly.

The frames are not B-mode images (that is the algorithm's own tests' business): each has bright
rows (grey 255) at known depths over a grey 60 background, so a test of the app knows what the
measurement must show. :func:`fake_layers` patches ``sarco_gui.analysis.layers``'s ``analyse``
and ``site_lines`` with a reader of those rows — the app's code under test (the profile, the
review's automatic lines) runs unchanged on it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sarco_gui import records as R
from sarco_gui.analysis import layers as L
from sarco_gui.store.session import SessionWriter

SPACING = (0.2, 0.25)  # axial, lateral mm per pixel
SHAPE = (160, 96)  # rows, columns
SKIN, FASCIA = 4, 30  # rows of the skin and the fat/muscle fascia


def deep_row(k: int) -> int:
    """The deep aponeurosis of frame k (the muscle thickens along the sweep)."""
    return 100 + 2 * k


def no_muscle(k: int) -> bool:
    """Frames whose deep aponeurosis is not in the image (the muscle is "not found")."""
    return k % 5 == 3


def theta_of(k: int, n: int) -> float:
    return -10.0 + 20.0 * k / max(n - 1, 1)


def frame_image(k: int) -> np.ndarray:
    img = np.full(SHAPE, 60, dtype=np.uint8)
    rows = [SKIN, FASCIA] + ([] if no_muscle(k) else [deep_row(k)])
    for r in rows:
        img[r, :] = 255
    return img


def muscle_mm(k: int) -> float:
    return math.nan if no_muscle(k) else (deep_row(k) - FASCIA) * SPACING[0]


FAT_MM = (FASCIA - SKIN) * SPACING[0]


def frame_record(k: int, n: int) -> R.FrameRecord:
    return R.FrameRecord(1.0 + 0.1 * k, k + 1, theta_of(k, n), 0.0, 60.0, 2.5, frame_image(k),
                         SPACING)


def write_session(folder: Path, n_frames: int = 12, phantom: str = "thigh", *,
                  subject: str = "subj", operator: str = "op A") -> Path:
    """A closed session of ``n_frames`` layered frames over θ −10 … 10°."""
    w = SessionWriter(folder)
    w(R.SessionStarted(0.0, "abc123", {"subject": subject, "operator": operator,
                                       "simulated": {"phantom": phantom}}))
    for k in range(20 * n_frames):
        t = 0.05 * k
        w(R.TelemetryRecord(t, "Sweep", 150.0, 60.0, theta_of(k // 20, n_frames), 0.0, 2.5,
                            2.5))
    for k in range(n_frames):
        w(frame_record(k, n_frames))
    w(R.SessionClosed(0.05 * 20 * n_frames, "done", "scan complete"))
    w.close()
    return folder


def _bright_rows(image: np.ndarray) -> list[int]:
    return [int(r) for r in np.flatnonzero(image[:, image.shape[1] // 2] == 255)]


def fake_analyse(image, spacing_mm=None, column=None, *, model=None, scan_subject=None):
    image = np.asarray(image)
    if image.ndim != 2:
        raise L.ImageError("not a grey image")
    rows = _bright_rows(image)
    col = image.shape[1] / 2 if column is None else float(column)
    dz = spacing_mm[0] if spacing_mm else None

    def layer(name, i):
        if len(rows) <= i + 1:
            return L.LayerThickness(name, col, None, None, None, None, 0.0, "not found")
        t = float(rows[i + 1] - rows[i])
        return L.LayerThickness(name, col, float(rows[i]), float(rows[i + 1]), t,
                                t * dz if dz else None, 0.9 if name == "muscle" else 0.4)

    return L.Analysis(image.shape, (0, image.shape[0], 0, image.shape[1]), (),
                      layer("muscle", 1), layer("fat", 0), None,
                      tuple(spacing_mm) if spacing_mm else None, (f"rows {rows}",))


def fake_site_lines(analysis, phantom="thigh"):
    out = []
    for layer, site in ((analysis.fat, "subcutaneous fat"), (analysis.muscle, "rectus femoris")):
        if layer.found:
            x = layer.column_px + 0.5
            out.append(L.SiteLine(site, (x, layer.upper_px), (x, layer.lower_px),
                                  layer.confidence))
    return out


def fake_layers(monkeypatch) -> None:
    """Measure with :func:`fake_analyse` and :func:`fake_site_lines` for this test."""
    from sarco_gui.view import profile

    monkeypatch.setattr(L, "analyse", fake_analyse)
    monkeypatch.setattr(L, "site_lines", fake_site_lines)
    monkeypatch.setattr(profile, "IN_PROCESS_ONLY", True)  # the stand-in is in this process
