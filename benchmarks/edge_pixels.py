"""Experiment: the aponeuroses' inner edges learned per pixel from the masks (not shipped).

    python benchmarks/edge_pixels.py

An ilastik / Weka-style trainable segmentation restricted to the rows about each chosen line:
for every column where a line is seen, the grey profile of the edge image
(``layers.edge_image``) from its crest out toward the muscle gives per-sample features at a few
scales (Gaussian-smoothed grey, its first and second derivatives, normalised by the band's crest
and floor; the distance from the crest in working pixels; the running minimum and the maximum
still ahead), and a boosted tree ensemble (scikit-learn's histogram GBM at training time,
exported as the trees ``layers._ensemble`` evaluates with numpy) predicts "inside the mask's
band". A line's inner edge in a column is where the predicted band that holds its crest ends on
the muscle side; the thickness is then measured as ``layers._between`` does (median over the
central third of the overlap), the rule's edge kept in a column where none is predicted.

Judged by cross-validation only: inside each fold (5-fold by image, leave one scanner out,
exactly ``train_layers.folds``) the line model is ``train_layers.train`` and the edge model is
trained on the training images' labelled lines (the candidates nearest the masks' two
uppermost components; labels from those components' top and bottom rows per column). Printed:
the pass rate of the rule edges (layers 1.4) and of the learned ones, in-sample and under both
cross-validations, with the failures by cause.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage as ndi

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import train_layers as T  # noqa: E402

from sarco_gui.analysis import layers as L  # noqa: E402
from sarco_gui.analysis.reference import mask_components, reference_thickness  # noqa: E402

REACH = 12.0  # working px from the crest toward the muscle
BACK = 3.0  # working px from the crest away from the muscle
SIGMAS = (0.7, 1.5, 3.0)  # working px
TRAIN_COLUMNS = 32  # columns sampled per labelled line
TRAIN_FRACTION = 0.35  # of a column's samples kept for training (at random)
FEATURES = (["offset", "grey"] + [f"{k}{s}" for s in SIGMAS for k in ("g", "d1_", "d2_")]
            + ["run_min", "ahead_max", "peak", "contrast", "deep"])


def profiles(S: np.ndarray, crest: np.ndarray, scale: float, side: int,
             cols: np.ndarray | None = None):
    """(cols, peak rows, offsets, X (cols, samples, features)): the samples at ``offsets``
    full px from each column's crest peak, positive toward the muscle (``side`` +1: down, the
    superficial aponeurosis; −1: up, the deep one)."""
    H = S.shape[0]
    if cols is None:
        cols = np.flatnonzero(np.isfinite(crest))
    if cols.size == 0:
        return cols, None, None, None
    search = max(2, int(round(2.0 / scale)) + 1)
    base = np.rint(crest[cols]).astype(np.intp)
    wo = np.arange(-search, search + 1)
    r = base[:, None] + wo[None, :]
    win = np.where((r >= 0) & (r < H), S[np.clip(r, 0, H - 1), cols[:, None]], np.nan)
    win = np.where(np.isfinite(win), win, -np.inf)
    peak_row = base + wo[np.argmax(win, axis=1)]
    reach = max(4, int(round(REACH / scale)))
    back = max(2, int(round(BACK / scale)))
    pad = int(np.ceil(3 * max(SIGMAS) / scale)) + 1
    offs = np.arange(-back - pad, reach + pad + 1)
    rows = peak_row[:, None] + side * offs[None, :]
    ok = (rows >= 0) & (rows < H)
    prof = np.where(ok, S[np.clip(rows, 0, H - 1), cols[:, None]], np.nan)
    # fill NaN (off the image or the region) with the nearest valid sample along the profile
    fin = np.isfinite(prof)
    idx = np.where(fin, np.arange(prof.shape[1])[None, :], 0)
    idx = np.maximum.accumulate(idx, axis=1)
    prof = np.take_along_axis(prof, idx, axis=1)
    fin = np.isfinite(prof)
    first = np.argmax(fin, axis=1)
    prof = np.where(fin, prof, prof[np.arange(len(cols)), first][:, None])
    prof = np.where(np.isfinite(prof), prof, 0.0)
    z = back + pad  # the peak's sample
    n_out = back + reach + 1
    sl = slice(pad, pad + n_out)
    peak = prof[:, z]
    g0 = ndi.gaussian_filter1d(prof, SIGMAS[0] / scale, axis=1, mode="nearest")
    floor = g0[:, z:z + reach + 1].min(axis=1)
    span = np.maximum(peak - floor, 1.0)
    gn = (prof - floor[:, None]) / span[:, None]
    feats = [np.broadcast_to(offs[None, sl] * scale, (len(cols), n_out)), gn[:, sl]]
    for s in SIGMAS:
        sf = s / scale
        feats.append(ndi.gaussian_filter1d(gn, sf, axis=1, mode="nearest")[:, sl])
        feats.append(ndi.gaussian_filter1d(gn, sf, axis=1, order=1, mode="nearest")[:, sl] * sf)
        feats.append(ndi.gaussian_filter1d(gn, sf, axis=1, order=2, mode="nearest")[:, sl]
                     * sf * sf)
    gs = ndi.gaussian_filter1d(gn, SIGMAS[0] / scale, axis=1, mode="nearest")[:, sl]
    zz = back
    run = np.empty_like(gs)
    run[:, zz:] = np.minimum.accumulate(gs[:, zz:], axis=1)
    run[:, :zz] = np.minimum.accumulate(gs[:, zz::-1], axis=1)[:, 1:][:, ::-1]
    ahead = np.maximum.accumulate(gs[:, ::-1], axis=1)[:, ::-1]
    feats += [run, ahead,
              np.broadcast_to((peak / 255.0)[:, None], gs.shape),
              np.broadcast_to(((peak - floor) / 255.0)[:, None], gs.shape),
              np.full(gs.shape, 1.0 if side < 0 else 0.0)]
    X = np.stack([np.asarray(f, np.float64) for f in feats], axis=2)
    return cols, peak_row, offs[sl], X


EDGE_VARIANTS = ("p0.5", "p0.4", "p0.6", "expected")
"""How a predicted band's end is read: where the probability first falls below 0.5 (0.4,
0.6) past the crest's band, or the expected number of band samples past its start (the
probability's running minimum summed)."""


