"""SDU decomposition of a real square matrix (paper eq. 11; Costa, Hsu, Imai, Kokotovic 2003). No ROS import.

For g whose leading principal minors Delta_1 .. Delta_n are all non-zero:

    g = S D U,  S symmetric positive definite, D = diag(+-1), U unit upper triangular.

Route: LDU factorisation without pivoting, g = L Lambda U0 (L unit lower, U0 unit upper, Lambda_i =
Delta_i / Delta_(i-1)); then S = L |Lambda| L^T, D = sign(Lambda), U = D L^-T D U0. Check:
S D U = L |Lambda| L^T D D L^-T D U0 = L |Lambda| D U0 = L Lambda U0 = g.
"""

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular


class SDUError(ValueError):
    """The matrix has no SDU decomposition (not square, not finite, or a vanishing leading minor)."""


@dataclass(frozen=True)
class SDU:
    s: np.ndarray
    d: np.ndarray        # the diagonal matrix D
    u: np.ndarray
    pivots: np.ndarray   # Lambda_i = Delta_i / Delta_(i-1)

    @property
    def d_diagonal(self):
        return np.diag(self.d).copy()


def ldu(g, rtol=1e-10):
    """g = L diag(pivots) U0 by Gaussian elimination without pivoting.

    A pivot whose magnitude is at most `rtol` times the largest entry of g is taken as a vanishing
    leading principal minor: the error names which one (Delta_1 is the top-left entry).
    """
    g = np.asarray(g, dtype=float)
    if g.ndim != 2 or g.shape[0] != g.shape[1]:
        raise SDUError(f'SDU decomposition needs a square matrix, got shape {g.shape}')
    if not np.all(np.isfinite(g)):
        bad = [tuple(int(i) for i in idx) for idx in np.argwhere(~np.isfinite(g))]
        raise SDUError(f'SDU decomposition needs finite entries; non-finite at (row, col) {bad}')
    n = g.shape[0]
    scale = float(np.max(np.abs(g))) if n else 0.0
    if scale == 0.0:
        raise SDUError('SDU decomposition: leading principal minor Delta_1 is zero (the matrix is zero)')
    work = g.copy()
    lower = np.eye(n)
    pivots = np.empty(n)
    for k in range(n):
        pivot = work[k, k]
        if abs(pivot) <= rtol * scale:
            raise SDUError(
                f'SDU decomposition: leading principal minor Delta_{k + 1} is zero or negligible '
                f'(pivot Delta_{k + 1}/Delta_{k} = {pivot:.3g}, largest entry {scale:.3g})')
        pivots[k] = pivot
        lower[k + 1:, k] = work[k + 1:, k] / pivot
        work[k + 1:, k:] -= np.outer(lower[k + 1:, k], work[k, k:])
    upper = np.triu(work) / pivots[:, None]
    return lower, pivots, upper


def sdu(g, rtol=1e-10):
    """The SDU decomposition of g; raises SDUError naming the failed leading minor."""
    lower, pivots, upper0 = ldu(g, rtol)
    d = np.diag(np.sign(pivots))
    s = lower @ np.diag(np.abs(pivots)) @ lower.T
    s = 0.5 * (s + s.T)  # exact symmetry despite rounding
    # L^-T U0 by back substitution (L^T is unit upper triangular): more accurate than forming inv(L).
    u = d @ solve_triangular(lower.T, d @ upper0, lower=False, unit_diagonal=True)
    return SDU(s=s, d=d, u=u, pivots=pivots)


def leading_minors(g):
    """Delta_1 .. Delta_n (determinants of the leading principal submatrices)."""
    g = np.asarray(g, dtype=float)
    return np.array([np.linalg.det(g[:k, :k]) for k in range(1, g.shape[0] + 1)])
