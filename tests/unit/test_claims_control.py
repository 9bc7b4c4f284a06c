"""Control claims (certificates/catalog/control.py): both sides of each bound, crossings, replay,
injected failures. Expected outcomes come from closed forms or from an independent computation
written here (python-control's Pade approximation and frequency response, numpy root finding,
the decimal module), never from a table of verdicts."""

from __future__ import annotations

import math
from decimal import Decimal, getcontext

import control as ct
import numpy as np
import pytest

import certificates
from certificates.catalog import _control_common as cc
from certificates.catalog.control import PAPER_DELAY_EXAMPLE, DelayExample, lead_canonical, notch_loop, third_order_lag
from certificates.core import Rigor, Verdict
from certificates.errors import ClaimInputError
from onnverify.ortsf import LoopDesign, design_lead

IDS = ["T4.delay_bound", "T4.robustness_radius", "PM.delay", "PM.compensated", "PM.lead_sign", "PM.lead_sign.corrected",
       "ORTSF.causal", "P.delay_example"]


def third_order(w0: float, k: float = 2.0, delay_s: float = 0.0) -> LoopDesign:
    """k / (s/w0 + 1)^3: gamma = 8/k, ||G|| = 1, crossover w = w0 sqrt(k^(2/3) - 1)."""
    return third_order_lag(w0, k, delay_s)


def third_order_delay_margin(w0: float, k: float = 2.0) -> float:
    x = math.sqrt(k ** (2 / 3) - 1)
    return (math.pi - 3 * math.atan(x)) / (x * w0)


# ------------------------------------------------------------------ independent references


def pade_rhp_poles(design: LoopDesign, delay_s: float, order: int = 12) -> int:
    """Closed-loop poles with Re > 0 of L0 times python-control's Pade approximant of e^{-s dt}."""
    L0 = ct.tf(design.open_loop_num, design.open_loop_den)
    if delay_s > 0:
        L0 = L0 * ct.tf(*ct.pade(delay_s, order))
    closed = ct.tf(L0.den[0][0], 1) + ct.tf(L0.num[0][0], 1)
    roots = np.roots(closed.num[0][0])
    return int(np.sum(roots.real > 1e-9 * max(1.0, float(np.max(np.abs(roots))))))


def grid_crossovers(design: LoopDesign, lo: float = 1e-3, hi: float = 1e3, n: int = 200001) -> list[float]:
    """Gain crossovers by a dense log grid and scipy's brentq (not the library's polynomial roots)."""
    from scipy.optimize import brentq

    def f(w: float) -> float:
        return float(abs(ct.evalfr(ct.tf(design.open_loop_num, design.open_loop_den), 1j * w))) - 1.0

    w = np.logspace(math.log10(lo), math.log10(hi), n)
    mag = np.abs(ct.frequency_response(ct.tf(design.open_loop_num, design.open_loop_den), w).complex.ravel()) - 1.0
    idx = np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]
    return [brentq(f, w[i], w[i + 1], xtol=1e-14) for i in idx]


def grid_phase_margin(design: LoopDesign, delay_s: float) -> float:
    """min over the grid crossovers of 180 + angle(L(jw) e^{-jw dt}), wrapped to (-180, 180]."""
    L0 = ct.tf(design.open_loop_num, design.open_loop_den)
    pms = []
    for w in grid_crossovers(design):
        angle = math.degrees(np.angle(complex(ct.evalfr(L0, 1j * w)) * np.exp(-1j * w * delay_s)))
        pms.append((angle + 180.0 + 180.0) % 360.0 - 180.0)
    return min(pms)


def grid_delay_margin(design: LoopDesign) -> float:
    L0 = ct.tf(design.open_loop_num, design.open_loop_den)
    return min(((np.angle(complex(ct.evalfr(L0, 1j * w))) + math.pi) % (2 * math.pi)) / w for w in grid_crossovers(design))


