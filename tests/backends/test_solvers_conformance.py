"""The conformance corpus (``solvers.corpus``) run on every registered backend.

For each (backend, problem): a problem class the backend cannot handle must be refused with
a ``solvers.errors`` exception; an infeasible problem must be reported as such by backends
that detect infeasibility and never as OPTIMAL by any; a problem with a known minimizer must
come back OPTIMAL (except for the recorded limitations below) and, whenever OPTIMAL, with
``x`` at the known minimizer and residuals that meet the tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers import Status, compute_residuals, solve
from solvers.corpus import conformance_corpus
from solvers.errors import SingularKKTError, UnsupportedProblem

CORPUS = conformance_corpus()
BACKENDS = solvers.all_backends()

# (backend, problem) -> why the backend does not reach OPTIMAL there. These are still run:
# the test then checks that the answer is not OPTIMAL-and-wrong.
KNOWN_LIMITATIONS = {
    ("casadi:highs", "ill_conditioned"): "HiGHS QP stops with stationarity ~1e-5 relative",
    ("casadi:proxqp", "tiny_n1"): "the plugin cannot enable ProxQP's duality-gap test",
    ("casadi:daqp", "psd_pd_on_nullspace"): "DAQP requires P positive definite",
}


def _params():
    for name in BACKENDS:
        for problem in CORPUS:
            yield pytest.param(name, problem, marks=pytest.mark.backend(name),
                               id=f"{name}-{problem.name}")


def _refusal(name: str, problem) -> bool:
    caps = solvers.get_backend(name).capabilities
    if caps.max_n is not None and problem.qp.n > caps.max_n:
        return True
    return any(not getattr(caps, f) for f in problem.features & {"inequalities", "bounds",
                                                       "equalities_with_inequalities"})


@pytest.mark.parametrize(("name", "problem"), list(_params()))
def test_backend_on_corpus(name, problem):
    caps = solvers.get_backend(name).capabilities
    if _refusal(name, problem):
        with pytest.raises(UnsupportedProblem, match=name):
            solve(problem.qp, name)
        return
    if "rank_deficient_equalities" in problem.features and not caps.rank_deficient_equalities:
        try:
            sol = solve(problem.qp, name)
        except SingularKKTError as err:
            assert err.reason == "rank_deficient_A" and err.dependent_rows
            return
        # no exception: it must not claim an optimum it does not have
        if sol.status is Status.OPTIMAL:
            np.testing.assert_allclose(sol.x, problem.x, atol=problem.x_tol)
        return

    sol = solve(problem.qp, name)
    assert sol.qp is problem.qp and sol.backend == name
    if problem.expected is not Status.OPTIMAL:
        assert sol.status is not Status.OPTIMAL
        if caps.infeasibility_detection and (name, problem.name) not in KNOWN_LIMITATIONS:
            assert sol.status is problem.expected, sol
        if sol.status in (Status.PRIMAL_INFEASIBLE, Status.DUAL_INFEASIBLE):
            # never taken on trust: the backend's certificate, or one found from the data
            assert "certificate_source" in sol.info, sol.info
            assert sol.info["certificate_verified"] is not False or sol.info[
                "certificate_source"].startswith("solvers")
        return

    if (name, problem.name) not in KNOWN_LIMITATIONS:
        assert sol.status is Status.OPTIMAL, sol
    if sol.status is Status.OPTIMAL:
        np.testing.assert_allclose(sol.x, problem.x, atol=problem.x_tol)
        assert sol.objective == pytest.approx(problem.objective, rel=1e-4, abs=1e-5)
        assert sol.residuals.is_accurate("default")
    if sol.x is not None:
        assert sol.residuals == compute_residuals(problem.qp, sol.x, sol.y, sol.z, sol.z_box)


def _tier_params():
    for name in BACKENDS:
        for tier in ("low", "default", "high"):
            yield pytest.param(name, tier, marks=pytest.mark.backend(name), id=f"{name}-{tier}")


# backend -> tiers it cannot meet on the mixed problem, and why
TIER_LIMITATIONS = {
    "casadi:highs": {"high": "HiGHS QP's stationarity stalls near 1e-8"},
}


@pytest.mark.parametrize(("name", "tier"), list(_tier_params()))
def test_backend_meets_each_tier(name, tier):
    """The tier is mapped to native options so that it is actually met."""
    by_name = {p.name: p for p in CORPUS}
    problem = by_name["equality_only" if name == "direct" else "inequalities_only"
                      if name == "casadi:proxqp" else "mixed"]
    sol = solve(problem.qp, name, tolerance=tier)
    if tier in TIER_LIMITATIONS.get(name, {}):
        assert sol.status is not Status.OPTIMAL or sol.residuals.is_accurate(tier)
        return
    assert sol.status is Status.OPTIMAL, sol
    assert sol.residuals.is_accurate(tier)
    assert sol.tolerance == solvers.TIERS[tier]


def _backend_params():
    for name in BACKENDS:
        yield pytest.param(name, marks=pytest.mark.backend(name), id=name)


@pytest.mark.parametrize("name", list(_backend_params()))
def test_positive_definite_qp_is_never_dual_infeasible(name):
    """P = diag(1e-10, 1) is positive definite: the minimizer (-1e10, -1) is far away but
    exists. osqp, proxsuite, casadi:osqp and cvxpy:osqp claimed DUAL_INFEASIBLE (issue 14)."""
    qp = solvers.QP(np.diag([1e-10, 1.0]), [1.0, 1.0])
    assert qp.is_strictly_convex
    try:
        sol = solve(qp, name)
    except SingularKKTError:  # pragma: no cover - direct's condition limit, also acceptable
        return
    assert sol.status is not Status.DUAL_INFEASIBLE, sol
    if sol.info.get("reason", "").startswith("DUAL_INFEASIBLE is impossible"):
        assert sol.status is Status.ERROR
    if sol.status is Status.OPTIMAL:
        np.testing.assert_allclose(sol.x, [-1e10, -1.0], rtol=1e-5)


@pytest.mark.parametrize("name", list(_backend_params()))
def test_every_backend_is_rejudged_by_solve(name, monkeypatch):
    """The backend module's own Solution goes through solvers.solution.judge (one place)."""
    import solvers.interface as interface

    calls = []
    real = interface.judge

    def spy(answer, qp, **kw):
        calls.append(answer)
        return real(answer, qp, **kw)

    monkeypatch.setattr(interface, "judge", spy)
    problem = next(p for p in CORPUS if p.name == "equality_only")
    sol = solve(problem.qp, name)
    assert len(calls) == 1 and sol.residuals == compute_residuals(
        problem.qp, sol.x, sol.y, sol.z, sol.z_box)
