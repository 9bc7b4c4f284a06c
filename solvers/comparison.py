"""Compare backends on a set of problems, judged by residuals we recompute (qpbenchmark's rule).

:func:`compare` runs every (problem, backend, tolerance tier) and returns a
:class:`Comparison`: one :class:`Run` row each, and the summary statistics of qpbenchmark
(qpsolvers/qpbenchmark ``results.py``):

* **success**: the backend claimed a solution (``found``) AND the residuals recomputed here
  from the QP data meet the tier AND the run finished within ``time_limit_s``;
* **flag correct**: how often the backend's own claim (``found``) agreed with success;
* **shifted geometric mean** of the run time ``t`` (:attr:`Run.time_s`),
  ``sgm = exp(mean(log(t + s))) - s`` with shift ``s = 10 s``, a failure counted at
  ``time_limit_s``, divided by the best backend's value at the same tier (1.0 = the best);
* **worst residuals** over the runs that found a point;
* the **Dolan-More performance profile**: for problem ``p`` and backend ``k`` the ratio
  ``r_pk = t_pk / min_k t_pk`` (``inf`` on failure), and ``rho_k(tau)`` = the fraction of
  problems with ``r_pk <= tau``.

A problem may bring its own named competitors (``BenchProblem.runners``, e.g. a structured
solver of :mod:`onnverify`); their answers are judged on the same QP by the same residuals.

**What is timed** (the same span for every backend and runner, problem in to judged answer
out; :data:`solvers._internal.timing.PHASES`, recorded per row in ``Run.phases``):

* ``build``: the problem built from its input (``BenchProblem.build``: for a scene program,
  the program and its QP from the scene), in every run of every competitor;
* ``setup``: the method's own setup (native data structures, factorization);
* ``solve``: the method's solve;
* ``check``: the rest of the call, our conversion to the native form, validation, and the
  residual check that decides the verdict.

``t = build + setup + solve + check``. A plain QP has no build; its cached native forms are
dropped before each run, so every repeat converts it again. What the harness itself spends
outside the span (sending a problem to a worker process) is ``Run.overhead_s``, not timed.
One-time costs are not timed either: backends are imported before the first run, and with
``warm_up=True`` (the default) each (backend, program) runs once untimed in each process
before its first timed run (imports and first-call initialization inside a runner or a
backend: cvxpy's first solve took 21 s on a loaded machine).

Any exception, and any malformed answer (not a Solution or an Answer, a vector of the wrong
size such as an empty bound-multiplier vector, a NaN time), of one competitor on one problem is
one failed row (status ``error``, the reason in ``Run.message``); the comparison goes on.
"""

from __future__ import annotations

import functools
import importlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

# The rows, the statistics, the I/O and the run machinery live in private modules; every
# name stays importable from here (run_one and _blas_controller for workers and benchmarks).
from solvers._internal.compare_io import markdown_table, read_runs, write_csv
from solvers._internal.compare_records import Answer, Judgement, Run
from solvers._internal.compare_run import _blas_controller, judge_qp, run_one  # noqa: F401
from solvers._internal.compare_run import _blas_limit
from solvers._internal.timelimit import worker_scope
from solvers._internal.compare_stats import (
    SHIFT_S,
    BackendSummary,
    performance_profile,
    shifted_geometric_mean,
    summarize,
)
from solvers.errors import InvalidOptionError, ProblemError, UnknownBackend
from solvers.problem import QP
from solvers.solution import Solution  # noqa: F401 - named in Runner
from solvers.tolerance import TIERS, Tolerance, ToleranceLike, resolve_tolerance

__all__ = [
    "Answer",
    "BackendSummary",
    "BenchProblem",
    "Comparison",
    "Judgement",
    "Run",
    "SHIFT_S",
    "compare",
    "default_backends",
    "performance_profile",
    "shifted_geometric_mean",
]

#: A competitor of our own: ``runner(problem, tolerance, time_limit_s) -> Solution | Answer``.
Runner = Callable[["BenchProblem", Tolerance, "float | None"], "Solution | Answer"]

#: ``judge(problem, answer, tolerance) -> Judgement``, for problems without a QP form.
Judge = Callable[["BenchProblem", Answer, Tolerance], Judgement]

#: ``build(problem) -> (qp, source)``: the problem rebuilt from its input, inside the timing.
Builder = Callable[["BenchProblem"], "tuple[QP | None, Any]"]


