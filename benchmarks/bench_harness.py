"""Overhead of the comparison harness (``solvers.compare``) per (problem, backend) run.

On CPL problems of random geometric scenes with 10^2, 10^3, 10^4 edges, measured in the same
process:

* the fastest solve: the median wall time of the bare call a user would make
  (``solvers.solve(qp, backend)`` for direct and osqp; ``onnverify.solve(program,
  backend="structured")``), the fastest of them;
* the harness's own time per run: :func:`solvers.comparison.run_one` around a solve that returns
  instantly (a stored answer), so that only what the harness adds is timed: the BLAS thread
  limit, the timing, judging the answer from residuals, the reference error, the row. Two
  paths: a registered backend (the residuals ``solvers.solve`` computed are kept) and a runner
  of our own (residuals recomputed from the QP data).

Timing the difference of two noisy wall times instead would drown a few microseconds in the
noise of a loaded machine. Goal (issue 6): harness time < 5% of the fastest solve.

Run: ``python benchmarks/bench_harness.py [--repeats 15] [--sizes 100 1000 10000]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from dataclasses import replace

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import solvers.interface  # noqa: E402
from onnverify.benchsets import BenchSpec, build_benchset  # noqa: E402
from onnverify.programs import solve as solve_program  # noqa: E402
from solvers.comparison import Answer, _blas_controller, run_one  # noqa: E402
from solvers.tolerance import TIERS  # noqa: E402

# proxsuite is left out: never the fastest here, and a single 10^4-edge CPL solve takes ~1 min.
BACKENDS = ("direct", "osqp")
_STORED: dict[str, object] = {}


def _instant_runner(problem, tolerance, time_limit_s):
    return _STORED["answer"]


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=15, help="solves per backend")
    parser.add_argument("--harness-repeats", type=int, default=300)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    args = parser.parse_args()
    tol = TIERS["default"]
    print(f"{'edges':>6} {'fastest solve':>14} {'(ms)':>9} {'harness, backend (us)':>22} "
          f"{'%':>6} {'harness, runner (us)':>21} {'%':>6}")
    real_solve = solvers.interface.solve
    with _blas_controller().limit(limits=1, user_api="blas"):
        for size in args.sizes:
            (problem,) = build_benchset(BenchSpec(programs=("cpl",), sizes=(size,)))
            times = {b: _median_time(lambda b=b: real_solve(problem.qp, b, tolerance=tol),
                                     args.repeats) for b in BACKENDS}
            times["structured"] = _median_time(
                lambda: solve_program(problem.source, backend="structured", tolerance=tol),
                args.repeats)
            fastest = min(times, key=times.get)
            stored = real_solve(problem.qp, "direct", tolerance=tol)

            # Registered-backend path: solvers.solve returns the stored Solution at once.
            solvers.interface.solve = lambda *a, **k: stored
            try:
                # As compare() runs serially: the BLAS limit is already held (task: None).
                task = (problem, "direct", tol, 1, 60.0, None)
                t_backend = _median_time(lambda: run_one(task), args.harness_repeats)
            finally:
                solvers.interface.solve = real_solve

            # Runner path: a competitor of our own, judged by recomputed residuals.
            _STORED["answer"] = Answer.from_solution(stored)
            timed = replace(problem, runners={"instant": _instant_runner})
            task = (timed, "instant", tol, 1, 60.0, None)
            t_runner = _median_time(lambda: run_one(task), args.harness_repeats)

            base = times[fastest]
            print(f"{problem.edges:>6} {fastest:>14} {1e3 * base:>9.3f} {1e6 * t_backend:>22.1f} "
                  f"{100 * t_backend / base:>5.1f}% {1e6 * t_runner:>21.1f} "
                  f"{100 * t_runner / base:>5.1f}%")


if __name__ == "__main__":
    main()
