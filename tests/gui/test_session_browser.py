"""The session browser on the catalog: 300 sessions filtered by subject, operator, date range
and state with real keys and clicks, kept responsive; a session moved to the trash (and back)
with who did it; a catalog deleted under the open browser rebuilt at Refresh."""

import datetime as dt
import time

import pytest
from PySide6.QtCore import Qt

from sarco_gui.gui.windows.session_browser import COLUMNS, SessionBrowser
from sarco_gui.store.registry import DB_NAME, Registry
from tests.catalog_sessions import measure, write_scan

N = 300
OPERATORS = ("op A", "op B", "op C")
DAY0 = dt.date(2025, 1, 1)
LEFT = Qt.MouseButton.LeftButton


def _name(i: int) -> str:
    day = DAY0 + dt.timedelta(days=i)
    return f"{day:%Y%m%d}-100000_s{i % 50:03d}_{i:06x}"


@pytest.fixture(scope="module")
def big_root(tmp_path_factory):
    """300 real sessions (one frame each), one a day from 2025-01-01: subject s000 … s049 in
    turn, operators op A, op B, op C in turn, every tenth aborted; catalogued."""
    root = tmp_path_factory.mktemp("big") / "sessions"
    root.mkdir()
    for i in range(N):
        day = DAY0 + dt.timedelta(days=i)
        write_scan(root, _name(i), subject=f"s{i % 50:03d}", operator=OPERATORS[i % 3],
                   state="aborted" if i % 10 == 0 else "done", n_frames=1,
                   started_at=f"{day:%Y-%m-%d}T10:00:00", ended_at=f"{day:%Y-%m-%d}T10:20:00")
    t0 = time.perf_counter()
    Registry.open(root).close()
    print(f"catalog of {N} sessions built in {time.perf_counter() - t0:.3f} s")
    return root


def _column(browser, name: str) -> list[str]:
    j = COLUMNS.index(name)
    return [browser.table.item(r, j).text() for r in range(browser.table.rowCount())]


def _choose(qtbot, combo, data) -> None:
    """Pick the entry whose data is ``data`` with the keyboard (Home, then Down)."""
    combo.setFocus()
    qtbot.keyClick(combo, Qt.Key.Key_Home)
    for _ in range(combo.count()):
        if combo.currentData() == data:
            return
        qtbot.keyClick(combo, Qt.Key.Key_Down)
    assert combo.currentData() == data


def _type_date(qtbot, edit, day: dt.date) -> None:
    edit.setFocus(Qt.FocusReason.TabFocusReason)  # as Tab does: the year selected
    qtbot.keyClicks(edit, f"{day:%Y%m%d}")
    assert edit.date().toPython() == day


def test_browser_filters_300_sessions_by_subject_operator_date_and_state(qtbot, big_root):
    t0 = time.perf_counter()
    browser = SessionBrowser(big_root, operator="dr Q")
    qtbot.addWidget(browser)
    opened = time.perf_counter() - t0
    browser.show()
    assert browser.table.rowCount() == N and browser.where.text().startswith(f"{N} sessions")
    assert _column(browser, "folder")[0] == _name(N - 1)  # newest first

    qtbot.keyClicks(browser.subject_filter, "S007")  # typed; filtered once typing pauses
    qtbot.waitUntil(lambda: browser.table.rowCount() == 6, timeout=2000)
    assert set(_column(browser, "subject")) == {"s007"}
    assert browser.where.text().startswith(f"6 of {N} sessions")

    _choose(qtbot, browser.operator_filter, "op B")  # 7 and 157
    assert _column(browser, "folder") == [_name(157), _name(7)]

    qtbot.mouseClick(browser.from_check, LEFT)
    assert browser.from_date.isEnabled()
    _type_date(qtbot, browser.from_date, dt.date(2025, 3, 1))  # day 59 on
    assert _column(browser, "folder") == [_name(157)]
    qtbot.mouseClick(browser.to_check, LEFT)
    _type_date(qtbot, browser.to_date, dt.date(2025, 6, 5))  # day 155: before 157
    assert browser.table.rowCount() == 0
    qtbot.mouseClick(browser.to_check, LEFT)  # the end of the range off again
    assert browser.table.rowCount() == 1

    _choose(qtbot, browser.operator_filter, None)  # any operator: 107, 157, 207, 257
    assert browser.table.rowCount() == 4
    _choose(qtbot, browser.state_filter, "aborted")  # none of those is aborted
    assert browser.table.rowCount() == 0
    browser.subject_filter.clear()  # the clear button's action
    qtbot.waitUntil(lambda: browser.table.rowCount() == 24, timeout=2000)  # 60, 70, … 290
    assert set(_column(browser, "state")) == {"Aborted"}

    t0 = time.perf_counter()
    qtbot.mouseClick(browser.all_btn, LEFT)
    shown_all = time.perf_counter() - t0
    assert browser.table.rowCount() == N and not browser.from_check.isChecked()
    t0 = time.perf_counter()
    browser.refresh()  # a sync with nothing changed, and the table again
    refreshed = time.perf_counter() - t0
    print(f"browser of {N} sessions: opened in {opened:.3f} s, all rows shown in "
          f"{shown_all:.3f} s, refreshed in {refreshed:.3f} s")
    assert shown_all < 0.5 and refreshed < 1.0  # responsive (generous: a loaded machine)


