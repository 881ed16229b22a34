"""Thickness measurements on ultrasound frames, kept in the session folder beside the frames.

The frames are never touched: every measurement lives in ``measurements.jsonl``, an
append-only JSON Lines event log (docs/session-format.md). Each line is one event,

    {"event": "add"|"move"|"delete", "cause": "edit"|"undo"|"redo", "at": ISO 8601,
     "operator": who did it, "measurement": {the whole measurement after the event}}

and the current state is the replay of the log. An operator's corner of the bean-curd block on a
frame (where the review draws its 1, 3 and 5 mm guides) is a ``"corner"`` event in the same log.

An operator's outline of a region on the session's panorama (a cross-sectional area, CSA) is an
:class:`Outline`, kept in the same log by ``"outline"`` events (``"action"``: add, move, delete)
and undone and redone on the same stack as the lines; the algorithm's outlines (``auto (csa
…)``) are reviewed like its lines. :func:`read_measurements` returns the lines only, as before;
:func:`read_outlines` the outlines.

Automatic measurements (the algorithm of ``sarco_gui.analysis``) are measurements like any
other, by the operator ``auto (<algorithm version>)`` (:func:`is_automatic`); a clinician never
edits one in place: they *accept* it (their own measurement at its points, or at points they
moved it to) or *reject* it, each a ``"review"`` event of theirs (:meth:`MeasurementBook.accept`,
:meth:`MeasurementBook.reject`). Undo and redo are written as the inverse (or
repeated) event, so the file tells the whole history and its replay is what the screen shows.
Each event is flushed and fsynced as it is written: killing the process loses nothing already
placed, and a last line cut off mid-write is skipped on reading and reported in ``problems``.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import uuid
from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from sarco_gui.errors import SarcoError, SessionFormatError
from sarco_gui.store.csvfile import write_csv
from sarco_gui.store.durable import append_json_lines

__all__ = ["AUTO_PREFIX", "CSV_COLUMNS", "GUIDE_OFFSETS_MM", "LOG_NAME", "OUTLINE_CSV_COLUMNS",
           "REGIONS", "SITES", "SITE_GROUPS", "VERDICTS", "Corner", "Measurement",
           "CsvExport", "MeasurementBook", "Outline", "Review", "csa_csv_path", "export_csv",
           "export_session_csv",
           "export_outlines_csv", "is_automatic", "next_site", "read_measurements",
           "read_outlines", "region_key", "thickness_mm"]

SITES = ("bean curd 1 mm", "bean curd 3 mm", "bean curd 5 mm", "subcutaneous fat",
         "rectus femoris", "vastus intermedius", "custom")
"""Where a thickness is measured. The paper measures the bean curd at 1, 3 and 5 mm from the
block's upper-right corner along its upper line; fat, rectus femoris (RF) and vastus
intermedius (VI) on thighs; ``custom`` carries a free-text label."""

SITE_GROUPS = (SITES[0:3], SITES[3:6], SITES[6:])
"""The sites measured one after the other on a frame: the bean curd's three, the thigh's three
layers, and the custom site alone."""

GUIDE_OFFSETS_MM = {"bean curd 1 mm": 1.0, "bean curd 3 mm": 3.0, "bean curd 5 mm": 5.0}
"""The bean-curd sites' lateral distance from the block's corner."""


def next_site(site: str) -> str:
    """The site to measure after ``site`` on the same frame: the next of its group, back to the
    group's first after its last (ready for the next frame); ``custom`` stays."""
    group = next(g for g in SITE_GROUPS if _site(site) in g)
    return group[(group.index(site) + 1) % len(group)]


LOG_NAME = "measurements.jsonl"
EVENTS = ("add", "move", "delete")
CORNER = "corner"
REVIEW = "review"
OUTLINE = "outline"
REGIONS = ("bean curd", "subcutaneous fat", "rectus femoris", "vastus intermedius", "custom")
"""What an outline's area is of: the bean-curd block, the thigh's fat, rectus femoris and vastus
intermedius (the automatic outlines' names, ``sarco_gui.analysis.csa.REGIONS``), and
``custom`` with a free-text label."""
POLYGON_DECIMALS = 4  # an outline's points are kept to 0.1 µm: its area is that of the file's
VERDICTS = ("accept", "reject")
AUTO_PREFIX = "auto ("
"""An operator named ``auto (<algorithm version>)`` is the automatic measurement, not a person
(``sarco_gui.analysis.layers.OPERATOR``)."""


def is_automatic(operator: str) -> bool:
    """Whether measurements by ``operator`` are the algorithm's (see :data:`AUTO_PREFIX`)."""
    return str(operator).startswith(AUTO_PREFIX) and str(operator).endswith(")")
CSV_COLUMNS = ("id", "site", "label", "operator", "frame_index", "theta_deg", "thickness_mm",
               "p1_x_px", "p1_y_px", "p2_x_px", "p2_y_px", "axial_mm_per_px",
               "lateral_mm_per_px", "created_at", "modified_at", "frame_file")


def _now() -> str:
    return _dt.datetime.now().astimezone().isoformat(timespec="milliseconds")


