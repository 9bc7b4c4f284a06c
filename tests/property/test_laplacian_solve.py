"""The grounded-Laplacian assembly and solve behind the structured CPL/consensus solver:
assembled from the edge list exactly as ``triu(B1r' W B1r)``; CG (small-world graphs) reaches its
residual target or hands over to the factorization; the structured answer is accurate either way."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given
from hypothesis import strategies as st

import onnverify as ov
from onnverify import cochains
from onnverify import strategies as ost
from onnverify._internal import connection_cg as cc
from onnverify._internal.laplacian_solve import LaplacianSolver, is_small_world
from onnverify._internal.program_factor import grounded_laplacian_upper
from onnverify.benchsets import generate_scene


def _keep_index(n: int, grounded: np.ndarray) -> np.ndarray:
    index = np.full(n, -1, dtype=np.int64)
    keep = np.setdiff1d(np.arange(n), grounded)
    index[keep] = np.arange(keep.size)
    return index


@given(ost.connected_graphs(min_nodes=2, max_nodes=12), st.data())
def test_assembly_from_the_edge_list_is_the_upper_triangle_of_b1r_w_b1r(graph, data):
    n, edges = graph
    w = np.array(data.draw(st.lists(st.floats(1e-3, 1e3), min_size=len(edges), max_size=len(edges))))
    grounded = np.array(sorted(data.draw(st.sets(st.integers(0, n - 1), min_size=1, max_size=n - 1))))
    index = _keep_index(n, grounded)
    keep = np.flatnonzero(index >= 0)
    B1r = cochains.incidence(edges, n)[:, keep]
    expected = sp.triu(B1r.T @ sp.diags_array(w) @ B1r).toarray()
    U = grounded_laplacian_upper(edges, index, w)
    assert U.has_canonical_format
    np.testing.assert_allclose(U.toarray(), expected, rtol=1e-13, atol=1e-13 * w.max())


def test_assembly_sums_parallel_edges_and_ignores_self_loops():
    edges = np.array([[0, 1], [1, 0], [1, 2], [2, 2]])
    w = np.array([1.0, 2.0, 4.0, 8.0])
    U = grounded_laplacian_upper(edges, _keep_index(3, np.array([0])), w).toarray()
    # kept nodes 1, 2: degree of 1 = 1 + 2 + 4, of 2 = 4; the self-loop adds nothing
    np.testing.assert_array_equal(U, [[7.0, -4.0], [0.0, 4.0]])


def _graph(kind: str, n: int, seed: int) -> np.ndarray:
    if kind == "scale_free":
        G = nx.barabasi_albert_graph(n, 3, seed=seed)
    else:
        G = nx.random_geometric_graph(n, (6.0 / (np.pi * n)) ** 0.5, seed=seed)
        G = G.subgraph(max(nx.connected_components(G), key=len))
        G = nx.convert_node_labels_to_integers(G)
    return np.array(list(G.edges), dtype=np.int64)



def _is_factorization(method: str, *, after_cg: bool = False) -> bool:
    """Whether ``method`` names a factorization (after a CG attempt: ``"pcg, then ..."``): the one
    ``$ONNVERIFY_FACTORIZATION`` forces (CI's second pass forces CHOLMOD), else QDLDL or CHOLMOD
    (the size rule's choices; CHOLMOD only where scikit-sparse is installed)."""
    import os

    from onnverify._internal.program_factor import FACTORIZATION_ENV, _cholmod_module

    if after_cg:
        head, _, method = method.partition(", then ")
        if head != "pcg":
            return False
    forced = os.environ.get(FACTORIZATION_ENV, "").strip().lower()
    if forced and forced != "auto":
        return method == forced
    return method == "qdldl" or (method == "cholmod" and _cholmod_module() is not None)

@given(st.sampled_from(["scale_free", "geometric"]), st.integers(640, 1200), st.integers(0, 2**16),
       st.floats(0.0, 8.0), st.sampled_from([1e-6, 1e-9, 1e-12]))
def test_cg_reaches_its_target_or_the_factorization_answers(kind, n, seed, spread, rtol):
    edges = _graph(kind, n, seed)
    n_nodes = int(edges.max()) + 1
    rng = np.random.default_rng(seed)
    w = 10.0 ** rng.uniform(-spread / 2, spread / 2, size=len(edges))
    U = grounded_laplacian_upper(edges, _keep_index(n_nodes, np.array([0])), w)
    L = (U + sp.triu(U, k=1).T).tocsr()
    r = rng.standard_normal(U.shape[0])
    solver = LaplacianSolver(U, rtol=rtol, small_world=True)
    phi = solver.solve(r)
    from onnverify._internal.laplacian_solve import LAPLACIAN_CG_MIN_NODES

    if U.shape[0] + 1 < LAPLACIAN_CG_MIN_NODES:  # a geometric graph's largest component
        assert _is_factorization(solver.method) and solver.iterations == 0
    else:
        assert solver.method == "pcg" or _is_factorization(solver.method, after_cg=True)
    relres = np.linalg.norm(L @ phi - r) / np.linalg.norm(r)
    if solver.method == "pcg":
        assert solver.iterations > 0
        assert relres <= 10 * rtol
    else:  # the factorization's answer: accurate to rounding
        assert relres <= 1e-10 * max(1.0, float(np.linalg.cond(L.toarray())) * 1e-6)
    exact = LaplacianSolver(U).solve(r)
    assert _is_factorization(LaplacianSolver(U).method)
    scale = np.abs(exact).max()
    if solver.method != "pcg":
        np.testing.assert_allclose(phi, exact, atol=1e-8 * scale)


def test_small_world_is_decided_by_the_depth_of_the_bfs_forest():
    sf = generate_scene("scale_free", 2000, seed=1)
    geo = generate_scene("geometric", 2000, seed=1)
    grid = generate_scene("grid", 2000, seed=1)
    assert is_small_world(sf.forest.depth, sf.n_nodes)
    assert not is_small_world(geo.forest.depth, geo.n_nodes)
    assert not is_small_world(grid.forest.depth, grid.n_nodes)
    # tiny graphs always factorize
    assert not is_small_world(np.array([0, 1, 1]), 3)


_BOUND = {"low": 1e-3, "default": 1e-6, "high": 1e-9}


def _structured_and_direct(program, tier: str):
    """The structured answer at ``tier`` (accurate, residuals within the tier, some CG
    iterations spent) and direct's at the high tier."""
    r = ov.solve(program, backend="structured", tolerance=tier)
    ref = ov.solve(program, backend="direct", tolerance="high")
    assert r.accurate and ref.accurate
    assert r.details["cg_iterations"] > 0
    assert max(v for k, v in r.residuals.items() if k.endswith("_rel")) <= _BOUND[tier]
    return r, ref


@pytest.mark.parametrize("tier", ["low", "default", "high"])
def test_structured_cpl_on_a_scale_free_scene_uses_cg_and_matches_direct(tier):
    r, ref = _structured_and_direct(ov.build_projection(generate_scene("scale_free", 3000, seed=2)), tier)
    assert r.details["laplacian_solver"] == "pcg"
    np.testing.assert_allclose(r.x, ref.x, atol=1e3 * _BOUND[tier] * (1.0 + np.abs(ref.x).max()))


@pytest.mark.parametrize("budget", [1, 5])
def test_structured_cpl_falls_back_to_the_factorization_when_cg_misses_the_tier(monkeypatch, budget):
    import onnverify._internal.laplacian_solve as ls

    monkeypatch.setattr(ls, "_CG_MAX_ITER", budget)  # too few iterations for 1e-12
    scene = generate_scene("scale_free", 3000, seed=3)
    rng = np.random.default_rng(3)
    program = ov.build_projection(scene.with_(edge_weights=10.0 ** rng.uniform(-3, 3, scene.n_edges)))
    r = ov.solve(program, backend="structured", tolerance="high")
    assert _is_factorization(r.details["laplacian_solver"], after_cg=True)
    assert 0 < r.details["cg_iterations"] <= budget
    assert r.accurate
    ref = ov.solve(program, backend="direct", tolerance="high")
    np.testing.assert_allclose(r.x, ref.x, atol=1e-8 * (1.0 + np.abs(ref.x).max()))


def test_an_inaccurate_cg_answer_is_replaced_by_the_factorizations(monkeypatch):
    """CG meets its own residual target but the program's residuals miss the tier: the
    recomputed residuals decide, and the factorization answers."""
    import onnverify._internal.laplacian_solve as ls

    real = ls.LaplacianSolver.__init__

    def loose(self, U, *, rtol=None, **kwargs):
        real(self, U, rtol=None if rtol is None else 1e-2, **kwargs)

    monkeypatch.setattr(ls.LaplacianSolver, "__init__", loose)
    program = ov.build_projection(generate_scene("scale_free", 3000, seed=5))
    r = ov.solve(program, backend="structured", tolerance="high")
    assert _is_factorization(r.details["laplacian_solver"], after_cg=True)
    assert r.accurate


def test_geometric_scenes_factorize():
    program = ov.build_projection(generate_scene("geometric", 2000, seed=4))
    r = ov.solve(program, backend="structured", tolerance="high")
    assert r.accurate and _is_factorization(r.details["laplacian_solver"]) and r.details["cg_iterations"] == 0


# ---------------------------------------------------------------- CCL: CG on pinned anchors


@pytest.mark.parametrize("tier", ["low", "default", "high"])
def test_structured_ccl_on_a_scale_free_scene_uses_cg_and_matches_direct(tier):
    r, ref = _structured_and_direct(ov.build_connection(generate_scene("scale_free", 3000, seed=6)), tier)
    assert r.details["route"] == "pcg"
    bound = _BOUND[tier]
    np.testing.assert_allclose(r.f, ref.f, atol=1e3 * bound * (1.0 + np.abs(ref.f).max()))
    np.testing.assert_allclose(r.multipliers, ref.multipliers,
                               atol=1e4 * bound * (1.0 + np.abs(ref.multipliers).max()))


def test_structured_ccl_falls_back_to_the_kkt_factorization_when_cg_misses(monkeypatch):
    monkeypatch.setattr(cc, "_CG_MAX_ITER", 2)
    program = ov.build_connection(generate_scene("scale_free", 3000, seed=6))
    r = ov.solve(program, backend="structured", tolerance="high")
    assert r.accurate and r.details["route"] == "kkt"


def test_ccl_cg_is_not_used_where_the_restricted_matrix_may_be_singular():
    scene = generate_scene("scale_free", 3000, seed=7)
    d = scene.state_dim
    T = np.array(scene.transforms if scene.transforms is not None
                 else np.broadcast_to(np.eye(d), (scene.n_edges, d, d)))
    T[0] = 0.0  # one singular transform: f_j = 0 no longer follows from f_i = 0
    r = ov.solve(ov.build_connection(scene.replace_transforms(T, scene.offsets)), backend="structured")
    assert r.details["route"] == "kkt"
    # anchors that do not pin coordinates (a sum of node 0's coordinates and node 1's)
    N = scene.n_nodes * d
    A = sp.lil_array((d, N))
    for k in range(d):
        A[k, k] = 1.0
        A[k, d + k] = 1.0
    program = ov.build_connection(scene.replace_anchors(A.tocsr(), np.zeros(d)), check_anchors=False)
    assert cc.pinned_coordinates(program.scene.anchors[0], np.zeros(d), scene.n_nodes, d) is None


def test_pinned_coordinates_known_answers():
    A = sp.csr_array(np.array([[2.0, 0, 0, 0], [0, 4.0, 0, 0]]))
    cols, values, coef = cc.pinned_coordinates(A, np.array([1.0, 2.0]), n_nodes=2, d=2)
    np.testing.assert_array_equal(cols, [0, 1])
    np.testing.assert_allclose(values, [0.5, 0.5])
    np.testing.assert_allclose(coef, [2.0, 4.0])
    # only one coordinate of each node pinned: no node is fully pinned
    A = sp.csr_array(np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]]))
    assert cc.pinned_coordinates(A, np.zeros(2), n_nodes=2, d=2) is None
    # the same coordinate pinned twice
    A = sp.csr_array(np.array([[1.0, 0, 0, 0], [1.0, 0, 0, 0]]))
    assert cc.pinned_coordinates(A, np.zeros(2), n_nodes=2, d=2) is None
    assert cc.transforms_invertible(None, 3)
    assert cc.transforms_invertible(np.broadcast_to(np.eye(3), (4, 3, 3)), 3)
    assert not cc.transforms_invertible(np.array([np.eye(3), np.diag([1.0, 1.0, 0.0])]), 3)


