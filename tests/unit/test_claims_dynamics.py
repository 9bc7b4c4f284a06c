"""Sequence and rate claims (certificates/catalog/tracking.py, context.py, ph_rate.py): T3.tracking, T7.adaptation,
T7.context, PH.rate. Each expected outcome is derived here from a closed form (scenes whose
layer run is known exactly), never from a table of verdicts."""

from __future__ import annotations

import math

import numpy as np
import pytest

import certificates
from certificates.catalog import _dynamics_common as dc
from certificates.catalog.context import ContextInput, adaptation_sequence
from certificates.catalog.ph_rate import RateInput
from certificates.catalog.tracking import TrackingInput
from certificates.core import Rigor, Verdict
from certificates.errors import ClaimInputError
from onnverify import Scene, SceneSequence
from onnverify.topology import context_distance

IDS = ["T3.tracking", "T7.adaptation", "T7.context", "PH.rate", "PH.rate.corrected"]

IDS3 = ("a", "b", "c")
TRIANGLE = [("a", "b"), ("b", "c"), ("c", "a")]
TAU_A, TAU_B = np.array([1.0, 2.0, 3.0]), np.array([1.5, 2.0, 2.0])


def pinned(tau) -> Scene:
    """C = I: ker C = {0}, so T(x) = tau for every x (the layer reaches tau in one step)."""
    return Scene(node_ids=IDS3, edges=TRIANGLE, C=np.eye(3), tau=tau, x_hat=[0.0, 0.0, 0.0])


def alternating(n_scenes: int, duration_s: float = 1.0) -> SceneSequence:
    scenes = tuple(pinned(TAU_A if k % 2 == 0 else TAU_B) for k in range(n_scenes))
    return SceneSequence(scenes=scenes, times_s=tuple(duration_s * k for k in range(n_scenes)))


JUMP = float(np.linalg.norm(TAU_B - TAU_A))  # e_k: the carried state is tau_k, the update gives tau_{k+1}


# ---------------------------------------------------------------- T3.tracking


def test_tracking_fails_when_the_layer_holds_still_between_jumps():
    # x0 = tau_0: every iterate is tau_k, so M = 0 while each transition jumps by JUMP
    cert = certificates.check("T3.tracking", TrackingInput(alternating(3), steps_per_interval=4, x0=TAU_A))
    assert cert.quantity("M").value == pytest.approx(0.0, abs=1e-12)
    assert cert.measured == pytest.approx(2 * JUMP, rel=1e-12)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.VERIFIED_FLOAT
    assert cert.quantity("mu_tightest").value is None and cert.counterexample is not None


@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_tracking_existence_reading_crosses_at_L_phi_M_T(factor):
    # one move x0 -> tau_0 in the first sub-interval: M = ||x0 - tau_0|| n / d_0; bound sup = M T
    n, N, T = 4, 2, 2.0
    needed = N * JUMP / (n * T)  # ||x0 - tau_0|| at which M T = sum e_k
    x0 = TAU_A + np.array([factor * needed, 0.0, 0.0])
    cert = certificates.check("T3.tracking", TrackingInput(alternating(3), steps_per_interval=n, x0=x0))
    assert cert.bound == pytest.approx(factor * needed * n * T, rel=1e-9)
    # mu is free: the sum below sup_mu bound = M T holds for mu <= mu* only (INCONCLUSIVE naming mu*);
    # above it, it fails for every mu > 0 (REFUTED).
    holds_somewhere = factor * needed * n * T > N * JUMP
    assert cert.verdict is (Verdict.INCONCLUSIVE if holds_somewhere else Verdict.REFUTED)
    mu_star = cert.quantity("mu_tightest").value
    (mu,) = [c for c in cert.constants if c.name == "mu"]
    assert mu.source == "quantified"
    if holds_somewhere:  # the bound at mu* equals the sum
        assert mu.threshold == pytest.approx(mu_star) and "mu <=" in cert.reason
        M = cert.quantity("M").value
        assert M / mu_star * (1 - math.exp(-mu_star * T)) == pytest.approx(N * JUMP, rel=1e-9)


