"""A session folder as DICOM: the frames, the panorama and the thickness measurements.

:func:`export_session` writes, into a new (or empty) folder:

``ultrasound.dcm``
    an **Ultrasound Multi-frame Image** (1.2.840.10008.5.1.4.1.1.3.1): every frame of
    ``frames.csv`` in order, 8-bit MONOCHROME2, uncompressed (Explicit VR Little Endian);
    the pixel spacing in the **Sequence of Ultrasound Regions** (one region, the whole image,
    Physical Delta X/Y in cm, which PACS viewers read); the time between frames in the **Frame
    Time Vector** (the Frame Increment Pointer points at it); the acquisition start as Acquisition
    DateTime; the probe pose of every frame (θ, r, ψ, z, the radial force, ProbeToReference and
    the calibration's ImageToProbe) in a documented private block (docs/exports.md): the
    Ultrasound Multi-frame Image has no per-frame position attributes.
``panorama.dcm``
    when the session folder holds ``panorama.png`` (8-bit grey with alpha) and
    ``panorama.json`` (``pixel_mm``): a **Secondary Capture Image** (1.2.840.10008.5.1.4.1.1.7),
    with its Pixel Spacing; the area the alpha marks as not covered is black.
``measurements.dcm``
    when the measurement book (``measurements.jsonl``) holds measurements: a **Comprehensive SR**
    (1.2.840.10008.5.1.4.1.1.88.33) shaped after TID 1500 (Measurement Report): one measurement
    group per thickness (site, who measured it — a person, or the algorithm as a device — the
    length in mm, inferred from the two points on the frame it was measured on, referenced by
    frame number in ``ultrasound.dcm``).
``report.dcm``
    only when a report PDF is given (``report_pdf``): an **Encapsulated PDF**
    (1.2.840.10008.5.1.4.1.1.104.1). This module makes no PDF itself.
``export.json``
    written last: which files were written, with their SOP classes and instance UIDs. A folder
    without it is not a complete export.

Patient and study identifiers come from :func:`identity_from_session` (the session's subject
pseudonym, session id and start); the catalog will supply a :class:`StudyIdentity` with the
hospital's patient ID instead, through the ``identity`` argument. ``deidentify=True`` applies
:func:`deidentify` (PS3.15 Annex E, the Basic Application Level Confidentiality Profile with
the Clean Structured Content and Retain Safe Private options) to every file before it is
written.

Nothing half-written is left looking complete: every file is written as ``NAME.part``, flushed
to the disk, and renamed only when all of them are written; on any failure (a full disk, a
damaged frame) every file of this export is removed again, and a folder it created too.

pydicom and numpy only; no Qt, no engine.
"""

from __future__ import annotations

import datetime as _dt
import errno
import hashlib
import io
import json
import math
import os
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sarco_gui import __version__
from sarco_gui.core.calibration import NOMINAL_IMAGE_TO_PROBE, Rigid
from sarco_gui.core.tracking import image_to_probe, probe_to_reference
from sarco_gui.errors import SarcoError
from sarco_gui.store.durable import fsync_dir

__all__ = ["DicomExport", "DicomExportError", "ExportedFile", "MANIFEST", "PRIVATE_CREATOR",
           "PRIVATE_GROUP", "StudyIdentity", "deidentify", "export_session",
           "identity_from_session", "is_export_folder", "read_manifest"]

# --- SOP classes and names -------------------------------------------------------------------
US_MULTIFRAME = "1.2.840.10008.5.1.4.1.1.3.1"
SECONDARY_CAPTURE = "1.2.840.10008.5.1.4.1.1.7"
COMPREHENSIVE_SR = "1.2.840.10008.5.1.4.1.1.88.33"
ENCAPSULATED_PDF = "1.2.840.10008.5.1.4.1.1.104.1"
EXPLICIT_LE = "1.2.840.10008.1.2.1"

FILE_NAMES = {"ultrasound": "ultrasound.dcm", "panorama": "panorama.dcm",
              "measurements": "measurements.dcm", "report": "report.dcm"}
MANIFEST = "export.json"
MANIFEST_KIND = "sarco-dicom-export"

PRIVATE_GROUP = 0x0041
PRIVATE_CREATOR = "SARCO_GUI POSE 1"
"""The private block of ``ultrasound.dcm`` (docs/exports.md lists its elements)."""
# element offsets in the block (0041,10xx): name, VR
PRIVATE_ELEMENTS = {
    0x01: ("frame index (frames.csv index) of each frame", "OL"),
    0x02: ("acquisition time of each frame, host clock, s", "OD"),
    0x03: ("theta of each frame, deg", "OD"),
    0x04: ("r of each frame, mm", "OD"),
    0x05: ("psi of each frame, deg", "OD"),
    0x06: ("z of each frame, mm (telemetry at the frame's time)", "OD"),
    0x07: ("radial contact force of each frame, N", "OD"),
    0x08: ("ProbeToReference of each frame, 4x4 row-major, mm", "OD"),
    0x09: ("ImageToProbe, 4x4 row-major, pixel (column, row) to probe mm", "OD"),
    0x0A: ("where ImageToProbe comes from: FILE (the session's calibration) or NOMINAL", "CS"),
    0x0B: ("what this block is", "LO"),
}

_TIME_MAX_FRAMES_NOTE = "the Frame Time Vector holds at most 65534 characters"
_DUMMY_DATE, _DUMMY_TIME = "19000101", "000000"


class DicomExportError(SarcoError):
    """A session cannot be exported: what is wrong, and where, on one line."""


# --- identity ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class StudyIdentity:
    """Who and what a session is, as DICOM names it.

    ``patient_id`` is the hospital's ID when the catalog knows it; until then the subject's
    pseudonym. ``uid_seed`` makes the study's UID the same at every export of the session (a
    second send to a PACS lands in the same study).
    """

    patient_id: str
    patient_name: str
    study_id: str  # at most 16 characters (SH)
    accession_number: str
    study_description: str
    started: _dt.datetime | None  # wall clock of the session's start, with its zone
    operator: str
    uid_seed: str
    laterality: str | None = ""  # R, L; "" unknown (a thigh, side not recorded); None unpaired

    def __post_init__(self) -> None:
        if len(self.study_id) > 16:
            raise DicomExportError(f"study ID {self.study_id!r} is longer than 16 characters")
        if len(self.patient_id) > 64:
            raise DicomExportError(f"patient ID {self.patient_id!r} is longer than 64 "
                                   "characters")


def _parse_started(text) -> _dt.datetime | None:
    if not text:
        return None
    s = str(text)
    for fmt in ("%Y-%m-%dT%H:%M:%S%z", "%Y-%m-%dT%H:%M:%S.%f%z"):
        try:
            return _dt.datetime.strptime(s, fmt)
        except ValueError:
            pass
    try:
        return _dt.datetime.fromisoformat(s)
    except ValueError:
        return None


