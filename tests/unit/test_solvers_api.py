"""Unit tests of the solvers interface: validation, residuals, registry, errors, direct."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

import solvers
from solvers import QP, Status, Tolerance, compute_residuals, solve
from solvers.errors import (
    BackendFailed,
    BackendNotInstalled,
    BoundsError,
    InvalidOptionError,
    MissingDataError,
    NonFiniteError,
    NotConvexError,
    NotOptimal,
    NotSymmetricError,
    ProblemError,
    ShapeError,
    SingularKKTError,
    SolverError,
    UnknownBackend,
    UnsupportedProblem,
)

I2 = np.eye(2)
QP2 = QP(I2, [1.0, -1.0], A=[[1.0, 1.0]], b=[1.0])
QP2_INEQ = QP(I2, [1.0, -1.0], G=[[1.0, 0.0]], h=[0.0])

BAD_INPUTS = [
    (lambda: QP(np.ones((2, 3)), [0, 0]), ShapeError, r"P: expected a square matrix"),
    (lambda: QP([[1, 0], [0, np.nan]], [0, 0]), NonFiniteError, r"P: expected finite"),
    (lambda: QP([[1, 1], [0, 1]], [0, 0]), NotSymmetricError, r"P: expected a symmetric"),
    (lambda: QP(-I2, [0, 0]), NotConvexError, r"P\[0,0\] = -1"),
    (lambda: QP([[1, 2], [2, 1]], [0, 0]), NotConvexError, r"2x2 principal minor"),
    (lambda: QP([[2, 1, 1], [1, 2, -1], [1, -1, 0.6]], [0, 0, 0]), NotConvexError,
     r"smallest eigenvalue"),
    (lambda: QP(None, [0]), MissingDataError, r"P: expected an \(n, n\) matrix"),
    (lambda: QP("P", [0]), ProblemError, r"P: expected a 2-D numeric array"),
    (lambda: QP(I2, [0, 0, 0]), ShapeError, r"q: expected a vector of length 2, got shape \(3,\)"),
    (lambda: QP(I2, [0, np.nan]), NonFiniteError, r"q: expected no NaN"),
    (lambda: QP(I2, [0, np.inf]), NonFiniteError, r"q: expected finite"),
    (lambda: QP(I2, [0, 0], A=[[1, 1]]), MissingDataError, r"b: expected it since A is given"),
    (lambda: QP(I2, [0, 0], b=[1]), MissingDataError, r"A: expected it since b is given"),
    (lambda: QP(I2, [0, 0], A=[[1, 1, 1]], b=[1]), ShapeError, r"A: expected 2 columns"),
    (lambda: QP(I2, [0, 0], A=[[1, 1]], b=[1, 2]), ShapeError, r"b: expected a vector of length 1"),
    (lambda: QP(I2, [0, 0], A=[[1, 1]], b=[np.inf]), NonFiniteError, r"b: expected finite"),
    (lambda: QP(I2, [0, 0], G=[[1, 0]], h=[-np.inf]), NonFiniteError, r"h\[0\] = -inf"),
    (lambda: QP(I2, [0, 0], lb=[0, 2], ub=[1, 1]), BoundsError, r"lb\[1\] = 2 > ub\[1\] = 1"),
    (lambda: QP(I2, [0, 0], lb=[np.inf, 0]), BoundsError, r"lb\[0\] = \+inf"),
    (lambda: QP(I2, [0, 0], ub=[0, -np.inf]), BoundsError, r"ub\[1\] = -inf"),
    (lambda: QP2.with_vectors(b=[1, 2]), ShapeError, r"b: expected a vector of length 1"),
    (lambda: solve("not a qp"), ProblemError, r"qp: expected a solvers.QP, got str"),
    (lambda: solve(QP2, "osq"), UnknownBackend, r"did you mean 'osqp'"),
    (lambda: solve(QP2, 42), UnknownBackend, r"not a known backend"),
    (lambda: solve(QP2, tolerance="medium"), InvalidOptionError, r"tolerance='medium'"),
    (lambda: Tolerance(primal=-1.0, dual=1e-6, gap=1e-6), InvalidOptionError,
     r"Tolerance.primal: expected a positive finite float, got -1.0"),
    (lambda: Tolerance(primal="x", dual=1e-6, gap=1e-6), InvalidOptionError, r"Tolerance.primal"),
    (lambda: solve(QP2, "osqp", max_iter=0), InvalidOptionError, r"max_iter=0"),
    (lambda: solve(QP2, "osqp", max_iter=True), InvalidOptionError, r"max_iter=True"),
    (lambda: solve(QP2, "osqp", time_limit_s=-1), InvalidOptionError, r"time_limit_s=-1"),
    (lambda: solve(QP2, "proxsuite", time_limit_s=1.0, max_iter=5), InvalidOptionError,
     r"'proxsuite': with a time limit the solve runs in a worker process killed at the limit.*does not take max_iter"),
    (lambda: solve(QP2, "osqp", warm_start=[1.0]), InvalidOptionError,
     r"warm_start.x: expected 2 finite values"),
    (lambda: solve(QP2, "direct", warm_start=[1.0, 0.0]), InvalidOptionError,
     r"'direct' does not use a warm start"),
    (lambda: solve(QP2, "osqp", options=[("rho", 1)]), InvalidOptionError, r"options="),
    (lambda: solve(QP2, "direct", options={"x": 1}), InvalidOptionError, r"no native options"),
    (lambda: solve(QP2, "proxsuite", options={"epsabs": 1}), InvalidOptionError,
     r"options\['epsabs'\]: not a ProxQP setting"),
    (lambda: solve(QP2_INEQ, "direct"), UnsupportedProblem,
     r"'direct' does not support inequality constraints"),
    (lambda: solve(QP(I2, [0, 0], lb=[0, 0]), "direct"), UnsupportedProblem, r"bounds"),
    (lambda: solve(QP(I2, [0, 0], A=[[1, 1], [2, 2]], b=[1, 2]), "direct"), SingularKKTError,
     r"A is rank-deficient: rows \[0\]"),
    (lambda: solve(QP(np.diag([1.0, 0.0]), [0, 0], A=[[1, 0]], b=[1]), "direct"),
     SingularKKTError, r"P is not positive definite on the null space of A"),
    (lambda: solvers.direct.factorize(QP(np.zeros((2, 2)), [1, 0])), SingularKKTError,
     r"d'Pd = 0"),
    (lambda: solve(QP(np.eye(600), np.zeros(600)), "casadi:qpoases"), UnsupportedProblem,
     r"n = 600 > 500"),
    (lambda: solve(QP(I2, [0, 0], A=[[1, 1]], b=[1], G=[[1, 0]], h=[0]), "casadi:proxqp"),
     UnsupportedProblem, r"equality and inequality rows"),
    (lambda: solve(QP2, "osqp", tol="high"), TypeError, r"tol"),
    (lambda: solvers.direct.factorize(QP2).solve(c=[1, 1]), TypeError, r"c"),
]


@pytest.mark.parametrize(("call", "error", "match"), BAD_INPUTS,
                         ids=[f"{i}-{e.__name__}" for i, (_, e, _) in enumerate(BAD_INPUTS)])
def test_bad_input_raises_clear_error(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_problem_errors_are_value_errors_and_name_the_field():
    with pytest.raises(ValueError) as info:
        QP(I2, [0, 0], lb=[0, 2], ub=[1, 1])
    assert isinstance(info.value, SolverError) and info.value.field == "lb"


def test_counterexample_from_style_is_rejected():
    """min x^2/2 s.t. x <= 1 with x = 1, z = -1: stationary, feasible, but z < 0."""
    qp = QP([[1.0]], [0.0], G=[[1.0]], h=[1.0])
    res = compute_residuals(qp, [1.0], z=[-1.0])
    assert res.stationarity_abs == 0.0 and res.primal_abs == 0.0
    assert res.dual_sign_abs == 1.0
    assert not res.is_accurate("low")
    assert compute_residuals(qp, [0.0], z=[0.0]).is_accurate("high")


def test_residuals_known_values():
    """Each residual against a hand computation (our sign convention Px+q+A'y+G'z+z_box=0)."""
    qp = QP(I2, [1.0, 0.0], A=[[1.0, 1.0]], b=[1.0], G=[[1.0, 0.0]], h=[0.5],
            lb=[-1.0, -1.0], ub=[1.0, 1.0])
    # x = (1, 0.5) violates Ax = b by 0.5 and Gx <= h by 0.5
    res = compute_residuals(qp, [1.0, 0.5], y=[-1.0], z=[0.25], z_box=[-0.5, 0.0])
    assert res.primal_abs == pytest.approx(0.5)
    # Px + q + A'y + G'z + z_box = (1+1-1+0.25-0.5, 0.5+0-1) = (0.75, -0.5)
    assert res.stationarity_abs == pytest.approx(0.75)
    # z_box[0] = -0.5 at lb[0] = -1 (finite): sign fine; complementarity |0.5 (x0 - lb0)| = 1
    assert res.dual_sign_abs == 0.0
    assert res.complementarity_abs == pytest.approx(1.0)
    # gap = x'Px + q'x + b'y + h'z + ub'z_u - lb'z_l = 1.25 + 1 - 1 + 0.125 + 0 - (-1)(0.5)
    assert res.gap_abs == pytest.approx(1.875)
    assert res.primal_rel == pytest.approx(0.5 / 1.5)


def test_nan_solution_is_never_accurate():
    res = compute_residuals(QP2, [np.nan, 0.0], y=[0.0])
    assert np.isnan(res.primal_abs) and not res.is_accurate("low")


def test_qp_stores_read_only_csc_and_does_not_alias_input():
    P = np.eye(2)
    q = np.array([1.0, 2.0])
    qp = QP(P, q, A=sp.coo_array([[1.0, 1.0]]), b=[1.0])
    assert sp.isspmatrix_csc(qp.P) and sp.isspmatrix_csc(qp.A) and qp.G.shape == (0, 2)
    with pytest.raises(ValueError):
        qp.q[0] = 5.0
    q[0] = 9.0
    assert qp.q[0] == 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        qp.q = q  # type: ignore[misc]
    assert np.all(np.isinf(qp.lb)) and not qp.has_bounds


def test_solution_is_frozen_holds_its_qp_and_check_optimal_raises():
    sol = solve(QP2)
    assert sol.qp is QP2 and sol.status is Status.OPTIMAL and sol.check_optimal() is sol
    with pytest.raises(dataclasses.FrozenInstanceError):
        sol.x = None  # type: ignore[misc]
    infeasible = QP([[1.0]], [0.0], A=[[1.0]], b=[0.0], lb=[1.0])
    bad = solve(infeasible, "osqp")
    assert bad.status is Status.PRIMAL_INFEASIBLE and bad.residuals is None
    assert bad.info["certificate_verified"] is True
    with pytest.raises(NotOptimal, match="PRIMAL_INFEASIBLE") as info:
        bad.check_optimal()
    assert info.value.solution is bad


def test_solved_but_inaccurate_is_reported_inaccurate():
    """OSQP says "solved" on the ill-conditioned corpus problem when left at loose settings;
    its stationarity residual is ~4e-4, so the answer is INACCURATE, not OPTIMAL."""
    from solvers.corpus import conformance_corpus

    problem = next(p for p in conformance_corpus() if p.name == "ill_conditioned")
    sol = solve(problem.qp, "osqp",
                options={"eps_abs": 1e-3, "eps_rel": 1e-3, "polishing": False})
    assert sol.native_status == "OSQP_SOLVED"
    assert sol.status is Status.INACCURATE
    assert not sol.residuals.is_accurate("default")
    with pytest.raises(NotOptimal, match="INACCURATE"):
        sol.check_optimal()


def test_max_iter_keeps_residuals():
    sol = solve(QP2_INEQ, "osqp", max_iter=1, options={"polishing": False})
    assert sol.status is Status.MAX_ITER and sol.residuals is not None


def test_false_dual_infeasibility_claim_is_not_believed():
    """ProxQP claims DUAL_INFEASIBLE on an ill-conditioned problem at its default eps;
    the direction it returns is checked and the claim becomes ERROR."""
    Q, _ = np.linalg.qr(np.random.default_rng(3).standard_normal((6, 6)))
    P = Q @ np.diag(np.logspace(0, -7, 6)) @ Q.T
    qp = QP((P + P.T) / 2, Q @ np.logspace(0, -7, 6), A=np.ones((1, 6)), b=[1.0])
    sol = solve(qp, "proxsuite", options={"eps_dual_inf": 1e-4})
    assert sol.status is not Status.DUAL_INFEASIBLE or sol.info["certificate_verified"]


def test_backend_failure_is_chained():
    with pytest.raises(BackendFailed, match="osqp") as info:
        solve(QP2, "osqp", options={"rho": -1.0})
    assert info.value.__cause__ is not None


def test_backend_not_installed_lists_installed_and_pip(monkeypatch):
    from solvers import registry

    fake = dataclasses.replace(registry.get_backend("osqp"), name="fakeqp",
                               package="surely_not_a_package_xyz", pip="fakeqp")
    monkeypatch.setitem(registry._REGISTRY, "fakeqp", fake)
    with pytest.raises(BackendNotInstalled, match=r"pip install fakeqp.*installed backends: .*osqp"):
        solve(QP2, "fakeqp")
    assert "fakeqp" not in solvers.available_backends()


def test_registry_and_table():
    names = solvers.available_backends()
    assert {"direct", "osqp", "proxsuite", "proxsuite:dense", "cvxpy"} <= set(names)
    assert {f"casadi:{p}" for p in ("qpoases", "osqp", "proxqp", "highs", "daqp", "qrqp")} <= set(names)
    assert solvers.get_backend("casadi").name == "casadi:qpoases"
    rows = solvers.backend_table()
    assert [r["name"] for r in rows] == solvers.all_backends()
    for row in rows:
        assert {"name", "installed", "inequalities", "warm_start", "sparse", "duals"} <= set(row)
    direct = next(r for r in rows if r["name"] == "direct")
    assert direct["inequalities"] is False and direct["duals"] is True


def test_direct_factorization_reuse_and_diagnosis():
    fac = solvers.direct.factorize(QP2)
    a = fac.solve()
    b = fac.solve(q=[0.0, 0.0], b=[2.0])
    assert a.status is b.status is Status.OPTIMAL
    np.testing.assert_allclose(b.x, [1.0, 1.0])
    np.testing.assert_allclose(a.x + a.y * np.ones(2) + QP2.q, 0.0, atol=1e-12)
    assert b.setup_time_s == 0.0 and fac.setup_time_s > 0.0
    with pytest.raises(SingularKKTError) as info:
        solvers.direct.factorize(QP(np.diag([1.0, 0.0]), [0, 0], A=[[1, 0]], b=[1]))
    err = info.value
    assert err.reason == "P_not_pd_on_nullspace"
    np.testing.assert_allclose(np.abs(err.direction), [0.0, 1.0], atol=1e-12)


def test_warm_start_from_solution_reduces_iterations():
    qp = QP(np.diag([1.0, 2.0, 3.0]), [1.0, -1.0, 0.5], G=[[1.0, 1.0, 1.0]], h=[0.1],
            lb=[-1, -1, -1], ub=[1, 1, 1])
    cold = solve(qp, "osqp")
    warm = solve(qp, "osqp", warm_start=cold)
    assert warm.status is Status.OPTIMAL and warm.iterations <= cold.iterations


def test_direct_falls_back_to_pivoted_lu_when_refinement_cannot_converge():
    """cond(K) ~ 1e11: the 1e-8 regularization cannot be refined away, SuperLU takes over."""
    Q, _ = np.linalg.qr(np.random.default_rng(5).standard_normal((6, 6)))
    P = Q @ np.diag(np.logspace(0, -11, 6)) @ Q.T
    qp = QP((P + P.T) / 2, Q @ np.ones(6) * 1e-11, A=np.ones((1, 6)), b=[1.0])
    fac = solvers.direct.factorize(qp)
    assert fac.method == "splu" and fac.condition_estimate > 1e9
    assert solvers.direct.factorize(QP2, method="splu").solve().status is Status.OPTIMAL
    with pytest.raises(InvalidOptionError, match="method='lu'"):
        solvers.direct.factorize(QP2, method="lu")


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.backend(n))
                                  for n in ("osqp", "cvxpy")])
def test_time_limit_is_reported_with_residuals(name):
    from solvers.corpus import grid_cycle_qp

    qp = grid_cycle_qp(2000, bounds=0.5)
    sol = solve(qp, name, time_limit_s=1e-5)
    assert sol.status is Status.TIME_LIMIT, sol
    # residuals exist exactly when the backend returned a point (CVXPY drops it at a limit)
    assert (sol.residuals is not None) == (sol.x is not None)
    assert name != "osqp" or sol.x is not None


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.backend(n))
                                  for n in ("proxsuite", "proxsuite:dense")])
def test_proxsuite_warm_start_from_solution(name):
    from solvers.corpus import grid_cycle_qp

    qp = grid_cycle_qp(100, bounds=0.5)
    cold = solve(qp, name)
    warm = solve(qp, name, warm_start=cold)
    assert cold.status is warm.status is Status.OPTIMAL
    assert warm.iterations < cold.iterations
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-5)


@pytest.mark.backend("casadi:osqp")
def test_concurrent_silenced_solves_restore_stdout(capfd):
    """Threads solving at once share one descriptor redirection and restore it."""
    from concurrent.futures import ThreadPoolExecutor

    qp = QP(np.eye(3), [1.0, -1.0, 0.5], G=[[1.0, 1.0, 1.0]], h=[0.0])
    with ThreadPoolExecutor(4) as pool:
        sols = list(pool.map(lambda name: solve(qp, name), ["casadi:osqp", "osqp"] * 6))
    assert all(s.status is Status.OPTIMAL for s in sols)
    print("still visible")
    assert "still visible" in capfd.readouterr().out
