"""Garbage cycles are collected in the GUI thread only, whichever thread made them."""

import gc
import threading

from sarco_gui.gui.main import GuiThreadCollector


class Cycle:
    def __init__(self):
        self.me = self


def test_cycles_made_by_another_thread_are_collected_in_the_gui_thread(qtbot):
    where = []

    def seen(phase, info):
        if phase == "start":
            where.append(threading.current_thread())

    collector = GuiThreadCollector(interval_s=0.05)
    gc.callbacks.append(seen)
    try:
        # the scan launcher's reader does this: many objects, some in cycles
        t = threading.Thread(target=lambda: [Cycle() for _ in range(50_000)], name="reader")
        t.start()
        t.join()
        qtbot.wait(200)  # the GUI thread's timer collects them
    finally:
        gc.callbacks.remove(seen)
        collector.stop()
    assert gc.isenabled()
    assert where, "nothing was collected"
    assert all(th is threading.main_thread() for th in where), [th.name for th in where]
