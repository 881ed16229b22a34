"""The tracked-ultrasound export (3D Slicer / PLUS sequence files), read back: every frame's
pixels, timestamp, both transforms and spacing equal to what the session's files say, computed
independently with ``core.tracking``; INVALID poses; the nominal calibration; bad inputs."""

from __future__ import annotations

import math

import nrrd
import numpy as np
import pytest
from PIL import Image

from sarco_gui.core.calibration import NOMINAL_IMAGE_TO_PROBE
from sarco_gui.core.tracking import image_to_probe, probe_to_reference
from sarco_gui.errors import SarcoError, SessionFormatError
from sarco_gui.store.slicer_export import ExportCancelled, export_slicer, output_format
from tests.tracked_session import (
    FINE,
    SHAPE,
    SPACING,
    calibration_record,
    off_nominal,
    plus_header,
    read_mha,
    session_table,
    slicer_transforms,
    tmpfs,
    write_sweep,
)

FORMATS = ("sweep.seq.nrrd", "sweep.seq.mha")


def _read(path):
    """(every header field, pixels (N, rows, columns)) of either container."""
    if path.name.endswith(".nrrd"):
        data, header = nrrd.read(str(path), index_order="C")
        assert data.dtype == np.uint8 and data.shape[1] == 1
        return dict(header), data[:, 0]
    return read_mha(path)


def _matrix(text):
    return np.array([float(v) for v in text.split()]).reshape(4, 4)


def _frame_fields(header, k):
    p = f"Seq_Frame{k:04d}_"
    return {key[len(p):]: v for key, v in header.items() if key.startswith(p)}


@pytest.fixture
def sweep(tmp_path):
    return write_sweep(tmp_path / "session", n=10, calibration=calibration_record(off_nominal()),
                       spacing_from=6)


@pytest.mark.parametrize("name", FORMATS)
def test_frames_timestamps_transforms_and_spacing_round_trip(sweep, tmp_path, name):
    out = tmp_path / name
    res = export_slicer(sweep, out)
    header, pixels = _read(out)
    s = session_table(sweep)
    cal = off_nominal()
    n = len(s["t_s"])
    assert res.n_frames == n == pixels.shape[0] == 10 and res.n_valid == n and not res.invalid
    assert pixels.shape[1:] == SHAPE and (res.rows, res.columns) == SHAPE
    assert res.calibration["source"] == "file" and not res.calibration["nominal"]
    assert sorted(res.spacings_mm) == sorted([SPACING, FINE])
    for k in range(n):
        with Image.open(s["file"][k]) as im:
            np.testing.assert_array_equal(pixels[k], np.asarray(im))
        f = _frame_fields(header, k)
        assert int(f["FrameNumber"]) == s["index"][k]
        assert float(f["Timestamp"]) == s["t_s"][k]  # frames.csv's t_s, exactly
        assert f["ImageStatus"] == "OK"
        assert f["ImageToProbeTransformStatus"] == "OK"
        assert f["ProbeToReferenceTransformStatus"] == "OK"
        spacing = (s["spacing_axial_mm"][k], s["spacing_lateral_mm"][k])
        assert spacing == (SPACING if k < 6 else FINE)
        itp = _matrix(f["ImageToProbeTransform"])
        np.testing.assert_allclose(itp, image_to_probe(cal, spacing, SHAPE[1]), rtol=0,
                                   atol=1e-12)
        # the spacing is in ImageToProbe: its column and row axes are that long in mm
        np.testing.assert_allclose(np.linalg.norm(itp[:3, :2], axis=0),
                                   [spacing[1], spacing[0]], rtol=1e-12)
        ptr = _matrix(f["ProbeToReferenceTransform"])
        expected = probe_to_reference(s["theta_deg"][k], s["r_mm"][k], s["psi_deg"][k],
                                      s["z_mm"][k])
        np.testing.assert_allclose(ptr, expected, rtol=0, atol=1e-12)
    # the guide moved during the sweep: z really comes from the telemetry at each frame
    zs = [_matrix(_frame_fields(header, k)["ProbeToReferenceTransform"])[2, 3] for k in (0, 9)]
    assert zs[1] - zs[0] == pytest.approx(3.0 * 0.9, abs=1e-9)
    # the image axes are pixels (the spacing is in ImageToProbe, not twice)
    if out.name.endswith(".nrrd"):
        assert header["kinds"] == ["domain", "domain", "domain", "list"]
        assert list(header["sizes"]) == [SHAPE[1], SHAPE[0], 1, n]
        np.testing.assert_array_equal(header["space directions"][:3], np.eye(3))
        assert np.isnan(header["space directions"][3]).all()
        assert header["space"] == "right-anterior-superior"
        assert header["ultrasound image orientation"] == "MF"
    else:
        assert header["ElementSpacing"] == "1 1 1" and header["NDims"] == "3"
        assert header["DimSize"] == f"{SHAPE[1]} {SHAPE[0]} {n}"
        assert header["Kinds"] == "domain domain list"
        assert list(header)[-1] == "ElementDataFile"
    assert header["UltrasoundImageOrientation"] == "MF"
    assert "scanner-7.toml" in header["SarcoImageToProbe"]
    assert not (tmp_path / (name + ".part")).exists()


