"""The trace-predictor claims of ORTSF: ``ORTSF.predictor_lipschitz``, ``ORTSF.prediction_error``,
``ORTSF.continuity`` (claim ids of the paper).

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
from certificates.core import Assumption, Quantity, Rigor, decide
from certificates.errors import ClaimInputError

__all__ = ["ContinuityInput", "PredictionInput", "PredictorInput", "Trace"]

_NORMS = ("euclidean", "max", "current")
_PIECES = (64, 512, 4096)  # subdivisions for the certified sup of |R'| on a window
_MIN_TIME_S = 1e-9  # shorter histories/shifts cannot be resolved by the continuity simulation


# ---------------------------------------------------------------------------- traces


@dataclass(frozen=True)
class Trace:
    """A scalar analytic trace ``R(t)``: ``kind="polynomial"`` with ``coefficients`` (highest power
    first, as numpy.polyval) or ``kind="sinusoid"``: ``amplitude sin(omega_rad_s t + phase_rad) + offset``."""

    kind: str
    coefficients: tuple[float, ...] = ()
    amplitude: float = 1.0
    omega_rad_s: float = 1.0
    phase_rad: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("polynomial", "sinusoid"):
            raise ClaimInputError(f"trace.kind={self.kind!r}: expected 'polynomial' or 'sinusoid'", field="trace.kind")
        coeffs = tuple(dc.check_number(c, f"trace.coefficients[{i}]", allow_none=False)
                       for i, c in enumerate(self.coefficients))
        if self.kind == "polynomial" and not coeffs:
            raise ClaimInputError("trace.coefficients: expected at least one coefficient", field="trace.coefficients")
        object.__setattr__(self, "coefficients", coeffs)
        for name in ("amplitude", "phase_rad", "offset"):
            object.__setattr__(self, name, dc.check_number(getattr(self, name), f"trace.{name}", allow_none=False))
        object.__setattr__(self, "omega_rad_s", dc.check_number(self.omega_rad_s, "trace.omega_rad_s",
                                                                nonnegative=True, allow_none=False))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Trace:
        if not isinstance(data, Mapping) or "kind" not in data:
            raise ClaimInputError(f"trace: expected a mapping with a 'kind', got {data!r}", field="trace")
        extra = set(data) - {"kind", "coefficients", "amplitude", "omega_rad_s", "phase_rad", "offset"}
        if extra:
            raise ClaimInputError(f"trace: unknown field(s) {sorted(extra)}", field="trace")
        args = dict(data)
        if "coefficients" in args:
            args["coefficients"] = tuple(args["coefficients"])
        return cls(**args)

    def to_dict(self) -> dict[str, Any]:
        if self.kind == "polynomial":
            return {"kind": "polynomial", "coefficients": list(self.coefficients)}
        return {"kind": "sinusoid", "amplitude": self.amplitude, "omega_rad_s": self.omega_rad_s,
                "phase_rad": self.phase_rad, "offset": self.offset}

    def value(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.kind == "polynomial":
            return np.polyval(self.coefficients, t)
        return self.amplitude * np.sin(self.omega_rad_s * t + self.phase_rad) + self.offset

    def derivative(self, t: Any, order: int = 1) -> np.ndarray:
        """``R^(order)(t)``."""
        t = np.asarray(t, dtype=float)
        if self.kind == "polynomial":
            if len(self.coefficients) <= order:
                return np.zeros_like(t)
            return np.polyval(np.polyder(self.coefficients, order), t)
        w = self.omega_rad_s
        return self.amplitude * w**order * np.sin(w * t + self.phase_rad + order * math.pi / 2)

    def max_abs_derivative(self, a: float, b: float, order: int = 1) -> float:
        """``max_{s in [a, b]} |R^(order)(s)|``, exactly up to rounding (critical points, no grid)."""
        cands = [a, b]
        if self.kind == "polynomial":
            nxt = np.trim_zeros(np.atleast_1d(np.polyder(self.coefficients, order + 1))
                                if len(self.coefficients) > order + 1 else np.zeros(1), "f")
            if nxt.size > 1:  # |R^(k)| peaks at an end or where R^(k+1) = 0
                cands += [float(z.real) for z in np.roots(nxt) if abs(z.imag) <= 1e-12 * max(1.0, abs(z))
                          and a <= z.real <= b]
        else:
            w, p = self.omega_rad_s, self.phase_rad + (order - 1) * math.pi / 2
            if w > 0:
                lo, hi = math.ceil((w * a + p) / math.pi), math.floor((w * b + p) / math.pi)
                if lo <= hi:  # the derivative's sine reaches +-1 inside the window
                    return abs(self.amplitude) * w**order
        return float(np.max(np.abs(self.derivative(np.array(cands), order))))

    # balls -------------------------------------------------------------------------------
    def arb_value(self, x: Any) -> Any:
        import flint

        if self.kind == "polynomial":
            out = flint.arb(0)
            for c in self.coefficients:
                out = out * x + flint.arb(c)
            return out
        return flint.arb(self.amplitude) * (flint.arb(self.omega_rad_s) * x + flint.arb(self.phase_rad)).sin() + \
            flint.arb(self.offset)

    def arb_derivative(self, x: Any, order: int = 1) -> Any:
        """An enclosure of ``R^(order)(x)`` (``x`` a ball; coefficients exact)."""
        import flint

        if self.kind == "polynomial":
            n = len(self.coefficients) - 1
            out = flint.arb(0)
            for i, c in enumerate(self.coefficients[: max(0, n - order + 1)]):
                falling = math.prod(range(n - i - order + 1, n - i + 1))  # (n-i)!/(n-i-order)!
                out = out * x + flint.arb(c) * falling
            return out
        w = flint.arb(self.omega_rad_s)
        phase = flint.arb(self.phase_rad) + order * flint.arb.pi() / 2
        return flint.arb(self.amplitude) * w**order * (w * x + phase).sin()

    def arb_sup_abs_derivative(self, a: float, b: float, pieces: int, order: int = 1) -> Any:
        """An upper bound (an ``arb`` whose upper end bounds ``sup |R^(order)|`` on ``[a, b]``):
        the max of ``|R^(order)|`` enclosed on ``pieces`` sub-intervals in interval arithmetic."""
        import flint

        lo, hi = flint.arb(a), flint.arb(b)
        width = (hi - lo) / pieces
        best = flint.arb(0)
        for i in range(pieces):
            mid = lo + width * i + width / 2
            ball = flint.arb(mid.mid(), (width / 2).upper() + mid.rad())
            best = best.max(abs(self.arb_derivative(ball, order)).upper())
        return best


def _trace(value: Any) -> Trace:
    return value if isinstance(value, Trace) else Trace.from_dict(value)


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


@dataclass(frozen=True, eq=False)
class ContinuityInput:
    """A loop design (its controller ``C`` and compensator ``C_delay``; the plant is not part of
    F), a trace ``R`` (zero before ``t = 0``; default a unit sine at the grid frequency where
    ``|C C_delay P(jw)|`` is largest), the predictor's ``horizon_s`` (default the design
    delay) and ``history_s`` (default = horizon), the shift ``shift_s`` (the paper's Delta t,
    default the design delay), the simulated ``duration_s`` (default automatic) and ``L_phi``."""

    design: Any
    trace: Any = None
    horizon_s: float | None = None
    history_s: float | None = None
    shift_s: float | None = None
    duration_s: float | None = None
    L_phi: float | None = None

    def __post_init__(self) -> None:
        from onnverify.ortsf import LoopDesign

        if not isinstance(self.design, LoopDesign):
            raise ClaimInputError(f"design: expected an onnverify.ortsf.LoopDesign, got {type(self.design).__name__}",
                                  field="design")
        horizon = dc.check_number(self.horizon_s, "horizon_s", nonnegative=True)
        horizon = float(self.design.delay_s) if horizon is None else horizon
        history = dc.check_number(self.history_s, "history_s", positive=True)
        if history is None:
            if horizon <= 0:
                raise ClaimInputError("history_s: needed when the horizon (design delay) is 0", field="history_s")
            history = horizon
        shift = dc.check_number(self.shift_s, "shift_s", positive=True)
        if shift is None:
            if self.design.delay_s <= 0:
                raise ClaimInputError("shift_s: needed when the design delay is 0", field="shift_s")
            shift = float(self.design.delay_s)
        for name, value in (("history_s", history), ("shift_s", shift)):
            if value < _MIN_TIME_S:
                raise ClaimInputError(f"{name}={value!r}: expected at least {_MIN_TIME_S} s (the simulation "
                                      f"cannot resolve shorter times)", field=name)
        object.__setattr__(self, "horizon_s", horizon)
        object.__setattr__(self, "history_s", history)
        object.__setattr__(self, "shift_s", shift)
        object.__setattr__(self, "duration_s", dc.check_number(self.duration_s, "duration_s", positive=True))
        object.__setattr__(self, "L_phi", dc.check_number(self.L_phi, "L_phi", nonnegative=True))
        trace = self.trace if self.trace is not None else {"kind": "sinusoid", "amplitude": 1.0,
                                                           "omega_rad_s": _worst_frequency(self.design, horizon, history)}
        object.__setattr__(self, "trace", _trace(trace))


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


# ---------------------------------------------------------------------------- ORTSF.continuity


def _chain_parts(design: Any) -> tuple[Any, Any]:
    import control as ct

    comp = design.compensator if design.compensator is not None else ct.tf([1.0], [1.0])
    return design.controller, comp


def _grid_step(shift: float, history: float, trace: Trace, poles: np.ndarray) -> tuple[float, int]:
    """A step dividing the shift exactly (m samples per shift), resolving the trace, the history
    and the chain's fastest pole."""
    scales = [shift, history]
    if trace.kind == "sinusoid" and trace.omega_rad_s > 0:
        scales.append(2 * math.pi / trace.omega_rad_s)
    if poles.size:
        scales.append(1.0 / float(np.max(np.abs(poles))))
    target = min(scales) / 40.0
    m = max(1, math.ceil(shift / target))
    return shift / m, m


