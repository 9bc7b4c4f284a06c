"""An independent reference for the ORTSF loop analysis (issue 12, item 5).

Nothing here imports :mod:`onnverify`: every quantity is computed from the descending
coefficients ``num``/``den`` of the rational open loop ``L0 = N/D`` by plain formulas, with
methods that differ from the library's on purpose:

- **RHP root count** of ``chi(s) = D(s) + N(s) e^{-s tau}`` by the argument principle on the
  boundary of the right half disc ``{Re s >= 0, |s| <= R}`` (:func:`rhp_count_contour`).
  ``R`` is a dominance radius: for ``|s| >= R`` (closed RHP, where ``|e^{-s tau}| <= 1``)
  ``|D(s)| > |N(s)|``, so no root lies outside.  The winding number is summed over segments
  each *verified* to turn by less than pi/2: with ``M`` a bound on ``|chi'|`` over the segment
  (coefficient magnitudes, ``|e^{-s tau}| <= 1``) and ``m`` its midpoint,
  ``M |s - m| < |chi(m)|`` keeps ``chi`` in a disc that excludes 0.  Segments are bisected
  until every one passes; a contour that passes too close to a root raises :class:`Degenerate`.
  Conjugate symmetry halves the work: only the upper quarter of the contour is walked.
- **Second count** by high-order Pade poles (:func:`rhp_count_pade`): the delay is a cascade of
  ``m`` [5/5] Pade sections of ``tau/m`` each, ``|s| tau/m <= 1`` on the whole region where
  roots can lie (a well-conditioned state space of up to 200 states), in series with a state-space realization of ``L0``, unity negative feedback, and
  the eigenvalues of the closed-loop matrix (LAPACK balances it).
- **Gain crossovers**: dense log grid of ``log|L0(jw)|`` between proven bounds, bracketing,
  ``brentq``; local extrema near 0 are refined so a pair of close crossovers is not missed.
- **Phase crossovers of the delay-free loop**: sign changes of ``Im L0(jw)/|L0(jw)|`` with
  ``Re L0 < 0`` on a fine log grid, plus ``w = 0`` (``L0(0)`` finite and negative) and the
  limit ``w -> inf`` (biproper loop with ``n0/d0 < 0``).
- **Gain margins**: ``1/|L0|`` at those phase crossovers (upward: the smallest above 1;
  downward: the largest below 1); of the delayed loop by the same bracketing of
  ``sin(arg L0(jw) - w tau)`` up to a dominance bound (:func:`gain_margins_delayed`).
- **Delay margin**: the smallest ``tau > 0`` at which ``e^{-j w tau} L0(jw) = -1`` at a gain
  crossover ``w``: ``min_i ((angle L0(j w_i) + pi) mod 2 pi) / w_i`` (0 for a biproper loop
  with ``|L(j inf)| >= 1``).
- **Stability chart over delay**: the crossing delays ``(phi_i + 2 pi k)/w_i`` and the contour
  count inside every interval between them (:func:`reference_chart`).

The module also holds the random loop classes shared by the property test and the soak
(:func:`build_loop`), drawn through a small ``source`` interface so that hypothesis and a
seeded numpy generator produce the same distribution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Callable, Sequence

import numpy as np
from scipy import linalg, optimize, signal
from threadpoolctl import ThreadpoolController

__all__ = [
    "Degenerate",
    "Loop",
    "RefChart",
    "build_loop",
    "delay_margin",
    "gain_crossovers",
    "gain_margins",
    "gain_margins_delayed",
    "phase_crossovers_delay_free",
    "reference_chart",
    "rhp_count",
    "rhp_count_contour",
    "rhp_count_pade",
]


class Degenerate(ArithmeticError):
    """The input is numerically degenerate for the reference (a root on or near the contour,
    a tangential crossover, ...): a test should skip it, not compare."""


def _trim(p: Any) -> np.ndarray:
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(p != 0)
    return p[nz[0]:] if nz.size else np.zeros(1)


def _pad(p: np.ndarray, n: int) -> np.ndarray:
    """Descending coefficients padded with leading zeros to length ``n``."""
    return np.concatenate([np.zeros(n - p.size), p])


# --------------------------------------------------------------------------------------------
# dominance radii (proven bounds from coefficient magnitudes)
# --------------------------------------------------------------------------------------------
def _bisect_radius(f: Callable[[float], float], increasing_ok: bool) -> float:
    """Smallest/largest ``r`` where the monotone ``f(r) < 0`` holds (log bisection)."""
    lo, hi = -60.0, 60.0  # log2 r; 64 halvings reach a relative width of 1e-17
    if increasing_ok:  # f decreasing in r: want the smallest r with f(r) < 0
        if f(2.0**hi) >= 0:
            return math.inf
        for _ in range(64):
            mid = 0.5 * (lo + hi)
            if f(2.0**mid) < 0:
                hi = mid
            else:
                lo = mid
        return 2.0**hi * (1 + 1e-9)
    # f increasing in r: want the largest r with f(r) < 0
    if f(2.0**lo) >= 0:
        return 0.0
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        if f(2.0**mid) < 0:
            lo = mid
        else:
            hi = mid
    return 2.0**lo * (1 - 1e-9)


def high_dominance_radius(big: np.ndarray, small: np.ndarray) -> float:
    """``R`` with ``|big(s)| > |small(s)|`` for every complex ``|s| >= R`` (``inf`` if the leading
    term of ``big`` does not dominate at infinity)."""
    big, small = _trim(big), _trim(small)
    n = max(big.size, small.size)
    b, a = _pad(big, n), _pad(np.abs(small), n)
    lead = abs(b[0]) - a[0]
    if lead <= 0:
        return math.inf
    rest = [float(x) for x in np.abs(b[1:]) + a[1:]]  # of r^{n-2}, ..., r^0 (relative to r^{n-1})

    def f(r: float) -> float:  # sum rest_k r^{-k} - lead, decreasing in r
        x, acc = 1.0 / r, 0.0
        for c in reversed(rest):  # Horner in 1/r
            acc = (acc + c) * x
        return acc - lead

    return _bisect_radius(f, increasing_ok=True) if n > 1 else 0.0


def low_dominance_radius(p: np.ndarray, q: np.ndarray) -> float:
    """``r`` with ``|p(s)| != |q(s)|`` for every ``0 < |s| < r`` (one lowest-order term
    dominates there): the gain crossovers of ``p/q`` all have ``w >= r``."""
    p, q = _trim(p), _trim(q)
    n = max(p.size, q.size)
    pa, qa = _pad(p, n)[::-1], _pad(q, n)[::-1]  # ascending
    lp = int(np.flatnonzero(pa)[0])
    lq = int(np.flatnonzero(qa)[0])
    low = min(lp, lq)
    if lp == lq:
        lead = abs(abs(pa[low]) - abs(qa[low]))
        if lead == 0:
            return 0.0
    else:
        lead = abs(pa[low]) if lp < lq else abs(qa[low])
    rest = np.abs(pa) + np.abs(qa)
    rest[low] = 0.0
    rest_l = [float(x) for x in rest[low + 1:]]

    def f(r: float) -> float:  # sum rest_k r^k - lead, increasing
        acc = 0.0
        for c in reversed(rest_l):
            acc = (acc + c) * r
        return acc - lead

    return _bisect_radius(f, increasing_ok=False) if rest_l else math.inf


# --------------------------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Loop:
    """``L0 = N/D`` by descending coefficients; ``parts`` keeps the factored (plant, controller)
    form used to build a library design (replayable)."""

    num: np.ndarray
    den: np.ndarray
    parts: tuple[tuple[list[float], list[float]], ...] = field(default=())
    kind: str = ""

    @staticmethod
    def from_coefficients(num: Sequence[float], den: Sequence[float], kind: str = "") -> "Loop":
        n, d = _trim(num), _trim(den)
        return Loop(n, d, ((n.tolist(), d.tolist()),), kind)

    @property
    def n(self) -> int:
        return self.den.size - 1

    @property
    def biproper(self) -> bool:
        return self.num.size == self.den.size

    @property
    def hf_gain(self) -> float:
        """``L0(j inf)`` (signed; 0 when strictly proper)."""
        return float(self.num[0] / self.den[0]) if self.biproper else 0.0

    def L0(self, w: Any) -> np.ndarray:
        s = 1j * np.asarray(w, dtype=float)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def chi(self, s: Any, tau: float) -> np.ndarray:
        s = np.asarray(s, dtype=complex)
        return np.polyval(self.den, s) + np.polyval(self.num, s) * np.exp(-s * tau)

    def replay(self) -> str:
        """A replayable literal of the loop (parts as ``(num, den)`` lists)."""
        return repr([(list(map(float, a)), list(map(float, b))) for a, b in self.parts])

    @property
    def neutral_unbounded(self) -> bool:
        """Biproper with ``|L(j inf)| >= 1``: infinitely many RHP roots for every ``tau > 0``."""
        return self.biproper and abs(self.hf_gain) >= 1.0

    def root_radius(self, tau: float) -> float:
        """All roots of ``chi`` with ``Re s >= 0`` satisfy ``|s| < R``."""
        return self._radius_zero if tau == 0.0 else self._radius_delayed

    @cached_property
    def _radius_zero(self) -> float:
        return high_dominance_radius(_trim(np.polyadd(self.den, self.num)), np.zeros(1))

    @cached_property
    def _radius_delayed(self) -> float:
        return high_dominance_radius(self.den, self.num)

    def frequency_span(self) -> tuple[float, float]:
        """``(w_lo, w_hi)`` enclosing every finite nonzero pole and zero magnitude."""
        his, los = [], []
        for p in (self.num, self.den):
            nz = np.flatnonzero(p)
            p = p[: nz[-1] + 1]  # drop the roots at 0
            if p.size > 1:
                his.append(high_dominance_radius(p, np.zeros(1)))
                # 1/|root| of p are the roots of the reversed polynomial
                los.append(1.0 / high_dominance_radius(p[::-1], np.zeros(1)))
        hi = max(his, default=1.0)
        lo = min(los, default=hi)
        return max(min(lo, hi), 1e-300), max(hi, 1e-300)


# --------------------------------------------------------------------------------------------
# RHP root count, method 1: the argument principle on a verified contour
# --------------------------------------------------------------------------------------------
def _abs_poly(p: np.ndarray) -> np.ndarray:
    return np.abs(p)


def _deriv(p: np.ndarray) -> np.ndarray:
    return np.polyder(p) if p.size > 1 else np.zeros(1)


def _winding(f: Callable[[np.ndarray], np.ndarray], point: Callable[[np.ndarray], np.ndarray],
             bound: Callable[[np.ndarray, np.ndarray], np.ndarray], t0: float, t1: float,
             n0: int, min_len: float) -> float:
    """Continuous change of ``arg f(point(t))`` for ``t`` in ``[t0, t1]``, every segment verified.

    ``bound(a, b)`` is an upper bound of ``|f(point(t)) - f(point(mid))|`` over ``[a, b]``.
    """
    a = np.linspace(t0, t1, n0 + 1)
    lo, hi = a[:-1], a[1:]
    total = 0.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        fm = f(point(mid))
        ok = bound(lo, hi) < np.abs(fm)
        if np.any(ok):
            fa, fb = f(point(lo[ok])), f(point(hi[ok]))
            total += float(np.sum(np.angle(fb / fa)))
        lo, hi = lo[~ok], hi[~ok]
        if lo.size == 0:
            return total
        if np.min(hi - lo) < min_len:
            raise Degenerate("a root of chi lies on (or within rounding of) the contour")
        mid = 0.5 * (lo + hi)
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
    raise Degenerate("contour subdivision did not converge")


def rhp_count_contour(loop: Loop, tau: float) -> float:
    """Number of roots of ``D(s) + N(s) e^{-s tau}`` with ``Re s >= 0`` (argument principle).

    ``math.inf`` for a biproper loop with ``|L(j inf)| >= 1`` and ``tau > 0``; raises
    :class:`Degenerate` when a root is on or numerically at the imaginary axis.
    """
    tau = float(tau)
    if tau > 0 and loop.neutral_unbounded:
        if abs(abs(loop.hf_gain) - 1.0) < 1e-9:
            raise Degenerate("|L(j inf)| = 1: the root chain is asymptotic to the axis")
        return math.inf
    if tau == 0.0:
        num, den, t = np.zeros(1), _trim(np.polyadd(loop.den, loop.num)), 0.0
        if den.size == 1:
            return 0.0
    else:
        num, den, t = loop.num, loop.den, tau
    R = loop.root_radius(tau) * 1.05 + 1e-12
    if not math.isfinite(R):
        raise Degenerate("no root bound")
    c0 = complex(np.polyval(den, 0.0) + np.polyval(num, 0.0))
    scale0 = float(np.sum(np.abs(den)) + np.sum(np.abs(num)))
    if abs(c0) <= 1e-13 * scale0:
        raise Degenerate("chi(0) = 0: a root at the origin for every delay")

    dD, dN = _abs_poly(_deriv(den)), _abs_poly(_deriv(num))
    aN = _abs_poly(num)

    def deriv_bound(r: np.ndarray) -> np.ndarray:  # >= |chi'(s)| for Re s >= 0, |s| <= r
        return np.polyval(dD, r) + np.polyval(dN, r) + t * np.polyval(aN, r)

    def f(s: np.ndarray) -> np.ndarray:
        return np.polyval(den, s) + np.polyval(num, s) * np.exp(-s * t)

    # upper quarter arc s = R e^{j theta}, theta 0 -> pi/2
    arc = _winding(
        f,
        lambda th: R * np.exp(1j * th),
        lambda a, b: deriv_bound(np.full_like(a, R)) * R * (b - a) * 0.5,
        0.0, 0.5 * math.pi, 64, 1e-15,
    )
    # imaginary axis from 0 up to jR (walked upward; subtracted)
    axis = _winding(
        f,
        lambda w: 1j * w,
        lambda a, b: deriv_bound(b) * (b - a) * 0.5,
        0.0, R, 256 + int(min(4096, 4 * R * t)), 1e-13 * R,
    )
    z = (arc - axis) / math.pi
    k = round(z)
    if abs(z - k) > 1e-6 or k < 0:
        raise Degenerate(f"winding {z} is not a non-negative integer")
    return float(k)


# --------------------------------------------------------------------------------------------
# RHP root count, method 2: Pade cascade poles
# --------------------------------------------------------------------------------------------
PADE_ORDER = 5


def _pade_section(h: float, p: int = PADE_ORDER) -> tuple[np.ndarray, np.ndarray]:
    """[p/p] Pade of ``e^{-s h}``: ``Q(-s h)/Q(s h)``, ``Q(x) = sum_k (2p-k)! p! / ((2p)! k! (p-k)!) x^k``
    (descending coefficients in ``s``)."""
    f = math.factorial
    c = [f(2 * p - k) * f(p) / (f(2 * p) * f(k) * f(p - k)) * h**k for k in range(p + 1)]
    q = np.array(c[::-1])
    sign = np.array([(-1.0) ** k for k in range(p + 1)][::-1])
    return q * sign, q


def _series(a: tuple, b: tuple) -> tuple:
    """``u -> a -> b -> y`` in state space."""
    A1, B1, C1, D1 = a
    A2, B2, C2, D2 = b
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    B = np.vstack([B1, B2 @ D1])
    C = np.hstack([D2 @ C1, C2])
    return A, B, C, D2 @ D1


_BLAS: list[ThreadpoolController] = []


def _blas() -> ThreadpoolController:
    if not _BLAS:
        _BLAS.append(ThreadpoolController())
    return _BLAS[0]


def rhp_count_pade(loop: Loop, tau: float, *, max_sections: int = 40) -> float | None:
    """Closed-loop poles with ``Re > 0`` with the delay replaced by ``m`` [5/5] Pade sections.

    ``None`` where the method does not apply: a neutral loop with ``|L(j inf)| >= 1``, or
    ``R tau`` too large for ``max_sections`` accurate sections (``R`` the root radius), or
    below 1e-6 (the sections' poles ~ 1/h would swamp the loop's in floating point).
    """
    tau = float(tau)
    if tau == 0.0:
        p = _trim(np.polyadd(loop.den, loop.num))
        roots = np.roots(p) if p.size > 1 else np.zeros(0)
        mags = np.maximum(np.abs(roots), 1e-300)
        if roots.size and np.min(np.abs(roots.real) / mags) < 1e-9:
            raise Degenerate("a zero-delay closed-loop pole on the axis")
        return float(np.sum(roots.real > 0))
    if loop.neutral_unbounded:
        return None
    R = loop.root_radius(tau)
    m = max(1, math.ceil(R * tau))  # |s h| <= 1 where roots can be: [5/5] error ~ 1e-10 per section
    if m > max_sections or R * tau < 1e-6:  # too long, or too short for a well-scaled section
        return None
    h = tau / m
    pn, pd = _pade_section(h)
    sec = signal.tf2ss(pn, pd)
    sec = tuple(np.atleast_2d(x) for x in sec)
    sys = tuple(np.atleast_2d(x) for x in signal.tf2ss(loop.num, loop.den))
    for _ in range(m):
        sys = _series(sys, sec)
    A, B, C, Dm = sys
    d = float(Dm[0, 0])
    if abs(1.0 + d) < 1e-12:
        raise Degenerate("1 + L(j inf) = 0")
    Acl = A - B @ C / (1.0 + d)
    Acl, _ = linalg.matrix_balance(Acl)
    with _blas().limit(limits=1):  # small matrices: threads only contend
        ev = np.linalg.eigvals(Acl)
    mags = np.maximum(np.abs(ev), 1e-300)
    if np.min(np.abs(ev.real) / mags) < 1e-9:
        raise Degenerate("a Pade closed-loop pole on the axis")
    return float(np.sum(ev.real > 0))


def rhp_count(loop: Loop, tau: float, *, cross_check: bool = False) -> float:
    """The contour count; with ``cross_check`` also the Pade count, which must agree."""
    z = rhp_count_contour(loop, tau)
    if cross_check:
        p = rhp_count_pade(loop, tau)
        if p is not None and p != z:
            raise AssertionError(f"reference methods disagree at tau={tau!r}: contour {z}, Pade {p}; {loop.replay()}")
    return z


# --------------------------------------------------------------------------------------------
# crossovers and margins
# --------------------------------------------------------------------------------------------
def _grid(lo: float, hi: float, per_decade: int = 2000) -> np.ndarray:
    n = max(64, int(per_decade * math.log10(hi / lo)) + 1)
    return np.logspace(math.log10(lo), math.log10(hi), n)


def _roots_on_grid(g: Callable[[np.ndarray], np.ndarray], w: np.ndarray, near: float,
                   what: str) -> list[float]:
    """Every zero of ``g`` on the grid's span: sign changes (brentq) plus zero pairs hidden
    between two grid points at a local extremum of ``|g|`` below ``near`` (refined)."""
    v = g(w)
    if not np.all(np.isfinite(v)):
        raise Degenerate(f"{what}: non-finite values on the grid")
    out: list[float] = []
    sgn = np.sign(v)
    idx = np.flatnonzero(sgn[:-1] * sgn[1:] <= 0)
    for i in idx:
        if v[i] == 0:
            out.append(float(w[i]))
            continue
        if v[i + 1] == 0:
            continue
        out.append(float(optimize.brentq(lambda x: float(g(np.array([x]))[0]), w[i], w[i + 1], xtol=1e-15 * w[i], rtol=1e-15, maxiter=200)))
    # local extrema of |g| with no sign change around them
    a = np.abs(v)
    cand = np.flatnonzero((a[1:-1] < a[:-2]) & (a[1:-1] < a[2:]) & (a[1:-1] < near)) + 1
    for i in cand:
        if sgn[i - 1] != sgn[i] or sgn[i] != sgn[i + 1]:
            continue
        s = sgn[i]
        res = optimize.minimize_scalar(lambda x: s * float(g(np.array([x]))[0]), bounds=(w[i - 1], w[i + 1]),
                                       method="bounded", options={"xatol": 1e-14 * w[i]})
        val = s * res.fun
        if s * val < 0:  # the extremum crosses: two zeros
            xm = float(res.x)
            f1 = lambda x: float(g(np.array([x]))[0])  # noqa: E731
            out.append(float(optimize.brentq(f1, w[i - 1], xm, xtol=1e-15 * xm)))
            out.append(float(optimize.brentq(f1, xm, w[i + 1], xtol=1e-15 * xm)))
        elif abs(val) < 1e-7:
            raise Degenerate(f"{what}: a tangential (double) zero near w={float(res.x):.6g}")
    return sorted(out)


def gain_crossovers(loop: Loop) -> np.ndarray:
    """Every ``w > 0`` with ``|L0(jw)| = 1``, ascending (grid + brentq, bounds proven)."""
    hi = high_dominance_radius(loop.den, loop.num)
    if not math.isfinite(hi):
        hi = high_dominance_radius(loop.num, loop.den)
    lo = low_dominance_radius(loop.num, loop.den)
    if not (math.isfinite(hi) and lo > 0):
        raise Degenerate("|L0| = 1 at w = 0 or w = inf")
    if not math.isfinite(lo):
        lo = hi * 1e-6
    lo, hi = lo * 0.5, hi * 2.0
    if lo >= hi:
        return np.zeros(0)

    def g(w: np.ndarray) -> np.ndarray:
        return np.log(np.abs(loop.L0(w)))

    ws = _roots_on_grid(g, _grid(lo, hi), 1e-2, "gain crossover")
    for w in ws:
        dg = (g(np.array([w * (1 + 1e-6)])) - g(np.array([w * (1 - 1e-6)])))[0] / 2e-6
        if abs(dg) < 1e-6:
            raise Degenerate(f"tangential gain crossover at w={w:.6g}")
    return np.asarray(ws)


def phase_crossovers_delay_free(loop: Loop) -> list[tuple[float, float]]:
    """``(w, |L0(jw)|)`` at every phase crossover of the delay-free loop (``L0`` real < 0),
    including ``w = 0`` (finite ``L0(0) < 0``) and ``w = inf`` (biproper, ``n0/d0 < 0``)."""
    out: list[tuple[float, float]] = []
    d0, n0 = float(np.polyval(loop.den, 0.0)), float(np.polyval(loop.num, 0.0))
    if d0 != 0.0 and n0 / d0 < 0:
        out.append((0.0, abs(n0 / d0)))
    lo, hi = loop.frequency_span()
    lo, hi = lo * 1e-5, hi * 1e5

    def g(w: np.ndarray) -> np.ndarray:
        val = loop.L0(w)
        return val.imag / np.abs(val)

    for w in _roots_on_grid(g, _grid(lo, hi, 1500), 1e-2, "phase crossover"):
        val = complex(loop.L0(np.array([w]))[0])
        if val.real < 0:
            out.append((w, abs(val)))
    if loop.biproper and loop.hf_gain < 0:
        out.append((math.inf, abs(loop.hf_gain)))
    for w, m in out:
        if abs(m - 1.0) < 1e-9:
            raise Degenerate(f"a phase crossover with |L0| = 1 at w={w:.6g} (root on the axis)")
    return out


def gain_margins(loop: Loop) -> tuple[float, float]:
    """``(upward, downward)`` gain margins of the delay-free loop: ``min 1/|L0|`` over the phase
    crossovers with ``|L0| < 1`` (inf if none) and ``max 1/|L0|`` over those with ``|L0| > 1``
    (0 if none)."""
    pcs = phase_crossovers_delay_free(loop)
    up = min((1.0 / m for _, m in pcs if 0 < m < 1.0), default=math.inf)
    down = max((1.0 / m for _, m in pcs if m > 1.0 and math.isfinite(m)), default=0.0)
    return up, down


def gain_margins_delayed(loop: Loop, tau: float) -> tuple[float, float]:
    """``(upward, downward)`` gain margins of the delayed loop ``L0(jw) e^{-j w tau}`` (strictly
    proper ``L0``; ``tau = 0`` gives :func:`gain_margins`).

    Phase crossovers (``L`` real < 0) by bracketing ``sin(arg L)`` on the union of a log grid and a
    linear grid of step ``pi/(8 tau)``, plus ``w = 0``. Downward: crossovers with ``|L| > 1`` lie
    below the dominance radius of ``D`` over ``N``. Upward: once a crossover with ``1/|L| = b``
    is known, none beyond the dominance radius of ``D`` over ``b N`` can do better, so the scan
    stops there (extended until one is found: the phase falls without bound).
    """
    if tau == 0.0:
        return gain_margins(loop)
    if loop.biproper:
        raise ValueError("gain_margins_delayed: strictly proper loops only")
    lo, _ = loop.frequency_span()
    lo = lo * 1e-5
    R = high_dominance_radius(loop.den, loop.num)

    def g(w: np.ndarray) -> np.ndarray:
        val = loop.L0(w) * np.exp(-1j * w * tau)
        return val.imag / np.abs(val)

    values: list[float] = []  # |L| at the crossovers
    d0, n0 = float(np.polyval(loop.den, 0.0)), float(np.polyval(loop.num, 0.0))
    if d0 != 0.0 and n0 / d0 < 0:
        values.append(abs(n0 / d0))

    def scan(a: float, b: float) -> None:
        lin = np.arange(a, b, math.pi / (8 * tau))
        w = np.unique(np.concatenate([_grid(a, b, 1500), lin, [b]]))
        w = w[(w >= a) & (w <= b)]
        for x in _roots_on_grid(g, w, 1e-2, "delayed phase crossover"):
            val = complex(loop.L0(np.array([x]))[0] * np.exp(-1j * x * tau))
            if val.real < 0:
                values.append(abs(val))

    top = 2.0 * R
    scan(lo, top)
    while True:
        best = min((1.0 / m for m in values if 0 < m < 1.0), default=math.inf)
        nxt = top * 4.0 if math.isinf(best) else high_dominance_radius(loop.den, best * loop.num) * 1.01
        if nxt <= top:
            break
        if top > 1e8 * R:
            raise Degenerate("no delayed phase crossover found")
        scan(top, nxt)
        top = nxt
    for m in values:
        if abs(m - 1.0) < 1e-9:
            raise Degenerate("a delayed phase crossover with |L| = 1 (root on the axis)")
    up = min((1.0 / m for m in values if 0 < m < 1.0), default=math.inf)
    down = max((1.0 / m for m in values if m > 1.0), default=0.0)
    return up, down


def _lag(loop: Loop, w: float) -> float:
    """``phi`` in [0, 2 pi) with ``e^{-j w phi/w} L0(jw) = -1`` at a gain crossover ``w``."""
    return float(np.mod(np.angle(loop.L0(np.array([w]))[0]) + math.pi, 2 * math.pi))


def delay_margin(loop: Loop) -> tuple[float, float | None]:
    """``(delay margin, critical frequency)`` of a loop stable at zero delay."""
    if loop.neutral_unbounded:
        return 0.0, math.inf
    wc = gain_crossovers(loop)
    if wc.size == 0:
        return math.inf, None
    taus = [_lag(loop, w) / w for w in wc]
    i = int(np.argmin(taus))
    return float(taus[i]), float(wc[i])


@dataclass(frozen=True)
class RefChart:
    """Crossing delays up to ``max_delay`` and the contour count on every open interval between."""

    max_delay: float
    switches: tuple[tuple[float, float], ...]  # (delay, omega), ascending
    intervals: tuple[tuple[float, float, float], ...]  # (lo, hi, count), merged when equal
    raw: tuple[tuple[float, float, float], ...]  # unmerged, between consecutive switches
    directions: tuple[float, ...]  # count change across each switch

    def count(self, tau: float) -> float:
        """The count at a delay inside an interval (or at ``max_delay``), never at a switch."""
        for lo, hi, c in self.raw:
            if lo < tau < hi or (tau == hi == self.max_delay):
                return c
        raise KeyError(tau)


def crossing_delays(loop: Loop, max_delay: float) -> list[tuple[float, float]]:
    """``(tau, w)`` with a root at ``j w`` for ``0 < tau <= max_delay``, ascending."""
    out = []
    for w in gain_crossovers(loop):
        phi = _lag(loop, float(w))
        if phi < 1e-12 or 2 * math.pi - phi < 1e-12:
            raise Degenerate("a root on the axis at zero delay")
        k = 0
        while (phi + 2 * math.pi * k) / w <= max_delay:
            out.append(((phi + 2 * math.pi * k) / w, float(w)))
            k += 1
    return sorted(out)


def reference_chart(loop: Loop, max_delay: float, *, cross_check: bool = False,
                    min_gap: float = 1e-6) -> RefChart:
    """The stability chart over ``(0, max_delay]`` from the crossing delays and contour counts.

    Raises :class:`Degenerate` when two crossing delays are closer than ``min_gap`` (relative).
    """
    if loop.neutral_unbounded:
        return RefChart(max_delay, (), ((0.0, max_delay, math.inf),), ((0.0, max_delay, math.inf),), ())
    sw = crossing_delays(loop, max_delay)
    edges = [0.0, *[t for t, _ in sw], max_delay]
    for a, b in zip(edges[1:-2], edges[2:-1]):
        if b - a < min_gap * max(b, 1e-300):
            raise Degenerate(f"two crossing delays coincide near tau={a:.6g}")
    raw = []
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        raw.append((a, b, rhp_count(loop, 0.5 * (a + b), cross_check=cross_check)))
    dirs = tuple(raw[i + 1][2] - raw[i][2] for i in range(len(raw) - 1))
    merged: list[list[float]] = []
    for a, b, c in raw:
        if merged and merged[-1][2] == c:
            merged[-1][1] = b
        else:
            merged.append([a, b, c])
    return RefChart(max_delay, tuple(sw), tuple(tuple(m) for m in merged), tuple(raw), dirs)  # type: ignore[misc]


# --------------------------------------------------------------------------------------------
# random loop classes (shared by the hypothesis test and the soak)
# --------------------------------------------------------------------------------------------
class NumpySource:
    """The ``source`` interface over a numpy ``Generator``."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def uniform(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def integer(self, lo: int, hi: int) -> int:  # inclusive
        return int(self.rng.integers(lo, hi + 1))

    def choice(self, items: Sequence[Any]) -> Any:
        return items[int(self.rng.integers(0, len(items)))]


