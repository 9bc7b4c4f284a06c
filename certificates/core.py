"""The data a certificate is made of, and the rules that turn numbers into a verdict.

A :class:`Claim` computes, on one concrete input, every quantity its statement mentions and
hands them to :func:`decide`, which applies the project's verdict rules (DESIGN.md):

1. an assumption that is false gives ``ASSUMPTIONS_UNMET`` (with its witness);
2. a solve that failed or is inaccurate by our own residuals, an assumption that could not be
   decided, or a quantity that is not a finite number gives ``INCONCLUSIVE``;
3. a margin inside the tolerance band gives ``INCONCLUSIVE``;
4. a violation outside the band is ``REFUTED`` only after it is re-checked at the highest rigor
   the input allows (the claim's ``recheck``); a recheck that does not confirm it gives
   ``INCONCLUSIVE``;
5. otherwise ``HOLDS``, with the slack (bound minus measured, positive when the claim holds).

Everything here is a frozen dataclass; a certificate keeps its serialized input so that
:func:`certificates.replay` can recompute it.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

__all__ = [
    "Assumption",
    "Certificate",
    "Decision",
    "FreeConstant",
    "LiteralAssumption",
    "Quantity",
    "Rigor",
    "SolveRecord",
    "Verdict",
    "decide",
    "recheck_outcome",
]


class Verdict(str, enum.Enum):
    """What a certificate concludes about a claim on one input."""

    HOLDS = "HOLDS"
    REFUTED = "REFUTED"
    ASSUMPTIONS_UNMET = "ASSUMPTIONS_UNMET"
    INCONCLUSIVE = "INCONCLUSIVE"

    def __str__(self) -> str:
        return self.value


class Rigor(str, enum.Enum):
    """How much the numbers behind a verdict can be trusted, strongest first.

    ``exact``: rational or interval arithmetic. ``verified-float``: floating point with a
    rounding-error bound. ``numerical``: floating point within stated tolerances.
    ``empirical``: sampled, for claims about all inputs of a class.
    """

    EXACT = "exact"
    VERIFIED_FLOAT = "verified-float"
    NUMERICAL = "numerical"
    EMPIRICAL = "empirical"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class Quantity:
    """One computed number with its unit (``"1"`` for dimensionless) and where it came from.

    Attributes:
        name: the symbol or short name (``"delay_margin_s"``, ``"rho_claimed"``).
        value: the number, ``None`` when it could not be computed.
        unit: its unit, ``"1"`` for a dimensionless number.
        description: how it was computed, in the paper's notation.
    """

    name: str
    value: float | None
    unit: str = "1"
    description: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "value": _json_number(self.value),
            "unit": self.unit,
            "description": self.description,
        }


@dataclass(frozen=True)
class Assumption:
    """One assumption of a claim, checked on the input.

    ``holds`` is ``None`` when it could not be decided (which makes the verdict INCONCLUSIVE).
    ``witness`` says what was computed (``"lambda_min(P) = 0.31 > 0"``); ``margin`` is how far
    from failing it is, in ``unit``, where that is a number.

    Attributes:
        name: a short identifier of the assumption; statement: the assumption in words/formula;
        holds, witness, margin, unit: as above; source: where the paper states it (its
        ``\\label`` or "line N"), empty for a computational precondition of our own;
        literal: ``True`` when this is the paper's assumption as stated (one of the claim's
        :attr:`~certificates.Claim.literal_assumptions`), ``False`` for a relaxed or added
        assumption of a named reading.
    """

    name: str
    statement: str
    holds: bool | None
    witness: str = ""
    margin: float | None = None
    unit: str = "1"
    source: str = ""
    literal: bool = True

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "statement": self.statement,
            "holds": self.holds,
            "witness": self.witness,
            "margin": _json_number(self.margin),
            "unit": self.unit,
            "source": self.source,
            "literal": self.literal,
        }


@dataclass(frozen=True)
class LiteralAssumption:
    """One assumption of the paper's statement, as the paper states it (DESIGN.md, certificates).

    A claim lists these in :attr:`~certificates.Claim.literal_assumptions`; every certificate of
    the claim carries an :class:`Assumption` of the same ``name``, checked on its input, so a
    witness of REFUTED is seen to meet every one of them.

    Attributes:
        name: the identifier used by the checked :class:`Assumption`; statement: the
        assumption in the paper's words/notation; source: its ``\\label`` or line in the paper.
    """

    name: str
    statement: str
    source: str

    def to_dict(self) -> dict[str, str]:
        return {"name": self.name, "statement": self.statement, "source": self.source}


ConstantSource = Literal["paper", "user", "tightest", "quantified"]


@dataclass(frozen=True)
class FreeConstant:
    """A constant the claim's statement needs, where its value came from, and what the verdict
    would be for other admissible values.

    ``source``: ``"paper"`` (the paper gives the number), ``"user"`` (supplied by the caller),
    ``"tightest"`` (the tightest value the paper's own assumption allows, e.g. ``K_c = ||C||_inf``
    for ``|C(jw)| <= K_c``: any other admissible value only weakens the bound) or
    ``"quantified"`` (the paper leaves it free: the verdict is reported over its whole
    admissible range, in ``verdict_as_function``, with ``threshold`` where the verdict flips).
    A verdict must never rest on a value we chose: there is no "default" source.

    Attributes:
        name, unit: the symbol and its unit; source: as above; value: the value used for the
        certificate's own comparison (``None`` when quantified without one); admissible: the
        admissible range in words; verdict_as_function: e.g. ``"REFUTED for L_phi < 2/h,
        HOLDS for L_phi >= 2/h"``; threshold: the value where the verdict changes, if any.
    """

    name: str
    source: ConstantSource
    value: float | None = None
    unit: str = "1"
    admissible: str = ""
    verdict_as_function: str = ""
    threshold: float | None = None

    def __post_init__(self) -> None:
        if self.source not in ("paper", "user", "tightest", "quantified"):
            raise ValueError(f"FreeConstant.source={self.source!r}: expected paper, user, tightest or quantified")

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "source": self.source,
            "value": _json_number(self.value),
            "unit": self.unit,
            "admissible": self.admissible,
            "verdict_as_function": self.verdict_as_function,
            "threshold": _json_number(self.threshold),
        }


@dataclass(frozen=True)
class SolveRecord:
    """A solve a verdict rests on: backend, our status, the native status and our residuals.

    ``accurate`` is decided from residuals recomputed by :mod:`solvers` (or, for a structured
    method of our own, by the method's own residual check), never from the backend's flag.

    Attributes:
        label: what the solve computed (``"constrained minimizer x*"``); backend: its name;
        status: our :class:`solvers.Status` name; native_status: the backend's own status;
        accurate: see above; residuals: our recomputed residuals by name;
        iterations: the backend's iteration count; solve_time_s: its solve time in seconds.
    """

    label: str
    backend: str
    status: str
    native_status: str
    accurate: bool
    residuals: Mapping[str, float] = field(default_factory=dict)
    iterations: int | None = None
    solve_time_s: float | None = None

    @classmethod
    def from_solution(cls, label: str, solution: Any, *, tolerance: Any = "default") -> SolveRecord:
        """Record a :class:`solvers.Solution`, judging it afresh: when the solution carries its
        ``qp`` and ``x``, the residuals are recomputed here from the problem data
        (:func:`solvers.residuals.compute_residuals`) and accuracy is decided from them, so a
        stored ``residuals`` object (or a backend's status) is never trusted. A solution without a
        point is not accurate."""
        qp, x = getattr(solution, "qp", None), getattr(solution, "x", None)
        residuals = None
        if qp is not None and x is not None:
            try:
                from solvers.residuals import compute_residuals

                residuals = compute_residuals(qp, x, getattr(solution, "y", None), getattr(solution, "z", None),
                                              getattr(solution, "z_box", None))
            except Exception:  # noqa: BLE001 - residuals that cannot be computed judge the solve inaccurate
                residuals = None
        elif qp is None:
            residuals = getattr(solution, "residuals", None)  # not a solvers.Solution: its own residual check
        as_dict: dict[str, float] = {}
        if residuals is not None:
            source = residuals.to_dict() if hasattr(residuals, "to_dict") else vars(residuals)
            as_dict = {k: float(v) for k, v in source.items() if _is_number(v)}
        try:
            if x is None and qp is not None:
                accurate = False
            elif residuals is not None and hasattr(residuals, "is_accurate"):
                accurate = bool(residuals.is_accurate(tolerance))
            else:
                accurate = bool(solution.is_accurate(tolerance)) if qp is None else False
        except Exception:  # noqa: BLE001 - an unjudgeable solution is not accurate
            accurate = False
        status = getattr(solution, "status", "ERROR")
        status_name = getattr(status, "name", str(status))
        if not accurate and status_name == "OPTIMAL":
            status_name = "INACCURATE"  # our residuals overrule the flag
        return cls(
            label=label,
            backend=str(getattr(solution, "backend", "unknown")),
            status=status_name,
            native_status=str(getattr(solution, "native_status", "")),
            accurate=accurate,
            residuals=as_dict,
            iterations=getattr(solution, "iterations", None),
            solve_time_s=getattr(solution, "solve_time_s", None),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "backend": self.backend,
            "status": self.status,
            "native_status": self.native_status,
            "accurate": self.accurate,
            "residuals": {k: _json_number(v) for k, v in self.residuals.items()},
            "iterations": self.iterations,
            "solve_time_s": _json_number(self.solve_time_s),
        }


@dataclass(frozen=True)
class Decision:
    """The outcome of :func:`decide`: verdict, rigor, slack and the reason in words."""

    verdict: Verdict
    rigor: Rigor
    slack: float | None
    reason: str

    def __post_init__(self) -> None:
        # An INCONCLUSIVE decided nothing, so it cannot carry the rigor of a decision: "exact"
        # on it would read as "exactly undecidable". Its rigor is that of the float computation.
        if self.verdict is Verdict.INCONCLUSIVE and self.rigor is Rigor.EXACT:
            object.__setattr__(self, "rigor", Rigor.NUMERICAL)


Sense = Literal["<=", ">=", "=="]


#: what a recheck returns: ``(outcome, rigor)`` or ``(outcome, rigor, why)`` (see :func:`decide`)
RecheckResult = tuple[bool | None, Rigor] | tuple[bool | None, Rigor, str]


def recheck_outcome(result: RecheckResult) -> tuple[bool | None, Rigor, str | None]:
    """``(outcome, rigor, why)`` of a recheck's answer in either form (``why`` is ``None`` when the
    recheck gave no words for an outcome of ``None``)."""
    if len(result) == 3:
        outcome, rigor, why = result  # type: ignore[misc]
        return outcome, rigor, (why or None) if outcome is None else None
    outcome, rigor = result  # type: ignore[misc]
    return outcome, rigor, None


def decide(
    *,
    measured: float | None,
    bound: float | None,
    sense: Sense = "<=",
    band: float,
    rigor: Rigor,
    assumptions: Sequence[Assumption] = (),
    solutions: Sequence[SolveRecord] = (),
    recheck: Callable[[], RecheckResult] | None = None,
    decisive_recheck: bool = False,
    no_recheck: str = "the recheck was not possible on this input",
) -> Decision:
    """Apply the verdict rules to ``measured (sense) bound``.

    ``band`` is the absolute tolerance band around the bound (in the bound's unit): an
    inequality whose margin is within it is INCONCLUSIVE, an equality within it HOLDS.
    ``recheck`` is called only for an apparent violation; it recomputes the comparison at the
    highest rigor the input allows and returns ``(violation_confirmed, rigor_used)``, with
    ``None`` for "no recheck exists on this input" (then the violation is REFUTED at the float
    ``rigor``, and ``no_recheck`` says why in its reason, e.g. the size and the exact budget); a
    recheck that ran and decided nothing answers ``False``. A recheck may add a third element,
    ``(outcome, rigor, why)``: the words for its ``None`` (what stopped it on this input), which
    then replace ``no_recheck`` or a decisive recheck's "the exact recheck was not possible"
    (:func:`recheck_outcome` reads both forms). Without a ``recheck`` a violation
    outside the band is REFUTED at the float ``rigor`` given, never stronger.

    ``decisive_recheck=True`` declares the recheck an exact decision procedure for the
    comparison on this input (rational arithmetic on the input's exact values), not merely a
    way to confirm a violation: it is then also consulted when the margin lies inside the band
    (a bound attained with equality is common, e.g. a bottleneck distance equal to the sup
    norm), and its ``False`` means "holds exactly", giving HOLDS at the recheck's rigor. ``assumptions`` and ``solutions`` are
    the claim's checked assumptions and the solves its numbers rest on (rules 1 and 2).
    """
    if not math.isfinite(band) or band < 0:
        raise ValueError(f"band={band!r}: expected a finite number >= 0")
    failed = [a for a in assumptions if a.holds is False]
    if failed:
        names = ", ".join(f"{a.name} ({a.witness})" if a.witness else a.name for a in failed)
        return Decision(Verdict.ASSUMPTIONS_UNMET, rigor, None, f"assumption not met: {names}")
    bad_solves = [s for s in solutions if not s.accurate]
    if bad_solves:
        names = ", ".join(f"{s.label} [{s.backend}: {s.status}]" for s in bad_solves)
        return Decision(
            Verdict.INCONCLUSIVE, rigor, None, f"rests on a failed or inaccurate solve: {names}"
        )
    undecided = [a for a in assumptions if a.holds is None]
    if undecided:
        names = ", ".join(a.name for a in undecided)
        return Decision(Verdict.INCONCLUSIVE, rigor, None, f"assumption undecided: {names}")
    if not (_is_number(measured) and _is_number(bound)):
        return Decision(
            Verdict.INCONCLUSIVE,
            rigor,
            None,
            f"not a finite number: measured={measured!r}, bound={bound!r}",
        )
    assert measured is not None and bound is not None
    if sense == "<=":
        slack = bound - measured
    elif sense == ">=":
        slack = measured - bound
    elif sense == "==":
        slack = -abs(measured - bound)
    else:
        raise ValueError(f"sense={sense!r}: expected '<=', '>=' or '=='")

    if sense == "==":
        if -slack <= band:
            return Decision(Verdict.HOLDS, rigor, slack, f"|measured - bound| = {-slack:.3g} <= {band:.3g}")
    elif slack > band:
        return Decision(Verdict.HOLDS, rigor, slack, f"slack {slack:.6g} > tolerance band {band:.3g}")
    elif slack >= -band:
        if decisive_recheck and recheck is not None:
            return _decisive(recheck, slack, f"slack {slack:.3g} inside the tolerance band ±{band:.3g}")
        return Decision(
            Verdict.INCONCLUSIVE, rigor, slack, f"slack {slack:.3g} inside the tolerance band ±{band:.3g}"
        )

    # An apparent violation: confirm it at the highest rigor available before saying REFUTED.
    if recheck is None:
        return Decision(
            Verdict.REFUTED, rigor, slack, f"violated by {-slack:.6g} (> band {band:.3g}); no exact recheck for this input"
        )
    if decisive_recheck:
        return _decisive(recheck, slack, f"float computation says violated by {-slack:.3g}")
    confirmed, recheck_rigor, why = recheck_outcome(recheck())
    if confirmed is True:
        return Decision(
            Verdict.REFUTED, recheck_rigor, slack, f"violated by {-slack:.6g}; confirmed at rigor {recheck_rigor}"
        )
    if confirmed is False:
        return Decision(
            Verdict.INCONCLUSIVE,
            recheck_rigor,
            slack,
            f"float computation says violated by {-slack:.3g} but the {recheck_rigor} recheck does not confirm it",
        )
    return Decision(
        Verdict.REFUTED, rigor, slack, f"violated by {-slack:.6g}; {why or no_recheck}"
    )


def _decisive(
    recheck: Callable[[], RecheckResult], slack: float, context: str
) -> Decision:
    """The verdict of an exact decision procedure (see ``decisive_recheck`` in :func:`decide`)."""
    violated, recheck_rigor, why = recheck_outcome(recheck())
    if violated is True:
        return Decision(Verdict.REFUTED, recheck_rigor, slack, f"{context}; violated in {recheck_rigor} arithmetic")
    if violated is False:
        return Decision(Verdict.HOLDS, recheck_rigor, slack, f"{context}; holds in {recheck_rigor} arithmetic")
    return Decision(Verdict.INCONCLUSIVE, recheck_rigor, slack,
                    f"{context}; {why or 'the exact recheck was not possible'}")


@dataclass(frozen=True)
class Certificate:
    """A claim checked on one input: the verdict and everything it rests on.

    ``input`` is the serialized input (``{"kind": ..., "data": ...}``, JSON-compatible) from which
    :func:`certificates.replay` recomputes the certificate; ``certify`` stores it once per distinct
    input (a :class:`~certificates._internal.inputs.StoredInput`: the same mapping, held as
    compressed canonical JSON with its SHA-256 ``digest``, one object shared by every certificate
    of the run with that digest). ``artifacts`` holds plot data
    (JSON-compatible arrays as lists) that reports draw from; ``counterexample`` is set for REFUTED.

    Attributes:
        claim: the claim id (``certificates.claims()`` lists them); source: the paper's labels; statement: the claim as
        the paper states it; reading: the precise reading checked; verdict, rigor: the outcome
        and how far it can be trusted; bound, measured, units: the two numbers compared and
        their unit; slack: bound minus measured (positive when the claim holds); reason: the
        verdict rule that applied, in words; assumptions, quantities, solutions: everything
        computed on the way; input: the serialized input; tolerances: the tolerance tier, its
        value and the backend; versions: library versions; elapsed_s: wall time of the check
        in seconds; counterexample: the replayable input of a REFUTED certificate;
        artifacts: plot data; constants: every constant the statement needs and where its
        value came from (:class:`FreeConstant`); reading_of: for a named reading (e.g. a
        ``.corrected`` id), the paper's claim id it reads, else ``None``; relaxes: the
        literal assumptions of ``reading_of`` that this reading relaxes or replaces;
        cost: what the check cost where ``certify`` ran it under budgets (``wall_s``,
        ``peak_rss_mb``, ``peak_private_mb``, the cost model's ``estimate``, the ``limits``
        and which one ``stopped`` it, if any), else ``None``.

    A certificate judges *this input* only (``scope`` in its JSON form says so); what the
    paper's statement is worth is the audit's finding (:mod:`certificates.auditing`).
    """

    claim: str
    source: str
    statement: str
    reading: str
    verdict: Verdict
    rigor: Rigor
    bound: float | None
    measured: float | None
    units: str
    slack: float | None
    reason: str
    assumptions: tuple[Assumption, ...] = ()
    quantities: tuple[Quantity, ...] = ()
    solutions: tuple[SolveRecord, ...] = ()
    input: Mapping[str, Any] = field(default_factory=dict)
    tolerances: Mapping[str, Any] = field(default_factory=dict)
    versions: Mapping[str, str] = field(default_factory=dict)
    elapsed_s: float = 0.0
    counterexample: Mapping[str, Any] | None = None
    artifacts: Mapping[str, Any] = field(default_factory=dict)
    constants: tuple[FreeConstant, ...] = ()
    reading_of: str | None = None
    relaxes: tuple[str, ...] = ()
    cost: Mapping[str, Any] | None = None

    def quantity(self, name: str) -> Quantity:
        """The computed quantity called ``name`` (KeyError naming the ones there are)."""
        for q in self.quantities:
            if q.name == name:
                return q
        raise KeyError(f"{name!r}: this certificate has {[q.name for q in self.quantities]}")

    def __repr__(self) -> str:
        """One line: claim id, verdict, rigor, slack and the reason shortened (the fields stay attributes)."""
        from certificates._internal.display import certificate_repr

        return certificate_repr(self)

    def _repr_html_(self) -> str:
        """A one-row verdict table (the reason in full, escaped) with the statement as its caption."""
        from certificates._internal.display import certificates_html

        return certificates_html([self], caption=self.statement, footer=[f"reading checked: {self.reading}"])

    def _repr_markdown_(self) -> str:
        from certificates._internal.display import certificates_markdown

        return certificates_markdown([self], caption=self.statement, footer=[f"reading checked: {self.reading}"])

    def to_dict(self) -> dict[str, Any]:
        """The JSON form used in ``report.json`` (stable keys, schema ``onnverify.report/1``)."""
        return {
            "claim": self.claim,
            "scope": "this input",
            "reading_of": self.reading_of,
            "relaxes": list(self.relaxes),
            "source": self.source,
            "statement": self.statement,
            "reading": self.reading,
            "verdict": self.verdict.value,
            "rigor": self.rigor.value,
            "bound": _json_number(self.bound),
            "measured": _json_number(self.measured),
            "units": self.units,
            "slack": _json_number(self.slack),
            "reason": self.reason,
            "assumptions": [a.to_dict() for a in self.assumptions],
            "quantities": [q.to_dict() for q in self.quantities],
            "solutions": [s.to_dict() for s in self.solutions],
            "input": dict(self.input),
            "tolerances": dict(self.tolerances),
            "versions": dict(self.versions),
            "elapsed_s": self.elapsed_s,
            "counterexample": None if self.counterexample is None else dict(self.counterexample),
            "artifacts": dict(self.artifacts),
            "constants": [c.to_dict() for c in self.constants],
            "cost": None if self.cost is None else dict(self.cost),
        }


def _is_number(value: Any) -> bool:
    try:
        return value is not None and not isinstance(value, bool) and math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def _json_number(value: Any) -> float | str | None:
    """Finite floats as floats; inf/nan as the strings JSON lacks a literal for."""
    if value is None:
        return None
    value = float(value)
    if math.isfinite(value):
        return value
    return "inf" if value > 0 else ("-inf" if value < 0 else "nan")
