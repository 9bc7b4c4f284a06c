"""The control claims of the paper, checked on a loop design with the delay kept exact.

Claims: ``T4.delay_bound``, ``T4.robustness_radius``, ``PM.delay``, ``PM.compensated``,
``PM.lead_sign`` (and its reading ``PM.lead_sign.corrected``), ``ORTSF.causal``,
``P.delay_example`` (claim ids of the paper).

On a general :class:`onnverify.ortsf.LoopDesign` (open loop ``C_delay C G e^{-s dt}``) the
paper's symbols are read as follows (Theorem 4, def:loop_gain_delay):

- ``G`` is the design's plant; ``C`` the whole compensator chain ``C_delay * C`` (the
  controller times the compensator, if any): the loop is ``L = C G e^{-s dt}``;
- ``K_c`` is the tightest constant of the assumption ``|C(j w)| <= K_c`` for all ``w >= 0``:
  ``K_c = sup_w |C(jw)|`` (a :class:`~certificates.FreeConstant` of source ``"tightest"``); a
  smaller ``K_c`` violates the assumption and any larger one only shrinks the claimed range, so
  the claim is checked at its strongest valid instance, and the value where the verdict flips
  is reported;
- ``gamma`` is the upward gain margin of the nominal loop ``C G`` at zero delay, over every
  phase crossover (``w = 0`` and ``w -> inf`` included);
- ``||G||_Hinf`` is ``sup_w |G(j w)|`` (``G`` must be stable and proper for it to be finite).

Stability over a range of delays is decided on the whole range from the stability chart
(:func:`onnverify.ortsf.stability_chart`), never at sample delays. Every REFUTED is rechecked in
``flint`` ball arithmetic on the exact binary64 inputs, recomputing every quantity of the bound
(:mod:`certificates.catalog._control_common`: certified gamma, suprema, chart and a certified
right-half-plane root at the witness delay).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction
from typing import Any

import numpy as np
from hypothesis import strategies as st

import certificates
from certificates.registry import Claim, Evidence, band_for
from certificates.catalog import _control_common as cc
from certificates.core import (
    Assumption,
    Decision,
    FreeConstant,
    LiteralAssumption,
    Quantity,
    RecheckResult,
    Rigor,
    Verdict,
    decide,
)
from certificates.errors import ClaimInputError

__all__ = ["DelayExample", "PAPER_DELAY_EXAMPLE"]

_COUNT_BAND = 0.25
_MAX_COUNT = 1000.0  # a neutral loop with |L(j inf)| > 1 has infinitely many right-half-plane roots  # the comparison of an integer root count with 0.5 cannot be blurred by rounding


def _loop_strategy(max_delay_s: float = 2.0) -> Any:
    from onnverify import strategies as ost

    return ost.loop_designs(max_order=5, max_delay_s=max_delay_s, with_compensator=None)


_chain = cc.chain


def _common(design: Any) -> dict[str, Any]:
    """gamma, K_c, ||G||_inf (floating point) and the exact analysis at zero delay."""
    from onnverify.ortsf import analyze_loop
    from onnverify.ortsf.analysis import hinf_norm

    nominal = analyze_loop(design, delay_s=0.0, allow_unstable=True)
    k_c, w_kc = cc.axis_sup_float(_chain(design))
    g_norm, w_g = hinf_norm(design.plant, field="plant")
    return {"nominal": nominal, "k_c": k_c, "w_kc": w_kc, "g_norm": g_norm, "w_g": w_g}


#: Theorem 4's assumptions as stated (prop:delay_margin and eq:ortsf_control_robustness take
#: "Theorem 4's assumptions").
T4_LITERAL = (
    LiteralAssumption("nominal_stable", "the nominal system C(s)G(s) is stable (read: its closed loop at zero delay)",
                      "thm:delay_small_gain"),
    LiteralAssumption("gain_margin_above_one", "... with gain margin gamma > 1", "thm:delay_small_gain"),
    LiteralAssumption("compensator_bounded", "the compensator satisfies ||C(jw)|| <= K_c for all w >= 0",
                      "thm:delay_small_gain"),
)


def _t4_assumptions(c: dict[str, Any]) -> list[Assumption]:
    nominal = c["nominal"]
    gamma = nominal.gain_margin
    src = "thm:delay_small_gain"
    poles = nominal.closed_loop_poles_zero_delay
    return [
        Assumption("nominal_stable", T4_LITERAL[0].statement, nominal.stable_at_zero_delay,
                   f"max Re(closed-loop pole) = {max((p.real for p in poles), default=-math.inf):.6g}", source=src),
        Assumption("gain_margin_above_one", "gamma > 1 (upward gain margin of C G at zero delay, every phase crossover "
                   "w = 0 and w -> inf included)", None if gamma is None else gamma > 1,
                   f"gamma = {gamma!r}", None if gamma is None or not math.isfinite(gamma) else gamma - 1, source=src),
        Assumption("compensator_bounded", "|C(jw)| <= K_c < inf for all w >= 0 (C = C_delay C, the chain before the plant)",
                   math.isfinite(c["k_c"]), f"sup_w |C(jw)| = {c['k_c']:.6g}", source=src),
        Assumption("plant_in_Hinf", "||G||_Hinf of eq:delay_stability_bound is finite (G stable and proper); otherwise "
                   "dt_max = 0 and the claimed range is empty: nothing is claimed", math.isfinite(c["g_norm"]),
                   f"||G||_inf = {c['g_norm']:.6g}", source="", literal=False),
    ]


def _kc_constant(k_c: float, threshold: float | None = None, verdict: str = "") -> FreeConstant:
    return FreeConstant(
        "K_c", "tightest", value=k_c, unit="1",
        admissible=("any K_c >= sup_w |C(jw)| (thm:delay_small_gain: |C(jw)| <= K_c); dt_max = ln(gamma)/(K_c ||G||) "
                    "decreases in K_c, so K_c = sup_w |C(jw)| claims the largest range: the theorem must hold there, "
                    "and if it does it holds for every larger K_c"),
        verdict_as_function=verdict, threshold=threshold)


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


def _float_chart(design: Any, horizon_s: float | None) -> Any:
    from onnverify.ortsf import stability_chart

    return stability_chart(design, max_delay_s=horizon_s)


def _chart_lists(chart: Any) -> tuple[list[tuple[float, float, float]], list[tuple[float, int]]]:
    intervals = [(float(i.lo_s), float(i.hi_s), float(i.rhp_roots)) for i in chart.intervals]
    switches = [(float(sw.delay_s), int(sw.direction)) for sw in chart.switches]
    return intervals, switches


def _bound_balls(design: Any) -> tuple[Any, Any, Any, Any, Any]:
    """Certified (zero-delay closed-loop RHP count, G in H-inf?, gamma, K_c, ||G||_inf) of the
    design, each ``None`` where it could not be enclosed (``float('inf')`` for an infinite one)."""
    num, den = design.open_loop_num, design.open_loop_den
    ch = _chain(design)
    zero = cc.certified_stable(num, den)
    gamma = cc.certified_gain_margin(num, den)
    k_c = cc.certified_axis_sup(ch.num[0][0], ch.den[0][0])
    in_hinf = cc.certified_in_hinf(design.plant.den[0][0])
    g = cc.certified_axis_sup(design.plant.num[0][0], design.plant.den[0][0]) if in_hinf else math.inf
    return zero, in_hinf, gamma, k_c, g


def _t4_certified(design: Any, witness: float | None) -> dict[str, Any]:
    """Theorem 4's bound recomputed from the design in certified arithmetic: gamma, K_c, ||G||_inf,
    dt_max as balls, the certified chart up to dt_max, and (for a violation) a certified
    right-half-plane root at a witness delay inside the first unstable interval of the range.
    ``violated``: True (refuted, with the root), False (the whole range is stable), None."""
    import flint

    num, den = design.open_loop_num, design.open_loop_den
    out: dict[str, Any] = {"violated": None, "why": ""}
    with flint.ctx.workprec(128):
        zero, in_hinf, gamma, k_c, g = _bound_balls(design)
        out.update(gamma=gamma, k_c=k_c, hinf_g=g)
        if zero is None or gamma is None or k_c is None or in_hinf is None or g is None:
            out["why"] = "a quantity of the bound could not be enclosed"
            return out
        if zero != (0, False) or not (math.isinf(gamma) or gamma > 1) or math.isinf(k_c) or math.isinf(g):
            out["why"] = "an assumption fails in certified arithmetic"
            return out
        dt_max = math.inf if math.isinf(gamma) else gamma.log() / (k_c * g)
        out["dt_max"] = dt_max
        # the first switches of every crossover (complete below the smallest third one), then, when dt_max lies
        # below that, the complete chart up to dt_max: a cost independent of dt_max
        chart = cc.certified_chart(num, den, math.inf)
        if chart is not None and not math.isinf(dt_max) and float(dt_max.upper()) < chart.complete_below_s:
            chart = cc.certified_chart(num, den, float(dt_max.upper()))
        if chart is None:
            out["why"] = "the stability chart could not be certified (a tangential or repeated crossing)"
            return out
        out["chart"] = chart
        first = chart.first_nonstable()
        if first is None and (not math.isinf(dt_max) or chart.crossovers == 0):
            out.update(violated=False, why="no crossing of the imaginary axis in the claimed range")
            return out
        if first is not None and not math.isinf(dt_max) and dt_max.upper() <= first.lower():
            out.update(violated=False, why="dt_max <= the first crossing delay (the delay margin)")
            return out
        if first is None or not (math.isinf(dt_max) or dt_max.lower() > first.upper()):
            out["why"] = "dt_max and the first crossing delay cannot be separated"
            return out
        interval = chart.first_unstable_interval(dt_max if not math.isinf(dt_max) else flint.arb(1e300))
        if interval is None:
            out["why"] = "no certified unstable interval inside the range (a tangential switch?)"
            return out
        lo, hi, _count = interval
        top = hi if not math.isinf(float(hi)) else lo + 1
        if witness is None or not (lo < witness and witness < top):
            witness = float(((lo + top) / 2).mid())
        out["witness"] = witness
    ok, _, text = cc.unstable_witness(design, witness)
    out["why"] = text
    if ok:
        out["violated"] = True
    return out


def _describe_ball(value: Any) -> str:
    if value is None:
        return "not enclosed"
    if isinstance(value, float):
        return repr(value)
    return f"[{float(value.lower()):.12g}, {float(value.upper()):.12g}]"


@certificates.register
class DelayBound(_DesignClaim):
    id = "T4.delay_bound"
    source = "thm:delay_small_gain, prop:delay_margin, eq:perf_delay, eq:delay_stability_bound"
    statement = ("If C G is stable with gain margin gamma > 1 and |C(jw)| <= K_c, the delay-compensated loop "
                 "remains stable for dt < dt_max := ln(gamma) / (K_c ||G||_Hinf).")
    reading = ("Every delay of the claimed range [0, dt_max), dt_max = ln(gamma)/(K_c ||G||_Hinf), keeps the closed loop "
               "of L = C G e^{-s dt} stable (C = C_delay C, everything before the plant). Decided on the whole range from the "
               "stability chart over delay (the RHP root count on every interval between crossing delays), never from "
               "sample delays: REFUTED iff the range meets an unstable interval (witness: the midpoint of the first one, "
               "confirmed by a certified right-half-plane root), HOLDS iff it is stable on all of it. With the loop stable at "
               "zero delay the first non-stable delay is the delay margin DM, so with both finite the comparison is "
               "dt_max <= DM in seconds; otherwise the RHP root count at the witness (must be 0). gamma is the upward gain "
               "margin at zero delay over every phase crossover (w = 0 and w -> inf included); K_c = sup_w |C(jw)|, the "
               "tightest constant of the assumption. dt_max is ln(gamma)/(gain x gain): it has the unit 1/(gain), not "
               "seconds (time-scaling the loop changes DM but not dt_max), a dimensional inconsistency reported as a flag.")
    units = "s"
    for_all = True
    literal_assumptions = T4_LITERAL
    assumption_statements = ("C G stable at zero delay", "gamma > 1", "|C(jw)| <= K_c", "G stable and proper (not literal)")
    search_space = ("loops C G e^{-s dt}: third-order lags k/(s/w0 + 1)^3 over a range of time scales w0, lightly damped "
                    "resonant plants with two gain crossovers, non-minimum-phase plants with negative DC gain, static-gain "
                    "biproper loops, and the library's random stable designs (onnverify.strategies.loop_designs)")

    def canonical_input(self) -> Any:
        # A third-order lag 2/(s/10 + 1)^3: gamma = 4, K_c = 2, ||G|| = 1, so dt_max = ln(4)/2 = 0.69 s whatever
        # the time scale, while the true delay margin is 0.154 s. The paper's own "typical" numbers
        # (cc.paper_numbers_design) cannot exercise the claim: K_c ||G|| = 0.96 < 1 makes |L| < 1 at every
        # frequency, so the loop is stable at every delay by the small-gain theorem, whatever the bound says.
        return third_order_lag(10.0, 2.0)

    def strategy(self) -> Any:
        return _t4_loops()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        design = self._check(input)
        c = _common(design)
        nominal = c["nominal"]
        assumptions = _t4_assumptions(c)
        gamma, k_c, g_norm = nominal.gain_margin, c["k_c"], c["g_norm"]
        quantities = [
            Quantity("gamma", gamma, "1", "upward gain margin of C G at zero delay (every phase crossover, w = 0, inf)"),
            Quantity("K_c", k_c, "1", f"sup_w |C(jw)|, attained at w = {c['w_kc']:.6g} rad/s"),
            Quantity("Hinf_G", g_norm, "1", f"||G||_inf, attained at w = {c['w_g']:.6g} rad/s"),
            Quantity("dimensionally_consistent", 0.0, "flag",
                     "0: ln(gamma)/(K_c ||G||) has the unit 1/(gain), not seconds; time-scaling the loop changes DM, not dt_max"),
        ]
        constants = [_kc_constant(k_c)]
        if any(a.holds is not True for a in assumptions):
            d = decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
            return Evidence(d, None, None, tuple(quantities), tuple(assumptions), constants=tuple(constants))
        dt_max = math.log(gamma) / (k_c * g_norm) if math.isfinite(gamma) else math.inf
        dm = nominal.delay_margin_s
        # the chart of the whole half-line (max_delay_s=None: every switch up to the last stability switch, then
        # a tail that is unstable throughout), which covers [0, dt_max) at a cost independent of dt_max
        chart = _float_chart(design, None)
        unstable = chart.first_unstable(0.0, dt_max)  # an unstable interval or switch delay meeting [0, dt_max)
        witness = None
        opened = next((iv for iv in chart.intervals if not iv.stable and iv.hi_s > iv.lo_s and iv.lo_s < dt_max), None)
        if opened is not None:  # the witness: midpoint of the first open unstable interval inside the range
            hi = min(float(opened.hi_s), dt_max)
            lo = float(opened.lo_s)
            witness = 0.5 * (lo + hi) if math.isfinite(hi) else lo + max(1.0, lo)
        # the first delay at which the loop is not stable: the delay margin (0 for a neutral loop with
        # |L(j inf)| >= 1), which the chart must confirm (its first switch, or no switch up to its horizon)
        first_switch = dm
        chart_first = min((float(sw.delay_s) for sw in chart.switches), default=math.inf)
        if chart.intervals and float(chart.intervals[0].rhp_roots) != 0:
            chart_first = 0.0
        agree = (math.isclose(chart_first, dm, rel_tol=1e-6, abs_tol=1e-12) if math.isfinite(chart_first)
                 else not (math.isfinite(dm) and dm <= float(chart.max_delay_s)))
        k_threshold = (math.log(gamma) / (g_norm * dm)) if math.isfinite(gamma) and math.isfinite(dm) and dm > 0 else None
        verdict_fn = (f"with K_c = sup|C| = {k_c:.6g}: REFUTED for sup|C| <= K_c < {k_threshold:.6g}, HOLDS for "
                      f"K_c >= {k_threshold:.6g} = ln(gamma)/(||G|| DM)" if k_threshold else "")
        constants = [_kc_constant(k_c, k_threshold, verdict_fn)]
        quantities += [
            Quantity("dt_max_claimed", dt_max, "s (as the paper writes it; see dimensionally_consistent)",
                     "ln(gamma)/(K_c ||G||_inf)"),
            Quantity("delay_margin_exact", dm, "s", "exact delay margin of C G e^{-s dt}: the first crossing delay"),
            Quantity("first_crossing_delay_chart", chart_first, "s", "first switch of the stability chart (inf: none up to its horizon)"),
            Quantity("critical_frequency", nominal.critical_frequency_rad_s, "rad/s", "crossover attaining the delay margin"),
        ]
        intervals, switches = _chart_lists(chart)
        base = max(2 * dm if math.isfinite(dm) else 0.0, 1.25 * float(chart.max_delay_s)) or 1.0
        plot_top = dt_max if base <= dt_max <= 10 * base else base  # a huge dt_max would flatten the chart
        artifacts: dict[str, Any] = _plots(design, min(dm, dt_max) if math.isfinite(min(dm, dt_max)) else design.delay_s,
                                           nominal, self.id)
        artifacts["plots"].insert(0, cc.chart_plot(intervals, switches, dt_max, plot_top,
                                                   f"{self.id}: RHP roots against delay, claimed range shaded"))
        if witness is not None:
            quantities += [Quantity("witness_delay", witness, "s", "midpoint of the first unstable interval in the range"),
                           Quantity("rhp_roots_at_witness", float(chart.rhp_root_count(witness)), "1", "from the chart")]
            artifacts["witness"] = {"delay_s": witness, "design": cc.encode_design(design.with_delay(witness))}
        memo: dict[str, Any] = {}

        def certified() -> dict[str, Any]:
            if "r" not in memo:
                memo["r"] = _t4_certified(design, witness)
            return memo["r"]

        def recheck() -> RecheckResult:
            r = certified()
            # the certified recheck ran; its None is undecided, and r["why"] says what stopped it
            return r["violated"], Rigor.EXACT, f"the certified recheck is undecided: {r['why']}"

        in_range = dt_max > first_switch  # a non-stable delay lies in [0, dt_max)
        if not agree or (unstable is not None) != in_range:
            d = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, None,
                         f"the stability chart (first switch {chart_first:.6g} s, first unstable interval {unstable!r}) and "
                         f"the delay margin {dm:.6g} s disagree about the range [0, {dt_max:.6g}) (a tangential crossing?)")
            return Evidence(d, dm, dt_max, tuple(quantities), tuple(assumptions), artifacts=artifacts, constants=tuple(constants))
        if math.isfinite(dt_max) and math.isfinite(first_switch):
            d = decide(measured=dt_max, bound=first_switch, sense="<=", band=band_for(tolerance, first_switch, dt_max),
                       rigor=Rigor.NUMERICAL, assumptions=assumptions, recheck=recheck, decisive_recheck=True)
            bound, measured, units = first_switch, dt_max, None
        else:
            z = float(min(chart.rhp_root_count(witness), _MAX_COUNT)) if witness is not None else 0.0
            d = decide(measured=z, bound=0.5, sense="<=", band=_COUNT_BAND, rigor=Rigor.NUMERICAL,
                       assumptions=assumptions, recheck=recheck, decisive_recheck=True)
            bound, measured = 0.5, z
            units = "closed-loop RHP roots at the witness delay (0: the chart is stable on the whole range)"
        if d.verdict is Verdict.HOLDS and d.rigor is not Rigor.EXACT:
            r = certified()
            if r["violated"] is False:
                d = Decision(Verdict.HOLDS, Rigor.EXACT, d.slack, d.reason + "; the certified chart confirms: " + r["why"])
            elif r["violated"] is True:
                d = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, d.slack,
                             "the floating-point chart says stable on the range but a certified root was found: " + r["why"])
        if memo:
            r = memo["r"]
            quantities += [Quantity(f"{key}_certified", _ball_float(r.get(field)), "1",
                                    f"enclosure {_describe_ball(r.get(field))} (flint, from the design's coefficients)")
                           for key, field in (("gamma", "gamma"), ("K_c", "k_c"), ("Hinf_G", "hinf_g"))]
            quantities.append(Quantity("certified_recheck", {True: 1.0, False: 0.0, None: None}[r["violated"]], "flag",
                                       f"1 refuted, 0 holds (certified chart): {r['why']}"))
        return Evidence(d, bound, measured, tuple(quantities), tuple(assumptions), artifacts=artifacts,
                        units=units, constants=tuple(constants))


def third_order_lag(w0: float, k: float, delay_s: float = 0.0) -> Any:
    """``G = 1/(s/w0 + 1)^3`` with the static controller ``C = k``: gamma = 8/k, K_c = k, ||G||_inf = 1."""
    import control as ct

    from onnverify.ortsf import LoopDesign

    return LoopDesign(ct.tf([1.0], [1 / w0**3, 3 / w0**2, 3 / w0, 1.0]), k, delay_s=delay_s, name=f"third_order_lag_w0_{w0:g}")


def _t4_loops() -> Any:
    """Loops for Theorem 4 that meet its literal assumptions often, with the known failure modes."""
    import control as ct

    from onnverify import strategies as ost
    from onnverify.ortsf import LoopDesign

    third = st.builds(lambda w0, k: LoopDesign(ct.tf([1.0], [1 / w0**3, 3 / w0**2, 3 / w0, 1.0]), k),
                      st.floats(0.2, 20.0), st.floats(0.3, 6.0))
    resonant = st.builds(
        lambda k, wr, z: LoopDesign(ct.tf([k * wr * wr], [1.0, 2 * z * wr, wr * wr]) * ct.tf([1.0], [0.05, 1.0]), 1.0),
        st.floats(1.2, 4.0), st.floats(0.5, 20.0), st.floats(0.02, 0.2))
    nmp = st.builds(lambda k, T: LoopDesign(ct.tf([k * T, -k], [T * T, 2 * T, 1.0]), 1.0),
                    st.floats(0.1, 0.95), st.floats(0.05, 5.0))
    static = st.builds(lambda k: LoopDesign(ct.tf([1.0], [1.0]), k), st.floats(0.2, 3.0))
    return st.one_of(third, resonant, nmp, static, ost.loop_designs(max_order=5, max_delay_s=1.0, with_compensator=None))


def _stable_at(design: Any, delay_s: float) -> bool:
    """Stability at one delay from the stability chart's closed-form count (no scan)."""
    return bool(_float_chart(design, delay_s).is_stable(delay_s))


