"""The live telemetry plots must settle after every redraw. pyqtgraph's auto-range on the time
axis with automatic down-sampling can ping-pong for ever (the down-sampled curve's ends depend
on the range, the range on the curve's ends): the GUI thread then repaints without end and the
window freezes. That froze the scan-window tests in CI (seen with py-spy: one paint after
another, no timer ever running); the plots' time span is now set by the window."""

import numpy as np
import pyqtgraph as pg
import pytest
from PySide6.QtCore import QCoreApplication

from sarco_gui import records as R
from sarco_gui.app import parse_gui_args
from sarco_gui.config import Config
from sarco_gui.gui.drawing import fix_axes, set_time_span, time_plot
from sarco_gui.gui.windows.main_window import MainWindow

T = np.arange(0, 300, 0.01)
Y = 2.5 + 0.05 * np.random.default_rng(1).standard_normal(len(T))
LENGTHS = range(500, 20_000, 37)
SETTLE_PASSES = 12  # a range that still moves after this many: the loop (one change a pass)


def _restless_lengths(qtbot, follow_data: bool, lengths=LENGTHS,
                     first: bool = False) -> list[tuple[int, int, int]]:
    """(width, length) of data after whose drawing the plot's range still moves on its own
    (``first``: stop at the first)."""
    out = []
    for width in (420, 560):
        out += _restless(qtbot, follow_data, width, lengths, first)
        if first and out:
            break
    return out


def _restless(qtbot, follow_data: bool, width: int, lengths,
              first: bool) -> list[tuple[int, int, int]]:
    if follow_data:  # the plot as the window built it before: its time axis auto-ranges
        w = pg.PlotWidget(title="Radial force Fr")
        w.setLabel("left", "force [N]")
        w.setLabel("bottom", "time", units="s")
        w.getPlotItem().setDownsampling(auto=True, mode="peak")
        fix_axes(w)
    else:
        w = time_plot("Radial force Fr", "force [N]")
    w.getPlotItem().setClipToView(True)
    qtbot.addWidget(w)
    curve = w.plot([], [], pen="k", antialias=False)
    vb = w.getPlotItem().getViewBox()
    w.resize(width, 200)
    w.show()
    qtbot.waitExposed(w)
    changes = [0]
    vb.sigRangeChanged.connect(lambda *_: changes.__setitem__(0, changes[0] + 1))
    restless = []
    for n in lengths:
        curve.setData(T[:n], Y[:n])
        if follow_data:
            vb.enableAutoRange(x=True)  # what the window did before
        else:
            set_time_span(w, T[0], T[n - 1])
        qtbot.wait(1)  # the repaint and the range change it may bring
        changes[0] = 0
        # a fixed number of passes of the event loop, not a time: the loop repaints and moves
        # the range once a pass, however slow a loaded machine makes each (a 15 ms window
        # saw no loop at all once, with other jobs on both cores)
        for _ in range(SETTLE_PASSES):
            QCoreApplication.processEvents()
        if changes[0] > 2:  # nothing was changed since: the range must stay put
            restless.append((width, n, changes[0]))
            if first:
                break
    return restless


def test_time_plots_settle_after_every_redraw(qtbot):
    """Every other length of the detector's range (the auto-ranged axis loops at many of them:
    a loop that came back would show at some of these too)."""
    assert _restless_lengths(qtbot, follow_data=False, lengths=LENGTHS[::2]) == []


def test_the_detector_sees_the_loop_of_a_time_axis_that_follows_the_data(qtbot):
    """The same plot with the time axis auto-ranged loops for some lengths (pyqtgraph 0.14):
    proof that the test above would see the loop if it came back."""
    restless = _restless_lengths(qtbot, follow_data=True, first=True)
    if not restless and pg.__version__ != "0.14.0":
        pytest.skip(f"pyqtgraph {pg.__version__} may have fixed the loop")
    assert restless, "expected the auto-ranged time axis to loop for some length"


def test_the_scanning_window_sets_its_time_span_and_scrolls(qtbot, tmp_path):
    from sarco_gui.gui.windows.main_window import LIVE_SPAN_S

    win = MainWindow(Config(), parse_gui_args(["--sessions-dir", str(tmp_path)]))
    qtbot.addWidget(win)
    win.on_record(R.CalibrationRecord(0.0, (0.0, 0.0, 0.0), 0.1))
    k = 0
    for t_last, span in ((34.99, [5.0, 34.99]), (204.99, [204.99 - LIVE_SPAN_S, 204.99])):
        while 5 + k * 0.01 <= t_last + 1e-9:
            win.on_record(R.TelemetryRecord(5 + k * 0.01, "Sweep", 150.0, 30.0, -40 + k * 0.001,
                                            2.0, 2.5, 2.5))
            k += 1
        win.redraw_all()
        for p in win.telemetry.plots:
            vb = p.getPlotItem().getViewBox()
            assert not vb.autoRangeEnabled()[0]
            assert vb.viewRange()[0] == pytest.approx(span)


def test_the_auto_range_button_cannot_hand_the_time_axis_back_to_pyqtgraph(qtbot):
    w = time_plot("Radial force Fr", "force [N]")
    qtbot.addWidget(w)
    w.plot(T[:6000], Y[:6000])
    set_time_span(w, 0.0, 10.0)
    vb = w.getPlotItem().getViewBox()
    w.getPlotItem().autoBtnClicked()  # what the "A" button does
    assert not vb.autoRangeEnabled()[0]
    assert vb.viewRange()[0] == pytest.approx([T[0], T[5999]], abs=0.2)  # all the data
    vb.enableAutoRange(x=True)  # the menu's "X axis: Auto"
    assert not vb.autoRangeEnabled()[0]
