"""``sarco send SESSION --pacs HOST:PORT --aet AET [--calling-aet AET] [--tls-…] [--json]``.

Exit status: 0 when every file was stored, 1 when some were not (the report says which and
why), 2 when nothing could be sent (a bad argument, an unreachable PACS, a rejected
association, a session that cannot be exported).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["add_parser", "cmd_send"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "send", help="send a session to a PACS (DICOM C-STORE)",
        description="Export SESSION as DICOM (as 'sarco export dicom' does, into a temporary "
        "folder) and store the files in the PACS with C-STORE, after a C-ECHO; what does not "
        "get an answer is retried in a new association. SESSION may also be a folder written "
        "by 'sarco export dicom' (it has export.json): its files are sent as they are. Exit 0 "
        "when every file was stored, 1 when some were not, 2 when nothing could be sent.")
    p.add_argument("session", metavar="SESSION", type=Path,
                   help="session folder, or a folder written by 'sarco export dicom'")
    p.add_argument("--pacs", required=True, metavar="HOST:PORT", help="the PACS's address")
    p.add_argument("--aet", required=True, metavar="AET", help="the PACS's (called) AE title")
    p.add_argument("--calling-aet", default=None, metavar="AET",
                   help="our AE title, as the PACS knows it (default SARCO)")
    p.add_argument("--deidentify", action="store_true",
                   help="de-identify before sending (PS3.15 Basic Profile), for a research "
                        "PACS; not with an export folder")
    p.add_argument("--skip-damaged-frames", action="store_true",
                   help="leave out frames that cannot be read instead of refusing")
    tls = p.add_argument_group("TLS (any of these turns it on)")
    tls.add_argument("--tls", action="store_true",
                     help="use TLS, trusting the system's certificate authorities")
    tls.add_argument("--tls-ca", type=Path, metavar="FILE",
                     help="PEM certificate(s) to trust for the PACS (its CA or its own)")
    tls.add_argument("--tls-cert", type=Path, metavar="FILE",
                     help="our client certificate (PEM), for a PACS that asks for one")
    tls.add_argument("--tls-key", type=Path, metavar="FILE",
                     help="the client certificate's private key (PEM; default: in "
                          "--tls-cert)")
    tls.add_argument("--no-verify-hostname", action="store_true",
                     help="accept a PACS certificate that does not name HOST (still checked "
                          "against --tls-ca)")
    p.add_argument("--retries", type=int, default=2, metavar="N",
                   help="new associations for what got no answer (default 2)")
    p.add_argument("--timeout", type=float, default=30.0, metavar="S",
                   help="seconds to wait for the PACS at each step (default 30)")
    p.add_argument("--echo", action="store_true",
                   help="only check the PACS with a C-ECHO; send nothing")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--operator", metavar="NAME", default=None,
                   help="who is sending, for the catalog's audit trail (default: the login name)")
    p.set_defaults(func=cmd_send)


def _address(args):
    from sarco_gui.store.pacs import (  # noqa: PLC0415
        DEFAULT_CALLING_AET,
        PacsAddress,
        PacsError,
        TlsOptions,
        parse_address,
    )

    host, port = parse_address(args.pacs)
    tls = None
    if args.tls or args.tls_ca or args.tls_cert or args.tls_key or args.no_verify_hostname:
        for opt, path in (("--tls-ca", args.tls_ca), ("--tls-cert", args.tls_cert),
                          ("--tls-key", args.tls_key)):
            if path is not None and not path.is_file():
                raise PacsError(f"{opt} {path}: no such file")
        if args.tls_key and not args.tls_cert:
            raise PacsError("--tls-key needs --tls-cert (the certificate it belongs to)")
        tls = TlsOptions(args.tls_ca, args.tls_cert, args.tls_key,
                         verify_hostname=not args.no_verify_hostname)
        tls.context()  # a bad certificate file is said now, before any connection
    if args.retries < 0 or args.retries > 10:
        raise PacsError(f"--retries {args.retries}: must be within 0 … 10")
    if not 0 < args.timeout <= 600:
        raise PacsError(f"--timeout {args.timeout:g}: must be within 0 … 600 s")
    return PacsAddress(host, port, args.aet, args.calling_aet or DEFAULT_CALLING_AET, tls,
                       args.timeout)


def _progress(enabled: bool):
    def show(done: int, total: int, name: str) -> None:
        if enabled:
            print(f"\r  sending {done + 1}/{total}: {name:<30}", end="", file=sys.stderr,
                  flush=True)
    return show


def cmd_send(args: argparse.Namespace) -> int:
    from sarco_gui.cli.export import record  # noqa: PLC0415
    from sarco_gui.store.dicom_export import (  # noqa: PLC0415
        DicomExportError,
        is_export_folder,
        read_manifest,
    )
    from sarco_gui.store.pacs import echo, send_files, send_session  # noqa: PLC0415

    pacs = _address(args)
    if args.echo:
        ms = echo(pacs, retries=args.retries)
        if args.json:
            print(json.dumps({"pacs": str(pacs), "echo_ms": round(ms, 1)}, indent=2))
        else:
            print(f"{pacs}: C-ECHO answered in {ms:.0f} ms")
        return 0
    session = args.session
    if not session.is_dir():
        raise DicomExportError(f"{session}: not a folder")
    echo_ms = echo(pacs, retries=args.retries)  # an unreachable PACS is said before exporting
    tty = sys.stderr.isatty() and not args.json
    if is_export_folder(session):
        if args.deidentify:
            raise DicomExportError(f"{session}: an export folder is sent as it is; "
                                   "de-identify when exporting (sarco export dicom "
                                   "--deidentify)")
        manifest = read_manifest(session)
        paths = [session / f["file"] for f in manifest["files"]]
        n_frames = manifest.get("n_frames")
        report = send_files(paths, pacs, retries=args.retries, progress=_progress(tty))
    else:  # a session folder: exported on the way, and the send goes into its audit trail
        report, n_frames = send_session(session, pacs, deidentify=args.deidentify,
                                        skip_damaged=args.skip_damaged_frames,
                                        retries=args.retries, progress=_progress(tty))
        record(args, session, "pacs", str(pacs), "done" if report.ok else "failed",
               {"stored": len(report.stored), "files": len(report.outcomes)})
    if tty:
        print(file=sys.stderr)
    report.echo_ms = round(echo_ms, 1)
    if args.json:
        print(json.dumps({"session": str(session), "n_frames": n_frames,
                          **report.as_dict()}, indent=2))
    else:
        print(f"{session}: {len(report.stored)} of {len(report.outcomes)} files stored in "
              f"{pacs} (C-ECHO {report.echo_ms:.0f} ms)")
        for o in report.outcomes:
            mark = "stored" if o.stored else "NOT STORED"
            detail = "" if o.message == "stored" else f": {o.message}"
            print(f"  {o.file}: {mark}{detail}")
    return 0 if report.ok else 1
