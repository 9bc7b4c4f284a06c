"""Programs against closed forms, and the table of bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import onnverify as ov
from onnverify.errors import (
    ConnectivityError,
    ConstraintError,
    GaugeError,
    InvalidValueError,
    ShapeError,
    StepSizeError,
)
from onnverify.programs import HierarchyLevel, QuadraticTask
from onnverify.scene import Scene


def triangle(x_hat=(1.0, 2.0, 3.0), tau=0.0, **kw) -> Scene:
    return Scene(node_ids=("a", "b", "c"), edges=[("a", "b"), ("b", "c"), ("c", "a")],
                 x_hat=list(x_hat), tau=[tau], **kw)


def wheel(seed=0, **kw) -> Scene:
    rng = np.random.default_rng(seed)
    edges = [(0, i) for i in range(1, 6)] + [(i, i % 5 + 1) for i in range(1, 6)]
    s = Scene(node_ids=tuple(f"v{i}" for i in range(6)), edges=np.array(edges),
              x_hat=rng.normal(size=10), edge_weights=rng.uniform(0.5, 2.0, 10), **kw)
    return s.replace_tau(rng.normal(size=s.n_constraints))


def test_projection_matches_the_closed_form_on_a_triangle():
    s = triangle(tau=0.5)
    # C = [1, 1, 1] (one cycle): x = x_hat - C'(C x_hat - tau)/3
    expected = np.array([1.0, 2.0, 3.0]) - (6.0 - 0.5) / 3.0
    for backend in ("structured", "direct"):
        r = ov.solve(ov.build_projection(s), backend=backend)
        assert r.accurate
        np.testing.assert_allclose(r.x, expected, atol=1e-12)
        assert r.objective == pytest.approx(0.5 * 3 * ((6.0 - 0.5) / 3.0) ** 2)


def test_weighted_projection_matches_the_closed_form():
    s = wheel()
    p = ov.build_projection(s)
    C, w = s.C.toarray(), s.edge_weights
    y = np.linalg.solve((C / w) @ C.T, C @ s.x_hat - s.tau)
    expected = s.x_hat - (C.T @ y) / w
    for backend in ("structured", "direct"):
        np.testing.assert_allclose(ov.solve(p, backend=backend).x, expected, atol=1e-10)
    np.testing.assert_allclose(p.closed_form(), expected, atol=1e-12)


def test_structured_projection_with_explicit_cycle_basis_and_with_a_general_C():
    s = wheel()
    Cf = s.C.toarray()
    M = np.eye(Cf.shape[0]) + np.triu(np.ones_like(np.eye(Cf.shape[0])), 1)
    basis = s.replace_constraints(M @ Cf, s.tau)  # spans the cycle space: Laplacian route
    general = s.replace_constraints(Cf[:3] + 0.1 * np.eye(3, 10), s.tau[:3])  # not in the cycle space
    for scene, route in ((basis, "laplacian"), (general, "kkt")):
        p = ov.build_projection(scene)
        r = ov.solve(p, backend="structured")
        assert r.details["route"] == route and r.accurate
        np.testing.assert_allclose(r.x, p.closed_form(), atol=1e-10)


def test_consensus_matches_a_dense_kkt_solve():
    s = wheel(1)
    p = ov.build_consensus(s)
    C = s.C.toarray()
    P = np.diag(s.edge_weights) + s.L1.toarray()
    K = np.block([[P, C.T], [C, np.zeros((C.shape[0],) * 2)]])
    sol = np.linalg.solve(K, np.concatenate([s.edge_weights * s.x_hat, s.tau]))
    for backend in ("structured", "direct"):
        r = ov.solve(p, backend=backend)
        np.testing.assert_allclose(r.x, sol[:10], atol=1e-10)
        np.testing.assert_allclose(r.multipliers, sol[10:], atol=1e-9)
    assert p.L == pytest.approx(s.edge_weights.max()) and p.mu == pytest.approx(s.edge_weights.min())


def test_iteration_converges_to_the_qp_solution_with_the_exact_rate():
    s = wheel(2)
    trace = ov.consensus_iteration(s, max_iter=5000, rtol=1e-14)
    ref = ov.solve(ov.build_consensus(s), backend="direct").x
    assert trace.converged
    np.testing.assert_allclose(trace.x, ref, atol=1e-10)
    np.testing.assert_allclose(trace.fixed_point, ref, atol=1e-10)
    assert trace.eta == pytest.approx(1.0 / (trace.L + trace.norm_L1.value))
    # once feasible, the error contracts by at most the exact rate (up to rounding)
    late = trace.error_ratios[1:40]
    assert np.all(late <= trace.exact_rate * (1 + 1e-6))
    assert np.max(trace.violations[1:]) < 1e-12
    assert trace.iterates.shape == (trace.iterations + 1, s.n_edges)


def test_connection_on_a_tree_reproduces_offsets_exactly():
    # f_b - f_a = r_0, f_c - f_b = r_1 with T = I, anchored f_a = (1, 2)
    s = Scene(node_ids=("a", "b", "c"), edges=[("a", "b"), ("b", "c")],
              states=[[1.0, 2.0], [0, 0], [0, 0]], offsets=[[0.5, 0.0], [0.0, -1.0]])
    for backend in ("structured", "direct"):
        r = ov.solve(ov.build_connection(s), backend=backend)
        np.testing.assert_allclose(r.f, [[1.0, 2.0], [1.5, 2.0], [1.5, 1.0]], atol=1e-12)
        assert r.objective == pytest.approx(0.0, abs=1e-20)
    d = ov.build_connection(s).diagnostics()
    assert d.kernel_dim == 2 and d.unique and d.kkt_invertible and d.lambda_min > 0


def test_sensor_network_holonomy_leaves_a_one_dimensional_kernel():
    from pathlib import Path

    s = Scene.from_file(Path(__file__).resolve().parents[2] / "examples" / "scenes" / "sensor_network.json")
    d = ov.build_connection(s).diagnostics()
    assert d.kernel_dim == 1  # a rotation fixes only its axis
    assert np.sum(d.holonomy_defects > 1e-6) == 2  # the two cycles through s1 -> s3
    # the kernel really is ker L_conn
    np.testing.assert_allclose(ov.build_connection(s).L_conn @ d.kernel_basis, 0.0, atol=1e-9)


def test_penalty_closed_form_on_a_triangle():
    s = triangle(tau=0.0)  # C x_hat - tau = 6, lambda* = 2, rho* = 2
    p = ov.build_penalty(s, 1.0)
    assert p.rho_star == pytest.approx(2.0)
    r = ov.solve(p, backend="structured")
    # rho < rho*: x = x_hat - rho * 1, violation 6 - 3 rho
    np.testing.assert_allclose(r.x, [0.0, 1.0, 2.0], atol=1e-12)
    assert r.details["violation"] == pytest.approx(3.0)
    r3 = ov.solve(ov.build_penalty(s, 3.0), backend="structured")
    np.testing.assert_allclose(r3.x, [-1.0, 0.0, 1.0], atol=1e-12)
    assert r3.details["violation"] < 1e-12
    assert ov.build_penalty(s, 1.0, "l1").rho_star == pytest.approx(2.0)


def test_least_violation_when_tau_is_not_in_the_range_of_C():
    s = triangle().replace_constraints(np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]]), [0.0, 1.0])
    p = ov.build_penalty(s, 50.0)
    assert p.rho_star == float("inf") and p.multiplier is None
    lv = p.least_violation()
    assert not lv.consistent and lv.violation == pytest.approx(np.sqrt(0.5))
    np.testing.assert_allclose(lv.tau_reachable, [0.5, 0.5])
    r = ov.solve(p, backend="structured")
    assert r.accurate and r.details["violation"] >= lv.violation - 1e-12


def test_hierarchy_known_answer():
    levels = [HierarchyLevel("sum", [[1.0, 1.0]], [1.0]), HierarchyLevel("first", [[1.0, 0.0]], [3.0]),
              HierarchyLevel("second", [[0.0, 1.0]], [5.0])]
    p = ov.build_hierarchy(None, levels)
    for backend in ("structured", "direct"):
        r = ov.solve(p, backend=backend)
        np.testing.assert_allclose(r.x, [3.0, -2.0], atol=1e-12)
        assert r.details["nullspace_dims"] == [1, 0, 0]
        assert r.accurate
    lv = r.details["levels"]
    assert lv[2].objective == pytest.approx(0.5 * 49.0)
    # level 2 multiplier of the fixed equality x1 + x2 = 1: grad (x1 - 3) + lambda = 0 at x1 = 3
    np.testing.assert_allclose(lv[1].multipliers, [0.0], atol=1e-12)


def test_paper_hierarchy_leaves_no_freedom_for_the_context_level():
    s = wheel(3)
    r = ov.solve(ov.build_paper_hierarchy(s, constrained=False), backend="structured")
    dims = r.details["nullspace_dims"]
    assert dims[0] == s.n_nodes * s.state_dim - s.state_dim  # x fixed by level 1, f free up to anchors
    assert dims[1] == 0 and r.details["levels"][2].rank == 0
    ref = ov.solve(ov.build_consensus(s.replace_constraints(sp.csr_array((0, s.n_edges)), [])), backend="direct")
    np.testing.assert_allclose(r.x, ref.x, atol=1e-9)


def _disconnected():
    return Scene(node_ids=("a", "b", "c", "d"), edges=[("a", "b"), ("c", "d")])


def _redundant():
    s = wheel()
    C = s.C.toarray()
    return s.replace_constraints(np.vstack([C, C[0] + C[1]]), np.concatenate([s.tau, [s.tau[0] + s.tau[1]]]))


def _conflicting():
    s = wheel()
    C = s.C.toarray()
    return s.replace_constraints(np.vstack([C, C[0] + C[1]]), np.concatenate([s.tau, [s.tau[0] + s.tau[1] + 1.0]]))


def _weak_anchor():
    s = wheel(states=np.zeros((6, 2)))
    return s.replace_anchors(sp.csr_array(np.eye(1, 12)), [0.0])


def _eta(value):
    return lambda: ov.consensus_iteration(wheel(), eta=value)


def _eta_at_bound():
    p = ov.build_consensus(wheel())
    return ov.consensus_iteration(p, eta=p.eta_max)


BAD_PROGRAM_INPUTS = [
    (lambda: ov.build_projection(_disconnected()), ConnectivityError, r"build_projection needs a connected graph; the scene has 2 components"),
    (lambda: ov.build_consensus(_disconnected()), ConnectivityError, r"\{a, b\}, \{c, d\}"),
    (lambda: ov.build_connection(_disconnected()), ConnectivityError, r"2 components"),
    (lambda: ov.build_projection(_redundant()), ConstraintError, r"rows \[0, 1, 5\] are linearly dependent.*redundant: remove row 5"),
    (lambda: ov.build_consensus(_conflicting()), ConstraintError, r"rows \[0, 1, 5\] conflict.*tau\[5\] must be"),
    (lambda: ov.build_connection(_weak_anchor()), GaugeError, r"anchors: A f = a leaves the gauge free: dim ker L_conn = 2 and the direction"),
    (_eta(0.0), StepSizeError, r"eta: expected a step in \(0, 2/\(L \+ \|\|L1\|\|\)\)"),
    (_eta(-1.0), StepSizeError, r"got -1.0"),
    (_eta(float("nan")), StepSizeError, r"got nan"),
    (_eta_at_bound, StepSizeError, r"eta: expected a step in"),
    (lambda: ov.consensus_iteration(wheel(), x0=np.zeros(3)), InvalidValueError, r"x0: expected 10 finite numbers"),
    (lambda: ov.consensus_iteration(wheel(), max_iter=0), InvalidValueError, r"max_iter"),
    (lambda: ov.build_penalty(wheel(), 0.0), InvalidValueError, r"rho: expected a finite number > 0, got 0.0"),
    (lambda: ov.build_penalty(wheel(), 1.0, "l3"), InvalidValueError, r"norm: expected 'l2' or 'l1'"),
    (lambda: ov.solve(ov.build_penalty(wheel(), 1.0, "l1"), backend="structured"), InvalidValueError, r"'structured' solves the l2 penalty"),
    (lambda: ov.solve(ov.build_penalty(wheel(), 1.0), backend="osqp"), InvalidValueError, r"cannot solve the l2 exact penalty"),
    (lambda: ov.build_consensus(wheel(), task=QuadraticTask(sp.eye(3), np.zeros(3))), ShapeError, r"task\.Q: expected 10x10"),
    (lambda: ov.build_hierarchy(None, [HierarchyLevel("a", [[1.0, 2.0]], [1.0, 2.0])]), ShapeError, r"levels\[0\]\.b: expected shape \(1,\)"),
    (lambda: ov.solve(ov.build_hierarchy(None, [HierarchyLevel("a", G=[[1.0]], h=[0.0])]), backend="direct"), InvalidValueError, r"level 'a' has inequalities"),
    (lambda: ov.build_hierarchy(None, [HierarchyLevel("a", [[1.0, 0.0]], [1.0])], constraints=([[1.0, 0.0], [1.0, 0.0]], [0.0, 1.0])).qp and ov.solve(ov.build_hierarchy(None, [HierarchyLevel("a", [[1.0, 0.0]], [1.0])], constraints=([[1.0, 0.0], [1.0, 0.0]], [0.0, 1.0])), backend="structured"), ConstraintError, r"base constraints: E x = e is inconsistent"),
    (lambda: ov.solve("not a program"), InvalidValueError, r"program: expected a program from onnverify\.build_\*"),
]


@pytest.mark.parametrize("call, error, pattern", BAD_PROGRAM_INPUTS)
def test_bad_program_inputs_raise_clear_errors(call, error, pattern):
    with pytest.raises(error, match=pattern):
        call()
