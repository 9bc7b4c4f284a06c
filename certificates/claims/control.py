"""The control claims of the paper, checked on a loop design with the delay kept exact.

Claims: ``T4.delay_bound``, ``T4.robustness_radius``, ``PM.delay``, ``PM.compensated``,
``PM.lead_sign``, ``ORTSF.causal``, ``P.delay_example`` (claim ids of the paper).

On a general :class:`onnverify.ortsf.LoopDesign` (open loop ``C_delay C G e^{-s dt}``) the
paper's symbols are read as follows (Theorem 4, def:loop_gain_delay):

- ``G`` is the design's plant; ``C`` the whole compensator chain ``C_delay * C`` (the
  controller times the compensator, if any): the loop is ``L = C G e^{-s dt}``;
- ``K_c`` is the tightest constant of the assumption ``|C(j w)| <= K_c`` for all ``w >= 0``:
  ``K_c = ||C||_inf`` (exact, :func:`onnverify.ortsf.analysis.hinf_norm`); a smaller
  ``K_c`` violates the assumption and any larger one weakens the claimed bound, so the claim
  is checked at its strongest valid instance;
- ``gamma`` is the (upward) gain margin of the nominal loop ``C G`` at zero delay;
- ``||G||_Hinf`` is ``sup_w |G(j w)|`` (``G`` must be stable and proper for it to be finite).

Every verdict that says REFUTED is rechecked by a computation in ``flint`` ball arithmetic on
the exact binary64 inputs (a certified right-half-plane root, an enclosed phase, an exact sign).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction
from typing import Any

import numpy as np
from hypothesis import strategies as st

import certificates
from certificates.claim import Claim, Evidence, band_for
from certificates.claims import _control_common as cc
from certificates.core import Assumption, Quantity, Rigor, decide
from certificates.errors import ClaimInputError

__all__ = ["DelayExample", "PAPER_DELAY_EXAMPLE"]

_COUNT_BAND = 0.25
_MAX_COUNT = 1000.0  # a neutral loop with |L(j inf)| > 1 has infinitely many right-half-plane roots  # the comparison of an integer root count with 0.5 cannot be blurred by rounding


def _loop_strategy(max_delay_s: float = 2.0) -> Any:
    from onnverify import strategies as ost

    return ost.loop_designs(max_order=5, max_delay_s=max_delay_s, with_compensator=None)


_chain = cc.chain


def _common(design: Any) -> dict[str, Any]:
    """gamma, K_c, ||G||_inf and the exact analyses at zero delay and at the design delay."""
    from onnverify.ortsf import analyze_loop
    from onnverify.ortsf.analysis import hinf_norm

    nominal = analyze_loop(design, delay_s=0.0, allow_unstable=True)
    k_c, w_kc = hinf_norm(_chain(design), field="controller")
    g_norm, w_g = hinf_norm(design.plant, field="plant")
    return {"nominal": nominal, "k_c": k_c, "w_kc": w_kc, "g_norm": g_norm, "w_g": w_g}


def _t4_assumptions(c: dict[str, Any]) -> list[Assumption]:
    nominal = c["nominal"]
    gamma = nominal.gain_margin
    return [
        Assumption("nominal_stable", "the nominal loop C G (zero delay) is closed-loop stable", nominal.stable_at_zero_delay,
                   f"max Re(closed-loop pole) = {max((p.real for p in nominal.closed_loop_poles_zero_delay), default=-math.inf):.6g}"),
        Assumption("gain_margin_above_one", "gamma > 1", None if gamma is None else gamma > 1,
                   f"gamma = {gamma!r}", None if gamma is None or not math.isfinite(gamma) else gamma - 1),
        Assumption("plant_in_Hinf", "G is stable and proper, so ||G||_Hinf is finite", math.isfinite(c["g_norm"]),
                   f"||G||_inf = {c['g_norm']:.6g}"),
        Assumption("compensator_bounded", "|C(jw)| <= K_c < inf for all w >= 0", math.isfinite(c["k_c"]),
                   f"K_c = ||C||_inf = {c['k_c']:.6g}"),
    ]


def _plots(design: Any, delay_s: float, analysis: Any, title: str) -> dict[str, Any]:
    wc = list(analysis.gain_crossovers_rad_s)
    dm = analysis.delay_margin_s
    return {"plots": [
        cc.nyquist_plot(design, delay_s=delay_s, delay_margin_s=dm, crossovers=wc, title=f"{title}: Nyquist at {delay_s:.4g} s"),
        cc.bode_plot(design, delay_s=delay_s, crossovers=wc, title=f"{title}: Bode at {delay_s:.4g} s"),
    ]}


class _DesignClaim(Claim):
    input_kind = "loop_design"

    def encode(self, input: Any) -> dict[str, Any]:
        return cc.encode_design(input)

    def decode(self, data: Mapping[str, Any]) -> Any:
        return cc.decode_design(data)

    def strategy(self) -> Any:
        return _loop_strategy()

    def canonical_input(self) -> Any:
        return cc.servo_design()

    def from_user(self, scene: Any = None, design: Any = None) -> Any:
        return design

    @staticmethod
    def _check(input: Any) -> Any:
        from onnverify.ortsf import LoopDesign

        if not isinstance(input, LoopDesign):
            raise ClaimInputError(f"input: expected a LoopDesign, got {type(input).__name__}", field="input")
        return input


@certificates.register
class DelayBound(_DesignClaim):
    id = "T4.delay_bound"
    source = "thm:delay_small_gain, prop:delay_margin, eq:perf_delay, eq:delay_stability_bound"
    statement = ("If C G is stable with gain margin gamma > 1 and |C(jw)| <= K_c, the delay-compensated loop "
                 "remains stable for dt < dt_max := ln(gamma) / (K_c ||G||_Hinf).")
    reading = ("Every delay in the claimed range [0, ln(gamma)/(K_c ||G||_inf)) keeps the closed loop stable, i.e. "
               "dt_max <= the exact delay margin DM = min_i ((arg L0(jw_i) + pi) mod 2pi)/w_i of the loop C G e^{-s dt}, "
               "with K_c = ||C||_inf (the tightest valid constant), gamma the zero-delay gain margin. Compared in seconds "
               "when both are finite; otherwise as the number of closed-loop right-half-plane roots at a witness delay "
               "inside the claimed range (must be 0). Note dt_max has the unit 1/(gain), not seconds: time-scaling a loop "
               "changes DM but not dt_max.")
    units = "s"
    assumption_statements = ("C G stable at zero delay", "gamma > 1", "G stable and proper", "||C||_inf finite")

    def canonical_input(self) -> Any:
        return cc.paper_numbers_design()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        design = self._check(input)
        c = _common(design)
        nominal = c["nominal"]
        assumptions = _t4_assumptions(c)
        gamma, k_c, g_norm = nominal.gain_margin, c["k_c"], c["g_norm"]
        quantities = [
            Quantity("gamma", gamma, "1", "upward gain margin of C G at zero delay"),
            Quantity("K_c", k_c, "1", f"||C||_inf, attained at w = {c['w_kc']:.6g} rad/s"),
            Quantity("Hinf_G", g_norm, "1", f"||G||_inf, attained at w = {c['w_g']:.6g} rad/s"),
        ]
        if any(a.holds is not True for a in assumptions):
            d = decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
            return Evidence(d, None, None, tuple(quantities), tuple(assumptions))
        dt_max = math.log(gamma) / (k_c * g_norm) if math.isfinite(gamma) else math.inf
        dm = nominal.delay_margin_s
        quantities += [
            Quantity("dt_max_claimed", dt_max, "s", "ln(gamma)/(K_c ||G||_inf)"),
            Quantity("delay_margin_exact", dm, "s", "exact delay margin of C G e^{-s dt}"),
            Quantity("critical_frequency", nominal.critical_frequency_rad_s, "rad/s", "crossover attaining the delay margin"),
        ]
        artifacts = _plots(design, min(dm, dt_max) if math.isfinite(min(dm, dt_max)) else design.delay_s, nominal, self.id)
        if math.isfinite(dt_max) and math.isfinite(dm):
            band = band_for(tolerance, dm, dt_max)
            witness = 0.5 * (dm + dt_max) if dt_max > dm else None
            recheck = (lambda: cc.unstable_witness(design, witness)[:2]) if witness else None
            if witness:
                quantities.append(Quantity("witness_delay", witness, "s", "a delay inside the claimed range beyond DM"))
                quantities.append(Quantity("rhp_roots_at_witness", nominal.rhp_root_count(witness), "1", "exact Nyquist count"))
            d = decide(measured=dt_max, bound=dm, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                       assumptions=assumptions, recheck=recheck)
            return Evidence(d, dm, dt_max, tuple(quantities), tuple(assumptions), artifacts=artifacts)
        # an infinite end: test the claimed range at a witness delay
        witness = 2.0 * dm if math.isfinite(dm) else (0.5 * dt_max if math.isfinite(dt_max) else 1.0)
        z = min(nominal.rhp_root_count(witness), _MAX_COUNT)
        quantities += [Quantity("witness_delay", witness, "s", "a delay inside the claimed range"),
                       Quantity("rhp_roots_at_witness", z, "1", "closed-loop RHP roots (exact Nyquist count)")]
        d = decide(measured=float(z), bound=0.5, sense="<=", band=_COUNT_BAND, rigor=Rigor.NUMERICAL,
                   assumptions=assumptions, recheck=lambda: cc.unstable_witness(design, witness)[:2])
        return Evidence(d, 0.5, float(z), tuple(quantities), tuple(assumptions), artifacts=artifacts,
                        units="closed-loop RHP roots at the witness delay")


@certificates.register
class RobustnessRadius(_DesignClaim):
    id = "T4.robustness_radius"
    source = "eq:ortsf_control_robustness"
    statement = "System stability is maintained if ||Delta G||_inf < r_robust := ln(gamma)/(K_c dt ||G||_Hinf)."
    reading = ("For every stable additive plant perturbation Delta G with ||Delta G||_inf < r_robust the loop "
               "C (G + Delta G) e^{-s dt} (dt the design delay) stays stable. By the small-gain theorem (necessary and "
               "sufficient for unstructured stable perturbations) the exact radius is r_true = 1/||C/(1 + L)||_inf, so the "
               "claim holds iff r_robust <= r_true. A refutation is confirmed by an explicit first-order all-pass Delta G with "
               "||Delta G||_inf < r_robust whose perturbed loop has a certified right-half-plane root.")
    units = "1"
    assumption_statements = ("C G stable at zero delay", "gamma > 1", "G stable and proper", "||C||_inf finite",
                             "the nominal loop is stable at dt", "dt > 0")

    def canonical_input(self) -> Any:
        return cc.paper_numbers_design()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.ortsf import analyze_loop

        design = self._check(input)
        c = _common(design)
        dt = design.delay_s
        assumptions = _t4_assumptions(c)
        at_dt = analyze_loop(design, allow_unstable=True, gain_margin=False)
        assumptions.append(Assumption("stable_at_delay", "the nominal delayed loop is stable", at_dt.stable,
                                      f"Nyquist count at dt = {dt:.6g} s"))
        assumptions.append(Assumption("positive_delay", "dt > 0 (the radius divides by dt)", dt > 0, f"dt = {dt!r}"))
        gamma, k_c, g_norm = c["nominal"].gain_margin, c["k_c"], c["g_norm"]
        quantities = [Quantity("gamma", gamma), Quantity("K_c", k_c), Quantity("Hinf_G", g_norm), Quantity("delay", dt, "s")]
        if any(a.holds is not True for a in assumptions):
            d = decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
            return Evidence(d, None, None, tuple(quantities), tuple(assumptions))
        r_claim = math.log(gamma) / (k_c * dt * g_norm) if math.isfinite(gamma) else math.inf
        r_true, w_star, target = cc.robust_radius(design)
        quantities += [Quantity("r_robust_claimed", r_claim, "1", "ln(gamma)/(K_c dt ||G||_inf)"),
                       Quantity("r_true", r_true, "1", f"1/||C/(1+L)||_inf, peak at w = {w_star:.6g} rad/s")]
        artifacts = _plots(design, dt, at_dt, self.id)

        def recheck() -> tuple[bool | None, Rigor]:
            limit = r_claim if math.isfinite(r_claim) else 4 * r_true
            for factor in (1.001, 1.01, 1.05, 1.2, 1.5, 2.0, 3.0):
                if factor * r_true >= limit:
                    break
                perturbed = cc.perturbed(design, factor * r_true, w_star, target)
                a = analyze_loop(perturbed, allow_unstable=True, gain_margin=False)
                if a.stable:
                    continue
                ok, rigor, _ = cc.unstable_witness(perturbed, dt)
                if ok:
                    return True, rigor
            return False, Rigor.EXACT

        if math.isfinite(r_claim):
            d = decide(measured=r_claim, bound=r_true, sense="<=", band=band_for(tolerance, r_true, r_claim),
                       rigor=Rigor.NUMERICAL, assumptions=assumptions, recheck=recheck)
            return Evidence(d, r_true, r_claim, tuple(quantities), tuple(assumptions), artifacts=artifacts)
        perturbed = cc.perturbed(design, 1.01 * r_true, w_star, target)
        z = min(analyze_loop(perturbed, allow_unstable=True, gain_margin=False).rhp_root_count(dt), _MAX_COUNT)
        quantities.append(Quantity("rhp_roots_with_witness_perturbation", z, "1",
                                   f"||Delta G|| = 1.01 r_true (capped at {_MAX_COUNT:g}: a neutral loop has infinitely many)"))
        d = decide(measured=float(z), bound=0.5, sense="<=", band=_COUNT_BAND, rigor=Rigor.NUMERICAL,
                   assumptions=assumptions, recheck=recheck)
        return Evidence(d, 0.5, float(z), tuple(quantities), tuple(assumptions), artifacts=artifacts,
                        units="closed-loop RHP roots with a perturbation inside the claimed radius")


# --------------------------------------------------------------------------- phase margins


@certificates.register
class DelayPhaseMargin(_DesignClaim):
    id = "PM.delay"
    source = "eq:phase_margin, eq:phase_lag"
    statement = "phi_margin_eff = phi_design - 360 f_c dt (degrees, f_c in Hz)."
    reading = ("phi_design is the phase margin of the undelayed loop (the smallest PM over its gain crossovers) and f_c "
               "= w_c/(2 pi) its crossover in Hz; phi_eff is the exact phase margin of the delayed loop, min_i (180 + "
               "arg L0(j w_i) - w_i dt) over every gain crossover (the delay leaves |L| and hence the crossovers unchanged). "
               "Equality is checked; it is exact for one crossover and fails when another crossover becomes binding. With "
               "f_c read in rad/s instead of Hz the formula would subtract 2 pi times too much (reported).")
    units = "deg"
    assumption_statements = ("the loop has a gain crossover", "closed loop stable at zero delay")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.ortsf import analyze_loop

        design = self._check(input)
        dt = design.delay_s
        a = analyze_loop(design, allow_unstable=True, gain_margin=False)
        wc = list(a.gain_crossovers_rad_s)
        assumptions = [
            Assumption("has_crossover", "|L(jw)| = 1 at some w > 0", bool(wc), f"{len(wc)} gain crossover(s)"),
            Assumption("nominal_stable", "closed loop stable at zero delay", a.stable_at_zero_delay, ""),
        ]
        if not all(x.holds for x in assumptions):
            return Evidence(decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions), None, None,
                            assumptions=tuple(assumptions))
        j = int(np.argmin(a.design_phase_margins_deg))
        phi_design, w_c = a.design_phase_margins_deg[j], wc[j]
        f_c = w_c / (2 * math.pi)
        formula = phi_design - 360.0 * f_c * dt
        exact_pm = a.phase_margin_deg
        quantities = (
            Quantity("phi_design", phi_design, "deg", "PM of the undelayed loop"),
            Quantity("f_c", f_c, "Hz", "its crossover frequency"),
            Quantity("delay", dt, "s"),
            Quantity("phi_eff_formula", formula, "deg", "phi_design - 360 f_c dt"),
            Quantity("phi_eff_exact", exact_pm, "deg", "min over all crossovers of the delayed loop's PM"),
            Quantity("phi_eff_formula_fc_in_rad_s", phi_design - 360.0 * w_c * dt, "deg", "the same with f_c read in rad/s (wrong units)"),
            Quantity("binding_crossover", wc[int(np.argmin(a.phase_margins_deg))], "rad/s", "crossover of the exact effective PM"),
        )
        band = band_for(tolerance, 360.0)

        def recheck() -> tuple[bool | None, Rigor]:
            balls = cc.pm_balls(design, wc, list(a.design_phase_margins_deg), dt)
            design_balls = cc.pm_balls(design, wc, list(a.design_phase_margins_deg), 0.0)
            if balls is None or design_balls is None:
                return False, Rigor.EXACT
            import flint

            lo, hi = cc.ball_min(balls)
            f_ball = design_balls[j] - flint.arb(wc[j]) * flint.arb(dt) * 180 / flint.arb.pi()
            return (hi < float(f_ball.lower()) - band) or (lo > float(f_ball.upper()) + band), Rigor.EXACT

        d = decide(measured=exact_pm, bound=formula, sense="==", band=band, rigor=Rigor.NUMERICAL,
                   assumptions=assumptions, recheck=recheck)
        return Evidence(d, formula, exact_pm, quantities, tuple(assumptions), artifacts=_plots(design, dt, a, self.id))


@certificates.register
class CompensatedPhaseMargin(_DesignClaim):
    id = "PM.compensated"
    source = "eq:ortsf_phase_margin, eq:phase_margin (discussion form)"
    statement = "phi_eff = phi_design - 360 f_c dt + phi_comp, with phi_comp = angle C_delay(j 2 pi f_c)."
    reading = ("phi_design and f_c are the phase margin and crossover (Hz) of the uncompensated, undelayed loop C G; "
               "C_delay is the design's compensator; phi_eff is the exact phase margin of C_delay C G e^{-s dt} (min over "
               "its own crossovers, which move when |C_delay(j w_c)| != 1). Equality is checked (Patch-D's Delta f_c and "
               "epsilon are not given, so the nominal form with Delta f_c = epsilon = 0 is checked).")
    units = "deg"
    assumption_statements = ("the design has a compensator", "both loops have a gain crossover", "both stable at zero delay")

    def from_user(self, scene: Any = None, design: Any = None) -> Any:
        return design if design is not None and design.compensator is not None else None

    def strategy(self) -> Any:
        from onnverify import strategies as ost

        return ost.loop_designs(max_order=6, max_delay_s=1.0, with_compensator=True)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.ortsf import LoopDesign, analyze_loop

        design = self._check(input)
        dt = design.delay_s
        assumptions = [Assumption("has_compensator", "the design has a compensator C_delay", design.compensator is not None, "")]
        if design.compensator is None:
            return Evidence(decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions), None, None,
                            assumptions=tuple(assumptions))
        base = LoopDesign(design.plant, design.controller, None, delay_s=0.0)
        a0 = analyze_loop(base, allow_unstable=True, gain_margin=False)
        a = analyze_loop(design, allow_unstable=True, gain_margin=False)
        assumptions += [
            Assumption("crossovers", "both loops have a gain crossover", bool(a0.gain_crossovers_rad_s and a.gain_crossovers_rad_s),
                       f"{len(a0.gain_crossovers_rad_s)} uncompensated, {len(a.gain_crossovers_rad_s)} compensated"),
            Assumption("nominal_stable", "both loops stable at zero delay", a0.stable_at_zero_delay and a.stable_at_zero_delay, ""),
        ]
        if not all(x.holds for x in assumptions):
            return Evidence(decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions), None, None,
                            assumptions=tuple(assumptions))
        j = int(np.argmin(a0.design_phase_margins_deg))
        phi_design, w_c = a0.design_phase_margins_deg[j], a0.gain_crossovers_rad_s[j]
        comp = design.compensator
        cj = complex(np.polyval(comp.num[0][0], 1j * w_c) / np.polyval(comp.den[0][0], 1j * w_c))
        phi_comp = math.degrees(math.atan2(cj.imag, cj.real))
        formula = phi_design - 360.0 * (w_c / (2 * math.pi)) * dt + phi_comp
        exact_pm = a.phase_margin_deg
        quantities = (
            Quantity("phi_design", phi_design, "deg", "PM of C G without compensator and delay"),
            Quantity("f_c", w_c / (2 * math.pi), "Hz"),
            Quantity("phi_comp", phi_comp, "deg", "angle C_delay(j 2 pi f_c)"),
            Quantity("compensator_gain_at_f_c", abs(cj), "1", "|C_delay(j 2 pi f_c)|: the crossover moves unless it is 1"),
            Quantity("f_c_compensated", a.gain_crossovers_rad_s[int(np.argmin(a.phase_margins_deg))] / (2 * math.pi), "Hz"),
            Quantity("phi_eff_formula", formula, "deg"),
            Quantity("phi_eff_exact", exact_pm, "deg"),
        )
        band = band_for(tolerance, 360.0)

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            from certificates import exact

            balls = cc.pm_balls(design, list(a.gain_crossovers_rad_s), list(a.design_phase_margins_deg), dt)
            base_balls = cc.pm_balls(base, list(a0.gain_crossovers_rad_s), list(a0.design_phase_margins_deg), 0.0)
            if balls is None or base_balls is None:
                return False, Rigor.EXACT
            with flint.ctx.workprec(128):
                wb = flint.arb(w_c)
                comp_phase = exact.phase_rad(exact.freq_response(comp.num[0][0], comp.den[0][0], wb)) * 180 / flint.arb.pi()
                f_ball = base_balls[j] - wb * flint.arb(dt) * 180 / flint.arb.pi() + comp_phase
            lo, hi = cc.ball_min(balls)
            return (hi < float(f_ball.lower()) - band) or (lo > float(f_ball.upper()) + band), Rigor.EXACT

        d = decide(measured=exact_pm, bound=formula, sense="==", band=band, rigor=Rigor.NUMERICAL,
                   assumptions=assumptions, recheck=recheck)
        return Evidence(d, formula, exact_pm, quantities, tuple(assumptions), artifacts=_plots(design, dt, a, self.id))


# --------------------------------------------------------------------------- lead sign, causality


@certificates.register
class LeadSign(_DesignClaim):
    id = "PM.lead_sign"
    source = "eq:lead_comp"
    statement = "T_delay(s) = K_c (1 + alpha T s)/(1 + T s) with 0 < alpha < 1 is a lead compensator (adds phase)."
    reading = ("For the design's first-order compensator written as K_c (1 + alpha T s)/(1 + T s) with K_c > 0, T > 0 and "
               "the stated 0 < alpha < 1, the phase angle T_delay(jw) is > 0 (a lead). Checked on its largest phase over "
               "w > 0, asin((alpha - 1)/(alpha + 1)) degrees at w = 1/(T sqrt(alpha)), which must be > 0. For the whole "
               "class 0 < alpha < 1 the supremum of that phase is 0 (alpha -> 1): no member adds phase.")
    units = "deg"
    for_all = True
    assumption_statements = ("the compensator is first order", "K_c > 0, T > 0", "0 < alpha < 1 (the stated range)")

    def canonical_input(self) -> Any:
        from onnverify.ortsf import paper_lead_comp

        servo = cc.servo_design()
        comp = paper_lead_comp(1.2, 0.5, 0.1).transfer_function
        return servo.with_compensator(comp)

    def from_user(self, scene: Any = None, design: Any = None) -> Any:
        if design is None or design.compensator is None or cc.first_order(design.compensator) is None:
            return None
        return design

    def strategy(self) -> Any:
        from onnverify import strategies as ost
        from onnverify.ortsf import paper_lead_comp

        comp = st.builds(paper_lead_comp, st.floats(0.1, 5.0), st.floats(0.01, 0.99), st.floats(1e-3, 10.0))
        return st.builds(lambda d, c: d.with_compensator(c.transfer_function), ost.loop_designs(max_order=4), comp)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        design = self._check(input)
        params = None if design.compensator is None else cc.first_order(design.compensator)
        assumptions = [Assumption("first_order", "the compensator is K_c (1 + alpha T s)/(1 + T s)", params is not None, "")]
        if params is None:
            return Evidence(decide(measured=None, bound=None, band=0.0, rigor=Rigor.EXACT, assumptions=assumptions), None, None,
                            assumptions=tuple(assumptions))
        k_c, alpha, T = params
        assumptions += [
            Assumption("positive", "K_c > 0 and T > 0", k_c > 0 and T > 0, f"K_c = {float(k_c):.6g}, T = {float(T):.6g} s"),
            Assumption("alpha_range", "0 < alpha < 1", 0 < alpha < 1, f"alpha = {float(alpha):.9g}",
                       float(min(alpha, 1 - alpha))),
        ]
        if not all(a.holds for a in assumptions):
            return Evidence(decide(measured=None, bound=None, band=0.0, rigor=Rigor.EXACT, assumptions=assumptions), None, None,
                            assumptions=tuple(assumptions))
        a = float(alpha)
        max_phase = math.degrees(math.asin((a - 1) / (a + 1)))
        w_ext = 1.0 / (float(T) * math.sqrt(a))
        quantities = (
            Quantity("K_c", float(k_c)), Quantity("alpha", a), Quantity("T", float(T), "s"),
            Quantity("max_phase", max_phase, "deg", f"largest phase over w > 0, at w = {w_ext:.6g} rad/s"),
            Quantity("class_sup_max_phase", 0.0, "deg", "sup over 0 < alpha < 1 (alpha -> 1, not attained)"),
            Quantity("zero_over_pole_time_constant", a, "1", "< 1: the zero is left of the pole (a lag)"),
        )
        w = np.logspace(math.log10(w_ext) - 3, math.log10(w_ext) + 3, 200)
        phase = np.degrees(np.arctan(a * float(T) * w) - np.arctan(float(T) * w))
        artifacts = {"plots": [{"type": "series", "title": "phase of K_c (1 + alpha T s)/(1 + T s)", "x": w.tolist(),
                                "ys": {"phase_deg": phase.tolist()}, "xlabel": "w [rad/s]", "ylabel": "phase [deg]", "logx": True}]}

        def recheck() -> tuple[bool | None, Rigor]:
            # (1 + j alpha T w)(1 - j T w) = 1 + alpha T^2 w^2 + j (alpha - 1) T w: with K_c > 0 the phase has
            # the exact sign of (alpha - 1) T, negative at every w > 0.
            return bool((alpha - 1) * T < 0 and k_c > 0), Rigor.EXACT

        d = decide(measured=max_phase, bound=0.0, sense=">=", band=band_for(tolerance, 90.0), rigor=Rigor.NUMERICAL,
                   assumptions=assumptions, recheck=recheck)
        return Evidence(d, 0.0, max_phase, quantities, tuple(assumptions), artifacts=artifacts)


@certificates.register
class SmithCausal(_DesignClaim):
    id = "ORTSF.causal"
    source = "eq:smith_robust, alg:ortsf"
    statement = ("The modified Smith predictor T_delay(s) = G^-1 e^{s dt} / (1 + (G^-1 e^{s dt} - Ghat^-1 e^{s dhat}) "
                 "G e^{-s dt}) is a realizable delay compensator.")
    reading = ("With the nominal model equal to the design's plant (Ghat = G, dhat = dt), T_delay = G^-1 e^{s dt}: it is "
               "realizable iff it is proper (G^-1 bounded at high frequency: G biproper) and causal (no time advance: "
               "dt = 0). Measured: the number of violated conditions (0 = realizable); both are decided exactly from the "
               "polynomial degrees and the sign of dt. The alg:ortsf first-order compensator (1 + tau_D s)/(1 + tau_D s/K_c) "
               "is proper and causal for K_c > 0 (reported).")
    units = "violated conditions"
    assumption_statements = ()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.ortsf import ModifiedSmithPredictor

        design = self._check(input)
        msp = ModifiedSmithPredictor(design.plant, design.plant, design.delay_s, design.delay_s)
        r = msp.realizability()
        violations = (0 if r.proper else 1) + (0 if r.causal else 1)
        w = np.logspace(-1, 4, 6)
        growth = np.abs(msp.frequency_response(w))
        quantities = (
            Quantity("relative_degree", r.relative_degree, "1", "of G^-1 (< 0: improper)"),
            Quantity("time_advance", r.advance_s, "s", "e^{+s dt} (> 0: non-causal)"),
            Quantity("proper", float(r.proper)), Quantity("causal", float(r.causal)),
            Quantity("abs_T_at_1e4_rad_s", float(growth[-1]), "1", "|T_delay(j 1e4)|"),
            Quantity("alg_ortsf_first_order_realizable", 1.0, "1", "(1 + tau_D s)/(1 + tau_D s/K_c): proper, causal"),
        )
        artifacts = {"plots": [{"type": "series", "title": "|T_delay(jw)| of eq:smith_robust", "x": w.tolist(),
                                "ys": {"abs_T": growth.tolist()}, "xlabel": "w [rad/s]", "ylabel": "|T|", "logx": True, "logy": True}]}

        def recheck() -> tuple[bool | None, Rigor]:
            from onnverify.ortsf._internal.poly import trim

            num, den = trim(np.asarray(design.plant.num[0][0])), trim(np.asarray(design.plant.den[0][0]))
            improper = (den.size - 1) > (num.size - 1)  # exact: leading coefficients are nonzero binary64 numbers
            return bool(improper or Fraction(design.delay_s) > 0), Rigor.EXACT

        d = decide(measured=float(violations), bound=0.5, sense="<=", band=_COUNT_BAND, rigor=Rigor.EXACT, recheck=recheck)
        return Evidence(d, 0.5, float(violations), quantities, (), artifacts=artifacts, reading=self.reading + " " + "; ".join(r.reasons))


# --------------------------------------------------------------------------- the paper's numeric example


class DelayExample:
    """The figures of eq:delay_numeric and eq:delay_empirical (plain numbers)."""

    FIELDS = ("gamma", "k_c", "hinf_g", "stated_numerator", "stated_denominator", "stated_result_s", "theory_ms", "measured_ms")

    def __init__(self, **values: Any) -> None:
        missing = [f for f in self.FIELDS if f not in values]
        unknown = sorted(set(values) - set(self.FIELDS))
        if missing or unknown:
            raise ClaimInputError(f"DelayExample: missing {missing}, unknown {unknown}", field=(missing or unknown)[0])
        for f in self.FIELDS:
            v = values[f]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ClaimInputError(f"{f}={v!r}: expected a finite number", field=f)
            setattr(self, f, float(v))
        if not (self.gamma > 1 and self.k_c > 0 and self.hinf_g > 0):
            raise ClaimInputError("gamma > 1, k_c > 0 and hinf_g > 0 are required", field="gamma")

    def to_dict(self) -> dict[str, float]:
        return {f: getattr(self, f) for f in self.FIELDS}


PAPER_DELAY_EXAMPLE = DelayExample(gamma=2.5, k_c=1.2, hinf_g=0.8, stated_numerator=0.916, stated_denominator=0.96,
                                   stated_result_s=0.954, theory_ms=55.0, measured_ms=52.0)


def _rounding(value: float) -> float:
    """Half a unit in the last stated decimal of ``value`` (as the paper prints it)."""
    text = repr(float(value)).rstrip("0").rstrip(".")
    decimals = len(text.split(".")[1]) if "." in text else 0
    return 0.5 * 10.0 ** (-decimals)


@certificates.register
class DelayNumericExample(Claim):
    id = "P.delay_example"
    source = "eq:delay_numeric, eq:delay_empirical, eq:delay_comparison"
    statement = ("For gamma = 2.5, K_c = 1.2, ||G|| = 0.8: dt_max = ln(2.5)/(1.2 x 0.8) = 0.916/0.96 = 0.954 s; "
                 "measured dt_max = 52 ms (theory: 55 ms).")
    reading = ("Each stated figure must equal the computed one up to its printed rounding (half a unit of its last "
               "decimal): ln(gamma) vs 0.916, K_c ||G|| vs 0.96, their ratio vs 0.954 s, and the ratio in ms vs the "
               "'theory' value 55 ms. Measured: the largest discrepancy in units of the rounding (<= 1 holds). Also "
               "reported: K_c ||G|| < 1 means the small-gain theorem already gives stability at every delay.")
    input_kind = "delay_example"
    units = "rounding units"

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        if not isinstance(input, DelayExample):
            raise ClaimInputError(f"input: expected a DelayExample, got {type(input).__name__}", field="input")
        x = input
        ln_g = math.log(x.gamma)
        den = x.k_c * x.hinf_g
        ratio = ln_g / den
        parts = [
            ("numerator", ln_g, x.stated_numerator, _rounding(x.stated_numerator)),
            ("denominator", den, x.stated_denominator, _rounding(x.stated_denominator)),
            ("result_s", ratio, x.stated_result_s, _rounding(x.stated_result_s)),
            ("theory_ms", 1e3 * ratio, x.theory_ms, _rounding(x.theory_ms)),
        ]
        worst = max(abs(c - s) / r for _, c, s, r in parts)
        quantities = [Quantity(f"computed_{n}", c, "s" if n == "result_s" else ("ms" if n == "theory_ms" else "1")) for n, c, _, _ in parts]
        quantities += [Quantity(f"stated_{n}", s, "", f"rounding +/- {r:g}") for n, _, s, r in parts]
        quantities += [Quantity("small_gain_product", den, "1", "K_c ||G||: < 1 means stable at every delay (small gain)"),
                       Quantity("measured_ms", x.measured_ms, "ms"),
                       Quantity("theory_over_formula", x.theory_ms / (1e3 * ratio), "1", "the 'theory' value over the formula")]

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            def frac(v: float) -> Any:
                f = Fraction(repr(v))  # the printed decimal, exactly
                return flint.arb(flint.fmpq(f.numerator, f.denominator))

            with flint.ctx.workprec(128):
                lg = frac(x.gamma).log()
                dd = frac(x.k_c) * frac(x.hinf_g)
                rr = lg / dd
                exact_parts = [lg, dd, rr, rr * 1000]
                for (_, _, s, r), val in zip(parts, exact_parts):
                    if abs(val - frac(s)) > frac(r) * (1 + band_for(tolerance)):
                        return True, Rigor.EXACT
            return False, Rigor.EXACT

        d = decide(measured=worst, bound=1.0, sense="<=", band=band_for(tolerance), rigor=Rigor.NUMERICAL, recheck=recheck)
        return Evidence(d, 1.0, worst, tuple(quantities))

    def strategy(self) -> Any:
        @st.composite
        def examples(draw: Any) -> DelayExample:
            g = draw(st.floats(1.1, 10.0))
            k = draw(st.floats(0.1, 5.0))
            h = draw(st.floats(0.1, 5.0))
            ratio = math.log(g) / (k * h)
            theory = draw(st.sampled_from([round(1e3 * ratio), round(1e3 * ratio) + draw(st.integers(-100, 100))]))
            return DelayExample(gamma=g, k_c=k, hinf_g=h, stated_numerator=round(math.log(g), 3),
                                stated_denominator=round(k * h, 3), stated_result_s=round(ratio, 3), theory_ms=float(theory),
                                measured_ms=float(theory))
        return examples()

    def canonical_input(self) -> DelayExample:
        return PAPER_DELAY_EXAMPLE

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, DelayExample):
            raise TypeError(f"expected a DelayExample, got {type(input).__name__}")
        return input.to_dict()

    def decode(self, data: Mapping[str, Any]) -> DelayExample:
        return DelayExample(**dict(data))

    def from_user(self, scene: Any = None, design: Any = None) -> Any:
        return None


@certificates.register
class LeadSignCorrected(LeadSign):
    id = "PM.lead_sign.corrected"
    statement = "K_c (1 + alpha T s)/(1 + T s) with K_c > 0, T > 0 is a lead (adds phase at every w > 0) iff alpha > 1."
    reading = ("For the design's first-order compensator K_c (1 + alpha T s)/(1 + T s) with alpha > 1 (the corrected range), "
               "its largest phase asin((alpha - 1)/(alpha + 1)) is > 0; the phase has the exact sign of (alpha - 1) T at "
               "every w > 0. The corrected class sup of the phase is 90 degrees (alpha -> inf).")
    assumption_statements = ("the compensator is first order", "K_c > 0, T > 0", "alpha > 1 (the corrected range)")

    def canonical_input(self) -> Any:
        return cc.servo_design()  # the ORTSF lead (1 + tau_D s)/(1 + tau_D s / K_c): alpha = K_c = 2

    def strategy(self) -> Any:
        from onnverify import strategies as ost

        comp = st.builds(lambda k, a, T: __import__("control").tf([k * a * T, k], [T, 1.0]),
                         st.floats(0.1, 5.0), st.floats(1.01, 50.0), st.floats(1e-3, 10.0))
        return st.builds(lambda d, c: d.with_compensator(c), ost.loop_designs(max_order=4), comp)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        design = self._check(input)
        params = None if design.compensator is None else cc.first_order(design.compensator)
        assumptions = [Assumption("first_order", "the compensator is K_c (1 + alpha T s)/(1 + T s)", params is not None, "")]
        if params is not None:
            k_c, alpha, T = params
            assumptions += [
                Assumption("positive", "K_c > 0 and T > 0", k_c > 0 and T > 0, f"K_c = {float(k_c):.6g}, T = {float(T):.6g} s"),
                Assumption("alpha_range", "alpha > 1", alpha > 1, f"alpha = {float(alpha):.9g}", float(alpha - 1)),
            ]
        if not all(a.holds for a in assumptions):
            return Evidence(decide(measured=None, bound=None, band=0.0, rigor=Rigor.EXACT, assumptions=assumptions), None, None,
                            assumptions=tuple(assumptions))
        a = float(alpha)
        max_phase = math.degrees(math.asin((a - 1) / (a + 1)))
        quantities = (Quantity("K_c", float(k_c)), Quantity("alpha", a), Quantity("T", float(T), "s"),
                      Quantity("max_phase", max_phase, "deg", f"at w = {1 / (float(T) * math.sqrt(a)):.6g} rad/s"),
                      Quantity("class_sup_max_phase", 90.0, "deg", "sup over alpha > 1 (alpha -> inf)"))

        def recheck() -> tuple[bool | None, Rigor]:
            return bool((alpha - 1) * T <= 0 or k_c <= 0), Rigor.EXACT

        d = decide(measured=max_phase, bound=0.0, sense=">=", band=band_for(tolerance, 90.0), rigor=Rigor.NUMERICAL,
                   assumptions=assumptions, recheck=recheck)
        return Evidence(d, 0.0, max_phase, quantities, tuple(assumptions))
