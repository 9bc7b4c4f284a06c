"""The issue-16 examples run (small settings): the learned CPL weights lower the loss and beat
unit weights; the tuned lead reaches its phase margin target by the exact analysis (issue 16)."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"_example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("framework", ["torch", "jax"])
def test_learn_edge_weights_lowers_the_loss_and_writes_the_curve(framework, tmp_path):
    if os.environ.get("CI") != "true":
        pytest.importorskip(framework, reason=f"{framework} is not installed: pip install 'onnverify[{framework}]'")
    ex = _load("learn_edge_weights")
    out = tmp_path / "curve.png"
    r = ex.run(framework=framework, steps=25, n_frames=16, out=out)
    assert r["train_loss"][-1] < 0.5 * r["train_loss"][0]
    assert r["test_mse_learned"] < r["test_mse_unit_weights"] < r["test_mse_raw"]
    noisy = r["sigma"] > 0.5
    assert r["weights"][noisy].mean() < r["weights"][~noisy].mean()  # noisier sensors weigh less
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"


def test_tune_lead_reaches_the_phase_margin_target_by_the_exact_analysis():
    ex = _load("tune_lead_phase_margin")
    r = ex.run(target_deg=45.0, crossover_rad_s=2.0, delay_s=0.1)
    assert r["before_phase_margin_deg"] < 30.0
    assert r["phase_margin_deg"] == pytest.approx(45.0, abs=1e-6)  # analyze_loop on the tuned loop
    assert r["crossover_rad_s"] == pytest.approx((2.0,), rel=1e-6)
    assert r["stable"] and r["history"][-1][0] < 1e-8 * r["history"][0][0]
