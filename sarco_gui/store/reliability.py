"""Inter-rater reliability of thickness measurements: ICC, SEM, MDC95 and Bland–Altman.

The input is a table of n targets × k raters (one value per target and rater; a rater that
measured a target several times gives the mean of those). Targets that some rater did not
measure (missing cells) are dropped from the ICC, and the result says how many.

Intraclass correlations after Shrout & Fleiss (1979), in McGraw & Wong's (1996) terms, from the
two-way ANOVA of the complete targets (MSR between targets, MSC between raters, MSE residual,
MSW within targets):

- ICC(1,1) = (MSR − MSW) / (MSR + (k − 1) MSW), ICC(1,k) = (MSR − MSW) / MSR: one-way random;
- ICC(2,1) = (MSR − MSE) / (MSR + (k − 1) MSE + k (MSC − MSE) / n), ICC(2,k) = (MSR − MSE) /
  (MSR + (MSC − MSE) / n): two-way random, absolute agreement (McGraw & Wong's ICC(A,1),
  ICC(A,k)): any clinician of the same population, rater offsets count as error;
- ICC(3,1) = (MSR − MSE) / (MSR + (k − 1) MSE), ICC(3,k) = (MSR − MSE) / MSR: two-way mixed,
  consistency (ICC(C,1), ICC(C,k)): these raters only, constant offsets between them ignored.

Their confidence intervals are the F-distribution forms of Shrout & Fleiss (1979): exact for
ICC(1,·) and ICC(3,·), and for ICC(2,·) the approximate interval of Fleiss & Shrout (1978) with
Satterthwaite's degrees of freedom (the same formulas as McGraw & Wong's Table 7 and R's
``psych::ICC``).

SEM = SD · √(1 − ICC(2,1)), with SD the sample SD (n − 1) of every value of the complete
targets taken together (all raters; like the statistics' pooled SD): the error of one
measurement by one clinician, absolute agreement (Weir 2005, J Strength Cond Res 19:231).
MDC95 = 1.96 · √2 · SEM: the smallest change between two measurements that exceeds their
measurement error with 95 % confidence.

Bland–Altman (Bland & Altman 1986, 1999) for every pair of raters (A, B), over the targets both
measured (which may include targets dropped from the ICC): the differences B − A, their mean
(bias) and sample SD, the 95 % limits of agreement bias ± 1.96 SD, the bias's confidence
interval bias ± t(n − 1) SD / √n and each limit's, limit ± t(n − 1) SD √(1/n + 1.96² / (2 (n − 1)))
(Bland & Altman 1999, section 2.3).

Every problem is a :class:`~sarco_gui.errors.ReliabilityError` (a ``ValueError``) with a message
of one line.
"""

from __future__ import annotations

import csv
import io
import math
import numbers
import os
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

import numpy as np
from scipy import stats

from sarco_gui.errors import InputFileError, ReliabilityError
from sarco_gui.store.csvfile import cell, write_csv
from sarco_gui.store.measurements import Measurement, Outline, is_automatic, region_key
from sarco_gui.store.statistics import _region_order, _site_order, site_key

__all__ = ["ALL_SITES", "CSA_SCOPE", "ICC", "RELIABILITY_COLUMNS", "Z_LOA", "BlandAltman",
           "MeanSquares", "RaterTable", "Reliability", "bland_altman", "csa_rater_table",
           "csa_reliability", "export_reliability_csv", "format_reliability", "is_algorithm",
           "rater_table", "read_rater_table", "reliability", "reliability_csv_path",
           "reliability_rows", "session_reliability"]

Z_LOA = 1.96
"""The limits of agreement are bias ± Z_LOA · SD (Bland & Altman's 1.96)."""
ALL_SITES = "all sites"
CSA_SCOPE = "CSA: all regions"
"""The cross-sectional areas' scope: a target is a region of the session's panorama, a rater
an operator who outlined it (:func:`csa_rater_table`); values in cm²."""


