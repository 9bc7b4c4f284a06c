"""Backend misbehaviour found by random property runs, pinned so the workarounds stay."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers import Status


@pytest.mark.backend("casadi:qpoases")
@pytest.mark.parametrize("lb", [-np.inf, -3.0])
def test_qpoases_one_variable_bound_is_respected(lb):
    # casadi 3.8's qpoases ignored lbx/ubx for n = 1 without constraint rows and returned the
    # unconstrained minimizer 1.5958 with "Successful return"; the bound is now passed as a row.
    qp = solvers.QP(np.array([[1.0]]), np.array([-1.59584224]), lb=np.array([lb]), ub=np.array([0.72526513]))
    solution = solvers.solve(qp, "casadi:qpoases")
    assert solution.status is Status.OPTIMAL
    assert solution.x[0] == pytest.approx(0.72526513, abs=1e-9)
    # stationarity x + q + z_box = 0 with z_box > 0 at the active upper bound
    assert solution.z_box[0] == pytest.approx(1.59584224 - 0.72526513, abs=1e-8)


@pytest.mark.backend("proxsuite")
def test_proxsuite_refines_a_solve_that_stops_outside_the_tier():
    # ProxQP can say PROXQP_SOLVED while our gap or complementarity is just outside the tier
    # (seen: gap 1.08e-6 at "default"). Forcing a loose first stop (eps 1e-4) makes that happen
    # every time; the warm-started refinements must bring the answer inside the tier.
    rng = np.random.default_rng(3)
    M = rng.standard_normal((6, 6))
    qp = solvers.QP(M @ M.T + np.eye(6), rng.standard_normal(6), G=rng.standard_normal((4, 6)),
                    h=rng.uniform(0.0, 0.1, 4), lb=np.full(6, -0.3), ub=np.full(6, 0.3))
    loose = {"eps_abs": 1e-4, "eps_rel": 1e-4, "eps_duality_gap_abs": 1e-4, "eps_duality_gap_rel": 1e-4}
    solution = solvers.solve(qp, "proxsuite", tolerance="default", options=loose)
    reference = solvers.solve(qp, "osqp", tolerance="high")
    assert solution.status is Status.OPTIMAL and solution.residuals.is_accurate("default")
    assert solution.x == pytest.approx(reference.x, abs=1e-5)
