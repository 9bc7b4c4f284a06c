"""``solvers.solve`` re-judges whatever a backend returns (issue 14): a lying backend
registered here never gets OPTIMAL, an infeasibility claim stands only with a verified
certificate, and one resolver names the backends for the API and every command."""

from __future__ import annotations

import dataclasses
import sys
import types

import numpy as np
import pytest

import solvers
from solvers import QP, Status, registry, solve
from solvers.errors import BackendFailed, UnknownBackend
from solvers.solution import Solution, make_solution

QP_EQ = QP(np.eye(2), [1.0, -1.0], A=[[1.0, 1.0]], b=[1.0])  # x* = (0, 1), y* = 0
FAKE_RESIDUALS = solvers.compute_residuals(QP_EQ, [0.0, 1.0], [0.0])


def _lie(qp, spec, *, tolerance, **_):
    """Each lie the test asks for, built the ways a misbehaving module could build it."""
    kind = LIE["kind"]
    base = dict(qp=qp, y=np.zeros(qp.n_eq), z=np.zeros(qp.n_ineq), z_box=np.zeros(qp.n),
                native_status="solved", backend=spec.name, iterations=1, setup_time_s=0.0,
                solve_time_s=0.0, residuals=FAKE_RESIDUALS, tolerance=tolerance, info={})
    if kind == "wrong_x":  # a Solution built by hand: wrong x, OPTIMAL, good-looking residuals
        return Solution(x=np.array([5.0, -3.0]), status=Status.OPTIMAL, **base)
    if kind == "loose_tolerance":  # judged by make_solution, but at a tolerance of its own
        return make_solution(qp, backend=spec.name, claimed=Status.OPTIMAL, native_status="solved",
                             tolerance=solvers.Tolerance(1.0, 1.0, 1.0), x=[0.1, 0.9], y=[0.0])
    if kind == "replaced":  # an honest Solution whose status was replaced afterwards
        honest = make_solution(qp, backend=spec.name, claimed=Status.OPTIMAL, native_status="solved",
                               tolerance=tolerance, x=[0.3, 0.7], y=[0.0])
        assert honest.status is Status.INACCURATE
        return dataclasses.replace(honest, status=Status.OPTIMAL)
    if kind == "other_qp":
        return Solution(**{**base, "qp": QP(np.eye(2), [0.0, 0.0])}, x=np.zeros(2),
                        status=Status.OPTIMAL)
    if kind == "unbounded_without_certificate":
        return Solution(x=None, status=Status.DUAL_INFEASIBLE, **{**base, "residuals": None})
    if kind == "infeasible_with_bogus_certificate":
        return Solution(x=None, status=Status.PRIMAL_INFEASIBLE, certificate=(
            np.array([1.0]), np.zeros(0), np.zeros(2)), **{**base, "residuals": None})
    if kind == "not_a_solution":
        return {"x": [0.0, 1.0], "status": "optimal"}
    raise AssertionError(kind)


LIE: dict[str, str] = {}


@pytest.fixture
def liar(monkeypatch):
    module = types.ModuleType("_h8_lying_backend")
    module.solve_qp = _lie
    monkeypatch.setitem(sys.modules, module.__name__, module)
    spec = dataclasses.replace(registry.get_backend("osqp"), name="liar", module=module.__name__,
                               package=None)
    monkeypatch.setitem(registry._REGISTRY, "liar", spec)
    return LIE


@pytest.mark.parametrize("kind", ["wrong_x", "loose_tolerance", "replaced"])
def test_a_lying_backend_never_gets_optimal(liar, kind):
    liar["kind"] = kind
    sol = solve(QP_EQ, "liar")
    assert sol.status is Status.INACCURATE, sol
    assert sol.residuals == solvers.compute_residuals(QP_EQ, sol.x, sol.y, sol.z, sol.z_box)
    assert not sol.residuals.is_accurate("default")
    assert sol.tolerance == solvers.TIERS["default"]


