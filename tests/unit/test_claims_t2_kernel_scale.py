"""T2.kernel_dim at scale: the exact bounds (rational kernel vectors along the spanning tree, rank
of D over a prime field) against the dense exact rank, a 1,500-edge scene decided exactly, the
sparse numerical fallback and the named INCONCLUSIVE above every budget (issue 17)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import certificates
from certificates import Rigor, Verdict
from certificates.catalog import onn_connection as oc
from certificates.catalog.onn_connection import ConnectionInput
from certificates.exact import rank
from onnverify.scene import Scene

#: exact in binary64: signed permutations, a shear, a scaling, a singular matrix (for d >= 2)
_DYADIC = (1.0, -1.0, 0.5, 2.0, 0.0, 0.25)


def _signed_permutation(draw, d: int) -> np.ndarray:
    perm = draw(st.permutations(range(d)))
    signs = draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=d, max_size=d))
    P = np.zeros((d, d))
    P[np.arange(d), perm] = signs
    return P


@st.composite
def kernel_scenes(draw) -> tuple[Scene, bool]:
    """``(scene, trivial)``: a connected graph of 2-6 nodes (a path plus chords), d = 1..3.
    Trivial holonomy: T_ij = R_i R_j^-1 (signed permutations, exact), so dim ker = d. Otherwise
    each T_ij is a signed permutation, a random dyadic matrix (possibly singular) or a float rotation."""
    n = draw(st.integers(2, 6))
    d = draw(st.integers(1, 3))
    edges = [(i, i + 1) for i in range(n - 1)]
    pairs = [(i, j) for i in range(n) for j in range(i + 2, n)]
    edges += draw(st.lists(st.sampled_from(pairs), unique=True, max_size=4)) if pairs else []
    edges = [(j, i) if draw(st.booleans()) else (i, j) for i, j in edges]  # both orientations on the tree
    trivial = draw(st.booleans())
    if trivial:
        R = [_signed_permutation(draw, d) for _ in range(n)]
        T = [R[i] @ R[j].T for i, j in edges]
    else:
        T = []
        for _ in edges:
            kind = draw(st.sampled_from(["perm", "dyadic", "rotation"]))
            if kind == "perm":
                T.append(_signed_permutation(draw, d))
            elif kind == "dyadic":
                T.append(np.array(draw(st.lists(st.sampled_from(_DYADIC), min_size=d * d, max_size=d * d)))
                         .reshape(d, d))
            else:
                t = math.radians(draw(st.sampled_from([30.0, 45.0, 90.0, 180.0])))
                M = np.eye(d)
                if d >= 2:
                    M[:2, :2] = [[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]]
                else:
                    M[0, 0] = -1.0 if t > 3 else 1.0
                T.append(M)
    scene = Scene(node_ids=tuple(f"v{i}" for i in range(n)), edges=edges, states=np.zeros((n, d)),
                  transforms=np.array(T))
    return scene, trivial


@settings(max_examples=40)
@given(kernel_scenes())
def test_exact_bounds_meet_the_dense_exact_rank(case):
    scene, trivial = case
    truth = scene.n_nodes * scene.state_dim - rank(oc._exact_D(scene))
    for dense_max in (0, 10**9):  # the tree elimination mod p, and the dense nmod_mat of D
        b = oc.exact_kernel_dim_bounds(scene, dense_max=dense_max)
        assert b["lower"] <= truth <= b["upper"]
        if b["exact"]:
            assert b["lower"] == truth
    if trivial:
        b = oc.exact_kernel_dim_bounds(scene)
        assert b["exact"] and b["lower"] == scene.state_dim


def test_nontrivial_holonomy_bounds_are_exact_and_zero():
    rot = oc._rotation(90.0)
    eye = [[1.0, 0.0], [0.0, 1.0]]
    scene = Scene(node_ids=("a", "b", "c"), edges=[("a", "b"), ("c", "b"), ("a", "c")],
                  states=np.zeros((3, 2)), transforms=[eye, eye, rot])
    b = oc.exact_kernel_dim_bounds(scene, dense_max=0)
    assert b == {**b, "lower": 0, "upper": 0, "exact": True}


def _geometric_scene(edges: int, d: int, *, rotations: bool, seed: int = 0) -> Scene:
    """A connected random geometric scene of about ``edges`` edges (n = edges / 3 nodes), with
    identity transforms (trivial holonomy) or random rotations about the first axis."""
    from scipy.sparse import coo_array
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    n = edges // 3
    pts = rng.random((n, 2))
    pairs = cKDTree(pts).query_pairs(math.sqrt(2.0 * edges / (math.pi * n * n)), output_type="ndarray")
    _, labels = connected_components(coo_array((np.ones(len(pairs)), pairs.T), shape=(n, n)), directed=False)
    keep = labels == np.bincount(labels).argmax()
    pairs = pairs[keep[pairs[:, 0]] & keep[pairs[:, 1]]]
    E = (np.cumsum(keep) - 1)[pairs]
    T = np.repeat(np.eye(d)[None], len(E), axis=0)
    if rotations:
        t = rng.uniform(0, 2 * math.pi, len(E))
        T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = np.cos(t), -np.sin(t), np.sin(t), np.cos(t)
    return Scene(node_ids=tuple(f"n{i}" for i in range(int(keep.sum()))), edges=E,
                 states=rng.standard_normal((int(keep.sum()), d)), transforms=T)


@pytest.mark.parametrize("rotations", [False, True])
def test_a_1500_edge_scene_is_decided_exactly(rotations):
    scene = _geometric_scene(1750, 3, rotations=rotations)
    assert scene.n_edges >= 1500 and scene.n_nodes * 3 > oc.SVD_CROSSCHECK_MAX
    cert = certificates.check("T2.kernel_dim", ConnectionInput(scene))
    assert cert.rigor is Rigor.EXACT
    if rotations:  # rotations about the 3rd axis: every holonomy fixes e_3, and generic ones nothing else
        assert cert.verdict is Verdict.REFUTED and cert.measured == 1
    else:
        assert cert.verdict is Verdict.HOLDS and cert.measured == 3
    assert cert.quantity("kernel_dim_lower").value == cert.quantity("kernel_dim_upper").value == cert.measured
    assert cert.quantity("kernel_dim_holonomy").value == cert.measured
    assert all(q.name != "kernel_dim_svd" for q in cert.quantities)  # no dense SVD at this size


@pytest.mark.parametrize("limit", ["EXACT_SCALE_MAX", "EXACT_DEPTH_SUM_MAX"])
def test_above_the_exact_route_the_sparse_eigenvalues_decide_numerically(monkeypatch, limit):
    monkeypatch.setattr(oc, limit, 0)
    monkeypatch.setattr(oc, "SVD_CROSSCHECK_MAX", 0)
    scene = _geometric_scene(900, 2, rotations=True, seed=1)
    cert = certificates.check("T2.kernel_dim", ConnectionInput(scene))
    assert cert.rigor is Rigor.NUMERICAL and cert.verdict is Verdict.REFUTED
    assert cert.quantity("kernel_dim_sparse").value == cert.measured == 0


def test_above_every_budget_the_claim_is_inconclusive_and_names_the_size(monkeypatch):
    monkeypatch.setattr(oc, "EXACT_SCALE_MAX", 0)
    monkeypatch.setattr(oc, "SVD_CROSSCHECK_MAX", 0)
    monkeypatch.setattr(oc, "SPARSE_KERNEL_MAX", 10)
    scene = _geometric_scene(900, 2, rotations=False)
    cert = certificates.check("T2.kernel_dim", ConnectionInput(scene))
    assert cert.verdict is Verdict.INCONCLUSIVE
    assert f"{scene.n_nodes * 2} unknowns" in cert.reason and "budget" in cert.reason


# ------------------------------------------- the CPL's matrices at 10^6 edges (issue 17, part 2)


def _frozen(M, fmt: str):
    import scipy.sparse as sp

    M = sp.csr_matrix(M) if fmt == "csr" else sp.csc_matrix(M)
    M.sum_duplicates()
    M.data.setflags(write=False)
    return M


def _qp_parts():
    import scipy.sparse as sp

    rng = np.random.default_rng(3)
    A = sp.random(30, 50, density=0.2, random_state=4, data_rvs=lambda k: rng.uniform(0.5, 2.0, k))
    return sp.eye(50, format="csc") * 2.0, rng.standard_normal(50), A, rng.standard_normal(30)


@pytest.mark.parametrize("fmt", ["csc", "csr"])
def test_a_frozen_canonical_matrix_is_adopted_and_the_residuals_do_not_change(fmt):
    from solvers import QP
    from solvers._internal.cache import derived
    from solvers.residuals import compute_residuals

    P, q, A, b = _qp_parts()
    frozen = _frozen(A, fmt)
    qp, ref = QP(P=P, q=q, A=frozen, b=b), QP(P=P, q=q, A=A.toarray(), b=b)
    if fmt == "csc":  # used as given: no copy, and every array of it now read-only
        assert np.shares_memory(qp.A.data, frozen.data) and not frozen.indices.flags.writeable
    else:  # converted once; the frozen CSR itself serves the residual check's A x
        assert not np.shares_memory(qp.A.data, frozen.data)
        assert derived(qp, "A_rows", lambda: None).format == "csr"
    assert (qp.A != ref.A).nnz == 0
    x, y = np.random.default_rng(5).standard_normal((2, 50))
    assert compute_residuals(qp, x, y[:30]) == compute_residuals(ref, x, y[:30])


def test_a_writable_matrix_is_copied_and_stays_writable():
    import scipy.sparse as sp

    from solvers import QP
    from solvers._internal.cache import derived

    P, q, A, b = _qp_parts()
    for M in (sp.csc_matrix(A), sp.csr_matrix(A)):
        qp = QP(P=P, q=q, A=M, b=b)
        assert not np.shares_memory(qp.A.data, M.data) and M.data.flags.writeable and M.indices.flags.writeable
        M.data[:] = 0.0  # the caller's edit does not reach the QP
        assert qp.A.nnz == A.nnz and derived(qp, "A_rows", lambda: qp.A) is qp.A


def test_a_frozen_matrix_with_explicit_zeros_is_not_adopted():
    from solvers import QP

    P, q, A, b = _qp_parts()
    frozen = _frozen(A, "csc")
    data = frozen.data.copy()
    data[0] = 0.0
    data.setflags(write=False)
    frozen.data = data
    qp = QP(P=P, q=q, A=frozen, b=b)
    assert qp.A.nnz == A.nnz - 1 and not np.shares_memory(qp.A.data, frozen.data)
