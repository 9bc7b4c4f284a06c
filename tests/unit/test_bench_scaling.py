"""benchmarks/bench_scaling.py (the docs' scaling page) at two tiny sizes: every operation is
measured and judged accurate, a run over its limit is recorded and its larger sizes skipped, the
figures are PNGs, the exponents finite, and ``--from-json`` re-renders the same page.

The scene operations run in this process through the script's own ``child`` (one fresh process
per operation would cost about a second each here); the CPL and certify go through real child
processes, so that the protocol and the kill at the time limit are tested too. Nothing is timed.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("_bench_scaling_under_test", ROOT / "benchmarks" / "bench_scaling.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def run(bench, tmp_path_factory):
    out = tmp_path_factory.mktemp("scaling")
    real = {"cpl", "certify"}

    def runner(task, **limits):
        if task["op"] in real:
            return bench.run_child(task, **limits)
        return bench.classify(bench.child(task))

    # certify at 100 edges takes seconds: a 0.5 s limit must stop it and skip the next size
    paths = bench.main(["--sizes", "200", "400", "--certify-sizes", "100", "150", "--certify-time-limit-s", "0.5",
                        "--repeats", "1", "--out", str(out)], runner=runner)
    return out, paths, json.loads((out / "data" / "scaling.json").read_text())


def test_every_operation_runs_at_both_sizes_and_is_judged_accurate(bench, run):
    _, _, data = run
    ops = {op: [r for r in data["runs"] if r["op"] == op] for op in bench.OPS}
    for op in bench.SCENE_OPS:
        assert [r["target"] for r in ops[op]] == [200, 400], op
        for r in ops[op]:
            assert r["status"] == "ok" and r["accurate"] is True, (op, r)
            assert r["wall_s"] > 0 and r["cpu_s"] >= 0 and r["op_mb"] >= 0 and r["child_peak_rss_mb"] > 0, r
            assert r["check"], r
            assert r["edges"] == data["sizes"][str(r["target"])]["edges"]
    for r in ops["cpl"] + ops["consensus"] + ops["ccl"]:
        assert r["details"]["backend"] and r["details"]["residuals"], r
    assert all(r["details"]["bars"][0] == r["nodes"] for r in ops["ph"])


def test_certify_over_its_limit_is_recorded_and_its_larger_size_skipped(run):
    _, _, data = run
    first, second = [r for r in data["runs"] if r["op"] == "certify"]
    assert first["status"] == "time limit" and first["limit"] == 0.5, first
    assert second["status"] == "skipped" and "time limit at" in second["reason"], second


def test_the_machine_and_the_load_are_recorded(run):
    _, _, data = run
    m = data["machine"]
    for key in ("cpu", "cores", "ram_gib", "python", "numpy", "scipy", "commit"):
        assert m[key], key
    assert m["factorization"] in ("cholmod", "qdldl")
    assert all(r["load_before"] >= 0 and r["load_after"] >= 0 for r in data["runs"] if r["status"] != "skipped")


def test_figures_are_pngs_and_the_exponents_finite(bench, run):
    out, paths, data = run
    for name in ("scaling_time.png", "scaling_memory.png"):
        assert (out / "figures" / name).read_bytes()[:8] == PNG, name
    for op in bench.SCENE_OPS:
        s = data["slopes"][op]
        assert s["sizes"] == 2 and math.isfinite(s["time"]) and math.isfinite(s["memory"]), (op, s)
    assert data["slopes"]["certify"]["time"] is None  # no size ran to the end: no exponent made up
    assert bench.slope([1e3, 1e4, 1e5], [2.0, 20.0, 200.0]) == pytest.approx(1.0)
    assert bench.slope([1e3, 1e4], [1.0, 100.0]) == pytest.approx(2.0)
    assert bench.slope([1e3], [1.0]) is None


def test_the_page_and_its_rerender_from_json(bench, run, tmp_path):
    out, _, data = run
    text = (out / "scaling.md").read_text()
    for label in bench.OPS.values():
        assert label in text
    assert "figures/scaling_time.png" in text and "figures/scaling_memory.png" in text
    assert data["machine"]["cpu"] in text and "--from-json" in text
    assert "time limit" in text and "skipped" in text
    bench.main(["--from-json", str(out / "data" / "scaling.json"), "--out", str(tmp_path)])
    assert (tmp_path / "scaling.md").read_text() == text
    assert (tmp_path / "figures" / "scaling_time.png").read_bytes()[:8] == PNG
