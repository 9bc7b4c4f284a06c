"""Polynomial algebra for loop analysis on the imaginary axis.

Coefficients are numpy arrays in *descending* powers (python-control's convention) at the
API boundary and ascending (``numpy.polynomial.polynomial``) inside. ``on_axis(p)`` gives the
complex coefficients, in powers of ``w``, of ``p(j w)``; products of such polynomials with
their conjugates give the real polynomials ``|N(jw)|^2``, ``Re(N'(jw) N(-jw))`` ... whose
positive real roots are the crossover and critical frequencies.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as P

__all__ = [
    "_trim_high",
    "abs2_on_axis",
    "padd",
    "pder",
    "pval",
    "ascending",
    "factor_phase",
    "factor_phase_limit",
    "on_axis",
    "positive_real_roots",
    "re_derivative_product",
    "trim",
]


def _trim_high(a: np.ndarray) -> np.ndarray:
    """Drop the highest-power zeros of an ascending array (cheaper than np.trim_zeros)."""
    nz = np.flatnonzero(a)
    return a[: nz[-1] + 1] if nz.size else a[:0]


def pval(x: np.ndarray | float | complex, asc: np.ndarray) -> np.ndarray:
    """Evaluate an ascending polynomial at ``x`` (vectorized; no Python-level Horner loop)."""
    x = np.asarray(x)
    if asc.size == 1:
        return np.full(x.shape, asc[0], dtype=np.result_type(x, asc))
    powers = x[..., None] ** np.arange(asc.size)
    return powers @ asc


def padd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sum of two ascending coefficient arrays (numpy.polynomial's polyadd without its overhead)."""
    if a.size < b.size:
        a, b = b, a
    out = a.copy()
    out[: b.size] += b
    return out


def pder(a: np.ndarray) -> np.ndarray:
    """Derivative of an ascending coefficient array."""
    return a[1:] * np.arange(1, a.size) if a.size > 1 else np.zeros(1, dtype=a.dtype)


def trim(coefficients: np.ndarray) -> np.ndarray:
    """Drop leading (highest-power) zeros of a descending coefficient array; keep at least one."""
    c = np.asarray(coefficients, dtype=float).ravel()
    nz = np.flatnonzero(c)
    return c[nz[0]:] if nz.size else np.zeros(1)


def ascending(descending: np.ndarray) -> np.ndarray:
    return np.asarray(descending, dtype=float)[::-1].copy()


def on_axis(asc: np.ndarray) -> np.ndarray:
    """Ascending complex coefficients (in w) of p(j w) for real ascending coefficients of p(s)."""
    k = np.arange(asc.size)
    return asc * (1j ** k)


def abs2_on_axis(asc: np.ndarray) -> np.ndarray:
    """Ascending real coefficients (in w) of |p(j w)|^2 = p(jw) p(-jw)."""
    c = on_axis(asc)
    return np.convolve(c, np.conj(c)).real


def re_derivative_product(asc: np.ndarray) -> np.ndarray:
    """Ascending real coefficients (in w) of Re(p'(j w) p(-j w)).

    ``d/dw arg p(jw) = Re(p'(jw) conj p(jw)) / |p(jw)|^2`` (because d/dw p(jw) = j p'(jw)).
    """
    c = on_axis(asc)
    d = on_axis(pder(asc)) if asc.size > 1 else np.zeros(1, dtype=complex)
    return np.convolve(d, np.conj(c)).real


def positive_real_roots(asc: np.ndarray, *, imag_tol: float = 1e-6) -> np.ndarray:
    """Positive real roots (sorted, unrefined) of a real ascending polynomial in w.

    Near-real roots are kept (|Im| <= imag_tol * max(1, |root|)) so that a double root split
    by rounding into a complex pair is not lost; callers refine and verify each candidate.
    """
    a = _trim_high(np.asarray(asc, dtype=float))
    if a.size <= 1:
        return np.zeros(0)
    a = a / np.max(np.abs(a))
    roots = P.polyroots(a)
    keep = (np.abs(roots.imag) <= imag_tol * np.maximum(1.0, np.abs(roots))) & (roots.real > 0)
    return np.unique(np.sort(roots.real[keep]))


def factor_phase(w: np.ndarray | float, roots: np.ndarray, lead_sign: float) -> np.ndarray:
    """Continuous phase of c * prod(jw - r): sum of arg(jw - r) plus arg(c) (0 or -pi).

    Each factor's argument is taken on a branch continuous in w > 0 unless r lies on the
    imaginary axis, so the sum is the unwrapped phase without any frequency grid. For a root in
    the right half plane, ``jw - r = -a + j(w - b)`` crosses the negative real axis at ``w = b``,
    where ``np.angle`` jumps by 2pi; there ``arg(jw - r) = pi - atan2(w - b, a)`` (in
    (pi/2, 3pi/2)) is used instead, with the same limit pi/2 as ``w -> inf``.
    """
    w = np.asarray(w, dtype=float)
    base = 0.0 if lead_sign > 0 else -np.pi
    if roots.size == 0:
        return np.full(w.shape, base)
    z = 1j * w[..., None] - roots
    ang = np.angle(z)
    rhp = roots.real > 0
    if np.any(rhp):
        cont = np.pi - np.arctan2(w[..., None] - roots.imag, roots.real)
        ang = np.where(rhp, cont, ang)
    return base + ang.sum(axis=-1)


def factor_phase_limit(n_roots: int, lead_sign: float) -> float:
    """lim_{w -> inf} of :func:`factor_phase`: each factor tends to +pi/2."""
    return (0.0 if lead_sign > 0 else -np.pi) + n_roots * np.pi / 2