@pytest.mark.parametrize("n_scenes", [3, 21])
def test_tracking_with_a_fixed_mu_fails_for_long_sequences(n_scenes):
    # the sum grows as N * JUMP, the bound saturates at M/mu
    n, mu = 4, 1.0
    x0 = TAU_A + np.array([1.0, 0.0, 0.0])
    cert = certificates.check("T3.tracking", TrackingInput(alternating(n_scenes), steps_per_interval=n, x0=x0, mu=mu))
    T, M = float(n_scenes - 1), 1.0 * n
    bound = M / mu * (1 - math.exp(-mu * T))
    assert cert.bound == pytest.approx(bound, rel=1e-9)
    assert cert.measured == pytest.approx((n_scenes - 1) * JUMP, rel=1e-9)
    assert cert.verdict is (Verdict.HOLDS if (n_scenes - 1) * JUMP < bound else Verdict.REFUTED)


def test_tracking_on_an_edge_change_uses_the_transition_maps():
    cert = certificates.check("T3.tracking", certificates.claim("T3.tracking").canonical_input())
    assert cert.quantity("L_phi").value == pytest.approx(1.0)  # partial signed permutations
    assert cert.quantity("sum_offsets").value > 0  # the restored diagonal starts at its observed value
    assert cert.verdict in (Verdict.HOLDS, Verdict.REFUTED)


# ---------------------------------------------------------------- T7.adaptation


#: Envelope numbers a user could give (the paper gives none): inside the envelope, so it is met.
ENV = {"delta_G_inf": 0.0, "r_robust": 1.0, "sigma_max": 0.0, "sigma_star": 1.0}


@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_adaptation_crosses_where_tau_outgrows_C(factor):
    # C_k = (1 + g k) C: lhs_0 = g ||tau||, tightest L_C d = g ||C||_F (square: ||C||_F = sqrt 6)
    g = 0.1
    tau = factor * math.sqrt(6.0) * np.array([0.6, -0.8])
    seq = adaptation_sequence(tau=tuple(tau), growth=g)
    cert = certificates.check("T7.adaptation", TrackingInput(seq, envelope=ENV))
    assert cert.quantity("L_C").value == pytest.approx(g * math.sqrt(6.0) / 0.5, rel=1e-9)
    assert cert.measured == pytest.approx(g * (np.linalg.norm(tau) - math.sqrt(6.0)), abs=1e-9)
    # L_PH is free (never defined): above max(L_C, L_tau) the claim is a function of L_context
    assert cert.verdict is (Verdict.HOLDS if factor < 1 else Verdict.INCONCLUSIVE)
    needed = cert.quantity("L_context_needed").value
    assert needed == pytest.approx(g * np.linalg.norm(tau) / 0.5, rel=1e-9)
    # the user's L_context at the tightest L_C decides it
    user = certificates.check("T7.adaptation", TrackingInput(seq, envelope=ENV, L_context=cert.quantity("L_C").value))
    assert user.verdict is (Verdict.HOLDS if factor < 1 else Verdict.REFUTED)
    # without the envelope's numbers the paper's id is undecided, the numbers' verdict in the reason
    bare = certificates.check("T7.adaptation", TrackingInput(seq, L_context=cert.quantity("L_C").value))
    assert bare.verdict is Verdict.INCONCLUSIVE and "robustness_envelope" in bare.reason
    assert ("REFUTED" if factor > 1 else "HOLDS") in bare.reason


def test_adaptation_user_constant_below_the_data_is_assumptions_unmet():
    seq = adaptation_sequence()
    tight = certificates.check("T7.adaptation", TrackingInput(seq)).quantity("L_context_tightest").value
    low = certificates.check("T7.adaptation", TrackingInput(seq, L_context=0.5 * tight))
    assert low.verdict is Verdict.ASSUMPTIONS_UNMET and "constraint_evolution_lipschitz" in low.reason
    high = certificates.check("T7.adaptation", TrackingInput(seq, L_context=100 * tight, envelope=ENV))
    assert high.verdict is Verdict.HOLDS


def test_adaptation_names_the_missing_constant_when_constraints_change():
    seq = certificates.claim("T3.tracking").canonical_input().sequence  # the diagonal comes and goes
    cert = certificates.check("T7.adaptation", TrackingInput(seq))
    assert cert.verdict is Verdict.INCONCLUSIVE and "L_context" in cert.reason