# ---------------------------------------------------------------- T4.delay_bound


@pytest.mark.parametrize(("w0", "verdict"), [(2.0, Verdict.HOLDS), (2.5, Verdict.REFUTED), (10.0, Verdict.REFUTED)])
def test_delay_bound_both_sides_of_time_scaling(w0, verdict):
    # dt_max = ln(gamma)/(K_c ||G||) = ln(4)/2 whatever w0; the true margin scales as 1/w0
    cert = certificates.check("T4.delay_bound", third_order(w0))
    assert cert.quantity("dt_max_claimed").value == pytest.approx(math.log(4) / 2, rel=1e-12)
    assert cert.quantity("delay_margin_exact").value == pytest.approx(third_order_delay_margin(w0), rel=1e-10)
    expected = Verdict.HOLDS if math.log(4) / 2 < third_order_delay_margin(w0) else Verdict.REFUTED
    assert cert.verdict is expected is verdict
    assert cert.rigor is Rigor.EXACT  # both ways: the certified chart decides
    if verdict is Verdict.REFUTED:
        witness = cert.quantity("witness_delay").value
        assert third_order_delay_margin(w0) < witness < math.log(4) / 2
        assert pade_rhp_poles(third_order(w0), witness) > 0  # independent: Pade poles at the witness
        assert cert.artifacts["witness"]["delay_s"] == witness
        again = LoopDesign.from_dict(cert.artifacts["witness"]["design"])
        assert again.delay_s == witness


def test_delay_bound_recheck_recomputes_every_quantity():
    cert = certificates.check("T4.delay_bound", third_order(10.0))
    # closed forms: gamma = 8/k, K_c = k, ||G|| = 1
    assert cert.quantity("gamma_certified").value == pytest.approx(4.0, rel=1e-12)
    assert cert.quantity("K_c_certified").value == pytest.approx(2.0, rel=1e-12)
    assert cert.quantity("Hinf_G_certified").value == pytest.approx(1.0, rel=1e-12)
    assert cert.quantity("certified_recheck").value == 1.0


def test_delay_bound_verdict_changes_where_the_bound_meets_the_margin():
    w_star = third_order_delay_margin(1.0) / (math.log(4) / 2)  # dt_max = DM here
    assert certificates.check("T4.delay_bound", third_order(0.98 * w_star)).verdict is Verdict.HOLDS
    assert certificates.check("T4.delay_bound", third_order(1.02 * w_star)).verdict is Verdict.REFUTED


def test_delay_bound_resonant_loop_unstable_just_past_the_margin_and_stable_at_twice_it():
    # L = 0.28 (s/1.8 + 1)/(s^2 + 0.32 s + 1): relative degree 1, so the phase never reaches -180 (gamma = inf)
    # and the claim covers every delay; two gain crossovers open an unstable window just past DM that closes
    # before 2 DM. Sampling at 2 DM (the old check) said HOLDS on this false claim.
    d = LoopDesign(ct.tf([0.28 / 1.8, 0.28], [1.0, 0.32, 1.0]), 1.0)
    dm = grid_delay_margin(d)
    assert pade_rhp_poles(d, 2 * dm) == 0 and pade_rhp_poles(d, 1.05 * dm) > 0  # independent of the library
    cert = certificates.check("T4.delay_bound", d)
    assert math.isinf(cert.quantity("gamma").value)
    assert cert.quantity("delay_margin_exact").value == pytest.approx(dm, rel=1e-8)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT
    witness = cert.quantity("witness_delay").value
    assert dm < witness < 2 * dm and pade_rhp_poles(d, witness) > 0


