"""Toy claims for the certificates machinery tests; registered per test by the ``toys`` fixture.

Each toy's verdict is known from its own arithmetic, so the tests can say what it must be.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from hypothesis import strategies as st

from certificates import Assumption, Claim, Evidence, Quantity, Rigor, SolveRecord, band_for, decide, exact
from certificates.registry import _REGISTRY
from certificates.registry import claims as registered_claims
from certificates.errors import ClaimInputError

HOSTILE = 'TOY.<script>alert("x")</script>|*bold*_[link](http://evil)'


class _Base(Claim):
    source = "toy:label"
    statement = "x <= 10"
    reading = "measured x against the bound 10"
    input_kind = "number"
    units = "m"

    def strategy(self) -> Any:
        return st.floats(min_value=-50, max_value=50, allow_nan=False)

    def canonical_input(self) -> Any:
        return 3.0

    def encode(self, input: Any) -> dict[str, Any]:
        if isinstance(input, bool) or not isinstance(input, (int, float)):
            raise TypeError(f"expected a number, got {type(input).__name__}")
        return {"x": float(input)}

    def decode(self, data: Mapping[str, Any]) -> Any:
        return float(data["x"])

    def from_user(self, scene: Any = None, design: Any = None) -> Any:
        return getattr(scene, "toy_x", None)


class ToyBound(_Base):
    """x <= 10 with the assumption x >= -40; REFUTED is rechecked exactly."""

    id = "TOY.bound"

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Evidence:
        assumption = Assumption("lower", "x >= -40", x >= -40, f"x = {x}", margin=x + 40, unit="m")
        decision = decide(
            measured=x,
            bound=10.0,
            sense="<=",
            band=band_for(tolerance, 10.0),
            rigor=Rigor.NUMERICAL,
            assumptions=(assumption,),
            recheck=exact.recheck_violation(lambda: (exact.to_fraction(x), 10)),
        )
        plots = [{"type": "series", "x": [0, 1, 2], "ys": {"x": [x, x, x]}, "xlabel": "k", "ylabel": "x", "title": "toy"}]
        return Evidence(
            decision=decision,
            bound=10.0,
            measured=x,
            quantities=(Quantity("x", x, "m", "the input"), Quantity("bound", 10.0, "m")),
            assumptions=(assumption,),
            artifacts={"plots": plots},
        )


class ToyInt(_Base):
    """n <= 1000 on integers: the simplest counterexample is exactly 1001."""

    id = "TOY.int"
    statement = "n <= 1000"

    def strategy(self) -> Any:
        return st.integers(min_value=0, max_value=10**6)

    def encode(self, input: Any) -> dict[str, Any]:
        return {"n": int(input)}

    def decode(self, data: Mapping[str, Any]) -> Any:
        return int(data["n"])

    def evaluate(self, n: Any, *, backend: str, tolerance: Any) -> Evidence:
        decision = decide(
            measured=float(n),
            bound=1000.0,
            band=0.5,
            rigor=Rigor.EXACT,
            recheck=exact.recheck_violation(lambda: (n, 1000)),
        )
        return Evidence(decision=decision, bound=1000.0, measured=float(n))


class ToyNeverRefuted(_Base):
    """10 - x >= 0 on [0, 5]: always HOLDS, smallest slack where x is largest."""

    id = "TOY.never"
    seen: list[float] = []

    def strategy(self) -> Any:
        return st.floats(min_value=0, max_value=5, allow_nan=False)

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Evidence:
        type(self).seen.append(x)
        decision = decide(measured=x, bound=10.0, band=1e-6, rigor=Rigor.NUMERICAL)
        return Evidence(decision=decision, bound=10.0, measured=x)


class ToySolve(_Base):
    """argmin 1/2 (x - c)^2 = c <= c + 1, computed by a solvers.solve (which tests may break)."""

    id = "TOY.solve"
    statement = "argmin_x 1/2 (x - c)^2 <= c + 1"

    def evaluate(self, c: Any, *, backend: str, tolerance: Any) -> Evidence:
        import solvers

        qp = solvers.QP(np.array([[1.0]]), np.array([-c]))
        solution = solvers.solve(qp, backend=backend, tolerance=tolerance)
        record = SolveRecord.from_solution("argmin", solution, tolerance=tolerance)
        x = None if solution.x is None else float(solution.x[0])
        decision = decide(
            measured=x,
            bound=c + 1.0,
            band=band_for(tolerance, c),
            rigor=Rigor.NUMERICAL,
            solutions=(record,),
        )
        return Evidence(decision=decision, bound=c + 1.0, measured=x, solutions=(record,))


class ToyArithmetic(_Base):
    """Its computation divides by zero: check must say INCONCLUSIVE, never HOLDS."""

    id = "TOY.arith"

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Evidence:
        raise ZeroDivisionError("1/0 in the toy computation")


class ToyCrash(_Base):
    """A bug in the claim: check raises it; certify and audit report INCONCLUSIVE."""

    id = "TOY.crash"

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Evidence:
        raise RuntimeError("bug in the toy claim")


class ToyNoCanonical(ToyBound):
    """Its canonical input cannot be built."""

    id = "TOY.nocanonical"

    def canonical_input(self) -> Any:
        raise NotImplementedError("the paper gives no numbers for this one")


class ToyBadUser(ToyBound):
    """Its from_user raises on the user's data."""

    id = "TOY.baduser"

    def from_user(self, scene: Any = None, design: Any = None) -> Any:
        raise ClaimInputError("scene.toy_x: expected a number, got nothing", field="scene.toy_x")


class ToyHostile(ToyBound):
    id = HOSTILE
    statement = "<img src=x onerror=alert(1)> & x <= 10"
    units = "<b>m</b>"


TOYS: tuple[type[Claim], ...] = (
    ToyBound,
    ToyInt,
    ToyNeverRefuted,
    ToySolve,
    ToyArithmetic,
    ToyCrash,
    ToyNoCanonical,
    ToyBadUser,
    ToyHostile,
)


def install(monkeypatch: Any) -> dict[str, Claim]:
    """Register every toy for the duration of one test (undone by ``monkeypatch``)."""
    registered_claims()  # load the real claims first so that the registry is complete
    instances = {cls.id: cls() for cls in TOYS}
    for claim_id, instance in instances.items():
        monkeypatch.setitem(_REGISTRY, claim_id, instance)
    return instances


class ToyScene:
    """Stands in for an onnverify.Scene: the toys read only ``toy_x``."""

    name = "toy scene"

    def __init__(self, toy_x: float | None) -> None:
        self.toy_x = toy_x
