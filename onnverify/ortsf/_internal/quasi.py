"""Numerical analysis of loops that are not rational-times-one-delay (the Smith predictor).

A closed loop whose characteristic function is a retarded quasi-polynomial
``chi(s) = sum_k p_k(s) e^{-s d_k}`` (``p_0`` of the highest degree, ``d_0 = 0``) has
``Z = n/2 - Delta/pi`` roots in the closed right half plane, ``Delta`` the change of
``arg chi(jw)`` over ``w`` in ``(0, inf)`` (Stepan's formula). Here ``Delta`` is tracked on an
adaptively refined grid (every step changes the argument by less than 0.3 rad) up to a
frequency beyond which ``|p_0| > sum_{k>0} |p_k|`` so the argument can no longer wrap: a
numerical method, used for sweeps, not for certificates.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np


def _eval(terms: Sequence[tuple[np.ndarray, float]], w: np.ndarray) -> np.ndarray:
    s = 1j * w
    out = np.zeros(w.shape, dtype=complex)
    for p, d in terms:
        out = out + np.polyval(p, s) * np.exp(-s * d)
    return out


def rhp_count_numeric(terms: Sequence[tuple[np.ndarray, float]], *, w_scale: float = 1.0) -> int:
    """Closed right-half-plane roots of ``sum p_k(s) e^{-s d_k}`` (retarded; ``terms[0]`` principal).

    A root at ``s = 0`` counts as one (the loop is not asymptotically stable).
    """
    p0 = np.trim_zeros(np.asarray(terms[0][0], dtype=float), "f")
    n = p0.size - 1
    rest = [(np.asarray(p, dtype=float), d) for p, d in terms[1:]]
    grid = np.logspace(-6, 8, 1401) * w_scale
    dominant = np.abs(np.polyval(p0, 1j * grid)) > sum(np.abs(np.polyval(p, 1j * grid)) for p, _ in rest) * 1.01
    bad = np.flatnonzero(~dominant)
    w_end = grid[min(bad[-1] + 1, grid.size - 1)] * 2 if bad.size else grid[0]
    chi0 = abs(complex(_eval(terms, np.zeros(1))[0]))
    size0 = sum(abs(float(np.polyval(p, 0.0))) for p, _ in terms) + 1e-300
    if chi0 <= 1e-12 * size0:
        return 1  # a closed-loop root at s = 0 (e.g. a Smith predictor around an integrating plant)
    w = np.concatenate([[0.0], np.logspace(math.log10(grid[0]), math.log10(w_end), 2000)])
    vals = _eval(terms, w)
    for _ in range(12):
        steps = np.abs(np.angle(vals[1:] / vals[:-1]))
        too_big = np.flatnonzero(steps > 0.3)
        if too_big.size == 0:
            break
        mids = 0.5 * (w[too_big] + w[too_big + 1])
        w = np.sort(np.concatenate([w, mids]))
        vals = _eval(terms, w)
    delta = float(np.sum(np.angle(vals[1:] / vals[:-1])))
    # beyond w_end, chi = p0 (1 + r) with |r| < 1: arg(1 + r) cannot wrap and r -> 0
    p0_end = np.polyval(p0, 1j * w[-1])
    delta += _principal_tail(p0, w[-1]) - float(np.angle(vals[-1] / p0_end))
    z = n / 2 - delta / math.pi
    return max(int(round(z)), 0)


def _principal_tail(p0: np.ndarray, w: float) -> float:
    """The change of arg p0(jw) from w to infinity (exact from the roots of p0)."""
    roots = np.roots(p0) if p0.size > 1 else np.zeros(0)
    return float(np.sum(math.pi / 2 - np.angle(1j * w - roots)))


def gain_crossovers_numeric(response: Callable[[np.ndarray], np.ndarray], w_lo: float, w_hi: float) -> np.ndarray:
    """Roots of ``|L(jw)| = 1`` on a log grid refined by brentq (numerical; may miss tangencies)."""
    from scipy.optimize import brentq

    w = np.logspace(math.log10(w_lo), math.log10(w_hi), 4000)
    g = np.log(np.abs(response(w)))
    idx = np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:]))
    f = lambda x: float(np.log(np.abs(response(np.asarray([x])))[0]))  # noqa: E731
    return np.asarray([brentq(f, w[i], w[i + 1], xtol=1e-12 * w[i]) for i in idx])
