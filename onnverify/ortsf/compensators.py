"""Delay compensators of ORTSF: lead-lag (both of the paper's forms), lead design, Smith predictors.

- eq:lead_comp: ``T_delay(s) = K_c (1 + alpha T s) / (1 + T s)`` with the stated ``0 < alpha < 1``.
  Its zero ``-1/(alpha T)`` lies left of its pole ``-1/T``, so with ``0 < alpha < 1`` it *lags*;
  :class:`LeadLag` reports its kind and phase without a warning.
- alg:ortsf step 2: ``C_delay(s) = (1 + tau_D s) / (1 + tau_D s / K_c)`` with ``tau_D = dt``,
  a lead for ``K_c > 1``.
- :func:`design_lead`: the classical lead adding ``phase_deg`` at ``crossover_rad_s``
  (``a = (1 + sin phi)/(1 - sin phi)``, ``T = 1/(w sqrt(a))``), unit gain there by default.
- :class:`SmithPredictor`: the classical Smith structure ``C / (1 + C Ghat (1 - e^{-s dhat}))``
  with its own model ``Ghat`` and model delay ``dhat`` (mismatch allowed).
- :class:`ModifiedSmithPredictor`: eq:smith_robust as a frequency-response object, with its
  properness and causality reported (:meth:`ModifiedSmithPredictor.realizability`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from onnverify.errors import ControlDesignError, InvalidValueError
from onnverify.ortsf._internal.poly import trim
from onnverify.ortsf.design import as_transfer_function, check_delay

if TYPE_CHECKING:
    import control

__all__ = [
    "LeadLag",
    "ModifiedSmithPredictor",
    "Realizability",
    "SmithPredictor",
    "design_lead",
    "lead_lag",
    "ortsf_compensator",
    "paper_lead_comp",
]


def _number(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise InvalidValueError(f"{field}={value!r}: expected a finite number", field=field)
    v = float(value)
    if not math.isfinite(v):
        raise InvalidValueError(f"{field}={value!r}: expected a finite number", field=field)
    return v


def _time_constant(value: Any, field: str) -> float:
    v = _number(value, field)
    if v <= 0:
        raise ControlDesignError(f"{field}={value!r}: a time constant must be > 0 seconds", field=field)
    return v


@dataclass(frozen=True)
class LeadLag:
    """``C(s) = K (1 + T_z s) / (1 + T_p s)``: one real zero ``-1/T_z`` and one real pole ``-1/T_p``.

    ``kind`` is ``"lead"`` (phase > 0 at every w > 0) when the zero time constant is the larger,
    ``"lag"`` when it is the smaller, ``"static"`` when they are equal. The constructor
    validates every number; build one with :func:`lead_lag`, :func:`paper_lead_comp`
    (eq:lead_comp), :func:`ortsf_compensator` (alg:ortsf step 2) or :func:`design_lead`.

    Attributes:
        gain: ``K``, the static (zero-frequency) gain ``C(0)``, dimensionless, finite and
            non-zero. A negative gain adds -180 deg to :meth:`phase_deg`.
        zero_time_constant_s: ``T_z`` in [s], > 0; the zero sits at ``s = -1/T_z`` [rad/s].
            In eq:lead_comp ``T_z = alpha T``; in alg:ortsf ``T_z = tau_D``.
        pole_time_constant_s: ``T_p`` in [s], > 0; the pole sits at ``s = -1/T_p`` [rad/s].
            In eq:lead_comp ``T_p = T``; in alg:ortsf ``T_p = tau_D / K_c``.
        form: provenance label, not validated and not used in any computation:
            ``"lead_lag"`` (built directly or by :func:`lead_lag`), ``"eq:lead_comp"``,
            ``"alg:ortsf"`` or ``"design_lead"``.
    """

    gain: float
    zero_time_constant_s: float
    pole_time_constant_s: float
    form: str = "lead_lag"

    def __post_init__(self) -> None:
        g = _number(self.gain, "gain")
        if g == 0:
            raise ControlDesignError("gain=0: a compensator with zero gain opens the loop", field="gain")
        object.__setattr__(self, "gain", g)
        object.__setattr__(self, "zero_time_constant_s", _time_constant(self.zero_time_constant_s, "zero_time_constant_s"))
        object.__setattr__(self, "pole_time_constant_s", _time_constant(self.pole_time_constant_s, "pole_time_constant_s"))

    @property
    def transfer_function(self) -> control.TransferFunction:
        import control

        return control.TransferFunction([self.gain * self.zero_time_constant_s, self.gain], [self.pole_time_constant_s, 1.0])

    @property
    def ratio(self) -> float:
        """``a = zero_time_constant / pole_time_constant``: > 1 lead, < 1 lag."""
        return self.zero_time_constant_s / self.pole_time_constant_s

    @property
    def kind(self) -> str:
        a = self.ratio
        return "lead" if a > 1 else ("lag" if a < 1 else "static")

    @property
    def is_lead(self) -> bool:
        return self.kind == "lead"

    def phase_deg(self, omega_rad_s: Any) -> np.ndarray:
        """``angle C(j w)`` in degrees (the sign of the gain counts as 180)."""
        w = np.asarray(omega_rad_s, dtype=float)
        base = 0.0 if self.gain > 0 else -180.0
        return base + np.degrees(np.arctan(self.zero_time_constant_s * w) - np.arctan(self.pole_time_constant_s * w))

    @property
    def extreme_phase_frequency_rad_s(self) -> float:
        """Where the phase of the dynamic part is extreme: ``1/sqrt(T_z T_p)``."""
        return 1.0 / math.sqrt(self.zero_time_constant_s * self.pole_time_constant_s)

    @property
    def extreme_phase_deg(self) -> float:
        """The largest phase added (lead, > 0) or removed (lag, < 0): ``asin((a - 1)/(a + 1))``."""
        a = self.ratio
        return math.degrees(math.asin((a - 1.0) / (a + 1.0)))

    @property
    def high_frequency_gain(self) -> float:
        return abs(self.gain) * self.ratio

    def __call__(self, s: Any) -> Any:
        return self.gain * (1 + self.zero_time_constant_s * s) / (1 + self.pole_time_constant_s * s)


def lead_lag(gain: float, zero_time_constant_s: float, pole_time_constant_s: float) -> LeadLag:
    """``C(s) = K (1 + T_z s)/(1 + T_p s)``, lead or lag (``form="lead_lag"``).

    Args:
        gain: ``K``, the static gain ``C(0)``, dimensionless, finite and non-zero.
        zero_time_constant_s: ``T_z`` in [s], > 0 (zero at ``-1/T_z`` rad/s).
        pole_time_constant_s: ``T_p`` in [s], > 0 (pole at ``-1/T_p`` rad/s). ``T_z > T_p``
            gives a lead, ``T_z < T_p`` a lag.

    Raises :class:`InvalidValueError` for a non-number and :class:`ControlDesignError` for
    ``gain == 0`` or a time constant <= 0.
    """
    return LeadLag(gain, zero_time_constant_s, pole_time_constant_s)


def paper_lead_comp(gain: float, alpha: float, time_constant_s: float) -> LeadLag:
    """eq:lead_comp: ``T_delay(s) = K_c (1 + alpha T s)/(1 + T s)``, ``0 < alpha < 1`` as stated.

    Args:
        gain: ``K_c``, the compensator gain (dimensionless, finite, non-zero). The paper's
            bound ``K_c <= ln(gamma) / (||G||_Hinf dt)`` in eq:lead_comp is *not* enforced
            here: it involves the plant, which this function does not see.
        alpha: ``alpha``, the ratio ``T_z / T_p`` (dimensionless), required in (0, 1).
        time_constant_s: ``T`` in [s], > 0: the pole time constant (pole at ``-1/T`` rad/s;
            zero at ``-1/(alpha T)``).

    Raises :class:`ControlDesignError` for ``alpha`` outside (0, 1). With the stated range the
    result is a *lag* (``kind == "lag"``): the paper's lead needs ``alpha > 1`` in this form.
    """
    a = _number(alpha, "alpha")
    if not 0 < a < 1:
        raise ControlDesignError(f"alpha={alpha!r}: eq:lead_comp states 0 < alpha < 1", field="alpha")
    T = _time_constant(time_constant_s, "time_constant_s")
    return LeadLag(gain, a * T, T, form="eq:lead_comp")


def ortsf_compensator(tau_d_s: float, k_c: float) -> LeadLag:
    """alg:ortsf step 2: ``C_delay(s) = (1 + tau_D s)/(1 + tau_D s / K_c)`` (``form="alg:ortsf"``).

    Unit static gain; a lead for ``K_c > 1`` (high-frequency gain ``K_c``, at most
    ``asin((K_c - 1)/(K_c + 1))`` of phase added, at ``w = sqrt(K_c)/tau_D``), a lag for
    ``0 < K_c < 1``, the identity for ``K_c = 1``.

    Args:
        tau_d_s: ``tau_D`` in [s], > 0: the zero time constant; the algorithm sets
            ``tau_D = Delta t``, the loop delay. (A zero delay has no compensator: callers
            such as :func:`onnverify.ortsf.phase_margin_map` then omit it.)
        k_c: ``K_c`` (dimensionless), > 0: the ratio of zero to pole time constant, i.e. the
            high-frequency gain.

    Raises :class:`ControlDesignError` for ``tau_d_s <= 0`` or ``k_c <= 0``.
    """
    tau = _time_constant(tau_d_s, "tau_d_s")
    k = _number(k_c, "k_c")
    if k <= 0:
        raise ControlDesignError(f"k_c={k_c!r}: expected K_c > 0", field="k_c")
    return LeadLag(1.0, tau, tau / k, form="alg:ortsf")


def design_lead(phase_deg: float, crossover_rad_s: float, *, unit_gain_at_crossover: bool = True) -> LeadLag:
    """The classical lead adding ``phase_deg`` (0 < phi < 90) at ``crossover_rad_s``.

    ``a = (1 + sin phi)/(1 - sin phi)``, ``T_p = 1/(w sqrt(a))``, ``T_z = a T_p``; the maximum
    phase sits at ``w``. With ``unit_gain_at_crossover`` the gain is ``1/sqrt(a)`` so that
    ``|C(j w)| = 1`` and the crossover does not move.
    """
    phi = _number(phase_deg, "phase_deg")
    if not 0 < phi < 90:
        raise ControlDesignError(f"phase_deg={phase_deg!r}: a single lead adds between 0 and 90 degrees", field="phase_deg")
    w = _number(crossover_rad_s, "crossover_rad_s")
    if w <= 0:
        raise ControlDesignError(f"crossover_rad_s={crossover_rad_s!r}: expected > 0", field="crossover_rad_s")
    s = math.sin(math.radians(phi))
    a = (1 + s) / (1 - s)
    Tp = 1.0 / (w * math.sqrt(a))
    return LeadLag(1.0 / math.sqrt(a) if unit_gain_at_crossover else 1.0, a * Tp, Tp, form="design_lead")


def _resp(tf: control.TransferFunction, w: np.ndarray) -> np.ndarray:
    s = 1j * w
    return np.polyval(tf.num[0][0], s) / np.polyval(tf.den[0][0], s)


@dataclass(frozen=True)
class SmithPredictor:
    """The Smith predictor ``C_s = C / (1 + C Ghat (1 - e^{-s dhat}))`` around controller ``C``.

    With a perfect model (``Ghat = G``, ``dhat = dt``) the closed loop's characteristic
    equation is the delay-free ``1 + C G = 0``. This is the classical structure, not the
    paper's eq:smith_robust (see :class:`ModifiedSmithPredictor`). The true plant and delay are
    passed to :meth:`loop_response` and :meth:`characteristic_terms`, so model mismatch
    (``Ghat != G`` or ``dhat != dt``) can be analysed.

    Attributes:
        controller: ``C(s)``, the primary controller designed for the delay-free plant;
            anything :func:`onnverify.ortsf.design.as_transfer_function` accepts, stored as a
            SISO ``control.TransferFunction``.
        model: ``Ghat(s)``, the predictor's internal plant model (same accepted forms).
        model_delay_s: ``dhat`` in [s], >= 0: the predictor's model of the loop delay.
    """

    controller: Any
    model: Any
    model_delay_s: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "controller", as_transfer_function(self.controller, field="controller"))
        object.__setattr__(self, "model", as_transfer_function(self.model, field="model"))
        object.__setattr__(self, "model_delay_s", check_delay(self.model_delay_s, field="model_delay_s"))

    def frequency_response(self, omega_rad_s: Any) -> np.ndarray:
        """``C_s(j w)``: the equivalent controller's frequency response."""
        w = np.asarray(omega_rad_s, dtype=float)
        c, g = _resp(self.controller, w), _resp(self.model, w)
        return c / (1.0 + c * g * (1.0 - np.exp(-1j * w * self.model_delay_s)))

    def loop_response(self, plant: Any, delay_s: float, omega_rad_s: Any) -> np.ndarray:
        """``L(j w) = C_s(j w) G(j w) e^{-j w dt}`` for the true plant and delay."""
        G = as_transfer_function(plant, field="plant")
        w = np.asarray(omega_rad_s, dtype=float)
        return self.frequency_response(w) * _resp(G, w) * np.exp(-1j * w * check_delay(delay_s))

    def characteristic_terms(self, plant: Any, delay_s: float) -> list[tuple[np.ndarray, float]]:
        """The closed-loop quasi-polynomial ``sum_k p_k(s) e^{-s d_k}`` as ``[(p_k, d_k)]``.

        ``Dc Dg Dh + Nc Nh Dg (1 - e^{-s dhat}) + Nc Ng Dh e^{-s dt}`` with ``C = Nc/Dc``,
        ``G = Ng/Dg``, ``Ghat = Nh/Dh``.
        """
        G = as_transfer_function(plant, field="plant")
        dt = check_delay(delay_s)
        nc, dc = self.controller.num[0][0], self.controller.den[0][0]
        ng, dg = G.num[0][0], G.den[0][0]
        nh, dh = self.model.num[0][0], self.model.den[0][0]
        a = np.polymul(np.polymul(dc, dg), dh)
        b = np.polymul(np.polymul(nc, nh), dg)
        c = np.polymul(np.polymul(nc, ng), dh)
        return [(np.polyadd(a, b), 0.0), (-b, self.model_delay_s), (c, dt)]


