"""One result protocol for programs and QPs (issue 15): ``ProgramResult`` and
``solvers.Solution`` have the same attribute names with the same types, ``check_accurate()``
raises ``NotAccurate``, and ``ov.solve`` dispatches through the ``Program`` protocol."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import onnverify as ov
import solvers
from onnverify.errors import InvalidValueError
from onnverify.programs import NotAccurate, Program, ProgramResiduals, ProgramResult
from onnverify.programs._base import no_point_result
from solvers import Status, Tolerance
from solvers.errors import NotOptimal
from solvers.solution import ResidualsLike, SolveResult, make_solution

ROOT = Path(__file__).resolve().parents[2]
TABLETOP = str(ROOT / "examples" / "scenes" / "tabletop.json")
SHARED = ("backend", "status", "accurate", "x", "residuals", "tolerance", "solve_time_s",
          "native_status", "check_accurate")


@pytest.fixture(scope="module")
def scene():
    return ov.Scene.from_file(TABLETOP)


def _programs(scene) -> dict[str, Any]:
    return {
        "projection": ov.build_projection(scene),
        "consensus": ov.build_consensus(scene),
        "connection": ov.build_connection(scene),
        "penalty": ov.build_penalty(scene, 10.0, "l2"),
        "penalty_l1": ov.build_penalty(scene, 10.0, "l1"),
        "hierarchy": ov.build_paper_hierarchy(scene),
    }


def _assert_protocol(result) -> None:
    assert isinstance(result, SolveResult)
    for name in SHARED:
        assert hasattr(result, name), name
    assert isinstance(result.status, Status)
    assert isinstance(result.accurate, bool) and result.accurate == (result.status is Status.OPTIMAL)
    assert isinstance(result.residuals, ResidualsLike)
    assert isinstance(result.tolerance, Tolerance)
    assert isinstance(result.backend, str) and isinstance(result.solve_time_s, float)


@pytest.mark.parametrize("name", ["projection", "consensus", "connection", "penalty", "penalty_l1", "hierarchy"])
def test_every_program_result_and_its_solution_share_the_protocol(name, scene):
    program = _programs(scene)[name]
    assert isinstance(program, Program)
    structured = ov.solve(program)
    _assert_protocol(structured)
    assert structured.accurate and structured.check_accurate() is structured
    if name.startswith("penalty") and program.norm == "l2" or name == "hierarchy":
        return  # no single QP: a second-order cone program, or one QP per level
    result = ov.solve(program, backend="osqp", tolerance="low")
    _assert_protocol(result)
    _assert_protocol(result.solution)
    assert isinstance(result.solution, solvers.Solution)
    assert result.native_status == result.solution.native_status


def test_program_residuals_read_as_the_solution_residuals(scene):
    program = ov.build_projection(scene)
    result = ov.solve(program, backend="osqp", tolerance="low")
    res, qp_res = result.residuals, result.solution.residuals
    assert isinstance(res, ProgramResiduals) and res.qp is not None
    for field in dataclasses.fields(solvers.Residuals):
        assert getattr(res, field.name) == getattr(qp_res, field.name) == res[field.name]
    for tier in ("low", "default", "high", 1e-12):
        assert res.is_accurate(tier) == qp_res.is_accurate(tier)
        assert res.worst(tier) == qp_res.worst(tier)
    assert res.summary() == qp_res.summary()
    assert dict(res) == {f.name: getattr(qp_res, f.name) for f in dataclasses.fields(solvers.Residuals)}
    with pytest.raises(AttributeError, match=r"no residual 'primal'"):
        _ = res.primal


def test_the_penalty_judges_its_own_residuals_and_reports_the_rest(scene):
    result = ov.solve(ov.build_penalty(scene, 10.0, "l2"))
    assert result.residuals.bounds == {"stationarity_rel": "dual", "subgradient_rel": "dual",
                                       "ball_kkt_rel": "primal"}
    assert "nu" in result.residuals and "nu" not in result.residuals.bounds
    assert result.residuals.is_accurate(result.tolerance) == result.accurate
    tight = Tolerance(1e-300, 1e-300, 1e-300)
    below = ov.solve(ov.build_penalty(scene, 10.0, "l2"), tolerance=tight)
    assert not below.residuals.is_accurate(tight) and below.status is Status.INACCURATE


def test_check_accurate_raises_not_accurate_on_both(scene):
    program = ov.build_consensus(scene)
    result = ov.solve(program, backend="osqp", tolerance="high", max_iter=1)
    solution = solvers.solve(program.qp, "osqp", tolerance="high", max_iter=1)
    for failed in (result, solution):
        assert failed.status is Status.MAX_ITER and not failed.accurate
        with pytest.raises(NotAccurate, match=r"backend 'osqp': status MAX_ITER .*at tolerance high: "
                                              r"worst residual \w+ at [\d.e+]+ x its bound") as err:
            failed.check_accurate()
        assert err.value.result is failed and isinstance(err.value, NotOptimal)
        assert err.value.field == "status"
    assert solvers.solve(program.qp, "direct").check_accurate().accurate


def test_an_inaccurate_structured_solve_is_inaccurate_and_raises(scene):
    tight = Tolerance(1e-300, 1e-300, 1e-300)
    result = ov.solve(ov.build_projection(scene), tolerance=tight)
    assert result.backend == "structured" and result.solution is None and result.native_status is None
    assert result.status is Status.INACCURATE and not result.accurate
    with pytest.raises(NotAccurate, match=r"backend 'structured': status INACCURATE at tolerance primal 1e-300"):
        result.check_accurate()


def test_a_result_without_a_point_carries_the_backend_status(scene):
    program = ov.build_projection(scene)
    solution = make_solution(program.qp, backend="direct", claimed=Status.ERROR, native_status="boom",
                             tolerance="default")
    result = no_point_result(program, solution, "default")
    _assert_protocol(result)
    assert result.status is Status.ERROR and result.x is None and len(result.residuals) == 0
    assert not result.residuals.is_accurate("low")
    with pytest.raises(NotAccurate, match=r"status ERROR \(native 'boom'\) at tolerance default: no primal point"):
        result.check_accurate()
    with pytest.raises(NotAccurate, match=r"no primal point"):
        solution.check_accurate()


def test_solve_dispatches_through_the_protocol_not_the_kind(scene):
    program = ov.build_projection(scene)
    renamed = dataclasses.replace(program, kind="anything")
    assert ov.solve(renamed).objective == ov.solve(program).objective

    class Doubling:
        """A program of our own: any object with the protocol's members is solved by ov.solve."""

        scene = program.scene
        kind = "doubling"
        default_backend = "structured"

        def solve(self, backend=None, *, tolerance="default", max_iter=None, time_limit_s=None,
                  options=None) -> ProgramResult:
            return program.solve(backend, tolerance=tolerance)

    assert isinstance(Doubling(), Program)
    assert ov.solve(Doubling(), tolerance=1e-8).tolerance == Tolerance(1e-8, 1e-8, 1e-8)
    with pytest.raises(InvalidValueError, match=r"program: expected a program from onnverify.build_\*, got QP"):
        ov.solve(program.qp)


def test_result_json_and_repr_use_the_status_name(scene, tmp_path, capsys):
    import json

    from onnverify.cli import main

    out = tmp_path / "r.json"
    assert main(["solve", TABLETOP, "--program", "consensus", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["status"] == "OPTIMAL" and doc["accurate"] is True
    assert set(doc["residuals"]) == {f.name for f in dataclasses.fields(solvers.Residuals)}
    result = ov.solve(ov.build_consensus(scene))
    assert "status=OPTIMAL, accurate=True" in repr(result)
    assert np.isfinite(result.objective)
