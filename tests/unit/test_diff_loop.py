"""onnverify.diff.loop: the lead's phase margin and its gradient against central differences,
closed forms and onnverify.ortsf's own exact loop analysis; undefined derivatives (issue 16)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst

from onnverify.diff.loop import LEAD_PARAMETERS, lead_phase_margin
from onnverify.errors import ControlDesignError, InvalidValueError, NotDifferentiableError
from onnverify.ortsf import analyze_loop
from onnverify.ortsf.compensators import design_lead

PLANT = ([4.0], [1.0, 1.0, 0.0])  # 4 / (s (s + 1))


def _fd(plant, theta, h_rel=1e-6, **kw):
    g = np.zeros(3)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h_rel * abs(theta[k])
        hi = lead_phase_margin(plant, theta + e, **kw).phase_margin_deg
        lo = lead_phase_margin(plant, theta - e, **kw).phase_margin_deg
        g[k] = (hi - lo) / (2 * e[k])
    return g


def test_fixed_crossover_closed_form_for_an_integrator():
    # L0 = C / s: PM = 180 - 90 + atan(w Tz) - atan(w Tp) - w dt, in degrees
    K, Tz, Tp, w, dt = 2.0, 0.8, 0.1, 3.0, 0.02
    r = lead_phase_margin(([1.0], [1.0, 0.0]), (K, Tz, Tp), delay_s=dt, crossover_rad_s=w)
    pm = 90.0 + math.degrees(math.atan(w * Tz) - math.atan(w * Tp) - w * dt)
    assert r.phase_margin_deg == pytest.approx(pm, abs=1e-12)
    np.testing.assert_allclose(r.gradient_deg, np.degrees([0.0, w / (1 + (w * Tz) ** 2), -w / (1 + (w * Tp) ** 2)]), rtol=1e-13)
    assert r.log_magnitude == pytest.approx(math.log(K * math.hypot(1, w * Tz) / math.hypot(1, w * Tp) / w), rel=1e-13)
    assert r.parameters == LEAD_PARAMETERS and not r.track_crossover


def test_tracked_value_is_the_exact_analysis_phase_margin():
    lead = design_lead(40.0, 2.0)
    theta = np.array([2.0 * lead.gain, lead.zero_time_constant_s, lead.pole_time_constant_s])
    r = lead_phase_margin(PLANT, theta, delay_s=0.05, track_crossover=True)
    a = analyze_loop(r.design)
    assert r.phase_margin_deg == a.phase_margin_deg
    assert abs(r.log_magnitude) <= 1e-9
    # a fixed crossover placed at the true crossover gives the same margin
    f = lead_phase_margin(PLANT, theta, delay_s=0.05, crossover_rad_s=r.crossover_rad_s)
    assert f.phase_margin_deg == pytest.approx(r.phase_margin_deg, abs=1e-9)


@settings(max_examples=12)
@given(phase=hst.floats(15.0, 60.0), wc=hst.floats(1.0, 5.0), gain=hst.floats(0.6, 1.6),
       delay=hst.floats(0.0, 0.1), track=hst.booleans())
def test_gradient_matches_central_differences(phase, wc, gain, delay, track):
    lead = design_lead(phase, wc)
    theta = np.array([gain * lead.gain, lead.zero_time_constant_s, lead.pole_time_constant_s])
    kw = dict(delay_s=delay, crossover_rad_s=wc, track_crossover=track)
    try:
        r = lead_phase_margin(PLANT, theta, **kw)
    except ControlDesignError:
        return  # this lead and gain give no crossover to follow
    fd = _fd(PLANT, theta, **kw)
    assert np.linalg.norm(r.gradient_deg - fd) <= 1e-6 * (1 + np.linalg.norm(fd))
    if track:  # the crossover's own derivative, by the same central differences
        e = np.array([1e-6 * theta[0], 0.0, 0.0])
        d = (lead_phase_margin(PLANT, theta + e, **kw).crossover_rad_s - lead_phase_margin(PLANT, theta - e, **kw).crossover_rad_s) / (2 * e[0])
        assert r.crossover_gradient_rad_s[0] == pytest.approx(d, rel=1e-5)


def test_tangential_crossing_is_not_differentiable():
    # |s/(s^2 + s + 1)| peaks at exactly 1 at w = 1: the crossover touches |L0| = 1
    with pytest.raises(NotDifferentiableError, match="tangential"):
        lead_phase_margin(([1.0, 0.0], [1.0, 1.0, 1.0]), (1.0, 1.0, 1.0), delay_s=0.0, track_crossover=True)


@pytest.mark.parametrize("kw, error, match", [
    (dict(lead=(1.0, 1.0), delay_s=0.0, crossover_rad_s=1.0), InvalidValueError, "lead"),
    (dict(lead=(1.0, 1.0, "a"), delay_s=0.0, crossover_rad_s=1.0), InvalidValueError, "lead"),
    (dict(lead=(1.0, -1.0, 1.0), delay_s=0.0, crossover_rad_s=1.0), ControlDesignError, "zero_time_constant_s"),
    (dict(lead=(1.0, 1.0, 0.5), delay_s=0.0), InvalidValueError, "crossover_rad_s"),
    (dict(lead=(1.0, 1.0, 0.5), delay_s=0.0, crossover_rad_s=-2.0), InvalidValueError, "crossover_rad_s"),
    (dict(lead=(1.0, 1.0, 0.5), delay_s=-1.0, crossover_rad_s=2.0), ControlDesignError, "delay_s"),
    (dict(lead=(0.01, 1.0, 0.5), delay_s=0.0, track_crossover=True), ControlDesignError, "crossover"),
])
def test_bad_input_is_a_named_error(kw, error, match):
    with pytest.raises(error, match=match):
        lead_phase_margin(([1.0], [1.0, 1.0]), **kw)
