"""``sarco export report``: the session's PDF report for the physician.

    sarco export report SESSION [--out FILE.pdf] [--frames N] [--operator NAME] [--json]

The report is :func:`sarco_gui.store.report.render_report`'s (docs/exports.md, "PDF report"),
recorded in the audit trail as every export is (:func:`sarco_gui.cli.export.audited`). A
folder that is not a readable session, a session still being recorded, or a file that cannot
be written (no folder, a full disk) is one line on stderr and exit status 2, with no file left
behind.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["add_action", "cmd_export_report"]


def _frames(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 0 <= n <= 8:
        raise argparse.ArgumentTypeError(f"between 0 and 8, got {n}")
    return n


def add_action(actions) -> None:
    p = actions.add_parser(
        "report", help="the session's PDF report for the physician",
        description="Write a PDF report of the session: subject pseudonym, date, operator, "
        "devices and calibration; the surface fit and the contact force; representative "
        "frames with their measurements drawn; the thickness profile; the panorama with its "
        "outlines when the session has one; the statistics per site and operator and the "
        "reliability between operators (as 'sarco session stats'); every data problem. "
        "Damaged frames are named in the report, not fatal.")
    p.add_argument("session", metavar="SESSION", type=Path, help="session folder")
    p.add_argument("--out", type=Path, metavar="FILE.pdf",
                   help="the PDF to write (default: SESSION/report.pdf); replaced atomically "
                        "if it exists")
    p.add_argument("--frames", type=_frames, default=4, metavar="N",
                   help="representative frames to show, 0-8 (default 4)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    from sarco_gui.cli.export import add_operator  # noqa: PLC0415

    add_operator(p)
    p.set_defaults(func=cmd_export_report)


def cmd_export_report(args: argparse.Namespace) -> int:
    from sarco_gui.cli.common import _progress_printer  # noqa: PLC0415
    from sarco_gui.cli.export import audited  # noqa: PLC0415
    from sarco_gui.store.report import default_report_path, render_report  # noqa: PLC0415

    bar = not args.json and sys.stderr.isatty()  # a bar on a terminal, else nothing
    out = args.out if args.out is not None else default_report_path(args.session)
    try:
        res = audited(args, args.session, "report", out, lambda: render_report(
            args.session, out, progress=_progress_printer(bar), n_frames=args.frames))
    finally:
        if bar:
            sys.stderr.write("\n")
    if args.json:
        print(json.dumps({"session": str(args.session), "file": str(res.path),
                          "pages": res.pages, "bytes": res.bytes,
                          "frames_shown": res.frames_shown,
                          "n_measurements": res.n_measurements,
                          "problems": res.problems}, indent=2))
        return 0
    print(f"{res.path}: {res.pages} pages ({res.bytes / 1024:.0f} KiB), "
          f"{res.n_measurements} measurements, frames shown: "
          f"{', '.join(map(str, res.frames_shown)) or 'none'}")
    for p in res.problems:
        print(f"  problem named in the report: {p}")
    return 0
