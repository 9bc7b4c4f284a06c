"""Compare backends on a set of problems, judged by residuals we recompute (qpbenchmark's rule).

:func:`compare` runs every (problem, backend, tolerance tier) and returns a
:class:`Comparison`: one :class:`Run` row each, and the summary statistics of qpbenchmark
(qpsolvers/qpbenchmark ``results.py``):

* **success**: the backend claimed a solution (``found``) AND the residuals recomputed here
  from the QP data meet the tier AND the run finished within ``time_limit_s``;
* **flag correct**: how often the backend's own claim (``found``) agreed with success;
* **shifted geometric mean** of the run time ``t = setup_time_s + solve_time_s``,
  ``sgm = exp(mean(log(t + s))) - s`` with shift ``s = 10 s``, a failure counted at
  ``time_limit_s``, divided by the best backend's value at the same tier (1.0 = the best);
* **worst residuals** over the runs that found a point;
* the **Dolan-More performance profile**: for problem ``p`` and backend ``k`` the ratio
  ``r_pk = t_pk / min_k t_pk`` (``inf`` on failure), and ``rho_k(tau)`` = the fraction of
  problems with ``r_pk <= tau``.

A problem may bring its own named competitors (``BenchProblem.runners``, e.g. a structured
solver of :mod:`onnverify`); their answers are judged on the same QP by the same residuals.
"""

from __future__ import annotations

import csv
import functools
import math
import statistics
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from solvers.errors import InvalidOptionError, ProblemError, SolverError, UnknownBackend
from solvers.problem import QP
from solvers.residuals import Residuals, compute_residuals
from solvers.solution import Solution, Status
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

#: qpbenchmark's shift for run times, in seconds.
SHIFT_S = 10.0

#: A competitor of our own: ``runner(problem, tolerance, time_limit_s) -> Solution | Answer``.
Runner = Callable[["BenchProblem", Tolerance, "float | None"], "Solution | Answer"]


@dataclass(frozen=True, eq=False)
class Answer:
    """What a runner returns (a runner on a QP may return a :class:`solvers.Solution` instead).

    Attributes:
        x: the point, or ``None``.
        found: the runner's own claim that ``x`` solves the problem; never used to judge
            success, only to measure how often the claim was right.
        native_status: the method's own status text.
        setup_time_s, solve_time_s: the method's own times, in seconds.
        iterations: iterations, if any.
        y, z, z_box: multipliers (equalities, inequalities, bounds), if any.
        status: why nothing was found (a :class:`solvers.Status` value such as
            ``"max_iter"``), empty when unknown.
        residuals: residuals :func:`solvers.solve` already computed from the QP data, kept
            to save recomputing them (never a runner's own).
    """

    x: np.ndarray | None
    found: bool
    native_status: str
    setup_time_s: float
    solve_time_s: float
    iterations: int | None = None
    y: np.ndarray | None = None
    z: np.ndarray | None = None
    z_box: np.ndarray | None = None
    status: str = ""
    residuals: Residuals | None = None

    @classmethod
    def from_solution(cls, solution: Solution, *, keep_residuals: bool = False) -> Answer:
        """The answer a :class:`solvers.Solution` gives (found = the backend claimed a solution).

        ``keep_residuals`` keeps the residuals :func:`solvers.solve` computed from the QP data
        (saving a recomputation); never for a Solution built by a runner, whose residuals
        could say anything.
        """
        return cls(
            residuals=solution.residuals if keep_residuals else None,
            x=solution.x, found=solution.status in _CLAIMS_FOUND and solution.x is not None,
            native_status=str(solution.native_status), setup_time_s=solution.setup_time_s,
            solve_time_s=solution.solve_time_s, iterations=solution.iterations, y=solution.y,
            z=solution.z, z_box=solution.z_box, status=solution.status.value,
        )


