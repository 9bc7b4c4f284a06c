"""The picklable per-claim tasks that :func:`certificates.certify` and :func:`certificates.audit`
hand to :func:`onnverify.campaign.map_tasks`, and the INCONCLUSIVE certificate a task returns
when its claim cannot even be run.

A task never raises: a claim that crashes is reported as INCONCLUSIVE with the exception named
(never HOLDS), so that one broken claim does not hide the verdicts of the others.

:func:`run_user_claim_task` (what ``certify`` runs) goes further: the claim runs in a child
process forked for it (where ``os.fork`` and ``/proc`` exist: Linux), which the task's process
watches and kills with SIGKILL when it passes the time limit or allocates more than its share
of the memory budget (its private memory, read from ``/proc/PID/smaps_rollup`` every
:data:`POLL_S`; an address-space limit, ``RLIMIT_AS``, stops a single huge allocation at
once). The claim then gets an INCONCLUSIVE certificate naming the limit it hit and the size of
the input; the other claims go on. Every certificate records its cost: wall time, peak memory
and the estimate of :mod:`certificates._internal.costs`.
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import struct
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

from certificates._internal.costs import ClaimCost, InputSize
from certificates.core import Certificate, Rigor, Verdict

__all__ = [
    "DEFAULT_TIME_LIMIT_S",
    "POLL_S",
    "CertifyTask",
    "ClaimOutcome",
    "Limits",
    "StatementTask",
    "UserClaimTask",
    "inconclusive_certificate",
    "refused_up_front",
    "run_audit_task",
    "run_certify_task",
    "run_statement_task",
    "run_user_claim_task",
]

#: Default wall-time limit of one claim in ``certify``, in seconds: far above what a claim
#: needs on a scene of 10^4 edges (the goal is the whole run within 2 minutes), low enough
#: that a claim that has gone super-linear is stopped and named within minutes.
DEFAULT_TIME_LIMIT_S = 300.0
#: Seconds between two looks at a claim process's memory and clock.
POLL_S = 0.05
#: What a claim process sends before its pickled result: peak RSS, CPU seconds, private bytes.
_HEADER = "<ddd"
_MIB = 2.0**20
_GIB = 2.0**30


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
    import importlib

    from certificates.registry import tolerance_value

    registry = importlib.import_module("certificates.registry")  # the module (the package's attribute is a function)

    if registry._VERSIONS is None:  # read once per process (importlib.metadata is slow: ~0.1 s)
        registry._VERSIONS = registry._versions()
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
        versions=dict(registry._VERSIONS),
        elapsed_s=elapsed_s,
    )


def _check(the_claim: Any, value: Any, task: CertifyTask, encoded: Mapping[str, Any] | None) -> Certificate:
    from certificates.registry import check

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
    from certificates.registry import claim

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
    from certificates.registry import claim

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
    from certificates.registry import claim
    from certificates.findings import SearchRecord, judge_statement
    from certificates.findings import StatementVerdict as SV
    from certificates.counterexamples import search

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


# --------------------------------------------------------------------------- certify under limits


@dataclass(frozen=True)
class Limits:
    """What one claim of a ``certify`` run may use.

    Attributes:
        time_limit_s: wall seconds before the claim's process is killed (``None``: no limit).
        claim_memory_bytes: bytes the claim may allocate beyond what its process inherits:
            ``memory_budget_bytes / workers``.
        memory_budget_bytes: the whole run's budget (``--max-memory-gb``).
        workers: how many claims run at once (the budget's divisor).
    """

    time_limit_s: float | None
    claim_memory_bytes: float
    memory_budget_bytes: float
    workers: int = 1

    def memory_text(self) -> str:
        """``"1.00 GiB a claim may use (--max-memory-gb 2 shared by 2 concurrent claims)"``."""
        share = f" shared by {self.workers} concurrent claims" if self.workers > 1 else ""
        return (f"{self.claim_memory_bytes / _GIB:.3g} GiB a claim may use "
                f"(--max-memory-gb {self.memory_budget_bytes / _GIB:.3g}{share})")

    def to_dict(self) -> dict[str, Any]:
        """The JSON form kept in a certificate's ``cost.limits``."""
        return {"time_limit_s": self.time_limit_s, "memory_limit_mb": round(self.claim_memory_bytes / _MIB, 3),
                "max_memory_gb": round(self.memory_budget_bytes / _GIB, 6), "workers": self.workers}


@dataclass(frozen=True, repr=False)
class UserClaimTask:
    """One claim to certify on the user's scene and design, under ``limits``; ``size`` and
    ``estimate`` are the input's sizes and the claim's cost model there."""

    claim_id: str
    scene: Any
    design: Any
    backend: str
    tolerance: Any
    limits: Limits
    size: InputSize
    estimate: ClaimCost

    def __repr__(self) -> str:  # never the whole scene (an error message must stay short)
        return f"UserClaimTask({self.claim_id!r}, {self.size.describe()})"


@dataclass(frozen=True)
class ClaimOutcome:
    """What a :class:`UserClaimTask` gives back: the certificate, or ``None`` when the claim's
    ``from_user`` found it not applicable."""

    claim_id: str
    certificate: Certificate | None


def _cost(estimate: ClaimCost, limits: Limits, *, wall_s: float, peak_rss_bytes: float | None,
          peak_private_bytes: float | None, stopped: str | None, isolated: bool,
          cpu_s: float | None = None) -> dict[str, Any]:
    def mb(value: float | None) -> float | None:
        return None if value is None else round(max(0.0, float(value)) / _MIB, 3)

    return {
        "wall_s": round(max(0.0, wall_s), 6),
        "cpu_s": None if cpu_s is None else round(max(0.0, cpu_s), 6),
        "peak_rss_mb": mb(peak_rss_bytes),
        "peak_private_mb": mb(peak_private_bytes),
        "estimate": estimate.to_dict(),
        "limits": limits.to_dict(),
        "stopped": stopped,
        "isolated": isolated,
    }


def refused_up_front(the_claim: Any, task: UserClaimTask) -> Certificate | None:
    """The INCONCLUSIVE certificate of a claim whose memory estimate exceeds its share of the
    budget, before anything is built; ``None`` when it may run. (Time estimates only order the
    claims: an exact recheck with a size cap makes them upper bounds far above the truth, so a
    claim is stopped at the time limit, never refused by its time estimate.)"""
    est, limits, size = task.estimate, task.limits, task.size
    if est.memory_bytes <= limits.claim_memory_bytes:
        return None
    why = (f"the cost model estimates {est.memory_bytes / _GIB:.3g} GiB ({est.dominant}), over the "
           f"{limits.memory_text()}")
    cert = inconclusive_certificate(
        the_claim,
        f"{the_claim.id} not run on this input ({size.describe()}): {why}. Raise the budget to run it.",
        backend=task.backend, tolerance=task.tolerance,
    )
    return replace(cert, cost=_cost(est, limits, wall_s=0.0, peak_rss_bytes=None, peak_private_bytes=None,
                                    stopped="estimate", isolated=False))


def _over_memory_reason(the_claim: Any, task: UserClaimTask, used: str, err: BaseException | None = None) -> str:
    from onnverify.errors import OverBudgetError

    if isinstance(err, OverBudgetError):
        # a size limit the claim's code states, not the memory budget of this run
        return (f"{the_claim.id} not run on this input ({task.size.describe()}): {used} (a size limit of the claim, "
                f"whatever --max-memory-gb)")
    return (f"{the_claim.id} stopped at the memory budget on this input ({task.size.describe()}): {used}, over the "
            f"{task.limits.memory_text()}; its cost model estimated {task.estimate.memory_bytes / _GIB:.3g} GiB "
            f"({task.estimate.dominant})")


def _claim_body(task: UserClaimTask) -> ClaimOutcome:
    """Build the claim's input from the user's data and check it (what the child process runs)."""
    from certificates.registry import check
    from certificates.registry import claim as get_claim

    the_claim = get_claim(task.claim_id)

    def inconclusive(reason: str, encoded: Mapping[str, Any] | None = None) -> ClaimOutcome:
        return ClaimOutcome(task.claim_id, inconclusive_certificate(
            the_claim, reason, encoded=encoded, backend=task.backend, tolerance=task.tolerance))

    try:
        value = the_claim.from_user(scene=task.scene, design=task.design)
        if value is None:
            return ClaimOutcome(task.claim_id, None)
        encoded = the_claim.encode(value)
    except MemoryError as err:
        return inconclusive(_over_memory_reason(the_claim, task, f"building its input raised {_describe(err)}", err))
    except Exception as err:  # noqa: BLE001 - reported as INCONCLUSIVE with the reason
        return inconclusive(f"its input could not be built from this scene/design: {type(err).__name__}: {err}")
    try:
        return ClaimOutcome(task.claim_id, check(task.claim_id, value, backend=task.backend, tolerance=task.tolerance))
    except MemoryError as err:
        return inconclusive(_over_memory_reason(the_claim, task, f"its computation raised {_describe(err)}", err),
                            encoded)
    except Exception as err:  # noqa: BLE001 - a crashing claim is INCONCLUSIVE, never HOLDS
        return inconclusive(f"the claim's computation raised {_describe(err)}", encoded)


def _stored_outcome(outcome: ClaimOutcome) -> ClaimOutcome:
    """The outcome with its certificate's input (and a REFUTED one's counterexample, the same
    input) serialized once as a :class:`~certificates._internal.inputs.StoredInput`: done in
    the claim's process, so that what travels back and what the parent keeps is one compressed
    canonical text per distinct input, never the decoded lists (certificates of one run that
    share an input then share one stored object)."""
    from certificates._internal.inputs import store_input

    cert = outcome.certificate
    if cert is None:
        return outcome
    try:
        stored = store_input(cert.input)
        counter = cert.counterexample
        if counter is not None:
            same = counter.get("kind") == cert.input.get("kind") and counter.get("data") is cert.input.get("data")
            counter = stored if same else store_input(counter)
    except (ValueError, TypeError, RecursionError, OverflowError):
        return outcome  # kept as the claim encoded it: storing an input never changes a verdict
    return ClaimOutcome(outcome.claim_id, replace(cert, input=stored, counterexample=counter))


def _can_fork() -> bool:
    return hasattr(os, "fork") and sys.platform.startswith("linux") and os.path.exists("/proc/self/smaps_rollup")


def _proc_kib(path: str, keys: tuple[str, ...]) -> float | None:
    try:
        with open(path, "rb") as fh:
            text = fh.read().decode("ascii", "replace")
    except OSError:
        return None
    total, seen = 0.0, False
    for line in text.splitlines():
        name, _, rest = line.partition(":")
        if name in keys:
            total += float(rest.split()[0])
            seen = True
    return total * 1024.0 if seen else None


def _private_bytes(pid: int) -> float | None:
    """Memory only this process holds (pages it wrote since the fork included), in bytes."""
    return _proc_kib(f"/proc/{pid}/smaps_rollup", ("Private_Clean", "Private_Dirty", "Swap"))


def _rss_bytes(pid: int) -> float | None:
    return _proc_kib(f"/proc/{pid}/status", ("VmRSS",))


def _child(wfd: int, body: Callable[[], Any], limits: Limits) -> None:  # pragma: no cover - runs in the fork
    import resource

    status = 0
    try:
        from onnverify.campaign import die_with_parent

        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        die_with_parent()
        os.environ["ONNVERIFY_MAX_MEMORY_GB"] = repr(limits.claim_memory_bytes / _GIB)  # check_memory in the claim
        vm = _proc_kib("/proc/self/status", ("VmSize",)) or 0.0
        cap = int(vm + 2.0 * limits.claim_memory_bytes + _GIB)  # backstop for one huge allocation
        _, hard = resource.getrlimit(resource.RLIMIT_AS)
        if hard == resource.RLIM_INFINITY or cap < hard:
            resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
        try:
            result = body()
            payload = pickle.dumps(("ok", result), protocol=pickle.HIGHEST_PROTOCOL)
        except BaseException as err:  # noqa: BLE001 - sent back by name
            payload = pickle.dumps(("err", f"{type(err).__name__}: {str(err)[:500]}"))
        usage = resource.getrusage(resource.RUSAGE_SELF)
        private = _private_bytes(os.getpid()) or 0.0  # a claim faster than one poll is still measured
        payload = struct.pack(_HEADER, usage.ru_maxrss * 1024.0, usage.ru_utime + usage.ru_stime, private) + payload
        view = memoryview(payload)
        while view:
            view = view[os.write(wfd, view):]
    except BaseException:  # noqa: BLE001 - the parent reports a child that sent nothing
        status = 1
    finally:
        os._exit(status)


def _supervised(body: Callable[[], Any], limits: Limits) -> tuple[str, Any, dict[str, Any]]:
    """Run ``body()`` in a forked child under ``limits``. Returns ``(kind, value, info)``:
    ``("ok", result)``, ``("err", text)`` when it raised, ``("time", None)`` or
    ``("memory", None)`` when it was killed at a limit, ``("died", text)`` when it died on
    its own; ``info`` has ``wall_s``, ``peak_rss_bytes`` and ``peak_private_bytes``."""
    rfd, wfd = os.pipe()
    start = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        os.close(rfd)
        _child(wfd, body, limits)
    os.close(wfd)
    received = bytearray()  # the message grows in place: no list of chunks joined into a second copy
    peak_private = peak_rss = 0.0
    stopped: str | None = None
    finished = False
    next_look = 0.0
    try:
        while True:
            ready, _, _ = select.select([rfd], [], [], POLL_S)
            if ready:
                data = os.read(rfd, 1 << 20)
                if not data:
                    break
                received += data
                del data
            now = time.perf_counter()
            if now < next_look:
                continue
            next_look = now + POLL_S
            private, rss = _private_bytes(pid), _rss_bytes(pid)
            peak_private = max(peak_private, private or 0.0)
            peak_rss = max(peak_rss, rss or 0.0)
            if limits.time_limit_s is not None and now - start > limits.time_limit_s:
                stopped = "time"
            elif private is not None and private > limits.claim_memory_bytes:
                stopped = "memory"
            if stopped:
                break
        finished = True
    finally:
        os.close(rfd)
        if stopped is not None or not finished:  # at a limit, or interrupted: no claim process is left behind
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        _, wait_status = os.waitpid(pid, 0)
    info = {"wall_s": time.perf_counter() - start, "peak_rss_bytes": peak_rss or None,
            "peak_private_bytes": peak_private or None}
    if stopped is not None:
        return stopped, None, info
    try:
        child_maxrss, cpu_s, child_private = struct.unpack_from(_HEADER, received)
        with memoryview(received) as view:  # unpickled in place, not from a sliced copy
            kind, value = pickle.loads(view[struct.calcsize(_HEADER):])
    except Exception:  # noqa: BLE001 - nothing (or a truncated message) came back
        if os.WIFSIGNALED(wait_status):
            number = os.WTERMSIG(wait_status)
            name = signal.Signals(number).name if number in signal.Signals._value2member_map_ else str(number)
            return "died", f"its process died with signal {name}", info
        return "died", f"its process exited with status {os.waitstatus_to_exitcode(wait_status)} and sent nothing back", info
    del received  # the message, once decoded
    info["peak_rss_bytes"] = max(float(child_maxrss), peak_rss)
    info["cpu_s"] = float(cpu_s)
    info["peak_private_bytes"] = max(peak_private, float(child_private)) or None
    return kind, value, info


#: Imported once in the process that forks the claims, so that each claim's process inherits
#: them instead of importing them again (seconds per claim otherwise).
_WARM_MODULES = ("scipy.linalg", "scipy.sparse.linalg", "scipy.sparse.csgraph", "scipy.optimize", "scipy.stats",
                 "scipy.ndimage", "fractions", "statistics", "flint", "gudhi", "qdldl", "hypothesis", "solvers",
                 "solvers.interface", "onnverify.programs", "onnverify.topology", "onnverify.ortsf")
_WARM = False


def _warm() -> None:
    global _WARM
    if _WARM:
        return
    import importlib

    for name in _WARM_MODULES:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 - an optional library: the claim imports (or misses) it itself
            pass
    _WARM = True


def run_user_claim_task(task: UserClaimTask) -> ClaimOutcome:
    """Certify one claim on the user's scene/design within ``task.limits`` (see the module
    docstring); never raises. The certificate's ``cost`` records wall time, peak memory,
    the estimate and the limits."""
    from certificates.registry import claim as get_claim

    the_claim = get_claim(task.claim_id)

    def with_cost(outcome: ClaimOutcome, info: dict[str, Any], stopped: str | None, isolated: bool) -> ClaimOutcome:
        if outcome.certificate is None:
            return outcome
        cost = _cost(task.estimate, task.limits, wall_s=info["wall_s"], peak_rss_bytes=info.get("peak_rss_bytes"),
                     peak_private_bytes=info.get("peak_private_bytes"), stopped=stopped, isolated=isolated,
                     cpu_s=info.get("cpu_s"))
        return ClaimOutcome(outcome.claim_id, replace(outcome.certificate, cost=cost))

    def inconclusive(reason: str, info: dict[str, Any], stopped: str | None) -> ClaimOutcome:
        cert = inconclusive_certificate(the_claim, reason, backend=task.backend, tolerance=task.tolerance,
                                        elapsed_s=info["wall_s"])
        return with_cost(ClaimOutcome(task.claim_id, cert), info, stopped, True)

    if not _can_fork():  # no fork or no /proc: in this process, the up-front estimate is the only guard
        import resource

        start = time.perf_counter()
        outcome = _stored_outcome(_claim_body(task))
        info = {"wall_s": time.perf_counter() - start,
                "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024.0, "peak_private_bytes": None}
        return with_cost(outcome, info, None, False)

    _warm()
    kind, value, info = _supervised(lambda: _stored_outcome(_claim_body(task)), task.limits)
    size = task.size.describe()
    if kind == "ok":
        return with_cost(value, info, None, True)
    if kind == "time":
        return inconclusive(
            f"{the_claim.id} stopped at the time limit on this input ({size}): still running after "
            f"{info['wall_s']:.1f} s (--time-limit-s {task.limits.time_limit_s:g}); its cost model estimated "
            f"{task.estimate.time_s:.3g} s ({task.estimate.time_class})", info, "time")
    if kind == "memory":
        used = f"it held {(info['peak_private_bytes'] or 0.0) / _GIB:.3g} GiB after {info['wall_s']:.1f} s"
        return inconclusive(_over_memory_reason(the_claim, task, used), info, "memory")
    if kind == "err":
        return inconclusive(f"{the_claim.id}: its result could not be sent back: {value}", info, None)
    near = ""
    peak = info.get("peak_private_bytes") or 0.0
    if peak > 0.5 * task.limits.claim_memory_bytes:
        near = f", near the {task.limits.memory_text()} (peak {peak / _GIB:.3g} GiB)"
    return inconclusive(f"{the_claim.id} on this input ({size}): {value} after {info['wall_s']:.1f} s{near}",
                        info, "died")
