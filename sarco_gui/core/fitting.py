"""Circle and piecewise-arc fitting: the stable public API.

>>> from sarco_gui.core.fitting import fit_circle, fit_arcs
>>> fit = fit_circle(points, method="geometric")      # points: (N, 2) array in mm
>>> fit.cx, fit.cy, fit.r, fit.rms_mm
>>> arcs = fit_arcs(points, n_arcs=2, robust=True)
>>> arcs.algebraic.r, [(a.cx, a.cy, a.r, a.start_deg, a.end_deg) for a in arcs.arcs]

Methods (``method=``):

``"pratt"``
    Pratt's algebraic fit (the paper's first stage).
``"geometric"``
    Orthogonal-distance least squares by Levenberg–Marquardt with the analytic Jacobian, started
    from Pratt. The default, and what every arc is refined with.
``"paper"``
    The paper's Appendix A steepest descent, started from Pratt; a reference to compare against.

Error measures on every result (lengths in mm, d_i the distance of point i to its circle):

``rms_mm``
    √(Σ d²/N), the true average error (the paper's Eq. 2 as written).
``total_error_mm``
    √(Σ d²), the paper's Eq. 1.
``paper_average_error_mm``
    total_error / N (N = M arcs × points per arc), which is what the paper's tables print under
    "average error" (80.32 / 1164 = 0.069); reported under its own name for comparison only.
``max_error_mm``
    max |d|.

Angles (``start_deg``, ``end_deg``) follow the arc axis θ: about the arc's centre, from vertical
(+y), positive clockwise as seen from the front; ``start_deg < end_deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from sarco_gui.core import circles
from sarco_gui.core.frames import angle_about_centre_deg
from sarco_gui.errors import FitError

__all__ = ["METHODS", "ArcFit", "ArcsFit", "CircleFit", "FitError", "fit_arcs", "fit_circle"]

METHODS = ("pratt", "geometric", "paper")
_COLLINEAR_RATIO = 1e-6  # thickness / length of the point set below which it is a line


@dataclass(frozen=True, eq=False)
class CircleFit:
    """One fitted circle with its error measures.

    The error measures and standard errors are computed on first access (one more pass over
    the points), so fits in a tight loop pay only for what they read.
    """

    cx: float
    cy: float
    r: float
    method: str
    n_points: int
    iterations: int = 0
    converged: bool = True
    _xy: np.ndarray = field(default=None, repr=False)

    @cached_property
    def residuals_mm(self) -> np.ndarray:
        """Signed distance of each point to the circle (positive outside)."""
        return np.hypot(self._xy[0] - self.cx, self._xy[1] - self.cy) - self.r

    @cached_property
    def _sum_sq(self) -> float:
        return float(self.residuals_mm @ self.residuals_mm)

    @property
    def rms_mm(self) -> float:
        return float(np.sqrt(self._sum_sq / self.n_points))

    @property
    def total_error_mm(self) -> float:
        return float(np.sqrt(self._sum_sq))

    @property
    def paper_average_error_mm(self) -> float:
        return self.total_error_mm / self.n_points

    @property
    def max_error_mm(self) -> float:
        return float(np.abs(self.residuals_mm).max())

    @cached_property
    def covariance(self) -> np.ndarray:
        """Estimated covariance of (cx, cy, r), σ̂² (JᵀJ)⁻¹ at the fitted circle, mm²."""
        with np.errstate(divide="ignore", invalid="ignore"):
            try:
                _, jtj, _ = circles.normal_equations(self._xy, self.cx, self.cy, self.r)
                cov = np.linalg.inv(jtj) * (self._sum_sq / max(self.n_points - 3, 1))
            except (np.linalg.LinAlgError, circles.PointAtCentre):
                cov = np.full((3, 3), np.nan)
        return cov

    @property
    def se_cx(self) -> float:
        return float(np.sqrt(self.covariance[0, 0]))

    @property
    def se_cy(self) -> float:
        return float(np.sqrt(self.covariance[1, 1]))

    @property
    def se_r(self) -> float:
        return float(np.sqrt(self.covariance[2, 2]))

    def to_dict(self) -> dict:
        """Plain-JSON summary (lengths in mm)."""
        return {"cx": self.cx, "cy": self.cy, "r": self.r, "method": self.method,
                "n_points": self.n_points, "rms_mm": self.rms_mm,
                "total_error_mm": self.total_error_mm,
                "paper_average_error_mm": self.paper_average_error_mm,
                "max_error_mm": self.max_error_mm, "se_cx": self.se_cx, "se_cy": self.se_cy,
                "se_r": self.se_r, "iterations": self.iterations, "converged": self.converged}


@dataclass(frozen=True, eq=False)
class ArcFit:
    """One arc of a piecewise fit: its circle, angular extent and which input points it holds."""

    circle: CircleFit
    start_deg: float
    end_deg: float
    indices: np.ndarray = field(repr=False)  # rows of the input points (inliers only)

    cx = property(lambda self: self.circle.cx)
    cy = property(lambda self: self.circle.cy)
    r = property(lambda self: self.circle.r)
    n_points = property(lambda self: self.circle.n_points)
    rms_mm = property(lambda self: self.circle.rms_mm)
    max_error_mm = property(lambda self: self.circle.max_error_mm)

    def to_dict(self) -> dict:
        d = self.circle.to_dict()
        d.update(start_deg=self.start_deg, end_deg=self.end_deg)
        return d


@dataclass(frozen=True, eq=False)
class ArcsFit:
    """Result of :func:`fit_arcs`: the algebraic circle of all points and the refined arcs."""

    algebraic: CircleFit
    arcs: tuple[ArcFit, ...]
    outliers: np.ndarray  # rows of the input points rejected by the robust fit (empty if not)
    n_points: int  # input points, outliers included
    method: str

    @cached_property
    def _residuals(self) -> np.ndarray:
        return np.concatenate([a.circle.residuals_mm for a in self.arcs])

    @property
    def n_fitted(self) -> int:
        """Points that the arcs were fitted to (M × N in the paper's notation)."""
        return int(self._residuals.size)

    @property
    def rms_error_mm(self) -> float:
        return float(np.sqrt(np.mean(self._residuals**2)))

    @property
    def total_error_mm(self) -> float:
        return float(np.sqrt(np.sum(self._residuals**2)))

    @property
    def paper_average_error_mm(self) -> float:
        return self.total_error_mm / self.n_fitted

    @property
    def max_error_mm(self) -> float:
        return float(np.abs(self._residuals).max())

    def to_dict(self) -> dict:
        """The JSON object of ``sarco fit --json`` (without ``elapsed_ms``)."""
        return {
            "n_points": self.n_points,
            "method": self.method,
            "algebraic": {"cx": self.algebraic.cx, "cy": self.algebraic.cy,
                          "r": self.algebraic.r},
            "arcs": [{"cx": a.cx, "cy": a.cy, "r": a.r, "start_deg": a.start_deg,
                      "end_deg": a.end_deg, "n_points": a.n_points,
                      "rms_mm": a.rms_mm, "se_cx": a.circle.se_cx, "se_cy": a.circle.se_cy,
                      "se_r": a.circle.se_r} for a in self.arcs],
            "rms_error_mm": self.rms_error_mm,
            "total_error_mm": self.total_error_mm,
            "paper_average_error_mm": self.paper_average_error_mm,
            "max_error_mm": self.max_error_mm,
            "outliers": [int(i) for i in self.outliers],
        }


# --- input checks -------------------------------------------------------------------------------

def as_xy(points) -> np.ndarray:
    """Check points and return them as a (2, N) C-contiguous float64 array.

    Raises
    ------
    FitError
        Not numeric, not (N, 2), fewer than 3 points, or NaN/inf present.
    """
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FitError(f"points must be numbers: {exc}") from None
    if p.ndim != 2 or p.shape[1] != 2:
        raise FitError(f"points must be an (N, 2) array of x, y in mm, got shape {p.shape}")
    if p.shape[0] < 3:
        raise FitError(f"need at least 3 points to fit a circle, got {p.shape[0]}")
    xy = np.ascontiguousarray(p.T)
    if not np.isfinite(xy.sum()):
        bad = ~np.isfinite(xy).all(axis=0)
        raise FitError(f"{int(bad.sum())} of {p.shape[0]} points are not finite (NaN or inf), "
                       f"first at row {int(np.flatnonzero(bad)[0])}")
    return xy


def _check_spread(m: circles.Moments, n: int) -> None:
    """Raise FitError when the points coincide or lie on a line."""
    (a, b), (_, c) = m.cov.tolist()
    mx, my = m.mean.tolist()  # Python floats: numpy's overhead on 2 numbers costs more
    half_gap = math.hypot((a - c) / 2, b)  # eigenvalues of [[a, b], [b, c]]: mid ± half_gap
    big, small = (a + c) / 2 + half_gap, (a + c) / 2 - half_gap
    if big <= 0 or math.sqrt(big) <= 1e-12 * (1.0 + max(abs(mx), abs(my))):
        raise FitError(f"all {n} points coincide at ({mx:g}, {my:g})")
    if small <= (_COLLINEAR_RATIO**2) * big:
        raise FitError(f"the {n} points are collinear: no finite circle passes through them")


# --- single circle ------------------------------------------------------------------------------

def _fit_xy(xy: np.ndarray, method: str, start=None, *, paper_gradient: str = "mean",
            paper_epochs: int = 500) -> CircleFit:
    n = xy.shape[1]
    if start is None or method == "pratt":
        m = circles.centred_moments(xy)
        _check_spread(m, n)
        start = circles.pratt(xy, m)
        if method == "pratt":
            return CircleFit(*start, method="pratt", n_points=n, _xy=xy)
    if method == "geometric":
        g = circles.levenberg_marquardt(xy, start)
        return CircleFit(g.cx, g.cy, g.r, "geometric", n, g.iterations, g.converged, xy)
    if method == "paper":
        q = circles.paper_steepest_descent(xy, start, gradient=paper_gradient,
                                           epochs=paper_epochs)
        return CircleFit(q.cx, q.cy, q.r, "paper", n, q.epochs, q.converged, xy)
    raise FitError(f"unknown method {method!r}: choose one of {', '.join(METHODS)}")


def fit_circle(points, method: str = "geometric", *, paper_gradient: str = "mean",
               paper_epochs: int = 500) -> CircleFit:
    """Fit one circle to (N, 2) points in mm.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        x, y in mm.
    method : {"pratt", "geometric", "paper"}
        See the module docstring.
    paper_gradient, paper_epochs
        Options of the paper's steepest descent (see :func:`circles.paper_steepest_descent`).

    Returns
    -------
    CircleFit
        With ``cx``, ``cy``, ``r``, ``rms_mm``, ``total_error_mm``, ``paper_average_error_mm``,
        ``max_error_mm``, ``n_points``, ``se_cx``, ``se_cy``, ``se_r``.

    Raises
    ------
    FitError
        Fewer than 3 points, NaN/inf, points coincident or collinear, unknown method, or a fit
        that diverges.
    """
    if method not in METHODS:
        raise FitError(f"unknown method {method!r}: choose one of {', '.join(METHODS)}")
    return _fit_xy(as_xy(points), method, paper_gradient=paper_gradient,
                   paper_epochs=paper_epochs)


# --- robust fitting -----------------------------------------------------------------------------

def _robust_scale(d: np.ndarray) -> float:
    """Standard deviation estimated from the median absolute deviation (robust to outliers)."""
    return float(1.4826 * np.median(np.abs(d - np.median(d))))


def _robust(xy: np.ndarray, method: str, start, k_sigma: float, max_rounds: int = 20):
    """Fit, reject points beyond k σ̂ (σ̂ from the MAD), refit, until the inlier set is stable.

    Returns the fit on the inliers and the boolean inlier mask.
    """
    keep = np.ones(xy.shape[1], dtype=bool)
    fit = _fit_xy(xy, method, start)
    for _ in range(max_rounds):
        d = np.hypot(xy[0] - fit.cx, xy[1] - fit.cy) - fit.r
        sigma = _robust_scale(d[keep])
        new = np.abs(d - np.median(d[keep])) <= k_sigma * max(sigma, 1e-12)
        if np.array_equal(new, keep):
            break
        if new.sum() < 3:
            raise FitError("robust fit rejected all but fewer than 3 points")
        keep = new
        fit = _fit_xy(np.ascontiguousarray(xy[:, keep]), method, (fit.cx, fit.cy, fit.r))
    return fit, keep


# --- piecewise arcs -----------------------------------------------------------------------------

def _order_by_angle(xy: np.ndarray, cx: float, cy: float) -> tuple[np.ndarray, np.ndarray]:
    """Sort points by their angle about (cx, cy), cutting the circle at the widest empty gap.

    Returns the sort order and the unwrapped angles (degrees, increasing) in that order.
    """
    ang = angle_about_centre_deg(xy.T, cx, cy)
    order = np.argsort(ang, kind="stable")
    a = ang[order]
    gaps = np.diff(np.concatenate([a, a[:1] + 360.0]))
    cut = int(np.argmax(gaps)) + 1  # the arc starts after the widest gap
    order = np.roll(order, -cut)
    a = np.roll(a, -cut)
    a[a < a[0]] += 360.0
    return order, a


def _arc_extent(xy: np.ndarray, cx: float, cy: float) -> tuple[float, float]:
    _, a = _order_by_angle(xy, cx, cy)
    start = (a[0] + 180.0) % 360.0 - 180.0
    return float(start), float(start + (a[-1] - a[0]))


def fit_arcs(points, n_arcs: int = 2, robust: bool = False, *, method: str = "geometric",
             outlier_sigma: float = 3.5) -> ArcsFit:
    """The paper's enhanced piecewise arc fit, with an optional robust outlier rejection.

    1. Pratt's algebraic circle of all points (with ``robust``: of the points that survive a
       first, loose rejection against the geometric circle of all points, at 2 × outlier_sigma).
    2. The points are ordered by angle about the algebraic centre and split into ``n_arcs``
       groups of equal count (the paper: N = 1164 / 2 = 582 each).
    3. Each group is refined by ``method`` started from the algebraic circle; with ``robust``,
       points farther than ``outlier_sigma`` robust standard deviations from their arc are
       rejected and the arc refitted until no more points change.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        x, y in mm.
    n_arcs : int
        Number of arcs M (≥ 1).
    robust : bool
        Find, exclude and report outliers (``ArcsFit.outliers``, rows of ``points``).
    method : {"geometric", "pratt", "paper"}
        How each arc is refined.
    outlier_sigma : float
        Rejection threshold in robust standard deviations (from the median absolute deviation).

    Raises
    ------
    FitError
        Bad points (see :func:`fit_circle`), n_arcs < 1, or fewer than 3 points per arc.
    """
    if method not in METHODS:
        raise FitError(f"unknown method {method!r}: choose one of {', '.join(METHODS)}")
    if int(n_arcs) != n_arcs or n_arcs < 1:
        raise FitError(f"number of arcs must be a whole number ≥ 1, got {n_arcs}")
    if not outlier_sigma > 0:
        raise FitError(f"outlier threshold must be > 0 standard deviations, got {outlier_sigma}")
    n_arcs = int(n_arcs)
    xy = as_xy(points)
    n = xy.shape[1]
    rows = np.arange(n)
    if robust:
        _, keep = _robust(xy, "geometric", None, 2.0 * outlier_sigma)
        rows = rows[keep]
    xy_in = np.ascontiguousarray(xy[:, rows])
    algebraic = _fit_xy(xy_in, "pratt")  # also rejects coincident and collinear points
    if xy_in.shape[1] < 3 * n_arcs:
        raise FitError(f"{xy_in.shape[1]} points are too few for {n_arcs} arcs "
                       "(at least 3 points per arc)")
    start = (algebraic.cx, algebraic.cy, algebraic.r)
    order, _ = _order_by_angle(xy_in, algebraic.cx, algebraic.cy)
    arcs, rejected = [], [np.setdiff1d(np.arange(n), rows)]
    for part in np.array_split(order, n_arcs):
        sub = np.ascontiguousarray(xy_in[:, part])
        if robust:
            fit, keep = _robust(sub, method, start, outlier_sigma)
            rejected.append(rows[part[~keep]])
            part, sub = part[keep], np.ascontiguousarray(sub[:, keep])
        else:
            fit = _fit_xy(sub, method, start)
        arcs.append(ArcFit(fit, *_arc_extent(sub, fit.cx, fit.cy), indices=rows[part]))
    outliers = np.sort(np.concatenate(rejected)).astype(np.int64)
    return ArcsFit(algebraic, tuple(arcs), outliers, n, method)
