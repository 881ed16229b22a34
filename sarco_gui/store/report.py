"""A session's PDF report for the physician: :func:`render_report`.

What it holds, from the session folder's own files (nothing is recomputed that the project
already keeps; docs/exports.md, "PDF report"):

1. the subject's pseudonym, the scan's date, duration, operator and outcome; the devices as
   they reported themselves, the calibration in force (file, hash, each procedure's date) and
   the force sensor's calibration at the start of the run; the results in short;
2. the surface fit (the points the arcs were fitted to, the arcs, the circle) and the radial
   contact force with its set point and θ over the time in contact;
3. representative frames (up to four, spread over θ, preferring frames a clinician measured)
   with every measurement on them drawn and listed;
4. the thickness profile along the sweep (``auto_measurements.csv``, written by ``sarco measure
   --auto``) with the clinicians' measurements over it, and the panorama with its automatic
   outlines and areas when the session has one (``panorama.png``/``.json``);
5. the statistics of :mod:`sarco_gui.store.statistics` (the paper's Table 4: per site and
   operator, and the average over operators) and the inter-rater reliability of
   :mod:`sarco_gui.store.reliability` (ICC, SEM, MDC95, Bland–Altman) — the same numbers as
   ``sarco session stats``; the automatic lines' review; every data problem; a sign-off.

**Damaged input.** A frame that cannot be read does not stop the report: every frame file is
checked (PNG chunk checksums), a damaged or missing one is named under "Data problems" (with
how many measurements are on it: they stay in the statistics, which come from the
measurement book), and another frame is shown in its place. The same holds for damaged lines
of the CSV files or the measurement book and a damaged panorama or profile (left out, named).
What the report cannot do without is refused with one line: a folder that is not a session,
a ``session.json`` that is missing or damaged (no subject, date or operator to put on a
clinical document), a session still being recorded.

**Auditing** is the callers' (``sarco export report`` through ``cli.export.audited``, the
review window's Export report …, both with ``store.registry.record_export``): this function
only writes the file, so that a DICOM export can wrap the same PDF.

**Writing.** The PDF is laid out in memory, then written to ``OUT.part`` beside ``OUT``,
flushed to the disk and renamed over ``OUT``: a full disk, a cancel or a crash leaves the
previous file or none, and never a truncated PDF under the final name (the ``.part`` is
removed). Figures are drawn with matplotlib's Agg canvas (no pyplot, no GUI), the layout with
reportlab, in DejaVu Sans (shipped with matplotlib, embedded in the PDF) so that θ, ±, ² and
√ print.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import io
import math
import os
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from sarco_gui import __version__
from sarco_gui.errors import ReliabilityError, SarcoError, SessionFormatError
from sarco_gui.records import State
from sarco_gui.store import report_figures as F
from sarco_gui.store.auto_measure import PROFILE_NAME
from sarco_gui.store.catalog import SessionData, live_state, open_session, simulated_phantom
from sarco_gui.store.measurements import (
    Measurement,
    MeasurementBook,
    Outline,
    is_automatic,
    read_outlines,
    region_key,
)
from sarco_gui.store.measurements import read_measurements as _read_measurements
from sarco_gui.store.panorama_file import PanoramaInfo, load_panorama
from sarco_gui.store.reliability import (
    ALL_SITES,
    CSA_SCOPE,
    Reliability,
    csa_reliability,
    session_reliability,
)
from sarco_gui.store.statistics import (
    ALL_OPERATORS,
    CsaRow,
    StatRow,
    csa_statistics,
    site_key,
    site_statistics,
)
from sarco_gui.store.summary import summarize
from sarco_gui.vocabulary import session_state_label

__all__ = ["N_FRAMES", "REPORT_NAME", "ReportCancelled", "ReportResult", "default_report_path",
           "render_report"]

REPORT_NAME = "report.pdf"
N_FRAMES = 4
"""Representative frames shown (at most)."""
CONTACT_STATES = (State.APPROACH, State.SWEEP, State.RETRACT)
"""The force plot's time: the probe on (or leaving) the skin. The sweep's force statistics use
the sweep alone, as ``sarco session summary`` does."""

Progress = Callable[[str, float], None]
"""``progress(what, fraction)``: the stage in words and the fraction done (0 … 1)."""


class ReportCancelled(SarcoError):
    """The caller cancelled the report; nothing was written."""


@dataclass
class ReportResult:
    path: Path
    pages: int
    problems: list[str]  # what the report names under "Data problems"
    frames_shown: list[int]  # frames.csv indices of the representative frames
    n_measurements: int
    bytes: int = 0


def default_report_path(folder: str | Path) -> Path:
    """Where a session's report goes unless told otherwise: ``SESSION/report.pdf``."""
    return Path(folder) / REPORT_NAME


# ------------------------------------------------------------------------------ gathering


@dataclass
class _Facts:
    """Everything the report shows, read from the folder once."""

    data: SessionData
    meta: dict
    state: str
    summary: dict
    measurements: list[Measurement]
    stats: list[StatRow]
    reliability: dict[str, Reliability | str]  # scope → result, or why there is none
    outlines: list[Outline]  # the cross-sectional areas outlined on the panorama
    csa: list[CsaRow]
    reviews: Counter  # verdict → number of automatic lines (as the last verdict per reviewer)
    bad_frames: dict[int, str]  # frame position → why it cannot be read
    shown: list[int]  # positions of the representative frames
    profile: dict | None
    panorama: PanoramaInfo | None
    problems: list[str] = field(default_factory=list)


class _Steps:
    def __init__(self, progress: Progress | None, cancelled: Callable[[], bool] | None):
        self.progress, self.cancelled = progress, cancelled

    def __call__(self, fraction: float, what: str) -> None:
        """Report progress, after raising ReportCancelled if the caller cancelled."""
        if self.cancelled is not None and self.cancelled():
            raise ReportCancelled("the report was cancelled; nothing was written")
        if self.progress is not None:
            self.progress(what, min(max(fraction, 0.0), 1.0))


def _meta_or_refuse(data: SessionData) -> dict:
    if not data.meta:
        why = next((p for p in data.problems if p.startswith("session.json")),
                   "session.json is empty")
        raise SessionFormatError(f"{data.folder}: {why}: a report needs the subject, date and "
                                 "operator it records")
    return data.meta


def _check_frames(data: SessionData, step: _Steps) -> dict[int, str]:
    """Frame position → why its file cannot be read (missing, or a PNG whose chunks fail their
    checksums), for every frame of frames.csv."""
    from PIL import Image, UnidentifiedImageError  # noqa: PLC0415

    bad: dict[int, str] = {}
    n = data.n_frames
    for i in range(n):
        if i % 64 == 0:
            step(0.1 + 0.25 * i / max(n, 1), f"checking frame {i + 1} of {n}")
        path = data.frame_path(i)
        try:
            with Image.open(path) as im:
                im.verify()
        except FileNotFoundError:
            bad[i] = "the file is missing"
        except (OSError, UnidentifiedImageError, ValueError, SyntaxError) as exc:
            bad[i] = f"damaged ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
    return bad


