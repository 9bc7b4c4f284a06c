"""The sparse routes of T5.* (onn_penalty) and T2.unique / T2.sensitivity(.corrected) /
T2.gauge_invariance (onn_connection) against their dense routes (issue 17).

On medium scenes (300-1000 edges) the module thresholds ``SPARSE_ABOVE`` are monkeypatched to 0,
so the same input runs both ways: same verdict, same numbers within the stated tolerance
(``kappa_F`` only as an enclosure). The building blocks are checked against closed forms and
exact ranks: :func:`structural_rank` (private columns + exact core), :func:`sparse_penalty_solve`
(the dense dual root), :func:`exact_kkt_nullity` (the exact rank of the rational K)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import certificates
from certificates import Verdict
from certificates.catalog import onn_connection as oc
from certificates.catalog import onn_penalty as op
from certificates.catalog.onn_connection import ConnectionInput
from certificates.catalog.onn_penalty import PenaltyInput, dense_penalty_solve, sparse_penalty_solve, structural_rank
from certificates.exact import rank
from onnverify.scene import Scene


def _graph(n: int, m: int, seed: int) -> list[tuple[int, int]]:
    """A connected graph: a random spanning path plus random chords, ``m`` edges."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    edges = {(int(min(a, b)), int(max(a, b))) for a, b in zip(order[:-1], order[1:])}
    while len(edges) < m:
        a, b = rng.choice(n, 2, replace=False)
        edges.add((int(min(a, b)), int(max(a, b))))
    return sorted(edges)


def _penalty_scene(n: int = 120, m: int = 300, seed: int = 1, duplicate: float | None = None) -> Scene:
    """A medium task scene (weights in [0.5, 2], random x_hat and tau); ``duplicate``: the first
    cycle constrained a second time, to ``tau_0 + duplicate`` (inconsistent unless 0)."""
    rng = np.random.default_rng(seed)
    edges = _graph(n, m, seed)
    ids = tuple(f"v{i}" for i in range(n))
    base = Scene(node_ids=ids, edges=edges)
    q = base.C.shape[0]
    scene = Scene(node_ids=ids, edges=edges, edge_weights=rng.uniform(0.5, 2.0, m), x_hat=rng.standard_normal(m),
                  tau=0.1 * rng.standard_normal(q), name="medium penalty scene")
    if duplicate is None:
        return scene
    C = sp.csr_array(scene.C)
    tau = np.asarray(scene.tau, dtype=float)
    return scene.replace_constraints(sp.csr_array(sp.vstack([C, C[[0]]])), np.concatenate([tau, tau[:1] + duplicate]))


def _connection_scene(n: int = 110, m: int = 300, seed: int = 2, d: int = 3, anchors=None, scale: float = 1.0) -> Scene:
    """A medium connection scene (identity transforms, offsets, weights ``scale`` x [0.5, 2])."""
    rng = np.random.default_rng(seed)
    edges = _graph(n, m, seed)
    return Scene(node_ids=tuple(f"v{i}" for i in range(n)), edges=edges, states=rng.standard_normal((n, d)),
                 edge_weights=scale * rng.uniform(0.5, 2.0, m), offsets=0.1 * rng.standard_normal((m, d)),
                 anchors=anchors, name="medium connection scene")


def _both(monkeypatch: pytest.MonkeyPatch, module, claim_id: str, inp):
    """The claim's certificate by the dense route, then by the sparse route (threshold 0)."""
    claim = certificates.claim(claim_id)
    dense = claim.evaluate(inp, backend="direct", tolerance="default")
    with monkeypatch.context() as mp:
        mp.setattr(module, "SPARSE_ABOVE", 0)
        sparse = claim.evaluate(inp, backend="direct", tolerance="default")
    return dense, sparse


def _q(evidence) -> dict:
    return {q.name: q.value for q in evidence.quantities}


# ---------------------------------------------------------------------------- building blocks


@settings(max_examples=40)
@given(st.integers(1, 6), st.integers(2, 9), st.integers(0, 2**31 - 1))
def test_structural_rank_is_the_exact_rank(q: int, m: int, seed: int) -> None:
    """rank by private columns + the exact core equals the exact rational rank, and the
    consistency of C x = tau equals rank([C | tau]) == rank(C)."""
    rng = np.random.default_rng(seed)
    C = rng.choice([0.0, 0.0, 1.0, -1.0, 0.5], size=(q, m))
    if q > 1 and rng.random() < 0.5:
        C[-1] = C[0] * rng.choice([1.0, -2.0])  # a dependent row
    tau = rng.choice([0.0, 1.0, -0.5], size=q)
    info = structural_rank(sp.csr_array(C), tau)
    assert info["clear"]
    assert info["rank"] == rank(C)
    assert info["consistent"] == (rank(np.column_stack([C, tau])) == rank(C))


