"""ORTSF: delay-aware loops analysed exactly (section "ORTSF Design").

``LoopDesign`` holds plant, controller, compensator and delay; :func:`analyze_loop` computes
every gain crossover, the phase margins, the exact delay margin and stability with the delay
kept exact; :func:`stability_chart` gives the exact closed-loop root count over every delay
(the stability switches); :mod:`onnverify.ortsf.confirm` confirms verdicts (and the chart) by Pade poles and by
simulation with an exact delay line; :mod:`onnverify.ortsf.maps` sweeps delay x design grids;
:mod:`onnverify.ortsf.integrated` runs the per-frame ONN + ORTSF loop (alg:integrated).
"""

from __future__ import annotations

import importlib
from typing import Any

from onnverify.ortsf.analysis import LoopAnalysis, analyze_loop, closed_loop_poles
from onnverify.ortsf.chart import DelayInterval, DelaySwitch, StabilityChart, stability_chart
from onnverify.ortsf.compensators import (
    LeadLag,
    ModifiedSmithPredictor,
    Realizability,
    SmithPredictor,
    design_lead,
    lead_lag,
    ortsf_compensator,
    paper_lead_comp,
)
from onnverify.ortsf.confirm import (
    ChartConfirmation,
    ChartPoint,
    PadeConfirmation,
    SimulationResult,
    confirm_chart,
    pade_closed_loop_poles,
    simulate_loop,
)
from onnverify.ortsf.design import DESIGN_SCHEMA, LoopDesign, load_design
from onnverify.ortsf.predictor import FiniteDifferencePredictor

_LAZY = {
    "PhaseMarginMap": "onnverify.ortsf.maps",
    "phase_margin_map": "onnverify.ortsf.maps",
    "plot_phase_margin_map": "onnverify.ortsf.maps",
    "IntegratedLoop": "onnverify.ortsf.integrated",
    "IntegratedRun": "onnverify.ortsf.integrated",
    "run_integrated": "onnverify.ortsf.integrated",
}

__all__ = sorted(
    [
        "ChartConfirmation",
        "ChartPoint",
        "DESIGN_SCHEMA",
        "DelayInterval",
        "DelaySwitch",
        "FiniteDifferencePredictor",
        "LeadLag",
        "LoopAnalysis",
        "LoopDesign",
        "ModifiedSmithPredictor",
        "PadeConfirmation",
        "Realizability",
        "SimulationResult",
        "SmithPredictor",
        "StabilityChart",
        "analyze_loop",
        "closed_loop_poles",
        "confirm_chart",
        "design_lead",
        "lead_lag",
        "load_design",
        "ortsf_compensator",
        "pade_closed_loop_poles",
        "paper_lead_comp",
        "simulate_loop",
        "stability_chart",
        *_LAZY,
    ]
)


def __getattr__(name: str) -> Any:
    try:
        module = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'onnverify.ortsf' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
