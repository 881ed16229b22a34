"""GUI benchmark: 3D redraw rate, telemetry plot redraw time, GUI heartbeat during a scan.

    python benchmarks/gui_bench.py            # all three, the full default θ range
    python benchmarks/gui_bench.py --quick    # shorter runs, a −10…0° scan
    python benchmarks/gui_bench.py --check    # exit 1 if a target is missed
    python benchmarks/gui_bench.py --check-accuracy   # exit 1 if a load-independent one is

Runs under Xvfb with the xcb platform (OpenGL through Mesa's llvmpipe, no GPU): the script
re-executes itself under ``xvfb-run`` unless it already runs there. Every figure is set beside a
baseline measured in the same run (an empty 3D scene, 10 s of telemetry, an idle window).
Rates, redraw times and stalls are timing targets; what is drawn and how the scan ends are
load-independent (see ``_targets.py``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _targets import Targets  # noqa: E402

target = Targets()
_MARK = "SARCO_GUI_BENCH_XVFB"


def _under_xvfb(argv: list[str]) -> int | None:
    """Re-run this script under xvfb-run with QT_QPA_PLATFORM=xcb; None if already there or
    xvfb-run is missing (then the 3D part is reported as not measured)."""
    if os.environ.get(_MARK) or shutil.which("xvfb-run") is None:
        return None
    env = dict(os.environ, QT_QPA_PLATFORM="xcb", **{_MARK: "1"})
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", sys.executable,
           str(Path(__file__).resolve()), *argv]
    return subprocess.call(cmd, env=env)


def _pump(app, seconds: float) -> None:
    from PySide6.QtCore import QEventLoop, QTimer

    loop = QEventLoop()
    QTimer.singleShot(int(seconds * 1000), loop.quit)
    loop.exec()


# --- 1. 3D redraw rate --------------------------------------------------------------------
def _synthetic_clouds(n: int, rng) -> list[tuple[float, np.ndarray]]:
    """8 full-band captures of a thigh-like cylinder (r 65 mm), each the patch facing θ."""
    out = []
    for th in (-40.0, -30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0):
        a = np.radians(rng.uniform(th - 30, th + 30, n))
        r = 65.0 + rng.normal(0, 0.5, n)
        out.append((th, np.column_stack([17.8 + r * np.sin(a), -6.2 + r * np.cos(a),
                                         rng.uniform(0, 300, n)]).astype(np.float32)))
    return out


def _orbit_rate(app, view, seconds: float) -> float:
    """Redraws per second while the camera orbits one step per timer tick, as fast as the
    event loop goes (a zero-interval timer)."""
    from PySide6.QtCore import QTimer

    tick = QTimer()
    tick.setInterval(0)
    tick.timeout.connect(lambda: view.view.orbit(0.7, 0.0))
    _pump(app, 0.5)  # first frames: shaders compiled, buffers uploaded
    tick.start()
    _pump(app, 0.5)
    n0, t0 = view.paint_count, time.perf_counter()
    _pump(app, seconds)
    n1, t1 = view.paint_count, time.perf_counter()
    tick.stop()
    return (n1 - n0) / (t1 - t0)


def bench_3d(app, quick: bool) -> None:
    from sarco_gui.gui.views import CloudView3D

    print("\n== 3D view: redraws per second while orbiting (800 × 600) ==")
    seconds = 2.0 if quick else 5.0
    v = CloudView3D()  # one view: pyqtgraph's GL items cache shaders per process
    v.resize(800, 600)
    v.show()
    if not v.available:
        print(f"  not measured: {v.unavailable_reason}")
        target("3D: 8 full-band clouds drawn, thinned to the point budget", False, "no OpenGL",
               timing=False)
        target("3D: ≥ 20 redraws/s with 8 full-band clouds", False, "no OpenGL", timing=True)
        v.close()
        return
    base = _orbit_rate(app, v, seconds)
    print(f"  {'empty scene':<28}{base:8.1f} /s   (baseline)")
    clouds = _synthetic_clouds(150_000, np.random.default_rng(0))
    t0 = time.perf_counter()
    for th, pts in clouds:
        v.add_cloud(th, pts)
    add_ms = (time.perf_counter() - t0) * 1000
    v.set_fit({"arcs": [dict(cx=17.8, cy=-6.2, r=65.0, start_deg=-100.0, end_deg=0.0),
                        dict(cx=17.8, cy=-6.2, r=65.0, start_deg=0.0, end_deg=100.0)]}, 150.0)
    v.set_probe(80.0, -5.0, 3.0, 150.0)
    rate = _orbit_rate(app, v, seconds)
    print(f"  {'8 × 150 000 points':<28}{rate:8.1f} /s   ratio to empty {rate / base:.3f}; "
          f"{v.n_displayed()} points shown; adding the 8 clouds took {add_ms:.0f} ms")
    # what the GL scatter holds, and that it was drawn at all (any rate > 0): not the rate
    budget = min(sum(len(p) for _, p in clouds), v.max_points)
    in_scatter = len(v._scatter.pos)
    target("3D: 8 full-band clouds drawn, thinned to the point budget",
           rate > 0 and in_scatter == v.n_displayed() == budget,
           f"{in_scatter} points in the scatter, budget {budget}, "
           f"{'drawn' if rate > 0 else 'never drawn'}", timing=False)
    target("3D: ≥ 20 redraws/s with 8 full-band clouds", rate >= 20,
           f"{rate:.1f} /s ({v.n_displayed()} of {8 * 150_000} points drawn)", timing=True)
    v.close()


# --- 2. telemetry plots -------------------------------------------------------------------
def _window(sessions: Path, theta=None):
    from sarco_gui.app import parse_gui_args
    from sarco_gui.config import Config
    from sarco_gui.gui.windows.main_window import MainWindow

    cfg = Config()
    if theta is not None:
        cfg = dataclasses.replace(cfg, scan=dataclasses.replace(
            cfg.scan, theta_start_deg=theta[0], theta_end_deg=theta[1]))
    opts = parse_gui_args(["--sessions-dir", str(sessions), "--speed", "max",
                           "--settings", str(sessions / "settings.toml")])
    return MainWindow(cfg, opts)


def _telemetry(n: int) -> dict:
    t = np.arange(n) / 100.0
    return {"t_s": t, "r_mm": 80 + 2 * np.sin(t / 7), "theta_deg": -41.5 + (t % 60),
            "psi_deg": 3 * np.sin(t / 3), "force_n": 2.5 + 0.05 * np.sin(t * 9),
            "force_setpoint_n": np.full(n, 2.5), "z_mm": np.full(n, 150.0)}


def _redraw_ms(app, win, rows: int, reps: int, whole: bool = False) -> np.ndarray:
    """Time of one live redraw: 3 new rows (30 ms at 100 Hz) appended to the window's view
    model, ``redraw()``, then the repaint of the three plots (or of the whole window) and one
    event-loop pass for the scene updates pyqtgraph defers; the model holds ``rows`` rows."""
    from sarco_gui import records as R

    data = _telemetry(rows + 3 * reps + 50)
    win.model.reset()
    win.model.feed(R.CalibrationRecord(-1.0, (0.0, 0.0, 0.0), 0.1))  # force is plotted
    win.model.extend_telemetry(**{k: v[:rows] for k, v in data.items()})
    i = rows
    out = []
    for k in range(reps + 3):
        win.model.extend_telemetry(**{c: v[i:i + 3] for c, v in data.items()})
        i += 3
        t0 = time.perf_counter()
        win.redraw_all()  # plots and views: the worst case
        for w in (win,) if whole else win.telemetry.plots:
            w.repaint()  # paint now, not at the next event-loop pass
        app.processEvents()  # and the deferred scene updates
        if k >= 3:  # the first redraws re-range the axes
            out.append((time.perf_counter() - t0) * 1000)
    return np.array(out)


def bench_plots(app, quick: bool, tmp: Path) -> None:
    print("\n== telemetry plots: one redraw of the main window's r, θ/ψ and Fr plots ==")
    win = _window(tmp / "plots")
    win.show()
    _pump(app, 0.5)
    win._timer.stop()  # only the redraws we time
    reps = 20 if quick else 60
    from sarco_gui.view import TELEMETRY_CAPACITY

    short = _redraw_ms(app, win, 1000, reps)
    full = _redraw_ms(app, win, TELEMETRY_CAPACITY + 500, reps)  # full and wrapped
    for label, ms in (("10 s (1 000 rows)", short), ("15 min (90 000 rows)", full)):
        print(f"  {label:<24} mean {ms.mean():6.2f} ms  median {np.median(ms):6.2f} ms  "
              f"p95 {np.percentile(ms, 95):6.2f} ms  max {ms.max():6.2f} ms")
    whole = _redraw_ms(app, win, TELEMETRY_CAPACITY + 500, reps, whole=True)
    print(f"  (15 min, repainting the whole 1400 × 900 window: mean {whole.mean():.2f} ms, "
          f"p95 {np.percentile(whole, 95):.2f} ms)")
    ratio = full.mean() / short.mean()
    print(f"  ratio 15 min / 10 s (means): {ratio:.2f}")
    target("plots: 15 min / 10 s redraw ratio ≤ 3", ratio <= 3, f"{ratio:.2f}", timing=True)
    target("plots: ≤ 25 ms per redraw with 15 min of telemetry", full.mean() <= 25,
           f"mean {full.mean():.1f} ms, p95 {np.percentile(full, 95):.1f} ms", timing=True)
    win.close()


# --- 3. heartbeat during a scan -----------------------------------------------------------
class _Timed:
    """Wraps a callable and records (start, end) of every call."""

    def __init__(self, name: str, fn, log: list) -> None:
        self.name, self.fn, self.log = name, fn, log

    def __call__(self, *a):
        t0 = time.perf_counter()
        try:
            return self.fn(*a)
        finally:
            self.log.append((t0, time.perf_counter(), self.name))


def _instrument(win, log: list) -> None:
    """Time the GUI's own work: the redraw timer, the bridge's drain and, inside the drain,
    each record slot by record type."""
    win._timer.timeout.disconnect()
    win._timer.timeout.connect(_Timed("redraw (40 Hz timer)", win.redraw, log))
    win.bridge._timer.timeout.disconnect()
    win.bridge._timer.timeout.connect(_Timed("bridge drain (all slots)", win.bridge.drain, log))
    win.bridge.record.disconnect()

    def on_record(rec, slot=win.on_record):
        t0 = time.perf_counter()
        slot(rec)
        log.append((t0, time.perf_counter(), f"  slot: {type(rec).__name__}"))

    win.bridge.record.connect(on_record)

    import gc

    started: dict[int, float] = {}

    def gc_timer(phase, info):  # garbage collections in this process, by generation
        if phase == "start":
            started[info["generation"]] = time.perf_counter()
        elif info["generation"] in started:
            log.append((started.pop(info["generation"]), time.perf_counter(),
                        f"  garbage collection (gen {info['generation']})"))

    gc.callbacks.append(gc_timer)

    from PySide6.QtCore import QEvent

    def event(ev, base=win.event):  # the window paints all its widgets on UpdateRequest
        if ev.type() != QEvent.Type.UpdateRequest:
            return base(ev)
        t0 = time.perf_counter()
        try:
            return base(ev)
        finally:
            log.append((t0, time.perf_counter(), "window repaint (UpdateRequest)"))

    win.event = event


class _PaintLog:
    """App-wide event filter noting when each widget's paint began (a paint ends about where
    the next one begins), so the worst repaints can name the panels they drew."""

    def __init__(self, app) -> None:
        from PySide6.QtCore import QEvent, QObject

        events: list[tuple[float, str]] = []
        self.events = events
        paint = QEvent.Type.Paint

        def name(obj) -> str:
            size = f"{obj.width()}×{obj.height()}"
            while type(obj).__name__ == "QWidget" and obj.parent() is not None:
                obj = obj.parent()  # a viewport or a container: name what holds it
            n = f"{type(obj).__name__} {size}"
            title = getattr(getattr(obj, "plotItem", None), "titleLabel", None)
            if title is not None and title.text:
                return f"{n} '{title.text[:28]}'"
            text = obj.text() if callable(getattr(obj, "text", None)) else ""
            return f"{n} '{text[:28]}'" if text else n

        class Filter(QObject):
            def eventFilter(self, obj, ev):  # noqa: N802 - Qt API
                if ev.type() == paint:
                    events.append((time.perf_counter(), name(obj)))
                return False

        self._filter = Filter()
        app.installEventFilter(self._filter)

    def between(self, a: float, b: float) -> list[tuple[float, str]]:
        """(ms until the next paint or ``b``, widget) of the paints that began in [a, b]."""
        ev = [e for e in self.events if a <= e[0] <= b]
        return [(1000 * ((ev[k + 1][0] if k + 1 < len(ev) else b) - t), n)
                for k, (t, n) in enumerate(ev)]


def _heartbeat(app, until, period_ms: int = 5) -> np.ndarray:
    """(wall, GUI-thread CPU) times of the ticks of a ``period_ms`` timer in the GUI thread
    until ``until()`` is true."""
    from PySide6.QtCore import QEventLoop, Qt, QTimer

    ticks: list[tuple[float, float]] = []
    loop = QEventLoop()
    hb = QTimer()
    hb.setTimerType(Qt.TimerType.PreciseTimer)
    hb.setInterval(period_ms)

    def tick():
        ticks.append((time.perf_counter(), time.thread_time()))
        if until():
            loop.quit()

    hb.timeout.connect(tick)
    hb.start()
    loop.exec()
    hb.stop()
    return np.array(ticks)


class _GilSampler(threading.Thread):
    """A Python thread that wakes every 10 ms; when it wakes late, another thread held the GIL
    (or the CPU) meanwhile, and the other threads' stacks at that moment show which one."""

    def __init__(self) -> None:
        super().__init__(name="gil-sampler", daemon=True)
        self.late: list[tuple[float, float, str]] = []  # (woke at, late by s, where)
        self.stop = threading.Event()

    def run(self) -> None:
        me, main = threading.get_ident(), threading.main_thread().ident
        names = {}
        t_prev = time.perf_counter()
        while not self.stop.wait(0.010):
            t = time.perf_counter()
            if t - t_prev > 0.040:
                names.update({th.ident: th.name for th in threading.enumerate()})
                where = []
                for ident, frame in sys._current_frames().items():
                    if ident in (me, main):
                        continue
                    st = traceback.extract_stack(frame)[-2:]
                    where.append(f"{names.get(ident, ident)}: " + " < ".join(
                        f"{Path(f.filename).name}:{f.lineno} {f.name}" for f in st[::-1]))
                self.late.append((t, t - t_prev - 0.010, " | ".join(where)))
            t_prev = t