def _read_profile(folder: Path, problems: list[str]) -> dict | None:
    """``auto_measurements.csv`` as arrays (θ, muscle, fat; NaN where not found), or None."""
    path = folder / PROFILE_NAME
    if not path.is_file():
        return None
    cols: dict[str, list[float]] = defaultdict(list)
    algorithm, bad = "", 0
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = csv.reader(fh)
            header: list[str] | None = None
            for row in rows:
                if row and row[0].startswith("#"):
                    algorithm = row[0].lstrip("# ").strip()
                    continue
                if header is None:
                    header = row
                    if not {"theta_deg", "muscle_mm", "fat_mm"} <= set(header):
                        problems.append(f"{PROFILE_NAME}: not the automatic profile's columns; "
                                        "the profile is left out")
                        return None
                    continue
                try:
                    vals = dict(zip(header, row, strict=True))
                    theta = float(vals["theta_deg"])
                    mus = float(vals["muscle_mm"]) if vals["muscle_mm"] else math.nan
                    fat = float(vals["fat_mm"]) if vals["fat_mm"] else math.nan
                except (ValueError, KeyError):
                    bad += 1
                    continue
                cols["theta"].append(theta)
                cols["muscle"].append(mus)
                cols["fat"].append(fat)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        problems.append(f"{PROFILE_NAME} cannot be read ({exc}); the profile is left out")
        return None
    if bad:
        problems.append(f"{PROFILE_NAME}: {bad} damaged line(s) skipped")
    if not cols["theta"]:
        return None
    return {"algorithm": algorithm, **{k: np.asarray(v, dtype=float) for k, v in cols.items()}}


def _pick_frames(data: SessionData, ms: list[Measurement], bad: dict[int, str],
                 k: int) -> list[int]:
    """Up to ``k`` readable frames spread evenly over θ: among those a clinician measured if
    any, else those with any measurement, else all."""
    pos = {int(ix): p for p, ix in enumerate(data.frames["index"])}
    by_clinician = {pos[m.frame_index] for m in ms if not m.automatic and m.frame_index in pos}
    by_anyone = {pos[m.frame_index] for m in ms if m.frame_index in pos}
    for pool in (by_clinician, by_anyone, set(range(data.n_frames))):
        cands = sorted((p for p in pool if p not in bad),
                       key=lambda p: (data.frames["theta_deg"][p], p))
        if cands:
            take = np.unique(np.round(np.linspace(0, len(cands) - 1, min(k, len(cands)))))
            return sorted((cands[int(t)] for t in take), key=lambda p: data.frames["theta_deg"][p])
    return []


def _gather(folder: Path, n_frames: int, step: _Steps) -> _Facts:
    step(0.0, "reading the session")
    data = open_session(folder)
    meta = _meta_or_refuse(data)
    state = live_state(data.folder, str(meta.get("state", "unknown")))
    if state == "recording":
        raise SessionFormatError(f"{data.folder}: a scan is still recording this session; "
                                 "make the report when it has ended")
    summary = summarize(data.folder)
    problems = list(data.problems)
    ms, mproblems = _read_measurements(data.folder)
    problems += mproblems
    step(0.08, "statistics")
    stats = site_statistics(ms)
    rel: dict[str, Reliability | str] = {}
    for scope in [ALL_SITES, *dict.fromkeys(r.site for r in stats)]:
        try:
            rel[scope] = session_reliability(ms, scope)
        except ReliabilityError as exc:
            rel[scope] = str(exc)
    outlines = read_outlines(data.folder)[0]  # (its problems are the book's, listed once)
    csa = csa_statistics(outlines)
    if outlines:
        try:
            rel[CSA_SCOPE] = csa_reliability(outlines)
        except ReliabilityError as exc:
            rel[CSA_SCOPE] = str(exc)
    reviews: Counter = Counter()
    if ms:
        book = MeasurementBook(data.folder, "report")  # reads the log; writes nothing
        reviews.update(r.verdict for r in book.reviews() if r.verdict)
    bad = _check_frames(data, step)
    if bad:
        on = Counter(m.frame_index for m in ms)
        first = sorted(bad)[:8]
        listed = "; ".join(
            f"frame {int(data.frames['index'][p])} ({data.frames['file'][p]}): {bad[p]}"
            + (f", {on[int(data.frames['index'][p])]} measurement(s) on it are in the "
               "statistics but cannot be shown" if on[int(data.frames['index'][p])] else "")
            for p in first)
        more = f"; and {len(bad) - len(first)} more" if len(bad) > len(first) else ""
        # the catalog's count of missing files says less than this line: this one replaces it
        problems = [p for p in problems if "frame files listed in frames.csv are missing"
                    not in p]
        problems.append(f"{len(bad)} of {data.n_frames} frames cannot be read: {listed}{more}")
    profile = _read_profile(data.folder, problems)
    try:
        pano = load_panorama(data.folder)
    except SessionFormatError as exc:
        problems.append(f"the panorama is left out: {exc}")
        pano = None
    shown = _pick_frames(data, ms, bad, n_frames)
    return _Facts(data, meta, state, summary, ms, stats, rel, outlines, csa, reviews, bad,
                  shown, profile, pano, problems)


# ------------------------------------------------------------------------------ layout


def _fonts() -> tuple[str, str, str]:
    """DejaVu Sans from matplotlib's own data, registered once with reportlab."""
    import matplotlib  # noqa: PLC0415
    from reportlab.lib.fonts import addMapping  # noqa: PLC0415
    from reportlab.pdfbase import pdfmetrics  # noqa: PLC0415
    from reportlab.pdfbase.ttfonts import TTFont  # noqa: PLC0415

    names = ("DejaVuSans", "DejaVuSans-Bold", "DejaVuSans-Oblique")
    if names[0] not in pdfmetrics.getRegisteredFontNames():
        d = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
        for n in names:
            pdfmetrics.registerFont(TTFont(n, str(d / f"{n}.ttf")))
        addMapping(names[0], 0, 0, names[0])
        addMapping(names[0], 1, 0, names[1])
        addMapping(names[0], 0, 1, names[2])
        addMapping(names[0], 1, 1, names[1])
    return names


INK = "#1a1a1a"
MUTED = "#5f6b73"
RULE = "#9aa7b0"
HEAD_BG = "#e8eef3"
BAND = "#1f4e79"
WARN_BG = "#fff4e5"
WARN_INK = "#8a4b00"
SIM_INK = "#b71c1c"


class _Styles:
    def __init__(self) -> None:
        from reportlab.lib import colors  # noqa: PLC0415
        from reportlab.lib.styles import ParagraphStyle  # noqa: PLC0415

        regular, bold, italic = _fonts()
        self.regular, self.bold, self.italic = regular, bold, italic
        base = ParagraphStyle("base", fontName=regular, fontSize=8.5, leading=11,
                              textColor=colors.HexColor(INK))
        self.body = base
        self.small = ParagraphStyle("small", parent=base, fontSize=7.5, leading=9.5)
        self.muted = ParagraphStyle("muted", parent=self.small,
                                    textColor=colors.HexColor(MUTED))
        self.cell = ParagraphStyle("cell", parent=base, fontSize=7.8, leading=9.6)
        self.cell_bold = ParagraphStyle("cellb", parent=self.cell, fontName=bold)
        self.title = ParagraphStyle("title", parent=base, fontName=bold, fontSize=17,
                                    leading=21, textColor=colors.HexColor(BAND))
        self.subtitle = ParagraphStyle("subtitle", parent=base, fontSize=9.5, leading=12,
                                       textColor=colors.HexColor(MUTED))
        self.h2 = ParagraphStyle("h2", parent=base, fontName=bold, fontSize=10.5, leading=13,
                                 spaceBefore=9, spaceAfter=3,
                                 textColor=colors.HexColor(BAND))
        self.h3 = ParagraphStyle("h3", parent=base, fontName=bold, fontSize=8.8, leading=11,
                                 spaceBefore=5, spaceAfter=2)
        self.caption = ParagraphStyle("caption", parent=self.small,
                                      textColor=colors.HexColor(MUTED), spaceBefore=1,
                                      spaceAfter=4)
        self.warn = ParagraphStyle("warn", parent=base, textColor=colors.HexColor(WARN_INK))
        self.sim = ParagraphStyle("sim", parent=base, fontName=bold, fontSize=9,
                                  textColor=colors.HexColor(SIM_INK))


