"""Sending DICOM files to a PACS with pynetdicom: C-ECHO, C-STORE, retries, a report.

:func:`echo` checks that a PACS answers (a TCP connection, an association, a C-ECHO).
:func:`send_files` stores files in one association, and retries what did not get an answer
(a connection refused or dropped, a time-out, a PACS out of resources) in a new association,
``retries`` times, waiting ``retry_wait_s`` (doubled each time) in between; what the PACS
refused for good (an unknown SOP class, a failure status) is not tried again. The
:class:`SendReport` says, file by file, what was stored and what not and why.

Errors that stop everything before anything could be stored — an address that does not
resolve, a connection refused after every retry, an association the PACS rejects (a wrong
called AE title, a calling AE title it does not know), a TLS handshake that fails — raise
:class:`PacsError` with one line naming the PACS and the reason.

TLS (optional, :class:`TlsOptions`): the PACS's certificate is checked against ``ca_file``
(the system's CAs when none is given) and the host name, unless ``verify_hostname`` is off
(a PACS addressed by IP whose certificate names a host); ``cert_file`` and ``key_file`` send
a client certificate for PACSs that require one.

No Qt, no engine: pynetdicom, pydicom and the standard library.
"""

from __future__ import annotations

import logging
import socket
import ssl
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sarco_gui.errors import SarcoError

__all__ = ["DEFAULT_CALLING_AET", "PacsAddress", "PacsError", "SendReport", "StoreOutcome",
           "TlsOptions", "check_aet", "echo", "parse_address", "send_files"]

log = logging.getLogger(__name__)

DEFAULT_CALLING_AET = "SARCO"
VERIFICATION = "1.2.840.10008.1.1"
TRANSFER_SYNTAXES = ("1.2.840.10008.1.2.1", "1.2.840.10008.1.2")  # explicit, implicit LE

# C-STORE statuses (PS3.4 Annex B.2.3, PS3.7 C)
_WARNINGS = {0xB000: "coercion of data elements", 0xB007: "data set does not match SOP class",
             0xB006: "elements discarded"}
_RETRYABLE = range(0xA700, 0xA800)  # refused: out of resources


class PacsError(SarcoError):
    """A PACS cannot be reached or refuses us; one line naming it and the reason."""


def check_aet(aet: str, what: str) -> str:
    """An AE title as DICOM allows it: 1–16 characters of printable ASCII, no backslash, not
    only spaces. Raises PacsError naming ``what`` (the option) otherwise."""
    a = str(aet)
    if not a.strip():
        raise PacsError(f"{what}: an AE title cannot be empty")
    if len(a) > 16:
        raise PacsError(f"{what} {a!r}: an AE title has at most 16 characters")
    if any(not (32 <= ord(c) < 127) or c == "\\" for c in a):
        raise PacsError(f"{what} {a!r}: an AE title is printable ASCII without a backslash")
    return a.strip()


def parse_address(text: str, what: str = "--pacs") -> tuple[str, int]:
    """``HOST:PORT`` (``[IPv6]:PORT`` too) as (host, port)."""
    t = str(text).strip()
    if t.startswith("["):
        host, sep, rest = t[1:].partition("]")
        port_text = rest[1:] if rest.startswith(":") else None
    else:
        host, sep, port_text = t.rpartition(":")
        sep = sep or None
    if not host or not port_text or not sep:
        raise PacsError(f"{what} {text!r}: expected HOST:PORT (e.g. pacs.example.org:104)")
    try:
        port = int(port_text)
    except ValueError:
        raise PacsError(f"{what} {text!r}: the port {port_text!r} is not a number") from None
    if not 1 <= port <= 65535:
        raise PacsError(f"{what} {text!r}: the port must be within 1 … 65535")
    return host, port


@dataclass(frozen=True)
class TlsOptions:
    ca_file: Path | None = None  # the CA (or the PACS's own certificate) to trust
    cert_file: Path | None = None  # our client certificate (PEM), for mutual TLS
    key_file: Path | None = None  # its private key (PEM); default: in cert_file
    verify_hostname: bool = True

    def context(self) -> ssl.SSLContext:
        try:
            ctx = ssl.create_default_context(ssl.Purpose.SERVER_AUTH,
                                             cafile=str(self.ca_file) if self.ca_file else None)
        except (OSError, ssl.SSLError) as exc:
            raise PacsError(f"--tls-ca {self.ca_file}: cannot be read as PEM certificates "
                            f"({_ssl_reason(exc)})") from None
        ctx.check_hostname = self.verify_hostname
        if self.cert_file is not None:
            try:
                ctx.load_cert_chain(str(self.cert_file),
                                    str(self.key_file) if self.key_file else None)
            except (OSError, ssl.SSLError) as exc:
                raise PacsError(f"--tls-cert {self.cert_file}: cannot load the client "
                                f"certificate and key ({_ssl_reason(exc)})") from None
        return ctx


