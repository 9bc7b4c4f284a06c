"""The trace-predictor claims of ORTSF: ``ORTSF.predictor_lipschitz``, ``ORTSF.prediction_error``,
``ORTSF.prediction_error.corrected`` (claim ids of the paper).

The predictor is :class:`onnverify.ortsf.FiniteDifferencePredictor`,
``P(R(t), R(t-h)) = (1 + r) R(t) - r R(t-h)``, ``r = delta/h`` (eq:predict_discrete).

``L_phi`` is "the transition map Lipschitz constant" (prop:prediction_error, line 1066), the
constant of thm:dynamic_tracking's assumption. The paper never ties it to the predictor, so
for ``ORTSF.predictor_lipschitz`` it comes from the user or is quantified over: the bound
``L_P = 1 + delta L_phi`` holds iff ``L_phi >= X = (||P|| - 1)/delta``, and the certificate
reports that threshold rather than a verdict at a value we picked. A Lipschitz constant of
transition maps is a pure number while ``delta`` is in seconds, so ``1 + delta L_phi`` is not
dimensionally consistent: for a fixed numeric ``L_phi`` the verdict changes with the time unit
(reported as a quantity). For ``ORTSF.prediction_error`` the trace lives on one fixed complex,
whose transition maps are the identity, so ``L_phi >= 1`` and 1 is the tightest value.

Traces are analytic (a polynomial or a sinusoid), so every derivative is known exactly; the
decisions are exact (rationals) for polynomial traces and in ball arithmetic (python-flint)
for sinusoids.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

import certificates
from certificates.registry import Claim, Evidence, band_for, tolerance_value
from certificates.catalog import _dynamics_common as dc
from certificates.catalog import _onn_common as onn
from certificates.catalog._ortsf_traces import Trace, _fmpq, _trace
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
    recheck_outcome,
)
from certificates.errors import ClaimInputError

__all__ = ["PredictionInput", "PredictorInput", "Trace"]


_NORMS = ("euclidean", "max", "current")
_BALL_PRECISIONS = (128, 512)  # bits for the ball-arithmetic decisions on sinusoidal traces

# The paper's assumptions as stated (DESIGN.md, literal assumptions).
LIT_DELTA = LiteralAssumption("delta_expected_delay", "delta = E[Delta t_sys] >= 0, the expected system delay",
                              "def:trace_prediction")
LIT_HISTORY = LiteralAssumption("history_window_positive", "h > 0 is the history window", "eq:predict_discrete")
LIT_TRANSITION = LiteralAssumption(
    "transition_maps_lipschitz",
    "transition maps are uniformly Lipschitz with constant L_phi < infinity (L_phi 'the transition map Lipschitz "
    "constant', line 1066)", "thm:dynamic_tracking")
LIT_DERIVATIVE = LiteralAssumption("derivative_bounded", "||R_dot(t)|| <= M for some bound M > 0",
                                   "thm:dynamic_tracking")


def _window_assumptions(delta: float, h: float) -> list[Assumption]:
    return [
        Assumption(LIT_DELTA.name, LIT_DELTA.statement, delta >= 0, f"delta = {delta!r} s", delta, "s",
                   source=LIT_DELTA.source),
        Assumption(LIT_HISTORY.name, LIT_HISTORY.statement, h > 0, f"h = {h!r} s", h, "s", source=LIT_HISTORY.source),
    ]


# ---------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class PredictorInput:
    """The predictor ``P`` (horizon ``delta = horizon_s``, history ``h = history_s``), the history
    norm (``"euclidean"``, ``"max"`` or ``"current"``) and the user's ``L_phi`` (``None``: the
    verdict is reported as a function of ``L_phi``)."""

    horizon_s: float
    history_s: float
    L_phi: float | None = None
    norm: str = "euclidean"

    def __post_init__(self) -> None:
        object.__setattr__(self, "horizon_s", dc.check_number(self.horizon_s, "horizon_s", nonnegative=True,
                                                              allow_none=False))
        object.__setattr__(self, "history_s", dc.check_number(self.history_s, "history_s", positive=True,
                                                              allow_none=False))
        object.__setattr__(self, "L_phi", dc.check_number(self.L_phi, "L_phi", nonnegative=True))
        if self.norm not in _NORMS:
            raise ClaimInputError(f"norm={self.norm!r}: expected one of {_NORMS}", field="norm")


@dataclass(frozen=True)
class PredictionInput:
    """A trace, the prediction instant ``t_s``, the predictor's ``horizon_s``/``history_s`` and the
    user's ``L_phi`` (``None``: 1, the Lipschitz constant of the identity, the transition map of
    a trace on one fixed complex)."""

    trace: Any
    t_s: float
    horizon_s: float
    history_s: float
    L_phi: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "trace", _trace(self.trace))
        object.__setattr__(self, "t_s", dc.check_number(self.t_s, "t_s", allow_none=False))
        object.__setattr__(self, "horizon_s", dc.check_number(self.horizon_s, "horizon_s", nonnegative=True,
                                                              allow_none=False))
        object.__setattr__(self, "history_s", dc.check_number(self.history_s, "history_s", positive=True,
                                                              allow_none=False))
        object.__setattr__(self, "L_phi", dc.check_number(self.L_phi, "L_phi", nonnegative=True))
        t, d, h = self.t_s, self.horizon_s, self.history_s
        for name, value in (("t_s - history_s", t - h), ("t_s + horizon_s", t + d)):
            if not math.isfinite(value):
                raise ClaimInputError(f"{name}: the window [t - h, t + delta] overflows ({value!r})", field="t_s")
        with np.errstate(all="ignore"):
            samples = self.trace.value(np.array([t - h, t, t + d]))
            slopes = self.trace.derivative(np.array([t - h, t, t + d]), 2)
        if not (np.all(np.isfinite(samples)) and np.all(np.isfinite(slopes))):
            raise ClaimInputError(f"trace: R or R'' overflows on the window [{t - h!r}, {t + d!r}] (values "
                                  f"{samples.tolist()}); scale the trace or the times", field="trace")


# ---------------------------------------------------------------------------- ORTSF.predictor_lipschitz


def _predictor(horizon_s: float, history_s: float) -> Any:
    from onnverify.ortsf import FiniteDifferencePredictor

    return FiniteDifferencePredictor(horizon_s, history_s)


def exact_lipschitz_squared(horizon_s: float, history_s: float, norm: str) -> Fraction:
    """``||P||^2`` in exact rationals from the input's binary64 values: ``(1+r)^2 + r^2``
    (euclidean: the norm of the row ``[(1+r), -r]``), ``(1+2r)^2`` (max: its l1 norm), ``(1+r)^2``
    (current: only ``R(t)`` perturbed)."""
    r = Fraction(horizon_s) / Fraction(history_s)
    return {"euclidean": (1 + r) ** 2 + r**2, "max": (1 + 2 * r) ** 2, "current": (1 + r) ** 2}[norm]


def _rational_witness(horizon_s: float, history_s: float, norm: str) -> tuple[Fraction, Fraction]:
    """``(||P(H1) - P(H2)||^2, ||H1 - H2||^2)`` on a rational pair attaining ``||P||`` (H2 = 0)."""
    r = Fraction(horizon_s) / Fraction(history_s)
    a, b = {"euclidean": (1 + r, -r), "max": (Fraction(1), Fraction(-1)), "current": (Fraction(1), Fraction(0))}[norm]
    out = ((1 + r) * a - r * b) ** 2
    hist = {"euclidean": a * a + b * b, "max": max(a * a, b * b), "current": a * a}[norm]
    return out, hist


@certificates.register
class PredictorLipschitz(Claim):
    id = "ORTSF.predictor_lipschitz"
    source = "eq:lipschitz_predictor, eq:predict_discrete, def:trace_prediction, thm:dynamic_tracking, Patch-B step 2"
    for_all = True
    statement = "||T_predict(R1) - T_predict(R2)|| <= L_P ||R1 - R2|| with L_P = 1 + delta L_phi."
    reading = ("P(R(t), R(t-h)) = (1 + r) R(t) - r R(t-h), r = delta/h, is linear in the history H = (R(t), R(t-h)), "
               "so its exact Lipschitz constant is the operator norm of [(1+r) I, -r I] in the history norm: "
               "sqrt((1+r)^2 + r^2) (euclidean, the default), 1 + 2r (max), 1 + r (only R(t) perturbed). The claim "
               "holds iff 1 + delta L_phi >= ||P||, i.e. iff L_phi >= X = (||P|| - 1)/delta. L_phi is 'the transition "
               "map Lipschitz constant' (line 1066, thm:dynamic_tracking), which the paper never ties to P: with the "
               "user's L_phi the comparison is decided exactly (squares in rationals, and a rational history pair "
               "attaining ||P||); without one the certificate reports the verdict as a function of L_phi (REFUTED "
               "for L_phi < X, HOLDS for L_phi >= X) and is INCONCLUSIVE for delta > 0. A transition-map Lipschitz "
               "constant is a pure number and delta is in seconds, so 1 + delta L_phi is dimensionally inconsistent: "
               "for a fixed numeric L_phi the verdict flips with the time unit (time_unit_at_flip_s). Patch-B step 2's "
               "own constant, 1 + delta L_Pi (1 + rho^h) with L_Pi = 1/h and rho >= 1, is >= 1 + 2r >= ||P|| in every "
               "history norm (reported, L_P_patch_b).")
    input_kind = "predictor"
    units = "1 (Lipschitz constant)"
    assumption_statements = ("delta >= 0, h > 0", "L_phi < infinity (user's, or quantified over [0, inf))")
    literal_assumptions = (LIT_DELTA, LIT_HISTORY, LIT_TRANSITION)
    search_space = ("finite-difference predictors with delta in {0} u [1e-4, 1] s, h in [1e-3, 1] s, each history "
                    "norm, L_phi quantified (not drawn: a drawn L_phi would be a constant of ours)")

    def canonical_input(self) -> PredictorInput:
        # the servo example's delay (examples/designs/servo_delay.json) with a one-sample history
        return PredictorInput(horizon_s=0.02, history_s=0.02)

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, PredictorInput):
            raise TypeError(f"expected a PredictorInput, got {type(input).__name__}")
        return {"horizon_s": input.horizon_s, "history_s": input.history_s, "L_phi": input.L_phi, "norm": input.norm}

    def decode(self, data: Mapping[str, Any]) -> PredictorInput:
        return PredictorInput(data["horizon_s"], data["history_s"], L_phi=data.get("L_phi"),
                              norm=data.get("norm", "euclidean"))

    def from_user(self, scene: Any = None, design: Any = None) -> PredictorInput | None:
        """The predictor alg:ortsf uses for the design: horizon = history = the design delay."""
        if design is None or not getattr(design, "delay_s", 0) > 0:
            return None
        return PredictorInput(horizon_s=design.delay_s, history_s=design.delay_s)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        delta = st.one_of(st.just(0.0), st.floats(1e-4, 1.0, allow_subnormal=False))
        return st.builds(PredictorInput, delta, st.floats(1e-3, 1.0, allow_subnormal=False),
                         norm=st.sampled_from(_NORMS))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.ortsf import FiniteDifferencePredictor

        if not isinstance(input, PredictorInput):
            raise ClaimInputError(f"input: expected a PredictorInput, got {type(input).__name__}", field="input")
        inp = input
        d, h = inp.horizon_s, inp.history_s
        P = _predictor(d, h)
        r = P.ratio
        exact = P.lipschitz_constant(norm=inp.norm)
        h1, h2 = P.attaining_histories(shape=(1,), norm=inp.norm)
        num = float(np.linalg.norm(P.predict(*h1) - P.predict(*h2)))
        den = FiniteDifferencePredictor.history_distance(h1, h2, norm=inp.norm)
        attained = num / den if den > 0 else 0.0
        tol = tolerance_value(tolerance)
        record = onn.own_record("exact Lipschitz constant attained on the attaining histories",
                                "FiniteDifferencePredictor.attaining_histories",
                                accurate=abs(attained - exact) <= 10 * tol * max(1.0, exact),
                                residuals={"attained_minus_exact": attained - exact})
        threshold = (exact - 1.0) / d if d > 0 else None
        user = inp.L_phi is not None
        claimed = 1.0 + d * inp.L_phi if user else None
        patch_b = 1.0 + d * (1.0 / h) * 2.0
        assumptions = [*_window_assumptions(d, h), Assumption(
            LIT_TRANSITION.name, LIT_TRANSITION.statement, True,
            f"the user's L_phi = {inp.L_phi!r} (finite)" if user else "L_phi quantified over [0, inf): every value is "
            "finite", source=LIT_TRANSITION.source)]
        if threshold is None:
            function = "HOLDS for every L_phi (delta = 0: P is the identity, ||P|| = 1 = L_P)"
        else:
            function = (f"REFUTED for L_phi < {threshold:.12g}, HOLDS for L_phi >= {threshold:.12g} (1/s, for L_phi in "
                        f"1/s); Patch-B's L_P = 1 + delta L_Pi (1 + rho^h) >= {patch_b:.12g} (L_phi >= 2/h = {2 / h:.12g}) "
                        f"HOLDS")
        constants = (FreeConstant(
            "L_phi", "user" if user else "quantified", inp.L_phi, "1/s (the paper: unitless)",
            admissible="[0, inf): 'the transition map Lipschitz constant' (thm:dynamic_tracking), which the paper does "
                       "not tie to P", verdict_as_function=function, threshold=threshold),)
        unit_flip = d * inp.L_phi / (exact - 1.0) if user and d > 0 and inp.L_phi > 0 else None
        quantities = [
            Quantity("L_P_exact", exact, "1", f"operator norm of P w.r.t. the history ({inp.norm} norm)"),
            Quantity("L_P_claimed", claimed, "1", "1 + delta L_phi (the user's L_phi; None when quantified)"),
            Quantity("L_phi_threshold", threshold, "1/s", "X = (||P|| - 1)/delta: the claim holds iff L_phi >= X"),
            Quantity("L_P_attained", attained, "1", "||P(H1) - P(H2)|| / ||H1 - H2|| on the attaining histories"),
            Quantity("L_phi", inp.L_phi, "1/s", "the user's L_phi (None: quantified)"),
            Quantity("r", r, "1", "delta / h"),
            Quantity("L_P_euclidean", P.lipschitz_constant(norm="euclidean"), "1", "sqrt((1+r)^2 + r^2)"),
            Quantity("L_P_max", P.lipschitz_constant(norm="max"), "1", "1 + 2r"),
            Quantity("L_P_current", P.lipschitz_constant(norm="current"), "1", "1 + r"),
            Quantity("L_P_patch_b", patch_b, "1",
                     "Patch-B step 2: 1 + delta L_Pi (1 + rho^h) at L_Pi = 1/h and rho = 1, its smallest values"),
            Quantity("dimensionally_consistent", 0.0, "1 (1 yes, 0 no)",
                     "delta [s] times L_phi, a Lipschitz constant of transition maps [1], added to 1 [1]: no"),
            Quantity("delta_L_phi", d * inp.L_phi if user else None, "s x [L_phi]",
                     "the term added to 1; its value scales with the time unit when L_phi is a pure number"),
            Quantity("time_unit_at_flip_s", unit_flip, "s",
                     "with time in units of u seconds (delta -> delta/u, the number L_phi kept) the verdict is HOLDS "
                     "for u <= this value and REFUTED above it"),
        ]
        if not user:
            if d == 0:
                # P is the identity: ||P|| = 1 = 1 + 0 L_phi for every L_phi, exactly.
                assert exact_lipschitz_squared(d, h, inp.norm) == 1
                decision = decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL,
                                  assumptions=assumptions, solutions=[record])
                if decision.verdict is Verdict.INCONCLUSIVE and "not a finite number" in decision.reason:
                    decision = Decision(Verdict.HOLDS, Rigor.EXACT, 0.0,
                                        "delta = 0: ||P|| = 1 = L_P for every L_phi (exact)")
            else:
                decision = decide(measured=exact, bound=None, band=0.0, rigor=Rigor.NUMERICAL,
                                  assumptions=assumptions, solutions=[record])
                if decision.verdict is Verdict.INCONCLUSIVE and "not a finite number" in decision.reason:
                    decision = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, None, (
                        f"L_phi is not fixed by the paper: {function}; the bound fails for some admissible L_phi and "
                        f"holds for others, and 1 + delta L_phi is dimensionally inconsistent for a unitless L_phi"))
            return Evidence(decision, claimed, exact, tuple(quantities), tuple(assumptions), (record,),
                            constants=constants)

        band = band_for(tolerance, exact, claimed)

        def recheck() -> tuple[bool | None, Rigor]:
            # Every quantity from the input's exact values: ||P||^2 in closed form and on a rational
            # attaining pair (they must agree), and the bound (1 + delta L_phi)^2.
            norm_sq = exact_lipschitz_squared(d, h, inp.norm)
            out_sq, hist_sq = _rational_witness(d, h, inp.norm)
            if out_sq != norm_sq * hist_sq:
                return (None, Rigor.EXACT, "the closed-form ||P||^2 and its rational attaining pair disagree, so "
                        "neither decides")
            bound = 1 + Fraction(d) * Fraction(inp.L_phi)
            return norm_sq > bound * bound, Rigor.EXACT

        decision = decide(measured=exact, bound=claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=[record], recheck=recheck, decisive_recheck=True)
        return Evidence(_upgrade(decision, recheck), claimed, exact, tuple(quantities), tuple(assumptions), (record,),
                        constants=constants)


def _upgrade(decision: Decision, recheck: Any) -> Decision:
    """A float HOLDS outside the band, confirmed by the exact decision procedure (its rigor), or
    INCONCLUSIVE when the exact procedure disagrees with the float computation."""
    if decision.verdict is not Verdict.HOLDS or decision.rigor is Rigor.EXACT:
        return decision
    violated, rigor, _ = recheck_outcome(recheck())
    if violated is False:
        return Decision(Verdict.HOLDS, rigor, decision.slack, f"{decision.reason}; holds in {rigor} arithmetic")
    if violated is True:
        return Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, decision.slack,
                        f"{decision.reason}, but the {rigor} decision says violated: the float computation is wrong")
    return decision


# ---------------------------------------------------------------------------- ORTSF.prediction_error


def prediction_error_enclosure(inp: PredictionInput) -> Fraction | Any:
    """``|P(R(t), R(t-h)) - R(t + delta)|`` from the input's exact values: a ``Fraction`` for a
    polynomial trace, an ``arb`` ball (current flint precision) for a sinusoid."""
    import flint

    R = inp.trace
    t, d, h = Fraction(inp.t_s), Fraction(inp.horizon_s), Fraction(inp.history_s)
    if d == 0:
        return Fraction(0)  # P = R(t) = R(t + 0)
    if R.is_polynomial():
        now, past, fut = (R.fraction_derivative(x) for x in (t, t - h, t + d))
        return abs(now + d * (now - past) / h - fut)
    tb, db, hb = (flint.arb(_fmpq(x)) for x in (t, d, h))
    now, past, fut = R.arb_value(tb), R.arb_value(tb - hb), R.arb_value(tb + db)
    return abs(now + db * (now - past) / hb - fut)


def decide_exactly(error: Any, bound: Any) -> tuple[bool | None, Rigor]:
    """``(error > bound, rigor)``: exact for two Fractions, by balls otherwise (``None``: straddles)."""
    from certificates.exact import compare

    if isinstance(error, Fraction) and isinstance(bound, Fraction):
        return error > bound, Rigor.EXACT
    holds = compare(error, bound, "<=")
    return (None if holds is None else not holds), Rigor.VERIFIED_FLOAT


def _with_precision(compute: Any) -> RecheckResult:
    """The ``(violated, rigor)`` of ``compute()`` at the first precision of :data:`_BALL_PRECISIONS`
    where its balls decide; ``None`` where none does (a decisive recheck: INCONCLUSIVE), with the
    words for it: the recheck ran, and the error may equal the bound."""
    import flint

    saved = flint.ctx.prec
    try:
        for bits in _BALL_PRECISIONS:
            flint.ctx.prec = bits
            violated, rigor = compute()
            if violated is not None:
                return violated, rigor
        return (None, Rigor.VERIFIED_FLOAT, "ball arithmetic could not separate the error from the bound at up "
                f"to {max(_BALL_PRECISIONS)} bits (they may be equal)")
    finally:
        flint.ctx.prec = saved


@certificates.register
class PredictionError(Claim):
    id = "ORTSF.prediction_error"
    source = "prop:prediction_error, eq:prediction_error_bound, eq:predict_discrete, thm:dynamic_tracking"
    for_all = True
    statement = ("||T_predict(R(t)) - R(t + delta)|| <= L_phi M delta, L_phi the transition-map Lipschitz constant, M "
                 "a bound on ||R_dot||.")
    reading = ("For the finite-difference predictor, error = |R(t) + delta (R(t) - R(t-h))/h - R(t+delta)| = delta |mean "
               "of R' on [t-h, t] - mean of R' on [t, t+delta]|, which is second order (<= delta (h + delta) sup|R''|/2 "
               "for smooth R) but can reach 2 M delta when R' changes sign. M = max |R'| on [t - h, t + delta]: the "
               "trace restricted to the samples the prediction uses is a trace of the class, and this is the smallest M "
               "thm:dynamic_tracking allows ('tightest'; a larger M only weakens the bound). L_phi: the trace lives on "
               "one fixed complex, so Theorem 3's transition maps are the identity, whose Lipschitz constants are "
               "[1, inf); 1 is the tightest (a user's L_phi >= 1 is admissible, one below 1 is not). The verdict as a "
               "function of L_phi is reported (threshold error / (M delta)). The bound L_phi M delta is dimensionally "
               "consistent (trace units). Decided exactly in rationals for polynomial traces (M from the rational and "
               "isolated real critical points) and in ball arithmetic for sinusoids (tight cases included). Holds for "
               "slowly turning traces, fails when the window spans a turn (R = sin t, t = pi/2, h = delta = pi/2: "
               "error 2 > M delta = pi/2).")
    input_kind = "trace"
    units = "trace units"
    assumption_statements = ("delta >= 0, h > 0", "R differentiable with |R'| <= M on the window",
                             "transition maps (the identity) Lipschitz with constant L_phi")
    literal_assumptions = (LIT_DELTA, LIT_HISTORY, LIT_TRANSITION, LIT_DERIVATIVE)
    search_space = ("sinusoids (3 draws in 4) A sin(omega t + p) with omega = theta/(h + delta), theta in [0.5, 8] rad, "
                    "A = 1/(omega delta), any phase; polynomials of degree 2 or 3 (coefficients in [-3, 3], leading "
                    ">= 0.1 in size); t in [-2, 2] s, delta and h in [0.05, 1] s; L_phi the tightest (1)")

    def canonical_input(self) -> PredictionInput:
        # A 1 Hz oscillation (a periodic scene feature) predicted across the servo's 0.2 s update,
        # at a turning point.
        w = 2 * math.pi
        return PredictionInput({"kind": "sinusoid", "amplitude": 1.0, "omega_rad_s": w}, t_s=0.25,
                               horizon_s=0.2, history_s=0.2)

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, PredictionInput):
            raise TypeError(f"expected a PredictionInput, got {type(input).__name__}")
        return {"trace": input.trace.to_dict(), "t_s": input.t_s, "horizon_s": input.horizon_s,
                "history_s": input.history_s, "L_phi": input.L_phi}

    def decode(self, data: Mapping[str, Any]) -> PredictionInput:
        return PredictionInput(data["trace"], data["t_s"], data["horizon_s"], data["history_s"],
                               L_phi=data.get("L_phi"))

    def from_user(self, scene: Any = None, design: Any = None) -> PredictionInput | None:
        """A unit sinusoid at the design's gain crossover, predicted over the design delay with a
        one-delay history, at its turning point (the hardest instant for a first-order predictor)."""
        if design is None or not getattr(design, "delay_s", 0) > 0:
            return None
        from onnverify.ortsf import analyze_loop

        wc = [w for w in analyze_loop(design, delay_s=0.0, allow_unstable=True).gain_crossovers_rad_s if w > 0]
        w = float(max(wc)) if wc else 1.0 / design.delay_s
        return PredictionInput({"kind": "sinusoid", "amplitude": 1.0, "omega_rad_s": w}, t_s=math.pi / (2 * w),
                               horizon_s=design.delay_s, history_s=design.delay_s)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        def num(lo: float, hi: float) -> Any:
            return st.floats(lo, hi, allow_subnormal=False)

        # Sinusoids (three draws in four) are drawn scale-free: omega = theta / (h + delta), theta the
        # phase the window spans, and amplitude 1 / (omega delta), so that M delta <= 1 and the slack
        # that search's target() minimizes is a relative one (an absolute slack would steer it to
        # tiny amplitudes and windows, not to violations). Polynomials have degree 2 or 3.
        def sine(theta: float, phase: float, t: float, d: float, h: float) -> PredictionInput:
            w = theta / (h + d)
            return PredictionInput({"kind": "sinusoid", "amplitude": 1.0 / (w * d), "omega_rad_s": w,
                                    "phase_rad": phase}, t, d, h)

        lead = st.one_of(num(-3, -0.1), num(0.1, 3))
        poly = st.builds(lambda a, rest: {"kind": "polynomial", "coefficients": [a, *rest]}, lead,
                         st.lists(num(-3, 3), min_size=2, max_size=3))
        sines = st.builds(sine, num(0.5, 8), num(-3.2, 3.2), num(-2, 2), num(0.05, 1.0), num(0.05, 1.0))
        polys = st.builds(PredictionInput, poly, num(-2, 2), num(0.05, 1.0), num(0.05, 1.0))
        return st.integers(0, 3).flatmap(lambda k: polys if k == 0 else sines)

    # -- the pieces the corrected reading reuses ------------------------------------------
    def _assumptions(self, inp: PredictionInput, M: float) -> list[Assumption]:
        L_phi = inp.L_phi
        return [
            *_window_assumptions(inp.horizon_s, inp.history_s),
            Assumption(LIT_TRANSITION.name, LIT_TRANSITION.statement, True if L_phi is None else L_phi >= 1.0,
                       "one fixed complex: the transition map is the identity, Lipschitz with every constant >= 1; "
                       + ("L_phi = 1, the tightest" if L_phi is None else f"the user's L_phi = {L_phi!r}"),
                       None if L_phi is None else L_phi - 1.0, source=LIT_TRANSITION.source),
            Assumption(LIT_DERIVATIVE.name, LIT_DERIVATIVE.statement, math.isfinite(M),
                       f"sup |R'| on [t - h, t + delta] = {M:.12g} (analytic trace); M = that sup, the tightest "
                       "(a constant trace has error 0 and meets the bound for every M > 0)", source=LIT_DERIVATIVE.source),
        ]

    def _evidence_parts(self, inp: PredictionInput) -> dict[str, Any]:
        R = inp.trace
        t, d, h = inp.t_s, inp.horizon_s, inp.history_s
        P = _predictor(d, h)
        predicted = float(P.predict(R.value(t), R.value(t - h)))
        actual = float(R.value(t + d))
        with np.errstate(all="ignore"):
            ts = np.linspace(t - h, t + 2 * d + h, 200)
            preds = (1 + P.ratio) * R.value(ts - d) - P.ratio * R.value(ts - d - h)
        artifacts = {"plots": [{
            "type": "series", "title": "ORTSF.prediction_error: the trace and its finite-difference prediction",
            "x": [float(s) for s in ts], "ys": {"R(s)": R.value(ts).tolist(), "P at s - delta": preds.tolist()},
            "xlabel": "s (s)", "ylabel": "R"}]}
        return {"error": abs(predicted - actual), "predicted": predicted, "actual": actual, "artifacts": artifacts,
                "M": R.max_abs_derivative(t - h, t + d), "K": R.max_abs_derivative(t - h, t + d, order=2)}

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        if not isinstance(input, PredictionInput):
            raise ClaimInputError(f"input: expected a PredictionInput, got {type(input).__name__}", field="input")
        inp = input
        d, h = inp.horizon_s, inp.history_s
        parts = self._evidence_parts(inp)
        error, M, K = parts["error"], parts["M"], parts["K"]
        L_phi = 1.0 if inp.L_phi is None else inp.L_phi
        bound = L_phi * M * d
        threshold = error / (M * d) if M * d > 0 else None
        function = ("HOLDS for every L_phi (M delta = 0 and the error is 0)" if threshold is None else
                    f"REFUTED for L_phi < {threshold:.12g}, HOLDS for L_phi >= {threshold:.12g}")
        R = inp.trace
        if R.kind == "sinusoid":
            M_all_time = abs(R.amplitude) * R.omega_rad_s
        else:
            degree = len(np.trim_zeros(np.asarray(R.coefficients, dtype=float), "f")) - 1
            M_all_time = 0.0 if degree < 1 else (abs(float(np.trim_zeros(np.asarray(R.coefficients), "f")[0]))
                                                 if degree == 1 else math.inf)
        M_threshold = error / (L_phi * d) if L_phi * d > 0 else None
        constants = (
            FreeConstant("M", "tightest", M, "trace units/s",
                         admissible="M >= sup |R'| on the trace's domain, which contains [t - h, t + delta]; the bound "
                                    "grows with M, so any other admissible M only weakens it",
                         verdict_as_function=("HOLDS for every M (delta L_phi = 0 or no error)" if M_threshold is None
                                              else f"REFUTED for M < {M_threshold:.12g}, HOLDS for M >= "
                                                   f"{M_threshold:.12g}; sup |R'| over all t = {M_all_time:.12g}"),
                         threshold=M_threshold),
            FreeConstant("L_phi", "tightest" if inp.L_phi is None else "user", L_phi, "1",
                         admissible="[1, inf): the Lipschitz constants of the identity, the transition map of a trace "
                                    "on one fixed complex; the bound grows with L_phi",
                         verdict_as_function=function, threshold=threshold),
        )
        quantities = [
            Quantity("prediction_error", error, "trace units", "|P(R(t), R(t-h)) - R(t + delta)|"),
            Quantity("bound", bound, "trace units", "L_phi M delta"),
            Quantity("M", M, "trace units/s", "max |R'| on [t - h, t + delta] (critical points, no grid)"),
            Quantity("L_phi", L_phi, "1", "the user's L_phi, else 1 (the identity's Lipschitz constant)"),
            Quantity("L_phi_threshold", threshold, "1", "error / (M delta): the bound holds iff L_phi >= this"),
            Quantity("M_threshold", M_threshold, "trace units/s", "error / (L_phi delta): the bound holds iff M >= this"),
            Quantity("M_all_time", M_all_time, "trace units/s",
                     "sup |R'| over every t (the trace on the whole line; infinite for a polynomial of degree >= 2)"),
            Quantity("predicted", parts["predicted"], "trace units", "P(R(t), R(t-h))"),
            Quantity("actual", parts["actual"], "trace units", "R(t + delta)"),
            Quantity("second_order_bound", 0.5 * K * d * (h + d), "trace units",
                     "delta (h + delta) max|R''|/2: the true order of the error"),
            Quantity("dimensionally_consistent", 1.0, "1 (1 yes, 0 no)",
                     "L_phi [1] M [trace units/s] delta [s] = trace units, the unit of the error"),
        ]
        assumptions = self._assumptions(inp, M)
        scale = max(abs(parts["actual"]), abs(parts["predicted"]))
        band = band_for(tolerance, error, bound, scale)

        def recheck() -> RecheckResult:
            def compute() -> tuple[bool | None, Rigor]:
                R = inp.trace
                a, b = Fraction(inp.t_s) - Fraction(h), Fraction(inp.t_s) + Fraction(d)
                M_exact = R.enclose_max_abs_derivative(a, b)
                if not isinstance(M_exact, Fraction):
                    import flint

                    L, D = flint.arb(_fmpq(Fraction(L_phi))), flint.arb(_fmpq(Fraction(d)))
                    return decide_exactly(prediction_error_enclosure(inp), L * M_exact * D)
                return decide_exactly(prediction_error_enclosure(inp), Fraction(L_phi) * M_exact * Fraction(d))

            return _with_precision(compute)

        decision = decide(measured=error, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, recheck=recheck, decisive_recheck=True)
        return Evidence(_upgrade(decision, recheck), bound, error, tuple(quantities),
                        tuple(assumptions), (), parts["artifacts"], constants=constants)


@certificates.register
class PredictionErrorCorrected(PredictionError):
    id = "ORTSF.prediction_error.corrected"
    source = "prop:prediction_error (corrected: second order)"
    reading_of = "ORTSF.prediction_error"
    relaxes = ()
    relaxation = ("none of prop:prediction_error's assumptions is relaxed: the conclusion L_phi M delta is replaced by "
                  "the second-order bound delta (h + delta) K / 2, which needs R twice differentiable (true of every "
                  "analytic trace of the class; an added assumption, not literal)")
    statement = ("Corrected ORTSF.prediction_error: |P(R(t), R(t-h)) - R(t + delta)| <= delta (h + delta) K / 2, "
                 "K = max |R''| on [t - h, t + delta] (the first-order predictor's error is second order).")
    reading = ("error = delta |mean of R' on [t-h, t] - mean of R' on [t, t+delta]| and each mean is within K h/2 "
               "(resp. K delta/2) of R'(t), so error <= delta (h + delta) K / 2; equality for a quadratic on a "
               "window centred on its vertex, decided exactly there. K = max |R''| on the window, the tightest "
               "(critical points, no grid); decided exactly in rationals for polynomials, in ball arithmetic for "
               "sinusoids.")
    assumption_statements = ("delta >= 0, h > 0", "R twice differentiable on the window")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import dataclasses

        evidence = super().evaluate(input, backend=backend, tolerance=tolerance)
        inp = input
        R, t, d, h = inp.trace, inp.t_s, inp.horizon_s, inp.history_s
        K = R.max_abs_derivative(t - h, t + d, order=2)
        bound = 0.5 * d * (h + d) * K
        error = evidence.measured
        quantities = (*evidence.quantities, Quantity("K", K, "trace units/s^2", "max |R''| on [t - h, t + delta]"),
                      Quantity("bound_second_order", bound, "trace units", "delta (h + delta) K / 2"))
        assumptions = (*evidence.assumptions, Assumption(
            "twice_differentiable", "R twice differentiable with |R''| <= K on [t - h, t + delta]", math.isfinite(K),
            f"K = {K:.12g} (analytic trace)", literal=False))
        constants = (FreeConstant("K", "tightest", K, "trace units/s^2",
                                  admissible="K >= sup |R''| on the window; the bound grows with K"),)

        def recheck() -> RecheckResult:
            def compute() -> tuple[bool | None, Rigor]:
                a, b = Fraction(t) - Fraction(h), Fraction(t) + Fraction(d)
                K_exact = R.enclose_max_abs_derivative(a, b, order=2)
                factor = Fraction(d) * (Fraction(h) + Fraction(d)) / 2
                if not isinstance(K_exact, Fraction):
                    import flint

                    return decide_exactly(prediction_error_enclosure(inp), flint.arb(_fmpq(factor)) * K_exact)
                return decide_exactly(prediction_error_enclosure(inp), factor * K_exact)

            return _with_precision(compute)

        scale = max(abs(float(R.value(t + d))), abs(float(R.value(t))), abs(float(R.value(t - h))))
        band = band_for(tolerance, error, bound, scale)
        decision = decide(measured=error, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, recheck=recheck, decisive_recheck=True)
        return dataclasses.replace(evidence, decision=_upgrade(decision, recheck), bound=bound,
                                   quantities=quantities,
                                   assumptions=assumptions, constants=constants)
