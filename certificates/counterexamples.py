"""Hypothesis-driven counterexample search for one claim.

:func:`search` draws inputs from the claim's ``strategy()``, certifies each one, and lets
hypothesis do what it does well: ``hypothesis.target(-slack)`` steers generation toward the
largest violation, and a REFUTED certificate is raised as a failure so that hypothesis shrinks
it to the simplest input that is still REFUTED. The run is deterministic for a given ``seed``
(no example database, ``derandomize`` off, ``hypothesis.seed(seed)``, and none of the numeric
literals hypothesis would otherwise collect from every loaded module of this project: see
:func:`_only_global_constants`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

from certificates.core import Certificate, Verdict
from certificates.errors import SearchError

__all__ = ["search"]


class _Counterexample(Exception):
    """Raised inside the hypothesis test so that hypothesis shrinks the REFUTED input."""

    def __init__(self, certificate: Certificate) -> None:
        super().__init__(certificate.claim)
        self.certificate = certificate


@dataclass
class _Tally:
    # Mutable on purpose: it lives for one search only and is never handed out.
    evaluations: int = 0
    first_refuted_at: int | None = None
    verdicts: dict[str, int] = field(default_factory=lambda: {v.value: 0 for v in Verdict})
    best: Certificate | None = None
    first: Certificate | None = None
    on_record: Callable[[], None] | None = None

    def record(self, cert: Certificate) -> None:
        self.evaluations += 1
        if self.on_record is not None:
            self.on_record()
        self.verdicts[cert.verdict.value] += 1
        if self.first is None:
            self.first = cert
        if cert.verdict is Verdict.REFUTED and self.first_refuted_at is None:
            self.first_refuted_at = self.evaluations
        if _finite(cert.slack) and (self.best is None or not _finite(self.best.slack) or cert.slack < self.best.slack):
            self.best = cert


@contextmanager
def _live_count(description: str, tally: _Tally, *, enabled: bool) -> Iterator[None]:
    """A rich spinner with the number of inputs certified so far (stderr, terminals only)."""
    if not enabled:
        yield
        return
    from rich.console import Console
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    with Progress(SpinnerColumn(), TextColumn("{task.description}: {task.fields[count]} inputs certified"),
                  TimeElapsedColumn(), console=console, disable=not console.is_terminal, transient=True) as bar:
        task = bar.add_task(description, total=None, count=0)
        tally.on_record = lambda: bar.update(task, count=tally.evaluations)
        try:
            yield
        finally:
            tally.on_record = None


@contextmanager
def _only_global_constants() -> Iterator[None]:
    """Keep hypothesis from drawing the literals of the loaded local modules during a search.

    Recent hypothesis versions mix constants found in the source of every loaded "local" module
    (this project's included) into generation. A seeded search then depends on the numbers written
    anywhere in the code and on which modules happen to be imported: a new literal in the cost
    models turned NS.surgery's seeded search from REFUTED to NOT REFUTED. Hypothesis' own global
    constants stay; the local set is empty for the search and the constant cache is cleared on
    both sides. A hypothesis without that mechanism is left as it is.
    """
    try:
        from hypothesis.internal.conjecture import providers
        from hypothesis.internal.conjecture.providers import Constants
    except ImportError:  # pragma: no cover - an older hypothesis draws no local constants
        yield
        return
    original = getattr(providers, "_get_local_constants", None)
    cache = getattr(providers, "CONSTANTS_CACHE", None)
    if original is None or cache is None:  # pragma: no cover - another hypothesis layout
        yield
        return
    empty = Constants()
    providers._get_local_constants = lambda: empty
    cache.cache.clear()
    try:
        yield
    finally:
        providers._get_local_constants = original
        cache.cache.clear()


def _finite(value: Any) -> bool:
    return value is not None and math.isfinite(float(value))


def _check_positive_int(name: str, value: Any, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SearchError(f"{name}={value!r}: expected an integer >= {minimum}", field=name)
    return value


def search(
    claim_id: str,
    *,
    max_examples: int = 200,
    seed: int = 0,
    target: bool = True,
    shrink: bool = True,
    backend: str = "direct",
    tolerance: Any = "default",
    progress: bool = False,
) -> Certificate:
    """Search the inputs of ``claim_id``'s strategy for a counterexample.

    Args:
        claim_id: a registered claim id.
        max_examples: how many valid inputs hypothesis generates (shrinking comes on top).
        seed: the seed of the run; the same seed gives the same inputs and the same answer.
        target: steer generation toward the largest violation (``hypothesis.target(-slack)``).
        shrink: shrink a counterexample to the simplest input that is still REFUTED (``False``:
            return the first one found, which is what the audit needs and costs no shrinking).
        backend: the QP backend the claim solves with.
        tolerance: a tier name or a ``solvers.Tolerance``.
        progress: show a live count of the inputs certified on stderr (on a terminal only).

    Returns:
        The REFUTED certificate of the simplest counterexample hypothesis shrank to (its
        ``input``/``counterexample`` replay with :func:`certificates.replay`); or, when no
        input refutes the claim, the certificate with the smallest slack seen. Either way
        ``artifacts["search"]`` records the seed, ``max_examples``, how many inputs were
        certified (``evaluations``, shrinking included; ``examples_tried`` before the first
        counterexample), the count of each verdict, and the elapsed time.

    Raises:
        SearchError: bad ``max_examples``/``seed``, or a strategy that yields no valid input.
        UnknownClaim: ``claim_id`` is not registered.
    """
    import hypothesis
    from hypothesis import HealthCheck, Phase, Verbosity, given, settings
    from hypothesis.errors import Unsatisfiable

    from certificates.registry import check, claim, tolerance_value

    the_claim = claim(claim_id)
    _check_positive_int("max_examples", max_examples, minimum=1)
    _check_positive_int("seed", seed, minimum=0)
    tolerance_value(tolerance)
    try:
        strategy = the_claim.strategy()
    except NotImplementedError as err:
        raise SearchError(f"claim {claim_id!r} has no input strategy to search with ({err})", field="claim_id") from err
    tally = _Tally()
    start = time.perf_counter()

    @settings(
        database=None,
        derandomize=False,
        max_examples=max_examples,
        deadline=None,
        phases=(Phase.generate, Phase.target, Phase.shrink) if shrink else (Phase.generate, Phase.target),
        suppress_health_check=list(HealthCheck),
        report_multiple_bugs=False,
        print_blob=False,
        verbosity=Verbosity.quiet,
    )
    @hypothesis.seed(seed)
    @given(strategy)
    def probe(value: Any) -> None:
        cert = check(claim_id, value, backend=backend, tolerance=tolerance)
        tally.record(cert)
        if target and _finite(cert.slack):
            hypothesis.target(-float(cert.slack), label="violation")
        if cert.verdict is Verdict.REFUTED:
            raise _Counterexample(cert)

    found: Certificate | None = None
    try:
        with _live_count(f"search {claim_id}", tally, enabled=progress), _only_global_constants():
            probe()
    except _Counterexample as counterexample:
        found = counterexample.certificate
    except Unsatisfiable as err:
        raise SearchError(
            f"claim {claim_id!r}: its strategy generated no valid input ({err})", field="claim_id"
        ) from err

    result = found or tally.best or tally.first
    if result is None:
        raise SearchError(f"claim {claim_id!r}: no input was certified", field="claim_id")
    record = {
        "seed": seed,
        "max_examples": max_examples,
        "target": target,
        "shrink": shrink,
        "evaluations": tally.evaluations,
        "examples_tried": tally.first_refuted_at or tally.evaluations,
        "verdicts": dict(tally.verdicts),
        "found_counterexample": found is not None,
        "best_slack": None if tally.best is None else float(tally.best.slack),
        "elapsed_s": time.perf_counter() - start,
    }
    return replace(result, artifacts={**dict(result.artifacts), "search": record})
