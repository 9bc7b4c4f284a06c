"""Known answers, closed forms and bad inputs for the exact loop analysis (onnverify.ortsf)."""

from __future__ import annotations

import json
import math

import control as ct
import numpy as np
import pytest

from onnverify.errors import (
    ControlDesignError,
    DelayError,
    ImproperSystemError,
    MIMOError,
    SceneFileError,
    UnstableLoopError,
)
from onnverify.ortsf import LoopDesign, analyze_loop, closed_loop_poles


def test_integrator_lag_known_answer():
    a = analyze_loop(LoopDesign(ct.tf([1], [1, 1, 0]), 1.0))
    assert a.gain_crossovers_rad_s == pytest.approx((0.7862,), abs=1e-4)
    assert a.design_phase_margins_deg == pytest.approx((51.83,), abs=1e-2)
    assert a.delay_margin_s == pytest.approx(1.1506, abs=1e-4)
    assert math.isinf(a.gain_margin)
    # closed form: w^2 = (sqrt(5) - 1)/2, PM = 90 - atan(w), DM = (pi/2 - atan(w))/w
    w = math.sqrt((math.sqrt(5) - 1) / 2)
    assert a.gain_crossovers_rad_s[0] == pytest.approx(w, rel=1e-12)
    assert a.delay_margin_s == pytest.approx((math.pi / 2 - math.atan(w)) / w, rel=1e-12)


def test_third_order_known_answer():
    a = analyze_loop(LoopDesign(ct.tf([1], [1, 3, 3, 1]), 2.0))
    assert a.gain_margin == pytest.approx(4.000, abs=1e-9)
    assert a.gain_margin_frequency_rad_s == pytest.approx(math.sqrt(3), rel=1e-10)
    assert a.design_phase_margins_deg == pytest.approx((67.60,), abs=1e-2)
    assert a.gain_crossovers_rad_s == pytest.approx((0.7664,), abs=1e-4)
    assert a.delay_margin_s == pytest.approx(1.5394, abs=1e-4)
    w = math.sqrt(2 ** (2 / 3) - 1)  # |L| = 2/(1 + w^2)^(3/2) = 1
    assert a.gain_crossovers_rad_s[0] == pytest.approx(w, rel=1e-12)


@pytest.mark.parametrize(
    ("plant", "k", "w_c", "pm_deg"),
    [
        (ct.tf([1], [1, -1]), 2.0, math.sqrt(3), 60.0),  # one open-loop RHP pole
        (ct.tf([1, 1], [1, 0, 0]), 1.0, math.sqrt((1 + math.sqrt(5)) / 2), None),  # double integrator
    ],
)
def test_closed_forms_with_rhp_pole_and_double_integrator(plant, k, w_c, pm_deg):
    a = analyze_loop(LoopDesign(plant, k))
    assert a.gain_crossovers_rad_s[0] == pytest.approx(w_c, rel=1e-12)
    pm = pm_deg if pm_deg is not None else math.degrees(math.atan(w_c))
    assert a.design_phase_margins_deg[0] == pytest.approx(pm, abs=1e-9)
    assert a.delay_margin_s == pytest.approx(math.radians(pm) / w_c, rel=1e-10)
    dm = a.delay_margin_s
    assert a.is_stable(0.97 * dm) and not a.is_stable(1.03 * dm)


def test_rhp_pole_counted():
    a = analyze_loop(LoopDesign(ct.tf([1], [1, -1]), 2.0))
    assert a.open_loop_rhp_poles == 1 and a.stable_at_zero_delay


def test_delay_margin_uses_min_pm_over_w_not_min_pm():
    # Three gain crossovers (a lightly damped zero pair): the smallest PM (70 deg at 5.3 rad/s)
    # is not where the delay margin is attained (115 deg at 12 rad/s has the smallest PM/w).
    k, p, wr, z_den, z_num = 4.7, 2.7, 5.9, 0.2, 0.03
    plant = ct.tf([k], [1 / p, 1]) * ct.tf([1, 2 * z_num * wr, wr * wr], [1, 2 * z_den * wr, wr * wr])
    d = LoopDesign(plant)
    a = analyze_loop(d)
    assert len(a.gain_crossovers_rad_s) == 3
    ratios = [math.radians(pm % 360) / w for pm, w in zip(a.design_phase_margins_deg, a.gain_crossovers_rad_s)]
    assert a.delay_margin_s == pytest.approx(min(ratios), rel=1e-12)
    assert a.critical_frequency_rad_s == a.gain_crossovers_rad_s[int(np.argmin(ratios))]
    _, pm_ct, _, w_ct = ct.margin(plant)  # smallest |PM|, at another crossover
    assert w_ct != pytest.approx(a.critical_frequency_rad_s, rel=1e-3)
    assert math.radians(pm_ct) / w_ct > 1.2 * a.delay_margin_s
    # every crossover is a root of |L| = 1
    assert np.allclose(np.abs(d.frequency_response(a.gain_crossovers_rad_s, delay_s=0)), 1.0, atol=1e-10)
    assert a.is_stable(0.97 * a.delay_margin_s) and not a.is_stable(1.03 * a.delay_margin_s)


