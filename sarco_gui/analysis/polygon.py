"""Simple polygons in the scan plane: the clinician's outlines (area, perimeter, whether one
crosses itself, a traced path thinned, a point well inside for its label).

A polygon is a sequence of (x, y) points in mm, closed (the last point joins the first, which
is not repeated). :func:`area_mm2` and :func:`perimeter_mm` are pure Python, so the
measurement book reads outlines without importing numpy; the rest use numpy, imported when
first needed. :func:`sarco_gui.analysis.csa.polygon_area` is the same shoelace over arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["MIN_POINTS", "area_mm2", "crossing", "deduplicated", "interior_point",
           "perimeter_mm", "polygon_problem", "simplify"]

MIN_POINTS = 3


def area_mm2(poly: Sequence[Sequence[float]]) -> float:
    """The area enclosed by a simple closed polygon (shoelace; mm² for mm points)."""
    n = len(poly)
    if n < MIN_POINTS:
        return 0.0
    x0, y0 = poly[0][0], poly[0][1]  # about the first point: no cancellation far from 0
    terms = []
    for k in range(n):
        xa, ya = poly[k][0] - x0, poly[k][1] - y0
        xb, yb = poly[(k + 1) % n][0] - x0, poly[(k + 1) % n][1] - y0
        terms.append(xa * yb - xb * ya)
    return abs(math.fsum(terms)) / 2.0


def perimeter_mm(poly: Sequence[Sequence[float]]) -> float:
    n = len(poly)
    if n < 2:
        return 0.0
    return math.fsum(math.hypot(poly[(k + 1) % n][0] - poly[k][0],
                                poly[(k + 1) % n][1] - poly[k][1]) for k in range(n))


def deduplicated(poly: Sequence[Sequence[float]], eps: float = 1e-9) -> list[tuple[float, float]]:
    """The points without consecutive repeats (the last repeating the first included)."""
    out: list[tuple[float, float]] = []
    for p in poly:
        q = (float(p[0]), float(p[1]))
        if not out or abs(q[0] - out[-1][0]) > eps or abs(q[1] - out[-1][1]) > eps:
            out.append(q)
    while len(out) > 1 and abs(out[0][0] - out[-1][0]) <= eps and \
            abs(out[0][1] - out[-1][1]) <= eps:
        out.pop()
    return out


def crossing(poly) -> tuple[float, float] | None:
    """Where the polygon first crosses or touches itself (two edges that are not neighbours
    meet), or None for a simple polygon. Edges are compared in blocks: a few ms for 1 000
    points."""
    import numpy as np  # noqa: PLC0415

    p = np.asarray(poly, dtype=float).reshape(-1, 2)
    n = len(p)
    if n < 4:
        return None
    a, b = p, np.roll(p, -1, axis=0)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    j = np.arange(n)[None, :]

    def orient(px, py, qx, qy, rx, ry):
        return (qx - px) * (ry - py) - (qy - py) * (rx - px)

    block = max(1, 250_000 // n)
    for i0 in range(0, n, block):
        i = np.arange(i0, min(i0 + block, n))[:, None]
        A, B = a[i0:i0 + block, None, :], b[i0:i0 + block, None, :]
        C, D = a[None], b[None]
        boxes = ((lo[i0:i0 + block, None, 0] <= hi[None, :, 0])
                 & (lo[None, :, 0] <= hi[i0:i0 + block, None, 0])
                 & (lo[i0:i0 + block, None, 1] <= hi[None, :, 1])
                 & (lo[None, :, 1] <= hi[i0:i0 + block, None, 1]))
        candidates = boxes & (j > i + 1) & ~((i == 0) & (j == n - 1))
        if not candidates.any():
            continue
        o1 = orient(A[..., 0], A[..., 1], B[..., 0], B[..., 1], C[..., 0], C[..., 1])
        o2 = orient(A[..., 0], A[..., 1], B[..., 0], B[..., 1], D[..., 0], D[..., 1])
        o3 = orient(C[..., 0], C[..., 1], D[..., 0], D[..., 1], A[..., 0], A[..., 1])
        o4 = orient(C[..., 0], C[..., 1], D[..., 0], D[..., 1], B[..., 0], B[..., 1])
        hit = candidates & (o1 * o2 <= 0) & (o3 * o4 <= 0)
        if hit.any():
            k, m = np.argwhere(hit)[0]
            pa, pb = a[i0 + k], b[i0 + k]
            d3, d4 = o3[k, m], o4[k, m]
            t = d3 / (d3 - d4) if d3 != d4 else 0.0
            x, y = pa + (pb - pa) * t
            return (float(x), float(y))
    return None


def _mm(v: float) -> str:
    s = f"{v:.1f}"
    return "0.0" if s == "-0.0" else s


def polygon_problem(poly) -> str | None:
    """Why ``poly`` is not an outline (one line), or None: fewer than 3 distinct points, no
    area, or an outline that crosses itself."""
    pts = deduplicated(poly)
    if len(pts) < MIN_POINTS:
        return (f"an outline needs at least {MIN_POINTS} distinct points, got {len(pts)}")
    c = crossing(pts)
    if c is not None:
        return (f"the outline crosses itself near x = {_mm(c[0])}, y = {_mm(c[1])} mm: an "
                "outline must not cross its own edges")
    if area_mm2(pts) <= 1e-9:
        return "the outline encloses no area (its points lie on one line)"
    return None


def simplify(path, tolerance: float) -> list[tuple[float, float]]:
    """A traced path thinned (Ramer–Douglas–Peucker): every dropped point lies within
    ``tolerance`` of the kept polyline. The first and last points are kept."""
    import numpy as np  # noqa: PLC0415

    p = np.asarray(path, dtype=float).reshape(-1, 2)
    n = len(p)
    if n <= 2 or tolerance <= 0:
        return [(float(x), float(y)) for x, y in p]
    keep = np.zeros(n, bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        s, e = stack.pop()
        if e - s < 2:
            continue
        seg = p[e] - p[s]
        rel = p[s + 1:e] - p[s]
        L = math.hypot(*seg)
        if L == 0:
            d = np.hypot(rel[:, 0], rel[:, 1])
        else:
            d = np.abs(seg[0] * rel[:, 1] - seg[1] * rel[:, 0]) / L
        k = int(np.argmax(d))
        if d[k] > tolerance:
            keep[s + 1 + k] = True
            stack += [(s, s + 1 + k), (s + 1 + k, e)]
    return [(float(x), float(y)) for x, y in p[keep]]


def interior_point(poly) -> tuple[float, float]:
    """A point well inside the polygon (for its label): of the midpoints of the inside spans
    of a few horizontal lines across it, the one farthest from every edge. A curved band's
    centroid can lie outside it; this point does not."""
    import numpy as np  # noqa: PLC0415

    p = np.asarray(poly, dtype=float).reshape(-1, 2)
    if len(p) < MIN_POINTS:
        return (float(p[:, 0].mean()), float(p[:, 1].mean())) if len(p) else (0.0, 0.0)
    a, b = p, np.roll(p, -1, axis=0)
    y0, y1 = p[:, 1].min(), p[:, 1].max()
    best, best_d = (float(p[:, 0].mean()), float(p[:, 1].mean())), -1.0
    ab = b - a
    L2 = np.maximum((ab * ab).sum(axis=1), 1e-18)
    for y in np.linspace(y0, y1, 13)[1:-1]:
        up = (a[:, 1] <= y) != (b[:, 1] <= y)  # edges crossing the line (half-open rule)
        if not up.any():
            continue
        t = (y - a[up, 1]) / (b[up, 1] - a[up, 1])
        xs = np.sort(a[up, 0] + t * ab[up, 0])
        for x_in, x_out in zip(xs[0::2], xs[1::2], strict=False):
            q = np.array([(x_in + x_out) / 2, y])
            s = np.clip(((q - a) * ab).sum(axis=1) / L2, 0.0, 1.0)
            d = float(np.hypot(*(q - (a + s[:, None] * ab)).T).min())
            if d > best_d:
                best, best_d = (float(q[0]), float(q[1])), d
    return best
