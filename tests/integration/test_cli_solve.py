"""``onnverify solve`` and ``onnverify example`` end to end, and the per-program example scripts."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import pytest

from onnverify.cli import main

ROOT = Path(__file__).resolve().parents[2]
TABLETOP = str(ROOT / "examples" / "scenes" / "tabletop.json")
SENSORS = str(ROOT / "examples" / "scenes" / "sensor_network.json")


@pytest.mark.parametrize("program", ["projection", "consensus", "connection", "penalty", "hierarchy"])
def test_solve_every_program_structured(program, capsys):
    assert main(["solve", TABLETOP, "--program", program]) == 0
    out = capsys.readouterr().out
    assert "status:    accurate" in out and "objective:" in out and "residuals:" in out


@pytest.mark.backend("direct")
def test_solve_with_a_backend_writes_json(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["solve", SENSORS, "--program", "connection", "--backend", "direct",
                 "--tolerance", "high", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["accurate"] is True and len(doc["f"]) == 5 and doc["backend"] == "direct"
    assert "accurate (OPTIMAL)" in capsys.readouterr().out


@pytest.mark.backend("osqp")
def test_exit_code_is_1_when_the_answer_is_inaccurate(monkeypatch, capsys):
    # OSQP stopped after one iteration cannot meet the high tier: the CLI must say so.
    import onnverify as ov

    original = ov.solve
    monkeypatch.setattr(ov, "solve", lambda program, backend="direct", **kw: original(
        program, backend=backend, max_iter=1, **kw))
    assert main(["solve", TABLETOP, "--program", "consensus", "--backend", "osqp", "--tolerance", "high"]) == 1
    assert "status:    inaccurate" in capsys.readouterr().out


def test_penalty_rho_and_norm(capsys):
    assert main(["solve", TABLETOP, "--program", "penalty", "--rho", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "rho = 0.1" in out and "violation" in out


@pytest.mark.backend("osqp")
def test_l1_penalty_defaults_to_a_qp_backend(capsys):
    assert main(["solve", TABLETOP, "--program", "penalty", "--norm", "l1"]) == 0
    out = capsys.readouterr().out
    assert "backend:   osqp" in out and "norm l1" in out


@pytest.mark.parametrize("argv, message", [
    (["solve", "/no/such/scene.json", "--program", "projection"], "no such scene file"),
    (["solve", TABLETOP, "--program", "projection", "--rho", "2"], "--rho: only used with --program penalty"),
    (["solve", TABLETOP, "--program", "projection", "--tolerance", "tight"], "--tolerance: expected low, default or high"),
    (["solve", TABLETOP, "--program", "penalty", "--backend", "osqp"], "cannot solve the l2 exact penalty"),
    (["example", "tabletp"], "did you mean 'tabletop'"),
])
def test_errors_are_clean_messages(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_bad_scene_file_names_the_json_path(tmp_path, capsys):
    doc = json.loads(Path(TABLETOP).read_text())
    doc["edges"][3]["offset"] = [0.0, 1.0]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main(["solve", str(bad), "--program", "projection"]) == 2
    assert "edges[3].offset: expected 8 numbers, got 2" in capsys.readouterr().err


def test_example_writes_the_bundled_scene(tmp_path, capsys):
    assert main(["example"]) == 0
    listed = capsys.readouterr().out.split()
    assert {"tabletop", "sensor_network"} <= set(listed)
    out = tmp_path / "t.json"
    assert main(["example", "tabletop", "--out", str(out)]) == 0
    assert out.read_text() == Path(TABLETOP).read_text()
    assert main(["solve", str(out), "--program", "projection"]) == 0


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "examples").glob("program_*.py")))
def test_example_scripts_run(script, capsys):
    runpy.run_path(str(ROOT / "examples" / script), run_name="__main__")
    out = capsys.readouterr().out
    assert "accurate" in out or "converged: True" in out


@pytest.mark.parametrize("folder", ["scenes", "designs"])
def test_bundled_copies_match_the_examples(folder):
    source = ROOT / "examples" / folder
    bundled = ROOT / "onnverify" / "data" / folder
    for path in sorted(source.glob("*.json")):
        copy = bundled / path.name
        assert copy.exists() and copy.read_text() == path.read_text(), (
            f"onnverify/data/{folder}/{path.name} is stale: copy examples/{folder}/*.json into "
            f"onnverify/data/{folder}/ (onnverify example serves the bundled copies)")