def identity_from_session(meta: dict, folder: Path | None = None) -> StudyIdentity:
    """The identifiers a session's ``session.json`` gives: the subject pseudonym as patient ID
    and name, the session id as study ID, ``started_at`` as the study's date and time.

    This is the one place the export takes identifiers from. The patient ID is the hospital's
    ID when the sessions folder's catalog links one to the pseudonym (``sarco catalog subject``,
    ``identities.jsonl``, kept apart from the session folders), else the pseudonym; the
    patient name is always the pseudonym. A de-identified export replaces both.
    """
    subject = str(meta.get("subject") or "").strip() or "anonymous"
    session_id = str(meta.get("session_id") or "").strip()
    where = f"{folder / 'session.json'}: " if folder is not None else ""
    if not session_id:
        raise DicomExportError(f"{where}no session_id: the study cannot be identified")
    phantom = meta.get("simulated", {}).get("phantom") if isinstance(
        meta.get("simulated"), dict) else None
    what = f" (simulated {phantom})" if phantom else ""
    # a thigh is paired (which one is not recorded: empty); a phantom block is not (absent)
    laterality = None if phantom and phantom != "thigh" else ""
    # "anonymous" (the scan's default) is no one in particular: as a patient ID it would put
    # every anonymous session under one patient in a PACS; each session is its own
    patient_id = subject if subject != "anonymous" else f"anonymous-{session_id}"
    if folder is not None and subject != "anonymous":  # the hospital's ID, from the catalog
        from sarco_gui.store.registry import hospital_id_of, root_of  # noqa: PLC0415

        patient_id = hospital_id_of(subject, root_of(folder)) or patient_id
    return StudyIdentity(patient_id=patient_id[:64], patient_name=subject,
                         study_id=session_id[:16], accession_number="",
                         study_description=f"Sarcopenia ultrasound scan{what}",
                         started=_parse_started(meta.get("started_at")),
                         operator=str(meta.get("operator") or ""), uid_seed=session_id,
                         laterality=laterality)


def _uid(*parts: str) -> str:
    """A UID derived from ``parts`` (the same parts give the same UID): 2.25 + a UUID from
    their hash, as PS3.5 B.2 allows."""
    h = hashlib.sha256("\x00".join(("sarco_gui",) + parts).encode()).digest()[:16]
    return f"2.25.{uuid.UUID(bytes=h).int}"


def _random_uid() -> str:
    return f"2.25.{uuid.uuid4().int}"


# --- results ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExportedFile:
    path: Path
    kind: str  # ultrasound, panorama, measurements, report
    sop_class_uid: str
    sop_instance_uid: str
    n_frames: int | None = None

    def as_dict(self) -> dict:
        return {"file": self.path.name, "kind": self.kind, "sop_class_uid": self.sop_class_uid,
                "sop_instance_uid": self.sop_instance_uid, "n_frames": self.n_frames}


@dataclass
class DicomExport:
    out_dir: Path
    files: list[ExportedFile]
    deidentified: bool
    study_instance_uid: str
    n_frames: int
    skipped_frames: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"out": str(self.out_dir), "deidentified": self.deidentified,
                "study_instance_uid": self.study_instance_uid, "n_frames": self.n_frames,
                "files": [f.as_dict() for f in self.files],
                "skipped_frames": self.skipped_frames, "notes": self.notes}


# --- pydicom helpers --------------------------------------------------------------------------
def _pydicom():
    import pydicom  # noqa: PLC0415 - a few hundred ms; only the export needs it

    return pydicom


def _code(value: str, scheme: str, meaning: str):
    ds = _pydicom().Dataset()
    ds.CodeValue, ds.CodingSchemeDesignator, ds.CodeMeaning = value, scheme, meaning
    return ds


def _da_tm(t: _dt.datetime | None) -> tuple[str, str]:
    if t is None:
        return "", ""
    return t.strftime("%Y%m%d"), t.strftime("%H%M%S.%f")[:13]


def _dt_str(t: _dt.datetime) -> str:
    s = t.strftime("%Y%m%d%H%M%S.%f")
    off = t.strftime("%z")
    return s + off


def _zone(t: _dt.datetime | None) -> str | None:
    if t is None or t.utcoffset() is None:
        return None
    return t.strftime("%z")


def _pn(name: str) -> str:
    """A free-text name as a DICOM person name: the whole text as the family name component
    when it has no ``^`` of its own (a pseudonym, an operator's login)."""
    name = str(name).strip()
    return name if not name or "^" in name else name + "^"


def _base_dataset(ident: StudyIdentity, *, sop_class: str, sop_uid: str, series_uid: str,
                  modality: str, series_number: int, series_description: str,
                  now: _dt.datetime):
    pydicom = _pydicom()
    from pydicom.dataset import FileMetaDataset  # noqa: PLC0415

    ds = pydicom.Dataset()
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = sop_class
    meta.MediaStorageSOPInstanceUID = sop_uid
    meta.TransferSyntaxUID = EXPLICIT_LE
    ds.file_meta = meta
    ds.SpecificCharacterSet = "ISO_IR 192"  # UTF-8: names and descriptions may need it
    ds.SOPClassUID, ds.SOPInstanceUID = sop_class, sop_uid
    d, t = _da_tm(now)
    ds.InstanceCreationDate, ds.InstanceCreationTime = d, t
    zone = _zone(ident.started)
    if zone:
        ds.TimezoneOffsetFromUTC = zone
    # Patient
    ds.PatientName = _pn(ident.patient_name)
    ds.PatientID = ident.patient_id
    ds.PatientBirthDate = ""
    ds.PatientSex = ""
    # General Study
    ds.StudyInstanceUID = _uid("study", ident.uid_seed)
    ds.StudyDate, ds.StudyTime = _da_tm(ident.started)
    ds.ReferringPhysicianName = ""
    ds.StudyID = ident.study_id
    ds.AccessionNumber = ident.accession_number
    ds.StudyDescription = ident.study_description
    # General Series
    ds.Modality = modality
    ds.SeriesInstanceUID = series_uid
    ds.SeriesNumber = series_number
    ds.SeriesDescription = series_description
    if modality not in ("SR", "DOC"):  # image series only
        if ident.laterality is not None:
            ds.Laterality = ident.laterality
        else:  # an unpaired body part (a phantom block): said, so Laterality is not required
            ds.ImageLaterality = "U"
        if ident.operator:
            ds.OperatorsName = _pn(ident.operator)
    # General Equipment
    ds.Manufacturer = "sarco_gui"
    ds.ManufacturerModelName = "sarco_gui robotic ultrasound scanner"
    ds.SoftwareVersions = __version__
    return ds


# --- the frames ------------------------------------------------------------------------------
def _read_png(path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError  # noqa: PLC0415

    try:
        with Image.open(path) as im:
            im.load()
            if im.mode != "L":
                raise DicomExportError(f"{path}: frame is not 8-bit greyscale (mode {im.mode})")
            return np.array(im, dtype=np.uint8)
    except FileNotFoundError:
        raise DicomExportError(f"{path}: frame file is missing") from None
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError) as exc:
        raise DicomExportError(f"{path}: frame cannot be read ({exc})") from None


