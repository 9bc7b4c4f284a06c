"""The cheap paths of QP construction and of the residual check (issue 17) give what the general
paths give: a frozen canonical CSR constraint matrix kept unconverted, the symmetric ``P`` that
skips the averaging, and the fundamental cycles walked in row order."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from solvers import QP, compute_residuals
from solvers.errors import NonFiniteError, NotSymmetricError, ShapeError


def _frozen_csr(M: sp.spmatrix) -> sp.csr_matrix:
    C = sp.csr_matrix(M)
    C.sum_duplicates()
    C.eliminate_zeros()
    C.data.setflags(write=False)
    return C


@st.composite
def _problems(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    n = draw(st.integers(1, 12))
    m = draw(st.integers(1, 8))
    rng = np.random.default_rng(seed)
    A = sp.random(m, n, density=draw(st.sampled_from([0.2, 0.5, 1.0])), random_state=seed,
                  data_rvs=lambda k: rng.uniform(-2.0, 2.0, k) + np.sign(rng.standard_normal(k)))
    M = rng.standard_normal((n, n))
    return M @ M.T + 0.1 * np.eye(n), rng.standard_normal(n), A, rng.standard_normal(m), rng


@settings(max_examples=40)
@given(_problems())
def test_a_frozen_csr_gives_the_qp_and_residuals_of_dense_and_coo_input(problem):
    P, q, A, b, rng = problem
    frozen = _frozen_csr(A)
    fast = QP(P=P, q=q, A=frozen, b=b)
    refs = [QP(P=P, q=q, A=A.toarray(), b=b), QP(P=P, q=q, A=sp.coo_matrix(A), b=b)]
    x, y = rng.standard_normal(P.shape[0]), rng.standard_normal(A.shape[0])
    got = compute_residuals(fast, x, y)
    # the check works on the CSR as given: no CSC form made, nothing copied
    held = fast._rows("A")
    assert fast.__dict__["_A"] is None and held.format == "csr"
    assert frozen.nnz == 0 or np.shares_memory(held.data, frozen.data)
    for ref in refs:
        want = compute_residuals(ref, x, y)
        for name in ("primal", "stationarity", "dual_sign", "complementarity", "gap"):
            for kind in ("abs", "rel"):
                a, w = getattr(got, f"{name}_{kind}"), getattr(want, f"{name}_{kind}")
                assert abs(a - w) <= 1e-12 * max(1.0, abs(w)), (name, kind, a, w)
        assert fast.n_eq == ref.n_eq and fast.A.format == "csc"
        assert (fast.A != ref.A).nnz == 0 and fast.A.has_canonical_format
        np.testing.assert_array_equal(fast.P.toarray(), ref.P.toarray())
    # and the formulas of the equality-only case, written out densely (|v|_inf as np.abs(v).max())
    Ad, Pd = A.toarray(), np.asarray(P)
    Ax, Px, ATy = Ad @ x, Pd @ x, Ad.T @ y
    inf = lambda v: float(np.abs(v).max()) if v.size else 0.0  # noqa: E731
    gap_terms = [x @ Px, q @ x, b @ y]
    want = {"primal": (inf(Ax - b), max(inf(x), inf(Ax), inf(b))),
            "stationarity": (inf(Px + q + ATy), max(inf(Px), inf(q), inf(ATy))),
            "dual_sign": (0.0, 0.0), "complementarity": (0.0, max(abs(t) for t in gap_terms)),
            "gap": (abs(sum(gap_terms)), max(abs(t) for t in gap_terms))}
    for name, (value, scale) in want.items():
        assert abs(getattr(got, f"{name}_abs") - value) <= 1e-12 * max(1.0, scale), name
        assert abs(getattr(got, f"{name}_rel") - value / max(1.0, scale)) <= 1e-12, name
    # the CSC form, once made, is the QP's own (a native solver may need writable arrays)
    assert (frozen.nnz == 0 or not np.shares_memory(fast.A.data, frozen.data)) and fast.A is fast.A


def test_a_frozen_csr_as_g_and_its_residuals():
    rng = np.random.default_rng(7)
    G = sp.random(6, 5, density=0.5, random_state=3, data_rvs=lambda k: rng.uniform(0.5, 2.0, k))
    h = rng.standard_normal(6)
    fast = QP(P=np.eye(5), q=np.ones(5), G=_frozen_csr(G), h=h)
    ref = QP(P=np.eye(5), q=np.ones(5), G=G.toarray(), h=h)
    x, z = rng.standard_normal(5), np.abs(rng.standard_normal(6))
    assert compute_residuals(fast, x, z=z) == compute_residuals(ref, x, z=z)
    assert fast.__dict__["_G"] is None and fast.n_ineq == 6 and (fast.G != ref.G).nnz == 0


@pytest.mark.parametrize("bad, error, text", [
    (np.nan, NonFiniteError, "A: expected finite entries, found 1 NaN"),
    (np.inf, NonFiniteError, "A: expected finite entries, found 1 NaN or infinite"),
])
def test_a_frozen_csr_with_a_bad_entry_is_refused_by_name(bad, error, text):
    A = sp.random(4, 5, density=0.6, random_state=1).tocsr()
    A.data[2] = bad
    A.data.setflags(write=False)
    with pytest.raises(error, match=text):
        QP(P=np.eye(5), q=np.zeros(5), A=A, b=np.zeros(4))


def test_a_frozen_csr_of_the_wrong_width_is_refused_by_name():
    A = _frozen_csr(sp.random(4, 6, density=0.6, random_state=1))
    with pytest.raises(ShapeError, match=r"A: expected 5 columns \(the size of P\), got shape \(4, 6\)"):
        QP(P=np.eye(5), q=np.zeros(5), A=A, b=np.zeros(4))


@settings(max_examples=40)
@given(st.integers(0, 2**31 - 1), st.integers(1, 15), st.sampled_from([0.0, 1e-13, 1e-3]))
def test_symmetric_p_fast_paths_match_the_averaged_p(seed, n, skew):
    rng = np.random.default_rng(seed)
    M = sp.random(n, n, density=0.3, random_state=seed)
    S = (M @ M.T + sp.eye(n)).tocsc()
    E = sp.random(n, n, density=0.3, random_state=seed + 1) * skew
    P = (S + E).tocsc()
    asym = float(abs(P - P.T).max()) if n > 1 else 0.0
    if asym > 1e-10 * max(1.0, float(abs(P).max())):
        with pytest.raises(NotSymmetricError, match="P: expected a symmetric matrix"):
            QP(P=P, q=np.zeros(n))
        return
    got = QP(P=P, q=np.zeros(n)).P
    want = ((P + P.T) * 0.5).tocsc()
    np.testing.assert_array_equal(got.toarray(), want.toarray())
    assert got.has_canonical_format


def test_a_diagonal_p_is_kept_and_decided_exactly():
    w = np.array([0.5, 2.0, 1.0])
    qp = QP(P=sp.diags_array(w).tocsc(), q=np.zeros(3))
    np.testing.assert_array_equal(qp.P.toarray(), np.diag(w))
    assert qp.convexity.method == "diagonal" and qp.convexity.lambda_min_lower == 0.5
    with pytest.raises(NotSymmetricError):  # one stored off-diagonal entry is not diagonal
        QP(P=sp.csc_matrix(np.array([[1.0, 0.5], [0.0, 1.0]])), q=np.zeros(2))


def _reference_cycles(edges: np.ndarray, n: int, forest) -> np.ndarray:
    """Dense ``C`` by walking each fundamental cycle in Python, one node at a time."""
    nontree = np.flatnonzero(~forest.is_tree_edge)
    C = np.zeros((nontree.size, edges.shape[0]))
    for row, e in enumerate(nontree):
        u, v = (int(k) for k in edges[e])
        C[row, e] = 1.0
        a, b, side = v, u, []
        while forest.depth[a] > forest.depth[b]:
            side.append((a, 1.0))
            a = forest.parent[a]
        while forest.depth[b] > forest.depth[a]:
            side.append((b, -1.0))
            b = forest.parent[b]
        while a != b:
            side += [(a, 1.0), (b, -1.0)]
            a, b = forest.parent[a], forest.parent[b]
        for x, walked in side:
            pe = forest.parent_edge[x]
            C[row, pe] += walked * (1.0 if edges[pe, 0] == x else -1.0)
    return C


@settings(max_examples=60)
@given(st.integers(1, 25), st.integers(0, 60), st.integers(0, 2**31 - 1))
def test_fundamental_cycles_equal_a_node_by_node_walk(n, m, seed):
    from onnverify import cochains

    rng = np.random.default_rng(seed)
    edges = rng.integers(0, n, size=(m, 2))  # parallel edges, self-loops and several components
    forest = cochains.spanning_forest(edges, n)
    C, nontree = cochains.fundamental_cycles(edges, n, forest)
    assert C.has_canonical_format and C.shape == (nontree.size, m)
    np.testing.assert_array_equal(nontree, np.flatnonzero(~forest.is_tree_edge))
    np.testing.assert_array_equal(C.toarray(), _reference_cycles(edges, n, forest))
    assert not np.any((C @ cochains.incidence(edges, n)).toarray())


def test_the_structured_cpl_never_converts_or_copies_the_scenes_c():
    import onnverify as ov
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 120, seed=2)
    program = ov.build_projection(scene)
    result = ov.solve(program, backend="structured")
    assert result.accurate
    assert program.qp.__dict__["_A"] is None  # no CSC of C was made
    assert np.shares_memory(program.qp._rows("A").data, scene.C.data)
    # a backend that needs the CSC form gets it, and the same answer
    assert ov.solve(program, backend="direct").accurate and program.qp.A.format == "csc"


def _reference_forest(edges: np.ndarray, n: int):
    """BFS from the smallest node of each component, neighbours in ascending order, each node's
    parent edge the lowest-indexed edge to its parent (the documented forest), in Python."""
    from collections import deque

    nbrs = [set() for _ in range(n)]
    for s, t in edges:
        if s != t:
            nbrs[s].add(int(t))
            nbrs[t].add(int(s))
    parent, depth = np.full(n, -1), np.zeros(n, dtype=int)
    seen = np.zeros(n, dtype=bool)
    for root in range(n):
        if seen[root]:
            continue
        seen[root] = True
        queue = deque([root])
        while queue:
            a = queue.popleft()
            for b in sorted(nbrs[a]):
                if not seen[b]:
                    seen[b], parent[b], depth[b] = True, a, depth[a] + 1
                    queue.append(b)
    pedge = np.full(n, -1)
    for e in range(len(edges) - 1, -1, -1):
        s, t = (int(k) for k in edges[e])
        if parent[s] == t:
            pedge[s] = e
        elif parent[t] == s:
            pedge[t] = e
    return parent, depth, pedge


@settings(max_examples=60)
@given(st.integers(1, 25), st.integers(0, 70), st.integers(0, 2**31 - 1), st.booleans())
def test_spanning_forest_is_the_documented_bfs_forest(n, m, seed, connect):
    from onnverify import cochains

    rng = np.random.default_rng(seed)
    edges = rng.integers(0, n, size=(m, 2))
    if connect:  # a path first: the one-BFS fast path; otherwise often several components
        edges = np.concatenate([np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)[rng.permutation(n - 1)],
                                edges])
    forest = cochains.spanning_forest(edges, n)
    parent, depth, pedge = _reference_forest(edges, n)
    np.testing.assert_array_equal(forest.parent, parent)
    np.testing.assert_array_equal(forest.depth, depth)
    np.testing.assert_array_equal(forest.parent_edge, pedge)
    np.testing.assert_array_equal(forest.labels, cochains.components(edges, n))
    np.testing.assert_array_equal(forest.roots, [np.flatnonzero(forest.labels == c)[0]
                                                 for c in range(forest.labels.max() + 1)])
    assert forest.is_tree_edge.sum() == n - forest.n_components


@pytest.mark.parametrize("backend", ["proxsuite", "proxsuite:dense", "osqp", "piqp", "clarabel"])
def test_every_backend_solves_a_qp_holding_read_only_matrices(backend):
    # a QP adopts a frozen CSR as given (a scene's C); ProxQP's sparse init refused read-only arrays
    import solvers

    rng = np.random.default_rng(4)
    A = _frozen_csr(sp.random(3, 8, density=0.5, random_state=5) + sp.eye(3, 8))
    P = sp.csc_matrix(sp.eye(8))
    for a in (P.data, P.indices, P.indptr):
        a.flags.writeable = False
    qp = QP(P=P, q=rng.standard_normal(8), A=A, b=rng.standard_normal(3))
    sol = solvers.solve(qp, backend=backend)
    assert sol.accurate, (backend, sol.status, sol.residuals)
    x_ref = np.linalg.solve(np.block([[np.eye(8), A.toarray().T], [A.toarray(), np.zeros((3, 3))]]),
                            np.concatenate([-qp.q, qp.b]))[:8]
    assert np.allclose(sol.x, x_ref, atol=1e-5)


# ---------------------------------------------------------------- the structured CPL, cold
from onnverify.strategies.scene_strategies import scenes, scenes_with_cycle_constraints  # noqa: E402


def _residual_values(res) -> dict:
    return {k: float(getattr(res, k)) for k in (
        "primal_abs", "primal_rel", "stationarity_abs", "stationarity_rel", "dual_sign_abs",
        "dual_sign_rel", "complementarity_abs", "complementarity_rel", "gap_abs", "gap_rel")}


def _same(a: float, b: float) -> bool:
    return a == b or (np.isnan(a) and np.isnan(b))


@pytest.mark.parametrize("kernels", ["compiled", "numpy"])
@settings(max_examples=40)
@given(scene=scenes(min_nodes=3, max_nodes=12), seed=st.integers(0, 2**31 - 1),
       spoil=st.sampled_from([None, "nan_x", "inf_y", "huge_x", "far"]))
def test_equality_residuals_are_compute_residuals_bit_for_bit(kernels, scene, seed, spoil):
    """The structured CPL's residual check (no QP built) gives exactly the numbers of
    solvers.compute_residuals on the program's QP, at the answer and at any other point,
    NaN and infinity included: by the optional compiled pass over C and by numpy's calls."""
    import os

    import onnverify as ov
    from onnverify._internal import compiled
    from onnverify._internal.frame_kernel import equality_residuals

    if kernels == "compiled" and compiled.module is None:
        pytest.skip("the compiled kernels were not built (no C compiler at install)")
    old = os.environ.get(compiled.KERNELS_ENV)
    os.environ[compiled.KERNELS_ENV] = kernels
    try:
        _check_equality_residuals(ov, equality_residuals, scene, seed, spoil)
    finally:
        if old is None:
            os.environ.pop(compiled.KERNELS_ENV, None)
        else:
            os.environ[compiled.KERNELS_ENV] = old