def learned_edges(S, crest, scale, side, model) -> dict[str, np.ndarray]:
    """The inner edge per column under each of EDGE_VARIANTS (the mask's convention: the
    superficial band's last row, the deep band's first), NaN where the predicted band
    holding the crest does not end within the reach."""
    W = S.shape[1]
    out = {v: np.full(W, np.nan) for v in EDGE_VARIANTS}
    cols, peak_row, offs, X = profiles(S, crest, scale, side)
    if X is None:
        return out
    nc, ns, nf = X.shape
    p = L._ensemble(model, X.reshape(-1, nf)).reshape(nc, ns)
    z = int(np.flatnonzero(offs == 0)[0])
    n = np.arange(nc)
    # the band holding the crest: the likeliest sample from the samples behind it to 1 ahead
    start = np.argmax(p[:, :z + 2], axis=1)
    after = np.arange(ns)[None, :] > start[:, None]
    for v in EDGE_VARIANTS:
        level = 0.5 if v == "expected" else float(v[1:])
        has = p[n, start] >= level
        if v == "expected":
            q = np.where(after, p, 1.0)
            q = np.minimum.accumulate(q, axis=1)
            ends = has & (q[:, -1] < 0.5)
            last = offs[start] + np.where(after, q, 0.0).sum(axis=1)
        else:
            below = after & (p < level)
            ends = below.any(axis=1) & has
            j = np.argmax(below, axis=1)  # the first sample outside the band
            pin, pout = p[n, j - 1], p[n, j]
            frac = np.clip((pin - level) / np.maximum(pin - pout, 1e-9), 0.0, 1.0)
            last = offs[np.maximum(j - 1, 0)] + frac - 0.5
        edge = peak_row + side * last
        out[v][cols[ends]] = edge[ends]
    return out


