"""The Nyquist verdict flips at the delay margin in all three methods (Nyquist, Pade, simulation)."""

from __future__ import annotations

import control as ct
import pytest

from onnverify.ortsf import LoopDesign, analyze_loop, pade_closed_loop_poles, simulate_loop

KNOWN = {
    "integrator_lag": LoopDesign(ct.tf([1], [1, 1, 0]), 1.0),
    "third_order_k2": LoopDesign(ct.tf([1], [1, 3, 3, 1]), 2.0),
    "rhp_pole": LoopDesign(ct.tf([1], [1, -1]), 2.0),
}


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_three_methods_flip_between_097_and_103(name):
    d = KNOWN[name]
    a = analyze_loop(d)
    dm = a.delay_margin_s
    below, above = 0.97 * dm, 1.03 * dm
    assert a.is_stable(below) and not a.is_stable(above)
    p_below, p_above = pade_closed_loop_poles(d, delay_s=below), pade_closed_loop_poles(d, delay_s=above)
    assert p_below.converged and p_above.converged
    assert p_below.stable and not p_above.stable
    assert p_above.rhp_count == a.rhp_root_count(above) == 2
    s_below, s_above = simulate_loop(d, delay_s=below), simulate_loop(d, delay_s=above)
    assert s_below.stable and s_below.growth_rate_per_s < 0
    assert not s_above.stable and s_above.growth_rate_per_s > 0


def test_pade_zero_delay_poles_are_the_closed_loop_poles():
    d = KNOWN["third_order_k2"]
    p = pade_closed_loop_poles(d, delay_s=0.0)
    assert p.order == 0 and sorted(abs(z) for z in p.poles) == pytest.approx(
        sorted(abs(z) for z in analyze_loop(d).closed_loop_poles_zero_delay)
    )


def test_delay_line_is_exactly_the_delay():
    # a coarse delay line must not add a sample: growth rates agree with the Pade poles at any K
    d = LoopDesign(ct.tf([0.435, 1.45], [0.3, 0, 0]))
    dt = 0.97 * analyze_loop(d).delay_margin_s
    rate = max(z.real for z in pade_closed_loop_poles(d, delay_s=dt).poles)
    for k in (20, 200):
        assert simulate_loop(d, delay_s=dt, samples_per_delay=k).growth_rate_per_s == pytest.approx(rate, rel=0.02)


def test_simulation_growth_rate_matches_the_rightmost_pade_pole():
    d = KNOWN["integrator_lag"]
    dt = 1.2 * analyze_loop(d).delay_margin_s
    rate = max(z.real for z in pade_closed_loop_poles(d, delay_s=dt).poles)
    assert simulate_loop(d, delay_s=dt).growth_rate_per_s == pytest.approx(rate, rel=0.1)
