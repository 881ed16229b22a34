"""Train the automatic measurement's line classifier on the real dev set, and cross-validate it.

    python benchmarks/train_layers.py                # cross-validate, then write the model
    python benchmarks/train_layers.py --cv-only      # cross-validate only

The candidate lines of every image of ``../shared/data/dltrack-apo`` (192 real B-mode images
with manual aponeurosis masks, see its README) are labelled from the masks: a candidate is the
superficial (deep) aponeurosis when its crest runs within max(3 px, 2.5 % of the height) of
the mask's uppermost (second) component, in working-copy pixels. Two gradient-boosted tree
ensembles (scikit-learn, needed here only, not at run time) are trained: one scores each
candidate as the superficial aponeurosis; one scores each candidate below a chosen superficial
one as its deep aponeurosis, with the pair's relations and the texture across the candidate
(``layers.pair_texture``, precomputed per image: :class:`PairTable`) as features. The trees
are written as plain arrays to ``sarco_gui/analysis/layers_model.json`` and evaluated with
numpy at run time (``sarco_gui.analysis.layers``), so no pickled object crosses library
versions. The model also
carries the edge rule (``"edges"``: one of EDGE_GRID for the bands' upper edges, one for their
lower edges), chosen on the same training images as the trees (:func:`choose_edges`), so a
cross-validated model has chosen it without its held-out images; and the scanner-frame path's
deep classifier (``"scan_deep"``), copied unchanged from the model it replaces (that of
layers 1.1): its picks on the project's own frames are judged on the twin, not here. And
(layers 1.5) the inner-edge classifier (``"inner_edge"``, :func:`train_inner_edge`): each
sample of the grey profile about the lines the masks label (``layers.inner_edge_features``)
scored as inside the mask's band or not, from which ``layers.learned_inner_edge`` places the
aponeuroses' inner edges; trained on the same training images as the rest, so a
cross-validated model has it without its held-out images too.

Cross-validation, both printed: **leave one scanner out** (the images are grouped by their
size, which is the scanner's export format; a model trained on the other groups is scored on
the held-out one — the honest estimate for a scanner never seen) and 5-fold by image.
The measured thickness against the masks is ``benchmarks/measure_devset.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sarco_gui.analysis import layers as L  # noqa: E402
from sarco_gui.analysis.reference import mask_components, reference_thickness  # noqa: E402,F401

DEV = Path(__file__).resolve().parents[2] / "shared" / "data" / "dltrack-apo"


def dev_images():
    return sorted((DEV / "images").glob("*.png"))


def _to_work(values: np.ndarray, box, scale: float, w: int) -> np.ndarray:
    r0, _, c0, _ = box
    full_cols = (np.arange(w) + 0.5) / scale - 0.5 + c0
    v = np.interp(full_cols, np.arange(values.size), values, left=np.nan, right=np.nan)
    return (v - r0 + 0.5) * scale - 0.5


EDGE_REACHES = (6.0, 8.0, 10.0, 12.0, 14.0)  # working px
EDGE_GRID = ([("steep", q, r) for q in (0.5, 0.6, 0.7, 0.8, 0.9, 1.0) for r in EDGE_REACHES]
             + [("level", f, r) for f in (0.3, 0.4, 0.5, 0.6, 0.7) for r in EDGE_REACHES])
"""The edge rules tried (``layers._edges``): the outermost steep fall (of at least this
fraction of the steepest) or the first fall to a level (this fraction of the way from the
floor to the crest), within a reach; one is chosen for the bands' upper edges and one for
their lower edges, on the training images (:func:`choose_edges`). ("steep", 1.0, 6.0) is the
rule of layers 1.1."""


class PairTable:
    """An image's :func:`layers.pair_texture` for every pair of its candidates, computed once
    (``pair(i, j)`` as :class:`layers.Texture`'s)."""

    def __init__(self, cands):
        t = L.texture(cands)
        n = len(cands.lines)
        self.table = {(i, j): L.pair_texture(t, i, j) for i in range(n) for j in range(i + 1, n)}

    def pair(self, i: int, j: int) -> list[float]:
        return self.table[i, j]


def labelled_candidates():
    """Per image: (name, group, candidate features, sup labels, deep labels, edge table,
    pair texture table, inner-edge samples).

    The edge table (None where the mask's aponeuroses have no candidate or no reference) is
    (errors, reference): for every rule of EDGE_GRID for the deep aponeurosis' upper edge
    (rows) and every rule for the superficial one's lower edge (columns), the error of the
    muscle thickness measured between the candidates nearest the masks' lines against the
    mask's reference (inf: none measured); and that reference (px). The inner-edge samples
    (:func:`inner_edge_samples`) are (X, y) of the candidates nearest the masks' lines."""
    out = []
    rng = np.random.default_rng(0)
    for f in dev_images():
        img = L._as_grey(np.array(Image.open(f)))
        mask = np.array(Image.open(DEV / "masks" / f.name))
        box = L.content_box(img)
        C = L.candidates(img, box)
        h, w = C.work.shape
        comps = mask_components(mask)[:2]
        labels, nearest = [], []
        for comp in comps:
            t = _to_work(comp[2], box, C.scale, w)
            row, dist = [], []
            for c in C.lines:
                ok = np.isfinite(t)
                d = np.median(np.abs(c.rows[ok] - t[ok])) if ok.sum() > 5 else np.inf
                row.append(bool(d < max(3.0, 0.025 * h)))
                dist.append(d)
            labels.append(row)
            nearest.append(int(np.argmin(dist)) if any(row) else None)
        while len(labels) < 2:
            labels.append([False] * len(C.lines))
            nearest.append(None)
        table = None
        ref = reference_thickness(mask)
        if ref is not None and None not in nearest:
            table = (_edge_table(img, box, C, nearest, ref[0]), ref[0])
        out.append((f.stem, str(img.shape), [c.features for c in C.lines], labels[0],
                    labels[1], table, PairTable(C),
                    inner_edge_samples(img, box, C, comps, nearest, rng)))
    return out


INNER_COLUMNS = 32  # columns sampled per labelled line for the inner-edge classifier
INNER_FRACTION = 0.35  # of a column's samples kept (at random)


def inner_edge_samples(img, box, C, comps, nearest, rng):
    """(X, y) for the inner-edge classifier (``layers.inner_edge_features``): the samples
    of INNER_COLUMNS columns of each of the candidates nearest the masks' two uppermost
    components, each labelled "in the mask's band" from that component's top and bottom
    rows in its column; None where neither has a candidate."""
    S = L.edge_image(img, box)
    W = img.shape[1]
    Xs, ys = [], []
    for side, k in ((+1, 0), (-1, 1)):
        i = nearest[k] if k < len(nearest) else None
        if i is None or k >= len(comps):
            continue
        comp = comps[k]
        crest = L._edges(S, L._full_rows(C.lines[i], C.scale, box, W), C.scale)[0]
        cols = np.flatnonzero(np.isfinite(crest) & np.isfinite(comp[0]))
        if cols.size == 0:
            continue
        cols = cols[np.unique(np.linspace(0, cols.size - 1, INNER_COLUMNS).round().astype(int))]
        cols, peak_row, offs, X = L.inner_edge_features(S, crest, C.scale, side, cols)
        rr = peak_row[:, None] + side * offs[None, :]
        y = (rr >= comp[0][cols][:, None]) & (rr <= comp[1][cols][:, None])
        keep = rng.random(y.shape) < INNER_FRACTION
        Xs.append(X[keep])
        ys.append(y[keep])
    return (np.concatenate(Xs), np.concatenate(ys)) if Xs else None


def _edge_table(img, box, C, pair, ref: float) -> np.ndarray:
    """(deep's upper-edge rule, superficial's lower-edge rule): thickness − reference."""
    S = L.edge_image(img, box)
    W = img.shape[1]
    sup_rows = L._full_rows(C.lines[pair[0]], C.scale, box, W)
    deep_rows = L._full_rows(C.lines[pair[1]], C.scale, box, W)
    bottoms = [L._edges(S, sup_rows, C.scale, {"top": list(g), "bottom": list(g)})[2]
               for g in EDGE_GRID]
    tops = [L._edges(S, deep_rows, C.scale, {"top": list(g), "bottom": list(g)})[1]
            for g in EDGE_GRID]
    err = np.full((len(EDGE_GRID), len(EDGE_GRID)), np.inf)
    for a, top in enumerate(tops):
        for b, bottom in enumerate(bottoms):
            t = _thickness(bottom, top)
            if t is not None:
                err[a, b] = t - ref
    return err


def _thickness(bottom: np.ndarray, top: np.ndarray) -> float | None:
    """The muscle thickness ``layers._measure`` reports between these inner edges: the median
    over the central third of where both are found."""
    both = np.flatnonzero(np.isfinite(bottom) & np.isfinite(top))
    if both.size == 0:
        return None
    lo, hi = both.min(), both.max()
    third = (hi - lo + 1) / 3
    cols = both[(both >= lo + third) & (both <= hi - third)]
    if cols.size == 0:
        return None
    t = float(np.median(top[cols] - bottom[cols]))
    return t if t > 0 else None


def within_tolerance(err: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The issue's pass: |auto − reference| ≤ max(5 px, 3 % of the reference)."""
    return np.abs(err) <= np.maximum(5.0, 0.03 * ref)


def choose_edges(data, idx) -> dict:
    """The edge rules (deep's upper edge, superficial's lower edge) under which the most of
    the images ``idx`` measure within tolerance between their labelled aponeuroses (ties: the
    smaller mean |error|, each capped at 20 px)."""
    tables = [data[k][5][0] for k in idx if data[k][5] is not None]
    refs = [data[k][5][1] for k in idx if data[k][5] is not None]
    passes = sum(within_tolerance(t, r) for t, r in zip(tables, refs, strict=True))
    cost = sum(np.minimum(np.abs(t), 20.0) for t in tables) / max(len(tables), 1)
    key = passes - cost / 21.0  # cost < 20/21 < 1: a tie-break only
    a, b = np.unravel_index(int(np.argmax(key)), key.shape)
    return {"top": list(EDGE_GRID[a]), "bottom": list(EDGE_GRID[b])}


def _sup_xy(data, idx):
    X, y, who = [], [], []
    for k in idx:
        _, _, feats, sup, _, _, _, _ = data[k]
        for f, s in zip(feats, sup, strict=True):
            X.append(L.sup_features(f))
            y.append(s)
            who.append(k)
    return np.array(X), np.array(y), np.array(who)


def _deep_xy(data, idx):
    X, y, who = [], [], []
    for k in idx:
        _, _, feats, sup, deep, _, tex, _ = data[k]
        for i, s in enumerate(sup):
            if not s:
                continue
            for j in range(i + 1, len(feats)):
                X.append(L.deep_features(feats, i, j, tex))
                y.append(deep[j])
                who.append(k)
    return np.array(X), np.array(y), np.array(who)


def _fit(X, y):
    from sklearn.ensemble import GradientBoostingClassifier

    # small trees, few of them: of the settings tried (150 × depth 3, 300 × 3, 200 × 4,
    # 100 × 2), this one generalised best to a scanner left out (pair 79 % vs 73–77 %) at the
    # same 5-fold accuracy (86 %)
    return GradientBoostingClassifier(n_estimators=60, max_depth=2, learning_rate=0.1,
                                      subsample=0.8, random_state=0).fit(X, y)


def export(model) -> dict:
    trees = []
    for est in model.estimators_[:, 0]:
        t = est.tree_
        trees.append({"feature": t.feature.tolist(), "threshold": t.threshold.tolist(),
                      "left": t.children_left.tolist(), "right": t.children_right.tolist(),
                      "value": t.value[:, 0, 0].tolist()})
    prior = model.init_.class_prior_[1]
    return {"init": float(np.log(prior / (1 - prior))), "rate": model.learning_rate,
            "trees": trees}


def export_hist(m) -> dict:
    """A histogram gradient-boosting classifier as the same arrays (left where x ≤ the
    threshold, as scikit-learn's; its leaves already carry the learning rate)."""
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


def train_inner_edge(data, idx) -> dict:
    """The inner-edge classifier on the images ``idx``' labelled lines: 100 trees of depth
    3 (histogram gradient boosting: its ~10⁵ samples in seconds)."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    samples = [data[k][7] for k in idx if data[k][7] is not None]
    X = np.concatenate([s[0] for s in samples])
    y = np.concatenate([s[1] for s in samples])
    m = HistGradientBoostingClassifier(max_iter=100, max_depth=3, learning_rate=0.1,
                                       early_stopping=False, random_state=0).fit(X, y)
    return export_hist(m)


def train(data, idx) -> dict:
    return {"superficial": export(_fit(*_sup_xy(data, idx)[:2])),
            "deep": export(_fit(*_deep_xy(data, idx)[:2])),
            "edges": choose_edges(data, idx),
            "inner_edge": train_inner_edge(data, idx)}


def score(data, idx, model) -> dict[int, tuple[bool, bool]]:
    """Per image: (superficial right, both right) when the model picks."""
    out = {}
    for k in idx:
        _, _, feats, sup, deep, _, tex, _ = data[k]
        i, j, _, _ = L.pick_pair(feats, model, tex)
        out[k] = (i is not None and sup[i], i is not None and j is not None and sup[i]
                  and deep[j])
    return out


def folds(data, by: str):
    """(held-out images, training images) of each fold: ``"scanner"`` leaves one scanner
    (image size) out at a time, ``"fold"`` splits the images 5-fold (seeded)."""
    n = len(data)
    if by == "scanner":
        for g in sorted({d[1] for d in data}):
            yield ([k for k in range(n) if data[k][1] == g],
                   [k for k in range(n) if data[k][1] != g])
    else:
        order = np.random.default_rng(0).permutation(n)
        for fold in range(5):
            test = order[fold::5].tolist()
            yield test, [k for k in range(n) if k not in set(test)]


def cross_validate(data):
    groups = sorted({d[1] for d in data})
    res, res5 = {}, {}
    for out, by in ((res, "scanner"), (res5, "fold")):
        for test, train_idx in folds(data, by):
            out.update(score(data, test, train(data, train_idx)))
    loso = np.array([res[k] for k in range(len(data))])
    five = np.array([res5[k] for k in range(len(data))])
    print(f"line picking, {len(data)} images: leave-one-scanner-out superficial "
          f"{loso[:, 0].mean():.1%}, pair {loso[:, 1].mean():.1%}; 5-fold superficial "
          f"{five[:, 0].mean():.1%}, pair {five[:, 1].mean():.1%}")
    for g in groups:
        ks = [k for k, d in enumerate(data) if d[1] == g]
        print(f"  held-out group {g}: {len(ks)} images, pair right "
              f"{np.mean([res[k][1] for k in ks]):.1%}")
    return res, res5


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cv-only", action="store_true")
    args = ap.parse_args(argv)
    if not DEV.is_dir():
        print(f"dev set not found at {DEV}", file=sys.stderr)
        return 2
    data = labelled_candidates()
    cross_validate(data)
    if not args.cv_only:
        model = train(data, list(range(len(data))))
        # the scanner-frame path's deep classifier is kept as it was shipped (layers 1.1):
        # its picks on the project's own frames are checked on the twin, not on this set
        shipped = json.loads(L.MODEL_PATH.read_text())
        if "scan_deep" not in shipped:
            print("train_layers: the shipped model has no scan_deep classifier to keep",
                  file=sys.stderr)
            return 1
        model["scan_deep"] = shipped["scan_deep"]
        model["features"] = {"superficial": L.SUP_FEATURES, "deep": L.DEEP_FEATURES,
                             "inner_edge": L.INNER_FEATURES}
        model["trained_on"] = "dltrack-apo dev set, 192 images (benchmarks/train_layers.py)"
        L.MODEL_PATH.write_text(json.dumps(model, separators=(",", ":")) + "\n")
        print(f"wrote {L.MODEL_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