@dataclass(frozen=True, eq=False)
class BenchProblem:
    """One problem of a comparison.

    Attributes:
        name: unique name (a row key of the results table).
        qp: the QP every backend solves and every answer is judged on; ``None`` for a
            program with no QP form (then only ``runners`` compete and ``judge`` decides).
        program: the kind of program it came from (``"cpl"``, ``"consensus"``...; ``"qp"``).
        edges: size of the scene graph it came from (``None`` for a plain QP).
        reference_x: a reference solution (closed form or high-accuracy solve), or ``None``.
        runners: extra competitors by name, ``runner(problem, tolerance, time_limit_s)``
            returning a :class:`solvers.Solution` on ``qp``; picklable top-level functions.
        source: what the QP was built from (a program object), for the runners.
        judge: how an answer is judged when there is no QP (a picklable top-level function
            computing residuals from the problem data, the same for every competitor).
        build: how the problem is built from its input, ``build(problem) -> (qp, source)``
            (a picklable top-level function; e.g. the scene program and its QP from the
            scene), called inside every timed run of every competitor (phase ``build``), so
            that no competitor's setup is left out of its time; ``None``: the QP is the input.
    """

    name: str
    qp: QP | None
    program: str = "qp"
    edges: int | None = None
    reference_x: np.ndarray | None = None
    runners: Mapping[str, Runner] = field(default_factory=dict)
    source: Any = None
    judge: Judge | None = None
    build: Builder | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ProblemError(f"name: expected a non-empty string, got {self.name!r}", field="name")
        if self.qp is None:
            if self.judge is None or not self.runners:
                raise ProblemError(
                    f"{self.name}.qp: a problem without a QP needs runners= and a judge=",
                    field="qp",
                )
        elif not isinstance(self.qp, QP):
            raise ProblemError(
                f"{self.name}.qp: expected a solvers.QP, got {type(self.qp).__name__}", field="qp"
            )
        if self.reference_x is not None:
            ref = np.array(self.reference_x, dtype=float).reshape(-1)
            size = None if self.qp is None else self.qp.n
            if (size is not None and ref.shape != (size,)) or not np.all(np.isfinite(ref)):
                raise ProblemError(
                    f"{self.name}.reference_x: expected {size} finite values, got shape "
                    f"{ref.shape}",
                    field="reference_x",
                )
            ref.setflags(write=False)
            object.__setattr__(self, "reference_x", ref)
        object.__setattr__(self, "runners", dict(self.runners))
        if self.build is not None and not callable(self.build):
            raise ProblemError(f"{self.name}.build: expected a callable or None, got "
                               f"{type(self.build).__name__}", field="build")

    @functools.cached_property
    def reference_scale(self) -> float:
        """``||reference_x||_inf`` (0 without a reference): the scale of ``error_vs_reference``."""
        ref = self.reference_x
        return float(np.abs(ref).max()) if ref is not None and ref.size else 0.0


