"""Property tests of the programs' mathematical invariants (hypothesis)."""

from __future__ import annotations

import json

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from hypothesis import assume, given
from hypothesis import strategies as st

import onnverify as ov
from onnverify import strategies as ost
from onnverify.programs import HierarchyLevel, apply_gauge, connection_diagnostics
from onnverify.scene import Scene


@given(ost.scenes(min_nodes=3, max_nodes=9))
def test_projection_is_feasible_idempotent_and_orthogonal(scene):
    program = ov.build_projection(scene)
    r = ov.solve(program, backend="structured")
    assert r.accurate
    x = r.x
    scale = 1.0 + np.abs(scene.x_hat).max() + np.abs(scene.tau).max()
    assert np.abs(scene.C @ x - scene.tau).max() <= 1e-9 * scale
    # idempotent: projecting the projection returns it
    again = ov.solve(ov.build_projection(scene.replace_signal(x)), backend="structured").x
    np.testing.assert_allclose(again, x, atol=1e-9 * scale)
    # W (x_hat - x) is orthogonal to ker C
    N = la.null_space(scene.C.toarray()) if scene.n_constraints else np.eye(scene.n_edges)
    assert np.abs(N.T @ (scene.edge_weights * (scene.x_hat - x))).max() <= 1e-9 * scale
    np.testing.assert_allclose(x, program.closed_form(), atol=1e-9 * scale)


@given(ost.scenes(min_nodes=3, max_nodes=8), st.floats(0.1, 1.9))
def test_iteration_limit_is_the_qp_solution(scene, fraction):
    program = ov.build_consensus(scene)
    eta = fraction / (program.L + program.norm_L1.value)
    trace = ov.consensus_iteration(program, eta=eta, max_iter=20000, rtol=1e-13, store_iterates=False)
    ref = ov.solve(program, backend="direct")
    assert ref.accurate and trace.converged
    scale = 1.0 + np.abs(ref.x).max()
    np.testing.assert_allclose(trace.x, ref.x, atol=1e-7 * scale)
    np.testing.assert_allclose(trace.fixed_point, ref.x, atol=1e-9 * scale)
    assert trace.exact_rate < 1.0


@given(ost.consistent_connections(max_nodes=6), st.data())
def test_ccl_energy_is_invariant_under_orthogonal_gauges(scene, data):
    n, d = scene.n_nodes, scene.state_dim
    g = np.array([data.draw(ost.rotations(d)) for _ in range(n)])
    f = np.array(data.draw(st.lists(st.floats(-2, 2), min_size=n * d, max_size=n * d))).reshape(n, d)
    program = ov.build_connection(scene)
    gauged, gf = apply_gauge(scene, g, f)
    other = ov.build_connection(gauged)
    assert np.isclose(other.objective(gf), program.objective(f), rtol=1e-10, atol=1e-12)
    # the minimizer moves with the gauge
    f_star = ov.solve(program, backend="structured").f
    g_star = ov.solve(other, backend="structured").f
    np.testing.assert_allclose(g_star, np.einsum("nab,nb->na", g, f_star), atol=1e-8)


@given(st.one_of(ost.consistent_connections(max_nodes=6), ost.inconsistent_connections(max_nodes=6)),
       st.integers(1, 3), st.data())
def test_ccl_solution_is_unique_exactly_when_the_diagnostic_says_so(scene, r, data):
    d = scene.state_dim
    r = min(r, d)
    node = data.draw(st.integers(0, scene.n_nodes - 1))
    A = sp.csr_array((np.ones(r), (np.arange(r), node * d + np.arange(r))), shape=(r, scene.n_nodes * d))
    anchored = scene.replace_anchors(A, scene.states[node, :r])
    diag = connection_diagnostics(anchored)
    program = ov.build_connection(anchored, check_anchors=False)
    L = program.L_conn.toarray()
    # independent check: the null space of [L_conn; A] (dense SVD). A holonomy a hair away from
    # the identity (a 1e-6 rad rotation, which the strategies can draw) makes the answer depend on
    # the rank tolerance: the diagnostic then reports kkt_condition ~ 1e14, and the property is
    # only asserted where the singular values leave no doubt.
    stacked = np.vstack([L, A.toarray()])
    for M in (stacked, L):
        sv = la.svdvals(M)
        assume(not np.any((sv > 1e-13 * sv[0]) & (sv < 1e-5 * sv[0])))
    free = la.null_space(stacked, rcond=1e-8).shape[1]
    assert diag.unique == (free == 0)
    assert diag.kernel_dim == la.null_space(L, rcond=1e-8).shape[1]
    if diag.unique:
        res = ov.solve(program, backend="structured")
        assert res.accurate
    else:
        v = diag.left_direction.ravel()
        assert np.abs(L @ v).max() < 1e-8 and np.abs(A @ v).max() < 1e-10
        # rcond at the same gap the assume() above leaves: singular values below 1e-13 sv[0] are
        # zero (rcond=None inverted them, giving |f| ~ 1e9 and an objective compared at rounding)
        f = np.linalg.lstsq(np.vstack([L, A.toarray()]), np.concatenate([program.b, anchored.anchors[1]]), rcond=1e-10)[0]
        assert np.isclose(program.objective(f + v), program.objective(f), rtol=1e-8, atol=1e-10)


