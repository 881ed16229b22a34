"""The review's panorama view: what it shows and what a clinician draws on it. Qt-free; the
panel in ``gui/views/panorama.py`` draws it and forwards the mouse.

- :class:`PanoramaModel`: the session's panorama (``panorama.png`` + ``panorama.json``,
  :func:`sarco_gui.store.panorama_file.load_panorama`) as an RGBA image placed in the robot
  frame's scan plane (x to the right, y up, mm), or the one-line reason there is none to show
  (a damaged file); the automatic outlines it carries, to be recorded in the measurement book
  as the algorithm's (``auto (<outline algorithm>)``) once per panorama and region
  (:meth:`~PanoramaModel.new_proposals`); and what the view shows of the book's outlines
  (:meth:`~PanoramaModel.shown`): the operator's own (labelled with their area), other
  operators' (thin, unlabelled) and the algorithm's still waiting for this operator's verdict
  (proposals, dashed).
- :class:`Drawing`: an outline being drawn (polygon: a point per click; freehand: the traced
  path, thinned), its area so far.
- :func:`dragged`: an outline with one vertex moved and its neighbours along the outline
  following with a smooth fall-off (so a dense, traced or automatic outline bends instead of
  getting a spike).
- :class:`PanoramaBuild`: ``make_panorama`` in a thread, with progress and cancel.

The rules of the proposals are the automatic lines' (``view/auto.py``): a clinician accepts one
(their own outline at its points, or edited), or rejects it; the automatic outline itself is
never changed.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sarco_gui.analysis.polygon import interior_point, polygon_problem, simplify
from sarco_gui.errors import SarcoError
from sarco_gui.store.measurements import (
    AUTO_PREFIX,
    REGIONS,
    MeasurementBook,
    Outline,
    region_key,
)

__all__ = ["FREEHAND", "POLYGON", "SHORT_REGION", "TOOLS", "Drawing", "PanoramaBuild",
           "PanoramaModel", "ShownOutline", "contains", "dragged", "listed_region",
           "nearest_vertex", "outline_text", "pick", "review_texts"]

log = logging.getLogger(__name__)

POLYGON, FREEHAND = "polygon", "freehand"
TOOLS = ("select", POLYGON, FREEHAND)
SHORT_REGION = {"bean curd": "bean curd", "subcutaneous fat": "fat", "rectus femoris": "RF",
                "vastus intermedius": "VI"}
"""Region names on the panorama's labels (the list has them in full)."""


def outline_text(o: Outline, *, proposal: bool = False) -> str:
    """An outline's label on the panorama: "RF 12.34 cm²", "auto fat 3.10 cm²"."""
    name = o.label or SHORT_REGION.get(o.region, o.region)
    return f"{'auto ' if proposal else ''}{name} {o.area_cm2:.2f} cm²"


@dataclass(frozen=True)
class ShownOutline:
    """One outline as the view draws it."""

    outline: Outline
    kind: str  # "mine", "other" (another operator's) or "proposal" (automatic, pending)
    polygon: np.ndarray  # (N, 2) mm, not closed
    text: str  # the label ("" for another operator's)
    anchor: tuple[float, float]  # where the label goes: a point well inside

    @property
    def id(self) -> str:
        return self.outline.id


