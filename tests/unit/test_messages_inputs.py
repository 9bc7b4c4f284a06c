"""Issue 14, "tracebacks and unclear messages": each bad input below is a named error from
:mod:`onnverify.errors` that names the JSON path (or the CLI option) -- never a traceback,
never a silent cast, never a warning on the console."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import onnverify as ov
from onnverify.cli import main
from onnverify.errors import (
    ControlDesignError, InvalidValueError, OnnverifyError, OutputPathError, SceneError, SceneFileError,
)
from onnverify.ortsf.design import LoopDesign
from onnverify.scene_io import scene_from_dict

ROOT = Path(__file__).resolve().parents[2]
TABLETOP = ROOT / "examples" / "scenes" / "tabletop.json"
SERVO = ROOT / "examples" / "designs" / "servo_delay.json"


def _tabletop():
    return json.loads(TABLETOP.read_text())


# -- a bool is not a number; metadata must be an object ----------------------------------------
def test_version_true_is_rejected():
    doc = _tabletop()
    doc["version"] = True
    with pytest.raises(SceneFileError, match=r"^version: expected 1, got a boolean$") as info:
        scene_from_dict(doc)
    assert info.value.field == "version"


@pytest.mark.parametrize("field", ["state_dim"])
def test_state_dim_bool_is_rejected(field):
    doc = _tabletop()
    doc[field] = True
    with pytest.raises(SceneFileError, match=r"^state_dim: expected an integer >= 1, got a boolean$"):
        scene_from_dict(doc)


def test_string_metadata_is_rejected_in_scene_and_design():
    doc = _tabletop()
    doc["metadata"] = "notes"
    with pytest.raises(SceneFileError, match=r"^metadata: expected an object, got the string 'notes'$"):
        scene_from_dict(doc)
    design = json.loads(SERVO.read_text())
    design["metadata"] = "notes"
    with pytest.raises(SceneFileError, match=r"^metadata: expected an object, got str$"):
        LoopDesign.from_dict(design)


# -- complex arrays through the Python API ---------------------------------------------------
@pytest.mark.parametrize("kwargs, field", [
    (dict(states=np.array([[1 + 1j], [2.0]])), "states"),
    (dict(states=[[1j], [2.0]]), "states"),
    (dict(states=[[1.0], [2.0]], x_hat=np.array([0.5 + 0j])), "x_hat"),
    (dict(states=[[1.0], [2.0]], transforms=[np.eye(1, dtype=complex)]), "transforms"),
    (dict(states=[[1.0], [2.0]], edge_weights=[1 + 0j]), "edge_weights"),
])
def test_complex_scene_arrays_are_named_errors(kwargs, field):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning on the way
        with pytest.raises(InvalidValueError, match=rf"^{field}: expected real numbers, got complex values") as info:
            ov.Scene(node_ids=("a", "b"), edges=[("a", "b")], **kwargs)
    assert info.value.field == field


@pytest.mark.parametrize("plant, field", [
    (([1j], [1.0, 1.0]), "plant.num"),
    (([1.0], np.array([1.0, 2.0 + 0j])), "plant.den"),
])
def test_complex_design_coefficients_are_named_errors(plant, field):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ControlDesignError, match=rf"^{field}: expected real numbers, got complex values"):
            LoopDesign(plant=plant)


# -- internal QP fields mapped back to the scene's -------------------------------------------
@pytest.mark.parametrize("build", ["build_projection", "build_consensus", "build_penalty"])
def test_overflowing_signal_names_the_edge_not_q(build):
    doc = _tabletop()
    doc["edges"][2]["signal"] = 1e300
    scene = scene_from_dict(doc)
    args = (scene, 1.0) if build == "build_penalty" else (scene,)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(InvalidValueError, match=r"^edges\[2\]\.signal: ") as info:
            getattr(ov, build)(*args)
    assert info.value.field == "edges[2].signal"
    assert "q:" not in str(info.value)


def test_overflowing_offset_names_the_edge():
    doc = _tabletop()
    d = len(doc["edges"][2]["offset"])
    doc["edges"][2]["offset"] = [1e300] * d
    doc["edges"][2]["weight"] = 1e10
    scene = scene_from_dict(doc)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(InvalidValueError, match=r"^edges\[2\]\.offset: weight\*offset overflows"):
            ov.build_connection(scene)


# -- onnverify solve: edgeless scenes and --json paths ---------------------------------------
@pytest.fixture
def one_node(tmp_path):
    path = tmp_path / "one.json"
    path.write_text(json.dumps({"format": "onnverify-scene", "version": 1,
                                "nodes": [{"id": "a", "state": [1.0]}], "edges": []}))
    return str(path)


@pytest.mark.parametrize("program", ["projection", "consensus", "penalty"])
def test_single_node_scene_needs_an_edge(one_node, program, capsys):
    with pytest.raises(SceneError, match=rf"edges: the scene has 1 node\(s\) and no edges; --program {program}"):
        from onnverify._cli import solve as cli_solve

        cli_solve.run(_args(one_node, program))


@pytest.mark.parametrize("program", ["connection", "hierarchy"])
def test_single_node_scene_solves_where_no_edge_is_needed(one_node, program, capsys):
    assert main(["solve", one_node, "--program", program]) == 0


def _args(scene, program, json_out=None):
    import argparse

    return argparse.Namespace(scene=scene, program=program, backend=None, tolerance="default", rho=None,
                              norm="l2", json=json_out)


@pytest.mark.parametrize("make, message", [
    (lambda tmp: str(tmp), "is a directory"),
    (lambda tmp: str(tmp / "missing" / "r.json"), "does not exist"),
    (lambda tmp: "", "expected a file path, got an empty string"),
    (lambda tmp: "/proc/onnverify-no-such/r.json", "does not exist"),
])
def test_solve_json_to_a_bad_path_is_named_before_solving(tmp_path, make, message):
    from onnverify._cli import solve as cli_solve

    with pytest.raises(OutputPathError, match=message) as info:
        cli_solve.run(_args(str(TABLETOP), "projection", make(tmp_path)))
    assert info.value.field == "json" and str(info.value).startswith("--json")


def test_solve_json_write_failure_is_named(tmp_path, monkeypatch, capsys):
    from onnverify._cli import solve as cli_solve

    def refuse(self, *a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "write_text", refuse)
    with pytest.raises(OutputPathError, match=r"cannot write the result \(Permission denied\)"):
        cli_solve.run(_args(str(TABLETOP), "projection", str(tmp_path / "r.json")))
    assert "status:" in capsys.readouterr().out  # the result was printed before the write failed


def test_solve_json_bad_path_exits_2_without_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "onnverify", "solve", str(TABLETOP), "--program", "projection",
                           "--json", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "--json" in proc.stderr and "is a directory" in proc.stderr


# -- nothing on the console from the bundled examples ----------------------------------------
@pytest.mark.parametrize("argv", [
    ["solve", str(TABLETOP), "--program", "projection"],
    ["solve", str(TABLETOP), "--program", "penalty"],
    ["solve", str(TABLETOP), "--program", "consensus", "--backend", "osqp"],
    ["certify", str(TABLETOP), "--design", str(SERVO)],
])
def test_bundled_examples_print_no_warnings_or_solver_output(argv, tmp_path):
    if argv[0] == "certify":
        argv = [*argv, "--report", str(tmp_path / "rep")]
    proc = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-m", "onnverify", *argv],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = proc.stdout + proc.stderr
    for marker in ("Warning", "Traceback", "OSQP v", "iter ", "ProxQP", "-------------------------------------------------------"):
        assert marker not in text, f"{marker!r} on the console:\n{text[-2000:]}"


def test_every_error_here_is_an_onnverify_error():
    for cls in (InvalidValueError, SceneFileError, SceneError, ControlDesignError, OutputPathError):
        assert issubclass(cls, OnnverifyError)