def test_biproper_loop_with_unit_high_frequency_gain_has_zero_delay_margin():
    a = analyze_loop(LoopDesign(ct.tf([2, 2], [1, 3])))
    assert a.high_frequency_gain == pytest.approx(2.0)
    assert a.stable_at_zero_delay and a.delay_margin_s == 0.0
    assert not a.is_stable(1e-3)


def test_biproper_loop_below_one_at_high_frequency():
    a = analyze_loop(LoopDesign(ct.tf([0.5, 4], [1, 1])))  # |L(0)| = 4, |L(inf)| = 0.5
    assert 0 < a.delay_margin_s < math.inf
    assert a.is_stable(0.97 * a.delay_margin_s) and not a.is_stable(1.03 * a.delay_margin_s)


def test_no_crossover_means_infinite_delay_margin():
    a = analyze_loop(LoopDesign(ct.tf([0.5], [1, 1])))
    assert a.gain_crossovers_rad_s == () and math.isinf(a.delay_margin_s)
    assert all(a.is_stable(dt) for dt in (0.1, 10.0, 1000.0))


def test_delay_lowers_phase_margin_and_gain_margin():
    d = LoopDesign(ct.tf([1], [1, 3, 3, 1]), 2.0, delay_s=0.5)
    a = analyze_loop(d)
    assert a.phase_margins_deg[0] == pytest.approx(a.design_phase_margins_deg[0] - math.degrees(0.5 * a.gain_crossovers_rad_s[0]))
    assert 1.0 < a.gain_margin < 4.0
    w = a.gain_margin_frequency_rad_s
    L = d.frequency_response(w)
    assert abs(L.imag) < 1e-10 and L.real < 0 and a.gain_margin == pytest.approx(1 / abs(L))
    assert a.stable is True


def test_unstable_at_zero_delay_is_reported_not_margined():
    d = LoopDesign(ct.tf([1], [1, 3, 3, 1]), 10.0)
    with pytest.raises(UnstableLoopError, match="unstable at zero delay"):
        analyze_loop(d)
    a = analyze_loop(d, allow_unstable=True)
    assert not a.stable_at_zero_delay and a.delay_margin_s is None and a.gain_margin is None
    assert a.rhp_root_count(0.0) == 2


def test_hidden_unstable_mode_is_not_cancelled():
    # controller zero at s = 1 cancels the plant's unstable pole: L0 looks stable but is not
    d = LoopDesign(ct.tf([1], [1, -1]) * ct.tf([1], [1, 1]), ct.tf([1, -1], [1, 2]))
    assert np.any(np.isclose(closed_loop_poles(d), 1.0))
    with pytest.raises(UnstableLoopError):
        analyze_loop(d)


def test_pd_controller_on_strictly_proper_plant_is_accepted():
    d = LoopDesign(ct.tf([1], [1, 2, 0]), ct.tf([1, 1], [1]))
    assert d.is_biproper is False and analyze_loop(d).stable_at_zero_delay


def test_design_round_trip(tmp_path):
    d = LoopDesign(ct.tf([1], [1, 1, 0]), ct.tf([2, 1], [0.1, 1]), ct.tf([1, 1], [0.5, 1]), delay_s=0.05, name="x")
    path = tmp_path / "d.json"
    d.to_file(path)
    again = LoopDesign.from_file(path)
    assert again == d
    assert analyze_loop(again).delay_margin_s == analyze_loop(d).delay_margin_s


def test_state_space_parts_are_accepted():
    g = ct.tf([1], [1, 3, 3, 1])
    a = analyze_loop(LoopDesign(ct.ss(g), 2.0))
    assert a.gain_margin == pytest.approx(4.0, rel=1e-8)


def _mimo():
    return ct.ss(np.eye(2) * -1, np.eye(2), np.eye(2), np.zeros((2, 2)))


