"""``sarco send`` to a real Orthanc (one process for this module, loopback ports, stopped by
its PID), read back through Orthanc's REST API: the number of frames, the spacing, the
identifiers; an association Orthanc rejects and a PACS that is not there, each one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sarco_gui.cli import main
from sarco_gui.store.dicom_export import export_session
from sarco_gui.store.pacs import PacsAddress, PacsError, echo, send_files
from tests.layered import SPACING, frame_image
from tests.orthanc import Orthanc, free_port
from tests.store.dicom_helpers import SUBJECT, session_with_results

AET = "ORTHANCTEST"


@pytest.fixture(scope="module")
def orthanc(tmp_path_factory):
    server = Orthanc(tmp_path_factory.mktemp("orthanc"), AET).start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    return session_with_results(tmp_path_factory.mktemp("pacs") / "20261220-101500_subj_abc")


def send(orthanc, *args) -> list[str]:
    return ["send", *map(str, args), "--pacs", f"127.0.0.1:{orthanc.dicom_port}", "--aet",
            AET, "--retries", "0"]


def test_echo(orthanc):
    ms = echo(PacsAddress("127.0.0.1", orthanc.dicom_port, AET))
    assert 0 < ms < 10_000


def test_a_sent_session_is_read_back_with_its_frames_spacing_and_identifiers(
        orthanc, session, capsys):
    orthanc.delete_all()
    assert main(send(orthanc, session) + ["--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and report["n_stored"] == 3 and report["n_failed"] == 0
    uids = {f["file"]: f["sop_instance_uid"] for f in report["files"]}
    us = orthanc.instance(uids["ultrasound.dcm"])
    assert us is not None
    tags = orthanc.get(f"/instances/{us}/simplified-tags")
    assert int(tags["NumberOfFrames"]) == 12
    assert len(orthanc.get(f"/instances/{us}/frames")) == 12
    (region,) = tags["SequenceOfUltrasoundRegions"]
    assert float(region["PhysicalDeltaX"]) == pytest.approx(SPACING[1] / 10)
    assert float(region["PhysicalDeltaY"]) == pytest.approx(SPACING[0] / 10)
    assert tags["PatientID"] == SUBJECT and tags["StudyID"] == "abc123"
    assert tags["PatientName"] == SUBJECT + "^"
    raw = orthanc.get_bytes(f"/instances/{us}/frames/4/raw")
    np.testing.assert_array_equal(np.frombuffer(raw, np.uint8).reshape(frame_image(4).shape),
                                  frame_image(4))
    # the panorama and the measurements, in the same study
    study = orthanc.get(f"/instances/{us}/study")
    assert study["MainDicomTags"]["StudyID"] == "abc123"
    assert len(orthanc.get(f"/studies/{study['ID']}/instances")) == 3
    sr = orthanc.instance(uids["measurements.dcm"])
    assert orthanc.get(f"/instances/{sr}/simplified-tags")["Modality"] == "SR"
    assert orthanc.instance(uids["panorama.dcm"]) is not None


def test_a_deidentified_send_and_an_export_folder(orthanc, session, tmp_path, capsys):
    orthanc.delete_all()
    assert main(send(orthanc, session) + ["--deidentify", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    us = orthanc.instance(report["files"][0]["sop_instance_uid"])
    tags = orthanc.get(f"/instances/{us}/simplified-tags")
    assert tags["PatientIdentityRemoved"] == "YES"
    assert tags["PatientID"].startswith("DEID-") and tags["StudyID"] == ""
    assert tags["PatientName"] == tags["PatientID"] + "^"
    assert int(tags["NumberOfFrames"]) == 12
    # an export folder is sent as it is
    res = export_session(session, tmp_path / "dicom")
    assert main(send(orthanc, tmp_path / "dicom")) == 0
    out = capsys.readouterr().out
    assert "3 of 3 files stored" in out
    assert orthanc.instance(res.files[0].sop_instance_uid) is not None
    assert len(orthanc.get("/patients")) == 2  # the pseudonymised one and the research ID


def test_an_association_orthanc_rejects_is_one_line(orthanc, session, tmp_path, capsys):
    args = send(orthanc, session)
    args[args.index(AET)] = "NOTORTHANC"
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "rejected the association" in err and "Called AE title not recognised" in err
    with pytest.raises(PacsError, match="rejected the association"):
        send_files([f.path for f in export_session(session, tmp_path / "d").files],
                   PacsAddress("127.0.0.1", orthanc.dicom_port, "NOTORTHANC"))


def test_a_pacs_that_is_not_there_is_one_line_after_the_retries(session, tmp_path, capsys):
    port = free_port()
    assert main(["send", str(session), "--pacs", f"127.0.0.1:{port}", "--aet", AET,
                 "--retries", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Connection refused" in err and "tried 2 times" in err
    assert f"127.0.0.1:{port}" in err
