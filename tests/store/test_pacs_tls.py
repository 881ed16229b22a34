"""``sarco send`` over DICOM TLS to a real Orthanc that requires a client certificate (one
process for this module). The certificates are made here with openssl: a test CA, Orthanc's
certificate for 127.0.0.1, our client certificate; and a second CA nobody trusts."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from sarco_gui.cli import main
from tests.orthanc import Orthanc, need
from tests.store.dicom_helpers import session_with_results

AET = "ORTHANCTLS"


def _openssl(*args, cwd):
    subprocess.run([need(shutil.which("openssl"), "openssl", "openssl"), *args], cwd=cwd,
                   check=True, capture_output=True, timeout=60)


def _ca(d, name):
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj",
             f"/CN={name}", "-keyout", f"{name}.key", "-out", f"{name}.crt", cwd=d)


def _signed(d, name, ca, san=None):
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", f"/CN={name}", "-keyout",
             f"{name}.key", "-out", f"{name}.csr", cwd=d)
    ext = []
    if san:
        (d / f"{name}.ext").write_text(f"subjectAltName={san}\n")
        ext = ["-extfile", f"{name}.ext"]
    _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.crt", "-CAkey", f"{ca}.key",
             "-CAcreateserial", "-days", "2", "-out", f"{name}.crt", *ext, cwd=d)


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    _ca(d, "testca")
    _ca(d, "otherca")
    _signed(d, "server", "testca", san="IP:127.0.0.1,DNS:localhost")
    _signed(d, "client", "testca")
    return d


@pytest.fixture(scope="module")
def orthanc(tmp_path_factory, certs):
    server = Orthanc(tmp_path_factory.mktemp("orthanc-tls"), AET, tls={
        "DicomTlsCertificate": str(certs / "server.crt"),
        "DicomTlsPrivateKey": str(certs / "server.key"),
        "DicomTlsTrustedCertificates": str(certs / "testca.crt"),
        "DicomTlsRemoteCertificateRequired": True,
    }).start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    return session_with_results(tmp_path_factory.mktemp("tls") / "20261220-101500_subj_abc",
                                panorama=False)


def send(orthanc, session, *tls):
    return ["send", str(session), "--pacs", f"127.0.0.1:{orthanc.dicom_port}", "--aet", AET,
            "--retries", "0", "--timeout", "10", *map(str, tls)]


def test_a_session_is_stored_over_mutual_tls(orthanc, session, certs, capsys):
    assert main(send(orthanc, session, "--tls-ca", certs / "testca.crt", "--tls-cert",
                     certs / "client.crt", "--tls-key", certs / "client.key",
                     "--json")) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_stored"] == 2 and "(TLS)" in report["pacs"]
    us = orthanc.instance(report["files"][0]["sop_instance_uid"])
    assert int(orthanc.get(f"/instances/{us}/simplified-tags")["NumberOfFrames"]) == 12


@pytest.mark.parametrize("tls, message", [
    # a PACS certificate we do not trust
    (("--tls-ca", "otherca.crt"), "certificate is not trusted"),
    # no client certificate: Orthanc hangs up after the handshake
    (("--tls-ca", "testca.crt"), "does it want a client certificate"),
    ((), "a port that wants TLS"),  # plain DICOM to a TLS port
])
def test_tls_that_cannot_work_is_one_line(orthanc, session, certs, capsys, tls, message):
    args = [certs / a if a.endswith(".crt") else a for a in tls]
    assert main(send(orthanc, session, *args)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert f"127.0.0.1:{orthanc.dicom_port}" in err


def test_a_bad_certificate_file_is_named_before_connecting(session, tmp_path, capsys):
    junk = tmp_path / "junk.pem"
    junk.write_text("not a certificate")
    assert main(["send", str(session), "--pacs", "127.0.0.1:1", "--aet", AET,
                 "--tls-cert", str(junk)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--tls-cert" in err and str(junk) in err
    assert main(["send", str(session), "--pacs", "127.0.0.1:1", "--aet", AET,
                 "--tls-ca", str(tmp_path / "missing.pem")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such file" in err
