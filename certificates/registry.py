"""Claims (one per claim id of the paper), their registry, and :func:`check` / :func:`replay`.

A claim module (``certificates/catalog/<area>.py``) defines subclasses of :class:`Claim`
decorated with :func:`register`. The registry imports the modules listed in
:data:`certificates.catalog.CLAIM_MODULES` the first time it is asked for a claim.

A claim author implements:

- ``evaluate(input, *, backend, tolerance) -> Evidence``: compute every quantity the claim
  mentions, check the assumptions, call :func:`certificates.core.decide`;
- ``strategy()``: a hypothesis strategy of inputs (used by :func:`certificates.search`);
- ``canonical_input()``: the input ``onnverify audit`` certifies (the paper's own numbers where
  it gives some);
- ``encode(input) -> dict`` / ``decode(dict) -> input``: JSON-compatible, so a certificate
  replays;
- ``from_user(scene=None, design=None)``: the input built from a user's scene and loop design,
  or ``None`` when the claim does not apply to them (used by :func:`certificates.certify`).
"""

from __future__ import annotations

import abc
import difflib
import importlib
import math
import platform
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from certificates.core import (
    Assumption,
    Certificate,
    Decision,
    FreeConstant,
    LiteralAssumption,
    Quantity,
    SolveRecord,
    Verdict,
)
from certificates.errors import ClaimInputError, ReplayError, UnknownClaim

__all__ = [
    "Claim",
    "Evidence",
    "band_for",
    "check",
    "claim",
    "claims",
    "register",
    "replay",
    "tolerance_value",
]

@dataclass(frozen=True)
class Evidence:
    """What :meth:`Claim.evaluate` returns: the decision and every number behind it.

    Attributes:
        decision: the outcome of :func:`certificates.decide`; bound, measured: the two numbers
        compared; quantities, assumptions, solutions: everything computed on the way;
        artifacts: plot data (``artifacts["plots"]``); units, reading: override the claim's
        when the input decides them; constants: every constant the statement needs, with
        where its value came from (:class:`certificates.FreeConstant`).
    """

    decision: Decision
    bound: float | None
    measured: float | None
    quantities: tuple[Quantity, ...] = ()
    assumptions: tuple[Assumption, ...] = ()
    solutions: tuple[SolveRecord, ...] = ()
    artifacts: Mapping[str, Any] = field(default_factory=dict)
    units: str | None = None  # overrides the claim's units when the input decides them
    reading: str | None = None  # overrides the claim's reading when it depends on the input
    constants: tuple[FreeConstant, ...] = ()  # every constant the statement needs, with its source


class Claim(abc.ABC):
    """One checkable claim of the paper. Subclasses set the class attributes and methods."""

    id: ClassVar[str]
    source: ClassVar[str]  # the paper's \\label(s), comma-separated
    statement: ClassVar[str]  # the claim as the paper states it
    reading: ClassVar[str]  # the precise reading checked, in words and formula
    input_kind: ClassVar[str]  # "scene", "loop_design", "filtrations", "scene_sequence", ...
    units: ClassVar[str] = "1"
    assumption_statements: ClassVar[tuple[str, ...]] = ()
    for_all: ClassVar[bool] = False  # a claim about every input of a class (HOLDS is then not proof)
    #: The paper's assumptions as stated, each with its label or line; every certificate of the
    #: claim checks and reports an :class:`Assumption` of the same name (DESIGN.md: literal assumptions).
    literal_assumptions: ClassVar[tuple[LiteralAssumption, ...]] = ()
    #: For a named reading (``.corrected`` and the like): the paper's id it reads. A witness that
    #: refutes a reading never refutes ``reading_of``.
    reading_of: ClassVar[str | None] = None
    #: The literal assumptions of ``reading_of`` this reading relaxes or replaces, and why.
    relaxes: ClassVar[tuple[str, ...]] = ()
    relaxation: ClassVar[str] = ""
    #: ``True`` when :meth:`evaluate` is a decision procedure for the *whole* statement (an
    #: arithmetic identity, a symbolic check over the class), so an exact HOLDS proves it.
    decides_statement: ClassVar[bool] = False
    #: The class of inputs ``strategy()`` draws, in words (the audit reports it with its search).
    search_space: ClassVar[str] = ""

    @abc.abstractmethod
    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        """Compute the claim's quantities on ``input`` and decide."""

    @abc.abstractmethod
    def strategy(self) -> Any:
        """A hypothesis ``SearchStrategy`` generating inputs for this claim."""

    @abc.abstractmethod
    def canonical_input(self) -> Any:
        """The input ``onnverify audit`` certifies (the paper's own example where there is one)."""

    @abc.abstractmethod
    def encode(self, input: Any) -> dict[str, Any]:
        """A JSON-compatible form of ``input`` that :meth:`decode` turns back into it."""

    @abc.abstractmethod
    def decode(self, data: Mapping[str, Any]) -> Any:
        """The inverse of :meth:`encode`."""

    def from_user(self, scene: Any = None, design: Any = None) -> Any | None:
        """This claim's input built from a user's scene and/or loop design; ``None`` if it does not apply."""
        return None

    def describe(self) -> dict[str, Any]:
        """The claim's metadata as a dict (for listings and reports)."""
        return {
            "id": self.id,
            "source": self.source,
            "statement": self.statement,
            "reading": self.reading,
            "input_kind": self.input_kind,
            "units": self.units,
            "assumptions": list(self.assumption_statements),
            "literal_assumptions": [a.to_dict() for a in self.literal_assumptions],
            "reading_of": self.reading_of,
            "relaxes": list(self.relaxes),
            "relaxation": self.relaxation,
            "decides_statement": self.decides_statement,
            "search_space": self.search_space,
            "for_all": self.for_all,
        }