@dataclass(frozen=True)
class Judgement:
    """Relative residuals of an answer, recomputed from the problem data, and the verdict.

    Attributes:
        primal: relative primal infeasibility.
        dual: relative stationarity / dual-sign residual (NaN where it does not apply).
        gap: relative complementarity / duality gap (NaN where it does not apply).
        accurate: whether the answer meets the tolerance tier.
    """

    primal: float
    dual: float
    gap: float
    accurate: bool


#: ``judge(problem, answer, tolerance) -> Judgement``, for problems without a QP form.
Judge = Callable[["BenchProblem", Answer, Tolerance], Judgement]


def judge_qp(problem: BenchProblem, answer: Answer, tolerance: Tolerance) -> Judgement:
    """KKT residuals of ``answer`` on ``problem.qp`` (:func:`solvers.compute_residuals`)."""
    res = answer.residuals
    if res is None:
        res = compute_residuals(problem.qp, answer.x, answer.y, answer.z, answer.z_box)
    return Judgement(
        primal=res.primal_rel,
        dual=_worst(res.stationarity_rel, res.dual_sign_rel),
        gap=_worst(res.complementarity_rel, res.gap_rel),
        accurate=res.is_accurate(tolerance),
    )


def _worst(a: float, b: float) -> float:
    # max() that propagates NaN (builtin max drops it depending on the order).
    if a != a or b != b:
        return math.nan
    return a if a >= b else b