@pytest.mark.parametrize("name", FORMATS)
def test_slicer_and_plus_would_read_the_same_transforms_and_pixels(sweep, tmp_path, name):
    """By the rules of their own readers (tests/tracked_session.py): Slicer's transform
    sequences keyed by the ms timestamp, PLUS's frame fields and its pixel offset."""
    out = tmp_path / name
    export_slicer(sweep, out)
    header, pixels = _read(out)
    transforms, index = slicer_transforms(out)
    assert set(transforms) == {"ImageToProbe", "ProbeToReference"}  # statuses are not matrices
    s = session_table(sweep)
    assert [index[k] for k in range(10)] == [f"{t:.3f}" for t in s["t_s"]]
    assert len(set(index.values())) == 10  # one Slicer item per frame
    for k in range(10):
        f = _frame_fields(header, k)
        np.testing.assert_array_equal(transforms["ImageToProbe"][k],
                                      _matrix(f["ImageToProbeTransform"]))
        np.testing.assert_array_equal(transforms["ProbeToReference"][k],
                                      _matrix(f["ProbeToReferenceTransform"]))
    fields, frames, offset = plus_header(out)
    raw = out.read_bytes()
    np.testing.assert_array_equal(
        np.frombuffer(raw, np.uint8, count=pixels.size, offset=offset).reshape(pixels.shape),
        pixels)
    assert len(raw) == offset + pixels.size  # nothing after the pixels
    assert frames[3]["ProbeToReferenceTransformStatus"] == "OK"
    assert frames[3]["Timestamp"] == repr(float(s["t_s"][3]))
    if name.endswith(".nrrd"):
        assert (fields["dimension"], fields["type"], fields["encoding"]) == ("4", "uint8", "raw")
        assert fields["ultrasound image orientation"] == "MF"
    else:
        assert fields["ElementType"] == "MET_UCHAR" and fields["CompressedData"] == "False"
        assert fields["UltrasoundImageOrientation"] == "MF"
    lines = raw[:offset].split(b"\n")
    assert max(len(ln) for ln in lines) < 999  # fgets(1000) never splits a line
    assert not any(b"#" in ln for ln in lines if ln.startswith(b"Seq_") or b":=" in ln)


def test_itk_reads_both_files_as_slicer_and_metaio_do(sweep, tmp_path):
    """ITK's NRRD and MetaImage readers (Slicer's volume-sequence reader is ITK's NrrdImageIO;
    VTK's and ITK's MetaImage readers share MetaIO) parse the files: sizes, pixel axes of 1,
    an identity image orientation in Slicer's RAS, every frame's pixels, the custom fields."""
    sitk = pytest.importorskip("SimpleITK")
    export_slicer(sweep, tmp_path / "a.seq.nrrd")
    export_slicer(sweep, tmp_path / "a.seq.mha")
    _, pixels = _read(tmp_path / "a.seq.mha")
    img = sitk.ReadImage(str(tmp_path / "a.seq.nrrd"))
    # without Slicer's reorder option ITK makes the list axis the pixel's components
    assert img.GetSize() == (SHAPE[1], SHAPE[0], 1) and img.GetNumberOfComponentsPerPixel() == 10
    assert img.GetSpacing() == (1.0, 1.0, 1.0)
    # ITK works in LPS: RAS identity read as diag(-1, -1, 1), which Slicer turns back to RAS
    assert img.GetDirection() == (-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0)
    assert img.GetMetaData("NRRD_kinds[pixel]") == "list"
    arr = sitk.GetArrayFromImage(img)  # (1, rows, columns, frames)
    np.testing.assert_array_equal(np.moveaxis(arr[0], -1, 0), pixels)
    assert img.GetMetaData("Seq_Frame0004_ProbeToReferenceTransformStatus") == "OK"
    mha = sitk.ReadImage(str(tmp_path / "a.seq.mha"))
    assert mha.GetSize() == (SHAPE[1], SHAPE[0], 10) and mha.GetSpacing() == (1.0, 1.0, 1.0)
    np.testing.assert_array_equal(sitk.GetArrayFromImage(mha), pixels)
    assert mha.GetMetaData("Seq_Frame0009_Timestamp") == repr(float(session_table(sweep)["t_s"][9]))


