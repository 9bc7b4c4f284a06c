"""The certified quantities behind the control certificates, against independent computations.

The certified chart of ``_control_common`` (flint root isolation, ball arithmetic) is compared
with the library's stability chart (:func:`onnverify.ortsf.stability_chart`, a separate
implementation) and with python-control's Pade approximation of the delay at the midpoint of
every interval; the certified gain margin and suprema with the library's floating-point ones and
a dense frequency grid. T4.delay_bound's verdict is compared with the Pade count at its witness.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import certificates
from certificates.catalog import _control_common as cc
from certificates.core import Verdict
from onnverify.errors import ControlDesignError
from onnverify.ortsf import LoopDesign, analyze_loop, stability_chart

SETTINGS = settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def pade_rhp(design: LoopDesign, delay_s: float, order: int = 14) -> int:
    L0 = ct.tf(design.open_loop_num, design.open_loop_den) * ct.tf(*ct.pade(delay_s, order))
    roots = np.roots(np.polyadd(L0.den[0][0], L0.num[0][0]))
    return int(np.sum(roots.real > 1e-9 * max(1.0, float(np.max(np.abs(roots))))))


@st.composite
def loops(draw):
    """Stable-at-zero-delay loops with resonances, lags and non-minimum-phase zeros (orders 1 to 5)."""
    k = draw(st.floats(0.2, 3.0))
    factors = [ct.tf([1.0], [1.0])]
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["lag", "resonance", "nmp"]))
        if kind == "lag":
            a = draw(st.floats(0.3, 5.0))
            factors.append(ct.tf([a], [1.0, a]))
        elif kind == "resonance":
            wr, z = draw(st.floats(0.5, 5.0)), draw(st.floats(0.03, 0.5))
            factors.append(ct.tf([wr * wr], [1.0, 2 * z * wr, wr * wr]))
        else:
            a = draw(st.floats(1.0, 10.0))
            factors.append(ct.tf([-1.0, a], [1.0, a]))
    plant = factors[0]
    for f in factors[1:]:
        plant = plant * f
    d = LoopDesign(plant, k)
    try:
        stable = analyze_loop(d, allow_unstable=True, gain_margin=False).stable_at_zero_delay
    except ControlDesignError:  # an all-pass loop (|L| = 1 at every w): no chart exists
        stable = False
    assume(stable)
    return d


@SETTINGS
@given(loops())
def test_certified_chart_agrees_with_the_library_chart_and_pade(design):
    horizon = 6.0
    exact = cc.certified_chart(design.open_loop_num, design.open_loop_den, horizon)
    assume(exact is not None)
    lib = stability_chart(design, max_delay_s=horizon)
    ours = [float(s.delay.mid()) for s in exact.switches if float(s.delay.mid()) < horizon]
    theirs = [s.delay_s for s in lib.switches if s.delay_s < horizon]
    assert ours == pytest.approx(theirs, rel=1e-7, abs=1e-9)
    edges = [0.0, *ours, horizon]
    count = exact.rhp_at_zero
    for i in range(len(edges) - 1):
        if i:
            count += exact.switches[i - 1].direction
        if edges[i + 1] - edges[i] < 1e-3:
            continue
        mid = 0.5 * (edges[i] + edges[i + 1])
        assert lib.rhp_root_count(mid) == count
        if mid < 3.0 and count < 6:  # where a 14th-order Pade approximant is accurate
            assert pade_rhp(design, mid) == count


@SETTINGS
@given(loops())
def test_certified_gain_margin_and_suprema_agree_with_floating_point(design):
    g = cc.certified_gain_margin(design.open_loop_num, design.open_loop_den)
    assume(g is not None)
    lib = analyze_loop(design, delay_s=0.0).gain_margin
    if isinstance(g, float):
        assert math.isinf(lib)
    else:
        assert float(g.lower()) <= lib * (1 + 1e-8) and lib * (1 - 1e-8) <= float(g.upper())
    sup = cc.certified_axis_sup(design.plant.num[0][0], design.plant.den[0][0])
    w = np.logspace(-3, 3, 20001)
    grid = float(np.max(np.abs(ct.frequency_response(design.plant, w).complex)))
    assert grid <= float(sup.upper()) * (1 + 1e-12)
    assert float(sup.lower()) <= max(grid, abs(float(ct.dcgain(design.plant)))) * (1 + 1e-4)


@SETTINGS
@given(loops())
def test_delay_bound_refutations_have_a_pade_witness(design):
    cert = certificates.check("T4.delay_bound", design)
    if cert.verdict is Verdict.REFUTED:
        witness = cert.quantity("witness_delay").value
        assume(witness < 3.0)
        assert pade_rhp(design, witness) > 0
    elif cert.verdict is Verdict.HOLDS and math.isfinite(cert.quantity("dt_max_claimed").value):
        dt_max = cert.quantity("dt_max_claimed").value
        for delay in np.linspace(0.0, min(dt_max, 3.0), 5)[1:-1]:
            assert pade_rhp(design, float(delay)) == 0


@SETTINGS
@given(st.floats(0.05, 3.0), st.floats(0.01, 0.99), st.floats(1e-3, 10.0), st.floats(1.01, 50.0))
def test_lead_sign_over_the_class_against_numpy_phases(k, alpha, T, beta):
    # independent of the certificate's asin/sign argument: numpy's angle of the compensator on a dense grid
    from certificates.catalog.control import lead_canonical

    w = np.logspace(-4, 4, 801) / T
    lag = np.angle(ct.frequency_response(ct.tf([k * alpha * T, k], [T, 1.0]), w).complex.ravel())
    lead = np.angle(ct.frequency_response(ct.tf([k * beta * T, k], [T, 1.0]), w).complex.ravel())
    assert np.all(lag < 0) and np.all(lead > 0)
    base = lead_canonical().with_delay(0.0)  # dt = 0: eq:lead_comp's gain bound holds for any K_c
    stated = certificates.check("PM.lead_sign", base.with_compensator(ct.tf([k * alpha * T, k], [T, 1.0])))
    corrected = certificates.check("PM.lead_sign.corrected", base.with_compensator(ct.tf([k * beta * T, k], [T, 1.0])))
    assert stated.verdict is Verdict.REFUTED and corrected.verdict is Verdict.HOLDS
    assert stated.measured == pytest.approx(math.degrees(float(lag.min())), abs=0.05)
