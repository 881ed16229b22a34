"""``sarco export slicer``: a session's sweep as a tracked-ultrasound sequence file.

    sarco export slicer SESSION --out FILE.seq.nrrd|FILE.seq.mha [--tracked-only] [--json]

The file (``sarco_gui.store.slicer_export``; docs/exports.md) holds every frame with its
timestamp and its ``ImageToProbe`` and ``ProbeToReference`` transforms in PLUS's names, for 3D
Slicer's Sequences module with SlicerIGT, and for PLUS.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sarco_gui.cli.common import _progress_printer

__all__ = ["add_action", "cmd_export_slicer", "format_export"]


def add_action(actions) -> None:
    p = actions.add_parser(
        "slicer", help="tracked ultrasound for 3D Slicer / PLUS (.seq.nrrd, .seq.mha)",
        description="Write every frame of a session folder, stacked, with its timestamp and its "
        "ImageToProbe (pixels to the probe, through the session's probe calibration) and "
        "ProbeToReference (probe to the robot frame) transforms, in PLUS's sequence-file "
        "fields, so that the sweep loads in 3D Slicer's Sequences module (SlicerIGT) and "
        "a volume can be reconstructed there. FILE.seq.mha opens with its transforms by drag "
        "and drop once SlicerIGT is installed; FILE.seq.nrrd through Sequences > "
        "MetafileImporter. A frame without a pose has its ProbeToReference INVALID. See "
        "docs/exports.md.")
    p.add_argument("session", metavar="SESSION", type=Path, help="session folder")
    p.add_argument("--out", type=Path, required=True, metavar="FILE",
                   help="the file to write: FILE.seq.nrrd (NRRD) or FILE.seq.mha (PLUS "
                        "sequence metafile); replaced if it exists")
    p.add_argument("--tracked-only", action="store_true",
                   help="leave out the frames without a pose (3D Slicer ignores the INVALID "
                        "status and would place them at the identity)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    from sarco_gui.cli.export import add_operator  # noqa: PLC0415

    add_operator(p)
    p.set_defaults(func=cmd_export_slicer)


def format_export(res) -> str:
    """What ``sarco export slicer`` prints of a :class:`SlicerExport`."""
    mb = res.bytes / 1e6
    lines = [f"{res.out}: {res.n_frames} frames of {res.columns} x {res.rows} px, "
             f"{res.format.upper()}, {mb:.1f} MB, from session {res.session}"]
    ptr = f"ProbeToReference {res.n_valid} OK"
    if res.invalid:
        first = ", ".join(str(f["index"]) for f in res.invalid[:5])
        more = ", ..." if len(res.invalid) > 5 else ""
        ptr += (f", {len(res.invalid)} INVALID (frames {first}{more}: "
                f"{res.invalid[0]['reason']})")
    if res.skipped:
        ptr += f"; {len(res.skipped)} frames without a pose left out"
    lines.append(f"  transforms: ImageToProbe {res.n_frames} OK; {ptr}")
    spacing = "; ".join(f"{a:.5g} mm axial x {b:.5g} mm lateral" for a, b in res.spacings_mm)
    lines.append(f"  spacing: {spacing} per pixel (in ImageToProbe; the image axes are pixels)")
    cal = res.calibration
    lines.append(f"  calibration: {'NOMINAL: ' if cal['nominal'] else ''}{cal['description']}")
    lines.append(f"  timestamps: {res.t_first_s:.3f} ... {res.t_last_s:.3f} s, "
                 f"{res.timestamp_zero}")
    for w in res.warnings:
        lines.append(f"  warning: {w}")
    if res.invalid:
        lines.append("  note: PLUS skips INVALID frames; 3D Slicer ignores the status: export "
                     "with --tracked-only before reconstructing a volume in Slicer")
    how = ("drag it into 3D Slicer (SlicerIGT installed)" if res.format == "mha" else
           "3D Slicer (SlicerIGT installed): Sequences > MetafileImporter > Import Metafile")
    lines.append(f"  open: {how}; see docs/exports.md")
    return "\n".join(lines)


def cmd_export_slicer(args: argparse.Namespace) -> int:
    from sarco_gui.store.slicer_export import export_slicer  # noqa: PLC0415

    bar = not args.json and sys.stderr.isatty()
    try:
        from sarco_gui.cli.export import audited  # noqa: PLC0415

        res = audited(args, args.session, "slicer", args.out, lambda: export_slicer(
            args.session, args.out, progress=_progress_printer(not args.json),
            tracked_only=args.tracked_only))
    finally:
        if bar:
            sys.stderr.write("\n")
    print(json.dumps(res.as_dict(), indent=2) if args.json else format_export(res))
    return 0
