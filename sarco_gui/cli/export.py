"""``sarco export``: a session written for another program, one action per kind of export.

    sarco export dicom SESSION --out DIR [--deidentify] [--json]
    sarco export slicer SESSION --out FILE.seq.nrrd|FILE.seq.mha [--tracked-only] [--json]
    sarco export csv SESSION --out FILE.csv [--json]
    sarco export report SESSION [--out FILE.pdf] [--frames N] [--json]

Each kind is a module of this package with ``add_action(actions)``: it adds its sub-command to
``actions`` (the group's sub-parsers) and sets the command's ``func``. A new kind (DICOM, a
report, CSV) is a module of its own named in :data:`ACTIONS`; nothing else here changes.
"""

from __future__ import annotations

import getpass
import sys
from pathlib import Path

from sarco_gui.cli import export_csv, export_dicom, export_report, export_slicer

__all__ = ["ACTIONS", "add_operator", "add_parser", "audited", "record"]

# the modules whose add_action(actions) adds an export kind, in the order `--help` lists them
ACTIONS = (export_dicom, export_slicer, export_csv, export_report)


def add_operator(p) -> None:
    """The ``--operator`` option every export kind takes: who exported, for the audit."""
    p.add_argument("--operator", metavar="NAME", default=None,
                   help="who is exporting, for the catalog's audit trail (default: the "
                        "login name)")


def record(args, session: Path, kind: str, destination, outcome: str, details: dict) -> None:
    """Record an export of ``session`` in its sessions folder's audit trail
    (``store.registry.record_export``), by ``--operator`` or the login name; a journal that
    cannot be written is a warning line (the export stays as it ended)."""
    from sarco_gui.errors import CatalogError  # noqa: PLC0415
    from sarco_gui.store.registry import record_export  # noqa: PLC0415

    if not Path(session).is_dir():
        return  # not a session: the error says so; there is nothing to audit
    who = (getattr(args, "operator", None) or getpass.getuser() or "unknown").strip()
    try:
        record_export(session, kind=kind, destination=destination, operator=who,
                      outcome=outcome, details=details)
    except CatalogError as exc:
        print(f"sarco: warning: the {kind} export was not recorded in the audit trail: "
              f"{exc}", file=sys.stderr)


def audited(args, session: Path, kind: str, destination, run):
    """Run the export ``run()`` and :func:`record` it: done, or failed with the error, which
    is raised again."""
    from sarco_gui.errors import SarcoError  # noqa: PLC0415

    try:
        res = run()
    except SarcoError as exc:
        record(args, session, kind, destination, "failed", {"error": str(exc)})
        raise
    record(args, session, kind, destination, "done", {})
    return res


def add_parser(sub) -> None:
    """The ``export`` group under the top-level sub-parsers ``sub``, with every kind in it."""
    p = sub.add_parser("export", help="write a session for another program",
                       description="Write a saved session in another program's format. Each "
                       "KIND is one action; see 'sarco export KIND --help'.")
    actions = p.add_subparsers(dest="export_command", metavar="KIND", parser_class=type(p))
    actions.required = True
    for module in ACTIONS:
        module.add_action(actions)