# Statuses by which a backend claims to have found a solution (INACCURATE is a claim of
# "solved" whose residuals we found outside the tier).
_CLAIMS_FOUND = frozenset({Status.OPTIMAL, Status.INACCURATE})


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
    """

    name: str
    qp: QP | None
    program: str = "qp"
    edges: int | None = None
    reference_x: np.ndarray | None = None
    runners: Mapping[str, Runner] = field(default_factory=dict)
    source: Any = None
    judge: Judge | None = None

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


@dataclass(frozen=True)
class Run:
    """One row: a backend on a problem at a tolerance tier (times are medians over repeats).

    Attributes:
        problem, program, edges: the problem's name, program kind and scene size.
        backend, tolerance: the backend (or runner) name and the tier name.
        status: our verdict (``optimal``, ``inaccurate``, ``time_limit``, ``unsupported``,
            ``error``, or why nothing was found); native_status: the backend's own.
        found: the backend's own claim of a solution; success: ours (found, residuals within
            the tier, setup + solve within the time limit).
        setup_time_s, solve_time_s: the backend's times in seconds; iterations: its count.
        primal_residual, dual_residual, duality_gap: relative infinity norms (primal
            infeasibility; worst of stationarity and dual sign; worst of complementarity and
            gap), NaN without a point.
        error_vs_reference: ``||x - x_ref||_inf / max(1, ||x_ref||_inf)``, NaN without one.
        overhead_s: time in the call not counted in setup or solve (wrapper, residuals).
        message: the error of a failed run.
    """

    problem: str
    program: str
    edges: int | None
    backend: str
    tolerance: str
    status: str
    native_status: str
    found: bool
    success: bool
    setup_time_s: float
    solve_time_s: float
    iterations: int | None
    primal_residual: float
    dual_residual: float
    duality_gap: float
    error_vs_reference: float
    overhead_s: float = 0.0
    message: str = ""

    @property
    def time_s(self) -> float:
        """``setup_time_s + solve_time_s``: the time a user waits for the answer."""
        return self.setup_time_s + self.solve_time_s


@dataclass(frozen=True)
class BackendSummary:
    """Per (backend, tier) statistics of a :class:`Comparison` (definitions: module docstring).

    Attributes:
        backend, tolerance: which backend, at which tier.
        problems: rows counted.
        success_rate: fraction of successes; flag_correct_rate: fraction of rows where the
            backend's claim (found) equalled our verdict (success).
        shifted_geometric_mean_s: ``exp(mean(log(t + shift))) - shift`` of setup + solve
            time, failures charged the time limit; relative_sgm: divided by the best backend's.
        worst_primal_residual, worst_dual_residual, worst_duality_gap,
            worst_error_vs_reference: the largest over the rows with a point.
    """

    backend: str
    tolerance: str
    problems: int
    success_rate: float
    flag_correct_rate: float
    shifted_geometric_mean_s: float
    relative_sgm: float
    worst_primal_residual: float
    worst_dual_residual: float
    worst_duality_gap: float
    worst_error_vs_reference: float


def shifted_geometric_mean(values: Iterable[float], shift: float = SHIFT_S) -> float:
    """``exp(mean(log(v + shift))) - shift`` of nonnegative ``values`` (plato.asu.edu/ftp/shgeom)."""
    v = np.asarray(list(values), dtype=float)
    if v.size == 0:
        raise InvalidOptionError("values: expected at least one value, got none", field="values")
    if np.any(~np.isfinite(v)) or np.any(v < 0):
        raise InvalidOptionError(
            f"values: expected finite nonnegative times, got {v[~(np.isfinite(v) & (v >= 0))][:5]}",
            field="values",
        )
    if not (math.isfinite(shift) and shift > 0):
        raise InvalidOptionError(f"shift={shift!r}: expected a positive number", field="shift")
    return float(np.exp(np.mean(np.log(v + shift))) - shift)


def _charged_time(run: Run, time_limit_s: float) -> float:
    return run.time_s if run.success else time_limit_s


def performance_profile(
    runs: Sequence[Run], *, tolerance: str | None = None
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Dolan-More profile: per backend the breakpoints ``tau`` and ``rho(tau)``.

    ``rho_k(tau)`` is the fraction of problems on which backend ``k`` succeeded within
    ``tau`` times the fastest successful backend; a step function, right-continuous, whose
    breakpoints are the backend's finite ratios (sorted, starting at ``tau = 1``). A problem
    nobody solved counts for every backend as unsolved. Only runs at ``tolerance`` (default:
    the only tier present) are used.
    """
    runs = _runs_at(runs, tolerance)
    problems = sorted({r.problem for r in runs})
    backends = sorted({r.backend for r in runs})
    best = {}
    for p in problems:
        times = [r.time_s for r in runs if r.problem == p and r.success]
        best[p] = min(times) if times else math.inf
    profile = {}
    for k in backends:
        ratios = []
        for p in problems:
            mine = [r for r in runs if r.problem == p and r.backend == k]
            ok = [r.time_s for r in mine if r.success]
            # A zero best time (a clock tick) would make every ratio infinite; 1 for ties.
            ratios.append(max(1.0, ok[0] / best[p]) if ok and best[p] > 0 else (1.0 if ok else math.inf))
        finite = np.sort(np.array([r for r in ratios if math.isfinite(r)], dtype=float))
        taus = np.unique(np.concatenate([[1.0], finite]))
        rho = np.array([np.mean([r <= t for r in ratios]) for t in taus], dtype=float)
        profile[k] = (taus, rho)
    return profile


def _runs_at(runs: Sequence[Run], tolerance: str | None) -> list[Run]:
    tiers = sorted({r.tolerance for r in runs})
    if tolerance is None:
        if len(tiers) > 1:
            raise InvalidOptionError(
                f"tolerance: the runs hold several tiers {tiers}; pass tolerance= one of them",
                field="tolerance",
            )
        return list(runs)
    if tolerance not in tiers:
        raise InvalidOptionError(
            f"tolerance={tolerance!r}: expected one of the tiers in the runs, {tiers}",
            field="tolerance",
        )
    return [r for r in runs if r.tolerance == tolerance]