def _read_frames(session, skip_damaged: bool, check: Callable[[], None],
                 progress: Callable[[str, float], None] | None = None):
    """(stack (N, H, W) uint8, row positions used, damaged-frame lines)."""
    images, rows, damaged = [], [], []
    shape = None
    for i in range(session.n_frames):
        check()
        if progress is not None:
            progress("reading the frames", 0.9 * i / session.n_frames)
        path = session.frame_path(i)
        try:
            img = _read_png(path)
            if shape is None:
                shape = img.shape
            elif img.shape != shape:
                raise DicomExportError(f"{path}: frame is {img.shape[1]} × {img.shape[0]} px, "
                                       f"the first frame {shape[1]} × {shape[0]}")
        except DicomExportError as exc:
            damaged.append(str(exc))
            continue
        images.append(img)
        rows.append(i)
    if damaged and not skip_damaged:
        more = f" (and {len(damaged) - 1} more)" if len(damaged) > 1 else ""
        raise DicomExportError(f"{len(damaged)} of {session.n_frames} frames are damaged; "
                               f"first: {damaged[0]}{more}; nothing was exported "
                               "(--skip-damaged-frames leaves them out)")
    if not images:
        raise DicomExportError(f"{session.folder}: no readable frame to export")
    return np.stack(images), rows, damaged


def _check_spacing(session) -> tuple[float, float]:
    sp = session.spacing_mm
    if sp is None:
        raise DicomExportError(f"{session.folder / 'session.json'}: the frames' pixel spacing "
                               "is unknown (no frame_spacing_mm): a DICOM image without it "
                               "cannot be measured")
    arr = np.stack([session.frame_column("spacing_axial_mm"),
                    session.frame_column("spacing_lateral_mm")], axis=1)
    arr = arr[np.isfinite(arr).all(axis=1)]
    if len(arr):
        if np.any(np.abs(arr - np.array(sp)) > 1e-4 * np.array(sp) + 1e-6):
            k = int(np.flatnonzero(np.any(np.abs(arr - np.array(sp)) > 1e-4 * np.array(sp)
                                          + 1e-6, axis=1))[0])
            raise DicomExportError(
                f"{session.folder / 'frames.csv'}: frame row {k + 1} has spacing "
                f"{arr[k, 0]:g} × {arr[k, 1]:g} mm, the session {sp[0]:g} × {sp[1]:g} mm: "
                "one ultrasound region cannot hold both")
    return sp


def _frame_time_vector(t_s: np.ndarray, where: Path) -> list[str]:
    dt = np.diff(t_s) * 1000.0
    if np.any(~np.isfinite(dt)) or np.any(dt < 0):
        raise DicomExportError(f"{where}: the frames' times (t_s) are not increasing")
    vals = ["0"] + [_ds(v) for v in dt]
    if sum(len(v) + 1 for v in vals) > 65534:
        raise DicomExportError(f"{len(vals)} frames are too many for one image: "
                               f"{_TIME_MAX_FRAMES_NOTE}")
    return vals


def _ds(v: float) -> str:
    s = f"{v:.3f}".rstrip("0").rstrip(".")
    return "0" if s in ("", "-0") else s


def _image_to_probe(meta: dict) -> tuple[Rigid, str]:
    params = (meta.get("device_calibration") or {}).get("parameters") or {}
    p = params.get("image_to_probe") if isinstance(params, dict) else None
    if isinstance(p, dict):
        try:
            return Rigid(p["rotation"], p["translation_mm"]), "FILE"
        except (KeyError, TypeError, ValueError):
            pass
    return NOMINAL_IMAGE_TO_PROBE, "NOMINAL"


def _z_at(session, t_s: np.ndarray) -> np.ndarray | None:
    tel = session.telemetry
    t, z = tel.get("t_s"), tel.get("z_mm")
    if t is None or z is None or len(t) < 1:
        return None
    ok = np.isfinite(t) & np.isfinite(z)
    if not ok.any():
        return None
    return np.interp(t_s, t[ok], z[ok])


def _ultrasound_dataset(session, ident: StudyIdentity, stack: np.ndarray, rows: list[int],
                        spacing: tuple[float, float], skipped: int, now: _dt.datetime):
    fr = session.frames
    sel = np.array(rows, dtype=int)
    t_s = fr["t_s"][sel]
    n, h, w = stack.shape
    digest = hashlib.sha256(stack.tobytes()).hexdigest()
    series_uid = _uid("series", ident.uid_seed, "ultrasound")
    sop_uid = _uid("image", ident.uid_seed, "ultrasound", digest)
    ds = _base_dataset(ident, sop_class=US_MULTIFRAME, sop_uid=sop_uid, series_uid=series_uid,
                       modality="US", series_number=1,
                       series_description="B-mode sweep", now=now)
    pydicom = _pydicom()
    # Frame of Reference: every frame's pose (the private block) is in one robot frame
    ds.FrameOfReferenceUID = _uid("frame-of-reference", ident.uid_seed)
    ds.PositionReferenceIndicator = ""
    # General Image, acquisition
    started = ident.started
    t0 = session.meta.get("started_t_s")
    acq = None
    if started is not None and isinstance(t0, int | float) and math.isfinite(t0):
        acq = started + _dt.timedelta(seconds=float(t_s[0]) - float(t0))
    ds.InstanceNumber = 1
    ds.PatientOrientation = ""
    if acq is not None:
        ds.ContentDate, ds.ContentTime = _da_tm(acq)
        ds.AcquisitionDateTime = _dt_str(acq)
    elif started is not None:
        ds.ContentDate, ds.ContentTime = _da_tm(started)
    ds.ImageType = ["ORIGINAL", "PRIMARY"]
    ds.BurnedInAnnotation = "NO"
    ds.LossyImageCompression = "00"
    if skipped:
        ds.ImageComments = (f"{skipped} damaged frames of {session.n_frames} were left out")
    # Image Pixel / US Image
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.Rows, ds.Columns = h, w
    ds.BitsAllocated, ds.BitsStored, ds.HighBit = 8, 8, 7
    ds.PixelRepresentation = 0
    ds.NumberOfFrames = n
    ds.FrameIncrementPointer = pydicom.tag.Tag("FrameTimeVector")
    ds.FrameTimeVector = _frame_time_vector(t_s, session.folder / "frames.csv")
    if n > 1:
        med = float(np.median(np.diff(t_s)))
        if med > 0:
            ds.RecommendedDisplayFrameRate = max(1, round(1.0 / med))
            ds.CineRate = ds.RecommendedDisplayFrameRate
    ds.PixelData = stack.tobytes()
    # US Region Calibration: the spacing, which viewers read from here
    region = pydicom.Dataset()
    region.RegionSpatialFormat = 1  # 2D
    region.RegionDataType = 1  # tissue
    region.RegionFlags = 0
    region.RegionLocationMinX0, region.RegionLocationMinY0 = 0, 0
    region.RegionLocationMaxX1, region.RegionLocationMaxY1 = w - 1, h - 1
    region.PhysicalUnitsXDirection = 3  # cm
    region.PhysicalUnitsYDirection = 3
    region.PhysicalDeltaX = float(spacing[1]) / 10.0  # lateral, cm per column
    region.PhysicalDeltaY = float(spacing[0]) / 10.0  # axial, cm per row
    # the probe face's centre: x = 0 at the array's middle, y = 0 at the face
    region.ReferencePixelX0, region.ReferencePixelY0 = int(round(w / 2.0)), 0
    region.ReferencePixelPhysicalValueX = 0.0
    region.ReferencePixelPhysicalValueY = 0.0
    ds.SequenceOfUltrasoundRegions = [region]
    # the pose of every frame, privately (the IOD has no per-frame position)
    theta, r, psi = fr["theta_deg"][sel], fr["r_mm"][sel], fr["psi_deg"][sel]
    force = fr["force_n"][sel]
    z = _z_at(session, t_s)
    cal, source = _image_to_probe(session.meta)
    if not (np.isfinite(theta).all() and np.isfinite(r).all() and np.isfinite(psi).all()):
        raise DicomExportError(f"{session.folder / 'frames.csv'}: a frame has no pose "
                               "(θ, r or ψ is not a number)")
    p2r = probe_to_reference(theta, r, psi, 0.0 if z is None else z).reshape(n, 16)
    i2p = image_to_probe(cal, spacing, w).reshape(16)
    block = ds.private_block(PRIVATE_GROUP, PRIVATE_CREATOR, create=True)
    f64 = np.dtype("<f8")
    block.add_new(0x0B, "LO", "sarco_gui probe pose per frame (docs/exports.md)")
    block.add_new(0x01, "OL", fr["index"][sel].astype("<u4").tobytes())
    block.add_new(0x02, "OD", t_s.astype(f64).tobytes())
    block.add_new(0x03, "OD", theta.astype(f64).tobytes())
    block.add_new(0x04, "OD", r.astype(f64).tobytes())
    block.add_new(0x05, "OD", psi.astype(f64).tobytes())
    if z is not None:
        block.add_new(0x06, "OD", z.astype(f64).tobytes())
    block.add_new(0x07, "OD", np.nan_to_num(force, nan=0.0).astype(f64).tobytes())
    block.add_new(0x08, "OD", p2r.astype(f64).tobytes())
    block.add_new(0x09, "OD", i2p.astype(f64).tobytes())
    block.add_new(0x0A, "CS", source)
    return ds