def _ball_float(value: Any) -> float | None:
    if value is None:
        return None
    return value if isinstance(value, float) else float(value.mid())


def notch_loop(k: float, p: float, wr: float, zd: float, zn: float, delay_s: float) -> Any:
    """``k/(s/p + 1) (s^2 + 2 zn wr s + wr^2)/(s^2 + 2 zd wr s + wr^2)``: up to three gain crossovers."""
    import control as ct

    from onnverify.ortsf import LoopDesign

    plant = ct.tf([k], [1 / p, 1]) * ct.tf([1, 2 * zn * wr, wr * wr], [1, 2 * zd * wr, wr * wr])
    return LoopDesign(plant, delay_s=delay_s, name="notch")


def _pm_loops(*, with_compensator: bool = False) -> Any:
    """Delayed loops for the phase-margin formulas: several gain crossovers often (notches, resonances)."""
    notches = st.builds(notch_loop, st.floats(2.0, 8.0), st.floats(1.0, 5.0), st.floats(3.0, 10.0), st.floats(0.1, 0.4),
                        st.floats(0.01, 0.1), st.floats(0.0, 0.3))
    base = st.one_of(notches, st.builds(lambda d, dt: d.with_delay(dt), _t4_loops(), st.floats(0.0, 1.0)))
    if not with_compensator:
        return base
    from onnverify import strategies as ost

    return st.builds(lambda d, c: d.with_compensator(c.transfer_function), base, ost.lead_compensators())