def _check_equality_residuals(ov, equality_residuals, scene, seed, spoil):

    program = ov.build_projection(scene)
    result = ov.solve(program, backend="structured")
    rng = np.random.default_rng(seed)
    x, y = result.x.copy(), result.multipliers.copy()
    if spoil == "nan_x":
        x[rng.integers(x.size)] = np.nan
    elif spoil == "inf_y":
        y[rng.integers(y.size)] = -np.inf
    elif spoil == "huge_x":
        x[rng.integers(x.size)] = 1e300
    elif spoil == "far":
        x, y = x + rng.standard_normal(x.size), y + rng.standard_normal(y.size)
    tau = np.asarray(scene.tau, dtype=float)
    mine = equality_residuals(program.weights, program.linear, scene.C, tau, x, y)
    ref = _residual_values(compute_residuals(program.qp, x, y))
    assert all(_same(mine[k], ref[k]) for k in ref), (mine, ref)
    if spoil is None:
        assert _residual_values(result.residuals) == ref


def test_the_transposed_kernel_is_scipys_transposed_product():
    from onnverify._internal import frame_kernel as fk

    rng = np.random.default_rng(3)
    A = sp.random(40, 70, density=0.1, random_state=3, format="csr")
    v = rng.standard_normal(40)
    for rmatvec in (fk._rmatvec, fk._rmatvec_scipy):
        out = np.zeros(70)
        rmatvec(40, 70, A.indptr, A.indices, A.data, v, out)
        np.testing.assert_allclose(out, A.T @ v, rtol=1e-14, atol=1e-14)
    assert fk._rmatvec is fk._rmatvec_kernel  # this scipy has the compiled kernel