# --- the panorama -----------------------------------------------------------------------------
def _panorama_grid(folder: Path):
    """The panorama's grid (robot mm ↔ its pixels), or None when its JSON has none."""
    from sarco_gui.store.panorama_file import load_panorama  # noqa: PLC0415

    try:
        info = load_panorama(folder)
    except SarcoError:
        return None
    return None if info is None else info.panorama.grid


def _panorama(folder: Path) -> tuple[np.ndarray, tuple[float, float]] | None:
    png, js = folder / "panorama.png", folder / "panorama.json"
    if not png.exists() and not js.exists():
        return None
    if not png.is_file():
        raise DicomExportError(f"{png}: panorama.json is there but panorama.png is not")
    if not js.is_file():
        raise DicomExportError(f"{js}: panorama.png is there but panorama.json (its pixel "
                               "size) is not")
    try:
        info = json.loads(js.read_text(encoding="utf-8"))
        px = info["pixel_mm"]
        vals = [float(px)] * 2 if isinstance(px, int | float) else [float(v) for v in px]
        if len(vals) != 2 or not all(math.isfinite(v) and v > 0 for v in vals):
            raise ValueError(f"pixel_mm must be a positive number or [row, column], got {px!r}")
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        why = "no pixel_mm" if isinstance(exc, KeyError) else str(exc).splitlines()[0]
        raise DicomExportError(f"{js}: damaged ({why})") from None
    from PIL import Image, UnidentifiedImageError  # noqa: PLC0415

    try:
        with Image.open(png) as im:
            im.load()
            if im.mode == "LA":
                a = np.array(im, dtype=np.uint16)
                grey = ((a[..., 0] * a[..., 1] + 127) // 255).astype(np.uint8)
            elif im.mode == "L":
                grey = np.array(im, dtype=np.uint8)
            else:
                raise DicomExportError(f"{png}: the panorama is not 8-bit grey (with alpha); "
                                       f"mode {im.mode}")
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError) as exc:
        raise DicomExportError(f"{png}: panorama cannot be read ({exc})") from None
    return grey, (vals[0], vals[1])


def _panorama_dataset(ident: StudyIdentity, grey: np.ndarray, pixel_mm, now: _dt.datetime):
    h, w = grey.shape
    digest = hashlib.sha256(grey.tobytes()).hexdigest()
    ds = _base_dataset(ident, sop_class=SECONDARY_CAPTURE,
                       sop_uid=_uid("image", ident.uid_seed, "panorama", digest),
                       series_uid=_uid("series", ident.uid_seed, "panorama"), modality="US",
                       series_number=2, series_description="Panorama of the sweep", now=now)
    ds.ConversionType = "WSD"
    ds.InstanceNumber = 1
    ds.PatientOrientation = ""
    ds.ContentDate, ds.ContentTime = _da_tm(now)
    ds.DateOfSecondaryCapture, ds.TimeOfSecondaryCapture = _da_tm(now)
    ds.ImageType = ["DERIVED", "SECONDARY"]
    ds.DerivationDescription = "panorama composed from the sweep's B-mode frames"
    ds.BurnedInAnnotation = "NO"
    ds.PixelSpacing = [_ds_full(pixel_mm[0]), _ds_full(pixel_mm[1])]
    ds.PixelSpacingCalibrationType = "GEOMETRY"
    ds.PixelSpacingCalibrationDescription = "the frames' spacing, as the panorama was composed"
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.Rows, ds.Columns = h, w
    ds.BitsAllocated, ds.BitsStored, ds.HighBit = 8, 8, 7
    ds.PixelRepresentation = 0
    ds.PixelData = grey.tobytes()
    return ds


def _ds_full(v: float) -> str:
    s = f"{float(v):.10g}"
    return s if len(s) <= 16 else f"{float(v):.8g}"


# --- the measurements: a Comprehensive SR after TID 1500 --------------------------------------
SITE_CODES = {
    "bean curd 1 mm": ("BEANCURD1", "bean curd, 1 mm from the corner"),
    "bean curd 3 mm": ("BEANCURD3", "bean curd, 3 mm from the corner"),
    "bean curd 5 mm": ("BEANCURD5", "bean curd, 5 mm from the corner"),
    "subcutaneous fat": ("SUBCUTFAT", "subcutaneous fat"),
    "rectus femoris": ("RECTFEM", "rectus femoris"),
    "vastus intermedius": ("VASTINT", "vastus intermedius"),
    "custom": ("CUSTOM", "custom site"),
    "bean curd": ("BEANCURD", "bean-curd block"),  # a CSA region (the block's cross-section)
}
LOCAL_SCHEME = "99SARCO"
"""The sites are coded in a local coding scheme (PS3.16 8.2: a designator starting "99");
docs/exports.md lists the codes."""


def _item(rel: str | None, vtype: str, name=None, **values):
    ds = _pydicom().Dataset()
    if rel is not None:
        ds.RelationshipType = rel
    ds.ValueType = vtype
    if name is not None:
        ds.ConceptNameCodeSequence = [_code(*name)]
    for k, v in values.items():
        setattr(ds, k, v)
    return ds


def _observer(operator: str) -> list:
    """TID 1002's observer context of one measurement: the algorithm as a device, a person by
    name."""
    from sarco_gui.store.measurements import is_automatic  # noqa: PLC0415

    if is_automatic(operator):
        return [
            _item("HAS OBS CONTEXT", "CODE", ("121005", "DCM", "Observer Type"),
                  ConceptCodeSequence=[_code("121007", "DCM", "Device")]),
            _item("HAS OBS CONTEXT", "UIDREF", ("121012", "DCM", "Device Observer UID"),
                  UID=_uid("device", operator)),
            _item("HAS OBS CONTEXT", "TEXT", ("121013", "DCM", "Device Observer Name"),
                  TextValue=operator[:64]),
        ]
    return [
        _item("HAS OBS CONTEXT", "CODE", ("121005", "DCM", "Observer Type"),
              ConceptCodeSequence=[_code("121006", "DCM", "Person")]),
        _item("HAS OBS CONTEXT", "PNAME", ("121008", "DCM", "Person Observer Name"),
              PersonName=_pn(operator)),
    ]


