"""Exact analysis of a delayed SISO loop: crossovers, margins, delay margin, the stability chart.

For ``L(s) = L0(s) e^{-s dt}`` with ``L0 = N/D`` rational (def:loop_gain_delay) the delay is
kept exact as ``e^{-j w dt}``; no Pade substitute is used here (it is used only in
:mod:`onnverify.ortsf.confirm`, as an independent check). Every frequency that decides a verdict
is a certified real root of an exact rational polynomial built from the design's coefficients
(:mod:`onnverify.ortsf._internal.exact`, python-flint), never a grid point:

- Gain crossovers ``w_i``: every positive root of ``F(w) = |D(jw)|^2 - |N(jw)|^2``, with the
  exact sign of ``F`` on both sides (the crossing direction).
- Phase margin at each, in degrees: ``PM_i = 180 + arg L0(j w_i) - w_i dt`` (eq:phase_margin with
  ``360 f_c dt = w_c dt`` in degrees) with the *continuous* phase of ``L0`` (the sum of the
  arguments of its factors; a negative gain counts as -180 degrees), not wrapped.
- Delay margin (prop:delay_margin's quantity, computed exactly rather than bounded):
  ``min_i phi_i / w_i`` with ``phi_i = (arg L0(j w_i) + pi) mod 2 pi`` over all gain
  crossovers, the smallest delay at which a closed-loop root reaches the imaginary axis; 0 for a
  biproper loop with ``|L(j inf)| >= 1``; infinite when ``|L| < 1`` at every frequency.
- Stability at any delay, and the root count: the stability chart
  (:mod:`onnverify.ortsf.chart`): the exact count at zero delay (roots of ``D + N``) plus the
  directions of the switches ``tau_{i,k} = (phi_i + 2 pi k)/w_i`` below the delay (Cooke and van
  den Driessche), in closed form, so the cost does not grow with the delay.
- Phase crossovers of the delay-free loop: the positive roots of ``Im(N(jw) conj D(jw))`` with
  ``Re(N conj D) < 0``, plus ``w = 0`` (``L0(0) < 0``) and the limit ``w -> inf`` (biproper,
  ``L0(j inf) < 0``). Of the delayed loop: on pieces where ``arg L(jw)`` and ``|L0|`` are both
  monotone (split at certified roots of polynomials), up to a proven ``w_max``
  (:mod:`onnverify.ortsf._internal.crossings`).
- Gain margins from every phase crossover ``w_pc`` (``w = 0`` and ``w -> inf`` included):
  upward ``min 1/|L(j w_pc)|`` over ``|L| < 1``, downward ``max 1/|L(j w_pc)|`` over ``|L| > 1``.

python-control's ``stability_margins`` is not used as the source of truth: it reports the
crossover of smallest ``|PM|`` (not of smallest ``PM_i / w_i``), wraps PM and has no exact delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from onnverify.errors import ControlDesignError, DelayError, UnstableLoopError
from onnverify.ortsf._internal.crossings import PhaseCrossings, delay_free_crossings, delayed_crossings
from onnverify.ortsf._internal.loop import ScaledLoop
from onnverify.ortsf._internal.poly import trim
from onnverify.ortsf._internal.switches import SwitchLaw, switch_law
from onnverify.ortsf.design import LoopDesign, check_delay

if TYPE_CHECKING:
    from onnverify.ortsf.chart import StabilityChart

__all__ = ["LoopAnalysis", "analyze_loop", "closed_loop_poles", "hinf_norm", "scaled_loop", "switch_law_of"]


def _part_roots(design: LoopDesign) -> tuple[np.ndarray, np.ndarray]:
    zeros, poles = [], []
    for p in design.parts:
        num = trim(np.asarray(p.num[0][0], dtype=float))
        den = trim(np.asarray(p.den[0][0], dtype=float))
        zeros.append(np.roots(num) if num.size > 1 else np.zeros(0, dtype=complex))
        poles.append(np.roots(den) if den.size > 1 else np.zeros(0, dtype=complex))
    return np.concatenate(zeros).astype(complex), np.concatenate(poles).astype(complex)


def _cached(design: LoopDesign, key: str, compute: Any) -> Any:
    """``compute()`` computed once per design (a frozen dataclass: cached outside __setattr__)."""
    value = design.__dict__.get(key)
    if value is None:
        value = compute()
        design.__dict__[key] = value
    return value


def scaled_loop(design: LoopDesign) -> ScaledLoop:
    """The frequency-scaled numerical core of ``design`` (cached on the design object)."""
    return _cached(design, "_scaled_loop", lambda: ScaledLoop.from_design(
        design.open_loop_num, design.open_loop_den, _part_roots(design)))


def switch_law_of(design: LoopDesign) -> SwitchLaw:
    """The closed-form switch law of ``design`` (:mod:`onnverify.ortsf._internal.switches`), cached."""
    return _cached(design, "_switch_law", lambda: switch_law(scaled_loop(design)))


def _delay_free(design: LoopDesign) -> PhaseCrossings:
    return _cached(design, "_delay_free_crossings", lambda: delay_free_crossings(scaled_loop(design)))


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
            delay does not change ``|L|``); certified roots of ``|D|^2 - |N|^2``; empty when
            ``|L0|`` never crosses 1.
        design_phase_margins_deg: ``phi_design`` of eq:phase_margin at each crossover, at zero
            delay: ``PM_i(0) = 180 + arg L0(j w_i)`` with the continuous (unwrapped) phase.
        phase_margins_deg: the effective margins of eq:phase_margin at ``delay_s``:
            ``PM_i(dt) = PM_i(0) - w_i dt (180/pi)`` (``360 f_c dt`` with ``f_c = w_i/2pi``),
            not wrapped into (-180, 180].
        delay_margin_s: the exact delay margin in [s] (not the bound eq:delay_margin):
            ``min_i phi_i / w_i``, ``phi_i = (arg L0(j w_i) + pi) mod 2pi``: the first switch of
            the stability chart, so the loop is stable for every delay in ``[0, delay_margin_s)``.
            ``0`` for a biproper loop with ``|L(j inf)| >= 1``, ``inf`` with no gain crossover,
            ``None`` when unstable at zero delay. (The loop may be stable again past it: see
            :meth:`stable_delay_intervals`.)
        critical_frequency_rad_s: the crossover ``w_i`` in [rad/s] attaining the delay
            margin (where the root reaches the axis); ``inf`` in the biproper case above,
            ``None`` when there is no crossover or the loop is unstable at zero delay.
        phase_crossovers_rad_s: the phase crossovers (``L(j w)`` real negative) of the loop
            *at* ``delay_s``, ascending, ``0.0`` first when ``L0(0) < 0``. At zero delay the same
            as ``phase_crossovers_zero_delay_rad_s``. With a delay there are infinitely many;
            listed are all of them on ``[0, phase_crossover_limit_rad_s]`` (beyond it none can
            change a gain margin), or, when there are more than 256 (a large delay), only those
            that decide a margin (``phase_crossovers_complete`` False). Empty when
            ``analyze_loop(..., gain_margin=False)`` or unstable at zero delay.
        phase_crossovers_zero_delay_rad_s: every phase crossover of the delay-free loop ``L0``,
            ascending: the positive roots of ``Im(N(jw) conj D(jw))`` with ``Re(N conj D) < 0``,
            with ``0.0`` when ``L0(0) < 0`` and ``math.inf`` when the loop is biproper with
            ``L0(j inf) < 0``. Empty when ``gain_margin=False``.
        phase_crossover_limit_rad_s: ``w_max`` in [rad/s]: every phase crossover of the
            delayed loop beyond it has ``|L|`` below the largest ``|L| < 1`` already met (the tail
            ``|L0|`` decreases), or is covered by the neutral-tail candidate ``1/|L(j inf)|``;
            ``inf`` at zero delay (the list is finite and complete); ``None`` if not computed.
        phase_crossovers_complete: every phase crossover on ``[0, phase_crossover_limit_rad_s]``
            is in ``phase_crossovers_rad_s`` (False when a large delay makes them too many to
            list, or when ``L0(jw)`` is real on the whole axis, e.g. a negative constant after a
            pole-zero cancellation, so the crossovers fill intervals and the points listed are
            those deciding the margins; the margins are exact either way).
        gain_margin: the upward gain margin of the loop at ``delay_s``, as a factor (not dB; see
            ``gain_margin_db``): ``min 1/|L(j w_pc)|`` over every phase crossover with
            ``|L| < 1`` (``w = 0``, ``w -> inf``, and ``1/|L(j inf)|`` along a neutral tail
            included): scaling the gain up by this factor puts a closed-loop root on the
            imaginary axis. ``inf`` if there is none, ``None`` if not computed
            (``gain_margin=False``) or unstable at zero delay.
        lower_gain_margin: the downward gain margin, a factor < 1: ``max 1/|L(j w_pc)|`` over
            the phase crossovers with ``|L| > 1``; scaling the gain down to this factor puts a
            closed-loop root on the imaginary axis (a conditionally stable loop, or one with an
            open-loop RHP pole). ``0`` if there is none, ``None`` as above.
        gain_margin_frequency_rad_s: the phase crossover in [rad/s] attaining
            ``gain_margin`` (``inf`` along a neutral tail or at the limit ``w -> inf``);
            ``None`` when ``gain_margin`` is ``inf`` or ``None``.
        stable_at_zero_delay: no root of ``D + N`` with ``Re s >= 0`` (certified root isolation
            of the exact polynomial).
        closed_loop_poles_zero_delay: the roots of ``D(s) + N(s)`` in [rad/s], uncancelled
            (:func:`closed_loop_poles`).
        open_loop_rhp_poles: number of poles of the parts (uncancelled) with ``Re s > 0``.
        open_loop_integrators: number of poles of the parts at ``s = 0`` (integrators).
        high_frequency_gain: ``|L(j inf)| = lim |L0(j w)|``: 0 for a strictly proper loop,
            ``|n_0/d_0|`` (leading coefficients) for a biproper one.
        stable: closed-loop stability at ``delay_s`` from the stability chart (no root with
            ``Re s >= 0``; a root on the axis counts as unstable).
        _core: internal: the frequency-scaled numerical core
            (``onnverify.ortsf._internal.loop.ScaledLoop``); not part of the API, excluded from
            ``repr`` and ``==``.
    """

    design: LoopDesign
    delay_s: float
    gain_crossovers_rad_s: tuple[float, ...]
    design_phase_margins_deg: tuple[float, ...]  # at zero delay
    phase_margins_deg: tuple[float, ...]  # at delay_s
    delay_margin_s: float | None
    critical_frequency_rad_s: float | None  # the crossover that attains the delay margin
    phase_crossovers_rad_s: tuple[float, ...]  # of the loop at delay_s
    gain_margin: float | None  # upward, of the delayed loop (inf if none)
    lower_gain_margin: float | None  # downward (0 if none)
    gain_margin_frequency_rad_s: float | None
    stable_at_zero_delay: bool
    closed_loop_poles_zero_delay: tuple[complex, ...]
    open_loop_rhp_poles: int
    open_loop_integrators: int
    high_frequency_gain: float  # |L(j inf)|
    stable: bool  # at delay_s, from the stability chart
    phase_crossovers_zero_delay_rad_s: tuple[float, ...] = ()
    phase_crossover_limit_rad_s: float | None = None
    phase_crossovers_complete: bool = True
    _core: ScaledLoop = field(repr=False, compare=False, default=None)  # type: ignore[assignment]

    def __repr__(self) -> str:
        """One line: stability at ``delay_s``, the smallest phase margin, the delay and gain margins."""
        from onnverify.ortsf._internal.display import loop_repr

        return loop_repr(self)

    def _repr_html_(self) -> str:
        """The margins table beside a Bode thumbnail of ``L(jw)`` (inline SVG; matplotlib loaded here)."""
        from onnverify.ortsf._internal.display import loop_html

        return loop_html(self)

    def _repr_markdown_(self) -> str:
        from onnverify.ortsf._internal.display import loop_markdown

        return loop_markdown(self)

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
        """``(w_i, dt)`` pairs at which a closed-loop root sits at ``j w_i``: ``(phi_i + 2 pi k)/w_i``."""
        law = switch_law_of(self.design)
        out = [(c.w, float(c.delay(k))) for c in law.crossovers for k in range(max_per_crossover)]
        return tuple(sorted(out, key=lambda p: p[1]))

    def stability_chart(self, max_delay_s: float | None = None) -> StabilityChart:
        """The exact stability chart of the design over the delay (:func:`onnverify.ortsf.chart.stability_chart`)."""
        from onnverify.ortsf.chart import stability_chart

        return stability_chart(self.design, max_delay_s=max_delay_s)

    def stable_delay_intervals(self, max_delay_s: float | None = None) -> tuple[tuple[float, float], ...]:
        """Every open interval of delays [s] on which the closed loop is stable, ascending
        (``StabilityChart.stable_intervals`` of :meth:`stability_chart`). With ``max_delay_s=None``
        the list is complete for all delays: past its last interval the loop is unstable at every
        delay; it ends at ``inf`` only for a loop with no count-changing crossover (then
        ``((0.0, inf),)`` when stable at small delays)."""
        return self.stability_chart(max_delay_s).stable_intervals()

    def rhp_root_count(self, delay_s: float) -> float:
        """Closed-loop roots with ``Re s >= 0`` at ``delay_s`` [s], from the stability chart in closed
        form (``inf`` for a neutral loop with ``|L(j inf)| >= 1``; at a switch delay the roots on
        the axis count). Cost independent of the delay; a negative count raises ArithmeticError."""
        return switch_law_of(self.design).count(check_delay(delay_s))

    def is_stable(self, delay_s: float) -> bool:
        """Closed-loop stability at ``delay_s`` [s] (``rhp_root_count(delay_s) == 0``)."""
        return self.rhp_root_count(delay_s) == 0