def _p(text: str, style) -> object:
    from reportlab.platypus import Paragraph  # noqa: PLC0415

    return Paragraph(text, style)


def _e(v) -> str:
    """A value from the session as paragraph text (escaped: a pseudonym may hold '<' or '&')."""
    return escape(str(v))


def _num(v, d: int = 2, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.{d}f}{unit}"


def _when(iso: str) -> str:
    """ISO 8601 as the report prints it: date, time to the second, the UTC offset."""
    if not iso:
        return "unknown"
    for fmt in ("%Y-%m-%dT%H:%M:%S%z", "%Y-%m-%dT%H:%M:%S.%f%z"):
        try:
            t = _dt.datetime.strptime(iso, fmt)
            break
        except ValueError:
            t = None
    if t is None:
        try:
            t = _dt.datetime.fromisoformat(iso)
        except ValueError:
            return iso
    off = t.strftime("%z")
    tz = "UTC" if off in ("+0000", "") else f"UTC{off[:3]}:{off[3:]}"
    return t.strftime("%Y-%m-%d %H:%M:%S") + f" ({tz})"


def _table(rows, widths, styles: _Styles, *, header: bool = True, right=(),
           zebra: bool = True, extra=()):
    """A table of paragraphs: the header row shaded, the columns in ``right`` (numbers)
    right-aligned, thin rules."""
    from reportlab.lib import colors  # noqa: PLC0415
    from reportlab.lib.styles import ParagraphStyle  # noqa: PLC0415
    from reportlab.platypus import Table, TableStyle  # noqa: PLC0415

    styles_for = {}
    for bold in (False, True):
        for rj in (False, True):
            base = styles.cell_bold if bold else styles.cell
            styles_for[bold, rj] = ParagraphStyle(f"t{bold}{rj}", parent=base,
                                                  alignment=2 if rj else 0)

    def cell(v, r, c):
        if not isinstance(v, str):
            return v
        return _p(v, styles_for[header and r == 0, c in right])

    body = [[cell(v, r, c) for c, v in enumerate(row)] for r, row in enumerate(rows)]
    t = Table(body, colWidths=widths, repeatRows=1 if header else 0, hAlign="LEFT")
    cmds = [("VALIGN", (0, 0), (-1, -1), "TOP"),
            ("LEFTPADDING", (0, 0), (-1, -1), 3), ("RIGHTPADDING", (0, 0), (-1, -1), 3),
            ("TOPPADDING", (0, 0), (-1, -1), 1.6), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.6),
            ("LINEBELOW", (0, -1), (-1, -1), 0.5, colors.HexColor(RULE))]
    if header:
        cmds += [("BACKGROUND", (0, 0), (-1, 0), colors.HexColor(HEAD_BG)),
                 ("LINEABOVE", (0, 0), (-1, 0), 0.8, colors.HexColor(BAND)),
                 ("LINEBELOW", (0, 0), (-1, 0), 0.5, colors.HexColor(RULE)),
                 ("VALIGN", (0, 0), (-1, 0), "BOTTOM")]
    if zebra:
        for r in range(1 if header else 0, len(rows)):
            if (r - (1 if header else 0)) % 2 == 1:
                cmds.append(("BACKGROUND", (0, r), (-1, r), colors.HexColor("#f6f8fa")))
    t.setStyle(TableStyle(cmds + list(extra)))
    return t


def _kv(pairs, widths, styles: _Styles):
    """Label–value pairs in two columns of pairs (label muted, value plain)."""
    from reportlab.lib import colors  # noqa: PLC0415
    from reportlab.platypus import Table, TableStyle  # noqa: PLC0415

    half = (len(pairs) + 1) // 2
    left, right = pairs[:half], pairs[half:]
    rows = []
    for i in range(half):
        row = []
        for side in (left, right):
            if i < len(side):
                k, v = side[i]
                row += [_p(_e(k), styles.muted), _p(v, styles.cell)]
            else:
                row += ["", ""]
        rows.append(row)
    t = Table(rows, colWidths=widths, hAlign="LEFT")
    t.setStyle(TableStyle([("VALIGN", (0, 0), (-1, -1), "TOP"),
                           ("LEFTPADDING", (0, 0), (-1, -1), 3),
                           ("RIGHTPADDING", (0, 0), (-1, -1), 3),
                           ("TOPPADDING", (0, 0), (-1, -1), 1.8),
                           ("BOTTOMPADDING", (0, 0), (-1, -1), 1.8),
                           ("LINEBELOW", (0, 0), (-1, -1), 0.3, colors.HexColor("#d5dde3"))]))
    return t


def _boxed(flowables, styles: _Styles, *, background: str, border: str, width: float):
    from reportlab.lib import colors  # noqa: PLC0415
    from reportlab.platypus import Table, TableStyle  # noqa: PLC0415

    t = Table([[flowables]], colWidths=[width], hAlign="LEFT")
    t.setStyle(TableStyle([("BACKGROUND", (0, 0), (-1, -1), colors.HexColor(background)),
                           ("BOX", (0, 0), (-1, -1), 0.8, colors.HexColor(border)),
                           ("LEFTPADDING", (0, 0), (-1, -1), 6),
                           ("RIGHTPADDING", (0, 0), (-1, -1), 6),
                           ("TOPPADDING", (0, 0), (-1, -1), 4),
                           ("BOTTOMPADDING", (0, 0), (-1, -1), 5)]))
    return t


def _image(png: bytes, width_mm: float, height_mm: float):
    from reportlab.lib.units import mm  # noqa: PLC0415
    from reportlab.platypus import Image  # noqa: PLC0415

    return Image(io.BytesIO(png), width=width_mm * mm, height=height_mm * mm)


# ------------------------------------------------------------------------------ sections

PAGE_W_MM, PAGE_H_MM = 210.0, 297.0
MARGIN_MM = 16.0
TEXT_W_MM = PAGE_W_MM - 2 * MARGIN_MM


def _operators(ms: list[Measurement]) -> list[str]:
    """Clinicians by name, then the algorithm (the statistics' order otherwise)."""
    ops = sorted({m.operator for m in ms}, key=lambda o: (is_automatic(o), o.casefold(), o))
    return ops


def _site_name(site: str) -> str:
    return site