@pytest.mark.parametrize("name", FORMATS)
def test_frames_without_a_pose_are_invalid_not_made_up(tmp_path, name):
    folder = write_sweep(tmp_path / "s", n=8, calibration=calibration_record(off_nominal()),
                         no_pose=(2, 3), late_last=True)
    s = session_table(folder)
    assert math.isnan(s["theta_deg"][2]) and s["t_s"][7] > s["telemetry_end_s"] + 0.5
    res = export_slicer(folder, tmp_path / name)
    assert res.n_frames == 8 and res.n_valid == 5
    assert [(f["index"], f["reason"].split(" (")[0]) for f in res.invalid] == [
        (3, "no pose"), (4, "no pose"), (8, "no telemetry z near its time")]
    header, pixels = _read(tmp_path / name)
    assert pixels.shape[0] == 8  # the images are all there
    for k in range(8):
        f = _frame_fields(header, k)
        bad = k in (2, 3, 7)
        assert f["ProbeToReferenceTransformStatus"] == ("INVALID" if bad else "OK")
        assert f["ImageToProbeTransformStatus"] == "OK"
        ptr = _matrix(f["ProbeToReferenceTransform"])
        if bad:  # PLUS's placeholder, never a neighbour's or an extrapolated pose
            np.testing.assert_array_equal(ptr, np.eye(4))
        else:
            np.testing.assert_allclose(ptr, probe_to_reference(
                s["theta_deg"][k], s["r_mm"][k], s["psi_deg"][k], s["z_mm"][k]), atol=1e-12)
    only = export_slicer(folder, tmp_path / ("tracked-" + name), tracked_only=True)
    assert only.n_frames == only.n_valid == 5 and not only.invalid
    assert [f["index"] for f in only.skipped] == [3, 4, 8]
    header, pixels = _read(tmp_path / ("tracked-" + name))
    assert [int(_frame_fields(header, k)["FrameNumber"]) for k in range(5)] == [1, 2, 5, 6, 7]
    with Image.open(s["file"][4]) as im:
        np.testing.assert_array_equal(pixels[2], np.asarray(im))
    assert "Seq_Frame0005_Timestamp" not in header


def test_a_gap_in_the_telemetry_is_no_z_not_an_interpolated_one(sweep, tmp_path):
    tele = sweep / "telemetry.csv"
    lines = tele.read_text().splitlines(keepends=True)
    kept = [ln for ln in lines[1:] if not 1.15 < float(ln.split(",")[0]) < 1.75]
    tele.write_text(lines[0] + "".join(kept))  # a 0.6 s hole in the guide's record
    res = export_slicer(sweep, tmp_path / "a.seq.nrrd")
    assert [f["index"] for f in res.invalid] == [3, 4, 5, 6, 7, 8]
    assert {f["reason"] for f in res.invalid} == {"no telemetry z near its time"}
    header, _ = _read(tmp_path / "a.seq.nrrd")
    assert _frame_fields(header, 1)["ProbeToReferenceTransformStatus"] == "OK"
    assert _frame_fields(header, 8)["ProbeToReferenceTransformStatus"] == "OK"


def test_a_damaged_calibration_record_is_an_error(tmp_path):
    record = calibration_record(off_nominal())
    record["parameters"]["image_to_probe"]["rotation"] = [[1, 0], [0, 1]]
    folder = write_sweep(tmp_path / "s", n=2, calibration=record)
    with pytest.raises(SessionFormatError, match="device_calibration image_to_probe is damaged") \
            as e:
        export_slicer(folder, tmp_path / "a.seq.nrrd")
    assert str(folder / "session.json") in str(e.value)
    assert _no_output(tmp_path)


def test_no_calibration_in_the_session_means_the_nominal_one_and_says_so(tmp_path):
    without = calibration_record(off_nominal())
    without["missing"] = ["image_to_probe"]
    for name, record, says in (("none", None, "the session records no calibration"),
                               ("nominal", {"source": "nominal", "parameters": {}},
                                "no calibration file was in force"),
                               ("partial", without, "file in force had no probe calibration")):
        folder = write_sweep(tmp_path / name, n=3, calibration=record)
        res = export_slicer(folder, tmp_path / f"{name}.seq.nrrd")
        assert res.calibration["nominal"] and res.calibration["source"] == "nominal"
        assert says in res.calibration["description"]
        header, _ = _read(tmp_path / f"{name}.seq.nrrd")
        assert header["SarcoImageToProbe"].startswith("nominal ImageToProbe")
        np.testing.assert_allclose(
            _matrix(_frame_fields(header, 1)["ImageToProbeTransform"]),
            image_to_probe(NOMINAL_IMAGE_TO_PROBE, SPACING, SHAPE[1]), atol=1e-15)
        # and the calibrated session's file differs: the test can tell them apart
        assert not np.allclose(image_to_probe(off_nominal(), SPACING, SHAPE[1]),
                               image_to_probe(NOMINAL_IMAGE_TO_PROBE, SPACING, SHAPE[1]),
                               atol=1e-3)