BAD_DESIGNS = [
    (lambda: LoopDesign(_mimo()), MIMOError, "SISO"),
    (lambda: LoopDesign(ct.tf([1, 0, 0], [1, 1])), ImproperSystemError, "improper"),
    (lambda: LoopDesign(ct.tf([1], [1, 1]), ct.tf([1, 1, 1], [1])), ImproperSystemError, "improper"),
    (lambda: LoopDesign(ct.tf([1], [1, 1]), delay_s=-0.1), DelayError, "delay_s"),
    (lambda: LoopDesign(ct.tf([1], [1, 1]), delay_s=float("nan")), DelayError, "delay_s"),
    (lambda: LoopDesign(ct.tf([1], [1, 1]), delay_s=float("inf")), DelayError, "delay_s"),
    (lambda: LoopDesign(([], [1, 1])), ControlDesignError, "plant.num"),
    (lambda: LoopDesign(([1], [0, 0])), ControlDesignError, "identically zero"),
    (lambda: LoopDesign(([1], [1, float("nan")])), ControlDesignError, "finite"),
    (lambda: LoopDesign(([1], [[1, 2], [3, 4]])), ControlDesignError, "1-D"),
    (lambda: LoopDesign("not a system"), ControlDesignError, "TransferFunction"),
    (lambda: analyze_loop(LoopDesign(ct.tf([1], [1, 0, 4]))), ControlDesignError, "imaginary axis"),
    (lambda: analyze_loop("design"), ControlDesignError, "LoopDesign"),
]


@pytest.mark.parametrize(("make", "error", "match"), BAD_DESIGNS)
def test_bad_designs(make, error, match):
    with pytest.raises(error, match=match):
        make()


BAD_FILES = [
    ({"delay_s": 0.1}, SceneFileError, "plant"),
    ({"plant": {"num": [1]}}, SceneFileError, "'num' and 'den'"),
    ({"plant": {"num": [1], "den": "1 1"}}, ControlDesignError, "plant.den"),
    ({"plant": {"num": [1], "den": [1, 1]}, "delay_s": -1}, DelayError, "delay_s"),
    ({"plant": {"num": [1], "den": [1, 1]}, "gain": 3}, SceneFileError, "unknown field"),
    ({"plant": {"num": [1], "den": [1, 1]}, "schema": "other/2"}, SceneFileError, "schema"),
    ({"plant": {"num": [1], "den": []}}, ControlDesignError, "plant.den"),
]


@pytest.mark.parametrize(("doc", "error", "match"), BAD_FILES)
def test_bad_design_files(tmp_path, doc, error, match):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(error, match=match):
        LoopDesign.from_file(path)


def test_malformed_json_file(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(SceneFileError, match="not valid JSON"):
        LoopDesign.from_file(path)


def test_cancellation_at_the_origin_is_a_closed_loop_root_at_zero_for_every_delay():
    # N(0) = D(0) = 0: chi(0) = 0 whatever the delay, so the loop is never asymptotically stable
    d = LoopDesign(ct.tf([2.0, 0.0], [1.0, 0.5, 1.0, 0.0]))
    a = analyze_loop(d, allow_unstable=True)
    assert not a.stable_at_zero_delay
    # the root fixed at s = 0 counts as unstable (closed RHP): one root with Re s >= 0 at tau = 0;
    # the reduced loop s^2 + 0.5 s + 1 + 2 e^{-s tau} gains a pair at its first switch (0.258 s)
    assert a.rhp_root_count(0.0) == 1 and a.rhp_root_count(0.1) == 1 and not a.is_stable(0.1)
    assert a.rhp_root_count(0.7) == 3 and not a.is_stable(0.7)


def test_frequency_response_has_no_spurious_overflow():
    # a gain of 1e300 overflowed N(jw) and D(jw) separately: inf/inf = NaN (reliability corpus)
    import warnings

    from onnverify.ortsf import LoopDesign

    w = np.logspace(-3, 8, 23)
    big = LoopDesign.from_dict({"schema": "onnverify.design/1", "plant": {"num": [1e300], "den": [1.0, 2.0, 1.0]},
                                "controller": {"num": [1.0], "den": [1.0]}, "delay_s": 0.1})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        resp = big.frequency_response(w)
    assert np.all(np.isfinite(resp))
    ref = 1e300 / (1j * w + 1.0) ** 2 * np.exp(-1j * w * 0.1)
    assert np.allclose(resp, ref, rtol=1e-12, atol=0)
    mid = LoopDesign.from_dict({"schema": "onnverify.design/1", "plant": {"num": [2.0, 1.0], "den": [1.0, 3.0, 2.0]},
                                "controller": {"num": [3.0], "den": [0.5, 1.0]}, "delay_s": 0.0})
    s = 1j * w
    ref2 = np.polyval([6.0, 3.0], s) / np.polyval(np.polymul([1.0, 3.0, 2.0], [0.5, 1.0]), s)
    assert np.allclose(mid.frequency_response(w), ref2, rtol=1e-12, atol=0)