def _results(f: _Facts, s: _Styles) -> list:
    from reportlab.lib.units import mm  # noqa: PLC0415

    out = [_p("Results", s.h2)]
    avg = [r for r in f.stats if r.operator == ALL_OPERATORS]
    if not avg:
        out.append(_p("No thickness has been measured on this session yet (no measurement "
                      "book, or an empty one). Measure in the review window, or run "
                      "<i>sarco measure --auto SESSION</i> for the automatic measurement.",
                      s.body))
    else:
        rows = [["Site", "Thickness (mm), mean ± SD across angles",
                 "ICC(2,1) [95 % CI]", "Measured by (angles)"]]
        per_site = defaultdict(list)
        for r in f.stats:
            if r.operator != ALL_OPERATORS:
                per_site[r.site].append(f"{_e(r.operator)}: {r.n_angles}")
        for r in avg:
            rel = f.reliability.get(r.site)
            icc = (f"{rel.icc2_1.value:.3f} [{rel.icc2_1.ci_low:.3f}, "
                   f"{rel.icc2_1.ci_high:.3f}]" if isinstance(rel, Reliability) else "–")
            sd = f" ± {r.sd_mm:.2f}" if r.sd_mm is not None else ""
            rows.append([f"<b>{_e(r.site)}</b>", f"<b>{r.mean_mm:.2f}</b>{sd}", icc,
                         "<br/>".join(per_site[r.site])])
        out.append(_table(rows, [42 * mm, 40 * mm, 38 * mm, 58 * mm], s, right={1, 2}))
        out.append(_p("Per site: each operator's measurements on one frame are averaged (one "
                      "value per scan angle θ); the mean and SD are taken across angles, then "
                      "averaged over operators (Table 4 of the method paper; page "
                      "“Statistics”). The automatic measurement counts as an operator "
                      "of its own, <i>auto (…)</i>.", s.caption))
    areas = (f.panorama.meta.get("areas_cm2") or {}) if f.panorama else {}
    csa_avg = [r for r in f.csa if r.operator == ALL_OPERATORS]
    if csa_avg:
        out.append(_p("Cross-sectional area outlined on the panorama: " + "; ".join(
            f"<b>{_e(r.region)}</b> {r.mean_cm2:.2f}"
            + (f" ± {r.sd_cm2:.2f}" if r.sd_cm2 is not None else "")
            + f" cm² ({r.n_operators} operator{'s' if r.n_operators > 1 else ''})"
            for r in csa_avg) + " — mean ± SD between operators.", s.body))
    elif areas:
        out.append(_p("Cross-sectional area from the panorama's automatic outline: " +
                      "; ".join(f"<b>{_e(k)}</b> {v:.2f} cm²" for k, v in areas.items()),
                      s.body))
    if f.reviews:
        out.append(_p("Automatic lines reviewed by a clinician: "
                      f"{f.reviews.get('accept', 0)} accepted, "
                      f"{f.reviews.get('reject', 0)} rejected.", s.body))
    return out


def _quality(f: _Facts, s: _Styles) -> list:
    sm = f.summary
    force = sm["force"]
    sp = ((f.meta.get("config") or {}).get("scan") or {}).get("force_setpoint_n")
    items = []
    if force.get("mean_n") is not None:
        items.append(f"Radial contact force during the sweep {force['mean_n']:.2f} ± "
                     f"{force['sd_n']:.2f} N (range {force['min_n']:.2f}–{force['max_n']:.2f} "
                     f"N)" + (f", set point {sp:.2f} N" if sp is not None else "") + ".")
    scan = (f.meta.get("config") or {}).get("scan") or {}
    if scan.get("mode"):
        items.append(f"Sweep: {_e(scan['mode'])}, planned θ "
                     f"{_num(scan.get('theta_start_deg'), 1)}° … "
                     f"{_num(scan.get('theta_end_deg'), 1)}° at "
                     f"{_num(scan.get('sweep_speed_deg_s'), 2)} °/s.")
    th = sm.get("theta_range_deg")
    items.append(f"{sm['n_frames']} frames recorded" +
                 (f" over θ {th[0]:.1f}° … {th[1]:.1f}°" if th else "") +
                 (f"; {sm['n_frames_dropped']} dropped (no pose near them)"
                  if sm.get("n_frames_dropped") else "") + ".")
    faults = sm.get("faults") or []
    for fl in faults:
        items.append(f"<font color='{SIM_INK}'><b>Fault</b></font> {_e(fl.get('kind', ''))} at "
                     f"{_num(fl.get('t_s'), 1)} s: {_e(fl.get('message', ''))} → "
                     f"{_e(fl.get('reaction', ''))}")
    for g in sm.get("warning_groups") or []:
        n = g["count"]
        items.append(f"Warning{f' ({n}×)' if n > 1 else ''}: {_e(g['message'])}")
    out = [_p("Scan quality", s.h2)]
    out += [_p("• " + t, s.body) for t in items]
    if f.problems:
        out.append(_p(f"<b>Data problems ({len(f.problems)})</b> — listed in full on the last "
                      "page; the report is made from what could be read.", s.warn))
    return out


def _identity(f: _Facts, s: _Styles, generated: str) -> list:
    from reportlab.lib.units import mm  # noqa: PLC0415

    m, sm = f.meta, f.summary
    ms = f.measurements
    clinicians = [o for o in _operators(ms) if not is_automatic(o)]
    algo = [o for o in _operators(ms) if is_automatic(o)]
    dur = sm.get("device_time_s")
    state = session_state_label(f.state)
    reason = m.get("reason") or ""
    outcome = f"<b>{_e(state)}</b>" + (f" — {_e(reason)}" if reason else "")
    if f.state != "done":
        outcome = f"<font color='{SIM_INK}'>{outcome}</font>"
    pairs = [
        ("Subject (pseudonym)", f"<b>{_e(m.get('subject') or '—')}</b>"),
        ("Scan date", _e(_when(str(m.get("started_at") or "")))),
        ("Scan operator", _e(m.get("operator") or "— (not recorded)")),
        ("Outcome", outcome),
        ("Measured by", _e(", ".join(clinicians) or "no clinician yet")
         + (f" · automatic: {_e(', '.join(algo))}" if algo else "")),
        ("Session ID", _e(m.get("session_id") or "—")),
        ("Duration", f"{dur:.0f} s (sweep {sm['sweep_device_time_s']:.0f} s)"
         if dur is not None and sm.get("sweep_device_time_s") is not None
         else (f"{dur:.0f} s" if dur is not None else "—")),
        ("Report made", _e(generated)),
        ("Measurements", f"{len(ms)} on {len({x.frame_index for x in ms})} frames"),
        ("Session folder", _e(f.data.folder.name)),
    ]
    return [_kv(pairs, [30 * mm, 59 * mm, 27 * mm, 62 * mm], s)]


