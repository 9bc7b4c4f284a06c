"""The trace-predictor claims of ORTSF: ``ORTSF.predictor_lipschitz``, ``ORTSF.prediction_error``,
``ORTSF.prediction_error.corrected`` (claim ids of the paper).

The predictor is :class:`onnverify.ortsf.FiniteDifferencePredictor`,
``P(R(t), R(t-h)) = (1 + r) R(t) - r R(t-h)``, ``r = delta/h`` (eq:predict_discrete). The
paper's ``L_phi`` has the unit 1/s wherever it multiplies ``delta``; where the user gives no
value it is read as ``1/h``, the Lipschitz constant of the difference quotient
``Pi = (R(t) - R(t-h))/h`` in its current sample (Patch-B step 2 without the history term), so
the claimed ``L_P = 1 + delta/h = 1 + r``. Traces are analytic (a polynomial or a sinusoid), so
every derivative is known exactly and every recheck is done in ball arithmetic (python-flint).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

import certificates
from certificates.claim import Claim, Evidence, band_for, tolerance_value
from certificates.claims import _dynamics_common as dc
from certificates.claims import _onn_common as onn
from certificates.claims._ortsf_traces import Trace, _trace
from certificates.core import Quantity, Rigor, decide
from certificates.errors import ClaimInputError

__all__ = ["PredictionInput", "PredictorInput", "Trace"]


_NORMS = ("euclidean", "max", "current")
_PIECES = (64, 512, 4096)  # subdivisions for the certified sup of |R'| on a window


# ---------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class PredictorInput:
    """The predictor ``P`` (horizon ``delta = horizon_s``, history ``h = history_s``), the history
    norm (``"euclidean"``, ``"max"`` or ``"current"``) and the user's ``L_phi`` (1/s)."""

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
    user's ``L_phi`` (default 1: one fixed complex, the transition map is the identity)."""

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

# ---------------------------------------------------------------------------- ORTSF.predictor_lipschitz


def _predictor(horizon_s: float, history_s: float) -> Any:
    from onnverify.ortsf import FiniteDifferencePredictor

    return FiniteDifferencePredictor(horizon_s, history_s)


@certificates.register
class PredictorLipschitz(Claim):
    id = "ORTSF.predictor_lipschitz"
    source = "eq:lipschitz_predictor, eq:predict_discrete, def:trace_prediction, Patch-B step 2"
    for_all = True
    statement = "||T_predict(R1) - T_predict(R2)|| <= L_P ||R1 - R2|| with L_P = 1 + delta L_phi."
    reading = ("P(R(t), R(t-h)) = (1 + r) R(t) - r R(t-h), r = delta/h, is linear in the history H = (R(t), R(t-h)), "
               "so its exact Lipschitz constant is the operator norm of [(1+r) I, -r I] in the history norm: "
               "sqrt((1+r)^2 + r^2) (euclidean, the default), 1 + 2r (max), 1 + r (only R(t) perturbed). Checked: "
               "exact L_P <= 1 + delta L_phi, with L_phi the user's (1/s) or 1/h (module docstring), so the claim "
               "reads sqrt((1+r)^2 + r^2) <= 1 + r and fails for every r > 0 in the euclidean norm. The exact constant "
               "is confirmed on the predictor's attaining histories; a violation is re-checked in exact rationals on "
               "those histories (a witness pair).")
    input_kind = "predictor"
    units = "1 (Lipschitz constant)"
    assumption_statements = ("delta >= 0, h > 0",)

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

        return st.builds(PredictorInput, st.floats(0.0, 1.0), st.floats(1e-3, 1.0),
                         L_phi=st.one_of(st.none(), st.floats(0.0, 1e3)), norm=st.sampled_from(_NORMS))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.ortsf import FiniteDifferencePredictor

        if not isinstance(input, PredictorInput):
            raise ClaimInputError(f"input: expected a PredictorInput, got {type(input).__name__}", field="input")
        inp = input
        P = _predictor(inp.horizon_s, inp.history_s)
        r = P.ratio
        L_phi = inp.L_phi if inp.L_phi is not None else 1.0 / inp.history_s
        claimed = 1.0 + inp.horizon_s * L_phi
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
        quantities = [
            Quantity("L_P_exact", exact, "1", f"operator norm of P w.r.t. the history ({inp.norm} norm)"),
            Quantity("L_P_claimed", claimed, "1", "1 + delta L_phi"),
            Quantity("L_P_attained", attained, "1", "||P(H1) - P(H2)|| / ||H1 - H2|| on the attaining histories"),
            Quantity("L_phi", L_phi, "1/s", "the user's L_phi, else 1/h"),
            Quantity("r", r, "1", "delta / h"),
            Quantity("L_P_euclidean", P.lipschitz_constant(norm="euclidean"), "1", "sqrt((1+r)^2 + r^2)"),
            Quantity("L_P_max", P.lipschitz_constant(norm="max"), "1", "1 + 2r"),
            Quantity("L_P_current", P.lipschitz_constant(norm="current"), "1", "1 + r"),
            Quantity("L_P_patch_b", 1.0 + inp.horizon_s * (1.0 / inp.history_s) * 2.0, "1",
                     "Patch-B's 1 + delta L_Pi (1 + rho^h) with L_Pi = 1/h and rho^h = 1"),
        ]
        band = band_for(tolerance, exact, claimed)

        def recheck() -> tuple[bool | None, Rigor]:
            from fractions import Fraction

            from certificates.exact import recheck_violation, to_fraction

            def compute() -> tuple[Any, Any]:
                rf = to_fraction(inp.horizon_s) / to_fraction(inp.history_s)
                (a1, b1), (a2, b2) = [(to_fraction(x[0].item()), to_fraction(y[0].item())) for x, y in (h1, h2)]
                diff = (1 + rf) * (a1 - a2) - rf * (b1 - b2)
                da, db = a1 - a2, b1 - b2
                hist_sq = {"euclidean": da * da + db * db, "max": max(da * da, db * db), "current": da * da}[inp.norm]
                if inp.norm == "current" and db != 0:
                    return Fraction(0), Fraction(1)
                L = 1 + to_fraction(inp.horizon_s) * (to_fraction(inp.L_phi) if inp.L_phi is not None
                                                      else 1 / to_fraction(inp.history_s))
                return diff * diff, L * L * hist_sq  # ||P(H1)-P(H2)||^2 <= L^2 ||H1 - H2||^2

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=exact, bound=claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          solutions=[record], recheck=recheck)
        return Evidence(decision, claimed, exact, tuple(quantities), (), (record,))