def is_algorithm(operator: str) -> bool:
    """Whether an operator is the automatic measurement (``auto (<algorithm version>)``,
    :func:`sarco_gui.store.measurements.is_automatic`): a rater like the others, only
    labelled as the algorithm."""
    return is_automatic(operator)


# ---------------------------------------------------------------------------- results


@dataclass(frozen=True)
class ICC:
    """One intraclass correlation, its confidence interval and its F test against 0."""

    name: str  # "ICC(2,1)" …
    value: float
    ci_low: float
    ci_high: float
    f: float  # the F statistic (MSR/MSE; MSR/MSW for ICC(1,·))
    df1: float
    df2: float
    p: float  # P(F > f) under ICC = 0


@dataclass(frozen=True)
class MeanSquares:
    """The two-way ANOVA of the complete targets (one value per cell)."""

    n: int  # targets
    k: int  # raters
    rows: float  # MSR, between targets, df n − 1
    columns: float  # MSC, between raters, df k − 1
    error: float  # MSE, residual, df (n − 1)(k − 1)
    within: float  # MSW, within targets (raters + residual), df n (k − 1)


@dataclass(frozen=True)
class BlandAltman:
    """Agreement of two raters: the differences B − A over the targets both measured."""

    rater_a: str
    rater_b: str
    n: int
    bias: float  # mean of B − A
    sd: float  # sample SD of B − A
    loa_low: float  # bias − 1.96 SD
    loa_high: float  # bias + 1.96 SD
    bias_ci: tuple[float, float]
    loa_low_ci: tuple[float, float]
    loa_high_ci: tuple[float, float]
    means: tuple[float, ...]  # (A + B) / 2 per target: the plot's x
    differences: tuple[float, ...]  # B − A per target: the plot's y
    targets: tuple[str, ...]

    def as_dict(self) -> dict:
        return {"rater_a": self.rater_a, "rater_b": self.rater_b, "n": self.n,
                "bias": self.bias, "bias_ci": list(self.bias_ci), "sd": self.sd,
                "loa_low": self.loa_low, "loa_low_ci": list(self.loa_low_ci),
                "loa_high": self.loa_high, "loa_high_ci": list(self.loa_high_ci)}


@dataclass(frozen=True)
class Reliability:
    raters: tuple[str, ...]
    targets: tuple[str, ...]  # the complete targets the ICCs use
    dropped: tuple[str, ...]  # targets some rater did not measure
    confidence: float
    mean_squares: MeanSquares
    icc1_1: ICC
    icc2_1: ICC
    icc3_1: ICC
    icc1_k: ICC
    icc2_k: ICC
    icc3_k: ICC
    sd: float  # sample SD of every value of the complete targets
    sem: float  # sd · √(1 − ICC(2,1))
    mdc95: float  # 1.96 · √2 · sem
    bland_altman: tuple[BlandAltman, ...]  # every pair (A, B) of raters, in rater order

    @property
    def n(self) -> int:
        return len(self.targets)

    @property
    def k(self) -> int:
        return len(self.raters)

    @property
    def n_dropped(self) -> int:
        return len(self.dropped)

    def iccs(self) -> tuple[ICC, ...]:
        """The four the issue asks for, in the order they are shown."""
        return (self.icc2_1, self.icc3_1, self.icc2_k, self.icc3_k)

    def pair(self, a: str, b: str) -> BlandAltman:
        for ba in self.bland_altman:
            if (ba.rater_a, ba.rater_b) == (a, b):
                return ba
        raise KeyError((a, b))

    def as_dict(self) -> dict:
        d: dict = {"n_targets": self.n, "n_raters": self.k, "raters": list(self.raters),
                   "n_dropped": self.n_dropped, "dropped_targets": list(self.dropped),
                   "confidence": self.confidence}
        for key in ("icc2_1", "icc3_1", "icc2_k", "icc3_k", "icc1_1", "icc1_k"):
            c: ICC = getattr(self, key)
            d[key] = c.value
            d[f"{key}_ci"] = [c.ci_low, c.ci_high]
            d[f"{key}_f"] = {"f": c.f, "df1": c.df1, "df2": c.df2, "p": c.p}
        ms = self.mean_squares
        d["mean_squares"] = {"targets": ms.rows, "raters": ms.columns, "error": ms.error,
                             "within": ms.within}
        d["sd"] = self.sd
        d["sem"] = self.sem
        d["mdc95"] = self.mdc95
        d["sem_formula"] = "sd * sqrt(1 - icc2_1); sd: sample SD of all values of the " \
                           "complete targets"
        d["bland_altman"] = [ba.as_dict() for ba in self.bland_altman]
        return d