def _device_section(f: _Facts, s: _Styles) -> list:
    from reportlab.lib.units import mm  # noqa: PLC0415

    m = f.meta
    out = [_p("Device and calibration", s.h2)]
    devs = [d for d in (m.get("devices") or []) if isinstance(d, dict)]
    if devs:
        rows = [["Device", "Driver", "State when opened"]]
        for d in devs:
            rows.append([_e(d.get("device", "")), _e(d.get("driver", "")),
                         _e(d.get("state", ""))])
        out.append(_table(rows, [34 * mm, 82 * mm, 62 * mm], s))
    else:
        out.append(_p("The session did not record its devices.", s.body))
    dc = m.get("device_calibration") if isinstance(m.get("device_calibration"), dict) else {}
    out.append(_p("Calibration in force", s.h3))
    if not dc:
        out.append(_p("Not recorded by this session.", s.body))
    else:
        src = dc.get("source", "?")
        path = dc.get("path")
        sha = str(dc.get("sha256") or "")
        line = (f"Source: <b>{_e(src)}</b>" + (f" — {_e(Path(str(path)).name)}" if path else "")
                + (f", SHA-256 {_e(sha[:16])}…" if sha else ""))
        missing = list(dc.get("missing") or [])
        if missing:
            line += (f". <font color='{WARN_INK}'>Not calibrated (nominal values used): "
                     f"{_e(', '.join(missing))}</font>")
        out.append(_p(line, s.body))
        by_proc: dict[str, dict] = {}
        for param, e in (dc.get("entries") or {}).items():
            if not isinstance(e, dict):
                continue
            p = by_proc.setdefault(str(e.get("procedure", "?")),
                                   {"date": e.get("date", ""), "params": [], "res": {}})
            p["params"].append(param)
            p["res"] = e.get("residuals") or {}
        if by_proc:
            rows = [["Procedure", "Date", "Parameters", "Residual"]]
            for proc, p in by_proc.items():
                rows.append([_e(proc), _e(_when(str(p["date"]))[:16]),
                             _e(", ".join(p["params"])), _e(_residual(p["res"]))])
            out.append(_table(rows, [22 * mm, 30 * mm, 86 * mm, 40 * mm], s))
    cal = m.get("calibration") if isinstance(m.get("calibration"), dict) else {}
    force = cal.get("force") if isinstance(cal.get("force"), dict) else None
    bits = []
    if force:
        b = force.get("bias_n") or []
        bits.append("force sensor calibrated at the start of the run: bias "
                    f"({', '.join(f'{v:+.3f}' for v in b)}) N, probe mass "
                    f"{_num(force.get('probe_mass_kg'), 3)} kg")
    sp = f.data.spacing_mm
    if sp:
        bits.append(f"frame pixel {sp[0]:.3f} mm axial × {sp[1]:.3f} mm lateral")
    lat = ((m.get("config") or {}).get("ultrasound") or {}).get("latency_ms")
    if lat is not None:
        bits.append(f"image latency {lat:.1f} ms")
    if bits:
        out.append(_p("At the scan: " + "; ".join(bits) + ".", s.body))
    return out


def _residual(res: dict) -> str:
    """One residual that says how good a procedure was: its RMS in mm if it has one."""
    keys = [k for k in res if "rms" in k and isinstance(res[k], (int, float))]
    k = next((k for k in keys if k.endswith("_mm")), keys[0] if keys else None)
    if k is None:
        return "–"
    unit = k.rsplit("_", 1)[-1] if "_" in k else ""
    unit = {"mm": " mm", "px": " px", "n": " N", "deg": "°", "grey": " grey"}.get(unit, "")
    name = k.replace("_mm", "").replace("_px", "").replace("_n", "").replace("_", " ")
    return f"{name} {res[k]:.3g}{unit}"


def _fit_force(f: _Facts, s: _Styles, step: _Steps) -> list:
    from reportlab.lib.units import mm  # noqa: PLC0415
    from reportlab.platypus import Table  # noqa: PLC0415

    out = [_p("Surface fit and contact force", s.h2)]
    fit = f.data.fit
    cells = []
    if fit:
        pts = f.data.scan_plane_points()
        png = F.fit_png(pts, fit, fit.get("outliers") or [])
        alg = fit.get("algebraic") or {}
        cap = (f"Scan plane (robot frame, seen from the front): {fit.get('n_points', '?')} "
               f"surface points from the camera, {len(fit.get('arcs') or [])} arcs fitted "
               f"({_e(fit.get('method', ''))}); RMS error {_num(fit.get('rms_error_mm'), 2)} "
               f"mm, max {_num(fit.get('max_error_mm'), 2)} mm"
               + (f"; circle centre ({alg['cx']:.1f}, {alg['cy']:.1f}) mm" if alg else "")
               + ".")
        cells.append([_image(png, 86, 76), _p(cap, s.caption)])
    else:
        cells.append([_p("No surface fit in this session (reused from another, or the run "
                         "ended before it).", s.body)])
    step(0.45, "the force plot")
    tele = f.data.telemetry
    contact = np.isin(tele["state"], [str(x) for x in CONTACT_STATES])
    if contact.any():
        sel = np.flatnonzero(contact)
        sl = slice(sel[0], sel[-1] + 1)
        force = np.where(contact[sl], tele["force_n"][sl], np.nan)
        png = F.force_png(tele["t_s"][sl], force, tele["force_setpoint_n"][sl],
                          tele["theta_deg"][sl], tele["state"][sl] == State.SWEEP)
        cap = ("Radial contact force Fr (gravity-compensated) and its set point over the "
               "approach, the sweep (shaded) and the retract; below, the arc angle θ.")
        cells.append([_image(png, 86, 76), _p(cap, s.caption)])
    else:
        cells.append([_p("The probe never touched the skin in this session: no force plot.",
                         s.body)])
    t = Table([cells], colWidths=[89 * mm, 89 * mm], hAlign="LEFT")
    t.setStyle([("VALIGN", (0, 0), (-1, -1), "TOP"), ("LEFTPADDING", (0, 0), (-1, -1), 0),
                ("RIGHTPADDING", (0, 0), (-1, -1), 3)])
    out.append(t)
    return out


def _frames(f: _Facts, s: _Styles, step: _Steps) -> list:
    from reportlab.lib.units import mm  # noqa: PLC0415
    from reportlab.platypus import Table  # noqa: PLC0415

    out = [_p("Representative frames", s.h2)]
    d = f.data
    if not f.shown:
        out.append(_p("No frame of this session can be shown (none recorded, or none "
                      "readable).", s.body))
        return out
    ops = _operators(f.measurements)
    colours = F.operator_colours(ops)
    by_frame = defaultdict(list)
    for m in f.measurements:
        by_frame[m.frame_index].append(m)
    cells = []
    for k, p in enumerate(f.shown):
        step(0.5 + 0.15 * k / len(f.shown), f"drawing frame {k + 1} of {len(f.shown)}")
        index = int(d.frames["index"][p])
        try:
            img = d.frame_image(p)
        except SessionFormatError as exc:  # passed the checksum, failed to decode
            f.problems.append(f"frame {index}: {exc}")
            cells.append([_p(f"Frame {index} cannot be shown: {_e(exc)}", s.warn)])
            continue
        ms = sorted(by_frame.get(index, []), key=lambda m: (is_automatic(m.operator),
                                                            m.operator, site_key(m)))
        spacing = d.spacing_mm or (1.0, 1.0)
        h, w = img.shape[:2]
        ratio = (h * spacing[0]) / max(w * spacing[1], 1e-9)
        hmm = float(np.clip(72 * ratio + 14, 34, 78))
        png = F.frame_png(img, spacing, ms, colours, width_mm=86, height_mm=hmm)
        head = (f"<b>Frame {index}</b> · θ {d.frames['theta_deg'][p]:+.1f}° · "
                f"ψ {d.frames['psi_deg'][p]:+.1f}° · Fr {d.frames['force_n'][p]:.2f} N")
        rows = [["", "Site", "mm", "By"]]
        for j, m in enumerate(ms, 1):
            sw = f"<font color='{colours.get(m.operator, '#000')}'>■</font>&nbsp;{j}"
            conf = (f" <font color='{MUTED}'>conf. {m.confidence:.2f}</font>"
                    if m.confidence is not None else "")
            rows.append([sw, _e(site_key(m)), f"{m.thickness_mm:.2f}",
                         _e(m.operator) + conf])
        block = [_p(head, s.small), _image(png, 86, hmm)]
        if ms:
            block.append(_table(rows, [9 * mm, 27 * mm, 10 * mm, 40 * mm], s,
                                right={2}, zebra=False))
        else:
            block.append(_p("No measurement on this frame.", s.caption))
        cells.append(block)
    grid = [cells[i:i + 2] + ([""] if len(cells[i:i + 2]) == 1 else [])
            for i in range(0, len(cells), 2)]
    t = Table(grid, colWidths=[89 * mm, 89 * mm], hAlign="LEFT")
    t.setStyle([("VALIGN", (0, 0), (-1, -1), "TOP"), ("LEFTPADDING", (0, 0), (-1, -1), 0),
                ("RIGHTPADDING", (0, 0), (-1, -1), 3), ("BOTTOMPADDING", (0, 0), (-1, -1), 8)])
    out.append(t)
    out.append(_p("Frames spread over the sweep's θ"
                  + (" among those a clinician measured" if any(not m.automatic for m in
                                                                f.measurements) else "")
                  + ". Lines: solid, a clinician's; dashed magenta, the automatic "
                  "measurement (with its confidence, 0–1). Depth from the probe face; lateral 0 "
                  "at the array's centre.", s.caption))
    return out


