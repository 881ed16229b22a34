"""Circle-fitting benchmark: this project's fits beside the paper's steepest descent and the peer
libraries a user would otherwise pick (circle-fit, scikit-image), in one run on one machine.

    python benchmarks/fit_bench.py            # full run (about a minute)
    python benchmarks/fit_bench.py --quick    # smoke run (a few seconds, looser statistics)
    python benchmarks/fit_bench.py --check    # exit 1 if a target is missed
    python benchmarks/fit_bench.py --check-accuracy   # exit 1 if a load-independent one is

Every speed figure is a ratio against a peer timed in the same process, interleaved with ours
(batches alternate), so machine load affects both alike. Accuracy is judged against the
Kanatani–Cramér–Rao (KCR) lower bound by Monte Carlo (seeded, so the same on every run). The
speed targets are timing targets, the others load-independent (see ``_targets.py``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _targets import Targets  # noqa: E402

from sarco_gui.core import circles  # noqa: E402
from sarco_gui.core.fitting import fit_arcs, fit_circle  # noqa: E402

target = Targets()


def bench(funcs: dict, budget_s: float, batches: int = 7) -> dict[str, float]:
    """Median seconds per call of each function; batches of the functions alternate."""
    for f in funcs.values():  # warm up, and size each batch to ~budget/batches
        f()
    per = {}
    for k, f in funcs.items():
        t0 = time.perf_counter()
        f()
        per[k] = max(time.perf_counter() - t0, 1e-7)
    reps = {k: max(1, int(budget_s / batches / len(funcs) / v)) for k, v in per.items()}
    times: dict[str, list[float]] = {k: [] for k in funcs}
    for _ in range(batches):
        for k, f in funcs.items():
            t0 = time.perf_counter()
            for _ in range(reps[k]):
                f()
            times[k].append((time.perf_counter() - t0) / reps[k])
    return {k: statistics.median(v) for k, v in times.items()}


def arc(n, cx=17.839, cy=-6.194, r=65.5, span=(-100.0, 100.0), sigma=1.5, rng=None,
        even=False):
    rng = np.random.default_rng(0) if rng is None else rng
    t = np.deg2rad(np.linspace(*span, n) if even else rng.uniform(*span, n))
    true = np.column_stack([cx + r * np.sin(t), cy + r * np.cos(t)])
    return true + rng.normal(0, sigma, true.shape), true


def kcr_sd(true, cx, cy, sigma):
    cov = circles.kcr_covariance(true, cx, cy, sigma)
    return np.sqrt(cov[0, 0] + cov[1, 1]), np.sqrt(cov[2, 2])


# --- peers -----------------------------------------------------------------------------------

def peers():
    import circle_fit
    from skimage.measure import CircleModel, ransac

    def sk_circle(p):
        m = CircleModel.from_estimate(p)
        return (*m.center, m.radius)

    def sk_ransac(p, thr):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m, _ = ransac(p, CircleModel, min_samples=3, residual_threshold=thr, max_trials=200,
                          rng=np.random.default_rng(1))
        return (*m.center, m.radius)

    return {"circle-fit least_squares_circle": lambda p: circle_fit.least_squares_circle(p)[:3],
            "circle-fit prattSVD": lambda p: circle_fit.prattSVD(p)[:3],
            "circle-fit hyper_fit": lambda p: circle_fit.hyper_fit(p)[:3],
            "scikit-image CircleModel": sk_circle}, sk_ransac


def ours():
    def g(p):
        f = fit_circle(p, "geometric")
        return f.cx, f.cy, f.r

    def pr(p):
        f = fit_circle(p, "pratt")
        return f.cx, f.cy, f.r

    def paper(p):
        f = fit_circle(p, "paper")
        return f.cx, f.cy, f.r

    return {"sarco geometric (LM)": g, "sarco pratt": pr, "paper steepest descent": paper}


# --- sections --------------------------------------------------------------------------------

def speed_and_accuracy(quick: bool) -> None:
    print("\n== Speed and accuracy, Table 1 geometry (200° arc, R 65.5 mm, σ = 1.5 mm) ==")
    peer, _ = peers()
    mine = ours()
    budget = 0.3 if quick else 1.5
    trials = 20 if quick else 200
    for n in (32, 1164, 100_000):
        pts, true = arc(n, rng=np.random.default_rng(n))
        funcs = {**mine, **peer}
        if n == 100_000:
            funcs.pop("paper steepest descent")  # 500 full passes: timed separately below
        t = bench({k: (lambda f=f, p=pts: f(p)) for k, f in funcs.items()}, budget)
        sd_c, sd_r = kcr_sd(true, 17.839, -6.194, 1.5)
        mc = trials if n < 100_000 else max(3, trials // 20)
        rng = np.random.default_rng(7)
        errs = {k: [] for k in funcs}
        for _ in range(mc):
            p = true + rng.normal(0, 1.5, true.shape)
            for k, f in funcs.items():
                cx, cy, r = f(p)
                errs[k].append((np.hypot(cx - 17.839, cy + 6.194), r - 65.5))
        print(f"\n  N = {n}   (KCR: centre {sd_c:.4f} mm, radius {sd_r:.4f} mm; {mc} trials)")
        print(f"  {'method':<34}{'time':>12}{'× ours':>9}{'centre/KCR':>12}{'radius/KCR':>12}")
        base = t["sarco geometric (LM)"]
        for k in funcs:
            e = np.array(errs[k])
            rc = np.sqrt(np.mean(e[:, 0] ** 2)) / sd_c
            rr = np.sqrt(np.mean(e[:, 1] ** 2)) / sd_r
            print(f"  {k:<34}{t[k] * 1e3:>10.3f}ms{t[k] / base:>9.2f}{rc:>12.3f}{rr:>12.3f}")
        if n == 32:
            print(f"  (the paper's enhanced method: 9 ms for 32 points in C++ on an i7-3930K; "
                  f"ours {9e-3 / base:.0f}× faster)")
        lsq = t["circle-fit least_squares_circle"] / base
        if n == 1164:
            target("geometric ≥ 2× faster than circle-fit least_squares_circle at 1 164",
                   lsq >= 2.0, f"{lsq:.2f}×", timing=True)
        if n == 100_000:
            target("geometric ≥ 1.5× faster than circle-fit least_squares_circle at 100 000",
                   lsq >= 1.5, f"{lsq:.2f}×", timing=True)
            pr = t["circle-fit prattSVD"] / t["sarco pratt"]
            target("pratt ≥ 5× faster than circle-fit prattSVD at 100 000", pr >= 5.0,
                   f"{pr:.2f}×", timing=True)


def same_optimum() -> None:
    from scipy.optimize import least_squares

    print("\n== Same optimum as a generic least-squares solver (scipy least_squares, tol 1e-15) ==")
    worst = 0.0
    for n, seed in ((32, 1), (1164, 2), (100_000, 3)):
        pts, _ = arc(n, rng=np.random.default_rng(seed))
        f = fit_circle(pts)
        ref = least_squares(lambda p, q=pts: np.hypot(q[:, 0] - p[0], q[:, 1] - p[1]) - p[2],
                            [0.0, 0.0, 50.0], xtol=1e-15, ftol=1e-15, gtol=1e-15).x
        d = np.abs(np.array([f.cx, f.cy, f.r]) - ref).max()
        worst = max(worst, d)
        print(f"  N = {n:>6}: max |Δ| = {d:.2e} mm  ({f.iterations} LM iterations)")
    target("geometric converges to the generic solver's optimum", worst <= 1e-6,
           f"max |Δ| {worst:.1e} mm ≤ 1e-6 mm", timing=False)


def kcr_arc(quick: bool) -> None:
    print("\n== 150° arc, σ = 1.5 mm, N = 1164: spread and bias against the KCR bound ==")
    trials = 300 if quick else 3000
    _, true = arc(1164, 0.0, 0.0, 65.5, (-75.0, 75.0), even=True)
    sd_c, sd_r = kcr_sd(true, 0.0, 0.0, 1.5)
    rng = np.random.default_rng(150)
    peer, _ = peers()
    funcs = {"sarco geometric (LM)": ours()["sarco geometric (LM)"],
             "sarco pratt": ours()["sarco pratt"], **peer}
    res = {k: [] for k in funcs}
    for _ in range(trials):
        p = true + rng.normal(0, 1.5, true.shape)
        for k, f in funcs.items():
            res[k].append(f(p))
    print(f"  KCR bound: radius SD {sd_r:.4f} mm, centre {sd_c:.4f} mm; {trials} trials")
    print(f"  {'method':<34}{'SD(r)/KCR':>11}{'bias r [mm]':>13}")
    for k, v in res.items():
        v = np.array(v)
        print(f"  {k:<34}{v[:, 2].std() / sd_r:>11.3f}{v[:, 2].mean() - 65.5:>+13.4f}")
    g = np.array(res["sarco geometric (LM)"])
    spread = g[:, 2].std() / sd_r
    bias = g[:, 2].mean() - 65.5
    se_bias = g[:, 2].std() / np.sqrt(trials)
    target("geometric radius spread within 5 % of KCR", abs(spread - 1) <= 0.05,
           f"SD/KCR = {spread:.3f}", timing=False)
    target("geometric radius bias under 0.05 mm", abs(bias) < 0.05,
           f"{bias:+.4f} ± {se_bias:.4f} mm", timing=False)


def robust(quick: bool) -> None:
    print("\n== Robust fit: N = 1164 with 1 % gross outliers (12 points 10 – 40 mm off) ==")
    trials = 30 if quick else 300
    _, true = arc(1152, span=(-100.0, 100.0), even=True)
    sd_c, sd_r = kcr_sd(true, 17.839, -6.194, 1.5)  # outlier-free bound on the 1152 inliers
    _, sk_ransac = peers()
    rng = np.random.default_rng(99)
    errs = {"sarco fit_arcs(n_arcs=1, robust=True)": [], "scikit-image RANSAC + CircleModel": [],
            "sarco geometric, no rejection": []}
    times = {k: [] for k in errs}
    for _ in range(trials):
        p = true + rng.normal(0, 1.5, true.shape)
        t = np.deg2rad(rng.uniform(-100, 100, 12))
        ro = 65.5 + rng.choice([-1, 1], 12) * rng.uniform(10, 40, 12)
        out = np.column_stack([17.839 + ro * np.sin(t), -6.194 + ro * np.cos(t)])
        pts = np.concatenate([p, out])
        for k in errs:
            t0 = time.perf_counter()
            if k.startswith("sarco fit_arcs"):
                a = fit_arcs(pts, n_arcs=1, robust=True).arcs[0]
                cx, cy, r = a.cx, a.cy, a.r
            elif k.startswith("scikit"):
                cx, cy, r = sk_ransac(pts, 3 * 1.5)
            else:
                f = fit_circle(pts)
                cx, cy, r = f.cx, f.cy, f.r
            times[k].append(time.perf_counter() - t0)
            errs[k].append((np.hypot(cx - 17.839, cy + 6.194), r - 65.5))
    print(f"  outlier-free KCR: centre {sd_c:.4f} mm, radius {sd_r:.4f} mm; {trials} trials")
    print(f"  {'method':<40}{'centre/KCR':>12}{'radius/KCR':>12}{'time':>11}")
    ratios = {}
    for k, e in errs.items():
        e = np.array(e)
        rc = np.sqrt(np.mean(e[:, 0] ** 2)) / sd_c
        rr = np.sqrt(np.mean(e[:, 1] ** 2)) / sd_r
        ratios[k] = (rc, rr)
        print(f"  {k:<40}{rc:>12.3f}{rr:>12.3f}{np.median(times[k]) * 1e3:>9.2f}ms")
    rc, rr = ratios["sarco fit_arcs(n_arcs=1, robust=True)"]
    target("robust centre and radius errors within 20 % of the outlier-free KCR bound",
           rc <= 1.2 and rr <= 1.2, f"centre {rc:.3f}, radius {rr:.3f} × KCR "
           f"(RANSAC: {ratios['scikit-image RANSAC + CircleModel'][0]:.2f}, "
           f"{ratios['scikit-image RANSAC + CircleModel'][1]:.2f})", timing=False)


def paper_method() -> None:
    print("\n== The paper's Appendix A steepest descent (step 0.01, 0.01, 0.1; 500 epochs) ==")
    geo = {}
    for n in (32, 300, 1164, 100_000):
        pts, _ = arc(n, rng=np.random.default_rng(n + 5))
        g = fit_circle(pts)
        geo[n] = g
        for grad in ("sum", "mean"):
            t0 = time.perf_counter()
            try:
                f = fit_circle(pts, "paper", paper_gradient=grad)
                dt = (time.perf_counter() - t0) * 1e3
                d = max(abs(f.cx - g.cx), abs(f.cy - g.cy), abs(f.r - g.r))
                state = "converged" if f.converged else f"stopped at {f.iterations} epochs"
                print(f"  N = {n:>6}, {grad:>4} gradient: {state}, {dt:8.1f} ms, "
                      f"max |Δ| from the optimum {d:.2e} mm")
            except Exception as exc:  # noqa: BLE001 - report divergence as a result
                print(f"  N = {n:>6}, {grad:>4} gradient: {exc}")


def pipeline(quick: bool) -> None:
    from sarco_gui.core.frames import HandEye, apply, camera_pose
    from sarco_gui.core.pointcloud import Capture, scan_plane_points
    from tests.synthetic import render_cylinder_cloud

    print("\n== Full-resolution 8-cloud pipeline (8 × 1280 × 720 points, 30 % invalid) ==")
    he = HandEye()
    rng = np.random.default_rng(0)
    caps = [Capture(t, render_cylinder_cloud(t, he, 16.9, -33.4, 67.5, hole_fraction=0.3,
                                             rng=rng)) for t in (-40, -30, -20, -10, 0, 10, 20, 30)]

    def ours_run():
        band = scan_plane_points(caps, he, band_half_width_mm=1.0)
        return fit_arcs(band.points_xy, n_arcs=2, robust=True)

    def naive_run():  # baseline: transform every valid point, then cut the band
        pts = []
        for c in caps:
            p = c.points_mm[c.points_mm[:, 2] > 0]
            q = apply(camera_pose(c.theta_deg, he, c.z_mm), p)
            pts.append(q[np.abs(q[:, 2]) <= 1.0])
        return fit_arcs(np.concatenate(pts)[:, :2], n_arcs=2, robust=True)

    t = bench({"ours": ours_run, "naive": naive_run}, 2.0 if quick else 6.0, batches=3)
    print(f"  ours {t['ours'] * 1e3:.0f} ms (band + robust 2-arc fit), transform-everything "
          f"baseline {t['naive'] * 1e3:.0f} ms: {t['naive'] / t['ours']:.1f}× faster")
    target("full-resolution 8-cloud pipeline under 0.5 s", t["ours"] < 0.5,
           f"{t['ours'] * 1e3:.0f} ms = {t['ours'] / 0.5:.2f} × the 0.5 s budget", timing=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and trials")
    Targets.add_arguments(ap)
    a = ap.parse_args(argv)
    same_optimum()
    speed_and_accuracy(a.quick)
    kcr_arc(a.quick)
    robust(a.quick)
    paper_method()
    pipeline(a.quick)
    return target.finish(a.check, a.check_accuracy)


if __name__ == "__main__":
    sys.exit(main())
