"""The bundled ORTSF designs load and reproduce their documented known answers; the example
scripts run."""

from __future__ import annotations

import math
import runpy
import sys
from pathlib import Path

import pytest

from onnverify.ortsf import LoopDesign, analyze_loop

ROOT = Path(__file__).resolve().parents[2]


def test_known_answer_design_files():
    a = analyze_loop(LoopDesign.from_file(ROOT / "examples/designs/integrator_lag.json"))
    assert a.delay_margin_s == pytest.approx(1.1506, abs=1e-4) and math.isinf(a.gain_margin)
    b = analyze_loop(LoopDesign.from_file(ROOT / "examples/designs/third_order_gain2.json"))
    assert b.gain_margin == pytest.approx(4.0, abs=1e-9) and b.delay_margin_s == pytest.approx(1.5394, abs=1e-4)


def test_servo_design_is_stable_with_its_delay():
    d = LoopDesign.from_file(ROOT / "examples/designs/servo_delay.json")
    a = analyze_loop(d)
    assert a.stable and a.delay_s == 0.02 and a.delay_margin_s > 4 * d.delay_s and a.phase_margin_deg > 45


def test_example_scripts_run(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["ortsf_servo.py"])
    runpy.run_path(str(ROOT / "examples/ortsf_servo.py"), run_name="__main__")
    assert "exact delay margin" in capsys.readouterr().out
    out = tmp_path / "maps.png"
    monkeypatch.setattr(sys, "argv", ["ortsf_phase_margin_map.py", "--out", str(out), "--size", "6"])
    runpy.run_path(str(ROOT / "examples/ortsf_phase_margin_map.py"), run_name="__main__")
    assert out.stat().st_size > 0