def _simulate(chain: Any, inp: ContinuityInput, step: float, m: int, duration: float) -> dict[str, Any]:
    """u = C C_delay [P(R)] on [0, duration] (R = 0 before 0), and the differences over the shift."""
    import control as ct

    n = int(round(duration / step)) + 1
    t = np.arange(n) * step
    R = inp.trace
    r_now = R.value(t)
    r_past = np.where(t - inp.history_s >= 0, R.value(t - inp.history_s), 0.0)
    ratio = inp.horizon_s / inp.history_s
    p = (1 + ratio) * r_now - ratio * r_past
    u = np.asarray(ct.forced_response(chain, timepts=t, inputs=p).outputs, dtype=float).ravel()
    shift_u = np.concatenate([np.zeros(m), u[:-m]])
    shift_r = np.concatenate([np.zeros(m), r_now[:-m]])
    du, dr = u - shift_u, r_now - shift_r
    l2 = lambda v: math.sqrt(float(np.trapezoid(v * v, t)))  # noqa: E731
    return {"t": t, "du": du, "dr": dr, "ratio_l2": l2(du) / l2(dr) if l2(dr) > 0 else 0.0,
            "ratio_sup": float(np.abs(du).max()) / float(np.abs(dr).max()) if np.abs(dr).max() > 0 else 0.0}


