"""Whole GUI scans on a loaded PC: do they all end Done, with every frame recorded?

    python benchmarks/loaded_scans.py                    # 10 scans at --speed 4, 3 at --speed 1
    python benchmarks/loaded_scans.py --fast 2 --real 0  # a quick look
    python benchmarks/loaded_scans.py --hogs 0           # the same on an idle machine
    python benchmarks/loaded_scans.py --quick            # one short scan (θ −10…0°) at 4×

Each scan is the app itself (``sarco-gui --sim --autostart --quit-when-done``, the faithful
pty twin, the bean-curd phantom) while ``--hogs`` other processes (default: one per core) keep
every core busy, as a virus scan or an update would. Per scan it prints how the session ended,
the frames recorded, the frames dropped (no pose or force near them), the watchdog faults, how
often the axes were held for late data, and the warnings. The targets are counts (every scan
Done, no frame dropped): load-independent by intent, since the point is that load must not
change them. The whole run takes about 15 minutes (a real-time scan lasts about 2.5).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _targets import Targets  # noqa: E402

DROPPED = "not recorded"  # the end of a dropped frame's warning (engine/tagging.py)


# A busy loop that ends when its parent does (re-parented): a benchmark killed by a timeout
# must not leave a core burning under whatever runs next.
_HOG = "import os\nparent = os.getppid()\nwhile os.getppid() == parent:\n    pass\n"


def _hogs(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", _HOG]) for _ in range(n)]


def _gui_command() -> list[str]:
    exe = Path(sys.executable).with_name("sarco-gui")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "sarco_gui.gui.main"]


def one_scan(speed: str, folder: Path, i: int, timeout_s: float,
             config: Path | None = None) -> dict:
    env = dict(os.environ, QT_QPA_PLATFORM=os.environ.get("QT_QPA_PLATFORM", "offscreen"))
    cmd = [*_gui_command(), "--sim", "--autostart", "--quit-when-done", "--speed", speed,
           "--sessions-dir", str(folder), "--subject", f"load-{i:02d}", "--operator", "bench",
           *(["--config", str(config)] if config else [])]
    t0 = time.monotonic()
    try:
        rc = subprocess.run(cmd, env=env, capture_output=True, text=True,
                            timeout=timeout_s).returncode
    except subprocess.TimeoutExpired:
        rc = None
    wall = time.monotonic() - t0
    sessions = sorted(p for p in folder.iterdir() if (p / "session.json").exists())
    if not sessions:
        return {"state": "no session", "reason": f"exit {rc}", "frames": 0, "dropped": 0,
                "warnings": [], "wall_s": wall, "rc": rc}
    meta = json.loads((sessions[-1] / "session.json").read_text())
    warnings = [w["message"] for w in meta.get("warnings", [])]
    n_frames = len(list((sessions[-1] / "frames").glob("*.png")))
    return {"state": meta.get("state"), "reason": meta.get("reason", ""), "frames": n_frames,
            "dropped": sum(DROPPED in w for w in warnings), "warnings": warnings,
            "wall_s": wall, "rc": rc}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fast", type=int, default=10, help="scans at --speed 4 (default 10)")
    ap.add_argument("--real", type=int, default=3, help="scans at --speed 1 (default 3)")
    ap.add_argument("--hogs", type=int, default=None,
                    help="busy processes beside the scans (default: one per core; --quick: one,"
                         " the test suite's other worker keeping the other core busy)")
    ap.add_argument("--quick", action="store_true",
                    help="one scan at --speed 4 over θ −10…0° (the test suite's smoke run)")
    Targets.add_arguments(ap)
    args = ap.parse_args(argv)
    target = Targets()
    root = Path(tempfile.mkdtemp(prefix="sarco-loaded-"))
    config = None
    if args.hogs is None:
        args.hogs = 1 if args.quick else (os.cpu_count() or 2)
    if args.quick:  # a short sweep, the faithful pty link, a lighter depth mode, the scan
        # plane near the linear guide's home (1 s of travel there, not 7.5 s, as in the GUI tests)
        args.fast, args.real = 1, 0
        config = root / "short.toml"
        config.write_text("[scan]\ntheta_start_deg = -10.0\ntheta_end_deg = 0.0\n"
                          "[capture]\nscan_z_mm = 25.0\n"
                          "[devices]\nsim_camera_mode = \"848x480\"\n")
    hogs = _hogs(args.hogs)
    results = []
    try:
        print(f"{args.hogs} busy process(es) beside each scan; sessions in {root}")
        plan = [("4", 240.0)] * args.fast + [("1", 600.0)] * args.real
        for i, (speed, timeout_s) in enumerate(plan):
            folder = root / f"scan-{i:02d}"
            folder.mkdir()
            r = one_scan(speed, folder, i, timeout_s, config)
            r["speed"] = speed
            results.append(r)
            others = [w for w in r["warnings"] if DROPPED not in w]
            print(f"  scan {i + 1:2d} at --speed {speed}: {r['state']:<9} {r['frames']:4d} frames,"
                  f" {r['dropped']} dropped, {r['wall_s']:5.0f} s"
                  + (f" — {r['reason']}" if r["state"] != "done" else "")
                  + (f"; warnings: {'; '.join(others)}" if others else ""), flush=True)
    finally:
        for h in hogs:
            h.kill()
        for h in hogs:
            h.wait()
    for speed in ("4", "1"):
        rs = [r for r in results if r["speed"] == speed]
        if not rs:
            continue
        done = sum(r["state"] == "done" for r in rs)
        dropped = sum(r["dropped"] for r in rs)
        target(f"scans at --speed {speed} that end Done", done == len(rs),
               f"{done} of {len(rs)}", timing=False)
        target(f"frames dropped at --speed {speed}", dropped == 0,
               f"{dropped} of {dropped + sum(r['frames'] for r in rs)}", timing=False)
    shutil.rmtree(root, ignore_errors=True)
    return target.finish(args.check, args.check_accuracy)


if __name__ == "__main__":
    sys.exit(main())
