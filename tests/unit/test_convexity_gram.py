"""The Gram route of the convexity decision (``QP(..., psd_factors=(Q, K))``): ``P = Q + K K'``
certified PSD from ``lambda_min(Q)`` and the recomputed difference, without factoring ``P``.

Checked against a second computation (numpy's ``eigvalsh`` of the dense ``P``): the certified
lower bound is never above the true smallest eigenvalue; a claimed decomposition that is wrong, or
whose ``Q`` is not PSD, decides nothing, and the general routes then decide ``P`` itself (an
indefinite ``P`` is still refused with its witness)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given
from hypothesis import strategies as st

from solvers import QP
from solvers._internal.convexity import gram_convexity
from solvers.errors import NonFiniteError, NotConvexError, ProblemError, ShapeError


def _parts(seed: int, n: int, r: int, density: float, q_kind: str):
    rng = np.random.default_rng(seed)
    K = sp.random(n, r, density=density, random_state=rng, data_rvs=lambda s: rng.uniform(-3, 3, s), format="csr")
    if q_kind == "diagonal":
        Q = sp.diags_array(rng.uniform(0.0, 2.0, n)).tocsc()
    elif q_kind == "zero":
        Q = sp.csc_array((n, n))
    else:  # a general PSD Q: M M' + a diagonal
        M = rng.uniform(-1, 1, (n, 2))
        Q = sp.csc_array(M @ M.T + np.diag(rng.uniform(0, 1, n)))
    P = sp.csc_matrix(Q + K @ K.T)
    return P, Q, K


@given(st.integers(0, 2**31 - 1), st.integers(1, 30), st.integers(1, 12),
       st.sampled_from([0.1, 0.3, 1.0]), st.sampled_from(["diagonal", "zero", "general"]))
def test_the_certified_bound_is_below_the_smallest_eigenvalue(seed, n, r, density, q_kind):
    P, Q, K = _parts(seed, n, r, density, q_kind)
    qp = QP(P, np.zeros(n), psd_factors=(Q, K))
    lam = float(np.linalg.eigvalsh(P.toarray())[0])
    c = qp.convexity
    assert c.certified
    assert c.lambda_min_lower <= lam + 1e-12 * max(1.0, abs(lam))
    direct = gram_convexity(P, Q, K)
    assert direct is not None and direct.method == "gram"
    assert direct.lambda_min_lower >= -direct.tolerance
    if q_kind != "general":  # a diagonal Q's certificate is its least entry: the bound loses only rounding
        lam_q = float(Q.diagonal().min())
        assert direct.lambda_min_lower >= lam_q - 1e-9 * (1.0 + abs(P).max())


def test_a_wrong_decomposition_decides_nothing_and_an_indefinite_p_is_still_refused():
    P, Q, K = _parts(1, 12, 4, 0.5, "diagonal")
    bad = sp.csc_matrix(P - 3.0 * sp.eye(12))  # lambda_min(P) - 3 < 0, but (Q, K) are P's parts
    assert gram_convexity(bad, Q, K) is None
    with pytest.raises(NotConvexError) as info:
        QP(bad, np.zeros(12), psd_factors=(Q, K))
    assert float(info.value.direction @ bad @ info.value.direction) < 0
    # a K that is not P's: falls back to the general check, which accepts this PSD P
    other = sp.random(12, 4, density=0.5, random_state=7, format="csr")
    assert gram_convexity(P, Q, other) is None or gram_convexity(P, Q, other).lambda_min_lower <= np.linalg.eigvalsh(P.toarray())[0]
    qp = QP(P, np.zeros(12), psd_factors=(Q, other))
    assert qp.convexity.certified and qp.convexity.lambda_min_lower <= np.linalg.eigvalsh(P.toarray())[0] + 1e-12


def test_a_q_that_is_not_psd_decides_nothing():
    rng = np.random.default_rng(3)
    K = sp.csr_matrix(rng.uniform(-1, 1, (6, 6)))
    Q = sp.diags_array([-0.5, 1, 1, 1, 1, 1]).tocsc()
    P = sp.csc_matrix(Q + K @ K.T)
    assert gram_convexity(P, Q, K) is None
    lam = float(np.linalg.eigvalsh(P.toarray())[0])
    try:  # the general routes decide P itself, whatever Q is
        qp = QP(P, np.zeros(6), psd_factors=(Q, K))
    except NotConvexError:
        assert lam < 0
    else:
        assert qp.convexity.method != "gram" and lam >= -1e-9 * abs(P).max()


@pytest.mark.parametrize("factors, error, match", [
    (5, ShapeError, "pair"), ((1,), ShapeError, "pair"), ("QK", ShapeError, "pair"),
    (([["a", "b"]], np.ones((3, 1))), ProblemError, "real numbers"),
    ((np.eye(4), np.ones((3, 1))), ShapeError, "Q is 4 x 4"),
    ((np.eye(3), np.ones((4, 1))), ShapeError, "K has 4 rows"),
    ((np.eye(3), np.full((3, 1), np.nan)), NonFiniteError, "K"),
])
def test_malformed_psd_factors_are_named(factors, error, match):
    P = sp.eye(3, format="csc")
    with pytest.raises(error, match=f"^psd_factors.*{match}") as info:
        QP(P, np.zeros(3), psd_factors=factors)
    assert info.value.field == "psd_factors"


def test_wrong_shapes_or_non_finite_parts_decide_nothing_in_the_certificate():
    P, Q, K = _parts(2, 5, 3, 1.0, "diagonal")
    assert gram_convexity(P, Q[:4, :4], K) is None
    assert gram_convexity(P, Q, K[:4]) is None
    Kn = K.toarray()
    Kn[0, 0] = np.nan
    assert gram_convexity(P, Q, Kn) is None


def test_the_consensus_hessian_is_certified_by_its_gram_parts():
    import onnverify as ov
    from onnverify.benchsets import generate_scene

    scene = generate_scene("geometric", 3000, seed=0)
    program = ov.build_consensus(scene)
    c = program.qp.convexity
    assert c.method == "gram" and c.certified
    w = np.asarray(scene.edge_weights, dtype=float)
    # lambda_min(W + B1 B1') >= min w; the certificate is that, less rounding
    assert min(w) - 1e-9 <= c.lambda_min_lower <= min(w)
    r = ov.solve(program, backend="structured")
    assert r.accurate
