"""Compensators (eq:lead_comp, alg:ortsf, design_lead, Smith predictors) and the predictor."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from onnverify.errors import ControlDesignError, InvalidValueError, ShapeError
from onnverify.ortsf import (
    FiniteDifferencePredictor,
    LoopDesign,
    ModifiedSmithPredictor,
    SmithPredictor,
    analyze_loop,
    design_lead,
    ortsf_compensator,
    paper_lead_comp,
)


def test_paper_lead_comp_in_its_stated_range_lags():
    c = paper_lead_comp(1.2, 0.5, 0.1)
    assert c.kind == "lag" and not c.is_lead
    w = np.logspace(-2, 3, 50)
    assert np.all(c.phase_deg(w) < 0)
    assert c.extreme_phase_deg == pytest.approx(-math.degrees(math.asin(1 / 3)))


def test_ortsf_compensator_is_a_lead_for_kc_above_one():
    c = ortsf_compensator(0.05, 4.0)
    assert c.kind == "lead" and c.high_frequency_gain == pytest.approx(4.0)
    assert c.extreme_phase_deg == pytest.approx(math.degrees(math.asin(3 / 5)))
    assert ortsf_compensator(0.05, 0.5).kind == "lag"


def test_design_lead_adds_the_asked_phase_at_the_crossover_with_unit_gain():
    c = design_lead(40.0, 10.0)
    assert c.phase_deg(10.0) == pytest.approx(40.0, abs=1e-10)
    assert abs(complex(c(1j * 10.0))) == pytest.approx(1.0, rel=1e-12)
    assert c.extreme_phase_frequency_rad_s == pytest.approx(10.0)


def test_lead_restores_phase_margin_at_unchanged_crossover():
    plant = ct.tf([1], [1, 1, 0])
    base = analyze_loop(LoopDesign(plant))
    w = base.gain_crossovers_rad_s[0]
    comp = design_lead(20.0, w).transfer_function
    a = analyze_loop(LoopDesign(plant, 1.0, comp))
    assert a.gain_crossovers_rad_s[0] == pytest.approx(w, rel=1e-10)
    assert a.design_phase_margins_deg[0] == pytest.approx(base.design_phase_margins_deg[0] + 20.0, abs=1e-8)


def test_smith_predictor_with_perfect_model_has_the_delay_free_characteristic():
    g, c, dt = ct.tf([1], [1, 1]), ct.tf([2, 1], [1, 0]), 0.7
    sp = SmithPredictor(c, g, dt)
    w = np.logspace(-2, 2, 40)
    L = sp.loop_response(g, dt, w)
    lc = (np.polyval(c.num[0][0], 1j * w) / np.polyval(c.den[0][0], 1j * w)) * (1 / (1j * w + 1))
    # closed loop T = L/(1+L) equals the delay-free T0 e^{-jw dt}
    assert np.allclose(L / (1 + L), lc / (1 + lc) * np.exp(-1j * w * dt), atol=1e-10)


def test_modified_smith_predictor_is_improper_and_non_causal():
    g = ct.tf([1], [1, 1])
    m = ModifiedSmithPredictor(g, g, 0.1, 0.1)
    r = m.realizability()
    assert not r.proper and not r.causal and r.relative_degree == -1 and r.advance_s == 0.1
    w = np.array([1.0, 10.0, 100.0])
    assert np.allclose(m.frequency_response(w), (1j * w + 1) * np.exp(1j * w * 0.1))
    assert ModifiedSmithPredictor(ct.tf([1, 2], [1, 1]), ct.tf([1, 2], [1, 1]), 0.0, 0.0).realizability().realizable


BAD = [
    (lambda: paper_lead_comp(1.0, 1.5, 0.1), ControlDesignError, "alpha"),
    (lambda: paper_lead_comp(1.0, 0.0, 0.1), ControlDesignError, "alpha"),
    (lambda: paper_lead_comp(1.0, 0.5, 0.0), ControlDesignError, "time_constant_s"),
    (lambda: paper_lead_comp(1.0, 0.5, -1.0), ControlDesignError, "time_constant_s"),
    (lambda: ortsf_compensator(0.0, 2.0), ControlDesignError, "tau_d_s"),
    (lambda: ortsf_compensator(0.1, -2.0), ControlDesignError, "k_c"),
    (lambda: ortsf_compensator(0.1, float("nan")), InvalidValueError, "k_c"),
    (lambda: design_lead(95.0, 1.0), ControlDesignError, "phase_deg"),
    (lambda: design_lead(30.0, 0.0), ControlDesignError, "crossover_rad_s"),
    (lambda: SmithPredictor(1.0, ct.tf([1], [1, 1]), -0.1), ControlDesignError, "model_delay_s"),
    (lambda: FiniteDifferencePredictor(0.1, 0.0), ControlDesignError, "history_s"),
    (lambda: FiniteDifferencePredictor(-0.1, 0.1), ControlDesignError, "horizon_s"),
    (lambda: FiniteDifferencePredictor(0.1, 0.1).predict([1, 2], [1]), ShapeError, "previous"),
    (lambda: FiniteDifferencePredictor(0.1, 0.1).predict([1, float("nan")], [1, 2]), InvalidValueError, "NaN"),
    (lambda: FiniteDifferencePredictor(0.1, 0.1).lipschitz_constant(norm="l7"), InvalidValueError, "norm"),
]


@pytest.mark.parametrize(("make", "error", "match"), BAD)
def test_bad_inputs(make, error, match):
    with pytest.raises(error, match=match):
        make()


def test_predictor_formula_and_trace():
    p = FiniteDifferencePredictor(horizon_s=0.02, history_s=0.1)
    assert np.allclose(p.predict([1.0, 2.0], [0.5, 2.5]), [1.1, 1.9])
    t = np.arange(0, 1.0001, 0.05)
    states = np.stack([3 * t, t**2], axis=1)
    pred = p.predict_trace(t, states)
    assert pred[0] == pytest.approx(3 * 1.02)  # exact on linear traces
    with pytest.raises(InvalidValueError, match="no sample"):
        FiniteDifferencePredictor(0.02, 0.07).predict_trace(t, states)


@pytest.mark.parametrize("norm", ["euclidean", "max", "current"])
def test_predictor_lipschitz_constant_is_attained(norm):
    p = FiniteDifferencePredictor(horizon_s=0.05, history_s=0.02)
    h1, h2 = p.attaining_histories(shape=(3,), norm=norm)
    ratio = np.linalg.norm(p.predict(*h1) - p.predict(*h2)) / p.history_distance(h1, h2, norm=norm)
    assert ratio == pytest.approx(p.lipschitz_constant(norm=norm), rel=1e-12)


def test_predictor_on_scenes_predicts_states_and_signal():
    from pathlib import Path

    from onnverify.scene import Scene

    scene = Scene.from_file(Path(__file__).resolve().parents[2] / "examples/scenes/tabletop.json")
    later = scene.replace_states(scene.states + 0.5).replace_signal(scene.x_hat + 1.0)
    p = FiniteDifferencePredictor(horizon_s=0.05, history_s=0.1)
    pred = p.predict_scene(later, scene)
    assert np.allclose(pred.states, scene.states + 0.75) and np.allclose(pred.x_hat, scene.x_hat + 1.5)
    assert pred.node_ids == scene.node_ids
