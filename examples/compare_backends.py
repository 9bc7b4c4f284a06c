"""Solve one sparse QP on every installed backend and print status, time and residuals.

The problem is a scene-like equality-constrained QP (``solvers.corpus.grid_cycle_qp``): a
grid-graph Laplacian plus a ridge as ``P`` and cycle constraints around grid faces as
``A x = b``. Every status is decided by ``solvers`` from residuals it recomputes from the
problem data, and every ``x`` is compared with the ``direct`` (KKT factorization) answer.

Run::

    python examples/compare_backends.py [--n 300] [--tolerance default]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import solvers  # noqa: E402
from solvers.corpus import grid_cycle_qp  # noqa: E402
from solvers.errors import SolverError, UnsupportedProblem  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=300, help="number of variables")
    parser.add_argument("--tolerance", default="default", choices=sorted(solvers.TIERS))
    args = parser.parse_args(argv)

    qp = grid_cycle_qp(args.n)
    reference = solvers.solve(qp, "direct", tolerance="high").check_optimal()
    print(f"{qp}; tolerance tier {args.tolerance!r}")
    header = (f"{'backend':16s} {'status':18s} {'setup ms':>9s} {'solve ms':>9s} {'iter':>5s} "
              f"{'primal':>9s} {'station.':>9s} {'dual sign':>9s} {'gap':>9s} {'|x-x_ref|':>9s}")
    print(header)
    print("-" * len(header))
    failures = 0
    for name in solvers.available_backends():
        try:
            sol = solvers.solve(qp, name, tolerance=args.tolerance)
        except UnsupportedProblem as err:
            print(f"{name:16s} refused: {err.feature}")
            continue
        except SolverError as err:
            print(f"{name:16s} {type(err).__name__}: {err}")
            failures += 1
            continue
        r = sol.residuals
        err_x = np.abs(sol.x - reference.x).max() if sol.x is not None else float("nan")
        iters = "-" if sol.iterations is None else str(sol.iterations)
        if r is None:
            cols = f"{'-':>9s} {'-':>9s} {'-':>9s} {'-':>9s}"
        else:
            cols = (f"{r.primal_rel:9.1e} {r.stationarity_rel:9.1e} {r.dual_sign_rel:9.1e} "
                    f"{r.gap_rel:9.1e}")
        print(f"{name:16s} {sol.status.name:18s} {sol.setup_time_s * 1e3:9.2f} "
              f"{sol.solve_time_s * 1e3:9.2f} {iters:>5s} {cols} {err_x:9.1e}")
        failures += sol.status is not solvers.Status.OPTIMAL
    print(f"\n{failures} backend(s) did not reach OPTIMAL at tier {args.tolerance!r}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
