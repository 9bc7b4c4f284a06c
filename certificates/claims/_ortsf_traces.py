"""The analytic traces ``R(t)`` (a polynomial or a sinusoid) the ORTSF trace-predictor claims
run on (:mod:`certificates.claims.ortsf_predictor`, :mod:`certificates.claims.ortsf_trace`):
every derivative is known exactly, in binary64 and in ball arithmetic (python-flint).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from certificates.claims import _dynamics_common as dc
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
        """``max_{s in [a, b]} |R^(order)(s)|``, exactly up to rounding (critical points, no grid)."""
        cands = [a, b]
        if self.kind == "polynomial":
            nxt = np.trim_zeros(np.atleast_1d(np.polyder(self.coefficients, order + 1))
                                if len(self.coefficients) > order + 1 else np.zeros(1), "f")
            if nxt.size > 1:  # |R^(k)| peaks at an end or where R^(k+1) = 0
                cands += [float(z.real) for z in np.roots(nxt) if abs(z.imag) <= 1e-12 * max(1.0, abs(z))
                          and a <= z.real <= b]
        else:
            w, p = self.omega_rad_s, self.phase_rad + (order - 1) * math.pi / 2
            if w > 0:
                lo, hi = math.ceil((w * a + p) / math.pi), math.floor((w * b + p) / math.pi)
                if lo <= hi:  # the derivative's sine reaches +-1 inside the window
                    return abs(self.amplitude) * w**order
        return float(np.max(np.abs(self.derivative(np.array(cands), order))))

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


def _trace(value: Any) -> Trace:
    return value if isinstance(value, Trace) else Trace.from_dict(value)