# ---------------------------------------------------------------- T7.context

FLOW = [1.0, 1.0, 0.0, 0.0, -1.0]  # a cycle flow of square(): B1' x = 0, so L1 x = 0


def square(states=None, tau=(0.5, -1.0), x_hat=(1.0, 0.5, -0.25, 0.75, 2.0)) -> Scene:
    return Scene(node_ids=("p", "q", "r", "s"), edges=[("p", "q"), ("q", "r"), ("r", "s"), ("s", "p"), ("p", "r")],
                 states=states, tau=list(tau), x_hat=list(x_hat))


def flow_square(states=None, shift=(0.0, 0.0)) -> Scene:
    """square() with x_hat = FLOW and tau = C FLOW + shift: at x = FLOW every term of L_total is 0 (shift 0)."""
    base = square(x_hat=FLOW)
    tau = base.C.toarray() @ np.array(FLOW) + np.asarray(shift)
    return square(states=states, tau=tuple(tau), x_hat=FLOW)


def test_context_max_instead_of_sum_fails_with_two_moving_terms():
    a = flow_square()
    b = flow_square(states=[[0.0], [0.3], [0.0], [0.0]], shift=(0.2, 0.1))
    cd = context_distance(a, b)
    p, v = cd.d_ph, cd.tau_norm
    assert p > 0 and v > 0
    # the user's L_context = the tightest L_tau (valid: C does not move), the state x_t = FLOW (L_total = 0)
    inp = ContextInput(a, b, delta_s=0.5, L_context=v / 0.5, x_t=FLOW, sigma=0.0, envelope=ENV)
    cert = certificates.check("T7.context", inp)
    assert cert.quantity("L_total_t").value == 0.0
    assert cert.bound == pytest.approx(v, rel=1e-12)
    assert cert.measured == pytest.approx(p + v, rel=1e-12)
    assert cert.verdict is Verdict.REFUTED
    # the same numbers with L_context left free: L_PH is never defined, so no refutation
    free = certificates.check("T7.context", ContextInput(a, b, delta_s=0.5, x_t=FLOW, sigma=0.0, envelope=ENV))
    assert free.verdict is Verdict.INCONCLUSIVE


@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_context_crosses_with_the_loss_term(factor):
    a = flow_square()
    b = flow_square(states=[[0.0], [0.3], [0.0], [0.0]], shift=(0.2, 0.1))
    cd = context_distance(a, b)
    gap = cd.d_ph + cd.c_frobenius  # D - L_context delta with L_context = the tightest L_tau
    inp = ContextInput(a, b, delta_s=0.5, L_context=cd.tau_norm / 0.5, L_total=(factor * gap) ** 2, sigma=0.0,
                       envelope=ENV)
    cert = certificates.check("T7.context", inp)
    assert cert.verdict is (Verdict.HOLDS if factor > 1 else Verdict.REFUTED)


def test_context_an_unattainable_loss_is_assumptions_unmet():
    # the old canonical input: L_total = 0 given for a scene whose composite loss is never that small
    a = square()
    b = a.replace_tau([0.7, -0.9])
    cert = certificates.check("T7.context", ContextInput(a, b, delta_s=0.5, L_total=0.0, sigma=0.0))
    assert cert.quantity("L_total_min").value > 3.0
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET and "L_total_attainable" in cert.reason


def test_context_missing_constants_inconclusive_unless_the_known_terms_suffice():
    a, b = square(), square(tau=(0.7, -0.9))
    v = math.hypot(0.2, 0.1)  # same states and C: D_context = ||dtau||
    tight = certificates.check("T7.context", ContextInput(a, b, delta_s=0.5))
    assert tight.measured == pytest.approx(v, rel=1e-12)
    assert tight.verdict is Verdict.INCONCLUSIVE
    # a larger (valid) L_context: D <= L_context delta, and every free term is >= 0
    for factor in (1.1, 10.0):
        cert = certificates.check("T7.context", ContextInput(a, b, delta_s=0.5, L_context=factor * v / 0.5,
                                                             envelope=ENV))
        assert cert.verdict is Verdict.HOLDS
    low = certificates.check("T7.context", ContextInput(a, b, delta_s=0.5, L_context=0.5 * v / 0.5))
    assert low.verdict is Verdict.ASSUMPTIONS_UNMET


