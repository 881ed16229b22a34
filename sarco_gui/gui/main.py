"""``sarco-gui``: the desktop application's entry point."""

from __future__ import annotations

import gc
import logging
import multiprocessing
import sys
from pathlib import Path

from pyqtgraph.util.garbage_collector import GarbageCollector
from PySide6.QtCore import QCoreApplication, Qt, QTimer
from PySide6.QtGui import QIcon
from PySide6.QtWidgets import QApplication, QMessageBox

from sarco_gui.app import parse_gui_args, resolve_sessions_dir
from sarco_gui.config import Config, load_config
from sarco_gui.errors import SarcoError
from sarco_gui.gui.windows.main_window import MainWindow, save_screenshot
from sarco_gui.settings import default_settings_path, load_settings
from sarco_gui.store.folders import check_folder
from sarco_gui.support import log_to_file
from sarco_gui.vocabulary import Outcome

SETTLE_MS = 500  # from the end of a scan to its screenshot: three redraw ticks and a GL frame


def freeze_startup_objects() -> None:
    """Take everything alive after start-up (modules, Qt wrappers, the window) out of the
    garbage collector's sight. A full collection otherwise walks them all — measured: one
    41 ms stall of the GUI thread per scan — though none of them is ever garbage."""
    gc.collect()
    gc.freeze()


def log_uncaught_exceptions() -> None:
    """A Python exception that reaches Qt's event loop goes to the log file with its traceback
    (Qt only prints it to a terminal nobody reads), then to the previous hook."""
    previous = sys.excepthook

    def hook(kind, value, tb) -> None:
        logging.getLogger("sarco_gui").critical("uncaught exception", exc_info=(kind, value, tb))
        previous(kind, value, tb)

    sys.excepthook = hook


class GuiThreadCollector(GarbageCollector):
    """Python's cyclic garbage collector run only in the GUI thread, on a timer (pyqtgraph's
    recipe). Left automatic, a collection runs in whichever thread allocates when a threshold
    is crossed — here the scan launcher's pipe reader — and destroys the Qt objects in the
    cycles it frees there: ``~QObject`` then waits for a Qt lock the GUI thread holds while
    that thread waits for the GIL (a deadlock, seen with py-spy on a pytest worker)."""

    def __init__(self, interval_s: float = 0.25) -> None:
        super().__init__(interval=interval_s)

    def stop(self) -> None:
        """Automatic collection again (after the event loop has ended)."""
        self.timer.stop()
        gc.enable()


def main(argv: list[str] | None = None) -> int:
    multiprocessing.freeze_support()  # the scan runs in a child process (also when frozen)
    opts = parse_gui_args(sys.argv[1:] if argv is None else argv)
    log_to_file()  # the rotating log file shared with the CLI (Help ▸ Log viewer)
    log_uncaught_exceptions()
    logging.getLogger("sarco_gui").info("sarco-gui started: %s", " ".join(
        sys.argv[1:] if argv is None else argv) or "(no options)")
    if opts.self_test:  # before any window: it makes its own application (offscreen)
        from sarco_gui.gui.selftest import run_self_test  # noqa: PLC0415

        rc, verdict = run_self_test()
        print(verdict, flush=True)
        return rc
    if QApplication.instance() is None:  # several 3D views need shared GL contexts
        QCoreApplication.setAttribute(Qt.ApplicationAttribute.AA_ShareOpenGLContexts)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("sarco_gui")
    app.setOrganizationName("sarco_gui")
    icon = Path(__file__).resolve().parents[2] / "resources" / "icons" / "sarco_gui.svg"
    if icon.exists():  # a source checkout or a frozen bundle that ships resources/
        app.setWindowIcon(QIcon(str(icon)))
    try:
        settings = load_settings(opts.settings or default_settings_path())
        config = load_config(opts.config, base=settings.apply(Config()))
    except SarcoError as exc:
        logging.getLogger("sarco_gui").error("configuration: %s", exc)
        print(f"sarco-gui: error: {exc}", file=sys.stderr)
        if not opts.quit_when_done and app.platformName() != "offscreen":  # someone to read it
            QMessageBox.critical(None, "sarco_gui: configuration", str(exc))
        return 2
    if opts.autostart and opts.quit_when_done:  # unattended: nobody to answer a dialog
        usable = check_folder(resolve_sessions_dir(opts, settings.sessions_dir),
                              fix="choose another one with --sessions-dir DIR")
        if not usable.ok:
            print(f"sarco-gui: error: {usable.error}", file=sys.stderr)
            return 2
    win = MainWindow(config, opts, settings)
    freeze_startup_objects()
    collector = GuiThreadCollector()
    win.show()
    if opts.review is not None:
        win.open_review(opts.review)

    def finish(_state: str = "") -> None:
        if opts.screenshot:
            shown = win.review_windows[-1] if opts.review and win.review_windows else win
            save_screenshot(shown, opts.screenshot)
        if opts.quit_when_done:
            app.quit()

    refused: list[str] = []
    if opts.autostart and opts.quit_when_done:  # the folder went bad after the check above

        def refuse(problem: str) -> None:
            refused.append(problem)
            print(f"sarco-gui: error: {problem}", file=sys.stderr)
            app.quit()

        win.start_refused.connect(refuse)
    if opts.autostart:
        # after the last record: the panels' last redraw and the 3D view's repaint first
        win.scan_finished.connect(lambda _state: QTimer.singleShot(SETTLE_MS, finish))
        QTimer.singleShot(200, win.start_scan)
    elif opts.quit_when_done or opts.screenshot:
        QTimer.singleShot(300, finish)
    rc = app.exec()
    collector.stop()
    if refused:
        return 2
    if opts.autostart and opts.quit_when_done:
        return 0 if win.outcome and win.outcome[0] == Outcome.DONE else 1
    return rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
