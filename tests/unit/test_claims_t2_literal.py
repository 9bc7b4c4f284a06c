"""Theorem 2 claims against the paper's literal assumptions, each decisive quantity recomputed
here by a second, independent method (numpy/scipy singular values and norms on matrices built
in this file from the scene's data, against the certificates' exact FLINT ranks and solves)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
from hypothesis import given, settings

import certificates
from certificates import Verdict
from certificates.catalog.onn_connection import ConnectionInput, connection_inputs
from onnverify.programs.connection import apply_gauge, build_connection
from _claims_search import first_refuted

T2_IDS = ["T2.kernel_dim", "T2.unique", "T2.sensitivity", "T2.sensitivity.corrected", "T2.gauge_invariance"]


def dense_D(scene) -> np.ndarray:
    """Block row e = (i, j): T_ij at node j, -I at node i (the residual T_ij f_j - f_i)."""
    n, d = scene.n_nodes, scene.state_dim
    T = np.asarray(scene.transforms_or_identity, dtype=float)
    edges = np.asarray(scene.edges).reshape(-1, 2)
    D = np.zeros((len(edges) * d, n * d))
    for e, (i, j) in enumerate(edges):
        D[e * d:(e + 1) * d, j * d:(j + 1) * d] += T[e]
        D[e * d:(e + 1) * d, i * d:(i + 1) * d] -= np.eye(d)
    return D


def dense_K(scene) -> np.ndarray:
    d = scene.state_dim
    D = dense_D(scene)
    L = D.T @ (np.repeat(np.asarray(scene.edge_weights, dtype=float), d)[:, None] * D)
    A = scene.anchors[0].toarray()
    r = A.shape[0]
    return np.block([[L, A.T], [A, np.zeros((r, r))]])


def svd_rank(M: np.ndarray) -> int:
    s = scipy.linalg.svdvals(M)
    return int(np.sum(s > 1e-9 * max(1.0, s[0]))) if s.size else 0


@pytest.mark.parametrize("claim_id", T2_IDS)
def test_every_literal_assumption_is_checked_with_its_source_on_the_canonical_input(claim_id):
    claim = certificates.claim(claim_id)
    cert = certificates.check(claim_id, claim.canonical_input())
    by_name = {a.name: a for a in cert.assumptions}
    assert claim.literal_assumptions and claim.for_all and claim.search_space
    for lit in claim.literal_assumptions:
        assert by_name[lit.name].source == lit.source and by_name[lit.name].holds is True


def test_unique_canonical_is_a_literal_counterexample_where_the_anchors_decide():
    claim = certificates.claim("T2.unique")
    inp = claim.canonical_input()
    scene = inp.scene
    cert = certificates.check("T2.unique", inp)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is certificates.Rigor.EXACT
    # Independently: A has full row rank r = d, ker L_conn (SVD of D) has dimension d, and K is singular
    # with nullity d, because A = [I, -I, 0] vanishes on the constants.
    A = scene.anchors[0].toarray()
    assert svd_rank(A) == A.shape[0] == scene.state_dim
    N = scene.n_nodes * scene.state_dim
    assert N - svd_rank(dense_D(scene)) == scene.state_dim
    K = dense_K(scene)
    assert K.shape[0] - svd_rank(K) == cert.measured == 2
    # The anchors matter: pin node s1 instead (the default anchor) and the same graph is uniquely solvable.
    pinned_scene = scene.with_(anchors=None, anchors_kind=None)
    pinned = certificates.check("T2.unique", ConnectionInput(pinned_scene))
    assert pinned.verdict is Verdict.HOLDS and pinned.measured == 0
    assert abs(np.linalg.det(dense_K(pinned_scene))) > 1e-6


@settings(max_examples=25, deadline=None)
@given(connection_inputs())
def test_exact_kernel_dim_and_kkt_nullity_agree_with_singular_values(inp):
    scene = inp.scene
    N = scene.n_nodes * scene.state_dim
    kd = certificates.check("T2.kernel_dim", inp)
    assert kd.quantity("kernel_dim_exact").value == N - svd_rank(dense_D(scene))
    un = certificates.check("T2.unique", inp)
    K = dense_K(scene)
    assert un.measured == K.shape[0] - svd_rank(K)
    # the verdict follows from the SVD count: nullity 0 iff HOLDS
    assert (un.verdict is Verdict.HOLDS) == (K.shape[0] - svd_rank(K) == 0)


def test_sensitivity_canonical_exceeds_every_reading_of_kappa_computed_independently():
    inp = certificates.claim("T2.sensitivity").canonical_input()
    cert = certificates.check("T2.sensitivity", inp)
    K = dense_K(inp.scene)
    A = inp.scene.anchors[0].toarray()
    readings = {"kappa_2(K)": np.linalg.cond(K, 2), "kappa_1(K)": np.linalg.cond(K, 1),
                "kappa_inf(K)": np.linalg.cond(K, np.inf), "kappa_F(K)": np.linalg.cond(K, "fro"),
                "kappa_2(A_anchor)": np.linalg.cond(A, 2)}
    for name, value in readings.items():
        assert cert.quantity(name).value == pytest.approx(value, rel=1e-9)
    # the worst gain ||(K^-1)_ff||_2 by scipy's LU solve and singular values
    N = inp.scene.n_nodes * inp.scene.state_dim
    block = scipy.linalg.solve(K, np.eye(K.shape[0]))[:N, :N]
    gain = scipy.linalg.svdvals(block)[0]
    assert cert.measured == pytest.approx(gain, rel=1e-6)
    assert gain > max(readings.values())
    assert cert.verdict is Verdict.REFUTED and cert.rigor is certificates.Rigor.EXACT
    (kappa,) = cert.constants
    assert kappa.source == "quantified" and kappa.threshold == pytest.approx(gain, rel=1e-6)


def test_sensitivity_verdict_is_a_function_of_the_kappa_reading():
    # d = 1 path a-b-c, identity transforms, anchor pins a: a one-row A has kappa_2(A) = 1 exactly,
    # and the gain is exactly 1 when weights are 1 (|| (K^-1)_ff || computed here).
    from onnverify.scene import Scene

    scene = Scene(node_ids=("a", "b", "c"), edges=[("a", "b"), ("b", "c")], offsets=[[1.0], [0.0]],
                  edge_weights=[2.0, 2.0], anchors=(sp.csr_array(np.array([[1.0, 0.0, 0.0]])), [0.0]))
    K = dense_K(scene)
    gain = scipy.linalg.svdvals(np.linalg.inv(K)[:3, :3])[0]
    cert = certificates.check("T2.sensitivity", ConnectionInput(scene))
    assert 1.0 < gain < np.linalg.cond(K, 2)  # above the anchor reading, below the 2-norm one
    assert cert.verdict is Verdict.INCONCLUSIVE and "kappa_2(A_anchor)" in cert.reason


def test_sensitivity_corrected_holds_on_the_same_input_with_its_own_constant():
    inp = certificates.claim("T2.sensitivity").canonical_input()
    cert = certificates.check("T2.sensitivity.corrected", inp)
    claim = certificates.claim("T2.sensitivity.corrected")
    assert claim.reading_of == "T2.sensitivity" and claim.relaxation
    assert cert.verdict is Verdict.HOLDS and cert.constants[0].source == "tightest"
    # the relative bound with kappa_2(K) from numpy: ||dz||/||z|| <= kappa ||db||/||(b, a)||
    assert cert.bound == pytest.approx(np.linalg.cond(dense_K(inp.scene), 2) * cert.quantity("norm_db").value
                                       / np.linalg.norm(np.concatenate([build_connection(inp.scene).b,
                                                                        inp.scene.anchors[1]])), rel=1e-9)


def test_gauge_energies_agree_with_the_quadratic_form_of_the_connection_laplacian():
    inp = certificates.claim("T2.gauge_invariance").canonical_input()
    cert = certificates.check("T2.gauge_invariance", inp)
    # Phi(f) = 1/2 f' L_conn f with zero offsets; the gauged energy from the gauged scene's own L_conn.
    plain = inp.scene.with_(offsets=None)
    f = inp.f.ravel()
    L = build_connection(plain, check_anchors=False).L_conn.toarray()
    assert cert.quantity("Phi_f").value == pytest.approx(0.5 * f @ L @ f, rel=1e-10)
    scene_g, f_g = apply_gauge(plain, inp.gauge, inp.f)
    Lg = build_connection(scene_g, check_anchors=False).L_conn.toarray()
    fg = np.asarray(f_g).ravel()
    assert cert.quantity("Phi_g_gf").value == pytest.approx(0.5 * fg @ Lg @ fg, rel=1e-10)
    assert cert.verdict is Verdict.REFUTED


def test_gauge_invariance_needs_no_connected_graph():
    from onnverify.scene import Scene

    scene = Scene(node_ids=("a", "b", "c", "d"), edges=[("a", "b"), ("c", "d")], states=[[0.0, 0.0]] * 4)
    Q = np.array([[0.0, -1.0], [1.0, 0.0]])
    cert = certificates.check("T2.gauge_invariance", ConnectionInput(scene, gauge=np.array([Q] * 4),
                                                                        f=np.arange(8.0).reshape(4, 2)))
    assert cert.verdict is Verdict.HOLDS


@pytest.mark.parametrize("claim_id", ["T2.unique", "T2.sensitivity"])
def test_the_strategy_draws_a_literal_counterexample_within_20_examples(claim_id):
    cert = first_refuted(claim_id, 20)
    assert cert is not None
    assert all(a.holds for a in cert.assumptions if a.name in {x.name for x in certificates.claim(claim_id).literal_assumptions})


def test_sensitivity_canonical_is_refuted_because_of_its_scale():
    # K(s) = s K(1): the same triangle at s = 1 has the gain ||(K^-1)_ff|| below every reading of kappa.
    from certificates.catalog.onn_connection import canonical_sensitivity_scene

    unscaled = canonical_sensitivity_scene(1.0)
    K = dense_K(unscaled)
    N = unscaled.n_nodes * unscaled.state_dim
    gain = scipy.linalg.svdvals(np.linalg.inv(K)[:N, :N])[0]
    assert gain < min(np.linalg.cond(K, p) for p in (1, 2, np.inf, "fro"))
    cert = certificates.check("T2.sensitivity", ConnectionInput(unscaled))
    assert cert.verdict is not Verdict.REFUTED
    scaled = certificates.check("T2.sensitivity", certificates.claim("T2.sensitivity").canonical_input())
    assert scaled.measured == pytest.approx(cert.measured / 0.02, rel=1e-6)


def test_sensitivity_on_a_singular_kkt_matrix_is_undefined_not_unmet():
    # T2.unique's literal counterexample meets every literal assumption; there f* is not unique and the
    # bound is undefined: INCONCLUSIVE naming T2.unique, never ASSUMPTIONS_UNMET.
    inp = certificates.claim("T2.unique").canonical_input()
    assert np.linalg.matrix_rank(dense_K(inp.scene)) < dense_K(inp.scene).shape[0]
    cert = certificates.check("T2.sensitivity", inp)
    assert cert.verdict is Verdict.INCONCLUSIVE and "T2.unique" in cert.reason
