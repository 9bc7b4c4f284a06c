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

    @property
    def tightest(self) -> float:
        """The smallest of the three bounds (what a backend's single ``eps`` must reach)."""
        return min(self.primal, self.dual, self.gap)


TIERS: dict[str, Tolerance] = {
    "low": Tolerance(1e-3, 1e-3, 1e-3, name="low"),
    "default": Tolerance(1e-6, 1e-6, 1e-6, name="default"),
    "high": Tolerance(1e-9, 1e-9, 1e-9, name="high"),
}

ToleranceLike = Union[str, Tolerance]


def resolve_tolerance(tolerance: ToleranceLike) -> Tolerance:
    """Return the :class:`Tolerance` for a tier name or pass a ``Tolerance`` through."""
    if isinstance(tolerance, Tolerance):
        return tolerance
    if isinstance(tolerance, str) and tolerance in TIERS:
        return TIERS[tolerance]
    raise InvalidOptionError(
        f"tolerance={tolerance!r}: expected one of {sorted(TIERS)} or a solvers.Tolerance",
        field="tolerance",
    )