def analyze_loop(
    design: LoopDesign,
    *,
    delay_s: float | None = None,
    allow_unstable: bool = False,
    gain_margin: bool = True,
) -> LoopAnalysis:
    """Analyse ``design`` exactly (see the module docstring); ``delay_s`` [s] defaults to ``design.delay_s``.

    Raises :class:`UnstableLoopError` when the closed loop is unstable at zero delay, unless
    ``allow_unstable`` (then every margin is ``None``; ``stable`` at ``delay_s`` is still
    decided, since a delay can stabilize a loop). ``gain_margin=False`` skips the phase
    crossovers (``gain_margin`` is then ``None``), for sweeps. Any finite delay is answered in
    closed form; :class:`DelayError` (field ``delay_s``) when ``delay_s`` times the frequency
    scale of the loop overflows a float, :class:`ControlDesignError` (field ``open_loop``) for
    coefficients that overflow.
    """
    if not isinstance(design, LoopDesign):
        raise ControlDesignError(f"design: expected a LoopDesign, got {type(design).__name__}", field="design")
    dt = design.delay_s if delay_s is None else check_delay(delay_s)
    core = scaled_loop(design)
    w0 = core.w0
    tau = dt * w0
    if not math.isfinite(tau):
        raise DelayError(f"delay_s={dt!r}: delay_s times the loop's frequency scale {w0:.3g} rad/s overflows a float", field="delay_s")
    law = switch_law_of(design)
    wc = core.gain_crossover_frequencies
    with np.errstate(over="ignore"):
        lag = float(np.max(wc)) * tau if wc.size else 0.0
    if not math.isfinite(lag):
        raise DelayError(
            f"delay_s={dt!r}: the phase lag w_c delay_s at the gain crossover {float(np.max(wc)) * w0:.6g} rad/s "
            "overflows a float (its stability is still decided by stability_chart(design).is_stable)",
            field="delay_s",
        )
    phase0 = core.phase0(wc) if wc.size else np.zeros(0)
    design_pm = np.degrees(phase0 + math.pi)
    pm = design_pm - np.degrees(wc * tau)

    poles = _zero_delay(design)
    stable0 = law.count(0.0) == 0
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
    gm = lower = gm_freq = limit = None
    complete = True
    pc: tuple[float, ...] = ()
    pc0: tuple[float, ...] = ()
    if gain_margin:
        pc0 = tuple(float(w * w0) for w in _delay_free(design).frequencies)
        complete = _delay_free(design).complete
    if stable0:
        if law.neutral_unbounded:
            delay_margin, critical = 0.0, math.inf
        elif law.crossovers:
            ratios = [c.phi / c.w for c in law.crossovers]
            i = int(np.argmin(ratios))
            delay_margin, critical = float(ratios[i]), float(law.crossovers[i].w)
        else:
            delay_margin = math.inf
        if gain_margin:
            cr = _delay_free(design) if dt == 0.0 else delayed_crossings(core, dt, tau)
            pc = tuple(float(w * w0) for w in cr.frequencies)
            gm, lower, complete = cr.gain_margin, cr.lower_gain_margin, cr.complete
            gm_freq = None if cr.gain_margin_frequency is None else float(cr.gain_margin_frequency * w0)
            limit = float(cr.limit * w0)
    stable_at = law.count(dt) == 0
    return LoopAnalysis(
        design=design,
        delay_s=dt,
        gain_crossovers_rad_s=tuple(float(c.w) for c in law.crossovers),
        design_phase_margins_deg=tuple(float(x) for x in design_pm),
        phase_margins_deg=tuple(float(x) for x in pm),
        delay_margin_s=delay_margin,
        critical_frequency_rad_s=critical,
        phase_crossovers_rad_s=pc,
        gain_margin=gm,
        lower_gain_margin=lower,
        gain_margin_frequency_rad_s=gm_freq,
        stable_at_zero_delay=bool(stable0),
        closed_loop_poles_zero_delay=tuple(complex(p) for p in poles),
        open_loop_rhp_poles=rhp,
        open_loop_integrators=integrators,
        high_frequency_gain=hf,
        stable=bool(stable_at),
        phase_crossovers_zero_delay_rad_s=pc0,
        phase_crossover_limit_rad_s=limit,
        phase_crossovers_complete=complete,
        _core=core,
    )


def _zero_delay(design: LoopDesign) -> np.ndarray:
    """Closed-loop poles at zero delay (float roots, for reporting; the count is exact elsewhere), cached."""
    return _cached(design, "_zero_delay_poles", lambda: closed_loop_poles(design))
