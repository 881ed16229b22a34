"""Make docs/screenshot-report.png: the first page of a twin session's PDF report.

    .venv/bin/sarco scan --sim --phantom thigh --subject SP-0427 \\
        --operator "M. Laurent (sonographer)" --out /tmp/demo
    .venv/bin/python docs/make_report_screenshot.py /tmp/demo

The session is copied (its own files are not touched). The copy gets the panorama and the
automatic measurement (as ``sarco panorama`` and ``sarco measure --auto``) if it has none, and
a second rater, ``demo reviewer (twin truth)``: on 24 frames spread over the sweep, the fat,
rectus femoris and vastus intermedius lines placed at the twin's true boundaries
(``frames/*.truth.json``) in the column of the algorithm's line. So the statistics and the
reliability on the page compare the algorithm with the twin's truth — the screenshot shows the
report, not a person's measurements. ``pdftoppm`` (poppler-utils) renders the page.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

DOCS = Path(__file__).resolve().parent
REVIEWER = "demo reviewer (twin truth)"
SITES = {"subcutaneous fat": "subcutaneous fat", "rectus femoris": "rectus femoris",
         "vastus intermedius": "vastus intermedius"}  # site → the twin's tissue name
N_REVIEWED = 24


def _reviewer_lines(folder: Path) -> int:
    from sarco_gui.store.catalog import open_session
    from sarco_gui.store.measurements import MeasurementBook, read_measurements

    data = open_session(folder)
    dz = data.spacing_mm[0]
    autos = [m for m in read_measurements(folder)[0] if m.automatic and m.site in SITES]
    pos = {int(ix): p for p, ix in enumerate(data.frames["index"])}
    frames = sorted({m.frame_index for m in autos})
    chosen = {frames[int(k)] for k in np.linspace(0, len(frames) - 1, N_REVIEWED)}
    items = []
    for m in autos:
        if m.frame_index not in chosen:
            continue
        b = data.frame_truth(pos[m.frame_index])["boundaries_mm"]
        tissue = SITES[m.site]
        top, bot = b.get(f"{tissue} top"), b.get(f"{tissue} bottom")
        c = int(m.p1_px[0])
        if top is None or bot is None or not np.isfinite(top[c] + bot[c]):
            continue
        items.append({"site": m.site, "frame_index": m.frame_index,
                      "frame_file": m.frame_file, "theta_deg": m.theta_deg,
                      "p1": (c + 0.5, top[c] / dz), "p2": (c + 0.5, bot[c] / dz),
                      "spacing_mm": m.spacing_mm})
    MeasurementBook(folder, REVIEWER).add_many(items)
    return len(items)


def main(session: str, out: Path = DOCS / "screenshot-report.png") -> None:
    from sarco_gui.store.auto_measure import PROFILE_NAME, auto_measure_session
    from sarco_gui.store.panorama_file import JSON_NAME, make_panorama
    from sarco_gui.store.report import render_report

    work = Path(tempfile.mkdtemp(prefix="sarco-report-shot-")) / Path(session).name
    shutil.copytree(session, work)
    try:
        if not (work / JSON_NAME).is_file():
            make_panorama(work)
        if not (work / PROFILE_NAME).is_file():
            auto_measure_session(work)
        n = _reviewer_lines(work)
        pdf = work / "report.pdf"
        res = render_report(work, pdf)
        stem = work / "page"
        subprocess.run(["pdftoppm", "-r", "110", "-f", "1", "-l", "1", "-png", "-singlefile",
                        str(pdf), str(stem)], check=True)
        shutil.copyfile(stem.with_suffix(".png"), out)
        print(f"saved {out}: page 1 of {res.pages}; {n} reviewer lines; "
              f"{res.n_measurements} measurements")
    finally:
        shutil.rmtree(work.parent, ignore_errors=True)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    main(sys.argv[1])