def _group_context(tracking: str, rid: str, kind: str, operator: str, site: str,
                   label: str) -> list:
    """What TID 1501 says of one measurement group before its value: the tracking identifier
    and UID (``rid``, a uuid4 hex, as is; else a UID derived from ``kind`` and it), who
    measured (:func:`_observer`) and the finding site in the local scheme."""
    code, meaning = SITE_CODES.get(site, SITE_CODES["custom"])
    if site == "custom" and label:
        meaning = f"custom: {label}"[:64]
    return [
        _item("HAS OBS CONTEXT", "TEXT", ("112039", "DCM", "Tracking Identifier"),
              TextValue=tracking[:64]),
        _item("HAS OBS CONTEXT", "UIDREF", ("112040", "DCM", "Tracking Unique Identifier"),
              UID=f"2.25.{int(rid, 16)}" if _is_hex32(rid) else _uid(kind, rid)),
        *_observer(operator),
        _item("HAS CONCEPT MOD", "CODE", ("363698007", "SCT", "Finding Site"),
              ConceptCodeSequence=[_code(code, LOCAL_SCHEME, meaning)]),
    ]


def _measured(value: float, unit: str, unit_meaning: str):
    """A NUM's measured value (both the decimal string and the float), in a UCUM unit."""
    mv = _pydicom().Dataset()
    mv.NumericValue = _ds_full(round(value, 4))
    mv.FloatingPointValue = float(value)
    mv.MeasurementUnitsCodeSequence = [_code(unit, "UCUM", unit_meaning)]
    return mv


def _outline_groups(outlines, pano_ref, grid) -> list:
    """One measurement group per cross-sectional area outline: its region, who drew it, the
    area in cm² and, when the panorama is exported too, the polygon on it (DICOM image
    coordinates of the Secondary Capture, closed: the first point repeated)."""
    pydicom = _pydicom()
    groups, counts = [], {}
    for o in outlines:
        counts[o.region] = counts.get(o.region, 0) + 1
        g = _item("CONTAINS", "CONTAINER", ("125007", "DCM", "Measurement Group"),
                  ContinuityOfContent="SEPARATE")
        content = _group_context(f"{o.region} area {counts[o.region]}", o.id, "outline",
                                 o.operator, o.region, o.label)
        num = _item("CONTAINS", "NUM", ("42798000", "SCT", "Area"))
        num.MeasuredValueSequence = [_measured(o.area_cm2, "cm2", "square centimeter")]
        if pano_ref is not None and grid is not None:
            # DICOM's image coordinates: (0, 0) the top left corner of the image, so the
            # centre of the grid's pixel (c, r) is at (c + ½, r + ½)
            cr = grid.to_pixels(np.asarray(o.polygon_mm, dtype=float)) + 0.5
            cr = np.vstack([cr, cr[:1]])
            scoord = _item("INFERRED FROM", "SCOORD", ("121112", "DCM",
                                                       "Source of Measurement"),
                           GraphicType="POLYLINE",  # closed: SCOORD's polygon
                           GraphicData=[float(v) for v in cr.reshape(-1)])
            img = _item("SELECTED FROM", "IMAGE")
            ref = pydicom.Dataset()
            ref.ReferencedSOPClassUID, ref.ReferencedSOPInstanceUID = pano_ref
            img.ReferencedSOPSequence = [ref]
            scoord.ContentSequence = [img]
            num.ContentSequence = [scoord]
        content.append(num)
        g.ContentSequence = content
        groups.append(g)
    return groups


def _measurement_groups(ms, frame_numbers: dict[int, int], us_ref, ident: StudyIdentity):
    pydicom = _pydicom()
    groups, left_out = [], []
    counts: dict[str, int] = {}
    for m in ms:
        frame = frame_numbers.get(int(m.frame_index))
        if frame is None:
            left_out.append(m)
            continue
        counts[m.site] = counts.get(m.site, 0) + 1
        g = _item("CONTAINS", "CONTAINER", ("125007", "DCM", "Measurement Group"),
                  ContinuityOfContent="SEPARATE")
        content = _group_context(f"{m.site} {counts[m.site]}", m.id, "measurement", m.operator,
                                 m.site, m.label)
        num = _item("CONTAINS", "NUM", ("410668003", "SCT", "Length"))
        num.MeasuredValueSequence = [_measured(m.thickness_mm, "mm", "millimeter")]
        # the two points, on the frame they were placed on (column, row; DICOM's image
        # coordinates, as the review placed them)
        scoord = _item("INFERRED FROM", "SCOORD", ("121112", "DCM", "Source of Measurement"),
                       GraphicType="POLYLINE",
                       GraphicData=[float(m.p1_px[0]), float(m.p1_px[1]),
                                    float(m.p2_px[0]), float(m.p2_px[1])])
        img = _item("SELECTED FROM", "IMAGE")
        ref = pydicom.Dataset()
        ref.ReferencedSOPClassUID = us_ref[0]
        ref.ReferencedSOPInstanceUID = us_ref[1]
        ref.ReferencedFrameNumber = frame
        img.ReferencedSOPSequence = [ref]
        scoord.ContentSequence = [img]
        num.ContentSequence = [scoord]
        content.append(num)
        g.ContentSequence = content
        groups.append(g)
    return groups, left_out


def _is_hex32(s: str) -> bool:
    try:
        return len(s) == 32 and int(s, 16) >= 0
    except ValueError:
        return False


