"""The axle comb of segments inferred apart, aligned through their overlaps.

A bogie-bounce channel carries ``r(x) + r(x - Lb)`` (``Lb`` the axle spacing, m): a profile
with ``r(x) = -r(x - Lb)`` gives it nothing, so the waves of wavelength ``2 Lb / (2 k + 1)``
(6, 2, 1.2 m for ``Lb`` = 3 m; see :func:`~railmc.inference.observability.comb_wavelengths`)
are held by the prior alone. Least squares on a segment of length ``L`` leaves at each of
those wavelengths an error of (minus) the truth's projection on it over the segment's window:
a sinusoid coherent over the whole segment, of amplitude ~ ``1 / sqrt(L)``, and each segment
has its own. Two segments see the same track where they overlap, so there the difference of
their estimates' comb content is the difference of their errors; the line's data then fix
each segment's comb error but for one component common to the whole chain, which the
comb's prior (mean 0) holds and which tends to 0 on a long line.

:func:`comb_corrections` estimates each segment's comb error from the differences in its
overlaps and returns it to subtract:

- the comb lines: ``2 Lb / (2 k + 1)`` not shorter than ``shortest`` (default
  :data:`COMB_SHORTEST`) and at least :data:`SCANS_PER_WAVE` scans long at their
  shortest control wave; the basis ``cos``, ``sin`` of ``2 pi x / wavelength`` in the line's
  own ``x``, so that every segment's coefficients refer to the same phases;
- for each pair of consecutive segments, both ok: the overlap from the later one's first
  usable scan (past its settling) to the earlier one's last scan, where both are finite. A
  pair whose finite overlap spans less than :data:`OVERLAP_WAVES` times the longest comb
  wavelength, or holds fewer than :data:`POINTS_PER_UNKNOWN` points per unknown of the fit,
  is not used: it breaks the chain into runs aligned apart. The difference (later minus
  earlier) is fitted by least squares on the comb basis, a control basis at
  :data:`CONTROL_FACTORS` times each comb wavelength, a constant and a slope: ``d_k`` the
  comb coefficients of the difference, and the control coefficients, which carry what a
  difference's projection holds where the truth's difference is zero (the segments'
  estimates agree there but for their noise);
- ``sigma_d**2`` (m**2, per coefficient) the mean square of every control coefficient,
  ``sigma_c**2 = max((mean d**2 - sigma_d**2) / 2, sigma_d**2)`` (a difference holds two
  segments' errors);
- per coefficient over each chain, the maximum a posteriori ``c``: the minimiser of
  ``sum_k |d_k - (c_k - c_{k-1})|**2 / sigma_d**2 + sum_k |c_k|**2 / sigma_c**2`` (a
  tridiagonal system). The prior term is what keeps a long chain from a random walk: chained
  to its first segment alone, a line of 200 m segments measured 3.06 times the D1 error of
  one inference of the whole record, with the prior 0.98 times.

It assumes that the channels are blind to the comb (:data:`COMB_BLIND_CHANNELS`, :func:`blind_to_comb`), as
bogie bounce is: a channel that sees the comb (a bogie's pitch, an axle box) leaves no error
there to align, and this would move the segments by their noise.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_banded

from ..quality.profile import uniform_spacing

__all__ = ["COMB_BLIND_CHANNELS", "blind_to_comb", "COMB_SHORTEST", "CONTROL_FACTORS", "OVERLAP_WAVES",
           "POINTS_PER_UNKNOWN", "SCANS_PER_WAVE",
           "CombAlignment", "comb_lines", "comb_basis", "comb_corrections"]

#: The channels that see each bogie's wheels only through their sum, at the bogie's centre: the bogies' bounce
#: and the body's bounce and pitch, which the bogies' bounce drives. A bogie's pitch and the axle boxes see the
#: comb.
COMB_BLIND_CHANNELS = ("bogie_acceleration", "trailing_bogie_acceleration", "body_acceleration",
                       "body_pitch_acceleration")


def blind_to_comb(channels) -> bool:
    """Whether every one of ``channels`` (dataset names of railmc's channels) is blind to the axle comb."""
    return all(c in COMB_BLIND_CHANNELS for c in channels)


#: The shortest comb wavelength aligned (m): 6, 2 and 1.2 m for an axle spacing of 3 m.
COMB_SHORTEST = 1.0
#: Control waves at these multiples of each comb wavelength: where two segments' truths agree, what their
#: difference's projection holds is their noise.
CONTROL_FACTORS = (0.85, 1.15)
#: An overlap is used when its finite part spans at least this many of the longest comb wavelength.
OVERLAP_WAVES = 2.0
#: ... and holds at least this many points per unknown of its fit.
POINTS_PER_UNKNOWN = 4
#: A comb line is aligned when its shortest control wave spans at least this many scans.
SCANS_PER_WAVE = 4.0


@dataclass(frozen=True)
class CombAlignment:
    """Each segment's comb error, to subtract: what :func:`comb_corrections` found.

    Attributes
    ----------
    wavelengths : (J,) array
        The comb lines (m).
    coefficients : (K, 2 J) array
        Segment by segment, the coefficients (m) of ``cos`` and ``sin`` of
        ``2 pi x / wavelength`` (in that order, wavelength by wavelength; ``x`` the line's);
        0 for a segment left as it is.
    sigma_difference, sigma_segment : float
        The estimated std (m, per coefficient) of a difference's comb coefficient where the
        truths agree (``sigma_d``) and of a segment's comb error (``sigma_c``); NaN when no
        overlap was used.
    overlaps : int
        Pairs of consecutive segments whose overlap was used.
    """

    wavelengths: np.ndarray
    coefficients: np.ndarray
    sigma_difference: float
    sigma_segment: float
    overlaps: int

    @property
    def method(self) -> str:
        """``"map"`` when an overlap was used (the segments moved), else ``"none"``."""
        return "map" if self.overlaps > 0 else "none"

    def correction(self, k: int, x) -> np.ndarray:
        """Segment ``k``'s comb error (m) at positions ``x`` (m, the line's), to subtract from its estimate."""
        x = np.asarray(x, dtype=float)
        if not self.wavelengths.size:
            return np.zeros(x.shape)
        return comb_basis(x.ravel(), self.wavelengths) @ self.coefficients[int(k)]


def comb_lines(axle_spacing: float, spacing: float, shortest: float = COMB_SHORTEST) -> np.ndarray:
    """The comb wavelengths (m) aligned: ``2 Lb / (2 k + 1)`` not shorter than ``shortest`` whose shortest control
    wave spans :data:`SCANS_PER_WAVE` scans ``spacing`` m apart, longest first."""
    # the bounce's notches of railmc.inference.observability.comb_wavelengths: its odd m
    n = int(math.ceil(2.0 * axle_spacing / shortest)) + 1
    odd = [2.0 * axle_spacing / m for m in range(1, n + 1, 2)]
    resolved = [w for w in odd if w >= shortest and min(CONTROL_FACTORS) * w >= SCANS_PER_WAVE * spacing]
    return np.array(resolved, dtype=float)  # longest first, as m rises


def comb_basis(x, wavelengths) -> np.ndarray:
    """``cos`` and ``sin`` of ``2 pi x / wavelength`` at positions ``x`` (m), (n, 2 J), wavelength by wavelength."""
    x = np.asarray(x, dtype=float)
    phase = 2.0 * np.pi * x[:, None] / np.asarray(wavelengths, dtype=float)[None, :]
    return np.stack([np.cos(phase), np.sin(phase)], axis=2).reshape(x.size, -1)


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            math.isfinite(float(value)) and float(value) > 0):
        raise ValueError(f"{name} must be a finite number of metres > 0, got {value!r}")
    return float(value)


