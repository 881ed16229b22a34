"""``sarco export``: a session in another format, one action per format.

Each format's action lives in its own module and plugs in through ``add_action(actions)``
(``export_dicom``: ``sarco export dicom``).
"""

from __future__ import annotations

from sarco_gui.cli import export_dicom

__all__ = ["add_parser"]


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="write a session in another format (DICOM)",
                       description="Write a session folder in another format; the session "
                       "itself is never changed.")
    actions = p.add_subparsers(dest="export_command", metavar="FORMAT", parser_class=type(p))
    actions.required = True
    export_dicom.add_action(actions)
