"""What Orthanc 1.10 cannot be made to do, against pynetdicom's own storage SCP (a real DICOM
server on a loopback port, another implementation than ours): refuse a SOP class at the
association, answer a C-STORE with a failure or "out of resources" status, come up only after
the first attempt. (Orthanc 1.10 has no setting that refuses a storage SOP class, and its Lua
C-STORE filter discards an instance but still answers 0x0000.)"""

from __future__ import annotations

import json
import threading
import time

import pytest

from sarco_gui.cli import main
from sarco_gui.store.dicom_export import SECONDARY_CAPTURE, US_MULTIFRAME, export_session
from sarco_gui.store.pacs import PacsAddress, PacsError, send_files
from tests.orthanc import free_port
from tests.store.dicom_helpers import session_with_results

pynetdicom = pytest.importorskip("pynetdicom")

VERIFICATION = "1.2.840.10008.1.1"


class Scp:
    """A storage SCP that accepts ``sop_classes`` and answers each C-STORE with the next of
    ``statuses`` (then 0x0000); what it stored is in ``stored``."""

    def __init__(self, sop_classes, statuses=(), port=None):
        self.port = port or free_port()
        self.sop_classes, self.statuses = list(sop_classes), list(statuses)
        self.stored: list[str] = []
        self.server = None

    def start(self):
        from pynetdicom import AE, evt

        ae = AE(ae_title="NARROW")
        for uid in [VERIFICATION, *self.sop_classes]:
            ae.add_supported_context(uid, ["1.2.840.10008.1.2.1", "1.2.840.10008.1.2"])

        def on_store(event):
            status = self.statuses.pop(0) if self.statuses else 0x0000
            if status == 0x0000:
                self.stored.append(str(event.request.AffectedSOPInstanceUID))
            return status

        self.server = ae.start_server(("127.0.0.1", self.port), block=False,
                                      evt_handlers=[(evt.EVT_C_STORE, on_store)])
        return self

    def stop(self):
        if self.server is not None:
            self.server.shutdown()


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("scp")
    session = session_with_results(d / "20261220-101500_subj_abc")
    return session, export_session(session, d / "dicom")


@pytest.fixture
def scp(request):
    servers = []

    def make(*args, **kw):
        s = Scp(*args, **kw).start()
        servers.append(s)
        return s
    yield make
    for s in servers:
        s.stop()


def pacs(port):
    return PacsAddress("127.0.0.1", port, "NARROW", timeout_s=5)