def _sr_dataset(ms, ident: StudyIdentity, us_ds, frame_numbers: dict[int, int],
                now: _dt.datetime, outlines=(), pano_ds=None, grid=None):
    pydicom = _pydicom()
    us_ref = (us_ds.SOPClassUID, us_ds.SOPInstanceUID)
    groups, left_out = _measurement_groups(ms, frame_numbers, us_ref, ident)
    pano_ref = None if pano_ds is None else (pano_ds.SOPClassUID, pano_ds.SOPInstanceUID)
    groups += _outline_groups(outlines, pano_ref, grid)
    if not groups:
        return None, left_out
    digest = hashlib.sha256(json.dumps([m.to_dict() for m in ms] +
                                       [[o.id, o.area_cm2, o.modified_at] for o in outlines],
                                       sort_keys=True).encode()).hexdigest()
    ds = _base_dataset(ident, sop_class=COMPREHENSIVE_SR,
                       sop_uid=_uid("sr", ident.uid_seed, digest, us_ds.SOPInstanceUID),
                       series_uid=_uid("series", ident.uid_seed, "measurements"),
                       modality="SR", series_number=3,
                       series_description="Thickness and CSA measurements", now=now)
    ds.ReferencedPerformedProcedureStepSequence = []
    ds.InstanceNumber = 1
    ds.ContentDate, ds.ContentTime = _da_tm(now)
    ds.CompletionFlag = "COMPLETE"
    ds.VerificationFlag = "UNVERIFIED"
    ds.PerformedProcedureCodeSequence = []
    ev = pydicom.Dataset()
    ev.StudyInstanceUID = us_ds.StudyInstanceUID
    series = pydicom.Dataset()
    series.SeriesInstanceUID = us_ds.SeriesInstanceUID
    sop = pydicom.Dataset()
    sop.ReferencedSOPClassUID, sop.ReferencedSOPInstanceUID = us_ref
    series.ReferencedSOPSequence = [sop]
    ev.ReferencedSeriesSequence = [series]
    if pano_ref is not None and outlines:  # the outlines are drawn on the panorama
        pseries = pydicom.Dataset()
        pseries.SeriesInstanceUID = pano_ds.SeriesInstanceUID
        psop = pydicom.Dataset()
        psop.ReferencedSOPClassUID, psop.ReferencedSOPInstanceUID = pano_ref
        pseries.ReferencedSOPSequence = [psop]
        ev.ReferencedSeriesSequence = [series, pseries]
    ds.CurrentRequestedProcedureEvidenceSequence = [ev]
    # the document's root: TID 1500
    ds.ValueType = "CONTAINER"
    ds.ConceptNameCodeSequence = [_code("126000", "DCM", "Imaging Measurement Report")]
    ds.ContinuityOfContent = "SEPARATE"
    tmpl = pydicom.Dataset()
    tmpl.MappingResource, tmpl.TemplateIdentifier = "DCMR", "1500"
    ds.ContentTemplateSequence = [tmpl]
    lang = _item("HAS CONCEPT MOD", "CODE",
                 ("121049", "DCM", "Language of Content Item and Descendants"),
                 ConceptCodeSequence=[_code("en-US", "RFC5646", "English (United States)")])
    observer = [
        _item("HAS OBS CONTEXT", "CODE", ("121005", "DCM", "Observer Type"),
              ConceptCodeSequence=[_code("121007", "DCM", "Device")]),
        _item("HAS OBS CONTEXT", "UIDREF", ("121012", "DCM", "Device Observer UID"),
              UID=_uid("device", "sarco_gui")),
        _item("HAS OBS CONTEXT", "TEXT", ("121013", "DCM", "Device Observer Name"),
              TextValue="sarco_gui"),
    ]
    procedure = _item("HAS CONCEPT MOD", "CODE", ("121058", "DCM", "Procedure reported"),
                      ConceptCodeSequence=[_code("16310003", "SCT",
                                                 "Diagnostic ultrasonography")])
    library = _item("CONTAINS", "CONTAINER", ("111028", "DCM", "Image Library"),
                    ContinuityOfContent="SEPARATE")
    lib_group = _item("CONTAINS", "CONTAINER", ("126200", "DCM", "Image Library Group"),
                      ContinuityOfContent="SEPARATE")
    lib_img = _item("CONTAINS", "IMAGE")
    r = pydicom.Dataset()
    r.ReferencedSOPClassUID, r.ReferencedSOPInstanceUID = us_ref
    lib_img.ReferencedSOPSequence = [r]
    lib_group.ContentSequence = [lib_img]
    if pano_ref is not None and outlines:
        pano_img = _item("CONTAINS", "IMAGE")
        rp = pydicom.Dataset()
        rp.ReferencedSOPClassUID, rp.ReferencedSOPInstanceUID = pano_ref
        pano_img.ReferencedSOPSequence = [rp]
        lib_group.ContentSequence = [lib_img, pano_img]
    library.ContentSequence = [lib_group]
    measurements = _item("CONTAINS", "CONTAINER", ("126010", "DCM", "Imaging Measurements"),
                         ContinuityOfContent="SEPARATE")
    measurements.ContentSequence = groups
    ds.ContentSequence = [lang, *observer, procedure, library, measurements]
    scheme = pydicom.Dataset()
    scheme.CodingSchemeDesignator = LOCAL_SCHEME
    scheme.CodingSchemeName = "sarco_gui measurement sites"
    scheme.CodingSchemeResponsibleOrganization = "sarco_gui developers"
    ds.CodingSchemeIdentificationSequence = [scheme]
    return ds, left_out


# --- the report PDF (made elsewhere; encapsulated here) --------------------------------------
def _pdf_dataset(pdf: Path, ident: StudyIdentity, now: _dt.datetime):
    try:
        data = pdf.read_bytes()
    except OSError as exc:
        raise DicomExportError(f"{pdf}: cannot read the report ({exc.strerror or exc})") \
            from None
    if not data.startswith(b"%PDF-"):
        raise DicomExportError(f"{pdf}: not a PDF file")
    digest = hashlib.sha256(data).hexdigest()
    ds = _base_dataset(ident, sop_class=ENCAPSULATED_PDF,
                       sop_uid=_uid("pdf", ident.uid_seed, digest),
                       series_uid=_uid("series", ident.uid_seed, "report"), modality="DOC",
                       series_number=4, series_description="Report", now=now)
    ds.ConversionType = "WSD"
    ds.InstanceNumber = 1
    ds.ContentDate, ds.ContentTime = _da_tm(now)
    ds.AcquisitionDateTime = ""
    ds.BurnedInAnnotation = "YES"  # a report names its patient
    ds.DocumentTitle = "Sarcopenia ultrasound report"
    ds.ConceptNameCodeSequence = []
    ds.MIMETypeOfEncapsulatedDocument = "application/pdf"
    if len(data) % 2:
        data += b"\x00"
    ds.EncapsulatedDocument = data
    ds.EncapsulatedDocumentLength = len(data)
    return ds


