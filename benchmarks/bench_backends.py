"""Benchmark the QP backends on equality-constrained sparse QPs (not collected by pytest).

Problems: ``solvers.corpus.grid_cycle_qp(n)`` for n = 500, 2000, 20000 with n // 7 cycle
constraints (a grid-graph Laplacian plus a ridge, as in the ONN consensus programs).
For every backend and size: the median setup and solve time over ``--repeats`` runs in this
process, the status, and the error ``max |x - x_direct|`` against ``direct``. Then:

* the factorization candidates for ``direct`` (QDLDL on the regularized KKT matrix with
  refinement, SuperLU with COLAMD) timed on the same KKT matrices;
* a re-solve with a reused factorization (``solvers.direct.factorize(qp).solve(q=...)``)
  against the cold solve of the fastest iterative backend;
* our wrapper's overhead over a native OSQP and ProxQP call with the same settings at
  n = 2000, measured alternately in the same run.

Run::

    python benchmarks/bench_backends.py            # every backend, n = 500, 2000, 20000
    python benchmarks/bench_backends.py --sizes 500 2000 --backends direct osqp proxsuite
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import solvers  # noqa: E402
from solvers.corpus import grid_cycle_qp  # noqa: E402
from solvers.errors import SolverError, UnsupportedProblem  # noqa: E402


def _median(values: list[float]) -> float:
    return statistics.median(values)


def bench_backend(qp, name: str, repeats: int, budget_s: float):
    """Median setup, solve and total times; fewer runs only if one run exceeds the budget.

    ``total`` is the span from the QP in to the judged solution out, the same for every
    backend (conversion to the native form, setup, solve, our residual check); the QP's cached
    native forms are dropped before every run, so no repeat reuses the first one's conversion.
    """
    from solvers._internal.cache import forget

    setups, solves, totals, cpus, sol = [], [], [], [], None
    for _ in range(repeats):
        forget(qp)
        t0, c0 = time.perf_counter(), time.process_time()
        sol = solvers.solve(qp, name)
        totals.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        setups.append(sol.setup_time_s)
        solves.append(sol.solve_time_s)
        if totals[-1] > budget_s:
            break
    return _median(setups), _median(solves), _median(totals), _median(cpus), len(totals), sol


def bench_factorizations(qp, repeats: int) -> dict[str, tuple[float, float]]:
    """Median (wall, CPU) seconds of ``factorize(qp, method=...)`` (assembly, factorization
    and condition estimate) for each candidate."""
    out = {}
    for method in ("qdldl", "splu"):
        walls, cpus = [], []
        for _ in range(repeats):
            c0 = time.process_time()
            walls.append(solvers.direct.factorize(qp, method=method).setup_time_s)
            cpus.append(time.process_time() - c0)
        out[method] = (_median(walls), _median(cpus))
    return out


def bench_resolve(qp, repeats: int) -> tuple[float, float]:
    """(wall, CPU) median seconds of ``factorize(qp).solve(q=...)`` with fresh random ``q``."""
    fac = solvers.direct.factorize(qp)
    rng = np.random.default_rng(1)
    times = []
    cpus = []
    for _ in range(repeats):
        q = rng.standard_normal(qp.n)
        t0, c0 = time.perf_counter(), time.process_time()
        sol = fac.solve(q=q)
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        assert sol.status is solvers.Status.OPTIMAL, sol
    return _median(times), _median(cpus)


def _native_osqp(qp):
    import osqp
    import scipy.sparse as sp

    from solvers.backends.osqp_ import native_settings
    from solvers._internal.stacking import two_sided

    ts = two_sided(qp)
    Pu = sp.triu(qp.P, format="csc")
    settings = native_settings(solvers.TIERS["default"], None, None)

    def run():
        solver = osqp.OSQP()
        solver.setup(Pu, qp.q, ts.C, ts.l, ts.u, **settings)
        return solver.solve(raise_error=False)

    return run


def _native_proxsuite(qp):
    import proxsuite

    eps = solvers.TIERS["default"].tightest / 10

    def run():
        solver = proxsuite.proxqp.sparse.QP(qp.n, qp.n_eq, 0)
        s = solver.settings
        s.verbose = False
        s.eps_abs = s.eps_rel = eps
        s.check_duality_gap = True
        s.eps_duality_gap_abs = s.eps_duality_gap_rel = eps
        s.eps_primal_inf = s.eps_dual_inf = min(1e-4, eps * 1e-2)
        s.max_iter = 10000
        s.initial_guess = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        solver.init(qp.P, qp.q, qp.A, qp.b, None, None, None)
        solver.solve()
        return solver.results

    return run


def bench_overhead(qp, repeats: int) -> dict[str, tuple[float, float, float, float]]:
    """Median (native wall, wrapper wall, native CPU, wrapper CPU) seconds, the two runs
    interleaved so that both see the same machine load. CPU time (``process_time``) is the
    less noisy measure on a shared machine: descheduling adds wall time, not CPU time."""
    out = {}
    for name, native in (("osqp", _native_osqp(qp)), ("proxsuite", _native_proxsuite(qp))):
        native()
        solvers.solve(qp, name)  # warm both paths (imports, caches)
        t_native, t_wrapped, c_native, c_wrapped = [], [], [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            native()
            t_native.append(time.perf_counter() - t0)
            c_native.append(time.process_time() - c0)
            t0, c0 = time.perf_counter(), time.process_time()
            solvers.solve(qp, name)
            t_wrapped.append(time.perf_counter() - t0)
            c_wrapped.append(time.process_time() - c0)
        out[name] = (_median(t_native), _median(t_wrapped), _median(c_native),
                     _median(c_wrapped))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 2000, 20000])
    parser.add_argument("--backends", nargs="+", default=None)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--budget-s", type=float, default=30.0,
                        help="stop repeating a backend once one run exceeds this")
    args = parser.parse_args(argv)
    names = args.backends or solvers.available_backends()
    import importlib

    for name in names:  # imported before any timing: an import (cvxpy: ~1 s) is no solve
        package = solvers.get_backend(name).package
        if package is not None:
            importlib.import_module(package)

    print(f"# machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f} at start; python {platform.python_version()}")
    print(f"# median over {args.repeats} runs in one process; times in ms (wall clock unless "
          "marked CPU: process_time, which descheduling on a shared machine does not inflate)\n")
    print("| n | backend | setup | solve | total | total CPU | runs | status | "
          "max abs err vs direct |")
    print("|---:|---|---:|---:|---:|---:|---:|---|---:|")
    summary = {}
    for n in args.sizes:
        qp = grid_cycle_qp(n)
        ref = solvers.solve(qp, "direct", tolerance="high")
        rows = {}
        for name in names:
            try:
                setup, solve_t, total, cpu, runs, sol = bench_backend(qp, name, args.repeats,
                                                                 args.budget_s)
            except UnsupportedProblem as err:
                print(f"| {n} | {name} | - | - | - | - | 0 | refused: {err.feature} | - |")
                continue
            except SolverError as err:
                print(f"| {n} | {name} | - | - | - | - | 0 | {type(err).__name__} | - |")
                continue
            error = np.abs(sol.x - ref.x).max() if sol.x is not None else float("nan")
            rows[name] = (total, sol.status, cpu)
            print(f"| {n} | {name} | {setup * 1e3:.1f} | {solve_t * 1e3:.1f} | "
                  f"{total * 1e3:.1f} | {cpu * 1e3:.1f} | {runs} | {sol.status.name} | "
                  f"{error:.1e} |")
        summary[n] = (qp, rows)

    print("\n## direct: factorization candidates (median factorize time, ms)\n")
    print("| n | qdldl wall | qdldl CPU | splu wall | splu CPU | CPU ratio splu/qdldl |")
    print("|---:|---:|---:|---:|---:|---:|")
    for n, (qp, _) in summary.items():
        f = bench_factorizations(qp, args.repeats)
        print(f"| {n} | {f['qdldl'][0] * 1e3:.1f} | {f['qdldl'][1] * 1e3:.1f} | "
              f"{f['splu'][0] * 1e3:.1f} | {f['splu'][1] * 1e3:.1f} | "
              f"{f['splu'][1] / f['qdldl'][1]:.2f} |")

    print("\n## goals\n")
    for n, (qp, rows) in summary.items():
        optimal = {k: v[0] for k, v in rows.items() if v[1] is solvers.Status.OPTIMAL}
        if not optimal or "direct" not in optimal:
            continue
        fastest = min(optimal, key=optimal.get)
        iterative = {k: v for k, v in optimal.items() if k != "direct"}
        line = f"- n = {n}: fastest OPTIMAL backend `{fastest}` ({optimal[fastest] * 1e3:.1f} ms)"
        if iterative:
            best_it = min(iterative, key=iterative.get)
            wall, cpu = bench_resolve(qp, max(args.repeats, 20))
            cold_cpu = rows[best_it][2]
            line += (f"; re-solve with reused factorization {wall * 1e3:.2f} ms wall, "
                     f"{cpu * 1e3:.2f} ms CPU vs cold `{best_it}` {iterative[best_it] * 1e3:.1f} ms "
                     f"wall, {cold_cpu * 1e3:.1f} ms CPU: {iterative[best_it] / wall:.0f}x wall, "
                     f"{cold_cpu / cpu:.0f}x CPU")
        print(line)
    if 2000 in summary:
        qp = summary[2000][0]
        for name, (nat, wrap, nat_cpu, wrap_cpu) in bench_overhead(qp, max(args.repeats, 30)).items():
            print(f"- n = 2000 wrapper overhead over native `{name}`: wall {nat * 1e3:.2f} ms "
                  f"native vs {wrap * 1e3:.2f} ms solvers.solve ({(wrap / nat - 1) * 100:+.1f}%); "
                  f"CPU {nat_cpu * 1e3:.2f} vs {wrap_cpu * 1e3:.2f} ms "
                  f"({(wrap_cpu / nat_cpu - 1) * 100:+.1f}%)")
    print(f"\n# load average {os.getloadavg()[0]:.1f} at end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