def test_a_sop_class_the_pacs_refuses_is_reported_and_the_rest_stored(exported, scp, capsys):
    session, res = exported
    server = scp([US_MULTIFRAME])
    assert main(["send", str(res.out_dir), "--pacs", f"127.0.0.1:{server.port}", "--aet",
                 "NARROW", "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    by_file = {f["file"]: f for f in report["files"]}
    assert by_file["ultrasound.dcm"]["stored"]
    for name in ("panorama.dcm", "measurements.dcm"):
        assert not by_file[name]["stored"]
        assert "presentation context rejected" in by_file[name]["message"]
        assert by_file[name]["attempts"] == 0  # refused for good: not tried again
    assert "Secondary Capture Image Storage" in by_file["panorama.dcm"]["message"]
    assert server.stored == [res.files[0].sop_instance_uid]
    # the printed report says it too, file by file
    assert main(["send", str(res.out_dir), "--pacs", f"127.0.0.1:{server.port}", "--aet",
                 "NARROW"]) == 1
    out = capsys.readouterr().out
    assert "1 of 3 files stored" in out and "panorama.dcm: NOT STORED" in out


def test_a_pacs_that_accepts_none_of_them_is_one_line(exported, scp, capsys):
    session, res = exported
    server = scp([])  # verification only
    assert main(["send", str(res.out_dir), "--pacs", f"127.0.0.1:{server.port}", "--aet",
                 "NARROW"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "accepted none of the SOP classes" in err


def test_out_of_resources_is_retried_in_a_new_association(exported, scp):
    _, res = exported
    server = scp([US_MULTIFRAME, SECONDARY_CAPTURE, res.files[2].sop_class_uid],
                 statuses=[0xA700])
    report = send_files([f.path for f in res.files], pacs(server.port), retry_wait_s=0.05)
    assert report.ok and report.associations == 2
    assert [o.attempts for o in report.outcomes] == [2, 1, 1]
    assert sorted(server.stored) == sorted(f.sop_instance_uid for f in res.files)


def test_a_failure_status_is_not_retried(exported, scp):
    _, res = exported
    server = scp([US_MULTIFRAME, SECONDARY_CAPTURE, res.files[2].sop_class_uid],
                 statuses=[0xC000])
    report = send_files([f.path for f in res.files], pacs(server.port), retry_wait_s=0.05)
    first = report.outcomes[0]
    assert not first.stored and first.attempts == 1 and first.status == 0xC000
    assert "refused by the PACS (status 0xC000" in first.message
    assert [o.stored for o in report.outcomes] == [False, True, True]
    assert report.associations == 1


def test_a_pacs_that_comes_up_during_the_retries_gets_everything(exported, scp):
    _, res = exported
    port = free_port()
    classes = [US_MULTIFRAME, SECONDARY_CAPTURE, res.files[2].sop_class_uid]
    started = []
    timer = threading.Timer(0.3, lambda: started.append(scp(classes, port=port)))
    timer.start()
    t0 = time.monotonic()
    try:
        report = send_files([f.path for f in res.files], pacs(port), retries=3,
                            retry_wait_s=0.25)
    finally:
        timer.join()
    assert report.ok and time.monotonic() - t0 >= 0.25
    assert all(o.attempts == 1 for o in report.outcomes)
    assert len(started[0].stored) == 3


def test_bad_addresses_and_titles_are_one_line(exported, capsys):
    session, _ = exported
    for args, message in (
        (["--pacs", "host:0", "--aet", "A"], "the port must be within 1"),
        (["--pacs", "host:x", "--aet", "A"], "is not a number"),
        (["--pacs", "127.0.0.1:104", "--aet", "A" * 17], "at most 16 characters"),
        (["--pacs", "127.0.0.1:104", "--aet", "A", "--calling-aet", "B\\C"], "backslash"),
        (["--pacs", "no-such-host.invalid:104", "--aet", "A", "--retries", "0"],
         "is not known"),
    ):
        assert main(["send", str(session), *args]) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, (args, err)
    with pytest.raises(PacsError, match="nothing to send"):
        send_files([], pacs(104))


class _Rejector:
    """A PACS that answers every A-ASSOCIATE-RQ with an A-ASSOCIATE-RJ (permanent, service user,
    called AE title not recognised) and closes the connection at once, as Orthanc does."""

    RJ = bytes([0x03, 0x00, 0, 0, 0, 4, 0x00, 0x01, 0x01, 0x07])

    def __init__(self):
        import socket

        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.sock.settimeout(0.2)
        self.stopped = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stopped.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            with conn:
                conn.settimeout(2.0)
                try:
                    head = conn.recv(6)
                except OSError:
                    continue
                if head[:1] == b"\x01":  # the A-ASSOCIATE-RQ (the first probe sends nothing)
                    conn.sendall(self.RJ)

    def stop(self):
        self.stopped.set()
        self.thread.join(timeout=2)
        self.sock.close()


def test_a_rejection_is_said_even_when_the_pacs_closes_before_pynetdicom_looks(
        exported, monkeypatch):
    # pynetdicom 3.0's requestor thread, slow (a loaded machine), finds the socket the PACS
    # closed after its A-ASSOCIATE-RJ and "aborts" without reading the reply: our send must
    # still say it was rejected and why (seen in the suite against Orthanc under load).
    from pynetdicom import acse

    send_request = acse.ACSE.send_request

    def slow(self, *a, **kw):
        send_request(self, *a, **kw)
        time.sleep(0.5)

    monkeypatch.setattr(acse.ACSE, "send_request", slow)
    _, res = exported
    pacs_rj = _Rejector()
    try:
        with pytest.raises(PacsError, match="rejected the association: Called AE title not "
                                            "recognised"):
            send_files([f.path for f in res.files], pacs(pacs_rj.port))
    finally:
        pacs_rj.stop()