class PanoramaModel:
    """The session's panorama and its outlines, for the review's panorama view."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.info = None  # PanoramaInfo, when there is one
        self.problem = ""  # why there is none to show (one line), "" if simply not built
        self.notes: list[str] = []  # automatic outlines of panorama.json not proposed, why
        self.loaded = False
        self._rgba: np.ndarray | None = None
        self._anchors: dict[tuple[str, str], tuple[float, float]] = {}

    # --- the panorama ---------------------------------------------------------------------
    def load(self) -> bool:
        """Read the panorama again; True if there is one to show."""
        from sarco_gui.store.panorama_file import load_panorama  # noqa: PLC0415

        self.loaded = True
        self.info, self.problem, self.notes, self._rgba = None, "", [], None
        try:
            self.info = load_panorama(self.folder)
        except SarcoError as exc:
            self.problem = " ".join(str(exc).split())  # one line
        except (OSError, ValueError, TypeError, KeyError) as exc:  # a file beyond the reader
            self.problem = f"{self.folder / 'panorama.json'}: cannot be read ({exc})"
        return self.info is not None

    @property
    def available(self) -> bool:
        return self.info is not None

    @property
    def grid(self):
        return self.info.panorama.grid

    @property
    def panorama_id(self) -> str:
        """Which build of the panorama this is (its ``built_at``): outlines record it."""
        return str(self.info.meta.get("built_at") or "") if self.info is not None else ""

    def image_rgba(self) -> np.ndarray:
        """(rows, columns, 4) uint8: the grey panorama, transparent where no frame covers it."""
        if self._rgba is None:
            p = self.info.panorama
            rgba = np.empty((*p.image.shape, 4), np.uint8)
            rgba[..., :3] = p.image[..., None]
            rgba[..., 3] = np.where(p.coverage, 255, 0)
            self._rgba = rgba
        return self._rgba

    def image_transform(self) -> tuple[float, float, float, float]:
        """(sx, sy, tx, ty): the image's pixel grid (column c, row r; pixel (c, r) spans
        [c, c + 1) × [r, r + 1)) to the plane, x = tx + sx c, y = ty + sy r (sy < 0: row 0 is
        at the top, robot +y). Pixel centres land on :meth:`PlaneGrid.to_plane`."""
        g = self.grid
        p = g.pixel_mm
        return (p, -p, g.origin_mm[0] - p / 2, g.origin_mm[1] + p / 2)

    def extent_mm(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) of the part of the plane frames cover (the whole grid if none)."""
        g = self.grid
        cov = self.info.panorama.coverage
        rows, cols = np.flatnonzero(cov.any(axis=1)), np.flatnonzero(cov.any(axis=0))
        if not len(rows):
            rows, cols = np.array([0, g.shape[0] - 1]), np.array([0, g.shape[1] - 1])
        (x0, y1), (x1, y0) = g.to_plane([[cols[0] - 0.5, rows[0] - 0.5],
                                         [cols[-1] + 0.5, rows[-1] + 0.5]])
        return (float(x0), float(x1), float(y0), float(y1))

    def describe(self) -> str:
        """One line on the panorama: size, pixel, frames used, calibration."""
        if self.info is None:
            return self.problem or "No panorama yet: build it from the session's frames."
        m = self.info.meta
        rows, cols = self.grid.shape
        cal = (m.get("calibration") or {}).get("source", "?")
        left = sum((m.get("frames_left_out") or {}).values())
        return (f"{cols} × {rows} px at {self.grid.pixel_mm:.3f} mm · "
                f"{m.get('n_frames_used', '?')} of {m.get('n_frames', '?')} frames"
                + (f" ({left} left out)" if left else "") + f" · calibration {cal}")

    # --- the automatic outlines -------------------------------------------------------------
    @property
    def auto_operator(self) -> str | None:
        """The operator the panorama's automatic outlines are recorded under, or None."""
        alg = self.info.meta.get("outline_algorithm") if self.info is not None else None
        return f"{AUTO_PREFIX}{alg})" if alg else None

    def proposed(self) -> dict[str, list[tuple[float, float]]]:
        """The panorama's automatic outlines that are outlines (a region of :data:`REGIONS`,
        3 points or more, not crossing itself); the others are named in :attr:`notes`."""
        out: dict[str, list[tuple[float, float]]] = {}
        notes = []
        raw = self.info.meta.get("outlines") if self.info is not None else None
        if raw is not None and not isinstance(raw, dict):
            self.notes = ["panorama.json: 'outlines' is not a table of regions; none proposed"]
            return {}
        for region, poly in (raw or {}).items():
            if region not in REGIONS or region == "custom":
                notes.append(f"panorama.json: outline of {region!r}: not a known region; "
                             "not proposed")
                continue
            try:
                pts = [(float(x), float(y)) for x, y in poly]
            except (TypeError, ValueError):
                notes.append(f"panorama.json: outline of {region} is damaged; not proposed")
                continue
            problem = polygon_problem(pts)
            if problem:
                notes.append(f"panorama.json: outline of {region}: {problem}; not proposed")
                continue
            out[region] = pts
        self.notes = notes
        return out

    def new_proposals(self, existing: Iterable[Outline]) -> list[dict]:
        """What to record of the panorama's automatic outlines (items for
        :meth:`MeasurementBook.add_outlines` in the algorithm's book): each region this
        panorama's algorithm has not recorded for this panorama yet."""
        op = self.auto_operator
        if op is None:
            return []
        have = {o.region for o in existing if o.operator == op and o.panorama == self.panorama_id}
        return [{"region": region, "polygon_mm": pts, "panorama": self.panorama_id}
                for region, pts in self.proposed().items() if region not in have]

    # --- what the view shows ----------------------------------------------------------------
    def shown(self, book: MeasurementBook) -> list[ShownOutline]:
        """The outlines to draw for ``book``'s operator: theirs, others', and the automatic
        ones of this panorama that wait for their verdict."""
        out = []
        for o in book.outlines():
            if o.automatic:
                if o.panorama != self.panorama_id or book.review(o.id) is not None:
                    continue  # an older panorama's, or reviewed: the operator's own is shown
                kind = "proposal"
            else:
                kind = "mine" if o.operator == book.operator else "other"
            poly = np.asarray(o.polygon_mm, dtype=float)
            text = "" if kind == "other" else outline_text(o, proposal=kind == "proposal")
            out.append(ShownOutline(o, kind, poly, text, self.anchor(o)))
        return out

    def anchor(self, o: Outline) -> tuple[float, float]:
        key = (o.id, o.modified_at)
        if key not in self._anchors:
            self._anchors[key] = interior_point(o.polygon_mm)
        return self._anchors[key]


