"""The panorama and its automatic outlines on whole twin sweeps (issue 13).

    python benchmarks/panorama_bench.py [--session DIR ...] [--check | --check-accuracy]

Without ``--session``, scans the bean-curd phantom and the thigh on the default twin (the
paper's sweep, θ −41.5 … 30°, ~590 frames each, seed-7 device with its calibration; ~80 s)
into a temporary folder. For each session:

- **speed**: reading every frame (PNG decode: the baseline, measured in the same run) and
  compounding them (``build_panorama``, reading included); target ≤ 2 s for the sweep;
- **accuracy** against the twin's truth (``benchmarks/_panorama_truth.py``: the twin's
  displayed boundaries placed by the true poses and the device's true image-to-probe
  transform, over the same swept range): each automatic region's area (bean curd ≤ 3 %,
  thigh layers ≤ 5 %) and the median distance of its outline to the true one (bean curd
  ≤ 0.3 mm).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _panorama_truth import truth_outlines  # noqa: E402
from _targets import Targets  # noqa: E402

from sarco_gui.analysis.csa import boundary_distances  # noqa: E402
from sarco_gui.analysis.rf_border import MIN_PATH_MM, MIN_Z  # noqa: E402
from sarco_gui.store.catalog import open_session  # noqa: E402
from sarco_gui.store.panorama_file import (  # noqa: E402
    auto_outlines,
    build_panorama,
    session_poses,
    session_subject,
)

AREA_TOL = {"bean curd": 0.03, "subcutaneous fat": 0.05, "rectus femoris": 0.05,
            "vastus intermedius": 0.05}


def _scan(phantom: str, out: Path) -> Path:
    from sarco_gui.config import Config  # noqa: PLC0415
    from sarco_gui.devices.factory import open_configured  # noqa: PLC0415
    from sarco_gui.runner import run_scan  # noqa: PLC0415

    folder = out / phantom
    devs = open_configured(Config(), speed=None, phantom=phantom)
    try:
        run_scan(devs, Config(), folder, subject="bench", operator="bench")
    finally:
        devs.close()
    return folder


def bench(folder: Path, t: Targets) -> None:
    data = open_session(folder)
    subject = session_subject(data.meta)
    print(f"\n{folder} ({subject}, {data.n_frames} frames)")
    t0 = time.perf_counter()
    for i in range(data.n_frames):
        data.frame_image(i)
    read_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    info = build_panorama(folder, data=data)
    build_s = time.perf_counter() - t0
    print(f"  reading the frames {read_s:.2f} s; reading + compounding {build_s:.2f} s "
          f"({build_s / read_s:.2f} × the reading); {info.meta['n_frames_used']} frames used")
    t(f"{subject}: sweep compounded in ≤ 2 s", build_s <= 2.0,
      f"{build_s:.2f} s for {info.meta['n_frames_used']} frames "
      f"({build_s / read_s:.2f} × reading them)", timing=True)
    poses = session_poses(data)
    t0 = time.perf_counter()
    auto = auto_outlines(data, poses, subject, panorama=info.panorama)
    print(f"  automatic outlines: {time.perf_counter() - t0:.2f} s "
          f"({auto.get('n_frames_analysed')} frames analysed)")
    if auto.get("rf_border"):
        print("  rectus femoris's borders, at the lower and the higher angles (median ridge z, "
              "mm of path; found at z ≥ "
              f"{MIN_Z} over ≥ {MIN_PATH_MM} mm): {auto['rf_border']}")
    if auto.get("vi_border"):
        print("  vastus intermedius's side borders, at the lower and the higher angles (the "
              f"same rule; an end whose border is not used keeps the radial closure): "
              f"{auto['vi_border']}")
    truth, _ = truth_outlines(data, subject, auto["centre_mm"], poses.z_mm)
    for name, tr in truth.items():
        a = auto["outlines"].get(name)
        if a is None:
            t(f"{subject}: {name} area within {AREA_TOL[name]:.0%}", False,
              f"not outlined (truth {tr.area_cm2:.2f} cm² over {tr.angle_range_deg[0]:.1f}° … "
              f"{tr.angle_range_deg[1]:.1f}°)", timing=False)
            continue
        err = a.area_cm2 / tr.area_cm2 - 1
        dist = float(np.median(boundary_distances(a.polygon_mm, tr.polygon_mm)))
        t(f"{subject}: {name} area within {AREA_TOL[name]:.0%}", abs(err) <= AREA_TOL[name],
          f"{a.area_cm2:.2f} cm² vs truth {tr.area_cm2:.2f} ({100 * err:+.1f} %); outlined "
          f"{a.angle_range_deg[0]:.1f}° … {a.angle_range_deg[1]:.1f}°, truth "
          f"{tr.angle_range_deg[0]:.1f}° … {tr.angle_range_deg[1]:.1f}°; boundary median "
          f"{dist:.2f} mm", timing=False)
        if name == "bean curd":
            t("bean curd: boundary within 0.3 mm (median)", dist <= 0.3, f"{dist:.3f} mm",
              timing=False)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--session", action="append", type=Path, default=[])
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--check-accuracy", action="store_true")
    args = ap.parse_args(argv)
    t = Targets()
    with tempfile.TemporaryDirectory(prefix="panorama-bench-") as tmp:
        sessions = args.session or [_scan(p, Path(tmp)) for p in ("bean-curd", "thigh")]
        for s in sessions:
            bench(s, t)
    return t.finish(args.check, args.check_accuracy)


if __name__ == "__main__":
    sys.exit(main())
