"""The stationary model's preconditioner at a start of rows of weight 0 (a recording's open start)."""
import numpy as np
import scipy.linalg as sla

from railmc.inference.approximations import StationaryModel
from railmc.inference.least_squares import prior_precision
from railmc.params import LSParams

N_UNKNOWNS, N_DATA, LAGS, N_DARK = 500, 500, 160, 60
WEIGHT = 1.0  # the prior's weight


class CirculantOnly(StationaryModel):
    """The same model preconditioned by its circulant alone."""

    def _corrects_start(self) -> bool:
        return False


def model(cls=StationaryModel, dark=N_DARK):
    """A damped oscillation's kernel (an acceleration's: no net response to a level shift), its first rows dark."""
    lag = np.arange(LAGS)
    kernel = np.exp(-lag / 40.0) * np.cos(lag / 6.0)
    kernel -= kernel.mean()
    Q, _ = prior_precision(LSParams(), N_UNKNOWNS, 0.1, True, "open")
    row_weight = np.ones(N_DATA)
    row_weight[:dark] = 0.0
    m = cls(kernel[None], np.ones(1), N_UNKNOWNS, N_DATA, Q, dense_limit=0, row_weight=row_weight)
    m.set_weight(WEIGHT)
    return m, kernel, Q, row_weight


def dense_normal(kernel, Q, row_weight):
    """``G^T diag(w^2) G + lam Q`` from scipy's Toeplitz matrix and Q's band, not from the model's FFTs."""
    column = np.zeros(N_DATA)
    column[:LAGS] = kernel
    G = sla.toeplitz(column, np.zeros(N_UNKNOWNS)) * row_weight[:, None]
    u = Q.shape[0] - 1
    prior = sum(np.diag(Q[u - k, k:], k) + (np.diag(Q[u - k, k:], -k) if k else 0) for k in range(u + 1))
    return G.T @ G + WEIGHT * prior


def test_the_solve_at_a_dark_start_is_the_dense_one_in_a_few_iterations():
    m, kernel, Q, row_weight = model()
    rhs = np.random.default_rng(3).standard_normal((2, N_UNKNOWNS))
    x, info = m.solve(rhs, tolerance=1e-10, full_output=True)
    oracle = np.linalg.solve(dense_normal(kernel, Q, row_weight), rhs.T).T
    np.testing.assert_allclose(x, oracle, rtol=0, atol=1e-7 * np.abs(oracle).max())
    circulant = model(CirculantOnly)[0]
    _, alone = circulant.solve(rhs, tolerance=1e-10, full_output=True)
    assert not info.capped and not alone.capped
    assert info.iterations * 3 <= alone.iterations, (info.iterations, alone.iterations)


def test_the_preconditioner_is_symmetric_positive_definite_and_exact_on_the_start_block():
    m = model()[0]
    P = m._precondition(np.eye(N_UNKNOWNS))
    np.testing.assert_allclose(P, P.T, rtol=0, atol=1e-10 * np.abs(P).max())
    assert np.linalg.eigvalsh((P + P.T) / 2).min() > 0
    block = m._start_block[0]
    assert block >= N_DARK
    # a residual on the start block alone, mapped back by the normal matrix: the block's own rows return exactly
    N = m.normal(np.eye(N_UNKNOWNS))
    PN = P @ N
    np.testing.assert_allclose(PN[:block, :block] - np.eye(block), 0.0, atol=1e-8)