def test_delay_bound_negative_dc_gain_non_minimum_phase_plant_holds():
    # G = 0.2 (s - 10)/(s + 10) * 2.25/(s^2 + 0.15 s + 2.25): L(0) = -0.2 is a phase crossover at w = 0, so
    # gamma = 1/0.2 = 5 exactly (D(0) + 5 N(0) = 0 puts a closed-loop root at s = 0). Missing it overstated gamma.
    G = ct.tf([0.2, -2.0], [1.0, 10.0]) * ct.tf([2.25], [1.0, 0.15, 2.25])
    d = LoopDesign(G, 1.0)
    N, D = np.asarray(d.open_loop_num), np.asarray(d.open_loop_den)
    assert np.polyval(D, 0) + 5 * np.polyval(N, 0) == pytest.approx(0.0, abs=1e-12)
    for kappa in np.linspace(1.0, 4.99, 200):  # no smaller gain factor puts a root on the axis
        assert np.max(np.roots(np.polyadd(D, kappa * N)).real) < 0
    cert = certificates.check("T4.delay_bound", d)
    assert cert.quantity("gamma").value == pytest.approx(5.0, rel=1e-12)
    g_norm = float(np.max(np.abs(ct.frequency_response(G, np.logspace(-3, 3, 100001)).complex)))
    dt_max = math.log(5.0) / g_norm
    dm = grid_delay_margin(d)
    assert dt_max < dm
    assert cert.quantity("dt_max_claimed").value == pytest.approx(dt_max, rel=1e-6)
    assert cert.verdict is Verdict.HOLDS and cert.rigor is Rigor.EXACT
    for delay in np.linspace(0.0, dt_max, 6)[1:-1]:  # independent spot checks inside the range
        assert pade_rhp_poles(d, float(delay)) == 0


def test_delay_bound_infinite_gain_margin_claims_every_delay():
    # first-order loop: no phase crossover (gamma = inf), so dt_max = inf, but |L(0)| = 2 > 1 gives DM = pi*2/3/sqrt(3)
    cert = certificates.check("T4.delay_bound", LoopDesign(ct.tf([1.0], [1.0, 1.0]), 2.0))
    assert cert.verdict is Verdict.REFUTED and cert.units.startswith("closed-loop RHP roots")
    assert cert.quantity("delay_margin_exact").value == pytest.approx((2 * math.pi / 3) / math.sqrt(3), rel=1e-10)


def test_delay_bound_neutral_static_gain_is_refuted_by_a_closed_form_root():
    # L = 2: 1 + 2 e^{-s dt} = 0 at s = (ln 2 + j pi)/dt, Re s > 0 for every dt > 0; gamma = inf (no phase crossover)
    cert = certificates.check("T4.delay_bound", LoopDesign(ct.tf([1.0], [1.0]), 2.0))
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT
    dt = cert.quantity("witness_delay").value
    s = complex(math.log(2.0), math.pi) / dt
    assert abs(1 + 2 * np.exp(-s * dt)) < 1e-12 and s.real > 0


def test_delay_bound_on_an_integrating_plant_is_assumptions_unmet():
    cert = certificates.check("T4.delay_bound", cc.servo_design())
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET and "plant_in_Hinf" in cert.reason
    assert {a.name for a in cert.assumptions} >= {"nominal_stable", "gain_margin_above_one", "compensator_bounded"}


def test_delay_bound_paper_numbers_hold_by_small_gain_at_every_delay():
    d = cc.paper_numbers_design()
    cert = certificates.check("T4.delay_bound", d)
    assert cert.quantity("gamma").value == pytest.approx(2.5, rel=1e-9)
    assert cert.quantity("K_c").value == pytest.approx(1.2) and cert.quantity("Hinf_G").value == pytest.approx(0.8)
    # independent: |L(jw)| < 1 on a dense grid (K_c ||G|| = 0.96), so no delay can destabilize it
    L = ct.frequency_response(ct.tf(d.open_loop_num, d.open_loop_den), np.logspace(-4, 4, 20001)).complex
    assert float(np.max(np.abs(L))) < 0.97
    assert math.isinf(cert.quantity("delay_margin_exact").value)
    assert cert.verdict is Verdict.HOLDS and cert.rigor is Rigor.EXACT


