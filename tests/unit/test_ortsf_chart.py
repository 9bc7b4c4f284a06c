"""The exact stability chart over delay, complete phase crossovers and gain margins (issue 12).

Known answers in closed form, regressions from the issue, and Pade poles as the independent check.
"""

from __future__ import annotations

import json
import math
import time

import control as ct
import numpy as np
import pytest

from onnverify.errors import ControlDesignError, DelayError, OverBudgetError
from onnverify.ortsf import (
    DelayInterval,
    DelaySwitch,
    LoopDesign,
    StabilityChart,
    analyze_loop,
    pade_closed_loop_poles,
    stability_chart,
)
from onnverify.ortsf._internal.switches import Crossover, SwitchLaw

TWO_PI = 2 * math.pi


def pade_count(design: LoopDesign, delay_s: float) -> int:
    p = pade_closed_loop_poles(design, delay_s=delay_s)
    assert p.converged
    return p.rhp_count


# ------------------------------------------------------------------------------------------
# gain margins from every phase crossover, w = 0 and w -> inf included
# ------------------------------------------------------------------------------------------
def test_gain_margin_at_the_zero_frequency_phase_crossover():
    # L = -0.5/(s+1): L(0) = -0.5, so gain 2 puts the closed-loop root at s = 0 (s + 1 - 0.5 K)
    a = analyze_loop(LoopDesign(ct.tf([-0.5], [1, 1])))
    assert a.gain_margin == pytest.approx(2.0, rel=1e-14)
    assert a.gain_margin_frequency_rad_s == 0.0
    assert a.phase_crossovers_zero_delay_rad_s == (0.0,)
    assert a.lower_gain_margin == 0.0
    k = a.gain_margin
    assert not analyze_loop(LoopDesign(ct.tf([-0.5 * k * 1.01], [1, 1])), allow_unstable=True).stable_at_zero_delay
    assert analyze_loop(LoopDesign(ct.tf([-0.5 * k * 0.99], [1, 1]))).stable_at_zero_delay


def test_lower_gain_margin_at_the_zero_frequency_phase_crossover():
    # L = 2/(s-1): 1 + K L -> s - 1 + 2K, stable iff K > 0.5
    a = analyze_loop(LoopDesign(ct.tf([2], [1, -1])))
    assert a.lower_gain_margin == pytest.approx(0.5, rel=1e-14)
    assert math.isinf(a.gain_margin)
    assert not analyze_loop(LoopDesign(ct.tf([2 * 0.49], [1, -1])), allow_unstable=True).stable_at_zero_delay
    assert analyze_loop(LoopDesign(ct.tf([2 * 0.51], [1, -1]))).stable_at_zero_delay


def test_gain_margin_at_the_infinite_frequency_phase_crossover_of_a_biproper_loop():
    # L = (-0.5 s + 1)/(s + 2): L(j inf) = -0.5; with gain 2 the closed loop loses its degree
    a = analyze_loop(LoopDesign(ct.tf([-0.5, 1], [1, 2])))
    assert math.inf in a.phase_crossovers_zero_delay_rad_s
    assert a.gain_margin == pytest.approx(2.0, rel=1e-14) and a.gain_margin_frequency_rad_s == math.inf


def test_relative_degree_ten_loop_has_both_phase_crossovers():
    # L = K/(s+1)^10: arg = -10 atan w = -pi, -3pi at w = tan(pi/10), tan(3pi/10)
    K = 1.2
    a = analyze_loop(LoopDesign(ct.tf([K], [1]) * ct.tf([1], [1, 1]) ** 10))
    w1, w2 = math.tan(math.pi / 10), math.tan(3 * math.pi / 10)
    assert a.phase_crossovers_zero_delay_rad_s == pytest.approx((w1, w2), rel=1e-12)
    assert a.gain_margin == pytest.approx((1 + w1 * w1) ** 5 / K, rel=1e-12)
    assert a.gain_margin_frequency_rad_s == pytest.approx(w1, rel=1e-12)
    # both are real negative points of L
    L = a.design.frequency_response(np.array([w1, w2]), delay_s=0.0)
    assert np.all(L.real < 0) and np.all(np.abs(L.imag) < 1e-12)


