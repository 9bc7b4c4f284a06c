"""The cost models of the scene claims (certificates._internal.costs.MEASURED) never under-estimate:
each claim, certified alone in its own process on small geometric scenes, peaks below its estimate.
And the routes those claims take at scale (above their dense limits) agree with the dense ones:
NS.surgery's sparse lambda_2 recheck, T7.context's sparse context distance and composite minimum,
PH.multiscale.heat's exact order-preservation test, T3.tracking / T7.adaptation's named refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from certificates import Verdict
from certificates._internal import costs
from certificates._internal.tasks import _can_fork
from certificates.catalog import _onn_common as onn
from certificates.catalog import _topology_graph as tg
from certificates.catalog import context as cx
from certificates.catalog import topology as topo
from certificates.certification import certify
from certificates.registry import claim
from onnverify import Scene
from onnverify.errors import OverBudgetError

needs_fork = pytest.mark.skipif(not _can_fork(), reason="peak private memory is measured where os.fork and /proc exist")

#: The claims whose models this file checks (T1.*, T2.*, T5.* have theirs checked by their own tests).
SCENE_CLAIMS = ("NS.surgery", "NS.surgery.cut_only", "SP.weyl", "SP.weyl.absolute", "SP.weyl.corrected",
                "PH.multiscale", "PH.multiscale.heat", "PH.loss_bound", "T7.context", "T3.tracking", "T7.adaptation",
                "PH.rate", "PH.rate.corrected", "T6.continuity", "T6.continuity.rank_change", "T6.hierarchy",
                "T6.hierarchy.attained", "FR.loss_formula", "FR.unit_weights", "PH.bottleneck", "PH.probabilistic",
                "PH.probabilistic.corrected", "PH.probabilistic.labelled")


def geometric_scene(edges: int, seed: int = 0) -> Scene:
    """A connected random geometric scene of about ``edges`` edges: benchmarks/bench_certify_scale.py's own
    generator (the scenes the models were fitted on), loaded from its file (benchmarks/ is no package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_certify_scale.py"
    spec = importlib.util.spec_from_file_location("_bench_certify_scale_for_costs", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.geometric_scene(edges, seed)


def test_every_scene_claim_has_a_measured_model():
    for cid in SCENE_CLAIMS:
        assert any(costs.MODELS[cid] is m for m in costs.MEASURED.values()), cid


#: One claim per model, the fastest of those sharing it (the whole list takes minutes on a loaded
#: 2-core machine; benchmarks/bench_certify_scale.py measures every claim at 300-10,000 edges).
ONE_PER_MODEL = ("SP.weyl", "PH.multiscale", "PH.multiscale.heat", "PH.loss_bound", "T7.context", "T3.tracking",
                 "PH.rate", "T6.hierarchy", "FR.loss_formula", "PH.bottleneck", "PH.probabilistic.labelled",
                 "NS.surgery", "NS.surgery.cut_only")


def test_one_claim_per_model_covers_every_measured_model():
    assert {id(costs.MODELS[c]) for c in ONE_PER_MODEL} == {id(costs.MODELS[c]) for c in SCENE_CLAIMS}


@needs_fork
@pytest.mark.parametrize("edges", [30, 60])
def test_measured_peak_memory_is_below_the_estimate(edges):
    scene = geometric_scene(edges)
    cset = certify(scene, claims=list(ONE_PER_MODEL), max_workers=1, progress=False, max_memory_gb=4.0,
                   time_limit_s=300.0)
    measured = 0
    for cert in cset:
        cost = cert.cost or {}
        peak = cost.get("peak_private_mb")
        if peak is None:
            continue
        measured += 1
        estimate_mb = cost["estimate"]["memory_mb"]
        assert peak <= estimate_mb, (cert.claim, peak, estimate_mb, cost["estimate"]["dominant"])
    assert measured == len(ONE_PER_MODEL) - len(cset.not_applicable)  # every claim that ran was measured


def test_models_switch_route_at_the_claims_dense_limits():
    """The models' dense limits are the claims' own (they are copied, not imported)."""
    assert costs._DENSE_EDGES == onn.DENSE_MAX == cx.COMPOSITE_DENSE_MAX == topo.HEAT_DENSE_MAX
    assert costs._EXACT_LAMBDA_NODES == tg.EXACT_LAMBDA_MAX
    big = costs.InputSize(nodes=3249, edges=10025, cycles=6777, state_dim=3, nnz_c=53879)
    # the sparse routes: linear in the scene, well under a 1 GiB share
    for cid in ("T7.context", "PH.multiscale.heat", "PH.multiscale", "NS.surgery", "T3.tracking", "PH.rate"):
        assert costs.estimate(cid, big).memory_bytes < 2**30, cid
    # the dense q x m block PH.loss_bound's input carries: over any laptop's share, and named
    est = costs.estimate("PH.loss_bound", big)
    assert est.memory_bytes > 120.0 * 6777 * 10025 and "q x m" in est.dominant


def test_a_claim_over_the_budget_is_refused_naming_size_estimate_and_budget():
    scene = geometric_scene(1000)
    cset = certify(scene, claims=["T6.hierarchy"], max_workers=1, progress=False, max_memory_gb=1.0)
    (cert,) = list(cset)
    assert cert.verdict is Verdict.INCONCLUSIVE
    assert f"{scene.n_edges:,} edges" in cert.reason and "GiB" in cert.reason and "budget" in cert.reason


# ------------------------------------------------------------------ NS.surgery's sparse lambda_2 recheck


def _laplacian_lambda2(edges: np.ndarray, w: np.ndarray, n: int) -> float:
    from certificates.catalog._topology_common import dense_laplacian

    return float(np.linalg.eigvalsh(dense_laplacian(edges, w, n))[1])


@pytest.mark.parametrize("n", [12, 60])
def test_sparse_lambda2_tests_on_paths_and_cycles(n):
    path = np.array([(i, i + 1) for i in range(n - 1)])
    cycle = np.vstack([path, [(n - 1, 0)]])
    for edges, lam in ((path, 2 * (1 - math.cos(math.pi / n))), (cycle, 2 * (1 - math.cos(2 * math.pi / n)))):
        w = np.ones(len(edges))
        assert tg.lambda2_above_sparse(edges, w, n, lam * (1 - 1e-6))
        assert not tg.lambda2_above_sparse(edges, w, n, lam * (1 + 1e-6))  # never proves a false statement
        assert tg.lambda2_at_most_sparse(edges, w, n, lam * (1 + 1e-6))
        assert not tg.lambda2_at_most_sparse(edges, w, n, lam * (1 - 1e-3))


def test_sparse_lambda2_above_is_false_on_a_disconnected_graph():
    edges = np.array([(0, 1), (1, 2), (3, 4)])
    assert not tg.lambda2_above_sparse(edges, np.ones(3), 5, 1e-9)


@settings(max_examples=15)
@given(seed=st.integers(0, 10**6), factor=st.sampled_from([0.9, 0.999, 1.001, 1.1]))
def test_sparse_lambda2_tests_agree_with_dense_eigenvalues(seed, factor):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(8, 30))
    tree = [(i, int(rng.integers(0, i))) for i in range(1, n)]
    extra = [tuple(sorted(map(int, rng.choice(n, 2, replace=False)))) for _ in range(n)]
    edges = np.array(sorted({tuple(sorted(e)) for e in tree + extra}))
    w = rng.uniform(0.1, 2.0, len(edges))
    lam = _laplacian_lambda2(edges, w, n)
    t = lam * factor
    above, at_most = tg.lambda2_above_sparse(edges, w, n, t), tg.lambda2_at_most_sparse(edges, w, n, t)
    assert not (above and at_most)
    assert above == (factor < 1) and at_most == (factor > 1)  # a 1e-3 gap is far inside what both prove


def test_surgery_sparse_recheck_gives_the_dense_verdict(monkeypatch):
    scene = geometric_scene(300)
    c = claim("NS.surgery.cut_only")
    inp = c.from_user(scene)
    dense = c.evaluate(inp, backend="direct", tolerance="default").decision
    monkeypatch.setattr(tg, "EXACT_LAMBDA_MAX", 0)
    sparse = c.evaluate(inp, backend="direct", tolerance="default").decision
    assert dense.verdict is Verdict.REFUTED and sparse.verdict is dense.verdict
    assert "confirmed" in sparse.reason


@pytest.mark.parametrize("route", ["sparse", "exact"])
def test_a_surgery_recheck_that_proves_nothing_is_inconclusive_not_refuted(route, monkeypatch):
    # the float lambda_2 says violated; a recheck that ran and could not confirm it leaves the
    # claim undecided (a REFUTED "the recheck was not possible" appeared at 1e5 edges, where the
    # certified sparse tests could not separate lambda_2 of G and G')
    scene = geometric_scene(300)
    c = claim("NS.surgery.cut_only")
    inp = c.from_user(scene)
    if route == "sparse":
        monkeypatch.setattr(tg, "EXACT_LAMBDA_MAX", 0)
        monkeypatch.setattr(tg, "lambda2_at_most_sparse", lambda *a, **k: False)
    else:
        monkeypatch.setattr(tg, "is_positive_definite", lambda *a, **k: True)  # lambda_2(G') > t "proved"
    decision = c.evaluate(inp, backend="direct", tolerance="default").decision
    assert decision.verdict is Verdict.INCONCLUSIVE
    assert "does not confirm" in decision.reason and "not possible" not in decision.reason


# ------------------------------------------------------------------ T7.context at scale


def test_sparse_context_distance_matches_the_library_with_reordered_reversed_edges():
    from onnverify.topology import context_distance

    a = geometric_scene(120)
    rng = np.random.default_rng(3)
    perm = rng.permutation(a.n_edges)
    E = np.asarray(a.edges)[perm]
    flip = rng.random(a.n_edges) < 0.5
    E[flip] = E[flip][:, ::-1]
    b = Scene(node_ids=a.node_ids, edges=E, states=np.asarray(a.states) + 0.1, edge_weights=np.asarray(
        a.edge_weights)[perm], x_hat=np.asarray(a.x_hat)[perm], tau=np.asarray(a.tau) + 0.2, name="b")
    ref, got = context_distance(a, b), cx._context_distance_sparse(a, b)
    assert ref.c_frobenius > 0  # another spanning tree: another C
    for name in ("d_ph", "c_frobenius", "tau_norm", "total"):
        assert math.isclose(getattr(got, name), getattr(ref, name), rel_tol=1e-12, abs_tol=1e-12), name


def test_sparse_context_distance_refuses_other_edge_sets():
    from onnverify.errors import ShapeError

    a = geometric_scene(60)
    b = Scene(node_ids=a.node_ids, edges=np.asarray(a.edges)[:-1], states=a.states, name="b")
    with pytest.raises(ShapeError):
        cx._context_distance_sparse(a, b)


def test_sparse_composite_minimum_matches_the_dense_one(monkeypatch):
    scene = geometric_scene(150)
    L_dense, x_dense = cx._composite_minimum(scene)
    monkeypatch.setattr(cx, "COMPOSITE_DENSE_MAX", 0)
    L_sparse, x_sparse = cx._composite_minimum(scene)
    assert math.isclose(L_sparse, L_dense, rel_tol=1e-10)
    assert np.allclose(x_sparse, x_dense, rtol=1e-9, atol=1e-11)
    assert math.isclose(cx.composite_loss(scene, x_dense), L_dense, rel_tol=1e-10)


def test_t7_context_verdict_is_the_same_on_either_route(monkeypatch):
    c = claim("T7.context")
    inp = c.from_user(geometric_scene(100))
    dense = c.evaluate(inp, backend="direct", tolerance="default")
    monkeypatch.setattr(cx, "COMPOSITE_DENSE_MAX", 0)
    sparse = c.evaluate(inp, backend="direct", tolerance="default")
    assert sparse.decision.verdict is dense.decision.verdict
    q_d = {q.name: q.value for q in dense.quantities}
    q_s = {q.name: q.value for q in sparse.quantities}
    for name in ("D_context", "C_frobenius", "tau_norm", "L_total_min"):
        assert math.isclose(q_s[name], q_d[name], rel_tol=1e-10, abs_tol=1e-12), name


# ------------------------------------------------------------------ PH.multiscale.heat, T3 / T7.adaptation


def test_heat_order_preservation_is_decided_exactly_above_the_dense_limit(monkeypatch):
    inp = claim("PH.multiscale.heat").from_user(geometric_scene(80))
    dense = topo._multiscale_assumptions(inp)
    monkeypatch.setattr(topo, "HEAT_DENSE_MAX", 0)
    exact = topo._multiscale_assumptions(inp)
    assert [a.holds for a in exact] == [a.holds for a in dense]
    assert exact[2].holds is True and "Metzler" in exact[2].witness


@pytest.mark.parametrize("claim_id", ["T3.tracking", "T7.adaptation"])
def test_sequence_claims_refuse_a_large_scene_by_name(monkeypatch, claim_id):
    scene = geometric_scene(60)
    monkeypatch.setattr(onn, "DENSE_MAX", scene.n_edges - 1)
    with pytest.raises(OverBudgetError, match=f"{scene.n_edges} unknowns"):
        claim(claim_id).from_user(scene)
    monkeypatch.setattr(onn, "DENSE_MAX", scene.n_edges)
    assert claim(claim_id).from_user(scene) is not None


def test_a_size_limit_in_certify_is_not_reported_as_the_memory_budget(monkeypatch):
    # OverBudgetError is a MemoryError: certify used to say "stopped at the memory budget" for it
    scene = geometric_scene(60)
    monkeypatch.setattr(onn, "DENSE_MAX", scene.n_edges - 1)
    cset = certify(scene, claims=["T3.tracking"], max_workers=1, progress=False)
    cert = cset.certificate("T3.tracking")
    assert cert.verdict is Verdict.INCONCLUSIVE
    assert "size limit of the claim" in cert.reason and f"{scene.n_edges} unknowns" in cert.reason
    assert "memory budget" not in cert.reason
