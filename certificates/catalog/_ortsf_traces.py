"""The analytic traces ``R(t)`` (a polynomial or a sinusoid) the ORTSF trace-predictor claims
run on (:mod:`certificates.catalog.ortsf_predictor`, :mod:`certificates.catalog.ortsf_trace`):
every derivative is known exactly, in binary64 and in ball arithmetic (python-flint).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction
from dataclasses import dataclass
from typing import Any

import numpy as np

from certificates.catalog import _dynamics_common as dc
from certificates.errors import ClaimInputError

__all__ = ["Trace"]


# ---------------------------------------------------------------------------- traces


@dataclass(frozen=True)
class Trace:
    """A scalar analytic trace ``R(t)``: ``kind="polynomial"`` with ``coefficients`` (highest power
    first, as numpy.polyval) or ``kind="sinusoid"``: ``amplitude sin(omega_rad_s t + phase_rad) + offset``."""

    kind: str
    coefficients: tuple[float, ...] = ()
    amplitude: float = 1.0
    omega_rad_s: float = 1.0
    phase_rad: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("polynomial", "sinusoid"):
            raise ClaimInputError(f"trace.kind={self.kind!r}: expected 'polynomial' or 'sinusoid'", field="trace.kind")
        coeffs = tuple(dc.check_number(c, f"trace.coefficients[{i}]", allow_none=False)
                       for i, c in enumerate(self.coefficients))
        if self.kind == "polynomial" and not coeffs:
            raise ClaimInputError("trace.coefficients: expected at least one coefficient", field="trace.coefficients")
        object.__setattr__(self, "coefficients", coeffs)
        for name in ("amplitude", "phase_rad", "offset"):
            object.__setattr__(self, name, dc.check_number(getattr(self, name), f"trace.{name}", allow_none=False))
        object.__setattr__(self, "omega_rad_s", dc.check_number(self.omega_rad_s, "trace.omega_rad_s",
                                                                nonnegative=True, allow_none=False))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Trace:
        if not isinstance(data, Mapping) or "kind" not in data:
            raise ClaimInputError(f"trace: expected a mapping with a 'kind', got {data!r}", field="trace")
        extra = set(data) - {"kind", "coefficients", "amplitude", "omega_rad_s", "phase_rad", "offset"}
        if extra:
            raise ClaimInputError(f"trace: unknown field(s) {sorted(extra)}", field="trace")
        args = dict(data)
        if "coefficients" in args:
            args["coefficients"] = tuple(args["coefficients"])
        return cls(**args)

    def to_dict(self) -> dict[str, Any]:
        if self.kind == "polynomial":
            return {"kind": "polynomial", "coefficients": list(self.coefficients)}
        return {"kind": "sinusoid", "amplitude": self.amplitude, "omega_rad_s": self.omega_rad_s,
                "phase_rad": self.phase_rad, "offset": self.offset}

    def value(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.kind == "polynomial":
            return np.polyval(self.coefficients, t)
        return self.amplitude * np.sin(self.omega_rad_s * t + self.phase_rad) + self.offset

    def derivative(self, t: Any, order: int = 1) -> np.ndarray:
        """``R^(order)(t)``."""
        t = np.asarray(t, dtype=float)
        if self.kind == "polynomial":
            if len(self.coefficients) <= order:
                return np.zeros_like(t)
            return np.polyval(np.polyder(self.coefficients, order), t)
        w = self.omega_rad_s
        return self.amplitude * w**order * np.sin(w * t + self.phase_rad + order * math.pi / 2)

    def max_abs_derivative(self, a: float, b: float, order: int = 1) -> float:
        """``max_{s in [a, b]} |R^(order)(s)|``, exactly up to rounding (critical points, no grid).

        A polynomial's critical points are the real roots of ``R^(order+1)`` isolated by
        python-flint from the exact rational coefficients, so a tiny (even subnormal) leading
        coefficient, which overflows numpy's companion matrix, is handled like any other."""
        cands = [a, b]
        if self.kind == "polynomial":
            exact, balls = self._critical_points(a, b, order)
            cands += [float(x) for x in exact] + [float(z.mid()) for z in balls]
            cands = [min(max(c, a), b) for c in cands]
        else:
            w, p = self.omega_rad_s, self.phase_rad + (order - 1) * math.pi / 2
            if w > 0:
                lo, hi = math.ceil((w * a + p) / math.pi), math.floor((w * b + p) / math.pi)
                if lo <= hi:  # the derivative's sine reaches +-1 inside the window
                    return abs(self.amplitude) * w**order
        with np.errstate(over="ignore", invalid="ignore"):
            values = np.abs(self.derivative(np.array(cands), order))
        return float(np.max(values))

    # exact -------------------------------------------------------------------------------
    def is_polynomial(self) -> bool:
        return self.kind == "polynomial"

    def fraction_derivative(self, x: Fraction, order: int = 0) -> Fraction:
        """``R^(order)(x)`` in exact rationals (polynomials only; the coefficients' binary64 values)."""
        if self.kind != "polynomial":
            raise ClaimInputError("trace: exact rational values exist for polynomial traces only", field="trace.kind")
        coeffs = [Fraction(c) for c in self.coefficients]
        n = len(coeffs) - 1
        out = Fraction(0)
        for i, c in enumerate(coeffs[: max(0, n - order + 1)]):
            out = out * x + c * math.prod(range(n - i - order + 1, n - i + 1))
        return out

    def _derivative_poly(self, order: int) -> Any:
        """``R^(order)`` as a flint ``fmpq_poly`` (exact coefficients, lowest power first)."""
        import flint

        coeffs = [Fraction(c) for c in reversed(self.coefficients)]
        poly = flint.fmpq_poly([flint.fmpq(c.numerator, c.denominator) for c in coeffs])
        for _ in range(order):
            poly = poly.derivative()
        return poly

    def _critical_points(self, a: float, b: float, order: int) -> tuple[list[Fraction], list[Any]]:
        """The real roots of ``R^(order+1)`` that may lie in ``[a, b]``: rational ones exactly
        (from the linear factors), the others as certified isolating balls (python-flint)."""
        import flint

        poly = self._derivative_poly(order + 1)
        if poly.degree() < 1:
            return [], []
        lo, hi = Fraction(a), Fraction(b)
        exact: list[Fraction] = []
        balls: list[Any] = []
        _, factors = poly.factor()
        for factor, _mult in factors:
            if factor.degree() == 1:
                c0, c1 = factor.coeffs()
                root = -Fraction(int(c0.p), int(c0.q)) / Fraction(int(c1.p), int(c1.q))
                if lo <= root <= hi:
                    exact.append(root)
                continue
            scale = math.lcm(*(int(c.q) for c in factor.coeffs()))
            integer = flint.fmpz_poly([int(c.p) * (scale // int(c.q)) for c in factor.coeffs()])
            for z, _m in integer.complex_roots():
                if not z.imag.is_zero():  # arb: real roots come with an exactly zero imaginary part
                    continue
                x = z.real
                if x.upper() >= flint.arb(_fmpq(lo)).lower() and x.lower() <= flint.arb(_fmpq(hi)).upper():
                    balls.append(x)
        return exact, balls

    def enclose_max_abs_derivative(self, a: Fraction, b: Fraction, order: int = 1) -> Fraction | Any:
        """The exact ``max_{[a, b]} |R^(order)|``: a ``Fraction`` when every candidate is rational
        (the window's ends and rational critical points of a polynomial), else an ``arb`` ball
        that contains it (at the current flint precision)."""
        import flint

        if self.kind == "polynomial":
            exact, balls = self._critical_points(float(a), float(b), order)
            values = [abs(self.fraction_derivative(x, order)) for x in (a, b, *exact)]
            best = max(values)
            if not balls:
                return best
            lower, upper = flint.arb(_fmpq(best)), flint.arb(_fmpq(best))
            for x in balls:
                inside = x.lower() >= flint.arb(_fmpq(a)).upper() and x.upper() <= flint.arb(_fmpq(b)).lower()
                v = abs(self.arb_derivative(x, order))
                upper = upper.max(v.upper())
                if inside:
                    lower = lower.max(v.lower())
            return _span(lower, upper)
        A, w = flint.arb(self.amplitude), flint.arb(self.omega_rad_s)
        ends = [abs(self.arb_derivative(flint.arb(_fmpq(x)), order)) for x in (a, b)]
        end_max = ends[0].max(ends[1])
        if self.omega_rad_s == 0:
            return end_max
        p = flint.arb(self.phase_rad) + (order - 1) * flint.arb.pi() / 2
        lo = (w * flint.arb(_fmpq(a)) + p) / flint.arb.pi()
        hi = (w * flint.arb(_fmpq(b)) + p) / flint.arb.pi()
        peak = abs(A) * w**order
        first = lo.upper().ceil()  # the smallest integer that is certainly >= lo
        if first <= hi.lower():  # an integer n certainly in [lo, hi]: |R^(k)| reaches its peak
            return peak
        if lo.lower().ceil() > hi.upper():  # no integer can be in [lo, hi]
            return end_max
        return _span(end_max.lower(), peak.upper())

    # balls -------------------------------------------------------------------------------
    def arb_value(self, x: Any) -> Any:
        import flint

        if self.kind == "polynomial":
            out = flint.arb(0)
            for c in self.coefficients:
                out = out * x + flint.arb(c)
            return out
        return flint.arb(self.amplitude) * (flint.arb(self.omega_rad_s) * x + flint.arb(self.phase_rad)).sin() + \
            flint.arb(self.offset)

    def arb_derivative(self, x: Any, order: int = 1) -> Any:
        """An enclosure of ``R^(order)(x)`` (``x`` a ball; coefficients exact)."""
        import flint

        if self.kind == "polynomial":
            n = len(self.coefficients) - 1
            out = flint.arb(0)
            for i, c in enumerate(self.coefficients[: max(0, n - order + 1)]):
                falling = math.prod(range(n - i - order + 1, n - i + 1))  # (n-i)!/(n-i-order)!
                out = out * x + flint.arb(c) * falling
            return out
        w = flint.arb(self.omega_rad_s)
        phase = flint.arb(self.phase_rad) + order * flint.arb.pi() / 2
        return flint.arb(self.amplitude) * w**order * (w * x + phase).sin()

    def arb_sup_abs_derivative(self, a: float, b: float, pieces: int, order: int = 1) -> Any:
        """An upper bound (an ``arb`` whose upper end bounds ``sup |R^(order)|`` on ``[a, b]``):
        the max of ``|R^(order)|`` enclosed on ``pieces`` sub-intervals in interval arithmetic."""
        import flint

        lo, hi = flint.arb(a), flint.arb(b)
        width = (hi - lo) / pieces
        best = flint.arb(0)
        for i in range(pieces):
            mid = lo + width * i + width / 2
            ball = flint.arb(mid.mid(), (width / 2).upper() + mid.rad())
            best = best.max(abs(self.arb_derivative(ball, order)).upper())
        return best


def _fmpq(x: Fraction) -> Any:
    import flint

    x = Fraction(x)
    return flint.fmpq(x.numerator, x.denominator)


def _span(lower: Any, upper: Any) -> Any:
    """The arb ball ``[lower, upper]`` (``lower <= upper`` as arbs)."""
    import flint

    lo, hi = flint.arb(lower).lower(), flint.arb(upper).upper()
    return flint.arb((lo + hi) / 2, ((hi - lo) / 2).upper()).union(lo).union(hi)


def _trace(value: Any) -> Trace:
    return value if isinstance(value, Trace) else Trace.from_dict(value)