def _profile(f: _Facts, s: _Styles, step: _Steps) -> list:
    step(0.47, "the thickness profile")
    out = [_p("Thickness profile along the sweep", s.h2)]
    prof = f.profile
    phantom = simulated_phantom(f.meta)
    points: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    per: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    theta_of = {}
    for m in f.measurements:
        if not m.automatic:
            per[site_key(m)][m.frame_index].append(m.thickness_mm)
            theta_of[m.frame_index] = m.theta_deg
    for site, frames in per.items():
        idx = sorted(frames, key=lambda i: theta_of[i])
        points[f"{site} (clinicians)"] = (np.array([theta_of[i] for i in idx]),
                                          np.array([np.mean(frames[i]) for i in idx]))
    if prof is None and not points:
        out.append(_p("No automatic profile in this session (run <i>sarco measure --auto "
                      "SESSION</i>, or Auto-measure all frames in the review) and no "
                      "clinician's measurement to plot.", s.body))
    else:
        curves = {}
        if prof is not None:
            muscle = "bean-curd block" if phantom == "bean-curd" else "muscle"
            curves = {f"{muscle} (automatic)": prof["muscle"]}
            if np.isfinite(prof["fat"]).any():
                curves["subcutaneous fat (automatic)"] = prof["fat"]
        theta = prof["theta"] if prof is not None else np.empty(0)
        png = F.profile_png(theta, curves, points)
        out.append(_image(png, TEXT_W_MM, 62))
        found = int(np.isfinite(prof["muscle"]).sum()) if prof is not None else 0
        cap = (f"Automatic measurement at each frame's centre ({_e(prof['algorithm'])}, "
               f"{PROFILE_NAME}): found on {found} of {len(theta)} frames; a gap is a frame "
               "where the layer was not found. " if prof is not None else
               "No automatic profile in this session. ")
        cap += ("Circles: the clinicians' measurements (mean per frame)." if points else "")
        out.append(_p(cap, s.caption))
    return out


def _panorama(f: _Facts, s: _Styles, step: _Steps) -> list:
    step(0.72, "the panorama")
    out = [_p("Panorama", s.h2)]
    pano = f.panorama
    if pano is None:
        out.append(_p("No panorama in this session (make one with <i>sarco panorama "
                      "SESSION</i>).", s.body))
        return out
    pm = pano.panorama
    rows, cols = pm.image.shape
    ratio = rows / max(cols, 1)
    w = 120.0
    h = float(np.clip(w * ratio * 0.9 + 10, 50, 120))
    if f.outlines:  # the outlines recorded in the measurement book, by operator
        colours = F.operator_colours(_operators(f.outlines))
        drawn = [(f"{region_key(o)} — {o.operator}", np.asarray(o.polygon_mm, dtype=float),
                  o.area_cm2, colours[o.operator], o.automatic) for o in f.outlines]
    else:  # the automatic outlines panorama.json proposes
        areas = pano.meta.get("areas_cm2") or {}
        drawn = [(name, poly, areas.get(name), F.OUTLINE_COLOURS[i % len(F.OUTLINE_COLOURS)],
                  False) for i, (name, poly) in enumerate(pano.outlines.items())]
    png = F.panorama_png(pm.image, pm.coverage, pm.grid.origin_mm, pm.grid.pixel_mm, drawn,
                         width_mm=w, height_mm=h)
    out.append(_image(png, w, h))
    meta = pano.meta
    left = ", ".join(f"{n} {why}" for why, n in (meta.get("frames_left_out") or {}).items())
    cap = (f"{meta.get('n_frames_used', '?')} of {meta.get('n_frames', '?')} frames compounded "
           f"by their poses at {meta.get('pixel_mm', 0):.2f} mm per pixel"
           + (f" (left out: {_e(left)})" if left else "")
           + f"; calibration: {_e((meta.get('calibration') or {}).get('source', '?'))}. ")
    if f.outlines:
        cap += (f"{len(f.outlines)} outline(s) from the measurement book (the review's "
                "Panorama · CSA page): a clinician's solid, the algorithm's dashed; areas "
                "inside them, statistics under “Statistics”.")
    elif meta.get("areas_cm2"):
        cap += ("Outlines found automatically (" + _e(meta.get("outline_algorithm", "")) +
                ") from the frames' layer boundaries, not yet reviewed; areas inside them.")
    elif "areas_cm2" in meta:
        cap += "No layer was outlined automatically."
    out.append(_p(cap, s.caption))
    return out


def _table4(f: _Facts, s: _Styles) -> list:
    """The paper's Table 4: per site, each operator's angles, mean and SD, and the average."""
    from reportlab.lib import colors  # noqa: PLC0415
    from reportlab.lib.units import mm  # noqa: PLC0415

    out = [_p("Thickness per site and operator (Table 4)", s.h3)]
    rows = [["Site", "Operator", "Angles", "Mean (mm)", "SD (mm)", "Pooled SD (mm)"]]
    extra = []
    last = None
    for r in f.stats:
        avg = r.operator == ALL_OPERATORS
        rows.append(["" if r.site == last else f"<b>{_e(r.site)}</b>",
                     "<b>Average</b>" if avg else _e(r.operator), str(r.n_angles),
                     f"<b>{_num(r.mean_mm)}</b>" if avg else _num(r.mean_mm),
                     _num(r.sd_mm), _num(r.pooled_sd_mm) if avg else ""])
        last = r.site
        if avg:
            extra.append(("LINEBELOW", (0, len(rows) - 1), (-1, len(rows) - 1), 0.5,
                          colors.HexColor(RULE)))
    out.append(_table(rows, [44 * mm, 50 * mm, 16 * mm, 22 * mm, 20 * mm, 26 * mm], s,
                      right={2, 3, 4, 5}, zebra=False, extra=extra))
    out.append(_p("Mean and sample SD across scan angles of each operator's per-frame values; "
                  "Average: the mean of the operators' means and of their SDs, and the pooled "
                  "SD of every operator's per-angle values together (sarco session stats).",
                  s.caption))
    return out


