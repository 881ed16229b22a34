"""Small sessions for the DICOM tests, and the validators they run.

``session_with_results`` writes a layered session (tests/layered.py: frames with bright rows at
known depths, in milliseconds) with a person's and the algorithm's measurements and, if asked, a
small panorama (``panorama.png`` 8-bit grey + alpha and ``panorama.json``), as the panorama
engineer's code will leave it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np

from tests.layered import SPACING, write_session
from tests.orthanc import need

SUBJECT = "subj"  # tests/layered.py's pseudonym
OPERATOR = "op A"  # ... and operator
CLINICIAN = "Dr Jane Roe"
PANORAMA_MM = 0.125

DCIODVFY = shutil.which("dciodvfy")
DCENTVFY = shutil.which("dcentvfy")


def session_with_results(folder: Path, n_frames: int = 12, panorama: bool = True,
                         phantom: str = "thigh") -> Path:
    from sarco_gui.store.measurements import MeasurementBook

    write_session(folder, n_frames, phantom=phantom)
    book = MeasurementBook(folder, CLINICIAN)
    book.add("rectus femoris", 2, "frames/frame_000002.png", -8.0, (40.0, 30.0),
             (40.0, 104.0), SPACING)
    book.add("subcutaneous fat", 2, "frames/frame_000002.png", -8.0, (40.0, 4.0),
             (40.0, 30.0), SPACING)
    book.add("custom", 5, "frames/frame_000005.png", -4.0, (20.0, 30.0), (23.0, 110.0),
             SPACING, label="beside Mr Smith's scar")
    auto = MeasurementBook(folder, "auto (layers 1.0)")
    auto.add("rectus femoris", 3, "frames/frame_000003.png", -6.0, (48.0, 30.0),
             (48.0, 106.0), SPACING, confidence=0.9)
    if panorama:
        write_panorama(folder)
    return folder


def panorama_pixels() -> np.ndarray:
    """(H, W, 2) grey + alpha: a gradient, covered (alpha 255) in the middle only."""
    h, w = 40, 64
    g = np.zeros((h, w, 2), np.uint8)
    g[..., 0] = np.arange(w, dtype=np.uint8)[None, :] * 3 + 20
    g[8:32, 4:60, 1] = 255
    return g


def write_panorama(folder: Path, pixel_mm=PANORAMA_MM) -> None:
    from PIL import Image

    Image.fromarray(panorama_pixels(), "LA").save(folder / "panorama.png")
    (folder / "panorama.json").write_text(json.dumps({"pixel_mm": pixel_mm, "frames": 12}),
                                          encoding="utf-8")


def dciodvfy(path: Path) -> tuple[list[str], list[str]]:
    """dicom3tools' IOD validator on one file: (errors, warnings), each a line."""
    tool = need(DCIODVFY, "dciodvfy", "dicom3tools")
    r = subprocess.run([tool, str(path)], capture_output=True, text=True, timeout=60)
    lines = (r.stdout + r.stderr).splitlines()
    errors = [ln for ln in lines if ln.startswith("Error")]
    warnings = [ln for ln in lines if "Warning" in ln]
    return errors, warnings


def dcentvfy(paths) -> list[str]:
    """dicom3tools' entity checker over the files of one study: the error lines (patient,
    study and series attributes that disagree between files)."""
    tool = need(DCENTVFY, "dcentvfy", "dicom3tools")
    r = subprocess.run([tool, *map(str, paths)], capture_output=True, text=True, timeout=60)
    return [ln for ln in (r.stdout + r.stderr).splitlines() if ln.startswith("Error")]


# warnings dciodvfy gives our files that are expected (each explained in docs/exports.md)
EXPECTED_WARNINGS = (
    "Missing attribute or value that would be needed to build DICOMDIR",  # no DICOMDIR made
    "Unrecognized tag - assuming explicit value representation OK",  # the private pose block
    "Unrecognized defined term <99SARCO>",  # the sites' local coding scheme
    "is only permitted to be empty when actually unknown",  # Laterality: the leg is unknown
)


def unexpected(warnings: list[str]) -> list[str]:
    return [w for w in warnings if not any(e in w for e in EXPECTED_WARNINGS)]
