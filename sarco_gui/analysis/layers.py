"""Tissue layers in a B-mode frame: the bright lines that bound them, and thicknesses between.

Qt-free (numpy, scipy, scikit-image). The method, its parameters and its measured accuracy on
real images are in ``docs/measurement.md``; in short:

1. **The image region.** Scanner exports carry black or grey margins, colour bars and tick
   marks; the analysis works on the largest textured rectangle (local grey-level SD above the
   margins'), and reports rows and columns of the whole image.
2. **Line evidence.** Aponeuroses, fascia, skin and the bone's cortex are the long, bright,
   near-horizontal bands of the image. A ridge filter across the rows (a Gaussian second
   derivative, smoothed along the rows) at the scale of a band, on a copy of fixed width,
   gives each pixel's evidence of being in one.
3. **Candidate lines.** Sums of the evidence along straight lines of every slope within ±24°
   (a shear projection) peak where a band crosses the image; each peak is then followed
   column by column within a narrow band, so curved lines are tracked, and trimmed to where
   its evidence stands out.
4. **Which line is which.** Lines are ordered by depth; the skin is a line at the top of the
   region, the aponeuroses the strong, long lines below it (a boosted-tree classifier on each
   line's numbers; for the deep aponeurosis also the texture across it: the fascicles'
   orientation in the muscle above against the tissue below, :func:`pair_texture`); a line
   on the region's own first or last rows is not an aponeurosis (the tissue on one side of
   it is not in the image), and the pair is chosen jointly over the two likeliest
   superficial lines (:func:`pick_pair`). Nothing is assumed of the depth, the spacing, or
   the number of layers.
5. **Inner edges** are placed on the full-resolution image: the steepest fall of the band's
   grey profile from its crest toward the tissue beside it, to a fraction of a pixel.
6. **The scanner's own frames** (``scan_subject``): what is true of our device is used — the
   first row is the probe face on the skin, the spacing is known, the subject is a thigh or a
   named phantom: skin, fascia and bone (by its acoustic shadow) are found by that order, the
   boundaries followed around their own curve, their edges placed on the outermost specular
   echo (on the envelope, corrected for the pull of the brighter tissue beside an echo) and
   smoothed along the line (``_classify_scan_frame``, ``_echo_edges``).

Each measurement carries a confidence in [0, 1]; a boundary that is not found is reported as
not found (``None``), never guessed.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy import ndimage as ndi
from skimage.feature import peak_local_max

from sarco_gui.errors import SarcoError

__all__ = ["ALGORITHM", "OPERATOR", "Analysis", "ImageError", "LayerThickness", "Line",
           "SiteLine", "analyse", "fat_corrected_echo", "site_lines"]

ALGORITHM = "layers 1.6"  # 1.6 — images of any scanner: the deep classifier's texture
# below a candidate (pair_texture) stops at the next candidate line below it instead of running
# on through that band; the model retrained. The scanner's own frames: a line crossing the
# first strong, long line below the skin inside the frame is one of the fascia's fan (the
# strongest is it). 1.5 — images of any scanner: the aponeuroses' inner edges (the
# superficial one's lower, the deep one's upper) where a per-pixel classifier of the band's
# grey profile, trained on the dev set's masks, predicts the band ends (learned_inner_edge;
# the edge rule where it finds none). The scanner's own frames: a phantom block's surface where
# its echo does not stand out is at the step of the block's scatter (or its faint echo on the
# step) where its crest lay farther from the step than 3 pulse σ (a speckle peak inside the
# block); the deep aponeurosis is a band: an edge of it that would lie on its crest (its
# scatter one hump, no echo at the interface) is at its step.
# 1.4 — images of any scanner: a line on the region's first or last
# rows (BORDER_ROWS: the skin or probe face where an export is cropped at it, a black margin's
# edge) is not taken for an aponeurosis; the pair is chosen jointly over the two likeliest
# superficial lines where the likeliest has a deep line (pick_pair). The scanner's own frames:
# a band's edge without an end echo where the intensity falls halfway from the band's level to
# the tissue's, not where the log-compressed grey does (outward of a blurred step); a steep
# line's edges read on the image smoothed along its own course, not along the rows (which
# widened a tilted band); the rectus femoris site kept where its border meets the deep line
# more steeply than 45° (the border's path is never flatter than atan(axial / lateral
# spacing)); a phantom block's surfaces are interfaces, both edges at their echo's crest (not
# a band's outer echoes). 1.3 — images of any scanner: the deep aponeurosis chosen with the
# texture's change across it (the fascicles' orientation in the muscle above against the
# tissue below, :func:`pair_texture`); the scanner's own frames: of a fan of lines through
# one end of the fascia, the strongest. 1.2 — the scanner's own
# frames: the rectus femoris measured where it lies on the deep aponeurosis, between its own
# deep borders (not found where none is seen: the vasti under the fascia); the bean-curd
# block's end found under its upper surface, its end face the lower boundary near it; a band's
# edge without an end echo at its grey's fall; the fascia not a line into the skin. Images of any
# scanner: the region's rows not cut off at dark tissue, band edges by the rule chosen on the
# dev set (the model's "edges"); the scanner's own frames: the bone traced down its sides,
# column by column while its echo has a shadow under it (1.1 kept it over the apex its parabola
# fits); the deep aponeurosis traced on from its strongest echo where it bends away from its
# parabola (not onto the fascia's multiple, at twice the fascia's depth, which runs on
# straight); the VI site at the bone's apex among the columns where the aponeurosis above it
# is seen too. 1.1: the skin line kept over the whole contact (its echo judged against the
# tissue below it only); 1.0 trimmed it where the face and the skin beside it are bright
OPERATOR = f"auto ({ALGORITHM})"
"""The operator name the algorithm's measurements carry in a measurement book."""


class ImageError(SarcoError, ValueError):
    """The input is not a usable B-mode image (one line: what is wrong)."""


@dataclass(frozen=True)
class Line:
    """One bright boundary across the image, in full-image pixel rows per column.

    ``crest``, ``top`` and ``bottom`` have one value per image column (NaN where the line
    is not seen). ``kind``: ``"skin"``, ``"fascia"``, ``"superficial aponeurosis"``,
    ``"intermediate aponeurosis"``, ``"deep aponeurosis"``, ``"bone"`` or ``"line"``.
    """

    kind: str
    crest: np.ndarray
    top: np.ndarray
    bottom: np.ndarray
    strength: float  # mean evidence along the line, relative to the image's strongest
    coverage: float  # fraction of the region's columns where it is seen

    def at(self, column: float, edge: str = "crest", half_width: int = 2) -> float | None:
        """The row of ``edge`` at ``column`` (median over ±half_width columns), or None."""
        rows = {"crest": self.crest, "top": self.top, "bottom": self.bottom}[edge]
        c = int(round(column))
        seg = rows[max(0, c - half_width): c + half_width + 1]
        seg = seg[np.isfinite(seg)]
        return float(np.median(seg)) if seg.size else None


@dataclass(frozen=True)
class LayerThickness:
    """A thickness between two lines' inner edges at one column (pixel rows: y down)."""

    name: str  # "muscle", "fat", or a site of the measurement tool
    column_px: float
    upper_px: float | None  # row of the upper line's lower (inner) edge
    lower_px: float | None  # row of the lower line's upper (inner) edge
    thickness_px: float | None
    thickness_mm: float | None
    confidence: float
    reason: str = ""  # why not found, when thickness_px is None

    @property
    def found(self) -> bool:
        return self.thickness_px is not None


@dataclass(frozen=True)
class Analysis:
    """Everything found in one frame."""

    shape: tuple[int, int]  # rows, columns of the image
    region: tuple[int, int, int, int]  # row0, row1, col0, col1 of the analysed rectangle
    lines: tuple[Line, ...]
    muscle: LayerThickness
    fat: LayerThickness
    echo_intensity: float | None  # mean grey (0–255) of the muscle between the aponeuroses
    spacing_mm: tuple[float, float] | None  # (axial, lateral) mm per pixel, if known
    notes: tuple[str, ...] = field(default=())
    rf_border_searched: bool = False  # the scanner's thigh frames: the rectus femoris's own
    # deep border was looked for (its lines are of kind RF_BORDER; none: not seen)

    @property
    def echo_intensity_fat_corrected(self) -> float | None:
        """:func:`fat_corrected_echo` of the echo intensity with the fat thickness found
        (None without either, or without the spacing)."""
        if self.echo_intensity is None or self.fat.thickness_mm is None:
            return None
        return fat_corrected_echo(self.echo_intensity, self.fat.thickness_mm)

    def line(self, kind: str) -> Line | None:
        return next((ln for ln in self.lines if ln.kind == kind), None)

    def to_json(self) -> dict:
        """The CLI's JSON (issue 12): the muscle at the measured column, and the rest."""
        m = self.muscle

        def num(v):
            return None if v is None or not math.isfinite(v) else round(float(v), 3)

        return {
            "algorithm": ALGORITHM,
            "column_px": num(m.column_px),
            "superficial_px": num(m.upper_px),
            "deep_px": num(m.lower_px),
            "thickness_px": num(m.thickness_px),
            "thickness_mm": num(m.thickness_mm),
            "fat_thickness_px": num(self.fat.thickness_px),
            "fat_thickness_mm": num(self.fat.thickness_mm),
            "echo_intensity": num(self.echo_intensity),
            "echo_intensity_fat_corrected": num(self.echo_intensity_fat_corrected),
            "confidence": round(float(m.confidence), 3),
            "found": m.found,
            "reason": m.reason or None,
            "lines": [{"kind": ln.kind, "strength": round(ln.strength, 3),
                       "coverage": round(ln.coverage, 3),
                       "crest_px_at_column": num(ln.at(m.column_px))} for ln in self.lines],
        }


YOUNG_2015_GREY_PER_CM = 40.5278
"""Grey levels added per cm of subcutaneous fat (Young, Jenkins, Zhao & McCully 2015, Muscle
Nerve 52:963–971: rectus femoris, their GE LOGIQ e at fixed settings)."""


def fat_corrected_echo(echo: float, fat_mm: float,
                       grey_per_cm: float = YOUNG_2015_GREY_PER_CM) -> float:
    """Echo intensity corrected for the fat above the muscle: raw + fat (cm) × slope.

    **Device-specific**: the slope is a regression of one scanner at one setting (gain,
    dynamic range, frequency) against MRI fat fraction; on another scanner, or the same at
    other settings, the corrected value is only comparable within that device's own
    sessions. Pass the slope measured for the device where one exists."""
    return float(echo) + float(fat_mm) / 10.0 * float(grey_per_cm)


def analyse(image, spacing_mm=None, column: float | None = None, *,
            model: dict | None = None, scan_subject: str | None = None) -> Analysis:
    """Find the layers of ``image`` (2-D grey, any size ≥ 32 × 32) and measure them.

    ``spacing_mm``: (axial, lateral) mm per pixel, or None (pixels only). ``column``: the
    column to measure at; None: the centre of the aponeuroses' overlap (median over its
    central third). ``model``: the line classifier (default: the shipped one, trained by
    ``benchmarks/train_layers.py``). Raises :class:`ImageError` for input that is not a B-mode
    image. ``scan_subject``: the image is one of the scanner's own frames (the first row is
    the probe face on the skin; the spacing must be given) of this subject — ``"thigh"`` (or
    any tissue) or a phantom's name: the skin is then the first echo below the face, the
    superficial aponeurosis the first long line below it, and in tissue the bone a bright line
    with an acoustic shadow (:func:`_classify_scan_frame`; a phantom has no bone, and an
    anechoic gel under a block is not a shadow).
    """
    img = _as_grey(image)
    spacing = _as_spacing(spacing_mm)
    H, W = img.shape
    scan = scan_subject is not None and spacing is not None
    phantom = scan and scan_subject in PHANTOMS
    if scan:
        # the scanner's own frames have no margins: all of it is image (a bone's shadow,
        # anechoic gel, no contact at an edge are dark, but they are what the probe sees)
        box = (0, H, 0, W) if float(img.std()) > TEXTURE_SD else None
    else:
        box = content_box(img)
    if box is None:
        return _nothing(img.shape, (0, H, 0, W), spacing, column, "no tissue texture in the "
                        "image (blank, all one grey, or too small)")
    cands = candidates(img, box)
    if scan:
        classified = _classify_scan_frame(cands, box, spacing, model, bone=not phantom)
    else:
        classified = _classify(cands, model)
    generic = None if scan else (model or load_model())
    return _measure(img, box, classified, spacing, column, scan=scan, phantom=phantom,
                    edge_rule=None if scan else generic.get("edges"),
                    inner_edge=None if scan else generic.get("inner_edge"))


# --- the image ------------------------------------------------------------------------------

MIN_SIZE = 32


def _as_grey(image) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype == object or a.dtype.kind not in "uif b":
        raise ImageError(f"not an image: an array of {a.dtype}")
    if a.ndim == 3 and a.shape[2] in (3, 4):
        if a.shape[2] == 4:
            a = a[..., :3]
        if not (np.ptp(a.astype(np.float32), axis=2) <= 2).all():
            a = a.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
        else:
            a = a[..., 0]
    if a.ndim != 2:
        raise ImageError(f"not a grey image: shape {a.shape}")
    if min(a.shape) < MIN_SIZE:
        raise ImageError(f"image too small to measure: {a.shape[1]} × {a.shape[0]} px "
                         f"(at least {MIN_SIZE} × {MIN_SIZE})")
    a = a.astype(np.float32)
    if not np.isfinite(a).all():
        raise ImageError("image has NaN or infinite grey levels")
    hi = float(a.max())
    if hi > 255.5:  # 16-bit or float data: the analysis is defined on 8-bit grey levels
        a = a * (255.0 / hi)
    return a


def _as_spacing(spacing_mm) -> tuple[float, float] | None:
    if spacing_mm is None:
        return None
    try:
        if np.ndim(spacing_mm) == 0:
            ax = lat = float(spacing_mm)
        else:
            ax, lat = (float(v) for v in spacing_mm)
    except (TypeError, ValueError):
        raise ImageError(f"pixel spacing must be one or two numbers (mm), got {spacing_mm!r}")\
            from None
    if not (math.isfinite(ax) and math.isfinite(lat) and ax > 0 and lat > 0):
        raise ImageError(f"pixel spacing must be positive and finite (mm), got {spacing_mm!r}")
    return ax, lat


