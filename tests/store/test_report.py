"""The session's PDF report (store/report.py): rendered by poppler and read back as a person
would — pages as images, text as pdftotext finds it — on small layered sessions that two
clinicians measured with known thicknesses (tests/store/report_tools.py)."""

import pytest

from sarco_gui.errors import SarcoError, SessionFormatError
from sarco_gui.records import SessionStarted
from sarco_gui.store.measurements import MeasurementBook, read_measurements, read_outlines
from sarco_gui.store.panorama_file import make_panorama
from sarco_gui.store.reliability import csa_reliability, session_reliability
from sarco_gui.store.report import ReportCancelled, render_report
from sarco_gui.store.session import SessionWriter
from tests.store.report_tools import (
    ADA,
    BEN,
    OPERATOR,
    SUBJECT,
    fill,
    ink,
    measured_session,
    pdf_pages,
    pdf_text,
)
from tests.store.report_tools import small_disk as _small_disk


@pytest.fixture
def small_disk(tmp_path):
    yield from _small_disk(tmp_path)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """One measured session with a panorama, its report, and that report's text."""
    d = tmp_path_factory.mktemp("report")
    folder = measured_session(d / "20261220-100000_PX-7731_abc123")
    make_panorama(folder, outlines=False)
    for who, extra in ((ADA, 0.0), (BEN, 1.0)):  # rectangles on the panorama, in mm
        book = MeasurementBook(folder, who)
        book.add_outline("rectus femoris", [(-5, 40), (5, 40), (5, 60 + 2 * extra),
                                            (-5, 60 + 2 * extra)])  # 2.00 / 2.20 cm²
        book.add_outline("subcutaneous fat", [(-5, 62), (0, 62), (0, 82 + extra),
                                              (-5, 82 + extra)])  # 1.00 / 1.05 cm²
    progress = []
    res = render_report(folder, d / "out.pdf", progress=lambda s, f: progress.append((s, f)))
    return folder, res, pdf_text(res.path), progress


def test_the_pdf_opens_and_every_page_renders_with_content(report, tmp_path):
    folder, res, _, progress = report
    assert res.path.read_bytes()[:5] == b"%PDF-" and res.bytes == res.path.stat().st_size
    pages = pdf_pages(res.path, tmp_path)
    assert len(pages) == res.pages >= 4
    for png in pages:
        assert ink(png) > 0.01, f"{png.name} is blank"
    assert max(ink(p) for p in pages) > 0.08  # the frames and the panorama are pictures
    fractions = [f for _, f in progress]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert not list(res.path.parent.glob("*.part"))


def test_the_text_names_the_subject_operators_sites_and_their_numbers(report):
    folder, res, text, _ = report
    for want in (f"Subject {SUBJECT}", OPERATOR, ADA, BEN, "subcutaneous fat",
                 "rectus femoris", "SIMULATED SCAN", f"Page 1 of {res.pages}",
                 f"Page {res.pages} of {res.pages}", "abc123"):
        assert want in text, want
    # Table 4, worked out by hand in measured_session: rectus femoris 15.20 / 15.27 mm
    # (SD 0.95 each), average 15.23; fat 5.40 / 5.53, average 5.47
    assert f"{ADA} 6 15.20 0.95" in text and f"{BEN} 6 15.27 0.95" in text
    assert "Average 12 15.23 0.95" in text
    assert f"{ADA} 6 5.40 0.18" in text and "Average 12 5.47" in text
    rel = session_reliability(read_measurements(folder)[0])
    assert f"all sites 2 12 of 12 {rel.icc2_1.value:.3f}" in text
    assert f"{rel.sem:.2f} {rel.mdc95:.2f}" in text
    assert "15.23 ± 0.95" in text  # the results on page 1
    # the profile (10 of 12 frames have the deep aponeurosis) and the panorama
    assert "found on 10 of 12 frames" in text
    assert "12 of 12 frames compounded" in text
    assert "None: every file of the session was read in full." in text
    # the cross-sectional areas outlined on the panorama: RF 2.00 / 2.20, fat 1.00 / 1.05 cm²
    assert f"rectus femoris {ADA} 1 2.00" in text and f"{BEN} 1 2.20" in text
    assert "Average (2) 2 2.10 0.14" in text and "Average (2) 2 1.02 0.04" in text
    assert "rectus femoris 2.10 ± 0.14 cm² (2 operators)" in text  # page 1
    csa = csa_reliability(read_outlines(folder)[0])
    assert f"CSA: all regions 2 2 of 2 {csa.icc2_1.value:.3f}" in text
    assert "2 outline(s) from the measurement book" not in text  # 4 of them
    assert "4 outline(s) from the measurement book" in text


def test_representative_frames_are_spread_over_theta_among_the_measured(report):
    _, res, text, _ = report
    assert res.frames_shown == [1, 3, 5, 7]  # of the measured 1, 2, 3, 5, 6, 7, by θ
    for index in res.frames_shown:
        assert f"Frame {index} · θ" in text


