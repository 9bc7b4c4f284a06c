"""Statement-level verdicts: what the audit concludes about the paper's statement of a claim.

A :class:`~certificates.Certificate` judges *one input*. A reader of the audit takes each row as
our verdict on the paper's theorem, so the audit turns certificates into a :class:`Finding` per
claim id, with its own, smaller vocabulary (DESIGN.md, "two levels of verdict"):

- ``REFUTED``: a replayable witness (the canonical input, or one found by a seeded
  :func:`certificates.search`) on which the certificate is REFUTED *and* every literal assumption
  of the claim (:attr:`~certificates.Claim.literal_assumptions`) is checked and met;
- ``PROVED``: the claim's evaluation is a decision procedure for the whole statement
  (:attr:`~certificates.Claim.decides_statement`) and it says HOLDS in exact arithmetic;
- ``NOT REFUTED``: neither; the finding records the canonical verdict, the search budget, its
  seed, the verdict counts and the class of inputs searched. It is never printed as HOLDS: a
  "for all" statement is not shown true because some inputs satisfied it.

A named reading (``reading_of`` set, e.g. a ``.corrected`` id) gets a finding about the reading;
it never refutes the paper's id it reads.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from certificates.core import Certificate, FreeConstant, Rigor, Verdict

__all__ = [
    "AssumptionCheck",
    "Finding",
    "SearchRecord",
    "StatementVerdict",
    "judge_statement",
    "literal_assumption_checks",
]


class StatementVerdict(str, enum.Enum):
    """What the audit concludes about a statement (never HOLDS: see the module docstring)."""

    REFUTED = "REFUTED"
    NOT_REFUTED = "NOT REFUTED"
    PROVED = "PROVED"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class SearchRecord:
    """The seeded counterexample search behind a finding.

    Attributes:
        seed, max_examples: the search's seed and budget (:func:`certificates.search`);
        evaluations: inputs certified (shrinking included); verdicts: count of each
        certificate verdict; space: the class of inputs the claim's strategy draws;
        elapsed_s: wall time in seconds; error: why the search could not run ('' if it ran).
    """

    seed: int
    max_examples: int
    evaluations: int = 0
    verdicts: Mapping[str, int] = field(default_factory=dict)
    space: str = ""
    elapsed_s: float = 0.0
    error: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "max_examples": self.max_examples,
            "evaluations": self.evaluations,
            "verdicts": dict(self.verdicts),
            "space": self.space,
            "elapsed_s": self.elapsed_s,
            "error": self.error,
        }


@dataclass(frozen=True)
class AssumptionCheck:
    """One literal assumption of the claim as checked on the finding's certificate.

    ``holds`` is ``None`` when the certificate does not report it (or could not decide it).
    """

    name: str
    source: str
    holds: bool | None
    witness: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "source": self.source, "holds": self.holds, "witness": self.witness}


@dataclass(frozen=True)
class Finding:
    """The audit's verdict on one claim's statement, with everything it rests on.

    Attributes:
        claim: the claim id; verdict: see :class:`StatementVerdict`; reason: why, in words;
        reading_of, relaxes, relaxation: for a named reading, the paper id it reads and the
        literal assumptions it relaxes (and why); witness_from: ``"canonical"`` or
        ``"search"`` for REFUTED, else ``None``; witness: the REFUTED certificate (replayable);
        canonical_verdict: the certificate verdict on the canonical input;
        assumptions: the literal assumptions as checked on the witness (or, without one, on
        the canonical input); constants: where each constant of the statement came from;
        search: the seeded search, ``None`` when none was needed or asked for.
    """

    claim: str
    verdict: StatementVerdict
    reason: str
    canonical_verdict: Verdict
    reading_of: str | None = None
    relaxes: tuple[str, ...] = ()
    relaxation: str = ""
    witness_from: str | None = None
    witness: Certificate | None = None
    assumptions: tuple[AssumptionCheck, ...] = ()
    constants: tuple[FreeConstant, ...] = ()
    search: SearchRecord | None = None

    @property
    def literal_assumptions_met(self) -> bool | None:
        """``True`` when every literal assumption (but those a reading relaxes) is checked and met
        on the certificate the finding rests on, ``False`` when one fails, ``None`` when one is
        unchecked or the claim lists none."""
        kept = [a for a in self.assumptions if a.name not in self.relaxes]
        if not kept:
            return None
        values = [a.holds for a in kept]
        if any(v is False for v in values):
            return False
        return None if any(v is None for v in values) else True

    def to_dict(self) -> dict[str, Any]:
        return {
            "claim": self.claim,
            "scope": "the paper's statement" if self.reading_of is None else f"a named reading of {self.reading_of}",
            "verdict": self.verdict.value,
            "reason": self.reason,
            "canonical_verdict": self.canonical_verdict.value,
            "reading_of": self.reading_of,
            "relaxes": list(self.relaxes),
            "relaxation": self.relaxation,
            "witness_from": self.witness_from,
            "witness": None if self.witness is None else self.witness.to_dict(),
            "literal_assumptions_met": self.literal_assumptions_met,
            "assumptions": [a.to_dict() for a in self.assumptions],
            "constants": [c.to_dict() for c in self.constants],
            "search": None if self.search is None else self.search.to_dict(),
        }


def literal_assumption_checks(claim: Any, cert: Certificate) -> tuple[AssumptionCheck, ...]:
    """Each of ``claim.literal_assumptions`` as the certificate checked it (``None`` if absent)."""
    by_name = {a.name: a for a in cert.assumptions}
    out = []
    for lit in claim.literal_assumptions:
        checked = by_name.get(lit.name)
        out.append(AssumptionCheck(lit.name, lit.source, None if checked is None else checked.holds,
                                   "" if checked is None else checked.witness))
    return tuple(out)


def _meets_literal(claim: Any, cert: Certificate) -> tuple[bool, str]:
    """Does ``cert`` show every literal assumption of ``claim`` checked and met?

    For a named reading, the literal assumptions it relaxes (``claim.relaxes``) may fail: the
    reading's statement does not assume them. An assumption a claim *adds* (``literal=False``,
    e.g. that a quantity of the bound is finite) only narrows the class; a witness meeting it
    and every literal one still refutes the statement, so it does not disqualify the witness.
    """
    if not claim.literal_assumptions:
        return False, "the claim lists no literal assumptions, so no witness can be shown to meet them"
    relaxed = set(claim.relaxes) if claim.reading_of is not None else set()
    checks = [c for c in literal_assumption_checks(claim, cert) if c.name not in relaxed]
    missing = [c.name for c in checks if c.holds is None]
    failed = [c.name for c in checks if c.holds is False]
    if failed:
        return False, f"literal assumption(s) not met on the witness: {', '.join(failed)}"
    if missing:
        return False, f"literal assumption(s) not checked on the witness: {', '.join(missing)}"
    return True, ""


def judge_statement(
    claim: Any,
    canonical: Certificate,
    searched: Certificate | None = None,
    search: SearchRecord | None = None,
) -> Finding:
    """The statement-level :class:`Finding` of ``claim`` from its canonical certificate and, when a
    search ran, the certificate it returned (its REFUTED witness or its closest call).

    The rules are those of the module docstring; a REFUTED certificate whose witness does not
    show every literal assumption met gives NOT REFUTED, with the reason saying which one.
    """
    common = dict(
        claim=claim.id,
        canonical_verdict=canonical.verdict,
        reading_of=claim.reading_of,
        relaxes=tuple(claim.relaxes),
        relaxation=claim.relaxation,
        search=search,
    )
    notes: list[str] = []
    for source, cert in (("canonical", canonical), ("search", searched)):
        if cert is None or cert.verdict is not Verdict.REFUTED:
            continue
        ok, why = _meets_literal(claim, cert)
        if ok:
            where = "its canonical input" if source == "canonical" else f"an input found by a search (seed {search.seed if search else '?'})"
            return Finding(
                verdict=StatementVerdict.REFUTED,
                reason=f"REFUTED ({cert.rigor.value}) on {where}, which meets every literal assumption: {cert.reason}",
                witness_from=source,
                witness=cert,
                assumptions=literal_assumption_checks(claim, cert),
                constants=tuple(cert.constants),
                **common,
            )
        notes.append(f"the {source} input is REFUTED but does not count against the statement: {why}")
    if (claim.decides_statement and canonical.verdict is Verdict.HOLDS and canonical.rigor is Rigor.EXACT):
        return Finding(
            verdict=StatementVerdict.PROVED,
            reason=f"the evaluation is a decision procedure for the whole statement and holds in exact arithmetic: {canonical.reason}",
            assumptions=literal_assumption_checks(claim, canonical),
            constants=tuple(canonical.constants),
            **common,
        )
    parts = [f"canonical input: {canonical.verdict.value} ({canonical.reason})"]
    if search is None:
        parts.append("no search was run")
    elif search.error:
        parts.append(f"the search could not run: {search.error}")
    else:
        counts = ", ".join(f"{n} {v}" for v, n in search.verdicts.items() if n)
        parts.append(f"no counterexample in a seeded search (seed {search.seed}, {search.max_examples} examples, "
                     f"{search.evaluations} inputs certified: {counts or 'none'}) over {search.space or 'the claim strategy'}")
    return Finding(
        verdict=StatementVerdict.NOT_REFUTED,
        reason="; ".join([*parts, *notes]),
        assumptions=literal_assumption_checks(claim, canonical),
        constants=tuple(canonical.constants),
        **common,
    )


def findings_summary(findings: Sequence[Finding]) -> dict[str, int]:
    """How many findings have each statement verdict (every verdict listed, zeros included)."""
    counts = {v.value: 0 for v in StatementVerdict}
    for f in findings:
        counts[f.verdict.value] += 1
    return counts
