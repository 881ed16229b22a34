"""What the report tests share: a small measured session and poppler's view of a PDF."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from sarco_gui.store.auto_measure import PROFILE_COLUMNS, PROFILE_NAME
from sarco_gui.store.csvfile import write_csv
from sarco_gui.store.measurements import MeasurementBook
from tests import layered
from tests.tmpfs import tmpfs

SUBJECT = "PX-7731"
OPERATOR = "Tech Olsen"
ADA, BEN = "Dr Ada Quist", "Dr Ben Ortiz"
MEASURED = (0, 1, 2, 4, 5, 6)  # frame k (index k + 1); k = 3 shows no deep aponeurosis
X = layered.SHAPE[1] / 2 + 0.5  # the column both clinicians measure in


def poppler(name: str) -> str:
    """The path of a poppler-utils tool; skipped where it is not installed, except on CI
    (installer/setup.sh test installs poppler-utils, so there it must be found)."""
    path = shutil.which(name)
    if path is None:
        if os.environ.get("CI"):
            pytest.fail(f"{name} not found: installer/setup.sh test installs poppler-utils")
        pytest.skip(f"{name} not installed (apt-get install poppler-utils)")
    return path


def measured_session(folder: Path, n_frames: int = 12, profile: bool = True) -> Path:
    """A layered session (tests/layered.py) that two clinicians measured on six frames:

    - fat from the skin (row 4) to row 30 + k % 3 (Ada) and one row deeper on even k (Ben):
      Ada 5.2, 5.4, 5.6, 5.4, 5.6, 5.2 mm, mean 5.40; Ben mean 5.53;
    - rectus femoris from row 30 to the deep aponeurosis, 100 + 2k (Ada: 14.0 + 0.4 k mm,
      mean 15.20, SD 0.95), one row deeper on odd k for Ben (mean 15.27, SD 0.95);

    and, with ``profile``, the automatic profile a ``sarco measure --auto`` would write."""
    layered.write_session(folder, n_frames, subject=SUBJECT, operator=OPERATOR)
    for who, extra in ((ADA, lambda k: 0), (BEN, lambda k: 1 - k % 2)):
        items = []
        for k in MEASURED:
            common = {"frame_index": k + 1, "frame_file": f"frames/frame_{k + 1:06d}.png",
                      "theta_deg": layered.theta_of(k, n_frames),
                      "spacing_mm": layered.SPACING}
            items.append({**common, "site": "subcutaneous fat", "p1": (X, layered.SKIN),
                          "p2": (X, layered.FASCIA + k % 3 + extra(k))})
            items.append({**common, "site": "rectus femoris", "p1": (X, layered.FASCIA),
                          "p2": (X, layered.deep_row(k) + (who == BEN) * (k % 2))})
        MeasurementBook(folder, who).add_many(items)
    if profile:
        rows = [[k + 1, f"{1.0 + 0.1 * k:.4f}", f"{layered.theta_of(k, n_frames):.4f}",
                 "" if np.isnan(layered.muscle_mm(k)) else f"{layered.muscle_mm(k):.4f}",
                 f"{layered.FAT_MM:.4f}", "90.0", "0.9", ""] for k in range(n_frames)]
        write_csv(folder / PROFILE_NAME, [["# layers 1.0"], PROFILE_COLUMNS, *rows])
    return folder


def pdf_text(pdf: Path, page: int | None = None, half: str | None = None) -> str:
    """pdftotext's text of the PDF as laid out on the pages (a table's row is one line), its
    white space collapsed to single spaces: every page, or ``page`` alone, whole or its
    ``half`` ("left" or "right": one of two captions side by side)."""
    where = [] if page is None else ["-f", str(page), "-l", str(page)]
    if half is not None:  # A4 in points: 595 × 842
        where += ["-x", "0" if half == "left" else "298", "-y", "0", "-W", "297", "-H", "842"]
    out = subprocess.run([poppler("pdftotext"), "-layout", *where, str(pdf), "-"],
                         capture_output=True, text=True, check=True).stdout
    return " ".join(out.split())


def pdf_pages(pdf: Path, where: Path, dpi: int = 40) -> list[Path]:
    """The PDF's pages rendered by pdftoppm to PNG files in ``where``."""
    where.mkdir(parents=True, exist_ok=True)
    subprocess.run([poppler("pdftoppm"), "-r", str(dpi), "-png", str(pdf),
                    str(where / "page")], check=True, capture_output=True)
    return sorted(where.glob("page*.png"))


def ink(png: Path) -> float:
    """The fraction of a page image's pixels that are not (nearly) white."""
    with Image.open(png) as im:
        a = np.asarray(im.convert("L"), dtype=np.uint8)
    return float((a < 200).mean())


def small_disk(tmp_path):
    """A 2 MiB tmpfs (root only: these machines and CI run as root) for a real ENOSPC: a
    generator for a fixture (``yield from small_disk(tmp_path)``), unmounted after."""
    with tmpfs(tmp_path / "disk", "size=2m") as d:
        yield d


def fill(disk, leave: int, name: str = "filler.bin") -> None:
    """Take all but ``leave`` bytes of the disk's free space."""
    st = os.statvfs(disk)
    with open(disk / name, "wb") as fh:
        os.posix_fallocate(fh.fileno(), 0, st.f_bavail * st.f_frsize - leave)