@certificates.register
class RobustnessRadius(_DesignClaim):
    id = "T4.robustness_radius"
    source = "eq:ortsf_control_robustness"
    statement = "System stability is maintained if ||Delta G||_inf < r_robust := ln(gamma)/(K_c dt ||G||_Hinf)."
    reading = ("For every stable additive plant perturbation Delta G with ||Delta G||_inf < r_robust the loop "
               "C (G + Delta G) e^{-s dt} (dt the design delay) is stable; Delta G = 0 included, so a nominal loop that is "
               "unstable at dt refutes it outright (radius 0). By the small-gain theorem (necessary and sufficient for "
               "unstructured stable perturbations) the exact radius is r_true = 1/||C e^{-s dt}/(1 + L)||_inf, so the claim "
               "holds iff r_robust <= r_true. Stability at dt comes from the stability chart's closed-form count. A "
               "refutation is confirmed by an explicit first-order all-pass Delta G whose norm is certified below r_robust "
               "(recomputed from certified gamma, K_c, ||G||_inf) and whose perturbed loop has a certified right-half-plane "
               "root at dt. r_robust has the unit 1/(gain x s) while ||Delta G|| has the plant's unit: a dimensional "
               "inconsistency, reported as a flag. r_true is a numerical sup (dense grid, refined): a HOLDS is numerical.")
    units = "1"
    for_all = True
    literal_assumptions = T4_LITERAL
    assumption_statements = ("C G stable at zero delay", "gamma > 1", "|C(jw)| <= K_c", "G stable and proper (not literal)",
                             "dt > 0 (not literal: the radius divides by dt)")
    search_space = "the loops of T4.delay_bound's search, each with a delay drawn in (0.01, 2) s"

    def canonical_input(self) -> Any:
        return cc.paper_numbers_design()

    def strategy(self) -> Any:
        return st.builds(lambda d, dt: d.with_delay(dt), _t4_loops(), st.floats(0.01, 2.0))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        design = self._check(input)
        c = _common(design)
        dt = design.delay_s
        assumptions = _t4_assumptions(c)
        assumptions.append(Assumption("positive_delay", "dt > 0 (the radius divides by dt)", dt > 0, f"dt = {dt!r}",
                                      source="", literal=False))
        gamma, k_c, g_norm = c["nominal"].gain_margin, c["k_c"], c["g_norm"]
        quantities = [Quantity("gamma", gamma), Quantity("K_c", k_c, "1", "sup_w |C(jw)|"), Quantity("Hinf_G", g_norm),
                      Quantity("delay", dt, "s"),
                      Quantity("dimensionally_consistent", 0.0, "flag",
                               "0: ln(gamma)/(K_c dt ||G||) has the unit 1/(gain s), ||Delta G|| the plant's unit")]
        constants = [_kc_constant(k_c), FreeConstant("dt", "user", value=dt, unit="s", admissible="the design's delay")]
        if any(a.holds is not True for a in assumptions):
            d = decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
            return Evidence(d, None, None, tuple(quantities), tuple(assumptions), constants=tuple(constants))
        r_claim = math.log(gamma) / (k_c * dt * g_norm) if math.isfinite(gamma) else math.inf
        quantities.append(Quantity("r_robust_claimed", r_claim, "1", "ln(gamma)/(K_c dt ||G||_inf)"))
        nominal_at_dt = _stable_at(design, dt)
        quantities.append(Quantity("nominal_stable_at_dt", float(nominal_at_dt), "flag", "stability chart at dt"))
        from onnverify.ortsf import analyze_loop

        at_dt = analyze_loop(design, allow_unstable=True, gain_margin=False)
        artifacts = _plots(design, dt, at_dt, self.id)
        if not nominal_at_dt:
            # Delta G = 0 is inside every radius > 0: the nominal loop must itself be stable at dt
            def recheck0() -> tuple[bool | None, Rigor]:
                # a root search that ran and enclosed none does not confirm the float chart (False:
                # INCONCLUSIVE), which is not "no recheck exists" (None: REFUTED at the float rigor)
                return cc.unstable_witness(design, dt)[0] is True, Rigor.EXACT

            d = decide(measured=r_claim if math.isfinite(r_claim) else 1e300, bound=0.0, sense="<=", band=0.0,
                       rigor=Rigor.NUMERICAL, assumptions=assumptions, recheck=recheck0)
            quantities.append(Quantity("r_true", 0.0, "1", "the nominal loop is unstable at dt: Delta G = 0 refutes"))
            return Evidence(d, 0.0, r_claim, tuple(quantities), tuple(assumptions), artifacts=artifacts,
                            constants=tuple(constants))
        r_true, w_star, target = cc.robust_radius(design)
        quantities.append(Quantity("r_true", r_true, "1", f"1/||C e^(-s dt)/(1+L)||_inf, peak at w = {w_star:.6g} rad/s"))

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            with flint.ctx.workprec(128):
                zero, _, g_b, k_b, h_b = _bound_balls(design)
                if zero != (0, False) or any(v is None or (isinstance(v, float) and math.isinf(v)) for v in (k_b, h_b)) \
                        or g_b is None or not (isinstance(g_b, float) or g_b > 1):
                    # the certified gamma, K_c, ||G||_inf (or the zero-delay stability) could not be
                    # re-proved: the recheck ran and does not confirm (False), it is not absent (None)
                    return False, Rigor.EXACT
                r_ball = None if isinstance(g_b, float) else g_b.log() / (k_b * flint.arb(dt) * h_b)
            limit = r_claim if math.isfinite(r_claim) else 4 * r_true
            for factor in (1.001, 1.01, 1.05, 1.2, 1.5, 2.0, 3.0):
                if factor * r_true >= limit:
                    break
                perturbed = cc.perturbed(design, factor * r_true, w_star, target)
                if _stable_at(perturbed, dt):
                    continue
                dg = perturbed.plant - design.plant
                norm = cc.certified_axis_sup(dg.num[0][0], dg.den[0][0])
                if norm is None or isinstance(norm, float) or (r_ball is not None and not norm < r_ball):
                    continue
                if cc.certified_in_hinf(dg.den[0][0]) is not True:
                    continue
                ok, rigor, _ = cc.unstable_witness(perturbed, dt)
                if ok:
                    return True, rigor
            return False, Rigor.EXACT  # no certified Delta G inside the radius destabilizes: not confirmed

        if math.isfinite(r_claim):
            d = decide(measured=r_claim, bound=r_true, sense="<=", band=band_for(tolerance, r_true, r_claim),
                       rigor=Rigor.NUMERICAL, assumptions=assumptions, recheck=recheck)
            return Evidence(d, r_true, r_claim, tuple(quantities), tuple(assumptions), artifacts=artifacts,
                            constants=tuple(constants))
        perturbed = cc.perturbed(design, 1.01 * r_true, w_star, target)
        z = min(_float_chart(perturbed, dt).rhp_root_count(dt), _MAX_COUNT)
        quantities.append(Quantity("rhp_roots_with_witness_perturbation", z, "1",
                                   f"||Delta G|| = 1.01 r_true (capped at {_MAX_COUNT:g}: a neutral loop has infinitely many)"))
        d = decide(measured=float(z), bound=0.5, sense="<=", band=_COUNT_BAND, rigor=Rigor.NUMERICAL,
                   assumptions=assumptions, recheck=recheck)
        return Evidence(d, 0.5, float(z), tuple(quantities), tuple(assumptions), artifacts=artifacts,
                        units="closed-loop RHP roots with a perturbation inside the claimed radius", constants=tuple(constants))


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
    for_all = True
    literal_assumptions = (
        LiteralAssumption("has_crossover", "f_c is the loop's gain crossover frequency (the symbol presumes one)",
                          "eq:phase_lag"),
    )
    assumption_statements = ("the loop has a gain crossover", "closed loop stable at zero delay (not literal)")
    search_space = ("delayed loops (delay in [0, 1] s) from T4.delay_bound's families and notch/resonance plants "
                    "with three gain crossovers")

    def canonical_input(self) -> Any:
        # three gain crossovers; at 0.15 s a crossover other than the design-margin one binds
        return notch_loop(4.7, 2.7, 5.9, 0.2, 0.03, 0.15)

    def strategy(self) -> Any:
        return _pm_loops()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.ortsf import analyze_loop

        design = self._check(input)
        dt = design.delay_s
        a = analyze_loop(design, allow_unstable=True, gain_margin=False)
        wc = list(a.gain_crossovers_rad_s)
        assumptions = [
            Assumption("has_crossover", "|L(jw)| = 1 at some w > 0", bool(wc), f"{len(wc)} gain crossover(s)",
                       source="eq:phase_lag"),
            Assumption("nominal_stable", "closed loop stable at zero delay (a phase margin presumes it)",
                       a.stable_at_zero_delay, "", source="", literal=False),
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
        # f_c is "the" crossover: with several, the paper names none. The verdict is reported for every
        # choice, and a refutation stands only if the formula fails for each of them.
        others = [w for w in wc if abs(phi_design - math.degrees(w * dt) - exact_pm) <= band]
        fc_constant = FreeConstant(
            "f_c", "quantified" if len(wc) > 1 else "paper", value=f_c, unit="Hz",
            admissible="the gain crossover(s) of the loop: " + ", ".join(f"{w / (2 * math.pi):.6g} Hz" for w in wc),
            verdict_as_function=("; ".join(f"f_c = {w / (2 * math.pi):.6g} Hz: "
                                           f"{'HOLDS' if abs(phi_design - math.degrees(w * dt) - exact_pm) <= band else 'REFUTED'}"
                                           for w in wc) if len(wc) > 1 else ""))
        if d.verdict is Verdict.REFUTED and others:
            d = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, d.slack,
                         f"the formula fails with f_c at the design-margin crossover but holds with f_c = "
                         f"{others[0] / (2 * math.pi):.6g} Hz (another crossover; the paper names none)")
        return Evidence(d, formula, exact_pm, quantities, tuple(assumptions), artifacts=_plots(design, dt, a, self.id),
                        constants=(fc_constant,))