def _scans(name: str, value, n: int) -> np.ndarray:
    a = np.asarray(value)
    if a.shape != (n,) or not (np.issubdtype(a.dtype, np.integer) or (
            np.issubdtype(a.dtype, np.floating) and np.all(np.isfinite(a)) and np.all(a == np.round(a)))):
        raise ValueError(f"{name} must be {n} whole scan indices (one per segment), got shape {a.shape} of {a.dtype}")
    return a.astype(np.int64)


def _checked(x, rows, first, last, usable_first, ok):
    x = np.asarray(x, dtype=float)
    spacing = uniform_spacing(x)
    if spacing is None:
        raise ValueError("x must be the line's scan positions (m): 1-D, finite, increasing and uniformly spaced")
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[0] < 1:
        raise ValueError(f"rows must be (segments, scans): each segment's profile (m) from its first scan, "
                         f"got shape {rows.shape}")
    k = rows.shape[0]
    first, last, usable_first = (_scans(name, v, k) for name, v in
                                 (("first", first), ("last", last), ("usable_first", usable_first)))
    if not (np.all(first >= 0) and np.all(last < x.size) and np.all(first <= last)):
        raise ValueError(f"first and last must be scans of the line (0 .. {x.size - 1}) with first <= last")
    if np.any(np.diff(first) <= 0):
        raise ValueError("first must increase: segments in their order along the line")
    if np.any(last - first + 1 > rows.shape[1]):
        raise ValueError(f"rows hold {rows.shape[1]} scans per segment, fewer than a segment's last - first + 1 "
                         f"({int((last - first).max()) + 1})")
    if np.any(usable_first < first):
        raise ValueError("usable_first must be at or after each segment's first scan")
    if ok is None:
        ok = np.ones(k, dtype=bool)
    ok = np.asarray(ok)
    if ok.shape != (k,) or ok.dtype != bool:
        raise ValueError(f"ok must be {k} booleans (one per segment), got shape {ok.shape} of {ok.dtype}")
    return x, spacing, rows, first, last, usable_first, ok