def _frequency_grid(history_s: float) -> np.ndarray:
    """A log grid over six decades around 1/h plus the peaks w = (2k+1) pi/h of |P(jw)|."""
    return np.unique(np.concatenate([np.logspace(-3, 3, 600) / history_s,
                                     np.pi * (2 * np.arange(50) + 1) / history_s]))


def _worst_frequency(design: Any, horizon_s: float, history_s: float) -> float:
    """The grid frequency where |C C_delay P(jw)| is largest (the default trace's frequency);
    pi/h when a part is not proper (the claim is then ASSUMPTIONS_UNMET anyway)."""
    controller, compensator = _chain_parts(design)
    w = _frequency_grid(history_s)
    with np.errstate(all="ignore"):
        g = _f_gain(controller, compensator, horizon_s / history_s, history_s, w)
    g = np.where(np.isfinite(g), g, -1.0)
    return float(w[int(np.argmax(g))]) if np.any(g > 0) else math.pi / history_s


def _f_gain(controller: Any, compensator: Any, ratio: float, history: float, w: np.ndarray) -> np.ndarray:
    """|C(jw) C_delay(jw) P(jw)|, P(s) = (1 + r) - r e^{-s h}."""
    c = np.asarray(controller(1j * w)).ravel() * np.asarray(compensator(1j * w)).ravel()
    return np.abs(c * ((1 + ratio) - ratio * np.exp(-1j * w * history)))