def _nanmax(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return max(finite) if finite else math.nan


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
        out = []
        for tier in self.tiers:
            runs = [r for r in self.runs if r.tolerance == tier]
            sgm = {}
            for k in sorted({r.backend for r in runs}):
                mine = [r for r in runs if r.backend == k]
                times = [_charged_time(r, self.time_limit_s) for r in mine]
                sgm[k] = shifted_geometric_mean(times, self.shift_s)
            best = min(sgm.values())
            for k, value in sgm.items():
                mine = [r for r in runs if r.backend == k]
                out.append(
                    BackendSummary(
                        backend=k,
                        tolerance=tier,
                        problems=len(mine),
                        success_rate=float(np.mean([r.success for r in mine])),
                        flag_correct_rate=float(np.mean([r.found == r.success for r in mine])),
                        shifted_geometric_mean_s=value,
                        relative_sgm=value / best if best > 0 else 1.0,
                        worst_primal_residual=_nanmax([r.primal_residual for r in mine]),
                        worst_dual_residual=_nanmax([r.dual_residual for r in mine]),
                        worst_duality_gap=_nanmax([r.duality_gap for r in mine]),
                        worst_error_vs_reference=_nanmax([r.error_vs_reference for r in mine]),
                    )
                )
        return out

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
        lines = [
            f"Shifted geometric mean of setup + solve time (shift {self.shift_s:g} s, failures "
            f"at the time limit {self.time_limit_s:g} s), relative to the best backend of each tier.",
            "",
            "| tolerance | backend | problems | success % | flag correct % | sgm (s) | relative sgm "
            "| worst primal | worst dual | worst gap | worst error vs ref |",
            "|:--|:--|--:|--:|--:|--:|--:|--:|--:|--:|--:|",
        ]
        for s in self.summary():
            lines.append(
                f"| {s.tolerance} | {s.backend} | {s.problems} | {100 * s.success_rate:.1f} | "
                f"{100 * s.flag_correct_rate:.1f} | {s.shifted_geometric_mean_s:.3g} | "
                f"{s.relative_sgm:.4f} | {s.worst_primal_residual:.1e} | "
                f"{s.worst_dual_residual:.1e} | {s.worst_duality_gap:.1e} | "
                f"{s.worst_error_vs_reference:.1e} |"
            )
        return "\n".join(lines) + "\n"

    def to_csv(self, path: str | Path) -> Path:
        """Write one line per :class:`Run` (header = the Run field names); returns the path."""
        path = Path(path)
        names = [f.name for f in fields(Run)]
        with path.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=names)
            writer.writeheader()
            for run in self.runs:
                row = asdict(run)
                row["edges"] = "" if run.edges is None else run.edges
                row["iterations"] = "" if run.iterations is None else run.iterations
                for key in ("setup_time_s", "solve_time_s", "primal_residual", "dual_residual",
                            "duality_gap", "error_vs_reference", "overhead_s"):
                    row[key] = repr(float(row[key]))
                writer.writerow(row)
        return path

    @classmethod
    def from_csv(
        cls, path: str | Path, *, time_limit_s: float = 10.0, shift_s: float = SHIFT_S
    ) -> Comparison:
        """Read a table written by :meth:`to_csv` back (floats round-trip exactly)."""
        path = Path(path)
        names = [f.name for f in fields(Run)]
        runs = []
        with path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            missing = sorted(set(names) - set(reader.fieldnames or []))
            if missing:
                raise ProblemError(
                    f"{path}: expected the columns {names}, missing {missing}", field="columns"
                )
            for line, row in enumerate(reader, start=2):
                try:
                    runs.append(_run_from_row(row))
                except (TypeError, ValueError) as err:
                    raise ProblemError(f"{path}, line {line}: {err}", field="row") from err
        return cls(tuple(runs), time_limit_s=time_limit_s, shift_s=shift_s)


def _parse_bool(text: str) -> bool:
    if text in ("True", "False"):
        return text == "True"
    raise ValueError(f"expected True or False, got {text!r}")