@settings(max_examples=25)
@given(scene=st.one_of(scenes(min_nodes=3, max_nodes=12),
                       scenes_with_cycle_constraints(min_nodes=4, max_nodes=10)),
       seed=st.integers(0, 2**31 - 1))
def test_the_structured_cpl_builds_no_qp_and_answers_as_the_dense_closed_form(scene, seed):
    """The Laplacian route works from W, x_hat, C and tau alone (``program.qp`` is built on
    first use, then equal to the QP build_projection made eagerly before); its answer is the
    dense closed form (a second computation, not written the same way) and its residuals
    those of compute_residuals on that QP."""
    import onnverify as ov

    program = ov.build_projection(scene)
    result = ov.solve(program, backend="structured")
    laplacian = program.affine.laplacian  # C spans the cycle space (else one KKT solve)
    assert ("qp" in program.__dict__) is not laplacian
    assert result.accurate and result.details["route"] == ("laplacian" if laplacian else "kkt")
    np.testing.assert_allclose(result.x, program.closed_form(), rtol=1e-9, atol=1e-9)
    qp = program.qp
    w = np.asarray(scene.edge_weights, dtype=float)
    np.testing.assert_array_equal(qp.P.toarray(), np.diag(w))
    np.testing.assert_array_equal(qp.q, -(w * np.asarray(scene.x_hat)))
    np.testing.assert_array_equal(qp.b, scene.tau)
    np.testing.assert_array_equal(qp._rows("A").toarray(), scene.C.toarray())
    assert _residual_values(result.residuals) == _residual_values(
        compute_residuals(qp, result.x, result.multipliers))
    if not laplacian:
        return
    # the B1r-free products are B1r's
    Zt, Z = program.affine.incidence_products()
    B1r = program.affine.B1r
    rng = np.random.default_rng(seed)
    v, phi = rng.standard_normal(B1r.shape[0]), rng.standard_normal(B1r.shape[1])
    np.testing.assert_allclose(Zt(v), B1r.T @ v, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Z(phi), B1r @ phi, rtol=1e-12, atol=1e-12)