@dataclass(frozen=True)
class Realizability:
    """Whether a compensator can be built: proper (bounded at high frequency) and causal.

    Returned by :meth:`ModifiedSmithPredictor.realizability`; ``realizable`` is
    ``proper and causal``.

    Attributes:
        proper: ``|T(j w)|`` stays bounded as ``w -> inf`` (``relative_degree >= 0``).
        causal: no time advance remains (``advance_s == 0``): the impulse response is zero
            for ``t < 0``.
        relative_degree: relative degree (deg den - deg num) of the rational factor of the
            compensator; for eq:smith_robust that is ``G^{-1}``, so ``-(relative degree of G)``.
            < 0 means improper: ``|T(j w)|`` grows like ``w^(-relative_degree)``.
        advance_s: the time advance ``a`` in [s] of the leading term ``e^{+s a}`` (``a = dt``
            for eq:smith_robust); > 0 means non-causal, the impulse response starts at
            ``t = -a``.
        reasons: one human-readable sentence per failed condition (empty when realizable).
    """

    proper: bool
    causal: bool
    relative_degree: int  # of the rational factor (deg den - deg num); < 0 means improper
    advance_s: float  # time advance e^{+s advance_s} of the leading term (> 0: non-causal)
    reasons: tuple[str, ...]

    @property
    def realizable(self) -> bool:
        return self.proper and self.causal


