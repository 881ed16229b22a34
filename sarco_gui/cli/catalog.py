"""``sarco catalog``: the catalog of a sessions folder (docs/catalog.md).

    sarco catalog check   [--root DIR] [--json]
    sarco catalog rebuild [--root DIR] [--operator NAME] [--json]
    sarco catalog audit   [--root DIR] [--session NAME] [--operator NAME] [--action ACTION] [--json]
    sarco catalog subject PSEUDONYM [--root DIR] [--hospital-id ID | --remove --operator NAME]

Every command brings the catalog up to date with the folders first (a damaged or missing
catalog is rebuilt, and says so in one line); ``check`` prints one line per problem and exits 1
when there is any.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_parser"]


def add_parser(sub) -> None:
    cat = sub.add_parser(
        "catalog", help="the sessions folder's catalog: check, rebuild, audit trail",
        description="The catalog (DIR/catalog.sqlite) indexes the session folders of DIR and "
        "keeps the audit trail of who scanned, measured, exported and deleted what, when. The "
        "folders stay the source of truth: the catalog is rebuilt from them whenever it is "
        "missing or damaged.")
    cat_sub = cat.add_subparsers(dest="catalog_command", metavar="ACTION",
                                 parser_class=type(cat))
    cat_sub.required = True

    def common(p) -> None:
        p.add_argument("--root", type=Path, metavar="DIR", default=None,
                       help="the sessions folder (default: the app's, from its settings)")
        p.add_argument("--json", action="store_true", help="print one JSON object")

    check = cat_sub.add_parser(
        "check", help="check the catalog and the folders; one line per problem",
        description="Open the catalog (rebuilt if missing or damaged), run SQLite's full "
        "integrity check, bring it up to date with the folders and print one line per problem "
        "(sessions that cannot be read, damaged lines of measurement logs or of the journal, "
        "folders that have gone). Exit 1 if there is any problem.")
    common(check)
    check.set_defaults(func=cmd_catalog_check)

    rebuild = cat_sub.add_parser(
        "rebuild", help="build the catalog again from the folders (the old one is kept)",
        description="Move DIR/catalog.sqlite aside (renamed, never deleted) and build it again "
        "from the session folders, the journal and the identities file.")
    common(rebuild)
    rebuild.add_argument("--operator", default="", help="who asks for it (for the audit)")
    rebuild.set_defaults(func=cmd_catalog_rebuild)

    audit = cat_sub.add_parser(
        "audit", help="the audit trail: who scanned, measured, exported, deleted what, when",
        description="The audit trail, oldest first, one line per action: when, who, what, "
        "which session, details.")
    common(audit)
    audit.add_argument("--session", metavar="NAME", help="only this session (folder name or "
                       "session id)")
    audit.add_argument("--operator", metavar="NAME", help="only what NAME did")
    audit.add_argument("--action", metavar="ACTION", help="only this action (e.g. delete, "
                       "export, scan-recorded; a prefix ending in '-' such as measure-)")
    audit.set_defaults(func=cmd_catalog_audit)

    subj = cat_sub.add_parser(
        "subject", help="a subject's hospital ID, kept apart from its pseudonym",
        description="Show, set or remove the hospital ID linked to a subject's pseudonym. It "
        "is kept in DIR/identities.jsonl, never in a session folder, so a de-identified copy "
        "leaves it out; the audit records who linked it, not the ID.")
    subj.add_argument("pseudonym", metavar="PSEUDONYM")
    common(subj)
    what = subj.add_mutually_exclusive_group()
    what.add_argument("--hospital-id", metavar="ID", help="link PSEUDONYM to ID")
    what.add_argument("--remove", action="store_true", help="remove the link")
    subj.add_argument("--operator", default="", help="who does it (needed to change it)")
    subj.set_defaults(func=cmd_catalog_subject)


def _root(args) -> Path:
    if args.root is not None:
        return args.root
    from sarco_gui.app import default_sessions_dir  # noqa: PLC0415
    from sarco_gui.settings import default_settings_path, load_settings  # noqa: PLC0415

    return load_settings(default_settings_path()).sessions_dir or default_sessions_dir()


def _open(args):
    from sarco_gui.store.registry import Registry  # noqa: PLC0415

    return Registry.open(_root(args))


def _say(notices: list[str], as_json: bool) -> None:
    if not as_json:
        for n in notices:
            print(n)


def cmd_catalog_check(args: argparse.Namespace) -> int:
    with _open(args) as reg:
        integrity = reg.integrity_check()
        report = reg.sync()
        problems = [f"{reg.path}: integrity check: {p}" for p in integrity] + \
            report.problems + reg.problems()
        counts = reg.counts()
        if args.json:
            print(json.dumps({"catalog": str(reg.path), "notices": reg.notices,
                              "schema_versions": reg.schema_versions(), "counts": counts,
                              "integrity": integrity or ["ok"], "problems": problems},
                             indent=2))
        else:
            _say(reg.notices, False)
            print(f"catalog {reg.path}: {counts['sessions']} sessions ({counts['trashed']} in "
                  f"the trash, {counts['missing']} missing), {counts['subjects']} subjects, "
                  f"{counts['operators']} operators, {counts['measurements']} measurements, "
                  f"{counts['exports']} exports, {counts['audit']} audit entries; integrity "
                  f"{'ok' if not integrity else 'FAILED'}")
            for p in problems:
                print(f"problem: {p}")
    return 1 if problems else 0


def cmd_catalog_rebuild(args: argparse.Namespace) -> int:
    from sarco_gui.store.registry import Registry  # noqa: PLC0415

    with Registry.rebuild(_root(args), operator=args.operator) as reg:
        counts = reg.counts()
        if args.json:
            print(json.dumps({"catalog": str(reg.path), "notices": reg.notices,
                              "counts": counts, "problems": reg.problems()}, indent=2))
        else:
            _say(reg.notices, False)
            print(f"{counts['sessions']} sessions, {counts['trashed']} in the trash, "
                  f"{counts['audit']} audit entries")
    return 0


def cmd_catalog_audit(args: argparse.Namespace) -> int:
    with _open(args) as reg:
        rows = reg.audit(session=args.session, who=args.operator, action=args.action)
        if args.json:
            print(json.dumps({"catalog": str(reg.path), "notices": reg.notices,
                              "audit": [r.__dict__ for r in rows]}, indent=2))
        else:
            _say(reg.notices, False)
            for r in rows:
                print(r.line())
    return 0


def cmd_catalog_subject(args: argparse.Namespace) -> int:
    from sarco_gui.errors import CatalogError  # noqa: PLC0415

    with _open(args) as reg:
        _say(reg.notices, args.json)
        if args.hospital_id is not None or args.remove:
            reg.set_hospital_id(args.pseudonym, None if args.remove else args.hospital_id,
                                args.operator)
        elif args.pseudonym not in reg.subjects() and reg.hospital_id(args.pseudonym) is None:
            raise CatalogError(f"{args.pseudonym}: no such subject in {reg.root}")
        hid = reg.hospital_id(args.pseudonym)
        n = len(reg.sessions(subject=args.pseudonym))
        if args.json:
            print(json.dumps({"pseudonym": args.pseudonym, "hospital_id": hid}))
        else:
            print(f"{args.pseudonym}: hospital ID {hid or '(none)'}; {n} session(s) whose "
                  "subject contains it")
    return 0