def test_delay_bound_canonical_input_exercises_the_bound():
    the_claim = certificates.claim("T4.delay_bound")
    cert = certificates.check("T4.delay_bound", the_claim.canonical_input())
    dm = third_order_delay_margin(10.0)
    assert cert.verdict is Verdict.REFUTED and cert.quantity("dt_max_claimed").value > 4 * dm
    kc = next(c for c in cert.constants if c.name == "K_c")
    # the tightest K_c; the verdict flips at K_c = ln(gamma)/(||G|| DM) (closed form)
    assert kc.source == "tightest" and kc.threshold == pytest.approx(math.log(4.0) / dm, rel=1e-8)
    assert cert.quantity("dimensionally_consistent").value == 0.0


def test_delay_bound_chart_plot_is_drawn():
    from certificates.plots import render_png

    cert = certificates.check("T4.delay_bound", third_order(10.0))
    plot = cert.artifacts["plots"][0]
    assert plot["type"] == "stability_chart" and plot["claimed_range_s"][1] == pytest.approx(math.log(4) / 2)
    assert plot["switch_delays_s"][0] == pytest.approx(third_order_delay_margin(10.0), rel=1e-8)
    assert render_png(plot)[:8] == b"\x89PNG\r\n\x1a\n"


def test_refutation_without_a_proof_is_inconclusive(monkeypatch):
    monkeypatch.setattr(cc, "certified_rhp_root", lambda *a, **k: (None, 0j))
    cert = certificates.check("T4.delay_bound", third_order(10.0))
    assert cert.verdict is Verdict.INCONCLUSIVE and cert.rigor is not Rigor.EXACT


def test_failed_analysis_is_inconclusive(monkeypatch):
    import onnverify.ortsf as ortsf

    def broken(*args, **kwargs):
        raise ArithmeticError("injected failure")

    monkeypatch.setattr(ortsf, "analyze_loop", broken)
    for cid in ("T4.delay_bound", "PM.delay", "PM.compensated"):
        inp = certificates.claim(cid).canonical_input()
        cert = certificates.check(cid, inp)
        assert cert.verdict is Verdict.INCONCLUSIVE and "injected" in cert.reason


# ---------------------------------------------------------------- certified helpers against independent methods


@pytest.mark.parametrize(
    ("num", "den"),
    [([1.0], [1.0, 3.0, 3.0, 1.0]), ([1.0, 0.1, 4.0], [1.0, 0.2, 4.0]), ([2.0, 1.0], [1.0, -1.0]), ([0.3, 1.0], [0.01, 0.2, 1.0])],
)
def test_certified_axis_sup_against_a_dense_grid(num, den):
    ball = cc.certified_axis_sup(num, den)
    w = np.logspace(-4, 4, 400001)
    grid = float(np.max(np.abs(ct.frequency_response(ct.tf(num, den), w).complex)))
    hf = abs(num[0] / den[0]) if len(num) == len(den) else 0.0
    assert float(ball.lower()) - 1e-12 <= max(grid, hf, abs(num[-1] / den[-1])) * (1 + 1e-9)
    assert max(grid, hf) <= float(ball.upper()) + 1e-12


def test_certified_gain_margin_every_phase_crossover():
    assert float(cc.certified_gain_margin([-0.5], [1.0, 1.0]).mid()) == pytest.approx(2.0)  # w = 0
    assert cc.certified_gain_margin([2.0], [1.0, -1.0]) == math.inf  # its crossover at w = 0 has |L| = 2 > 1
    assert float(cc.certified_gain_margin([-0.5, 0.0], [1.0, 1.0]).mid()) == pytest.approx(2.0)  # w -> inf
    g = cc.certified_gain_margin([1.0], [1 / 8, 3 / 4, 3 / 2, 1.0])  # 1/(s/2 + 1)^3: gamma = 8 at w = 2 sqrt(3)
    gm = ct.stability_margins(ct.tf([1.0], [1 / 8, 3 / 4, 3 / 2, 1.0]))[0]
    assert float(g.mid()) == pytest.approx(gm, rel=1e-9) == pytest.approx(8.0)


