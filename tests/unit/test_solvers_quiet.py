"""Solves print nothing (issue 14: numpy RuntimeWarnings and native solver output reached the
console). Every installed backend runs in one child process, whose file descriptors 1 and 2
are captured, so ``printf`` from C/C++ code is seen as well as Python output and warnings;
a positive control (OSQP with ``verbose`` on) shows that the capture does see native output."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

import solvers

CHILD = textwrap.dedent('''
    import sys
    import numpy as np
    import solvers
    from solvers import QP
    from solvers.errors import SolverError

    problems = {
        "equality": QP(np.eye(2), [1.0, -1.0], A=[[1.0, 1.0]], b=[1.0]),
        "box": QP(np.eye(3), [1.0, -1.0, 0.5], G=[[1.0, 1.0, 1.0]], h=[0.5],
                  lb=[-1.0, -1.0, -1.0], ub=[1.0, 1.0, 1.0]),
        "infeasible": QP(np.eye(2), [0.0, 0.0], G=[[1.0, 0.0], [-1.0, 0.0]], h=[-1.0, -1.0]),
        "unbounded": QP(np.diag([1.0, 0.0]), [0.0, -1.0], G=[[1.0, 0.0]], h=[1.0]),
        "inconsistent": QP(np.eye(2), [0.0, 0.0], A=[[1.0, 1.0], [2.0, 2.0]], b=[1.0, 3.0]),
        "ill_conditioned": QP(np.diag([1e-10, 1.0]), [1.0, 1.0], lb=[-1e3, -1.0],
                              ub=[1e3, 1.0]),
    }
    with open(sys.argv[1], "w") as log:
        for backend in sys.argv[2:]:
            for name, qp in problems.items():
                try:
                    outcome = solvers.solve(qp, backend).status.name
                except SolverError as err:  # UnsupportedProblem, SingularKKTError...
                    outcome = type(err).__name__
                log.write(f"{backend} {name} {outcome}\\n")
''')


def _run(tmp_path, code: str, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    env["PYTHONWARNINGS"] = "default"  # show every warning once: none may come
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=300)


def test_every_installed_backend_is_silent_on_feasible_and_infeasible_problems(tmp_path):
    backends = solvers.available_backends()
    log = tmp_path / "outcomes.txt"
    proc = _run(tmp_path, CHILD, str(log), *backends)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""
    outcomes = [line.split() for line in log.read_text().splitlines()]
    assert len(outcomes) == 6 * len(backends)  # every solve ran
    by_case = {(b, p): o for b, p, o in outcomes}
    # The infeasible problems were really reached (not all refused before solving).
    assert by_case.get(("osqp", "infeasible"), "PRIMAL_INFEASIBLE") == "PRIMAL_INFEASIBLE"
    assert any(o == "PRIMAL_INFEASIBLE" for (_, p), o in by_case.items() if p == "infeasible")


@pytest.mark.backend("osqp")
def test_the_capture_sees_native_output_when_verbose_is_asked_for(tmp_path):
    code = ("import numpy as np, solvers\n"
            "solvers.solve(solvers.QP(np.eye(2), [1.0, 1.0]), 'osqp', options={'verbose': True})\n")
    proc = _run(tmp_path, code)
    assert proc.returncode == 0, proc.stderr
    assert "OSQP" in proc.stdout  # printed by the C library, not by Python


def test_import_and_listing_stay_quiet_and_lazy(tmp_path):
    code = textwrap.dedent('''
        import sys
        import solvers
        from solvers._internal import plugins
        assert plugins._CACHE is None, "plug-ins discovered at import"
        names = solvers.all_backends()
        assert plugins._CACHE is not None
        heavy = [m for m in ("osqp", "cvxpy", "casadi", "proxsuite") if m in sys.modules]
        assert not heavy, heavy
    ''')
    proc = _run(tmp_path, code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""