@dataclasses.dataclass
class Item:
    name: str
    group: str
    img: np.ndarray
    box: tuple
    S: np.ndarray
    scale: float
    ref: float | None
    has_lines: bool  # the masks' two lines each have a candidate
    comps: list
    X: np.ndarray | None  # training samples of its labelled lines
    y: np.ndarray | None
    work_h: int


def load(rng) -> list[Item]:
    out = []
    for f in T.dev_images():
        img = L._as_grey(np.array(Image.open(f)))
        mask = np.array(Image.open(T.DEV / "masks" / f.name))
        box = L.content_box(img)
        C = L.candidates(img, box)
        h, w = C.work.shape
        comps = mask_components(mask)[:2]
        S = L.edge_image(img, box)
        W = img.shape[1]
        nearest = []
        for comp in comps:
            t = T._to_work(comp[2], box, C.scale, w)
            ok = np.isfinite(t)
            d = [np.median(np.abs(c.rows[ok] - t[ok])) if ok.sum() > 5 else np.inf
                 for c in C.lines]
            nearest.append(int(np.argmin(d)) if d and min(d) < max(3.0, 0.025 * h) else None)
        while len(nearest) < 2:
            nearest.append(None)
        ref = reference_thickness(mask)
        Xs, ys = [], []
        for side, comp, i in ((+1, comps[0] if comps else None, nearest[0]),
                              (-1, comps[1] if len(comps) > 1 else None, nearest[1])):
            if i is None:
                continue
            rows = L._full_rows(C.lines[i], C.scale, box, W)
            crest = L._edges(S, rows, C.scale)[0]
            cols = np.flatnonzero(np.isfinite(crest) & np.isfinite(comp[0]))
            if cols.size == 0:
                continue
            cols = cols[np.unique(np.linspace(0, cols.size - 1, TRAIN_COLUMNS).round()
                                  .astype(int))]
            cols, peak_row, offs, X = profiles(S, crest, C.scale, side, cols)
            rr = peak_row[:, None] + side * offs[None, :]
            y = (rr >= comp[0][cols][:, None]) & (rr <= comp[1][cols][:, None])
            keep = rng.random(y.shape) < TRAIN_FRACTION
            Xs.append(X[keep])
            ys.append(y[keep])
        out.append(Item(f.stem, str(img.shape), img, box, S, C.scale,
                        ref[0] if ref else None, None not in nearest, comps,
                        np.concatenate(Xs) if Xs else None,
                        np.concatenate(ys) if ys else None, h))
    return out


def train_edges(items, idx, seed: int = 0) -> dict:
    from sklearn.ensemble import HistGradientBoostingClassifier

    X = np.concatenate([items[k].X for k in idx if items[k].X is not None])
    y = np.concatenate([items[k].y for k in idx if items[k].X is not None])
    m = HistGradientBoostingClassifier(max_iter=100, max_depth=3, learning_rate=0.1,
                                       early_stopping=False, random_state=seed).fit(X, y)
    return export_hist(m)


def export_hist(m) -> dict:
    """A histogram GBM as the arrays ``layers._ensemble`` evaluates (left: x ≤ threshold;
    its leaves already carry the learning rate)."""
    trees = []
    for (pred,) in m._predictors:
        nd = pred.nodes
        leaf = nd["is_leaf"].astype(bool)
        trees.append({"feature": np.where(leaf, -2, nd["feature_idx"].astype(np.int64)).tolist(),
                      "threshold": np.where(leaf, -2.0, nd["num_threshold"]).tolist(),
                      "left": np.where(leaf, -1, nd["left"].astype(np.int64)).tolist(),
                      "right": np.where(leaf, -1, nd["right"].astype(np.int64)).tolist(),
                      "value": nd["value"].tolist()})
    return {"init": float(np.ravel(m._baseline_prediction)[0]), "rate": 1.0, "trees": trees}


