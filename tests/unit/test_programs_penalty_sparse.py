"""The exact l2 penalty's sparse route (rho >= rho*) agrees with its dense dual."""

from __future__ import annotations

import numpy as np
from hypothesis import given

import onnverify as ov
from onnverify import strategies as ost


def _dense_multiplier(program):
    return program._lambda(0.0)


@given(ost.scenes_with_cycle_constraints(min_nodes=4, max_nodes=10))
def test_sparse_multiplier_is_the_dense_minimum_norm_multiplier(scene):
    program = ov.build_penalty(scene, rho=1.0)
    sparse = program._sparse_constrained
    if sparse is None:  # C rank-deficient or tau inconsistent: only the dense route applies
        return
    assert np.allclose(sparse[1], _dense_multiplier(program), atol=1e-8 * max(1.0, np.abs(sparse[1]).max()))


@given(ost.scenes_with_cycle_constraints(min_nodes=4, max_nodes=10))
def test_above_rho_star_the_sparse_route_gives_the_dense_answer(scene):
    probe = ov.build_penalty(scene, rho=1.0)
    rho_star = probe.rho_star
    if not np.isfinite(rho_star) or probe._sparse_constrained is None:
        return
    program = ov.build_penalty(scene, rho=1.5 * rho_star + 1e-6)
    result = ov.solve(program, backend="structured", tolerance="high")
    assert result.accurate and result.details["route"] == "sparse"
    # the dense dual route on the same program: nu = 0 and the same minimizer
    dense_x = program._x_of(program._lambda(0.0))
    assert np.allclose(result.x, dense_x, atol=1e-7 * max(1.0, np.abs(dense_x).max()))
    assert program.violation(result.x) <= 1e-8 * (1.0 + np.abs(scene.tau).max())


def test_below_rho_star_the_dense_secular_route_decides():
    scene = ov.Scene.from_file("examples/scenes/tabletop.json")
    rho_star = ov.build_penalty(scene, rho=1.0).rho_star
    assert rho_star > 0  # x_hat of the example violates its cycle constraints
    program = ov.build_penalty(scene, rho=0.5 * rho_star)
    result = ov.solve(program, backend="structured")
    assert result.accurate and result.details["route"] == "dense"
    assert program.violation(result.x) > 0  # below the threshold the answer is infeasible