def test_context_probabilistic_term_under_both_readings_of_the_quantile():
    from scipy.stats import norm

    a, b = flow_square(), flow_square(shift=(0.2, 0.1))
    cert = certificates.check("T7.context", ContextInput(a, b, x_t=FLOW, eps_conf=0.05, L_c=2.0, sigma=0.1))
    sub = 2.0 * 0.1 * math.sqrt(2 * math.log(40))
    gauss = norm.ppf(0.95) * math.sqrt(2) * 2.0 * 0.1
    assert cert.quantity("term_probabilistic_high").value == pytest.approx(max(sub, gauss))
    assert cert.quantity("term_probabilistic_low").value == pytest.approx(min(sub, gauss))


# ---------------------------------------------------------------- PH.rate


def one_edge() -> Scene:
    return Scene(node_ids=("a", "b"), edges=[("a", "b")], x_hat=[1.0])


def test_rate_on_one_edge_is_geometric_and_the_certified_constant_is_attained():
    # H = w + L1 = 3, x* = 1/3; eta = 1/4 gives x_k - x* = (1/4)^k (2/3); d_PH(k) = |x_k - x*| (one essential bar)
    cert = certificates.check("PH.rate", RateInput(one_edge(), eta=0.25, iterations=30))
    assert cert.quantity("rho").value == pytest.approx(0.25, rel=1e-12)
    assert cert.quantity("d_PH_first").value == pytest.approx(1 / 6, rel=1e-12)
    assert cert.quantity("fitted_geometric_rate").value == pytest.approx(0.25, rel=1e-6)
    assert abs(cert.quantity("fitted_power_exponent").value + 0.5) > 1  # not the claimed -1/2
    # c = max_k sqrt(k) 4^-k (2/3) is attained at k = 1 and equals the certified c: inside the band
    assert cert.measured == pytest.approx(cert.bound, rel=1e-12)
    assert cert.verdict is Verdict.INCONCLUSIVE


def test_rate_upper_bound_holds_with_room_on_a_cycle_scene():
    cert = certificates.check("PH.rate", certificates.claim("PH.rate").canonical_input())
    assert cert.verdict is Verdict.HOLDS
    assert cert.quantity("stability_violation").value <= 1e-12  # d_PH <= ||x_k - x*||_inf
    assert cert.measured <= cert.bound


def test_rate_step_outside_the_range_is_undecided_for_the_paper_and_unmet_for_the_reading():
    # 2/(L+||L1||) = 2/3 < eta: the paper's "any eta > 0" holds, but a finite run cannot decide the rate
    cert = certificates.check("PH.rate", RateInput(one_edge(), eta=1.0, iterations=10))
    assert cert.verdict is Verdict.INCONCLUSIVE
    assert {a.name: a.holds for a in cert.assumptions}["gradient_descent_eta_positive"] is True
    corrected = certificates.check("PH.rate.corrected", RateInput(one_edge(), eta=1.0, iterations=10))
    assert corrected.verdict is Verdict.ASSUMPTIONS_UNMET


# ---------------------------------------------------------------- replay, injected failures, bad input


@pytest.mark.parametrize("claim_id", IDS)
def test_canonical_certificates_replay(claim_id):
    cert = certificates.check(claim_id, certificates.claim(claim_id).canonical_input())
    again = certificates.replay(cert.to_dict())
    assert again.verdict is cert.verdict and again.measured == cert.measured and again.bound == cert.bound


@pytest.mark.parametrize("claim_id", ["T3.tracking", "T7.adaptation"])
def test_an_infeasible_layer_run_is_inconclusive(claim_id, monkeypatch):
    real = dc._iterate

    def drifting(program, x0, n):
        return real(program, x0, n) + 1e-3  # iterates off the constraint set
    monkeypatch.setattr(dc, "_iterate", drifting)
    seq = alternating(3) if claim_id == "T3.tracking" else adaptation_sequence()
    cert = certificates.check(claim_id, TrackingInput(seq, steps_per_interval=3, x0=None if claim_id != "T3.tracking"
                                                      else TAU_A))
    assert cert.verdict is Verdict.INCONCLUSIVE and "inaccurate" in cert.reason