@certificates.register
class CompensatedPhaseMargin(_DesignClaim):
    id = "PM.compensated"
    source = "eq:phase_margin (line 1589, the discussion form), eq:ortsf_phase_margin"
    statement = "phi_eff = phi_design - 360 f_c dt + phi_comp, with phi_comp = angle C_delay(j 2 pi f_c)."
    reading = ("phi_design and f_c are the phase margin and crossover (Hz) of the uncompensated, undelayed loop C G; "
               "C_delay is the design's compensator; phi_eff is the exact phase margin of C_delay C G e^{-s dt} (min over "
               "its own crossovers, which move when |C_delay(j w_c)| != 1). Equality is checked. The form checked is the "
               "discussion form (the second eq:phase_margin, line 1581), which has no Delta f_c or epsilon; "
               "eq:ortsf_phase_margin's Delta f_c and epsilon are left free by the paper and are not part of it.")
    units = "deg"
    for_all = True
    literal_assumptions = (
        LiteralAssumption("has_compensator", "C_delay, the compensator whose angle is phi_comp, exists",
                          "eq:phase_margin (line 1589)"),
        LiteralAssumption("crossovers", "f_c is a gain crossover frequency (of the uncompensated loop; the compensated loop "
                          "must have one for phi_eff)", "eq:phase_margin (line 1589)"),
    )
    assumption_statements = ("the design has a compensator", "both loops have a gain crossover",
                             "both stable at zero delay (not literal)")
    search_space = "the loops of PM.delay's search with a classical lead compensator (5..75 degrees at 0.1..100 rad/s)"

    def from_user(self, scene: Any = None, design: Any = None) -> Any:
        return design if design is not None and design.compensator is not None else None

    def strategy(self) -> Any:
        return _pm_loops(with_compensator=True)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.ortsf import LoopDesign, analyze_loop

        design = self._check(input)
        dt = design.delay_s
        src = "eq:phase_margin (line 1589)"
        base = LoopDesign(design.plant, design.controller, None, delay_s=0.0)
        a0 = analyze_loop(base, allow_unstable=True, gain_margin=False)
        assumptions = [Assumption("has_compensator", "the design has a compensator C_delay", design.compensator is not None, "",
                                  source=src)]
        if design.compensator is None:
            assumptions.append(Assumption("crossovers", "both loops have a gain crossover", bool(a0.gain_crossovers_rad_s) and None,
                                          f"{len(a0.gain_crossovers_rad_s)} uncompensated; no compensated loop", source=src))
            return Evidence(decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions), None, None,
                            assumptions=tuple(assumptions))
        a = analyze_loop(design, allow_unstable=True, gain_margin=False)
        assumptions += [
            Assumption("crossovers", "both loops have a gain crossover", bool(a0.gain_crossovers_rad_s and a.gain_crossovers_rad_s),
                       f"{len(a0.gain_crossovers_rad_s)} uncompensated, {len(a.gain_crossovers_rad_s)} compensated", source=src),
            Assumption("nominal_stable", "both loops stable at zero delay (a phase margin presumes it)",
                       a0.stable_at_zero_delay and a.stable_at_zero_delay, "", source="", literal=False),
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


def lead_canonical() -> Any:
    """eq:lead_comp's compensator K_c (1 + alpha T s)/(1 + T s), K_c = 1.2, alpha = 0.5, T = 0.1 s, in a loop
    that meets eq:lead_comp's gain bound: the paper-numbers plant (||G|| = 0.8) with a 0.05 s delay."""
    from onnverify.ortsf import LoopDesign, paper_lead_comp

    base = cc.paper_numbers_design()
    return LoopDesign(base.plant, 1.0, paper_lead_comp(1.2, 0.5, 0.1).transfer_function, delay_s=0.05,
                      name="lead_in_the_stated_range")


def _lead_gain_bound(design: Any, k_c: float) -> Assumption:
    """eq:lead_comp's K_c <= ln(gamma)/(||G||_Hinf dt), with gamma read both as the gain margin of the
    loop with the compensator and without it (the paper does not say which): undecided if they disagree."""
    from onnverify.ortsf import LoopDesign, analyze_loop
    from onnverify.ortsf.analysis import hinf_norm

    g_norm, _ = hinf_norm(design.plant, field="plant")
    dt = design.delay_s
    results, texts = [], []
    for label, d in (("with C_delay", design.with_delay(0.0)),
                     ("without C_delay", LoopDesign(design.plant, design.controller, None, delay_s=0.0))):
        a = analyze_loop(d, allow_unstable=True)
        gamma = a.gain_margin
        if gamma is None or not (gamma > 1):
            bound = -math.inf if gamma is not None else math.nan  # ln(gamma) <= 0, or no gain margin at all
        elif math.isinf(gamma) and math.isinf(g_norm):
            bound = math.nan  # inf / inf
        elif dt == 0 or math.isinf(gamma):
            bound = math.inf
        else:
            bound = math.log(gamma) / (g_norm * dt) if math.isfinite(g_norm) else 0.0
        results.append(k_c <= bound if not math.isnan(bound) else None)
        texts.append(f"{label}: gamma = {gamma!r}, bound = {bound:.6g}")
    holds = results[0] if results[0] == results[1] else None
    return Assumption("gain_bound", "K_c <= ln(gamma)/(||G||_Hinf dt)", holds,
                      f"K_c = {k_c:.6g}; " + "; ".join(texts), source="eq:lead_comp")


_LEAD_FORM = "the compensator is K_c (1 + alpha T s)/(1 + T s) with K_c != 0, T != 0 (eq:lead_comp's form)"


@certificates.register
class LeadSign(_DesignClaim):
    id = "PM.lead_sign"
    source = "eq:lead_comp"
    statement = "T_delay(s) = K_c (1 + alpha T s)/(1 + T s) with 0 < alpha < 1 is a lead compensator (adds phase)."
    reading = ("For the design's first-order compensator K_c (1 + alpha T s)/(1 + T s) in the stated class (0 < alpha < 1, "
               "K_c <= ln(gamma)/(||G|| dt)), the phase it adds, arg T_delay(jw) - arg T_delay(0), is > 0 (a lead). "
               "Decided analytically for every w > 0: (1 + j alpha T w)(1 - j T w) = 1 + alpha T^2 w^2 + j (alpha - 1) T w, "
               "so the added phase has the exact sign of (alpha - 1) T at every w > 0 and its extreme value is "
               "sign(T) asin((alpha - 1)/(alpha + 1)) at w = 1/(|T| sqrt(alpha)) (measured). Over the class: every member "
               "with T > 0 (a stable compensator) lags at every frequency, so the statement is refuted by any of them; "
               "only an unstable compensator (T < 0) adds phase.")
    units = "deg"
    for_all = True
    literal_assumptions = (
        LiteralAssumption("alpha_range", "0 < alpha < 1", "eq:lead_comp"),
        LiteralAssumption("gain_bound", "K_c <= ln(gamma)/(||G||_Hinf dt)", "eq:lead_comp"),
    )
    assumption_statements = ("the compensator is first order (the form)", "0 < alpha < 1", "K_c <= ln(gamma)/(||G|| dt)")
    search_space = ("stable plants with a controller and a compensator K_c (1 + alpha T s)/(1 + T s), K_c in (0.05, 2), "
                    "alpha in (0.01, 0.99), T in (1e-3, 10) s (and T < 0 sometimes), delay in [0, 0.2] s")

    def canonical_input(self) -> Any:
        return lead_canonical()

    def from_user(self, scene: Any = None, design: Any = None) -> Any:
        if design is None or design.compensator is None or cc.first_order(design.compensator) is None:
            return None
        return design

    def strategy(self) -> Any:
        return _lead_loops(st.floats(0.01, 0.99))

    def _alpha_assumption(self, alpha: Fraction) -> Assumption:
        return Assumption("alpha_range", "0 < alpha < 1", 0 < alpha < 1, f"alpha = {float(alpha):.9g}",
                          float(min(alpha, 1 - alpha)), source="eq:lead_comp")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        design = self._check(input)
        params = None if design.compensator is None else cc.first_order(design.compensator)
        form = Assumption("first_order", _LEAD_FORM, params is not None, "", source="", literal=False)
        if params is None:
            unknown = [Assumption(a.name, a.statement, None, "no first-order compensator", source=a.source)
                       for a in self.literal_assumptions]
            return Evidence(decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=[form, *unknown]),
                            None, None, assumptions=(form, *unknown))
        k_c, alpha, T = params
        assumptions = [form, self._alpha_assumption(alpha), _lead_gain_bound(design, float(k_c))]
        if not all(a.holds for a in assumptions):
            return Evidence(decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions),
                            None, None, assumptions=tuple(assumptions))
        return self._phase_evidence(k_c, alpha, T, assumptions, tolerance)

    def _phase_evidence(self, k_c: Fraction, alpha: Fraction, T: Fraction, assumptions: list[Assumption],
                        tolerance: Any) -> Evidence:
        a, t = float(alpha), float(T)
        sign_t = 1.0 if t > 0 else -1.0
        extreme = sign_t * math.degrees(math.asin((a - 1) / (a + 1)))
        w_ext = 1.0 / (abs(t) * math.sqrt(a))
        quantities = (
            Quantity("K_c", float(k_c)), Quantity("alpha", a), Quantity("T", t, "s"),
            Quantity("extreme_added_phase", extreme, "deg", f"at w = {w_ext:.6g} rad/s; the sign is that of (alpha - 1) T"),
            Quantity("sign_alpha_minus_1_times_T", float(np.sign(float((alpha - 1) * T))), "1", "exact (rationals)"),
        )
        w = np.logspace(math.log10(w_ext) - 3, math.log10(w_ext) + 3, 200)
        phase = np.degrees(np.arctan(a * t * w) - np.arctan(t * w))
        artifacts = {"plots": [{"type": "series", "title": "added phase of K_c (1 + alpha T s)/(1 + T s)", "x": w.tolist(),
                                "ys": {"phase_deg": phase.tolist()}, "xlabel": "w [rad/s]", "ylabel": "phase [deg]", "logx": True}]}

        def recheck() -> tuple[bool | None, Rigor]:
            # Im((1 + j alpha T w)(1 - j T w)) = (alpha - 1) T w and Re = 1 + alpha T^2 w^2 > 0: the added phase
            # has the exact sign of (alpha - 1) T at every w > 0 (K_c only sets the phase at w = 0)
            return bool((alpha - 1) * T <= 0), Rigor.EXACT

        d = decide(measured=extreme, bound=0.0, sense=">=", band=band_for(tolerance, 90.0), rigor=Rigor.NUMERICAL,
                   assumptions=assumptions, recheck=recheck, decisive_recheck=True)
        if d.verdict is Verdict.HOLDS and d.rigor is not Rigor.EXACT and recheck()[0] is False:
            d = Decision(Verdict.HOLDS, Rigor.EXACT, d.slack, d.reason + "; (alpha - 1) T > 0 exactly")
        return Evidence(d, 0.0, extreme, quantities, tuple(assumptions), artifacts=artifacts)


