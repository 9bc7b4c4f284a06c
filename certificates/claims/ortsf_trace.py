"""The trace-predictor claims of ORTSF: ``ORTSF.predictor_lipschitz``, ``ORTSF.prediction_error``,
``ORTSF.continuity`` (claim ids of the paper).

The predictor is :class:`onnverify.ortsf.FiniteDifferencePredictor`,
``P(R(t), R(t-h)) = (1 + r) R(t) - r R(t-h)``, ``r = delta/h`` (eq:predict_discrete). The
paper's ``L_phi`` has the unit 1/s wherever it multiplies ``delta``; where the user gives no
value it is read as ``1/h``, the Lipschitz constant of the difference quotient
``Pi = (R(t) - R(t-h))/h`` in its current sample (Patch-B step 2 without the history term), so
the claimed ``L_P = 1 + delta/h = 1 + r``. Traces are analytic (a polynomial or a sinusoid), so
every derivative is known exactly and every recheck is done in ball arithmetic (python-flint).

The predictor claims live in :mod:`certificates.claims.ortsf_predictor` and the traces in
:mod:`certificates.claims._ortsf_traces`; this module holds ``ORTSF.continuity`` and keeps the
import path ``certificates.claims.ortsf_trace`` of their inputs working.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

import certificates
from certificates.claim import Claim, Evidence, band_for
from certificates.claims import _dynamics_common as dc
from certificates.claims import _onn_common as onn
from certificates.claims._ortsf_traces import Trace, _trace
from certificates.claims.ortsf_predictor import PredictionInput, PredictorInput
from certificates.core import Assumption, Quantity, Rigor, decide
from certificates.errors import ClaimInputError

__all__ = ["ContinuityInput", "PredictionInput", "PredictorInput", "Trace"]

_MIN_TIME_S = 1e-9  # shorter histories/shifts cannot be resolved by the continuity simulation


# ---------------------------------------------------------------------------- inputs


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