def test_certified_chart_against_pade_and_the_library_chart():
    from onnverify.ortsf import stability_chart

    d = LoopDesign(ct.tf([0.28 / 1.8, 0.28], [1.0, 0.32, 1.0]), 1.0)
    exact = cc.certified_chart(d.open_loop_num, d.open_loop_den, 12.0)
    lib = stability_chart(d, max_delay_s=12.0)
    ours = [float(s.delay.mid()) for s in exact.switches]
    theirs = [s.delay_s for s in lib.switches]
    assert ours == pytest.approx(theirs, rel=1e-9)
    edges = [0.0, *ours, 12.0]
    count = 0
    for i in range(len(edges) - 1):
        if i:
            count += exact.switches[i - 1].direction
        mid = 0.5 * (edges[i] + edges[i + 1])
        assert pade_rhp_poles(d, mid, order=16) == count == lib.rhp_root_count(mid)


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


def test_robustness_radius_against_a_dense_grid():
    d = third_order(1.0, 0.5, delay_s=1.0)
    w = np.logspace(-4, 3, 200001)
    L = ct.frequency_response(ct.tf(d.open_loop_num, d.open_loop_den), w).complex.ravel() * np.exp(-1j * w * 1.0)
    grid = 1.0 / float(np.max(np.abs(0.5 / (1 + L))))
    cert = certificates.check("T4.robustness_radius", d)
    assert cert.quantity("r_true").value == pytest.approx(grid, rel=1e-6)


def test_robustness_radius_nominal_unstable_at_the_delay_is_refuted_by_zero_perturbation():
    d = third_order(10.0, 2.0, delay_s=0.5)  # DM = 0.154 s < 0.5 s
    assert pade_rhp_poles(d, 0.5) > 0
    cert = certificates.check("T4.robustness_radius", d)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT and cert.bound == 0.0


def test_robustness_radius_needs_a_delay():
    cert = certificates.check("T4.robustness_radius", third_order(1.0, 0.5, delay_s=0.0))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET and "positive_delay" in cert.reason


# ---------------------------------------------------------------- PM.delay


def multi_crossover(delay_s: float) -> LoopDesign:
    return notch_loop(4.7, 2.7, 5.9, 0.2, 0.03, delay_s)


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
    # independent: crossovers by a grid and brentq, phases by numpy's angle with the exact delay
    assert len(grid_crossovers(d)) == 3
    assert cert.measured == pytest.approx(grid_phase_margin(d, dt), abs=1e-7)
    assert cert.verdict is verdict
    if verdict is Verdict.REFUTED:
        assert cert.rigor is Rigor.EXACT
        fc = next(c for c in cert.constants if c.name == "f_c")
        assert fc.source == "quantified" and fc.verdict_as_function.count("REFUTED") == 3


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
    assert cert.measured == pytest.approx(grid_phase_margin(d, 0.3), abs=1e-7)  # independent
    assert cert.verdict is verdict


def test_pm_compensated_needs_a_compensator():
    d = LoopDesign(ct.tf([1], [1, 1, 0]))
    assert certificates.claim("PM.compensated").from_user(design=d) is None
    cert = certificates.check("PM.compensated", d)
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    assert {a.name for a in cert.assumptions} >= {"has_compensator", "crossovers"}


# ---------------------------------------------------------------- PM.lead_sign


def added_phase_grid(k: float, alpha: float, T: float) -> np.ndarray:
    w = np.logspace(-4, 4, 4001) / abs(T)
    resp = ct.frequency_response(ct.tf([k * alpha * T, k], [T, 1.0]), w).complex.ravel()
    return np.degrees(np.angle(resp / np.sign(k)))


