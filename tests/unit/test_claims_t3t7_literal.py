"""T3.tracking and T7 claims against the paper's literal assumptions: the free constants (mu,
L_total, the robustness envelope) are quantified or reported undecidable, never picked; each
decisive quantity is recomputed here independently (a numpy simulation of the layer, scipy
minimization of the composite loss)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

import certificates
from certificates.core import Verdict
from _claims_search import first_refuted

IDS = ["T3.tracking", "T7.adaptation", "T7.context"]


def simulate(seq, x0, steps):
    """The layer's run along ``seq`` written out in numpy: x <- P_C(x - eta (W(x - x_hat) + L1 x)),
    eta = 1/(max w + lambda_max(L1)), P_C(y) = y - C^+(C y - tau); ``steps`` iterations per interval,
    the first update after each transition is the state just after it (time model of T3.tracking)."""

    def step(scene, x):
        C = scene.C.toarray().reshape(-1, scene.n_edges)
        tau = np.asarray(scene.tau, dtype=float)
        L1 = scene.L1.toarray()
        w = np.asarray(scene.edge_weights, dtype=float)
        eta = 1.0 / (w.max() + np.linalg.eigvalsh(L1).max())
        y = x - eta * (w * (x - np.asarray(scene.x_hat, dtype=float)) + L1 @ x)
        return y - np.linalg.pinv(C) @ (C @ y - tau) if C.shape[0] else y

    durations = np.diff(np.asarray(seq.times_s, dtype=float))
    x = np.asarray(x0, dtype=float)
    errors, speeds, ends, carried_states = [], [], [], []
    for k in range(len(seq.scenes) - 1):
        path = [x]
        for _ in range(steps):
            path.append(step(seq.scenes[k], path[-1]))
        speeds += [float(np.linalg.norm(b - a)) / (durations[k] / steps) for a, b in zip(path, path[1:])]
        carried = seq.transitions[k].apply(path[-1])
        ends.append(path[-1])
        carried_states.append(carried)
        x = step(seq.scenes[k + 1], carried)
        errors.append(float(np.linalg.norm(x - carried)))
    L_phi = max(scipy.linalg.svdvals(t.matrix.toarray())[0] for t in seq.transitions)
    T = float(seq.times_s[-1] - seq.times_s[0])
    simulate.states = (ends, carried_states)  # the states at each transition, for T7.adaptation
    return np.array(errors), max(speeds), L_phi, T


@pytest.mark.parametrize("claim_id", IDS)
def test_every_literal_assumption_is_reported_with_its_source_on_the_canonical_input(claim_id):
    claim = certificates.claim(claim_id)
    cert = certificates.check(claim_id, claim.canonical_input())
    by_name = {a.name: a for a in cert.assumptions}
    assert claim.literal_assumptions and claim.for_all and claim.search_space
    for lit in claim.literal_assumptions:
        assert by_name[lit.name].source == lit.source


def test_tracking_canonical_fails_for_every_mu_by_an_independent_simulation():
    claim = certificates.claim("T3.tracking")
    inp = claim.canonical_input()
    cert = certificates.check("T3.tracking", inp)
    e, M, L_phi, T = simulate(inp.sequence, inp.x0, inp.steps_per_interval)
    assert cert.measured == pytest.approx(e.sum(), rel=1e-9)
    assert cert.quantity("M").value == pytest.approx(M, rel=1e-9)
    assert cert.quantity("L_phi").value == pytest.approx(L_phi, rel=1e-12)
    # (L_phi M / mu)(1 - e^{-mu T}) < L_phi M T for every mu > 0: the sum above L_phi M T fails every mu
    assert e.sum() > L_phi * M * T
    assert cert.verdict is Verdict.REFUTED
    (mu,) = [c for c in cert.constants if c.name == "mu"]
    assert mu.source == "quantified" and "every mu" in mu.verdict_as_function
    assert all(a.holds for a in cert.assumptions)


def test_tracking_verdict_as_a_function_of_mu_flips_at_the_threshold():
    # from x_hat (not converged) the first interval's transient makes M large: the sum then holds for
    # small mu only; the user's mu on either side of the threshold gets the matching verdict.
    from certificates.catalog.tracking import TrackingInput, canonical_sequence

    seq = canonical_sequence(n_scenes=3)
    quantified = certificates.check("T3.tracking", TrackingInput(seq, steps_per_interval=2))
    e, M, L_phi, T = simulate(seq, seq.scenes[0].x_hat, 2)
    assert e.sum() < L_phi * M * T
    assert quantified.verdict is Verdict.INCONCLUSIVE
    (mu,) = [c for c in quantified.constants if c.name == "mu"]
    threshold = mu.threshold
    assert L_phi * M / threshold * -math.expm1(-threshold * T) == pytest.approx(e.sum(), rel=1e-8)
    below = certificates.check("T3.tracking", TrackingInput(seq, steps_per_interval=2, mu=0.5 * threshold))
    above = certificates.check("T3.tracking", TrackingInput(seq, steps_per_interval=2, mu=2.0 * threshold))
    assert below.verdict is Verdict.HOLDS and above.verdict is Verdict.REFUTED
    assert below.constants[0].source == "user"


def test_tracking_strategy_draws_a_counterexample_for_every_mu_within_20_examples():
    cert = first_refuted("T3.tracking", 20)
    assert cert is not None and "every mu" in cert.reason
    assert all(a.holds for a in cert.assumptions)


def test_adaptation_canonical_residuals_by_an_independent_simulation():
    claim = certificates.claim("T7.adaptation")
    inp = claim.canonical_input()
    cert = certificates.check("T7.adaptation", inp)
    seq = inp.sequence
    simulate(seq, seq.scenes[0].x_hat, inp.steps_per_interval)
    ends, carried = simulate.states

    def residual(scene, x):
        return float(np.linalg.norm(scene.C.toarray() @ x - np.asarray(scene.tau)))

    d = np.diff(np.asarray(seq.times_s, dtype=float))
    after = [residual(seq.scenes[k + 1], carried[k]) for k in range(len(ends))]
    before = [residual(seq.scenes[k], ends[k]) for k in range(len(ends))]
    needed = max((a - b) / dk for a, b, dk in zip(after, before, d))
    assert cert.quantity("L_context_needed").value == pytest.approx(needed, rel=1e-9)
    L_C = max(np.linalg.norm(seq.scenes[k + 1].C.toarray() @ seq.transitions[k].matrix.toarray()
                             - seq.scenes[k].C.toarray()) / d[k] for k in range(len(ends)))
    assert cert.quantity("L_C").value == pytest.approx(L_C, rel=1e-12)
    # L_PH is never defined, so without the user's L_context the claim is a function of it; the paper's
    # robustness envelope is not given, so the certificate is INCONCLUSIVE and says both
    assert needed > L_C
    assert cert.verdict is Verdict.INCONCLUSIVE and "robustness_envelope" in cert.reason
    (L,) = cert.constants
    assert L.source == "quantified" and L.threshold == pytest.approx(needed, rel=1e-9)


def test_context_canonical_is_consistent_its_loss_computed_and_minimum_checked_by_scipy():
    from scipy.optimize import minimize

    from certificates.catalog.context import composite_loss

    inp = certificates.claim("T7.context").canonical_input()
    cert = certificates.check("T7.context", inp)
    scene = inp.scene_t
    # L_total at the input's state is 0: every term of eq:onn_unified_loss vanishes (checked term by term)
    x = np.asarray(inp.x_t)
    assert np.allclose(scene.L1.toarray() @ x, 0) and np.allclose(scene.C.toarray() @ x, scene.tau)
    assert np.allclose(x, scene.x_hat) and np.ptp(np.asarray(scene.states)) == 0
    assert cert.quantity("L_total_t").value == 0.0
    # the minimum of the composite loss by BFGS from x_hat + 1 (no closed form used)
    best = minimize(lambda y: composite_loss(scene, y), np.asarray(scene.x_hat) + 1.0, method="BFGS", tol=1e-12)
    assert cert.quantity("L_total_min").value == pytest.approx(best.fun, abs=1e-8)
    # D_context's norms by numpy
    assert cert.quantity("tau_norm").value == pytest.approx(
        np.linalg.norm(np.asarray(scene.tau) - np.asarray(inp.scene_t_delta.tau)), rel=1e-12)
    assert cert.verdict is Verdict.INCONCLUSIVE and "robustness_envelope" in cert.reason
    sources = {c.name: c.source for c in cert.constants}
    assert sources == {"L_context": "quantified", "L_total": "paper", "probabilistic_term": "quantified"}


def test_context_minimum_of_the_composite_loss_matches_scipy_on_the_strategy():
    from hypothesis import given, settings
    from scipy.optimize import minimize

    from certificates.catalog.context import composite_loss

    @settings(max_examples=5, deadline=None)
    @given(certificates.claim("T7.context").strategy())
    def check(inp):
        cert = certificates.check("T7.context", inp)
        scene = inp.scene_t
        best = minimize(lambda y: composite_loss(scene, y), np.zeros(scene.n_edges), method="BFGS", tol=1e-12)
        assert cert.quantity("L_total_min").value == pytest.approx(best.fun, rel=1e-6, abs=1e-8)
        assert cert.verdict is not Verdict.REFUTED  # no envelope numbers: never refuted for the paper

    check()