def contains(poly, point) -> bool:
    """Whether ``point`` is inside the closed polygon (even-odd rule)."""
    p = np.asarray(poly, dtype=float).reshape(-1, 2)
    x, y = float(point[0]), float(point[1])
    a, b = p, np.roll(p, -1, axis=0)
    cross = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return bool(np.count_nonzero(cross & (xs > x)) % 2)


def _edge_distance(poly: np.ndarray, point) -> float:
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    q = np.asarray(point, dtype=float)
    t = np.clip(((q - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-18), 0, 1)
    return float(np.hypot(*(q - (a + t[:, None] * ab)).T).min())


def pick(shown: Iterable[ShownOutline], point, tolerance_mm: float) -> str | None:
    """The outline a click at ``point`` means: the one whose edge is nearest within
    ``tolerance_mm``, else the smallest one around the point; None if neither."""
    near, inside = [], []
    for s in shown:
        d = _edge_distance(s.polygon, point)
        if d <= tolerance_mm:
            near.append((d, s.id))
        elif contains(s.polygon, point):
            inside.append((s.outline.area_cm2, s.id))
    if near:
        return min(near)[1]
    return min(inside)[1] if inside else None


def nearest_vertex(poly, point, tolerance_mm: float) -> int | None:
    """The index of the vertex nearest ``point`` if within ``tolerance_mm``."""
    p = np.asarray(poly, dtype=float).reshape(-1, 2)
    if not len(p):
        return None
    d = np.hypot(p[:, 0] - point[0], p[:, 1] - point[1])
    k = int(np.argmin(d))
    return k if d[k] <= tolerance_mm else None


def dragged(poly, index: int, delta, reach_mm: float) -> np.ndarray:
    """``poly`` with vertex ``index`` moved by ``delta`` (mm) and the vertices within
    ``reach_mm`` of it *along the outline* moved by delta · ½(1 + cos(π s / reach)) (s their
    distance along it): a sparse polygon's neighbours stay put, a dense one bends smoothly, and
    the far side of a thin band — near in the plane, far along the outline — does not move."""
    p = np.asarray(poly, dtype=float).reshape(-1, 2).copy()
    n = len(p)
    seg = np.hypot(*(np.roll(p, -1, axis=0) - p).T)  # seg[k]: vertex k to k + 1
    ahead = np.concatenate([[0.0], np.cumsum(np.roll(seg, -index))[:-1]])  # to index + k
    s = np.minimum(ahead, seg.sum() - ahead)  # the shorter way round
    w = 0.5 * (1 + np.cos(np.pi * np.minimum(s / max(reach_mm, 1e-9), 1.0)))
    w[0] = 1.0
    order = (np.arange(n) + index) % n
    p[order] += w[:, None] * np.asarray(delta, dtype=float)[None, :]
    return p


@dataclass
class Drawing:
    """An outline being drawn: its tool (:data:`POLYGON` or :data:`FREEHAND`), the region it
    is of, and the points so far (mm)."""

    tool: str
    region: str
    label: str = ""
    points: list[tuple[float, float]] = field(default_factory=list)

    def add(self, p, min_step_mm: float = 0.0) -> bool:
        """Add a point (not one within ``min_step_mm`` of the last: a double-click's second
        click, a traced path's jitter)."""
        q = (float(p[0]), float(p[1]))
        if self.points and math.hypot(q[0] - self.points[-1][0],
                                      q[1] - self.points[-1][1]) <= min_step_mm:
            return False
        self.points.append(q)
        return True

    def take_back(self) -> bool:
        """Remove the last point (Backspace)."""
        if not self.points:
            return False
        self.points.pop()
        return True

    @property
    def area_cm2(self) -> float:
        from sarco_gui.analysis.polygon import area_mm2  # noqa: PLC0415

        return area_mm2(self.points) / 100.0

    def polygon(self, tolerance_mm: float) -> list[tuple[float, float]]:
        """The outline to record: the polygon's points, or the traced path thinned to within
        ``tolerance_mm`` (about half a screen pixel)."""
        if self.tool == FREEHAND and len(self.points) > 3:
            pts = simplify(self.points + [self.points[0]], tolerance_mm)[:-1]
            return pts if len(pts) >= 3 else list(self.points)
        return list(self.points)

    def problem(self, tolerance_mm: float = 0.0) -> str | None:
        return polygon_problem(self.polygon(tolerance_mm))


def review_texts(book: MeasurementBook, model: PanoramaModel | None = None
                 ) -> dict[str, str]:
    """The outline list's "review" cell of each outline, by id: an automatic one's verdict by
    ``book``'s operator (pending; "older panorama" when it is not this panorama's and not
    reviewed), an outline a clinician made by accepting one: "accepted auto"; else empty."""
    made = {r.accepted_as for r in book.reviews() if r.verdict == "accept"}
    current = model.panorama_id if model is not None else None
    out = {}
    for o in book.outlines():
        if o.automatic:
            r = book.review(o.id)
            out[o.id] = (f"{r.verdict}ed" if r is not None else
                         "older panorama" if current is not None and o.panorama != current
                         else "pending")
        else:
            out[o.id] = "accepted auto" if o.id in made else ""
    return out


def listed_region(o: Outline) -> str:
    """The region an outline is listed under (custom ones by their label)."""
    return region_key(o)


class PanoramaBuild:
    """``make_panorama`` (build, outline, save) of a session in a thread: :meth:`poll` from
    the GUI thread says how far it got; :meth:`cancel` stops it after the frame it is on
    (nothing is written: the files are replaced only when the whole panorama is made)."""

    def __init__(self, folder: str | Path,
                 make: Callable | None = None) -> None:
        self.folder = Path(folder)
        self._make = make
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self.stage = "starting"
        self.fraction = 0.0
        self.done = False
        self.error = ""  # one line, when it failed or was cancelled
        self.cancelled = False
        self.info = None
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="panorama", daemon=True)
        self._thread.start()

    def cancel(self) -> None:
        self._cancel.set()

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def poll(self) -> tuple[str, float, bool]:
        """(stage, fraction 0…1, done)."""
        with self._lock:
            return self.stage, self.fraction, self.done

    def _progress(self, stage: str, fraction: float) -> None:
        with self._lock:
            self.stage, self.fraction = stage, float(fraction)

    def _run(self) -> None:
        make = self._make
        if make is None:
            from sarco_gui.store.panorama_file import make_panorama  # noqa: PLC0415

            make = make_panorama
        info, error = None, ""
        try:
            info, _ = make(self.folder, progress=self._progress, cancelled=self._cancel.is_set)
        except SarcoError as exc:
            error = " ".join(str(exc).split())
        except Exception as exc:  # noqa: BLE001 - reported in one line, the traceback logged
            log.exception("building the panorama of %s", self.folder)
            error = f"internal error ({type(exc).__name__}: {exc}); the log has the details"
        with self._lock:
            self.info, self.error = info, error
            self.cancelled = self._cancel.is_set() and info is None
            self.done = True