def _point(p, name: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in p)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be two numbers (x = column, y = row in pixels), "
                         f"got {p!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name} must be finite, got ({x}, {y})")
    return (x, y)


def _spacing(s) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in s)
    except (TypeError, ValueError):
        raise ValueError("spacing_mm must be two numbers (axial mm per row, lateral mm per "
                         f"column), got {s!r}") from None
    if not (math.isfinite(a) and math.isfinite(b) and a > 0 and b > 0):
        raise ValueError(f"spacing_mm must be positive, got ({a}, {b})")
    return (a, b)


def _site(site: str) -> str:
    if site not in SITES:
        raise ValueError(f"unknown site {site!r}: expected one of {', '.join(SITES)}")
    return site


def thickness_mm(p1_px, p2_px, spacing_mm) -> float:
    """Distance in mm between two points given as (x = column, y = row) in pixels.

    ``spacing_mm`` is (axial mm per row, lateral mm per column); sub-pixel points are fine.
    """
    (x1, y1), (x2, y2) = _point(p1_px, "p1"), _point(p2_px, "p2")
    axial, lateral = _spacing(spacing_mm)
    return math.hypot((x2 - x1) * lateral, (y2 - y1) * axial)


@dataclass(frozen=True)
class Measurement:
    """One thickness, between two points placed on one frame."""

    id: str  # uuid4 hex
    site: str  # one of SITES
    label: str  # free text for the custom site, else ""
    operator: str  # who placed it
    frame_index: int  # the frame's ``index`` in frames.csv
    frame_file: str  # relative to the session folder
    theta_deg: float
    p1_px: tuple[float, float]  # (x = column, y = row)
    p2_px: tuple[float, float]
    spacing_mm: tuple[float, float]  # (axial, lateral) mm per pixel
    thickness_mm: float
    created_at: str  # ISO 8601 wall clock
    modified_at: str
    confidence: float | None = None  # an automatic measurement's, in [0, 1]; None: a person's

    @property
    def automatic(self) -> bool:
        return is_automatic(self.operator)

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("p1_px", "p2_px", "spacing_mm"):
            d[k] = list(d[k])
        if d["confidence"] is None:  # a person's measurement: written as before
            del d["confidence"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Measurement:
        """Raises ValueError, KeyError or TypeError when ``d`` is not a valid measurement."""
        spacing = _spacing(d["spacing_mm"])
        p1, p2 = _point(d["p1_px"], "p1_px"), _point(d["p2_px"], "p2_px")
        m = cls(id=str(d["id"]), site=_site(d["site"]), label=str(d.get("label", "")),
                operator=str(d["operator"]), frame_index=int(d["frame_index"]),
                frame_file=str(d["frame_file"]), theta_deg=float(d["theta_deg"]),
                p1_px=p1, p2_px=p2, spacing_mm=spacing,
                thickness_mm=thickness_mm(p1, p2, spacing),
                created_at=str(d["created_at"]), modified_at=str(d["modified_at"]),
                confidence=_confidence(d.get("confidence")))
        if not m.id:
            raise ValueError("empty id")
        return m


def _confidence(c) -> float | None:
    if c is None:
        return None
    c = float(c)
    if not (math.isfinite(c) and 0.0 <= c <= 1.0):
        raise ValueError(f"confidence must be in [0, 1], got {c}")
    return c


@dataclass(frozen=True)
class Review:
    """A clinician's verdict on an automatic measurement: ``accept`` (``accepted_as`` is the id
    of the clinician's own measurement it created, at the automatic line's points or where they
    moved it) or ``reject``. The automatic measurement itself is never changed."""

    of: str  # the automatic measurement's id
    operator: str  # the clinician
    verdict: str  # one of VERDICTS
    accepted_as: str | None  # accept: the clinician's measurement's id; reject: None

    def to_event(self, cause: str) -> dict:
        return {"event": REVIEW, "cause": cause, "at": _now(), "operator": self.operator,
                "of": self.of, "verdict": self.verdict, "accepted_as": self.accepted_as}

    @classmethod
    def from_event(cls, ev: dict) -> Review | None:
        """The review a ``review`` event sets (None: withdrawn, by an undo). Raises
        ValueError, KeyError or TypeError when the event is not valid."""
        of, operator, verdict = str(ev["of"]), str(ev["operator"]), ev["verdict"]
        if not of:
            raise ValueError("review of an empty id")
        if verdict is None:
            return None
        if verdict not in VERDICTS:
            raise ValueError(f"unknown verdict {verdict!r}")
        accepted = ev.get("accepted_as")
        if (verdict == "accept") != bool(accepted):
            raise ValueError("an accept names the measurement it created (accepted_as), a "
                             "reject none")
        return cls(of, operator, verdict, str(accepted) if accepted else None)

    def withdrawn(self, cause: str) -> dict:
        """The event that takes this review back (an undo)."""
        return {**self.to_event(cause), "verdict": None, "accepted_as": None}


@dataclass(frozen=True)
class Corner:
    """Where an operator put the bean-curd block's corner on one frame, and on which side of
    it the block lies: the review draws guides at 1, 3 and 5 mm from it, toward the block."""

    frame_index: int
    x_px: float  # column, sub-pixel
    y_px: float  # row
    toward: int  # +1: the block lies toward larger columns (right), -1: smaller (left)
    operator: str

    def to_dict(self) -> dict:
        return {"x_px": self.x_px, "y_px": self.y_px, "toward": self.toward}

    @classmethod
    def from_event(cls, ev: dict) -> Corner | None:
        """The corner a ``corner`` event sets (None: it was cleared). Raises ValueError,
        KeyError or TypeError when the event is not valid."""
        c = ev["corner"]
        frame, operator = int(ev["frame_index"]), str(ev["operator"])
        if c is None:
            return None
        x, y = _point((c["x_px"], c["y_px"]), "corner")
        toward = int(c["toward"])
        if toward not in (1, -1):
            raise ValueError(f"corner toward must be 1 or -1, got {toward}")
        return cls(frame, x, y, toward, operator)


def _region(region: str) -> str:
    if region not in REGIONS:
        raise ValueError(f"unknown region {region!r}: expected one of {', '.join(REGIONS)}")
    return region


def _polygon(poly, *, check: bool) -> tuple[tuple[float, float], ...]:
    """An outline's points as a tuple of (x, y) mm rounded to :data:`POLYGON_DECIMALS`;
    ValueError (one line) for fewer than 3 points, non-finite ones — and, with ``check`` (a
    new edit), an outline without area or one that crosses itself."""
    from sarco_gui.analysis.polygon import deduplicated, polygon_problem  # noqa: PLC0415

    try:
        raw = [tuple(float(v) for v in p) for p in poly]
        if any(len(p) != 2 for p in raw):
            raise ValueError
    except (TypeError, ValueError):
        raise ValueError("an outline is a list of (x, y) points in mm") from None
    pts = [(round(x, POLYGON_DECIMALS), round(y, POLYGON_DECIMALS)) for x, y in raw]
    if not all(math.isfinite(v) for p in pts for v in p):
        raise ValueError("an outline's points must be finite numbers")
    pts = deduplicated(pts)
    if check:
        problem = polygon_problem(pts)
        if problem:
            raise ValueError(problem)
    elif len(pts) < 3:
        raise ValueError(f"an outline needs at least 3 points, got {len(pts)}")
    return tuple(pts)


def _area_cm2(poly) -> float:
    from sarco_gui.analysis.polygon import area_mm2  # noqa: PLC0415

    return area_mm2(poly) / 100.0


@dataclass(frozen=True)
class Outline:
    """One outline of a region on the session's panorama: a closed polygon in the robot
    frame's scan plane (x, y mm; the first point is not repeated) and its area."""

    id: str  # uuid4 hex
    region: str  # one of REGIONS
    label: str  # free text for the custom region, else ""
    operator: str  # who drew it
    polygon_mm: tuple[tuple[float, float], ...]
    area_cm2: float  # the polygon's (shoelace), always recomputed from it
    created_at: str
    modified_at: str
    panorama: str = ""  # the panorama it was drawn on (panorama.json built_at), if known

    @property
    def automatic(self) -> bool:
        return is_automatic(self.operator)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["polygon_mm"] = [list(p) for p in self.polygon_mm]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Outline:
        """Raises ValueError, KeyError or TypeError when ``d`` is not a valid outline (an
        outline read back is not refused for crossing itself: nothing recorded is lost)."""
        poly = _polygon(d["polygon_mm"], check=False)
        o = cls(id=str(d["id"]), region=_region(d["region"]), label=str(d.get("label", "")),
                operator=str(d["operator"]), polygon_mm=poly, area_cm2=_area_cm2(poly),
                created_at=str(d["created_at"]), modified_at=str(d["modified_at"]),
                panorama=str(d.get("panorama") or ""))
        if not o.id:
            raise ValueError("empty id")
        return o


def region_key(o: Outline) -> str:
    """The region an outline counts for: custom regions are told apart by their label."""
    return f"custom: {o.label}" if o.region == "custom" and o.label else o.region


def _set_or_clear(state: dict | None, key, value) -> None:
    """A keyed record an event sets (``value``) or clears (None), kept in ``state`` (if the
    caller keeps that kind)."""
    if state is None:
        return
    if value is None:
        state.pop(key, None)
    else:
        state[key] = value


def _replay(path: Path, state: dict[str, Measurement], seq: dict[str, int],
            problems: list[str], offset: int = 0, line: int = 1, *,
            final: bool = True,
            corners: dict[tuple[str, int], Corner] | None = None,
            reviews: dict[tuple[str, str], Review] | None = None,
            outlines: dict[str, Outline] | None = None,
            outline_seq: dict[str, int] | None = None) -> tuple[int, int, bool]:
    """Apply the events of ``path`` from byte ``offset`` (which starts line number ``line``).

    ``seq`` numbers the measurements in the order they first appear (the order of ``all()``).
    ``corners`` (when given) gets each operator's corner per frame, by (operator, frame index);
    ``reviews`` each operator's verdict on an automatic measurement, by (operator, its id);
    ``outlines`` the outlines by id (``outline_seq`` numbers them as ``seq`` the lines).

    Returns the new offset, the number of the line it starts, and whether the file ends in
    the middle of a line. With ``final`` a last line without its newline (the program was
    killed mid-write) is reported and consumed; otherwise it is left for a later call (another
    book may be writing it right now).
    """
    try:
        with open(path, "rb") as f:
            f.seek(offset)
            data = f.read()
    except FileNotFoundError:
        return offset, line, False
    chunks = data.split(b"\n")
    tail = chunks.pop()  # b"" when the file ends with a newline
    cut = tail != b""
    if cut and final:
        chunks.append(tail)
    for n, raw in enumerate(chunks, line):
        if not raw.strip():
            continue
        where = f"{path} line {n}"
        try:
            ev = json.loads(raw.decode("utf-8"))
            kind = ev["event"]
            if kind == CORNER:  # (parsed even when not kept: a bad line is reported)
                _set_or_clear(corners, (str(ev["operator"]), int(ev["frame_index"])),
                              Corner.from_event(ev))
                continue
            if kind == REVIEW:
                _set_or_clear(reviews, (str(ev["operator"]), str(ev["of"])),
                              Review.from_event(ev))
                continue
            if kind == OUTLINE:
                action = ev["action"]
                if action not in EVENTS:
                    raise ValueError(f"unknown outline action {action!r}")
                o = Outline.from_dict(ev["outline"])
                if outlines is None:
                    continue
                if action == "add":
                    outlines[o.id] = o
                    if outline_seq is not None:
                        outline_seq.setdefault(o.id, len(outline_seq))
                elif o.id not in outlines:
                    problems.append(f"{where}: outline {action} of unknown outline {o.id}; "
                                    "skipped")
                elif action == "move":
                    outlines[o.id] = o
                else:
                    del outlines[o.id]
                continue
            if kind not in EVENTS:
                raise ValueError(f"unknown event {kind!r}")
            m = Measurement.from_dict(ev["measurement"])
        except (ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as exc:
            what = "incomplete (the program was stopped mid-write?)" if cut and raw is tail \
                else f"damaged ({type(exc).__name__}: {str(exc)[:160]})"
            problems.append(f"{where}: {what}; skipped")
            continue
        if kind == "add":
            state[m.id] = m
            seq.setdefault(m.id, len(seq))
        elif m.id not in state:
            problems.append(f"{where}: {kind} of unknown measurement {m.id}; skipped")
        elif kind == "move":
            state[m.id] = m
        else:
            del state[m.id]
    if cut and final:
        return offset + len(data), line + len(chunks) - 1, True
    return offset + len(data) - len(tail), line + len(chunks), False


def read_measurements(folder: str | Path) -> tuple[list[Measurement], list[str]]:
    """The measurements of a session folder (replay of its log) and the problems met.

    A folder without ``measurements.jsonl`` has no measurements.
    """
    state: dict[str, Measurement] = {}
    seq: dict[str, int] = {}
    problems: list[str] = []
    _replay(Path(folder) / LOG_NAME, state, seq, problems)
    return _ordered(state, seq), problems


def _ordered(state: dict, seq: dict[str, int]) -> list:
    """In the order they were first placed."""
    return sorted(state.values(), key=lambda m: seq[m.id])


def read_outlines(folder: str | Path) -> tuple[list[Outline], list[str]]:
    """The outlines of a session folder (replay of its log), in the order they were first
    drawn, and the problems met (the same as :func:`read_measurements`'s)."""
    state: dict[str, Measurement] = {}
    outlines: dict[str, Outline] = {}
    seq: dict[str, int] = {}
    oseq: dict[str, int] = {}
    problems: list[str] = []
    _replay(Path(folder) / LOG_NAME, state, seq, problems, outlines=outlines,
            outline_seq=oseq)
    return _ordered(outlines, oseq), problems


class MeasurementBook:
    """One operator's editing session on the measurements of one session folder.

    Loads the current state from ``measurements.jsonl`` and appends every edit to it. Undo and
    redo cover the edits made through this instance only, newest first; a new edit clears the
    redo stack. Edits written meanwhile by another book on the same folder are read before
    each edit, so the state stays that of the file.
    """

    def __init__(self, folder: str | Path, operator: str) -> None:
        operator = str(operator).strip()
        if not operator:
            raise ValueError("an operator name is needed to measure (measurements are "
                             "attributed to who placed them)")
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise SessionFormatError(f"{self.folder}: not a folder")
        self.path = self.folder / LOG_NAME
        self.operator = operator
        self.problems: list[str] = []
        self._state: dict[str, Measurement] = {}
        self._seq: dict[str, int] = {}
        self._corners: dict[tuple[str, int], Corner] = {}
        self._reviews: dict[tuple[str, str], Review] = {}
        self._outlines: dict[str, Outline] = {}
        self._oseq: dict[str, int] = {}
        self._offset, self._line, _ = _replay(self.path, self._state, self._seq,
                                              self.problems, corners=self._corners,
                                              reviews=self._reviews, outlines=self._outlines,
                                              outline_seq=self._oseq)
        # each entry: one edit, the changes it made, each (before, after) of one measurement
        # or one review; None for "did not exist"
        self._undo: list[tuple[_Change, ...]] = []
        self._redo: list[tuple[_Change, ...]] = []

    # --- reading ----------------------------------------------------------------------------
    def all(self) -> list[Measurement]:
        self._sync()
        return _ordered(self._state, self._seq)

    def for_frame(self, frame_index: int) -> list[Measurement]:
        return [m for m in self.all() if m.frame_index == int(frame_index)]

    def get(self, mid: str) -> Measurement:
        self._sync()
        try:
            return self._state[mid]
        except KeyError:
            raise KeyError(f"no measurement with id {mid}") from None

    def __len__(self) -> int:
        return len(self.all())

    def corner(self, frame_index: int) -> Corner | None:
        """This operator's corner of the bean-curd block on the frame, if they placed one."""
        self._sync()
        return self._corners.get((self.operator, int(frame_index)))

    def review(self, mid: str) -> Review | None:
        """This operator's standing verdict on the automatic measurement (or outline) ``mid``:
        None while they have not reviewed it — or when the measurement (outline) their accept
        created has since been deleted (then the automatic one waits for their verdict
        again)."""
        self._sync()
        r = self._reviews.get((self.operator, mid))
        if r is not None and r.verdict == "accept" and r.accepted_as not in self._state \
                and r.accepted_as not in self._outlines:  # (an outline's accept: an outline)
            return None
        return r

    def reviews(self) -> list[Review]:
        """Every operator's verdicts (as the log has them)."""
        self._sync()
        return list(self._reviews.values())

    def outlines(self) -> list[Outline]:
        """Every operator's outlines, in the order they were first drawn."""
        self._sync()
        return _ordered(self._outlines, self._oseq)

    def get_outline(self, oid: str) -> Outline:
        self._sync()
        try:
            return self._outlines[oid]
        except KeyError:
            raise KeyError(f"no outline with id {oid}") from None

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    # --- editing ----------------------------------------------------------------------------
    def add(self, site: str, frame_index: int, frame_file: str, theta_deg: float, p1, p2,
            spacing_mm, label: str = "", confidence: float | None = None) -> Measurement:
        """Place a new measurement; raises ValueError for an unknown site or bad points.
        ``confidence`` is only for an automatic measurement (a book of an ``auto (…)``
        operator, :func:`is_automatic`)."""
        m = self._new(site, frame_index, frame_file, theta_deg, p1, p2, spacing_mm, label,
                      confidence)
        self._sync()
        self._write("add", "edit", m)
        self._edited(None, m)
        return m

    def add_many(self, items) -> list[Measurement]:
        """Place many measurements at once (``items``: dicts of :meth:`add`'s arguments), with
        one write and one fsync: the algorithm's lines on every frame of a session. One edit
        for undo; nothing is written if any item is refused (ValueError)."""
        ms = [self._new(**item) for item in items]
        if not ms:
            return []
        self._sync()
        self._append_all([self._event("add", "edit", m) for m in ms])
        self._undo.append(tuple((None, m) for m in ms))
        self._redo.clear()
        return ms

    def _new(self, site: str, frame_index: int, frame_file: str, theta_deg: float, p1, p2,
             spacing_mm, label: str = "", confidence: float | None = None) -> Measurement:
        _site(site)
        confidence = _confidence(confidence)
        if confidence is not None and not is_automatic(self.operator):
            raise ValueError("a confidence is only for an automatic measurement")
        label = str(label).strip()
        if label and site != "custom":
            raise ValueError(f"a label is only for the custom site, not {site!r}")
        p1, p2 = _point(p1, "p1"), _point(p2, "p2")
        spacing = _spacing(spacing_mm)
        theta = float(theta_deg)
        if not math.isfinite(theta):
            raise ValueError(f"theta_deg must be finite, got {theta}")
        now = _now()
        return Measurement(id=uuid.uuid4().hex, site=site, label=label, operator=self.operator,
                           frame_index=int(frame_index), frame_file=str(frame_file),
                           theta_deg=theta, p1_px=p1, p2_px=p2, spacing_mm=spacing,
                           thickness_mm=thickness_mm(p1, p2, spacing), created_at=now,
                           modified_at=now, confidence=confidence)

    def move(self, mid: str, p1, p2) -> Measurement:
        """Move a measurement's two points; its thickness is recomputed."""
        p1, p2 = _point(p1, "p1"), _point(p2, "p2")
        old = self._editable(mid)
        new = replace(old, p1_px=p1, p2_px=p2,
                      thickness_mm=thickness_mm(p1, p2, old.spacing_mm), modified_at=_now())
        self._write("move", "edit", new)
        self._edited(old, new)
        return new

    def delete(self, mid: str) -> None:
        old = self._editable(mid)
        self._write("delete", "edit", old)
        self._edited(old, None)

    def accept(self, mid: str, p1=None, p2=None) -> Measurement:
        """Accept the automatic measurement ``mid``: this operator's own measurement of the
        same site on the same frame, at its points (or at ``p1``, ``p2``: the line moved), and
        a ``review`` event that says so. The automatic measurement is left as it was. One
        edit for undo; raises ValueError if ``mid`` is not automatic or already reviewed."""
        auto = self._reviewable(mid)
        p1 = auto.p1_px if p1 is None else _point(p1, "p1")
        p2 = auto.p2_px if p2 is None else _point(p2, "p2")
        now = _now()
        m = replace(auto, id=uuid.uuid4().hex, operator=self.operator, p1_px=p1, p2_px=p2,
                    thickness_mm=thickness_mm(p1, p2, auto.spacing_mm), created_at=now,
                    modified_at=now, confidence=None)
        r = Review(mid, self.operator, "accept", m.id)
        self._append_all([self._event("add", "edit", m), r.to_event("edit")])
        self._edited(None, m, (None, r))
        return m

    def reject(self, mid: str) -> Review:
        """Reject the automatic measurement ``mid`` (a ``review`` event; it is left as it
        was). Raises ValueError if ``mid`` is not automatic or already reviewed."""
        self._reviewable(mid)
        r = Review(mid, self.operator, "reject", None)
        self._append(r.to_event("edit"))
        self._edited(None, None, (None, r))
        return r

    def set_corner(self, frame_index: int, corner_px, toward: int) -> Corner:
        """Place (or move) this operator's corner of the block on a frame; ``toward`` is the
        side the block lies on (+1 right, -1 left). Guides are not measurements: not undone."""
        x, y = _point(corner_px, "corner")
        if toward not in (1, -1):
            raise ValueError(f"toward must be 1 or -1, got {toward!r}")
        c = Corner(int(frame_index), x, y, int(toward), self.operator)
        self._sync()
        self._append({"event": CORNER, "cause": "edit", "at": _now(), "operator": self.operator,
                      "frame_index": c.frame_index, "corner": c.to_dict()})
        return c

    def clear_corner(self, frame_index: int) -> None:
        """Remove this operator's corner (and so the guides) from a frame."""
        if self.corner(frame_index) is None:
            return
        self._append({"event": CORNER, "cause": "edit", "at": _now(), "operator": self.operator,
                      "frame_index": int(frame_index), "corner": None})

    # --- outlines (CSA) ------------------------------------------------------------------------
    def add_outline(self, region: str, polygon_mm, label: str = "",
                    panorama: str = "") -> Outline:
        """Record a new outline of ``region`` (a closed polygon of (x, y) mm in the robot
        frame's scan plane); raises ValueError (one line) for an unknown region, a label on a
        region that is not custom, fewer than 3 points, no area or an outline crossing
        itself. One edit for undo."""
        o = self._new_outline(region, polygon_mm, label, panorama)
        self._sync()
        self._append(self._outline_event("add", "edit", o))
        self._edited(None, o)
        return o

    def add_outlines(self, items) -> list[Outline]:
        """Record many outlines with one write (``items``: dicts of :meth:`add_outline`'s
        arguments): the algorithm's outlines of a panorama. One edit for undo; nothing is
        written if any item is refused (ValueError)."""
        os_ = [self._new_outline(**item) for item in items]
        if not os_:
            return []
        self._sync()
        self._append_all([self._outline_event("add", "edit", o) for o in os_])
        self._undo.append(tuple((None, o) for o in os_))
        self._redo.clear()
        return os_

    def move_outline(self, oid: str, polygon_mm) -> Outline:
        """Give an outline new points (its vertices moved, a point added or taken away); its
        area is recomputed. The same refusals as :meth:`add_outline`."""
        poly = _polygon(polygon_mm, check=True)
        old = self._editable_outline(oid)
        new = replace(old, polygon_mm=poly, area_cm2=_area_cm2(poly), modified_at=_now())
        self._append(self._outline_event("move", "edit", new))
        self._edited(old, new)
        return new

    def delete_outline(self, oid: str) -> None:
        old = self._editable_outline(oid)
        self._append(self._outline_event("delete", "edit", old))
        self._edited(old, None)

    def accept_outline(self, oid: str, polygon_mm=None) -> Outline:
        """Accept the automatic outline ``oid``: this operator's own outline of the same region
        at its points (or at ``polygon_mm``: the outline edited), and a ``review`` event that
        says so; the automatic outline is left as it was. One edit for undo."""
        auto = self._reviewable_outline(oid)
        poly = auto.polygon_mm if polygon_mm is None else _polygon(polygon_mm, check=True)
        now = _now()
        o = replace(auto, id=uuid.uuid4().hex, operator=self.operator, polygon_mm=poly,
                    area_cm2=_area_cm2(poly), created_at=now, modified_at=now)
        r = Review(oid, self.operator, "accept", o.id)
        self._append_all([self._outline_event("add", "edit", o), r.to_event("edit")])
        self._edited(None, o, (None, r))
        return o

    def reject_outline(self, oid: str) -> Review:
        """Reject the automatic outline ``oid`` (a ``review`` event; it is left as it was)."""
        self._reviewable_outline(oid)
        r = Review(oid, self.operator, "reject", None)
        self._append(r.to_event("edit"))
        self._edited(None, None, (None, r))
        return r

    def _new_outline(self, region: str, polygon_mm, label: str = "",
                     panorama: str = "") -> Outline:
        _region(region)
        label = str(label).strip()
        if label and region != "custom":
            raise ValueError(f"a label is only for the custom region, not {region!r}")
        poly = _polygon(polygon_mm, check=True)
        now = _now()
        return Outline(id=uuid.uuid4().hex, region=region, label=label, operator=self.operator,
                       polygon_mm=poly, area_cm2=_area_cm2(poly), created_at=now,
                       modified_at=now, panorama=str(panorama or ""))

    def _editable_outline(self, oid: str) -> Outline:
        o = self.get_outline(oid)
        if o.automatic and not is_automatic(self.operator):
            raise ValueError(f"an automatic outline ({o.operator}) is not edited: accept it "
                             "(as it is or edited) or reject it")
        return o

    def _reviewable_outline(self, oid: str) -> Outline:
        auto = self.get_outline(oid)
        if not auto.automatic:
            raise ValueError(f"only automatic outlines are accepted or rejected; {oid[:8]} is "
                             f"{auto.operator}'s")
        if is_automatic(self.operator):
            raise ValueError("the algorithm does not review its own outlines")
        if self.review(oid) is not None:
            raise ValueError(f"the automatic outline of {auto.region}: already "
                             f"{self.review(oid).verdict}ed by {self.operator}")
        return auto

    def _outline_event(self, action: str, cause: str, o: Outline) -> dict:
        return {"event": OUTLINE, "action": action, "cause": cause, "at": _now(),
                "operator": self.operator, "outline": o.to_dict()}

    def undo(self) -> Measurement | None:
        """Undo this book's last edit; returns the measurement as it is now (None if the undo
        removed it). Raises IndexError when there is nothing to undo, ValueError when another
        book changed that measurement since (the edit is then dropped from the stack)."""
        if not self._undo:
            raise IndexError("nothing to undo")
        changes = self._undo.pop()
        self._apply(changes, "undo", back=True)
        self._redo.append(changes)
        return _first_measurement(changes, 0)

    def redo(self) -> Measurement | None:
        """Redo the last undone edit; returns the measurement as it is now."""
        if not self._redo:
            raise IndexError("nothing to redo")
        changes = self._redo.pop()
        self._apply(changes, "redo", back=False)
        self._undo.append(changes)
        return _first_measurement(changes, 1)

    # --- internals --------------------------------------------------------------------------
    def _editable(self, mid: str) -> Measurement:
        m = self.get(mid)
        if m.automatic and not is_automatic(self.operator):
            raise ValueError(f"an automatic measurement ({m.operator}) is not edited: accept "
                             "it (its points or moved ones) or reject it")
        return m

    def _reviewable(self, mid: str) -> Measurement:
        auto = self.get(mid)
        if not auto.automatic:
            raise ValueError(f"only automatic measurements are accepted or rejected; "
                             f"{mid[:8]} is {auto.operator}'s")
        if is_automatic(self.operator):
            raise ValueError("the algorithm does not review its own measurements")
        if self.review(mid) is not None:
            raise ValueError(f"{auto.site} on frame {auto.frame_index}: already "
                             f"{self.review(mid).verdict}ed by {self.operator}")
        return auto

    def _edited(self, before: Measurement | None, after: Measurement | None,
                *more: _Change) -> None:
        changes = ((before, after),) if before is not None or after is not None else ()
        self._undo.append(changes + more)
        self._redo.clear()

    def _apply(self, changes: tuple[_Change, ...], cause: str, *, back: bool) -> None:
        """Undo (``back``) or redo one edit: every change it made, as one write."""
        self._sync()
        events = []
        for before, after in (reversed(changes) if back else changes):
            target, current = (before, after) if back else (after, before)
            x = target or current
            if isinstance(x, Review):
                key = (x.operator, x.of)
                if self._reviews.get(key) != current:
                    raise ValueError(f"cannot {cause}: the review of {x.of[:8]} was changed "
                                     "since")
                events.append(target.to_event(cause) if target is not None
                              else current.withdrawn(cause))
                continue
            if isinstance(x, Outline):
                if self._outlines.get(x.id) != current:
                    raise ValueError(f"cannot {cause}: outline {x.id[:8]} ({x.region}) was "
                                     "changed by another operator since")
                action = "add" if current is None else "delete" if target is None else "move"
                events.append(self._outline_event(action, cause, target or current))
                continue
            if self._state.get(x.id) != current:
                raise ValueError(f"cannot {cause}: measurement {x.id[:8]} ({x.site}) was "
                                 "changed by another operator since")
            kind = "add" if current is None else "delete" if target is None else "move"
            events.append(self._event(kind, cause, target or current))
        self._append_all(events)

    def _sync(self) -> None:
        """Read what other books appended since we last looked."""
        try:
            size = self.path.stat().st_size
        except FileNotFoundError:
            return
        if size > self._offset:
            self._offset, self._line, _ = _replay(self.path, self._state, self._seq,
                                                  self.problems, self._offset, self._line,
                                                  final=False, corners=self._corners,
                                                  reviews=self._reviews,
                                                  outlines=self._outlines,
                                                  outline_seq=self._oseq)

    def _event(self, kind: str, cause: str, m: Measurement) -> dict:
        return {"event": kind, "cause": cause, "at": _now(), "operator": self.operator,
                "measurement": m.to_dict()}

    def _write(self, kind: str, cause: str, m: Measurement) -> None:
        self._append(self._event(kind, cause, m))

    def _append(self, event: dict) -> None:
        self._append_all([event])

    def _append_all(self, events: list[dict]) -> None:
        """Append events as lines with one write: an edit of several events (an accept: the
        clinician's measurement and the review) is in the file whole or, cut by a kill, only
        up to a line the replay skips."""
        if not events:
            return
        append_json_lines(self.path, events)
        self._sync()  # replays our event (and any another book wrote just before it)


_Change = (tuple[Measurement | None, Measurement | None] | tuple[Review | None, Review | None]
           | tuple[Outline | None, Outline | None])


def _first_measurement(changes, side: int) -> Measurement | None:
    """The measurement an undo (side 0: before) or redo (1: after) leaves, for the caller."""
    for ch in changes:
        x = ch[0] or ch[1]
        if isinstance(x, Measurement):
            return ch[side]
    return None




def _num(x: float) -> str:
    return repr(float(x))


def export_csv(measurements: Iterable[Measurement], path: str | Path) -> None:
    """Write measurements as CSV (columns :data:`CSV_COLUMNS`), atomically."""
    write_csv(path, [CSV_COLUMNS, *([m.id, m.site, m.label, m.operator, m.frame_index,
                                     _num(m.theta_deg), _num(m.thickness_mm),
                                     _num(m.p1_px[0]), _num(m.p1_px[1]), _num(m.p2_px[0]),
                                     _num(m.p2_px[1]), _num(m.spacing_mm[0]),
                                     _num(m.spacing_mm[1]), m.created_at, m.modified_at,
                                     m.frame_file] for m in measurements)])


OUTLINE_CSV_COLUMNS = ("id", "region", "label", "operator", "area_cm2", "n_points",
                       "perimeter_mm", "created_at", "modified_at", "panorama", "polygon_mm")


def csa_csv_path(measurements_csv: str | Path) -> Path:
    """Where the outlines go beside a measurement CSV: ``measurements.csv`` →
    ``measurements-csa.csv`` (their columns are not the lines')."""
    p = Path(measurements_csv)
    return p.with_name(f"{p.stem}-csa{p.suffix or '.csv'}")


def export_outlines_csv(outlines: Iterable[Outline], path: str | Path) -> None:
    """Write outlines as CSV (columns :data:`OUTLINE_CSV_COLUMNS`), atomically; ``polygon_mm``
    is the points as ``x y`` pairs separated by ``;``."""
    from sarco_gui.analysis.polygon import perimeter_mm  # noqa: PLC0415

    write_csv(path, [OUTLINE_CSV_COLUMNS, *(
        [o.id, o.region, o.label, o.operator, _num(o.area_cm2), len(o.polygon_mm),
         _num(perimeter_mm(o.polygon_mm)), o.created_at, o.modified_at, o.panorama,
         ";".join(f"{x!r} {y!r}" for x, y in o.polygon_mm)] for o in outlines)])


@dataclass
class CsvExport:
    """What :func:`export_session_csv` wrote: the measurements, the outlines (in ``csa_path``
    beside, None when there are none) and what the book could not read."""

    measurements: list[Measurement]
    outlines: list[Outline]
    csa_path: Path | None
    problems: list[str]


def export_session_csv(session: str | Path, out: str | Path) -> CsvExport:
    """A session's current measurements, every operator's, into ``out`` (a .csv), and its
    outlines beside it (:func:`csa_csv_path`), each atomically — ``sarco export csv`` and the
    review window's Export CSV.

    Raises
    ------
    SessionFormatError
        ``session`` is not a session folder.
    SarcoError
        ``out`` is not a .csv in an existing folder, or a file cannot be written (the
        message names it and the OS error).
    """
    from sarco_gui.store.catalog import is_session_folder  # noqa: PLC0415

    session, out = Path(session), Path(out)
    if not session.is_dir() or not is_session_folder(session):
        raise SessionFormatError(f"{session}: not a session folder")
    if out.suffix.lower() != ".csv":
        raise SarcoError(f"{out}: give a file name ending in .csv")
    if not out.parent.is_dir():
        raise SarcoError(f"{out.parent}: no such folder")
    ms, problems = read_measurements(session)
    outlines, more = read_outlines(session)
    csa = csa_csv_path(out) if outlines else None
    try:
        export_csv(ms, out)
        if csa is not None:
            export_outlines_csv(outlines, csa)
    except OSError as exc:
        raise SarcoError(f"{out}: cannot be written ({exc.strerror or exc})") \
            from None
    return CsvExport(ms, outlines, csa, problems + [p for p in more if p not in problems])

