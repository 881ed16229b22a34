"""``sarco``: the headless command line.

    sarco fit FILE [--arcs M] [--method pratt|geometric|paper] [--robust] [--json]

Errors a user can fix (bad file, bad points) exit with status 2 and one line on stderr,
``sarco: error: FILE: what is wrong``; the traceback of an unexpected error goes to the log file,
never to the terminal.

The commands live in this package's modules: ``scans`` (capture, fit, scan), ``devices``
(devices, conformance), ``sessions`` (session summary and stats), ``stats`` (reliability of a
table of raters' values), ``export`` (the ``export`` group; one module per kind, such as
``export_slicer``, ``export_dicom``), ``send`` (a session to a PACS), ``catalog`` (the
sessions folder's catalog and audit trail), ``panorama``; ``common`` holds what they share
(the configuration and devices of a command, the progress printer).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from sarco_gui import __version__
from sarco_gui.cli import calibrate, catalog, export, measure, panorama, send
from sarco_gui.cli.common import FAULT_CHOICES, _camera_args, _device_args
from sarco_gui.cli.devices import cmd_conformance, cmd_devices
from sarco_gui.cli.scans import cmd_capture, cmd_fit, cmd_scan, format_fit_table
from sarco_gui.cli.sessions import cmd_session_stats, cmd_session_summary
from sarco_gui.cli.stats import cmd_stats_reliability
from sarco_gui.errors import SarcoError

__all__ = ["build_parser", "format_fit_table", "main"]

log = logging.getLogger("sarco")

EXIT_USAGE = 2
EXIT_INTERNAL = 70  # EX_SOFTWARE


class _Parser(argparse.ArgumentParser):
    """argparse that prints its one-line error without the usage block, exit status 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"sarco: error: {message} (see 'sarco {self._sub()} --help')\n")

    def _sub(self) -> str:
        parts = self.prog.split()
        return parts[1] if len(parts) > 1 else ""


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sarco", description="sarco_gui command line: robotic ultrasound "
                     "scanning for sarcopenia screening, without the GUI.")
    parser.add_argument("--version", action="version", version=f"sarco {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    fit = sub.add_parser("fit", help="fit a circle and piecewise arcs to a 2D point file",
                         description="Fit Pratt's algebraic circle and M geometric arcs (the "
                         "paper's enhanced piecewise arc fit) to points read from FILE.")
    fit.add_argument("file", metavar="FILE", type=Path,
                     help="CSV (x, y[, z]; header optional), NPY ((N,2) or (N,3)) or PLY "
                          "(robot-frame x, y are used); lengths in mm")
    fit.add_argument("--arcs", type=int, default=2, metavar="M",
                     help="number of arcs M (default 2, as in the paper)")
    fit.add_argument("--method", choices=("pratt", "geometric", "paper"), default="geometric",
                     help="how each arc is fitted (default geometric: Levenberg–Marquardt)")
    fit.add_argument("--robust", action="store_true",
                     help="find, exclude and report outlier points")
    fit.add_argument("--outlier-sigma", type=float, default=3.5, metavar="K",
                     help="with --robust: reject points beyond K robust SDs (default 3.5)")
    fit.add_argument("--json", action="store_true", help="print one JSON object")
    fit.set_defaults(func=cmd_fit)

    dev = sub.add_parser("devices", help="open every device and print its status",
                         description="Open every device through its transport and print a "
                         "status table (device, driver, transport and port, state); --list "
                         "shows what is attached; 'conformance' checks a device's protocol.")
    _device_args(dev)
    dev.add_argument("--check", action="store_true", help="open, query and close each device "
                     "(the default action)")
    dev.add_argument("--list", action="store_true",
                     help="list the serial ports (with USB ids and serial numbers), RealSense "
                          "cameras and whether the ultrasound server answers; opens nothing")
    dev.add_argument("--json", action="store_true", help="with --list: print one JSON object")
    dev.set_defaults(func=cmd_devices)
    dev_sub = dev.add_subparsers(dest="devices_command", metavar="ACTION", parser_class=_Parser)
    conf = dev_sub.add_parser(
        "conformance", help="check a motion controller's or force sensor's protocol",
        description="Run the protocol checks (docs/devices.md: velocity lapse, host-lost "
        "retract, e-stop latency, CRC rejection, soft limits, stream rates) against whatever "
        "is on the port, through the scan's own drivers, and print a pass/fail table; exit 1 "
        "if any check fails. The motion checks home and move the axes: nothing in the arch.")
    conf.add_argument("--motion", metavar="PORT", help="the controller's port (a path, "
                      "usb:VID:PID[:SERIAL], or sim for the twin)")
    conf.add_argument("--force", metavar="PORT", help="the force sensor's port (as --motion)")
    conf.add_argument("--only", action="append", metavar="CHECK", default=None,
                      help="run only this check (repeatable)")
    conf.add_argument("--sim-break", action="append", metavar="CHECK", default=[],
                      help="with sim: make the twin break this check's promise, CHECK or "
                           "motion:CHECK / force:CHECK (repeatable; rehearses a failing "
                           "device)")
    conf.add_argument("--config", type=Path, metavar="FILE",
                      help="TOML configuration file (line speeds)")
    conf.add_argument("--json", action="store_true", help="print one JSON object")
    conf.set_defaults(func=cmd_conformance)

    cap = sub.add_parser("capture", help="take the 8 camera clouds and write them as PLY",
                         description="Home, move to the scan plane, take a cloud at each "
                         "capture angle, write clouds/theta_*.ply (camera frame) and "
                         "clouds/merged_robot.ply, and fit the arcs.")
    _device_args(cap)
    cap.add_argument("--out", type=Path, required=True, metavar="DIR",
                     help="folder to write the clouds to (created)")
    cap.add_argument("--json", action="store_true", help="print one JSON object")
    _camera_args(cap)
    cap.set_defaults(func=cmd_capture)

    scan = sub.add_parser("scan", help="run the whole scan headless and save the session",
                          description="Connect, home, capture, fit, approach, sweep the arcs "
                          "at constant force, retract, return home; the session is written to "
                          "DIR as it happens. Exit 0 when the scan reaches Done.")
    _device_args(scan)
    scan.add_argument("--out", type=Path, required=True, metavar="DIR",
                      help="session folder to create (must not exist or be empty)")
    scan.add_argument("--mode", choices=("continuous", "stepwise"), default=None,
                      help="sweep mode (default from the configuration: continuous)")
    scan.add_argument("--subject", default="anonymous", help="subject pseudonym")
    scan.add_argument("--operator", default="", help="operator name")
    scan.add_argument("--fault", choices=FAULT_CHOICES, default=None,
                      help="inject a simulated fault where it matters, to rehearse a safety "
                           "path")
    scan.add_argument("--reuse-fit", type=Path, default=None, metavar="SESSION",
                      help="sweep the arcs fitted in an earlier SESSION of the same subject in "
                           "the same position, without capturing again")
    scan.add_argument("--json", action="store_true", help="print the summary as JSON")
    _camera_args(scan)
    scan.set_defaults(func=cmd_scan)

    calibrate.add_parsers(sub, _device_args)
    measure.add_parser(sub)
    panorama.add_parser(sub)
    export.add_parser(sub)
    send.add_parser(sub)
    catalog.add_parser(sub)

    ses = sub.add_parser("session", help="inspect saved sessions")
    ses_sub = ses.add_subparsers(dest="session_command", metavar="ACTION", parser_class=_Parser)
    ses_sub.required = True
    summ = ses_sub.add_parser("summary", help="summarise a session folder from its files")
    summ.add_argument("file", metavar="DIR", type=Path, help="session folder")
    summ.add_argument("--json", action="store_true", help="print one JSON object")
    summ.set_defaults(func=cmd_session_summary)
    stats = ses_sub.add_parser("stats", help="thickness statistics of a session's measurements",
                               description="Mean ± SD of each site's thickness across the "
                               "scan angles, per operator and averaged over operators (the "
                               "paper's Table 4), from DIR/measurements.jsonl.")
    stats.add_argument("file", metavar="DIR", type=Path, help="session folder")
    stats.add_argument("--csv", type=Path, metavar="FILE",
                       help="also write the statistics (one row per site and operator) to FILE")
    stats.add_argument("--json", action="store_true", help="print one JSON object")
    stats.set_defaults(func=cmd_session_stats)

    st = sub.add_parser("stats", help="statistics of tables of measurements")
    st_sub = st.add_subparsers(dest="stats_command", metavar="ACTION", parser_class=_Parser)
    st_sub.required = True
    rel = st_sub.add_parser(
        "reliability", help="inter-rater reliability: ICC, SEM, MDC95, Bland-Altman",
        description="ICC(2,1), ICC(3,1), ICC(2,k) and ICC(3,k) (Shrout & Fleiss 1979) with 95 % "
        "confidence intervals, SEM = SD*sqrt(1 - ICC(2,1)), MDC95 = 1.96*sqrt(2)*SEM and "
        "Bland-Altman bias and limits of agreement for every pair of raters, from a wide CSV: "
        "a header row naming the raters, one row per target, one column per rater (the first "
        "column may label the targets). Targets with an empty cell are left out of the ICCs "
        "(and counted).")
    rel.add_argument("file", metavar="TABLE.csv", type=Path,
                     help="wide CSV (comma, semicolon or tab separated)")
    rel.add_argument("--json", action="store_true", help="print one JSON object")
    rel.set_defaults(func=cmd_stats_reliability)
    return parser