@pytest.fixture()
def small_root(tmp_path):
    root = tmp_path / "sessions"
    root.mkdir()
    for i, (subject, op) in enumerate((("s1", "op A"), ("s2", "op B"), ("s3", "op A"))):
        f = write_scan(root, f"2026030{i + 1}-100000_{subject}_{i:06x}", subject=subject,
                       operator=op, started_at=f"2026-03-0{i + 1}T10:00:00+0100",
                       ended_at=f"2026-03-0{i + 1}T10:10:00+0100")
        measure(f, "dr M", i + 1)
    return root


def _select(qtbot, browser, row: int) -> None:
    rect = browser.table.visualItemRect(browser.table.item(row, 1))
    qtbot.mouseClick(browser.table.viewport(), LEFT, pos=rect.center())
    assert browser.table.selectionModel().selectedRows()[0].row() == row


def test_move_to_trash_asks_who_and_the_audit_records_it(qtbot, small_root):
    browser = SessionBrowser(small_root, operator="")
    qtbot.addWidget(browser)
    browser.show()
    assert _column(browser, "measurements") == ["3", "2", "1"]
    _select(qtbot, browser, 1)
    victim = browser.sessions[1].folder
    qtbot.mouseClick(browser.trash_btn, LEFT)
    dlg = browser.who_dialog
    qtbot.waitUntil(dlg.isVisible, timeout=2000)
    assert "s2" in dlg.findChild(type(browser.where)).text()
    assert not dlg.ok.isEnabled()  # nobody named: it cannot be done
    qtbot.keyClicks(dlg.who, "dr T")
    assert dlg.ok.isEnabled()
    qtbot.mouseClick(dlg.ok, LEFT)
    qtbot.waitUntil(lambda: browser.table.rowCount() == 2, timeout=2000)
    assert victim.name not in _column(browser, "folder")
    assert (small_root / "trash" / victim.name / "session.json").is_file()  # kept whole
    assert "moved to the trash by dr T" in browser.statusBar().currentMessage()

    _choose(qtbot, browser.state_filter, "in the trash")
    assert _column(browser, "folder") == [victim.name]
    assert browser.restore_btn.isVisible() and not browser.trash_btn.isVisible()
    qtbot.mouseClick(browser.restore_btn, LEFT)
    dlg = browser.who_dialog
    qtbot.waitUntil(dlg.isVisible, timeout=2000)
    qtbot.keyClicks(dlg.who, "dr R")
    qtbot.mouseClick(dlg.ok, LEFT)
    qtbot.waitUntil(lambda: browser.table.rowCount() == 0, timeout=2000)
    assert victim.is_dir()
    with Registry.open(small_root) as reg:
        assert [(a.action, a.who) for a in reg.audit(session=victim.name)
                if a.action in ("delete", "restore")] == [("delete", "dr T"), ("restore", "dr R")]


def test_trash_is_refused_while_the_session_is_open_for_review(qtbot, small_root):
    browser = SessionBrowser(small_root, operator="dr Q")
    qtbot.addWidget(browser)
    _select(qtbot, browser, 0)
    win = browser.open_selected()
    qtbot.addWidget(win)
    win.show()
    qtbot.mouseClick(browser.trash_btn, LEFT)
    assert browser.who_dialog is None
    assert "open for review" in browser.statusBar().currentMessage()
    win.close()
    qtbot.mouseClick(browser.trash_btn, LEFT)
    qtbot.waitUntil(lambda: browser.who_dialog is not None and browser.who_dialog.isVisible(),
                    timeout=2000)
    qtbot.mouseClick(browser.who_dialog.buttons.button(
        browser.who_dialog.buttons.StandardButton.Cancel), LEFT)
    assert browser.table.rowCount() == 3  # cancelled: nothing moved


def test_refresh_shows_a_scan_written_meanwhile_and_rebuilds_a_deleted_catalog(qtbot,
                                                                              small_root):
    browser = SessionBrowser(small_root, operator="dr Q")
    qtbot.addWidget(browser)
    refresh = browser.refresh_btn
    new = write_scan(small_root, "20260401-090000_s9_abcdef", subject="s9", operator="op C")
    qtbot.mouseClick(refresh, LEFT)
    assert _column(browser, "folder")[0] == new.name
    assert browser.operator_filter.findData("op C") > 0  # the new operator can be chosen
    (small_root / DB_NAME).unlink()  # deleted under the open browser
    qtbot.mouseClick(refresh, LEFT)
    assert browser.table.rowCount() == 4
    assert "was missing; rebuilt from 4 session folders" in \
        browser.statusBar().currentMessage()
    assert (small_root / DB_NAME).is_file()
