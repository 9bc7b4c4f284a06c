"""The picklable per-claim tasks that :func:`certificates.certify` and :func:`certificates.audit`
hand to :func:`onnverify.campaign.map_tasks`, and the INCONCLUSIVE certificate a task returns
when its claim cannot even be run.

A task never raises: a claim that crashes is reported as INCONCLUSIVE with the exception named
(never HOLDS), so that one broken claim does not hide the verdicts of the others.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from certificates.core import Certificate, Rigor, Verdict

__all__ = ["CertifyTask", "StatementTask", "inconclusive_certificate", "run_audit_task", "run_certify_task", "run_statement_task"]


@dataclass(frozen=True)
class CertifyTask:
    """One claim to check: its id, the encoded input (``None`` for the claim's canonical input),
    backend and tolerance."""

    claim_id: str
    encoded: Mapping[str, Any] | None
    backend: str
    tolerance: Any


def _describe(err: BaseException) -> str:
    where = traceback.extract_tb(err.__traceback__)
    tail = f" (at {where[-1].filename.rsplit('/', 1)[-1]}:{where[-1].lineno})" if where else ""
    return f"{type(err).__name__}: {err}{tail}"


def inconclusive_certificate(
    claim: Any,
    reason: str,
    *,
    encoded: Mapping[str, Any] | None = None,
    backend: str = "direct",
    tolerance: Any = "default",
    elapsed_s: float = 0.0,
) -> Certificate:
    """An INCONCLUSIVE certificate for ``claim`` that says ``reason`` (no computation behind it)."""
    from certificates.claim import _versions, tolerance_value

    try:
        tol_value: float | None = tolerance_value(tolerance)
    except Exception:  # noqa: BLE001 - the reason already says what went wrong
        tol_value = None
    return Certificate(
        claim=claim.id,
        source=claim.source,
        statement=claim.statement,
        reading=claim.reading,
        verdict=Verdict.INCONCLUSIVE,
        rigor=Rigor.NUMERICAL,
        bound=None,
        measured=None,
        units=claim.units,
        slack=None,
        reason=reason,
        input={"kind": claim.input_kind, "data": None if encoded is None else dict(encoded)},
        tolerances={
            "tolerance": tolerance if isinstance(tolerance, (str, int, float)) else repr(tolerance),
            "value": tol_value,
            "backend": backend,
        },
        versions=_versions(),
        elapsed_s=elapsed_s,
    )


def _check(the_claim: Any, value: Any, task: CertifyTask, encoded: Mapping[str, Any] | None) -> Certificate:
    from certificates.claim import check

    start = time.perf_counter()
    try:
        return check(task.claim_id, value, backend=task.backend, tolerance=task.tolerance)
    except Exception as err:  # noqa: BLE001 - a crashing claim is INCONCLUSIVE, never HOLDS
        return inconclusive_certificate(
            the_claim,
            f"the claim's computation raised {_describe(err)}",
            encoded=encoded,
            backend=task.backend,
            tolerance=task.tolerance,
            elapsed_s=time.perf_counter() - start,
        )


def run_certify_task(task: CertifyTask) -> Certificate:
    """Decode the task's input and check its claim on it."""
    from certificates.claim import claim

    the_claim = claim(task.claim_id)
    try:
        value = the_claim.decode(task.encoded)
    except Exception as err:  # noqa: BLE001 - an undecodable input is reported, not raised
        return inconclusive_certificate(
            the_claim,
            f"the input built from the scene/design could not be decoded: {_describe(err)}",
            encoded=task.encoded,
            backend=task.backend,
            tolerance=task.tolerance,
        )
    return _check(the_claim, value, task, task.encoded)


def run_audit_task(task: CertifyTask) -> Certificate:
    """Build the claim's canonical input and check the claim on it."""
    from certificates.claim import claim

    the_claim = claim(task.claim_id)
    start = time.perf_counter()
    try:
        value = the_claim.canonical_input()
        encoded = the_claim.encode(value)
    except Exception as err:  # noqa: BLE001 - every id must appear in the audit, with the reason
        return inconclusive_certificate(
            the_claim,
            f"canonical input could not be built: {_describe(err)}",
            backend=task.backend,
            tolerance=task.tolerance,
            elapsed_s=time.perf_counter() - start,
        )
    return _check(the_claim, value, task, encoded)


@dataclass(frozen=True)
class StatementTask:
    """One claim to audit: its canonical input, then (unless it is already decided) a seeded
    search of ``search_examples`` inputs (0: no search)."""

    claim_id: str
    backend: str
    tolerance: Any
    search_examples: int
    seed: int


def run_statement_task(task: StatementTask) -> tuple[Certificate, Certificate | None, Any]:
    """Certify the canonical input and, when the statement is not yet refuted or proved by it,
    search for a counterexample. Returns ``(canonical, searched, search_record)``; never raises
    (a crashing search is recorded in the record's ``error``)."""
    from certificates.claim import claim
    from certificates.findings import SearchRecord, judge_statement
    from certificates.findings import StatementVerdict as SV
    from certificates.search import search

    canonical = run_audit_task(CertifyTask(task.claim_id, None, task.backend, task.tolerance))
    the_claim = claim(task.claim_id)
    if task.search_examples <= 0 or judge_statement(the_claim, canonical).verdict is not SV.NOT_REFUTED:
        return canonical, None, None
    start = time.perf_counter()
    try:
        # no shrinking: the statement needs a witness, not the simplest one (shrinking cost NS.surgery
        # ~500 evaluations); `onnverify search` still shrinks
        found = search(task.claim_id, max_examples=task.search_examples, seed=task.seed,
                       backend=task.backend, tolerance=task.tolerance, shrink=False)
    except Exception as err:  # noqa: BLE001 - a crashing search is reported on the finding, not raised
        record = SearchRecord(task.seed, task.search_examples, space=the_claim.search_space,
                              elapsed_s=time.perf_counter() - start, error=_describe(err))
        return canonical, None, record
    info = dict(found.artifacts.get("search", {}))
    record = SearchRecord(
        seed=task.seed,
        max_examples=task.search_examples,
        evaluations=int(info.get("evaluations", 0)),
        verdicts=dict(info.get("verdicts", {})),
        space=the_claim.search_space,
        elapsed_s=time.perf_counter() - start,
    )
    return canonical, found, record