# ---------------------------------------------------------------------------- ORTSF.prediction_error


@certificates.register
class PredictionError(Claim):
    id = "ORTSF.prediction_error"
    source = "prop:prediction_error, eq:prediction_error_bound, eq:predict_discrete"
    statement = ("||T_predict(R(t)) - R(t + delta)|| <= L_phi M delta, L_phi the transition-map Lipschitz constant, M "
                 "a bound on ||R_dot||.")
    reading = ("For the finite-difference predictor, error = |R(t) + delta (R(t) - R(t-h))/h - R(t+delta)| = delta |mean "
               "of R' on [t-h, t] - mean of R' on [t, t+delta]|, which is second order (<= delta (h + delta) sup|R''|/2 "
               "for smooth R) but can reach 2 M delta when R' changes sign. M = max |R'| on [t - h, t + delta] (the "
               "samples the prediction uses: the tightest valid M of the trace restricted there), exact from the "
               "critical points; L_phi the user's, else 1 (one fixed complex: the transition map is the identity). "
               "Holds for slowly turning traces, fails when the window spans a turn (R = sin t, t = pi/2, "
               "h = delta = pi/2: error 2 > M delta = pi/2). Recheck: the error enclosed in ball arithmetic against "
               "a certified upper bound of sup|R'| by interval subdivision.")
    input_kind = "trace"
    units = "trace units"
    assumption_statements = ("delta >= 0, h > 0", "R differentiable with |R'| <= M on the window")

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

        poly = st.lists(st.floats(-3, 3), min_size=1, max_size=4).map(
            lambda c: {"kind": "polynomial", "coefficients": c})
        sine = st.builds(lambda a, w, p: {"kind": "sinusoid", "amplitude": a, "omega_rad_s": w, "phase_rad": p},
                         st.floats(0.1, 3), st.floats(0.1, 10), st.floats(-3.2, 3.2))
        return st.builds(PredictionInput, st.one_of(poly, sine), st.floats(-2, 2), st.floats(0.0, 1.0),
                         st.floats(0.01, 1.0), L_phi=st.one_of(st.none(), st.floats(0.1, 3)))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        if not isinstance(input, PredictionInput):
            raise ClaimInputError(f"input: expected a PredictionInput, got {type(input).__name__}", field="input")
        inp = input
        R = inp.trace
        t, d, h = inp.t_s, inp.horizon_s, inp.history_s
        P = _predictor(d, h)
        predicted = float(P.predict(R.value(t), R.value(t - h)))
        actual = float(R.value(t + d))
        error = abs(predicted - actual)
        M = R.max_abs_derivative(t - h, t + d)
        L_phi = inp.L_phi if inp.L_phi is not None else 1.0
        bound = L_phi * M * d
        grid = np.linspace(t - h, t + d, 401)
        second = float(np.max(np.abs(np.gradient(R.derivative(grid), grid)))) if d + h > 0 else 0.0
        quantities = [
            Quantity("prediction_error", error, "trace units", "|P(R(t), R(t-h)) - R(t + delta)|"),
            Quantity("bound", bound, "trace units", "L_phi M delta"),
            Quantity("M", M, "trace units/s", "max |R'| on [t - h, t + delta]"),
            Quantity("L_phi", L_phi, "1", "the user's L_phi, else 1"),
            Quantity("predicted", predicted, "trace units", "P(R(t), R(t-h))"),
            Quantity("actual", actual, "trace units", "R(t + delta)"),
            Quantity("second_order_estimate", 0.5 * second * d * (h + d), "trace units",
                     "delta (h + delta) max|R''|/2 (R'' by finite differences on 401 points): the true order"),
        ]
        ts = np.linspace(t - h, t + 2 * d + h, 200)
        preds = [float(P.predict(R.value(s), R.value(s - h))) for s in ts - d]
        artifacts = {"plots": [{
            "type": "series", "title": "ORTSF.prediction_error: the trace and its finite-difference prediction",
            "x": [float(s) for s in ts], "ys": {"R(s)": R.value(ts).tolist(), "P at s - delta": preds},
            "xlabel": "s (s)", "ylabel": "R"}]}
        band = band_for(tolerance, error, bound, max(abs(actual), abs(predicted)))

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            from certificates.exact import compare

            tb, db, hb = flint.arb(t), flint.arb(d), flint.arb(h)
            now, past, fut = R.arb_value(tb), R.arb_value(tb - hb), R.arb_value(tb + db)
            err = abs(now + db * (now - past) / hb - fut)
            for pieces in _PIECES:
                M_up = R.arb_sup_abs_derivative(t - h, t + d, pieces)
                holds = compare(err, flint.arb(L_phi) * M_up * db, "<=")
                if holds is False:
                    return True, Rigor.VERIFIED_FLOAT
            return None, Rigor.VERIFIED_FLOAT

        decision = decide(measured=error, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL, recheck=recheck)
        return Evidence(decision, bound, error, tuple(quantities), (), (), artifacts)


