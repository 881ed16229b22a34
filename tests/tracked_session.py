"""Small tracked sweeps written by the real session writer, and readers of the sequence files
that :mod:`sarco_gui.store.slicer_export` writes, for its tests.

A sweep has a few small random frames, a pose per frame that changes from frame to frame, a
linear guide that moves during the sweep (so a frame's z must really be interpolated in
telemetry.csv), an off-nominal probe calibration in ``session.json``, and, on request, frames
without a pose, a frame past the end of the telemetry, and a change of pixel spacing.

The readers here are written from the readers' C++ source (3D Slicer's
``vtkMRMLLinearTransformSequenceStorageNode::ReadSequenceFileTransforms``, IGSIO's
``vtkIGSIONrrdSequenceIO`` / ``vtkIGSIOMetaImageSequenceIO`` header readers, which PLUS uses):
line by line, ``fgets`` of 1000 characters, the same separators and stops, so a test can tell
whether those programs would find the same transforms and pixels.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from sarco_gui import records as R
from sarco_gui.core.calibration import Rigid, rotation_about
from sarco_gui.store.session import SessionWriter
from tests.tmpfs import tmpfs  # noqa: F401  (the tests import it from here)

SPACING = (0.2, 0.25)  # axial, lateral mm per pixel
FINE = (0.1, 0.125)  # the spacing after a change (the scanner's depth setting)
SHAPE = (24, 16)  # rows, columns
T0, DT = 1.0037, 0.1  # the first frame's time and the frame interval, s


def off_nominal() -> Rigid:
    """A probe calibration far enough from the nominal one for a test to tell them apart."""
    return Rigid(rotation_about((0.2, 0.1, 1.0), 1.5) @ np.diag([1.0, -1.0, -1.0]),
                 (0.7, -0.4, 0.2))


def calibration_record(rigid: Rigid) -> dict:
    """``session.json``'s ``device_calibration`` for a calibration file with ``rigid`` as its
    probe calibration (what ``store.calibration_file.record`` writes)."""
    return {"source": "file", "path": "/etc/sarco/scanner-7.toml", "sha256": "ab" * 32,
            "calibrated": ["image_to_probe"], "missing": [],
            "parameters": {"image_to_probe": rigid.as_dict()},
            "entries": {"image_to_probe": {"procedure": "probe",
                                           "date": "2026-12-01T10:00:00+00:00",
                                           "residuals": {}, "devices": {}}}}


def frame_image(k: int) -> np.ndarray:
    return np.random.default_rng(100 + k).integers(0, 256, SHAPE, dtype=np.uint8)


def write_sweep(folder: Path, n: int = 10, *, calibration: dict | None = None,
                no_pose: tuple[int, ...] = (), late_last: bool = False,
                spacing_from: int | None = None, simulated: bool = True) -> Path:
    """A closed session of ``n`` frames. ``no_pose``: frames whose θ is not finite;
    ``late_last``: the last frame 1 s after the telemetry ends (its z unknown);
    ``spacing_from``: frames from this one on have the :data:`FINE` spacing."""
    folder = Path(folder)
    w = SessionWriter(folder, device_calibration=calibration)
    info = {"subject": "subj", "operator": "op A"}
    if simulated:
        info["simulated"] = {"phantom": "bean-curd"}
    w(R.SessionStarted(0.5, "sweep01", info))
    t_end = T0 + DT * n + 0.1
    for j in range(int(t_end / 0.01) + 1):
        t = 0.01 * j
        w(R.TelemetryRecord(t, "Sweep", 100.0 + 3.0 * t, 60.0, 0.0, 0.0, 2.5, 2.5))
    for k in range(n):
        t = T0 + DT * k
        if late_last and k == n - 1:
            t = t_end + 1.0
        theta = math.nan if k in no_pose else -20.0 + 4.1 * k
        spacing = FINE if spacing_from is not None and k >= spacing_from else SPACING
        w(R.FrameRecord(t, k + 1, theta, 2.0 - 0.7 * k, 60.0 + 0.37 * k, 2.5,
                        frame_image(k), spacing))
    w(R.SessionClosed(t_end, "done", "scan complete"))
    w.close()
    return folder


# --- the session's own files, read independently of the store ----------------------------
def session_table(folder: Path) -> dict:
    """frames.csv and the telemetry's z interpolated at each frame, as arrays."""
    with open(folder / "frames.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    with open(folder / "telemetry.csv", newline="", encoding="utf-8") as f:
        tele = list(csv.DictReader(f))
    col = {k: np.array([float(r[k]) for r in rows]) for k in
           ("t_s", "theta_deg", "psi_deg", "r_mm", "spacing_axial_mm", "spacing_lateral_mm")}
    tt = np.array([float(r["t_s"]) for r in tele])
    zz = np.array([float(r["z_mm"]) for r in tele])
    col["z_mm"] = np.interp(col["t_s"], tt, zz)
    col["index"] = np.array([int(r["index"]) for r in rows])
    col["file"] = [folder / r["file"] for r in rows]
    col["telemetry_end_s"] = float(tt.max())
    return col


# --- the sequence files, read back -------------------------------------------------------
def read_mha(path: Path) -> tuple[dict, np.ndarray]:
    """A MetaImage file: its header fields (in order) and its pixels (N, rows, columns)."""
    raw = path.read_bytes()
    end = raw.index(b"ElementDataFile = LOCAL\n") + len(b"ElementDataFile = LOCAL\n")
    fields = {}
    for line in raw[:end].decode("ascii").splitlines():
        k, _, v = line.partition(" = ")
        fields[k] = v
    cols, rows, n = (int(v) for v in fields["DimSize"].split())
    return fields, np.frombuffer(raw[end:], dtype=np.uint8).reshape(n, rows, cols)


def _fgets_lines(raw: bytes, stop: int):
    """The header as C's ``fgets(line, 1000, f)`` hands it out: each line, split into pieces
    of at most 999 characters."""
    pos = 0
    while pos < stop:
        nl = raw.find(b"\n", pos)
        end = len(raw) if nl < 0 else nl + 1
        end = min(end, pos + 999)
        yield raw[pos:end].decode("latin-1"), end
        pos = end


def slicer_transforms(path: Path) -> tuple[dict, dict]:
    """The transforms 3D Slicer's sequence-file reader takes from ``path``
    (``ReadSequenceFileTransforms``): {name without "Transform": {frame: 4 × 4}}, and
    {frame: the index value it gives the frame (the Timestamp, 3 decimals)}. TransformStatus
    is skipped there, as Slicer skips it."""
    raw = path.read_bytes()
    nrrd = path.name.endswith(".nrrd")
    transforms: dict = {}
    index: dict = {}
    for line, _ in _fgets_lines(raw, len(raw)):
        if nrrd:
            if "#" in line or line.startswith("NRRD"):
                continue
            sep = line.find(":")
        else:
            sep = line.find("=")
        if sep < 0:
            if nrrd:
                break  # the end of the NRRD header
            continue
        name, value = line[:sep], line[sep + 1:]
        if nrrd and line[sep + 1:sep + 2] == "=":
            value = line[sep + 2:]
        name, value = name.strip(), value.strip()
        if name == "ElementDataFile":
            break
        if not name.startswith("Seq_Frame"):
            continue
        number, _, field = name[len("Seq_Frame"):].partition("_")
        frame = int(number)
        if "Transform" in field and "Status" not in field:
            vals = [float(v) for v in value.split()]
            assert len(vals) == 16, (name, value)  # vtkAddonMathUtilities::FromString
            key = field[:-len("Transform")] if field.endswith("Transform") else field
            transforms.setdefault(key, {})[frame] = np.array(vals).reshape(4, 4)
        if field == "Timestamp":
            index[frame] = f"{float(value):.3f}"
    return transforms, index


def plus_header(path: Path) -> tuple[dict, dict, int]:
    """The header as IGSIO's sequence readers (PLUS) take it: the file's fields, each frame's
    fields, and the offset of the pixels (NRRD: after the blank line; MetaImage: after
    ``ElementDataFile = LOCAL``)."""
    raw = path.read_bytes()
    nrrd = path.name.endswith(".nrrd")
    fields: dict = {}
    frames: dict = {}
    offset = None
    for line, end in _fgets_lines(raw, len(raw)):
        if nrrd:
            if line == "\n":
                offset = end
                break
            if "#" in line or line.startswith("NRRD"):
                continue
            sep = line.find(":")
            name, value = line[:sep], line[sep + 1:]
            if line[sep + 1:sep + 2] == "=":
                value = line[sep + 2:]
        else:
            sep = line.find("=")
            if sep < 0:
                continue
            name, value = line[:sep], line[sep + 1:]
        name, value = name.strip(), value.strip()
        if "Seq_Frame" not in name:
            fields[name] = value
            if not nrrd and name == "ElementDataFile":
                offset = end
                break
            continue
        number, _, field = name[len("Seq_Frame"):].partition("_")
        frames.setdefault(int(number), {})[field] = value
    assert offset is not None, "the header never ends"
    return fields, frames, offset