def test_delayed_gain_margin_agrees_with_a_dense_grid():
    # L = 2/(s+1) e^{-0.3 s}: every real-negative crossing of L on a fine grid (interpolated),
    # min 1/|L| over |L| < 1
    d = LoopDesign(ct.tf([2], [1, 1]))
    tau = 0.3
    a = analyze_loop(d, delay_s=tau)
    w = np.linspace(1e-6, 200.0, 2_000_001)
    L = d.frequency_response(w, delay_s=tau)
    idx = np.flatnonzero((np.sign(L.imag[:-1]) != np.sign(L.imag[1:])) & (L.real[:-1] < 0))
    roots = w[idx] - L.imag[idx] * (w[idx + 1] - w[idx]) / (L.imag[idx + 1] - L.imag[idx])
    mags = np.abs(d.frequency_response(roots, delay_s=tau))
    grid_gm = float(np.min(1 / mags[mags < 1]))
    assert a.gain_margin == pytest.approx(grid_gm, rel=1e-8)
    assert a.phase_crossovers_complete and a.phase_crossovers_rad_s[0] == pytest.approx(roots[0], rel=1e-8)
    Lpc = d.frequency_response(np.asarray(a.phase_crossovers_rad_s), delay_s=tau)
    assert np.all(Lpc.real < 0) and np.allclose(Lpc.imag, 0, atol=1e-12)


# ------------------------------------------------------------------------------------------
# closed forms: first-order loops
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("k", [1.5, 2.0, 5.0])
def test_first_order_lag_chart_known_answer(k):
    # L = k/(s+1) e^{-s tau}: w = sqrt(k^2 - 1), switches (pi - atan w + 2 pi k)/w, all +2
    d = LoopDesign(ct.tf([k], [1, 1]))
    w = math.sqrt(k * k - 1)
    expected = [(math.pi - math.atan(w) + TWO_PI * j) / w for j in range(4)]
    chart = stability_chart(d, max_delay_s=expected[3] * 1.01)
    assert [s.delay_s for s in chart.switches] == pytest.approx(expected, rel=1e-12)
    assert all(s.direction == 2 and s.omega_rad_s == pytest.approx(w, rel=1e-13) for s in chart.switches)
    assert [s.k for s in chart.switches] == [0, 1, 2, 3]
    assert [iv.rhp_roots for iv in chart.intervals] == [0, 2, 4, 6, 8]
    assert chart.stable_intervals() == ((0.0, chart.switches[0].delay_s),)
    assert analyze_loop(d).delay_margin_s == pytest.approx(expected[0], rel=1e-12)
    # the unbounded chart ends at the last (here: only) stability switch
    open_chart = stability_chart(d)
    assert open_chart.max_delay_s == pytest.approx(expected[0], rel=1e-12) and open_chart.tail_count_is_minimum
    assert open_chart.intervals[-1] == DelayInterval(open_chart.max_delay_s, math.inf, 2.0)


@pytest.mark.parametrize("k", [1.5, 3.0])
def test_first_order_unstable_pole_chart_known_answer(k):
    # L = k/(s-1): arg L0(jw) = atan(w) - pi, so phi = atan(w): switches (atan w + 2 pi j)/w, +2
    d = LoopDesign(ct.tf([k], [1, -1]))
    w = math.sqrt(k * k - 1)
    chart = stability_chart(d, max_delay_s=10.0)
    expected = [(math.atan(w) + TWO_PI * j) / w for j in range(10) if (math.atan(w) + TWO_PI * j) / w <= 10.0]
    assert [s.delay_s for s in chart.switches] == pytest.approx(expected, rel=1e-12)
    assert all(s.direction == 2 for s in chart.switches)
    dm = expected[0]
    assert pade_count(d, 0.97 * dm) == 0 and pade_count(d, 1.03 * dm) == 2 == chart.rhp_root_count(1.03 * dm)