# ---------------------------------------------------------------------------- the table


@dataclass(frozen=True)
class RaterTable:
    """n targets × k raters; None where a rater did not measure a target."""

    targets: tuple[str, ...]
    raters: tuple[str, ...]
    values: tuple[tuple[float | None, ...], ...]


def _cell(v, target: str, rater: str) -> float | None:
    if v is None or v is np.ma.masked:
        return None
    if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Real):
        raise ReliabilityError(f"target {target!r}, rater {rater!r}: {v!r} is not a number")
    x = float(v)
    if not math.isfinite(x):
        raise ReliabilityError(f"target {target!r}, rater {rater!r}: {x} is not a finite "
                               "number (give None for a value that is missing)")
    return x


def _table(values, raters, targets) -> RaterTable:
    if isinstance(values, RaterTable):
        return _table(values.values, values.raters if raters is None else raters,
                      values.targets if targets is None else targets)
    if isinstance(values, np.ma.MaskedArray):
        values = [[None if m else float(x) for x, m in zip(row, mrow, strict=True)]
                  for row, mrow in zip(values.data, np.ma.getmaskarray(values), strict=True)]
    try:
        rows = [list(r) for r in values]
    except TypeError:
        raise ReliabilityError("the table must be rows of values (n targets × k raters)") \
            from None
    widths = {len(r) for r in rows}
    if len(widths) > 1:
        raise ReliabilityError(f"the rows have different lengths ({min(widths)} to "
                               f"{max(widths)} values): one value per rater on every row")
    k = widths.pop() if widths else 0
    raters = tuple(str(r) for r in raters) if raters is not None else \
        tuple(f"rater {j + 1}" for j in range(k))
    if rows and len(raters) != k:
        raise ReliabilityError(f"{len(raters)} rater names for {k} columns")
    if len(set(raters)) != len(raters):
        dup = next(r for r in raters if raters.count(r) > 1)
        raise ReliabilityError(f"rater {dup!r} appears twice")
    targets = tuple(str(t) for t in targets) if targets is not None else \
        tuple(f"target {i + 1}" for i in range(len(rows)))
    if len(targets) != len(rows):
        raise ReliabilityError(f"{len(targets)} target names for {len(rows)} rows")
    if len(raters) < 2:
        raise ReliabilityError(f"need at least 2 raters, got {len(raters)}")
    cells = tuple(tuple(_cell(v, t, r) for v, r in zip(row, raters, strict=True))
                  for row, t in zip(rows, targets, strict=True))
    return RaterTable(targets, raters, cells)


# ---------------------------------------------------------------------------- statistics


def _mean_squares(x: np.ndarray) -> MeanSquares:
    n, k = x.shape
    grand = x.mean()
    ss_total = float(((x - grand) ** 2).sum())
    ss_rows = float(k * ((x.mean(axis=1) - grand) ** 2).sum())
    ss_cols = float(n * ((x.mean(axis=0) - grand) ** 2).sum())
    ss_error = max(ss_total - ss_rows - ss_cols, 0.0)
    if np.ptp(x) == 0:
        raise ReliabilityError(f"every value is {x.flat[0]:g}: no variance, so no ICC")
    if ss_error <= 1e-12 * ss_total:
        raise ReliabilityError("no error variance: the raters' values differ by a constant "
                               "(or not at all) on every target, so the F tests and "
                               "confidence intervals are undefined")
    return MeanSquares(n, k, ss_rows / (n - 1), ss_cols / (k - 1),
                       ss_error / ((n - 1) * (k - 1)), (ss_total - ss_rows) / (n * (k - 1)))


