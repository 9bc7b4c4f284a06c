"""Topology claims: inputs whose outcome follows from mathematics worked out here, verdicts that
change when the input crosses the bound, replay, and injected failures (never HOLDS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import certificates
from certificates import Verdict, check, replay
from certificates.catalog.topology import (
    ConfidenceInput,
    FiltrationPairInput,
    GraphInput,
    LossBoundInput,
    MultiscaleInput,
    NoiseInput,
    PerturbationInput,
    SurgeryInput,
    canonical_graph,
)
from certificates.errors import ClaimInputError
from onnverify.errors import SingularSystemError

TRIANGLE = np.array([[0, 1], [1, 2], [2, 0]])
IDS = ["PH.bottleneck", "PH.multiscale", "PH.multiscale.heat", "PH.loss_bound", "PH.probabilistic", "PH.probabilistic.labelled",
       "PH.probabilistic.corrected",
       "PH.confidence_constants",
       "PH.confidence_constants.corrected", "FR.unit_weights", "FR.loss_formula", "NS.surgery", "NS.surgery.cut_only",
       "SP.weyl",
       "SP.weyl.absolute", "SP.weyl.corrected"]


def test_all_ids_registered():
    registered = {c.id for c in certificates.claims()}
    assert set(IDS) <= registered


# ------------------------------------------------------------------ PH.bottleneck / PH.multiscale


def test_bottleneck_holds_when_a_triangle_absorbs_the_change():
    # clique complex of a triangle: edge (2,0) is the last edge, its cycle dies at once with the triangle;
    # raising it from 3 to 3.5 leaves both diagrams unchanged (d_B = 0) while ||f - g|| = 0.5
    inp = FiltrationPairInput(TRIANGLE, 3, [1.0, 2.0, 3.0], [1.0, 2.0, 3.5], complex="clique")
    cert = check("PH.bottleneck", inp)
    assert cert.verdict is Verdict.HOLDS
    assert cert.measured == 0.0 and cert.bound == 0.5


def test_bottleneck_shift_is_tight_and_decided_exactly():
    # a constant shift c of every edge moves every H0 death by c: d_B = ||f - g|| = c, slack 0.
    # Inside the float band, the exact rational recheck decides: the bound holds with equality.
    inp = FiltrationPairInput(TRIANGLE, 3, [1.0, 2.0, 3.0], [1.25, 2.25, 3.25])
    cert = check("PH.bottleneck", inp)
    assert cert.measured == pytest.approx(0.25) and cert.bound == pytest.approx(0.25)
    assert cert.verdict is Verdict.HOLDS
    assert cert.rigor.value == "exact"


def test_bottleneck_float_violation_not_confirmed_exactly(monkeypatch):
    # inject a wrong float distance: the exact rational recheck overrules it -> never REFUTED
    import onnverify.topology as top

    real = top.bottleneck_by_dim
    monkeypatch.setattr(top, "bottleneck_by_dim", lambda a, b: real(a, b) + 1.0)
    cert = check("PH.bottleneck", FiltrationPairInput(TRIANGLE, 3, [1.0, 2.0, 3.0], [1.0, 2.0, 3.5], complex="clique"))
    assert cert.verdict is Verdict.HOLDS
    assert cert.rigor.value == "exact"


def test_bottleneck_failed_computation_is_inconclusive(monkeypatch):
    import onnverify.topology as top

    def boom(a, b):
        raise ArithmeticError("matcher failed")

    monkeypatch.setattr(top, "bottleneck_by_dim", boom)
    cert = check("PH.bottleneck", FiltrationPairInput(TRIANGLE, 3, [1.0, 2.0, 3.0], [1.0, 2.0, 3.5]))
    assert cert.verdict is Verdict.INCONCLUSIVE


@settings(max_examples=10, deadline=None)
@given(certificates.claim("PH.bottleneck").strategy())
def test_bottleneck_is_never_refuted_on_random_pairs(inp):
    assert check("PH.bottleneck", inp).verdict is not Verdict.REFUTED


def test_multiscale_shrink_holds_and_dilate_breaks_the_assumption():
    pair = FiltrationPairInput(TRIANGLE, 3, [1.0, 2.0, 3.0], [1.0, 2.0, 3.5], complex="clique")
    assert check("PH.multiscale", MultiscaleInput(pair, (0.0, 1.0), "shrink")).verdict is Verdict.HOLDS
    # Phi_sigma(x) = (1 + sigma) x at sigma = 1 is 2-Lipschitz: the theorem's assumption fails
    cert = check("PH.multiscale", MultiscaleInput(pair, (0.0, 1.0), "dilate"))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    # crossing back: the same operator at scale 0 only is the identity (1-Lipschitz)
    assert check("PH.multiscale", MultiscaleInput(pair, (0.0,), "dilate")).verdict is Verdict.HOLDS


def test_multiscale_shrink_scales_the_distance():
    # shrink divides every value by (1 + sigma): d_B at sigma is d_B(0) / (1 + sigma)
    pair = FiltrationPairInput(np.array([[0, 1], [1, 2]]), 3, [1.0, 2.0], [1.0, 2.5])
    cert = check("PH.multiscale", MultiscaleInput(pair, (0.0, 1.0, 3.0), "shrink"))
    assert cert.quantity("d_B at sigma=1").value == pytest.approx(0.25)
    assert cert.quantity("d_B at sigma=3").value == pytest.approx(0.125)


# ------------------------------------------------------------------ PH.loss_bound


def path_scene(delta, n=10):
    # path 0-1-...-9 on a line, unit weights: Ric = (1, 0, ..., 0, 1), L_ricci-internal = 14/9; last node moved by delta
    edges = np.array([[k, k + 1] for k in range(n - 1)])
    s_t = np.arange(n, dtype=float)[:, None]
    s_t2 = s_t.copy()
    s_t2[-1] += delta
    return LossBoundInput(edges, n, s_t, s_t2, np.zeros((1, n - 1)), [0.0], np.zeros(n - 1), C1=0.5, C2=0.5)


@pytest.mark.parametrize("delta", [0.0, 0.3, 0.8])
def test_loss_bound_crosses_at_half_sqrt_of_the_variance(delta):
    # f = |S_i - S_j| + |Ric| = (2, 1, ..., 1, 2 + delta): one H0 death moves by delta, so d_PH = delta;
    # the right side is 0.5 sqrt(14/9) = 0.624 (L_context = 0)
    ric = np.array([1.0] + [0.0] * 7 + [1.0])
    bound = 0.5 * math.sqrt(np.sum((ric - ric.mean()) ** 2))
    assert bound == pytest.approx(0.5 * math.sqrt(14 / 9))
    cert = check("PH.loss_bound", path_scene(delta))
    assert cert.measured == pytest.approx(delta)
    assert cert.bound == pytest.approx(bound)
    assert cert.verdict is (Verdict.HOLDS if delta < bound else Verdict.REFUTED)
    if cert.verdict is Verdict.REFUTED:
        assert cert.rigor.value == "verified-float"


def test_loss_bound_outside_the_stated_graph_sizes_is_unmet():
    cert = check("PH.loss_bound", path_scene(0.8, n=4))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    assert [a.name for a in cert.assumptions if a.holds is False] == ["typical_graph"]


def test_loss_bound_quantified_constants():
    # C1, C2 not given: HOLDS needs the smallest right side (0.5, 0.5), REFUTED the largest (2, 2)
    base = path_scene(0.8)
    free = LossBoundInput(base.edges, base.n_nodes, base.states_t, base.states_t2, base.C, base.tau, base.x)
    cert = check("PH.loss_bound", free)  # 0.8 <= 2 sqrt(14/9) = 2.49 but > 0.5 sqrt(14/9) = 0.62
    assert cert.verdict is Verdict.INCONCLUSIVE
    c1 = {c.name: c for c in cert.constants}["C1"]
    assert c1.source == "quantified" and c1.threshold == pytest.approx(0.8 / math.sqrt(14 / 9))


def test_loss_bound_canonical_ring_is_refuted():
    # a ring at unit weights has Ric = 0 everywhere and x = tau = 0: the right side is 0, d_PH > 0
    cert = check("PH.loss_bound", certificates.claim("PH.loss_bound").canonical_input())
    assert cert.bound == 0.0 and cert.measured > 0
    assert cert.verdict is Verdict.REFUTED
    assert cert.quantity("tightest common C (C1 = C2)").value == math.inf


def noise(m, n_samples=300):
    edges = np.array([[k, k + 1] for k in range(m)])
    return NoiseInput(edges, m + 1, np.ones(m), 0.05, 0.1, 1.0, n_samples, 1)


# ------------------------------------------------------------------ NS.surgery


def neck_input(eps, reweight=False):
    edges, states = canonical_graph()
    return SurgeryInput(edges, 6, states, eps, beta=0.25, reweight=reweight)


def test_surgery_without_reweighting_cannot_raise_lambda2():
    # removing an edge never raises lambda_2 (Courant-Fischer: L' <= L); here it strictly drops
    import networkx as nx

    from onnverify.topology import algebraic_connectivity, neck_surgery

    inp = neck_input(1.0)
    r = neck_surgery(inp.edges, inp.states, eps_neck=1.0, beta=0.25, reweight=False)
    assert r.removed
    before, after = algebraic_connectivity(inp.edges), algebraic_connectivity(r.edges, n_nodes=6)
    assert after < before - 1e-3
    # an independent lambda_2 (networkx, its own Laplacian and solver)
    g_after = nx.Graph([tuple(e) for e in r.edges.tolist()])
    assert nx.algebraic_connectivity(g_after, method="tracemin_lu", tol=1e-12) == pytest.approx(after, abs=1e-8)
    cert = check("NS.surgery.cut_only", inp)
    assert cert.verdict is Verdict.REFUTED and cert.rigor.value == "exact"
    assert cert.quantity("lambda_2 after").value == pytest.approx(after)
    # the paper's id runs the weight update; without it the input is the reading's, not the paper's
    paper = check("NS.surgery", inp)
    assert paper.verdict is Verdict.ASSUMPTIONS_UNMET and "NS.surgery.cut_only" in paper.reason


def test_surgery_verdict_crosses_with_eps_neck():
    # the square's bar is short-lived only when eps_neck exceeds its persistence: below, nothing is cut (G' = G)
    quiet = check("NS.surgery", neck_input(1e-3, reweight=True))
    assert quiet.verdict is Verdict.HOLDS and "G' = G" in quiet.reason
    assert check("NS.surgery.cut_only", neck_input(1.0)).verdict is Verdict.REFUTED


def test_surgery_lambda2_after_the_weight_update_depends_on_its_free_scale():
    # Ric_F is invariant under w -> c w (checked here), so every c w* is an equally good weight update while
    # lambda_2 scales with c: the property is a function of c, never a verdict at the optimizer's c = 1
    from onnverify.topology import forman_ricci

    edges, _ = canonical_graph()
    w = np.linspace(0.5, 2.0, len(edges))
    assert forman_ricci(edges, 3.0 * w, np.ones(6), n_nodes=6) == pytest.approx(forman_ricci(edges, w, np.ones(6),
                                                                                             n_nodes=6))
    cert = check("NS.surgery", neck_input(1.0, reweight=True))
    const = {c.name: c for c in cert.constants}
    scale = const["c (scale of the re-weighted minimizer)"]
    assert scale.source == "quantified"
    lam = {q.name: q.value for q in cert.quantities}
    assert scale.threshold == pytest.approx(lam["lambda_2 before"] / lam["lambda_2 after"])
    assert cert.verdict in (Verdict.INCONCLUSIVE, Verdict.REFUTED)


def test_surgery_failed_eigensolver_is_inconclusive(monkeypatch):
    import onnverify.topology as top

    def boom(*args, **kwargs):
        raise SingularSystemError("eigensolver failed")

    monkeypatch.setattr(top, "algebraic_connectivity", boom)
    assert check("NS.surgery", neck_input(1.0, reweight=True)).verdict is Verdict.INCONCLUSIVE


# ------------------------------------------------------------------ SP.weyl (more in test_claims_topology_spectral)


@settings(max_examples=10, deadline=None)
@given(certificates.claim("SP.weyl.corrected").strategy())
def test_weyl_corrected_never_refuted(inp):
    assert check("SP.weyl.corrected", inp).verdict is not Verdict.REFUTED


# ------------------------------------------------------------------ replay and from_user


def small_inputs():
    return {
        "PH.bottleneck": FiltrationPairInput(TRIANGLE, 3, [1.0, 2.0, 3.0], [1.0, 2.0, 3.5], complex="clique"),
        "PH.multiscale": certificates.claim("PH.multiscale").canonical_input(),
        "PH.multiscale.heat": certificates.claim("PH.multiscale.heat").canonical_input(),
        "PH.loss_bound": path_scene(0.5),
        "PH.probabilistic": noise(5, n_samples=60),
        "PH.probabilistic.labelled": NoiseInput(np.array([[0, 1]]), 2, [1.0], 0.05, 0.3, 1.0, 60, 2),
        "PH.probabilistic.corrected": NoiseInput(np.array([[0, 1]]), 2, [1.0], 0.05, 0.3, 1.0, 60, 2),
        "PH.confidence_constants": ConfidenceInput(),
        "PH.confidence_constants.corrected": ConfidenceInput(stated=("2.72", "3.26")),
        "FR.unit_weights": GraphInput(TRIANGLE, 3),
        "FR.loss_formula": GraphInput(TRIANGLE, 3),
        "NS.surgery": neck_input(1.0, reweight=True),
        "NS.surgery.cut_only": neck_input(1.0),
        "SP.weyl": certificates.claim("SP.weyl").canonical_input(),
        "SP.weyl.absolute": certificates.claim("SP.weyl.absolute").canonical_input(),
        "SP.weyl.corrected": certificates.claim("SP.weyl.corrected").canonical_input(),
    }


@pytest.mark.parametrize("claim_id", IDS)
def test_replay_reproduces(claim_id):
    cert = check(claim_id, small_inputs()[claim_id])
    again = replay(cert.to_dict())
    assert again.verdict is cert.verdict
    assert again.measured == cert.measured and again.bound == cert.bound
    for plot in cert.artifacts.get("plots", []):
        assert plot["type"] in ("diagrams", "series")


def test_diagram_artifacts_are_json():
    import json

    cert = check("PH.bottleneck", small_inputs()["PH.bottleneck"])
    plot = cert.artifacts["plots"][0]
    assert plot["type"] == "diagrams" and len(plot["panels"]) == 2
    assert json.loads(json.dumps(cert.to_dict()))["claim"] == "PH.bottleneck"


def test_from_user_builds_inputs_from_a_scene():
    from onnverify.topology import WeightedGraph

    edges, states = canonical_graph()
    scene = WeightedGraph(edges, 6, states=states, C=np.ones((1, len(edges))), tau=[0.0])
    object.__setattr__(scene, "x_hat", np.zeros(len(edges)))
    for cid in ("PH.bottleneck", "PH.multiscale", "FR.unit_weights", "NS.surgery", "SP.weyl", "PH.loss_bound"):
        inp = certificates.claim(cid).from_user(scene=scene)
        assert inp is not None, cid
        assert check(cid, inp).verdict in set(Verdict)
    assert certificates.claim("PH.confidence_constants").from_user(scene=scene) is None
    assert certificates.claim("PH.bottleneck").from_user(scene=None) is None


@pytest.mark.parametrize("claim_id", IDS)
def test_strategies_generate_checkable_inputs(claim_id):
    from hypothesis import HealthCheck, given
    from hypothesis import settings as hsettings

    the_claim = certificates.claim(claim_id)

    monte_carlo = claim_id.startswith("PH.probabilistic")  # replayed in test_replay_reproduces

    @hsettings(max_examples=2 if monte_carlo else 3, deadline=None, suppress_health_check=list(HealthCheck))
    @given(the_claim.strategy())
    def run(inp):
        cert = check(claim_id, inp)
        assert cert.verdict in set(Verdict)
        if not monte_carlo:
            assert replay(cert.to_dict()).verdict is cert.verdict

    run()


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 6).flatmap(lambda n: st.tuples(
    st.lists(st.lists(st.integers(-3, 3), min_size=n, max_size=n), min_size=n, max_size=n), st.integers(-4, 2))))
def test_charpoly_positive_definiteness_agrees_with_elimination(data):
    # NS.surgery's lambda_2 recheck: Descartes on the exact characteristic polynomial (flint) against
    # symmetric Gaussian elimination in Python fractions (certificates.exact)
    from fractions import Fraction

    from certificates import exact
    from certificates.catalog._topology_graph import is_positive_definite

    rows, shift = data
    a = np.array(rows, dtype=np.int64)
    m = a @ a.T + shift * np.eye(len(rows), dtype=np.int64)
    assert is_positive_definite([[Fraction(int(x)) for x in r] for r in m]) == exact.is_positive_definite(m)
