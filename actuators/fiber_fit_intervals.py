"""The fiber fit's intervals: the estimate's covariance from the Jacobian at the solution, and the
95 % band of a fitted curve (actuators/fiber_fit.py fits; docs/fiber_fit.md, Intervals)."""
from __future__ import annotations

import numpy as np

# a parameter whose component in a direction J does not resolve at all exceeds this has no finite
# variance (rounding leaves components of about eps sv[0]/sv[k] elsewhere)
NULL_LOAD_TOL = 1e-8
Z95 = 1.959964


def _normalised(J):
    """J with each nonzero column scaled to unit norm (padded with zero rows to at least p rows),
    the column norms, and the divisors used (1 for a zero column)."""
    n, p = J.shape
    norms = np.linalg.norm(J, axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    Jn = J / safe
    if n < p:   # zero rows leave J^T J as it is and give vt all p directions
        Jn = np.vstack([Jn, np.zeros((p - n, p))])
    return Jn, norms, safe


def _rank(sv, shape) -> int:
    """numpy's matrix_rank tolerance, sv[0] max(N, p) eps, on the column-normalised Jacobian."""
    return int(np.sum(sv > sv[0] * max(shape) * np.finfo(float).eps))


def _dof(n: int, rank: int) -> int:
    """The residuals' degrees of freedom, n - rank (at least 1), not n - p: a direction J does not
    resolve takes none of them (statsmodels' df_resid = nobs - rank), and n - p would inflate s^2
    and the sandwich's n/dof by (n - rank)/(n - p)."""
    return max(n - rank, 1)


def residual_dof(J) -> int:
    """The residuals' degrees of freedom at Jacobian J (_dof), as covariance() counts them."""
    Jn, _, _ = _normalised(J)
    return _dof(J.shape[0], _rank(np.linalg.svd(Jn, compute_uv=False), Jn.shape))


def covariance(r):
    """Covariance of the estimate from the Jacobian at the solution, and its SVD.

    Where J^T J is singular to working precision (a zero column, or a direction whose singular
    value is below numpy's matrix_rank tolerance, sv[0] max(N, p) eps), the data carry no
    information along that direction: a parameter with a component in it has no finite variance,
    so its diagonal entry is +inf and its covariances are NaN (undefined); the identifiability
    rules flag it, and the report gives it a reason instead of an interval. (J^T J)^-1 here is
    the rank-truncated Moore-Penrose inverse, with those parameters' entries masked: unmasked it
    would report the spread of the minimum-norm solution, which is 0 along the null directions,
    a certainty the data do not hold. The other (estimable) parameters keep the covariance
    computed on the range of J, which is the same for every generalised inverse.
    Directions that are small but resolved (below RANK_TOL, above rounding) keep their large,
    finite variance: that is what the data say, and the identifiability rules judge it.
    """
    n = r.jac.shape[0]
    Jn, norms, safe = _normalised(r.jac)
    u, sv, vt = np.linalg.svd(Jn, full_matrices=False)
    rank = _rank(sv, Jn.shape)
    dof = _dof(n, rank)
    s2 = float(np.sum(r.fun ** 2)) / dof
    # a column normalised to 1 gives sv[0] >= 1, so sv^2 of a resolved direction cannot underflow
    inv = (vt[:rank].T / sv[:rank] ** 2) @ vt[:rank]
    # sandwich (heteroscedasticity-consistent, dof-corrected) form: pressure-sensor noise makes the
    # force residual's variance grow with dF/dP; with equal variances it is s^2 (J^T J)^-1
    meat = (Jn[:n] * r.fun[:, None]).T @ (Jn[:n] * r.fun[:, None]) * n / dof
    cov = (inv @ meat @ inv) / np.outer(safe, safe)
    unseen = np.linalg.norm(vt[rank:], axis=0) > NULL_LOAD_TOL
    cov[unseen, :] = np.nan
    cov[:, unseen] = np.nan
    cov[unseen, unseen] = np.inf
    return cov, sv, vt, norms, s2


def curve_band(model, th, cov, which: str, P):
    """Value and 95 % half-width of Fmax(P) or eps_max(P) on a pressure grid (model: fiber_fit_model.Model)."""
    d = model.deg + 1
    off = 0 if which == "blocked" else d
    V = np.vander(P / model.p_ref, d, increasing=True)
    val = V @ th[off:off + d]
    c = cov[off:off + d, off:off + d]
    # a coefficient without a finite variance (see covariance) leaves the band unbounded wherever
    # it enters the curve; elsewhere the band comes from the estimable coefficients' block.
    # A row V[i] orthogonal to the null directions would still be estimable, but its variance
    # needs the unmasked range-space covariance and the null basis, which cov (masked) no longer
    # holds; such rows fall only at isolated pressures, and identifiability() flags a curve with
    # an unseen coefficient as a whole before it asks for the band, so the band stays unbounded there
    unseen = ~np.isfinite(np.diag(c))
    c = np.where(unseen[:, None] | unseen[None, :], 0.0, c)
    half = Z95 * np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", V, c, V), 0.0))
    half[np.any(V[:, unseen] != 0, axis=1)] = np.inf
    return val, half
