"""What a recheck's answer means (certificates.core.decide): True confirms a float violation, False
("ran and did not confirm") makes the certificate INCONCLUSIVE, None ("no recheck exists on this
input") leaves it REFUTED at the float rigor. A recheck that was carried out and decided nothing (a
ball that straddles, an exact step that fails, a witness search that finds none) must answer False.

Each test forces one such path on an input whose float computation says violated (the claim's
canonical input, or a closed-form one) by monkeypatching the exact sub-step, and asserts the
INCONCLUSIVE "does not confirm"; with None there, the same input said REFUTED "the recheck was not
possible". The budget cases (no recheck at this size) stay REFUTED and name the size and budget.
"""

from __future__ import annotations

import math

import flint
import numpy as np
import pytest

import certificates
import certificates.exact as exact
from certificates import Rigor, Verdict
from certificates.catalog import _control_common as cc
from certificates.catalog import _onn_common as onn
from certificates.catalog import _topology_common as tc
from certificates.catalog import control, onn_connection, onn_penalty, ortsf_predictor
from certificates.catalog.context import ContextInput, adaptation_sequence
from certificates.catalog.ph_rate import RateInput
from certificates.catalog.tracking import TrackingInput
from certificates.errors import ExactArithmeticError
from onnverify import Scene, SceneSequence
from onnverify.topology import context_distance


def canonical(claim_id: str):
    return certificates.check(claim_id, certificates.claim(claim_id).canonical_input())


def assert_not_confirmed(cert) -> None:
    assert cert.verdict is Verdict.INCONCLUSIVE, cert.reason
    assert "does not confirm" in cert.reason and "not possible" not in cert.reason


def straddling(monkeypatch) -> None:
    """Every ball comparison straddles (as at a too-low precision, or with inputs too wide)."""
    monkeypatch.setattr(exact, "compare", lambda *a, **k: None)


def failing_exact_step(monkeypatch) -> None:
    """The exact computation inside recheck_violation raises (as an exactly singular system does)."""

    def fail(*a, **k):
        raise ExactArithmeticError("matrix: exactly singular (forced by the test)", field="matrix")

    monkeypatch.setattr(exact, "compare", fail)


# ------------------------------------------------------------------ ball rechecks (T3, T7, PH.rate)

ENV = {"delta_G_inf": 0.0, "r_robust": 1.0, "sigma_max": 0.0, "sigma_star": 1.0}
TAU_A, TAU_B = np.array([1.0, 2.0, 3.0]), np.array([1.5, 2.0, 2.0])


def alternating(n_scenes: int) -> SceneSequence:
    """C = I, so the layer reaches tau in one step: every transition jumps by ||tau_B - tau_A||."""
    scenes = tuple(Scene(node_ids=("a", "b", "c"), edges=[("a", "b"), ("b", "c"), ("c", "a")], C=np.eye(3),
                         tau=TAU_A if k % 2 == 0 else TAU_B, x_hat=[0.0, 0.0, 0.0]) for k in range(n_scenes))
    return SceneSequence(scenes=scenes, times_s=tuple(float(k) for k in range(n_scenes)))


def test_tracking_ball_recheck_that_straddles_does_not_confirm(monkeypatch):
    inp = TrackingInput(alternating(3), steps_per_interval=4, x0=TAU_A)
    assert certificates.check("T3.tracking", inp).verdict is Verdict.REFUTED  # confirmed in balls
    straddling(monkeypatch)
    assert_not_confirmed(certificates.check("T3.tracking", inp))


def adaptation_input() -> TrackingInput:
    # C_k = (1 + g k) C with ||tau|| = 1.1 ||C||_F: fails at the tightest L_C (test_claims_dynamics)
    seq = adaptation_sequence(tau=tuple(1.1 * math.sqrt(6.0) * np.array([0.6, -0.8])), growth=0.1)
    L_C = certificates.check("T7.adaptation", TrackingInput(seq, envelope=ENV)).quantity("L_C").value
    return TrackingInput(seq, envelope=ENV, L_context=L_C)


def test_adaptation_is_confirmed_in_balls_with_a_zero_residual():
    # the iterate before the jump is feasible: its residual ball contains 0, and its norm (the sqrt of a
    # sum of squares reaching below 0) was NaN, so the recheck never decided and the REFUTED rested on
    # the float alone ("not possible")
    cert = certificates.check("T7.adaptation", adaptation_input())
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.VERIFIED_FLOAT
    assert "confirmed" in cert.reason


def test_arb_norm_of_a_difference_that_is_zero_up_to_rounding_is_finite():
    from certificates.catalog._dynamics_common import arb_diff_norm

    r = flint.arb(0, 4.45e-16)  # a residual zero up to rounding
    norm = arb_diff_norm([r, flint.arb(3)], [0, flint.arb(-1)])
    assert norm.is_finite() and norm.contains(4) and not norm.contains(3.99)
    assert arb_diff_norm([r], [0]).is_finite()


