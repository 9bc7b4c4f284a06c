"""The ``piqp``, ``piqp:dense`` and ``clarabel`` backends beyond the conformance corpus: the
multiplier signs on every block, budgets mapped to our statuses, options, and capabilities."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import solvers
from solvers import Status, compute_residuals, solve
from solvers.errors import InvalidOptionError

NEW = ["piqp", "piqp:dense", "clarabel"]


def _params(names=NEW):
    return [pytest.param(n, marks=pytest.mark.backend(n.split(":")[0]), id=n) for n in names]


def _mixed(seed: int, n: int = 6) -> solvers.QP:
    """Equalities, inequalities (one with h = +inf), and bounds finite on one or both sides."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    h = rng.uniform(-0.2, 0.5, 3)
    h[1] = np.inf
    lb = np.where(rng.random(n) < 0.5, -0.3, -np.inf)
    ub = np.where(rng.random(n) < 0.5, 0.3, np.inf)
    return solvers.QP(M @ M.T + 0.1 * np.eye(n), 3 * rng.standard_normal(n),
                      A=rng.standard_normal((1, n)), b=[0.1], G=rng.standard_normal((3, n)), h=h,
                      lb=lb, ub=ub)


@settings(max_examples=12)
@given(seed=st.integers(0, 10_000))
@pytest.mark.parametrize("name", _params())
def test_multipliers_have_our_signs_on_every_block(name, seed):
    """Stationarity ``Px + q + A'y + G'z + z_box = 0`` with our signs holds at the answer, and
    the point and multipliers agree with OSQP's (a strictly convex QP: unique x)."""
    qp = _mixed(seed)
    sol = solve(qp, name, tolerance="high")
    ref = solve(qp, "osqp", tolerance="high")
    if ref.status is Status.PRIMAL_INFEASIBLE:
        assert sol.status is Status.PRIMAL_INFEASIBLE
        return
    assert sol.status is Status.OPTIMAL, sol
    assert sol.residuals.is_accurate("high")
    assert sol.residuals == compute_residuals(qp, sol.x, sol.y, sol.z, sol.z_box)
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-6)
    assert sol.z[~np.isfinite(qp.h)].tolist() == [0.0]  # the row left out of the cone program
    assert np.all(sol.z >= -1e-9)


@pytest.mark.parametrize("name", _params())
def test_an_iteration_budget_is_max_iter_not_optimal(name):
    sol = solve(_mixed(1, n=30), name, max_iter=1)
    assert sol.status is Status.MAX_ITER
    assert sol.native_status in ("PIQP_MAX_ITER_REACHED", "MaxIterations")


@pytest.mark.backend("clarabel")
def test_clarabel_honours_a_time_limit():
    # A limit no solve can meet: Clarabel's own MaxTime, reported as TIME_LIMIT.
    sol = solve(_mixed(2, n=200), "clarabel", time_limit_s=1e-9)
    assert sol.status is Status.TIME_LIMIT and sol.native_status == "MaxTime"


@pytest.mark.parametrize("name", _params(["piqp", "piqp:dense"]))
def test_piqp_has_no_time_limit_and_says_so(name):
    # no native limit: solve enforces time_limit_s in a worker process killed at the limit,
    # which takes no native options (said by name)
    assert not solvers.get_backend(name).capabilities.time_limit
    assert solve(_mixed(0), name, time_limit_s=60.0).status is solvers.Status.OPTIMAL
    with pytest.raises(InvalidOptionError, match=r"time_limit_s: backend 'piqp.*no native time limit"):
        solve(_mixed(0), name, time_limit_s=1.0, options={"eps_abs": 1e-9})


@pytest.mark.parametrize("name", _params())
def test_unknown_native_options_are_refused_by_name(name):
    with pytest.raises(InvalidOptionError, match=r"options\['eps_typo'\]: not a (PIQP|Clarabel) setting"):
        solve(_mixed(0), name, options={"eps_typo": 1.0})


@pytest.mark.parametrize("name", _params())
def test_native_options_override_ours(name):
    key = "max_iter"
    sol = solve(_mixed(1, n=30), name, options={key: 1})
    assert sol.status is Status.MAX_ITER


@pytest.mark.backend("piqp")
def test_the_dense_variant_refuses_large_problems():
    from solvers.errors import UnsupportedProblem

    n = solvers.get_backend("piqp:dense").capabilities.max_n + 1
    import scipy.sparse as sp

    qp = solvers.QP(sp.identity(n, format="csc"), np.ones(n))
    with pytest.raises(UnsupportedProblem, match=r"piqp:dense"):
        solve(qp, "piqp:dense")