def _iccs(ms: MeanSquares, confidence: float) -> dict[str, ICC]:
    n, k = ms.n, ms.k
    msr, msc, mse, msw = ms.rows, ms.columns, ms.error, ms.within
    q = 1 - (1 - confidence) / 2
    out: dict[str, ICC] = {}

    # one-way (ICC 1) and two-way mixed (ICC 3): exact F intervals
    for key, mse_or_w, df2 in (("1", msw, n * (k - 1)), ("3", mse, (n - 1) * (k - 1))):
        f0 = msr / mse_or_w
        df1 = n - 1
        p = float(stats.f.sf(f0, df1, df2))
        fl = f0 / stats.f.ppf(q, df1, df2)
        fu = f0 * stats.f.ppf(q, df2, df1)
        out[f"icc{key}_1"] = ICC(f"ICC({key},1)", (msr - mse_or_w) / (msr + (k - 1) * mse_or_w),
                                 (fl - 1) / (fl + k - 1), (fu - 1) / (fu + k - 1), f0, df1, df2,
                                 p)
        out[f"icc{key}_k"] = ICC(f"ICC({key},k)", (msr - mse_or_w) / msr, 1 - 1 / fl,
                                 1 - 1 / fu, f0, df1, df2, p)

    # two-way random, absolute agreement (ICC 2): Satterthwaite's v (Shrout & Fleiss 1979)
    r = (msr - mse) / (msr + (k - 1) * mse + k * (msc - mse) / n)
    rk = (msr - mse) / (msr + (msc - mse) / n)
    fj = msc / mse
    a = k * r * fj + n * (1 + (k - 1) * r) - k * r
    v = (k - 1) * (n - 1) * a ** 2 / ((n - 1) * k ** 2 * r ** 2 * fj ** 2
                                      + (n * (1 + (k - 1) * r) - k * r) ** 2)
    f_up = stats.f.ppf(q, n - 1, v)  # F*(n − 1, v), for the lower bound
    f_lo = stats.f.ppf(q, v, n - 1)  # F*(v, n − 1), for the upper bound
    c = k * msc + (k * n - k - n) * mse
    low = n * (msr - f_up * mse) / (f_up * c + n * msr)
    high = n * (f_lo * msr - mse) / (c + n * f_lo * msr)
    low_k = n * (msr - f_up * mse) / (f_up * (msc - mse) + n * msr)
    high_k = n * (f_lo * msr - mse) / (msc - mse + n * f_lo * msr)
    f0 = msr / mse
    df1, df2 = n - 1, (n - 1) * (k - 1)
    p = float(stats.f.sf(f0, df1, df2))
    out["icc2_1"] = ICC("ICC(2,1)", r, low, high, f0, df1, df2, p)
    out["icc2_k"] = ICC("ICC(2,k)", rk, low_k, high_k, f0, df1, df2, p)
    return {key: ICC(c.name, *(float(x) for x in (c.value, c.ci_low, c.ci_high, c.f)),
                     float(c.df1), float(c.df2), c.p) for key, c in out.items()}