def _statistics(f: _Facts, s: _Styles, step: _Steps) -> list:
    from reportlab.lib import colors  # noqa: PLC0415
    from reportlab.lib.units import mm  # noqa: PLC0415
    from reportlab.platypus import Spacer  # noqa: PLC0415

    out = [_p("Statistics", s.h2)]
    if not f.stats and not f.csa:
        out.append(_p("No measurements.", s.body))
        return out
    if f.stats:
        out += _table4(f, s)

    if f.csa:
        out.append(_p("Cross-sectional area per region and operator", s.h3))
        rows = [["Region", "Operator", "Outlines", "Mean (cm²)", "SD (cm²)"]]
        extra, last = [], None
        for r in f.csa:
            avg = r.operator == ALL_OPERATORS
            rows.append(["" if r.region == last else f"<b>{_e(r.region)}</b>",
                         f"<b>Average</b> ({r.n_operators})" if avg else _e(r.operator),
                         str(r.n_outlines), f"<b>{r.mean_cm2:.2f}</b>" if avg else
                         f"{r.mean_cm2:.2f}", _num(r.sd_cm2)])
            last = r.region
            if avg:
                extra.append(("LINEBELOW", (0, len(rows) - 1), (-1, len(rows) - 1), 0.5,
                              colors.HexColor(RULE)))
        out.append(_table(rows, [44 * mm, 58 * mm, 20 * mm, 28 * mm, 28 * mm], s,
                          right={2, 3, 4}, zebra=False, extra=extra))
        out.append(_p("An operator's outlines of a region averaged; Average: the mean of the "
                      "operators' means, its SD between operators (sarco session stats).",
                      s.caption))
    step(0.8, "reliability")
    out.append(_p("Reliability between operators", s.h3))
    rows = [["Sites", "Raters", "Targets used", "ICC(2,1) [95 % CI]", "ICC(3,1) [95 % CI]",
             "SEM", "MDC95"]]
    ba_rows = [["Sites", "A", "B", "n", "Bias [95 % CI]", "SD", "Limits of agreement"]]
    why = []
    first_ba = None
    for scope, rel in f.reliability.items():
        if isinstance(rel, str):
            why.append((scope, rel))
            continue
        c2, c3 = rel.icc2_1, rel.icc3_1
        rows.append([_e(scope), str(rel.k), f"{rel.n} of {rel.n + rel.n_dropped}",
                     f"{c2.value:.3f} [{c2.ci_low:.3f}, {c2.ci_high:.3f}]",
                     f"{c3.value:.3f} [{c3.ci_low:.3f}, {c3.ci_high:.3f}]",
                     f"{rel.sem:.2f}", f"{rel.mdc95:.2f}"])
        for ba in rel.bland_altman:
            ba_rows.append([_e(scope), _e(ba.rater_a), _e(ba.rater_b), str(ba.n),
                            f"{ba.bias:+.2f} [{ba.bias_ci[0]:+.2f}, {ba.bias_ci[1]:+.2f}]",
                            f"{ba.sd:.2f}", f"{ba.loa_low:+.2f} … {ba.loa_high:+.2f}"])
            if first_ba is None and scope == ALL_SITES:
                first_ba = ba
    if len(rows) > 1:
        out.append(_table(rows, [38 * mm, 13 * mm, 24 * mm, 34 * mm, 34 * mm, 16 * mm,
                                 19 * mm], s, right={1, 2, 3, 4, 5, 6}))
        out.append(Spacer(1, 2 * mm))
        out.append(_table(ba_rows, [34 * mm, 30 * mm, 30 * mm, 9 * mm, 38 * mm, 11 * mm,
                                    26 * mm], s, right={3, 4, 5, 6}))
        out.append(_p("A target is a frame and a site; a rater, an operator (the automatic "
                      "measurement included); the ICCs use the targets every rater measured; "
                      "Bland–Altman, the targets both raters measured (bias = mean of B − A). "
                      "ICC(2,1): two-way random, absolute agreement; "
                      "ICC(3,1): two-way mixed, consistency (Shrout &amp; Fleiss 1979); SEM = "
                      "SD·√(1 − ICC(2,1)); MDC95 = 1.96·√2·SEM; limits of agreement = bias ± "
                      "1.96 SD (Bland &amp; Altman). SEM, MDC95, bias, SD and limits in mm; "
                      "in cm² on the cross-sectional area's rows (CSA: a target is a region).",
                      s.caption))
        if first_ba is not None and first_ba.n >= 2:
            png = F.bland_altman_png(first_ba.means, first_ba.differences, first_ba.bias,
                                     (first_ba.loa_low, first_ba.loa_high),
                                     f"{first_ba.rater_b} − {first_ba.rater_a}")
            out.append(_image(png, 96, 62))
            out.append(_p(f"Bland–Altman plot of {_e(first_ba.rater_b)} − "
                          f"{_e(first_ba.rater_a)}, every site: one point per frame and site "
                          "both measured.", s.caption))
    if why:
        reasons = list(dict.fromkeys(r for _, r in why))
        said = _e(reasons[0]) if len(reasons) == 1 else "; ".join(
            f"{_e(sc)}: {_e(r)}" for sc, r in why)
        out.append(_p(("Not computed for " + ", ".join(_e(sc) for sc, _ in why) + ": "
                       if len(rows) > 1 else
                       "The reliability between operators cannot be computed: ")
                      + said + ". It needs at least two operators (the automatic "
                      "measurement counts as one) who measured the same frames and sites.",
                      s.caption if len(rows) > 1 else s.body))
    return out


def _problems_signoff(f: _Facts, s: _Styles) -> list:
    from reportlab.lib.units import mm  # noqa: PLC0415
    from reportlab.platypus import KeepTogether, Spacer, Table  # noqa: PLC0415

    listed = ([_p("• " + _e(p), s.small) for p in f.problems] if f.problems else
              [_p("None: every file of the session was read in full.", s.body)])
    out = [KeepTogether([_p("Data problems", s.h2), *listed[:3]]), *listed[3:]]
    sign = Table([[_p("Reviewed by (physician)", s.muted), "", _p("Date", s.muted), "",
                   _p("Signature", s.muted), ""]],
                 colWidths=[38 * mm, 42 * mm, 12 * mm, 26 * mm, 19 * mm, 41 * mm],
                 hAlign="LEFT")
    sign.setStyle([("LINEBELOW", (1, 0), (1, 0), 0.6, RULE),
                   ("LINEBELOW", (3, 0), (3, 0), 0.6, RULE),
                   ("LINEBELOW", (5, 0), (5, 0), 0.6, RULE),
                   ("VALIGN", (0, 0), (-1, -1), "BOTTOM"),
                   ("TOPPADDING", (0, 0), (-1, -1), 14)])
    out.append(KeepTogether([Spacer(1, 6 * mm), _p("Interpretation and sign-off", s.h2), sign,
                             _p("Thicknesses are measured on the recorded B-mode frames; this "
                                "report does not by itself diagnose sarcopenia.", s.caption)]))
    return out


# ------------------------------------------------------------------------------ pages


