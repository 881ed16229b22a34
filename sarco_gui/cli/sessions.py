"""``sarco session summary`` and ``sarco session stats``."""

from __future__ import annotations

import argparse
import json
import logging

from sarco_gui.cli.common import (
    _UsageError,
)

log = logging.getLogger("sarco")


def cmd_session_summary(args: argparse.Namespace) -> int:
    from sarco_gui.store.summary import format_summary, summarize  # noqa: PLC0415

    summary = summarize(args.file)
    print(json.dumps(summary, indent=2) if args.json else format_summary(args.file, summary))
    return 0


def cmd_session_stats(args: argparse.Namespace) -> int:
    import dataclasses  # noqa: PLC0415

    from sarco_gui.errors import SessionFormatError  # noqa: PLC0415
    from sarco_gui.store.catalog import is_session_folder  # noqa: PLC0415
    from sarco_gui.store.measurements import (  # noqa: PLC0415
        LOG_NAME,
        read_measurements,
        read_outlines,
    )
    from sarco_gui.store.reliability import (  # noqa: PLC0415
        ReliabilityError,
        csa_reliability,
        export_reliability_csv,
        reliability_csv_path,
        session_reliability,
    )
    from sarco_gui.store.statistics import (  # noqa: PLC0415
        csa_statistics,
        csa_statistics_path,
        export_csa_statistics_csv,
        export_statistics_csv,
        format_csa,
        format_table4,
        site_statistics,
        table4,
    )

    d = args.file
    if not d.is_dir():
        raise SessionFormatError("not a folder")
    if not is_session_folder(d):
        raise SessionFormatError("not a session folder (no session.json, telemetry.csv or "
                                 "frames.csv)")
    if not (d / LOG_NAME).is_file():
        raise SessionFormatError(f"no measurements yet ({LOG_NAME} not found)")
    ms, problems = read_measurements(d)
    outlines = read_outlines(d)[0]  # (the same problems: the same log)
    rows = site_statistics(ms)
    csa_rows = csa_statistics(outlines)
    n_reliability = 0
    if args.csv is not None:
        try:
            export_statistics_csv(rows, args.csv)
            n_reliability = export_reliability_csv(ms, reliability_csv_path(args.csv),
                                                   outlines)
            export_csa_statistics_csv(csa_rows, csa_statistics_path(args.csv))
        except OSError as exc:
            raise _UsageError(f"--csv {args.csv}: cannot write ({exc.strerror or exc})") \
                from None
    operators = sorted({m.operator for m in ms})
    if args.json:
        try:
            rel, why = session_reliability(ms).as_dict(), None
        except ReliabilityError as exc:
            rel, why = None, str(exc)
        try:
            csa_rel, csa_why = csa_reliability(outlines).as_dict(), None
        except ReliabilityError as exc:
            csa_rel, csa_why = None, str(exc)
        print(json.dumps({"session": str(d), "n_measurements": len(ms), "operators": operators,
                          "rows": [dataclasses.asdict(r) for r in rows],
                          "table4": table4(ms), "reliability": rel,
                          "reliability_error": why, "n_outlines": len(outlines),
                          "csa": [dataclasses.asdict(r) for r in csa_rows],
                          "csa_reliability": csa_rel, "csa_reliability_error": csa_why,
                          "problems": problems}, indent=2))
        return 0
    print(f"session {d}: {len(ms)} measurements by {len(operators)} operator(s)")
    print(format_table4(table4(ms)))
    if outlines:
        print(f"\n{len(outlines)} outlines on the panorama:")
        print(format_csa(csa_rows))
    if args.csv is not None:
        print(f"wrote {len(rows)} rows to {args.csv}")
        print(f"wrote {len(csa_rows)} cross-sectional area rows to "
              f"{csa_statistics_path(args.csv)}")
        print(f"wrote {n_reliability} reliability rows to {reliability_csv_path(args.csv)}")
    for p in problems:
        print(f"problem: {p}")
    return 0
