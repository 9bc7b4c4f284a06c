"""Property tests of the exact loop analysis over random stable loops (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from onnverify import strategies as ost
from onnverify.ortsf import FiniteDifferencePredictor, analyze_loop, pade_closed_loop_poles, simulate_loop


@given(ost.loop_designs(max_order=6, with_compensator=None))
def test_nyquist_verdict_flips_at_the_delay_margin(design):
    a = analyze_loop(design)
    dm = a.delay_margin_s
    assert dm > 0
    if math.isinf(dm):
        assert a.is_stable(10.0)
        return
    assert a.is_stable(0.97 * dm)
    assert not a.is_stable(1.03 * dm)


@settings(max_examples=15)
@given(ost.loop_designs(max_order=5, with_compensator=None))
def test_pade_poles_agree_with_nyquist_across_the_margin(design):
    a = analyze_loop(design)
    dm = a.delay_margin_s
    if math.isinf(dm):
        return
    for f in (0.5, 0.97, 1.03, 1.5):
        assert pade_closed_loop_poles(design, delay_s=f * dm).stable == a.is_stable(f * dm)


@settings(max_examples=6)
@given(ost.loop_designs(max_order=5, with_compensator=None))
def test_simulation_with_an_exact_delay_line_flips_at_the_delay_margin(design):
    dm = analyze_loop(design).delay_margin_s
    if math.isinf(dm):
        return
    assert simulate_loop(design, delay_s=0.97 * dm).stable
    assert not simulate_loop(design, delay_s=1.03 * dm).stable


@given(ost.loop_designs(max_order=6, with_compensator=None))
def test_every_gain_crossover_is_found(design):
    # independent check on a dense grid: each sign change of |L| - 1 lies next to a crossover
    a = analyze_loop(design)
    w = np.logspace(-4, 4, 20001)
    g = np.log(np.abs(design.frequency_response(w, delay_s=0.0)))
    changes = w[:-1][np.sign(g[:-1]) != np.sign(g[1:])]
    found = np.asarray(a.gain_crossovers_rad_s)
    for wc in changes:
        assert found.size and np.min(np.abs(found / wc - 1)) < 2e-3
    assert np.allclose(np.abs(design.frequency_response(found, delay_s=0.0)), 1.0, atol=1e-8)


@given(
    ost.loop_designs(max_order=6, with_compensator=None),
    st.floats(min_value=0.0, max_value=0.9),
)
def test_effective_pm_at_a_single_crossover_is_design_minus_360_fc_dt(design, fraction):
    a = analyze_loop(design)
    if len(a.gain_crossovers_rad_s) != 1:
        return
    wc = a.gain_crossovers_rad_s[0]
    dt = fraction * a.delay_margin_s
    f_c = wc / (2 * math.pi)
    expected = a.design_phase_margins_deg[0] - 360.0 * f_c * dt  # eq:phase_margin, f_c in Hz
    # independent: unwrap the phase of the delayed frequency response from low frequency
    w = np.concatenate([np.logspace(-6, math.log10(wc), 40000)])
    phase = np.unwrap(np.angle(design.frequency_response(w, delay_s=dt)))
    start = a._core.phase0(w[0] / a._core.w0)  # branch at the lowest frequency
    phase = phase - phase[0] + float(start) - w[0] * dt
    measured = 180.0 + math.degrees(phase[-1])
    assert math.isclose(measured, expected, abs_tol=1e-6)
    assert math.isclose(analyze_loop(design, delay_s=dt).phase_margins_deg[0], expected, abs_tol=1e-9)


@given(
    st.floats(min_value=0.0, max_value=1.0),
    st.floats(min_value=1e-3, max_value=1.0),
    st.sampled_from(["euclidean", "max", "current"]),
    st.integers(min_value=1, max_value=6),
    st.integers(min_value=0, max_value=2**31 - 1),
)
def test_predictor_lipschitz_constant_bounds_and_is_attained(horizon, history, norm, dim, seed):
    p = FiniteDifferencePredictor(horizon, history)
    L = p.lipschitz_constant(norm=norm)
    rng = np.random.default_rng(seed)
    x1, y1, x2 = rng.normal(size=(3, dim))
    y2 = y1 if norm == "current" else rng.normal(size=dim)
    d_in = p.history_distance((x1, y1), (x2, y2), norm=norm)
    d_out = np.linalg.norm(p.predict(x1, y1) - p.predict(x2, y2))
    assert d_out <= L * d_in * (1 + 1e-12) + 1e-15
    h1, h2 = p.attaining_histories(shape=(dim,), norm=norm)
    assert math.isclose(np.linalg.norm(p.predict(*h1) - p.predict(*h2)), L * p.history_distance(h1, h2, norm=norm), rel_tol=1e-12)


@st.composite
def unstable_open_loops(draw):
    """An open-loop unstable pole a > 0 (with a stable lag) under a PD controller strong enough to
    stabilize it at zero delay."""
    import control as ct

    from onnverify.ortsf import LoopDesign
    from onnverify.ortsf.analysis import closed_loop_poles

    a = draw(st.floats(min_value=0.1, max_value=2.0))
    b = draw(st.floats(min_value=2.0, max_value=20.0))
    k = draw(st.floats(min_value=1.2, max_value=6.0)) * a
    td = draw(st.one_of(st.just(0.0), st.floats(min_value=0.01, max_value=0.5)))
    plant = ct.tf([b], [1.0, b - a, -a * b])  # b / ((s - a)(s + b))
    design = LoopDesign(plant, ct.tf([k * td, k], [td / 20 if td else 0.0, 1.0]) if td else k)
    from hypothesis import assume

    assume(np.all(closed_loop_poles(design).real < -1e-3))
    return design


@settings(max_examples=15)
@given(unstable_open_loops())
def test_open_loop_unstable_plants_flip_at_the_delay_margin_in_nyquist_and_pade(design):
    a = analyze_loop(design)
    assert a.open_loop_rhp_poles == 1
    dm = a.delay_margin_s
    assert 0 < dm < math.inf
    for f in (0.97, 1.03):
        assert a.is_stable(f * dm) == (f < 1) == pade_closed_loop_poles(design, delay_s=f * dm).stable


@settings(max_examples=15)
@given(
    st.floats(min_value=0.1, max_value=0.9),
    st.floats(min_value=1.5, max_value=10.0),
    st.floats(min_value=0.2, max_value=5.0),
)
def test_neutral_biproper_loops_agree_with_pade(h, dc_gain, pole):
    # L = (h s + dc_gain pole)/(s + pole): |L(j inf)| = h < 1 (neutral), |L(0)| = dc_gain > 1
    import control as ct

    from onnverify.ortsf import LoopDesign

    design = LoopDesign(ct.tf([h, dc_gain * pole], [1.0, pole]))
    a = analyze_loop(design)
    dm = a.delay_margin_s
    assert 0 < dm < math.inf
    for f in (0.5, 0.97, 1.03, 1.5):
        assert a.is_stable(f * dm) == pade_closed_loop_poles(design, delay_s=f * dm).stable
    assert a.is_stable(0.97 * dm) and not a.is_stable(1.03 * dm)


@settings(max_examples=15, deadline=None)
@given(ost.loop_designs(max_order=5, with_compensator=None), st.floats(min_value=0.02, max_value=0.98))
def test_chart_count_agrees_with_pade_at_a_random_delay(design, fraction):
    # a delay drawn anywhere up to three switch periods of the fastest crossover (not only near DM)
    from hypothesis import assume

    from onnverify.ortsf import stability_chart

    a = analyze_loop(design)
    if not a.gain_crossovers_rad_s:
        assert stability_chart(design).stable_intervals() == ((0.0, math.inf),)
        return
    horizon = a.delay_margin_s + 3 * 2 * math.pi / max(a.gain_crossovers_rad_s)
    chart = stability_chart(design, max_delay_s=horizon)
    t = fraction * horizon
    assume(all(abs(t - s.delay_s) > 1e-3 * horizon for s in chart.switches))
    p = pade_closed_loop_poles(design, delay_s=t)
    assume(p.converged)
    assert chart.rhp_root_count(t) == p.rhp_count == a.rhp_root_count(t)
    assert a.is_stable(t) == chart.is_stable(t) == (p.rhp_count == 0)


@given(ost.loop_designs(max_order=6, with_compensator=None))
def test_every_delay_free_phase_crossover_is_found(design):
    # independent: each sign change of Im L0 with Re L0 < 0 on a dense grid lies next to a listed one
    a = analyze_loop(design)
    w = np.logspace(-4, 4, 40001)
    L = design.frequency_response(w, delay_s=0.0)
    change = (np.sign(L.imag[:-1]) != np.sign(L.imag[1:])) & (L.real[:-1] < 0) & (L.real[1:] < 0)
    found = np.asarray([x for x in a.phase_crossovers_zero_delay_rad_s if 0 < x < math.inf])
    for wc in w[:-1][change]:
        assert found.size and np.min(np.abs(found / wc - 1)) < 1e-3
    Lf = design.frequency_response(found, delay_s=0.0)
    assert np.all(Lf.real < 0) and np.allclose(Lf.imag / np.abs(Lf), 0.0, atol=1e-9)
    gm_grid = min((1 / abs(x) for x in Lf if abs(x) < 1), default=math.inf)
    assert a.gain_margin <= gm_grid * (1 + 1e-12)  # the library may also use w = 0 / w -> inf