def _ssl_reason(exc: BaseException) -> str:
    return getattr(exc, "reason", None) or getattr(exc, "strerror", None) or str(exc)


@dataclass(frozen=True)
class PacsAddress:
    host: str
    port: int
    called_aet: str
    calling_aet: str = DEFAULT_CALLING_AET
    tls: TlsOptions | None = None
    timeout_s: float = 30.0

    def __post_init__(self) -> None:
        check_aet(self.called_aet, "--aet")
        check_aet(self.calling_aet, "--calling-aet")

    def __str__(self) -> str:
        tls = " (TLS)" if self.tls else ""
        return f"{self.called_aet}@{self.host}:{self.port}{tls}"


@dataclass
class StoreOutcome:
    file: str
    sop_class_uid: str
    sop_instance_uid: str
    stored: bool = False
    status: int | None = None  # the C-STORE status, None when no answer came
    message: str = "not sent"
    attempts: int = 0

    def as_dict(self) -> dict:
        return {"file": self.file, "sop_class_uid": self.sop_class_uid,
                "sop_instance_uid": self.sop_instance_uid, "stored": self.stored,
                "status": None if self.status is None else f"0x{self.status:04X}",
                "message": self.message, "attempts": self.attempts}


@dataclass
class SendReport:
    pacs: str
    outcomes: list[StoreOutcome] = field(default_factory=list)
    associations: int = 0
    echo_ms: float | None = None
    cancelled: bool = False

    @property
    def stored(self) -> list[StoreOutcome]:
        return [o for o in self.outcomes if o.stored]

    @property
    def failed(self) -> list[StoreOutcome]:
        return [o for o in self.outcomes if not o.stored]

    @property
    def ok(self) -> bool:
        return bool(self.outcomes) and not self.failed

    def as_dict(self) -> dict:
        return {"pacs": self.pacs, "ok": self.ok, "n_stored": len(self.stored),
                "n_failed": len(self.failed), "associations": self.associations,
                "cancelled": self.cancelled,
                "echo_ms": self.echo_ms, "files": [o.as_dict() for o in self.outcomes]}


# --- the connection -----------------------------------------------------------------------------
def _probe(pacs: PacsAddress, timeout: float) -> None:
    """A TCP connection, to name why a PACS cannot be reached (refused, no route, no such
    host, time-out) — pynetdicom only says that it could not connect."""
    try:
        with socket.create_connection((pacs.host, pacs.port), timeout=timeout) as sock:
            if pacs.tls is not None:  # the handshake alone, to name why it fails
                ctx = pacs.tls.context()
                with ctx.wrap_socket(sock, server_hostname=pacs.host):
                    pass
    except ssl.SSLCertVerificationError as exc:
        raise PacsError(f"{pacs}: the TLS handshake failed: the PACS's certificate is not "
                        f"trusted ({exc.verify_message}; --tls-ca names what to trust)") \
            from None
    except ssl.SSLError as exc:
        raise PacsError(f"{pacs}: the TLS handshake failed ({_ssl_reason(exc)}); does the "
                        "PACS speak TLS on this port?") from None
    except socket.gaierror as exc:
        raise _Unreachable(f"the host {pacs.host!r} is not known ({exc.strerror})",
                           permanent=True) from None
    except TimeoutError:
        raise _Unreachable(f"no answer within {timeout:g} s") from None
    except OSError as exc:
        raise _Unreachable(exc.strerror or str(exc)) from None


class _Unreachable(Exception):
    def __init__(self, message: str, permanent: bool = False) -> None:
        super().__init__(message)
        self.permanent = permanent


def _ae(pacs: PacsAddress, sop_classes: Sequence[str]):
    from pynetdicom import AE  # noqa: PLC0415

    ae = AE(ae_title=pacs.calling_aet)
    ae.acse_timeout = pacs.timeout_s
    ae.dimse_timeout = pacs.timeout_s
    ae.network_timeout = pacs.timeout_s
    ae.connection_timeout = pacs.timeout_s
    for uid in dict.fromkeys(sop_classes):
        ae.add_requested_context(uid, list(TRANSFER_SYNTAXES))
    return ae


