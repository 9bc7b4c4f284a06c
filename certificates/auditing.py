"""The paper audited: every registered claim judged on its canonical input and by a seeded search.

Two levels of verdict (DESIGN.md). Each claim is first certified on its ``canonical_input()``:
the paper's own numeric example where the paper gives one (``P.delay_example`` uses
``ln(2.5)/(1.2 x 0.8)``), otherwise a small input of the kind the claim is about, built to
exercise it. Those certificates judge one input each. The audit then judges the *statement*:
when the canonical input neither refutes it (with every literal assumption met) nor proves it
(a decision procedure for the whole class), a seeded :func:`certificates.search` over the claim's
strategy looks for a counterexample. The result is one :class:`certificates.findings.Finding` per
claim id: REFUTED (a replayable witness meeting every literal assumption), PROVED, or NOT REFUTED
with the search budget, seed and input class. NOT REFUTED is never shown as HOLDS.

Every registered id appears in the audit: a claim whose canonical input cannot be built, or whose
computation crashes, gets an INCONCLUSIVE certificate saying why (and a NOT REFUTED finding).
"""

from __future__ import annotations

import datetime as _dt
import time
from collections.abc import Iterable
from typing import Any

from certificates.certification import CertificateSet, _selected, run_tasks
from certificates.errors import ClaimInputError

__all__ = ["DEFAULT_SEARCH_EXAMPLES", "DEFAULT_SEARCH_SEED", "audit"]

#: The audit's default search budget per claim and its seed (the README's findings use these).
DEFAULT_SEARCH_EXAMPLES = 30
DEFAULT_SEARCH_SEED = 0


def audit(
    *,
    claims: Iterable[str] | None = None,
    backend: str = "direct",
    tolerance: Any = "default",
    search_examples: int = DEFAULT_SEARCH_EXAMPLES,
    seed: int = DEFAULT_SEARCH_SEED,
    max_workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    progress: bool = True,
) -> CertificateSet:
    """Judge each claim (default: every registered one): its canonical certificate, then a seeded
    search where the canonical input does not already decide the statement.

    Args:
        claims: claim ids to audit (default: all).
        backend, tolerance: the QP backend and tolerance tier of every solve.
        search_examples: the search budget per claim (valid inputs hypothesis generates;
            shrinking comes on top); ``0`` runs no search, and the findings then say so.
        seed: the search seed; the same seed gives the same inputs and the same findings.
        max_workers, scheduler, client, progress: as in :func:`certificates.certify` (the
            local process pool, a Dask scheduler address or client, a progress bar).

    Returns:
        A :class:`CertificateSet` of kind ``"audit"`` with exactly one certificate per claim id
        (on its canonical input) and one finding per claim id (``findings``).
    """
    from certificates._internal.tasks import StatementTask, run_statement_task
    from certificates.registry import claim as get_claim
    from certificates.registry import tolerance_value
    from certificates.findings import judge_statement

    tolerance_value(tolerance)
    for name, value in (("search_examples", search_examples), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ClaimInputError(f"{name}={value!r}: expected an integer >= 0", field=name)
    start = time.perf_counter()
    selected = _selected(claims)
    tasks = [StatementTask(c.id, backend, tolerance, search_examples, seed) for c in selected]
    done = run_tasks(
        run_statement_task,
        tasks,
        description="audit",
        max_workers=max_workers,
        scheduler=scheduler,
        client=client,
        progress=progress,
    )
    findings = tuple(
        sorted((judge_statement(get_claim(canonical.claim), canonical, searched, record)
                for canonical, searched, record in done), key=lambda f: f.claim)
    )
    provenance = {
        "scene_file": None,
        "design_file": None,
        "inputs": "canonical_input() of each claim, then a seeded search where it does not decide the statement",
        "search_examples": search_examples,
        "search_seed": seed,
        "backend": backend,
        "tolerance": tolerance if isinstance(tolerance, (str, int, float)) else repr(tolerance),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    return CertificateSet(
        certificates=tuple(sorted((canonical for canonical, _, _ in done), key=lambda c: c.claim)),
        kind="audit",
        provenance=provenance,
        elapsed_s=time.perf_counter() - start,
        findings=findings,
    )
