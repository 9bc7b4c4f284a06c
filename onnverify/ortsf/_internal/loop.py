"""The numerical core of the exact loop analysis, in frequency-scaled variables.

A loop ``L(s) = N(s)/D(s) e^{-s dt}`` is rescaled by ``w0`` (``s = w0 * s_hat``) so that float
evaluations are balanced; every frequency here is in units of ``w0`` and every delay in units of
``1/w0``. The frequencies that decide a crossing (gain crossovers, critical points of the phase
and of ``|L0|``, points where ``L0`` is real) are certified positive real roots of exact
rational polynomials in the *unscaled* ``w`` (:mod:`onnverify.ortsf._internal.exact`), divided
by ``w0`` here; nothing is found on a grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from onnverify.errors import ControlDesignError
from onnverify.ortsf._internal.exact import ExactLoop, Root
from onnverify.ortsf._internal.poly import factor_phase, factor_phase_limit, pval

TWO_PI = 2.0 * math.pi

# Below this scaled delay (delay_s times the loop's frequency scale w0) e^{-j w tau} is 1 in
# double precision at every frequency where N and D are representable, and the roots a delay
# adds come in from infinity in the left half-plane (retarded loops, and neutral ones with
# |L(j inf)| < 1): the finite phase crossovers are those at tau = 0. Near-subnormal delays
# would otherwise overflow 1/tau in the crossing searches.
NEGLIGIBLE_TAU = 1e-250


def _order_at_zero(asc: np.ndarray) -> int:
    nz = np.flatnonzero(asc)
    return int(nz[0]) if nz.size else asc.size


@dataclass(frozen=True)
class ScaledLoop:
    """``L0 = N/D`` with ``s = w0 s_hat``; ascending coefficients; roots per part for the phase branch."""

    num: np.ndarray  # ascending, scaled
    den: np.ndarray  # ascending, scaled
    zeros: np.ndarray  # scaled roots of N
    poles: np.ndarray  # scaled roots of D
    lead_sign: float  # sign of n_lead / d_lead
    w0: float
    num_desc: tuple[float, ...] = ()  # the unscaled coefficients (descending), exact input of the roots
    den_desc: tuple[float, ...] = ()

    @classmethod
    def from_design(cls, num_desc: np.ndarray, den_desc: np.ndarray, part_roots: tuple[np.ndarray, np.ndarray]) -> ScaledLoop:
        num_desc = np.asarray(num_desc, dtype=float)
        den_desc = np.asarray(den_desc, dtype=float)
        for name, arr in (("numerator", num_desc), ("denominator", den_desc)):
            if not np.all(np.isfinite(arr)):
                raise ControlDesignError(
                    f"open loop: the {name} C_delay*C*G has coefficients that overflow a float "
                    f"({arr.tolist()[:4]}...); rescale the parts (units of time or gain)",
                    field="open_loop",
                )
        zeros, poles = part_roots
        mags = np.abs(np.concatenate([zeros, poles]))
        mags = mags[(mags > 1e-300) & np.isfinite(mags)]
        w0 = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
        if not (math.isfinite(w0) and w0 > 0):
            w0 = 1.0

        def scale(desc: np.ndarray) -> np.ndarray:
            asc = desc[::-1]
            with np.errstate(over="ignore", invalid="ignore"):
                return asc * w0 ** np.arange(asc.size)

        num, den = scale(num_desc), scale(den_desc)
        with np.errstate(over="ignore", invalid="ignore"):
            norm = np.max(np.abs(den))
            num, den = num / norm, den / norm
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))) or not np.any(den):
            raise ControlDesignError(
                f"open loop: the coefficients are not representable after frequency scaling by "
                f"w0 = {w0:.3g} rad/s (degree {den.size - 1}); the loop spans too many decades",
                field="open_loop",
            )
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
        return cls(num, den, zeros_s, poles_s, lead_sign, w0, tuple(num_desc.tolist()), tuple(den_desc.tolist()))

    # -- evaluations ----------------------------------------------------------------------
    def L0(self, w: np.ndarray | float) -> np.ndarray:
        s = 1j * np.asarray(w, dtype=float)
        big = np.abs(s) > 1.0
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if not np.any(big):
                return pval(s, self.num) / pval(s, self.den)
            # Above |s| = 1 evaluate in r = 1/s: N(s)/D(s) = s^(p-q) Nrev(r)/Drev(r), which cannot
            # overflow (a tiny delay puts the phase crossovers of the delayed loop near 1/tau).
            out = np.empty(s.shape, dtype=complex)
            small = ~big
            out[small] = pval(s[small], self.num) / pval(s[small], self.den)
            r = 1.0 / s[big]
            excess = (self.den.size - 1) - (self.num.size - 1)  # relative degree q - p >= 0
            out[big] = pval(r, self.num[::-1]) / pval(r, self.den[::-1]) * r**excess
        return out

    def L(self, w: np.ndarray | float, tau: float) -> np.ndarray:
        w = np.asarray(w, dtype=float)
        return self.L0(w) * np.exp(-1j * w * tau)

    def phase0(self, w: np.ndarray | float) -> np.ndarray:
        """Continuous phase of L0(jw), w > 0: the exact value, on the branch given by the factor sum."""
        w = np.asarray(w, dtype=float)
        branch = factor_phase(w, self.zeros, self.lead_sign) - factor_phase(w, self.poles, 1.0)
        exact = np.angle(self.L0(w))
        return exact + TWO_PI * np.round((branch - exact) / TWO_PI)

    def phase_at_zero(self) -> float:
        """``lim_{w -> 0+}`` of :meth:`phase0` (the factor sum just above 0: a root at the origin
        contributes +-pi/2, a real root r > 0 contributes +-pi)."""
        w = np.asarray(1e-300)
        return float(factor_phase(w, self.zeros, self.lead_sign) - factor_phase(w, self.poles, 1.0))

    def phase(self, w: np.ndarray | float, tau: float) -> np.ndarray:
        return self.phase0(w) - np.asarray(w, dtype=float) * tau

    def phase_limit(self) -> float:
        return factor_phase_limit(self.zeros.size, self.lead_sign) - factor_phase_limit(self.poles.size, 1.0)

    @property
    def biproper(self) -> bool:
        return self.num.size == self.den.size

    @property
    def high_frequency_gain(self) -> float:
        """|L(j inf)|: the ratio of leading coefficients for a biproper loop, else 0."""
        return abs(self.num[-1] / self.den[-1]) if self.biproper else 0.0

    @property
    def high_frequency_value(self) -> float:
        """``L0(j inf)``, signed (real): ``n_lead/d_lead`` for a biproper loop, else 0."""
        return float(self.num[-1] / self.den[-1]) if self.biproper else 0.0

    def dc_value(self) -> float | None:
        """``L0(0)`` (real; the limit after cancelling common factors ``s``), ``None`` if infinite."""
        on, od = _order_at_zero(self.num), _order_at_zero(self.den)
        if on > od:
            return 0.0
        if on < od:
            return None
        return float(self.num[on] / self.den[od])

    # -- exact roots -----------------------------------------------------------------------
    @cached_property
    def exact(self) -> ExactLoop:
        return ExactLoop(self.num_desc, self.den_desc)

    def _scaled(self, roots: list[Root]) -> np.ndarray:
        return np.asarray([r.w / self.w0 for r in roots], dtype=float)

    @cached_property
    def gain_crossover_roots(self) -> tuple[Root, ...]:
        """The certified gain crossovers (unscaled ``w`` in rad/s) with the sign of ``F`` around each."""
        if self.exact.F.is_zero():
            raise ControlDesignError(
                "open loop: |L(jw)| = 1 at every frequency (an all-pass loop); margins are undefined", field="open_loop"
            )
        return tuple(self.exact.gain_crossovers())

    @cached_property
    def gain_crossover_frequencies(self) -> np.ndarray:
        return self._scaled(list(self.gain_crossover_roots))

    def gain_crossovers(self) -> np.ndarray:
        """Every w > 0 with |N(jw)| = |D(jw)| (scaled), ascending: the roots of |D|^2 - |N|^2."""
        return self.gain_crossover_frequencies.copy()

    @cached_property
    def _magnitude_critical(self) -> np.ndarray:
        return self._scaled(self.exact.magnitude_critical_points())

    def magnitude_critical_points(self) -> np.ndarray:
        """Every w > 0 (scaled) with d/dw |L0(jw)|^2 = 0."""
        return self._magnitude_critical.copy()

    @cached_property
    def axis_zero_frequencies(self) -> np.ndarray:
        """Every w > 0 (scaled) with N(jw) = 0: the phase of L0 jumps by pi there."""
        return self._scaled(self.exact.axis_zeros())

    def phase_critical_points(self, delay_s: float) -> np.ndarray:
        """Every w > 0 (scaled) with d/dw (arg L0(jw) - w delay_s) = 0 (``delay_s`` in [s], exact)."""
        return self._scaled(self.exact.phase_critical_points(delay_s))

    def phase_derivative_s(self, w_rad_s: float) -> float:
        """``d/dw arg L0(jw)`` in [s] at ``w_rad_s`` (from the exact polynomials, evaluated in floats)."""
        import flint

        q0, ab = self.exact._phase_parts
        x = flint.arb(w_rad_s)
        with flint.ctx.workprec(120):
            num = flint.arb_poly(q0.coeffs())(x)
            den = flint.arb_poly(ab.coeffs())(x)
            return float((num / den).mid())
