"""``sarco export dicom``: a session as DICOM files, checked by reading them back with pydicom
(strict), by dicom3tools' validators (dciodvfy, dcentvfy) and against the session's own files;
the de-identified export against the PS3.15 basic profile; bad input, a full disk and damaged
frames, each one line and nothing left behind."""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import numpy as np
import pytest

from sarco_gui.cli import main
from sarco_gui.core.tracking import probe_to_reference
from sarco_gui.store.catalog import open_session
from sarco_gui.store.dicom_export import (
    BASIC_PROFILE,
    COMPREHENSIVE_SR,
    ENCAPSULATED_PDF,
    PRIVATE_CREATOR,
    PRIVATE_GROUP,
    SECONDARY_CAPTURE,
    US_MULTIFRAME,
    DicomExportError,
    export_session,
    read_manifest,
)
from sarco_gui.store.measurements import read_measurements
from tests.layered import SPACING, frame_image
from tests.store.dicom_helpers import (
    CLINICIAN,
    OPERATOR,
    PANORAMA_MM,
    SUBJECT,
    dcentvfy,
    dciodvfy,
    panorama_pixels,
    session_with_results,
    unexpected,
)
from tests.tmpfs import tmpfs

pydicom = pytest.importorskip("pydicom")


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    return session_with_results(tmp_path_factory.mktemp("dicom") / "20261220-101500_subj_abc")


