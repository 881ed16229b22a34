"""``sarco export``: a session written for another program, one action per kind of export.

    sarco export slicer SESSION --out FILE.seq.nrrd|FILE.seq.mha [--tracked-only] [--json]

Each kind is a module of this package with ``add_action(actions)``: it adds its sub-command to
``actions`` (the group's sub-parsers) and sets the command's ``func``. A new kind (DICOM, a
report, CSV) is a module of its own named in :data:`ACTIONS`; nothing else here changes.
"""

from __future__ import annotations

from sarco_gui.cli import export_slicer

__all__ = ["ACTIONS", "add_parser"]

# the modules whose add_action(actions) adds an export kind, in the order `--help` lists them
ACTIONS = (export_slicer,)


def add_parser(sub) -> None:
    """The ``export`` group under the top-level sub-parsers ``sub``, with every kind in it."""
    p = sub.add_parser("export", help="write a session for another program",
                       description="Write a saved session in another program's format. Each "
                       "KIND is one action; see 'sarco export KIND --help'.")
    actions = p.add_subparsers(dest="export_command", metavar="KIND", parser_class=type(p))
    actions.required = True
    for module in ACTIONS:
        module.add_action(actions)