def test_a_damaged_frame_is_named_and_another_shown_in_its_place(tmp_path):
    folder = measured_session(tmp_path / "s")
    frame = folder / "frames" / "frame_000003.png"  # measured by both: 4 measurements
    data = frame.read_bytes()
    frame.write_bytes(data[: len(data) // 2])
    (folder / "frames" / "frame_000011.png").unlink()
    res = render_report(folder, tmp_path / "r.pdf")
    assert 3 not in res.frames_shown and len(res.frames_shown) == 4
    text = pdf_text(res.path)
    assert "2 of 12 frames cannot be read: frame 3 (frames/frame_000003.png): damaged" in text
    assert ("4 measurement(s) on it are in the statistics but cannot be shown; frame 11 "
            "(frames/frame_000011.png): the file is missing") in text
    assert f"{ADA} 6 15.20 0.95" in text  # the statistics keep frame 3's measurements
    assert "Data problems" in text and "listed in full on the last page" in text
    assert any("frame 3" in p for p in res.problems)


def test_a_session_without_measurements_still_has_a_report(tmp_path):
    from tests import layered

    folder = layered.write_session(tmp_path / "s", subject=SUBJECT)
    res = render_report(folder, tmp_path / "r.pdf")
    text = pdf_text(res.path)
    assert "No thickness has been measured on this session yet" in text
    assert "No automatic profile in this session" in text and res.n_measurements == 0
    assert len(pdf_pages(res.path, tmp_path / "png")) == res.pages


def test_what_the_report_cannot_do_without_is_one_clear_error(tmp_path):
    folder = measured_session(tmp_path / "s", profile=False)
    with pytest.raises(SessionFormatError, match="not a session folder"):
        render_report(tmp_path, tmp_path / "r.pdf")
    with pytest.raises(SarcoError, match="no folder"):
        render_report(folder, tmp_path / "missing" / "r.pdf")
    with pytest.raises(SarcoError, match="is a folder"):
        render_report(folder, tmp_path)
    meta = (folder / "session.json").read_text()
    (folder / "session.json").write_text(meta[: len(meta) // 2])
    with pytest.raises(SessionFormatError, match="session.json is damaged .*a report needs "
                       "the subject"):
        render_report(folder, tmp_path / "r.pdf")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]


def test_a_session_still_being_recorded_is_refused(tmp_path):
    w = SessionWriter(tmp_path / "s")
    try:
        w(SessionStarted(0.0, "abc", {"subject": SUBJECT, "operator": OPERATOR}))
        with pytest.raises(SessionFormatError, match="still recording"):
            render_report(tmp_path / "s", tmp_path / "r.pdf")
    finally:
        w.close()
    assert not (tmp_path / "r.pdf").exists()


def test_cancelling_writes_nothing_and_keeps_an_older_report(tmp_path):
    folder = measured_session(tmp_path / "s", profile=False)
    out = tmp_path / "r.pdf"
    out.write_bytes(b"%PDF- the report made yesterday")
    calls = []

    def cancelled():
        calls.append(1)
        return len(calls) > 6

    with pytest.raises(ReportCancelled):
        render_report(folder, out, cancelled=cancelled)
    assert out.read_bytes() == b"%PDF- the report made yesterday"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.pdf", "s"]


def test_a_full_disk_leaves_no_file_and_keeps_the_previous_report(tmp_path, small_disk):
    folder = measured_session(tmp_path / "s", profile=False)
    out = small_disk / "report.pdf"
    first = render_report(folder, out, n_frames=1)  # fits: about 0.2 MB
    before = out.read_bytes()
    fill(small_disk, 64 * 1024)
    with pytest.raises(SarcoError, match=r"report.pdf: cannot write the report \(No space "
                       r"left on device\); nothing was left there"):
        render_report(folder, out, n_frames=1)
    assert out.read_bytes() == before and first.bytes == len(before)
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler.bin", "report.pdf"]
    out.unlink()  # and no report before: none after
    fill(small_disk, 64 * 1024, "filler2.bin")
    with pytest.raises(SarcoError, match="No space left on device"):
        render_report(folder, out, n_frames=1)
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler.bin", "filler2.bin"]


def test_a_twin_scan_reports_its_devices_calibration_fit_and_force(session_copy, tmp_path):
    """The shared short twin scan (tests/conftest.py): what layered sessions lack."""
    import csv
    import json

    import numpy as np

    meta = json.loads((session_copy / "session.json").read_text())
    res = render_report(session_copy, tmp_path / "r.pdf", n_frames=2)
    text = pdf_text(res.path)
    assert len(pdf_pages(res.path, tmp_path / "png")) == res.pages
    for d in meta["devices"]:  # (a long driver wraps in its cell: its first words)
        assert f"{d['device']} {' '.join(d['driver'].split()[:4])}" in text
        assert d["state"] in text
    fit = meta["fit"]  # its caption and the force plot's, side by side on page 2
    left, right = (pdf_text(res.path, page=2, half=h) for h in ("left", "right"))
    assert (f"{fit['n_points']} surface points from the camera, {len(fit['arcs'])} arcs "
            f"fitted ({fit['method']}); RMS error {fit['rms_error_mm']:.2f} mm") in left
    cal = meta["device_calibration"]
    assert f"Source: {cal['source']}" in text
    with open(session_copy / "telemetry.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["state"] == "Sweep"]
    force = np.array([float(r["force_n"]) for r in rows])
    assert (f"Radial contact force during the sweep {force.mean():.2f} ± {force.std():.2f} N"
            in text)
    assert "Radial contact force Fr (gravity-compensated) and its set point" in right
    assert "No measurement on this frame." in text and len(res.frames_shown) == 2