@certificates.register
class PredictionErrorCorrected(PredictionError):
    id = "ORTSF.prediction_error.corrected"
    source = "prop:prediction_error (corrected: second order)"
    statement = ("Corrected ORTSF.prediction_error: |P(R(t), R(t-h)) - R(t + delta)| <= delta (h + delta) K / 2, "
                 "K = max |R''| on [t - h, t + delta] (the first-order predictor's error is second order).")
    reading = ("error = delta |mean of R' on [t-h, t] - mean of R' on [t, t+delta]| and each mean is within K h/2 "
               "(resp. K delta/2) of R'(t), so error <= delta (h + delta) K / 2; equality for a quadratic on a "
               "window centred on its vertex (INCONCLUSIVE there: no slack). K exact from the zeros of the third "
               "derivative; recheck in ball arithmetic with a certified upper bound of sup |R''|.")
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

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            from certificates.exact import compare

            tb, db, hb = flint.arb(t), flint.arb(d), flint.arb(h)
            now, past, fut = R.arb_value(tb), R.arb_value(tb - hb), R.arb_value(tb + db)
            err = abs(now + db * (now - past) / hb - fut)
            for pieces in _PIECES:
                K_up = R.arb_sup_abs_derivative(t - h, t + d, pieces, order=2)
                if compare(err, db * (hb + db) * K_up / 2, "<=") is False:
                    return True, Rigor.VERIFIED_FLOAT
            return None, Rigor.VERIFIED_FLOAT

        scale = max(abs(float(R.value(t + d))), abs(float(R.value(t))), abs(float(R.value(t - h))))
        band = band_for(tolerance, error, bound, scale)
        decision = decide(measured=error, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL, recheck=recheck)
        return dataclasses.replace(evidence, decision=decision, bound=bound, quantities=quantities)