def _loguniform(src: Any, lo: float, hi: float) -> float:
    return math.exp(src.uniform(math.log(lo), math.log(hi)))


KINDS = ("lag", "integrator", "rhp_pole", "nmp_zero", "resonance", "neg_dc", "biproper_lo", "biproper_hi")


def build_loop(src: Any, kind: str | None = None, max_order: int = 8) -> Loop:
    """A random loop of class ``kind`` (drawn if None), order <= ``max_order``.

    Poles/zeros have magnitudes in [0.05, 20]; the gain puts ``|L0(j w_ref)|`` at a drawn level
    (so crossovers sit near ``w_ref``), or, for biproper loops, ``|L(j inf)|`` at a drawn value.
    The factors are split at random between a plant and a controller part.
    """
    kind = kind or src.choice(KINDS)
    poles: list[list[float]] = []  # factors (descending)
    zeros: list[list[float]] = []

    def real_factor(rhp: bool = False) -> list[float]:
        p = _loguniform(src, 0.05, 20.0)
        return [1.0, -p] if rhp else [1.0, p]

    def pair_factor(zmin: float, zmax: float, rhp: bool = False) -> list[float]:
        w = _loguniform(src, 0.1, 10.0)
        z = src.uniform(zmin, zmax)
        return [1.0, (-1 if rhp else 1) * 2 * z * w, w * w]

    def add_poles(target: int, zmin: float = 0.1, zmax: float = 0.9) -> None:
        while sum(len(f) - 1 for f in poles) < target:
            room = target - sum(len(f) - 1 for f in poles)
            if room >= 2 and src.uniform(0, 1) < 0.35:
                poles.append(pair_factor(zmin, zmax))
            else:
                poles.append(real_factor())

    def order() -> int:
        return sum(len(f) - 1 for f in poles)

    n = src.integer(1, max_order)
    if kind == "integrator":
        k = src.integer(1, min(2, n))
        poles.extend([[1.0, 0.0]] * k)
        add_poles(n)
        for _ in range(min(k, n - 1) if k == 2 else src.integer(0, max(0, n - 1))):
            zeros.append(real_factor())
    elif kind == "rhp_pole":
        if n >= 2 and src.uniform(0, 1) < 0.3:
            poles.append(pair_factor(0.1, 0.7, rhp=True))
        else:
            poles.append(real_factor(rhp=True))
        add_poles(n)
        for _ in range(src.integer(0, max(0, order() - 1))):
            zeros.append(real_factor())
    elif kind == "nmp_zero":
        add_poles(n)
        nz = src.integer(1, min(2, order() - 1)) if order() > 1 else 0
        for _ in range(nz):
            zeros.append(real_factor(rhp=True))
        if order() - sum(len(f) - 1 for f in zeros) >= 2 and src.uniform(0, 1) < 0.5:
            zeros.append(real_factor())
    elif kind == "resonance":
        n = max(n, 2)
        poles.append(pair_factor(0.01, 0.08))
        if n >= 4 and src.uniform(0, 1) < 0.4:
            poles.append(pair_factor(0.01, 0.08))
        add_poles(n)
        for _ in range(src.integer(0, max(0, order() - 2))):
            zeros.append(real_factor())
    elif kind in ("biproper_lo", "biproper_hi"):
        add_poles(n)
        for _ in range(order()):
            zeros.append(real_factor(rhp=src.uniform(0, 1) < 0.2))
    else:  # lag, neg_dc
        add_poles(n)
        for _ in range(src.integer(0, max(0, n - 1))):
            zeros.append(real_factor(rhp=False))

    num = np.ones(1)
    for f in zeros:
        num = np.polymul(num, f)
    den = np.ones(1)
    for f in poles:
        den = np.polymul(den, f)

    if kind == "biproper_lo":
        K = _loguniform(src, 0.05, 0.9) * abs(den[0] / num[0])
    elif kind == "biproper_hi":
        K = _loguniform(src, 1.1, 5.0) * abs(den[0] / num[0])
    else:
        w_ref = _loguniform(src, 0.1, 10.0)
        level = _loguniform(src, 0.1, 3.0) if kind != "neg_dc" else _loguniform(src, 0.1, 0.95)
        if kind == "resonance":  # the gain at the resonance peak
            wr = math.sqrt(poles[0][2])
            w_ref, level = wr, _loguniform(src, 1.5, 20.0)
        if kind == "neg_dc":
            d0, n0 = np.polyval(den, 0.0), np.polyval(num, 0.0)
            if d0 != 0 and n0 != 0:
                mag = abs(n0 / d0)
            else:
                mag = abs(np.polyval(num, 1j * w_ref) / np.polyval(den, 1j * w_ref))
        else:
            mag = abs(np.polyval(num, 1j * w_ref) / np.polyval(den, 1j * w_ref))
        K = level / mag
    sign = -1.0 if kind == "neg_dc" or src.uniform(0, 1) < 0.12 else 1.0
    if kind in ("neg_dc",) and src.uniform(0, 1) < 0.3:  # a negative gain and a NMP zero
        zeros.append(real_factor(rhp=True))
        num = np.polymul(num, zeros[-1])
        if num.size > den.size:
            zeros.pop()
            num = np.ones(1)
            for f in zeros:
                num = np.polymul(num, f)
    gain = sign * K
    # split the factors between a plant and a controller part (the library multiplies them)
    pz, cz, pp, cp = [], [], [], []
    for f in zeros:
        (pz if src.uniform(0, 1) < 0.6 else cz).append(f)
    for f in poles:
        (pp if src.uniform(0, 1) < 0.7 else cp).append(f)

    def prod(fs: list[list[float]], c: float = 1.0) -> list[float]:
        out = np.array([c])
        for f in fs:
            out = np.polymul(out, f)
        return [float(x) for x in out]

    parts = ((prod(pz, gain), prod(pp)), (prod(cz), prod(cp)))
    n_all = _trim(np.polymul(parts[0][0], parts[1][0]))
    d_all = _trim(np.polymul(parts[0][1], parts[1][1]))
    return Loop(n_all, d_all, parts, kind)
