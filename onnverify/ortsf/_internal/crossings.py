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
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from onnverify.ortsf._internal.loop import NEGLIGIBLE_TAU, ScaledLoop

__all__ = ["PhaseCrossings", "delay_free_crossings", "delayed_crossings"]

MAX_LISTED = 256  # phase crossovers listed one by one; beyond this only the deciding ones


def brentq(f: Callable[[float], float], a: float, b: float, **options: Any) -> float:
    """``scipy.optimize.brentq``, imported on first use (importing scipy.optimize takes ~1 s)."""
    from scipy.optimize import brentq as scipy_brentq

    return float(scipy_brentq(f, a, b, **options))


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
    # |L| = 1 at a phase crossover: a root on the axis now, both margins 1 (also the rounded value
    # when a huge delay packs the crossovers closer than float spacing beside a gain crossover)
    up = [(1.0 / m, w) for w, m in cands if 0.0 < m <= 1.0]
    down = [1.0 / m for w, m in cands if m >= 1.0 and math.isfinite(m)]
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
    # L0 real on the whole axis: the crossovers fill intervals; the list holds the points that
    # decide the margins (exact either way) and is not complete
    complete = not core.exact.real_on_axis
    count = math.inf if not complete else float(len(out))
    return PhaseCrossings(tuple(w for w, _ in out), tuple(m for _, m in out), math.inf, complete, gm, freq, lower, count)


def mod_2pi(x: float, y: float = 1.0) -> float:
    """``(x y) mod 2pi`` in ``[0, 2pi)`` for floats ``x``, ``y`` (the product kept exact in ball
    arithmetic, so a phase lag ``w tau`` of 1e21 rad still reduces to full precision)."""
    import flint

    if x == 0.0 or y == 0.0:
        return 0.0
    if abs(x * y) < 1e3:
        return float((x * y) % TWO_PI)
    bits = 80 + max(0, int(math.log2(abs(x)) + math.log2(abs(y))))
    with flint.ctx.workprec(bits):
        v = flint.arb(x) * flint.arb(y)
        tp = 2 * flint.arb.pi()
        r = v - (v / tp).floor() * tp
        return float(r.mid()) % TWO_PI


TWO_PI = 2.0 * math.pi


