"""The Numba kernels against numpy and scipy doing the same sums and solves."""
import math

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from railmc.kernels import (
    band_cholesky_solve,
    band_cholesky_solve_vector,
    diagonal_matvec_add,
    hermite_shape,
    spectral_sum,
    window_origin,
)


def spd_banded(n, bw, seed):
    """A random symmetric positive definite banded matrix, dense, and its upper banded Cholesky factor."""
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n))
    for k in range(1, bw + 1):
        d = rng.normal(size=n - k)
        A += np.diag(d, k) + np.diag(d, -k)
    A += np.diag(np.abs(A).sum(axis=1) + 1.0 + rng.uniform(size=n))
    ab = np.zeros((bw + 1, n))
    for k in range(bw + 1):
        ab[bw - k, k:] = np.diag(A, k)
    return A, sla.cholesky_banded(ab, lower=False)


@pytest.mark.parametrize("n_rhs", [1, 3])
def test_banded_cholesky_solves_against_numpy(n_rhs):
    A, chol = spd_banded(60, 5, seed=n_rhs)
    b = np.random.default_rng(9).normal(size=(60, n_rhs))
    x = b.copy()
    band_cholesky_solve(chol, 1.0 / chol[-1], x)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12, atol=1e-14)
    v = b[:, 0].copy()
    band_cholesky_solve_vector(chol, 1.0 / chol[-1], v)
    np.testing.assert_allclose(v, np.linalg.solve(A, b[:, 0]), rtol=1e-12, atol=1e-14)


def test_diagonal_matvec_against_scipy():
    rng = np.random.default_rng(3)
    A = sp.random(40, 40, density=0.0, random_state=1).tolil()
    for k in (-4, -1, 0, 2, 5):
        A.setdiag(rng.normal(size=40 - abs(k)), k)
    A = A.tocsr()
    offsets = np.array([-4, -1, 0, 2, 5])
    diags = np.zeros((5, 40))
    for d, k in enumerate(offsets):
        vals = A.diagonal(k)
        diags[d, max(0, -k):max(0, -k) + vals.size] = vals
    x, y = rng.normal(size=40), rng.normal(size=40)
    out = y.copy()
    diagonal_matvec_add(offsets, diags, x, out)
    np.testing.assert_allclose(out, y + A @ x, rtol=1e-13)


def test_hermite_shape_interpolates_a_cubic_exactly():
    # a cubic w(x) = 1 + 2x - x^2 + 0.5x^3 on [0, L] is reproduced from its end values and slopes
    L = 0.7
    w = lambda x: 1 + 2 * x - x**2 + 0.5 * x**3  # noqa: E731
    dw = lambda x: 2 - 2 * x + 1.5 * x**2  # noqa: E731
    N = np.empty(4)
    for xi in (0.0, 0.13, 0.35, 0.7):
        hermite_shape(xi, L, N)
        assert N @ [w(0), dw(0), w(L), dw(L)] == pytest.approx(w(xi), rel=1e-13)


def test_spectral_sum_against_a_direct_sum():
    rng = np.random.default_rng(2)
    omega = rng.uniform(0.1, 6.0, 3000)  # more lines than one block, more points than one chunk
    amp, phase = rng.uniform(0, 1e-3, 3000), rng.uniform(0, 2 * math.pi, 3000)
    step, n = 0.05, 2500
    out = np.zeros(n)
    spectral_sum(step, omega, amp, phase, out)
    x = step * np.arange(n)
    direct = (amp[None, :] * np.cos(omega[None, :] * x[:, None] + phase[None, :])).sum(axis=1)
    np.testing.assert_allclose(out, direct, rtol=0, atol=1e-12 * np.abs(amp).sum())


def test_window_origin_keeps_the_leading_wheel_clear_of_the_window_end():
    L, n_window, n_full, ahead = 0.5, 100, 1000, 20.0
    for x in np.linspace(0, 480, 97):
        o = window_origin(x, ahead, L, n_window, n_full)
        assert 0 <= o <= n_full - n_window
        if 0 < o < n_full - n_window:
            assert (o + n_window) * L - x >= ahead - 1e-9  # at least `ahead` of track in front
            assert (o + n_window - 1) * L - x < ahead  # and the window no further on than it must be


def test_banded_inverse_band_equals_the_dense_inverse_within_the_band():
    from railmc.kernels import banded_inverse_band

    A, chol = spd_banded(50, 4, seed=7)
    Z = banded_inverse_band(chol)
    inverse = np.linalg.inv(A)
    for k in range(5):
        np.testing.assert_allclose(Z[4 - k, k:], np.diag(inverse, k), rtol=1e-11, atol=1e-14)


def phase_problem(seed, n=40, n_data=55, L=9, n_phases=4, n_ch=2):
    rng = np.random.default_rng(seed)
    table = rng.normal(size=(n_ch, n_phases, L))
    lo = rng.integers(0, n_phases, size=n).astype(np.int64)
    w = rng.uniform(size=n)
    G = np.zeros((n_ch, n_data, n))  # the same approximate G, column by column with numpy
    for c in range(n_ch):
        for k in range(n):
            g = (1 - w[k]) * table[c, lo[k]] + w[k] * table[c, (lo[k] + 1) % n_phases]
            m = min(L, n_data - k)
            G[c, k:k + m, k] = g[:m]
    return table, lo, w, G


def test_phase_kernels_against_the_dense_matrix_they_stand_for():
    from railmc.kernels import phase_matvec, phase_normal_band, phase_rmatvec

    table, lo, w, G = phase_problem(1)
    n_ch, n_data, n = G.shape
    weights = np.array([0.7, 1.9])
    rng = np.random.default_rng(2)
    x, r = rng.normal(size=n), rng.normal(size=(n_ch, n_data))
    np.testing.assert_allclose(phase_matvec(table, lo, w, x, n_data), np.einsum("ctk,k->ct", G, x), rtol=1e-12,
                               atol=1e-12)
    expected = sum(weights[c] ** 2 * G[c].T @ r[c] for c in range(n_ch))
    np.testing.assert_allclose(phase_rmatvec(table, lo, w, weights, r), expected, rtol=1e-12, atol=1e-12)
    normal = sum(weights[c] ** 2 * G[c].T @ G[c] for c in range(n_ch))
    band = phase_normal_band(table, lo, w, weights, n_data)
    L = band.shape[0]
    for k in range(L):
        np.testing.assert_allclose(band[L - 1 - k, k:], np.diag(normal, k), rtol=1e-12, atol=1e-12)
    assert np.abs(np.triu(normal, L)).max() == 0.0  # nothing outside the band was dropped