def _run_from_row(row: Mapping[str, str]) -> Run:
    kwargs: dict[str, Any] = {}
    for f in fields(Run):
        text = row[f.name]
        if f.name in ("edges", "iterations"):
            kwargs[f.name] = None if text == "" else int(text)
        elif f.name in ("found", "success"):
            kwargs[f.name] = _parse_bool(text)
        elif f.name.endswith("_s") or f.name in ("primal_residual", "dual_residual",
                                                  "duality_gap", "error_vs_reference"):
            kwargs[f.name] = float(text)
        else:
            kwargs[f.name] = text
    return Run(**kwargs)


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
    from solvers.registry import all_backends, load_backend

    custom = sorted({name for p in problems for name in p.runners})
    checked = []
    for name in backends:
        if name in custom:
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
        checked.append(spec.name)
    if len(set(checked)) != len(checked):
        raise InvalidOptionError(f"backends: expected distinct names, got {list(backends)}",
                                 field="backends")
    return checked


def _tier_name(tol: Tolerance) -> str:
    return tol.name or f"p{tol.primal:g}/d{tol.dual:g}/g{tol.gap:g}"


def _solve_once(problem: BenchProblem, backend: str, tol: Tolerance,
                time_limit_s: float | None) -> Answer:
    runner = problem.runners.get(backend)
    if runner is not None:
        out = runner(problem, tol, time_limit_s)
        return Answer.from_solution(out) if isinstance(out, Solution) else out
    from solvers.errors import UnsupportedProblem
    from solvers.registry import get_backend

    if problem.qp is None:
        raise UnsupportedProblem(backend, f"program {problem.program!r} (it has no QP form)",
                                 supported_by=sorted(problem.runners))
    if backend not in _registered():
        # A runner that other problems bring (e.g. "structured") but this one does not.
        raise UnsupportedProblem(backend, f"program {problem.program!r}",
                                 supported_by=sorted(problem.runners) or None)
    from solvers.interface import solve

    limit = time_limit_s if get_backend(backend).capabilities.time_limit else None
    # solvers.solve computed the residuals itself from problem.qp; they are kept.
    return Answer.from_solution(solve(problem.qp, backend, tolerance=tol, time_limit_s=limit),
                                keep_residuals=True)


def _error_row(problem: BenchProblem, backend: str, tier: str, err: BaseException) -> Run:
    nan = math.nan
    status = "unsupported" if type(err).__name__ == "UnsupportedProblem" else "error"
    return Run(problem.name, problem.program, problem.edges, backend, tier, status,
               type(err).__name__, False, False, 0.0, 0.0, None, nan, nan, nan, nan, 0.0,
               f"{type(err).__name__}: {err}")


def _median(values: list[float]) -> float:
    return values[0] if len(values) == 1 else statistics.median(values)


def _status(answer: Answer, found: bool, accurate: bool, in_time: bool) -> str:
    # Our own verdict, in the words of solvers.Status: a claim checked against residuals.
    if not in_time:
        return Status.TIME_LIMIT.value
    if not found:
        return answer.status if answer.status not in ("", Status.OPTIMAL.value,
                                                      Status.INACCURATE.value) else "not_found"
    return Status.OPTIMAL.value if accurate else Status.INACCURATE.value


def run_one(task: tuple[BenchProblem, str, Tolerance, int, float, int | None]) -> Run:
    """Run one (problem, backend, tier) ``repeats`` times and judge it; a campaign task.

    Public only so that a process pool or Dask worker can import it.
    """
    problem, backend, tol, repeats, time_limit_s, blas_threads = task
    with _blas_limit(blas_threads):
        return _run_repeats(problem, backend, tol, repeats, time_limit_s)


@contextmanager
def _blas_limit(threads: int | None) -> Iterator[None]:
    # On a loaded machine a multithreaded BLAS spin-waits: a 68x68 eigh took 0.1 s instead of
    # 0.4 ms. Single-threaded BLAS is also what the QP backends themselves use.
    controller = _blas_controller() if threads is not None else None
    if controller is None:
        yield
        return
    with controller.limit(limits=threads, user_api="blas"):
        yield


@functools.lru_cache(maxsize=1)
def _registered() -> frozenset[str]:
    from solvers.registry import all_backends

    return frozenset(all_backends())