def test_an_inaccurate_fixed_point_makes_rate_inconclusive(monkeypatch):
    real = dc.fixed_point

    def wrong(program, *, tolerance):
        x, _ = real(program, tolerance=tolerance)
        return x + 1e-2, dc.onn.own_record("fixed point", "injected", accurate=False,
                                           residuals={"fixed_point_residual": 1e-2})

    monkeypatch.setattr(dc, "fixed_point", wrong)
    cert = certificates.check("PH.rate", certificates.claim("PH.rate").canonical_input())
    assert cert.verdict is Verdict.INCONCLUSIVE and "inaccurate" in cert.reason


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: TrackingInput("not a sequence"), "sequence"),
        (lambda: TrackingInput(SceneSequence(scenes=(pinned(TAU_A),), times_s=(0.0,))), "at least 2 scenes"),
        (lambda: TrackingInput(alternating(3), steps_per_interval=0), "steps_per_interval"),
        (lambda: TrackingInput(alternating(3), mu=-1.0), "mu"),
        (lambda: TrackingInput(alternating(3), mu="fast"), "mu"),
        (lambda: TrackingInput(alternating(3), x0=[1.0, 2.0]), "x0"),
        (lambda: TrackingInput(alternating(3), L_context=float("nan")), "L_context"),
        (lambda: ContextInput(square(), square(), delta_s=0.0), "delta_s"),
        (lambda: ContextInput(square(), square(), eps_conf=1.5), "eps_conf"),
        (lambda: ContextInput(square(), "b"), "scene_t_delta"),
        (lambda: RateInput(square(), iterations=1), "iterations"),
        (lambda: RateInput(square(), eta=float("inf")), "eta"),
    ],
)
def test_bad_inputs_raise_naming_the_field(build, match):
    with pytest.raises(ClaimInputError, match=match):
        build()


def test_from_user_builds_a_short_sequence_of_the_users_scene():
    scene = square()
    inp = certificates.claim("T3.tracking").from_user(scene=scene)
    assert isinstance(inp, TrackingInput) and len(inp.sequence) == 3
    assert inp.sequence.scenes[2].n_edges == scene.n_edges - 1  # a cycle edge removed
    assert certificates.claim("T7.context").from_user(scene=scene).scene_t is scene
    assert certificates.claim("PH.rate").from_user(scene=scene).scene is scene
    assert certificates.claim("T3.tracking").from_user(design=object()) is None


# ---------------------------------------------------------------- properties over the strategies

from hypothesis import given, settings  # noqa: E402


@settings(max_examples=10, deadline=None)
@given(certificates.claim("T3.tracking").strategy())
def test_tracking_tightest_mu_makes_the_bound_equal_the_sum(inp):
    cert = certificates.check("T3.tracking", inp)
    total, M, T = cert.measured, cert.quantity("M").value, cert.quantity("T").value
    L = cert.quantity("L_phi").value
    mu_star = cert.quantity("mu_tightest").value
    assert (mu_star is None) == (total > 0 and not total < L * M * T)  # some mu works iff sum < sup_mu bound
    if mu_star is not None and math.isfinite(mu_star) and mu_star > 0:
        assert L * M / mu_star * -math.expm1(-mu_star * T) == pytest.approx(total, rel=1e-8)
    if cert.verdict is Verdict.HOLDS:
        assert total < cert.bound


@settings(max_examples=10, deadline=None)
@given(certificates.claim("T7.context").strategy())
def test_context_distance_is_at_most_three_times_the_tightest_term(inp):
    cert = certificates.check("T7.context", inp)
    terms = [cert.quantity(n).value for n in ("d_PH", "C_frobenius", "tau_norm")]
    assert cert.measured == pytest.approx(sum(terms), rel=1e-12, abs=1e-15)
    tight = max(cert.quantity(n).value for n in ("L_C_tightest", "L_tau_tightest", "L_PH_difference_quotient"))
    assert cert.measured <= 3 * tight * inp.delta_s * (1 + 1e-12) + 1e-15