def test_a_lying_laplacian_factor_makes_the_cold_cpl_inaccurate(monkeypatch):
    """Never trust the factor: a cold solve whose factorization answers wrongly is reported
    inaccurate by the recomputed residuals."""
    import onnverify as ov
    from onnverify._internal import laplacian_solve
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 300, seed=4)
    good = ov.solve(ov.build_projection(scene), backend="structured")
    assert good.accurate
    real = laplacian_solve.SPDSolver.solve
    monkeypatch.setattr(laplacian_solve.SPDSolver, "solve", lambda self, rhs: 1.001 * real(self, rhs))
    bad = ov.solve(ov.build_projection(scene), backend="structured")
    assert not bad.accurate and bad.residuals["stationarity_rel"] > 1e-6


@settings(max_examples=40)
@given(st.integers(2, 14), st.integers(0, 30), st.integers(1, 4), st.integers(0, 2**31 - 1))
def test_the_loop_free_assembly_is_the_masked_one(n, extra, n_grounded, seed):
    """Grounded nodes numbered last and cut off give the entries of the per-edge-mask assembly,
    parallel edges summed, several grounded nodes."""
    from onnverify._internal.program_factor import grounded_laplacian_upper

    rng = np.random.default_rng(seed)
    s = rng.integers(0, n, size=n - 1 + extra)
    t = (s + rng.integers(1, n, size=s.size)) % n  # no self-loops
    edges = np.column_stack([s, t]).astype(np.int64)
    w = rng.uniform(0.1, 10.0, size=s.size)
    grounded = rng.choice(n, size=min(n_grounded, n - 1), replace=False)
    index = np.full(n, -1, dtype=np.int64)
    keep = np.setdiff1d(np.arange(n), grounded)
    index[keep] = np.arange(keep.size)
    fast = grounded_laplacian_upper(edges, index, w)
    loop = np.vstack([edges, [[0, 0]]])  # a self-loop takes the masked path; it adds nothing
    masked = grounded_laplacian_upper(loop, index, np.append(w, 5.0))
    assert fast.has_canonical_format and masked.has_canonical_format
    np.testing.assert_array_equal(fast.indptr, masked.indptr)
    np.testing.assert_array_equal(fast.indices, masked.indices)
    np.testing.assert_allclose(fast.data, masked.data, rtol=1e-15, atol=0.0)