def test_switch_back_known_answer_resonance():
    # L = k/(s^2 + 2 z s + 1), k < 1 < k/(2z): |L0| crosses 1 twice, x = w^2 solves
    # x^2 + (4 z^2 - 2) x + 1 - k^2 = 0. The lower crossover (|L0| increasing) is stabilizing
    # (-2), the upper one (|L0| decreasing) destabilizing (+2): stable, unstable, stable again.
    k, z = 0.5, 0.05
    d = LoopDesign(ct.tf([k], [1, 2 * z, 1]))
    b = 4 * z * z - 2
    xs = sorted(((-b - math.sqrt(b * b - 4 * (1 - k * k))) / 2, (-b + math.sqrt(b * b - 4 * (1 - k * k))) / 2))
    w1, w2 = (math.sqrt(x) for x in xs)
    phi = [(math.pi - math.atan2(2 * z * w, 1 - w * w)) % TWO_PI for w in (w1, w2)]
    t1 = [(phi[0] + TWO_PI * j) / w1 for j in range(3)]  # stabilizing
    t2 = [(phi[1] + TWO_PI * j) / w2 for j in range(3)]  # destabilizing
    a = analyze_loop(d)
    assert a.gain_crossovers_rad_s == pytest.approx((w1, w2), rel=1e-12)
    assert a.delay_margin_s == pytest.approx(t2[0], rel=1e-12)
    chart = a.stability_chart(max_delay_s=t2[2] * 1.001)
    sw = sorted([(t, -2) for t in t1 if t <= chart.max_delay_s] + [(t, 2) for t in t2])
    assert [(s.delay_s, s.direction) for s in chart.switches] == [(pytest.approx(t, rel=1e-12), d_) for t, d_ in sw]
    stable = chart.stable_intervals()
    assert stable[0] == (0.0, pytest.approx(t2[0], rel=1e-12))
    assert stable[1] == (pytest.approx(t1[0], rel=1e-12), pytest.approx(t2[1], rel=1e-12))
    assert a.stable_delay_intervals(max_delay_s=t2[2] * 1.001) == stable
    # independent check with Pade poles inside each of the first three intervals
    for lo, hi in ((0.0, t2[0]), (t2[0], t1[0]), (t1[0], t2[1])):
        mid = 0.5 * (lo + hi)
        assert pade_count(d, mid) == chart.rhp_root_count(mid)
    first = chart.first_unstable(0.0, 10.0)
    assert first.lo_s == pytest.approx(t2[0], rel=1e-12) and first.lo_s == first.hi_s  # the switch point itself
    assert chart.first_unstable(t1[0] * 1.001, t2[1] * 0.999) is None


def test_resonant_loop_unstable_just_past_the_delay_margin_and_stable_at_twice_it():
    # a lightly damped resonance behind a lag: two gain crossovers; the claim "stable at 2 DM"
    # sampled at one delay says nothing about (DM, 2 DM)
    d = LoopDesign(ct.tf([0.3], [1, 0.1, 1]) * ct.tf([1], [1, 1]) ** 3)
    a = analyze_loop(d)
    dm = a.delay_margin_s
    assert len(a.gain_crossovers_rad_s) == 2
    assert not a.is_stable(1.05 * dm) and a.is_stable(2.0 * dm)
    assert analyze_loop(d, delay_s=2.0 * dm).stable and not analyze_loop(d, delay_s=1.05 * dm).stable
    assert pade_count(d, 1.05 * dm) == 2 and pade_count(d, 2.0 * dm) == 0
    (lo0, hi0), (lo1, hi1) = a.stable_delay_intervals()[:2]
    assert lo0 == 0.0 and hi0 == pytest.approx(dm, rel=1e-14) and dm < lo1 < 2 * dm < hi1
    bad = a.stability_chart(max_delay_s=2 * dm).first_unstable(0.0, 2 * dm)
    assert bad.lo_s == pytest.approx(dm, rel=1e-14)