def _page_decor(f: _Facts, s: _Styles, generated: str):
    """Header and footer of every page; the total page count is filled in at the end."""
    from reportlab.lib import colors  # noqa: PLC0415
    from reportlab.lib.units import mm  # noqa: PLC0415

    subject = str(f.meta.get("subject") or "—")
    date = _when(str(f.meta.get("started_at") or ""))[:10]
    sim = simulated_phantom(f.meta)
    sid = str(f.meta.get("session_id") or "")

    def draw(canvas, page: int, total: int) -> None:
        canvas.saveState()
        top = PAGE_H_MM * mm - 11 * mm
        canvas.setFillColor(colors.HexColor(BAND))
        canvas.rect(MARGIN_MM * mm, top + 3.2 * mm, TEXT_W_MM * mm, 0.9 * mm, stroke=0, fill=1)
        canvas.setFont(s.bold, 8)
        canvas.drawString(MARGIN_MM * mm, top, "Muscle ultrasound — thickness report")
        canvas.setFont(s.regular, 8)
        canvas.drawRightString((PAGE_W_MM - MARGIN_MM) * mm, top,
                               f"Subject {subject} · scan {date}")
        if sim:
            canvas.setFillColor(colors.HexColor(SIM_INK))
            canvas.setFont(s.bold, 7.5)
            canvas.drawCentredString(PAGE_W_MM / 2 * mm, top,
                                     "SIMULATED SCAN — NOT A PATIENT")
        canvas.setFillColor(colors.HexColor(MUTED))
        canvas.setStrokeColor(colors.HexColor(RULE))
        canvas.setLineWidth(0.4)
        canvas.line(MARGIN_MM * mm, 12 * mm, (PAGE_W_MM - MARGIN_MM) * mm, 12 * mm)
        canvas.setFont(s.regular, 7)
        canvas.drawString(MARGIN_MM * mm, 8.5 * mm,
                          f"sarco_gui {__version__} · session {sid} · made {generated}")
        canvas.drawRightString((PAGE_W_MM - MARGIN_MM) * mm, 8.5 * mm,
                               f"Page {page} of {total}")
        canvas.restoreState()

    return draw


def _build(f: _Facts, s: _Styles, story: list, generated: str) -> tuple[bytes, int]:
    """The PDF's bytes and its page count (laid out in memory)."""
    from reportlab.lib.pagesizes import A4  # noqa: PLC0415
    from reportlab.lib.units import mm  # noqa: PLC0415
    from reportlab.pdfgen.canvas import Canvas  # noqa: PLC0415
    from reportlab.platypus import BaseDocTemplate, Frame, PageTemplate  # noqa: PLC0415

    decor = _page_decor(f, s, generated)
    pages: list[int] = []

    class PagedCanvas(Canvas):
        """Keeps each finished page's drawing state until the end, when the total is known,
        then draws the header and footer on every page ("Page n of N")."""

        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self._kept: list[dict] = []

        def showPage(self):  # noqa: N802 - reportlab API
            self._kept.append(dict(self.__dict__))
            self._startPage()

        def save(self):
            total = len(self._kept)
            pages.append(total)
            for n, st in enumerate(self._kept, 1):
                self.__dict__.update(st)
                decor(self, n, total)
                super().showPage()
            super().save()

    buf = io.BytesIO()
    meta = f.meta
    doc = BaseDocTemplate(buf, pagesize=A4, leftMargin=MARGIN_MM * mm,
                          rightMargin=MARGIN_MM * mm, topMargin=18 * mm,
                          bottomMargin=17 * mm,
                          title=f"Ultrasound thickness report — {meta.get('subject', '')}",
                          author=f"sarco_gui {__version__}",
                          subject=f"session {meta.get('session_id', '')}",
                          creator=f"sarco_gui {__version__} (reportlab, matplotlib)")
    frame = Frame(doc.leftMargin, doc.bottomMargin, doc.width, doc.height, id="body",
                  leftPadding=0, rightPadding=0, topPadding=0, bottomPadding=0)
    doc.addPageTemplates([PageTemplate(id="page", frames=[frame])])
    doc.build(story, canvasmaker=PagedCanvas)
    return buf.getvalue(), (pages[0] if pages else 0)


def _story(f: _Facts, s: _Styles, step: _Steps, generated: str) -> list:
    from reportlab.lib.units import mm  # noqa: PLC0415
    from reportlab.platypus import CondPageBreak, PageBreak, Spacer  # noqa: PLC0415

    sim = simulated_phantom(f.meta)
    story = [_p("Muscle ultrasound — thickness report", s.title),
             _p("Robotic ultrasound scan for sarcopenia screening: muscle and subcutaneous "
                "fat thickness on B-mode frames swept along an arc of the limb at a constant "
                "contact force.", s.subtitle), Spacer(1, 3 * mm)]
    if sim:
        desc = ((f.meta.get("simulated") or {}).get("description") or "").split(":")[0]
        story.append(_boxed([_p(f"SIMULATED SCAN: the scanner's digital twin with the "
                                f"<i>{_e(sim)}</i> phantom{' (' + _e(desc) + ')' if desc else ''}"
                                ". Not a measurement of a person.", s.sim)], s,
                            background="#fdecea", border=SIM_INK, width=TEXT_W_MM * mm))
        story.append(Spacer(1, 2.5 * mm))
    story += _identity(f, s, generated)
    story += _results(f, s)
    story += _quality(f, s)
    story += _device_section(f, s)
    step(0.4, "the surface fit")
    story += [PageBreak(), *_fit_force(f, s, step), *_profile(f, s, step)]
    story += [PageBreak(), *_frames(f, s, step)]
    story += [PageBreak(), *_panorama(f, s, step)]
    story += [CondPageBreak(110 * mm), *_statistics(f, s, step)]
    story += _problems_signoff(f, s)
    return story


# ------------------------------------------------------------------------------ writing


def _write_atomic(out: Path, pdf: bytes) -> None:
    part = out.with_name(out.name + ".part")
    try:
        with open(part, "wb") as fh:
            fh.write(pdf)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(part, out)
    except BaseException:
        with contextlib.suppress(OSError):
            part.unlink()
        raise


def _check_out(out: Path) -> None:
    if out.is_dir():
        raise SarcoError(f"{out}: is a folder; name the PDF file to write")
    if not out.parent.is_dir():
        raise SarcoError(f"{out}: no folder {out.parent}")


def render_report(folder: str | Path, out: str | Path | None = None, *,
                  progress: Progress | None = None,
                  cancelled: Callable[[], bool] | None = None,
                  n_frames: int = N_FRAMES,
                  generated_at: _dt.datetime | None = None) -> ReportResult:
    """Write the PDF report of the session in ``folder`` to ``out`` (default
    ``folder/report.pdf``), atomically; see the module docstring for what it holds.

    ``progress(what, fraction)`` is called as it goes; ``cancelled()`` true stops it at the
    next step with :class:`ReportCancelled`, nothing written. Returns what was written.

    Raises
    ------
    SessionFormatError
        Not a session folder, ``session.json`` missing or damaged, or still being recorded.
    SarcoError
        ``out`` cannot be written (its folder is missing, it is a folder, the disk is full …):
        one line naming the file and the OS error; no file is left under either name.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise SessionFormatError(f"{folder}: not a folder")
    out = Path(out) if out is not None else default_report_path(folder)
    _check_out(out)
    step = _Steps(progress, cancelled)
    f = _gather(folder, n_frames, step)
    now = generated_at or _dt.datetime.now().astimezone()
    generated = _when(now.isoformat(timespec="seconds"))
    styles = _Styles()
    story = _story(f, styles, step, generated)
    step(0.88, "laying out the pages")
    pdf, pages = _build(f, styles, story, generated)
    step(0.96, f"writing {out.name}")
    try:
        _write_atomic(out, pdf)
    except OSError as exc:
        raise SarcoError(f"{out}: cannot write the report ({exc.strerror or exc}); nothing "
                         "was left there") from None
    result = ReportResult(out, pages, list(f.problems),
                          [int(f.data.frames["index"][p]) for p in f.shown],
                          len(f.measurements), len(pdf))
    if progress is not None:
        progress("done", 1.0)
    return result