def comb_corrections(x, rows, first, last, usable_first, axle_spacing: float, *, ok=None,
                     shortest: float = COMB_SHORTEST) -> CombAlignment:
    """Each segment's comb error, from the differences of consecutive segments in their overlaps (see the module).

    Parameters
    ----------
    x : (N,) array
        The line's scan positions (m, uniform).
    rows : (K, M) array
        Each segment's inferred profile (m) from its first scan, NaN where not inferred and
        past its end (as a line store's ``segment_profile``).
    first, last, usable_first : (K,) int arrays
        Each segment's first and last scan in the line, and its first scan past its settling.
    axle_spacing : float
        The distance between a bogie's axles (m; ``VehicleParams.Lb``).
    ok : (K,) bool array, optional
        The segments inferred (default all); one that is not is left as it is and breaks the
        chain.
    shortest : float
        The shortest comb wavelength aligned (m).

    Returns
    -------
    CombAlignment
        ``correction(k, x[first[k]:last[k] + 1])`` is what to subtract from segment ``k``;
        every coefficient 0 when no overlap could be used.
    """
    x, spacing, rows, first, last, usable_first, ok = _checked(x, rows, first, last, usable_first, ok)
    axle_spacing = _positive("axle_spacing", axle_spacing)
    shortest = _positive("shortest", shortest)
    if shortest > 2.0 * axle_spacing:
        raise ValueError(f"shortest must be at most twice the axle spacing ({2.0 * axle_spacing:g} m), the comb's "
                         f"longest line, got {shortest!r}")
    n_seg = rows.shape[0]
    waves = comb_lines(axle_spacing, spacing, shortest)
    n_coef = 2 * waves.size
    none = CombAlignment(waves, np.zeros((n_seg, n_coef)), math.nan, math.nan, 0)
    if not waves.size:
        return none
    controls = np.array([f * w for w in waves for f in CONTROL_FACTORS])
    n_unknowns = n_coef + 2 * controls.size + 2
    differences, noise, links = [], [], []
    for k in range(1, n_seg):
        if not (ok[k] and ok[k - 1]):
            continue
        a, b = int(usable_first[k]), int(last[k - 1])
        if b < a:
            continue
        here = rows[k, a - first[k]:b - first[k] + 1]
        before = rows[k - 1, a - first[k - 1]:b - first[k - 1] + 1]
        finite = np.isfinite(here) & np.isfinite(before)
        xs = x[a:b + 1][finite]
        if xs.size < POINTS_PER_UNKNOWN * n_unknowns or xs[-1] - xs[0] < OVERLAP_WAVES * waves[0]:
            continue
        design = np.column_stack([comb_basis(xs, waves), comb_basis(xs, controls), np.ones(xs.size),
                                  xs - xs.mean()])
        fit, *_ = np.linalg.lstsq(design, here[finite] - before[finite], rcond=None)
        differences.append(fit[:n_coef])
        noise.append(fit[n_coef:n_coef + 2 * controls.size])
        links.append(k)
    if not links:
        return none
    d = np.array(differences)
    sd2 = float(np.mean(np.square(noise)))
    sc2 = max((float(np.mean(d ** 2)) - sd2) / 2.0, sd2)
    if not sc2 > 0:  # every difference exactly 0: nothing to move
        return CombAlignment(waves, np.zeros((n_seg, n_coef)), math.sqrt(sd2), math.sqrt(sc2), len(links))
    sd2 = max(sd2, 1e-12 * sc2)  # noise-free differences: the chain holds them (the prior sets the common part)
    coefficients = np.zeros((n_seg, n_coef))
    linked = dict(zip(links, d))
    start = 0
    for k in range(1, n_seg + 1):  # chains: runs of segments joined by the overlaps used
        if k < n_seg and k in linked:
            continue
        if k - start > 1:
            coefficients[start:k] = _chain_map([linked[j] for j in range(start + 1, k)], sd2 / sc2)
        start = k
    return CombAlignment(waves, coefficients, math.sqrt(sd2), math.sqrt(sc2), len(links))


def _chain_map(d, ratio: float) -> np.ndarray:
    """The coefficients ``c`` (n, P) of a chain of ``n = len(d) + 1`` segments minimising ``sum_k |d_k - (c_k -
    c_{k-1})|**2 + ratio sum_k |c_k|**2`` (the objective times ``sigma_d**2``; ``ratio = sigma_d**2 / sigma_c**2``)."""
    d = np.asarray(d, dtype=float)
    n = d.shape[0] + 1
    banded = np.zeros((3, n))
    banded[1] = ratio
    banded[1, :-1] += 1.0
    banded[1, 1:] += 1.0
    banded[0, 1:] = -1.0
    banded[2, :-1] = -1.0
    rhs = np.zeros((n, d.shape[1]))
    rhs[1:] += d
    rhs[:-1] -= d
    return solve_banded((1, 1), banded, rhs)