def bland_altman(a: Sequence[float], b: Sequence[float], rater_a: str = "A",
                 rater_b: str = "B", targets: Sequence[str] | None = None,
                 confidence: float = 0.95) -> BlandAltman:
    """Bias, SD and 95 % limits of agreement of B − A, with their confidence intervals.

    Raises ReliabilityError with fewer than 2 pairs or values that are not finite numbers.
    """
    x = np.asarray(a, dtype=float)
    y = np.asarray(b, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ReliabilityError("Bland–Altman needs two equally long lists of values")
    if len(x) < 2:
        raise ReliabilityError(f"Bland–Altman of {rater_a!r} and {rater_b!r} needs at least 2 "
                               f"targets both measured, got {len(x)}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ReliabilityError("Bland–Altman: a value is not a finite number")
    n = len(x)
    d = y - x
    bias = float(d.mean())
    sd = float(d.std(ddof=1))
    t = float(stats.t.ppf(1 - (1 - confidence) / 2, n - 1))
    se_bias = sd / math.sqrt(n)
    se_loa = sd * math.sqrt(1 / n + Z_LOA ** 2 / (2 * (n - 1)))
    lo, hi = bias - Z_LOA * sd, bias + Z_LOA * sd
    return BlandAltman(rater_a, rater_b, n, bias, sd, lo, hi,
                       (bias - t * se_bias, bias + t * se_bias),
                       (lo - t * se_loa, lo + t * se_loa), (hi - t * se_loa, hi + t * se_loa),
                       tuple(float(v) for v in (x + y) / 2), tuple(float(v) for v in d),
                       tuple(targets) if targets is not None else
                       tuple(f"target {i + 1}" for i in range(n)))


def reliability(values, raters: Sequence[str] | None = None,
                targets: Sequence[str] | None = None, confidence: float = 0.95) -> Reliability:
    """ICCs with confidence intervals, SEM, MDC95 and Bland–Altman of a targets × raters table.

    ``values``: rows of one value per rater (None, or a masked cell, where a rater did not
    measure the target), a :class:`RaterTable`, or a numpy (masked) array. ``raters`` and
    ``targets`` name the columns and rows (default ``rater 1`` …, ``target 1`` …).

    Raises
    ------
    ReliabilityError
        Fewer than 2 raters, fewer than 2 targets every rater measured, a value that is not a
        finite number (NaN is an error, not a missing value), no variance at all or no
        residual variance (the raters agree exactly up to constant offsets).
    """
    if not 0 < confidence < 1:
        raise ReliabilityError(f"confidence must be between 0 and 1, got {confidence}")
    table = _table(values, raters, targets)
    complete = [i for i, row in enumerate(table.values) if all(v is not None for v in row)]
    kept = set(complete)
    dropped = tuple(t for i, t in enumerate(table.targets) if i not in kept)
    if len(complete) < 2:
        empty = [r for j, r in enumerate(table.raters)
                 if all(row[j] is None for row in table.values)]
        why = f"; {', '.join(map(repr, empty))} measured none" if empty else ""
        raise ReliabilityError(
            f"need at least 2 targets that every rater measured, got {len(complete)} "
            f"({len(dropped)} of {len(table.targets)} dropped as incomplete{why})")
    x = np.array([table.values[i] for i in complete], dtype=float)
    ms = _mean_squares(x)
    iccs = _iccs(ms, confidence)
    sd = float(x.std(ddof=1))
    sem = sd * math.sqrt(max(1 - iccs["icc2_1"].value, 0.0))
    pairs = []
    for ja, jb in combinations(range(len(table.raters)), 2):
        both = [i for i, row in enumerate(table.values)
                if row[ja] is not None and row[jb] is not None]
        pairs.append(bland_altman([table.values[i][ja] for i in both],
                                  [table.values[i][jb] for i in both],
                                  table.raters[ja], table.raters[jb],
                                  [table.targets[i] for i in both], confidence))
    return Reliability(table.raters, tuple(table.targets[i] for i in complete), dropped,
                       confidence, ms, iccs["icc1_1"], iccs["icc2_1"], iccs["icc3_1"],
                       iccs["icc1_k"], iccs["icc2_k"], iccs["icc3_k"], sd, sem,
                       Z_LOA * math.sqrt(2) * sem, tuple(pairs))


# ---------------------------------------------------------------------------- measurements


def rater_table(measurements: Iterable[Measurement], site: str | None = None) -> RaterTable:
    """The session's measurements as targets × raters: a target is a frame and a site (custom
    sites told apart by label), a rater an operator (the algorithm, ``auto (…)``, included);
    an operator's repeated measurements of a site on one frame are averaged, as in the
    statistics. ``site`` (a :func:`~sarco_gui.store.statistics.site_key`) keeps that site only.

    Targets are ordered by site (as in the statistics), then frame; raters by name.
    """
    cells: dict[tuple[str, int], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for m in measurements:
        s = site_key(m)
        if site is None or site == ALL_SITES or s == site:
            cells[(s, m.frame_index)][m.operator].append(m.thickness_mm)
    keys = sorted(cells, key=lambda t: (_site_order(t[0]), t[1]))
    raters = sorted({op for c in cells.values() for op in c}, key=lambda o: (o.casefold(), o))
    values = tuple(tuple(float(np.mean(cells[t][r])) if r in cells[t] else None
                         for r in raters) for t in keys)
    return RaterTable(tuple(f"{s}, frame {i}" for s, i in keys), tuple(raters), values)


def session_reliability(measurements: Iterable[Measurement], site: str | None = None,
                        confidence: float = 0.95) -> Reliability:
    """:func:`reliability` of :func:`rater_table` (raises ReliabilityError, e.g. with fewer
    than 2 operators)."""
    return reliability(rater_table(measurements, site), confidence=confidence)


def csa_rater_table(outlines: Iterable[Outline]) -> RaterTable:
    """The session's outlines as targets × raters: a target is a region (custom regions told
    apart by label), a rater an operator (the algorithm, ``auto (csa …)``, included); an
    operator's several outlines of a region are averaged, as in the CSA statistics."""
    cells: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for o in outlines:
        cells[region_key(o)][o.operator].append(o.area_cm2)
    keys = sorted(cells, key=_region_order)
    raters = sorted({op for c in cells.values() for op in c}, key=lambda o: (o.casefold(), o))
    values = tuple(tuple(float(np.mean(cells[t][r])) if r in cells[t] else None
                         for r in raters) for t in keys)
    return RaterTable(tuple(keys), tuple(raters), values)


def csa_reliability(outlines: Iterable[Outline], confidence: float = 0.95) -> Reliability:
    """:func:`reliability` of :func:`csa_rater_table` (ReliabilityError with fewer than 2
    operators, or fewer than 2 regions every operator outlined)."""
    return reliability(csa_rater_table(outlines), confidence=confidence)


def _sites(measurements: Sequence[Measurement]) -> list[str]:
    return sorted({site_key(m) for m in measurements}, key=_site_order)


RELIABILITY_COLUMNS = ("sites", "statistic", "rater_a", "rater_b", "value", "ci_low",
                       "ci_high", "n_targets", "n_raters", "n_dropped")


def reliability_rows(measurements: Iterable[Measurement],
                     outlines: Iterable[Outline] = ()) -> list[dict]:
    """Long rows for the CSV export: for all sites together and for each site that has the
    data (≥ 2 raters, ≥ 2 targets every rater measured), one row per statistic (``icc2_1``,
    ``icc3_1``, ``icc2_k``, ``icc3_k`` with their CI; ``sd``, ``sem``, ``mdc95``), then per
    pair of raters ``ba_bias`` (with its CI), ``ba_sd``, ``ba_loa_low`` and ``ba_loa_high``
    (with theirs); then the same of the ``outlines``' areas (:data:`CSA_SCOPE`; the unit in
    the statistics' names is ``cm2``). Scopes without the data are left out."""
    ms = list(measurements)
    ol = list(outlines)
    rows: list[dict] = []
    scopes = [(scope, "mm", lambda scope=scope: session_reliability(ms, scope))
              for scope in [ALL_SITES, *_sites(ms)]]
    if ol:
        scopes.append((CSA_SCOPE, "cm2", lambda: csa_reliability(ol)))
    for scope, unit, compute in scopes:
        try:
            rel = compute()
        except ReliabilityError:
            continue
        base = {"sites": scope, "n_raters": rel.k, "n_dropped": rel.n_dropped}

        def row(stat, value, ci=(None, None), a="", b="", n=rel.n, base=base):
            rows.append({**base, "statistic": stat, "rater_a": a, "rater_b": b, "value": value,
                         "ci_low": ci[0], "ci_high": ci[1], "n_targets": n})

        for key in ("icc2_1", "icc3_1", "icc2_k", "icc3_k"):
            c: ICC = getattr(rel, key)
            row(key, c.value, (c.ci_low, c.ci_high))
        row(f"sd_{unit}", rel.sd)
        row(f"sem_{unit}", rel.sem)
        row(f"mdc95_{unit}", rel.mdc95)
        for ba in rel.bland_altman:
            pair = {"a": ba.rater_a, "b": ba.rater_b, "n": ba.n}
            row(f"ba_bias_{unit}", ba.bias, ba.bias_ci, **pair)
            row(f"ba_sd_{unit}", ba.sd, **pair)
            row(f"ba_loa_low_{unit}", ba.loa_low, ba.loa_low_ci, **pair)
            row(f"ba_loa_high_{unit}", ba.loa_high, ba.loa_high_ci, **pair)
    return [{k: r[k] for k in RELIABILITY_COLUMNS} for r in rows]


def reliability_csv_path(statistics_csv: str | Path) -> Path:
    """Where the reliability rows go beside a statistics CSV: ``statistics.csv`` →
    ``statistics-reliability.csv``."""
    p = Path(statistics_csv)
    return p.with_name(f"{p.stem}-reliability{p.suffix or '.csv'}")


def export_reliability_csv(measurements: Iterable[Measurement], path: str | Path,
                           outlines: Iterable[Outline] = ()) -> int:
    """Write :func:`reliability_rows` as CSV (atomically; numbers in full, missing values as
    empty cells). Returns the number of rows (0: only the header, no scope had the data)."""
    path = Path(path)
    rows = reliability_rows(measurements, outlines)
    write_csv(path, [RELIABILITY_COLUMNS, *([cell(v) for v in r.values()] for r in rows)])
    return len(rows)


# ---------------------------------------------------------------------------- a wide CSV

_LABEL_HEADS = {"", "target", "targets", "subject", "subjects", "id", "label", "name", "case",
                "patient", "participant", "frame", "site", "item"}
_MISSING = {"", "na", "n/a", "-"}


def _number(s: str, comma_decimal: bool) -> float | None:
    try:
        return float(s.replace(",", ".") if comma_decimal else s)
    except ValueError:
        return None


def read_rater_table(path: str | os.PathLike) -> RaterTable:
    """Read a wide CSV: a header row naming the raters, then one row per target, one column per
    rater; the first column is the targets' labels when its header is empty or a word such as
    ``target``/``subject``/``id``, or when a cell of it is not a number. Comma, semicolon
    (then decimal commas are read too) or tab separated; lines starting with ``#`` are
    comments; an empty cell (or ``NA``) is a missing value.

    Raises InputFileError (the caller adds the file name) for a missing or unreadable file, no
    header, no rows, rows of the wrong length, cells that are not finite numbers.
    """
    path = Path(path)
    if not path.exists():
        raise InputFileError("no such file")
    if path.is_dir():
        raise InputFileError("is a directory, not a CSV table")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"not a text file (byte {exc.start} is not UTF-8)") from None
    except OSError as exc:
        raise InputFileError(exc.strerror or str(exc)) from None
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputFileError("is empty (expected a header row naming the raters, then one "
                             "row per target)")
    first = lines[0][1]
    delim = max((",", ";", "\t"), key=first.count)
    if first.count(delim) == 0:
        raise InputFileError(f"line {lines[0][0]}: one column only; expected a header naming "
                             "at least 2 raters, separated by commas")
    comma_decimal = delim == ";"
    parsed = [(no, [c.strip() for c in cells]) for (no, _), cells in
              zip(lines, csv.reader(io.StringIO("\n".join(ln for _, ln in lines)),
                                    delimiter=delim), strict=True)]
    (head_no, head), body = parsed[0], parsed[1:]
    if all(_number(c, comma_decimal) is not None for c in head):
        raise InputFileError(f"line {head_no}: no header row; the first line must name the "
                             "raters (e.g. target,rater A,rater B)")
    if not body:
        raise InputFileError("has a header but no target rows")
    for no, cells in body:
        if len(cells) != len(head):
            raise InputFileError(f"line {no}: {len(cells)} cells, the header has {len(head)}")
    labelled = head[0].casefold() in _LABEL_HEADS or any(
        cells[0].casefold() not in _MISSING and _number(cells[0], comma_decimal) is None
        for _, cells in body)
    first_col = 1 if labelled else 0
    raters = head[first_col:]
    for j, r in enumerate(raters, first_col + 1):
        if not r:
            raise InputFileError(f"line {head_no}, column {j}: a rater without a name")
    if len(set(raters)) != len(raters):
        dup = next(r for r in raters if raters.count(r) > 1)
        raise InputFileError(f"line {head_no}: rater {dup!r} appears twice")
    targets, values = [], []
    for no, cells in body:
        targets.append(cells[0] if labelled and cells[0] else f"line {no}")
        row: list[float | None] = []
        for j, c in enumerate(cells[first_col:], first_col):
            where = f"line {no}, column {j + 1} ({head[j]})"
            if c.casefold() in _MISSING:
                row.append(None)
                continue
            x = _number(c, comma_decimal)
            if x is None:
                raise InputFileError(f"{where}: {c!r} is not a number")
            if not math.isfinite(x):
                raise InputFileError(f"{where}: {c!r} is not a finite number (leave the cell "
                                     "empty for a missing value)")
            row.append(x)
        values.append(tuple(row))
    return RaterTable(tuple(targets), tuple(raters), tuple(values))


# ---------------------------------------------------------------------------- text


def _f(v: float, d: int = 3) -> str:
    return f"{v:.{d}f}"


def _ci(lo: float, hi: float, d: int = 3) -> str:
    return f"[{lo:.{d}f}, {hi:.{d}f}]"


def _p(p: float) -> str:
    return "<0.0001" if p < 1e-4 else f"{p:.4f}"


def format_reliability(rel: Reliability, unit: str = "") -> str:
    """A plain-text rendering: the sample, the ICC table, SEM and MDC95, Bland–Altman."""
    u = f" {unit}" if unit else ""
    pct = f"{100 * rel.confidence:g} %"
    lines = [f"{rel.n} targets × {rel.k} raters ({', '.join(rel.raters)}); "
             f"{rel.n_dropped} target(s) dropped (not measured by every rater)", ""]
    rows = [["", "ICC", f"{pct} CI", "F", "df", "p"]]
    for c in rel.iccs():
        name = c.name.replace(",k)", f",k={rel.k})")
        rows.append([name, _f(c.value), _ci(c.ci_low, c.ci_high), f"{c.f:.2f}",
                     f"{c.df1:g}, {c.df2:g}", _p(c.p)])
    lines += _columns(rows)
    lines += ["", f"SD (all values)            {_f(rel.sd)}{u}",
              f"SEM = SD·√(1 − ICC(2,1))   {_f(rel.sem)}{u}",
              f"MDC95 = 1.96·√2·SEM        {_f(rel.mdc95)}{u}", "",
              "Bland–Altman (difference = B − A; limits of agreement = bias ± 1.96 SD)"]
    rows = [["A", "B", "n", "bias", f"{pct} CI", "SD", "LoA low", f"{pct} CI", "LoA high",
             f"{pct} CI"]]
    for ba in rel.bland_altman:
        rows.append([ba.rater_a, ba.rater_b, str(ba.n), _f(ba.bias), _ci(*ba.bias_ci),
                     _f(ba.sd), _f(ba.loa_low), _ci(*ba.loa_low_ci), _f(ba.loa_high),
                     _ci(*ba.loa_high_ci)])
    lines += _columns(rows)
    return "\n".join(lines)


def _columns(rows: list[list[str]]) -> list[str]:
    """Names left-aligned, numbers (and intervals) right-aligned, under a rule."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]

    def numeric(c: str) -> bool:
        return c[:1].isdigit() or c[:1] in "-[<"

    right = [numeric(c) for c in (rows[1] if len(rows) > 1 else rows[0])]
    out = ["  ".join(c.rjust(w) if rj else c.ljust(w)
                     for c, w, rj in zip(r, widths, right, strict=True)).rstrip()
           for r in rows]
    out.insert(1, "  ".join("-" * w for w in widths))
    return out
