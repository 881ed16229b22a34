"""The benchmarks must keep running (their numbers are read from their output, not asserted)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_fit_bench_quick_runs_and_reports_every_target():
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "fit_bench.py"), "--quick"],
                       capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    out = r.stdout
    assert "targets met" in out
    for name in ("generic solver's optimum", "least_squares_circle at 1 164", "prattSVD at 100 000",
                 "spread within 5 % of KCR", "outlier-free KCR", "under 0.5 s"):
        assert name in out, name


def test_scan_bench_quick_runs():
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "scan_bench.py"), "--quick",
                        "--modes", "continuous"], capture_output=True, text=True, timeout=900,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "targets met" in r.stdout and "radial force SD" in r.stdout


def test_gui_bench_quick_3d_runs():
    """The 3D part only (about 15 s under Xvfb; the scan heartbeat part takes a minute)."""
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "gui_bench.py"), "--quick",
                        "--parts", "3d"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "targets met" in r.stdout and "3D: ≥ 20 redraws/s" in r.stdout


def test_sim_bench_quick_runs():
    """A device workout on the pty and the memory link (a few seconds), not the scans."""
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sim_bench.py"), "--quick",
                        "--variants", "memory"], capture_output=True, text=True, timeout=300,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "ratios against 'pty'" in r.stdout and "memory" in r.stdout