# --- de-identification: PS3.15 Annex E -------------------------------------------------------
# The Basic Application Level Confidentiality Profile's actions (Table E.1-1) for the attributes
# this exporter can write and the common identifying ones around them. X: remove, Z: empty,
# D: a dummy value, U: a new UID (consistent within one export), K: keep. Where the table
# gives a choice (X/Z, X/D, Z/D, X/Z/D, X/Z/U*) the resolved one is written here: empty or a
# dummy for attributes the IODs require, removal otherwise.
BASIC_PROFILE: dict[str, str] = {
    "AccessionNumber": "Z",
    "AcquisitionDate": "X",
    "AcquisitionDateTime": "X",
    "AcquisitionTime": "X",
    "AdditionalPatientHistory": "X",
    "AdmissionID": "X",
    "AdmittingDiagnosesDescription": "X",
    "Allergies": "X",
    "Arbitrary": "X",
    "AuthorObserverSequence": "X",
    "BranchOfService": "X",
    "ConsultingPhysicianName": "X",
    "ContentCreatorName": "Z",
    "ContentDate": "D",
    "ContentTime": "D",
    "ContributionDateTime": "X",
    "CountryOfResidence": "X",
    "CurrentPatientLocation": "X",
    "CurveDate": "X",
    "CurveTime": "X",
    "DateOfSecondaryCapture": "X",
    "DerivationDescription": "X",
    "DeviceSerialNumber": "X",
    "DeviceUID": "U",
    "DigitalSignaturesSequence": "X",
    "EthnicGroup": "X",
    "FrameComments": "X",
    "FrameOfReferenceUID": "U",
    "ImageComments": "X",
    "InstanceCreationDate": "X",
    "InstanceCreationTime": "X",
    "InstanceCreatorUID": "U",
    "InstitutionAddress": "X",
    "InstitutionalDepartmentName": "X",
    "InstitutionName": "X",
    "IssuerOfPatientID": "X",
    "MedicalAlerts": "X",
    "MedicalRecordLocator": "X",
    "MilitaryRank": "X",
    "NameOfPhysiciansReadingStudy": "X",
    "Occupation": "X",
    "OperatorIdentificationSequence": "X",
    "OperatorsName": "X",
    "OtherPatientIDs": "X",
    "OtherPatientIDsSequence": "X",
    "OtherPatientNames": "X",
    "PatientAddress": "X",
    "PatientAge": "X",
    "PatientBirthDate": "Z",
    "PatientBirthName": "X",
    "PatientBirthTime": "X",
    "PatientComments": "X",
    "PatientID": "Z",
    "PatientInsurancePlanCodeSequence": "X",
    "PatientMotherBirthName": "X",
    "PatientName": "Z",
    "PatientReligiousPreference": "X",
    "PatientSex": "Z",
    "PatientSize": "X",
    "PatientTelephoneNumbers": "X",
    "PatientWeight": "X",
    "PerformedProcedureStepDescription": "X",
    "PerformedProcedureStepID": "X",
    "PerformedProcedureStepStartDate": "X",
    "PerformedProcedureStepStartTime": "X",
    "PerformingPhysicianName": "X",
    "PersonName": "D",  # inside structured content (Clean Structured Content Option)
    "PhysiciansOfRecord": "X",
    "PregnancyStatus": "X",
    "ReferringPhysicianName": "Z",
    "RequestAttributesSequence": "X",
    "RequestingPhysician": "X",
    "ResponsibleOrganization": "X",
    "ResponsiblePerson": "X",
    "SeriesDate": "X",
    "SeriesDescription": "X",
    "SeriesTime": "X",
    "SmokingStatus": "X",
    "SOPInstanceUID": "U",
    "SeriesInstanceUID": "U",
    "StationName": "X",
    "StudyDate": "Z",
    "StudyDescription": "X",
    "StudyID": "Z",
    "StudyInstanceUID": "U",
    "StudyTime": "Z",
    "TextValue": "K",  # cleaned: see _clean_text
    "TimezoneOffsetFromUTC": "X",
    "UID": "U",
    "VerifyingObserverName": "D",
    "VerifyingObserverSequence": "X",
    "VerifyingOrganization": "X",
}
DEIDENTIFICATION_METHOD = ["PS3.15 E.1 Basic Profile", "Clean Structured Content Option",
                           "Retain Safe Private Option (sarco_gui pose)"]
DEIDENTIFICATION_CODES = (
    ("113100", "DCM", "Basic Application Confidentiality Profile"),
    ("113104", "DCM", "Clean Structured Content Option"),
    ("113111", "DCM", "Retain Safe Private Option"),
)
_SAFE_PRIVATE = {(PRIVATE_GROUP, PRIVATE_CREATOR)}


def _known_uid(value: str) -> bool:
    from pydicom.uid import UID  # noqa: PLC0415

    return UID(value).is_valid and UID(value).name != value  # a registered class or syntax


def deidentify(ds, uid_map: dict[str, str], *, patient_id: str = "",
               patient_name: str = "") -> None:
    """De-identify ``ds`` in place after the PS3.15 Basic Profile (see :data:`BASIC_PROFILE`),
    recursively through its sequences (structured content included).

    Every UID that is not a registered SOP class, transfer syntax or coding UID is replaced
    through ``uid_map`` (filled as it goes, so the files of one export keep referring to each
    other); person names in structured content become ``operator N``; free text that could
    carry a name (a custom site's label) is cut to the site; private blocks other than the
    pose block (known to hold only geometry) are removed. ``patient_id`` and ``patient_name``
    are the replacement identifiers (default: empty).
    """
    from pydicom.dataelem import DataElement  # noqa: PLC0415

    names: dict[str, str] = {}

    def new_uid(old: str) -> str:
        if old not in uid_map:
            uid_map[old] = _random_uid()
        return uid_map[old]

    local_meanings = {code: meaning for code, meaning in SITE_CODES.values()}

    def walk(d) -> None:
        if d.get("CodingSchemeDesignator") == LOCAL_SCHEME and "CodeMeaning" in d:
            # a custom site's meaning carries the label a person typed: the code's own
            d.CodeMeaning = local_meanings.get(str(d.get("CodeValue", "")), "removed")
        # private blocks known to be safe, by (group, creator element)
        safe_blocks = {(e.tag.group, e.tag.element) for e in d if e.tag.is_private_creator
                       and (e.tag.group, str(e.value)) in _SAFE_PRIVATE}
        for tag in [e.tag for e in d]:
            elem = d[tag]
            if tag.is_private:
                block = (tag.group, tag.element if tag.is_private_creator else tag.element >> 8)
                if block not in safe_blocks:
                    del d[tag]
                continue
            kw = elem.keyword
            action = BASIC_PROFILE.get(kw)
            if elem.VR == "SQ":
                if action == "X":
                    del d[tag]
                    continue
                for item in elem.value:
                    walk(item)
                continue
            if elem.VR == "UI" and action is None and elem.value and not _known_uid(
                    str(elem.value)):
                action = "U"
            if action is None or action == "K":
                if kw == "TextValue":
                    d[tag] = DataElement(tag, elem.VR, _clean_text(str(elem.value)))
                continue
            if action == "X":
                del d[tag]
            elif action == "Z":
                d[tag] = DataElement(tag, elem.VR, "")
            elif action == "D":
                d[tag] = DataElement(tag, elem.VR, _dummy(elem, names))
            elif action == "U":
                if elem.VM > 1:
                    d[tag] = DataElement(tag, elem.VR, [new_uid(str(v)) for v in elem.value])
                elif elem.value:
                    d[tag] = DataElement(tag, elem.VR, new_uid(str(elem.value)))

    walk(ds)
    if patient_id:
        ds.PatientID = patient_id
    if patient_name:
        ds.PatientName = patient_name
    ds.PatientIdentityRemoved = "YES"
    ds.DeidentificationMethod = DEIDENTIFICATION_METHOD
    ds.DeidentificationMethodCodeSequence = [_code(*c) for c in DEIDENTIFICATION_CODES]
    ds.LongitudinalTemporalInformationModified = "REMOVED"
    if getattr(ds, "file_meta", None) is not None:
        ds.file_meta.MediaStorageSOPInstanceUID = ds.SOPInstanceUID


def _clean_text(text: str) -> str:
    # a custom site's tracking identifier or device name: keep what the software wrote, never a
    # label a person typed
    for site in SITE_CODES:
        if text.startswith(site):
            return text if site != "custom" else "custom"
    if text.startswith("auto (") or text == "sarco_gui":
        return text
    return "removed"


def _dummy(elem, names: dict[str, str]) -> str:
    if elem.VR == "DA":
        return _DUMMY_DATE
    if elem.VR == "TM":
        return _DUMMY_TIME
    if elem.VR == "PN":
        key = str(elem.value)
        names.setdefault(key, _pn(f"operator {len(names) + 1}"))
        return names[key]
    return "removed"


# --- the folder --------------------------------------------------------------------------------
def is_export_folder(folder: Path) -> bool:
    return (Path(folder) / MANIFEST).is_file()


