"""The T1.* sparse path (certified Lanczos/Cholesky enclosures) against the dense path.

On medium scenes both paths run: the sparse one is forced by lowering
``_onn_consensus_common.SPARSE_ABOVE``. Each claim must give the same verdict, and every
certified enclosure must contain the dense number (an independent computation: dense
``eigvalsh``/``eigh`` of the ``m x m`` matrices). Where the enclosures are too wide to settle
the comparison the verdict is INCONCLUSIVE naming them, and a constraint matrix whose kernel is
not proved to be the cut space leaves the reduced quantities uncomputed (INCONCLUSIVE).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

import certificates
from certificates import Rigor, Verdict
from certificates.catalog import _onn_consensus_common as cc
from certificates.catalog.onn_consensus import ConsensusInput, _interval_decide, consensus_analysis
from onnverify.scene import Scene

T1 = ("T1.fixed_point", "T1.averaged", "T1.averaged.corrected", "T1.rate", "T1.rate.corrected", "T1.step_range")


def geometric(edges: int, seed: int = 0) -> Scene:
    """A connected random geometric scene with about ``edges`` edges (``n = edges / 3`` nodes)."""
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    rng = np.random.default_rng((seed, edges))
    n = edges // 3
    pts = rng.random((n, 2))
    radius = math.sqrt(2.0 * edges / (math.pi * n * n))
    pairs = cKDTree(pts).query_pairs(radius, output_type="ndarray")
    g = sp.coo_array((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    keep = labels == np.bincount(labels).argmax()
    inside = keep[pairs[:, 0]] & keep[pairs[:, 1]]
    index = np.cumsum(keep) - 1
    E = index[pairs[inside]].astype(np.int64)
    nk, m = int(keep.sum()), E.shape[0]
    base = Scene(node_ids=tuple(f"n{i}" for i in range(nk)), edges=E)
    return Scene(node_ids=base.node_ids, edges=E, edge_weights=rng.uniform(0.5, 2.0, m),
                 x_hat=rng.standard_normal(m), tau=0.1 * rng.standard_normal(base.C.shape[0]), name=f"geo-{m}")


@pytest.fixture(scope="module")
def scene() -> Scene:
    s = geometric(330)
    assert 300 <= s.n_edges <= 1000
    return s


def both(monkeypatch, fn):
    """``(dense, sparse)`` results of ``fn()``."""
    monkeypatch.setattr(cc, "SPARSE_ABOVE", 10**9)
    dense = fn()
    monkeypatch.setattr(cc, "SPARSE_ABOVE", 10)
    return dense, fn()


def q(cert, name):
    return next(x.value for x in cert.quantities if x.name == name)


@pytest.mark.parametrize("cid", T1)
def test_same_verdict_and_dense_numbers_inside_the_enclosures(monkeypatch, scene, cid):
    inp = certificates.claim(cid).from_user(scene=scene)
    dense, sparse = both(monkeypatch, lambda: certificates.check(cid, inp))
    assert sparse.verdict is dense.verdict, (dense.reason, sparse.reason)
    assert cc.SPARSE_METHOD in sparse.reason or sparse.verdict is Verdict.HOLDS and cid == "T1.fixed_point"
    assert any(cc.SPARSE_METHOD in s.backend for s in sparse.solutions)
    for name in ("norm_L1_dense_check", "lambda_min_energy", "reduced_hessian_min_eig", "reduced_hessian_max_eig"):
        key = {"norm_L1_dense_check": "norm_L1"}.get(name, name)
        lo, hi = q(sparse, f"{key}_certified_lo"), q(sparse, f"{key}_certified_hi")
        assert lo <= q(dense, name) <= hi and hi - lo < 1e-6 * max(1.0, hi)
    if cid.startswith("T1.rate"):
        assert q(sparse, "rho_true_certified_lo") <= dense.measured <= q(sparse, "rho_true_certified_hi")
    if cid.startswith("T1.averaged"):
        # a certified lower bound of alpha_tight, and tight: LOBPCG finds the dense witness's ratio
        assert sparse.measured <= dense.measured + 1e-12
        assert sparse.measured == pytest.approx(dense.measured, abs=1e-6)
    if sparse.verdict in (Verdict.HOLDS, Verdict.REFUTED) and cid not in ("T1.fixed_point", "T1.step_range"):
        assert sparse.rigor is Rigor.VERIFIED_FLOAT


def test_analysis_constants_and_operator_agree(monkeypatch, scene):
    inp = ConsensusInput(scene)
    d, s = both(monkeypatch, lambda: consensus_analysis(inp))
    assert s.sparse and not d.sparse and s.ker_dim == d.Z.shape[1]
    x = np.random.default_rng(1).standard_normal(scene.n_edges)
    assert np.linalg.norm(s.apply_T(x) - d.apply_T(x)) <= 1e-10 * np.linalg.norm(x)
    assert np.linalg.norm(s.x_feasible - d.x_feasible) <= 1e-10
    lo, hi = s.rho_true_interval()
    assert lo <= d.rho_true() <= hi
    for eta in (0.01, 0.5 * d.eta, 1.9 / d.L_total):
        lo, hi = s.rho_true_interval(eta)
        assert lo <= d.rho_true(eta) <= hi
    sq_lo, sq_hi = s.rho_claimed_sq_interval()
    assert sq_lo <= d.rho_claimed_sq() <= sq_hi
    assert abs(s.worst_direction() @ d.worst_direction()) == pytest.approx(1.0, abs=1e-6)
    assert s.alpha_witness["lower"] <= d.alpha_tight[0]


def test_cycle_known_answers_on_the_sparse_path(monkeypatch):
    # The cycle C_n, unit weights: ker C = Im(B1), Z'HZ = I + L1 there, eigenvalues
    # 1 + 2 - 2 cos(2 pi k/n), k = 1..n-1: min 3 - 2 cos(2 pi/n), max 5 (n even); ||L1|| = 4.
    n = 40
    ids = [f"v{i}" for i in range(n)]
    scene = Scene(node_ids=ids, edges=[(ids[i], ids[(i + 1) % n]) for i in range(n)],
                  x_hat=np.linspace(-1, 1, n), tau=[0.5])
    monkeypatch.setattr(cc, "SPARSE_ABOVE", 10)
    an = consensus_analysis(ConsensusInput(scene, eta=0.1))
    assert an.sparse
    checks = {"norm_L1": 4.0, "lambda_min_energy": 1.0, "reduced_hessian_min_eig": 3 - 2 * math.cos(2 * math.pi / n),
              "reduced_hessian_max_eig": 5.0}
    for name, exact in checks.items():
        lo, hi = an.interval(name)
        assert lo <= exact <= hi and hi - lo < 1e-6
    lo, hi = an.rho_true_interval(0.1)
    assert lo <= max(abs(1 - 0.1 * 5.0), abs(1 - 0.1 * checks["reduced_hessian_min_eig"])) <= hi


def test_wide_enclosures_straddling_the_bound_are_inconclusive(monkeypatch, scene):
    # A Lanczos tolerance of 20% makes the certified enclosures wider than T1.rate's margin
    # (rho_claimed - rho_true ~ 0.04): the verdict must be INCONCLUSIVE naming the intervals.
    inp = certificates.claim("T1.rate").from_user(scene=scene)
    monkeypatch.setattr(cc, "SPARSE_ABOVE", 10)
    monkeypatch.setattr(cc, "SPARSE_RTOL", 0.2)
    cert = certificates.check("T1.rate", inp)
    assert cert.verdict is Verdict.INCONCLUSIVE
    assert "do not settle" in cert.reason and "rho_true in [" in cert.reason
    lo, hi = q(cert, "rho_true_certified_lo"), q(cert, "rho_true_certified_hi")
    monkeypatch.setattr(cc, "SPARSE_ABOVE", 10**9)
    assert lo <= consensus_analysis(inp).rho_true() <= hi  # wide, but still an enclosure


def test_interval_decision_rules():
    kw = dict(band=1e-5, rigor=Rigor.VERIFIED_FLOAT, assumptions=[], solutions=[], what="x")
    assert _interval_decide(measured=(0.5, 0.6), bound=(0.7, 0.8), **kw).verdict is Verdict.HOLDS
    assert _interval_decide(measured=(0.9, 1.0), bound=(0.7, 0.8), **kw).verdict is Verdict.REFUTED
    straddle = _interval_decide(measured=(0.5, 0.75), bound=(0.7, 0.8), **kw)
    assert straddle.verdict is Verdict.INCONCLUSIVE and "[0.5, 0.75]" in straddle.reason
    assert _interval_decide(measured=(0.5, math.inf), bound=(0.7, 0.8), **kw).verdict is Verdict.INCONCLUSIVE
    assert _interval_decide(measured=(0.5, 0.6), bound=(0.6 + 5e-6, 0.8), **kw).verdict is Verdict.INCONCLUSIVE


def test_a_constraint_matrix_not_proved_to_be_a_cycle_basis_is_inconclusive(monkeypatch, scene):
    # 2 C has the same kernel, but no +-1 chord column per row: full row rank is not certified
    # by the structural test, so the reduced Hessian is not computed (never guessed).
    odd = Scene(node_ids=scene.node_ids, edges=scene.edges, edge_weights=scene.edge_weights, x_hat=scene.x_hat,
                C=2 * scene.C.toarray(), tau=2 * np.asarray(scene.tau))
    monkeypatch.setattr(cc, "SPARSE_ABOVE", 10)
    an = consensus_analysis(ConsensusInput(odd))
    assert an.sparse_reason and "chord" in an.sparse_reason
    cert = certificates.check("T1.rate", certificates.claim("T1.rate").from_user(scene=odd))
    assert cert.verdict in (Verdict.INCONCLUSIVE, Verdict.ASSUMPTIONS_UNMET)
    assert cert.verdict is not Verdict.ASSUMPTIONS_UNMET or "constraint_set_nonempty" in cert.reason