@pytest.fixture(scope="module")
def exported(session, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "dicom"
    return export_session(session, out)


@pytest.fixture(scope="module")
def deidentified(session, tmp_path_factory):
    out = tmp_path_factory.mktemp("deid") / "dicom"
    return export_session(session, out, deidentify_files=True)


def read_strict(path):
    """pydicom with its own checks raised, not warned: a value that breaks its VR fails."""
    from pydicom import config

    old = config.settings.reading_validation_mode
    config.settings.reading_validation_mode = config.RAISE
    try:
        ds = pydicom.dcmread(path)
        for _ in ds.iterall():  # every element decoded, sequences included
            pass
        return ds
    finally:
        config.settings.reading_validation_mode = old


def by_kind(res):
    return {f.kind: f.path for f in res.files}


# --- what is written ---------------------------------------------------------------------------
def test_the_export_has_the_three_files_and_a_manifest_written_last(exported):
    files = by_kind(exported)
    assert set(files) == {"ultrasound", "panorama", "measurements"}
    assert sorted(p.name for p in exported.out_dir.iterdir()) == [
        "export.json", "measurements.dcm", "panorama.dcm", "ultrasound.dcm"]
    manifest = read_manifest(exported.out_dir)
    assert [f["file"] for f in manifest["files"]] == ["ultrasound.dcm", "panorama.dcm",
                                                      "measurements.dcm"]
    assert manifest["n_frames"] == 12 and manifest["deidentified"] is False


def test_the_ultrasound_multiframe_holds_every_frame_its_spacing_and_times(session, exported):
    ds = read_strict(by_kind(exported)["ultrasound"])
    assert ds.SOPClassUID == US_MULTIFRAME and ds.Modality == "US"
    assert ds.file_meta.TransferSyntaxUID == "1.2.840.10008.1.2.1"
    assert int(ds.NumberOfFrames) == 12 and (ds.Rows, ds.Columns) == frame_image(0).shape
    px = ds.pixel_array
    for k in range(12):
        np.testing.assert_array_equal(px[k], frame_image(k))
    (region,) = ds.SequenceOfUltrasoundRegions
    assert region.PhysicalUnitsXDirection == 3 == region.PhysicalUnitsYDirection  # cm
    assert region.PhysicalDeltaX == pytest.approx(SPACING[1] / 10)  # lateral, per column
    assert region.PhysicalDeltaY == pytest.approx(SPACING[0] / 10)  # axial, per row
    assert (region.RegionLocationMaxX1, region.RegionLocationMaxY1) == (ds.Columns - 1,
                                                                        ds.Rows - 1)
    assert ds.FrameIncrementPointer == pydicom.tag.Tag("FrameTimeVector")
    t = open_session(session).frames["t_s"]
    np.testing.assert_allclose([float(v) for v in ds.FrameTimeVector],
                               [0.0, *np.diff(t) * 1000], atol=1e-3)
    assert ds.PatientID == SUBJECT and str(ds.PatientName) == SUBJECT + "^"
    assert ds.StudyID == "abc123" and str(ds.OperatorsName) == OPERATOR + "^"


def test_the_probe_pose_of_every_frame_is_in_the_private_block(session, exported):
    ds = read_strict(by_kind(exported)["ultrasound"])
    block = ds.private_block(PRIVATE_GROUP, PRIVATE_CREATOR)
    fr = open_session(session).frames

    def doubles(el):
        return np.frombuffer(block[el].value, "<f8")

    np.testing.assert_array_equal(np.frombuffer(block[0x01].value, "<u4"), fr["index"])
    np.testing.assert_array_equal(doubles(0x02), fr["t_s"])
    np.testing.assert_array_equal(doubles(0x03), fr["theta_deg"])
    np.testing.assert_array_equal(doubles(0x04), fr["r_mm"])
    np.testing.assert_array_equal(doubles(0x05), fr["psi_deg"])
    np.testing.assert_allclose(doubles(0x06), 150.0)  # tests/layered.py's z
    np.testing.assert_array_equal(doubles(0x07), fr["force_n"])
    p2r = doubles(0x08).reshape(-1, 4, 4)
    np.testing.assert_allclose(p2r, probe_to_reference(fr["theta_deg"], fr["r_mm"],
                                                       fr["psi_deg"], 150.0))
    assert block[0x0A].value == "NOMINAL"  # the layered session has no calibration file
    i2p = doubles(0x09).reshape(4, 4)
    assert i2p[3].tolist() == [0, 0, 0, 1]


def test_the_panorama_is_a_secondary_capture_with_its_pixel_spacing(exported):
    ds = read_strict(by_kind(exported)["panorama"])
    assert ds.SOPClassUID == SECONDARY_CAPTURE and ds.ConversionType == "WSD"
    assert [float(v) for v in ds.PixelSpacing] == [PANORAMA_MM, PANORAMA_MM]
    la = panorama_pixels()
    expected = np.where(la[..., 1] == 255, la[..., 0], 0)  # not covered: black
    np.testing.assert_array_equal(ds.pixel_array, expected)
    us = read_strict(by_kind(exported)["ultrasound"])
    assert ds.StudyInstanceUID == us.StudyInstanceUID != ""
    assert ds.SeriesInstanceUID != us.SeriesInstanceUID


def _walk(items):
    for it in items:
        yield it
        yield from _walk(it.get("ContentSequence", []))


def _name(item):
    return item.ConceptNameCodeSequence[0].CodeMeaning if "ConceptNameCodeSequence" in item \
        else None


def test_the_sr_holds_every_measurement_on_the_frame_it_was_made_on(session, exported):
    ds = read_strict(by_kind(exported)["measurements"])
    us = read_strict(by_kind(exported)["ultrasound"])
    assert ds.SOPClassUID == COMPREHENSIVE_SR and ds.Modality == "SR"
    assert ds.ContentTemplateSequence[0].TemplateIdentifier == "1500"
    assert _name(ds) == "Imaging Measurement Report"
    ev = ds.CurrentRequestedProcedureEvidenceSequence[0]
    assert ev.ReferencedSeriesSequence[0].ReferencedSOPSequence[0].ReferencedSOPInstanceUID \
        == us.SOPInstanceUID
    (container,) = [i for i in ds.ContentSequence if _name(i) == "Imaging Measurements"]
    groups = container.ContentSequence
    ms, problems = read_measurements(session)
    assert not problems and len(groups) == len(ms) == 4
    frame_of = {int(i): k + 1 for k, i in enumerate(open_session(session).frames["index"])}
    for g, m in zip(groups, ms, strict=True):
        items = list(_walk(g.ContentSequence))
        (num,) = [i for i in items if i.ValueType == "NUM"]
        value = num.MeasuredValueSequence[0]
        assert float(value.NumericValue) == pytest.approx(m.thickness_mm, abs=1e-4)
        assert value.MeasurementUnitsCodeSequence[0].CodeValue == "mm"
        (site,) = [i for i in items if _name(i) == "Finding Site"]
        assert site.ConceptCodeSequence[0].CodingSchemeDesignator == "99SARCO"
        (scoord,) = [i for i in items if i.ValueType == "SCOORD"]
        assert list(scoord.GraphicData) == [*m.p1_px, *m.p2_px]
        (img,) = [i for i in items if i.ValueType == "IMAGE"]
        ref = img.ReferencedSOPSequence[0]
        assert ref.ReferencedSOPInstanceUID == us.SOPInstanceUID
        assert int(ref.ReferencedFrameNumber) == frame_of[m.frame_index]
        kinds = {i.ConceptCodeSequence[0].CodeMeaning for i in items
                 if _name(i) == "Observer Type"}
        if m.automatic:
            assert kinds == {"Device"}
            assert [i.TextValue for i in items if _name(i) == "Device Observer Name"] == [
                m.operator]
        else:
            assert kinds == {"Person"}
            assert [str(i.PersonName) for i in items if _name(i) == "Person Observer Name"] \
                == [CLINICIAN + "^"]


def test_dciodvfy_finds_no_error_and_dcentvfy_one_study(exported):
    for f in exported.files:
        errors, warnings = dciodvfy(f.path)
        assert errors == [], f"{f.path.name}: {errors}"
        assert unexpected(warnings) == [], f"{f.path.name}: {unexpected(warnings)}"
    assert dcentvfy([f.path for f in exported.files]) == []


def test_a_second_export_of_the_same_session_has_the_same_uids(session, exported, tmp_path):
    again = export_session(session, tmp_path / "again")
    assert [f.sop_instance_uid for f in again.files] == [f.sop_instance_uid
                                                        for f in exported.files]
    assert again.study_instance_uid == exported.study_instance_uid


# --- de-identification ----------------------------------------------------------------------
def _elements(ds):
    """Every data element, file meta and sequences included."""
    yield from ds.file_meta
    yield from ds.iterall()


def test_a_deidentified_export_carries_none_of_the_profiles_identifying_attributes(
        exported, deidentified, session):
    meta = json.loads((session / "session.json").read_text())
    started = dt.datetime.fromisoformat(meta["started_at"].replace("+0000", "+00:00"))
    secrets = [SUBJECT, OPERATOR, CLINICIAN, "Smith", "Jane", meta["session_id"],
               started.strftime("%Y%m%d")]
    dummy = pydicom.dcmread(deidentified.files[0].path).PatientID
    assert dummy.startswith("DEID-") and len(dummy) == 17
    original_uids = set()
    for f in exported.files:
        original_uids |= {str(e.value) for e in _elements(pydicom.dcmread(f.path))
                          if e.VR == "UI"}
    for f in deidentified.files:
        ds = read_strict(f.path)
        assert ds.PatientIdentityRemoved == "YES"
        # the profile's Z, as a dummy: one random research ID for the whole export
        assert ds.PatientID == dummy and str(ds.PatientName) == dummy + "^"
        assert "113100" in [c.CodeValue for c in ds.DeidentificationMethodCodeSequence]
        for e in _elements(ds):
            action = BASIC_PROFILE.get(e.keyword)
            if action == "X":
                pytest.fail(f"{f.path.name}: {e.keyword} should have been removed")
            if action == "Z" and e.keyword not in ("PatientID", "PatientName"):
                assert e.value in ("", None), f"{f.path.name}: {e.keyword} = {e.value!r}"
            if e.VR in ("DA", "DT") and e.value:
                assert str(e.value).startswith("1900"), f"{f.path.name}: {e.keyword}"
            if e.VR == "UI" and e.value in original_uids and \
                    e.keyword != "ImplementationClassUID":  # pydicom's, not ours
                assert pydicom.uid.UID(e.value).name != e.value, \
                    f"{f.path.name}: {e.keyword} kept its UID"
        raw = f.path.read_bytes()
        for s in secrets:
            assert s.encode() not in raw, f"{f.path.name} still holds {s!r}"
    # the files still refer to each other, through their new UIDs
    us = pydicom.dcmread(by_kind(deidentified)["ultrasound"])
    sr = pydicom.dcmread(by_kind(deidentified)["measurements"])
    refs = {e.value for e in sr.iterall() if e.keyword == "ReferencedSOPInstanceUID"}
    assert refs == {us.SOPInstanceUID}
    assert us.StudyInstanceUID == sr.StudyInstanceUID
    assert us.private_block(PRIVATE_GROUP, PRIVATE_CREATOR)[0x03].value  # the pose stays
    names = {str(e.value) for e in sr.iterall() if e.keyword == "PersonName"}
    assert names == {"operator 1^"}


def test_the_deidentified_files_are_valid_too(deidentified):
    for f in deidentified.files:
        errors, warnings = dciodvfy(f.path)
        assert errors == [], f"{f.path.name}: {errors}"
        assert unexpected(warnings) == [], f"{f.path.name}: {unexpected(warnings)}"
    assert dcentvfy([f.path for f in deidentified.files]) == []


# --- the report PDF (made by another command; encapsulated here) -----------------------------
def _tiny_pdf() -> bytes:
    body = [b"%PDF-1.4\n", b"1 0 obj << /Type /Catalog /Pages 2 0 R >> endobj\n",
            b"2 0 obj << /Type /Pages /Kids [3 0 R] /Count 1 >> endobj\n",
            b"3 0 obj << /Type /Page /Parent 2 0 R /MediaBox [0 0 200 200] >> endobj\n"]
    offsets, pos = [], 0
    for part in body:
        offsets.append(pos)
        pos += len(part)
    xref = b"xref\n0 4\n0000000000 65535 f \n" + b"".join(
        f"{o:010d} 00000 n \n".encode() for o in offsets[1:])
    return b"".join(body) + xref + f"trailer << /Size 4 /Root 1 0 R >>\nstartxref\n{pos}\n" \
        "%%EOF\n".encode()


def test_a_report_pdf_is_encapsulated_when_given(session, tmp_path):
    pdf = tmp_path / "report.pdf"
    pdf.write_bytes(_tiny_pdf())
    res = export_session(session, tmp_path / "out", report_pdf=pdf)
    path = by_kind(res)["report"]
    ds = read_strict(path)
    assert ds.SOPClassUID == ENCAPSULATED_PDF and ds.MIMETypeOfEncapsulatedDocument == \
        "application/pdf"
    assert bytes(ds.EncapsulatedDocument)[:len(pdf.read_bytes())] == pdf.read_bytes()
    errors, warnings = dciodvfy(path)
    assert errors == [] and unexpected(warnings) == []
    not_pdf = tmp_path / "notes.txt"
    not_pdf.write_text("hello")
    with pytest.raises(DicomExportError, match="not a PDF file"):
        export_session(session, tmp_path / "out2", report_pdf=not_pdf)
    assert not (tmp_path / "out2").exists()


# --- bad input: one line, nothing left ----------------------------------------------------------
def test_cli_export_json_and_errors_are_one_line(session, tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["export", "dicom", str(session), "--out", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_frames"] == 12 and len(d["files"]) == 3
    assert main(["export", "dicom", str(session), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not empty" in err and str(out) in err
    assert main(["export", "dicom", str(tmp_path / "nowhere"), "--out",
                 str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a folder" in err
    assert not (tmp_path / "o2").exists()


def test_damaged_frames_are_refused_or_left_out_when_asked(session, tmp_path, capsys):
    import shutil

    bad = tmp_path / "damaged"
    shutil.copytree(session, bad)
    (bad / "frames" / "frame_000004.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    (bad / "frames" / "frame_000007.png").unlink()
    out = tmp_path / "out"
    assert main(["export", "dicom", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "2 of 12 frames are damaged" in err
    assert "frame_000004.png" in err and "nothing was exported" in err
    assert not out.exists()
    res = export_session(bad, out, skip_damaged=True)
    us = pydicom.dcmread(by_kind(res)["ultrasound"])
    assert int(us.NumberOfFrames) == 10 and len(res.skipped_frames) == 2
    assert "2 damaged frames of 12" in us.ImageComments
    index = np.frombuffer(us.private_block(PRIVATE_GROUP, PRIVATE_CREATOR)[0x01].value, "<u4")
    assert 4 not in index and 7 not in index and len(index) == 10


def test_a_recording_session_and_one_without_spacing_are_refused(session, tmp_path):
    import shutil

    from sarco_gui.store.session import _hold_lock

    live = tmp_path / "live"
    shutil.copytree(session, live)
    meta = json.loads((live / "session.json").read_text())
    (live / "session.json").write_text(json.dumps({**meta, "state": "running"}))
    lock = _hold_lock(live)
    try:
        with pytest.raises(DicomExportError, match="recording this session now"):
            export_session(live, tmp_path / "o1")
    finally:
        if lock is not None:
            lock.close()
    nosp = tmp_path / "nospacing"
    shutil.copytree(session, nosp)
    meta.pop("frame_spacing_mm")
    (nosp / "session.json").write_text(json.dumps(meta))
    with pytest.raises(DicomExportError, match="pixel spacing is unknown"):
        export_session(nosp, tmp_path / "o2")
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o2").exists()


@pytest.mark.parametrize("content, message", [
    ('{"frames": 3}', "no pixel_mm"),
    ('{"pixel_mm": -1}', "positive number"),
    ("{not json", "damaged"),
])
def test_a_damaged_panorama_json_is_named(session, tmp_path, content, message):
    import shutil

    s = tmp_path / "s"
    shutil.copytree(session, s)
    (s / "panorama.json").write_text(content)
    with pytest.raises(DicomExportError, match=message) as e:
        export_session(s, tmp_path / "out")
    assert "panorama.json" in str(e.value)
    assert not (tmp_path / "out").exists()


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KiB tmpfs (root only: these machines and CI run as root)."""
    with tmpfs(tmp_path / "disk", "size=256k") as d:
        yield d


def test_a_full_disk_leaves_nothing_that_looks_exported(tmp_path, small_disk, capsys):
    big = session_with_results(tmp_path / "big", n_frames=30)  # 30 × 15 KiB of frames
    out = small_disk / "dicom"
    assert main(["export", "dicom", str(big), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the disk is full" in err and "nothing was exported" in err
    assert list(small_disk.iterdir()) == []
    # into a folder that was there: it stays, empty
    out.mkdir()
    with pytest.raises(DicomExportError, match="disk is full"):
        export_session(big, out)
    assert out.is_dir() and list(out.iterdir()) == []


def test_identifiers_come_from_session_json_and_anonymous_sessions_stay_apart():
    from sarco_gui.store.dicom_export import identity_from_session

    meta = {"subject": "P-017", "session_id": "1a2b3c4d5e6f", "operator": "op",
            "started_at": "2026-12-20T10:15:00+0100", "simulated": {"phantom": "bean-curd"}}
    ident = identity_from_session(meta)
    assert (ident.patient_id, ident.patient_name, ident.study_id) == ("P-017", "P-017",
                                                                     "1a2b3c4d5e6f")
    assert ident.started.utcoffset() == dt.timedelta(hours=1)
    assert ident.laterality is None  # a phantom block is not a paired body part
    a = identity_from_session({**meta, "subject": "anonymous"})
    b = identity_from_session({**meta, "subject": "anonymous", "session_id": "ffff"})
    assert a.patient_id == "anonymous-1a2b3c4d5e6f" != b.patient_id
    with pytest.raises(DicomExportError, match="no session_id"):
        identity_from_session({"subject": "x"})


def test_a_phantom_session_says_its_body_part_is_unpaired_and_validates(tmp_path):
    s = session_with_results(tmp_path / "bean", n_frames=10, phantom="bean-curd")
    res = export_session(s, tmp_path / "out")
    for f in res.files:
        ds = read_strict(f.path)
        if f.kind != "measurements":
            assert ds.ImageLaterality == "U" and "Laterality" not in ds
        errors, warnings = dciodvfy(f.path)
        assert errors == [], f"{f.path.name}: {errors}"
        assert unexpected(warnings) == [], f"{f.path.name}: {unexpected(warnings)}"


def test_the_patient_id_is_the_catalogs_hospital_id_and_deidentification_removes_it(tmp_path):
    from sarco_gui.store.registry import Registry

    root = tmp_path / "sessions"
    root.mkdir()
    s = session_with_results(root / "s", n_frames=4, panorama=False)
    subject = json.loads((s / "session.json").read_text())["subject"]
    reg = Registry.open(root)
    try:
        reg.set_hospital_id(subject, "H-0099812", "Dr X")
    finally:
        reg.close()
    res = export_session(s, tmp_path / "out")
    us = read_strict(next(f.path for f in res.files if f.kind == "ultrasound"))
    assert us.PatientID == "H-0099812" and str(us.PatientName).rstrip("^") == subject
    res = export_session(s, tmp_path / "deid", deidentify_files=True)
    for f in res.files:
        assert b"H-0099812" not in f.path.read_bytes()


def test_the_sr_holds_each_csa_outline_with_its_area_and_polygon_on_the_panorama(tmp_path):
    from sarco_gui.store.measurements import MeasurementBook
    from sarco_gui.store.panorama_file import load_panorama, make_panorama

    s = session_with_results(tmp_path / "s", n_frames=8, panorama=False)
    make_panorama(s, outlines=False)
    grid = load_panorama(s).panorama.grid
    x0, y0 = grid.origin_mm
    poly = [[x0 + 2, y0 - 2], [x0 + 12, y0 - 2], [x0 + 12, y0 - 7], [x0 + 2, y0 - 7]]
    o = MeasurementBook(s, CLINICIAN).add_outline("rectus femoris", poly)
    res = export_session(s, tmp_path / "out")
    files = {f.kind: f.path for f in res.files}
    ds, pano = read_strict(files["measurements"]), read_strict(files["panorama"])
    (container,) = [i for i in ds.ContentSequence if _name(i) == "Imaging Measurements"]
    areas = [g for g in container.ContentSequence
             if any(_name(i) == "Area" for i in _walk(g.ContentSequence))]
    assert len(areas) == 1
    items = list(_walk(areas[0].ContentSequence))
    (num,) = [i for i in items if i.ValueType == "NUM"]
    assert float(num.MeasuredValueSequence[0].NumericValue) == pytest.approx(o.area_cm2)
    assert o.area_cm2 == pytest.approx(0.5)
    assert num.MeasuredValueSequence[0].MeasurementUnitsCodeSequence[0].CodeValue == "cm2"
    (scoord,) = [i for i in items if i.ValueType == "SCOORD"]
    pts = np.asarray(scoord.GraphicData, dtype=float).reshape(-1, 2)
    np.testing.assert_allclose(pts[:-1], grid.to_pixels(poly) + 0.5, atol=1e-3)  # corner 0
    assert scoord.GraphicType == "POLYLINE" and np.allclose(pts[0], pts[-1])  # closed
    (img,) = [i for i in items if i.ValueType == "IMAGE"]
    assert img.ReferencedSOPSequence[0].ReferencedSOPInstanceUID == pano.SOPInstanceUID
    errors, _warnings = dciodvfy(files["measurements"])
    assert errors == []


def test_with_report_encapsulates_the_sessions_own_pdf_report(tmp_path, capsys):
    from sarco_gui.cli import main
    from tests.store.report_tools import measured_session

    s = measured_session(tmp_path / "20261220-100000_PX-7731_abc123")
    out = tmp_path / "out"
    assert main(["export", "dicom", str(s), "--out", str(out), "--with-report",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    (rep,) = [f for f in doc["files"] if f["kind"] == "report"]
    ds = read_strict(out / Path(rep["file"]).name)
    assert bytes(ds.EncapsulatedDocument).startswith(b"%PDF-")
    assert ds.MIMETypeOfEncapsulatedDocument == "application/pdf"
    errors, _ = dciodvfy(out / Path(rep["file"]).name)
    assert errors == []
    assert main(["export", "dicom", str(s), "--out", str(tmp_path / "o2"), "--with-report",
                 "--deidentify"]) == 2
    assert not (tmp_path / "o2").exists()