def _associate(pacs: PacsAddress, sop_classes: Sequence[str]):
    """An established association, or _Unreachable (retry) / PacsError (do not)."""
    from pynetdicom import evt  # noqa: PLC0415

    _probe(pacs, min(pacs.timeout_s, 10.0))
    seen: dict = {}

    def on_acse(event) -> None:
        prim = getattr(event, "primitive", None)
        if prim is not None and hasattr(prim, "result"):
            seen["rsp"] = prim

    def on_pdu(event) -> None:
        # The A-ASSOCIATE-RJ as it arrives (the reader's thread). pynetdicom 3.0 loses it when
        # the PACS closes the connection right after it and its own thread is slow to look
        # (`_negotiate_as_requestor` sees the socket closed, "aborts", and never reads the
        # reply queued for it): measured here under the suite's load against Orthanc.
        if type(event.pdu).__name__ == "A_ASSOCIATE_RJ":
            seen["rj"] = event.pdu

    ae = _ae(pacs, sop_classes)
    tls_args = None
    if pacs.tls is not None:
        tls_args = (pacs.tls.context(), pacs.host)
    try:
        assoc = ae.associate(pacs.host, pacs.port, ae_title=pacs.called_aet,
                             tls_args=tls_args, evt_handlers=[(evt.EVT_ACSE_RECV, on_acse),
                                                              (evt.EVT_PDU_RECV, on_pdu)])
    except ssl.SSLError as exc:
        raise PacsError(f"{pacs}: the TLS handshake failed ({_ssl_reason(exc)})") from None
    except OSError as exc:
        raise _Unreachable(exc.strerror or str(exc)) from None
    if assoc.is_established:
        return assoc
    rsp = seen.get("rsp")
    if rsp is None and seen.get("rj") is not None:
        rsp = seen["rj"].to_primitive()  # rejected, though pynetdicom missed it (above)
    if getattr(rsp, "result", None) in (0x01, 0x02):
        why = f"{rsp.reason_str} ({rsp.source_str.lower()})"
        if rsp.result == 0x02:
            raise _Unreachable(f"the PACS rejected the association for now: {why}")
        raise PacsError(f"{pacs}: the PACS rejected the association: {why}; check --aet "
                        "and that the PACS knows our calling AE title")
    if rsp is not None and getattr(rsp, "result", None) == 0:
        raise PacsError(f"{pacs}: the PACS accepted none of the SOP classes offered "
                        f"({', '.join(_name(u) for u in dict.fromkeys(sop_classes))})")
    if pacs.tls is not None:
        raise PacsError(f"{pacs}: no association: the PACS ended the TLS connection (does "
                        "it want a client certificate, --tls-cert, that it trusts?)")
    raise _Unreachable("the connection was accepted but no association came of it (not a "
                       "DICOM port, a port that wants TLS, or the PACS aborted)")


def _name(uid: str) -> str:
    from pydicom.uid import UID  # noqa: PLC0415

    n = UID(uid).name
    return n if n != uid else uid


def echo(pacs: PacsAddress, retries: int = 0, retry_wait_s: float = 1.0) -> float:
    """C-ECHO: the round trip in ms (association included). Raises PacsError."""
    last = ""
    for attempt in range(retries + 1):
        if attempt:
            time.sleep(retry_wait_s * 2 ** (attempt - 1))
        t0 = time.monotonic()
        try:
            assoc = _associate(pacs, [VERIFICATION])
        except _Unreachable as exc:
            last = str(exc)
            if exc.permanent:
                break
            continue
        try:
            status = assoc.send_c_echo()
        finally:
            _close(assoc)
        if status and getattr(status, "Status", None) == 0x0000:
            return (time.monotonic() - t0) * 1000.0
        last = ("no answer to the C-ECHO" if not status else
                f"the C-ECHO failed with status 0x{int(status.Status):04X}")
    tries = f" (tried {retries + 1} times)" if retries else ""
    raise PacsError(f"{pacs}: no DICOM server answers: {last}{tries}")


def _close(assoc) -> None:
    try:
        if assoc.is_established:
            assoc.release()
    except Exception:  # noqa: BLE001 - a release that fails changes nothing we report
        log.debug("release failed", exc_info=True)
        assoc.abort()


# --- storing -------------------------------------------------------------------------------
def _read(path: Path):
    import pydicom  # noqa: PLC0415
    from pydicom.errors import InvalidDicomError  # noqa: PLC0415

    try:
        return pydicom.dcmread(path)
    except (OSError, InvalidDicomError, ValueError, EOFError) as exc:
        raise PacsError(f"{path}: not a readable DICOM file ({exc})") from None


