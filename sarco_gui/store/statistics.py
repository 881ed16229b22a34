"""Thickness statistics across scan angles, as in the paper's Table 4.

For each site and operator: that operator's measurements of the site on one frame are first
averaged (one value per frame, i.e. per scan angle θ), then the mean and the sample SD
(ddof = 1; None with fewer than 2 angles) are taken across the angles. The "all operators" row
of a site is computed like the paper's "Average" row: the mean of the operators' means and the
mean of the operators' SDs (SDs 0.31, 0.33, 0.38, 0.39, 0.35 average to 0.35). It also carries
the pooled SD of every operator's per-angle values together, so both are at hand.

Cross-sectional areas (:func:`csa_statistics`): per region (custom regions told apart by label)
and operator, the mean area of that operator's outlines of the region in cm² and their sample
SD (None with fewer than 2); the region's ``all operators`` row has the mean of the operators'
means and the SD between the operators' means (None with fewer than 2 operators).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from sarco_gui.store.csvfile import cell, write_csv
from sarco_gui.store.measurements import REGIONS, SITES, Measurement, Outline, region_key

__all__ = ["ALL_OPERATORS", "CSA_COLUMNS", "CsaRow", "csa_statistics", "csa_statistics_path",
           "export_csa_statistics_csv", "export_statistics_csv", "format_csa", "format_table4",
           "site_key", "site_statistics", "table4"]

ALL_OPERATORS = "all operators"
AVERAGE = "Average"


@dataclass(frozen=True)
class StatRow:
    site: str  # a name of SITES; custom sites as "custom: <label>"
    operator: str  # ALL_OPERATORS on the average row
    n_angles: int  # frames measured (average row: per-angle values of all operators)
    mean_mm: float
    sd_mm: float | None  # sample SD across angles (average row: mean of the operators' SDs)
    pooled_sd_mm: float | None = None  # average row only: SD of all per-angle values


def site_key(m: Measurement) -> str:
    """The site a measurement counts for: custom sites are told apart by their label."""
    if m.site == "custom" and m.label:
        return f"custom: {m.label}"
    return m.site


def _site_order(site: str) -> tuple[int, str]:
    base = "custom" if site.startswith("custom") else site
    return (SITES.index(base) if base in SITES else len(SITES), site)


def _sd(values: Sequence[float]) -> float | None:
    return float(np.std(values, ddof=1)) if len(values) >= 2 else None


def site_statistics(measurements: Iterable[Measurement]) -> list[StatRow]:
    """One row per (site, operator) and an ALL_OPERATORS row per site.

    Ordered by site (in SITES order, custom labels last), then operator name; the average row
    comes last within its site.
    """
    per_frame: dict[tuple[str, str], dict[int, list[float]]] = defaultdict(
        lambda: defaultdict(list))
    for m in measurements:
        per_frame[(site_key(m), m.operator)][m.frame_index].append(m.thickness_mm)
    by_site: dict[str, list[tuple[str, list[float]]]] = defaultdict(list)
    for (site, op), frames in per_frame.items():
        by_site[site].append((op, [float(np.mean(v)) for _, v in sorted(frames.items())]))
    rows: list[StatRow] = []
    for site in sorted(by_site, key=_site_order):
        ops = sorted(by_site[site], key=lambda o: (o[0].casefold(), o[0]))
        site_rows = [StatRow(site, op, len(vals), float(np.mean(vals)), _sd(vals))
                     for op, vals in ops]
        sds = [r.sd_mm for r in site_rows if r.sd_mm is not None]
        pooled = [v for _, vals in ops for v in vals]
        rows += site_rows
        rows.append(StatRow(site, ALL_OPERATORS, len(pooled),
                            float(np.mean([r.mean_mm for r in site_rows])),
                            float(np.mean(sds)) if sds else None, _sd(pooled)))
    return rows


def table4(measurements: Iterable[Measurement]) -> list[dict]:
    """The paper's layout: one dict per operator and a last ``"Average"`` one.

    Keys: ``operator``, then ``"<site> mean_mm"`` for every site measured, then
    ``"<site> sd_mm"`` for every site, then ``"<site> pooled_sd_mm"`` (Average row only);
    None where an operator did not measure a site or has fewer than 2 angles.
    """
    rows = site_statistics(measurements)
    sites = list(dict.fromkeys(r.site for r in rows))
    ops = sorted({r.operator for r in rows if r.operator != ALL_OPERATORS},
                 key=lambda o: (o.casefold(), o))
    cell = {(r.site, r.operator): r for r in rows}
    out = []
    for op in [*ops, AVERAGE]:
        key = ALL_OPERATORS if op == AVERAGE else op
        d: dict = {"operator": op}
        for what in ("mean_mm", "sd_mm", "pooled_sd_mm"):
            for s in sites:
                r = cell.get((s, key))
                d[f"{s} {what}"] = None if r is None else getattr(r, what)
        out.append(d)
    return out


def format_table4(table: list[dict], decimals: int = 2) -> str:
    """A plain-text rendering of :func:`table4` (means, then SDs, then pooled SDs)."""
    if not table:
        return "no measurements"
    keys = [k for k in table[0] if k != "operator"]
    heads = ["operator"] + [k.replace(" mean_mm", " mean").replace(" pooled_sd_mm", " pooled SD")
                            .replace(" sd_mm", " SD") for k in keys]

    def fmt(v) -> str:
        return "–" if v is None else f"{v:.{decimals}f}"

    body = [[str(row["operator"])] + [fmt(row[k]) for k in keys] for row in table]
    widths = [max(len(r[i]) for r in [heads, *body]) for i in range(len(heads))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(r, widths, strict=True)))
             for r in [heads, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines) + "\n(thickness in mm; mean and SD across scan angles)"


def export_statistics_csv(rows: Sequence[StatRow] | Sequence[dict], path: str | Path) -> None:
    """Write :func:`site_statistics` rows (or :func:`table4` dicts) as CSV, atomically.

    Numbers are written in full; missing values (None) as empty cells.
    """
    path = Path(path)
    if rows and isinstance(rows[0], dict):
        header = list(rows[0])
        records = [[r.get(k) for k in header] for r in rows]
    else:
        header = [f.name for f in fields(StatRow)]
        records = [list(asdict(r).values()) for r in rows]
    write_csv(path, [header, *([cell(v) for v in rec] for rec in records)])


# ---------------------------------------------------------------- cross-sectional areas (CSA)


@dataclass(frozen=True)
class CsaRow:
    region: str  # a name of REGIONS; custom regions as "custom: <label>"
    operator: str  # ALL_OPERATORS on the region's last row
    n_outlines: int  # the operator's outlines of the region (all row: every operator's)
    mean_cm2: float  # all row: the mean of the operators' means
    sd_cm2: float | None  # sample SD of the operator's outlines (all row: between operators)
    n_operators: int = 1


CSA_COLUMNS = tuple(f.name for f in fields(CsaRow))


def _region_order(region: str) -> tuple[int, str]:
    base = "custom" if region.startswith("custom") else region
    return (REGIONS.index(base) if base in REGIONS else len(REGIONS), region)


def csa_statistics(outlines: Iterable[Outline]) -> list[CsaRow]:
    """One row per (region, operator) and an ALL_OPERATORS row per region (see the module),
    ordered by region (in REGIONS order, custom labels last), then operator name."""
    areas: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for o in outlines:
        areas[region_key(o)][o.operator].append(o.area_cm2)
    rows: list[CsaRow] = []
    for region in sorted(areas, key=_region_order):
        ops = sorted(areas[region].items(), key=lambda kv: (kv[0].casefold(), kv[0]))
        region_rows = [CsaRow(region, op, len(v), float(np.mean(v)), _sd(v)) for op, v in ops]
        means = [r.mean_cm2 for r in region_rows]
        rows += region_rows
        rows.append(CsaRow(region, ALL_OPERATORS, sum(r.n_outlines for r in region_rows),
                           float(np.mean(means)), _sd(means), len(region_rows)))
    return rows


def format_csa(rows: Sequence[CsaRow], decimals: int = 2) -> str:
    """A plain-text table of :func:`csa_statistics`."""
    if not rows:
        return "no outlines"
    heads = ["region", "operator", "outlines", "mean cm²", "SD cm²"]

    def fmt(v) -> str:
        return "–" if v is None else f"{v:.{decimals}f}"

    body = [[r.region, r.operator, str(r.n_outlines), fmt(r.mean_cm2), fmt(r.sd_cm2)]
            for r in rows]
    widths = [max(len(r[i]) for r in [heads, *body]) for i in range(len(heads))]
    lines = ["  ".join(c.ljust(w) if i < 2 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(r, widths, strict=True)))
             for r in [heads, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines) + ("\n(cross-sectional areas of the panorama's outlines; the "
                               "all-operators SD is between the operators' means)")


def csa_statistics_path(statistics_csv: str | Path) -> Path:
    """Where the CSA statistics go beside a statistics CSV: ``statistics.csv`` →
    ``statistics-csa.csv`` (their columns are not the thicknesses')."""
    p = Path(statistics_csv)
    return p.with_name(f"{p.stem}-csa{p.suffix or '.csv'}")


def export_csa_statistics_csv(rows: Sequence[CsaRow], path: str | Path) -> None:
    """Write :func:`csa_statistics` rows as CSV (columns :data:`CSA_COLUMNS`), atomically."""
    write_csv(path, [CSA_COLUMNS, *([cell(v) for v in asdict(r).values()] for r in rows)])
