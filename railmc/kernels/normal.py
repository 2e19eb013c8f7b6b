"""The banded approximation of a record's normal matrix, from unit responses tabled by phase.

An elevation's response depends, almost only, on where it lies between two sleepers (its
phase): ``G[t, k] ~ g(phase_k)[t - k]`` for lags ``0 <= t - k < L``. With a table of
kernels at ``n_phases`` phases, the kernel of each unknown is interpolated linearly (and
periodically) between the two nearest; these functions build ``G^T W^2 G`` within its band
and ``G^T W^2 r`` of that approximate G.
"""
from __future__ import annotations

import numpy as np

from .decorators import kernel

__all__ = ["phase_normal_band", "phase_rmatvec", "phase_matvec", "term_columns"]


@kernel
def _kernel_of(table, c, lo, w, out):
    """The interpolated kernel of one unknown for channel c: (1 - w) table[lo] + w table[lo + 1] (periodic)."""
    n_phases = table.shape[1]
    hi = lo + 1 if lo + 1 < n_phases else 0
    for j in range(table.shape[2]):
        out[j] = (1.0 - w) * table[c, lo, j] + w * table[c, hi, j]


@kernel
def phase_normal_band(table, phase_lo, phase_w, weights, n_data):
    """``sum_c w_c^2 G_c^T G_c`` within its band, upper banded storage (L, N).

    Parameters
    ----------
    table : (n_channels, n_phases, L) float64
        Kernels by phase.
    phase_lo, phase_w : (N,) int64, float64
        Each unknown's phase: the lower table entry and the weight of the next one.
    weights : (n_channels,) float64
    n_data : int
        Data rows, from the first unknown's scan: row ``t`` of column ``k`` exists for
        ``t < n_data``.
    """
    n_ch, _, L = table.shape
    n = phase_lo.shape[0]
    band = np.zeros((L, n))
    ring = np.zeros((L, L))  # kernels of unknowns k .. k + L - 1, row (k + m) % L
    for c in range(n_ch):
        w2 = weights[c] * weights[c]
        for k in range(n - 1, -1, -1):
            _kernel_of(table, c, phase_lo[k], phase_w[k], ring[k % L])
            gk = ring[k % L]
            last = min(L - 1, n_data - 1 - k)
            for m in range(0, min(L, n - k)):
                gl = ring[(k + m) % L]
                acc = 0.0
                for j in range(m, last + 1):
                    acc += gk[j] * gl[j - m]
                band[L - 1 - m, k + m] += w2 * acc
    return band


@kernel
def phase_rmatvec(table, phase_lo, phase_w, weights, r):
    """``sum_c w_c^2 G_c^T r_c`` of the approximate G, for data ``r`` (n_channels, n_data)."""
    n_ch, _, L = table.shape
    n = phase_lo.shape[0]
    n_data = r.shape[1]
    out = np.zeros(n)
    g = np.empty(L)
    for c in range(n_ch):
        w2 = weights[c] * weights[c]
        for k in range(n):
            _kernel_of(table, c, phase_lo[k], phase_w[k], g)
            acc = 0.0
            for j in range(min(L, n_data - k)):
                acc += g[j] * r[c, k + j]
            out[k] += w2 * acc
    return out


@kernel
def phase_matvec(table, phase_lo, phase_w, x, n_data):
    """``G_c x`` (n_channels, n_data) of the approximate G."""
    n_ch, _, L = table.shape
    n = phase_lo.shape[0]
    out = np.zeros((n_ch, n_data))
    g = np.empty(L)
    for c in range(n_ch):
        for k in range(n):
            _kernel_of(table, c, phase_lo[k], phase_w[k], g)
            xk = x[k]
            for j in range(min(L, n_data - k)):
                out[c, k + j] += g[j] * xk
    return out


@kernel
def term_columns(kernels, term, row, col, weight, n, length):
    """Columns of ``sum_q H_q P_q`` cut to ``length`` lags from each column's own row: (n_channels, n, length).

    ``P_q`` given by its entries (``term``, ``row``, ``col``, ``weight``); ``H_q`` Toeplitz with
    ``H_q[t, i] = kernels[q, c, t + 1 - i]``. Entry ``[c, k, l]`` is row ``k + l`` of column k.
    """
    n_terms, n_ch, lk = kernels.shape
    out = np.zeros((n_ch, n, length))
    for e in range(term.shape[0]):
        q, i, k, w = term[e], row[e], col[e], weight[e]
        for ell in range(length):
            lag = k + ell + 1 - i
            if lag < 0:
                continue
            if lag >= lk:
                break
            for c in range(n_ch):
                out[c, k, ell] += w * kernels[q, c, lag]
    return out