# ------------------------------------------------------------------------------------------
# special roots: the origin, tangential touches, neutral loops
# ------------------------------------------------------------------------------------------
def test_real_root_through_the_origin_is_a_switch_at_omega_zero():
    # L = 1/(s-1): chi = s - 1 + e^{-s tau}, chi(0) = 0 for every delay, chi'(0) = 1 - tau:
    # a real root crosses s = 0 into the RHP at tau = 1
    d = LoopDesign(ct.tf([1], [1, -1]))
    chart = stability_chart(d, max_delay_s=3.0)
    assert chart.switches == (DelaySwitch(1.0, 0.0, 0, 1),)
    assert chart.rhp_roots_at_zero == 1.0
    assert [iv.rhp_roots for iv in chart.intervals] == [1.0, 2.0]
    assert chart.rhp_root_count(1.0) == 2.0  # a double root at s = 0
    for t, right in ((0.5, 0), (1.5, 1)):  # Pade: one pole at 0 (to rounding) and `right` with Re > 0
        poles = np.asarray(pade_closed_loop_poles(d, delay_s=t).poles)
        assert np.sum(np.abs(poles) < 1e-8) == 1 and np.sum(poles.real > 1e-8) == right
    assert chart.stable_intervals() == ()


def test_tangential_crossover_touches_the_axis_without_changing_the_count():
    # L = 2s/(s+1)^2: |L0| = 2w/(1+w^2) <= 1, = 1 only at w = 1 where L0(j) = 1: the pair touches
    # the axis at tau = pi + 2 pi k (from the left: |L0| < 1 beside it) and returns
    d = LoopDesign(ct.tf([2, 0], [1, 2, 1]))
    chart = stability_chart(d, max_delay_s=8.0)
    assert [(s.delay_s, s.direction) for s in chart.switches] == [(pytest.approx(math.pi, rel=1e-12), 0),
                                                                   (pytest.approx(3 * math.pi, rel=1e-12), 0)][:1]
    assert all(iv.rhp_roots == 0 for iv in chart.intervals)
    t = chart.switches[0].delay_s
    assert chart.rhp_root_count(t) == 2 and not chart.is_stable(t)
    assert chart.is_stable(t * 1.001) and chart.is_stable(t * 0.999)
    assert chart.stable_intervals() == ((0.0, t), (t, 8.0))  # split at the touch, which is unstable
    assert pade_count(d, t * 0.99) == 0 and pade_count(d, t * 1.01) == 0


def test_neutral_loop_with_high_frequency_gain_above_one_is_unstable_at_every_delay():
    d = LoopDesign(ct.tf([2, 2], [1, 3]))  # |L(j inf)| = 2
    chart = stability_chart(d)
    assert chart.rhp_roots_at_zero == 0
    assert chart.intervals == (DelayInterval(0.0, math.inf, math.inf),)
    assert chart.rhp_root_count(1e-9) == math.inf and not chart.is_stable(5.0)
    assert chart.first_unstable(0.0, 1.0) == DelayInterval(0.0, math.inf, math.inf)


def test_neutral_loop_with_high_frequency_gain_below_one_follows_the_switches():
    d = LoopDesign(ct.tf([0.5, 4], [1, 1]))  # |L(0)| = 4, |L(j inf)| = 0.5
    chart = stability_chart(d, max_delay_s=3.0)
    assert all(s.direction == 2 for s in chart.switches)
    for iv in chart.intervals:
        mid = 0.5 * (iv.lo_s + iv.hi_s)
        assert pade_count(d, mid) == iv.rhp_roots