# ---------------------------------------------------------------- consensus: CG on B1r'(Q + B1 B1')B1r
@pytest.mark.parametrize("tier", ["default", "high"])
def test_structured_consensus_on_a_scale_free_scene_applies_the_reduced_hessian_by_cg(tier):
    r, ref = _structured_and_direct(ov.build_consensus(generate_scene("scale_free", 3000, seed=8)), tier)
    assert r.details["laplacian_solver"] == "pcg"
    np.testing.assert_allclose(r.x, ref.x, atol=1e3 * _BOUND[tier] * (1.0 + np.abs(ref.x).max()))


def test_structured_consensus_falls_back_to_factorizing_the_reduced_hessian(monkeypatch):
    import onnverify._internal.laplacian_solve as ls

    monkeypatch.setattr(ls, "_CG_MAX_ITER", 3)
    program = ov.build_consensus(generate_scene("scale_free", 3000, seed=8))
    r = ov.solve(program, backend="structured", tolerance="high")
    assert r.accurate and _is_factorization(r.details["laplacian_solver"], after_cg=True)
    ref = ov.solve(program, backend="direct", tolerance="high")
    np.testing.assert_allclose(r.x, ref.x, atol=1e-7 * (1.0 + np.abs(ref.x).max()))


def test_reduced_hessian_operator_and_diagonal_are_those_of_the_formed_matrix():
    from onnverify._internal.laplacian_solve import reduced_hessian_solver

    scene = generate_scene("scale_free", 500, seed=9)
    program = ov.build_consensus(scene)
    Z = program.affine.B1r
    H = (Z.T @ program.qp.P @ Z).toarray()
    solver = reduced_hessian_solver(Z, program.qp.P, program._hessian_factors(), rtol=1e-12,
                                    small_world=True)
    v = np.random.default_rng(0).standard_normal(H.shape[0])
    np.testing.assert_allclose(solver._H @ v, H @ v, rtol=1e-12, atol=1e-12 * np.abs(H).max())
    np.testing.assert_allclose(solver._diagonal, np.diag(H), rtol=1e-12)
    np.testing.assert_allclose(H @ solver.solve(v), v, atol=1e-9 * np.linalg.norm(v))