def test_adaptation_ball_recheck_that_straddles_does_not_confirm(monkeypatch):
    inp = adaptation_input()
    straddling(monkeypatch)
    assert_not_confirmed(certificates.check("T7.adaptation", inp))


FLOW = [1.0, 1.0, 0.0, 0.0, -1.0]


def flow_square(states=None, shift=(0.0, 0.0)) -> Scene:
    base = Scene(node_ids=("p", "q", "r", "s"), edges=[("p", "q"), ("q", "r"), ("r", "s"), ("s", "p"), ("p", "r")],
                 tau=[0.5, -1.0], x_hat=FLOW)
    tau = base.C.toarray() @ np.array(FLOW) + np.asarray(shift)
    return Scene(node_ids=base.node_ids, edges=[("p", "q"), ("q", "r"), ("r", "s"), ("s", "p"), ("p", "r")],
                 states=states, tau=list(tau), x_hat=FLOW)


def test_context_ball_recheck_that_straddles_does_not_confirm(monkeypatch):
    # max instead of sum: D = d_PH + ||dtau|| against the bound ||dtau|| (L_total = 0 at x = FLOW)
    a, b = flow_square(), flow_square(states=[[0.0], [0.3], [0.0], [0.0]], shift=(0.2, 0.1))
    inp = ContextInput(a, b, delta_s=0.5, L_context=context_distance(a, b).tau_norm / 0.5, x_t=FLOW, sigma=0.0,
                       envelope=ENV)
    assert certificates.check("T7.context", inp).verdict is Verdict.REFUTED
    straddling(monkeypatch)
    cert = certificates.check("T7.context", inp)
    assert_not_confirmed(cert)
    assert "strongest admissible" not in cert.reason  # not the free-constants wording: every constant is given


@pytest.mark.parametrize("claim_id", ["PH.rate", "PH.rate.corrected"])
def test_rate_ball_recheck_that_straddles_does_not_confirm(claim_id, monkeypatch):
    import onnverify.topology.diagram_distance as dd

    real = dd.ph_distance
    monkeypatch.setattr(dd, "ph_distance", lambda a, b: 10.0 * real(a, b) + 1.0)  # a float d_PH far too large
    straddling(monkeypatch)
    assert_not_confirmed(canonical(claim_id))


# ------------------------------------------------------------------ T4.robustness_radius


def test_robustness_radius_witness_search_that_finds_no_root_does_not_confirm(monkeypatch):
    assert canonical("T4.robustness_radius").rigor is Rigor.EXACT  # refuted by a certified Delta G
    monkeypatch.setattr(cc, "unstable_witness", lambda design, delay_s: (False, Rigor.EXACT, "forced"))
    assert_not_confirmed(canonical("T4.robustness_radius"))


def test_robustness_radius_bound_that_cannot_be_re_proved_does_not_confirm(monkeypatch):
    monkeypatch.setattr(control, "_bound_balls", lambda design: (None, None, None, None, None))
    assert_not_confirmed(canonical("T4.robustness_radius"))


def test_robustness_radius_unstable_nominal_without_a_certified_root_does_not_confirm(monkeypatch):
    d = control.third_order_lag(10.0, 2.0, delay_s=0.5)  # delay margin 0.154 s < 0.5 s: Delta G = 0 refutes
    assert certificates.check("T4.robustness_radius", d).rigor is Rigor.EXACT
    monkeypatch.setattr(cc, "unstable_witness", lambda design, delay_s: (False, Rigor.EXACT, "forced"))
    assert_not_confirmed(certificates.check("T4.robustness_radius", d))


# ------------------------------------------------------------------ exact rechecks (T2, T5, T6)


@pytest.mark.parametrize("claim_id", ["T2.sensitivity", "T2.gauge_invariance", "T5.infeasible.least_violation",
                                      "T6.continuity.rank_change"])
def test_exact_recheck_whose_exact_step_fails_does_not_confirm(claim_id, monkeypatch):
    assert canonical(claim_id).rigor is Rigor.EXACT
    failing_exact_step(monkeypatch)
    assert_not_confirmed(canonical(claim_id))


def test_sensitivity_without_a_certified_sigma_min_does_not_confirm(monkeypatch):
    def uncertified(K, A):
        raise ExactArithmeticError("smallest singular value not certified > 0", field="K")

    monkeypatch.setattr(onn_connection, "_exact_kappa_sq_upper", uncertified)
    assert_not_confirmed(canonical("T2.sensitivity"))


def test_least_violation_with_tau_exactly_in_range_does_not_confirm(monkeypatch):
    # the float says infeasible; the exact least-violation residual is 0: the violation is not real
    monkeypatch.setattr(onn, "frac_dot", lambda u, v: 0)
    assert_not_confirmed(canonical("T5.infeasible.least_violation"))


