"""Named accuracy tiers, and the small dataclass that holds one.

A :class:`Tolerance` bounds the *relative* residuals of :class:`solvers.Residuals`:
``primal`` bounds primal infeasibility, ``dual`` bounds stationarity and the dual-sign
violation, ``gap`` bounds complementarity and the duality gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Union

from solvers.errors import InvalidOptionError

__all__ = ["TIERS", "Tolerance", "ToleranceLike", "resolve_tolerance"]

#: The three accuracy tiers by name, in increasing strictness; the one table of the package
#: (``solve --tolerance``, ``bench --tolerance`` and ``certificates.check`` read it).
TIER_BOUNDS: dict[str, float] = {"low": 1e-3, "default": 1e-6, "high": 1e-9}


@dataclass(frozen=True)
class Tolerance:
    """Bounds on the relative residuals that a solution must meet to be OPTIMAL.

    Args:
        primal: bound on the relative primal infeasibility.
        dual: bound on the relative stationarity residual and dual-sign violation.
        gap: bound on the relative complementarity and duality gap.
        name: the tier name when built from one (``"low"``, ``"default"``, ``"high"``).
    """

    primal: float
    dual: float
    gap: float
    name: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        for attr in ("primal", "dual", "gap"):
            value = getattr(self, attr)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InvalidOptionError(
                    f"Tolerance.{attr}: expected a positive float, got {value!r}", field=attr
                )
            if not (math.isfinite(value) and value > 0):
                raise InvalidOptionError(
                    f"Tolerance.{attr}: expected a positive finite float, got {value!r}",
                    field=attr,
                )
            object.__setattr__(self, attr, float(value))

    @classmethod
    def coerce(cls, tolerance: ToleranceLike, *, field: str = "tolerance") -> Tolerance:
        """The :class:`Tolerance` meant by ``tolerance``, the one reading of the word everywhere
        a tier is meant (``ov.solve``, ``program.solve``, ``solvers.solve``,
        ``certificates.check``, ``onnverify solve/bench --tolerance``).

        Args:
            tolerance: a tier name (``"low"`` 1e-3, ``"default"`` 1e-6, ``"high"`` 1e-9, in
                :data:`TIERS`), a :class:`Tolerance` (returned as is), or a positive finite
                number ``t``, read as ``Tolerance(t, t, t)`` (a string that parses as such a
                number, ``"1e-7"``, is read the same way, so a CLI flag means what the API does).
            field: the name the error message gives the argument.

        Raises:
            InvalidOptionError: anything else (a bool, an unknown name, zero, NaN, inf).
        """
        if isinstance(tolerance, Tolerance):
            return tolerance
        if isinstance(tolerance, str):
            if tolerance in TIERS:
                return TIERS[tolerance]
            try:
                number = float(tolerance)
            except ValueError:
                raise InvalidOptionError(
                    f"{field}={tolerance!r}: expected one of {sorted(TIERS)} (a tier), a "
                    "positive number or a solvers.Tolerance", field=field,
                ) from None
            return cls._uniform(number, tolerance, field)
        if isinstance(tolerance, (int, float)) and not isinstance(tolerance, bool):
            return cls._uniform(float(tolerance), tolerance, field)
        raise InvalidOptionError(
            f"{field}={tolerance!r}: expected one of {sorted(TIERS)} (a tier), a positive "
            f"number or a solvers.Tolerance, got {type(tolerance).__name__}", field=field,
        )

    @classmethod
    def _uniform(cls, number: float, given: object, field: str) -> Tolerance:
        if not (math.isfinite(number) and number > 0):
            raise InvalidOptionError(
                f"{field}={given!r}: expected a finite number > 0", field=field
            )
        return cls(number, number, number)

    @property
    def largest(self) -> float:
        """The largest of the three bounds (one scalar band for a tolerance, as a claim uses)."""
        return max(self.primal, self.dual, self.gap)

    @property
    def tightest(self) -> float:
        """The smallest of the three bounds (what a backend's single ``eps`` must reach)."""
        return min(self.primal, self.dual, self.gap)


TIERS: dict[str, Tolerance] = {
    name: Tolerance(bound, bound, bound, name=name) for name, bound in TIER_BOUNDS.items()
}

ToleranceLike = Union[str, float, Tolerance]


def resolve_tolerance(tolerance: ToleranceLike) -> Tolerance:
    """The :class:`Tolerance` of ``tolerance``: :meth:`Tolerance.coerce` (kept for callers)."""
    return Tolerance.coerce(tolerance)