# ------------------------------------------------------------------------------------------
# finite but huge inputs
# ------------------------------------------------------------------------------------------
def test_delay_of_1e9_seconds_is_answered_in_closed_form():
    d = LoopDesign(ct.tf([2], [1, 1]), delay_s=1e9)
    start = time.perf_counter()
    a = analyze_loop(d)
    elapsed = time.perf_counter() - start
    assert elapsed < 5.0  # generous (the benchmark has the real timing: milliseconds)
    w = math.sqrt(3)
    assert not a.stable
    assert a.rhp_root_count(1e9) == 2 * (math.floor((1e9 * w - 2 * math.pi / 3) / TWO_PI) + 1)
    assert 1.0 <= a.gain_margin < 1.0 + 1e-6  # crossovers packed beside the gain crossover
    never = analyze_loop(LoopDesign(ct.tf([0.5], [1, 1]), delay_s=1e9))
    assert never.stable and never.gain_margin > 1.9  # |L| <= 0.5: stable at every delay


def test_gain_of_1e12_known_answer():
    d = LoopDesign(ct.tf([1e12], [1, 1]))
    a = analyze_loop(d)
    w = math.sqrt(1e24 - 1)
    assert a.gain_crossovers_rad_s == pytest.approx((w,), rel=1e-14)
    assert a.delay_margin_s == pytest.approx((math.pi - math.atan(w)) / w, rel=1e-12)
    assert a.is_stable(0.99 * a.delay_margin_s) and not a.is_stable(1.01 * a.delay_margin_s)
    assert not analyze_loop(d, delay_s=1e9).stable


def test_unrepresentable_values_get_named_errors():
    with pytest.raises(ControlDesignError, match="overflow") as err:
        analyze_loop(LoopDesign(ct.tf([1e300], [1, 1]), 1e300))
    assert err.value.field == "open_loop"
    with pytest.raises(DelayError, match="overflows") as err:
        analyze_loop(LoopDesign(ct.tf([1e12], [1, 1]), delay_s=1e300))
    assert err.value.field == "delay_s"
    chart = stability_chart(LoopDesign(ct.tf([1e12], [1, 1])), max_delay_s=1e-11)
    assert not chart.is_stable(1e300)  # the chart still decides it
    with pytest.raises(OverBudgetError) as err:
        stability_chart(LoopDesign(ct.tf([2], [1, 1])), max_delay_s=1e9)
    assert err.value.field == "max_delay_s"


BAD_CHART_INPUTS = [
    (lambda: stability_chart("design"), ControlDesignError, "LoopDesign"),
    (lambda: stability_chart(LoopDesign(ct.tf([2], [1, 1])), max_delay_s=-1.0), DelayError, "max_delay_s"),
    (lambda: stability_chart(LoopDesign(ct.tf([2], [1, 1])), max_delay_s=math.nan), DelayError, "max_delay_s"),
    (lambda: stability_chart(LoopDesign(ct.tf([2], [1, 1]))).rhp_root_count(-1.0), DelayError, "delay_s"),
]


@pytest.mark.parametrize(("make", "error", "match"), BAD_CHART_INPUTS)
def test_bad_chart_inputs(make, error, match):
    with pytest.raises(error, match=match):
        make()


# ------------------------------------------------------------------------------------------
# internal consistency
# ------------------------------------------------------------------------------------------
def test_a_negative_count_is_an_internal_error_never_clamped():
    # a law whose only switch leaves a stable loop: the count would go to -2
    law = SwitchLaw(False, 0, (Crossover(1.0, 1.0, -2, 0, 0.0),), 0, None, 0)
    chart = StabilityChart(10.0, 0.0, (), (), False, law)
    assert chart.rhp_root_count(0.5) == 0
    with pytest.raises(ArithmeticError, match="negative"):
        chart.rhp_root_count(2.0)


