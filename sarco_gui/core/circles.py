"""Single-circle fitting algorithms on validated coordinates.

The public entry point is :mod:`sarco_gui.core.fitting`; the functions here take two float64
arrays ``x, y`` that are already checked (finite, at least 3 points, not collinear) and return
the circle ``(cx, cy, r)`` plus what each method can tell about itself.

* :func:`pratt` — Pratt's algebraic fit (1987), as an eigenproblem on the 4 × 4 moment matrix of
  centred and scaled data (the scaling keeps the matrix well conditioned; the cost is one pass over
  the data, so it is fast on 100 000 points).
* :func:`levenberg_marquardt` — geometric (orthogonal-distance) least squares of the residuals
  ``|P_i − P_o| − R`` with their analytic Jacobian, started from Pratt. Each iteration is one pass
  that evaluates the trial point's cost and, if accepted, its normal equations.
* :func:`paper_steepest_descent` — the paper's Appendix A (steepest descent with fixed steps
  0.01, 0.01, 0.1), kept as a reference. It uses the exact projection ``P_o + R (P_i − P_o)/|P_i −
  P_o|`` instead of the paper's slope form, which is singular straight above the centre.
* :func:`kcr_covariance` — the Kanatani–Cramér–Rao lower bound of the covariance of (cx, cy, r)
  for isotropic Gaussian noise, to judge any fit's accuracy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sarco_gui.errors import FitError

__all__ = [
    "GeometricResult",
    "PaperResult",
    "kcr_covariance",
    "Moments",
    "centred_moments",
    "levenberg_marquardt",
    "normal_equations",
    "paper_steepest_descent",
    "pratt",
]

# Inverse of Pratt's constraint matrix for A = (a, b, c, d) in a(x²+y²) + bx + cy + d = 0,
# whose constraint is b² + c² − 4ad = 1.
_PRATT_N = np.array([[0.0, 0, 0, -2], [0, 1, 0, 0], [0, 0, 1, 0], [-2, 0, 0, 0]])
_PRATT_N_INV = np.array([[0.0, 0, 0, -0.5], [0, 1, 0, 0], [0, 0, 1, 0], [-0.5, 0, 0, 0]])


# The O(n) passes below take the points as a (2, n) C-contiguous array (x row, y row) and run
# over blocks of this many points. A block's temporaries (a few × 8192 doubles) stay below glibc's
# mmap threshold, so they come from the heap instead of fresh pages (page faults on large
# temporaries cost more than the arithmetic in virtual machines), and stay in cache across the
# operations done on them.
_BLOCK = 8192


def _blocks(n: int):
    for i in range(0, n, _BLOCK):
        yield slice(i, min(i + _BLOCK, n))


@dataclass(frozen=True)
class Moments:
    """Moments of points about their centroid (see :func:`centred_moments`)."""

    mean: np.ndarray  # centroid (2,)
    cov: np.ndarray  # Σ DᵢDᵢᵀ / n, (2, 2), Dᵢ the centred points
    dz: np.ndarray  # Σ Dᵢ zᵢ / n, (2,), zᵢ = |Dᵢ|²
    zz: float  # Σ zᵢ² / n

    @property
    def mean_sq(self) -> float:
        """Mean squared distance of the points to their centroid."""
        return float(self.cov[0, 0] + self.cov[1, 1])


def centred_moments(xy: np.ndarray) -> Moments:
    """Second to fourth moments of (2, n) points about their centroid, in one blocked pass."""
    n = xy.shape[1]
    mean = xy.sum(axis=1) * (1.0 / n)
    W = np.empty((3, min(n, _BLOCK)))
    S = np.zeros((3, 3))
    for s in _blocks(n):
        w = W[:, : s.stop - s.start]
        np.subtract(xy[:, s], mean[:, None], out=w[:2])
        np.einsum("ij,ij->j", w[:2], w[:2], out=w[2])
        S += w @ w.T
    S *= 1.0 / n
    return Moments(mean, S[:2, :2].copy(), S[:2, 2].copy(), float(S[2, 2]))


def _pratt_newton(m: Moments) -> tuple[float, float, float] | None:
    """Smallest root of Pratt's characteristic polynomial by Newton's method from η = 0.

    With the data centred and scaled to unit mean squared distance, det(M − ηN) is
    P(η) = (Mzz − (1+2η)²)(η² − η + det C) − Mxz²(Myy − η) − Myz²(Mxx − η) + 2 Mxz Myz Mxy,
    and the circle for a root η is centre ½ (C − ηI)⁻¹ (Mxz, Myz), radius √(|centre|² + 1 + 2η).
    Returns None when Newton does not settle on a non-negative root (then the caller solves the
    full eigenproblem).
    """
    # Python floats: a dozen scalar steps cost less than numpy scalar arithmetic would.
    s2 = m.mean_sq
    s = s2**0.5
    (cxx, cxy), (_, cyy) = (m.cov / s2).tolist()
    mxz, myz = (m.dz / (s2 * s)).tolist()
    mzz = m.zz / (s2 * s2)
    det_c = cxx * cyy - cxy * cxy
    eta = 0.0
    for _ in range(30):
        q = eta * eta - eta + det_c
        w = mzz - (1 + 2 * eta) ** 2
        f = w * q - mxz * mxz * (cyy - eta) - myz * myz * (cxx - eta) + 2 * mxz * myz * cxy
        df = -4 * (1 + 2 * eta) * q + w * (2 * eta - 1) + mxz * mxz + myz * myz
        if df == 0:
            return None
        step = f / df
        eta -= step
        if abs(step) <= 1e-15 * max(1.0, abs(eta)):
            break
    else:
        return None
    if eta < -1e-12:
        return None
    a11, a22, a12 = cxx - eta, cyy - eta, cxy
    det = a11 * a22 - a12 * a12
    if det == 0:
        raise FitError("points are collinear: the best algebraic fit is a straight line")
    ux = 0.5 * (a22 * mxz - a12 * myz) / det
    uy = 0.5 * (a11 * myz - a12 * mxz) / det
    r2 = ux * ux + uy * uy + 1 + 2 * eta
    if not r2 > 0 or r2 == float("inf"):
        return None
    mx, my = m.mean.tolist()
    return mx + s * ux, my + s * uy, s * r2**0.5


def _pratt_eig(m: Moments) -> tuple[float, float, float]:
    """Pratt's fit from the full 4 × 4 generalised eigenproblem (fallback of the Newton path)."""
    s2 = m.mean_sq
    s = np.sqrt(s2)
    C, dz, zz = m.cov / s2, m.dz / (s2 * s), m.zz / (s2 * s2)
    M = np.array([[zz, dz[0], dz[1], 1.0],
                  [dz[0], C[0, 0], C[0, 1], 0.0],
                  [dz[1], C[0, 1], C[1, 1], 0.0],
                  [1.0, 0.0, 0.0, 1.0]])
    eta, vecs = np.linalg.eig(_PRATT_N_INV @ M)
    eta, vecs = eta.real, vecs.real
    q = np.einsum("ij,ik,kj->j", vecs, _PRATT_N, vecs)
    ok = q > 0
    if not ok.any():
        raise FitError("no circle satisfies Pratt's constraint for these points")
    j = np.flatnonzero(ok)[np.argmin(eta[ok])]
    a, b, c, _ = vecs[:, j] / np.sqrt(q[j])
    if abs(a) < 1e-12:
        raise FitError("points are collinear: the best algebraic fit is a straight line")
    r = 1.0 / (2 * abs(a))  # b² + c² − 4ad = 1 after normalisation
    return float(m.mean[0] - s * b / (2 * a)), float(m.mean[1] - s * c / (2 * a)), float(s * r)