def send_files(paths: Sequence[Path], pacs: PacsAddress, *, retries: int = 2,
               retry_wait_s: float = 1.0,
               progress: Callable[[int, int, str], None] | None = None,
               cancelled: Callable[[], bool] | None = None) -> SendReport:
    """C-STORE every file of ``paths`` (see the module). Raises PacsError when nothing could
    be sent at all (unreachable, rejected); otherwise the report says what was stored.
    ``cancelled()`` is asked before each file: True stops there (what was stored stays
    stored; the rest is reported "not sent: cancelled", ``report.cancelled``)."""
    if not paths:
        raise PacsError(f"{pacs}: nothing to send")
    report = SendReport(pacs=str(pacs))
    heads = []
    for p in paths:
        ds = _read(Path(p))
        try:
            heads.append((Path(p), str(ds.SOPClassUID), str(ds.SOPInstanceUID)))
        except AttributeError:
            raise PacsError(f"{p}: no SOP Class or SOP Instance UID: not a storable DICOM "
                            "instance") from None
    report.outcomes = [StoreOutcome(p.name, c, i) for p, c, i in heads]
    pending = list(range(len(heads)))
    last_error = ""
    for attempt in range(retries + 1):
        if not pending:
            break
        if attempt:
            time.sleep(retry_wait_s * 2 ** (attempt - 1))
        try:
            assoc = _associate(pacs, [heads[k][1] for k in pending])
        except _Unreachable as exc:
            last_error = str(exc)
            if exc.permanent:
                break
            continue
        except PacsError:
            if report.stored:  # an earlier association stored some: report, do not hide it
                for k in pending:
                    report.outcomes[k].message = "the PACS rejected the next association"
                return report
            raise
        report.associations += 1
        try:
            pending, last_error = _store_pending(assoc, heads, pending, report, progress,
                                                 cancelled)
        finally:
            _close(assoc)
        if report.cancelled:
            return report
    if pending:
        if not report.stored and report.associations == 0:
            tries = f" (tried {retries + 1} times)" if retries else ""
            raise PacsError(f"{pacs}: no DICOM server answers: {last_error}{tries}; nothing "
                            "was sent")
        for k in pending:
            o = report.outcomes[k]
            o.message = f"not stored: {last_error or 'no answer'} (after {o.attempts} tries)"
    return report


def _store_pending(assoc, heads, pending, report, progress, cancelled=None):
    accepted = {cx.abstract_syntax for cx in assoc.accepted_contexts}
    still, last_error = [], ""
    for n, k in enumerate(pending):
        path, sop_class, _uid = heads[k]
        o = report.outcomes[k]
        if cancelled is not None and cancelled():
            for j in pending[n:]:
                report.outcomes[j].message = "not sent: cancelled"
            report.cancelled = True
            return [], "cancelled"
        if sop_class not in accepted:
            o.message = f"the PACS does not accept {_name(sop_class)} (presentation context " \
                        "rejected)"
            continue
        if not assoc.is_established:
            still.append(k)
            continue
        if progress:
            progress(n, len(pending), path.name)
        o.attempts += 1
        ds = _read(path)
        try:
            status = assoc.send_c_store(ds)
        except (ValueError, RuntimeError, OSError) as exc:
            still.append(k)
            last_error = f"the association failed ({exc})"
            continue
        if not status or "Status" not in status:
            still.append(k)
            last_error = "the PACS did not answer the C-STORE (time-out or the association " \
                         "was aborted)"
            continue
        code = int(status.Status)
        o.status = code
        comment = str(status.get("ErrorComment", "") or "").strip()
        if code == 0x0000:
            o.stored, o.message = True, "stored"
        elif code in _WARNINGS or 0xB000 <= code <= 0xBFFF:
            o.stored = True
            o.message = f"stored with a warning: {_WARNINGS.get(code, 'warning')}" + (
                f" ({comment})" if comment else "")
        elif code in _RETRYABLE:
            still.append(k)
            last_error = f"the PACS is out of resources (status 0x{code:04X})"
            o.message = last_error
        else:
            o.message = f"refused by the PACS (status 0x{code:04X}" + (
                f": {comment})" if comment else ")")
    return still, last_error


def send_session(session: Path, pacs: PacsAddress, *, deidentify: bool = False,
                 skip_damaged: bool = False, retries: int = 2,
                 check: Callable[[], None] | None = None,
                 export_progress: Callable[[str, float], None] | None = None,
                 progress: Callable[[int, int, str], None] | None = None,
                 cancelled: Callable[[], bool] | None = None) -> tuple[SendReport, int]:
    """Export the session folder as DICOM into a temporary folder (``dicom_export.
    export_session``, ``check()`` and ``export_progress`` passed on), C-STORE every file
    (:func:`send_files`), and remove the temporary files: (the report, frames exported)."""
    import shutil  # noqa: PLC0415
    import tempfile  # noqa: PLC0415

    from sarco_gui.store.dicom_export import export_session  # noqa: PLC0415

    tmp = Path(tempfile.mkdtemp(prefix="sarco-send-"))
    try:
        res = export_session(session, tmp / "dicom", deidentify_files=deidentify,
                             skip_damaged=skip_damaged, check=check,
                             progress=export_progress)
        report = send_files([f.path for f in res.files], pacs, retries=retries,
                            progress=progress, cancelled=cancelled)
        return report, res.n_frames
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

