"""``sarco export csv``: a session's measurements as CSV for a spreadsheet or statistics.

    sarco export csv SESSION --out FILE.csv [--operator NAME] [--json]

One row per current measurement of every operator (the measurement book replayed: what the
review window shows, undone edits undone), the columns of
:data:`sarco_gui.store.measurements.CSV_COLUMNS`; the cross-sectional area outlines, if any,
beside it as ``FILE-csa.csv`` (:data:`~sarco_gui.store.measurements.OUTLINE_CSV_COLUMNS`);
written atomically.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

__all__ = ["add_action", "cmd_export_csv"]


def add_action(actions) -> None:
    from sarco_gui.cli.export import add_operator  # noqa: PLC0415

    p = actions.add_parser(
        "csv", help="the session's measurements as CSV",
        description="Write every current measurement of the session (every operator's, the "
        "automatic ones included, each marked by its operator) as one CSV row: site, label, "
        "operator, frame, θ, thickness in mm, the two points in pixels, the pixel spacing "
        "and when it was made. docs/session-format.md has the columns.")
    p.add_argument("session", metavar="SESSION", type=Path, help="session folder")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.csv",
                   help="the CSV file to write (replaced if it exists)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_operator(p)
    p.set_defaults(func=cmd_export_csv)


def cmd_export_csv(args: argparse.Namespace) -> int:
    from sarco_gui.cli.export import audited  # noqa: PLC0415
    from sarco_gui.store.measurements import export_session_csv  # noqa: PLC0415

    session, out = Path(args.session), Path(args.out)
    res = audited(args, session, "csv", out, lambda: export_session_csv(session, out))
    ms, outlines, csa, problems = res.measurements, res.outlines, res.csa_path, res.problems
    by_op = Counter(m.operator for m in ms)
    if args.json:
        print(json.dumps({"session": str(session), "file": str(out),
                          "csa_file": None if csa is None else str(csa),
                          "n_outlines": len(outlines),
                          "n_measurements": len(ms), "operators": dict(by_op),
                          "sites": dict(Counter(m.site for m in ms)),
                          "problems": problems}, indent=2))
        return 0
    ops = ", ".join(f"{n} by {op}" for op, n in sorted(by_op.items())) or "none recorded yet"
    print(f"{out}: {len(ms)} measurements of {session} ({ops})")
    if csa is not None:
        print(f"{csa}: {len(outlines)} cross-sectional area outlines")
    for p in problems:
        print(f"  warning: {p}")
    return 0
