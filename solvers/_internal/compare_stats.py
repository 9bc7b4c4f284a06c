"""Statistics of a backend comparison (qpbenchmark ``results.py``): the shifted geometric
mean, the per-(backend, tier) summary and the Dolan-More performance profile (definitions:
the docstring of :mod:`solvers.comparison`, which re-exports the public names)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from solvers.errors import InvalidOptionError

if TYPE_CHECKING:
    from solvers._internal.compare_records import Run
    from solvers.comparison import Comparison

__all__ = ["SHIFT_S", "BackendSummary", "performance_profile", "shifted_geometric_mean",
           "summarize"]

#: qpbenchmark's shift for run times, in seconds.
SHIFT_S = 10.0


@dataclass(frozen=True)
class BackendSummary:
    """Per (backend, tier) statistics of a :class:`Comparison` (definitions: module docstring).

    Attributes:
        backend, tolerance: which backend, at which tier.
        problems: rows counted.
        success_rate: fraction of successes; flag_correct_rate: fraction of rows where the
            backend's claim (found) equalled our verdict (success).
        shifted_geometric_mean_s: ``exp(mean(log(t + shift))) - shift`` of the timed span
            ``t`` (``Run.time_s``: build + setup + solve + check), failures charged the
            time limit; relative_sgm: divided by the best backend's.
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



def summarize(comparison: Comparison) -> list[BackendSummary]:
    """One :class:`BackendSummary` per (tier, backend) of ``comparison``, tiers outer."""
    out = []
    for tier in comparison.tiers:
        runs = [r for r in comparison.runs if r.tolerance == tier]
        sgm = {}
        for k in sorted({r.backend for r in runs}):
            mine = [r for r in runs if r.backend == k]
            times = [_charged_time(r, comparison.time_limit_s) for r in mine]
            sgm[k] = shifted_geometric_mean(times, comparison.shift_s)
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
