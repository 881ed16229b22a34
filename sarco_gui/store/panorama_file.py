"""A session's panorama: built from its frames and poses, saved beside them, read back.

:func:`build_panorama` places every usable frame of the session by its pose and the
calibration the session recorded (``session.json`` ``device_calibration``: the image-to-probe
transform in force; the nominal one, said so, when the session has none) and compounds them
(:mod:`sarco_gui.analysis.panorama`). :func:`save_panorama` writes

- ``panorama.png``: 8-bit grey and alpha (alpha 0 where no frame covers the plane), row 0 at
  the top (robot +y), column 0 at the left (robot −x);
- ``panorama.json``: its geometry and provenance (docs/session-format.md, "Panorama"): the
  grid (``origin_mm`` — the centre of pixel (0, 0) in robot x, y — ``pixel_mm``, ``shape``),
  the sweep's ``z_mm``, the compounding rule, ``n_frames_used``, the frames left out by
  reason, the calibration it used, and the automatic outlines and areas when they were found
  (``outlines``: region → closed polygon of robot-frame (x, y) mm; ``areas_cm2``).

Both are written atomically (a ``.part`` file renamed), the JSON last: a panorama.json always
describes the panorama.png beside it. The panorama is derived data: :func:`build_panorama`
recomputes it from the frames whenever asked.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sarco_gui.analysis.panorama import (
    Compounder,
    Panorama,
    PlaneGrid,
    column_weights,
    plan_grid,
    usable_frames,
)
from sarco_gui.core.calibration import NOMINAL_IMAGE_TO_PROBE, Rigid
from sarco_gui.core.tracking import image_to_reference
from sarco_gui.errors import SarcoError, SessionFormatError
from sarco_gui.store.catalog import SessionData, open_session

__all__ = ["FORMAT", "JSON_NAME", "PNG_NAME", "PanoramaInfo", "SessionPoses", "build_panorama",
           "load_panorama", "make_panorama", "save_panorama", "session_poses",
           "session_subject"]

PNG_NAME = "panorama.png"
JSON_NAME = "panorama.json"
FORMAT = "sarco panorama 1"


@dataclass
class SessionPoses:
    """What places a session's frames: per frame (row of ``frames.csv``) its
    ``ImageToReference`` (N, 4, 4), whether it may be used and why not, and the calibration
    they came from."""

    transforms: np.ndarray
    usable: np.ndarray
    why: list[str]
    left_out: dict[str, int]
    z_mm: float
    calibration: dict
    spacing_mm: tuple[float, float]
    columns: int
    rows: int


@dataclass
class PanoramaInfo:
    """A panorama read back (:func:`load_panorama`) or just built: the image, its metadata."""

    panorama: Panorama
    meta: dict = field(default_factory=dict)

    @property
    def outlines(self) -> dict[str, np.ndarray]:
        return {str(k): np.asarray(v, dtype=float).reshape(-1, 2)
                for k, v in (self.meta.get("outlines") or {}).items()}


def _calibration(meta: dict) -> tuple[Rigid, dict]:
    rec = meta.get("device_calibration")
    params = rec.get("parameters") if isinstance(rec, dict) else None
    p = params.get("image_to_probe") if isinstance(params, dict) else None
    if p is None:
        return NOMINAL_IMAGE_TO_PROBE, {
            "source": "nominal", "image_to_probe": NOMINAL_IMAGE_TO_PROBE.as_dict(),
            "note": "the session recorded no calibration: frames placed by the nominal "
                    "image-to-probe transform"}
    try:
        rigid = Rigid(p["rotation"], p["translation_mm"])
    except (KeyError, TypeError, ValueError, SarcoError) as exc:
        raise SessionFormatError(f"session.json: device_calibration image_to_probe is damaged "
                                 f"({exc})") from None
    return rigid, {"source": rec.get("source", "file"), "sha256": rec.get("sha256"),
                   "image_to_probe": rigid.as_dict()}


def session_poses(data: SessionData) -> SessionPoses:
    """Every frame's placement (see :class:`SessionPoses`).

    Raises
    ------
    SessionFormatError
        The session has no frames, no pixel spacing, or a damaged calibration record.
    """
    fr = data.frames
    n = data.n_frames
    if n == 0:
        raise SessionFormatError(f"{data.folder}: the session has no frames")
    if data.spacing_mm is None:
        raise SessionFormatError(f"{data.folder}: the session has no frame pixel spacing "
                                 "(session.json frame_spacing_mm): frames cannot be placed")
    rigid, cal = _calibration(data.meta)
    tele = data.telemetry
    t = fr["t_s"]
    z = np.full(n, np.nan)
    tt, tz = tele.get("t_s"), tele.get("z_mm")
    if tt is not None and tz is not None and len(tt) > 1:
        good = np.isfinite(tt) & np.isfinite(tz)
        if good.sum() > 1:
            order = np.argsort(tt[good])
            z = np.interp(t, tt[good][order], tz[good][order], left=np.nan, right=np.nan)
    gap = data.frame_column("pose_gap_ms")
    ok, left, why = usable_frames(fr["theta_deg"], fr["r_mm"], fr["psi_deg"], fr["force_n"],
                                  gap, z)
    z_plane = float(np.nanmedian(z[ok])) if np.isfinite(z[ok]).any() else 0.0
    first = next((i for i in range(n) if ok[i]), None)
    if first is None:
        raise SessionFormatError(f"{data.folder}: no frame has a usable pose "
                                 f"({', '.join(f'{k}: {v}' for k, v in left.items())})")
    shape = data.frame_image(first).shape
    th = np.where(ok, fr["theta_deg"], 0.0)
    r = np.where(ok, fr["r_mm"], 0.0)
    ps = np.where(ok, fr["psi_deg"], 0.0)
    T = image_to_reference(rigid, data.spacing_mm, shape[1], th, r, ps, z_plane)
    return SessionPoses(T, ok, why, left, z_plane, cal, data.spacing_mm, shape[1], shape[0])


def build_panorama(folder: str | Path, *, pixel_mm: float | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   cancelled: Callable[[], bool] | None = None,
                   data: SessionData | None = None,
                   poses: SessionPoses | None = None) -> PanoramaInfo:
    """Compound the session's frames into a panorama (not saved: see :func:`save_panorama`).

    ``pixel_mm`` defaults to the finer of the frames' spacings. A frame that cannot be read
    (missing, damaged, another size) is left out and counted; ``cancelled()`` true stops and
    raises :class:`SarcoError` (nothing is written). ``data`` and ``poses``: the session read
    and its frames' placements, when the caller has them already.
    """
    data = open_session(folder) if data is None else data
    poses = session_poses(data) if poses is None else poses
    px = float(pixel_mm) if pixel_mm is not None else float(min(poses.spacing_mm))
    if not (px > 0 and math.isfinite(px)):
        raise SarcoError(f"pixel size must be a positive number of mm, got {pixel_mm!r}")
    use = np.flatnonzero(poses.usable)
    grid = plan_grid(poses.transforms[use], (poses.rows, poses.columns), px)
    comp = Compounder(grid, (poses.rows, poses.columns))
    left = dict(poses.left_out)
    used: list[int] = []
    for k, i in enumerate(use):
        if cancelled is not None and cancelled():
            raise SarcoError("panorama cancelled: nothing was written")
        reason = None
        try:
            img = data.frame_image(int(i))
            if not comp.add(img, poses.transforms[i]):
                reason = "outside the panorama"
        except SessionFormatError:
            reason = "frame file missing or damaged"
        except ValueError:
            reason = "frame of another size"
        if reason:
            left[reason] = left.get(reason, 0) + 1
        else:
            used.append(int(data.frames["index"][i]))
        if progress is not None:
            progress(k + 1, len(use))
    if not used:
        raise SessionFormatError(f"{data.folder}: no frame could be placed "
                                 f"({', '.join(f'{k}: {v}' for k, v in left.items())})")
    image, cover = comp.result()
    pano = Panorama(image, cover, grid, used, left)
    meta = {"format": FORMAT, **grid.as_dict(), "z_mm": round(poses.z_mm, 4),
            "axes": "columns +x, rows −y: the scan plane seen from the front (robot frame)",
            "compounding": pano.compounding, "n_frames": data.n_frames,
            "n_frames_used": pano.n_frames_used, "frames_left_out": left,
            "calibration": poses.calibration, "spacing_mm": list(poses.spacing_mm),
            "frame_size_px": [poses.columns, poses.rows],
            "session_id": data.meta.get("session_id"),
            "built_at": _dt.datetime.now().astimezone().isoformat(timespec="seconds")}
    return PanoramaInfo(pano, meta)


def _write_atomic(path: Path, write: Callable[[Path], None]) -> None:
    tmp = path.with_name(path.name + ".part")
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_panorama(folder: str | Path, info: PanoramaInfo) -> tuple[Path, Path]:
    """Write ``panorama.png`` then ``panorama.json`` into ``folder`` (see the module).

    Raises
    ------
    SarcoError
        A file could not be written (the message names it and the OS error); what was there
        before is left as it was.
    """
    d = Path(folder)
    _save_as(d / PNG_NAME, info)
    return d / PNG_NAME, d / JSON_NAME


def load_panorama(folder: str | Path) -> PanoramaInfo | None:
    """The panorama saved in ``folder``, or None if it has none.

    Raises
    ------
    SessionFormatError
        ``panorama.png`` or ``panorama.json`` is damaged or they disagree.
    """
    from PIL import Image, UnidentifiedImageError  # noqa: PLC0415

    d = Path(folder)
    png, js = d / PNG_NAME, d / JSON_NAME
    if not js.is_file() or not png.is_file():
        return None
    try:
        meta = json.loads(js.read_text(encoding="utf-8"))
        grid = PlaneGrid(tuple(float(v) for v in meta["origin_mm"]), float(meta["pixel_mm"]),
                         tuple(int(v) for v in meta["shape"]))
        if not (grid.pixel_mm > 0 and all(math.isfinite(v) for v in grid.origin_mm)):
            raise ValueError("bad grid")
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        raise SessionFormatError(f"{js}: damaged ({type(exc).__name__}: {exc})") from None
    try:
        with Image.open(png) as im:
            arr = np.array(im.convert("LA"))
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise SessionFormatError(f"{png}: cannot be read ({exc})") from None
    if arr.shape[:2] != grid.shape:
        raise SessionFormatError(f"{png}: {arr.shape[1]} × {arr.shape[0]} pixels, but "
                                 f"{JSON_NAME} says {grid.shape[1]} × {grid.shape[0]}")
    pano = Panorama(arr[..., 0].copy(), arr[..., 1] > 0, grid,
                    list(meta.get("frame_indices", [])), dict(meta.get("frames_left_out", {})),
                    str(meta.get("compounding", "")))
    return PanoramaInfo(pano, meta)


AUTO_FRAMES = 150
"""How many frames, evenly spread over the sweep, the automatic outlines analyse (every
frame's boundaries are where its pose puts them; 150 of a 590-frame sweep overlap each point
of the plane about 25 times, and take about 2 s)."""


def section_centre(data: SessionData, poses: SessionPoses) -> tuple[float, float]:
    """The centre the outlines' curves are drawn about: the fitted skin circle's (session.json
    ``fit.algebraic``), else the point the probe axes of the usable frames point at (least
    squares)."""
    fit = data.meta.get("fit")
    alg = fit.get("algebraic") if isinstance(fit, dict) else None
    try:
        c = (float(alg["cx"]), float(alg["cy"]))
        if all(math.isfinite(v) for v in c):
            return c
    except (TypeError, KeyError, ValueError):
        pass
    T = poses.transforms[poses.usable]
    # lines through each face centre along its image's columns: minimise the distances
    A, b = np.zeros((2, 2)), np.zeros(2)
    for M in T:
        d = M[:2, 1] / np.linalg.norm(M[:2, 1])
        P = np.eye(2) - np.outer(d, d)
        A += P
        b += P @ M[:2, 3]
    return tuple(float(v) for v in np.linalg.solve(A, b))  # type: ignore[return-value]


OUTLINE_COLUMNS = (1 / 6, 5 / 6)
"""The part of each frame's width the outlines take boundaries from: its central two thirds.
Near the ends of the array a curved boundary is followed worst (on the twin's bean-curd sweep
the block's inner edges are within 0.01 mm (median) of the truth over the central half of the
columns, 0.06 over the next sixths, and 0.6 – 1.2 mm off in the outer sixths), so the outer
sixths are not used, and the swept range an outline can span is where the central two thirds
of some frames passed."""


def outline_columns(columns: int) -> tuple[int, int]:
    """The first and last column of a frame the outlines use (:data:`OUTLINE_COLUMNS`)."""
    lo, hi = OUTLINE_COLUMNS
    return int(math.ceil(lo * (columns - 1))), int(math.floor(hi * (columns - 1)))


def frame_edge_points(T: np.ndarray, rows: int, columns: int) -> list[np.ndarray]:
    """The A-lines bounding the columns the outlines use (:func:`outline_columns`) as plane
    points, top row to bottom (for :func:`sarco_gui.analysis.csa.frame_edges`)."""
    from sarco_gui.core.tracking import pixels_to_plane  # noqa: PLC0415

    r = np.linspace(0.0, rows - 1.0, 25)
    return [pixels_to_plane(T, np.full(25, float(c)), r) for c in outline_columns(columns)]


RF_REGION = "rectus femoris"
"""The region whose lower boundary is its own border, found in the compounded panorama
between its two lines (:func:`sarco_gui.analysis.rf_border.rf_lower_curve`), not the lower
line itself; no outline when that border is not seen."""
VI_REGION = "vastus intermedius"
"""The region closed at its ends by its own side borders (the septa beside the bone), found
in the compounded panorama between its two lines (:func:`sarco_gui.analysis.rf_border.
vi_curves`); an end whose border is not seen keeps the radial closure at the bone's
last angle."""


def auto_outlines(data: SessionData, poses: SessionPoses, subject: str, *,
                  n_frames: int = AUTO_FRAMES,
                  progress: Callable[[int, int], None] | None = None,
                  cancelled: Callable[[], bool] | None = None,
                  panorama: Panorama | None = None) -> dict:
    """The automatic outlines of ``subject``'s regions (:data:`sarco_gui.analysis.csa.
    REGIONS`: "thigh" or "bean-curd"): {name: RegionOutline}, and the centre they were drawn
    about. Frames that cannot be read or analysed are skipped. The rectus femoris
    (:data:`RF_REGION`) needs the session's compounded ``panorama``: built here when not
    given."""
    from sarco_gui.analysis.csa import REGIONS, frame_edges, outline_regions  # noqa: PLC0415
    from sarco_gui.analysis.layers import ImageError, analyse  # noqa: PLC0415
    from sarco_gui.core.tracking import pixels_to_plane  # noqa: PLC0415

    regions = REGIONS.get(subject)
    if regions is None:
        return {"centre_mm": None, "outlines": {}}
    centre = section_centre(data, poses)
    use = np.flatnonzero(poses.usable)
    pick = use[np.unique(np.linspace(0, len(use) - 1, min(n_frames, len(use))).round()
                         .astype(int))]
    keys = sorted({f"{u} bottom" for _, u, _ in regions} | {f"{lo} top" for _, _, lo in regions})
    bounds: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    edges: list[np.ndarray] = []
    colw = column_weights(poses.columns) ** 2  # the frame's centre outweighs its edges
    c_lo, c_hi = outline_columns(poses.columns)
    for k, i in enumerate(pick):
        if cancelled is not None and cancelled():
            raise SarcoError("panorama cancelled: nothing was written")
        try:
            a = analyse(data.frame_image(int(i)), poses.spacing_mm, scan_subject=subject)
        except (SessionFormatError, ImageError):
            continue
        T = poses.transforms[i]
        edges.append(frame_edges(frame_edge_points(T, poses.rows, poses.columns), centre))
        for key in keys:
            kind, edge = key.rsplit(" ", 1)
            ln = a.line(kind)
            rows = None if ln is None else (ln.bottom if edge == "bottom" else ln.top)
            if rows is None or not np.isfinite(rows).any():
                bounds[key].append(np.empty((0, 2)))
                continue
            c = np.flatnonzero(np.isfinite(rows))
            c = c[(c >= c_lo) & (c <= c_hi)]
            bounds[key].append(np.c_[pixels_to_plane(T, c, rows[c]), colw[c]])
        if progress is not None:
            progress(k + 1, len(pick))
    if not edges:
        return {"centre_mm": list(centre), "outlines": {}}
    lo = min(float(e[:, 1].min()) for e in edges) - 1.0
    hi = max(float(e[:, 1].max()) for e in edges) + 1.0
    outs, curves = outline_regions(regions, bounds, edges, centre, (lo, hi))
    evidence: dict = {}
    vi_evidence: dict = {}
    for name, up, low in regions:
        if name not in (RF_REGION, VI_REGION) or name not in outs:
            continue
        if panorama is None:
            panorama = build_panorama(data.folder, data=data, poses=poses).panorama
        upper, lower = curves[f"{up} bottom"], curves[f"{low} top"]
        if name == RF_REGION:
            outs.pop(name)
            outline = _rf_outline(panorama, upper, lower, evidence)
            if outline is not None:
                outs[name] = outline
        else:
            outline = _vi_outline(panorama, upper, lower, vi_evidence)
            if outline is not None:  # else the radial closures' outline stays
                outs[name] = outline
    out = {"centre_mm": list(centre), "outlines": outs, "curves": curves,
           "n_frames_analysed": len(edges), "rf_border": evidence}
    if vi_evidence:
        out["vi_border"] = vi_evidence
    return out


def _rf_outline(panorama, upper, lower, evidence: dict):
    from sarco_gui.analysis.csa import region_outline  # noqa: PLC0415
    from sarco_gui.analysis.rf_border import rf_lower_curve  # noqa: PLC0415

    g = panorama.grid
    border = rf_lower_curve(panorama.image, panorama.coverage, g.origin_mm, g.pixel_mm,
                            upper, lower, details=evidence)
    return None if border is None else region_outline(RF_REGION, upper, border)


def _vi_outline(panorama, upper, lower, evidence: dict):
    from sarco_gui.analysis.csa import region_outline  # noqa: PLC0415
    from sarco_gui.analysis.rf_border import vi_curves  # noqa: PLC0415

    g = panorama.grid
    c = vi_curves(panorama.image, panorama.coverage, g.origin_mm, g.pixel_mm, upper, lower,
                  details=evidence)
    return None if c is None else region_outline(VI_REGION, *c)


OUTLINE_ALGORITHM = "csa 1.2"  # 1.1: the rectus femoris's own deep border (rf_border), on
# layers 1.2 (the bone down its sides, the deep aponeurosis where it bends: the vastus
# intermedius over the whole femur); 1.2: the vastus intermedius closed by its side borders
# (rf_border.vi_curves) where they are seen
"""The automatic outlines' version (:mod:`sarco_gui.analysis.csa` on the frames' boundaries
by :mod:`sarco_gui.analysis.layers`; the rectus femoris's own border by
:mod:`sarco_gui.analysis.rf_border` since 1.1, the vastus intermedius's side borders since
1.2); an outline proposed to a clinician carries
it."""


def _layers_algorithm() -> str:
    """The frame analysis the outlines were drawn on (``layers.ALGORITHM``)."""
    from sarco_gui.analysis.layers import ALGORITHM  # noqa: PLC0415

    return ALGORITHM


def session_subject(meta: dict) -> str:
    """What the session scanned, as the outlines know it: the twin's phantom, or a thigh."""
    from sarco_gui.store.catalog import simulated_phantom  # noqa: PLC0415

    return simulated_phantom(meta) or "thigh"


def make_panorama(folder: str | Path, *, out: str | Path | None = None,
                  pixel_mm: float | None = None, outlines: bool = True,
                  progress: Callable[[str, float], None] | None = None,
                  cancelled: Callable[[], bool] | None = None) -> tuple[PanoramaInfo, Path]:
    """Build the session's panorama and its automatic outlines, and save them: into the
    session folder (``panorama.png`` / ``panorama.json``), or as ``out`` (a .png; its JSON
    beside it, same name with .json). Returns the panorama and the PNG's path."""
    data = open_session(folder)

    def step(stage: str, lo: float, hi: float):
        if progress is None:
            return None
        return lambda d, t: progress(stage, lo + (hi - lo) * d / max(t, 1))

    split = 0.45 if outlines else 1.0
    poses = session_poses(data)
    info = build_panorama(folder, pixel_mm=pixel_mm, data=data, poses=poses,
                          cancelled=cancelled,
                          progress=step("compounding the frames", 0.0, split))
    info.meta["frame_indices"] = info.panorama.frame_indices
    if outlines:
        subject = session_subject(data.meta)
        auto = auto_outlines(data, poses, subject, cancelled=cancelled,
                             progress=step("outlining the layers", split, 1.0),
                             panorama=info.panorama)
        outs = auto["outlines"]
        info.meta.update({
            "outline_algorithm": OUTLINE_ALGORITHM, "layers_algorithm": _layers_algorithm(),
            "subject": subject,
            "outline_centre_mm": auto["centre_mm"],
            "n_frames_analysed": auto.get("n_frames_analysed", 0),
            "outlines": {k: v.as_dict()["polygon_mm"] for k, v in outs.items()},
            "outline_angles_deg": {k: v.as_dict()["angle_range_deg"] for k, v in outs.items()},
            "areas_cm2": {k: round(v.area_cm2, 4) for k, v in outs.items()}})
    if out is None:
        save_panorama(data.folder, info)
        return info, data.folder / PNG_NAME
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise SarcoError(f"{out}: the panorama is written as PNG: give a file name ending "
                         "in .png")
    if not out.parent.is_dir():
        raise SarcoError(f"{out.parent}: no such folder")
    _save_as(out, info)
    return info, out


def _save_as(png: Path, info: PanoramaInfo) -> None:
    from PIL import Image  # noqa: PLC0415

    p = info.panorama
    la = np.dstack([p.image, np.where(p.coverage, 255, 0).astype(np.uint8)])
    js = png.with_suffix(".json")
    try:
        _write_atomic(png, lambda t: Image.fromarray(la, "LA").save(t, format="PNG"))
        text = json.dumps(info.meta, indent=1, allow_nan=False)
        _write_atomic(js, lambda t: t.write_text(text + "\n", encoding="utf-8"))
    except OSError as exc:
        raise SarcoError(f"{png}: cannot write the panorama ({exc.strerror or exc})") from None