def _gaps_report(label: str, ticks: np.ndarray, skip_s: float) -> np.ndarray:
    ticks = ticks[:, 0]
    t = ticks[ticks >= ticks[0] + skip_s]
    g = np.diff(t) * 1000
    print(f"  {label:<34} {len(g):7d} ticks  median {np.median(g):5.1f} ms  "
          f"p99 {np.percentile(g, 99):6.1f} ms  max {g.max():6.1f} ms")
    return g


def bench_heartbeat(app, quick: bool, tmp: Path, paint_log: bool = False) -> None:
    theta = (-10.0, 0.0) if quick else None
    rng = "−10…0°" if quick else "the full default θ range"
    print(f"\n== GUI heartbeat (5 ms timer) during a whole scan at --speed max, {rng} ==")
    win = _window(tmp / "heartbeat", theta)
    from sarco_gui.gui.main import freeze_startup_objects

    freeze_startup_objects()  # as sarco-gui does once its window is built
    win.show()
    _pump(app, 0.5)
    t_idle = time.perf_counter()
    idle = _heartbeat(app, lambda: time.perf_counter() - t_idle > 3.0)
    g_idle = _gaps_report("idle window, 3 s (baseline)", idle, 0.0)

    log: list[tuple[float, float, str]] = []
    _instrument(win, log)
    done: list[str] = []
    win.scan_finished.connect(done.append)
    stages: list[tuple[float, str]] = []
    last = [""]

    def until():
        s = win.status.stage_label.text()
        if s != last[0]:
            last[0] = s
            stages.append((time.perf_counter(), s))
        return bool(done)

    paints = _PaintLog(app) if paint_log else None
    sampler = _GilSampler()
    sampler.start()
    t0 = time.perf_counter()
    win.start_scan()
    ticks = _heartbeat(app, until)
    wall = time.perf_counter() - t0
    sampler.stop.set()
    sampler.join()
    print(f"  scan ended '{done[0]}' after {wall:.1f} s wall; {len(log)} timed GUI calls; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    g = _gaps_report("during the scan (after 1 s)", ticks, 1.0)
    mx, p99 = g.max(), np.percentile(g, 99)
    print(f"  ratio to idle: p99 {p99 / np.percentile(g_idle, 99):.2f}, "
          f"max {mx / g_idle.max():.2f}")

    # where the GUI thread's time went, in total and during the worst gaps
    calls = np.array([(a, b) for a, b, _ in log]) if log else np.zeros((0, 2))
    names = [n for _, _, n in log]
    tot: dict[str, list[float]] = {}
    for (a, b), n in zip(calls, names, strict=True):
        tot.setdefault(n, []).append((b - a) * 1000)
    print("  GUI-thread work during the scan (sum, calls, max per call):")
    for n, v in sorted(tot.items(), key=lambda kv: -sum(kv[1])):
        print(f"    {n:<32} {sum(v):8.0f} ms {len(v):7d} calls  max {max(v):6.1f} ms")
    keep = ticks[:, 0] >= ticks[0, 0] + 1.0
    t, cpu = ticks[keep, 0], ticks[keep, 1]
    worst = np.argsort(np.diff(t))[::-1][:5]
    print("  worst gaps, with the GUI work overlapping them and the stage shown:")
    for i in sorted(worst, key=lambda j: -(t[j + 1] - t[j])):
        a, b = t[i], t[i + 1]
        parts: dict[str, float] = {}
        for (c0, c1), n in zip(calls, names, strict=True):
            ov = min(b, c1) - max(a, c0)
            if ov > 0:
                parts[n] = parts.get(n, 0.0) + ov * 1000
        stage = next((s for ts, s in reversed(stages) if ts <= b), "")
        own = sum(v for k, v in parts.items() if not k.startswith("  "))
        desc = ", ".join(f"{k.strip()} {v:.0f} ms" for k, v in
                         sorted(parts.items(), key=lambda kv: -kv[1])) or "no timed GUI call"
        gui_cpu = 1000 * (cpu[i + 1] - cpu[i])
        print(f"    {1000 * (b - a):6.1f} ms at +{a - t0:6.1f} s [{stage[:40]}]: {desc}; "
              f"GUI thread on the CPU {gui_cpu:.0f} ms (timed work {own:.0f} ms), waiting "
              f"{1000 * (b - a) - gui_cpu:.0f} ms (for the GIL or a core)")
        if paints is not None:
            drawn = sorted(paints.between(a, b), reverse=True)
            print(f"        {len(drawn)} widget paints; longest: " + ", ".join(
                f"{n} {ms:.0f} ms" for ms, n in drawn[:6]))
        for tw, late, where in sampler.late:
            if a <= tw <= b + 0.05:
                print(f"        sampler {1000 * late:4.0f} ms late; other threads: {where}")
    n_late = len(sampler.late)
    held = sum(late for _, late, _ in sampler.late)
    print(f"  a 10 ms Python sampler thread woke ≥ 30 ms late {n_late} times, {held:.1f} s in "
          f"all: the GIL (or both cores) was held that long by the scan's threads")
    target("heartbeat: scan reaches Done", done == ["done"], done[0] if done else "—",
           timing=False)
    target("heartbeat: max stall ≤ 50 ms during the scan", mx <= 50,
           f"max {mx:.1f} ms, p99 {p99:.1f} ms (idle max {g_idle.max():.1f} ms)", timing=True)
    win.close()


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs, a −10…0° scan")
    Targets.add_arguments(ap)
    ap.add_argument("--parts", default="3d,plots,heartbeat")
    ap.add_argument("--paint-log", action="store_true",
                    help="heartbeat: name the widgets painted in the worst gaps (slower)")
    a = ap.parse_args(argv)
    rc = _under_xvfb(argv)
    if rc is not None:
        return rc
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")  # without Xvfb: no 3D, the rest
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    print(f"Qt platform {app.platformName()}")
    parts = a.parts.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        if "3d" in parts:
            bench_3d(app, a.quick)
        if "plots" in parts:
            bench_plots(app, a.quick, Path(tmp))
        if "heartbeat" in parts:
            bench_heartbeat(app, a.quick, Path(tmp), a.paint_log)
    return target.finish(a.check, a.check_accuracy)


if __name__ == "__main__":
    sys.exit(main())