@settings(max_examples=10, deadline=None)
@given(certificates.claim("PH.rate").strategy())
def test_rate_run_never_exceeds_the_certified_constant(inp):
    cert = certificates.check("PH.rate", inp)
    if cert.verdict is Verdict.ASSUMPTIONS_UNMET:
        return
    assert cert.quantity("stability_violation").value <= 1e-12  # bottleneck stability
    assert cert.measured <= cert.bound * (1 + 1e-9) + 1e-12
    assert cert.verdict is not Verdict.REFUTED


def test_context_on_different_edge_sets_is_assumptions_unmet():
    a = square()
    b = Scene(node_ids=("p", "q", "r", "s"), edges=[("p", "q"), ("q", "r"), ("r", "s"), ("s", "p")], tau=[0.5],
              x_hat=[1.0, 0.5, -0.25, 0.75])
    cert = certificates.check("T7.context", ContextInput(a, b, L_total=0.0, sigma=0.0))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET and "same_constraint_space" in cert.reason


def test_rate_recheck_confirms_a_violation_in_ball_arithmetic(monkeypatch):
    # a fixed point off by 0.05 but (wrongly) judged accurate: d_PH(k) -> 0.05, so sqrt(k) d_PH(k) grows past
    # the certified constant; the recheck recomputes that comparison from the run in ball arithmetic
    real = dc.fixed_point

    def shifted(program, *, tolerance):
        x, record = real(program, tolerance=tolerance)
        return x + 0.05, record

    monkeypatch.setattr(dc, "fixed_point", shifted)
    cert = certificates.check("PH.rate", RateInput(one_edge(), eta=0.25, iterations=60))
    assert cert.measured > cert.bound
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.VERIFIED_FLOAT


def test_corrected_rate_is_linear_and_attained_on_one_edge():
    # d_PH(k) = (1/4)^(k-1) |x_1 - x*| exactly: measured ratio == ||x_1 - x*|| = 1/6
    cert = certificates.check("PH.rate.corrected", RateInput(one_edge(), eta=0.25, iterations=30))
    # (rounding in x_k is amplified by rho^-(k-1) on the last iterates above rounding)
    assert cert.bound == pytest.approx(1 / 6, rel=1e-12) and cert.measured == pytest.approx(1 / 6, rel=1e-5)
    assert cert.verdict is Verdict.INCONCLUSIVE
    cycle = certificates.check("PH.rate.corrected", certificates.claim("PH.rate").canonical_input())
    assert cycle.verdict is Verdict.HOLDS


def test_corrected_rate_recheck_confirms_a_violation(monkeypatch):
    real = dc.fixed_point

    def shifted(program, *, tolerance):
        x, record = real(program, tolerance=tolerance)
        return x + 0.05, record

    monkeypatch.setattr(dc, "fixed_point", shifted)
    cert = certificates.check("PH.rate.corrected", RateInput(one_edge(), eta=0.25, iterations=20))
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.VERIFIED_FLOAT


def test_rate_and_corrected_rate_compute_their_own_statements_on_the_same_input():
    # One edge, eta = 0.02: H = 3, rho = 1 - 3 eta = 0.94, x_k - x* = 0.94^k (2/3) and d_PH(k) = |x_k - x*|
    # (closed form). PH.rate's tightest c is max_k sqrt(k) d_PH(k); the corrected ratio d_PH(k)/rho^(k-1)
    # is the constant 0.94 (2/3).
    inp = RateInput(one_edge(), eta=0.02, iterations=60)
    plain = certificates.check("PH.rate", inp)
    corrected = certificates.check("PH.rate.corrected", inp)
    ks = np.arange(1, 61)
    assert plain.measured == pytest.approx(float(np.max(np.sqrt(ks) * 0.94 ** ks * 2 / 3)), rel=1e-9)
    assert corrected.measured == pytest.approx(0.94 * 2 / 3, rel=1e-6)
    assert corrected.bound == pytest.approx(0.94 * 2 / 3, rel=1e-12)
    assert plain.measured > 1.5 * corrected.measured
    claim = certificates.claim("PH.rate.corrected")
    assert claim.reading_of == "PH.rate" and claim.relaxes == ("gradient_descent_eta_positive",)
