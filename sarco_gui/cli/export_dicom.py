"""``sarco export dicom SESSION --out DIR [--deidentify] [--json]``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_action", "cmd_export_dicom"]


def add_action(actions) -> None:
    p = actions.add_parser(
        "dicom", help="the session as DICOM files (ultrasound, panorama, measurements)",
        description="Write the session's frames as an Ultrasound Multi-frame Image (pixel "
        "spacing in the Sequence of Ultrasound Regions, frame times, the probe pose of every "
        "frame in a private block), the panorama as a Secondary Capture when the session has "
        "one, and the thickness measurements as a Comprehensive SR, into DIR (new or empty); "
        "export.json, written last, lists them. docs/exports.md has the details.")
    p.add_argument("session", metavar="SESSION", type=Path, help="session folder")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="folder to write the DICOM files to (must not exist or be empty)")
    p.add_argument("--deidentify", action="store_true",
                   help="de-identify after the PS3.15 Basic Application Level "
                        "Confidentiality Profile (new UIDs, no names, IDs or dates)")
    p.add_argument("--skip-damaged-frames", action="store_true",
                   help="leave out frames that cannot be read (and say so) instead of "
                        "refusing to export")
    p.add_argument("--with-report", action="store_true",
                   help="make the session's PDF report (as 'sarco export report') and "
                        "encapsulate it too (not with --deidentify: the report names the "
                        "subject)")
    p.add_argument("--report-pdf", type=Path, metavar="FILE",
                   help="also encapsulate this report PDF (Encapsulated PDF)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    from sarco_gui.cli.export import add_operator  # noqa: PLC0415

    add_operator(p)
    p.set_defaults(func=cmd_export_dicom)


def cmd_export_dicom(args: argparse.Namespace) -> int:
    from sarco_gui.cli.export import audited  # noqa: PLC0415
    from sarco_gui.store.dicom_export import export_session  # noqa: PLC0415

    kind = "dicom (de-identified)" if args.deidentify else "dicom"
    def run():
        if not args.with_report:
            return export_session(args.session, args.out, deidentify_files=args.deidentify,
                                  report_pdf=args.report_pdf,
                                  skip_damaged=args.skip_damaged_frames)
        import tempfile  # noqa: PLC0415

        from sarco_gui.errors import SarcoError  # noqa: PLC0415
        from sarco_gui.store.report import render_report  # noqa: PLC0415

        if args.deidentify or args.report_pdf:
            raise SarcoError("--with-report makes the report itself: not with --report-pdf, "
                             "nor with --deidentify (the report names the subject)")
        with tempfile.TemporaryDirectory(prefix="sarco-report-") as tmp:
            pdf = Path(tmp) / "report.pdf"
            render_report(args.session, pdf)
            return export_session(args.session, args.out, report_pdf=pdf,
                                  skip_damaged=args.skip_damaged_frames)

    res = audited(args, args.session, kind, args.out, run)
    if args.json:
        print(json.dumps(res.as_dict(), indent=2))
        return 0
    how = " (de-identified)" if res.deidentified else ""
    print(f"{args.session}: exported {res.n_frames} frames to {res.out_dir}{how}")
    for f in res.files:
        frames = f", {f.n_frames} frames" if f.n_frames else ""
        print(f"  {f.path.name}: {f.kind}{frames} (SOP Instance UID {f.sop_instance_uid})")
    if res.skipped_frames:
        print(f"  {len(res.skipped_frames)} damaged frames left out; first: "
              f"{res.skipped_frames[0]}")
    for n in res.notes:
        print(f"  note: {n}")
    return 0
