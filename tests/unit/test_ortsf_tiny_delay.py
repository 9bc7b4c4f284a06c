"""A tiny delay puts the delayed loop's phase crossovers near 1/delay: the analysis must not overflow."""

from __future__ import annotations

import math
import warnings

import control as ct
import pytest

from onnverify.ortsf import LoopDesign, analyze_loop


@pytest.mark.parametrize("delay_s", [1e-300, 1e-207, 1e-12, 1e-6])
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
