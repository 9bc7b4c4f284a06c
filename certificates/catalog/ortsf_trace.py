"""``ORTSF.continuity`` (thm:ortsf_guarantee item 1, Patch-B), and the import path
``certificates.catalog.ortsf_trace`` of the ORTSF trace claims' inputs.

``F = C(s) C_delay(s) o P`` (Patch-B step 1) maps a trace signal ``R`` (zero before ``t = 0``)
to ``u = C C_delay [P R]``, ``P R(t) = (1 + r) R(t) - r R(t-h)``, ``r = delta/h``. The constants
are Patch-B's: ``L_C = ||C||_Hinf`` and ``L_delay = ||C_delay||_Hinf`` (the smallest Lipschitz
constants of LTI operators on L2), ``L_P = 1 + delta L_Pi (1 + rho^h)`` at ``L_Pi = 1/h`` and
``rho = 1`` (the smallest values Patch-B step 2 allows), or the user's ``L_phi`` in
``L_P = 1 + delta L_phi``. Patch-B's theorem assumes P is ``L_P``-Lipschitz, which holds iff
``L_P >= ||P||_Hinf = 1 + 2r``. The predictor claims live in
:mod:`certificates.catalog.ortsf_predictor` and the traces in :mod:`certificates.catalog._ortsf_traces`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction
from dataclasses import dataclass
from typing import Any

import numpy as np

import certificates
from certificates.registry import Claim, Evidence, band_for
from certificates.catalog import _dynamics_common as dc
from certificates.catalog import _onn_common as onn
from certificates.catalog._ortsf_traces import Trace, _fmpq, _trace
from certificates.catalog.ortsf_predictor import LIT_DELTA, LIT_HISTORY, PredictionInput, PredictorInput
from certificates.core import Assumption, FreeConstant, LiteralAssumption, Quantity, Rigor, decide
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
    def l2(v: np.ndarray) -> float:  # scaled by max|v| so that a gain of 1e300 does not overflow v*v
        top = float(np.abs(v).max(initial=0.0))
        if not (top > 0 and math.isfinite(top)):
            return top
        return top * math.sqrt(float(np.trapezoid((v / top) ** 2, t)))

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
    import warnings

    with warnings.catch_warnings():  # python-control warns of underflow (|C(jw)| -> 0 at huge w, h ~ 1e300 s): benign
        warnings.filterwarnings("ignore", "underflow encountered", RuntimeWarning)
        c = np.asarray(controller(1j * w)).ravel() * np.asarray(compensator(1j * w)).ravel()
    return np.abs(c * ((1 + ratio) - ratio * np.exp(-1j * w * history)))



def _coefficients(tf: Any) -> tuple[list[Fraction], list[Fraction]]:
    """The numerator and denominator of a SISO transfer function, exactly, highest power first."""
    return ([Fraction(float(c)) for c in np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))],
            [Fraction(float(c)) for c in np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))])


def _squared_magnitude(coeffs: list[Fraction]) -> list[Fraction]:
    """``|p(j w)|^2`` as a polynomial in ``x = w^2`` (coefficients lowest power first)."""
    low = list(reversed(coeffs))
    re = [c * (-1) ** (k // 2) if k % 2 == 0 else Fraction(0) for k, c in enumerate(low)]
    im = [c * (-1) ** (k // 2) if k % 2 == 1 else Fraction(0) for k, c in enumerate(low)]
    out = [Fraction(0)] * (2 * len(low))
    for part in (re, im):
        for i, a in enumerate(part):
            for j, b in enumerate(part):
                out[i + j] += a * b
    return [out[k] for k in range(0, len(out), 2)]  # odd powers of w cancel


def _integer_poly(coeffs: list[Fraction]) -> Any:
    import flint

    scale = math.lcm(*(c.denominator for c in coeffs)) if coeffs else 1
    return flint.fmpz_poly([int(c * scale) for c in coeffs])


def certified_hinf_upper(tf: Any, value: float) -> Fraction | None:
    """A rational ``gamma`` slightly above ``value`` with ``||tf||_Hinf <= gamma`` proved from
    the exact coefficients, or ``None`` when that cannot be proved.

    ``D`` Hurwitz (every root ball of ``D`` strictly in the open left half plane) and
    ``gamma^2 |D(jw)|^2 - |N(jw)|^2 > 0`` for all ``w >= 0``: positive at ``w = 0`` and without
    a real root ``x = w^2 >= 0`` (roots isolated by python-flint; a real root comes with an
    exactly zero imaginary part)."""
    num, den = _coefficients(tf)
    while den and den[0] == 0:
        den = den[1:]
    while num and num[0] == 0:
        num = num[1:]
    if not den or len(num) > len(den):
        return None
    if not num:
        return Fraction(0)
    if len(den) > 1:
        for z, _m in _integer_poly(list(reversed(den))).complex_roots():
            if not z.real.upper() < 0:
                return None
    gamma = Fraction(value) * (1 + Fraction(1, 10**9)) + Fraction(1, 10**12)
    d2, n2 = _squared_magnitude(den), _squared_magnitude(num)
    phi = [gamma * gamma * (d2[k] if k < len(d2) else 0) - (n2[k] if k < len(n2) else 0)
           for k in range(max(len(d2), len(n2)))]
    while phi and phi[-1] == 0:
        phi.pop()
    if not phi or phi[0] <= 0:
        return None
    if len(phi) > 1:
        for z, _m in _integer_poly(phi).complex_roots():
            if z.imag.is_zero() and not z.real.upper() < 0:
                return None
    return gamma


LIT_CONTROLLER = LiteralAssumption("controller_lipschitz",
                                   "C(s) is a Lipschitz continuous operator with constant L_C", "Patch-B step 3")
LIT_COMPENSATOR = LiteralAssumption("compensator_lipschitz",
                                    "C_delay(s) is a Lipschitz continuous operator with constant L_delay",
                                    "Patch-B step 3")
LIT_PREDICTOR = LiteralAssumption("predictor_lipschitz", "||P(R1) - P(R2)|| <= L_P ||R1 - R2|| (the Lipschitz "
                                  "assumption of Patch-B's theorem)", "Patch-B")


@certificates.register
class Continuity(Claim):
    id = "ORTSF.continuity"
    source = "thm:ortsf_guarantee (1), eq:ortsf_continuity, def:ortsf_operator, Patch-B"
    for_all = True
    statement = ("||F(R(t)) - F(R(t - dt))|| <= L_control L_delay L_P ||R(t) - R(t - dt)||, F = C(s) C_delay(s) o P "
                 "(Patch-B), L_P = 1 + delta L_phi.")
    reading = ("F maps the trace signal R (zero before t = 0) to u = C C_delay [P R], P R(t) = (1 + r) R(t) - r R(t-h); "
               "C, C_delay are LTI, so on L2 their Lipschitz constants are their gains: L_control = ||C||_Hinf, "
               "L_delay = ||C_delay||_Hinf (exact, onnverify.ortsf.analysis.hinf_norm; the tightest constants Patch-B "
               "step 3 allows). L_P as Patch-B step 2 defines it, 1 + delta L_Pi (1 + rho^h), at its smallest admissible "
               "values L_Pi = 1/h and rho = 1, i.e. 1 + 2r = ||P||_Hinf; or 1 + delta L_phi with the user's L_phi, "
               "where Patch-B's hypothesis (P is L_P-Lipschitz) holds iff L_P >= 1 + 2r (else ASSUMPTIONS_UNMET). "
               "The norms are L2 signal norms over the simulated window: measured = ||u - u(. - dt)||_2 / "
               "||R - R(. - dt)||_2 from an exact-input (piecewise-linear) simulation, compared with the product "
               "(band: the change of the ratio when the step is halved). By linearity and time invariance the ratio "
               "is <= ||C C_delay P||_Hinf <= the product, so the statement is a theorem under its assumptions; the "
               "default trace (a sine at the grid frequency maximizing |C C_delay P(jw)|) makes it nearly tight. A "
               "pointwise reading (|du(t)| <= L |dR(t)| at each t) is false for any dynamic C (dR crosses 0); its "
               "sup-norm ratio is reported. thm:ortsf_guarantee's 'conditions of Theorems 1-7' are not needed by "
               "Patch-B's proof and are not checked. Recheck of a violation: |C C_delay P(jw)| in ball arithmetic "
               "against the product with ||C||_Hinf and ||C_delay||_Hinf re-proved from the exact coefficients.")
    input_kind = "loop_design_trace"
    units = "1 (L2 gain)"
    assumption_statements = ("C and C_delay stable and proper (finite Hinf gains)",
                             "P is L_P-Lipschitz (L_P >= ||P||_Hinf = 1 + 2 delta/h)")
    literal_assumptions = (LIT_DELTA, LIT_HISTORY, LIT_CONTROLLER, LIT_COMPENSATOR, LIT_PREDICTOR)
    search_space = ("loop designs of order <= 3 (onnverify.strategies.loop_designs, with or without a lead "
                    "compensator) with delay in [1e-4, 0.5] s, the default worst-frequency trace, L_P Patch-B's")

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
        return st.builds(ContinuityInput, designs)

    def _constants(self, inp: ContinuityInput, L_control: float, L_delay: float, L_P: float) -> tuple[FreeConstant, ...]:
        h, d = inp.history_s, inp.horizon_s
        gains = (
            FreeConstant("L_control", "tightest", L_control, "1",
                         admissible="L_C >= ||C||_Hinf, the Lipschitz constant of the LTI operator C on L2 (Patch-B "
                                    "step 3); a larger value only weakens the bound"),
            FreeConstant("L_delay", "tightest", L_delay, "1",
                         admissible="L_delay >= ||C_delay||_Hinf (Patch-B step 3); a larger value only weakens it"),
        )
        if inp.L_phi is not None:
            return (*gains, FreeConstant(
                "L_phi", "user", inp.L_phi, "1/s", admissible="L_phi >= 2/h, so that L_P = 1 + delta L_phi >= "
                "||P||_Hinf (Patch-B's Lipschitz hypothesis on P)",
                verdict_as_function=f"ASSUMPTIONS_UNMET for L_phi < {2 / h:.12g} (P is not L_P-Lipschitz); the bound "
                                    f"follows from the gains for L_phi >= {2 / h:.12g}", threshold=2 / h),
                FreeConstant("L_P", "user", L_P, "1", admissible="1 + delta L_phi with the user's L_phi"))
        return (*gains,
                FreeConstant("L_Pi", "tightest", 1 / h, "1/s",
                             admissible="Patch-B step 2: ||Pi(R1, R1_h) - Pi(R2, R2_h)|| <= L_Pi (||R1 - R2|| + "
                                        "||R1_h - R2_h||); Pi = (R - R(. - h))/h meets it with 1/h and no smaller value"),
                FreeConstant("rho", "tightest", 1.0, "1",
                             admissible="Patch-B: rho >= 1 with ||R1_h - R2_h|| <= rho^h ||R1 - R2||; on L2 signals "
                                        "(zero before 0) the shift does not increase the norm, so rho = 1 is valid"),
                FreeConstant("L_P", "tightest", L_P, "1",
                             admissible=f"Patch-B: 1 + delta L_Pi (1 + rho^h) at the tightest L_Pi, rho = 1 + 2 delta/h "
                                        f"= ||P||_Hinf; any admissible L_Pi, rho give a larger L_P (delta = {d!r} s)"))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.ortsf.analysis import hinf_norm

        if not isinstance(input, ContinuityInput):
            raise ClaimInputError(f"input: expected a ContinuityInput, got {type(input).__name__}", field="input")
        inp = input
        controller, compensator = _chain_parts(inp.design)
        L_control, w_c = hinf_norm(controller, field="controller")
        L_delay, w_d = hinf_norm(compensator, field="compensator")
        d, h = inp.horizon_s, inp.history_s
        ratio = d / h
        user = inp.L_phi is not None
        L_P = 1.0 + d * inp.L_phi if user else 1.0 + d * (1.0 / h) * (1.0 + 1.0)
        L_P_exact = 1 + Fraction(d) * (Fraction(inp.L_phi) if user else 2 / Fraction(h))
        P_gain_exact = 1 + 2 * Fraction(d) / Fraction(h)
        claimed = L_control * L_delay * L_P
        predictor_ok = L_P_exact >= P_gain_exact
        from certificates.catalog.ortsf_predictor import _window_assumptions

        assumptions = [
            *_window_assumptions(d, h),
            Assumption(LIT_CONTROLLER.name, LIT_CONTROLLER.statement + " (LTI on L2: C stable and proper, "
                       "||C||_Hinf finite)", math.isfinite(L_control), f"||C||_inf = {L_control:.6g}",
                       source=LIT_CONTROLLER.source),
            Assumption(LIT_COMPENSATOR.name, LIT_COMPENSATOR.statement + " (C_delay stable and proper)",
                       math.isfinite(L_delay), f"||C_delay||_inf = {L_delay:.6g}", source=LIT_COMPENSATOR.source),
            Assumption(LIT_PREDICTOR.name, LIT_PREDICTOR.statement + " on L2: L_P >= ||P||_Hinf = 1 + 2 delta/h",
                       predictor_ok, f"L_P = {L_P:.12g} ({'the user' if user else 'Patch-B'}), ||P||_Hinf = "
                       f"{1 + 2 * ratio:.12g} (decided in exact rationals)", float(L_P_exact - P_gain_exact),
                       source=LIT_PREDICTOR.source),
        ]
        quantities = [
            Quantity("L_control", L_control, "1", f"||C||_Hinf (at w = {w_c:.6g} rad/s)"),
            Quantity("L_delay", L_delay, "1", f"||C_delay||_Hinf (at w = {w_d:.6g} rad/s)"),
            Quantity("L_P", L_P, "1", "1 + delta L_phi (the user's L_phi)" if user else
                     "Patch-B: 1 + delta L_Pi (1 + rho^h), L_Pi = 1/h, rho = 1"),
            Quantity("L_P_Hinf", 1.0 + 2.0 * ratio, "1", "||P||_Hinf = 1 + 2r (at w = pi/h)"),
            Quantity("L_P_one_plus_r", 1.0 + ratio, "1", "1 + delta/h: L_P with L_phi = 1/h (not Patch-B's)"),
            Quantity("claimed_constant", claimed, "1", "L_control L_delay L_P"),
            Quantity("dimensionally_consistent", 1.0 if not user else 0.0, "1 (1 yes, 0 no)",
                     "Patch-B: delta [s] L_Pi [1/s], rho^h = 1 at rho = 1" if not user else
                     "delta [s] times the user's L_phi: consistent only if L_phi is read in 1/s"),
        ]
        constants = self._constants(inp, L_control, L_delay, L_P)
        if not (math.isfinite(L_control) and math.isfinite(L_delay) and predictor_ok):
            dec = decide(measured=None, bound=claimed, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
            return Evidence(dec, claimed, None, tuple(quantities), tuple(assumptions), constants=constants)
        chain = controller * compensator
        poles = np.asarray(chain.poles(), dtype=complex)
        step, m = _grid_step(inp.shift_s, inp.history_s, inp.trace, poles)
        slow = float(np.min(np.abs(poles.real))) if poles.size and np.any(poles.real) else 1.0 / inp.shift_s
        duration = inp.duration_s
        if duration is None:
            period = 2 * math.pi / inp.trace.omega_rad_s if inp.trace.kind == "sinusoid" and inp.trace.omega_rad_s else 0
            duration = max(30 * period, 10.0 / slow, 10 * inp.shift_s, 5 * inp.history_s)
        # Resolution first: the bound holds on every window (F is causal), so a window shortened to
        # keep 20000 resolved steps is as valid as a long one and its ratio is trustworthy.
        duration = min(duration, max(20000 * step, 10 * inp.shift_s, 5 * inp.history_s))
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
            # Every factor of the bound from the input: ||C||, ||C_delay|| re-proved as rational upper
            # bounds, L_P exact; the violation as a certified lower bound of ||F||_Hinf at w_star.
            import flint

            from certificates.exact import compare, freq_response

            gamma_c = certified_hinf_upper(controller, L_control)
            gamma_d = certified_hinf_upper(compensator, L_delay)
            if gamma_c is None or gamma_d is None:
                return False, Rigor.VERIFIED_FLOAT  # not confirmed: the gains could not be re-proved
            cn, cd_ = _coefficients(controller)
            kn, kd = _coefficients(compensator)
            to = lambda c: [_fmpq(x) for x in c]  # noqa: E731
            g = freq_response(to(cn), to(cd_), w_star) * freq_response(to(kn), to(kd), w_star)
            rb = flint.arb(_fmpq(Fraction(d))) / flint.arb(_fmpq(Fraction(h)))
            p = (1 + rb) - rb * (flint.acb(0, -flint.arb(w_star) * flint.arb(_fmpq(Fraction(h))))).exp()
            holds = compare(abs(g * p), flint.arb(_fmpq(gamma_c * gamma_d * L_P_exact)), "<=")
            return holds is False, Rigor.VERIFIED_FLOAT

        record = onn.own_record("simulation of C C_delay P R (step halved)", "control.forced_response",
                                accurate=math.isfinite(measured) and disc <= 0.05 * max(measured, 1e-300),
                                residuals={"ratio_change_on_halving": disc})
        decision = decide(measured=measured, bound=claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=[record], recheck=recheck)
        return Evidence(decision, claimed, measured, tuple(quantities), tuple(assumptions), (record,), artifacts,
                        constants=constants)