def read_manifest(folder: Path) -> dict:
    """An export folder's ``export.json``; DicomExportError when it is not a complete export."""
    path = Path(folder) / MANIFEST
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        if d.get("kind") != MANIFEST_KIND or not isinstance(d.get("files"), list):
            raise ValueError(f"not a {MANIFEST_KIND} manifest")
        for f in d["files"]:
            if not (Path(folder) / f["file"]).is_file():
                raise ValueError(f"{f['file']} is listed but missing")
    except FileNotFoundError:
        raise DicomExportError(f"{path}: missing: not a complete DICOM export") from None
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        raise DicomExportError(f"{path}: damaged ({str(exc).splitlines()[0]})") from None
    return d


def _prepare_out(out: Path) -> bool:
    """Creates ``out`` if needed (True when it did); refuses a folder that holds anything."""
    if out.exists():
        if not out.is_dir():
            raise DicomExportError(f"{out}: exists and is not a folder")
        if any(out.iterdir()):
            raise DicomExportError(f"{out}: the folder is not empty; export into a new or "
                                   "empty folder")
        return False
    if not out.parent.is_dir():
        raise DicomExportError(f"{out}: no folder {out.parent}")
    try:
        out.mkdir()
    except OSError as exc:
        raise DicomExportError(f"{out}: cannot create the folder ({exc.strerror or exc})") \
            from None
    return True


def _write_part(ds, path: Path) -> None:
    from pydicom.filewriter import dcmwrite  # noqa: PLC0415

    buf = io.BytesIO()
    dcmwrite(buf, ds, enforce_file_format=True)
    with open(path, "wb") as fh:
        fh.write(buf.getbuffer())
        fh.flush()
        os.fsync(fh.fileno())




def export_session(folder: str | Path, out: str | Path, *, deidentify_files: bool = False,
                   identity: StudyIdentity | None = None, report_pdf: Path | None = None,
                   skip_damaged: bool = False, check: Callable[[], None] | None = None,
                   progress: Callable[[str, float], None] | None = None,
                   now: _dt.datetime | None = None) -> DicomExport:
    """Export the session ``folder`` into the new or empty folder ``out`` (see the module).
    ``check()`` is called before each frame and each file (raising in it stops the export,
    nothing left); ``progress(stage, fraction)`` says how far it is.

    Raises
    ------
    DicomExportError
        The session cannot be exported (what and where on one line); ``out`` is left as it
        was (a folder this call created is removed again).
    SessionFormatError
        ``folder`` is not a session folder.
    """
    from sarco_gui.store.catalog import open_session  # noqa: PLC0415
    from sarco_gui.store.measurements import read_measurements, read_outlines  # noqa: PLC0415
    from sarco_gui.store.session import is_recording  # noqa: PLC0415

    folder, out = Path(folder), Path(out)
    check = check or (lambda: None)
    now = now or _dt.datetime.now().astimezone()
    session = open_session(folder)
    meta = session.meta
    if not meta:
        raise DicomExportError(f"{folder / 'session.json'}: missing or damaged: the session "
                               "cannot be identified")
    if meta.get("state") == "running" and is_recording(folder):
        raise DicomExportError(f"{folder}: a scan is recording this session now; export it "
                               "when the scan has ended")
    if session.n_frames == 0:
        raise DicomExportError(f"{folder / 'frames.csv'}: the session has no frames to "
                               "export")
    ident = identity or identity_from_session(meta, folder)
    spacing = _check_spacing(session)
    notes = [p for p in session.problems]
    stack, rows, damaged = _read_frames(session, skip_damaged, check, progress)
    pano = _panorama(folder)
    ms, problems = read_measurements(folder)
    notes += [f"measurements: {p}" for p in problems]
    if report_pdf is not None and not Path(report_pdf).is_file():
        raise DicomExportError(f"{report_pdf}: no such report file")

    us = _ultrasound_dataset(session, ident, stack, rows, spacing, len(damaged), now)
    frame_numbers = {int(session.frames["index"][i]): k + 1 for k, i in enumerate(rows)}
    datasets = [("ultrasound", us, int(stack.shape[0]))]
    if pano is not None:
        datasets.append(("panorama", _panorama_dataset(ident, pano[0], pano[1], now), None))
    outlines, more = read_outlines(folder)
    notes += [f"outlines: {p}" for p in more if f"measurements: {p}" not in notes]
    pano_ds = next((d for k, d, _n in datasets if k == "panorama"), None)
    grid = _panorama_grid(folder) if pano_ds is not None and outlines else None
    if ms or outlines:
        sr, left_out = _sr_dataset(ms, ident, us, frame_numbers, now, outlines, pano_ds, grid)
        if left_out:
            notes.append(f"{len(left_out)} measurements are on frames not exported (damaged "
                         "or missing) and were left out")
        if sr is not None:
            datasets.append(("measurements", sr, None))
    if report_pdf is not None:
        datasets.append(("report", _pdf_dataset(Path(report_pdf), ident, now), None))
    del stack

    if deidentify_files:
        # the basic profile's Z allows a dummy: one per export, random (nothing links two
        # exports of the same subject), so a research PACS keeps sessions apart
        dummy = f"DEID-{uuid.uuid4().hex[:12].upper()}"
        uid_map: dict[str, str] = {}
        for _kind, ds, _n in datasets:
            deidentify(ds, uid_map, patient_id=dummy, patient_name=_pn(dummy))
    study_uid = str(us.StudyInstanceUID)

    created = _prepare_out(out)
    parts: list[Path] = []
    done: list[Path] = []
    files: list[ExportedFile] = []
    try:
        for kind, ds, n in datasets:
            check()
            if progress is not None:
                progress(f"writing {FILE_NAMES[kind]}", 0.9)
            final = out / FILE_NAMES[kind]
            part = final.with_name(final.name + ".part")
            parts.append(part)
            _write_part(ds, part)
            files.append(ExportedFile(final, kind, str(ds.SOPClassUID), str(ds.SOPInstanceUID),
                                      n))
        for part in parts:
            final = part.with_name(part.name[:-5])
            os.replace(part, final)
            done.append(final)
        manifest = {"kind": MANIFEST_KIND, "version": 1, "software": f"sarco_gui {__version__}",
                    "deidentified": deidentify_files, "study_instance_uid": study_uid,
                    "n_frames": int(us.NumberOfFrames), "skipped_frames": len(damaged),
                    "files": [f.as_dict() for f in files]}
        mpart = out / (MANIFEST + ".part")
        parts.append(mpart)
        with open(mpart, "w", encoding="utf-8") as fh:
            json.dump(manifest, fh, indent=2)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(mpart, out / MANIFEST)
        fsync_dir(out)
    except BaseException as exc:
        for p in parts + done:
            try:
                p.unlink(missing_ok=True)
            except OSError:
                pass
        if created:
            try:
                out.rmdir()
            except OSError:
                pass
        if isinstance(exc, OSError):
            what = "the disk is full" if exc.errno == errno.ENOSPC else (exc.strerror or
                                                                         str(exc))
            where = exc.filename or out
            raise DicomExportError(f"{where}: cannot write ({what}); nothing was exported") \
                from None
        raise
    return DicomExport(out_dir=out, files=files, deidentified=deidentify_files,
                       study_instance_uid=study_uid, n_frames=int(us.NumberOfFrames),
                       skipped_frames=damaged, notes=notes)


