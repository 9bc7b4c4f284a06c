"""Heavy optional dependencies are imported on first use, not by ``import onnverify.ortsf``.

python-control imports ``matplotlib.pyplot`` (and scipy.signal/stats) at import time, which
made ``import onnverify.ortsf`` take about 2 s. Each check runs in a fresh interpreter, so what
another test imported earlier cannot hide a module-level import; no timing is asserted (the
times are measured by ``benchmarks/bench_import_time.py``).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("control", "flint", "matplotlib", "matplotlib.pyplot", "scipy.signal", "scipy.optimize", "scipy.stats")


def _loaded_after(statement: str) -> list[str]:
    code = f"import json, sys\n{statement}\nprint(json.dumps(sorted(m for m in {list(HEAVY)!r} if m in sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, f"{statement!r} failed in a fresh interpreter:\n{out.stderr[-2000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    "statement",
    [
        "import onnverify.ortsf",
        "from onnverify.ortsf import LoopDesign, analyze_loop, stability_chart, SmithPredictor, LoopAnalysis",
        "import onnverify, solvers, certificates",
    ],
)
def test_import_does_not_load_heavy_modules(statement: str) -> None:
    loaded = _loaded_after(statement)
    assert loaded == [], f"{statement!r} imported {loaded} at import time; import them inside the functions that use them"


def test_the_exact_analysis_still_works_without_python_control_imported_first() -> None:
    # a design from (num, den) lists is analysed; python-control is loaded on demand inside
    statement = (
        "from onnverify.ortsf import LoopDesign, analyze_loop\n"
        "a = analyze_loop(LoopDesign(plant=([1.0], [1.0, 1.0, 0.0]), controller=2.0, delay_s=0.1))\n"
        "assert a.stable and 0.0 < a.delay_margin_s < 1.0, a"
    )
    loaded = _loaded_after(statement)
    assert "control" in loaded  # the design's parts are python-control TransferFunctions
