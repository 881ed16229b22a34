"""Tracked-ultrasound export: a session's sweep as one sequence file for 3D Slicer and PLUS.

:func:`export_slicer` writes every frame of a session, stacked, with its timestamp and its two
transforms in PLUS's names and forms (docs/exports.md has the layout and how to load it):

``ImageToProbe``
    pixels → probe mm through the probe calibration the session was scanned with
    (:func:`sarco_gui.core.tracking.image_to_probe`, the frame's own pixel spacing): the image
    axes stay in pixels, as PLUS's ``Image`` frame is, so the spacing is *in* this transform
    and the files say 1 px in their spacing fields (a spacing there too would scale twice).
``ProbeToReference``
    probe → robot frame from the frame's θ, r, ψ (frames.csv: physical, calibrated) and the
    linear guide's z interpolated in telemetry.csv at the frame's time
    (:func:`sarco_gui.core.tracking.probe_to_reference`). A frame whose pose is missing or not
    finite, or with no telemetry near it, gets status ``INVALID`` and an identity matrix as
    the placeholder PLUS and Slicer write themselves: never a made-up pose.

Two containers, picked by the file name:

``.seq.nrrd``
    NRRD (written with pynrrd): 4 axes ``domain domain domain list`` (columns, rows, one
    slice, frames), the layout 3D Slicer's volume-sequence reader and PLUS/IGSIO's NRRD
    sequence reader both take; the PLUS fields are NRRD key/value pairs (``key:=value``).
``.seq.mha``
    the PLUS sequence metafile (MetaImage, ``NDims = 3``, ``Kinds = domain domain list``),
    which SlicerIGSIO's "Sequence Metafile" reader opens by drag and drop with its
    transforms. Its header is a dozen ``Key = Value`` text lines that PLUS and Slicer parse
    line by line, written here from the MetaImage documentation: no library writes the
    per-frame fields in the order PLUS needs (``ElementDataFile`` last, the pixels right after).

Both are raw (uncompressed): B-mode speckle hardly compresses (a session's PNGs are 90 % of the
raw size), and raw is the layout every reader handles. Header lines stay short (the C readers
read 1000 characters a line) and hold no ``#`` (the NRRD readers skip such lines).

The file is written to ``NAME.part`` beside it, flushed to the disk and renamed: a failure
(a full disk, Ctrl-C) leaves no file that looks complete.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sarco_gui import __version__
from sarco_gui.core.calibration import NOMINAL_IMAGE_TO_PROBE, Rigid
from sarco_gui.core.tracking import image_to_probe, probe_to_reference
from sarco_gui.errors import SarcoError, SessionFormatError
from sarco_gui.store.catalog import SessionData, open_session

__all__ = ["FORMATS", "IMAGE_ORIENTATION", "Z_EDGE_S", "Z_GAP_S", "ExportCancelled",
           "SlicerExport", "export_slicer", "output_format"]

# file name ending → container
FORMATS = {".seq.nrrd": "nrrd", ".nrrd": "nrrd", ".seq.mha": "mha", ".mha": "mha"}
# PLUS's orientation of our frames: columns toward the probe's +x (its "marked" side here),
# rows away from the face (docs/exports.md)
IMAGE_ORIENTATION = "MF"
# z from telemetry: a frame within Z_EDGE_S of the telemetry's ends, between two rows at most
# Z_GAP_S apart; otherwise its z is not known and its pose INVALID
Z_EDGE_S = 0.05
Z_GAP_S = 0.5
_MAX_LINE = 900  # the C readers take 1000 characters a line (fgets); keep well under it


class ExportCancelled(SarcoError):
    """The caller's ``cancelled()`` said stop; nothing was written."""