@functools.lru_cache(maxsize=1)
def _blas_controller() -> Any:
    # Inspecting the loaded BLAS libraries costs ~0.3 ms; do it once per process, so that a
    # run's harness overhead stays a few microseconds.
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        return None
    return ThreadpoolController()


def _run_repeats(problem: BenchProblem, backend: str, tol: Tolerance, repeats: int,
                 time_limit_s: float) -> Run:
    tier = _tier_name(tol)
    walls, setups, solves = [], [], []
    answer = None
    for _ in range(repeats):
        start = time.perf_counter()
        try:
            answer = _solve_once(problem, backend, tol, time_limit_s)
        except SolverError as err:
            return _error_row(problem, backend, tier, err)
        except Exception as err:  # noqa: BLE001 - a competitor's bug is that competitor's failure
            if problem.runners.get(backend) is None:
                raise
            return _error_row(problem, backend, tier, err)
        walls.append(time.perf_counter() - start)
        setups.append(answer.setup_time_s)
        solves.append(answer.solve_time_s)
        if answer.setup_time_s + answer.solve_time_s > time_limit_s:
            break  # a failure already: repeating it only costs more time over the limit
    assert answer is not None
    setup_s, solve_s = _median(setups), _median(solves)
    overhead_s = max(0.0, _median([w - a - b for w, a, b in zip(walls, setups, solves)]))
    nan = math.nan
    primal = dual = gap = err_ref = nan
    accurate = False
    if answer.x is not None:
        # Recomputed here from the problem data: an answer built by anyone is judged the same way.
        judge = judge_qp if problem.qp is not None else problem.judge
        verdict = judge(problem, answer, tol)
        primal, dual, gap, accurate = verdict.primal, verdict.dual, verdict.gap, verdict.accurate
        if problem.reference_x is not None:
            ref = problem.reference_x
            x = np.asarray(answer.x, dtype=float)
            err_ref = float(np.max(np.abs(x - ref)) / max(1.0, float(np.max(np.abs(ref)))))
    found = bool(answer.found and answer.x is not None)
    in_time = setup_s + solve_s <= time_limit_s
    return Run(
        problem=problem.name, program=problem.program, edges=problem.edges, backend=backend,
        tolerance=tier, status=_status(answer, found, accurate, in_time),
        native_status=answer.native_status, found=found, success=bool(found and accurate and in_time),
        setup_time_s=setup_s, solve_time_s=solve_s, iterations=answer.iterations,
        primal_residual=primal, dual_residual=dual, duality_gap=gap, error_vs_reference=err_ref,
        overhead_s=overhead_s,
    )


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
        shift_s: the shift of the shifted geometric mean (qpbenchmark: 10 s).
        max_workers, scheduler, client, progress: where to run, as in
            :func:`onnverify.campaign.map_tasks` (default: serially here, for clean timings).
        connect_timeout_s: how long to wait for ``scheduler`` before raising.
        blas_threads: BLAS threads during each run (default 1, as the QP backends are
            single-threaded; ``None`` leaves the BLAS as it is).

    Returns:
        A :class:`Comparison`; rows in the order problems x backends x tiers.

    Raises:
        UnknownBackend: a backend name that is neither registered nor a runner (suggests one).
        BackendNotInstalled: a registered backend whose package is missing (the pip command).
        InvalidOptionError: a tolerance tier that does not exist, ``repeats < 1``, a bad limit.
        ProblemError: a problem that is neither a QP nor a BenchProblem, or repeated names.
    """
    items = _as_problems(problems)
    if isinstance(tolerance, (str, Tolerance)):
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
    tasks = [(p, k, t, repeats, float(time_limit_s), task_threads)
             for p in items for k in names for t in tiers]
    if serial:
        with _blas_limit(blas_threads):
            runs = [run_one(task) for task in tasks]
    else:
        from onnverify.campaign import map_tasks

        runs = map_tasks(run_one, tasks, scheduler=scheduler, client=client,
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