def _matches(line: L.Line | None, comp, item: Item) -> bool:
    if line is None or comp is None:
        return False
    ok = np.isfinite(line.crest) & np.isfinite(comp[2])
    if ok.sum() < 5:
        return False
    tol = max(3.0, 0.025 * item.work_h) / item.scale
    return float(np.median(np.abs(line.crest[ok] - comp[2][ok]))) < tol


def measure(item: Item, line_model, edge_model):
    """(rule thickness, learned thickness, cause of the lines: "mask", "superficial",
    "deep", "ok")."""
    a = L.analyse(item.img, model=line_model)
    by = {ln.kind: ln for ln in a.lines}
    sup, deep = by.get("superficial aponeurosis"), by.get("deep aponeurosis")
    if not item.has_lines:
        cause = "mask"
    elif not _matches(sup, item.comps[0] if item.comps else None, item):
        cause = "superficial"
    elif not _matches(deep, item.comps[1] if len(item.comps) > 1 else None, item):
        cause = "deep"
    else:
        cause = "ok"
    new = {}
    if sup is not None and deep is not None and edge_model is not None:
        bs = learned_edges(item.S, sup.crest, item.scale, +1, edge_model)
        ts = learned_edges(item.S, deep.crest, item.scale, -1, edge_model)
        for v in EDGE_VARIANTS:
            b, t = bs[v], ts[v]
            s2 = dataclasses.replace(sup, bottom=np.where(np.isfinite(b), b, sup.bottom))
            d2 = dataclasses.replace(deep, top=np.where(np.isfinite(t), t, deep.top))
            col, cols = L._columns((s2, 1.0), (d2, 1.0), item.box, None)
            th = L._between("muscle", (s2, 1.0), (d2, 1.0), col, cols, None, "s", "d")
            new[v] = th.thickness_px
    return a.muscle.thickness_px, new, cause


def _passes(it: Item, auto) -> bool:
    return auto is not None and abs(auto - it.ref) <= max(5.0, 0.03 * it.ref)


def summary(title, items, res):
    for label in ("rule (1.4)",) + EDGE_VARIANTS:
        ok, causes, errs = [], {}, []
        for it, r in zip(items, res, strict=True):
            if it.ref is None:
                continue
            auto = r[0] if label.startswith("rule") else r[1].get(label)
            good = _passes(it, auto)
            ok.append(good)
            if auto is not None:
                errs.append(abs(auto - it.ref))
            if not good:
                c = "edges" if r[2] == "ok" else r[2]
                causes[c] = causes.get(c, 0) + 1
        e = np.array(errs)
        print(f"{title}, {label}: {np.mean(ok):.1%} of {len(ok)} (|error| median "
              f"{np.median(e):.1f}, 90th {np.percentile(e, 90):.1f}); failures by cause "
              f"{dict(sorted(causes.items()))}")
    for it, r in zip(items, res, strict=True):
        if it.ref is None:
            continue
        a, b = _passes(it, r[0]), _passes(it, r[1].get("p0.5"))
        if a != b:
            print(f"  p0.5 {'gained' if b else 'lost'} {it.name} {it.group}: reference "
                  f"{it.ref:.1f}, rule {r[0]}, learned {r[1].get('p0.5')} ({r[2]})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modes", default="shipped,fold,scanner")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    items = load(np.random.default_rng(args.seed))
    data = T.labelled_candidates()
    print(f"({time.perf_counter() - t0:.0f} s to load; "
          f"{sum(len(i.y) for i in items if i.y is not None)} pixel samples)", flush=True)
    n = len(items)
    for mode in args.modes.split(","):
        res = [None] * n
        if mode == "shipped":
            em = train_edges(items, range(n), args.seed)
            for k in range(n):
                res[k] = measure(items[k], None, em)
        else:
            for test, train_idx in T.folds(data, mode):
                lm = T.train(data, train_idx)
                em = train_edges(items, train_idx, args.seed)
                for k in test:
                    res[k] = measure(items[k], lm, em)
        title = {"shipped": "in-sample", "fold": "5-fold by image",
                 "scanner": "leave one scanner out"}[mode]
        summary(title, items, res)
        print(f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