def pratt(xy: np.ndarray, moments: Moments | None = None) -> tuple[float, float, float]:
    """Pratt's algebraic circle fit of (2, n) float64 points.

    Minimises Σ (a z_i + b x_i + c y_i + d)² subject to b² + c² − 4ad = 1 (z = x² + y²), i.e. the
    generalised eigenproblem ``M A = η N A`` for the smallest non-negative η. The moments are
    taken about the centroid and scaled to unit mean squared distance, which keeps the problem
    well conditioned whatever the units and position of the data. The eigenvalue is found by
    Newton's method on the characteristic polynomial (a few scalar steps); when that does not
    settle, the 4 × 4 eigenproblem is solved in full.

    Raises
    ------
    FitError
        The best algebraic curve is a straight line (points collinear).
    """
    m = centred_moments(xy) if moments is None else moments
    return _pratt_newton(m) or _pratt_eig(m)


@dataclass(frozen=True)
class GeometricResult:
    """Outcome of the Levenberg–Marquardt geometric fit."""

    cx: float
    cy: float
    r: float
    jtj: np.ndarray  # JᵀJ at (or within the last, negligible step of) the solution
    cost: float  # Σ d² there, mm²
    iterations: int
    converged: bool


def normal_equations(xy: np.ndarray, cx: float, cy: float, r: float, work=None):
    """Cost Σd², JᵀJ and Jᵀd for the residuals d_i = |P_i − (cx, cy)| − r of (2, n) points.

    The Jacobian row of d_i with respect to (cx, cy, r) is −(u_i, v_i, 1), where (u_i, v_i) is
    the unit vector from the centre to P_i; W below holds (u, v, 1) for a block, so JᵀJ = W Wᵀ.
    ``work`` is an optional buffer from :func:`workspace`, reused across calls. Call it under
    ``np.errstate(divide="ignore", invalid="ignore")``: a point exactly at the centre raises
    :class:`PointAtCentre` after the pass.
    """
    n = xy.shape[1]
    W, rho_buf = workspace(n) if work is None else work
    c = np.array([[cx], [cy]])
    JTJ = np.zeros((3, 3))
    g = np.zeros(3)
    dd = 0.0
    for s in _blocks(n):
        m = s.stop - s.start
        w, rho = W[:, :m], rho_buf[:m]
        np.subtract(xy[:, s], c, out=w[:2])
        np.multiply(w[0], w[0], out=rho)
        rho += w[1] * w[1]
        np.sqrt(rho, out=rho)
        np.divide(w[:2], rho, out=w[:2])
        rho -= r  # now the residuals d
        JTJ += w @ w.T
        g += w @ rho
        dd += float(rho @ rho)
    if not math.isfinite(JTJ[0, 0]):  # 0/0 for a point exactly at the centre
        raise PointAtCentre("a point lies exactly at the circle centre")
    return dd, JTJ, -g