@dataclass(frozen=True)
class Comparison:
    """The rows of a backend comparison and the statistics computed from them.

    Attributes:
        runs: one :class:`Run` per (problem, backend, tier), in run order.
        time_limit_s: the time charged to a failure (and the limit a success must meet).
        shift_s: the shift of the shifted geometric mean.
    """

    runs: tuple[Run, ...]
    time_limit_s: float = 10.0
    shift_s: float = SHIFT_S

    def __post_init__(self) -> None:
        object.__setattr__(self, "runs", tuple(self.runs))
        if not (isinstance(self.time_limit_s, (int, float)) and self.time_limit_s > 0):
            raise InvalidOptionError(
                f"time_limit_s={self.time_limit_s!r}: expected a positive number of seconds",
                field="time_limit_s",
            )

    @property
    def backends(self) -> list[str]:
        """The backends compared, sorted."""
        return sorted({r.backend for r in self.runs})

    @property
    def tiers(self) -> list[str]:
        """The tolerance tiers present, in the order low, default, high, then others."""
        order = {name: i for i, name in enumerate(TIERS)}
        return sorted({r.tolerance for r in self.runs}, key=lambda t: (order.get(t, 99), t))

    def summary(self) -> list[BackendSummary]:
        """One :class:`BackendSummary` per (tier, backend), tiers outer."""
        return summarize(self)

    def performance_profile(self, *, tolerance: str | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """:func:`performance_profile` of these runs at ``tolerance``."""
        return performance_profile(self.runs, tolerance=tolerance)

    def subset(self, **where: Any) -> Comparison:
        """The comparison restricted to the runs whose fields equal ``where``
        (``subset(program="cpl", tolerance="high")``)."""
        names = {f.name for f in fields(Run)}
        unknown = sorted(set(where) - names)
        if unknown:
            raise InvalidOptionError(
                f"subset: unknown Run fields {unknown}; expected some of {sorted(names)}",
                field="where",
            )
        runs = tuple(r for r in self.runs if all(getattr(r, k) == v for k, v in where.items()))
        return Comparison(runs, time_limit_s=self.time_limit_s, shift_s=self.shift_s)

    def to_markdown(self) -> str:
        """The summary as a Markdown table (success and flag-correct rates in percent)."""
        return markdown_table(self)

    def __repr__(self) -> str:
        """One line: runs, problems x backends x tiers, successes and the fastest backend per tier."""
        from solvers._internal.display import comparison_repr

        return comparison_repr(self)

    def _repr_html_(self) -> str:
        """The per (tier, backend) summary table, the failed runs with their messages folded below."""
        from solvers._internal.display import comparison_html

        return comparison_html(self)

    def _repr_markdown_(self) -> str:
        return self.to_markdown()

    def to_csv(self, path: str | Path) -> Path:
        """Write one line per :class:`Run` (header = the Run field names); returns the path."""
        return write_csv(self, path)

    @classmethod
    def from_csv(
        cls, path: str | Path, *, time_limit_s: float = 10.0, shift_s: float = SHIFT_S
    ) -> Comparison:
        """Read a table written by :meth:`to_csv` back (floats round-trip exactly)."""
        return cls(read_runs(path), time_limit_s=time_limit_s, shift_s=shift_s)


# ---------------------------------------------------------------------------------------------
# Running


def _as_problems(problems: Any) -> list[BenchProblem]:
    if isinstance(problems, (QP, BenchProblem)):
        problems = [problems]
    if isinstance(problems, Mapping):
        items = [BenchProblem(name=str(k), qp=v) if isinstance(v, QP) else v
                 for k, v in problems.items()]
    else:
        items = [BenchProblem(name=f"qp{i}", qp=p) if isinstance(p, QP) else p
                 for i, p in enumerate(problems)]
    for i, p in enumerate(items):
        if not isinstance(p, BenchProblem):
            raise ProblemError(
                f"problems[{i}]: expected a solvers.QP or a BenchProblem, got {type(p).__name__}",
                field="problems",
            )
    if not items:
        raise ProblemError("problems: expected at least one problem, got none", field="problems")
    names = [p.name for p in items]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ProblemError(f"problems: names must be unique, repeated: {dupes}", field="problems")
    return items


def _check_backends(backends: Sequence[str], problems: Sequence[BenchProblem]) -> list[str]:
    from solvers.registry import all_backends, is_installed, load_backend

    custom = sorted({name for p in problems for name in p.runners})
    checked = []
    for name in backends:
        if name in custom:
            # A runner's name may also be a registered backend that other problems use.
            if name in all_backends() and is_installed(name):
                package = load_backend(name)[0].package
                if package is not None:
                    importlib.import_module(package)
            checked.append(name)
            continue
        try:
            spec, _ = load_backend(name)
        except UnknownBackend as err:
            import difflib

            known = all_backends() + custom
            raise UnknownBackend(
                name, known, difflib.get_close_matches(str(name).lower(), known, n=3, cutoff=0.5)
            ) from err
        if spec.package is not None:
            # Imported now, outside every timed span: an import (cvxpy: ~1 s) is no solve.
            importlib.import_module(spec.package)
        checked.append(spec.name)
    if len(set(checked)) != len(checked):
        raise InvalidOptionError(f"backends: expected distinct names, got {list(backends)}",
                                 field="backends")
    return checked




def compare(
    problems: Sequence[BenchProblem | QP] | Mapping[str, QP] | QP | BenchProblem,
    *,
    backends: Sequence[str] | None = None,
    tolerance: ToleranceLike | Sequence[ToleranceLike] = "default",
    repeats: int = 1,
    time_limit_s: float = 10.0,
    shift_s: float = SHIFT_S,
    max_workers: int | None = 1,
    scheduler: str | None = None,
    client: Any = None,
    progress: str | None = None,
    blas_threads: int | None = 1,
    connect_timeout_s: float = 10.0,
    warm_up: bool = True,
) -> Comparison:
    """Run every backend on every problem at every tier and judge each run by its residuals.

    Args:
        problems: :class:`BenchProblem` objects, plain QPs (named ``qp0, qp1...``) or a
            mapping name -> QP.
        backends: backend names (:func:`solvers.available_backends`) and names of the
            problems' own runners; default: :func:`default_backends` (every installed
            backend, plus every runner). A backend that cannot handle a problem gets a
            failed row with status ``unsupported``.
        tolerance: one tier (``"low"``, ``"default"``, ``"high"``, or a Tolerance) or several.
        repeats: runs per row; times are medians.
        time_limit_s: a run slower than this is a failure; failures are charged this time.
            A backend without a native time limit runs in a worker process killed at the
            limit (status ``time_limit``); the others get the limit natively.
        shift_s: the shift of the shifted geometric mean (qpbenchmark: 10 s).
        max_workers, scheduler, client, progress: where to run, as in
            :func:`onnverify.campaign.map_tasks` (default: serially here, for clean timings);
            a task that raises or an unusable scheduler raises
            :class:`solvers.errors.TaskFailedError` / :class:`solvers.errors.SchedulerError`.
        connect_timeout_s: how long to wait for ``scheduler`` before raising.
        blas_threads: BLAS threads during each run (default 1, as the QP backends are
            single-threaded; ``None`` leaves the BLAS as it is).
        warm_up: run each (backend, program) once, untimed and unrecorded, in each process
            before its first timed run, so that one-time costs (imports, first-call
            initialization) are not charged to the first problem.

    Returns:
        A :class:`Comparison`; rows in the order problems x backends x tiers.

    Raises:
        UnknownBackend: a backend name that is neither registered nor a runner (suggests one).
        BackendNotInstalled: a registered backend whose package is missing (the pip command).
        InvalidOptionError: a tolerance tier that does not exist, ``repeats < 1``, a bad limit.
        ProblemError: a problem that is neither a QP nor a BenchProblem, or repeated names.
    """
    items = _as_problems(problems)
    if isinstance(tolerance, (str, int, float, Tolerance)):  # one tier, as Tolerance.coerce reads it
        tolerance = [tolerance]
    tiers = [resolve_tolerance(t) for t in tolerance]
    if not tiers:
        raise InvalidOptionError("tolerance: expected at least one tier, got none", field="tolerance")
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise InvalidOptionError(f"repeats={repeats!r}: expected a positive integer", field="repeats")
    if isinstance(time_limit_s, bool) or not (
        isinstance(time_limit_s, (int, float)) and math.isfinite(time_limit_s) and time_limit_s > 0
    ):
        raise InvalidOptionError(
            f"time_limit_s={time_limit_s!r}: expected a positive finite number of seconds",
            field="time_limit_s",
        )
    if blas_threads is not None and (isinstance(blas_threads, bool)
                                     or not isinstance(blas_threads, int) or blas_threads < 1):
        raise InvalidOptionError(
            f"blas_threads={blas_threads!r}: expected a positive integer or None",
            field="blas_threads",
        )
    if backends is None:
        backends = default_backends(items)
    elif isinstance(backends, str):
        backends = [backends]
    names = _check_backends(list(backends), items)
    if not names:
        raise InvalidOptionError("backends: expected at least one backend, got none",
                                 field="backends")
    serial = max_workers == 1 and scheduler is None and client is None and progress is None
    # Serially the BLAS limit is set once around every run; a worker sets it per task.
    task_threads = None if serial else blas_threads
    tasks = [(p, k, t, repeats, float(time_limit_s), task_threads, bool(warm_up))
             for p in items for k in names for t in tiers]
    if serial:
        # The workers of backends without a native time limit live for this batch only.
        with _blas_limit(blas_threads), worker_scope():
            runs = [run_one(task) for task in tasks]
    else:
        from solvers._internal.executor import run_tasks

        runs = run_tasks(run_one, tasks, scheduler=scheduler, client=client,
                         max_workers=max_workers, progress=progress,
                         connect_timeout_s=connect_timeout_s)
    return Comparison(tuple(runs), time_limit_s=float(time_limit_s), shift_s=shift_s)


def default_backends(problems: Sequence[BenchProblem]) -> list[str]:
    """Every installed backend, then the problems' own runners not already named.

    A backend that cannot handle a problem (its capability flags, or a program without a QP
    form) gets a failed row marked ``unsupported``: a comparison on your problems counts it.
    """
    from solvers.registry import available_backends

    chosen = list(available_backends())
    runners = sorted({name for p in problems for name in p.runners})
    return chosen + [name for name in runners if name not in chosen]
