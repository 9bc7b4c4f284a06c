"""Hypothesis strategies for ORTSF loops: stable plants, controllers, designs, lead compensators.

Everything built here is valid input for :func:`onnverify.ortsf.analyze_loop`::

    from hypothesis import given
    from onnverify import strategies as ost
    from onnverify.ortsf import analyze_loop

    @given(ost.loop_designs(max_order=5))
    def test_delay_margin_is_positive(design):
        assert analyze_loop(design).delay_margin_s > 0
"""

from __future__ import annotations

import control
import numpy as np
from hypothesis import strategies as st

__all__ = ["controllers", "lead_compensators", "loop_designs", "stable_plants"]

_rates = st.floats(min_value=0.2, max_value=10.0, allow_nan=False, allow_infinity=False)


@st.composite
def _factor(draw: st.DrawFn) -> np.ndarray:
    if draw(st.booleans()):
        return np.array([1.0, draw(_rates)])
    wn = draw(_rates)
    zeta = draw(st.floats(min_value=0.2, max_value=1.5))
    return np.array([1.0, 2 * zeta * wn, wn * wn])


@st.composite
def stable_plants(draw: st.DrawFn, *, max_order: int = 4, integrator: bool | None = None) -> control.TransferFunction:
    """Strictly proper SISO plants ``k / prod(factors)`` with poles in the open left half plane,
    optionally times one integrator ``1/s`` (``integrator=None`` draws it), order <= ``max_order``."""
    with_integrator = draw(st.booleans()) if integrator is None else integrator
    budget = max_order - (1 if with_integrator else 0)
    den = np.array([1.0, 0.0]) if with_integrator else np.ones(1)
    order = 0 if not with_integrator else 1
    for _ in range(draw(st.integers(min_value=1 if not with_integrator else 0, max_value=max(1, budget)))):
        f = draw(_factor())
        if order + f.size - 1 > max_order:
            continue
        den = np.polymul(den, f)
        order += f.size - 1
    if den.size == 1:
        den = np.array([1.0, draw(_rates)])
    k = float(den[-1]) if den[-1] != 0 else 1.0
    k *= draw(st.floats(min_value=0.3, max_value=3.0))
    return control.TransferFunction([k], den.tolist())


@st.composite
def controllers(draw: st.DrawFn) -> control.TransferFunction:
    """Static gains, PI ``k (1 + 1/(Ti s))`` and filtered PD ``k (1 + Td s)/(1 + Td s / 10)``."""
    k = draw(st.floats(min_value=0.2, max_value=3.0))
    kind = draw(st.sampled_from(["gain", "pi", "pd"]))
    if kind == "gain":
        return control.TransferFunction([k], [1.0])
    t = draw(st.floats(min_value=0.2, max_value=5.0))
    if kind == "pi":
        return control.TransferFunction([k * t, k], [t, 0.0])
    return control.TransferFunction([k * t, k], [t / 10.0, 1.0])


@st.composite
def lead_compensators(draw: st.DrawFn):
    """Classical leads (:func:`onnverify.ortsf.design_lead`) adding 5..75 degrees at 0.1..100 rad/s."""
    from onnverify.ortsf.compensators import design_lead

    phase = draw(st.floats(min_value=5.0, max_value=75.0))
    w = draw(st.floats(min_value=0.1, max_value=100.0))
    return design_lead(phase, w)


@st.composite
def loop_designs(
    draw: st.DrawFn,
    *,
    max_order: int = 6,
    max_delay_s: float = 0.0,
    stable: bool = True,
    with_compensator: bool | None = False,
):
    """Loop designs of order <= ``max_order`` (closed loop stable at zero delay if ``stable``),
    with a delay drawn in [0, ``max_delay_s``].

    A plant from :func:`stable_plants` (order <= ``max_order - 2``), a controller from
    :func:`controllers` and optionally a lead from :func:`lead_compensators`, as a
    :class:`onnverify.ortsf.LoopDesign`. If the product exceeds ``max_order``, the design falls
    back to the plant with a static gain (the controller's DC gain, or 1 for a PI) and *no*
    compensator.

    Args:
        max_order: upper bound on ``design.order``, the degree of the uncancelled open-loop
            denominator; default 6.
        max_delay_s: upper bound in [s] of the loop delay ``Delta t``, drawn by hypothesis
            in ``[0, max_delay_s]``; 0 (default) gives delay-free designs.
        stable: if True (default), every closed-loop pole ``s_k`` at zero delay has
            ``Re s_k < -1e-3 max(1, max_k |s_k|)``: otherwise the controller gain is scaled by
            0.3, 0.1, 0.03 or 0.01 (first that works), and examples where none works are
            rejected (``hypothesis.assume``). If False, no stability filter (the loop may be
            unstable, so ``analyze_loop`` needs ``allow_unstable=True``).
        with_compensator: True adds a classical lead (:func:`lead_compensators`) as the
            compensator (dropped by the order fallback above); False (default) adds none;
            None lets hypothesis draw either.
    """
    from onnverify.ortsf.analysis import closed_loop_poles
    from onnverify.ortsf.design import LoopDesign

    plant = draw(stable_plants(max_order=max(1, max_order - 2)))
    controller = draw(controllers())
    use_comp = draw(st.booleans()) if with_compensator is None else with_compensator
    compensator = draw(lead_compensators()).transfer_function if use_comp else None
    delay = draw(st.floats(min_value=0.0, max_value=max_delay_s)) if max_delay_s > 0 else 0.0
    design = LoopDesign(plant, controller, compensator, delay_s=delay)
    if design.order > max_order:
        design = LoopDesign(plant, control.TransferFunction([float(controller.dcgain()) if np.isfinite(controller.dcgain()) else 1.0], [1.0]), None, delay_s=delay)
    if stable:
        poles = closed_loop_poles(design)
        scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
        if poles.size and float(np.max(poles.real)) >= -1e-3 * scale:
            # scale the gain down until the zero-delay closed loop is stable (always possible here:
            # the open loop is stable or has one integrator)
            for factor in (0.3, 0.1, 0.03, 0.01):
                trial = LoopDesign(plant, control.TransferFunction([factor], [1.0]) * controller, compensator, delay_s=delay)
                p = closed_loop_poles(trial)
                if float(np.max(p.real)) < -1e-3 * max(1.0, float(np.max(np.abs(p)))):
                    design = trial
                    break
            else:
                from hypothesis import assume

                assume(False)
    return design