_REGISTRY: dict[str, Claim] = {}
_LOADED = False


def register(cls: type[Claim]) -> type[Claim]:
    """Class decorator: instantiate ``cls`` and register it under ``cls.id`` (ids are unique)."""
    if cls.id in _REGISTRY and type(_REGISTRY[cls.id]) is not cls:
        raise ValueError(f"claim id {cls.id!r} registered twice ({type(_REGISTRY[cls.id]).__name__}, {cls.__name__})")
    _REGISTRY[cls.id] = cls()
    return cls


def _load() -> None:
    global _LOADED
    if _LOADED:
        return
    # The explicit list of claim modules (certificates/catalog/__init__.py): importing each one
    # runs its @register decorators.
    from certificates.catalog import CLAIM_MODULES

    for name in CLAIM_MODULES:
        importlib.import_module(f"certificates.catalog.{name}")
    _LOADED = True


def claims() -> list[Claim]:
    """Every registered claim, sorted by id."""
    _load()
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]


def claim(claim_id: str) -> Claim:
    """The claim registered as ``claim_id``; :class:`UnknownClaim` suggests the nearest ids."""
    _load()
    try:
        return _REGISTRY[claim_id]
    except KeyError:
        near = difflib.get_close_matches(str(claim_id), list(_REGISTRY), n=3, cutoff=0.4)
        hint = f"; did you mean {', '.join(map(repr, near))}?" if near else ""
        raise UnknownClaim(
            f"claim_id={claim_id!r} is not a registered claim{hint} "
            f"(certificates.claims() lists the {len(_REGISTRY)} ids)",
            field="claim_id",
        ) from None


def tolerance_value(tolerance: Any) -> float:
    """The scalar tolerance of ``tolerance`` as :meth:`solvers.Tolerance.coerce` reads it (a tier
    name, ``"low"`` 1e-3, ``"default"`` 1e-6, ``"high"`` 1e-9; a positive number; a
    :class:`solvers.Tolerance`): its largest component."""
    from solvers.errors import InvalidOptionError
    from solvers.tolerance import Tolerance

    try:
        return Tolerance.coerce(tolerance).largest
    except InvalidOptionError as err:
        raise ClaimInputError(str(err), field="tolerance") from None


def band_for(tolerance: Any, *scales: float, factor: float = 10.0) -> float:
    """The absolute tolerance band of a comparison: ``factor * tol * max(1, |scale|...)``.

    The factor leaves room for the accumulated error of the computation behind ``measured``
    (a solve accurate to ``tol`` in its residuals is accurate to a few ``tol`` in its value).
    """
    scale = max([1.0, *(abs(float(s)) for s in scales if s is not None and math.isfinite(float(s)))])
    return factor * tolerance_value(tolerance) * scale


def _versions() -> dict[str, str]:
    from importlib import metadata

    names = ("onnverify", "numpy", "scipy", "osqp", "proxsuite", "cvxpy", "casadi", "control", "gudhi", "hypothesis")
    out = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            try:
                module = importlib.import_module(name)
                out[name] = str(getattr(module, "__version__", "unknown"))
            except ImportError:
                continue
    return out