def test_lead_sign_in_the_stated_range_lags():
    cert = certificates.check("PM.lead_sign", lead_canonical())
    phases = added_phase_grid(1.2, 0.5, 0.1)
    assert np.all(phases < 0)  # independent: numpy's angle on a dense grid
    assert cert.measured == pytest.approx(float(phases.min()), abs=1e-3) == pytest.approx(math.degrees(math.asin(-1 / 3)))
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT
    assert {a.name: a.holds for a in cert.assumptions}["gain_bound"] is True


def test_lead_sign_unstable_member_adds_phase_and_a_long_delay_breaks_the_gain_bound():
    # T < 0 (a pole at s = 10) adds phase at every w, but it destabilizes this loop at zero delay, so gamma and
    # eq:lead_comp's gain bound are undefined: undecided, never a HOLDS or REFUTED on a guess
    base = lead_canonical()
    flipped = LoopDesign(base.plant, base.controller, ct.tf([1.2 * 0.5 * -0.1, 1.2], [-0.1, 1.0]), delay_s=0.05)
    cert = certificates.check("PM.lead_sign", flipped)
    assert np.all(added_phase_grid(1.2, 0.5, -0.1) > 0)
    assert cert.verdict is Verdict.INCONCLUSIVE and "gain_bound" in cert.reason
    slow = base.with_delay(10.0)  # K_c = 1.2 > ln(gamma)/(0.8 x 10) < 0.14 under both readings of gamma
    unmet = certificates.check("PM.lead_sign", slow)
    assert unmet.verdict is Verdict.ASSUMPTIONS_UNMET and "gain_bound" in unmet.reason


def test_lead_sign_verdict_changes_at_alpha_one():
    base = lead_canonical()
    below = certificates.check("PM.lead_sign", base.with_compensator(ct.tf([0.99 * 0.1, 1], [0.1, 1])))
    above = certificates.check("PM.lead_sign", base.with_compensator(ct.tf([1.01 * 0.1, 1], [0.1, 1])))
    assert below.verdict is Verdict.REFUTED
    assert above.verdict is Verdict.ASSUMPTIONS_UNMET and "alpha_range" in above.reason


def test_lead_sign_corrected_holds_above_one_and_is_unmet_below():
    base = cc.servo_design()
    above = certificates.check("PM.lead_sign.corrected", base.with_compensator(ct.tf([2 * 0.1, 1], [0.1, 1])))
    assert above.verdict is Verdict.HOLDS and above.rigor is Rigor.EXACT
    assert above.measured == pytest.approx(float(added_phase_grid(1.0, 2.0, 0.1).max()), abs=1e-3)
    assert above.reading_of == "PM.lead_sign" and "alpha_range" in above.relaxes
    assert certificates.claim("PM.lead_sign.corrected").decides_statement
    below = certificates.check("PM.lead_sign.corrected", base.with_compensator(ct.tf([0.5 * 0.1, 1], [0.1, 1])))
    assert below.verdict is Verdict.ASSUMPTIONS_UNMET
    assert certificates.replay(above.to_dict()).verdict is Verdict.HOLDS


# ---------------------------------------------------------------- ORTSF.causal


@pytest.mark.parametrize(
    ("plant", "dt", "violations"),
    [(ct.tf([1], [1, 1]), 0.1, 2), (ct.tf([1, 2], [1, 1]), 0.01, 1), (ct.tf([1, 2], [1, 1]), 0.0, 0)],
)
def test_modified_smith_realizability(plant, dt, violations):
    cert = certificates.check("ORTSF.causal", LoopDesign(plant, 0.5, delay_s=dt))
    assert cert.measured == violations
    assert cert.verdict is (Verdict.HOLDS if violations == 0 else Verdict.REFUTED)