@dataclass(frozen=True)
class ModifiedSmithPredictor:
    """eq:smith_robust: ``T(s) = G^{-1} e^{s dt} / (1 + (G^{-1} e^{s dt} - Ghat^{-1} e^{s dhat}) G e^{-s dt})``.

    The denominator simplifies to ``2 - (G/Ghat) e^{s (dhat - dt)}``; with a perfect model
    ``T = G^{-1} e^{s dt}``: a plant inverse (improper for a strictly proper plant) times a time
    advance (non-causal for ``dt > 0``). :meth:`realizability` reports both facts; the object
    exists to evaluate and audit the formula, not to be used as a controller.

    Attributes:
        plant: ``G(s)``, the true plant (anything
            :func:`onnverify.ortsf.design.as_transfer_function` accepts; stored as a SISO
            ``control.TransferFunction``).
        model: ``Ghat(s)``, the nominal plant model of eq:smith_robust (same accepted forms).
        delay_s: ``Delta t`` in [s], >= 0: the true loop delay (eq:plant_delay).
        model_delay_s: ``hat Delta t`` (``dhat``) in [s], >= 0: the model's delay estimate.
    """

    plant: Any
    model: Any
    delay_s: float
    model_delay_s: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "plant", as_transfer_function(self.plant, field="plant"))
        object.__setattr__(self, "model", as_transfer_function(self.model, field="model"))
        object.__setattr__(self, "delay_s", check_delay(self.delay_s))
        object.__setattr__(self, "model_delay_s", check_delay(self.model_delay_s, field="model_delay_s"))

    def frequency_response(self, omega_rad_s: Any) -> np.ndarray:
        """``T(j w)`` evaluated from eq:smith_robust as written (no simplification)."""
        w = np.asarray(omega_rad_s, dtype=float)
        g, gh = _resp(self.plant, w), _resp(self.model, w)
        adv, adv_hat = np.exp(1j * w * self.delay_s), np.exp(1j * w * self.model_delay_s)
        inv = adv / g
        return inv / (1.0 + (inv - adv_hat / gh) * g * np.exp(-1j * w * self.delay_s))

    def realizability(self) -> Realizability:
        """Properness and causality, decided from exact polynomial degrees and the delay sign.

        Proper iff ``G^{-1}`` is (the plant biproper: relative degree 0), since the denominator
        ``2 - (G/Ghat) e^{s(dhat - dt)}`` stays bounded on the imaginary axis. Causal iff no time
        advance remains: the leading term of ``T`` carries ``e^{s dt}``, so ``dt > 0`` makes the
        impulse response start at ``t = -dt < 0``.
        """
        num, den = trim(self.plant.num[0][0]), trim(self.plant.den[0][0])
        rel_plant = (den.size - 1) - (num.size - 1)
        rel_inverse = -rel_plant
        reasons = []
        proper = rel_inverse >= 0
        if not proper:
            reasons.append(
                f"G^-1 has relative degree {rel_inverse} < 0 (the plant is strictly proper with relative degree {rel_plant}): "
                f"|T(jw)| grows like w^{rel_plant}"
            )
        causal = self.delay_s == 0.0
        if not causal:
            reasons.append(f"the factor e^(+s dt) with dt = {self.delay_s!r} s is a time advance: T is non-causal")
        return Realizability(proper, causal, rel_inverse, self.delay_s, tuple(reasons))
