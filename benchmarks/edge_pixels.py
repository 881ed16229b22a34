"""The aponeuroses' inner edges learned per pixel (layers 1.5) against the edge rule (1.4).

    python benchmarks/edge_pixels.py

The inner-edge classifier (``layers.learned_inner_edge``; an ilastik / Weka-style trainable
segmentation restricted to the rows about each chosen line: multi-scale features of the grey
profile from the crest toward the muscle, boosted trees predicting "inside the mask's band") is
trained by ``train_layers.train`` inside each fold, with the line model. Here each image is
measured twice with the same fold's model: without its ``"inner_edge"`` (the edges by the rule
alone, as layers 1.4) and with it — in-sample (the shipped model), 5-fold by image and leave one
scanner out (``train_layers.folds``). Printed: both pass rates and the failures by cause
(``mask``: a mask line without a candidate on it; ``superficial`` / ``deep``: that line picked
wrong or not found; ``edges``: the right lines, the thickness out of tolerance), and every image
whose pass differs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import train_layers as T  # noqa: E402

from sarco_gui.analysis import layers as L  # noqa: E402
from sarco_gui.analysis.reference import mask_components, reference_thickness  # noqa: E402


def _matches(line, comp, img, box) -> bool:
    """The line runs on the mask component (the labelling's tolerance, in image px)."""
    if line is None or comp is None:
        return False
    ok = np.isfinite(line.crest) & np.isfinite(comp[2])
    if ok.sum() < 5:
        return False
    scale = L.work_scale(box)
    tol = max(3.0, 0.025 * (box[1] - box[0]) * scale) / scale
    return float(np.median(np.abs(line.crest[ok] - comp[2][ok]))) < tol


def measure(path: Path, has_lines: bool, model: dict):
    """(reference, thickness without the inner-edge classifier, with it, cause)."""
    img = L._as_grey(np.array(Image.open(path)))
    mask = np.array(Image.open(T.DEV / "masks" / path.name))
    ref = reference_thickness(mask)
    comps = mask_components(mask)[:2] + [None, None]
    rule = {k: v for k, v in model.items() if k != "inner_edge"}
    a = L.analyse(img, model=rule)
    b = L.analyse(img, model=model)
    by = {ln.kind: ln for ln in b.lines}
    if not has_lines:
        cause = "mask"
    elif not _matches(by.get("superficial aponeurosis"), comps[0], img, a.region):
        cause = "superficial"
    elif not _matches(by.get("deep aponeurosis"), comps[1], img, a.region):
        cause = "deep"
    else:
        cause = "edges"
    return (ref[0] if ref else None, a.muscle.thickness_px, b.muscle.thickness_px, cause)


def _passes(ref, auto) -> bool:
    return auto is not None and abs(auto - ref) <= max(5.0, 0.03 * ref)


def summary(title, names, res) -> None:
    for j, label in ((1, "edge rule (layers 1.4)"), (2, "learned inner edges (1.5)")):
        ok, causes, errs = [], {}, []
        for r in res:
            if r[0] is None:
                continue
            good = _passes(r[0], r[j])
            ok.append(good)
            if r[j] is not None:
                errs.append(abs(r[j] - r[0]))
            if not good:
                causes[r[3]] = causes.get(r[3], 0) + 1
        print(f"{title}, {label}: {np.mean(ok):.1%} of {len(ok)} (|error| px median "
              f"{np.median(errs):.1f}, 90th {np.percentile(errs, 90):.1f}); failures by "
              f"cause {dict(sorted(causes.items()))}")
    for name, r in zip(names, res, strict=True):
        if r[0] is not None and _passes(r[0], r[1]) != _passes(r[0], r[2]):
            print(f"  {'gained' if _passes(r[0], r[2]) else 'lost'} {name}: reference "
                  f"{r[0]:.1f}, rule {r[1]:.1f}, learned {r[2]:.1f} ({r[3]})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--modes", default="shipped,fold,scanner")
    args = ap.parse_args(argv)
    if not T.DEV.is_dir():
        print(f"dev set not found at {T.DEV}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    data = T.labelled_candidates()
    files = T.dev_images()
    names = [f.stem for f in files]
    has = [d[5] is not None for d in data]
    for mode in args.modes.split(","):
        res = [None] * len(files)
        if mode == "shipped":
            model = L.load_model()
            if "inner_edge" not in model:
                print("the shipped model has no inner-edge classifier", file=sys.stderr)
                return 1
            res = [measure(f, h, model) for f, h in zip(files, has, strict=True)]
        else:
            for test, train_idx in T.folds(data, mode):
                model = T.train(data, train_idx)
                for k in test:
                    res[k] = measure(files[k], has[k], model)
        summary({"shipped": "in-sample (shipped model)", "fold": "5-fold by image",
                 "scanner": "leave one scanner out"}[mode], names, res)
        print(f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
