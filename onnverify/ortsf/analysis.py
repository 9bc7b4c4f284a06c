"""Exact analysis of a delayed SISO loop: crossovers, margins, delay margin, Nyquist stability.

For ``L(s) = L0(s) e^{-s dt}`` with ``L0 = N/D`` rational (def:loop_gain_delay) the delay is
kept exact as ``e^{-j w dt}``; no Pade substitute is used here (it is used only in
:mod:`onnverify.ortsf.confirm`, as an independent check).

- Gain crossovers ``w_i``: every positive real root of ``|N(jw)|^2 - |D(jw)|^2`` (polynomial
  roots, refined by Newton's method and verified), not a frequency grid.
- Phase margin at each, in degrees: ``PM_i = 180 + arg L0(j w_i) - w_i dt`` (eq:phase_margin with
  ``360 f_c dt = w_c dt`` in degrees) with the *continuous* phase of ``L0`` (the sum of the
  arguments of its factors; a negative gain counts as -180 degrees), not wrapped.
- Delay margin: ``min_i ((arg L0(j w_i) + pi) mod 2 pi) / w_i`` over all gain crossovers, the
  smallest delay at which a closed-loop root reaches the imaginary axis; 0 for a biproper loop
  with ``|L(j inf)| >= 1``; infinite when ``|L| < 1`` at every frequency.
- Stability at any delay: the number of closed-loop roots of ``D(s) + N(s) e^{-s dt}`` in the
  closed right half plane by the argument principle (the Nyquist criterion with the open-loop
  right-half-plane poles and integrators accounted for exactly).
- Gain margin of the delayed loop: ``1/|L(j w_pc)|`` minimized over every phase crossover
  (``arg L(j w_pc) = -180 mod 360``) with ``|L| < 1``.

python-control's ``stability_margins`` is not used as the source of truth: it reports the
crossover of smallest ``|PM|`` (not of smallest ``PM_i / w_i``), wraps PM and has no exact delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from onnverify.errors import ControlDesignError, UnstableLoopError
from onnverify.ortsf._internal.loop import NEGLIGIBLE_TAU, ScaledLoop
from onnverify.ortsf._internal.poly import trim
from onnverify.ortsf.design import LoopDesign, check_delay

__all__ = ["LoopAnalysis", "analyze_loop", "closed_loop_poles", "hinf_norm", "scaled_loop"]


def _part_roots(design: LoopDesign) -> tuple[np.ndarray, np.ndarray]:
    zeros, poles = [], []
    for p in design.parts:
        num = trim(np.asarray(p.num[0][0], dtype=float))
        den = trim(np.asarray(p.den[0][0], dtype=float))
        zeros.append(np.roots(num) if num.size > 1 else np.zeros(0, dtype=complex))
        poles.append(np.roots(den) if den.size > 1 else np.zeros(0, dtype=complex))
    return np.concatenate(zeros).astype(complex), np.concatenate(poles).astype(complex)


def scaled_loop(design: LoopDesign) -> ScaledLoop:
    """The frequency-scaled numerical core of ``design`` (cached on the design object)."""
    cached = design.__dict__.get("_scaled_loop")
    if cached is None:
        cached = ScaledLoop.from_design(design.open_loop_num, design.open_loop_den, _part_roots(design))
        design.__dict__["_scaled_loop"] = cached  # frozen dataclass: cache outside __setattr__
    return cached


def closed_loop_poles(design: LoopDesign) -> np.ndarray:
    """Roots of ``D(s) + N(s)``: the closed-loop poles at zero delay (uncancelled, so hidden modes show).

    ``N/D = L0 = C_delay C G`` is the uncancelled product of the parts (def:loop_gain_delay),
    so a pole-zero cancellation between parts leaves its mode among the roots.

    Args:
        design: the :class:`LoopDesign`; its own ``delay_s`` is ignored (zero delay).

    Returns:
        The complex roots in [rad/s] (``np.roots`` of ``D + N``; empty for a constant
        characteristic polynomial).
    """
    num, den = design.open_loop_num, design.open_loop_den
    char = trim(np.polyadd(den, num))
    return np.roots(char) if char.size > 1 else np.zeros(0, dtype=complex)


def hinf_norm(system: Any, *, field: str = "system") -> tuple[float, float]:
    """``(||H||_inf, w_peak)`` of a SISO system: ``sup_w |H(j w)|`` and where it is attained.

    Exact up to rounding: the supremum is at ``w = 0``, at ``w -> inf`` (biproper), or at a
    positive real root of ``d/dw |N(jw)|^2/|D(jw)|^2`` (polynomial roots, no grid). ``inf`` for
    an improper system or one with a pole in the closed right half plane (not in H-infinity);
    then ``w_peak`` is ``nan``.
    """
    from onnverify.ortsf.design import as_transfer_function

    tf = as_transfer_function(system, field=field)
    num, den = trim(np.asarray(tf.num[0][0], dtype=float)), trim(np.asarray(tf.den[0][0], dtype=float))
    if not np.any(num):
        return 0.0, 0.0
    if num.size > den.size:
        return math.inf, math.nan
    poles = np.roots(den) if den.size > 1 else np.zeros(0)
    if poles.size and float(np.max(poles.real)) >= -1e-12 * max(1.0, float(np.max(np.abs(poles)))):
        return math.inf, math.nan
    zeros = np.roots(num) if num.size > 1 else np.zeros(0)
    core = ScaledLoop.from_design(num, den, (zeros.astype(complex), poles.astype(complex)))
    candidates = [0.0, *core.magnitude_critical_points().tolist()]
    values = [float(abs(complex(core.L0(w)))) for w in candidates]
    best = int(np.argmax(values))
    peak, w_peak = values[best], candidates[best] * core.w0
    if core.biproper and core.high_frequency_gain > peak:
        return float(core.high_frequency_gain), math.inf
    return peak, w_peak


@dataclass(frozen=True)
class LoopAnalysis:
    """The exact analysis of ``design`` at ``delay_s`` (defaults to the design's delay).

    Made by :func:`analyze_loop`; see the module docstring for how each number is computed.
    ``L(s) = L0(s) e^{-s dt}`` with ``L0 = N/D = C_delay C G`` (def:loop_gain_delay);
    frequencies are in [rad/s], delays in [s], phases in [deg], gains are absolute ratios.
    Margins are ``None`` when the closed loop is unstable at zero delay (``stable_at_zero_delay``
    False; only returned by ``analyze_loop(..., allow_unstable=True)``).

    Attributes:
        design: the :class:`LoopDesign` analysed.
        delay_s: ``Delta t`` in [s] at which ``phase_margins_deg``, the phase crossovers,
            the gain margins and ``stable`` are evaluated.
        gain_crossovers_rad_s: every ``w_i > 0`` with ``|L0(j w_i)| = 1``, ascending (the
            delay does not change ``|L|``); empty when ``|L0|`` never crosses 1.
        design_phase_margins_deg: ``phi_design`` of eq:phase_margin at each crossover, at zero
            delay: ``PM_i(0) = 180 + arg L0(j w_i)`` with the continuous (unwrapped) phase.
        phase_margins_deg: the effective margins of eq:phase_margin at ``delay_s``:
            ``PM_i(dt) = PM_i(0) - w_i dt (180/pi)`` (``360 f_c dt`` with ``f_c = w_i/2pi``),
            not wrapped into (-180, 180].
        delay_margin_s: the exact delay margin in [s] (not the bound eq:delay_margin):
            ``min_i ((arg L0(j w_i) + pi) mod 2pi) / w_i``, the smallest delay at which a
            closed-loop root reaches the imaginary axis, so the loop is stable for every delay
            in ``[0, delay_margin_s)``. ``0`` for a biproper loop with ``|L(j inf)| >= 1``,
            ``inf`` with no gain crossover, ``None`` when unstable at zero delay.
        critical_frequency_rad_s: the crossover ``w_i`` in [rad/s] attaining the delay
            margin (where the root reaches the axis); ``inf`` in the biproper case above,
            ``None`` when there is no crossover or the loop is unstable at zero delay.
        phase_crossovers_rad_s: every ``w > 0`` in [rad/s] with ``arg L(j w) = -180 mod 360``
            for the *delayed* loop at ``delay_s``, ascending; empty when
            ``analyze_loop(..., gain_margin=False)`` or unstable at zero delay.
        gain_margin: the upward gain margin of the delayed loop, as a factor (not dB; see
            ``gain_margin_db``): ``min 1/|L(j w_pc)|`` over the phase crossovers with
            ``|L| < 1`` (and ``1/|L(j inf)|`` along a neutral tail): for a loop stable at
            ``delay_s``, scaling its gain up to this factor puts a closed-loop root on the
            imaginary axis. ``inf`` if there is none,
            ``None`` if not computed (``gain_margin=False``) or unstable at zero delay.
        lower_gain_margin: the downward gain margin, a factor < 1: ``max 1/|L(j w_pc)|`` over
            the phase crossovers with ``|L| > 1``; for a loop stable at ``delay_s``, scaling
            its gain down to this factor puts a closed-loop root on the imaginary axis (a
            conditionally stable loop). ``0`` if there is none, ``None`` as above.
        gain_margin_frequency_rad_s: the phase crossover in [rad/s] attaining
            ``gain_margin`` (``inf`` along a neutral tail); ``None`` when ``gain_margin`` is
            ``inf`` or ``None``.
        stable_at_zero_delay: every root of ``D + N`` has ``Re s < 0`` (relative to its own
            magnitude, tolerance 1e-10), cross-checked by the Nyquist count.
        closed_loop_poles_zero_delay: the roots of ``D(s) + N(s)`` in [rad/s], uncancelled
            (:func:`closed_loop_poles`).
        open_loop_rhp_poles: number of poles of the parts (uncancelled) with ``Re s > 0``,
            the ``P`` of the Nyquist criterion.
        open_loop_integrators: number of poles of the parts at ``s = 0`` (integrators).
        high_frequency_gain: ``|L(j inf)| = lim |L0(j w)|``: 0 for a strictly proper loop,
            ``|n_0/d_0|`` (leading coefficients) for a biproper one.
        stable: closed-loop stability at ``delay_s`` by the Nyquist count with the exact delay
            (zero roots in the closed right half plane; a root on the axis counts as unstable).
        _core: internal: the frequency-scaled numerical core
            (``onnverify.ortsf._internal.loop.ScaledLoop``) reused by :meth:`rhp_root_count`
            and :meth:`is_stable`; not part of the API, excluded from ``repr`` and ``==``.
    """

    design: LoopDesign
    delay_s: float
    gain_crossovers_rad_s: tuple[float, ...]
    design_phase_margins_deg: tuple[float, ...]  # at zero delay
    phase_margins_deg: tuple[float, ...]  # at delay_s
    delay_margin_s: float | None
    critical_frequency_rad_s: float | None  # the crossover that attains the delay margin
    phase_crossovers_rad_s: tuple[float, ...]  # of the delayed loop
    gain_margin: float | None  # upward, of the delayed loop (inf if none)
    lower_gain_margin: float | None  # downward (0 if none)
    gain_margin_frequency_rad_s: float | None
    stable_at_zero_delay: bool
    closed_loop_poles_zero_delay: tuple[complex, ...]
    open_loop_rhp_poles: int
    open_loop_integrators: int
    high_frequency_gain: float  # |L(j inf)|
    stable: bool  # at delay_s, by the Nyquist count
    _core: ScaledLoop = field(repr=False, compare=False, default=None)  # type: ignore[assignment]

    @property
    def gain_margin_db(self) -> float | None:
        return None if self.gain_margin is None else (math.inf if math.isinf(self.gain_margin) else 20 * math.log10(self.gain_margin))

    @property
    def phase_margin_deg(self) -> float:
        """The smallest phase margin at ``delay_s`` over all gain crossovers (inf if none)."""
        return min(self.phase_margins_deg, default=math.inf)

    def effective_phase_margins_deg(self, delay_s: float) -> tuple[float, ...]:
        """``PM_i(dt) = PM_i(0) - w_i dt (180/pi)`` at every crossover (eq:phase_margin)."""
        dt = check_delay(delay_s)
        return tuple(pm - math.degrees(w * dt) for pm, w in zip(self.design_phase_margins_deg, self.gain_crossovers_rad_s))

    def effective_phase_margin_deg(self, delay_s: float) -> float:
        """The smallest effective phase margin at ``delay_s`` (inf if there is no crossover)."""
        return min(self.effective_phase_margins_deg(delay_s), default=math.inf)

    def crossing_delays_s(self, *, max_per_crossover: int = 3) -> tuple[tuple[float, float], ...]:
        """``(w_i, dt)`` pairs at which a closed-loop root sits at ``j w_i``: ``(lag_i + 2 pi k)/w_i``."""
        out = []
        for w, pm in zip(self.gain_crossovers_rad_s, self.design_phase_margins_deg):
            lag = math.radians(pm) % (2 * math.pi)
            out.extend((w, (lag + 2 * math.pi * k) / w) for k in range(max_per_crossover))
        return tuple(sorted(out, key=lambda p: p[1]))

    def rhp_root_count(self, delay_s: float) -> float:
        """Closed-loop roots with Re s >= 0 at ``delay_s`` (inf for a neutral loop with |L(j inf)| >= 1;
        0.5 flags a root on the imaginary axis)."""
        dt = check_delay(delay_s)
        core = self._core
        return core.rhp_count(dt * core.w0, np.asarray(self.gain_crossovers_rad_s) / core.w0)

    def is_stable(self, delay_s: float) -> bool:
        """Closed-loop stability at ``delay_s`` by the Nyquist criterion with the exact delay."""
        return self.rhp_root_count(delay_s) == 0


def analyze_loop(
    design: LoopDesign,
    *,
    delay_s: float | None = None,
    allow_unstable: bool = False,
    gain_margin: bool = True,
) -> LoopAnalysis:
    """Analyse ``design`` exactly (see the module docstring); ``delay_s`` defaults to ``design.delay_s``.

    Raises :class:`UnstableLoopError` when the closed loop is unstable at zero delay, unless
    ``allow_unstable`` (then every margin is ``None``; ``stable`` at ``delay_s`` is still
    decided, since a delay can stabilize a loop). ``gain_margin=False`` skips the phase
    crossovers of the delayed loop (``gain_margin`` is then ``None``), for sweeps.
    """
    if not isinstance(design, LoopDesign):
        raise ControlDesignError(f"design: expected a LoopDesign, got {type(design).__name__}", field="design")
    dt = design.delay_s if delay_s is None else check_delay(delay_s)
    core = scaled_loop(design)
    w0 = core.w0
    tau = dt * w0
    wc = core.gain_crossover_frequencies
    phase0 = core.phase0(wc) if wc.size else np.zeros(0)
    design_pm = np.degrees(phase0 + math.pi)
    pm = design_pm - np.degrees(wc * tau)

    poles, stable0 = _zero_delay(design, core, wc)
    open_poles = core.poles * w0
    rhp = int(np.sum(open_poles.real > 0))
    integrators = int(np.sum(core.poles == 0))
    hf = core.high_frequency_gain

    if not stable0 and not allow_unstable:
        worst = poles[np.argmax(poles.real)] if poles.size else 0
        raise UnstableLoopError(
            f"closed loop unstable at zero delay (pole at {complex(worst):.6g}); margins are meaningless",
            field="design",
            poles=poles.tolist(),
        )

    delay_margin = critical = None
    gm = lower = gm_freq = None
    pc: tuple[float, ...] = ()
    if stable0:
        if core.biproper and hf >= 1.0 - 1e-12:
            delay_margin, critical = 0.0, math.inf
        elif wc.size:
            lag = np.mod(phase0 + math.pi, 2 * math.pi)
            ratios = lag / wc
            i = int(np.argmin(ratios))
            delay_margin, critical = float(ratios[i] / w0), float(wc[i] * w0)
        else:
            delay_margin = math.inf
        if gain_margin:
            pc_scaled, gm, lower, gm_freq_s = _gain_margins(core, tau, wc)
            pc = tuple(float(w * w0) for w in pc_scaled)
            gm_freq = None if gm_freq_s is None else gm_freq_s * w0
    stable_at = core.rhp_count(tau, wc) == 0
    return LoopAnalysis(
        design=design,
        delay_s=dt,
        gain_crossovers_rad_s=tuple(float(w * w0) for w in wc),
        design_phase_margins_deg=tuple(float(x) for x in design_pm),
        phase_margins_deg=tuple(float(x) for x in pm),
        delay_margin_s=delay_margin,
        critical_frequency_rad_s=critical,
        phase_crossovers_rad_s=pc,
        gain_margin=gm,
        lower_gain_margin=lower,
        gain_margin_frequency_rad_s=gm_freq,
        stable_at_zero_delay=stable0,
        closed_loop_poles_zero_delay=tuple(complex(p) for p in poles),
        open_loop_rhp_poles=rhp,
        open_loop_integrators=integrators,
        high_frequency_gain=hf,
        stable=stable_at,
        _core=core,
    )


def _zero_delay(design: LoopDesign, core: ScaledLoop, wc: np.ndarray) -> tuple[np.ndarray, bool]:
    """Closed-loop poles at zero delay and stability, cross-checked with the Nyquist count (cached)."""
    cached = design.__dict__.get("_zero_delay")
    if cached is not None:
        return cached
    poles = closed_loop_poles(design)
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    # each pole against its own magnitude: a spread of pole sizes must not hide a marginal pole
    stable0 = bool(np.all(poles.real < -1e-10 * np.abs(poles))) if poles.size else True
    if not core.biproper:  # an independent cross-check of the poles by the argument principle
        nyquist0 = core.nyquist_count(0.0, wc)
        if stable0 != (nyquist0 == 0):
            margin = float(np.max(poles.real)) if poles.size else 0.0
            if abs(margin) > 1e-6 * scale:
                raise ArithmeticError(
                    f"closed-loop poles (max Re = {margin:.3g}) and the Nyquist count ({nyquist0}) disagree at zero delay"
                )
            stable0 = False
    design.__dict__["_zero_delay"] = (poles, stable0)
    return poles, stable0


def _gain_margins(core: ScaledLoop, tau: float, wc: np.ndarray) -> tuple[list[float], float, float, float | None]:
    """Phase crossovers of the delayed loop and the upward/downward gain margins (scaled units)."""
    # A negligible delay has no finite phase crossover of its own (NEGLIGIBLE_TAU); its tail near
    # pi/tau only matters through |L(j inf)| for a biproper loop, added below.
    search_tau = tau if tau >= NEGLIGIBLE_TAU else 0.0
    eps = 1e-9 / max(1.0, search_tau)
    breakpoints = np.concatenate([core.phase_critical_points(search_tau), core.magnitude_critical_points(), wc])
    top = max([eps * 10.0, *breakpoints.tolist()]) * 2.0
    crossings = [w for w, _ in core.phase_crossings(search_tau, eps, top, breakpoints)]
    tail = core.tail_crossing(search_tau, top)
    if tail is not None:
        crossings.append(tail)
    mags = np.abs(core.L0(np.asarray(crossings))) if crossings else np.zeros(0)
    below = [(1.0 / m, w) for m, w in zip(mags, crossings) if m < 1.0 and m > 0]
    above = [1.0 / m for m in mags if m > 1.0]
    if core.biproper and tau > 0 and 0 < core.high_frequency_gain < 1.0:
        below.append((1.0 / core.high_frequency_gain, math.inf))  # infimum along the neutral tail
    gm, freq = min(below, default=(math.inf, None))
    lower = max(above, default=0.0)
    return sorted(crossings), float(gm), float(lower), freq
