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


def test_confirm_chart_agrees_inside_every_interval_and_across_every_switch():
    # the switch-back resonance (stable, unstable, stable, ...): Pade poles at each interval's midpoint
    # and just before/after each switch
    from onnverify.ortsf import confirm_chart, stability_chart

    d = LoopDesign(ct.tf([0.5], [1, 0.1, 1]))
    chart = stability_chart(d, max_delay_s=6.0)
    conf = confirm_chart(d, chart, max_points=12)
    assert conf.agrees and not conf.disagreements and conf.skipped_switches == 0
    wheres = [p.where for p in conf.points]
    assert wheres.count("interval") == len(chart.intervals)
    assert wheres.count("before") == wheres.count("after") == len(chart.switches)
    for p in conf.points:
        assert p.pade_converged and p.pade_rhp_roots == p.chart_rhp_roots
    # the count changes across each switch by its direction, in the Pade poles too
    by_switch = {}
    for p in conf.points:
        if p.switch_delay_s is not None:
            by_switch.setdefault(p.switch_delay_s, {})[p.where] = p.pade_rhp_roots
    for s in chart.switches:
        assert by_switch[s.delay_s]["after"] - by_switch[s.delay_s]["before"] == s.direction


def test_confirm_chart_reports_a_wrong_chart():
    # a chart for another loop (gain 0.5 vs 2) must disagree somewhere
    from onnverify.ortsf import confirm_chart, stability_chart

    wrong = stability_chart(LoopDesign(ct.tf([0.5], [1, 1])), max_delay_s=3.0)  # stable everywhere
    conf = confirm_chart(LoopDesign(ct.tf([2.0], [1, 1])), wrong, max_points=4)
    assert not conf.agrees and conf.disagreements


def test_confirm_chart_bounds_its_points():
    from onnverify.ortsf import confirm_chart, stability_chart

    d = LoopDesign(ct.tf([2.0], [1, 1]))
    conf = confirm_chart(d, stability_chart(d, max_delay_s=30.0), max_points=5)
    assert len(conf.points) <= 5 and conf.skipped_switches > 0