def delayed_crossings(core: ScaledLoop, delay_s: float, tau: float, *, max_listed: int = MAX_LISTED) -> PhaseCrossings:
    """Phase crossovers of ``L0(jw) e^{-j w tau}`` on ``[0, w_max]`` and the gain margins (tau > 0).

    Phases are handled relative to the ends of each piece (``phi(w) - phi(a) = theta(w) -
    theta(a) - (w - a) tau`` with ``theta = arg L0``) and the level offsets from ``phi(a) mod 2pi``
    with the lag ``a tau`` reduced exactly, so a huge delay loses no crossover to rounding.
    """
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
                              free.complete, gm, freq, lower, free.count if not free.complete else float(len(finite)))

    theta0 = core.phase_at_zero()

    def theta(w: float) -> float:
        return theta0 if w == 0.0 else float(core.phase0(w))

    def phi_mod(w: float) -> float:
        """``(phi(w) - pi) mod 2pi``: 0 exactly on a level."""
        return (theta(w) - mod_2pi(w, tau) - math.pi) % TWO_PI

    def mag(w: float) -> float:
        if w == 0.0:
            v = core.dc_value()
            return math.inf if v is None else abs(v)
        return float(abs(complex(core.L0(w))))

    def solve_from(e: float, target: float, lo: float, hi: float) -> float:
        """The w in [lo, hi] with ``phi(w) - phi(e) = target`` (phi monotone there)."""
        te = theta(e)

        def g(w: float) -> float:
            return (theta(w) - te) - (w - e) * tau - target

        ga, gb = g(lo), g(hi)
        if ga == 0.0:
            return lo
        if gb == 0.0:
            return hi
        if ga * gb > 0:  # the level sits at an end to rounding
            return lo if abs(ga) < abs(gb) else hi
        # brentq stops at xtol + rtol |x|: an absolute xtol scaled by hi would end a bracket that
        # spans decades (a tail searched up to ~1/tau) long before the root. Such a bracket is
        # first narrowed in log w, then the root polished in w.
        if hi > 1e4 * lo:
            base = lo if lo > 0 else hi * 1e-300
            ul, uh = math.log(base), math.log(hi)
            if g(math.exp(ul)) * g(math.exp(uh)) < 0:
                u = brentq(lambda u: g(math.exp(u)), ul, uh, xtol=1e-12, rtol=8.9e-16, maxiter=500)
                x = math.exp(u)
                a_, b_ = max(lo, x * (1 - 1e-9)), min(hi, x * (1 + 1e-9))
                if g(a_) * g(b_) < 0:
                    return float(brentq(g, a_, b_, xtol=max(4e-16 * a_, 1e-300), rtol=8.9e-16, maxiter=500))
                return x
        return float(brentq(g, lo, hi, xtol=max(4e-16 * lo, 1e-300), rtol=8.9e-16, maxiter=500))

    bps = np.concatenate([
        core.phase_critical_points(delay_s),
        core.magnitude_critical_points(),
        core.gain_crossover_frequencies,
        core.axis_zero_frequencies,
    ])
    bps = np.unique(bps[np.isfinite(bps) & (bps > 0)])
    pts = [0.0, *bps.tolist()]

    # per piece [a, b]: the level offsets of its first and last crossover and their number
    pieces = []
    for a, b in zip(pts[:-1], pts[1:]):
        drop = (theta(a) - theta(b)) + (b - a) * tau  # phi(a) - phi(b)
        ra, rb = phi_mod(a), phi_mod(b)
        if drop > 0:  # decreasing: levels in [phi(b), phi(a))
            first = ra if ra > 0 else TWO_PI  # phi(a) - level_first
            last = (-rb) % TWO_PI  # level_last - phi(b) in [0, 2pi)
            n = math.floor((drop - first) / TWO_PI) + 1 if drop >= first else 0
            targets = (-first, last)  # phi(w) - phi(a), phi(w) - phi(b)
        else:  # increasing: levels in (phi(a), phi(b)]
            rise = -drop
            first = (-ra) % TWO_PI or TWO_PI  # level_first - phi(a)
            last = rb  # phi(b) - level_last
            n = math.floor((rise - first) / TWO_PI) + 1 if rise >= first else 0
            targets = (first, -last)
        mid = 0.5 * (a + b) if a > 0 else b * 0.5
        pieces.append((a, b, n, targets, drop > 0, mag(mid) < 1.0, mag(b) > mag(a)))

    # the tail (W, inf): phi decreases to -inf (tau > 0 beyond the last root of phi')
    W = pts[-1]
    rW = phi_mod(W)
    first_tail = rW if rW > 0 else TWO_PI
    span = (first_tail + TWO_PI) / tau
    hi = W + span
    for _ in range(2100):
        if (theta(hi) - theta(W)) - (hi - W) * tau < -first_tail:
            break
        span *= 2.0
        hi = W + span
    w_tail = solve_from(W, -first_tail, W, hi)
    tail_mag = mag(w_tail)
    tail_increasing = core.biproper and h > mag(W)
    if core.biproper and abs(h - mag(W)) <= 1e-15 * h:
        tail_increasing = mag(2.0 * w_tail) > tail_mag

    cands: list[tuple[float, float]] = []
    l00 = core.dc_value()
    at_zero = l00 is not None and l00 < 0
    if at_zero:
        cands.append((0.0, -l00))
    for a, b, n, (ta, tb), _, below, increasing in pieces:
        if n == 0:
            continue
        # |L0| < 1: the largest |L| decides (upward); |L0| > 1: the smallest (downward)
        pick = solve_from(b, tb, a, b) if below == increasing else solve_from(a, ta, a, b)
        cands.append((pick, mag(pick)))
    # tail: decreasing |L0| -> the first tail crossover has the largest |L| (w_max = w_tail);
    # increasing towards h -> every tail |L| < h: the infimum 1/h (at w -> inf). Either way the
    # first tail crossover is also the smallest |L| of an increasing tail (downward margin).
    cands.append((w_tail, tail_mag))
    if core.biproper and h > 0:
        cands.append((math.inf, h))
    limit = w_tail
    gm, freq, lower = _margins(cands)

    total = sum(p[2] for p in pieces) + 1 + (1 if at_zero else 0)
    if total <= max_listed:
        listed: list[float] = [0.0] if at_zero else []
        for a, b, n, (ta, _), dec, *_ in pieces:
            step = -TWO_PI if dec else TWO_PI
            listed.extend(solve_from(a, ta + j * step, a, b) for j in range(n))
        listed.append(w_tail)
        complete = True
    else:
        listed = sorted({w for w, _ in cands if math.isfinite(w)})
        complete = False
    listed = sorted(set(listed))
    mags = [mag(w) for w in listed]
    return PhaseCrossings(tuple(listed), tuple(mags), float(limit), complete, gm, freq, lower, float(total))
