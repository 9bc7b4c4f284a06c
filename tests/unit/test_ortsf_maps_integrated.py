"""Phase-margin maps (three methods) and the integrated ONN + ORTSF loop."""

from __future__ import annotations

import math
from pathlib import Path

import control as ct
import matplotlib
import numpy as np
import pytest

from onnverify.errors import DelayError, InvalidValueError
from onnverify.ortsf import LoopDesign, analyze_loop
from onnverify.ortsf.integrated import IntegratedLoop, run_integrated
from onnverify.ortsf.maps import phase_margin_map, plot_phase_margin_map

matplotlib.use("Agg")
ROOT = Path(__file__).resolve().parents[2]


def test_direct_map_falls_as_360_fc_dt_and_flips_at_the_delay_margin():
    d = LoopDesign(ct.tf([1], [1, 1, 0]))
    delays = np.linspace(0.0, 2.0, 9)
    m = phase_margin_map(d, delays_s=delays, values=[0.7862, 1.2], method="direct")
    for i, w_target in enumerate(m.values):
        k = 1 / abs(complex(d.frequency_response(w_target, delay_s=0)))
        a = analyze_loop(LoopDesign(d.plant, k))
        wc = a.gain_crossovers_rad_s[0]
        assert wc == pytest.approx(w_target, rel=1e-9)
        expected = a.design_phase_margins_deg[0] - 360 * (wc / (2 * math.pi)) * delays
        assert np.allclose(m.phase_margin_deg[i], expected, atol=1e-8)
        assert np.array_equal(m.stable[i], delays < a.delay_margin_s)


def test_ortsf_map_uses_the_algorithm_compensator_and_k_c_sweep():
    d = LoopDesign(ct.tf([1], [1, 3, 3, 1]), 2.0)
    m = phase_margin_map(d, delays_s=[0.0, 0.3], values=[1.0, 4.0], parameter="k_c", method="ortsf")
    a0 = analyze_loop(d)
    assert m.phase_margin_deg[0, 0] == pytest.approx(a0.phase_margin_deg)  # K_c = 1: no compensation
    comp = ct.tf([0.3, 1], [0.3 / 4.0, 1])
    assert m.phase_margin_deg[1, 1] == pytest.approx(analyze_loop(LoopDesign(d.plant, 2.0, comp, delay_s=0.3)).phase_margin_deg)


def test_smith_map_with_perfect_model_is_stable_at_every_delay():
    d = LoopDesign(ct.tf([1], [1, 3, 3, 1]), 2.0)
    m = phase_margin_map(d, delays_s=[0.0, 1.0, 3.0, 6.0], values=[0.5], method="smith")
    assert m.stable.all()
    direct = phase_margin_map(d, delays_s=[6.0], values=[0.5], method="direct")
    assert not direct.stable.all()


def test_numeric_quasi_polynomial_count_agrees_with_the_exact_nyquist_count():
    # a Smith predictor with a zero model is the plain controller: the two-delay count must
    # reproduce the exact single-delay analysis on both sides of the delay margin
    from onnverify.ortsf import SmithPredictor
    from onnverify.ortsf._internal.quasi import rhp_count_numeric

    plant, k = ct.tf([1], [1, 3, 3, 1]), 2.0
    a = analyze_loop(LoopDesign(plant, k))
    sp = SmithPredictor(k, ct.tf([0.0], [1.0]), 0.5)
    for f in (0.5, 0.97, 1.03, 2.0, 5.0):
        dt = f * a.delay_margin_s
        assert rhp_count_numeric(sp.characteristic_terms(plant, dt)) == a.rhp_root_count(dt)


def test_smith_predictor_around_an_integrating_plant_is_not_asymptotically_stable():
    d = LoopDesign(ct.tf([1], [1, 1, 0]))
    m = phase_margin_map(d, delays_s=[0.5], values=[0.5], method="smith")
    assert not m.stable.any()  # the model's integrator is a closed-loop pole at s = 0


def test_map_artifact_and_plot():
    d = LoopDesign(ct.tf([1], [1, 1, 0]))
    m = phase_margin_map(d, delays_s=np.linspace(0, 1.5, 6), values=[0.5, 0.8, 1.1], method="direct")
    art = m.to_artifact()
    assert art["type"] == "heatmap" and len(art["values"]) == 3 and len(art["values"][0]) == 6
    assert art["contour_level"] == 20.0
    fig = plot_phase_margin_map(m)
    assert fig.axes


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"method": "pid"}, "method"), ({"parameter": "k_c", "method": "direct"}, "k_c"), ({"values": [-1.0]}, "values"),
     ({"delays_s": [-0.1]}, "delays_s")],
)
def test_map_bad_inputs(kw, match):
    args = {"delays_s": [0.1], "values": [1.0], **kw}
    with pytest.raises((InvalidValueError, DelayError), match=match):
        phase_margin_map(LoopDesign(ct.tf([1], [1, 1, 0])), **args)


def test_integrated_loop_tracks_the_predicted_reference_and_checks_constraints():
    from onnverify.scene import Scene

    design = LoopDesign.from_file(ROOT / "examples/designs/servo_delay.json")
    scene = Scene.from_file(ROOT / "examples/scenes/tabletop.json")
    ramp = [scene.replace_states(scene.states + 0.01 * k) for k in range(300)]
    run = run_integrated(IntegratedLoop(design, 0.01, context_every=100), ramp)
    assert run.phase_margin_ok and run.max_constraint_residual < 1e-10
    # on a linear trace the predictor is exact: r(t) = mean state at t + delta
    r = np.asarray(run.reference)
    first = float(np.mean(scene.states[:, 0]))
    k = np.arange(1, 300)
    assert np.allclose(r[1:], first + 0.01 * k + 0.01 * 2, atol=1e-12)
    # the servo follows the ramp with a bounded lag
    assert abs(run.output[-1] - run.reference[-1]) < 0.2
    assert len(run.context_distances) == 3 and all(d < 1e-9 for _, d in run.context_distances)
    assert len(run.latency_s) == 300 and run.latency_median_s > 0


def test_integrated_loop_needs_whole_frames_of_delay():
    design = LoopDesign(ct.tf([1], [1, 1]), delay_s=0.015)
    with pytest.raises(DelayError, match="whole number of frames"):
        IntegratedLoop(design, 0.01)