def test_exact_penalty_with_a_singular_exact_kkt_system_does_not_confirm(monkeypatch):
    real = onn_penalty._Data.penalty_solve

    def off(self, rho, **kw):  # an accurate-looking penalty minimizer away from x_c: a float violation
        x, record = real(self, rho, **kw)
        return np.asarray(x) + 1.0, record

    def singular(data):
        raise ExactArithmeticError("matrix: exactly singular (forced by the test)", field="matrix")

    monkeypatch.setattr(onn_penalty._Data, "penalty_solve", off)
    monkeypatch.setattr(onn_penalty, "_exact_multiplier_norm_sq", singular)
    assert_not_confirmed(canonical("T5.exact_penalty"))


@pytest.mark.parametrize("claim_id, unknowns", [("T2.sensitivity", "rows"), ("T6.continuity.rank_change", "unknowns")])
def test_over_the_exact_budget_stays_refuted_at_float_rigor_naming_size_and_budget(claim_id, unknowns, monkeypatch):
    monkeypatch.setattr(onn, "EXACT_MAX", 0)
    cert = canonical(claim_id)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is not Rigor.EXACT
    assert "no exact recheck" in cert.reason and f"{unknowns}, over the exact budget of 0" in cert.reason
    assert "not possible" not in cert.reason


def test_loss_bound_over_the_matcher_budget_names_it(monkeypatch):
    monkeypatch.setattr(tc, "EXACT_MAX_POINTS", 0)
    cert = canonical("PH.loss_bound")
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.NUMERICAL
    assert "rational matcher's budget of 0" in cert.reason and "not possible" not in cert.reason


# ------------------------------------------------------------------ decisive rechecks (None: INCONCLUSIVE)


def test_prediction_error_undecided_in_balls_says_so(monkeypatch):
    assert canonical("ORTSF.prediction_error").verdict is Verdict.REFUTED
    monkeypatch.setattr(ortsf_predictor, "decide_exactly", lambda error, bound: (None, Rigor.VERIFIED_FLOAT))
    cert = canonical("ORTSF.prediction_error")
    assert cert.verdict is Verdict.INCONCLUSIVE
    bits = max(ortsf_predictor._BALL_PRECISIONS)
    assert f"could not separate the error from the bound at up to {bits} bits" in cert.reason
    assert "not possible" not in cert.reason


def test_confidence_constants_one_proved_gap_refutes_whatever_another_level_says(monkeypatch):
    inp = certificates.claim("PH.confidence_constants").canonical_input()
    real = tc.arb_of

    def wide_second(value):  # the second level's stated decimal as a ball too wide to decide anything
        return flint.arb(3.03, 10.0) if value == inp.stated[1] else real(value)

    monkeypatch.setattr(tc, "arb_of", wide_second)
    cert = certificates.check("PH.confidence_constants", inp)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT


def test_delay_bound_undecided_certified_recheck_names_what_stopped_it(monkeypatch):
    assert canonical("T4.delay_bound").verdict is Verdict.REFUTED
    monkeypatch.setattr(cc, "unstable_witness", lambda design, delay_s: (False, Rigor.EXACT, "no root enclosed (forced)"))
    cert = canonical("T4.delay_bound")
    assert cert.verdict is Verdict.INCONCLUSIVE
    assert "the certified recheck is undecided: no root enclosed (forced)" in cert.reason
    assert "not possible" not in cert.reason


# ------------------------------------------------------------------ decisive rechecks name what stopped them


def test_bottleneck_equality_over_the_matcher_budget_names_size_and_budget(monkeypatch):
    """d_B = ||f - g||_inf exactly (a constant shift): inside the band, the decisive rational matcher
    decides HOLDS exactly; over its budget the certificate is INCONCLUSIVE and says why."""
    import dataclasses

    inp = certificates.claim("PH.bottleneck").canonical_input()
    shift = dataclasses.replace(inp, g=np.asarray(inp.f, dtype=float) + 0.5)
    exact_cert = certificates.check("PH.bottleneck", shift)
    assert exact_cert.verdict is Verdict.HOLDS and exact_cert.rigor is Rigor.EXACT
    monkeypatch.setattr(tc, "EXACT_MAX_POINTS", 0)
    cert = certificates.check("PH.bottleneck", shift)
    assert cert.verdict is Verdict.INCONCLUSIVE, cert.reason
    assert "over the rational matcher's budget of 0" in cert.reason and "not possible" not in cert.reason


def test_confidence_constants_undecided_balls_say_so(monkeypatch):
    """Every level's gap straddles half a unit (no gap proved above it): INCONCLUSIVE, in the
    recheck's words."""
    monkeypatch.setattr(tc, "arb_of", lambda value: flint.arb(float(value), 10.0))
    cert = canonical("PH.confidence_constants")
    assert cert.verdict is Verdict.INCONCLUSIVE, cert.reason
    assert "could not separate a level's gap from half a unit" in cert.reason
    assert "not possible" not in cert.reason
