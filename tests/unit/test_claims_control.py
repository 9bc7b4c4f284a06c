"""Control claims (certificates/claims/control.py): both sides of each bound, crossings, replay,
injected failures. Expected outcomes come from closed forms computed here, never from a table."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

import certificates
from certificates.claims import _control_common as cc
from certificates.claims.control import PAPER_DELAY_EXAMPLE, DelayExample
from certificates.core import Rigor, Verdict
from certificates.errors import ClaimInputError
from onnverify.ortsf import LoopDesign, design_lead, paper_lead_comp

IDS = ["T4.delay_bound", "T4.robustness_radius", "PM.delay", "PM.compensated", "PM.lead_sign", "ORTSF.causal", "P.delay_example"]


def third_order(w0: float, k: float = 2.0, delay_s: float = 0.0) -> LoopDesign:
    """k / (s/w0 + 1)^3: gamma = 8/k, ||G|| = 1, crossover w = w0 sqrt(k^(2/3) - 1)."""
    return LoopDesign(ct.tf([1.0], [1 / w0**3, 3 / w0**2, 3 / w0, 1.0]), k, delay_s=delay_s)


def third_order_delay_margin(w0: float, k: float = 2.0) -> float:
    x = math.sqrt(k ** (2 / 3) - 1)
    return (math.pi - 3 * math.atan(x)) / (x * w0)


# ---------------------------------------------------------------- T4.delay_bound


@pytest.mark.parametrize(("w0", "verdict"), [(2.0, Verdict.HOLDS), (2.5, Verdict.REFUTED), (10.0, Verdict.REFUTED)])
def test_delay_bound_both_sides_of_time_scaling(w0, verdict):
    # dt_max = ln(gamma)/(K_c ||G||) = ln(4)/2 whatever w0; the true margin scales as 1/w0
    cert = certificates.check("T4.delay_bound", third_order(w0))
    assert cert.quantity("dt_max_claimed").value == pytest.approx(math.log(4) / 2, rel=1e-12)
    assert cert.quantity("delay_margin_exact").value == pytest.approx(third_order_delay_margin(w0), rel=1e-10)
    expected = Verdict.HOLDS if math.log(4) / 2 < third_order_delay_margin(w0) else Verdict.REFUTED
    assert cert.verdict is expected is verdict
    if verdict is Verdict.REFUTED:
        assert cert.rigor is Rigor.EXACT and cert.counterexample is not None


def test_delay_bound_verdict_changes_where_the_bound_meets_the_margin():
    w_star = third_order_delay_margin(1.0) / (math.log(4) / 2)  # dt_max = DM here
    assert certificates.check("T4.delay_bound", third_order(0.98 * w_star)).verdict is Verdict.HOLDS
    assert certificates.check("T4.delay_bound", third_order(1.02 * w_star)).verdict is Verdict.REFUTED


def test_delay_bound_infinite_gain_margin_claims_every_delay():
    # first-order loop: no phase crossover (gamma = inf), so dt_max = inf, but |L(0)| = 2 > 1 gives DM = pi*2/3/sqrt(3)
    cert = certificates.check("T4.delay_bound", LoopDesign(ct.tf([1.0], [1.0, 1.0]), 2.0))
    assert cert.verdict is Verdict.REFUTED and cert.units.startswith("closed-loop RHP roots")
    assert cert.quantity("delay_margin_exact").value == pytest.approx((2 * math.pi / 3) / math.sqrt(3), rel=1e-10)


def test_delay_bound_on_an_integrating_plant_is_assumptions_unmet():
    cert = certificates.check("T4.delay_bound", cc.servo_design())
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET and "plant_in_Hinf" in cert.reason


def test_delay_bound_paper_numbers_hold_by_small_gain():
    cert = certificates.check("T4.delay_bound", cc.paper_numbers_design())
    assert cert.quantity("gamma").value == pytest.approx(2.5, rel=1e-9)
    assert cert.quantity("K_c").value == pytest.approx(1.2) and cert.quantity("Hinf_G").value == pytest.approx(0.8)
    assert math.isinf(cert.quantity("delay_margin_exact").value)  # K_c ||G|| = 0.96 < 1
    assert cert.verdict is Verdict.HOLDS


def test_refutation_without_a_proof_is_inconclusive(monkeypatch):
    monkeypatch.setattr(cc, "certified_rhp_root", lambda *a, **k: (None, 0j))
    cert = certificates.check("T4.delay_bound", third_order(10.0))
    assert cert.verdict is Verdict.INCONCLUSIVE


def test_failed_analysis_is_inconclusive(monkeypatch):
    import onnverify.ortsf as ortsf

    def broken(*args, **kwargs):
        raise ArithmeticError("injected failure")

    monkeypatch.setattr(ortsf, "analyze_loop", broken)
    for cid in ("T4.delay_bound", "PM.delay", "PM.compensated"):
        inp = certificates.claim(cid).canonical_input()
        cert = certificates.check(cid, inp)
        assert cert.verdict is Verdict.INCONCLUSIVE and "injected" in cert.reason


# ---------------------------------------------------------------- T4.robustness_radius


def test_robustness_radius_both_sides():
    # L = 0.5/(s+1)^3: gamma = 16, K_c = 0.5, ||G|| = 1, |L| <= 1/2, so by the triangle inequality
    # r_true = 1/sup|C/(1+L)| >= (1 - 1/2)/0.5 = 1, and r_true <= |1 + L(0)|/C(0) = 3
    small = certificates.check("T4.robustness_radius", third_order(1.0, 0.5, delay_s=10.0))
    assert small.quantity("r_robust_claimed").value == pytest.approx(math.log(16) / (0.5 * 10.0))
    assert 1.0 - 1e-9 <= small.quantity("r_true").value <= 3.0 + 1e-9
    assert math.log(16) / 5.0 < 1.0 and small.verdict is Verdict.HOLDS
    big = certificates.check("T4.robustness_radius", third_order(1.0, 0.5, delay_s=1.0))
    assert math.log(16) / 0.5 > 3.0 and big.verdict is Verdict.REFUTED and big.rigor is Rigor.EXACT


def test_robustness_radius_needs_a_delay():
    cert = certificates.check("T4.robustness_radius", third_order(1.0, 0.5, delay_s=0.0))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET and "positive_delay" in cert.reason


# ---------------------------------------------------------------- PM.delay


def multi_crossover(delay_s: float) -> LoopDesign:
    k, p, wr, zd, zn = 4.7, 2.7, 5.9, 0.2, 0.03
    plant = ct.tf([k], [1 / p, 1]) * ct.tf([1, 2 * zn * wr, wr * wr], [1, 2 * zd * wr, wr * wr])
    return LoopDesign(plant, delay_s=delay_s)


def test_pm_delay_single_crossover_holds_with_f_c_in_hz():
    d = LoopDesign(ct.tf([1], [1, 1, 0]), delay_s=0.5)
    cert = certificates.check("PM.delay", d)
    w = math.sqrt((math.sqrt(5) - 1) / 2)
    expected = 90 - math.degrees(math.atan(w)) - 360 * (w / (2 * math.pi)) * 0.5
    assert cert.verdict is Verdict.HOLDS and cert.measured == pytest.approx(expected, abs=1e-9)
    assert cert.quantity("phi_eff_formula_fc_in_rad_s").value < expected - 100  # wrong units are far off


@pytest.mark.parametrize(("dt", "verdict"), [(0.05, Verdict.HOLDS), (0.15, Verdict.REFUTED)])
def test_pm_delay_multi_crossover_crossing(dt, verdict):
    d = multi_crossover(dt)
    cert = certificates.check("PM.delay", d)
    from onnverify.ortsf import analyze_loop

    a = analyze_loop(d.with_delay(0.0))
    # independent: 180 + angle of L0(jw_i), unwrapped relative to the crossover's branch, minus w_i dt
    pms = [pm - math.degrees(w * dt) for pm, w in zip(a.design_phase_margins_deg, a.gain_crossovers_rad_s)]
    L = d.frequency_response(np.asarray(a.gain_crossovers_rad_s), delay_s=0.0)
    assert np.allclose(np.mod(np.degrees(np.angle(L)) + 180.0, 360.0), np.mod(a.design_phase_margins_deg, 360.0), atol=1e-8)
    j = int(np.argmin(a.design_phase_margins_deg))
    assert cert.bound == pytest.approx(pms[j]) and cert.measured == pytest.approx(min(pms))
    assert cert.verdict is verdict
    if verdict is Verdict.REFUTED:
        assert cert.rigor is Rigor.EXACT


# ---------------------------------------------------------------- PM.compensated


@pytest.mark.parametrize(("gain", "verdict"), [(1.0, Verdict.HOLDS), (1.5, Verdict.REFUTED)])
def test_pm_compensated_unit_gain_lead_keeps_the_crossover(gain, verdict):
    plant = ct.tf([1], [1, 1, 0])
    w = math.sqrt((math.sqrt(5) - 1) / 2)
    lead = design_lead(25.0, w)  # |C_delay(jw)| = 1 at the crossover: the formula is exact
    comp = ct.tf([gain], [1]) * lead.transfer_function
    d = LoopDesign(plant, 1.0, comp, delay_s=0.3)
    cert = certificates.check("PM.compensated", d)
    expected = 90 - math.degrees(math.atan(w)) - 360 * w / (2 * math.pi) * 0.3 + 25.0
    assert cert.bound == pytest.approx(expected, abs=1e-8)
    assert cert.verdict is verdict


def test_pm_compensated_needs_a_compensator():
    d = LoopDesign(ct.tf([1], [1, 1, 0]))
    assert certificates.claim("PM.compensated").from_user(design=d) is None
    assert certificates.check("PM.compensated", d).verdict is Verdict.ASSUMPTIONS_UNMET


# ---------------------------------------------------------------- PM.lead_sign


def test_lead_sign_in_the_stated_range_lags():
    d = cc.servo_design().with_compensator(paper_lead_comp(1.2, 0.5, 0.1).transfer_function)
    cert = certificates.check("PM.lead_sign", d)
    assert cert.measured == pytest.approx(math.degrees(math.asin(-1 / 3)))
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT


def test_lead_sign_verdict_changes_at_alpha_one():
    base = cc.servo_design()
    below = certificates.check("PM.lead_sign", base.with_compensator(ct.tf([0.99 * 0.1, 1], [0.1, 1])))
    above = certificates.check("PM.lead_sign", base.with_compensator(ct.tf([1.01 * 0.1, 1], [0.1, 1])))
    assert below.verdict is Verdict.REFUTED
    assert above.verdict is Verdict.ASSUMPTIONS_UNMET and "alpha_range" in above.reason


# ---------------------------------------------------------------- ORTSF.causal


@pytest.mark.parametrize(
    ("plant", "dt", "violations"),
    [(ct.tf([1], [1, 1]), 0.1, 2), (ct.tf([1, 2], [1, 1]), 0.01, 1), (ct.tf([1, 2], [1, 1]), 0.0, 0)],
)
def test_modified_smith_realizability(plant, dt, violations):
    cert = certificates.check("ORTSF.causal", LoopDesign(plant, 0.5, delay_s=dt))
    assert cert.measured == violations
    assert cert.verdict is (Verdict.HOLDS if violations == 0 else Verdict.REFUTED)


# ---------------------------------------------------------------- P.delay_example


def test_delay_example_paper_figures_are_inconsistent():
    cert = certificates.check("P.delay_example", PAPER_DELAY_EXAMPLE)
    formula_ms = 1e3 * math.log(2.5) / 0.96
    assert cert.quantity("computed_theory_ms").value == pytest.approx(formula_ms)
    assert abs(formula_ms - 55.0) > 0.5 and cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT
    assert cert.quantity("small_gain_product").value < 1


def test_delay_example_consistent_figures_hold_and_bad_arithmetic_fails():
    good = {**PAPER_DELAY_EXAMPLE.to_dict(), "theory_ms": float(round(1e3 * math.log(2.5) / 0.96))}
    assert certificates.check("P.delay_example", DelayExample(**good)).verdict is Verdict.HOLDS
    bad = {**good, "stated_numerator": 0.95}
    assert certificates.check("P.delay_example", DelayExample(**bad)).verdict is Verdict.REFUTED
    with pytest.raises(ClaimInputError, match="gamma"):
        DelayExample(**{**good, "gamma": 0.5})


# ---------------------------------------------------------------- replay, from_user, plots


@pytest.mark.parametrize("cid", IDS)
def test_replay_reproduces_the_certificate(cid):
    cert = certificates.check(cid, certificates.claim(cid).canonical_input())
    again = certificates.replay(cert.to_dict())
    assert again.verdict is cert.verdict and again.measured == cert.measured and again.bound == cert.bound


def test_from_user_and_plots():
    d = cc.servo_design()
    assert certificates.claim("T4.delay_bound").from_user(design=d) is d
    assert certificates.claim("P.delay_example").from_user(design=d) is None
    assert certificates.claim("PM.lead_sign").from_user(design=d) is d  # first-order compensator
    cert = certificates.check("PM.delay", d)
    kinds = {p["type"] for p in cert.artifacts["plots"]}
    assert kinds == {"nyquist", "bode"}
    for p in cert.artifacts["plots"]:
        n = sum(len(v) for v in p.values() if isinstance(v, list))
        assert 0 < n <= 2000


def test_lead_sign_corrected_holds_above_one_and_is_unmet_below():
    base = cc.servo_design()
    above = certificates.check("PM.lead_sign.corrected", base.with_compensator(ct.tf([2 * 0.1, 1], [0.1, 1])))
    assert above.verdict is Verdict.HOLDS and above.measured == pytest.approx(math.degrees(math.asin(1 / 3)))
    below = certificates.check("PM.lead_sign.corrected", base.with_compensator(ct.tf([0.5 * 0.1, 1], [0.1, 1])))
    assert below.verdict is Verdict.ASSUMPTIONS_UNMET
    again = certificates.replay(above.to_dict())
    assert again.verdict is Verdict.HOLDS


@pytest.mark.parametrize("cid", IDS)
def test_wrong_input_type_is_a_claim_input_error(cid):
    with pytest.raises(ClaimInputError, match="input"):
        certificates.check(cid, "not an input")
