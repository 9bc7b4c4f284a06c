"""Every applicable claim of the paper certified on a user's scene and loop design.

:func:`certify` asks each registered claim for its input built from the user's
:class:`onnverify.Scene` and/or :class:`onnverify.ortsf.LoopDesign` (``Claim.from_user``),
checks every claim that applies, in parallel across processes (or on a Dask cluster) through
:func:`onnverify.campaign.map_tasks`, and returns a frozen :class:`CertificateSet`: the
certificates, in claim-id order, with the provenance of the inputs and a count by verdict.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import math
import os
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from certificates._internal.tasks import DEFAULT_TIME_LIMIT_S
from certificates.core import Certificate, Verdict
from certificates.errors import CertificateError, ClaimInputError

__all__ = ["DEFAULT_TIME_LIMIT_S", "FAIL_ON", "REPORT_SCHEMA", "CertificateSet", "certify"]

#: The schema tag of ``report.json`` (see :meth:`CertificateSet.to_dict`).
REPORT_SCHEMA = "onnverify.report/1"

#: ``--fail-on`` levels: the verdicts that make a run fail at each level.
FAIL_ON: Mapping[str, frozenset[Verdict]] = {
    "refuted": frozenset({Verdict.REFUTED}),
    "inconclusive": frozenset({Verdict.REFUTED, Verdict.INCONCLUSIVE}),
}


@dataclass(frozen=True)
class CertificateSet:
    """Certificates of one run (``certify``, ``audit`` or ``search``) and where their inputs came from.

    Attributes:
        certificates: one per claim checked, sorted by claim id.
        kind: ``"certify"``, ``"audit"`` or ``"search"``.
        provenance: the inputs' origin: ``scene_file``/``design_file`` (paths, ``None`` for an
            in-memory object) with their SHA-256, scene and design names, the backend,
            tolerance, and the UTC time of the run.
        not_applicable: ids of registered claims whose ``from_user`` returned ``None``.
        elapsed_s: wall-clock time of the whole run, in seconds.
        explanation: an optional explainability trace (``onnverify.explain``) the report renders.
        findings: for an audit, one statement-level :class:`certificates.findings.Finding` per
            claim id (REFUTED / NOT REFUTED / PROVED: what the audit concludes about the
            paper's statement, as opposed to the certificates, which judge one input each).
    """

    certificates: tuple[Certificate, ...]
    kind: str = "certify"
    provenance: Mapping[str, Any] = field(default_factory=dict)
    not_applicable: tuple[str, ...] = ()
    elapsed_s: float = 0.0
    explanation: Mapping[str, Any] | None = None
    findings: tuple[Any, ...] = ()

    def finding(self, claim_id: str) -> Any:
        """The statement-level finding of ``claim_id`` (KeyError naming the ids there are)."""
        for f in self.findings:
            if f.claim == claim_id:
                return f
        raise KeyError(f"{claim_id!r}: this set has findings for {[f.claim for f in self.findings]}")

    @property
    def findings_summary(self) -> dict[str, int]:
        """How many findings have each statement verdict (empty for a set without findings)."""
        if not self.findings:
            return {}
        from certificates.findings import findings_summary

        return findings_summary(self.findings)

    def __iter__(self) -> Iterator[Certificate]:
        return iter(self.certificates)

    def __repr__(self) -> str:
        """Counts by verdict, then one short line per certificate (the first eight)."""
        from certificates._internal.display import set_repr

        return set_repr(self)

    def _display_parts(self) -> tuple[str, list[str]]:
        counts = ", ".join(f"{n} {v}" for v, n in self.summary.items() if n)
        caption = f"{self.kind}: {len(self.certificates)} certificates" + (f" ({counts})" if counts else "")
        footer = [f"not applicable: {', '.join(self.not_applicable)}"] if self.not_applicable else []
        names = [f"{k} {self.provenance[k]}" for k in ("scene_name", "design_name", "backend", "tolerance") if self.provenance.get(k)]
        return caption, footer + ([f"inputs: {'; '.join(names)}"] if names else [])

    def _repr_html_(self) -> str:
        """The verdict table: one row per certificate with its reason (every cell escaped)."""
        from certificates._internal.display import certificates_html

        caption, footer = self._display_parts()
        return certificates_html(self.certificates, caption=caption, footer=footer)

    def _repr_markdown_(self) -> str:
        from certificates._internal.display import certificates_markdown

        caption, footer = self._display_parts()
        return certificates_markdown(self.certificates, caption=caption, footer=footer)

    def __len__(self) -> int:
        return len(self.certificates)

    @property
    def claim_ids(self) -> tuple[str, ...]:
        """The ids of the certified claims, in order."""
        return tuple(c.claim for c in self.certificates)

    def certificate(self, claim_id: str) -> Certificate:
        """The certificate of ``claim_id`` (KeyError naming the ids there are)."""
        for cert in self.certificates:
            if cert.claim == claim_id:
                return cert
        raise KeyError(f"{claim_id!r}: this set certifies {list(self.claim_ids)}")

    @property
    def summary(self) -> dict[str, int]:
        """How many certificates have each verdict (every verdict listed, zeros included)."""
        counts = {v.value: 0 for v in Verdict}
        for cert in self.certificates:
            counts[cert.verdict.value] += 1
        return counts

    def failing(self, fail_on: str | None) -> tuple[Certificate, ...]:
        """The certificates that fail a run at level ``fail_on`` (see :data:`FAIL_ON`):
        ``"refuted"`` fails on REFUTED, ``"inconclusive"`` on REFUTED or INCONCLUSIVE."""
        if fail_on is None:
            return ()
        try:
            verdicts = FAIL_ON[fail_on]
        except KeyError:
            raise CertificateError(
                f"fail_on={fail_on!r}: expected one of {sorted(FAIL_ON)} or None", field="fail_on"
            ) from None
        return tuple(c for c in self.certificates if c.verdict in verdicts)

    def with_explanation(self, trace: Any) -> CertificateSet:
        """This set with an explainability trace attached (an ``onnverify.explain``
        ``ReasoningTrace`` or ``FrameExplanation``, or its ``to_dict()``), which the reports render."""
        data = trace.to_dict() if hasattr(trace, "to_dict") else trace
        if not isinstance(data, Mapping):
            raise CertificateError(
                f"trace: expected an onnverify.explain trace or a mapping, got {type(trace).__name__}", field="trace"
            )
        return replace(self, explanation=dict(data))

    def to_dict(self) -> dict[str, Any]:
        """The JSON form written to ``report.json`` (schema :data:`REPORT_SCHEMA`).

        An input larger than :data:`certificates._internal.inputs.INLINE_INPUT_BYTES` appears
        once, under ``inputs[digest]`` (``{"data", "kind"}``); each certificate that uses it
        (and a REFUTED one's ``counterexample``) carries ``{"kind", "digest", "bytes"}``. Smaller
        inputs stay inline, with their digest."""
        out: dict[str, Any] = {}
        for key, value in self.json_items({}):
            if key == "certificates":
                value = list(value)
            elif key == "inputs":
                value = {digest: {"data": stored.data(), "kind": stored.kind} for digest, stored in value.items()}
            out[key] = value
        return out

    def json_items(self, table: dict[str, Any]) -> Iterator[tuple[str, Any]]:
        """The top-level ``(key, value)`` pairs of :meth:`to_dict`, in order, for a writer that
        streams them: ``certificates`` is an iterator of certificate dicts that files each large
        input into ``table`` (digest -> :class:`~certificates._internal.inputs.StoredInput`) as
        it goes, and the last pair is ``("inputs", table)``, complete once ``certificates`` is
        consumed."""
        from certificates._internal.inputs import certificate_json

        yield "schema", REPORT_SCHEMA
        yield "kind", self.kind
        yield "provenance", dict(self.provenance)
        yield "summary", self.summary
        yield "not_applicable", list(self.not_applicable)
        yield "elapsed_s", self.elapsed_s
        yield "certificates", (certificate_json(c, table) for c in self.certificates)
        yield "explanation", None if self.explanation is None else dict(self.explanation)
        yield "findings_summary", self.findings_summary
        yield "findings", [f.to_dict() for f in self.findings]
        yield "inputs", table


def _file_provenance(prefix: str, value: Any) -> dict[str, Any]:
    if isinstance(value, (str, os.PathLike)):
        path = Path(value)
        return {
            f"{prefix}_file": str(path),
            f"{prefix}_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        }
    return {f"{prefix}_file": None, f"{prefix}_sha256": None}


def _load_scene(scene: Any) -> Any:
    if not isinstance(scene, (str, os.PathLike)):
        return scene
    from onnverify.scene import Scene

    return Scene.from_file(scene)


def _load_design(design: Any) -> Any:
    if design is None or not isinstance(design, (str, os.PathLike)):
        return design
    from onnverify.ortsf import LoopDesign

    return LoopDesign.from_file(design)


def _name_of(value: Any) -> str | None:
    name = getattr(value, "name", None)
    return None if name is None else str(name)


def _selected(claims: Iterable[str] | None) -> list[Any]:
    from certificates.registry import claim as get_claim
    from certificates.registry import claims as all_claims

    if claims is None:
        return all_claims()
    if isinstance(claims, str):
        raise ClaimInputError(
            f"claims={claims!r}: expected a list of claim ids, got a single string (write [{claims!r}])",
            field="claims",
        )
    chosen = [get_claim(cid) for cid in claims]  # UnknownClaim names the bad id
    return sorted({c.id: c for c in chosen}.values(), key=lambda c: c.id)


def run_tasks(
    worker: Any,
    tasks: Sequence[Any],
    *,
    description: str,
    max_workers: int | None,
    scheduler: str | None,
    client: Any,
    progress: bool,
) -> list[Certificate]:
    """Run ``worker`` over ``tasks`` with :func:`onnverify.campaign.map_tasks`."""
    from onnverify.campaign import map_tasks

    if not tasks:
        return []
    return map_tasks(
        worker,
        tasks,
        scheduler=scheduler,
        client=client,
        max_workers=max_workers,
        progress=description if progress else None,
    )


@contextmanager
def _memory_budget_env(budget_bytes: float) -> Iterator[None]:
    key = "ONNVERIFY_MAX_MEMORY_GB"
    before = os.environ.get(key)
    os.environ[key] = repr(budget_bytes / 2**30)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = before


def _positive(value: Any, field: str, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise CertificateError(f"{field}={value!r}: expected a positive number of {unit} (or None)", field=field)
    return float(value)


def certify(
    scene: Any,
    *,
    design: Any = None,
    claims: Iterable[str] | None = None,
    backend: str = "direct",
    tolerance: Any = "default",
    max_workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    progress: bool = True,
    time_limit_s: float | None = DEFAULT_TIME_LIMIT_S,
    max_memory_gb: float | None = None,
) -> CertificateSet:
    """Certify every claim that applies to ``scene`` (and ``design``), in parallel, within budgets.

    Each claim first gets an estimate of its memory and time from the size of the input
    (``n`` nodes, ``m`` edges, ``q`` cycles; :mod:`certificates._internal.costs`); a claim
    whose memory estimate exceeds its share of the memory budget is INCONCLUSIVE up front, with the estimate, the size and the budget in its reason. The
    others run longest-first, each in a process of its own that is killed when it passes
    ``time_limit_s`` or allocates more than ``max_memory_gb / workers`` (INCONCLUSIVE, naming
    the limit hit); every certificate records its ``cost`` (wall time, peak memory, estimate).

    Args:
        scene: an :class:`onnverify.Scene`, or the path of a JSON scene file; ``None`` when
            only a design is certified.
        design: an :class:`onnverify.ortsf.LoopDesign`, or the path of a JSON design file.
        claims: the claim ids to consider (default: every registered claim).
        backend: the QP backend the claims solve with (``"direct"``, ``"osqp"``, ...).
        tolerance: a tier name (``"low"``, ``"default"``, ``"high"``) or a ``solvers.Tolerance``.
        max_workers: processes of the local pool (``1``: one claim at a time).
        scheduler: address ``"tcp://HOST:PORT"`` of a Dask scheduler to run on instead.
        client: a ``distributed.Client`` to run on instead.
        progress: draw a progress bar on stderr (when it is a terminal).
        time_limit_s: wall seconds one claim may run (default :data:`DEFAULT_TIME_LIMIT_S`);
            ``None``: no limit.
        max_memory_gb: memory budget of the run in GiB, shared by the claims running at once
            (on Dask: per worker); default ``ONNVERIFY_MAX_MEMORY_GB`` or half the machine's
            memory. It also bounds the scene loader.

    Returns:
        A :class:`CertificateSet` with one certificate per claim whose ``from_user(scene,
        design)`` returned an input; the other ids are listed in ``not_applicable``. A claim
        whose input cannot be built from the user's data, whose computation crashes, or that
        does not fit the budgets gets an INCONCLUSIVE certificate that says why (never HOLDS).
        Limits are enforced where ``os.fork`` and ``/proc`` exist (Linux); elsewhere only the
        up-front estimate applies.
    """
    from certificates._internal.costs import InputSize, applies, estimate, input_absent
    from certificates._internal.tasks import Limits, UserClaimTask, refused_up_front, run_user_claim_task
    from certificates.registry import tolerance_value
    from onnverify._internal.budget import memory_budget_bytes
    from onnverify.campaign import default_workers
    from onnverify.errors import TaskFailedError

    if scene is None and design is None:
        raise ClaimInputError("scene=None and design=None: give a scene, a loop design, or both", field="scene")
    tolerance_value(tolerance)  # reject a bad tolerance before any work
    limit_s = None if time_limit_s is None else _positive(time_limit_s, "time_limit_s", "seconds")
    if max_memory_gb is not None:
        budget_bytes = _positive(max_memory_gb, "max_memory_gb", "GiB") * 2**30
    else:
        budget_bytes = memory_budget_bytes()
    start = time.perf_counter()
    # Load first: the loaders' errors name the file and the field; only then hash the files.
    with _memory_budget_env(budget_bytes):  # the loaders' check_memory reads the same budget
        scene_obj = _load_scene(scene)
        design_obj = _load_design(design)
    provenance = {**_file_provenance("scene", scene), **_file_provenance("design", design)}
    provenance.update(
        scene_name=_name_of(scene_obj),
        design_name=_name_of(design_obj),
        backend=backend,
        tolerance=tolerance if isinstance(tolerance, (str, int, float)) else repr(tolerance),
        created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    )
    size = InputSize.of(scene_obj, design_obj)
    selected = _selected(claims)
    distributed = scheduler is not None or client is not None
    workers = 1 if distributed else max(1, min(default_workers() if max_workers is None else max_workers,
                                               len(selected) or 1))
    limits = Limits(limit_s, budget_bytes / workers, budget_bytes, workers)
    provenance.update(size={"nodes": size.nodes, "edges": size.edges, "cycles": size.cycles,
                            "state_dim": size.state_dim}, budgets=limits.to_dict())

    tasks: list[UserClaimTask] = []
    early: list[Certificate] = []
    not_applicable: list[str] = []
    for the_claim in selected:
        if input_absent(the_claim.id, has_scene=scene_obj is not None, has_design=design_obj is not None):
            not_applicable.append(the_claim.id)
            continue
        task = UserClaimTask(the_claim.id, scene_obj, design_obj, backend, tolerance, limits, size,
                             estimate(the_claim.id, size))
        refused = refused_up_front(the_claim, task)
        if refused is None:
            tasks.append(task)
        elif applies(the_claim.id, size):
            early.append(refused)
        else:
            not_applicable.append(the_claim.id)
    # Longest first (then the largest), so that the pool does not end waiting on one slow claim.
    tasks.sort(key=lambda t: (-t.estimate.time_s, -t.estimate.memory_bytes, t.claim_id))
    try:
        outcomes = run_tasks(
            run_user_claim_task,
            tasks,
            description="certify",
            max_workers=max_workers,
            scheduler=scheduler,
            client=client,
            progress=progress,
        )
    except TaskFailedError:
        # A task never raises, so a worker of the pool was killed from outside (the kernel's OOM
        # killer): the claims run again one at a time here, each in its own process under the
        # same limits, rather than the run ending without a report.
        outcomes = [run_user_claim_task(t) for t in tasks]
    done = [o.certificate for o in outcomes if o.certificate is not None]
    not_applicable += [o.claim_id for o in outcomes if o.certificate is None]
    certificates = tuple(sorted([*done, *early], key=lambda c: c.claim))
    return CertificateSet(
        certificates=certificates,
        kind="certify",
        provenance=provenance,
        not_applicable=tuple(sorted(not_applicable)),
        elapsed_s=time.perf_counter() - start,
    )