def test_timestamps_say_what_their_zero_is(tmp_path):
    sim = export_slicer(write_sweep(tmp_path / "a", n=2), tmp_path / "a.seq.mha")
    real = export_slicer(write_sweep(tmp_path / "b", n=2, simulated=False), tmp_path / "b.seq.mha")
    assert "simulated device's clock" in sim.timestamp_zero and "t = 0.5 s" in sim.timestamp_zero
    assert "monotonic clock" in real.timestamp_zero
    assert read_mha(tmp_path / "b.seq.mha")[0]["SarcoTimestamp"] == real.timestamp_zero


def test_progress_and_cancel(sweep, tmp_path):
    seen = []
    export_slicer(sweep, tmp_path / "a.seq.nrrd", progress=lambda s, f: seen.append(f))
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) >= 3
    asked = []
    with pytest.raises(ExportCancelled):
        export_slicer(sweep, tmp_path / "b.seq.nrrd",
                      cancelled=lambda: asked.append(1) or len(asked) > 4)
    assert not (tmp_path / "b.seq.nrrd").exists() and not (tmp_path / "b.seq.nrrd.part").exists()


# --- bad inputs: one clear line, and no file that looks complete ---------------------------
def _no_output(folder):
    return [p.name for p in folder.iterdir() if ".seq." in p.name] == []


def test_not_a_session(tmp_path):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    (tmp_path / "empty").mkdir()
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.txt").write_text("hi")
    for folder, says in ((tmp_path / "empty", "not a session folder"),
                         (tmp_path / "notes", "not a session folder"),
                         (tmp_path / "missing", "not a folder")):
        with pytest.raises(SessionFormatError, match=says) as e:
            export_slicer(folder, out_dir / "x.seq.nrrd")
        assert str(folder) in str(e.value) and "\n" not in str(e.value)
    assert _no_output(out_dir)


def test_a_missing_or_damaged_frame_is_an_error_and_writes_nothing(sweep, tmp_path):
    out = tmp_path / "old.seq.nrrd"
    out.write_bytes(b"the previous export")
    png = sweep / "frames" / "frame_000004.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n broken")
    with pytest.raises(SessionFormatError, match="frame cannot be read") as e:
        export_slicer(sweep, out)
    assert str(png) in str(e.value)
    assert out.read_bytes() == b"the previous export"  # untouched
    png.unlink()
    with pytest.raises(SessionFormatError, match="frame file is missing") as e:
        export_slicer(sweep, tmp_path / "new.seq.mha")
    assert str(png) in str(e.value) and "frame 4" in str(e.value)
    assert [p.name for p in tmp_path.iterdir() if ".seq." in p.name] == ["old.seq.nrrd"]


def test_frames_of_different_sizes_are_an_error(sweep, tmp_path):
    Image.fromarray(np.zeros((10, 16), np.uint8)).save(sweep / "frames" / "frame_000007.png")
    with pytest.raises(SessionFormatError, match="one size") as e:
        export_slicer(sweep, tmp_path / "x.seq.nrrd")
    assert "frame_000007.png" in str(e.value)
    assert _no_output(tmp_path)


def test_bad_out(sweep, tmp_path):
    cases = [(tmp_path / "nowhere" / "x.seq.nrrd", f"no folder {tmp_path / 'nowhere'}"),
             (tmp_path / "x.nii", "must end in .seq.nrrd or .seq.mha"),
             (tmp_path / ".seq.nrrd", "must end in"),
             (tmp_path / "dir.seq.nrrd", "is a folder")]
    (tmp_path / "dir.seq.nrrd").mkdir()
    (tmp_path / "file").write_text("x")
    cases.append((tmp_path / "file" / "x.seq.mha", "is a file, not a folder"))
    for out, says in cases:
        with pytest.raises(SarcoError, match=says):
            export_slicer(sweep, out)
    assert output_format("A.SEQ.NRRD") == "nrrd" and output_format("a.mha") == "mha"


@pytest.fixture
def tiny_disk(tmp_path):
    """A tmpfs of 8 KiB: too small for a sweep."""
    with tmpfs(tmp_path / "disk", "size=8k") as d:
        yield d


@pytest.mark.parametrize("name", FORMATS)
def test_a_full_disk_leaves_no_file(tmp_path, tiny_disk, name):
    folder = write_sweep(tmp_path / "big", n=40)  # 40 × 24 × 16 px and the header: 36 KB
    with pytest.raises(SarcoError, match="No space left on device") as e:
        export_slicer(folder, tiny_disk / name)
    assert str(e.value).startswith(f"cannot write {tiny_disk / name}: ")
    assert list(tiny_disk.iterdir()) == []
