"""Phase crossovers (``L(jw)`` real negative) and the gain margins they give, complete by construction.

Delay-free loop: ``L0(jw)`` is real exactly at the roots of the odd polynomial
``P(w) = Im(N(jw) conj D(jw))`` (certified roots, :mod:`._internal.exact`), at ``w = 0`` and in
the limit ``w -> inf``; it is a phase crossover where ``Re(N conj D) < 0`` there (``L0(0) < 0``,
``L0(j inf) = n_lead/d_lead < 0``).

Delayed loop, ``phi(w) = arg L0(jw) - w tau``: between consecutive breakpoints (the certified
roots of the polynomial ``phi'(w) |N|^2 |D|^2``, the critical points of ``|L0|``, the gain
crossovers and the zeros of ``N`` on the axis) both ``phi`` and ``|L0|`` are monotone and
``|L0| - 1`` has one sign. So on each piece the number of crossings of the levels
``(2m+1) pi`` is read off the phase at its ends (none is skipped), and the one crossover of
the piece that can decide a gain margin is known in advance: the one at the end where ``|L0|``
is largest (``|L0| < 1``, upward margin) or smallest (``|L0| > 1``, downward margin). Beyond the
last breakpoint ``W`` (the tail) ``|L0|`` is monotone; if it decreases, the first tail crossover
``w_max`` bounds every later one (``|L| <= |L(j w_max)|``), and if it increases towards
``|L(j inf)| = h`` every tail crossover has ``|L| < h``, covered by the candidate ``1/h``. So the
margins cost a fixed number of root brackets per piece, whatever the delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from onnverify.ortsf._internal.loop import NEGLIGIBLE_TAU, ScaledLoop

__all__ = ["PhaseCrossings", "delay_free_crossings", "delayed_crossings"]

MAX_LISTED = 256  # phase crossovers listed one by one; beyond this only the deciding ones


@dataclass(frozen=True)
class PhaseCrossings:
    """Phase crossovers (scaled frequencies) and the gain margins they decide."""

    frequencies: tuple[float, ...]  # ascending; 0.0 first when L0(0) < 0; inf (delay-free only)
    magnitudes: tuple[float, ...]  # |L| at each
    limit: float  # w_max (scaled): every crossover on [0, w_max] is listed when complete
    complete: bool
    gain_margin: float  # upward, inf if none
    gain_margin_frequency: float | None  # scaled; inf for the neutral tail / the limit w -> inf
    lower_gain_margin: float  # downward, 0 if none
    count: float  # number of phase crossovers on [0, limit] (may exceed the listed ones)


def _margins(cands: list[tuple[float, float]]) -> tuple[float, float | None, float]:
    up = [(1.0 / m, w) for w, m in cands if 0.0 < m < 1.0]
    down = [1.0 / m for w, m in cands if m > 1.0 and math.isfinite(m)]
    gm, freq = min(up, default=(math.inf, None))
    return float(gm), freq, float(max(down, default=0.0))


def delay_free_crossings(core: ScaledLoop) -> PhaseCrossings:
    """Every phase crossover of ``L0`` (tau = 0), from the roots of ``Im(N conj D)``."""
    out: list[tuple[float, float]] = []
    l00 = core.dc_value()
    if l00 is not None and l00 < 0:
        out.append((0.0, -l00))
    for r, sign in core.exact.real_axis_points():
        if sign < 0:
            w = r.w / core.w0
            out.append((w, float(abs(complex(core.L0(w))))))
    if core.biproper and core.high_frequency_value < 0:
        out.append((math.inf, core.high_frequency_gain))
    out.sort()
    gm, freq, lower = _margins(out)
    return PhaseCrossings(tuple(w for w, _ in out), tuple(m for _, m in out), math.inf, True, gm, freq, lower, float(len(out)))


def _levels(pa: float, pb: float) -> tuple[int, int]:
    """Indices ``m`` of the levels ``(2m+1) pi`` met on a piece going from ``pa`` to ``pb``:
    excluding ``pa`` (it belongs to the previous piece), including ``pb``; ``(m_first, m_last)``
    in the order met (empty when m_first - m_last has the wrong sign)."""
    if pb < pa:  # decreasing: levels in [pb, pa)
        m_first = math.ceil((pa / math.pi - 1.0) / 2.0) - 1  # largest m with (2m+1)pi < pa
        m_last = math.ceil((pb / math.pi - 1.0) / 2.0)  # smallest m with (2m+1)pi >= pb
        return m_first, m_last
    m_first = math.floor((pa / math.pi - 1.0) / 2.0) + 1  # smallest m with (2m+1)pi > pa
    m_last = math.floor((pb / math.pi - 1.0) / 2.0)  # largest m with (2m+1)pi <= pb
    return m_first, m_last


def delayed_crossings(core: ScaledLoop, delay_s: float, tau: float, *, max_listed: int = MAX_LISTED) -> PhaseCrossings:
    """Phase crossovers of ``L0(jw) e^{-j w tau}`` on ``[0, w_max]`` and the gain margins (tau > 0)."""
    h = core.high_frequency_gain
    if tau < NEGLIGIBLE_TAU:
        # e^{-j w tau} = 1 wherever N, D are representable: the finite crossovers are those of the
        # delay-free loop, and the tail near pi/tau circles at radius h (biproper), giving 1/h.
        free = delay_free_crossings(core)
        cands = [(w, m) for w, m in zip(free.frequencies, free.magnitudes) if math.isfinite(w)]
        if core.biproper and h > 0:
            cands.append((math.inf, h))
        gm, freq, lower = _margins(cands)
        finite = [w for w, _ in cands if math.isfinite(w)]
        return PhaseCrossings(tuple(finite), tuple(m for w, m in cands if math.isfinite(w)), max(finite, default=0.0),
                              True, gm, freq, lower, float(len(finite)))

    def phi(w: float) -> float:
        return core.phase_at_zero() if w == 0.0 else float(core.phase(w, tau))

    def mag(w: float) -> float:
        if w == 0.0:
            v = core.dc_value()
            return math.inf if v is None else abs(v)
        return float(abs(complex(core.L0(w))))

    def solve(a: float, b: float, m: int) -> float:
        level = (2 * m + 1) * math.pi
        fa, fb = phi(a) - level, phi(b) - level
        if fb == 0.0:
            return b
        if fa == 0.0:
            return a
        if fa * fb > 0:  # the level sits at an end to rounding
            return a if abs(fa) < abs(fb) else b
        return float(brentq(lambda w: phi(w) - level, a, b, xtol=4e-16 * max(b, 1e-300), rtol=8.9e-16, maxiter=300))

    bps = np.concatenate([
        core.phase_critical_points(delay_s),
        core.magnitude_critical_points(),
        core.gain_crossover_frequencies,
        core.axis_zero_frequencies,
    ])
    bps = np.unique(bps[np.isfinite(bps) & (bps > 0)])
    pts = [0.0, *bps.tolist()]

    # (a, b, m_first, m_last, step, |L0| < 1 on the piece, |L0| increasing on the piece)
    pieces = []
    for a, b in zip(pts[:-1], pts[1:]):
        pa, pb = phi(a), phi(b)
        m1, m2 = _levels(pa, pb)
        step = -1 if pb < pa else 1
        n = (m1 - m2 + 1) if step < 0 else (m2 - m1 + 1)
        mid = 0.5 * (a + b) if a > 0 else b * 0.5
        pieces.append((a, b, m1, m2, step, max(n, 0), mag(mid) < 1.0, mag(b) > mag(a)))

    # the tail (W, inf): phi decreases to -inf (tau > 0 beyond the last root of phi')
    W = pts[-1]
    pW = phi(W)
    m_tail = math.ceil((pW / math.pi - 1.0) / 2.0) - 1  # the first level below phi(W)
    level = (2 * m_tail + 1) * math.pi
    b = 2.0 * W if W > 0 else 1.0
    for _ in range(2100):
        if phi(b) < level:
            break
        b *= 2.0
    w_tail = solve(W, b, m_tail)
    tail_mag = mag(w_tail)
    tail_below = tail_mag < 1.0
    w_probe = 2.0 * w_tail
    tail_increasing = h > mag(W) if core.biproper else False
    if core.biproper and abs(h - mag(W)) <= 1e-15 * h:
        tail_increasing = mag(w_probe) > tail_mag

    cands: list[tuple[float, float]] = []
    l00 = core.dc_value()
    if l00 is not None and l00 < 0:
        cands.append((0.0, -l00))
    for a, b_, m1, m2, step, n, below, increasing in pieces:
        if n == 0:
            continue
        first, last = solve(a, b_, m1), solve(a, b_, m2)
        # |L0| < 1: the largest |L| decides (upward); |L0| > 1: the smallest (downward)
        pick = last if (below == increasing) else first
        cands.append((pick, mag(pick)))
    # tail: decreasing |L0| -> the first tail crossover has the largest |L| (w_max = w_tail);
    # increasing towards h -> every tail |L| < h: the infimum 1/h (at w -> inf)
    if not tail_increasing:
        cands.append((w_tail, tail_mag))
        limit = w_tail
        if core.biproper and h > 0:
            cands.append((math.inf, h))  # the supremum of 1/|L| along a tail decreasing to h
    else:
        cands.append((w_tail, tail_mag))  # the smallest |L| of the tail (downward margin)
        cands.append((math.inf, h))
        limit = w_tail
    gm, freq, lower = _margins(cands)

    total = sum(p[5] for p in pieces) + 1 + (1 if l00 is not None and l00 < 0 else 0)
    if total <= max_listed:
        listed: list[float] = [0.0] if l00 is not None and l00 < 0 else []
        for a, b_, m1, m2, step, n, *_ in pieces:
            listed.extend(solve(a, b_, m) for m in range(m1, m2 + step, step))
        listed.append(w_tail)
        complete = True
    else:
        listed = sorted({w for w, _ in cands if math.isfinite(w)})
        complete = False
    listed = sorted(set(listed))
    mags = [mag(w) for w in listed]
    return PhaseCrossings(tuple(listed), tuple(mags), float(limit), complete, gm, freq, lower, float(total))