@dataclass
class SlicerExport:
    """What :func:`export_slicer` wrote."""

    out: Path
    format: str  # "nrrd" or "mha"
    session: Path
    session_id: str
    n_frames: int  # frames in the file
    n_valid: int  # of them, ProbeToReference OK
    invalid: list[dict]  # {"index", "t_s", "reason"}: ProbeToReference INVALID (in the file)
    skipped: list[dict]  # the same, for frames left out (tracked_only)
    columns: int
    rows: int
    spacings_mm: list[tuple[float, float]]  # the distinct (axial, lateral) mm per pixel
    calibration: dict  # {"source", "nominal", "description", "image_to_probe"}
    t_first_s: float
    t_last_s: float
    timestamp_zero: str
    bytes: int = 0
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"out": str(self.out), "format": self.format, "session": str(self.session),
                "session_id": self.session_id, "n_frames": self.n_frames,
                "image_size_px": [self.columns, self.rows],
                "transforms": {"ImageToProbe": {"ok": self.n_frames, "invalid": 0},
                               "ProbeToReference": {"ok": self.n_valid,
                                                    "invalid": len(self.invalid)}},
                "invalid_frames": self.invalid, "skipped_frames": self.skipped,
                "spacing_mm": [{"axial": a, "lateral": b} for a, b in self.spacings_mm],
                "calibration": self.calibration,
                "timestamps_s": [self.t_first_s, self.t_last_s],
                "timestamp_zero": self.timestamp_zero, "bytes": self.bytes,
                "warnings": self.warnings}


def output_format(out: str | Path) -> str:
    """``"nrrd"`` or ``"mha"`` for a file name; a :class:`SarcoError` for any other."""
    name = Path(out).name.lower()
    ending = next((e for e in sorted(FORMATS, key=len, reverse=True) if name.endswith(e)), None)
    if ending is not None and len(name) > len(ending):  # a name before the ending
        return FORMATS[ending]
    raise SarcoError(f"{out}: the file name must end in .seq.nrrd or .seq.mha (3D Slicer and "
                     "PLUS choose their reader by it)")


def _check_out(out: Path) -> str:
    fmt = output_format(out)
    if out.is_dir():
        raise SarcoError(f"{out}: is a folder; give a file name, such as {out / 'sweep.seq.nrrd'}")
    parent = out.parent
    if not parent.exists():
        raise SarcoError(f"{out}: no folder {parent} (create it first)")
    if not parent.is_dir():
        raise SarcoError(f"{out}: {parent} is a file, not a folder")
    return fmt


# --- what the session holds --------------------------------------------------------------
def _session(folder: Path) -> SessionData:
    s = open_session(folder)
    if s.n_frames == 0:
        why = next((p for p in s.problems if p.startswith("frames.csv")), None)
        raise SessionFormatError(f"{folder}: no frames to export" + (f" ({why})" if why else ""))
    for i in range(s.n_frames):
        path = s.frame_path(i)
        if not path.is_file():
            raise SessionFormatError(f"{path}: frame file is missing (frame {s.frames['index'][i]}"
                                     " of frames.csv)")
    return s


def _calibration(s: SessionData) -> tuple[Rigid, dict]:
    """The probe calibration the session was scanned with (session.json
    ``device_calibration``), or the nominal one, and what to say about it."""
    dc = s.meta.get("device_calibration")
    itp = None
    if isinstance(dc, dict) and isinstance(dc.get("parameters"), dict):
        itp = dc["parameters"].get("image_to_probe")
    source = dc.get("source") if isinstance(dc, dict) else None
    missing = (dc.get("missing") or []) if isinstance(dc, dict) else []
    if source == "file" and itp is not None and "image_to_probe" not in missing:
        try:
            rigid = Rigid(itp["rotation"], itp["translation_mm"])
        except (SarcoError, KeyError, TypeError, ValueError) as exc:
            raise SessionFormatError(f"{s.folder / 'session.json'}: device_calibration "
                                     f"image_to_probe is damaged ({exc})") from None
        entry = (dc.get("entries") or {}).get("image_to_probe") or {}
        proc, date = entry.get("procedure"), entry.get("date")
        sha = str(dc.get("sha256") or "")[:12]
        desc = (f"calibration file {dc.get('path') or '(path not recorded)'}"
                + (f" (sha256 {sha}...)" if sha else "")
                + (f", ImageToProbe from its {proc!s} calibration" if proc else "")
                + (f" of {date!s}" if date else ""))
        return rigid, {"source": "file", "nominal": False, "description": desc,
                       "image_to_probe": rigid.as_dict()}
    if source == "file":
        why = "the calibration file in force had no probe calibration"
    elif source == "nominal":
        why = "no calibration file was in force when it was scanned"
    else:
        why = "the session records no calibration"
    return NOMINAL_IMAGE_TO_PROBE, {
        "source": "nominal", "nominal": True,
        "description": f"nominal ImageToProbe, the probe's drawings ({why})",
        "image_to_probe": NOMINAL_IMAGE_TO_PROBE.as_dict()}