def content_box(img: np.ndarray) -> tuple[int, int, int, int] | None:
    """The analysed rectangle (row0, row1, col0, col1): the longest run of columns, and then
    of rows, where most pixels have speckle texture — a scanner's flat margins, colour bars,
    scales and tick marks left out."""
    step = max(1, min(img.shape) // 256)
    small = img[::step, ::step]
    m = ndi.uniform_filter(small, 5)
    sd = np.sqrt(np.maximum(ndi.uniform_filter(small * small, 5) - m * m, 0))
    tex = (sd > TEXTURE_SD) & (m > DARK_GREY)
    c0, c1 = _longest_run_where(tex.mean(0) > TEXTURE_FRACTION)
    if c1 - c0 < MIN_SIZE / step:
        return None
    r0, r1 = _hysteresis_run(tex[:, c0:c1].mean(1))
    if r1 - r0 < MIN_SIZE / step:
        return None
    c0, c1 = _longest_run_where(tex[r0:r1].mean(0) > TEXTURE_FRACTION)
    H, W = img.shape
    box = (r0 * step, min(H, r1 * step), c0 * step, min(W, c1 * step))
    if box[1] - box[0] < MIN_SIZE or box[3] - box[2] < MIN_SIZE:
        return None
    return tuple(int(v) for v in box)


def _hysteresis_run(fraction: np.ndarray) -> tuple[int, int]:
    """[start, stop) of the rows of the region: the run of rows where the textured fraction
    stays above TEXTURE_LOW that holds the most rows above TEXTURE_FRACTION. Dark tissue
    (subcutaneous fat, an anechoic layer) is textured in fewer rows than speckle but is not
    a margin: it does not cut off the lines above it; a scanner's flat margin (fraction 0)
    does."""
    high = fraction > TEXTURE_FRACTION
    d = np.diff(np.concatenate([[0], (fraction > TEXTURE_LOW).astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    if starts.size == 0:
        return 0, 0
    counts = [int(high[a:b].sum()) for a, b in zip(starts, stops, strict=True)]
    k = int(np.argmax(counts))
    if counts[k] == 0:
        return 0, 0
    # the run's ends trimmed to its first and last row above TEXTURE_FRACTION
    inside = np.flatnonzero(high[starts[k]:stops[k]]) + starts[k]
    return int(inside[0]), int(inside[-1] + 1)


def _closing(b: np.ndarray, size: int) -> np.ndarray:
    """``ndi.binary_closing(b, np.ones(size, bool))`` of a 1-D bool array (``size`` odd; as
    scipy's, beyond the ends is False: a True within size // 2 of an end is cleared), by
    running counts: the same array, at half the cost of scipy's morphology on a few hundred
    values."""
    h = size // 2
    i = np.arange(b.size)
    lo, hi = np.maximum(i - h, 0), np.minimum(i + h + 1, b.size)
    c = np.concatenate([[0], np.cumsum(b, dtype=np.intp)])
    dilated = c[hi] > c[lo]  # a True within h
    c = np.concatenate([[0], np.cumsum(dilated, dtype=np.intp)])
    return c[hi] - c[lo] == size  # all True within h, none of it beyond an end


def _longest_run_where(b: np.ndarray) -> tuple[int, int]:
    """[start, stop) of the longest run of True in ``b`` ((0, 0) when there is none)."""
    d = np.diff(np.concatenate([[0], b.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    if starts.size == 0:
        return 0, 0
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


TEXTURE_FRACTION = 0.5  # of a column's (row's) pixels are textured where the image is
TEXTURE_LOW = 0.15  # rows above this fraction join the region's rows when they link them
DARK_GREY = 2.0  # below this mean grey a region is the scanner's black, not tissue
TEXTURE_SD = 3.0  # grey levels: a scanner's margins are flat; tissue speckle is not


# --- candidate lines ------------------------------------------------------------------------

WORK_WIDTH = 256  # columns of the working copy the lines are searched on …
WORK_HEIGHT = 320  # … unless its rows would be more than this (a deep, narrow frame)
RIDGE_SIGMAS = (2.5, 5.0)  # working-copy pixels across a band (lateral smoothing ×3)
SLOPES_DEG = np.arange(-24.0, 24.5, 1.5)
N_CANDIDATES = 16
FOLLOW_BAND = 4  # working rows either side of the straight line a ridge is followed in
MERGE_FRACTION = 0.03  # of the region's height: two candidates closer than this are one


@dataclass
class Candidate:
    rows: np.ndarray  # crest row per working column (working-copy rows)
    evidence: np.ndarray  # ridge evidence along it
    score: float  # projection peak
    slope_deg: float
    mid: float  # median crest row
    features: dict = field(default_factory=dict)
    _extent: tuple | None = field(default=None, repr=False)


@dataclass(frozen=True)
class Candidates:
    work: np.ndarray  # the working copy (grey)
    ridge: np.ndarray
    scale: float  # working / full pixels (lateral); rows scaled the same
    lines: list


def work_scale(box) -> float:
    """Working-copy pixels per image pixel (the same along rows and columns): the region's
    width to WORK_WIDTH, unless that makes it taller than WORK_HEIGHT."""
    r0, r1, c0, c1 = box
    return min(WORK_WIDTH / (c1 - c0), WORK_HEIGHT / (r1 - r0))


def _working_copy(sub: np.ndarray) -> tuple[np.ndarray, float]:
    """The region resampled by :func:`work_scale` (OpenCV: area averaging when shrinking,
    bilinear when enlarging)."""
    import cv2  # noqa: PLC0415 - a heavy import, only when frames are analysed

    scale = work_scale((0, sub.shape[0], 0, sub.shape[1]))
    size = (max(1, int(round(sub.shape[1] * scale))), max(1, int(round(sub.shape[0] * scale))))
    how = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    return cv2.resize(np.ascontiguousarray(sub, np.float32), size, interpolation=how), scale


def ridge_map(work: np.ndarray) -> np.ndarray:
    """Evidence of a bright near-horizontal band: minus the axial Gaussian second derivative
    (scale-normalised, the larger over a thin and a thick band's scale), averaged along the
    rows over a run as long as a Gaussian of 3× the scale (a box filter: its cost does not
    grow with the length)."""
    out = None
    # (along the rows of its transpose: the same numbers; scipy's lines along the first axis
    # are gathered with a stride, the filter ~1.8× slower, ridge_map ~15 %)
    work_t = np.ascontiguousarray(work.T)
    for s in RIDGE_SIGMAS:
        d2 = ndi.gaussian_filter1d(work_t, s, axis=1, order=2, truncate=3.0).T
        box = int(round(3 * s * math.sqrt(12))) | 1
        r = np.maximum(-ndi.uniform_filter1d(d2, box, axis=1, mode="nearest"), 0) * s * s
        out = r if out is None else np.maximum(out, r)
    return out


def _projections(R: np.ndarray) -> np.ndarray:
    """(rows, slopes): the mean of ``R`` along the straight line through each row (at the
    centre column) at each slope of SLOPES_DEG; outside the image counts as 0."""
    h, w = R.shape
    flat = np.concatenate([R.ravel(), [0.0]]).astype(np.float32, copy=False)
    return flat[_projection_index(h, w)].sum(axis=2).T / w


@lru_cache(maxsize=8)
def _projection_index(h: int, w: int) -> np.ndarray:
    """(slopes, rows, columns) flat indices into R (h·w = the zero outside)."""
    x = np.arange(w) - (w - 1) / 2
    slopes = np.tan(np.deg2rad(SLOPES_DEG))
    rows = np.rint(np.arange(h)[None, :, None] + slopes[:, None, None] * x[None, None, :])
    rows = rows.astype(np.intp)
    idx = rows * w + np.arange(w)[None, None, :]
    idx[(rows < 0) | (rows >= h)] = h * w
    idx.setflags(write=False)
    return idx


def _follow(R: np.ndarray, y0: float, slope: float, centre: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    """Per working column, the ridge's row within FOLLOW_BAND of the straight line through
    row ``y0`` at the centre column with ``slope`` (or of the curve ``centre``), and its
    evidence."""
    h, w = R.shape
    x = np.arange(w) - (w - 1) / 2
    if centre is None:
        centre = y0 + slope * x
    rows, ev = _follow_all(R, centre[None, :])
    return rows[0], ev[0]


def _follow_all(R: np.ndarray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_follow` about each row of ``centres`` (curves, rows per working column) at
    once: (curves, columns) rows and evidence."""
    h, w = R.shape
    offs = np.arange(-FOLLOW_BAND, FOLLOW_BAND + 1)
    rows = np.rint(centres[:, :, None] + offs).astype(np.intp)
    ok = (rows >= 0) & (rows < h)
    vals = np.where(ok, R[np.clip(rows, 0, h - 1), np.arange(w)[:, None]], -1.0)
    vals = ndi.uniform_filter1d(vals, 5, axis=1)
    best = vals.argmax(2)[:, :, None]
    return (np.take_along_axis(rows, best, 2)[:, :, 0].astype(np.float64),
            np.take_along_axis(vals, best, 2)[:, :, 0])


def candidates(img: np.ndarray, box) -> Candidates:
    r0, r1, c0, c1 = box
    work, scale = _working_copy(img[r0:r1, c0:c1])
    R = ridge_map(work)
    slopes = np.tan(np.deg2rad(SLOPES_DEG))
    # the straight lines are searched at half the working resolution (a quarter of the
    # cost), then followed at the full one
    h, w = R.shape
    q = R[: h // 2 * 2, : w // 2 * 2]
    if w >= 4:  # each 2 × 2 block's mean, summed as numpy's .mean(axis=(1, 3)) below sums it
        # (each row's pair, then the two: the same numbers — checked on 300 shapes; with one
        # block a row numpy sums in another order) at a tenth of its cost
        half = ((q[0::2, 0::2] + q[0::2, 1::2]) + (q[1::2, 0::2] + q[1::2, 1::2])) / 4
    else:
        half = q.reshape(h // 2, 2, w // 2, 2).mean(axis=(1, 3))
    P = _projections(half)
    peaks = peak_local_max(P, min_distance=1, threshold_rel=0.1, num_peaks=N_CANDIDATES,
                           exclude_border=False)
    found: list[Candidate] = []
    order = sorted(peaks.tolist(), key=lambda rk: -P[rk[0], rk[1]])
    # each followed about its straight line (_follow), all at once
    x = np.arange(w) - (w - 1) / 2
    followed = _follow_all(R, np.array([2.0 * r + 0.5 + float(slopes[k]) * x
                                        for r, k in order]).reshape(len(order), w))
    for (r, k), rows, ev in zip(order, *followed, strict=True):
        c = Candidate(rows, ev, float(P[r, k]), float(SLOPES_DEG[k]), _median(rows))
        if any(abs(c.mid - o.mid) < MERGE_FRACTION * h for o in found):
            continue  # the same band found again at a neighbouring slope: keep the stronger
        found.append(c)
    found.sort(key=lambda c: c.mid)
    _features(found, work, R)
    return Candidates(work, R, scale, found)


def _features(found: list[Candidate], work: np.ndarray, R: np.ndarray) -> None:
    """Numbers that describe each candidate among the others (the classifier's input),
    computed for all candidates at once."""
    if not found:
        return
    h, w = work.shape
    scores = np.array([c.score for c in found])
    top = float(scores.max())
    grey = _median(work.ravel()) + 1e-3
    cols = np.arange(w)[None, :]
    gap = max(3, int(0.04 * h))
    rows = np.stack([c.rows for c in found])
    rr = np.clip(np.rint(rows).astype(np.intp), 0, h - 1)
    crest = _median_rows(work[rr, cols])
    above = _median_rows(work[np.clip(rr - gap, 0, h - 1), cols])
    below = _median_rows(work[np.clip(rr + gap, 0, h - 1), cols])
    ev = np.stack([c.evidence for c in found])
    strong = ev > 0.3 * np.maximum(_median_rows(ev), 1e-6)[:, None]
    band = np.arange(gap, 3 * gap)[None, :, None]
    sd_above = work[np.clip(rr[:, None, :] - band, 0, h - 1), cols[None]].std(axis=(1, 2))
    sd_below = work[np.clip(rr[:, None, :] + band, 0, h - 1), cols[None]].std(axis=(1, 2))
    offs = np.arange(-12, 13)[None, :, None]
    prof = work[np.clip(rr[:, None, :] + offs, 0, h - 1), cols[None]].mean(axis=2)
    prof = prof - prof.min(axis=1, keepdims=True)
    width = np.where(prof[:, 12] > 0, (prof >= 0.5 * prof[:, 12:13]).sum(axis=1), 0)
    straight = np.std(np.diff(rows, axis=1), axis=1)
    ranked = np.sort(scores)[::-1]
    # (per candidate, all at once: its first place among the scores, descending; how many
    # before it score above half the top; the fraction of its columns that are strong)
    rank = np.searchsorted(-ranked, -scores, side="left")
    n_above = np.cumsum(scores > 0.5 * top) - (scores > 0.5 * top)
    coverage = strong.mean(axis=1)
    for i, c in enumerate(found):
        c.features = {
            "strength": c.score / top,
            "rank": float(rank[i]),
            "depth": c.mid / h,
            "index": float(i),
            "n_above_strong": float(n_above[i]),
            "coverage": float(coverage[i]),
            "run": (lambda ab: ab[1] - ab[0])(_longest_run_where(strong[i])) / w,
            "slope": c.slope_deg / 24.0,
            "brightness": float(crest[i]) / grey,
            "above": float(above[i]) / grey,
            "below": float(below[i]) / grey,
            "sd_above": float(sd_above[i]) / grey,
            "sd_below": float(sd_below[i]) / grey,
            "width": float(width[i]) / h,
            "straightness": float(straight[i]),
            # not a classifier input: working rows between its crest and the region's
            # nearer end (see :func:`aponeurosis_candidate`)
            "margin": float(min(c.mid, h - 1 - c.mid)),
        }


# --- which line is which, and measuring --------------------------------------------------


FEATURES = ("strength", "rank", "depth", "index", "n_above_strong", "coverage", "run", "slope",
            "brightness", "above", "below", "sd_above", "sd_below", "width", "straightness")
SUP_FEATURES = list(FEATURES)
TEXTURE_FEATURES = ["tilt_between", "tilt_below", "tilt_change", "level_change",
                    "orientation_change", "grey_below", "sd_below"]
"""The texture across a candidate deep aponeurosis (:func:`pair_texture`), the generic path's
deep classifier's last numbers (the scanner-frame path's ``"scan_deep"`` reads the first 35)."""
DEEP_FEATURES = ([f"sup_{k}" for k in FEATURES] + list(FEATURES)
                 + ["gap", "strong_between", "relative_strength", "slope_difference",
                    "index_difference"] + TEXTURE_FEATURES)
MODEL_PATH = Path(__file__).with_name("layers_model.json")
MIN_PROBABILITY = 0.05  # below this the best candidate is "not found", not a guess
MIN_STRENGTH = 0.2
"""A line fainter than this fraction of the image's strongest is not an aponeurosis (on the
dev set the faintest true one is 0.21, 99 % are above 0.28): speckle is not guessed into one."""
BORDER_ROWS = 3.0
"""Working rows: a line whose crest lies this close to the region's first or last row is the
region's own border (the skin or the probe face where an export is cropped at it, or the
edge of a black margin), not an aponeurosis — the tissue on one side of it is not in the
image. (On the dev set 167 candidates lie within 3 rows of an end, none on a mask's line;
the nearest true aponeurosis is 6 rows from the top.)"""


def aponeurosis_candidate(f: dict) -> bool:
    """Whether a candidate line (its ``features``) may be an aponeurosis at all: strong enough
    (MIN_STRENGTH) and not on the region's border (BORDER_ROWS). The classifiers are trained
    and applied on these only."""
    return f["strength"] >= MIN_STRENGTH and f.get("margin", math.inf) >= BORDER_ROWS


def sup_features(f: dict) -> list[float]:
    return [float(f[k]) for k in FEATURES]


def deep_features(feats: list[dict], i: int, j: int, texture=None) -> list[float]:
    """The pair's numbers: the superficial candidate's, the deep one's, their relations, and
    (``texture``: the image's :class:`Texture`, or anything whose ``pair(i, j)`` gives those
    numbers) the texture across the deep one."""
    a, b = feats[i], feats[j]
    between = sum(feats[k]["strength"] > 0.5 for k in range(i + 1, j))
    out = (sup_features(a) + sup_features(b)
           + [b["depth"] - a["depth"], float(between),
              b["strength"] / max(a["strength"], 1e-3), b["slope"] - a["slope"],
              float(j - i)])
    if texture is not None:
        out += texture.pair(i, j)
    return out


TEXTURE_PRESMOOTH = 1.5  # working px: the grey smoothed before its gradient (speckle's grain)
TEXTURE_WINDOW = 5.0  # working px: the structure tensor's window (a few fascicles wide)
TEXTURE_GAP = 0.03  # of the region's height: the tissue this far from a line is not the line
TEXTURE_REACH = 0.15  # of the height: at most this much tissue below a line is compared


@dataclass(frozen=True)
class Texture:
    """The working copy's local orientation, for the tissue between and below lines:
    column-wise cumulative sums (one more row than the image, from 0) of the structure
    tensor's doubled-angle components (``cos2``: (Jxx − Jyy)/(Jxx + Jyy), 1 where the grey
    changes along the rows, −1 across them — a horizontal line; ``sin2``: 2Jxy/(Jxx + Jyy),
    its sign the tilt of oblique streaks such as fascicles), of the grey and of its square."""

    sums: dict
    lines: list  # the candidates' crest rows (working rows per working column)

    def pair(self, i: int, j: int) -> list[float]:
        return pair_texture(self, i, j)


def texture(cands: Candidates) -> Texture:
    """The structure tensor (Sobel gradients of the grey smoothed by TEXTURE_PRESMOOTH,
    averaged over a Gaussian window of TEXTURE_WINDOW; OpenCV, mirrored borders) of the
    working copy, as :class:`Texture`."""
    import cv2  # noqa: PLC0415 - a heavy import, only when frames are analysed

    work = np.ascontiguousarray(cands.work, np.float32)
    blur = {"borderType": cv2.BORDER_REFLECT}
    g = cv2.GaussianBlur(work, (0, 0), TEXTURE_PRESMOOTH, **blur)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3, **blur)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3, **blur)
    jxx, jyy, jxy = (cv2.GaussianBlur(a, (0, 0), TEXTURE_WINDOW, **blur)
                     for a in (gx * gx, gy * gy, gx * gy))
    tr = jxx.astype(np.float64) + jyy + 1e-9
    grey = work.astype(np.float64)
    zero = np.zeros((1, work.shape[1]))
    sums = {k: np.vstack([zero, np.cumsum(a, axis=0)]) for k, a in
            (("cos2", (jxx - jyy) / tr), ("sin2", 2 * jxy / tr), ("grey", grey),
             ("grey2", grey * grey))}
    return Texture(sums, [c.rows for c in cands.lines])


def _band_mean(t: Texture, lo: np.ndarray, hi: np.ndarray, key: str) -> float:
    """The mean of ``key`` over the rows [lo, hi) of every column (0 where none)."""
    s = t.sums[key]
    h = s.shape[0] - 1
    lo = np.clip(np.rint(lo).astype(np.intp), 0, h)
    hi = np.clip(np.rint(hi).astype(np.intp), 0, h)
    n = hi - lo
    ok = n > 0
    if not ok.any():
        return 0.0
    cols = np.arange(s.shape[1])
    return float((s[hi, cols] - s[lo, cols])[ok].sum() / n[ok].sum())


def pair_texture(t: Texture, i: int, j: int) -> list[float]:
    """The texture across line ``j`` as the deep aponeurosis of line ``i`` (TEXTURE_FEATURES):
    the orientation of the tissue between the two (the muscle: its fascicles) and of the
    tissue below ``j`` (as deep as the muscle is thick, at most TEXTURE_REACH of the height,
    and, since layers 1.6, not past the next candidate line below ``j``: in each column it
    stops TEXTURE_GAP above that line, though it is never less than two gaps deep), their
    differences, and the grey level and grey SD below against between. An aponeurosis
    ends the muscle's fascicles (another muscle's, or none, below it); an intramuscular
    septum runs inside one texture. The tissue "below" is the tissue just under the line:
    under 1.5 it ran on through the next band (a septum just above a bright deep aponeurosis
    read that band as its own tissue below — brighter, another texture — and was taken for
    the deep aponeurosis, as on the dev set's img_00181)."""
    ri, rj = t.lines[i], t.lines[j]
    h = t.sums["grey"].shape[0] - 1
    gap = max(3, int(TEXTURE_GAP * h))
    reach = max(2 * gap, min(float(np.median(rj - ri)), TEXTURE_REACH * h))
    below_end = rj + gap + reach
    if j + 1 < len(t.lines):  # the candidates are in order of depth
        below_end = np.minimum(below_end, np.maximum(t.lines[j + 1] - gap, rj + 3 * gap))
    v = {}
    for where, lo, hi in (("m", ri + gap, rj - gap), ("b", rj + gap, below_end)):
        for key in ("cos2", "sin2", "grey", "grey2"):
            v[where + key] = _band_mean(t, lo, hi, key)
    sd_m = math.sqrt(max(v["mgrey2"] - v["mgrey"] ** 2, 0.0))
    sd_b = math.sqrt(max(v["bgrey2"] - v["bgrey"] ** 2, 0.0))
    d_sin, d_cos = v["msin2"] - v["bsin2"], v["mcos2"] - v["bcos2"]
    return [v["msin2"], v["bsin2"], d_sin, d_cos, math.hypot(d_sin, d_cos),
            v["bgrey"] / (v["mgrey"] + 1e-3), sd_b / (sd_m + 1e-3)]


@lru_cache(maxsize=1)
def load_model() -> dict:
    return json.loads(MODEL_PATH.read_text())


def _ensemble(model: dict, X) -> np.ndarray:
    """Probability from a boosted tree ensemble stored as arrays (see train_layers.py): every
    tree evaluated at once, each padded to a complete tree of the ensemble's depth."""
    X = np.atleast_2d(np.asarray(X, np.float64))
    feat, thr, leaves, depth = _complete_trees(model)
    if len(X):
        _check_features(feat, X.shape[1])
    n_trees = feat.shape[0]
    k = np.zeros((len(X), n_trees), np.intp)  # heap index, per sample and tree
    t = np.arange(n_trees)[None, :]
    rows = np.arange(len(X))[:, None]
    for _ in range(depth):
        right = X[rows, feat[t, k]] > thr[t, k]
        k = 2 * k + 1 + right
    z = model["init"] + model["rate"] * leaves[t, k - (2 ** depth - 1)].sum(axis=1)
    return 1.0 / (1.0 + np.exp(-z))


def _ensemble_many(model: dict, X) -> np.ndarray:
    """:func:`_ensemble` for many samples (the same probabilities, several times faster):
    every node's comparison made at once on the samples laid out by feature, then the trees
    walked on those booleans."""
    XT = np.ascontiguousarray(np.asarray(X, np.float64).T)
    feat, thr, leaves, depth = _complete_trees(model)
    n_trees, n_inner = feat.shape
    if XT.shape[1]:
        _check_features(feat, XT.shape[0])
    C = (XT[feat.ravel()] > thr.ravel()[:, None]).reshape(n_trees, n_inner, -1)
    k = np.zeros((n_trees, XT.shape[1]), np.intp)  # heap index, per tree and sample
    for level in range(depth):
        right = np.zeros(k.shape, bool)
        for node in range(2 ** level - 1, 2 ** (level + 1) - 1):
            right |= (k == node) & C[:, node, :]
        k = 2 * k + 1 + right
    leaf = k - n_inner + (np.arange(n_trees) * 2 ** depth)[:, None]
    z = model["init"] + model["rate"] * leaves.ravel()[leaf].sum(axis=0)
    return 1.0 / (1.0 + np.exp(-z))


def _check_features(feat: np.ndarray, n_features: int) -> None:
    """A model whose trees read a feature the code does not give: one line, not an IndexError."""
    if feat.size and int(feat.max()) >= n_features:
        raise ValueError(f"the layer model's trees read feature {int(feat.max())} but only "
                         f"{n_features} were given: a model and code of different versions")


_TREE_CACHE: dict[int, tuple] = {}


def _complete_trees(model: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(feature, threshold) per internal heap node and the value per leaf, of every tree
    (converted once per model; a leaf above the bottom is pushed down as always-left
    nodes)."""
    hit = _TREE_CACHE.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    trees = model["trees"]

    def node_depth(t, node):
        if t["left"][node] == -1:
            return 0
        return 1 + max(node_depth(t, t["left"][node]), node_depth(t, t["right"][node]))

    depth = max(1, max(node_depth(t, 0) for t in trees))
    n_inner = 2 ** depth - 1
    feat = np.zeros((len(trees), n_inner), np.intp)
    thr = np.full((len(trees), n_inner), np.inf)
    leaves = np.zeros((len(trees), 2 ** depth))
    for i, t in enumerate(trees):
        stack = [(0, 0)]  # (heap index, tree node)
        while stack:
            h, node = stack.pop()
            if h >= n_inner:
                leaves[i, h - n_inner] = t["value"][node]
                continue
            if t["left"][node] == -1:  # a leaf above the bottom: both children are it
                stack += [(2 * h + 1, node), (2 * h + 2, node)]
                continue
            feat[i, h], thr[i, h] = t["feature"][node], t["threshold"][node]
            stack += [(2 * h + 1, t["left"][node]), (2 * h + 2, t["right"][node])]
    out = (feat, thr, leaves, depth)
    if len(_TREE_CACHE) > 16:
        _TREE_CACHE.clear()
    _TREE_CACHE[id(model)] = (model, out)
    return out


PAIR_SUPERFICIALS = 2
"""The pair is chosen among this many of the likeliest superficial candidates (see
:func:`pick_pair`)."""


def pick_pair(feats: list[dict], model: dict | None = None, texture=None
              ) -> tuple[int | None, int | None, float, float]:
    """The candidates that are the superficial and the deep aponeurosis (None: not found),
    and the model's probability for each. Only :func:`aponeurosis_candidate` lines are
    considered. The likeliest superficial candidate and the likeliest deep one below it are
    taken, unless another of the PAIR_SUPERFICIALS likeliest superficial candidates (at
    least MIN_PROBABILITY) has a deep line below it whose probability times its own is
    larger — the pair is then chosen jointly. When the likeliest superficial candidate has
    no deep line of at least MIN_PROBABILITY, the deep aponeurosis is not found: the joint
    choice does not turn a "not found" into a guess. (Under layers 1.2 – 1.3 the likeliest
    superficial candidate was always kept; a joint choice that also replaced it where it
    had no deep line was 5-fold +1 %, leave-one-scanner-out −2 %; on the held-out scanners
    it turned "not found" into wrong pairs. The rule kept changes, on the dev set's 5-fold
    cross-validation, three picks, all from a wrong pair to the right one, and none leave
    one scanner out.) ``texture``: the image's :class:`Texture`, or a callable giving it
    (computed only when a deep one is looked for), for the deep classifier's texture
    numbers."""
    model = model or load_model()
    if not feats:
        return None, None, 0.0, 0.0
    excluded = np.array([not aponeurosis_candidate(f) for f in feats])
    ps = np.where(excluded, 0.0, _ensemble(model["superficial"], [sup_features(f) for f in feats]))
    order = np.argsort(-ps, kind="stable")
    i0 = int(order[0])
    if ps[i0] < MIN_PROBABILITY:
        return None, None, float(ps[i0]), 0.0
    sups = [int(i) for i in order[:PAIR_SUPERFICIALS]
            if ps[i] >= MIN_PROBABILITY and i < len(feats) - 1]
    if not sups:
        return i0, None, float(ps[i0]), 0.0
    if callable(texture):
        texture = texture()
    pairs = [(i, j) for i in sups for j in range(i + 1, len(feats))]
    pd = np.where(excluded[[j for _, j in pairs]], 0.0, _ensemble(model["deep"], [
        deep_features(feats, i, j, texture) for i, j in pairs]))
    best = None  # (product, i, j, pd)
    first_pd = 0.0
    for i in sups:
        k = [n for n, (a, _) in enumerate(pairs) if a == i]
        n = k[int(np.argmax(pd[k]))]
        if i == i0:
            first_pd = float(pd[n])
        if pd[n] >= MIN_PROBABILITY and (best is None or ps[i] * pd[n] > best[0]):
            best = (ps[i] * pd[n], i, pairs[n][1], float(pd[n]))
    if best is None or first_pd < MIN_PROBABILITY:
        return i0, None, float(ps[i0]), first_pd
    return best[1], best[2], float(ps[best[1]]), best[3]


def _classify(cands: Candidates, model: dict | None) -> list[tuple[str, Candidate, float]]:
    """(kind, candidate, probability) of the lines found: the superficial and the deep
    aponeurosis the model picks, a skin line above them, the others as plain lines."""
    feats = [c.features for c in cands.lines]
    i, j, ps, pd = pick_pair(feats, model, lambda: texture(cands))
    out = []
    h = cands.work.shape[0]
    for k, c in enumerate(cands.lines):
        kind = "line"
        if k == i:
            kind = "superficial aponeurosis"
        elif k == j:
            kind = "deep aponeurosis"
        elif i is not None and k < i and c.features["depth"] < SKIN_DEPTH and k == 0 \
                and cands.lines[i].mid - c.mid > SKIN_GAP * h:
            kind = "skin"
        elif i is not None and j is not None and i < k < j \
                and c.features["strength"] > 0.5 and c.features["coverage"] > 0.5:
            kind = "intermediate aponeurosis"
        out.append((kind, c, ps if k == i else pd if k == j else 0.0))
    return out


PHANTOMS = ("bean-curd", "piggy-bank", "reference-cylinder", "reference-cylinder-dry")


def _classify_scan_frame(cands: Candidates, box, spacing, model, bone: bool = True
                         ) -> list[tuple[str, Candidate, float]]:
    """The scanner's own frames (the probe face is the first row): the skin is a line within
    SCAN_SKIN_MM of the face; the bone the deepest strong line with an acoustic shadow below
    it; the superficial aponeurosis (or the fascia over the muscle, or a phantom's upper
    surface) the first strong, long line below the skin; its deep aponeurosis the
    classifier's pick below it, above the bone; strong long lines between the two are
    intermediate aponeuroses."""
    lines = cands.lines
    mm_per_work = spacing[0] / cands.scale
    r0 = box[0]
    kinds = ["line"] * len(lines)
    probs = [0.0] * len(lines)
    depth_mm = [(c.mid / cands.scale + r0) * spacing[0] for c in lines]
    usable = [c.features["strength"] >= MIN_STRENGTH for c in lines]
    skin = next((k for k, c in enumerate(lines) if depth_mm[k] <= SCAN_SKIN_MM), None)
    if skin is not None:
        kinds[skin] = "skin"
    # the skin's echo found again (another slope, a side lobe) is the skin, not a line below
    in_skin = {k for k in range(len(lines)) if depth_mm[k] <= SCAN_SKIN_MM}
    usable = [u and k not in in_skin for k, u in enumerate(usable)]
    last = len(lines)
    for k in range(len(lines) - 1, -1, -1) if bone else ():
        shadow = _shadowed(cands, lines[k], SHADOW_MM / mm_per_work) if usable[k] else None
        if shadow is not None:
            lines[k].evidence = np.where(shadow, lines[k].evidence, 0.0)  # the bone is where
            # its shadow is
            last = k
            kinds[k] = "bone"
            break
    sup = next((k for k in range(last) if usable[k]
                and lines[k].features["coverage"] >= 0.5
                and lines[k].features["strength"] >= 0.3
                and _clear_of_skin(lines[k], cands.scale, r0, spacing)), None)
    if sup is None:
        return list(zip(kinds, lines, probs, strict=True))
    # straight lines of other slopes through one end of the same band (a tilted or curved
    # fascia, found by the projections as a fan from where it is clearest): the strongest of
    # them is the band, the others cross it (the first, shallower, would be trimmed to where
    # it lies on the band); so are lines crossing it inside the frame (layers 1.6: at the
    # thigh's sweep's end a line through the fascia at one end, rising toward the skin at the
    # other, was the first strong one, and the fascia was then picked as the deep line)
    fan = [k for k in range(sup + 1, last) if usable[k]
           and lines[k].features["coverage"] >= 0.5
           and (_same_end(lines[sup], lines[k], FAN_ROWS)
                or _crosses(lines[sup], lines[k], FAN_ROWS))
           and _clear_of_skin(lines[k], cands.scale, r0, spacing)]
    sup = max([sup, *fan], key=lambda k: lines[k].features["strength"])
    kinds[sup] = "superficial aponeurosis"
    feats = [c.features for c in lines]
    below = [j for j in range(sup + 1, last) if usable[j]]
    if below:
        mdl = model or load_model()
        # the scanner's frames keep their own deep classifier (the model's "scan_deep", that
        # of layers 1.1) when the model has one: retraining for other scanners' images does
        # not change what is picked on ours
        pd = _ensemble(mdl["scan_deep"] if "scan_deep" in mdl else mdl["deep"],
                       [deep_features(feats, sup, j) for j in below])
        j = below[int(np.argmax(pd))]
        if pd.max() >= MIN_PROBABILITY:
            kinds[j] = "deep aponeurosis"
            probs[j] = float(pd.max())
            probs[sup] = 1.0
            for k in range(sup + 1, j):
                if usable[k] and feats[k]["coverage"] > 0.5 and feats[k]["strength"] > 0.5:
                    kinds[k] = "intermediate aponeurosis"
    _refollow(cands.ridge, [lines[k] for k, kind in enumerate(kinds)
                            if kind in ("skin", "superficial aponeurosis", "deep aponeurosis",
                                        "bone")])
    return list(zip(kinds, lines, probs, strict=True))


def _clear_of_skin(c: Candidate, scale: float, r0: int, spacing) -> bool:
    """The scanner's frames: a line that runs into the skin's echo (within SCAN_SKIN_MM of the
    face) over its extent is not the fascia below it (a straight line through the skin at one
    end and the fascia at the other: its evidence is theirs)."""
    seen = extent(c)
    if not seen.any():
        return True
    return float((c.rows[seen].min() / scale + r0) * spacing[0]) > SCAN_SKIN_MM


FAN_ROWS = 3.0  # working rows: two lines whose rows at one end are this close share it


def _same_end(c: Candidate, d: Candidate, rows: float) -> bool:
    """``c`` and ``d`` meet at the first or the last working column (within ``rows``)."""
    return bool(abs(float(c.rows[0]) - float(d.rows[0])) <= rows
                or abs(float(c.rows[-1]) - float(d.rows[-1])) <= rows)


def _crosses(c: Candidate, d: Candidate, rows: float) -> bool:
    """``d`` lies more than ``rows`` below ``c`` at one end of the frame and more than
    ``rows`` above it at the other (two straight lines crossing inside the frame)."""
    d0 = float(d.rows[0]) - float(c.rows[0])
    d1 = float(d.rows[-1]) - float(c.rows[-1])
    return bool((d0 > rows and d1 < -rows) or (d0 < -rows and d1 > rows))


def _refollow(R: np.ndarray, cs: list[Candidate], passes: int = 2) -> None:
    """Follow each boundary of ``cs`` again around its own smooth course (a parabola through
    its track, weighted by its evidence) instead of around a straight line: a strongly curved
    boundary (a bone's cortex, an aponeurosis bending over a muscle's edge) leaves a straight
    band. (Each on its own; all of a pass followed at once.)"""
    w = R.shape[1]
    x = np.arange(w) - (w - 1) / 2
    for _ in range(passes):
        cs = [c for c in cs if extent(c).sum() >= 8]  # (fewer: no more passes for it)
        if not cs:
            return
        centres = []
        for c in cs:
            seen = extent(c)
            wts = np.where(seen, np.maximum(c.evidence, 0.0), 0.0) + 1e-9
            coef = np.polyfit(x[seen], c.rows[seen], 2, w=np.sqrt(wts[seen]))
            centres.append(np.polyval(coef, x))
        for c, rows, ev in zip(cs, *_follow_all(R, np.array(centres)), strict=True):
            c.rows, c.evidence = rows, ev


SCAN_SKIN_MM = 3.0  # the skin's echo lies within this of the probe face
SHADOW_MM = 4.0  # compared: the grey this far below a line with this far above it
SHADOW_RATIO = 0.4  # a bone's shadow is darker than this fraction of the tissue above
SHADOW_STRIDE = 3


def _shadowed(cands: Candidates, c: Candidate, reach: float) -> np.ndarray | None:
    """The working columns where the tissue below the line is much darker than above it (an
    acoustic shadow): the longest such run, gaps of a few columns bridged, if it spans at
    least SHADOW_WIDTH of the image; else None."""
    work = cands.work
    h, w = work.shape
    reach = max(3, int(round(reach)))
    cols = np.arange(0, w, SHADOW_STRIDE)
    rr = np.rint(c.rows[cols]).astype(np.intp)
    offs = np.arange(3, reach + 3)[:, None]
    above = _median_rows(work[np.clip(rr[None, :] - offs, 0, h - 1), cols[None, :]].T)
    below = _median_rows(work[np.clip(rr[None, :] + offs, 0, h - 1), cols[None, :]].T)
    dark = (below < SHADOW_RATIO * above) & (rr + reach + 3 < h) & (rr - reach - 3 >= 0)
    dark = _closing(np.pad(dark, 2), 3)[2:-2]
    a, b = _longest_run_where(dark)
    if (b - a) * SHADOW_STRIDE < SHADOW_WIDTH * w:
        return None
    out = np.zeros(w, bool)
    out[a * SHADOW_STRIDE: min(w, b * SHADOW_STRIDE)] = True
    return out


SHADOW_WIDTH = 0.1  # of the image's width: a bone's shadow is at least this wide


GRAIN_HIGHPASS_PX = 4.0
GRAIN_STRIDE = 4  # every 4th column is enough for the mean autocorrelation


def speckle_grain_px(region: np.ndarray) -> float:
    """The axial size of the speckle grain (full width at half maximum of the grey levels'
    autocorrelation along the columns, pixels): the pulse's length as the image shows it."""
    a = np.ascontiguousarray(region, np.float32)
    a = (a - _blur(a, GRAIN_HIGHPASS_PX, GRAIN_HIGHPASS_PX))[:, ::GRAIN_STRIDE]  # speckle only
    n = a.shape[0]
    f = np.fft.rfft(a, n=2 * n, axis=0)
    ac = np.fft.irfft(np.abs(f) ** 2, n=2 * n, axis=0)[:n].sum(axis=1)
    if ac[0] <= 0:
        return 1.0
    ac = ac / ac[0]
    k = int(np.argmax(ac < 0.5)) if (ac < 0.5).any() else n - 1
    if k == 0:
        return 1.0
    lag = k - 1 + (ac[k - 1] - 0.5) / max(ac[k - 1] - ac[k], 1e-9)  # half-maximum lag
    return float(2.0 * lag)


EDGE_LATERAL = 4.0  # the edges' image is smoothed this many times more along the rows
SKIN_DEPTH = 0.06  # of the region's height: a line this close to the probe face is the skin
SKIN_GAP = 0.04  # … when the superficial aponeurosis lies at least this far below it


def extent(c: Candidate) -> np.ndarray:
    """Working columns where the line is seen: its evidence above TRIM_FRACTION of its
    median, gaps shorter than TRIM_GAP bridged, the longest run kept (computed once for
    each evidence the candidate has had)."""
    ev = c.evidence
    if c._extent is not None and c._extent[0] is ev:
        return c._extent[1]
    out = _extent(ev)
    c._extent = (ev, out)
    return out


def _extent(ev: np.ndarray) -> np.ndarray:
    seen = ev > TRIM_FRACTION * max(_median(ev), 1e-6)
    d = np.diff(np.concatenate([[0], seen.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    out = np.zeros_like(seen)
    if starts.size == 0:
        return out
    keep = np.concatenate([[True], starts[1:] - stops[:-1] >= TRIM_GAP])  # a run's own start
    a = starts[keep]
    b = np.maximum.reduceat(stops, np.flatnonzero(keep))
    k = int(np.argmax(b - a))
    out[a[k]:b[k]] = True
    return out


TRIM_FRACTION = 0.15
TRIM_GAP = 24  # working columns


def _full_rows(c: Candidate, scale: float, box, width: int) -> np.ndarray:
    """The candidate's crest in full-image rows, for every full-image column where it is
    seen (NaN elsewhere)."""
    r0, _, c0, c1 = box
    out = np.full(width, np.nan)
    cols = np.arange(c0, c1)
    wcol = (cols - c0 + 0.5) * scale - 0.5
    rows = (np.interp(wcol, np.arange(c.rows.size), c.rows) + 0.5) / scale - 0.5 + r0
    seen = extent(c)[np.clip(np.rint(wcol).astype(np.intp), 0, c.rows.size - 1)]
    out[c0:c1] = np.where(seen, rows, np.nan)
    return out


@dataclass(frozen=True)
class _BandProfiles:
    """The grey profiles across a band, one row per column where it is seen."""

    cols: np.ndarray  # the image columns
    rows: np.ndarray  # (columns, samples): the image row of each sample
    prof: np.ndarray  # the grey levels there (NaN off the image)
    other: np.ndarray | None  # a second image sampled the same way (the envelope)
    k: np.ndarray  # the sample of the crest: the brightest within ``search`` of the track
    n: np.ndarray  # arange(columns)
    peak: np.ndarray  # prof at k
    mid: int  # the track's sample
    search: int


def _band_profiles(S, crest, scale, reach, other=None) -> _BandProfiles | None:
    H = S.shape[0]
    search = max(2, int(round(2.0 / scale)) + 1)  # the crest is within this of the track
    cols = np.flatnonzero(np.isfinite(crest))
    if cols.size == 0:
        return None
    offs = np.arange(-reach - search, reach + search + 1)
    rows = np.rint(crest[cols]).astype(np.intp)[:, None] + offs[None, :]
    valid = (rows >= 0) & (rows < H)
    at = (np.minimum(np.maximum(rows, 0), H - 1), cols[:, None])  # (np.clip: 2× the cost)
    inside = bool(valid.all())  # (then nothing to blank: the samples as they are)
    prof = S[at] if inside else np.where(valid, S[at], np.nan)
    mid = reach + search
    win = prof[:, mid - search: mid + search + 1]
    k = np.argmax(np.where(np.isfinite(win), win, -np.inf), axis=1) + mid - search
    n = np.arange(cols.size)
    return _BandProfiles(cols, rows, prof, None if other is None else
                         other[at] if inside else np.where(valid, other[at], np.nan), k, n,
                         prof[n, k], mid, search)


def _edges(S: np.ndarray, crest: np.ndarray, scale: float, rule: dict | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Refined crest, upper and lower edges of a band, per column (rows).

    ``rule``: ``{"top": [kind, parameter, reach], "bottom": [...]}`` (the model's
    ``"edges"``, chosen on the training images by ``benchmarks/train_layers.py``; None:
    EDGE_RULE). On each side the grey profile is followed from the crest out to ``reach``
    working px; the floor is its darkest grey there, and a band whose grey does not fall
    halfway to it has no edge on that side. The edge is then

    - ``"level"``: where the profile first falls to ``floor + parameter × (crest − floor)``
      (linear interpolation between the samples either side of that level);
    - ``"steep"``: the outermost step before the floor whose fall is at least ``parameter``
      of the steepest one's (1: the steepest fall; less: a band of two layers is taken
      whole), to a fraction of a pixel by the parabola through that step and its
      neighbours."""
    rule = rule or EDGE_RULE
    H, W = S.shape
    top, bot, ref = np.full(W, np.nan), np.full(W, np.nan), np.full(W, np.nan)
    reaches = {k: max(4, int(round(float(rule[k][2]) / scale))) for k in ("top", "bottom")}
    bp = _band_profiles(S, crest, scale, max(reaches.values()))
    if bp is None:
        return ref, top, bot
    cols, rows, prof, k, n, peak = bp.cols, bp.rows, bp.prof, bp.k, bp.n, bp.peak
    ref[cols] = rows[n, k] + _parabola(prof, n, k)
    for side, out, key in ((+1, bot, "bottom"), (-1, top, "top")):
        kind, param, reach = rule[key][0], float(rule[key][1]), reaches[key]
        # grey from the crest (sample 0) out to the reach on this side
        idx = k[:, None] + side * np.arange(0, reach + 1)[None, :]
        inside = (idx >= 0) & (idx < prof.shape[1])
        beyond = np.where(inside, prof[n[:, None], np.clip(idx, 0, prof.shape[1] - 1)], np.nan)
        finite = np.isfinite(beyond)
        lowest = np.argmin(np.where(finite, beyond, np.inf), axis=1)
        floor = beyond[n, lowest]
        fell = (finite & (beyond <= (floor + 0.5 * (peak - floor))[:, None])).any(axis=1)
        hit = fell & np.isfinite(floor) & (peak - floor > 1.0)
        if kind == "level":
            level = floor + param * (peak - floor)
            below = finite & (beyond <= level[:, None])
            j = np.argmax(below, axis=1)  # the first sample at or below the level
            g0 = beyond[n, np.maximum(j - 1, 0)]
            step = g0 - beyond[n, j]
            frac = np.where((j > 0) & (step > 1e-9),
                            (g0 - level) / np.where(step > 1e-9, step, 1.0), 0.0)
            pos = rows[n, k] + side * (np.maximum(j - 1, 0) + np.clip(frac, 0.0, 1.0))
        else:
            d = np.diff(beyond, axis=1)  # step g: from sample g to g + 1
            d = np.where(np.isfinite(d), d, 0.0)
            before = np.arange(reach)[None, :] < lowest[:, None]
            dm = np.where(before, d, np.inf)
            steepest = dm.min(axis=1)
            steep = before & (d < 0) & (d <= param * steepest[:, None])
            g = np.where(steep.any(axis=1), reach - 1 - np.argmax(steep[:, ::-1], axis=1),
                         np.argmin(dm, axis=1))
            lo = d[n, np.maximum(g - 1, 0)]
            hi = d[n, np.minimum(g + 1, reach - 1)]
            den = lo - 2 * d[n, g] + hi
            frac = np.where((g > 0) & (den > 1e-9),
                            0.5 * (lo - hi) / np.where(den > 1e-9, den, 1.0), 0.0)
            pos = rows[n, k] + side * (g + 0.5 + np.clip(frac, -0.5, 0.5))
        out[cols[hit]] = pos[hit]
    return ref, top, bot


EDGE_RULE = {"top": ["steep", 1.0, 6.0], "bottom": ["steep", 1.0, 6.0]}
"""The edge rule when the model carries none: the steepest fall within 6 working px (the
rule of ``layers 1.1``). The shipped model carries the rule chosen on the dev set."""


INNER_REACH = 12.0  # working px from a band's crest toward the muscle the inner edge is looked for
INNER_BACK = 3.0  # … and from its crest away from the muscle
INNER_SIGMAS = (0.7, 1.5, 3.0)  # working px: the profile's scales (ilastik's σ)
INNER_STRIDE = 2.0  # working columns between the profiles the inner edge is predicted on
INNER_FIRST = 4.0  # working px past the crest classified first (then further where needed)
INNER_FEATURES = (["offset", "grey"]
                  + [f"{k}{s}" for s in INNER_SIGMAS for k in ("g", "d1_", "d2_")]
                  + ["run_min", "ahead_max", "peak", "contrast", "deep"])
"""The numbers of each sample of a band's profile the inner-edge classifier reads
(:func:`inner_edge_features`)."""


def inner_edge_features(S: np.ndarray, crest: np.ndarray, scale: float, side: int,
                        cols: np.ndarray | None = None):
    """(columns, peak rows, offsets, X (columns, samples, INNER_FEATURES)) of a band's grey
    profiles on the edge image ``S``: in each column the crest's peak (the brightest row
    within 2 working px of ``crest``) and the samples ``offsets`` full px from it, positive
    toward the muscle (``side`` +1: down, a superficial aponeurosis; −1: up, a deep one),
    INNER_BACK working px behind it to INNER_REACH ahead. Per sample: its offset (working
    px); its grey normalised by the crest's and the floor's (the darkest, lightly smoothed,
    within the reach ahead); at each of INNER_SIGMAS that grey Gaussian-smoothed, its first
    and second derivatives (scale-normalised); the lowest normalised grey between the crest
    and it, the highest still ahead; the crest's grey and contrast (/255); and which side."""
    H = S.shape[0]
    if cols is None:
        cols = np.flatnonzero(np.isfinite(crest))
    if cols.size == 0:
        return cols, None, None, None
    search = max(2, int(round(2.0 / scale)) + 1)
    base = np.rint(crest[cols]).astype(np.intp)
    wo = np.arange(-search, search + 1)
    r = base[:, None] + wo[None, :]
    win = np.where((r >= 0) & (r < H), S[np.clip(r, 0, H - 1), cols[:, None]], np.nan)
    win = np.where(np.isfinite(win), win, -np.inf)
    peak_row = base + wo[np.argmax(win, axis=1)]
    reach = max(4, int(round(INNER_REACH / scale)))
    back = max(2, int(round(INNER_BACK / scale)))
    pad = int(np.ceil(3 * max(INNER_SIGMAS) / scale)) + 1
    offs = np.arange(-back - pad, reach + pad + 1)
    rows = peak_row[:, None] + side * offs[None, :]
    ok = (rows >= 0) & (rows < H)
    prof = np.where(ok, S[np.clip(rows, 0, H - 1), cols[:, None]], np.nan)
    # NaN (off the image or the region): the nearest valid sample along the profile
    fin = np.isfinite(prof)
    idx = np.maximum.accumulate(np.where(fin, np.arange(prof.shape[1])[None, :], 0), axis=1)
    prof = np.take_along_axis(prof, idx, axis=1)
    fin = np.isfinite(prof)
    first = np.argmax(fin, axis=1)
    prof = np.where(fin, prof, prof[np.arange(len(cols)), first][:, None])
    prof = np.where(np.isfinite(prof), prof, 0.0)
    z = back + pad  # the peak's sample
    n_out = back + reach + 1
    sl = slice(pad, pad + n_out)
    peak = prof[:, z]
    g0 = ndi.gaussian_filter1d(prof, INNER_SIGMAS[0] / scale, axis=1, mode="nearest")
    floor = g0[:, z:z + reach + 1].min(axis=1)
    span = np.maximum(peak - floor, 1.0)
    gn = (prof - floor[:, None]) / span[:, None]
    feats = [np.broadcast_to(offs[None, sl] * scale, (len(cols), n_out)), gn[:, sl]]
    for s in INNER_SIGMAS:
        sf = s / scale
        feats.append(ndi.gaussian_filter1d(gn, sf, axis=1, mode="nearest")[:, sl])
        feats.append(ndi.gaussian_filter1d(gn, sf, axis=1, order=1, mode="nearest")[:, sl] * sf)
        feats.append(ndi.gaussian_filter1d(gn, sf, axis=1, order=2, mode="nearest")[:, sl]
                     * sf * sf)
    gs = (g0[:, sl] - floor[:, None]) / span[:, None]  # (the smoothing is linear)
    run = np.empty_like(gs)
    run[:, back:] = np.minimum.accumulate(gs[:, back:], axis=1)
    run[:, :back] = np.minimum.accumulate(gs[:, back::-1], axis=1)[:, 1:][:, ::-1]
    ahead = np.maximum.accumulate(gs[:, ::-1], axis=1)[:, ::-1]
    feats += [run, ahead,
              np.broadcast_to((peak / 255.0)[:, None], gs.shape),
              np.broadcast_to(((peak - floor) / 255.0)[:, None], gs.shape),
              np.full(gs.shape, 1.0 if side < 0 else 0.0)]
    X = np.stack([np.asarray(f, np.float64) for f in feats], axis=2)
    return cols, peak_row, offs[sl], X


def learned_inner_edge(S: np.ndarray, crest: np.ndarray, scale: float, side: int,
                       model: dict, stride: float | None = INNER_STRIDE) -> np.ndarray:
    """A band's inner edge per column (the masks' convention: a superficial band's last row,
    a deep band's first), where the band the inner-edge classifier (the model's
    ``"inner_edge"``, trained on the dev set's masks) predicts about the crest ends toward
    the muscle (its probability falling through 0.5, interpolated between the samples); NaN
    where it does not end within the reach. Predicted every ``stride`` working columns
    (None: every column) and interpolated between them."""
    W = S.shape[1]
    out = np.full(W, np.nan)
    cols = np.flatnonzero(np.isfinite(crest))
    if cols.size == 0:
        return out
    if stride is not None:
        step = max(1, int(round(stride / scale)))
        cols = np.unique(np.concatenate([cols[::step], cols[-1:]]))
    cols, peak_row, offs, X = inner_edge_features(S, crest, scale, side, cols)
    nc, ns, nf = X.shape
    z = int(np.flatnonzero(offs == 0)[0])
    n = np.arange(nc)
    # the samples are classified outward in chunks, each only in the columns whose band has
    # not ended yet (the same edges as classifying them all, at a fraction of the trees'
    # cost: most bands end within a few working px of the crest)
    p = np.full((nc, ns), np.nan)
    hi = min(ns, z + 2 + max(2, int(round(INNER_FIRST / scale))))
    p[:, :hi] = _ensemble_many(model, X[:, :hi].reshape(-1, nf)).reshape(nc, hi)
    start = np.argmax(p[:, :z + 2], axis=1)  # the band's likeliest sample about the crest
    after = np.arange(ns)[None, :] > start[:, None]
    while hi < ns:
        going = (p[n, start] >= 0.5) & ~(after[:, :hi] & (p[:, :hi] < 0.5)).any(axis=1)
        if not going.any():
            break
        lo, hi = hi, min(ns, 2 * hi - z)
        p[going, lo:hi] = _ensemble_many(model, X[going, lo:hi].reshape(-1, nf)).reshape(
            -1, hi - lo)
    below = after & (p < 0.5)
    ends = below.any(axis=1) & (p[n, start] >= 0.5)
    j = np.argmax(below, axis=1)  # the first sample past the band
    pin, pout = p[n, j - 1], p[n, j]
    frac = np.clip((pin - 0.5) / np.maximum(pin - pout, 1e-9), 0.0, 1.0)
    edge = peak_row + side * (offs[np.maximum(j - 1, 0)] + frac - 0.5)
    if stride is None:
        out[cols[ends]] = edge[ends]
        return out
    if ends.sum() >= 2:
        at = cols[ends]
        span = np.arange(at[0], at[-1] + 1)
        span = span[np.isfinite(crest[span])]
        out[span] = np.interp(span, at, edge[ends])
    elif ends.any():
        out[cols[ends]] = edge[ends]
    return out


BAND_REACH_MM = 4.0
"""The scanner's frames: how far from its crest a band's outer echo is looked for (skin,
fascia and aponeuroses are thinner than this)."""
DISPLAY_RANGE_DB = 50.0
"""The scanner's frames: the dynamic range its grey levels span (0–255 = this many dB of echo
amplitude); edges are placed on the envelope it maps back to."""
LOG_PER_GREY = DISPLAY_RANGE_DB / 20.0 * math.log(10.0) / 255.0
"""The envelope's natural log per grey level (the display's log compression undone)."""
ECHO_RATIO = 2.0
"""A boundary's specular echo is this many times the envelope of the tissue beside it."""
STEP_GAP_PULSES = 3.0
"""A band's last echo farther than this many pulse σ (the echo's own width) from where its grey
falls halfway is not its edge: its boundary has no specular echo there (tilted past its
specular angle, a step of the scattering only), and the edge is the fall itself — where the
intensity (the envelope squared: the scatterers' intensities add, so a blurred step's mean
intensity is the blurred step of the two levels) falls halfway from the band's level to the
tissue's (``layers 1.4``; 1.2 – 1.3: where the log grey did, the amplitudes' geometric mean,
reached outward of the boundary by a blurred step's width)."""
FALL_LEVEL = 0.5  # the band ends where its grey falls this far from its crest to the floor


def _echo_edges(S: np.ndarray, E: np.ndarray, crest: np.ndarray, scale: float, reach: int,
                trim: bool = True, pulse_sigma: float | None = None, below_only: bool = False,
                step_gap: float | None = None, thick: bool = False
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Refined crest, upper and lower edges of a band, per column (rows), on the scanner's
    frames: a tissue boundary echoes specularly, centred on the boundary, so a band's edges
    are its outermost echoes — on each side, the last local maximum of the grey profile
    before it falls to halfway between the crest and the darkest grey within ``reach``.
    An interface (a single echo) has both edges at its crest. The band's extent is read on
    the grey levels ``S``, the echoes' positions on the envelope ``E`` (on a log-compressed
    display an echo's maximum is pulled toward the brighter tissue beside it).
    ``below_only``: where the line is seen is judged against the tissue below it only (the
    skin's echo, whose other side is the probe face and the skin itself). ``thick`` (with
    ``step_gap``): the line is a band, not an interface (the deep aponeurosis, a sheet of
    tendon 0.5 – 2 mm thick): where an edge would lie on its crest — the band's own scatter a
    single hump, no echo at its interface — that edge is its step, as past a tilted band's
    last echo."""
    H, W = S.shape
    top, bot, ref = np.full(W, np.nan), np.full(W, np.nan), np.full(W, np.nan)
    bp = _band_profiles(S, crest, scale, reach, E)
    if bp is None:
        return ref, top, bot
    cols, rows, prof, k, n, peak = bp.cols, bp.rows, bp.prof, bp.k, bp.n, bp.peak
    env, mid, search = bp.other, bp.mid, bp.search
    # both sides at once: the first N rows are the profiles from the crest down (side +1),
    # the other N from it up (−1)
    N = n.size
    side = np.repeat(np.array([1, -1]), N)
    n, k, peak = np.concatenate([n, n]), np.concatenate([k, k]), np.concatenate([peak, peak])
    idx = k[:, None] + side[:, None] * np.arange(0, reach + 1)[None, :]
    inside = (idx >= 0) & (idx < prof.shape[1])
    everywhere = bool(inside.all())  # (as a rule: the profiles reach the search + the reach)
    ci = (n[:, None], idx if everywhere else np.minimum(np.maximum(idx, 0), prof.shape[1] - 1))
    beyond = prof[ci] if everywhere else np.where(inside, prof[ci], np.nan)
    finite = np.isfinite(beyond)
    floor = np.min(np.where(finite, beyond, np.inf), axis=1)
    level = floor + FALL_LEVEL * (peak - floor)
    below = finite & (beyond <= level[:, None])
    fell = below.any(axis=1) & np.isfinite(floor) & (peak - floor > 1.0)
    f = np.argmax(below, axis=1)  # the first step at or below the level
    # the last local maximum before the fall (index 0, the crest, is one)
    j = np.arange(reach + 1)[None, :]
    ev = env[ci] if everywhere else np.where(inside, env[ci], np.nan)
    evm = np.where(np.isfinite(ev), ev, -np.inf)  # (a missing neighbour is no higher)
    is_max = finite & (j < f[:, None])
    is_max[:, 1:] &= ev[:, 1:] >= evm[:, :-1]
    is_max[:, :-1] &= ev[:, :-1] >= evm[:, 1:]
    is_max[:, 0] = True
    last = reach - np.argmax(is_max[:, ::-1], axis=1)
    kk = k + side * last
    # an edge on the crest itself (a single echo: an interface) is corrected for the pull
    # of the brighter tissue beside it; a band's outer echo has the band on one side,
    # whose own grey is not a step of the pulse's width (corrected, it overshoots)
    # (the crest's own sub-pixel offset and pull in the same calls: their last N rows)
    nk, kc = np.concatenate([n, n[:N]]), np.concatenate([kk, k[:N]])
    par, pull = _parabola(env, nk, kc), _step_pull(env, nk, kc, pulse_sigma)
    ref[cols] = rows[n[:N], k[:N]] + par[2 * N:] - pull[2 * N:]
    pos = rows[n, kk] + par[:2 * N] - np.where(last == 0, pull[:2 * N], 0.0)
    if step_gap is not None:
        # no echo at the band's end (a boundary tilted past its specular angle: a step of
        # the scattering only): the edge is where the step is — where the intensity falls
        # halfway from the band's level (the median envelope between its last echo and
        # the grey's fall: not the echo) to the tissue's beyond (the median from the fall
        # on). On the log-compressed grey the halfway level is the amplitudes' geometric
        # mean, reached farther out the more the step is blurred (a tilted band's, by the
        # beam's width × its slope)
        # (``thick``: a line known to be a band, whose edge on its crest — no echo of its
        # own between the crest and the fall — is the band's step too)
        m = np.flatnonzero(fell & (f > 0) & ((f - last > step_gap) | (thick & (last == 0))))
        if m.size:
            lm, fm, jm, em = last[m], f[m], j, ev[m]
            band = (jm >= lm[:, None]) & (jm < fm[:, None])
            tis = (jm >= fm[:, None]) & finite[m]
            lv_in, lv_out = _row_median(em, band), _row_median(em, tis)
            lv = np.sqrt(0.5 * (lv_in ** 2 + lv_out ** 2))  # halfway in intensity
            under = (jm > lm[:, None]) & (em <= lv[:, None]) & (jm <= fm[:, None])
            g = np.where(under.any(axis=1), np.argmax(under, axis=1), fm)
            nm = np.arange(m.size)
            a_ = em[nm, np.maximum(g - 1, 0)]
            b_ = em[nm, g]
            t = np.clip((a_ - lv) / np.where(a_ - b_ > 1e-9, a_ - b_, 1.0), 0.0, 1.0)
            t = np.where(np.isfinite(t), t, 0.0)
            cross = rows[n[m], k[m] + side[m] * np.maximum(g - 1, 0)] + side[m] * t
            use = np.isfinite(lv)
            pos[m[use]] = cross[use]
    bot[cols[fell[:N]]], top[cols[fell[N:]]] = pos[:N][fell[:N]], pos[N:][fell[N:]]
    n, k = n[:N], k[:N]  # (the columns' own again)
    # where the line is seen: its echo stands out of the tissue on both sides (the envelope
    # at the crest ECHO_RATIO × the median beyond the band), the longest such run of columns
    # (gaps of a few columns bridged); beyond it the track follows speckle
    if not trim:
        return ref, top, bot
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a column whose side is off the image
        if below_only:
            tissue = np.nanmean(env[:, mid + search + 1:], axis=1)
        else:  # (both sides' means in one call: as many samples each)
            lo_side, hi_side = np.nanmean(np.stack([env[:, :mid - search],
                                                    env[:, mid + search + 1:]]), axis=2)
            tissue = np.fmax(lo_side, hi_side)
    stands = np.zeros(W, bool)
    stands[cols] = env[n, k] >= ECHO_RATIO * tissue
    stands = _closing(stands, 2 * int(round(EDGE_LATERAL * 2)) + 1)
    a, b = _longest_run_where(stands)
    keep = np.zeros(W, bool)
    keep[a:b] = True
    for v in (ref, top, bot):
        v[~keep] = np.nan
    return ref, top, bot


ALONG_MARGIN = 8  # rows of the straightened strip beyond the band's profiles (the crest's
# departures from its smoothed course)


def _echo_edges_along(img: np.ndarray, S: np.ndarray, E: np.ndarray, crest: np.ndarray, box,
                      scale: float, reach: int, sig_ax: float, **kw
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_echo_edges`, where the line is steep on the image smoothed along its own course
    rather than along the rows. Smoothing along the rows (EDGE_LATERAL × more than across them)
    mixes, on a band tilted by m rows per column, rows m × that width apart: where that is more
    than the smoothing across the rows (m > 1 / EDGE_LATERAL) the band is widened, its upper
    edge read shallow and its lower one deep. There each column is shifted (sub-pixel) so that
    the line's smoothed course lies on one row, smoothed as :func:`edge_image` does, and its
    edges shifted back; elsewhere (``S``, ``E``: the image and envelope smoothed along the rows)
    as they were."""
    import cv2  # noqa: PLC0415

    r0, r1, c0, c1 = box
    H, W = img.shape
    flat = _echo_edges(S, E, crest, scale, reach, **kw)
    if kw.get("below_only"):
        # the skin: under the probe face, level with the frame's first row; its crest steps
        # between the face's echo and its own, no course to straighten it along
        return flat
    seen = np.flatnonzero(np.isfinite(crest))
    seen = seen[(seen >= c0) & (seen < c1)]
    if seen.size < 2:
        return flat
    cols = np.arange(c0, c1)
    # its course: the middle of its edges found along the rows (its crest may step between a
    # band's two echoes), carried on beyond its ends, its steps cut by a running median and
    # smoothed as the image is along the rows
    mid = np.where(np.isfinite(flat[1]) & np.isfinite(flat[2]), 0.5 * (flat[1] + flat[2]),
                   crest)[seen]
    width = EDGE_LATERAL * sig_ax
    course = ndi.median_filter(np.interp(cols, seen, mid), 2 * int(round(width)) + 1,
                               mode="nearest")
    course = ndi.gaussian_filter1d(course, width, mode="nearest")
    steep = np.zeros(W, bool)
    steep[c0:c1] = np.abs(np.gradient(course)) * EDGE_LATERAL > 1.0
    steep &= np.isfinite(crest)
    if not steep.any():
        return flat
    search = max(2, int(round(2.0 / scale)) + 1)  # as _band_profiles
    half = reach + search + ALONG_MARGIN
    base = course - half  # strip row i of column c is image row base[c] + i
    src = base[None, :] + np.arange(2 * half + 1, dtype=float)[:, None]
    mx = np.broadcast_to(np.arange(c1 - c0, dtype=np.float32)[None, :], src.shape)
    sub = np.ascontiguousarray(img[r0:r1, c0:c1], np.float32)
    G = cv2.remap(sub, np.ascontiguousarray(mx), np.ascontiguousarray(src - r0, np.float32),
                  cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    off = (src < r0 - 0.5) | (src > r1 - 0.5)
    Ss = _blur(G, sig_ax, EDGE_LATERAL * sig_ax)
    Es = _blur(np.exp(G * LOG_PER_GREY), sig_ax, EDGE_LATERAL * sig_ax)
    Ss[off], Es[off] = np.nan, np.nan
    S2 = np.full((2 * half + 1, W), np.nan, np.float32)
    E2 = np.full_like(S2, np.nan)
    S2[:, c0:c1], E2[:, c0:c1] = Ss, Es
    shift = np.full(W, np.nan)
    shift[c0:c1] = base
    # on the steep columns only, where the line is seen (as found along the rows)
    steep &= np.isfinite(flat[0])
    c2 = np.where(steep, np.clip(crest - shift, half - ALONG_MARGIN, half + ALONG_MARGIN),
                  np.nan)
    along = _echo_edges(S2, E2, c2, scale, reach, **{**kw, "trim": False})
    return tuple(np.where(steep, a + shift, f) for a, f in zip(along, flat, strict=True))


def _row_median(a: np.ndarray, where: np.ndarray) -> np.ndarray:
    """np.nanmedian of each row of ``a`` over its finite entries where ``where`` (NaN where
    none), by one sort (np.nanmedian's masked arrays cost a millisecond a call)."""
    v = np.sort(np.where(where & np.isfinite(a), a, np.inf), axis=1)
    n = np.isfinite(v).sum(axis=1)
    r = np.arange(v.shape[0])
    lo, hi = np.maximum(n - 1, 0) // 2, np.minimum(n // 2, v.shape[1] - 1)
    with np.errstate(invalid="ignore"):
        med = 0.5 * (v[r, lo] + v[r, hi])
    return np.where(n > 0, med, np.nan)

def _step_pull(env: np.ndarray, n: np.ndarray, k: np.ndarray, sigma: float | None
               ) -> np.ndarray:
    """How far an echo's maximum at ``k`` is pulled toward the brighter tissue beside it
    (rows; + toward larger indices): an echo (a pulse of width σ and height A over the
    tissues' mean) on a step of the tissues' levels D = after − before, blurred by the same
    pulse, peaks D·σ / (A·√(2π)) toward the brighter side. 0 where it cannot be judged."""
    if not sigma:
        return np.zeros(k.shape)
    d = max(2, int(round(3 * sigma)))
    last = env.shape[1] - 1
    before = env[n, np.minimum(np.maximum(k - d, 0), last)]  # (np.clip: 2× the cost)
    after = env[n, np.minimum(np.maximum(k + d, 0), last)]
    peak = env[n, k]
    amp = peak - 0.5 * (before + after)
    ok = np.isfinite(before) & np.isfinite(after) & (amp > 1e-9) & (k - d >= 0) & \
        (k + d <= last)
    pull = np.where(ok, (after - before) * sigma / (np.where(ok, amp, 1.0) *
                                                    math.sqrt(2 * math.pi)), 0.0)
    return np.minimum(np.maximum(pull, -sigma), sigma)


def _parabola(prof: np.ndarray, n: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Sub-pixel offset of the maximum at ``k`` of each row of ``prof``: the parabola
    through it and its neighbours (0 where they are missing or not a maximum)."""
    last = prof.shape[1] - 1
    c = prof[n, k]
    up = prof[n, np.maximum(k - 1, 0)]
    dn = prof[n, np.minimum(k + 1, last)]
    den = up - 2 * c + dn
    ok = np.isfinite(den) & (den < -1e-9) & (k > 0) & (k < last)
    return np.where(ok, np.minimum(np.maximum(0.5 * (up - dn) / np.where(ok, den, -1.0), -0.5),
                                   0.5), 0.0)


SMOOTH_REJECT = 3.0  # robust SDs: an edge this far from the line's smooth course is an outlier
SMOOTH_KNOT_PX = 24  # columns between the knots of the smooth course (a line's curvature)


def _smooth_along(y: np.ndarray) -> np.ndarray:
    """A boundary's rows along its columns as a smooth curve: a least-squares cubic spline
    (knots every SMOOTH_KNOT_PX columns), refitted twice without the columns farther than
    SMOOTH_REJECT robust SDs from it; NaN where the boundary was not seen (gaps of a few
    columns filled)."""
    from scipy.interpolate import LSQUnivariateSpline  # noqa: PLC0415

    x = np.flatnonzero(np.isfinite(y))
    out = np.full_like(y, np.nan)
    if x.size < 8:
        return y.copy()
    keep = np.ones(x.size, bool)
    lo, hi = x[0], x[-1]
    n_knots = int((hi - lo) // SMOOTH_KNOT_PX)
    fit = None
    for _ in range(2):
        xs, ys = x[keep], y[x[keep]]
        inner = np.linspace(lo, hi, n_knots + 2)[1:-1] if n_knots > 0 else []
        inner = [t for t in inner if xs[0] < t < xs[-1]]
        try:
            spl = LSQUnivariateSpline(xs, ys, inner, k=3 if xs.size > 12 else 1)
        except ValueError:
            break
        fit = spl
        r = y[x] - spl(x)
        sd = 1.4826 * _median(np.abs(r[keep] - _median(r[keep]))) + 1e-3
        new = np.abs(r) <= SMOOTH_REJECT * max(sd, 0.15)
        if new.sum() < 8 or (new == keep).all():
            keep = new if new.sum() >= 8 else keep
            break
        keep = new
    if fit is None:
        return y.copy()
    # where it is seen: its columns, gaps shorter than a knot spacing filled
    seen = np.zeros(y.size, bool)
    seen[x] = True
    gaps = np.diff(x)
    fill = (gaps > 1) & (gaps <= SMOOTH_KNOT_PX)
    # each such gap's columns [x, next x): +1 at its start, −1 at its end, summed along (a
    # Python loop over the columns took half of this function's time)
    opened = np.zeros(y.size + 1, np.intp)
    opened[x[:-1][fill]] += 1
    opened[x[1:][fill]] -= 1
    seen |= np.cumsum(opened[:-1]) > 0
    cols = np.flatnonzero(seen)
    out[cols] = fit(cols)
    return out


SURFACE_DEGREE = 3
SURFACE_MIN_ECHO = 0.3  # of the surface's columns: fewer with its echo seen, and it is
# followed as any line (_smooth_along)


def _smooth_surface(y: np.ndarray, echo: np.ndarray | None) -> np.ndarray:
    """A phantom surface's edge along its columns: where its specular echo is seen over
    enough of them (``echo``), a polynomial of SURFACE_DEGREE fitted there (by least squares,
    refitted twice without the columns farther than SMOOTH_REJECT robust SDs from it) and
    carried over the columns from its first to its last seen — a block's surface is a smooth
    arc, and where it tilts from the beam its echo fades into the speckle and its edges
    follow the speckle; else :func:`_smooth_along`."""
    x = np.flatnonzero(np.isfinite(y))
    if echo is None or x.size < 16:
        return _smooth_along(y)
    xe = x[echo[x]]
    if xe.size < max(16, SURFACE_MIN_ECHO * x.size):
        return _smooth_along(y)
    xm, xs = xe.mean(), max(float(np.ptp(xe)), 1.0)
    u = (xe - xm) / xs
    keep = np.ones(xe.size, bool)
    for _ in range(3):
        coef = np.polyfit(u[keep], y[xe[keep]], SURFACE_DEGREE)
        r = y[xe] - np.polyval(coef, u)
        sd = 1.4826 * _median(np.abs(r[keep] - _median(r[keep]))) + 1e-3
        new = np.abs(r) <= SMOOTH_REJECT * max(sd, 0.15)
        if new.sum() < 8 or (new == keep).all():
            break
        keep = new
    out = np.full_like(y, np.nan)
    cols = np.arange(x[0], x[-1] + 1)
    out[cols] = np.polyval(coef, (cols - xm) / xs)
    return out


BLOCK_CONTRAST = 0.5
BLOCK_INSIDE = (0.06, 0.2)
"""A phantom's inclusion is seen where the grey between its surfaces exceeds the gel's above it
by at least this fraction of its contrast where it is clearest (see _block_extent)."""


def _block_extent(S: np.ndarray, lines: list) -> list:
    """A phantom's block (its upper and lower surfaces: the superficial and deep lines) ends
    where its inside stops differing from the gel over it: its surfaces' lines are kept over
    the longest run of columns where the grey just under the upper surface (BLOCK_INSIDE of
    the block's thickness below its crest) is brighter than the gel above it by more than
    BLOCK_CONTRAST of that contrast where it is clearest. (Just under it: an end face
    leaning from the beam ends the middle of the block short of the corner.)"""
    kinds = [ln.kind for ln in lines]
    if "superficial aponeurosis" not in kinds or "deep aponeurosis" not in kinds:
        return lines
    sup = lines[kinds.index("superficial aponeurosis")]
    deep = lines[kinds.index("deep aponeurosis")]
    H, W = S.shape
    if not (np.isfinite(sup.crest).any() and np.isfinite(deep.crest).any()):
        return lines
    a, b = float(np.nanmedian(sup.crest)), float(np.nanmedian(deep.crest))
    gap = b - a
    # per column, under and over the upper surface where it is followed (a curved surface
    # leaves rows at fixed depths), at its median depth beyond
    top = np.where(np.isfinite(sup.crest), sup.crest, a)
    cols = np.arange(W)

    def band(lo, hi):
        offs = np.arange(int(math.floor(lo * gap)), int(math.ceil(hi * gap)) + 1)
        rows = np.rint(top[None, :] + offs[:, None]).astype(np.intp)
        v = S[np.clip(rows, 0, H - 1), cols[None, :]]
        return np.where((rows >= 0) & (rows < H), v, np.nan), offs.size

    (vi, ni), (va, na) = band(*BLOCK_INSIDE), band(-0.6, -0.1)
    if ni < 2 or na < 2:
        return lines
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a column off the image
        mi, ma = np.nanmedian(vi, axis=0), np.nanmedian(va, axis=0)
    ok = np.isfinite(mi) & np.isfinite(ma)
    if ok.sum() < 8:
        return lines
    contrast = np.where(ok, mi - ma, -np.inf)
    full = float(np.percentile(contrast[ok], 90))
    brighter = ok & (contrast > BLOCK_CONTRAST * full) & (full > 0)
    lo, hi = _longest_run_where(brighter)
    keep = np.zeros(W, bool)
    keep[lo:hi] = True
    out = []
    for ln in lines:
        if ln is sup or ln is deep:
            ln = Line(ln.kind, np.where(keep, ln.crest, np.nan), np.where(keep, ln.top, np.nan),
                      np.where(keep, ln.bottom, np.nan), ln.strength, ln.coverage)
        out.append(ln)
    return out


BLOCK_STEP_PULSES = 3.0
"""A phantom block's surface is kept at its echo's crest where that lies within this many pulse
σ of the step of the scattering (its echo, blurred); farther, the crest is a speckle peak of
the block beside it and the surface is the step (see _block_steps)."""
BLOCK_LEVELS = (0.1, 0.3)  # of the block's thickness inside it (the block's level) and …
BLOCK_GEL = (0.1, 0.6)  # … outside it (the gel's)
BLOCK_STEP_ECHO = 1.2
"""Where the surface was moved to its step, its faint echo is there if the brightest envelope
within BLOCK_STEP_PULSES of the steps is, on average over those columns, this many times the
brightest within as much of a point four times as far inside the block (the same statistic
on the block's own speckle)."""


def _block_steps(E: np.ndarray, lines: list, echo_seen: dict, reach: int,
                 pulse: float | None) -> list:
    """A phantom block's surfaces where their specular echo is not seen (tilted from the
    beam, or faint): the surface is the step of the scattering, where the intensity is halfway
    between the block's level and the gel's — not the brightest speckle near the surface's
    course, which can lie well inside the block's own scatter (at the sweep's end 1 – 1.5 mm
    inside it). Per column, within half of ``reach`` of the crest, the step that best
    separates the block's side from the gel's (the maximum of the summed envelope less the
    halfway level, from the block's side out); the levels the median envelopes inside the
    block near the surface (BLOCK_LEVELS of its thickness) and in the gel beyond it
    (BLOCK_GEL). The crest is kept where it lies within BLOCK_STEP_PULSES of the step. The
    step of a surface that still echoes faintly lies on its echo's outer flank (the echo is
    brighter than halfway): where the moved columns' brightest envelope near their steps stands
    out of the block's speckle beside them (BLOCK_STEP_ECHO), each is its echo's crest — the
    brightest row within BLOCK_STEP_PULSES of its step."""
    kinds = [ln.kind for ln in lines]
    if "superficial aponeurosis" not in kinds or "deep aponeurosis" not in kinds:
        return lines
    sup = lines[kinds.index("superficial aponeurosis")]
    deep = lines[kinds.index("deep aponeurosis")]
    both = np.isfinite(sup.crest) & np.isfinite(deep.crest)
    if both.sum() < 8:
        return lines
    H, W = E.shape
    cols = np.flatnonzero(both)
    a, b = sup.crest[cols], deep.crest[cols]
    gap = float(np.median(b - a))
    if gap < 8:
        return lines
    rr = np.arange(H)[:, None]
    Ec = E[:, cols]

    def level(lo, hi):  # the median envelope between rows lo and hi (per column) in the image
        m = (rr >= lo[None, :]) & (rr < hi[None, :]) & np.isfinite(Ec)
        return float(np.median(Ec[m])) if m.sum() >= 8 else None

    h = max(2, reach // 2)
    gate = BLOCK_STEP_PULSES * (pulse if pulse is not None else 1.0)
    (i0, i1), (g0, g1) = BLOCK_LEVELS, BLOCK_GEL
    out = []
    for ln in lines:
        if (ln is sup or ln is deep) and ln.kind in echo_seen:
            upper = ln is sup
            gel = level(a - g1 * gap, a - g0 * gap) if upper else level(b + g0 * gap,
                                                                       b + g1 * gap)
            block = level(a + i0 * gap, a + i1 * gap) if upper else level(b - i1 * gap,
                                                                         b - i0 * gap)
            if gel is not None and block is not None and block > 1.5 * gel:
                half = math.sqrt(0.5 * (block ** 2 + gel ** 2))  # halfway in intensity
                y = ln.crest.copy()
                w = int(math.ceil(gate))
                d = 1 if upper else -1
                cs = np.flatnonzero(np.isfinite(ln.crest) & ~echo_seen[ln.kind])
                r = np.rint(ln.crest[cs]).astype(np.intp)
                cs, r = cs[(r - h >= 0) & (r + h < H)], r[(r - h >= 0) & (r + h < H)]
                # per column the rows r − h … r + h, from the block's side out: below the upper
                # surface, above the lower
                offs = np.arange(h, -h - 1, -1) if upper else np.arange(-h, h + 1)
                rows = r[:, None] + offs[None, :]
                p = E[rows, cs[:, None]] - half
                ok = np.isfinite(p).all(axis=1)
                i = np.argmax(np.cumsum(np.where(np.isfinite(p), p, 0.0), axis=1), axis=1)
                ok &= i < offs.size - 1
                # the step lies between the last row on the block's side and the next
                step = r + offs[i] - d * 0.5
                ok &= np.abs(step - ln.crest[cs]) > gate
                cs, step = cs[ok], step[ok]
                y[cs] = step
                q = np.rint(step).astype(np.intp)
                fq = q + d * 4 * w
                inside = (q - w >= 0) & (q + w < H) & (fq - w >= 0) & (fq + w < H)
                if inside.sum() >= 8:
                    win = np.arange(-w, w + 1)[None, :]
                    cq, q, fq = cs[inside], q[inside], fq[inside]
                    near = E[q[:, None] + win, cq[:, None]]
                    far = E[fq[:, None] + win, cq[:, None]]
                    if np.mean(near.max(axis=1)) >= BLOCK_STEP_ECHO * np.mean(far.max(axis=1)):
                        y[cq] = q - w + np.argmax(near, axis=1)
                ln = Line(ln.kind, ln.crest, y, y.copy(), ln.strength, ln.coverage)
        out.append(ln)
    return out


BLOCK_FACE = "block end face"
BLOCK_FACE_BIN_MM = 1.0  # the end face is found on rows averaged over bins this deep …
BLOCK_FACE_REACH_MM = 5.0  # … within this of the corner, the levels taken 3 – 6 mm from it
BLOCK_FACE_MARGIN_MM = 0.5  # rows this close to a surface's echo are left out


def _block_end_face(img: np.ndarray, sup: Line, deep: Line, spacing) -> Line | None:
    """A phantom block's end face near the corner in view (the end of its upper surface): on
    rows averaged over BLOCK_FACE_BIN_MM between the surfaces, where the grey falls from the
    block's level to the gel's (halfway, to a fraction of a column), a straight line fitted
    to those columns per row (twice, without the rows farther than 3 robust SDs). Returned
    as a line of kind BLOCK_FACE whose crest is, per column, the row where the column leaves
    the block through the face, where that is above the lower surface (NaN elsewhere): the
    block's lower boundary there."""
    H, W = img.shape
    seen = np.flatnonzero(np.isfinite(sup.bottom))
    if seen.size < 8:
        return None
    left_end, right_end = seen[0] > 2, seen[-1] < W - 3
    if left_end == right_end:
        return None
    corner, toward = (int(seen[-1]), -1) if right_end else (int(seen[0]), +1)
    near = seen[-10:] if right_end else seen[:10]
    top = float(np.nanmedian(sup.bottom[near]))
    ax, lat = spacing
    inner = corner + toward * np.arange(int(round(3.0 / lat)), int(round(6.0 / lat)))
    inner = inner[(inner >= 0) & (inner < W)]
    dseen = inner[np.isfinite(deep.top[inner])] if inner.size else inner
    if dseen.size == 0:
        return None
    bottom = float(np.median(deep.top[dseen]))  # the lower surface 3 – 6 mm from the end
    margin = BLOCK_FACE_MARGIN_MM / ax
    b = max(2, int(round(BLOCK_FACE_BIN_MM / ax)))
    starts = np.arange(int(math.ceil(top + margin)), int(bottom - margin) - b + 1, b)
    if starts.size < 4:
        return None
    # on the echo's intensity (the display's log compression undone): a step of the mean
    # intensity blurred by the beam is halfway at the boundary (on the grey levels, their
    # log, it is halfway 1 σ of the beam toward the gel)
    k = LOG_PER_GREY
    g = np.exp(img.astype(np.float32) * np.float32(k) - np.float32(k * 255.0))
    lv = np.arange(int(round(1.5 / lat)), int(round(6.0 / lat)))
    inner = corner + toward * lv
    inner = inner[(inner >= 0) & (inner < W)]
    # the gel's level: beside the end at the same depth, or (the end near the frame's edge)
    # over the block, 1 – 3 mm above its upper surface
    g0, g1 = int(round(top - 3.0 / ax)), int(round(top - 1.0 / ax))
    gel_above = float(np.median(g[max(g0, 0):g1, inner])) if g1 > 0 and inner.size else None
    reach = int(round(BLOCK_FACE_REACH_MM / lat))
    profiles = [g[r:r + b].mean(axis=0) for r in starts]
    coef = None
    for _ in range(2):  # the levels beside the corner, then beside the face first found
        rows_c, cols_c, levels = [], [], []
        for r, p in zip(starts, profiles, strict=True):
            rc = r + (b - 1) / 2
            centre = corner if coef is None else int(round(np.polyval(coef, rc)))
            c_in, c_out = centre + toward * lv, centre - toward * lv
            c_in, c_out = c_in[(c_in >= 0) & (c_in < W)], c_out[(c_out >= 0) & (c_out < W)]
            if c_in.size < 4 or (c_out.size < 4 and gel_above is None):
                continue
            inside = float(np.median(p[c_in]))
            outside = float(np.median(p[c_out])) if c_out.size >= 4 else gel_above
            if inside < 2.0 * outside:
                continue
            # the step: where the sum of the grey above halfway, from inside outward, peaks
            walk = centre + toward * np.arange(reach, -reach - 1, -1)
            walk = walk[(walk >= 0) & (walk < W)]
            cum = np.cumsum(p[walk] - 0.5 * (inside + outside))
            i = int(np.argmax(cum))
            if i == 0 or i == walk.size - 1:
                continue
            cols_c.append(walk[i] - toward * 0.5)  # the step lies between two columns
            rows_c.append(rc)
            levels.append(0.5 * (inside + outside))
        if len(rows_c) < 4:
            return None
        rr, cc = np.array(rows_c), np.array(cols_c, float)
        keep = np.ones(rr.size, bool)
        for _ in range(2):
            coef = np.polyfit(rr[keep], cc[keep], 1)
            res = cc - np.polyval(coef, rr)
            sd = 1.4826 * float(np.median(np.abs(res[keep]))) + 0.1
            keep = np.abs(res) <= 3 * sd
            if keep.sum() < 4:
                return None
    beta, alpha = coef  # face column = alpha + beta · row
    crest = np.full(W, np.nan)
    if abs(beta) > 1e-6:
        cols = np.arange(W)
        r_face = (cols - alpha) / beta
        lower = np.where(np.isfinite(deep.top), deep.top, bottom)
        on = (r_face > sup.bottom) & (r_face < lower) & np.isfinite(sup.bottom)
        # … over the depths where its steps were found (not carried on beyond them)
        on &= (r_face >= rr[keep].min() - b) & (r_face <= rr[keep].max() + b)
        # … where the column below the face is the gel's, not the block's (the face as
        # found can lean more than the true one)
        half = float(np.median(levels))
        for c in np.flatnonzero(on):
            a_, b_ = int(math.ceil(r_face[c] + margin)), int(lower[c] - margin)
            if b_ - a_ >= 2 and float(g[a_:b_, max(c - 1, 0):c + 2].mean()) > half:
                on[c] = False
        crest[on] = r_face[on]
    none = np.full(W, np.nan)
    return Line(BLOCK_FACE, crest, crest.copy(), none, 0.0, float(np.isfinite(crest).mean()))


def _blur(a: np.ndarray, sigma_rows: float, sigma_cols: float) -> np.ndarray:
    """Gaussian smoothing (OpenCV's: the same kernel as scipy's to 3σ, several times faster;
    edges replicated)."""
    import cv2  # noqa: PLC0415

    return cv2.GaussianBlur(np.ascontiguousarray(a, np.float32), (0, 0), sigmaX=sigma_cols,
                            sigmaY=sigma_rows, borderType=cv2.BORDER_REPLICATE)


def _measure(img, box, classified, spacing, column, scan: bool = False,
             phantom: bool = False, edge_rule: dict | None = None,
             inner_edge: dict | None = None) -> Analysis:
    """Edges, thicknesses and echo intensity of the classified lines. ``scan``: one of the
    scanner's own frames, with its spacing (edges at the echoes, on the envelope); else
    edges by ``edge_rule`` (:func:`_edges`), the aponeuroses' inner edges by the
    ``inner_edge`` classifier where it finds one (:func:`learned_inner_edge`)."""
    H, W = img.shape
    r0, r1, c0, c1 = box
    scale = work_scale(box)
    sig_ax = max(1.0, 0.6 / scale)
    S = edge_image(img, box)
    lines = []
    reach = None
    pulse = None
    followed_top = None  # the deep aponeurosis's top edge before its trace
    if scan:
        reach = max(4, int(round(BAND_REACH_MM / spacing[0])))
        # echoes are placed on the envelope: the display's log compression undone
        E = np.full_like(img, np.nan)
        envelope = np.exp(img[r0:r1, c0:c1] * LOG_PER_GREY)  # (the bone's trace blurs it too)
        E[r0:r1, c0:c1] = _blur(envelope, sig_ax, EDGE_LATERAL * sig_ax)
    echo_seen: dict[str, np.ndarray] = {}
    for kind, c, _p in classified:
        rows = _full_rows(c, scale, box, W)
        if kind in ("line", "intermediate aponeurosis"):  # not measured: its crest only
            crest, top, bot = rows, np.full(W, np.nan), np.full(W, np.nan)
        elif reach is not None and kind == "bone":
            # the bone's cortex curves down its sides, steeper than a band followed along
            # the rows: traced column by column while its echo has a shadow under it, and
            # read on the image blurred as little across the columns as along them
            if pulse is None:
                pulse = math.hypot(speckle_grain_px(img[r0:r1, c0:c1]) / 2.355, sig_ax)
            Sb, Eb = (np.full_like(img, np.nan) for _ in range(2))
            Sb[r0:r1, c0:c1] = _blur(img[r0:r1, c0:c1], sig_ax, sig_ax)
            Eb[r0:r1, c0:c1] = _blur(envelope, sig_ax, sig_ax)
            traced = _trace_bone(Sb, rows, box, spacing)
            crest, top, bot = _echo_edges(Sb, Eb, traced, scale, reach, trim=True,
                                          pulse_sigma=pulse)
            top, bot = _smooth_arc(top, spacing), _smooth_arc(bot, spacing)
        elif reach is not None:
            # the scanner's frames: a boundary is where its specular echo is; a band's
            # edges are its outermost echoes, each followed smoothly along the line
            if pulse is None:
                pulse = math.hypot(speckle_grain_px(img[r0:r1, c0:c1]) / 2.355, sig_ax)
            if phantom:  # (a block's surfaces: fitted by polynomials below)
                crest, top, bot = _echo_edges(S, E, rows, scale, reach, trim=False,
                                              pulse_sigma=pulse, below_only=kind == "skin")
                if kind in ("superficial aponeurosis", "deep aponeurosis"):
                    # a block's surface is an interface (gel against the block): both its edges
                    # are its echo's crest, not a band's outer echoes — where its echo fades the
                    # band ran on into the block's own bright scatter (its inner edge 1 – 2 mm
                    # inside the block at the frame's far side)
                    top, bot = crest.copy(), crest.copy()
            elif kind == "deep aponeurosis":  # (traced on below, its edges read again)
                crest, top, bot = _echo_edges(S, E, rows, scale, reach, pulse_sigma=pulse,
                                              step_gap=STEP_GAP_PULSES * pulse)
            else:
                crest, top, bot = _echo_edges_along(img, S, E, rows, box, scale, reach, sig_ax,
                                                    pulse_sigma=pulse,
                                                    below_only=kind == "skin",
                                                    step_gap=STEP_GAP_PULSES * pulse)
            if kind == "deep aponeurosis" and not phantom and np.isfinite(crest).any():
                # where it bends (round a muscle's edge) it leaves the course it was
                # followed along: traced on from where its echo stands out (for the
                # outlines and the VI; the column the muscle is measured at stays the
                # centre of where it was found along that course)
                followed_top = _smooth_along(top)
                traced = _trace_echo(S, E, crest, box, reach, _multiples(lines, img.shape))
                traced = np.where(np.isfinite(traced), traced, crest)  # else as it was found
                crest, top, bot = _echo_edges_along(img, S, E, traced, box, scale, reach,
                                                    sig_ax, trim=True, pulse_sigma=pulse,
                                                    step_gap=STEP_GAP_PULSES * pulse,
                                                    thick=True)
            if not phantom:  # (a phantom's block is first cut to its extent)
                top, bot = _smooth_along(top), _smooth_along(bot)
            elif kind in ("superficial aponeurosis", "deep aponeurosis"):
                # where the surface's specular echo stands out of the speckle beside it
                echo_seen[kind] = np.isfinite(_echo_edges(S, E, rows, scale, reach, trim=True,
                                                          pulse_sigma=pulse)[0])
        else:
            crest, top, bot = _edges(S, rows, scale, edge_rule)
            if inner_edge is not None and kind in ("superficial aponeurosis",
                                                   "deep aponeurosis"):
                side = 1 if kind == "superficial aponeurosis" else -1
                e = learned_inner_edge(S, crest, scale, side, inner_edge)
                if side > 0:
                    bot = np.where(np.isfinite(e), e, bot)
                else:
                    top = np.where(np.isfinite(e), e, top)
        lines.append(Line(kind, crest, top, bot, float(c.features.get("strength", 0.0)),
                          float(c.features.get("coverage", 0.0))))
    face = None
    if phantom:
        lines = _block_extent(S, lines)
        raw = {ln.kind: ln for ln in lines}
        if "superficial aponeurosis" in raw and "deep aponeurosis" in raw:
            face = _block_end_face(img, raw["superficial aponeurosis"],
                                   raw["deep aponeurosis"], spacing)
        if reach is not None:  # (the end face is found from the surfaces' echoes)
            lines = _block_steps(E, lines, echo_seen, reach, pulse)
        cut = np.isfinite(face.crest) if face is not None else np.zeros(W, bool)
        # the lower surface ends where the end face meets it: beyond, it is not followed
        lines = [ln if ln.kind == "line" else
                 Line(ln.kind, ln.crest,
                      _smooth_surface(np.where(cut, np.nan, ln.top) if ln.kind ==
                                      "deep aponeurosis" else ln.top, echo_seen.get(ln.kind)),
                      _smooth_surface(np.where(cut, np.nan, ln.bottom) if ln.kind ==
                                      "deep aponeurosis" else ln.bottom,
                                      echo_seen.get(ln.kind)),
                      ln.strength, ln.coverage) for ln in lines]
    by_kind = {ln.kind: (ln, p) for ln, (_, _, p) in zip(lines, classified, strict=True)}
    if face is not None:
        lines.append(face)
    if scan and not phantom:
        lines += _rf_border_lines(img, by_kind, spacing)
    sup = by_kind.get("superficial aponeurosis")
    deep = by_kind.get("deep aponeurosis")
    col, cols = _columns(sup, deep, box, column, followed_top)
    muscle = _between("muscle", sup, deep, col, cols, spacing, "superficial aponeurosis",
                      "deep aponeurosis")
    skin = by_kind.get("skin")
    fat = _between("fat", skin, sup, col, cols, spacing, "skin line", "superficial "
                   "aponeurosis", upper_edge="bottom", lower_edge="top")
    echo = None
    if muscle.found:
        a = sup[0].bottom[cols]
        b = deep[0].top[cols]
        ok = np.isfinite(a) & np.isfinite(b) & (b > a + 1)
        if ok.any():
            rr = np.arange(H)[:, None]
            inside = (rr > a[ok][None, :]) & (rr < b[ok][None, :])
            echo = float(img[:, cols[ok]][inside].mean())
    return Analysis((H, W), box, tuple(lines), muscle, fat, echo, spacing,
                    rf_border_searched=scan and not phantom)


RF_BORDER = "rectus femoris border"


def _rf_border_lines(img, by_kind, spacing) -> list[Line]:
    """The scanner's thigh frames: the rectus femoris's own deep border(s) between the fascia
    and the deep aponeurosis (:func:`sarco_gui.analysis.rf_frame.rf_borders`), as lines of
    kind RF_BORDER (their crest only: the border's echo, row per column)."""
    from sarco_gui.analysis.rf_frame import MIN_Z, rf_borders  # noqa: PLC0415

    sup, deep = by_kind.get("superficial aponeurosis"), by_kind.get("deep aponeurosis")
    if sup is None or deep is None:
        return []
    W = img.shape[1]
    out = []
    for b in rf_borders(img, sup[0].bottom, deep[0].top, spacing):
        none = np.full(W, np.nan)
        # strength: its median ridge z relative to twice the threshold (1: that or more)
        out.append(Line(RF_BORDER, b.rows, none, none.copy(),
                        min(1.0, b.median_z / (2 * MIN_Z)), float(np.isfinite(b.rows).mean())))
    return out


def edge_image(img: np.ndarray, box) -> np.ndarray:
    """The image the edges are placed on: the region smoothed (σ 0.6 working px across the
    rows, EDGE_LATERAL times that along them), NaN outside it."""
    r0, r1, c0, c1 = box
    sig_ax = max(1.0, 0.6 / work_scale(box))
    S = np.full_like(img, np.nan)
    S[r0:r1, c0:c1] = _blur(img[r0:r1, c0:c1], sig_ax, EDGE_LATERAL * sig_ax)
    return S


BONE_SHADOW_MM = (1.5, 4.0)
"""The bone's trace: the shadow under its echo is judged over this far below it (the least
where the image ends sooner, the most elsewhere)."""
BONE_GAP = 2  # columns without a shadowed echo the trace steps over before it ends
BONE_SEARCH_ROWS = 4  # the echo is looked for this far above the trace's prediction …
BONE_SEARCH_SLOPE = 1.5  # … and this many times its slope (rows per column) below it (+4)


def _median(v: np.ndarray) -> float:
    """np.median of a short 1-D array, without its overhead (the same number): up to a
    thousand values sorted (cheaper than a partition there), more partitioned once at the
    middle (the lower middle of an even count is the largest value below it; a partition at
    two places costs several times one)."""
    n = v.size
    if n <= 1024:
        p = np.sort(v)
        return float(p[n // 2]) if n % 2 else float((p[n // 2 - 1] + p[n // 2]) / 2)
    p = np.partition(v, n // 2)
    if n % 2:
        return float(p[n // 2])
    return float((p[: n // 2].max() + p[n // 2]) / 2)


def _median_rows(a: np.ndarray) -> np.ndarray:
    """np.median(a, axis=1) of a 2-D array with short rows, by one sort of them (half the
    cost of np.median's partition there): the same numbers, NaN for a row with a NaN."""
    v = np.sort(a, axis=1)
    m = a.shape[1]
    med = v[:, m // 2] if m % 2 else (v[:, m // 2 - 1] + v[:, m // 2]) / 2
    return np.where(np.isnan(v[:, -1]), np.nan, med)


def _trace_bone(G: np.ndarray, rows: np.ndarray, box, spacing) -> np.ndarray:
    """The bone's crest (rows) per column: the longest run of columns where the line found
    (``rows``) is a bone's echo — it echoes (ECHO_RATIO × the tissue above it, on the
    envelope) and a shadow lies under it (SHADOW_RATIO × that tissue's grey) — extended
    outward on each side column by column, the brightest row near where the course so far
    predicts it while it still is one: down the bone's sides, which a line followed along the
    rows leaves. NaN where the bone is not seen."""
    r0, r1, c0, c1 = box
    ax = spacing[0]
    ratio = math.log(ECHO_RATIO) / LOG_PER_GREY
    near, far = (max(2, int(round(v / ax))) for v in BONE_SHADOW_MM)

    def echo(c: int, lo: int, hi: int) -> int | None:
        """The brightest row of column ``c`` in [lo, hi] if it is a bone's echo."""
        lo, hi = max(r0 + far + 3, lo), min(r1 - 1 - near - 3, hi)
        if hi < lo:
            return None
        k = lo + int(G[lo:hi + 1, c].argmax())
        above = _median(G[k - 3 - far: k - 2, c])
        reach = min(far, r1 - 1 - (k + 3))
        below = _median(G[k + 3: k + 4 + reach, c])
        return k if G[k, c] >= above + ratio and below < SHADOW_RATIO * above else None

    out = np.full(rows.shape, np.nan)
    cs = np.flatnonzero(np.isfinite(rows))
    cs = cs[(cs >= c0) & (cs < c1)]
    if cs.size:  # echo() on every column of the line found, at once
        y = np.rint(rows[cs]).astype(np.intp)
        lo, hi = np.maximum(r0 + far + 3, y - 3), np.minimum(r1 - 1 - near - 3, y + 3)
        w = np.arange(7)
        idx = lo[:, None] + w[None, :]
        val = np.where(idx <= hi[:, None], G[np.clip(idx, 0, G.shape[0] - 1), cs[:, None]],
                       -np.inf)
        k = lo + np.argmax(val, axis=1)
        a_idx = k[:, None] - 3 - far + np.arange(far + 1)[None, :]
        above = _median_rows(G[np.clip(a_idx, 0, G.shape[0] - 1), cs[:, None]])
        reach = np.minimum(far, r1 - 1 - (k + 3))
        b_off = np.arange(far + 1)[None, :]
        b_idx = k[:, None] + 3 + b_off
        below = _row_median(G[np.clip(b_idx, 0, G.shape[0] - 1), cs[:, None]],
                            b_off <= reach[:, None])
        good = (hi >= lo) & (G[k, cs] >= above + ratio) & (below < SHADOW_RATIO * above)
        out[cs[good]] = k[good]
    ok = np.isfinite(out)
    ok = _closing(np.pad(ok, BONE_GAP + 1), 2 * BONE_GAP + 1)[BONE_GAP + 1: -BONE_GAP - 1] | ok
    a, b = _longest_run_where(ok)
    keep = np.zeros(ok.shape, bool)
    keep[a:b] = True
    out[~keep] = np.nan
    seen = np.flatnonzero(np.isfinite(out))
    if seen.size < 4:
        return np.full(rows.shape, np.nan)
    for step, start in ((-1, int(seen[0])), (+1, int(seen[-1]))):
        back = [c for c in range(start, start - 6 * step, -step)
                if 0 <= c < out.size and np.isfinite(out[c])]
        slope = (float(out[start]) - float(out[back[-1]])) / max(abs(back[-1] - start), 1)
        _extend_trace(out, echo, start, step, slope, (c0, c1), BONE_GAP, (0.5, 0.5),
                lambda pred, sl: (int(math.floor(pred - BONE_SEARCH_ROWS)),
                                  int(math.ceil(pred + 4 + BONE_SEARCH_SLOPE * abs(sl)))))
    return out


def _extend_trace(out: np.ndarray, echo, start: int, step: int, slope: float,
                  cols: tuple[int, int], max_gap: int, mix: tuple[float, float],
                  window) -> None:
    """Extend a traced line (rows per column, ``out``) from column ``start`` in direction
    ``step``: at each column the echo (``echo(c, lo, hi)``: a row or None) is looked for in
    ``window(predicted row, slope)`` (``slope``: rows per step in that direction); found, it is
    taken and the slope updated (``mix``: the weights of the old slope and of the slope from
    the last echo found, over the gap); not found, the prediction runs on, up to ``max_gap``
    columns."""
    c0, c1 = cols
    found = float(out[start])  # the row of the last echo found; ``slope`` is rows per step
    c, miss = start + step, 0
    while c0 <= c < c1 and miss <= max_gap:
        pred = found + (miss + 1) * slope
        k = echo(c, *window(pred, slope))
        if k is not None:
            out[c] = k
            slope = mix[0] * slope + mix[1] * (k - found) / (miss + 1)  # over the gap
            found, miss = float(k), 0
        else:
            miss += 1
        c += step


TRACE_SEARCH_ROWS = 4  # a traced line's crest is looked for this far either side of its
# predicted row (and its slope's worth, rows per column, more)
TRACE_GAP = 8  # columns without its echo a trace steps over before it ends (as a line's extent)
TRACE_SEED = 9  # columns about its strongest echo a trace starts from


MULTIPLE_ROWS = 2  # rows either side of a shallower line's multiple a trace does not take


def _multiples(lines: list, shape) -> np.ndarray:
    """Where the probe face's multiple of the skin's and the fascia's echoes lies (the echo
    sent back again by the face: at twice their depth below it, the scanner's frames' first
    row): a (rows, columns) mask, MULTIPLE_ROWS either side of twice each of their edges'
    depth (interpolated across the columns where an edge is not seen)."""
    H, W = shape
    mask = np.zeros((H, W), bool)
    cols = np.arange(W)
    for ln in lines:
        if ln.kind not in ("skin", "superficial aponeurosis"):
            continue
        for e in (ln.top, ln.bottom):
            ok = np.isfinite(e)
            if ok.sum() < 2:
                continue
            r = 2.0 * (np.interp(cols, cols[ok], e[ok]) + 0.5) - 0.5  # depth (r + ½) doubled
            at = np.rint(r).astype(np.intp)
            for d in range(-MULTIPLE_ROWS, MULTIPLE_ROWS + 1):
                rr = at + d
                keep = (rr >= 0) & (rr < H)
                mask[rr[keep], cols[keep]] = True
    return mask


def _trace_echo(S: np.ndarray, E: np.ndarray, crest: np.ndarray, box, reach: int,
                avoid: np.ndarray | None = None) -> np.ndarray:
    """A band's crest (rows) traced column by column from where its echo is strongest along
    the course it was found on (``crest``; TRACE_SEED columns about there), out to both
    sides: the brightest row of ``S`` near where the trace so far predicts it (the row and
    slope it reached), while its echo stands out of the tissue on both sides (the envelope
    ``E`` there ECHO_RATIO × the mean beyond the band on each side, within ``reach`` rows) —
    gaps of TRACE_GAP columns stepped over; rows ``avoid`` marks (the multiples of shallower
    echoes, :func:`_multiples`) are taken only where no echo lies beside them. Where the
    band bends away from the course it was found on (round a muscle's edge), the echo that
    went on along that course is not taken for it."""
    r0, r1, c0, c1 = box
    out = crest.copy()
    seen = np.flatnonzero(np.isfinite(crest))
    if seen.size < 8:
        return out
    side = max(2, reach // 3)  # the band's half-width: the tissue is looked at beyond it

    # E's running sums down the columns (NaN as 0), in float64: np.nancumsum(E, axis=0)'s
    # numbers, added a row at a time (numpy accumulates along the first axis column by
    # column, several times slower)
    filled = np.where(np.isnan(E), 0.0, E)
    cum = np.zeros((E.shape[0] + 1, E.shape[1]))
    for i, row in enumerate(filled):
        np.add(cum[i], row, out=cum[i + 1])

    def mean(c: int, a: int, b: int) -> float:  # of E[a:b, c] (inside the image's rows)
        return float((cum[b, c] - cum[a, c]) / (b - a))

    def echo(c: int, lo: int, hi: int) -> int | None:
        lo, hi = max(r0 + reach, lo), min(r1 - 1 - reach, hi)
        if hi < lo:
            return None
        col = S[lo:hi + 1, c]
        tries = [col]
        near = avoid[lo:hi + 1, c] if avoid is not None else None
        if near is not None and near.any():  # first away from the multiples
            tries.insert(0, np.where(near, -np.inf, col))
        for v in tries:
            if not np.isfinite(v).any():
                continue
            k = lo + int(v.argmax())
            above = mean(c, k - reach, k - side)
            below = mean(c, k + side + 1, k + reach + 1)
            if E[k, c] >= ECHO_RATIO * max(above, below):
                return k
        return None

    # from where its echo is strongest (over TRACE_SEED columns), out to both sides
    at = np.where(np.isfinite(crest), np.rint(np.nan_to_num(crest)).astype(np.intp), 0)
    strength = np.where(np.isfinite(crest), E[np.clip(at, 0, E.shape[0] - 1),
                                              np.arange(crest.size)], 0.0)
    strength = ndi.uniform_filter1d(np.nan_to_num(strength), TRACE_SEED, mode="constant")
    best = int(seen[np.argmax(strength[seen])])
    out = np.full(crest.shape, np.nan)
    near = seen[np.abs(seen - best) <= TRACE_SEED // 2]
    out[near] = crest[near]
    for step in (-1, 1):
        start = int(near[0] if step < 0 else near[-1])
        # rows per column to the right; per step, its sign follows the direction
        slope = step * float(np.polyfit(near, crest[near], 1)[0]) if near.size >= 3 else 0.0
        _extend_trace(out, echo, start, step, slope, (c0, c1), TRACE_GAP, (0.7, 0.3),
                lambda pred, sl: (int(math.floor(pred - TRACE_SEARCH_ROWS - abs(sl))),
                                  int(math.ceil(pred + TRACE_SEARCH_ROWS + abs(sl)))))
    return out


def _smooth_arc(y: np.ndarray, spacing, sigma_mm: float = 0.5) -> np.ndarray:
    """A line's rows per column smoothed along its own length (a Gaussian of ``sigma_mm`` of
    arc on its columns' and rows' positions in mm), so that its steep parts are smoothed as
    much as its level ones; NaN where it is not seen. Each run of columns on its own."""
    out = np.full_like(y, np.nan)
    fin = np.isfinite(y)
    d = np.diff(np.concatenate([[0], fin.astype(np.int8), [0]]))
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
        x = np.arange(a, b) * spacing[1]
        z = y[a:b] * spacing[0]
        if b - a < 3:
            out[a:b] = y[a:b]
            continue
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(z)))])
        grid = np.arange(0.0, arc[-1] + 1e-9, 0.05)
        gx, gz = np.interp(grid, arc, x), np.interp(grid, arc, z)
        s = sigma_mm / 0.05
        gx = ndi.gaussian_filter1d(gx, s, mode="nearest")
        gz = ndi.gaussian_filter1d(gz, s, mode="nearest")
        order = np.argsort(gx, kind="stable")
        out[a:b] = np.interp(x, gx[order], gz[order]) / spacing[0]
    return out


def _columns(sup, deep, box, column, deep_top=None):
    """The column measured at and the columns its median is over: ``column`` (±2), or the
    central third of where both aponeuroses' inner edges are found (the deep one's as
    ``deep_top`` gives it, if given: where it was found before it was traced on)."""
    r0, r1, c0, c1 = box
    if column is not None:
        c = float(column)
        lo, hi = int(round(c)) - 2, int(round(c)) + 3
        return c, np.arange(max(lo, c0), min(hi, c1))
    if sup is None or deep is None:
        mid = (c0 + c1) / 2
        third = (c1 - c0) / 3
        return mid, np.arange(int(c0 + third), int(c1 - third))
    deep_top = deep[0].top if deep_top is None else deep_top
    both = np.flatnonzero(np.isfinite(sup[0].bottom) & np.isfinite(deep_top))
    if both.size == 0:
        return (c0 + c1) / 2, np.arange(0)
    lo, hi = both.min(), both.max()
    third = (hi - lo + 1) / 3
    cols = both[(both >= lo + third) & (both <= hi - third)]
    return float((lo + hi) / 2), cols


def _between(name, upper, lower, col, cols, spacing, upper_name, lower_name,
             upper_edge="bottom", lower_edge="top") -> LayerThickness:
    if upper is None or lower is None:
        missing = upper_name if upper is None else lower_name
        return LayerThickness(name, col, None, None, None, None, 0.0,
                              f"{missing} not found")
    if cols.size == 0:
        return LayerThickness(name, col, None, None, None, None, 0.0,
                              f"no column where both the {upper_name} and the {lower_name} "
                              "are seen")
    a = getattr(upper[0], upper_edge)[cols]
    b = getattr(lower[0], lower_edge)[cols]
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.mean() < 0.5:
        return LayerThickness(name, col, None, None, None, None, 0.0,
                              f"the {upper_name} or the {lower_name} has no clear edge at "
                              f"column {col:.0f}")
    ua, lb = float(np.median(a[ok])), float(np.median(b[ok]))
    t = float(np.median(b[ok] - a[ok]))
    if t <= 0:
        return LayerThickness(name, col, ua, lb, None, None, 0.0,
                              f"the {upper_name} and the {lower_name} touch at column "
                              f"{col:.0f}")
    mm = t * spacing[0] if spacing else None
    conf = float(np.sqrt(max(upper[1], 1e-6) * max(lower[1], 1e-6)) if upper[1] and lower[1]
                 else min(1.0, 0.5 * (upper[0].coverage + lower[0].coverage)))
    conf *= float(ok.mean())
    return LayerThickness(name, col, ua, lb, t, mm, round(min(max(conf, 0.0), 1.0), 3))


def _nothing(shape, region, spacing, column, reason) -> Analysis:
    col = float(column) if column is not None else (region[2] + region[3]) / 2
    none = LayerThickness("muscle", col, None, None, None, None, 0.0, reason)
    fat = LayerThickness("fat", col, None, None, None, None, 0.0, reason)
    return Analysis(tuple(shape), tuple(region), (), none, fat, None, spacing, (reason,))


@dataclass(frozen=True)
class SiteLine:
    """An automatic measurement at a site of the measurement tool: two points (x = column,
    y = row, pixels) as a clinician would place them, and how sure the algorithm is."""

    site: str  # one of sarco_gui.store.measurements.SITES
    p1_px: tuple[float, float]
    p2_px: tuple[float, float]
    confidence: float


THIGH_SITES = (("subcutaneous fat", "skin", "superficial aponeurosis"),
               ("rectus femoris", "superficial aponeurosis", "deep aponeurosis"),
               ("vastus intermedius", "deep aponeurosis", "bone"))
BEAN_CURD_SITES = (("bean curd 1 mm", 1.0), ("bean curd 3 mm", 3.0), ("bean curd 5 mm", 5.0))


def site_lines(analysis: Analysis, phantom: str | None = None) -> list[SiteLine]:
    """The measurement tool's sites found in ``analysis``, as a clinician would place them:
    a vertical segment from the upper line's inner (lower) edge to the lower line's inner
    (upper) edge.

    - Tissue (a thigh, or ``phantom`` None): the subcutaneous fat (skin line → superficial
      aponeurosis, the fascia over the muscle), the rectus femoris (superficial → its deep
      aponeurosis, the boundary with the vastus intermedius) and the vastus intermedius (that
      aponeurosis → the bone's surface), at the measured column.
    - ``"bean-curd"``: the block's thickness (its upper → lower surface, the superficial and
      deep lines) 1, 3 and 5 mm from the end of its upper surface inside the image (the
      paper's corner), toward the block; needs the spacing.

    Sites whose lines were not found are left out, never guessed.
    """
    out: list[SiteLine] = []
    col = analysis.muscle.column_px
    if phantom == "bean-curd":
        sup, deep = analysis.line("superficial aponeurosis"), analysis.line("deep aponeurosis")
        if sup is None or deep is None or analysis.spacing_mm is None:
            return out
        seen = np.flatnonzero(np.isfinite(sup.bottom))
        r0, r1, c0, c1 = analysis.region
        if seen.size == 0:
            return out
        # the corner is the end of the upper surface that lies inside the region
        left_end, right_end = seen[0] > c0 + 2, seen[-1] < c1 - 3
        if right_end == left_end:
            return out  # both ends inside (not the block) or neither (no corner in view)
        corner, toward = (seen[-1], -1) if right_end else (seen[0], +1)
        lateral = analysis.spacing_mm[1]
        conf = analysis.muscle.confidence
        face = analysis.line(BLOCK_FACE)
        for site, mm in BEAN_CURD_SITES:
            x = float(round(corner + toward * mm / lateral))  # on a column: the end face
            # (the block's lower boundary near its end) falls steeply across the columns
            a, b = sup.at(x, "bottom", 1), deep.at(x, "top", 1)
            if face is not None and a is not None and np.isfinite(face.crest[int(x)]):
                b = float(face.crest[int(x)]) if b is None else min(b, float(face.crest[int(x)]))
            if a is not None and b is not None and b > a:
                out.append(SiteLine(site, (float(x), a), (float(x), b), conf))
        return out
    for site, upper, lower in THIGH_SITES:
        u, lo = analysis.line(upper), analysis.line(lower)
        if u is None or lo is None:
            continue
        if site == "rectus femoris" and analysis.rf_border_searched:
            rf = _rf_site(analysis, u, lo)
            if rf is not None:
                out.append(rf)
            continue
        at = col
        if lower == "bone":  # over the bone: at its surface's shallowest point (its apex)
            # among the columns where the line above it is seen too
            seen = np.flatnonzero(np.isfinite(lo.top) & np.isfinite(u.bottom))
            if seen.size == 0:
                continue
            at = float(seen[np.argmin(lo.top[seen])])
        a, b = u.at(at, "bottom"), lo.at(at, "top")
        if a is None or b is None or b <= a:
            continue
        conf = analysis.fat.confidence if site == "subcutaneous fat" else \
            analysis.muscle.confidence
        out.append(SiteLine(site, (float(at), a), (float(at), b), conf))
    return out


RF_FOOT_COLUMNS = 6  # the deep line is seen this far either side of a border's foot
RF_MIN_COLUMNS = 5
RF_SMOOTH_COLUMNS = 9
RF_PLATEAU_MM = 0.3
"""The rectus femoris is measured where it lies on the deep aponeurosis over at least this
many columns."""


def _rf_site(analysis: Analysis, fascia: Line, deep: Line) -> SiteLine | None:
    """The rectus femoris site: where the rectus femoris lies on the deep aponeurosis, from
    the fascia's lower edge to the aponeurosis's upper edge, at its thickest column. It lies
    there beyond its borders' lower ends: right of a border that descends toward the higher
    columns, left of one that rises (:mod:`sarco_gui.analysis.rf_frame`). No border seen: no
    rectus femoris told from the vasti beside it ("not found"); two that do not enclose a
    part of the aponeurosis: none either."""
    W = analysis.shape[1]
    lo, hi = 0, W  # [lo, hi): the columns where it lies on the aponeurosis
    borders = [ln for ln in analysis.lines if ln.kind == RF_BORDER]
    if not borders:
        return None
    for b in borders:
        seen = np.flatnonzero(np.isfinite(b.crest))
        if seen.size < 2:
            return None
        descending = b.crest[seen[-1]] > b.crest[seen[0]]
        foot = int(seen[-1] if descending else seen[0])
        # (layers 1.3 also left it out where the border met the line more steeply than 45°,
        # to leave out a line followed on past where the aponeurosis dips under the lens —
        # which its trace now follows — but the border's path, one row down a step and at
        # most one column sideways, is never flatter than atan(axial / lateral spacing), 37°
        # on the twin's frames: borders that flatten onto a tilted aponeurosis were taken for
        # steep ones, 5 of the 6 missed frames of the twin's 61-frame sweep)
        around = np.arange(max(foot - RF_FOOT_COLUMNS, 0), min(foot + RF_FOOT_COLUMNS + 1, W))
        if np.isfinite(deep.top[around]).sum() < 4:
            return None
        if descending:
            lo = max(lo, foot + 1)
        else:
            hi = min(hi, foot)
    both = np.isfinite(fascia.bottom) & np.isfinite(deep.top)
    cols = np.arange(W)
    run = both & (cols >= lo) & (cols < hi)
    a, b = _longest_run_where(run)
    if b - a < RF_MIN_COLUMNS:
        return None
    # its thickest part: the middle of the columns where the thickness (smoothed over
    # RF_SMOOTH_COLUMNS) is within RF_PLATEAU_MM of its maximum (the maximum of the noisy
    # thickness itself would pick its noise; a parabola over the run is pulled by its shape)
    t = (deep.top - fascia.bottom)[a:b] * analysis.spacing_mm[0]
    n = min(RF_SMOOTH_COLUMNS, t.size)
    ts = np.convolve(np.pad(t, (n // 2, n - 1 - n // 2), mode="edge"), np.ones(n) / n,
                     mode="valid")
    top = np.flatnonzero(ts >= ts.max() - RF_PLATEAU_MM)
    k = a + int(round(0.5 * (top[0] + top[-1])))
    k = int(min(max(k, a + 2), b - 3))
    lo_c, hi_c = max(a, k - 2), min(b, k + 3)
    up, dn = fascia.bottom[lo_c:hi_c], deep.top[lo_c:hi_c]
    ua, lb = float(np.median(up)), float(np.median(dn))
    if lb <= ua:
        return None
    return SiteLine("rectus femoris", (float(k), ua), (float(k), lb),
                    analysis.muscle.confidence)