def workspace(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Buffers for :func:`normal_equations`: (3, block) with a row of ones, and (block,)."""
    W = np.empty((3, min(n, _BLOCK)))
    W[2] = 1.0
    return W, np.empty(W.shape[1])


class PointAtCentre(ArithmeticError):
    """A point coincides with the centre, where the residual has no gradient."""


def _solve_spd3(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve A x = b for a symmetric positive definite 3 × 3 A by Cholesky (A = L Lᵀ).

    Written out because numpy's general solver costs more in call overhead than the whole
    factorisation; Cholesky is backward stable for SPD matrices.
    """
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = A.tolist()
    if a00 <= 0:
        raise np.linalg.LinAlgError("not positive definite")
    l00 = math.sqrt(a00)
    l10, l20 = a01 / l00, a02 / l00
    t = a11 - l10 * l10
    if t <= 0:
        raise np.linalg.LinAlgError("not positive definite")
    l11 = math.sqrt(t)
    l21 = (a12 - l20 * l10) / l11
    t = a22 - l20 * l20 - l21 * l21
    if t <= 0:
        raise np.linalg.LinAlgError("not positive definite")
    l22 = math.sqrt(t)
    b0, b1, b2 = b.tolist()
    y0 = b0 / l00
    y1 = (b1 - l10 * y0) / l11
    y2 = (b2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return np.array([x0, x1, x2])


def levenberg_marquardt(xy: np.ndarray, start: tuple[float, float, float], *,
                        max_iter: int = 100, xtol: float = 1e-10) -> GeometricResult:
    """Geometric circle fit by Levenberg–Marquardt with the analytic Jacobian.

    Parameters
    ----------
    xy : numpy.ndarray
        (2, n) float64 coordinates (mm).
    start : (cx, cy, r)
        Starting circle, normally Pratt's.
    max_iter : int
        Iteration limit; from Pratt the fit typically stops after 2 – 4 iterations.
    xtol : float
        Relative accuracy asked of (cx, cy, r). Near the optimum Gauss–Newton converges linearly
        with a ratio q of about (σ/R)²; once two accepted steps give q, the error left after the
        current step is about |step| · q / (1 − q). The fit stops, taking that step without
        another pass over the data, when this estimate (or the step itself) is below
        ``xtol · r``, which keeps the result invariant to translation and scaling.
    """
    p = np.array(start, dtype=float)
    work = workspace(xy.shape[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        cost, JTJ, JTd = normal_equations(xy, *p, work)
        lam, converged, it, last = 1e-6, False, 0, None
        for it in range(1, max_iter + 1):  # noqa: B007 - it is reported
            A = JTJ.copy()
            A.flat[::4] *= 1.0 + lam  # Marquardt's scaling of the diagonal
            try:
                step = -_solve_spd3(A, JTd)
            except np.linalg.LinAlgError as exc:
                raise FitError("geometric fit failed: singular normal equations") from exc
            size = math.sqrt(step @ step)
            tol = xtol * abs(p[2])  # relative to the radius: invariant to shifts and scale
            left = size
            if last is not None and size < last:
                q = size / last
                left = size * q / (1.0 - q)
            if left <= tol or size <= tol:
                p += step  # the remaining step is negligible: take it without another pass
                converged = True
                break
            t_cost, t_JTJ, t_JTd = normal_equations(xy, *(p + step), work)
            if t_cost <= cost:
                p, cost, JTJ, JTd, last = p + step, t_cost, t_JTJ, t_JTd, size
                lam = max(lam / 10.0, 1e-12)
            else:
                lam *= 10.0
                last = None
                if lam > 1e12:  # no step lowers the cost any more: we are at the minimum
                    converged = True
                    break
    if not np.all(np.isfinite(p)) or p[2] <= 0:
        raise FitError("geometric fit diverged (no finite circle with positive radius)")
    return GeometricResult(float(p[0]), float(p[1]), float(p[2]), JTJ, cost, it, converged)


@dataclass(frozen=True)
class PaperResult:
    """Outcome of the paper's steepest descent."""

    cx: float
    cy: float
    r: float
    epochs: int
    converged: bool


def paper_steepest_descent(xy: np.ndarray, start: tuple[float, float, float], *,
                           step: tuple[float, float, float] = (0.01, 0.01, 0.1),
                           epochs: int = 500, gradient: str = "mean",
                           gtol: float = 1e-6) -> PaperResult:
    """The paper's Appendix A geometric fit: fixed-step steepest descent on e = Σ d_i².

    Parameters
    ----------
    xy : numpy.ndarray
        (2, n) float64 coordinates (mm).
    start : (cx, cy, r)
        The algebraic fit, as in the paper.
    step : (sx, sy, sr)
        The paper's heuristic factors (A19), applied against the gradient as the text says (the
        printed equation has no minus sign).
    epochs : int
        The paper stops at 500 epochs or when the gradient is below a threshold.
    gradient : {"mean", "sum"}
        ``"sum"`` is the gradient of e as printed, with which the fixed step diverges at about
        1 000 points; ``"mean"`` divides it by N and converges, slowly.

    Raises
    ------
    FitError
        The iteration diverged (non-finite or negative radius).
    """
    if gradient not in ("mean", "sum"):
        raise ValueError(f"gradient must be 'mean' or 'sum', got {gradient!r}")
    p = np.array(start, dtype=float)
    k = np.asarray(step, dtype=float) * (1.0 / xy.shape[1] if gradient == "mean" else 1.0)
    converged, ep = False, 0
    for ep in range(1, epochs + 1):  # noqa: B007 - ep is reported
        _, _, JTd = normal_equations(xy, *p)
        grad = 2.0 * JTd  # ∂e/∂(cx, cy, r) = 2 Jᵀd
        if np.linalg.norm(grad) * (k[0] / step[0]) < gtol:
            converged = True
            break
        p = p - grad * k
        if not np.all(np.isfinite(p)) or p[2] <= 0 or abs(p[2]) > 1e9:
            raise FitError(f"the paper's steepest descent diverged after {ep} epochs "
                           f"(gradient={gradient!r}, {xy.shape[1]} points)")
    return PaperResult(float(p[0]), float(p[1]), float(p[2]), ep, converged)


def kcr_covariance(true_points: np.ndarray, cx: float, cy: float, sigma: float) -> np.ndarray:
    """Kanatani–Cramér–Rao lower bound on the covariance of (cx, cy, r).

    For points observed with isotropic Gaussian noise of standard deviation ``sigma`` around true
    points on the circle, any unbiased estimator has covariance ≥ σ² (Σ w_i w_iᵀ)⁻¹ with
    w_i = (cos φ_i, sin φ_i, 1), φ_i the true points' angles about the true centre.
    """
    p = np.asarray(true_points, dtype=float)
    phi = np.arctan2(p[:, 1] - cy, p[:, 0] - cx)
    W = np.column_stack([np.cos(phi), np.sin(phi), np.ones_like(phi)])
    return sigma**2 * np.linalg.inv(W.T @ W)