@certificates.register
class Continuity(Claim):
    id = "ORTSF.continuity"
    source = "thm:ortsf_guarantee (1), eq:ortsf_continuity, Patch-B"
    statement = ("||F(R(t)) - F(R(t - dt))|| <= L_control L_delay L_P ||R(t) - R(t - dt)||, F = C(s) C_delay(s) o P "
                 "(Patch-B), L_P = 1 + delta L_phi.")
    reading = ("F maps the trace signal R (zero before t = 0) to u = C C_delay [P R], P R(t) = (1 + r) R(t) - r R(t-h); "
               "C, C_delay are LTI, so the Lipschitz constants are gains: L_control = ||C||_Hinf, L_delay = "
               "||C_delay||_Hinf (exact, onnverify.ortsf.analysis.hinf_norm), L_P = 1 + delta L_phi (L_phi the user's, "
               "else 1/h). The norms are L2 signal norms over the simulated window: measured = ||u - u(. - dt)||_2 / "
               "||R - R(. - dt)||_2 from an exact-input (piecewise-linear) simulation, compared with the product "
               "(band: the change of the ratio when the step is halved). The true constant is ||C C_delay P||_Hinf "
               "<= L_control L_delay (1 + 2r): P's gain at w = pi/h is 1 + 2r, not 1 + r, so the default trace (a sine at "
               "the grid frequency maximizing |C C_delay P(jw)|) breaks the claimed product when |C C_delay| is near "
               "its peak at an odd multiple of pi/h. A pointwise reading "
               "(|du(t)| <= L |dR(t)| at each t) is false for any dynamic C (dR crosses 0); its sup-norm ratio is "
               "reported. Recheck: the gain |C C_delay P(jw)| certified in ball arithmetic above the product at the "
               "worst frequency of a grid (so long sines there violate the claim).")
    input_kind = "loop_design_trace"
    units = "1 (L2 gain)"
    assumption_statements = ("C and C_delay stable and proper (finite Hinf gains)",)

    def canonical_input(self) -> ContinuityInput:
        import control as ct

        from onnverify.ortsf import LoopDesign, ortsf_compensator

        # A PI controller with the alg:ortsf compensator and a 20 ms delay: |C C_delay| peaks at high frequency.
        design = LoopDesign(ct.tf([1.0], [0.05, 0.2, 0.0]), ct.tf([2.0, 4.0], [0.002, 1.0]),
                            ortsf_compensator(0.02, 2.0).transfer_function, delay_s=0.02, name="ortsf_chain")
        return ContinuityInput(design)

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, ContinuityInput):
            raise TypeError(f"expected a ContinuityInput, got {type(input).__name__}")
        return {"design": input.design.to_dict(), "trace": input.trace.to_dict(), "horizon_s": input.horizon_s,
                "history_s": input.history_s, "shift_s": input.shift_s, "duration_s": input.duration_s,
                "L_phi": input.L_phi}

    def decode(self, data: Mapping[str, Any]) -> ContinuityInput:
        from onnverify.ortsf import LoopDesign

        return ContinuityInput(LoopDesign.from_dict(data["design"]), trace=data["trace"], horizon_s=data["horizon_s"],
                               history_s=data["history_s"], shift_s=data["shift_s"], duration_s=data.get("duration_s"),
                               L_phi=data.get("L_phi"))

    def from_user(self, scene: Any = None, design: Any = None) -> ContinuityInput | None:
        if design is None or not getattr(design, "delay_s", 0) >= _MIN_TIME_S:
            return None
        return ContinuityInput(design)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        designs = ost.loop_designs(max_order=3, max_delay_s=0.5, with_compensator=None).filter(
            lambda d: d.delay_s >= 1e-4)
        return st.builds(ContinuityInput, designs, L_phi=st.one_of(st.none(), st.floats(0.0, 100.0)))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.ortsf.analysis import hinf_norm

        if not isinstance(input, ContinuityInput):
            raise ClaimInputError(f"input: expected a ContinuityInput, got {type(input).__name__}", field="input")
        inp = input
        controller, compensator = _chain_parts(inp.design)
        L_control, w_c = hinf_norm(controller, field="controller")
        L_delay, w_d = hinf_norm(compensator, field="compensator")
        ratio = inp.horizon_s / inp.history_s
        L_phi = inp.L_phi if inp.L_phi is not None else 1.0 / inp.history_s
        L_P = 1.0 + inp.horizon_s * L_phi
        claimed = L_control * L_delay * L_P
        assumptions = [
            Assumption("controller_in_Hinf", "C is stable and proper (||C||_Hinf finite)", math.isfinite(L_control),
                       f"||C||_inf = {L_control:.6g}"),
            Assumption("compensator_in_Hinf", "C_delay is stable and proper", math.isfinite(L_delay),
                       f"||C_delay||_inf = {L_delay:.6g}"),
        ]
        quantities = [
            Quantity("L_control", L_control, "1", f"||C||_Hinf (at w = {w_c:.6g} rad/s)"),
            Quantity("L_delay", L_delay, "1", f"||C_delay||_Hinf (at w = {w_d:.6g} rad/s)"),
            Quantity("L_P", L_P, "1", "1 + delta L_phi (claimed)"),
            Quantity("L_P_Hinf", 1.0 + 2.0 * ratio, "1", "||P||_Hinf = 1 + 2r (at w = pi/h)"),
            Quantity("claimed_constant", claimed, "1", "L_control L_delay L_P"),
        ]
        if not (math.isfinite(L_control) and math.isfinite(L_delay)):
            d = decide(measured=None, bound=claimed, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
            return Evidence(d, claimed, None, tuple(quantities), tuple(assumptions))
        chain = controller * compensator
        poles = np.asarray(chain.poles(), dtype=complex)
        step, m = _grid_step(inp.shift_s, inp.history_s, inp.trace, poles)
        slow = float(np.min(np.abs(poles.real))) if poles.size and np.any(poles.real) else 1.0 / inp.shift_s
        duration = inp.duration_s
        if duration is None:
            period = 2 * math.pi / inp.trace.omega_rad_s if inp.trace.kind == "sinusoid" and inp.trace.omega_rad_s else 0
            duration = max(30 * period, 10.0 / slow, 10 * inp.shift_s, 5 * inp.history_s)
        step = max(step, duration / 20000.0)
        m = max(1, round(inp.shift_s / step))
        step = inp.shift_s / m
        duration = min(duration, 20000 * step)  # a finite window keeps the L2 bound valid (causal F)
        fine = _simulate(chain, inp, step / 2, 2 * m, duration)
        coarse = _simulate(chain, inp, step, m, duration)
        measured = fine["ratio_l2"]
        disc = abs(fine["ratio_l2"] - coarse["ratio_l2"])
        w = np.unique(np.concatenate([_frequency_grid(inp.history_s),
                                      [w_c, w_d] if math.isfinite(w_c) and math.isfinite(w_d) else []]))
        w = w[np.isfinite(w) & (w > 0)]
        gains = _f_gain(controller, compensator, ratio, inp.history_s, w)
        k = int(np.argmax(gains))
        quantities += [
            Quantity("ratio_l2", measured, "1", "||u - u(. - dt)||_2 / ||R - R(. - dt)||_2 (simulated)"),
            Quantity("ratio_l2_coarse", coarse["ratio_l2"], "1", "the same at twice the step"),
            Quantity("ratio_sup", fine["ratio_sup"], "1", "max|du| / max|dR| (the sup-norm reading)"),
            Quantity("gain_F_Hinf_grid", float(gains[k]), "1", f"max over a grid of |C C_delay P(jw)| (w = {w[k]:.6g})"),
            Quantity("step_s", step / 2, "s", "simulation step"),
            Quantity("duration_s", duration, "s", "simulated window"),
        ]
        t = fine["t"]
        stride = max(1, t.size // 1000)
        artifacts = {"plots": [{
            "type": "series", "title": "ORTSF.continuity: control and trace differences over dt",
            "x": t[::stride].tolist(), "ys": {"u(t) - u(t - dt)": fine["du"][::stride].tolist(),
                                             "L (R(t) - R(t - dt))": (claimed * fine["dr"][::stride]).tolist()},
            "xlabel": "t (s)", "ylabel": "difference"}]}
        band = max(band_for(tolerance, measured, claimed), 10.0 * disc)
        w_star = float(w[k])

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            from certificates.exact import compare, freq_response

            def parts(tf: Any) -> tuple[list[float], list[float]]:
                return [float(c) for c in np.asarray(tf.num[0][0]).ravel()], [float(c) for c in np.asarray(tf.den[0][0]).ravel()]

            cn, cd_ = parts(controller)
            kn, kd = parts(compensator)
            g = freq_response(cn, cd_, w_star) * freq_response(kn, kd, w_star)
            rb = flint.arb(inp.horizon_s) / flint.arb(inp.history_s)
            p = (1 + rb) - rb * (flint.acb(0, -flint.arb(w_star) * flint.arb(inp.history_s))).exp()
            gain = abs(g * p)
            # the Hinf norms are exact up to rounding: widen them before comparing
            bound_b = flint.arb(L_control, 1e-12 * L_control) * flint.arb(L_delay, 1e-12 * L_delay) * (
                1 + flint.arb(inp.horizon_s) * (flint.arb(inp.L_phi) if inp.L_phi is not None
                                                 else 1 / flint.arb(inp.history_s)))
            holds = compare(gain, bound_b, "<=")
            return (None if holds is None else not holds), Rigor.VERIFIED_FLOAT

        record = onn.own_record("simulation of C C_delay P R (step halved)", "control.forced_response",
                                accurate=math.isfinite(measured) and disc <= 0.05 * max(measured, 1e-300),
                                residuals={"ratio_change_on_halving": disc})
        decision = decide(measured=measured, bound=claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=[record], recheck=recheck)
        return Evidence(decision, claimed, measured, tuple(quantities), tuple(assumptions), (record,), artifacts)