def test_chart_counts_agree_with_the_closed_form_and_serialize():
    d = LoopDesign(ct.tf([0.5], [1, 0.1, 1]))
    chart = stability_chart(d, max_delay_s=20.0)
    for iv in chart.intervals:
        for f in (0.01, 0.5, 0.99):
            t = iv.lo_s + f * (iv.hi_s - iv.lo_s)
            assert chart.rhp_root_count(t) == iv.rhp_roots
    for s in chart.switches:
        assert chart.rhp_root_count(s.delay_s) >= 2 and not chart.is_stable(s.delay_s)
    # consecutive intervals, covering (0, max_delay_s]
    assert chart.intervals[0].lo_s == 0.0 and chart.intervals[-1].hi_s == 20.0
    assert all(a.hi_s == b.lo_s for a, b in zip(chart.intervals, chart.intervals[1:]))
    doc = json.loads(json.dumps(stability_chart(d).to_dict()))
    assert doc["intervals"][-1]["hi_s"] == "inf" and doc["tail_count_is_minimum"] is True
    assert len(doc["stable_intervals"]) >= 2


def test_unbounded_chart_ends_at_the_last_stability_switch():
    d = LoopDesign(ct.tf([0.5], [1, 0.1, 1]))
    chart = stability_chart(d)
    T = chart.max_delay_s
    assert chart.stable_intervals()[-1][1] == T
    # past T the loop is never stable again, and the tail count is its smallest value
    long = stability_chart(d, max_delay_s=T + 200.0)
    tail = [iv for iv in long.intervals if iv.lo_s >= T * (1 - 1e-12)]
    assert all(not iv.stable for iv in tail)
    assert min(iv.rhp_roots for iv in tail) == chart.intervals[-1].rhp_roots


def test_first_unstable_at_a_chart_whose_last_switch_rounds_below_its_end():
    # regression (hypothesis, dev profile): the switch at T = 2 pi / w + lag / w rounds one ulp below
    # T, so the last interval ends below max_delay_s; first_unstable then rebuilt the same chart
    # forever (RecursionError)
    from onnverify.ortsf import LoopDesign

    d = LoopDesign.from_dict({"schema": "onnverify.design/1", "plant": {"num": [2.896386731590008], "den": [1.0, 1.0]},
                              "controller": {"num": [1.0], "den": [1.0]}, "delay_s": 0.0})
    T = 3.019000815086289
    chart = stability_chart(d, max_delay_s=T)
    first = chart.first_unstable(0.0, T)
    assert first is not None and first.lo_s == pytest.approx(0.7075461155044445, rel=1e-12)
    assert chart.first_unstable(1.0, T * (1 + 1e-10)).rhp_roots == 2.0


def test_a_loop_real_on_the_whole_axis_has_exact_margins_and_an_incomplete_crossover_list():
    # L0 = -k (s + 1)/(s + 1): every frequency is a phase crossover; the gain margin is 1/k exactly
    from onnverify.ortsf import LoopDesign, analyze_loop

    k = 0.5
    d = LoopDesign.from_dict({"schema": "onnverify.design/1", "plant": {"num": [-k, -k], "den": [1.0, 1.0]},
                              "controller": {"num": [1.0], "den": [1.0]}, "delay_s": 0.0})
    a = analyze_loop(d, delay_s=0.0)
    assert a.phase_crossovers_complete is False
    assert a.gain_margin == pytest.approx(1 / k, rel=1e-12) and a.lower_gain_margin == 0.0
    # -k (s^2 - 1)/(s^2 - 4): real on the axis, |L0| rising from k/4 (w = 0) to k (w -> inf)
    d2 = LoopDesign.from_dict({"schema": "onnverify.design/1", "plant": {"num": [-k, 0.0, k], "den": [1.0, 0.0, -4.0]},
                               "controller": {"num": [1.0], "den": [1.0]}, "delay_s": 0.0})
    a2 = analyze_loop(d2, delay_s=0.0, allow_unstable=True)
    assert a2.phase_crossovers_complete is False
    if a2.stable_at_zero_delay:
        assert a2.gain_margin == pytest.approx(1 / k, rel=1e-9)