def _lead_loops(alphas: Any) -> Any:
    import control as ct

    from onnverify.ortsf import LoopDesign

    def build(plant_design: Any, k: float, alpha: float, T: float, flip: bool, dt: float) -> Any:
        T = -T if flip else T
        comp = ct.tf([k * alpha * T, k], [T, 1.0])
        return LoopDesign(plant_design.plant, plant_design.controller, comp, delay_s=dt)

    plants = st.one_of(st.just(cc.paper_numbers_design()), _t4_loops())
    return st.builds(build, plants, st.floats(0.05, 2.0), alphas, st.floats(1e-3, 10.0),
                     st.sampled_from([False, False, False, True]), st.floats(0.0, 0.2))


@certificates.register
class SmithCausal(_DesignClaim):
    id = "ORTSF.causal"
    source = "eq:smith_robust, alg:ortsf"
    statement = ("The modified Smith predictor T_delay(s) = G^-1 e^{s dt} / (1 + (G^-1 e^{s dt} - Ghat^-1 e^{s dhat}) "
                 "G e^{-s dt}) is a realizable delay compensator.")
    reading = ("With the nominal model equal to the design's plant (Ghat = G, dhat = dt), T_delay = G^-1 e^{s dt}: it is "
               "realizable iff it is proper (G^-1 bounded at high frequency: G biproper) and causal (no time advance: "
               "dt = 0). Measured: the number of violated conditions (0 = realizable); both are decided exactly from the "
               "polynomial degrees and the sign of dt. Ghat and dhat are inputs of the statement (it is claimed for the "
               "estimates one has), not constants: a LoopDesign carries none, so the input checked is the ideal one the "
               "predictor is designed for, the perfect model. For other estimates (reported, not the verdict): "
               "T = G^-1 e^{s dt}/(2 - (G/Ghat) e^{s (dhat - dt)}) keeps a time advance min(dt, 2 dt - dhat), so it is "
               "non-causal for every dhat < 2 dt whatever Ghat; only dhat >= 2 dt with reldeg(Ghat) >= 2 reldeg(G) "
               "is causal and proper. The alg:ortsf first-order compensator (1 + tau_D s)/(1 + tau_D s/K_c) is proper and "
               "causal for K_c > 0 (reported).")
    units = "violated conditions"
    for_all = True
    literal_assumptions = (
        LiteralAssumption("estimates", "Ghat(s) and hat(dt) are the nominal model and delay estimates (of G and dt)",
                          "eq:smith_robust"),
    )
    assumption_statements = ("Ghat, dhat estimate G, dt (here: the perfect model)",)
    search_space = "the library's random stable loop designs with a delay in [0, 2] s (onnverify.strategies.loop_designs)"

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
            Quantity("model_delay_threshold", 2 * design.delay_s, "s",
                     "T keeps a time advance min(dt, 2 dt - dhat) > 0 for every delay estimate dhat below this, whatever Ghat"),
        )
        artifacts = {"plots": [{"type": "series", "title": "|T_delay(jw)| of eq:smith_robust", "x": w.tolist(),
                                "ys": {"abs_T": growth.tolist()}, "xlabel": "w [rad/s]", "ylabel": "|T|", "logx": True, "logy": True}]}

        def recheck() -> tuple[bool | None, Rigor]:
            num, den = cc.trim(design.plant.num[0][0]), cc.trim(design.plant.den[0][0])
            improper = (den.size - 1) > (num.size - 1)  # exact: leading coefficients are nonzero binary64 numbers
            return bool(improper or Fraction(design.delay_s) > 0), Rigor.EXACT

        estimates = Assumption("estimates", self.literal_assumptions[0].statement, True,
                               "Ghat = G and dhat = dt: the perfect model, an estimate with zero error", source="eq:smith_robust")
        d = decide(measured=float(violations), bound=0.5, sense="<=", band=_COUNT_BAND, rigor=Rigor.EXACT,
                   assumptions=[estimates], recheck=recheck)
        return Evidence(d, 0.5, float(violations), quantities, (estimates,), artifacts=artifacts,
                        reading=self.reading + " " + "; ".join(r.reasons))