@given(st.integers(2, 6), st.integers(2, 4), st.data())
def test_no_lower_level_improves_a_higher_one(n, k, data):
    levels = []
    for i in range(k):
        rows = data.draw(st.integers(1, max(1, n - 1)))
        A = np.array(data.draw(st.lists(st.floats(-2, 2), min_size=rows * n, max_size=rows * n))).reshape(rows, n)
        b = np.array(data.draw(st.lists(st.floats(-2, 2), min_size=rows, max_size=rows)))
        levels.append(HierarchyLevel(f"L{i}", A, b))
    levels.append(HierarchyLevel("reg", np.eye(n), np.zeros(n)))  # makes the answer unique
    program = ov.build_hierarchy(None, levels)
    hier = ov.solve(program, backend="structured")
    assert hier.accurate
    values = program.level_values(hier.x)
    # weighted sum with rapidly decreasing weights
    w = [1e4 ** (len(levels) - 1 - i) for i in range(len(levels))]
    A = np.vstack([np.sqrt(wi) * lv.A for wi, lv in zip(w, levels)])
    b = np.concatenate([np.sqrt(wi) * lv.b for wi, lv in zip(w, levels)])
    x_ws = np.linalg.lstsq(A, b, rcond=None)[0]
    ws_values = program.level_values(x_ws)
    # the top level is never worse than the large-weight weighted sum
    assert values[0] <= ws_values[0] + 1e-7 * (1 + ws_values[0])
    # no point of S_{j-1} (the optimal set of the levels above, rebuilt independently from
    # A_i x = A_i x_h) does better at level j: neither random points nor the weighted-sum
    # answer projected onto S_{j-1}
    for j in range(1, len(levels)):
        E = np.vstack([lv.A for lv in levels[:j]])
        Z = la.null_space(E, rcond=1e-9)
        if Z.shape[1] == 0:
            continue
        # orthogonal projection onto S_{j-1} by the SVD basis Z (the normal equations E E' are
        # singular to working precision when a row is tiny, e.g. [0, 1, 2^-24])
        candidates = [hier.x + Z @ (Z.T @ (x_ws - hier.x))]
        candidates += [hier.x + Z @ np.array(data.draw(st.lists(st.floats(-3, 3), min_size=Z.shape[1], max_size=Z.shape[1])))]
        for y in candidates:
            step = y - hier.x
            assert np.abs(E @ step).max() <= 1e-6 * (1 + np.abs(E).max() * np.abs(step).max())
            assert levels[j].value(y) >= values[j] - 1e-7 * (1 + values[j])


@given(ost.scenes(min_nodes=3, max_nodes=8), st.floats(0.05, 0.9))
def test_exact_penalty_is_feasible_above_rho_star_and_infeasible_below(scene, delta):
    star = ov.build_penalty(scene, 1.0).rho_star
    assume(star > 1e-3)
    tol = 1e-8 * (1 + np.abs(scene.tau).max() + np.abs(scene.x_hat).max())
    above = ov.solve(ov.build_penalty(scene, star * (1 + delta)), backend="structured")
    below = ov.solve(ov.build_penalty(scene, star * (1 - delta)), backend="structured")
    assert above.accurate and below.accurate
    assert above.details["violation"] <= tol
    assert below.details["violation"] > tol
    constrained = ov.solve(ov.build_projection(scene), backend="structured").x
    np.testing.assert_allclose(above.x, constrained, atol=1e-8 * (1 + np.abs(constrained).max()))


@given(ost.scenes_with_cycle_constraints(consistent=False), st.floats(1.0, 100.0))
def test_penalty_with_inconsistent_tau_never_beats_the_least_violation(scene, rho):
    program = ov.build_penalty(scene, rho)
    lv = program.least_violation()
    assert program.rho_star == float("inf") and lv.violation > 1e-6
    r = ov.solve(program, backend="structured")
    assert r.accurate
    assert r.details["violation"] >= lv.violation * (1 - 1e-9)


@given(ost.scenes(min_nodes=2, max_nodes=8, transforms="consistent", offsets=True))
def test_scene_dict_round_trip_is_exact(scene):
    back = Scene.from_dict(json.loads(json.dumps(scene.to_dict())))
    for name in ("states", "x_hat", "transforms", "offsets", "edge_weights", "tau", "edges"):
        np.testing.assert_array_equal(getattr(back, name), getattr(scene, name))
    np.testing.assert_array_equal(back.C.toarray(), scene.C.toarray())


@given(ost.scenes(min_nodes=3, max_nodes=10))
def test_hodge_split_is_orthogonal_and_the_gradient_satisfies_no_cycle(scene):
    h = scene.hodge_split()
    scale = 1.0 + np.abs(scene.x_hat).max()
    assert abs(h.gradient @ h.harmonic) <= 1e-9 * scale ** 2 * scene.n_edges
    assert np.abs(scene.C @ h.gradient).max(initial=0.0) <= 1e-9 * scale * scene.n_edges
    assert np.abs(scene.B1.T @ h.harmonic).max() <= 1e-9 * scale


@given(ost.scene_sequences())
def test_transition_maps_carry_kept_edges_with_orientation_sign(seq):
    for T in seq.transitions:
        old, new = seq.scenes[T.index], seq.scenes[T.index + 1]
        y = T.apply(old.x_hat)
        for (ne, oe), sign in zip(T.kept, T.signs):
            assert y[ne] == sign * old.x_hat[oe]
            same = old.node_ids[old.edges[oe, 0]] == new.node_ids[new.edges[ne, 0]]
            assert (sign == 1.0) == same
        np.testing.assert_array_equal(y[T.added], new.x_hat[T.added])
        assert T.kept.shape[0] + T.removed.size == old.n_edges
