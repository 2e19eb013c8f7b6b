"""Banded linear algebra of the kernels: Cholesky solves and mat-vecs of matrices stored by diagonals."""
from __future__ import annotations

import numpy as np

from .decorators import kernel

__all__ = ["band_cholesky_solve", "band_cholesky_solve_vector", "band_cholesky_solve_rows", "diagonal_matvec_add",
           "banded_inverse_band"]


@kernel
def band_cholesky_solve(ab, diag_inv, b):
    """Solve ``U^T U x = b`` in place for a banded Cholesky factor ``U``.

    ``ab`` is U in upper banded storage (``ab[bw + i - j, j] = U[i, j]``), ``diag_inv`` the
    reciprocals of its diagonal, ``b`` of shape ``(n, n_rhs)`` is overwritten by ``x``.
    """
    bw = ab.shape[0] - 1
    n = b.shape[0]
    nc = b.shape[1]
    for j in range(n):  # U^T y = b, column-oriented so that the recurrence is short
        d = diag_inv[j]
        for c in range(nc):
            b[j, c] *= d
        for i in range(j + 1, min(n, j + bw + 1)):
            u = ab[bw + j - i, i]
            for c in range(nc):
                b[i, c] -= u * b[j, c]
    for j in range(n - 1, -1, -1):  # U x = y
        d = diag_inv[j]
        for c in range(nc):
            b[j, c] *= d
        for i in range(max(0, j - bw), j):
            u = ab[bw + i - j, j]
            for c in range(nc):
                b[i, c] -= u * b[j, c]


@kernel
def band_cholesky_solve_vector(ab, diag_inv, x):
    """:func:`band_cholesky_solve` for one right-hand side ``x`` of shape (n,)."""
    bw = ab.shape[0] - 1
    n = x.shape[0]
    for j in range(n):
        xj = x[j] * diag_inv[j]
        x[j] = xj
        for k in range(1, min(n - j, bw + 1)):
            x[np.uintp(j + k)] -= ab[np.uintp(bw - k), np.uintp(j + k)] * xj
    for j in range(n - 1, -1, -1):
        xj = x[j] * diag_inv[j]
        x[j] = xj
        for k in range(1, min(j, bw) + 1):
            x[np.uintp(j - k)] -= ab[np.uintp(bw - k), np.uintp(j)] * xj


@kernel
def band_cholesky_solve_rows(ab, diag_inv, y, scratch):
    """Solve ``U^T U x = y[c]`` in place for every row ``c`` of ``y`` (shape (n_rhs, n)).

    One row is solved directly; several go through ``scratch`` (shape (n, n_rhs)), the
    layout :func:`band_cholesky_solve` solves with the right-hand sides innermost.
    """
    nc, n = y.shape
    if nc == 1:
        band_cholesky_solve_vector(ab, diag_inv, y[0])
        return
    for c in range(nc):
        for i in range(n):
            scratch[i, c] = y[c, i]
    band_cholesky_solve(ab, diag_inv, scratch)
    for c in range(nc):
        for i in range(n):
            y[c, i] = scratch[i, c]


@kernel
def diagonal_matvec_add(offsets, diagonals, x, y):
    """``y += A x`` for A stored by diagonals, ``A[i, i + k] = diagonals[d, i]``, ``k = offsets[d]``."""
    n = y.shape[0]
    for d in range(offsets.shape[0]):
        k = offsets[d]
        diag = diagonals[d]
        lo = max(0, -k)
        for i in range(min(n, n - k) - lo):
            # unsigned indices spare numba's negative-index check, so the loop vectorises
            ii = np.uintp(lo + i)
            y[ii] += diag[ii] * x[np.uintp(lo + k + i)]


@kernel
def banded_inverse_band(ab):
    """The band of ``(U^T U)^-1`` from the upper banded Cholesky factor ``U`` (Takahashi's recurrence).

    ``ab`` holds U in LAPACK's upper banded storage (``ab[bw + i - j, j] = U[i, j]``); the
    result holds the inverse's entries within the same band, in the same storage (its
    upper triangle). The inverse itself is dense; its band follows from U alone, in
    ``O(n bw^2)``, from ``U Z = U^-T`` row by row from the last.
    """
    bw = ab.shape[0] - 1
    n = ab.shape[1]
    # by rows, row i holding U[i, i + d] and Z[i, i + d] at d: the recurrence reads them in order
    ur = np.empty((n, bw + 1))
    zr = np.zeros((n, bw + 1))
    for i in range(n):
        for d in range(min(bw, n - 1 - i) + 1):
            ur[i, d] = ab[bw - d, i + d]
    for i in range(n - 1, -1, -1):
        uii = ur[i, 0]
        m = min(n - 1, i + bw) - i
        for dj in range(m, -1, -1):
            acc = 0.0
            for dk in range(1, dj + 1):  # k <= j: Z[k, j]
                acc += ur[i, dk] * zr[i + dk, dj - dk]
            for dk in range(dj + 1, m + 1):  # k > j: Z[j, k]
                acc += ur[i, dk] * zr[i + dj, dk - dj]
            if dj == 0:
                zr[i, 0] = (1.0 / uii - acc) / uii
            else:
                zr[i, dj] = -acc / uii
    zb = np.zeros_like(ab)
    for i in range(n):
        for d in range(min(bw, n - 1 - i) + 1):
            zb[bw - d, i + d] = zr[i, d]
    return zb