def test_modified_smith_is_the_plant_inverse_times_an_advance():
    # independent: eq:smith_robust evaluated as written equals G^-1 e^{+jw dt} (a time advance of dt)
    from onnverify.ortsf import ModifiedSmithPredictor

    G, dt = ct.tf([1], [1, 1]), 0.1
    w = np.logspace(-1, 2, 50)
    T = ModifiedSmithPredictor(G, G, dt, dt).frequency_response(w)
    g = ct.frequency_response(G, w).complex.ravel()
    assert np.allclose(T * g, np.exp(1j * w * dt), rtol=1e-9)


# ---------------------------------------------------------------- P.delay_example


def test_delay_example_arithmetic_holds_and_the_bound_figures_are_inconsistent():
    getcontext().prec = 50
    ratio = Decimal("2.5").ln() / (Decimal("1.2") * Decimal("0.8"))  # independent of flint
    assert ratio.quantize(Decimal("0.001")) == Decimal("0.954")
    assert Decimal("2.5").ln().quantize(Decimal("0.001")) == Decimal("0.916")
    assert (Decimal("0.916") / Decimal("0.96")).quantize(Decimal("0.001")) == Decimal("0.954")
    cert = certificates.check("P.delay_example", PAPER_DELAY_EXAMPLE)
    assert cert.quantity("computed_result_s").value == pytest.approx(float(ratio))
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT
    assert "(b) consistency" in cert.reading and "(a) arithmetic agrees" in cert.reading
    assert cert.measured == pytest.approx(3.0)  # |55 - 52| over the two roundings 0.5 + 0.5 ms
    assert certificates.claim("P.delay_example").decides_statement
    dB = next(q for q in cert.quantities if "dB" in q.name)  # 20 log10(2.5) = 7.96 prints as the paper's "8 dB"
    assert dB.value <= 1 and float((20 * Decimal("2.5").log10()).quantize(Decimal("1"))) == 8.0


def test_delay_example_consistent_figures_hold_and_bad_arithmetic_fails():
    good = {**PAPER_DELAY_EXAMPLE.to_dict(), "bound_figures_ms": {"a": 52.0, "b": 52.0}}
    assert certificates.check("P.delay_example", DelayExample(**good)).verdict is Verdict.HOLDS
    bad = {**good, "stated_numerator": 0.95}
    cert = certificates.check("P.delay_example", DelayExample(**bad))
    assert cert.verdict is Verdict.REFUTED and "(a) arithmetic" in cert.reading
    below = {**good, "measured_ms": 50.0}  # a measured margin below the guaranteed bound
    assert certificates.check("P.delay_example", DelayExample(**below)).verdict is Verdict.REFUTED
    with pytest.raises(ClaimInputError, match="gamma"):
        DelayExample(**{**good, "gamma": 0.5})


# ---------------------------------------------------------------- literal assumptions, replay, from_user, plots


@pytest.mark.parametrize("cid", IDS)
def test_literal_assumptions_are_checked_with_their_source(cid):
    the_claim = certificates.claim(cid)
    cert = certificates.check(cid, the_claim.canonical_input())
    by_name = {a.name: a for a in cert.assumptions}
    for lit in the_claim.literal_assumptions:
        assert by_name[lit.name].source == lit.source and by_name[lit.name].literal
    assert the_claim.for_all or the_claim.decides_statement


@pytest.mark.parametrize("cid", ["PM.lead_sign", "PM.compensated", "PM.delay", "T4.delay_bound"])
def test_literal_assumptions_on_early_returns(cid):
    the_claim = certificates.claim(cid)
    d = LoopDesign(ct.tf([1], [1, 1, 0]), 1.0)  # integrating plant, no compensator
    cert = certificates.check(cid, d)
    names = {a.name for a in cert.assumptions}
    assert {lit.name for lit in the_claim.literal_assumptions} <= names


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


@pytest.mark.parametrize("cid", IDS)
def test_wrong_input_type_is_a_claim_input_error(cid):
    with pytest.raises(ClaimInputError, match="input"):
        certificates.check(cid, "not an input")