_VERSIONS: dict[str, str] | None = None


def check(
    claim_id: str,
    input: Any,
    *,
    backend: str = "direct",
    tolerance: Any = "default",
) -> Certificate:
    """Check claim ``claim_id`` on ``input`` and return its :class:`Certificate`.

    ``backend`` is the :mod:`solvers` backend for every solve the claim makes and ``tolerance``
    the tier (``"low"``, ``"default"``, ``"high"``) or a :class:`solvers.Tolerance`, from which
    the claim derives its tolerance band. A solver failure raised from inside the claim's
    computation is not an answer: it gives an INCONCLUSIVE certificate that names the
    exception, never HOLDS.
    """
    global _VERSIONS
    the_claim = claim(claim_id)
    tolerance_value(tolerance)  # validates the argument before any work
    try:
        encoded = the_claim.encode(input)
    except (TypeError, AttributeError, ValueError) as err:
        raise ClaimInputError(
            f"input: claim {claim_id!r} takes a {the_claim.input_kind}, got {type(input).__name__} ({err})",
            field="input",
        ) from err
    start = time.perf_counter()
    try:
        evidence = the_claim.evaluate(input, backend=backend, tolerance=tolerance)
    except Exception as err:  # noqa: BLE001 - a solver or numerical failure is an INCONCLUSIVE verdict
        from onnverify.errors import OnnverifyError

        try:
            from solvers.errors import SolverError
        except ImportError:  # pragma: no cover - solvers is part of the distribution
            SolverError = ()  # type: ignore[assignment,misc]
        numerical = (ArithmeticError, SolverError, OnnverifyError)
        if not isinstance(err, numerical) or isinstance(err, ClaimInputError):
            raise
        from certificates.core import Rigor

        evidence = Evidence(
            decision=Decision(
                Verdict.INCONCLUSIVE, Rigor.NUMERICAL, None, f"computation failed: {type(err).__name__}: {err}"
            ),
            bound=None,
            measured=None,
        )
    elapsed_s = time.perf_counter() - start
    if _VERSIONS is None:
        _VERSIONS = _versions()
    decision = evidence.decision
    return Certificate(
        claim=the_claim.id,
        source=the_claim.source,
        statement=the_claim.statement,
        reading=evidence.reading or the_claim.reading,
        verdict=decision.verdict,
        rigor=decision.rigor,
        bound=evidence.bound,
        measured=evidence.measured,
        units=evidence.units or the_claim.units,
        slack=decision.slack,
        reason=decision.reason,
        assumptions=tuple(evidence.assumptions),
        quantities=tuple(evidence.quantities),
        solutions=tuple(evidence.solutions),
        input={"kind": the_claim.input_kind, "data": encoded},
        tolerances={"tolerance": tolerance if isinstance(tolerance, (str, int, float)) else repr(tolerance),
                    "value": tolerance_value(tolerance), "backend": backend},
        versions=dict(_VERSIONS),
        elapsed_s=elapsed_s,
        counterexample={"kind": the_claim.input_kind, "data": encoded} if decision.verdict is Verdict.REFUTED else None,
        artifacts=dict(evidence.artifacts),
        constants=tuple(evidence.constants),
        reading_of=the_claim.reading_of,
        relaxes=tuple(the_claim.relaxes),
    )


def replay(certificate: Certificate | Mapping[str, Any]) -> Certificate:
    """Recompute a certificate (or its JSON form) from its serialized input, backend and tolerance."""
    data = certificate.to_dict() if isinstance(certificate, Certificate) else dict(certificate)
    try:
        claim_id = data["claim"]
        encoded = data["input"]["data"]
        tolerances = data.get("tolerances", {})
    except (KeyError, TypeError) as err:
        raise ReplayError(f"certificate: missing field {err} needed to replay it", field=str(err)) from err
    the_claim = claim(claim_id)
    try:
        decoded = the_claim.decode(encoded)
    except Exception as err:  # noqa: BLE001 - any decoding failure is a replay error
        raise ReplayError(f"input.data: cannot decode a {the_claim.input_kind} for {claim_id!r}: {err}", field="input.data") from err
    tolerance = tolerances.get("tolerance", "default")
    return check(claim_id, decoded, backend=tolerances.get("backend", "direct"), tolerance=tolerance)