# --------------------------------------------------------------------------- the paper's numeric example


class DelayExample:
    """The figures of the paper's delay example (eq:delay_numeric) and of its experimental bound.

    ``gamma, k_c, hinf_g``: the "typical" constants of eq:delay_numeric; ``stated_numerator``,
    ``stated_denominator``, ``stated_result_s``: its printed 0.916, 0.96 and 0.954 s;
    ``stated_gain_margin_db``: the "8 dB" printed beside gamma = 2.5 (optional).
    ``bound_figures_ms``: every figure the paper prints for the one experimental Theorem-4 bound,
    by where it is printed; ``measured_ms``: the measured delay margin (eq:delay_empirical).
    Numbers are kept as the decimals the paper prints (``repr`` of the float) and compared exactly.
    """

    FIELDS = ("gamma", "k_c", "hinf_g", "stated_numerator", "stated_denominator", "stated_result_s", "measured_ms")

    def __init__(self, *, bound_figures_ms: Mapping[str, float], stated_gain_margin_db: float | None = None,
                 **values: Any) -> None:
        missing = [f for f in self.FIELDS if f not in values]
        unknown = sorted(set(values) - set(self.FIELDS))
        if missing or unknown:
            raise ClaimInputError(f"DelayExample: missing {missing}, unknown {unknown}", field=(missing or unknown)[0])
        for f in self.FIELDS:
            setattr(self, f, _finite(f, values[f]))
        if not (self.gamma > 1 and self.k_c > 0 and self.hinf_g > 0):
            raise ClaimInputError("gamma > 1, k_c > 0 and hinf_g > 0 are required", field="gamma")
        if not isinstance(bound_figures_ms, Mapping) or not bound_figures_ms:
            raise ClaimInputError(f"bound_figures_ms={bound_figures_ms!r}: expected a non-empty {{where: ms}} mapping",
                                  field="bound_figures_ms")
        self.bound_figures_ms = {str(k): _finite(f"bound_figures_ms[{k!r}]", v) for k, v in bound_figures_ms.items()}
        self.stated_gain_margin_db = None if stated_gain_margin_db is None else _finite("stated_gain_margin_db",
                                                                                         stated_gain_margin_db)

    def to_dict(self) -> dict[str, Any]:
        return {**{f: getattr(self, f) for f in self.FIELDS}, "bound_figures_ms": dict(self.bound_figures_ms),
                "stated_gain_margin_db": self.stated_gain_margin_db}