def test_penalty_multiplier_by_cg_equals_the_factorizations_on_a_scale_free_scene():
    from onnverify._internal.program_affine import AffineSet
    from onnverify._internal.program_constraints import analyze_constraints

    scene = generate_scene("scale_free", 3000, seed=10)
    assert is_small_world(scene.forest.depth, scene.n_nodes)  # so the penalty's x*, lambda* come from CG
    program = ov.build_penalty(scene, rho=1.0)
    lam_cg = program.multiplier
    analysis = analyze_constraints(scene, program="build_penalty", check_rank=False)
    solve = AffineSet(scene, analysis).minimizer(sp.csc_array(program.task.Q), program.task.c)
    x_exact, lam_exact = solve(program.task.c)
    assert _is_factorization(solve.laplacian_solver.method)
    np.testing.assert_allclose(lam_cg, lam_exact, rtol=0, atol=1e-10 * np.abs(lam_exact).max())
    assert program.rho_star == pytest.approx(float(np.linalg.norm(lam_exact)), rel=1e-11)
    above = ov.build_penalty(scene, rho=1.01 * program.rho_star)
    r = ov.solve(above, backend="structured", tolerance="high")
    assert r.accurate and r.details["route"] == "sparse"
    np.testing.assert_allclose(r.x, x_exact, atol=1e-10 * (1.0 + np.abs(x_exact).max()))


def test_small_scale_free_scenes_factorize_their_laplacian_but_cg_their_reduced_hessian():
    from onnverify._internal.laplacian_solve import LAPLACIAN_CG_MIN_NODES

    scene = generate_scene("scale_free", 1000, seed=11)
    assert 64 <= scene.n_nodes < LAPLACIAN_CG_MIN_NODES
    assert is_small_world(scene.forest.depth, scene.n_nodes)
    cpl = ov.solve(ov.build_projection(scene), backend="structured", tolerance="high")
    assert cpl.accurate and _is_factorization(cpl.details["laplacian_solver"])
    consensus = ov.solve(ov.build_consensus(scene), backend="structured", tolerance="high")
    assert consensus.accurate and consensus.details["laplacian_solver"] == "pcg"


@pytest.mark.parametrize("field", ["weights", "P"])
def test_a_singular_grounded_laplacian_is_named_by_the_field_it_came_from(field):
    from onnverify.errors import SingularSystemError

    U = sp.csc_array(np.diag([1.0, 0.0]))  # a node whose every weight is zero
    with pytest.raises(SingularSystemError, match=f"^{field}: the grounded Laplacian") as info:
        LaplacianSolver(U, field=field)
    assert info.value.field == field
