"""Theorem 1 certificates on inputs whose answers follow from closed forms computed here.

The 4-cycle with unit weights: C has one row (the cycle), ker C = Im(B1), W = I commutes with
the projector, and on Im(B1) the edge Laplacian has the nonzero node-Laplacian eigenvalues
{2, 2, 4} of the cycle graph. So ||L1|| = 4, L = 1, L + ||L1|| = 5, mu = lambda_min(I + L1) = 1
(the harmonic direction), lambda(Z'HZ) = {3, 3, 5}, and

    rho_true(eta)    = max(|1 - 3 eta|, |1 - 5 eta|),
    rho_claimed(eta) = sqrt(1 - 2 (1 - 5 eta/2) / 5) = sqrt(0.6 + eta),
    alpha_tight(eta) = max(1/2, 5 eta / 2)   (R = I - Pi(I - eta H) is symmetric PSD),
    alpha_claimed    = 1 - 5 eta / 2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings

import certificates
from certificates import Verdict
from certificates.catalog.onn_consensus import ConsensusInput, consensus_analysis, consensus_inputs
from certificates.errors import ClaimInputError
from onnverify.scene import Scene


def cycle4(**kw):
    return Scene(node_ids=list("abcd"), edges=[("a", "b"), ("b", "c"), ("c", "d"), ("d", "a")],
                 x_hat=[1.0, 2.0, 3.0, 4.0], tau=[1.0], **kw)


def rho_true(eta):
    return max(abs(1 - 3 * eta), abs(1 - 5 * eta))


# Small steps: the claimed rate stays near sqrt(0.6) while the true one tends to 1.
# (1 - 3 eta)^2 = 0.6 + eta  <=>  eta = (7 - sqrt(34.6)) / 18 ~ 0.0621.
ETA_RATE_CROSS = (7 - math.sqrt(34.6)) / 18


def test_closed_form_constants():
    an = consensus_analysis(ConsensusInput(cycle4(), eta=0.1))
    assert an.L == 1.0 and an.norm_L1 == pytest.approx(4.0) and an.mu == pytest.approx(1.0)
    assert an.reduced_eigs == pytest.approx([3.0, 3.0, 5.0])


@pytest.mark.parametrize("eta, verdict", [(ETA_RATE_CROSS - 0.01, Verdict.REFUTED),
                                          (ETA_RATE_CROSS + 0.01, Verdict.HOLDS), (0.3, Verdict.HOLDS)])
def test_rate_crosses_its_bound(eta, verdict):
    # The input states its constants (L = lambda_max(W) = 1, mu = lambda_min(W) = 1): a complete witness.
    cert = certificates.check("T1.rate", ConsensusInput(cycle4(), eta=eta, L=1.0, mu=1.0))
    assert cert.measured == pytest.approx(rho_true(eta), abs=1e-12)
    assert cert.bound == pytest.approx(math.sqrt(0.6 + eta), abs=1e-12)
    assert cert.verdict is verdict
    if verdict is Verdict.REFUTED:
        assert cert.rigor is certificates.Rigor.EXACT and cert.counterexample is not None
    plot = cert.artifacts["plots"][0]
    assert plot["type"] == "convergence" and plot["measured_rate"] == pytest.approx(rho_true(eta))
    # The worst-case start contracts at exactly rho_true.
    assert cert.quantity("rho_empirical_worst_start").value == pytest.approx(rho_true(eta), rel=1e-6)
    assert cert.quantity("rho_class_tight").value >= cert.measured - 1e-12


@pytest.mark.parametrize("eta, bc, other", [(0.15, "HOLDS", "REFUTED"), (0.25, "REFUTED", "INCONCLUSIVE")])
def test_averaged_crosses_at_eta_one_over_L_in_opposite_directions_per_convention(eta, bc, other):
    # alpha_tight = max(1/2, 5 eta/2); Bauschke-Combettes reads the claim as alpha_tight <= 1 - 5 eta/2
    # (holds iff eta <= 0.2), the other convention as alpha_tight <= 5 eta/2 (fails for eta < 0.2,
    # holds with equality for eta >= 0.2: inside the band): on the 4-cycle the verdict always depends
    # on the convention, so it is never REFUTED.
    cert = certificates.check("T1.averaged", ConsensusInput(cycle4(), eta=eta, L=1.0))
    assert cert.measured == pytest.approx(max(0.5, 2.5 * eta), abs=1e-9)
    assert cert.bound == pytest.approx(1 - 2.5 * eta, abs=1e-12)
    assert cert.quantity("alpha_claimed_other_convention").value == pytest.approx(2.5 * eta, abs=1e-12)
    assert cert.verdict is Verdict.INCONCLUSIVE and "depends on the averagedness convention" in cert.reason
    assert f"T = (1 - alpha) I + alpha N: {bc}" in cert.reason and f"T = alpha I + (1 - alpha) N: {other}" in cert.reason
    assert cert.quantity("alpha_sampled_max").value <= cert.measured + 1e-9


def test_averaged_without_a_stated_L_is_a_function_of_L():
    # Refuted under both conventions at L = lambda_max(W) = 3 (see the non-commuting test below), but
    # without a stated L the claim is judged over every admissible L: BC holds iff
    # L <= 2(1 - a)/eta - ||L1||, the other convention iff L >= 2a/eta - ||L1||, a = alpha_tight.
    scene = cycle4(edge_weights=[1.0, 3.0, 1.0, 3.0])
    eta = 1.0 / (3.0 + scene.norm_L1.value)
    cert = certificates.check("T1.averaged", ConsensusInput(scene, eta=eta))
    assert cert.verdict is Verdict.INCONCLUSIVE and "does not state L" in cert.reason
    a = cert.measured
    L_const = next(c for c in cert.constants if c.name == "L")
    assert L_const.source == "quantified"
    assert L_const.threshold == pytest.approx(2 * (1 - a) / eta - scene.norm_L1.value, rel=1e-9)
    assert f"{2 * a / eta - scene.norm_L1.value:.6g}" in L_const.verdict_as_function


@pytest.mark.parametrize("eta", [0.05, 0.2, 0.39])
def test_fixed_point_matches_qp(eta):
    cert = certificates.check("T1.fixed_point", ConsensusInput(cycle4(), eta=eta))
    assert cert.verdict is Verdict.HOLDS
    an = consensus_analysis(ConsensusInput(cycle4(), eta=eta))
    # x* from the KKT system, independently.
    K = np.block([[an.H, an.C.T], [an.C, np.zeros((1, 1))]])
    x_star = np.linalg.solve(K, np.concatenate([an.x_hat, an.tau]))[:4]
    assert np.linalg.norm(an.apply_T(x_star) - x_star) < 1e-12
    assert cert.quantity("fixed_point_residual_of_qp").value < 1e-9


def test_fixed_point_step_outside_range_is_assumptions_unmet():
    inside = certificates.check("T1.fixed_point", ConsensusInput(cycle4(), eta=0.39))
    outside = certificates.check("T1.fixed_point", ConsensusInput(cycle4(), eta=0.41))
    assert inside.verdict is Verdict.HOLDS and outside.verdict is Verdict.ASSUMPTIONS_UNMET
    assert any(a.name == "eta_in_range" and a.holds is False for a in outside.assumptions)


def test_step_range_holds_and_invalid_constant_is_flagged():
    cert = certificates.check("T1.step_range", ConsensusInput(cycle4()))
    assert cert.verdict is Verdict.HOLDS
    assert cert.measured == pytest.approx(rho_true(0.999 * 0.4), abs=1e-12)
    bad = certificates.check("T1.step_range", ConsensusInput(cycle4(), L=0.5))  # lambda_max(W) = 1
    assert bad.verdict is Verdict.ASSUMPTIONS_UNMET


def test_invalid_user_mu_is_assumptions_unmet():
    # lambda_min(I + L1) = 1 on the 4-cycle: mu = 2 is not a strong-convexity modulus.
    cert = certificates.check("T1.rate", ConsensusInput(cycle4(), eta=0.1, mu=2.0))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET


@pytest.mark.parametrize("claim_id", ["T1.fixed_point", "T1.averaged", "T1.rate", "T1.step_range"])
def test_replay_reproduces(claim_id):
    claim = certificates.claim(claim_id)
    cert = certificates.check(claim_id, claim.canonical_input())
    again = certificates.replay(cert.to_dict())
    assert again.verdict is cert.verdict and again.measured == cert.measured and again.bound == cert.bound


@pytest.mark.parametrize("claim_id", ["T1.fixed_point", "T1.rate", "T1.step_range"])
def test_inaccurate_solve_is_inconclusive(claim_id, monkeypatch):
    import solvers
    from solvers.solution import Status, make_solution

    real = solvers.solve

    def corrupted(qp, backend="direct", **kw):
        sol = real(qp, backend, **kw)
        return make_solution(qp, backend="corrupted", claimed=Status.OPTIMAL, native_status="solved",
                             tolerance=kw.get("tolerance", "default"), x=np.asarray(sol.x) + 0.1, y=sol.y)

    monkeypatch.setattr(solvers, "solve", corrupted)
    cert = certificates.check(claim_id, ConsensusInput(cycle4(), eta=0.3))
    assert cert.verdict is Verdict.INCONCLUSIVE
    assert any(not s.accurate for s in cert.solutions)


@pytest.mark.parametrize("kwargs, match", [
    ({"scene": "not a scene"}, "scene: expected an onnverify.Scene"),
    ({"scene": cycle4(), "eta": float("nan")}, "eta=nan: expected a finite number"),
    ({"scene": cycle4(), "L": "big"}, "L='big': expected a number"),
])
def test_bad_inputs(kwargs, match):
    with pytest.raises(ClaimInputError, match=match):
        ConsensusInput(**kwargs)


def test_wrong_input_kind():
    with pytest.raises(ClaimInputError, match="takes a consensus"):
        certificates.check("T1.rate", object())


@settings(max_examples=15, deadline=None)
@given(consensus_inputs())
def test_property_rate_is_the_layers_exact_rate_and_within_the_class_bound(inp):
    from onnverify.programs import consensus_iteration

    cert = certificates.check("T1.rate", inp)
    trace = consensus_iteration(inp.scene, eta=inp.eta, max_iter=1, store_iterates=False)
    assert cert.quantity("rho_true").value == pytest.approx(trace.exact_rate, abs=1e-9)
    assert cert.quantity("rho_class_tight").value >= cert.quantity("rho_true").value - 1e-9
    avg = certificates.check("T1.averaged", inp)
    assert avg.quantity("alpha_sampled_max").value <= avg.quantity("alpha_tight").value + 1e-8
    # The class bound of composed averaged operators is valid on every input.
    assert avg.quantity("alpha_tight").value <= avg.quantity("alpha_class_bound").value + 1e-8


@settings(max_examples=15, deadline=None)
@given(consensus_inputs())
def test_property_alpha_tight_is_the_smallest_alpha_of_the_averagedness_inequality(inp):
    # T is alpha-averaged iff alpha (R + R') - R'R is PSD (R = I - M): PSD at alpha_tight, not below.
    an = consensus_analysis(inp)
    alpha, _ = an.alpha_tight
    R = np.eye(an.m) - an.linear_part()
    scale = max(1.0, np.linalg.norm(R, 2) ** 2)
    at = np.linalg.eigvalsh(alpha * (R + R.T) - R.T @ R)[0]
    below = np.linalg.eigvalsh((alpha - 1e-4) * (R + R.T) - R.T @ R)[0]
    assert at >= -1e-9 * scale
    assert below < 0


def test_alpha_tight_on_a_non_commuting_scene_exceeds_the_claim_at_the_default_step():
    # Unequal weights: W no longer commutes with the projector onto ker C, and at eta = 1/(L + ||L1||)
    # the claimed alpha = 1/2 is below the tight one (verified against the inequality above).
    scene = cycle4(edge_weights=[1.0, 3.0, 1.0, 3.0])
    cert = certificates.check("T1.averaged", ConsensusInput(scene, eta=1.0 / (3.0 + scene.norm_L1.value), L=3.0))
    assert cert.bound == pytest.approx(0.5)
    an = consensus_analysis(ConsensusInput(scene))
    R = np.eye(4) - an.linear_part()
    assert np.linalg.eigvalsh(0.5 * (R + R.T) - R.T @ R)[0] < -1e-6  # not 1/2-averaged
    # At eta = 1/(L + ||L1||) both conventions read alpha = 1/2: refuted under both.
    assert cert.verdict is Verdict.REFUTED and cert.rigor is certificates.Rigor.EXACT
    assert cert.reason.count("REFUTED") == 2


@pytest.mark.parametrize("eta", [0.05, 0.15, 0.25])
def test_corrected_rate_and_averagedness_closed_forms(eta):
    rate = certificates.check("T1.rate.corrected", ConsensusInput(cycle4(), eta=eta))
    assert rate.bound == pytest.approx(max(abs(1 - eta), abs(1 - 5 * eta)), abs=1e-12)
    assert rate.measured == pytest.approx(rho_true(eta), abs=1e-12) and rate.verdict is Verdict.HOLDS
    avg = certificates.check("T1.averaged.corrected", ConsensusInput(cycle4(), eta=eta))
    assert avg.bound == pytest.approx(2 / (4 - 5 * eta)) and avg.verdict is Verdict.HOLDS
    # An invalid user constant (mu above lambda_min(H) = 1) is caught, not certified.
    assert certificates.check("T1.rate.corrected", ConsensusInput(cycle4(), eta=eta, mu=1.5)).verdict \
        is Verdict.ASSUMPTIONS_UNMET


@settings(max_examples=15, deadline=None)
@given(consensus_inputs())
def test_property_corrected_forms_are_never_refuted(inp):
    for claim_id in ("T1.rate.corrected", "T1.averaged.corrected"):
        cert = certificates.check(claim_id, inp)
        assert cert.verdict in (Verdict.HOLDS, Verdict.INCONCLUSIVE, Verdict.ASSUMPTIONS_UNMET)
        if cert.verdict is Verdict.HOLDS:
            assert cert.measured <= cert.bound


def test_inconsistent_constraints_are_assumptions_unmet_before_any_solve():
    from certificates.catalog.onn_penalty import inconsistent_scene

    for claim_id in ("T1.fixed_point", "T1.averaged", "T1.rate", "T1.step_range"):
        cert = certificates.check(claim_id, ConsensusInput(inconsistent_scene()))
        assert cert.verdict is Verdict.ASSUMPTIONS_UNMET and cert.solutions == ()


def test_claimed_rate_not_real_is_assumptions_unmet():
    # A user program with P = I, L1 = 0, no constraints: L = mu = 1 = L + ||L1||, so at eta = 0.2 the
    # radicand is 1 - 2 (1 - 0.1) = -0.8.
    inp = certificates.claim("T1.rate").from_program(P=np.eye(2), c=[1.0, -1.0], eta=0.2, L=1.0, mu=1.0)
    cert = certificates.check("T1.rate", inp)
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    assert any(a.name == "claimed_rate_defined" and a.holds is False for a in cert.assumptions)


@pytest.mark.parametrize("eta", [0.1, 0.35])
def test_class_rate_matches_pepit_worst_case(eta):
    # PEPit (performance estimation, an SDP) gives the worst case of ||x_1 - x*||^2 / ||x_0 - x*||^2
    # for one projected gradient step over every mu-strongly convex, L-smooth f and convex set:
    # an independent check of the closed form the certificate reports as rho_class_tight.
    pepit = pytest.importorskip("PEPit")
    from PEPit.functions import ConvexIndicatorFunction, SmoothStronglyConvexFunction
    from PEPit.primitive_steps import proximal_step

    cert = certificates.check("T1.rate", ConsensusInput(cycle4(), eta=eta))
    mu, L_total = cert.quantity("mu").value, cert.quantity("L_total").value
    problem = pepit.PEP()
    f = problem.declare_function(SmoothStronglyConvexFunction, mu=mu, L=L_total)
    ind = problem.declare_function(ConvexIndicatorFunction)
    xs = (f + ind).stationary_point()
    x0 = problem.set_initial_point()
    problem.set_initial_condition((x0 - xs) ** 2 <= 1)
    x1, _, _ = proximal_step(x0 - eta * f.gradient(x0), ind, eta)
    problem.set_performance_metric((x1 - xs) ** 2)
    worst = problem.solve(verbose=0)
    assert np.sqrt(worst) == pytest.approx(cert.quantity("rho_class_tight").value, abs=1e-4)
    assert cert.measured <= np.sqrt(worst) + 1e-4  # the SDP is solved to about 1e-6 in rho^2