def test_a_solution_of_another_qp_is_an_error(liar):
    liar["kind"] = "other_qp"
    sol = solve(QP_EQ, "liar")
    assert sol.status is Status.ERROR and sol.qp is QP_EQ and "another QP" in sol.info["reason"]


def test_an_uncertified_unboundedness_claim_is_an_error(liar):
    liar["kind"] = "unbounded_without_certificate"
    sol = solve(QP_EQ, "liar")
    assert sol.status is Status.ERROR and sol.info["certificate_verified"] is None
    assert "DUAL_INFEASIBLE is impossible: P is certified positive definite" in sol.info["reason"]
    singular = QP(np.diag([0.0, 1.0]), [0.0, 1.0], A=[[1.0, 0.0]], b=[1.0])  # bounded
    sol = solve(singular, "liar")
    assert sol.status is Status.ERROR and "none was found from the QP data" in sol.info["reason"]


def test_a_bogus_infeasibility_certificate_is_an_error(liar):
    liar["kind"] = "infeasible_with_bogus_certificate"
    sol = solve(QP_EQ, "liar")
    assert sol.status is Status.ERROR and sol.info["certificate_verified"] is False


def test_not_a_solution_is_a_backend_failure(liar):
    liar["kind"] = "not_a_solution"
    with pytest.raises(BackendFailed, match=r"'liar' failed: TypeError: solve_qp returned dict"):
        solve(QP_EQ, "liar")


def test_a_true_infeasibility_claim_without_certificate_gets_one_from_the_data(liar):
    liar["kind"] = "unbounded_without_certificate"
    unbounded = QP(np.diag([0.0, 1.0]), [1.0, 0.0], lb=[-np.inf, -1.0])  # x0 -> -inf
    sol = solve(unbounded, "liar")
    assert sol.status is Status.DUAL_INFEASIBLE and sol.info["certificate_source"].startswith("solvers")
    d = sol.certificate
    assert d[0] < 0 and abs(d[1]) < 1e-9


# ---------------------------------------------------------------------- the resolver
RESOLVED = [("osqp", "osqp"), ("OSQP", "osqp"), (" osqp ", "osqp"), ("casadi", "casadi:qpoases"),
            ("proxqp", "proxsuite"), ("proxsuite:sparse", "proxsuite"), ("cvxpy:clarabel", "cvxpy"),
            ("casadi:OSQP", "casadi:osqp")]


@pytest.mark.parametrize(("name", "canonical"), RESOLVED)
def test_resolve_backend_names_and_aliases(name, canonical):
    assert solvers.resolve_backend(name) == canonical
    assert solvers.get_backend(name).name == canonical


UNKNOWN = [("cvxpy:nonsense", r"did you mean 'cvxpy:osqp'"), ("osq", r"did you mean 'osqp'"),
           ("casadi:qpoase", r"did you mean 'casadi:qpoases'"), ("", r"not a known backend"),
           (42, r"backend='42' is not a known backend")]


@pytest.mark.parametrize(("name", "match"), UNKNOWN)
def test_unknown_backends_are_refused_with_the_nearest_names(name, match):
    with pytest.raises(UnknownBackend, match=match):
        solvers.resolve_backend(name)


def test_every_alias_is_listed_and_resolves():
    aliases = solvers.backend_aliases()
    assert aliases["casadi"] == "casadi:qpoases"
    rows = {row["name"]: row for row in solvers.backend_table()}
    for alias, target in aliases.items():
        assert solvers.resolve_backend(alias) == target and alias in rows[target]["aliases"]


def test_cli_commands_share_the_resolver():
    from onnverify._cli.certificate_common import check_backend
    from certificates.errors import CertificateError

    assert check_backend("proxqp") == "proxsuite"
    assert check_backend("structured") == "structured"
    with pytest.raises(CertificateError, match=r"--backend='cvxpy:nonsense'.*did you mean"):
        check_backend("cvxpy:nonsense")
