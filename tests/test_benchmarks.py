"""The benchmarks keep running, and their load-independent targets keep being met.

Each smoke run uses ``--check-accuracy``: it exits 1 when an accuracy, correctness, coverage or
count target misses, and the test also reads the summary line. Timing targets (speed ratios,
time budgets) are only required to be printed: on a shared machine they move with the load.
"""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks._targets import SUMMARY_TIMING, SUMMARY_UNTIMED, Targets

ROOT = Path(__file__).resolve().parents[1]


def _bench(script: str, *args: str, timeout: float) -> str:
    """stdout of ``script --quick --check-accuracy ARGS``, which must exit 0."""
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), "--quick",
                        "--check-accuracy", *args], capture_output=True, text=True,
                       timeout=timeout, cwd=ROOT)
    if r.returncode != 0:  # the whole output: pytest would cut a long assertion message
        pytest.fail(f"{script} --quick exit {r.returncode}\n--- stdout\n{r.stdout[-3000:]}"
                    f"\n--- stderr\n{r.stderr[-3000:]}", pytrace=False)
    return r.stdout


def _assert_met(out: str, untimed: list[str], timing: list[str]) -> None:
    """Every load-independent target passed (by name and in the summary count); every timing
    target was reported, met or not."""
    for name in untimed:
        assert f"[PASS] {name}:" in out, name
    for name in timing:
        assert re.search(rf"\[(PASS|MISS)\] \(timing\) {re.escape(name)}:", out), name
    m = re.search(rf"^{SUMMARY_UNTIMED}: (\d+) of (\d+) met$", out, re.M)
    assert m and int(m[1]) == int(m[2]) == len(untimed), m and m[0]
    m = re.search(rf"^{SUMMARY_TIMING}: \d+ of (\d+) met", out, re.M)
    assert m and int(m[1]) == len(timing), m and m[0]


def test_targets_gate_only_on_load_independent_misses(capsys):
    t = Targets()
    t("accurate", True, "", timing=False)
    t("fast", False, "slow today", timing=True)
    assert t.finish(check_accuracy=True) == 0  # a timing miss alone does not fail
    assert t.finish(check=True) == 1
    t("correct", False, "wrong", timing=False)
    assert t.finish(check_accuracy=True) == 1
    assert t.finish() == 0  # no check asked
    out = capsys.readouterr().out
    assert "[MISS] (timing) fast: slow today" in out and "[MISS] correct: wrong" in out
    assert f"{SUMMARY_UNTIMED}: 1 of 2 met" in out
    assert f"{SUMMARY_TIMING}: 0 of 1 met" in out
    with pytest.raises(TypeError):
        t("unclassified", True, "")  # every target says which kind it is


def test_fit_bench_quick_meets_its_accuracy_targets():
    out = _bench("fit_bench.py", timeout=600)
    _assert_met(out, untimed=["geometric converges to the generic solver's optimum",
                              "geometric radius spread within 5 % of KCR",
                              "geometric radius bias under 0.05 mm",
                              "robust centre and radius errors within 20 % of the outlier-free "
                              "KCR bound"],
                timing=["geometric ≥ 2× faster than circle-fit least_squares_circle at 1 164",
                        "geometric ≥ 1.5× faster than circle-fit least_squares_circle at 100 000",
                        "pratt ≥ 5× faster than circle-fit prattSVD at 100 000",
                        "full-resolution 8-cloud pipeline under 0.5 s"])


def test_scan_bench_quick_meets_its_load_independent_targets():
    """A 20° continuous scan in lockstep simulated time, the twin's physics at its faithful
    defaults over the in-memory link (the pseudo-terminals are the end-to-end scan's, in
    tests/engine/test_scan.py)."""
    out = _bench("scan_bench.py", "--modes", "continuous", "--link", "memory", timeout=900)
    assert "radial force SD" in out
    _assert_met(out, untimed=["continuous: reaches Done",
                              "continuous: force 2.50 N with SD ≤ 0.08 N",
                              "continuous: never above the 10 N hard limit",
                              "continuous: bean-curd thickness SD ≤ 0.1 mm",
                              "continuous: sweep rate for 71.5° in ≤ 60 s",
                              "continuous: a frame at least every 0.5°",
                              "capture + fit ≤ 15 s device time"],
                timing=["fit computation ≤ 1 s"])


@pytest.mark.skipif(shutil.which("xvfb-run") is None,
                    reason="xvfb-run not installed (installer/setup.sh test installs xvfb)")
def test_gui_bench_quick_3d_draws_the_clouds():
    """The 3D part only, under Xvfb (about 10 s; the scan heartbeat part takes a minute)."""
    out = _bench("gui_bench.py", "--parts", "3d", timeout=300)
    _assert_met(out, untimed=["3D: 8 full-band clouds drawn, thinned to the point budget"],
                timing=["3D: ≥ 20 redraws/s with 8 full-band clouds"])



def test_sim_bench_quick_runs():
    """A device workout on the pty and the memory link (a few seconds), not the scans."""
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sim_bench.py"), "--quick",
                        "--variants", "memory"], capture_output=True, text=True, timeout=300,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "ratios against 'pty'" in r.stdout and "memory" in r.stdout



def test_measure_speed_quick_analyses_every_frame():
    out = _bench("measure_speed.py", timeout=300)
    _assert_met(out, ["every frame analysed"], ["≥ 60 frames/s on one core"])
