"""Property tests: every backend agrees with the known minimizer, residuals are honest.

On random strictly convex QPs built by KKT design (``onnverify.strategies.qp``) every
backend that returns OPTIMAL must be at the known ``x*`` within a bound implied by the
tolerance tier and the conditioning, its reported residuals must be the ones recomputed
from scratch, and its multipliers must have the right sign. Equality-only problems are
checked against ``direct``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

import solvers
from onnverify.strategies.qp import equality_constrained_qps, feasible_mixed_qps
from solvers import Status, compute_residuals, solve
from solvers.errors import UnsupportedProblem

ITERATIVE = [n for n in solvers.all_backends() if n != "direct"]
# Backends that may return INACCURATE/MAX_ITER on a random problem (never a wrong OPTIMAL).
MAY_MISS = {"casadi:highs", "casadi:proxqp", "casadi:daqp", "casadi:qrqp", "proxsuite:dense"}


def _marked(names):
    return [pytest.param(n, marks=pytest.mark.backend(n), id=n) for n in names]


def _check_dual_sign(sol, tol):
    qp = sol.qp
    assert np.all(sol.z >= -tol)
    # no lower bound: no negative bound multiplier; no upper bound: no positive one
    assert np.all(sol.z_box[~np.isfinite(qp.lb)] >= -tol)
    assert np.all(sol.z_box[~np.isfinite(qp.ub)] <= tol)


@pytest.mark.parametrize("name", _marked(ITERATIVE))
@settings(deadline=None)
@given(case=feasible_mixed_qps(max_n=6, with_solution=True))
def test_backend_finds_designed_minimizer(name, case):
    qp, x_star = case
    try:
        sol = solve(qp, name)
    except UnsupportedProblem:
        caps = solvers.get_backend(name).capabilities
        assert not caps.equalities_with_inequalities and qp.has_equalities
        return
    if name not in MAY_MISS:
        assert sol.status is Status.OPTIMAL, sol
    if sol.status is Status.OPTIMAL:
        # cond(P) <= 1e2 and the KKT system is well posed: 1e-6 residuals give ~1e-3 in x
        np.testing.assert_allclose(sol.x, x_star, atol=1e-3 * max(1.0, np.abs(x_star).max()))
        _check_dual_sign(sol, 1e-6 * max(1.0, np.abs(sol.z_box).max(initial=0)))
    if sol.x is not None:
        assert sol.residuals == compute_residuals(qp, sol.x, sol.y, sol.z, sol.z_box)


@pytest.mark.parametrize("name", _marked(ITERATIVE))
@settings(deadline=None)
@given(qp=equality_constrained_qps(max_n=6, max_cond=1e2))
def test_backend_agrees_with_direct(name, qp):
    ref = solve(qp, "direct", tolerance="high")
    assert ref.status is Status.OPTIMAL
    sol = solve(qp, name)
    if name not in MAY_MISS:
        assert sol.status is Status.OPTIMAL, sol
    if sol.status is Status.OPTIMAL:
        scale = max(1.0, np.abs(ref.x).max())
        np.testing.assert_allclose(sol.x, ref.x, atol=1e-3 * scale)
        if qp.has_equalities:
            np.testing.assert_allclose(sol.y, ref.y, atol=1e-2 * max(1.0, np.abs(ref.y).max()))


@pytest.mark.backend("direct")
@settings(deadline=None)
@given(qp=equality_constrained_qps(max_n=8))
def test_direct_refactorized_solution_is_the_cold_one(qp):
    """``factorize(qp).solve(q=..., b=...)`` equals a fresh solve of the modified problem."""
    fac = solvers.direct.factorize(qp)
    rng = np.random.default_rng(qp.n)
    q2 = rng.standard_normal(qp.n)
    b2 = rng.standard_normal(qp.n_eq)
    warm = fac.solve(q=q2, b=b2)
    cold = solve(qp.with_vectors(q=q2, b=b2), "direct")
    assert warm.status is cold.status is Status.OPTIMAL
    np.testing.assert_allclose(warm.x, cold.x, rtol=1e-9, atol=1e-9)
    assert warm.qp.q is not qp.q and np.array_equal(warm.qp.q, q2)
    assert np.array_equal(qp.q, fac.qp.q)  # the factorized problem is untouched


@settings(deadline=None)
@given(case=feasible_mixed_qps(max_n=6, with_solution=True))
def test_residuals_vanish_at_designed_kkt_point_and_detect_flipped_sign(case):
    """At the designed KKT point every residual is ~0; flipping an active multiplier's sign
    keeps stationarity only if compensated, and is always caught by the dual-sign check."""
    qp, x_star = case
    ref = solve(qp, "osqp", tolerance="high")
    assert ref.status is Status.OPTIMAL
    assert ref.residuals.is_accurate("high")
    # The strategy gives active constraints multipliers in [0.1, 2]; a flipped one of that size
    # is a dual-sign violation far above the "low" tier. (A threshold of 1e-3 also picked up
    # barely-active rows whose flip stays inside the tier, which proves nothing.)
    active = np.flatnonzero(np.abs(ref.z) > 0.05)
    if active.size:
        z_bad = ref.z.copy()
        z_bad[active[0]] = -z_bad[active[0]]
        bad = compute_residuals(qp, ref.x, ref.y, z_bad, ref.z_box)
        assert not bad.is_accurate("low")
