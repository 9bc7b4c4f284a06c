"""A tiny delay puts the delayed loop's phase crossovers near 1/delay: the analysis must not overflow."""

from __future__ import annotations

import math
import warnings

import control as ct
import pytest

from onnverify.ortsf import LoopDesign, analyze_loop


@pytest.mark.parametrize("delay_s", [5e-324, 2.2e-313, 1e-300, 1e-207, 1e-12, 1e-6])
def test_tiny_delay_gives_the_zero_delay_margin_minus_its_lag(delay_s):
    design = LoopDesign(ct.tf([1.0], [1.0, 0.5, 1.0]), ct.tf([2.0, 1.0], [2.0, 0.0]))
    nominal = analyze_loop(design)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warnings, no NaN
        delayed = analyze_loop(design, delay_s=delay_s)
    (wc,) = nominal.gain_crossovers_rad_s
    expected = nominal.phase_margins_deg[0] - math.degrees(wc * delay_s)  # eq:phase_margin
    assert delayed.phase_margins_deg[0] == pytest.approx(expected, abs=1e-9)
    assert delayed.is_stable(delay_s)


@pytest.mark.parametrize("delay_s", [5e-324, 1e-300, 1e-12])
def test_tiny_delay_on_a_biproper_loop_keeps_the_high_frequency_gain_margin(delay_s):
    # L = 0.5 (s + 2)/(s + 1): |L(j inf)| = 0.5, so any delay > 0 wraps the tail around the origin
    # at radius 0.5 and the gain margin is exactly 1/0.5, however small the delay.
    design = LoopDesign(ct.tf([1.0, 2.0], [1.0, 1.0]), ct.tf([0.5], [1.0]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        delayed = analyze_loop(design, delay_s=delay_s)
    assert delayed.gain_margin == pytest.approx(2.0, rel=1e-9)
    assert delayed.is_stable(delay_s)
    assert analyze_loop(design).gain_margin == math.inf  # no phase crossover without a delay