def _spacings(s: SessionData) -> np.ndarray:
    """(N, 2) (axial, lateral) mm per pixel of each frame: frames.csv's own columns, else the
    session's spacing (session.json, a frame's ground truth)."""
    a, b = s.frame_column("spacing_axial_mm"), s.frame_column("spacing_lateral_mm")
    own = np.isfinite(a) & np.isfinite(b) & (a > 0) & (b > 0)
    out = np.empty((s.n_frames, 2))
    for i, k in enumerate(s.frames["index"]):
        sp = (a[i], b[i]) if own[i] else s.spacing_mm
        if sp is None:
            raise SessionFormatError(f"{s.folder}: frame {k} has no pixel spacing (frames.csv "
                                     "spacing columns, session.json frame_spacing_mm)")
        out[i] = sp
    return out


def _z_at(s: SessionData, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The linear guide's z at each time ``t`` (telemetry.csv, interpolated) and whether it is
    known there (finite rows around it, see :data:`Z_EDGE_S`, :data:`Z_GAP_S`)."""
    tt = np.asarray(s.telemetry.get("t_s", np.empty(0)), dtype=float)
    zz = np.asarray(s.telemetry.get("z_mm", np.empty(0)), dtype=float)
    ok = np.isfinite(tt) & np.isfinite(zz)
    tt, zz = tt[ok], zz[ok]
    if tt.size == 0:
        return np.full(t.shape, np.nan), np.zeros(t.shape, dtype=bool)
    order = np.argsort(tt, kind="stable")
    tt, zz = tt[order], zz[order]
    z = np.interp(t, tt, zz)
    j = np.clip(np.searchsorted(tt, t), 1, max(tt.size - 1, 1))
    gap = tt[j] - tt[j - 1] if tt.size > 1 else np.zeros(t.shape)
    inside = (t >= tt[0] - Z_EDGE_S) & (t <= tt[-1] + Z_EDGE_S)
    near_end = (t <= tt[0]) | (t >= tt[-1])
    known = np.isfinite(t) & inside & (near_end | (gap <= Z_GAP_S))
    return z, known


def _timestamp_zero(s: SessionData) -> str:
    start = s.meta.get("started_t_s")
    at = f"; the session started at t = {start:g} s" if isinstance(start, int | float) else ""
    when = s.meta.get("started_at")
    at += f" ({when})" if at and when else ""
    if s.meta.get("simulated"):
        return ("seconds on the simulated device's clock, 0 = when the twin's clock started"
                + at)
    return "seconds on the scanning PC's monotonic clock (its zero is arbitrary)" + at


# --- the header --------------------------------------------------------------------------
def _ascii(text) -> str:
    """A header value: one ASCII line, no ``#`` (NRRD readers skip such lines)."""
    t = str(text).encode("ascii", "replace").decode("ascii")
    return " ".join(t.replace("#", "_").split())[:300]


def _matrix(T: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in np.asarray(T, dtype=float).reshape(16))


_IDENTITY = np.eye(4)


def _fields(s: SessionData, sel: np.ndarray, t: np.ndarray, itp: np.ndarray, ptr: np.ndarray,
            valid: np.ndarray, calib: dict, zero: str, spacing: np.ndarray,
            fmt: str) -> list[tuple[str, str]]:
    """The PLUS fields: the file's, then each frame's (``Seq_FrameNNNN_...``)."""
    g = [("UltrasoundImageOrientation", IMAGE_ORIENTATION),
         ("UltrasoundImageType", "BRIGHTNESS")]
    if fmt == "nrrd":  # what IGSIO's NRRD reader calls them
        g += [("ultrasound image orientation", IMAGE_ORIENTATION),
              ("ultrasound image type", "BRIGHTNESS")]
    uniq = np.unique(spacing[sel], axis=0)
    g += [("SarcoExporter", f"sarco_gui {__version__}"),
          ("SarcoSession", s.folder.name),
          ("SarcoSessionId", s.meta.get("session_id") or ""),
          ("SarcoTimestamp", zero),
          ("SarcoReference", "the robot frame (sarco_gui docs/frames.md): the arch centre, "
                             "y up, z along the linear guide, mm"),
          ("SarcoImageToProbe", calib["description"]),
          ("SarcoPixelSpacingMm", "; ".join(f"{float(b)!r} x {float(a)!r}" for a, b in uniq)
           + " (column x row, in ImageToProbe; the image axes are in pixels)")]
    out = [(k, _ascii(v)) for k, v in g]
    width = max(4, len(str(len(sel) - 1)))
    for n, i in enumerate(sel):
        p = f"Seq_Frame{n:0{width}d}_"
        out += [(p + "FrameNumber", str(int(s.frames["index"][i]))),
                (p + "Timestamp", repr(float(t[i]))),
                (p + "ImageStatus", "OK"),
                (p + "ImageToProbeTransform", _matrix(itp[i])),
                (p + "ImageToProbeTransformStatus", "OK"),
                (p + "ProbeToReferenceTransform", _matrix(ptr[i] if valid[i] else _IDENTITY)),
                (p + "ProbeToReferenceTransformStatus", "OK" if valid[i] else "INVALID")]
    return out


# --- the containers ----------------------------------------------------------------------
def _write_nrrd(fh, images: np.ndarray, fields: list[tuple[str, str]]) -> None:
    import nrrd  # noqa: PLC0415 - only for this export

    header: dict = {"space": "right-anterior-superior",
                    "space directions": np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0],
                                                  [np.nan] * 3]),
                    "kinds": ["domain", "domain", "domain", "list"],
                    "encoding": "raw", "space origin": np.zeros(3)}
    header.update(fields)
    n, rows, cols = images.shape
    nrrd.write(fh, images.reshape(n, 1, rows, cols), header, index_order="C")