def _log_file() -> Path:
    from sarco_gui.support import log_file  # noqa: PLC0415

    return log_file()


def _log_to_file() -> None:
    """Warnings and tracebacks go to the log file (shared with the GUI, rotated), never to the
    user's terminal (the command's own output says what happened); the CLI's error line points
    at the file when it helps. Left alone when the caller configured logging (a test)."""
    from sarco_gui.support import log_to_file  # noqa: PLC0415

    log_to_file()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _log_to_file()
    try:
        return args.func(args)
    except SarcoError as exc:
        where = f"{args.file}: " if getattr(args, "file", None) else ""
        if getattr(args, "func", None) in (cmd_capture, cmd_devices, cmd_scan,
                                           cmd_conformance, calibrate.cmd_calibrate,
                                           calibrate.cmd_calibrate_show):
            where = ""
        print(f"sarco: error: {where}{exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("sarco: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the last line of defence: no traceback to users
        try:
            path = _log_file()
            path.parent.mkdir(parents=True, exist_ok=True)
            logging.basicConfig(filename=path, level=logging.INFO)  # if no handler yet
            log.exception("unexpected error in %s", argv if argv is not None else sys.argv)
            hint = f" (details in {path})"
        except OSError:
            hint = ""
        print(f"sarco: internal error: {type(exc).__name__}: {exc}{hint}", file=sys.stderr)
        return EXIT_INTERNAL

