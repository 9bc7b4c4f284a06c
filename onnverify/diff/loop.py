"""The phase margin of the exact ORTSF loop analysis as a differentiable function of a lead compensator.

The loop is ``L(s) = C(s) R(s) e^{-s dt}`` with the lead-lag ``C(s) = K (1 + T_z s)/(1 + T_p s)``
(:class:`onnverify.ortsf.compensators.LeadLag`; ``theta = (K, T_z, T_p)``) and the fixed rest
``R = C_ctrl G``. At a crossover ``w_c`` the phase margin in degrees is (eq:phase_margin, the delay
kept exact, the continuous phase of :func:`onnverify.ortsf.analyze_loop`)

.. math::

    PM(\\theta) = 180 + (180/\\pi) [\\arg L_0(j w_c; \\theta) - w_c dt].

Two readings of "at the crossover":

- ``track_crossover=False`` (the *fixed* crossover): ``w_c`` is a given frequency, so
  ``dPM/dtheta = (180/pi) d arg C(j w_c)/dtheta`` with ``arg C = atan(w T_z) - atan(w T_p)``. The
  gain does not move the phase there; :attr:`PhaseMarginSensitivity.log_magnitude` and its
  gradient say how far ``|L0(j w_c)|`` is from 1, so a tuner can keep ``w_c`` the crossover.
- ``track_crossover=True``: ``w_c(theta)`` is the gain crossover of the loop, ``log|L0(j w_c)| = 0``
  (a certified root of :func:`onnverify.ortsf.analyze_loop`), and by the implicit function theorem
  ``dw_c/dtheta = -g_theta / g_w`` with ``g = log|L0(jw)|``, so
  ``dPM/dtheta = (180/pi) [phi_theta + (phi_w - dt) dw_c/dtheta]``, ``phi = arg L0``.
  The value equals ``analyze_loop(design).phase_margins_deg`` at that crossover. A tangential
  crossing (``g_w = 0``) or two crossovers tied for the smallest margin has no derivative:
  :class:`~onnverify.errors.NotDifferentiableError`.

Every ``w``-derivative comes from the roots of the loop: ``d/dw log L0(jw) = sum_z j/(jw - z)
- sum_p j/(jw - p)``; the ``theta``-derivatives are closed forms of the lead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from onnverify.errors import ControlDesignError, InvalidValueError, NotDifferentiableError
from onnverify.ortsf.analysis import analyze_loop, scaled_loop
from onnverify.ortsf.compensators import LeadLag
from onnverify.ortsf.design import LoopDesign, check_delay

__all__ = ["LEAD_PARAMETERS", "PhaseMarginSensitivity", "lead_phase_margin"]

LEAD_PARAMETERS: tuple[str, ...] = ("gain", "zero_time_constant_s", "pole_time_constant_s")

# A crossing whose slope |w d log|L0|/dw| is below this is called tangential (no derivative).
_TANGENTIAL = 1e-9
# Two crossovers whose margins differ by less than this [deg] tie for the minimum.
_TIE_DEG = 1e-9


@dataclass(frozen=True)
class PhaseMarginSensitivity:
    """The phase margin at one crossover and its gradient with respect to the lead's parameters.

    Attributes:
        phase_margin_deg: ``PM`` in [deg] at ``crossover_rad_s`` and the design's delay.
        gradient_deg: ``dPM/dtheta``, shape ``(3,)``, in [deg] per unit of ``(K, T_z [s], T_p [s])``
            (the order of :data:`LEAD_PARAMETERS`).
        crossover_rad_s: ``w_c`` in [rad/s].
        crossover_gradient_rad_s: ``dw_c/dtheta`` (zeros for a fixed crossover).
        log_magnitude: ``log |L0(j w_c)|`` (0 up to rounding when tracked).
        log_magnitude_gradient: ``d log|L0(j w_c)| / dtheta`` at fixed ``w_c``.
        track_crossover: whether ``w_c`` follows the gain crossover.
        design: the :class:`~onnverify.ortsf.design.LoopDesign` evaluated (the lead as compensator).
        parameters: the names of ``theta``, :data:`LEAD_PARAMETERS`.
    """

    phase_margin_deg: float
    gradient_deg: np.ndarray
    crossover_rad_s: float
    crossover_gradient_rad_s: np.ndarray
    log_magnitude: float
    log_magnitude_gradient: np.ndarray
    track_crossover: bool
    design: LoopDesign = field(repr=False, compare=False)
    parameters: tuple[str, ...] = LEAD_PARAMETERS


def _as_lead(lead: LeadLag | Sequence[float]) -> LeadLag:
    if isinstance(lead, LeadLag):
        return lead
    try:
        values = [float(v) for v in lead]  # type: ignore[union-attr]
    except (TypeError, ValueError) as err:
        raise InvalidValueError(f"lead={lead!r}: expected a LeadLag or (gain, zero_time_constant_s, pole_time_constant_s)",
                                field="lead") from err
    if len(values) != 3:
        raise InvalidValueError(f"lead: expected 3 parameters (gain, zero_time_constant_s, pole_time_constant_s), got {len(values)}",
                                field="lead")
    return LeadLag(*values)


def _lead_partials(lead: LeadLag, w: float) -> tuple[np.ndarray, np.ndarray]:
    """``(d arg C/dtheta, d log|C|/dtheta)`` at ``j w`` for ``theta = (K, T_z, T_p)`` (closed forms)."""
    tz, tp = lead.zero_time_constant_s, lead.pole_time_constant_s
    az, ap = 1.0 + (w * tz) ** 2, 1.0 + (w * tp) ** 2
    d_arg = np.array([0.0, w / az, -w / ap])
    d_log = np.array([1.0 / lead.gain, w * w * tz / az, -w * w * tp / ap])
    return d_arg, d_log


def _dlog_dw(design: LoopDesign, w: float) -> complex:
    """``d/dw log L0(jw) = sum_z j/(jw - z) - sum_p j/(jw - p)`` over the roots of every part."""
    core = scaled_loop(design)
    s = 1j * w
    zeros, poles = core.zeros * core.w0, core.poles * core.w0
    return complex(np.sum(1j / (s - zeros)) - np.sum(1j / (s - poles)))


def lead_phase_margin(
    plant: Any,
    lead: LeadLag | Sequence[float],
    *,
    delay_s: float,
    controller: Any = 1.0,
    crossover_rad_s: float | None = None,
    track_crossover: bool = False,
) -> PhaseMarginSensitivity:
    """The phase margin ``PM(theta)`` [deg] of ``L = C R e^{-s dt}`` at a crossover, and ``dPM/dtheta``.

    Args:
        plant: the plant ``G`` (anything :class:`~onnverify.ortsf.design.LoopDesign` accepts).
        lead: the compensator ``C``, a :class:`~onnverify.ortsf.compensators.LeadLag` or
            ``(gain, zero_time_constant_s, pole_time_constant_s)``.
        delay_s: the loop delay ``dt`` in [s], kept exact.
        controller: the controller ``C_ctrl`` (default 1).
        crossover_rad_s: ``w_c`` in [rad/s]. Required for a fixed crossover; when tracking, picks
            the gain crossover nearest to it (default: the one with the smallest margin, as
            ``analyze_loop(...).phase_margin_deg``).
        track_crossover: follow the gain crossover ``|L0(j w_c)| = 1`` (see the module docstring).

    Returns:
        A :class:`PhaseMarginSensitivity`.

    Raises:
        InvalidValueError: a bad ``crossover_rad_s`` or ``lead``.
        ControlDesignError: a tracked crossover that does not exist (``|L0|`` never crosses 1).
        NotDifferentiableError: a tangential crossing, or crossovers tied for the smallest margin.
    """
    lead = _as_lead(lead)
    dt = check_delay(delay_s)
    design = LoopDesign(plant, controller=controller, compensator=lead.transfer_function, delay_s=dt)
    if crossover_rad_s is not None:
        if isinstance(crossover_rad_s, bool) or not isinstance(crossover_rad_s, (int, float, np.floating, np.integer)):
            raise InvalidValueError(f"crossover_rad_s={crossover_rad_s!r}: expected a number > 0", field="crossover_rad_s")
        if not (math.isfinite(float(crossover_rad_s)) and crossover_rad_s > 0):
            raise InvalidValueError(f"crossover_rad_s={crossover_rad_s!r}: expected a finite number > 0", field="crossover_rad_s")
    if not track_crossover:
        if crossover_rad_s is None:
            raise InvalidValueError("crossover_rad_s=None: a fixed crossover needs the frequency (or track_crossover=True)",
                                    field="crossover_rad_s")
        w = float(crossover_rad_s)
        core = scaled_loop(design)
        phase = float(core.phase0(w / core.w0))
        pm = 180.0 + math.degrees(phase - w * dt)
        d_arg, d_log = _lead_partials(lead, w)
        log_mag = float(np.log(np.abs(core.L0(w / core.w0))))
        return PhaseMarginSensitivity(pm, np.degrees(d_arg), w, np.zeros(3), log_mag, d_log, False, design)

    analysis = analyze_loop(design, allow_unstable=True, gain_margin=False)
    crossovers = np.asarray(analysis.gain_crossovers_rad_s, dtype=float)
    margins = np.asarray(analysis.phase_margins_deg, dtype=float)
    if crossovers.size == 0:
        raise ControlDesignError("track_crossover=True: |L0(jw)| never crosses 1, there is no gain crossover to follow",
                                 field="crossover_rad_s")
    if crossover_rad_s is None:
        i = int(np.argmin(margins))
        tied = np.flatnonzero(np.abs(margins - margins[i]) <= _TIE_DEG)
        if tied.size > 1:
            raise NotDifferentiableError(
                f"the smallest phase margin {margins[i]:.9g} deg is attained at {tied.size} crossovers "
                f"{crossovers[tied].tolist()} rad/s: the minimum has no derivative there; pass crossover_rad_s",
                field="crossover_rad_s", reason="tied crossovers", where=crossovers[tied].tolist(), margin=0.0)
    else:
        i = int(np.argmin(np.abs(np.log(crossovers / float(crossover_rad_s)))))
    w = float(crossovers[i])
    dlog = _dlog_dw(design, w)
    g_w, phi_w = dlog.real, dlog.imag
    if abs(g_w) * w <= _TANGENTIAL:
        raise NotDifferentiableError(
            f"the gain crossover at {w:.9g} rad/s is tangential (w d log|L0|/dw = {g_w * w:.3g}): w_c(theta) has no derivative",
            field="crossover_rad_s", reason="tangential crossing", where=w, margin=abs(g_w) * w)
    d_arg, d_log = _lead_partials(lead, w)
    dw = -d_log / g_w
    grad = np.degrees(d_arg + (phi_w - dt) * dw)
    core = scaled_loop(design)
    log_mag = float(np.log(np.abs(core.L0(w / core.w0))))
    return PhaseMarginSensitivity(float(margins[i]), grad, w, dw, log_mag, d_log, True, design)