def _write_mha(fh, images: np.ndarray, fields: list[tuple[str, str]]) -> None:
    n, rows, cols = images.shape
    head = [("ObjectType", "Image"), ("NDims", "3"), ("BinaryData", "True"),
            ("BinaryDataByteOrderMSB", "False"), ("CompressedData", "False"),
            ("TransformMatrix", "1 0 0 0 1 0 0 0 1"), ("Offset", "0 0 0"),
            ("CenterOfRotation", "0 0 0"), ("AnatomicalOrientation", "RAI"),
            ("ElementSpacing", "1 1 1"), ("DimSize", f"{cols} {rows} {n}"),
            ("Kinds", "domain domain list"), ("ElementType", "MET_UCHAR")]
    text = "".join(f"{k} = {v}\n" for k, v in head + fields) + "ElementDataFile = LOCAL\n"
    fh.write(text.encode("ascii"))
    fh.write(memoryview(np.ascontiguousarray(images)).cast("B"))


def _atomic(out: Path, write: Callable) -> int:
    """``write(fh)`` into ``out.part``, flushed to the disk, renamed to ``out``; the bytes."""
    tmp = out.with_name(out.name + ".part")
    try:
        try:
            with open(tmp, "wb") as fh:
                write(fh)
                fh.flush()
                os.fsync(fh.fileno())
                size = fh.tell()
            os.replace(tmp, out)
        except OSError as exc:
            raise SarcoError(f"cannot write {out}: {exc.strerror or exc}") from None
    except BaseException:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise
    try:  # the rename itself on the disk
        fd = os.open(out.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass
    return size


# --- the export --------------------------------------------------------------------------
def export_slicer(folder: str | Path, out: str | Path, *,
                  progress: Callable[[str, float], None] | None = None,
                  cancelled: Callable[[], bool] | None = None,
                  tracked_only: bool = False) -> SlicerExport:
    """Write the session ``folder`` as a tracked-ultrasound sequence file ``out``
    (``.seq.nrrd`` or ``.seq.mha``; see the module).

    ``progress(stage, fraction)`` is called as frames are read and when writing;
    ``cancelled()`` is asked between frames (True: stop, write nothing, raise
    :class:`ExportCancelled`). ``tracked_only`` leaves out the frames whose pose is INVALID
    (3D Slicer ignores TransformStatus: it would show them with the identity placeholder).

    Raises
    ------
    SessionFormatError
        Not a session, no frames, a frame file missing or damaged, frames of different sizes,
        no pixel spacing, a damaged calibration record.
    SarcoError
        A bad ``out`` (its ending, a missing folder), or the file could not be written (the
        OS error: permission, a full disk); no file is left then.
    """
    folder, out = Path(folder), Path(out)
    fmt = _check_out(out)
    s = _session(folder)
    cal, calib = _calibration(s)
    t = np.asarray(s.frames["t_s"], dtype=float)
    bad_t = np.flatnonzero(~np.isfinite(t))
    if bad_t.size:
        raise SessionFormatError(f"{folder / 'frames.csv'}: frame {s.frames['index'][bad_t[0]]} "
                                 "has no timestamp (t_s)")
    spacing = _spacings(s)
    th, r, psi = (np.asarray(s.frames[k], dtype=float) for k in ("theta_deg", "r_mm", "psi_deg"))
    z, z_known = _z_at(s, t)
    pose_ok = np.isfinite(th) & np.isfinite(r) & np.isfinite(psi)
    valid = pose_ok & z_known
    reasons = ["" if v else ("no pose (theta, r or psi missing or not finite)" if not p else
                             "no telemetry z near its time")
               for v, p in zip(valid, pose_ok, strict=True)]

    columns = None
    images: np.ndarray | None = None
    sel = np.flatnonzero(valid) if tracked_only else np.arange(s.n_frames)
    if sel.size == 0:
        raise SessionFormatError(f"{folder}: no frame has a pose to export (--tracked-only)")
    say = progress or (lambda stage, fraction: None)
    for n, i in enumerate(sel):
        if cancelled is not None and cancelled():
            raise ExportCancelled("export cancelled; nothing was written")
        img = s.frame_image(int(i))
        if images is None:
            images = np.empty((sel.size,) + img.shape, dtype=np.uint8)
            columns = img.shape[1]
        elif img.shape != images.shape[1:]:
            raise SessionFormatError(
                f"{s.frame_path(int(i))}: the frame is {img.shape[1]} x {img.shape[0]} px, the "
                f"first {images.shape[2]} x {images.shape[1]}: one sequence file holds frames of "
                "one size")
        images[n] = img
        if n % 16 == 0 or n == sel.size - 1:
            say(f"reading frame {n + 1}/{sel.size}", 0.9 * (n + 1) / sel.size)
    assert images is not None and columns is not None

    itp = np.empty((s.n_frames, 4, 4))
    for sp in np.unique(spacing, axis=0):
        itp[np.all(spacing == sp, axis=1)] = image_to_probe(cal, (sp[0], sp[1]), columns)
    ptr = np.tile(np.eye(4), (s.n_frames, 1, 1))
    if valid.any():
        ptr[valid] = probe_to_reference(th[valid], r[valid], psi[valid], z[valid])

    zero = _timestamp_zero(s)
    fields = _fields(s, sel, t, itp, ptr, valid, calib, zero, spacing, fmt)
    too_long = [k for k, v in fields if len(k) + len(v) + 3 > _MAX_LINE]
    if too_long:  # cannot happen with the values above; a reader would split the line
        raise SarcoError(f"internal: header field {too_long[0]} is too long for PLUS readers")
    warnings = [f"session: {p}" for p in s.problems]
    ms = np.round(t[sel] * 1000.0)
    dup = np.flatnonzero(np.diff(ms) <= 0)
    if dup.size:
        a, b = s.frames["index"][sel[dup[0]]], s.frames["index"][sel[dup[0] + 1]]
        warnings.append(f"{dup.size} frame(s) not later than the one before to the millisecond "
                        f"(first: frames {a} and {b}): 3D Slicer indexes frames by their "
                        "timestamp in ms and keeps one frame per value")
    invalid = [{"index": int(s.frames["index"][i]), "t_s": float(t[i]), "reason": reasons[i]}
               for i in np.flatnonzero(~valid)]
    if cancelled is not None and cancelled():
        raise ExportCancelled("export cancelled; nothing was written")
    say(f"writing {out.name}", 0.9)
    writer = _write_nrrd if fmt == "nrrd" else _write_mha
    size = _atomic(out, lambda fh: writer(fh, images, fields))
    say(f"written {out.name}", 1.0)
    return SlicerExport(
        out=out, format=fmt, session=folder, session_id=str(s.meta.get("session_id") or ""),
        n_frames=int(sel.size), n_valid=int(np.count_nonzero(valid[sel])),
        invalid=[] if tracked_only else invalid, skipped=invalid if tracked_only else [],
        columns=int(columns), rows=int(images.shape[1]),
        spacings_mm=[(float(a), float(b)) for a, b in np.unique(spacing[sel], axis=0)],
        calibration=calib, t_first_s=float(t[sel].min()), t_last_s=float(t[sel].max()),
        timestamp_zero=zero, bytes=size, warnings=warnings)