def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise ClaimInputError(f"{name}={value!r}: expected a finite number", field=name)
    return float(value)


#: The paper's figures: eq:delay_numeric, and the experimental bound as printed in
#: eq:delay_empirical ("theory"), eq:delay_comparison ("proven"), the caption of fig:phase_margin,
#: eq:deployment_specifications (thm:deployment_bounds) and tab:performance_comparison.
PAPER_DELAY_EXAMPLE = DelayExample(
    gamma=2.5, k_c=1.2, hinf_g=0.8, stated_numerator=0.916, stated_denominator=0.96, stated_result_s=0.954,
    measured_ms=52.0, stated_gain_margin_db=8.0,
    bound_figures_ms={"eq:delay_empirical (theory)": 55.0, "eq:delay_comparison (proven)": 52.0,
                      "fig:phase_margin caption (theoretical limit)": 52.0,
                      "eq:deployment_specifications (Thm 4)": 52.0, "tab:performance_comparison (proven)": 52.0},
)


def _rounding(value: float) -> Fraction:
    """Half a unit in the last printed decimal of ``value``, exactly."""
    text = repr(float(value))
    if "e" in text or "E" in text:
        return Fraction(0)  # not a printed decimal: compared as it is
    text = text.rstrip("0").rstrip(".") if "." in text else text
    decimals = len(text.split(".")[1]) if "." in text else 0
    return Fraction(1, 2 * 10**decimals)


def _printed(value: float) -> Fraction:
    return Fraction(repr(float(value)))  # the printed decimal, exactly


