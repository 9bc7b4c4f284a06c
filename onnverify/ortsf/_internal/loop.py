"""The numerical core of the exact loop analysis, in frequency-scaled variables.

A loop ``L(s) = N(s)/D(s) e^{-s dt}`` is rescaled by ``w0`` (``s = w0 * s_hat``) so that the
polynomial coefficients are balanced; every frequency here is in units of ``w0`` and every
delay in units of ``1/w0``. Crossover and critical frequencies are positive real roots of real
polynomials in ``w`` (refined by Newton's method and verified); phase crossovers of the delayed
loop are found on intervals where the phase ``phi(w) = arg L0(jw) - w dt`` is monotone (between
consecutive roots of the polynomial ``phi'(w) = 0``), so none is missed and no grid is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.polynomial import polynomial as P
from scipy.optimize import brentq

from onnverify.errors import ControlDesignError
from onnverify.ortsf._internal.poly import (
    _trim_high,
    abs2_on_axis,
    factor_phase,
    factor_phase_limit,
    padd,
    pder,
    pval,
    positive_real_roots,
    re_derivative_product,
)

TWO_PI = 2.0 * math.pi

# Below this scaled delay (delay_s times the loop's frequency scale w0) e^{-j w tau} is 1 in
# double precision at every frequency where N and D are representable, and the roots a delay
# adds come in from infinity in the left half-plane (retarded loops, and neutral ones with
# |L(j inf)| < 1): the root count and the finite crossings are those at tau = 0. Near-subnormal
# delays would otherwise overflow 1/tau in the crossing searches.
NEGLIGIBLE_TAU = 1e-250


def _dedupe(values: np.ndarray, rel: float = 1e-9) -> np.ndarray:
    out: list[float] = []
    for v in np.sort(values):
        if not out or v - out[-1] > rel * max(1.0, abs(v)):
            out.append(float(v))
    return np.asarray(out)


@dataclass(frozen=True)
class ScaledLoop:
    """``L0 = N/D`` with ``s = w0 s_hat``; ascending coefficients; roots per part for the phase branch."""

    num: np.ndarray  # ascending, scaled
    den: np.ndarray  # ascending, scaled
    zeros: np.ndarray  # scaled roots of N
    poles: np.ndarray  # scaled roots of D
    lead_sign: float  # sign of n_lead / d_lead
    w0: float

    @classmethod
    def from_design(cls, num_desc: np.ndarray, den_desc: np.ndarray, part_roots: tuple[np.ndarray, np.ndarray]) -> ScaledLoop:
        zeros, poles = part_roots
        mags = np.abs(np.concatenate([zeros, poles]))
        mags = mags[mags > 1e-300]
        w0 = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
        if not (math.isfinite(w0) and w0 > 0):
            w0 = 1.0

        def scale(desc: np.ndarray) -> np.ndarray:
            asc = np.asarray(desc, dtype=float)[::-1]
            return asc * w0 ** np.arange(asc.size)

        num, den = scale(num_desc), scale(den_desc)
        norm = np.max(np.abs(den))
        num, den = num / norm, den / norm
        poles_s, zeros_s = poles / w0, zeros / w0
        on_axis = np.abs(poles_s.real) <= 1e-10 * np.maximum(1.0, np.abs(poles_s))
        bad = on_axis & (np.abs(poles_s) > 1e-10)
        if np.any(bad):
            where = ", ".join(f"±{abs(p.imag) * w0:.6g}j" for p in poles_s[bad][:3])
            raise ControlDesignError(
                f"open loop: poles on the imaginary axis at s = {where} rad/s are not supported "
                "(only integrators at s = 0); move them by a small damping",
                field="open_loop",
            )
        poles_s = np.where(on_axis, 0.0, poles_s)
        zeros_s = np.where(np.abs(zeros_s) <= 1e-12, 0.0, zeros_s)
        lead_sign = float(np.sign(num[-1] * den[-1]))
        return cls(num, den, zeros_s, poles_s, lead_sign, w0)

    # -- evaluations ----------------------------------------------------------------------
    def L0(self, w: np.ndarray | float) -> np.ndarray:
        s = 1j * np.asarray(w, dtype=float)
        big = np.abs(s) > 1.0
        if not np.any(big):
            return pval(s, self.num) / pval(s, self.den)
        # Above |s| = 1 evaluate in r = 1/s: N(s)/D(s) = s^(p-q) Nrev(r)/Drev(r), which cannot
        # overflow (a tiny delay puts the phase crossovers of the delayed loop near 1/tau).
        out = np.empty(s.shape, dtype=complex)
        small = ~big
        out[small] = pval(s[small], self.num) / pval(s[small], self.den)
        r = 1.0 / s[big]
        excess = (self.den.size - 1) - (self.num.size - 1)  # relative degree q - p >= 0
        out[big] = pval(r, self.num[::-1]) / pval(r, self.den[::-1]) * r ** excess
        return out

    def L(self, w: np.ndarray | float, tau: float) -> np.ndarray:
        w = np.asarray(w, dtype=float)
        return self.L0(w) * np.exp(-1j * w * tau)

    def phase0(self, w: np.ndarray | float) -> np.ndarray:
        """Continuous phase of L0(jw): the exact value, on the branch given by the factor sum."""
        w = np.asarray(w, dtype=float)
        branch = factor_phase(w, self.zeros, self.lead_sign) - factor_phase(w, self.poles, 1.0)
        exact = np.angle(self.L0(w))
        return exact + TWO_PI * np.round((branch - exact) / TWO_PI)

    def phase(self, w: np.ndarray | float, tau: float) -> np.ndarray:
        return self.phase0(w) - np.asarray(w, dtype=float) * tau

    def phase_limit(self) -> float:
        return factor_phase_limit(self.zeros.size, self.lead_sign) - factor_phase_limit(self.poles.size, 1.0)

    def den_phase(self, w: np.ndarray | float) -> np.ndarray:
        return factor_phase(np.asarray(w, dtype=float), self.poles, float(np.sign(self.den[-1])))

    def den_phase_limit(self) -> float:
        return factor_phase_limit(self.poles.size, float(np.sign(self.den[-1])))

    @property
    def biproper(self) -> bool:
        return self.num.size == self.den.size

    @property
    def high_frequency_gain(self) -> float:
        """|L(j inf)|: the ratio of leading coefficients for a biproper loop, else 0."""
        return abs(self.num[-1] / self.den[-1]) if self.biproper else 0.0

    # -- crossovers ------------------------------------------------------------------------
    @cached_property
    def _abs2(self) -> tuple[np.ndarray, np.ndarray]:
        return abs2_on_axis(self.num), abs2_on_axis(self.den)

    @cached_property
    def _phase_poly(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Q0, |N|^2 |D|^2)`` with ``phi'(w) |N|^2 |D|^2 = Q0(w) - tau |N|^2 |D|^2``."""
        a, b = self._abs2
        q0 = padd(np.convolve(re_derivative_product(self.num), b), -np.convolve(re_derivative_product(self.den), a))
        return q0, np.convolve(a, b)

    @cached_property
    def _derivatives(self) -> tuple[np.ndarray, np.ndarray]:
        return pder(self.num), pder(self.den)

    @cached_property
    def gain_crossover_frequencies(self) -> np.ndarray:
        return self.gain_crossovers()

    def gain_crossovers(self) -> np.ndarray:
        """Every w > 0 with |N(jw)| = |D(jw)|, from the roots of |N|^2 - |D|^2 in x = w^2."""
        a, b = self._abs2
        m = padd(a, -b)
        m = _trim_high(m)
        scale = max(np.max(np.abs(b)), 1e-300)
        if m.size == 0 or np.max(np.abs(m)) <= 1e-13 * scale:
            raise ControlDesignError("open loop: |L(jw)| = 1 at every frequency (an all-pass loop); margins are undefined", field="open_loop")
        even = m[0::2]  # |N|^2 - |D|^2 is even in w
        x = positive_real_roots(even)
        w = np.sqrt(x)
        for _ in range(6):  # Newton on g(w) = log|N(jw)| - log|D(jw)|
            g, dg = self._log_gain(w)
            ok = np.abs(dg) > 1e-14
            w = np.where(ok, w - np.where(ok, g / np.where(ok, dg, 1.0), 0.0), w)
            w = np.abs(w)
        g, _ = self._log_gain(w)
        keep = np.isfinite(w) & (w > 0) & (np.abs(g) < 1e-7)
        return _dedupe(w[keep])

    def _log_gain(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = 1j * w
        n, d = pval(s, self.num), pval(s, self.den)
        pn, pd = self._derivatives
        dn, dd = pval(s, pn), pval(s, pd)
        g = np.log(np.abs(n)) - np.log(np.abs(d))
        dg = -np.imag(dn / n) + np.imag(dd / d)
        return g, dg

    def phase_critical_points(self, tau: float) -> np.ndarray:
        """Roots of phi'(w) = 0 with phi(w) = arg L0(jw) - w tau: a polynomial equation."""
        q0, ab = self._phase_poly
        return self._refined_roots(padd(q0, -tau * ab) if tau > 0 else q0)

    def magnitude_critical_points(self) -> np.ndarray:
        """Roots of d/dw (|N|^2/|D|^2) = 0."""
        a, b = self._abs2
        q = padd(np.convolve(pder(a), b), -np.convolve(a, pder(b))) if a.size > 1 or b.size > 1 else np.zeros(1)
        return self._refined_roots(q)

    @staticmethod
    def _refined_roots(q: np.ndarray) -> np.ndarray:
        q = _trim_high(np.asarray(q, dtype=float))
        if q.size <= 1 or not np.any(q):
            return np.zeros(0)
        q = q / np.max(np.abs(q))
        w = positive_real_roots(q)
        dq = pder(q)
        # Newton polish; at roots near 1/tau of a tiny delay the power basis overflows, and a
        # non-finite step is then skipped (the root from the companion matrix stands).
        with np.errstate(over="ignore", invalid="ignore"):
            for _ in range(3):
                d = pval(w, dq)
                step = pval(w, q) / np.where(np.abs(d) > 1e-300, d, np.inf)
                w = np.where(np.isfinite(step), w - step, w)
        return _dedupe(w[np.isfinite(w) & (w > 0)])

    # -- phase crossovers of the delayed loop -------------------------------------------------
    def phase_crossings(self, tau: float, lo: float, hi: float, breakpoints: np.ndarray) -> list[tuple[float, int]]:
        """Every w in (lo, hi] with phi(w) = -(2m+1) pi, with the sign of phi' there (+1/-1)."""
        pts = np.concatenate([[lo], breakpoints[(breakpoints > lo) & (breakpoints < hi)], [hi]])
        phis = self.phase(pts, tau)
        out: list[tuple[float, int]] = []
        for a, b, fa, fb in zip(pts[:-1], pts[1:], phis[:-1], phis[1:]):
            if fa == fb:
                continue
            direction = 1 if fb > fa else -1
            lo_phi, hi_phi = min(fa, fb), max(fa, fb)
            # levels -(2m+1) pi strictly inside (lo_phi, hi_phi], m integer
            m_hi = math.floor((-lo_phi - math.pi) / TWO_PI)
            m_lo = math.ceil((-hi_phi - math.pi) / TWO_PI)
            for m in range(m_lo, m_hi + 1):
                level = -(2 * m + 1) * math.pi
                if not (lo_phi < level <= hi_phi):
                    continue
                f = lambda w, level=level: float(self.phase(w, tau)) - level  # noqa: E731
                try:
                    root = brentq(f, a, b, xtol=1e-14 * max(1.0, b), rtol=1e-15, maxiter=200)
                except ValueError:
                    continue  # no sign change: the piece is not monotone to rounding
                out.append((float(root), direction))
        return out

    def tail_crossing(self, tau: float, start: float) -> float | None:
        """The first phase crossover above ``start`` where phi is monotone on (start, inf)."""
        phi0 = float(self.phase(start, tau))
        if tau > 0:
            level = -(2 * math.floor((-phi0 - math.pi) / TWO_PI) + 1) * math.pi
            if level >= phi0:
                level -= TWO_PI
            b = 2.0 * start
            while float(self.phase(b, tau)) > level:  # phi -> -inf, linearly in w
                b *= 2.0
            return brentq(lambda w: float(self.phase(w, tau)) - level, start, b, xtol=1e-14 * b, maxiter=200)
        limit = self.phase_limit()
        lo_phi, hi_phi = min(phi0, limit), max(phi0, limit)
        m_lo = math.ceil((-hi_phi - math.pi) / TWO_PI)
        level = -(2 * m_lo + 1) * math.pi
        if not (lo_phi < level < hi_phi):
            return None
        b = 2.0 * start
        for _ in range(60):  # 2^60 * start: beyond it the phase equals its limit to rounding
            if (float(self.phase(b, 0.0)) - level) * (phi0 - level) < 0:
                return brentq(lambda w: float(self.phase(w, 0.0)) - level, start, b, xtol=1e-14 * b, maxiter=200)
            b *= 2.0
        return None

    # -- Nyquist count ---------------------------------------------------------------------
    @cached_property
    def _root_at_origin(self) -> bool:
        """chi(0) = D(0) + N(0) = 0: a closed-loop root at s = 0 whatever the delay."""
        n0, d0 = float(self.num[0]), float(self.den[0])
        return abs(n0 + d0) <= 1e-13 * max(abs(n0), abs(d0)) or n0 + d0 == 0

    def rhp_count(self, tau: float, crossovers: np.ndarray) -> float:
        """Number of closed-loop roots of D(s) + N(s) e^{-s tau} with Re s >= 0.

        At ``tau = 0`` the roots of the polynomial ``D + N``. For ``tau > 0`` the argument
        principle on the imaginary axis (Stepan's formula for retarded and, with |L(j inf)| < 1,
        neutral quasi-polynomials): Z = n/2 - Delta/pi with Delta the change of arg chi(jw) over
        w in (0, inf). arg chi = arg D + arg(1 + L): arg D is the exact factor sum, and arg(1 + L)
        changes branch exactly where L(jw) crosses (-inf, -1), i.e. at the phase crossovers with
        |L| > 1, each counted with the sign of phi' there. Returns inf for a neutral loop with
        |L(j inf)| >= 1, and 0.5 for a root on the imaginary axis.
        """
        if self._root_at_origin:
            return 0.5  # a closed-loop root at s = 0 for every delay
        neutral_unbounded = self.biproper and self.high_frequency_gain >= 1.0 - 1e-12
        if tau == 0.0 or (tau < NEGLIGIBLE_TAU and not neutral_unbounded):
            char = padd(self.den, self.num)
            char = _trim_high(char)
            roots = P.polyroots(char) if char.size > 1 else np.zeros(0)
            if np.any(np.abs(roots.real) <= 1e-10 * np.abs(roots)):
                return 0.5
            return float(np.sum(roots.real > 0))
        return self.nyquist_count(tau, crossovers)

    def nyquist_count(self, tau: float, crossovers: np.ndarray) -> float:
        """The argument-principle count of :meth:`rhp_count` (also usable at tau = 0 as a cross-check
        for strictly proper loops)."""
        if self._root_at_origin:
            return 0.5
        if self.biproper and self.high_frequency_gain >= 1.0 - 1e-12 and (tau > 0 or self.high_frequency_gain <= 1.0 + 1e-12):
            return math.inf if tau > 0 else 0.5
        if self.biproper and tau == 0.0:
            raise ArithmeticError("nyquist_count: a biproper loop at zero delay is counted from its polynomial")
        eps = 1e-9 / max(1.0, tau)
        if crossovers.size and np.any(np.abs(np.mod(self.phase(crossovers, tau) + math.pi + math.pi, TWO_PI) - math.pi) < 1e-10):
            return 0.5  # a root on the imaginary axis at this delay
        breakpoints = np.concatenate([self.phase_critical_points(tau), crossovers])
        top = max([eps * 10.0, *breakpoints.tolist()]) * 2.0
        crossings = self.phase_crossings(tau, eps, top, breakpoints)
        signed = sum(d for w, d in crossings if abs(self.L0(w)) > 1.0)
        one_plus_l_eps = 1.0 + complex(self.L(eps, tau))
        end_phase = 0.0
        if self.biproper:
            # neutral loop: arg(1 + L) oscillates with mean 0 as w -> inf (mean value property of
            # log(1 + h e^{i psi}), h < 1), so end where L(jw) is real and arg(1 + L) is exactly 0
            w_end = top * 10.0
            level = math.pi * math.floor(float(self.phase(w_end, tau)) / math.pi)
            b = w_end * 2.0
            while float(self.phase(b, tau)) > level:
                b *= 2.0
            w_end = brentq(lambda w: float(self.phase(w, tau)) - level, w_end, b, xtol=1e-13 * b, maxiter=200)
            end_phase = float(np.angle(1.0 + complex(self.L(w_end, tau))))
        delta = (self.den_phase_limit() - float(self.den_phase(eps))) + (end_phase - float(np.angle(one_plus_l_eps))) + TWO_PI * signed
        z = (self.den.size - 1) / 2.0 - delta / math.pi
        nearest = round(z)
        if abs(z - nearest) > (0.25 if self.biproper else 1e-5):
            raise ArithmeticError(f"Nyquist count did not land on an integer (Z = {z!r}); the loop is numerically degenerate")
        return float(max(nearest, 0))