def test_structural_rank_of_fundamental_cycles_needs_no_core() -> None:
    scene = _penalty_scene()
    info = structural_rank(scene.C, scene.tau)
    assert info["rank"] == scene.C.shape[0] and info["core_rows"].size == 0 and info["consistent"]
    dup = _penalty_scene(duplicate=0.3)
    info = structural_rank(dup.C, dup.tau)
    assert info["rank"] == dup.C.shape[0] - 1 and info["consistent"] is False
    assert set(info["core_rows"]) == {0, dup.C.shape[0] - 1}


def test_structural_rank_over_the_core_budget_is_undecided(monkeypatch: pytest.MonkeyPatch) -> None:
    dup = _penalty_scene(duplicate=0.3)
    monkeypatch.setattr(op, "CORE_EXACT_MAX", 1)
    info = structural_rank(dup.C, dup.tau)
    assert info["rank"] is None and not info["clear"] and "over the exact budget" in info["method"]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("factor", [0.3, 0.99, 1.5])
def test_sparse_penalty_solve_matches_the_dense_dual_root(seed: int, factor: float) -> None:
    """Below, at and above rho* = ||lambda(0)||: the same (x, lambda, nu) as the dense route."""
    rng = np.random.default_rng(seed)
    n, q = 12, 5
    w = rng.uniform(0.5, 2.0, n)
    C = rng.standard_normal((q, n)) * (rng.random((q, n)) < 0.5)
    C[np.arange(q), np.arange(q)] = 1.0  # full row rank
    c, tau = rng.standard_normal(n), rng.standard_normal(q)
    _, y0, _ = dense_penalty_solve(np.diag(w), c, C, tau, 1e300)
    rho = factor * float(np.linalg.norm(y0))
    xd, yd, nud = dense_penalty_solve(np.diag(w), c, C, tau, rho)
    xs, ys, nus, _ = sparse_penalty_solve(w, c, sp.csr_array(C), tau, rho)
    np.testing.assert_allclose(xs, xd, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(ys, yd, rtol=1e-9, atol=1e-10)
    assert abs(nus - nud) <= 1e-9 * max(1.0, nud)
    assert (nus > 0) == (factor < 1)


@settings(max_examples=15)
@given(oc.connection_inputs())
def test_exact_kkt_nullity_is_the_exact_nullity_of_K(inp: ConnectionInput) -> None:
    scene = inp.scene
    nb = oc.exact_kkt_nullity(scene)
    K = oc._exact_K(scene)
    assert nb["exact"]
    assert nb["lower"] == K.shape[0] - rank(K)


# ---------------------------------------------------------------------------- T5, both routes


def test_t5_exact_penalty_sparse_matches_dense(monkeypatch: pytest.MonkeyPatch) -> None:
    dense, sparse = _both(monkeypatch, op, "T5.exact_penalty", PenaltyInput(_penalty_scene()))
    assert dense.decision.verdict is sparse.decision.verdict is Verdict.HOLDS
    qd, qs = _q(dense), _q(sparse)
    for name in ("rho_star_tight", "rho_star_layer", "rho_checked", "rho_below", "violation_below"):
        assert qs[name] == pytest.approx(qd[name], rel=1e-8), name
    assert qs["violation_below"] > 0 and qs["distance_to_constrained"] <= 1e-10
    assert "structural" in next(a.witness for a in sparse.assumptions if a.name == "rank_C_equals_q")
    assert any("sparse dual root" in r.backend for r in sparse.solutions)


def test_t5_infeasible_sparse_matches_dense(monkeypatch: pytest.MonkeyPatch) -> None:
    for inp in (PenaltyInput(_penalty_scene()), PenaltyInput(_penalty_scene(duplicate=0.4))):
        dense, sparse = _both(monkeypatch, op, "T5.infeasible", inp)
        assert dense.decision.verdict is sparse.decision.verdict is Verdict.ASSUMPTIONS_UNMET
        assert [a.holds for a in dense.assumptions] == [a.holds for a in sparse.assumptions]
        qd, qs = _q(dense), _q(sparse)
        assert qs["least_violation"] == pytest.approx(qd["least_violation"], rel=1e-8, abs=1e-10)
        if "grad_L_at_x_LV" in qd:
            assert qs["grad_L_at_x_LV"] == pytest.approx(qd["grad_L_at_x_LV"], rel=1e-8)


def test_t5_least_violation_sparse_matches_dense(monkeypatch: pytest.MonkeyPatch) -> None:
    inp = PenaltyInput(_penalty_scene(n=40, m=90, seed=3, duplicate=0.5))
    dense, sparse = _both(monkeypatch, op, "T5.infeasible.least_violation", inp)
    assert dense.decision.verdict is sparse.decision.verdict is Verdict.REFUTED
    qd, qs = _q(dense), _q(sparse)
    for name in ("least_violation", "grad_L_at_x_LV", "distance_at_largest_rho", "distance_at_smallest_rho"):
        assert qs[name] == pytest.approx(qd[name], rel=1e-6), name
    assert qs["fitted_slope_log_distance_vs_log_rho"] == pytest.approx(qd["fitted_slope_log_distance_vs_log_rho"],
                                                                       abs=1e-6)
    assert all(r.accurate for r in sparse.solutions)


def test_t5_rank_core_over_budget_is_inconclusive_naming_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(op, "SPARSE_ABOVE", 0)
    monkeypatch.setattr(op, "CORE_EXACT_MAX", 1)
    ev = certificates.claim("T5.exact_penalty").evaluate(PenaltyInput(_penalty_scene(duplicate=0.0)),
                                                         backend="direct", tolerance="default")
    assert ev.decision.verdict is Verdict.INCONCLUSIVE
    rank_a = next(a for a in ev.assumptions if a.name == "rank_C_equals_q")
    assert rank_a.holds is None and "over the exact budget" in rank_a.witness


# ---------------------------------------------------------------------------- T2, both routes


def test_t2_unique_sparse_matches_dense(monkeypatch: pytest.MonkeyPatch) -> None:
    dense, sparse = _both(monkeypatch, oc, "T2.unique", ConnectionInput(_connection_scene()))
    assert dense.decision.verdict is sparse.decision.verdict is Verdict.HOLDS
    assert _q(sparse)["kkt_nullity"] == _q(dense)["kkt_nullity_svd"] == 0.0
    assert sparse.decision.rigor.value == "exact"


def test_t2_unique_sparse_refutes_a_gauge_left_free(monkeypatch: pytest.MonkeyPatch) -> None:
    """Trivial holonomy and the full-row-rank anchor f_0 - f_1 = 0: nullity(K) = d, exactly."""
    n, d = 110, 2
    A = np.zeros((d, n * d))
    A[:, :d], A[:, d:2 * d] = np.eye(d), -np.eye(d)
    scene = _connection_scene(n=n, d=d, anchors=(sp.csr_array(A), np.zeros(d)))
    dense, sparse = _both(monkeypatch, oc, "T2.unique", ConnectionInput(scene))
    assert dense.decision.verdict is sparse.decision.verdict is Verdict.REFUTED
    assert sparse.measured == dense.measured == float(d)


@pytest.mark.parametrize("claim_id", ["T2.sensitivity", "T2.sensitivity.corrected"])
def test_t2_sensitivity_sparse_matches_dense(monkeypatch: pytest.MonkeyPatch, claim_id: str) -> None:
    dense, sparse = _both(monkeypatch, oc, claim_id, ConnectionInput(_connection_scene()))
    assert dense.decision.verdict is sparse.decision.verdict
    qd, qs = _q(dense), _q(sparse)
    for name in ("kappa_2(K)", "kappa_2(A_anchor)", "sigma_max_K", "sigma_min_K", "worst_gain", "measured_gain",
                 "relative_change", "relative_bound"):
        assert qs[name] == pytest.approx(qd[name], rel=1e-6), name
    # Higham's estimator is a lower bound of ||K^-1||_1, exact here
    assert qs["kappa_1(K)"] == pytest.approx(qd["kappa_1(K)"], rel=1e-6)
    assert qs["kappa_F(K)"] <= qd["kappa_F(K)"] * (1 + 1e-9) <= qs["kappa_F(K)_upper"] * (1 + 2e-9)
    assert qs["kappa_2(K)_lower"] <= qd["kappa_2(K)"] * (1 + 1e-9)


def test_t2_sensitivity_straddling_enclosure_is_inconclusive(monkeypatch: pytest.MonkeyPatch) -> None:
    """With one eigenvalue the kappa_F enclosure is wide (a factor sqrt(n d + r)); weights scaled
    so that the ratio (which scales like 1/s, kappa not at all) falls inside it: INCONCLUSIVE,
    naming the interval."""
    monkeypatch.setattr(oc, "SPARSE_ABOVE", 0)
    monkeypatch.setattr(oc, "SPARSE_SMALL_EIGS", 1)
    claim = certificates.claim("T2.sensitivity")
    A = np.zeros((3, 330))
    A[:, :3] = np.eye(3)

    def run(s: float):
        scene = _connection_scene(anchors=(sp.csr_array(s * A), np.zeros(3)), scale=s)
        return _q(claim.evaluate(ConnectionInput(scene), backend="direct", tolerance="default")), scene

    q1, _ = run(1.0)
    s = q1["measured_gain"] / np.sqrt(q1["kappa_F(K)"] * q1["kappa_F(K)_upper"])
    ev = claim.evaluate(ConnectionInput(run(s)[1]), backend="direct", tolerance="default")
    qs = _q(ev)
    assert qs["kappa_F(K)"] < qs["measured_gain"] < qs["kappa_F(K)_upper"]
    assert ev.decision.verdict is Verdict.INCONCLUSIVE
    assert "undecided for kappa_F(K) in [" in ev.decision.reason


def test_t2_gauge_invariance_runs_above_the_dense_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    """No dense matrix: the size limit no longer refuses it; the exact (FLINT) recheck confirms."""
    monkeypatch.setattr(oc.common, "DENSE_MAX", 10)
    claim = certificates.claim("T2.gauge_invariance")
    scene = _connection_scene(n=40, m=90)
    ev = claim.evaluate(ConnectionInput(scene), backend="direct", tolerance="default")
    assert ev.decision.verdict is Verdict.REFUTED and ev.decision.rigor.value == "exact"


# ---------------------------------------------------------------------------- cost models


def test_cost_models_switch_at_the_claims_thresholds_and_stay_linear_above() -> None:
    from certificates._internal import costs

    assert costs._T2_T5_DENSE_MAX == op.SPARSE_ABOVE == oc.SPARSE_ABOVE
    big = costs.InputSize(nodes=3249, edges=10025, cycles=6777, state_dim=3, nnz_c=53879)
    for cid in ("T5.exact_penalty", "T5.infeasible", "T5.infeasible.least_violation", "T2.gauge_invariance",
                "T2.kernel_dim", "T2.sensitivity", "T2.sensitivity.corrected", "T2.unique"):
        est = costs.estimate(cid, big)
        assert 92 * 2**20 < est.memory_bytes < 2**30, cid  # above the measured 92 MB, far below 1 GiB
        assert "sparse route" in est.dominant, cid


def _can_fork() -> bool:
    import os

    return hasattr(os, "fork") and os.path.exists("/proc/self/status")


@pytest.mark.skipif(not _can_fork(), reason="peak private memory is measured where os.fork and /proc exist")
def test_measured_peak_memory_of_the_sparse_routes_is_below_the_estimate() -> None:
    from certificates.certification import certify

    scene = _connection_scene(n=150, m=450, seed=4)
    rng = np.random.default_rng(4)
    scene = scene.with_(x_hat=rng.standard_normal(scene.n_edges), tau=0.1 * rng.standard_normal(scene.n_constraints))
    cset = certify(scene, claims=["T2.sensitivity", "T2.unique", "T5.exact_penalty"], max_workers=1, progress=False,
                   max_memory_gb=4.0, time_limit_s=300.0)
    marker = {"T2.sensitivity": "kappa_F(K)_upper", "T2.unique": "kkt_nullity_lower", "T5.exact_penalty": "rho_below"}
    assert sorted(cset.claim_ids) == sorted(marker)
    for cert in cset:
        assert marker[cert.claim] in {q.name for q in cert.quantities}, cert.claim  # the sparse route ran
        if cert.claim == "T5.exact_penalty":
            assert any("sparse dual root" in s.backend for s in cert.solutions)
        peak = (cert.cost or {}).get("peak_private_mb")
        if peak is not None:
            assert peak <= cert.cost["estimate"]["memory_mb"], (cert.claim, peak, cert.cost["estimate"])