@certificates.register
class DelayNumericExample(Claim):
    id = "P.delay_example"
    source = "eq:delay_numeric, eq:delay_empirical, eq:delay_comparison, fig:phase_margin"
    statement = ("For gamma = 2.5, K_c = 1.2, ||G|| = 0.8: dt_max = ln(2.5)/(1.2 x 0.8) = 0.916/0.96 = 0.954 s "
                 "(eq:delay_numeric). For the experiment, the Theorem-4 bound is printed as 55 ms ('theory', "
                 "eq:delay_empirical) and as 52 ms ('proven', eq:delay_comparison, fig:phase_margin, "
                 "eq:deployment_specifications, tab:performance_comparison), with 52 ms measured.")
    reading = ("Two sub-checks on the paper's own figures, decided exactly (printed decimals as rationals, ln in ball "
               "arithmetic); no assumption and no constant of ours enters. (a) arithmetic of eq:delay_numeric: each printed "
               "figure (0.916, 0.96, 0.954 from ln(2.5)/0.96 and from 0.916/0.96, 8 dB for gamma = 2.5) equals the "
               "computed value up to half a unit "
               "of its last printed decimal. (b) consistency of the experimental bound: every pair of figures printed for the "
               "same bound agrees up to their roundings, and the measured delay margin is not below any of them (a sufficient "
               "condition for stability can never exceed the true delay margin it guarantees). Measured: the largest "
               "discrepancy over both, in units of the allowed rounding (<= 1 holds); the reason names the sub-check that "
               "decides. The 0.954 s of (a) uses 'typical' constants the experiment is not said to use, so it is never "
               "compared with the ms figures of (b).")
    input_kind = "delay_example"
    units = "rounding units"
    literal_assumptions = (
        LiteralAssumption("gain_margin_above_one", "the example instantiates Theorem 4: gamma > 1 (gamma = 2.5, '8 dB'), "
                          "K_c > 0, ||G||_Hinf > 0", "eq:delay_numeric, thm:delay_small_gain"),
    )
    decides_statement = True  # arithmetic on the printed figures: the evaluation decides the whole statement
    search_space = ("delay examples with random constants gamma in (1.1, 10), K_c, ||G|| in (0.1, 5) printed to 3 decimals "
                    "(or perturbed), and 1-4 experimental figures consistent or not with a measured value")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import flint

        if not isinstance(input, DelayExample):
            raise ClaimInputError(f"input: expected a DelayExample, got {type(input).__name__}", field="input")
        x = input

        def q(v: Fraction) -> Any:
            return flint.arb(flint.fmpq(v.numerator, v.denominator))

        checks: list[tuple[str, str, Any, Fraction, Fraction]] = []  # (sub-check, what, |diff| ball, allowed, -)
        with flint.ctx.workprec(256):
            g, k, h = q(_printed(x.gamma)), q(_printed(x.k_c)), q(_printed(x.hinf_g))
            num, den = g.log(), k * h
            sn, sd, sr = _printed(x.stated_numerator), _printed(x.stated_denominator), _printed(x.stated_result_s)
            arithmetic = [
                ("ln(gamma) vs the printed numerator", num, sn, _rounding(x.stated_numerator)),
                ("K_c ||G|| vs the printed denominator", den, sd, _rounding(x.stated_denominator)),
                ("ln(gamma)/(K_c ||G||) vs the printed result", num / den, sr, _rounding(x.stated_result_s)),
                ("printed numerator / printed denominator vs the printed result", q(sn) / q(sd), sr,
                 _rounding(x.stated_result_s)),
            ]
            if x.stated_gain_margin_db is not None:
                db = 20 * g.log() / flint.arb(10).log()
                arithmetic.append(("20 log10(gamma) vs the printed gain margin in dB", db, _printed(x.stated_gain_margin_db),
                                   _rounding(x.stated_gain_margin_db)))
            for what, value, stated, allowed in arithmetic:
                checks.append(("(a) arithmetic", what, abs(value - q(stated)), allowed))
            figures = list(x.bound_figures_ms.items())
            for i, (wa, fa) in enumerate(figures):
                for wb, fb in figures[i + 1:]:
                    allowed = _rounding(fa) + _rounding(fb)
                    checks.append(("(b) consistency", f"{wa} = {fa:g} ms vs {wb} = {fb:g} ms",
                                   q(abs(_printed(fa) - _printed(fb))), allowed))
                shortfall = _printed(fa) - _printed(x.measured_ms)  # > 0: measured below the bound
                allowed = _rounding(fa) + _rounding(x.measured_ms)
                checks.append(("(b) consistency", f"measured {x.measured_ms:g} ms not below {wa} = {fa:g} ms",
                               q(max(shortfall, Fraction(0))), allowed))
            ratios = []
            exact_verdicts: list[bool | None] = []
            for sub, what, diff, allowed in checks:
                a = q(allowed) if allowed else None
                if a is None:
                    exact_verdicts.append(True if diff > 0 else (False if diff.is_zero() else None))
                    ratios.append(math.inf if diff > 0 else 0.0)
                    continue
                exact_verdicts.append(True if diff > a else (False if diff <= a else None))
                ratios.append(float((diff / a).mid()))
        worst = max(ratios)
        quantities = [
            Quantity("computed_numerator", float(num.mid()), "1", "ln(gamma)"),
            Quantity("computed_denominator", float(den.mid()), "1", "K_c ||G||_inf"),
            Quantity("computed_result_s", float((num / den).mid()), "s", "ln(gamma)/(K_c ||G||_inf) (eq:delay_numeric)"),
            Quantity("small_gain_product", float(den.mid()), "1", "K_c ||G||: < 1 makes |L| < 1, stable at every delay"),
            Quantity("measured_ms", x.measured_ms, "ms", "eq:delay_empirical"),
            *(Quantity(f"bound_figure_ms[{w}]", v, "ms", "printed for the experimental Theorem-4 bound")
              for w, v in x.bound_figures_ms.items()),
        ]
        for (sub, what, _, _), r in zip(checks, ratios):
            quantities.append(Quantity(f"{sub}: {what}", r, "rounding units", "discrepancy / allowed rounding (<= 1 agrees)"))
        failed = [(sub, what) for (sub, what, _, _), v in zip(checks, exact_verdicts) if v is True]
        undecided = [what for (_, what, _, _), v in zip(checks, exact_verdicts) if v is None]
        decided_by = sorted({sub for sub, _ in failed})
        arith_ok = not any(s == "(a) arithmetic" for s, _ in failed)
        note = (f" Decided by sub-check {' and '.join(decided_by)}: " + "; ".join(w for _, w in failed) + "."
                if failed else " Both sub-checks agree with the printed figures.")
        note += f" Sub-check (a) arithmetic {'agrees' if arith_ok else 'fails'}."

        def recheck() -> tuple[bool | None, Rigor]:
            if failed:
                return True, Rigor.EXACT
            return (None if undecided else False), Rigor.EXACT

        premise = Assumption("gain_margin_above_one", self.literal_assumptions[0].statement,
                             x.gamma > 1 and x.k_c > 0 and x.hinf_g > 0,
                             f"gamma = {x.gamma:g}, K_c = {x.k_c:g}, ||G|| = {x.hinf_g:g}", x.gamma - 1,
                             source=self.literal_assumptions[0].source)
        d = decide(measured=worst if math.isfinite(worst) else 1e300, bound=1.0, sense="<=", band=band_for(tolerance),
                   rigor=Rigor.NUMERICAL, assumptions=[premise], recheck=recheck, decisive_recheck=True)
        return Evidence(d, 1.0, worst, tuple(quantities), (premise,), reading=self.reading + note)

    def strategy(self) -> Any:
        @st.composite
        def examples(draw: Any) -> DelayExample:
            g = draw(st.floats(1.1, 10.0))
            k = draw(st.floats(0.1, 5.0))
            h = draw(st.floats(0.1, 5.0))
            ratio = math.log(g) / (k * h)
            slip = draw(st.sampled_from([0.0, 0.0, 0.002, -0.01]))
            n_fig = draw(st.integers(1, 4))
            base = draw(st.integers(10, 200))
            figs = {f"figure {i}": float(base + draw(st.sampled_from([0, 0, 0, 3, -2]))) for i in range(n_fig)}
            measured = float(base + draw(st.sampled_from([0, 5, -3])))
            return DelayExample(gamma=round(g, 3), k_c=round(k, 3), hinf_g=round(h, 3),
                                stated_numerator=round(math.log(round(g, 3)), 3) + slip,
                                stated_denominator=round(round(k, 3) * round(h, 3), 3),
                                stated_result_s=round(ratio, 3), measured_ms=measured, bound_figures_ms=figs)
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
    reading_of = "PM.lead_sign"
    relaxes = ("alpha_range", "gain_bound")
    relaxation = ("replaces eq:lead_comp's 0 < alpha < 1 by alpha > 1, the range in which the form is a lead, and drops "
                  "the gain bound K_c <= ln(gamma)/(||G|| dt), which does not enter the phase; it adds K_c > 0, T > 0 "
                  "(a stable compensator with a positive gain)")
    statement = "K_c (1 + alpha T s)/(1 + T s) with K_c > 0, T > 0 is a lead (adds phase at every w > 0) iff alpha > 1."
    reading = ("For the design's first-order compensator K_c (1 + alpha T s)/(1 + T s) with K_c > 0, T > 0 and alpha > 1 "
               "(the corrected range): by (1 + j alpha T w)(1 - j T w) = 1 + alpha T^2 w^2 + j (alpha - 1) T w the added "
               "phase has the exact sign of (alpha - 1) T > 0 at every w > 0, and its largest value asin((alpha - 1)/"
               "(alpha + 1)) > 0 (measured). The identity decides the whole class: an exact HOLDS proves the statement "
               "(and alpha < 1 gives the opposite sign, the 'iff'). The class sup of the phase is 90 degrees (alpha -> inf).")
    decides_statement = True
    literal_assumptions = ()
    assumption_statements = ("the compensator is first order", "K_c > 0, T > 0", "alpha > 1 (the corrected range)")
    search_space = "the loops of PM.lead_sign's search with alpha in (1.01, 50) and T > 0"

    def canonical_input(self) -> Any:
        return cc.servo_design()  # the ORTSF lead (1 + tau_D s)/(1 + tau_D s / K_c): alpha = K_c = 2

    def strategy(self) -> Any:
        import control as ct

        from onnverify.ortsf import LoopDesign

        def build(d: Any, k: float, a: float, T: float) -> Any:
            return LoopDesign(d.plant, d.controller, ct.tf([k * a * T, k], [T, 1.0]), delay_s=d.delay_s)

        return st.builds(build, st.one_of(st.just(cc.servo_design()), _t4_loops()), st.floats(0.1, 5.0),
                         st.floats(1.01, 50.0), st.floats(1e-3, 10.0))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        design = self._check(input)
        params = None if design.compensator is None else cc.first_order(design.compensator)
        assumptions = [Assumption("first_order", _LEAD_FORM, params is not None, "", source="", literal=False)]
        if params is not None:
            k_c, alpha, T = params
            assumptions += [
                Assumption("positive", "K_c > 0 and T > 0", k_c > 0 and T > 0, f"K_c = {float(k_c):.6g}, T = {float(T):.6g} s",
                           source="", literal=False),
                Assumption("alpha_range", "alpha > 1 (the corrected range)", alpha > 1, f"alpha = {float(alpha):.9g}",
                           float(alpha - 1), source="eq:lead_comp (corrected)", literal=False),
            ]
        if not all(a.holds for a in assumptions):
            return Evidence(decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions), None,
                            None, assumptions=tuple(assumptions))
        ev = self._phase_evidence(k_c, alpha, T, assumptions, tolerance)
        quantities = (*ev.quantities, Quantity("class_sup_max_phase", 90.0, "deg", "sup over alpha > 1 (alpha -> inf)"))
        return Evidence(ev.decision, ev.bound, ev.measured, quantities, ev.assumptions, artifacts=ev.artifacts)
